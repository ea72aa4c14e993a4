"""Sweeps of independent runs: equal results on every executor, journals that survive a kill."""

import csv
import dataclasses
import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from conftest import extra

from stlverify.errors import StlVerifyError
from stlverify.learn import Constant, Exponential, Linear, ScheduleError, q_learning
from stlverify.mdp.gridworld import GridWorld
from stlverify.product import FlagMDP, TauMDP
from stlverify.solve import max_satisfaction, satisfaction_probability
from stlverify.sweep import (
    Run,
    RunResult,
    SweepError,
    figure_2b_runs,
    histogram_figure,
    load_results,
    plan,
    run_one,
    run_sweep,
    schedule_from_spec,
    schedule_spec,
    summary,
)

# Case study 2 with h = 2, written out here rather than taken from the package
PATROL = "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))"
START = 1 * 6 + 1  # the cell of (1.5, 1.5): row 1, column 1
STEPS = 12 + 2 + 1  # T + 1 = b + h + 1 updates per episode
# F-MDP: 36 cells x 3 x 3 flag values; τ-MDP (τ = 3) on the 6 x 6 king-move graph with
# self-loops (degree 4 at the corners, 6 on the edges, 9 inside): 36 histories of one cell,
# Σ deg = 256 of two, Σ deg² = 1936 of three
FMDP_STATES = 36 * 3 * 3
TAU_STATES = 36 + (4 * 4 + 16 * 6 + 16 * 9) + (4 * 16 + 16 * 36 + 16 * 81)
EPISODES = 2000
SMALL_SEEDS = range(3)  # 3 seeds x 2 memories = 6 runs


def small_runs():
    return figure_2b_runs(runs=len(SMALL_SEEDS), episodes=EPISODES)


def learn_directly(memory, seed, episodes=EPISODES):
    """One run with the learner's own API, none of the sweep's code: what a run must give."""
    world = GridWorld(6, 6)
    product = FlagMDP(world, PATROL) if memory == "fmdp" else TauMDP(world, PATROL)
    learned = q_learning(product, episodes, 50.0, 0.9999, Constant(0.1), Linear(1.0, 0.05),
                         seed, initial=START, progress=False)
    q = np.ascontiguousarray(learned.q, dtype=np.float64)
    return {
        "pr_exact": satisfaction_probability(world, PATROL, learned.policy, START),
        "updates": learned.updates,
        "q_entries": q.size,
        "mean_return": float(np.mean(learned.returns)),
        "q_digest": hashlib.sha256(q.tobytes()).hexdigest()[:16],
    }


@pytest.fixture(scope="module")
def pmax():
    world = GridWorld(6, 6)
    value = max_satisfaction(world, PATROL, START).probability
    assert value == pytest.approx(max_satisfaction(world, PATROL, START, method="lp").probability,
                                  abs=1e-7)
    return value


@pytest.fixture(scope="module")
def expected(pmax):
    """key -> the numbers of each small run, computed directly; keys in the sweep's order."""
    table = {}
    for run in small_runs():
        table[run.key] = {**learn_directly(run.memory, run.seed), "pmax": pmax}
    return dict(sorted(table.items()))


def numbers_of(result):
    return {
        "pr_exact": result.pr_exact,
        "updates": result.updates,
        "q_entries": result.q_entries,
        "mean_return": result.mean_return,
        "q_digest": result.q_digest,
        "pmax": result.pmax,
    }


def check_against(results, expected):
    assert [result.key for result in results] == list(expected)
    for result in results:
        assert numbers_of(result) == expected[result.key], result.key


def journal_lines(path):
    return path.read_bytes().split(b"\n")


# ---------------------------------------------------------------------------------------------
# Runs, keys, plans


def test_figure_2b_runs_are_the_papers():
    runs = figure_2b_runs()
    assert len(runs) == 150
    for memory in ("fmdp", "tau"):
        assert sorted(run.seed for run in runs if run.memory == memory) == list(range(75))
    for run in runs:
        assert (run.spec, run.initial, run.grid, run.episodes) == (PATROL, START, (6, 6), 10_000)
        assert (run.beta, run.gamma, run.reward) == (50.0, 0.9999, "paper")
        assert run.learning_rate == Constant(0.1)
        assert run.epsilon == Linear(1.0, 0.05)
    assert len({run.key for run in runs}) == 150
    assert [run.seed for run in figure_2b_runs(runs=2, first_seed=10)][:2] == [10, 11]


def test_run_key_is_stable_and_names_every_parameter():
    base = Run(spec=PATROL, initial=START, memory="fmdp", episodes=100, seed=4,
               learning_rate={"kind": "constant", "value": 0.1})
    assert base.key.startswith("fmdp-") and base.key.endswith("-s000004")
    # the same parameters, written differently, are the same run
    same = Run(spec=PATROL, initial=START, memory="fmdp", episodes=100, seed=4,
               learning_rate=Constant(0.1), grid="6x6", beta=50, gamma=0.9999)
    assert same == base and same.key == base.key
    changes = {
        "spec": "F[0,6] G[0,1] (x>4 & y>4)", "initial": 8, "memory": "tau", "episodes": 101,
        "seed": 5, "beta": 10.0, "gamma": 0.99, "learning_rate": Constant(0.2),
        "epsilon": Linear(1.0, 0.0), "grid": (7, 6), "reward": "count", "case": "other",
    }
    keys = {dataclasses.replace(base, **{name: value}).key for name, value in changes.items()}
    assert len(keys) == len(changes) and base.key not in keys
    # runs differing only in seed share the configuration digest
    assert dataclasses.replace(base, seed=9).configuration == base.configuration
    # a digest of the canonical parameters, computed here by hand
    data = {"case": "", "spec": PATROL, "grid": "6x6", "initial": START, "memory": "fmdp",
            "episodes": 100, "beta": 50.0, "gamma": 0.9999,
            "learning_rate": {"kind": "constant", "value": 0.1},
            "epsilon": {"kind": "constant", "value": 0.1}, "reward": "paper"}
    digest = hashlib.sha256(
        json.dumps(data, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()[:10]
    assert base.key == f"fmdp-{digest}-s000004"
    assert Run.from_dict(json.loads(json.dumps(base.as_dict()))) == base


def test_runs_refuse_bad_parameters():
    good = {"spec": PATROL, "initial": START, "memory": "fmdp", "episodes": 10, "seed": 0}
    for change, message in [
        ({"memory": "F-MDP"}, "memory: expected one of"),
        ({"initial": 36}, "initial state 36 out of range 0..35"),
        ({"episodes": 0}, "episodes: expected a positive integer"),
        ({"seed": -1}, "seed: expected a non-negative integer"),
        ({"seed": 1.5}, "seed: expected a non-negative integer"),
        ({"beta": 0}, "beta: expected a positive finite number"),
        ({"gamma": 1.5}, r"gamma: expected a number in \(0, 1\]"),
        ({"grid": "6by6"}, "grid: expected"),
        ({"reward": "shaped"}, "reward: expected one of"),
        ({"learning_rate": {"kind": "cosine"}}, "learning_rate: expected a schedule kind"),
        ({"epsilon": {"kind": "linear", "start": 1.0}}, "epsilon: linear schedule needs 'end'"),
        ({"epsilon": {"kind": "constant", "value": 0.1, "decay": 2}}, "no parameter 'decay'"),
        ({"spec": ""}, "spec: expected the text of a formula"),
    ]:
        with pytest.raises(SweepError, match=message):
            Run(**(good | change))
    with pytest.raises(ScheduleError, match="epsilon: expected values in"):
        Run(**good, epsilon=1.5)
    with pytest.raises(StlVerifyError):  # not in the fragment: a nested F under F
        Run(**(good | {"spec": "F[0,3] F[0,2] F[0,1] x > 1"}))


def test_schedule_specs_round_trip():
    for schedule in (Constant(0.1), Linear(1.0, 0.05), Exponential(0.95, scale=0.5)):
        spec = schedule_spec(schedule)
        assert json.loads(json.dumps(spec)) == spec
        assert schedule_from_spec(spec) == schedule
    assert schedule_spec(Linear(1.0, 0.05)) == {"kind": "linear", "start": 1.0, "end": 0.05}
    assert schedule_from_spec({"kind": "exponential", "base": 0.9}) == Exponential(0.9, 1.0)


def test_plan_is_the_cartesian_product_seeds_fastest():
    runs = plan(spec=PATROL, initial=[START, 8], seed=range(2), episodes=100, beta=[10, 50],
                memory="tau", epsilon=[0.1, {"kind": "linear", "start": 1, "end": 0}])
    assert len(runs) == 2 * 2 * 2 * 2
    assert [run.seed for run in runs[:4]] == [0, 1, 0, 1]
    assert {(run.initial, run.beta, run.epsilon) for run in runs} == {
        (initial, beta, epsilon) for initial in (START, 8) for beta in (10.0, 50.0)
        for epsilon in (Constant(0.1), Linear(1.0, 0.0))
    }
    assert {run.memory for run in runs} == {"tau"}
    assert {run.grid for run in plan(spec=PATROL, initial=0, seed=0, episodes=1,
                                     grid=[(6, 6), "8x7"])} == {(6, 6), (8, 7)}
    with pytest.raises(SweepError, match="non-empty sequence"):
        plan(spec=PATROL, initial=0, seed=[], episodes=1)


# ---------------------------------------------------------------------------------------------
# One run, and the same run on every executor


def test_run_one_is_the_learner_judged_exactly(expected):
    for run in small_runs():
        result = run_one(run)
        assert numbers_of(result) == expected[run.key]
        assert result.run == run
        assert result.updates == EPISODES * STEPS
        assert result.q_entries == 9 * (FMDP_STATES if run.memory == "fmdp" else TAU_STATES)
        assert 0.0 <= result.train_seconds <= result.seconds
        assert result.worker.endswith(f":{os.getpid()}")
    values = [entry["pr_exact"] for entry in expected.values()]
    assert len(set(values)) > 2, "a test sweep whose runs all agree would hide mix-ups"


def test_serial_sweep_sorted_by_key(expected):
    shuffled = small_runs()[::-1]
    check_against(run_sweep(shuffled, executor="serial", progress=False), expected)


def test_local_pool_writes_the_table(tmp_path, expected, capsys):
    results = run_sweep(small_runs(), executor="local", workers=2, out=tmp_path / "fig.csv",
                        progress=True)
    check_against(results, expected)
    assert str(os.getpid()) not in {result.worker.rsplit(":", 1)[1] for result in results}
    assert "sweep" in capsys.readouterr().err  # the progress bar, on stderr
    # the table, read with csv and json alone
    with open(tmp_path / "fig.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    records = json.loads((tmp_path / "fig.json").read_text())
    assert [row["key"] for row in rows] == [record["key"] for record in records] == list(expected)
    for row, record in zip(rows, records, strict=True):
        numbers = expected[row["key"]]
        assert float(row["pr_exact"]) == record["pr_exact"] == numbers["pr_exact"]
        assert float(row["pmax"]) == record["pmax"] == numbers["pmax"]
        assert int(row["updates"]) == record["updates"] == EPISODES * STEPS
        assert row["q_digest"] == record["q_digest"] == numbers["q_digest"]
        assert json.loads(row["epsilon"]) == record["epsilon"] == {
            "kind": "linear", "start": 1.0, "end": 0.05}
        assert row["spec"] == record["spec"] == PATROL
    assert load_results(tmp_path / "fig.csv") == results == load_results(tmp_path / "fig.json")
    assert sorted(load_results(tmp_path / "fig.jsonl"), key=lambda r: r.key) == results


def test_silent_without_progress(capsys):
    run_sweep(figure_2b_runs(runs=1, episodes=50), executor="local", workers=1, progress=False)
    assert capsys.readouterr().err == ""


@pytest.fixture(scope="module")
def cluster():
    distributed = extra("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as local:
        yield local


def test_dask_local_cluster_gives_the_same_table(tmp_path, cluster, expected):
    from dask.distributed import Client

    on_cluster = run_sweep(small_runs(), executor="dask", scheduler=cluster,
                           out=tmp_path / "dask", progress=False)
    check_against(on_cluster, expected)
    workers = {result.worker for result in on_cluster}
    assert str(os.getpid()) not in {worker.rsplit(":", 1)[1] for worker in workers}
    by_address = run_sweep(small_runs(), executor="dask", scheduler=cluster.scheduler_address,
                           progress=False)
    with Client(cluster) as client:
        by_client = run_sweep(small_runs(), executor="dask", scheduler=client, progress=False)
        assert client.status == "running"  # a Client passed in is left open
    local = run_sweep(small_runs(), executor="local", workers=2, progress=False)
    assert on_cluster == by_address == by_client == local
    assert load_results(tmp_path / "dask.csv") == on_cluster


# ---------------------------------------------------------------------------------------------
# Journal and resume


def test_resume_does_not_redo_finished_runs(tmp_path, expected):
    out = tmp_path / "sweep.jsonl"
    runs = small_runs()
    first = run_sweep(runs[:2] + runs[4:5], executor="local", workers=2, out=out, progress=False)
    before = out.read_bytes()
    assert before.count(b"\n") == 3
    resumed = run_sweep(runs, executor="local", workers=2, out=out, progress=False)
    after = out.read_bytes()
    assert after.startswith(before)  # the finished runs' lines, untouched
    lines = [json.loads(line) for line in after.splitlines()]
    assert len(lines) == 6 and len({line["key"] for line in lines}) == 6
    check_against(resumed, expected)
    # the resumed runs are the journal's, down to their timings and worker
    old = {result.key: result for result in first}
    for result in resumed:
        if result.key in old:
            assert (result.worker, result.train_seconds, result.seconds) == (
                old[result.key].worker, old[result.key].train_seconds, old[result.key].seconds)
    assert sum(result.key in old for result in resumed) == 3
    # a finished sweep starts no executor at all: this scheduler address does not exist
    again = run_sweep(runs, executor="dask", scheduler="tcp://127.0.0.1:9", out=out,
                      progress=False)
    assert again == resumed and out.read_bytes() == after


def test_half_written_last_line_is_dropped(tmp_path, expected):
    out = tmp_path / "sweep"
    runs = small_runs()
    run_sweep(runs[:3], executor="serial", out=out, progress=False)
    journal = tmp_path / "sweep.jsonl"
    whole = journal.read_bytes()
    last = whole.splitlines()[-1]
    with open(journal, "ab") as stream:
        stream.write(whole.splitlines()[0][: len(last) // 2])  # killed mid-write
    assert load_results(journal) == run_sweep(runs[:3], executor="serial", progress=False)
    resumed = run_sweep(runs, executor="serial", out=out, progress=False)
    check_against(resumed, expected)
    lines = journal_lines(journal)
    assert lines[-1] == b"" and len(lines) == 7
    assert all(json.loads(line)["key"] in expected for line in lines[:-1])


def test_whole_last_line_without_newline_is_kept(tmp_path, expected):
    out = tmp_path / "sweep"
    runs = small_runs()
    run_sweep(runs[:2], executor="serial", out=out, progress=False)
    journal = tmp_path / "sweep.jsonl"
    journal.write_bytes(journal.read_bytes()[:-1])  # cut just before the last newline
    kept = load_results(journal)[0]
    resumed = run_sweep(runs, executor="serial", out=out, progress=False)
    check_against(resumed, expected)
    assert len(journal.read_bytes().splitlines()) == 6
    assert {result.worker for result in resumed if result.key == kept.key} == {kept.worker}


def test_corrupt_journal_is_an_error_not_a_guess(tmp_path):
    out = tmp_path / "sweep.jsonl"
    runs = small_runs()
    run_sweep(runs[:2], executor="serial", out=out, progress=False)
    first, second = out.read_bytes().splitlines()
    out.write_bytes(first + b"\n" + b"{not json\n" + second + b"\n")
    with pytest.raises(SweepError, match=r"sweep.jsonl, line 2: not a JSON record"):
        run_sweep(runs, executor="serial", out=out, progress=False)
    record = json.loads(first)
    record["pr_exact"] = 0.5  # the same run, other numbers: two results of one run
    out.write_bytes(first + b"\n" + json.dumps(record).encode() + b"\n")
    with pytest.raises(SweepError, match="two different results of run"):
        run_sweep(runs, executor="serial", out=out, progress=False)
    record = json.loads(first)
    record["seed"] = 99  # edited parameters no longer match the key
    out.write_bytes(json.dumps(record).encode() + b"\n")
    with pytest.raises(SweepError, match="line 1: a result record keyed"):
        run_sweep(runs, executor="serial", out=out, progress=False)


def test_a_journal_in_use_is_refused(tmp_path):
    fcntl = pytest.importorskip("fcntl")
    out = tmp_path / "sweep.jsonl"
    with open(out, "a") as stream:
        fcntl.flock(stream, fcntl.LOCK_EX)
        with pytest.raises(SweepError, match="another sweep is writing"):
            run_sweep(small_runs(), executor="serial", out=out, progress=False)
    assert out.read_bytes() == b""


KILLED_SWEEP = textwrap.dedent("""
    import sys
    from stlverify.sweep import figure_2b_runs, run_sweep

    if __name__ == "__main__":
        runs = figure_2b_runs(runs=int(sys.argv[2]), episodes=int(sys.argv[3]))
        run_sweep(runs, executor="local", workers=1, out=sys.argv[1], progress=False)
""")


def test_killed_sweep_loses_no_finished_run(tmp_path):
    runs_per_memory, episodes = 40, 5000
    script = tmp_path / "sweep_script.py"
    script.write_text(KILLED_SWEEP)
    out = tmp_path / "killed.jsonl"
    process = subprocess.Popen(
        [sys.executable, str(script), str(out), str(runs_per_memory), str(episodes)],
        start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and process.poll() is None:
            if out.exists() and out.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.002)
        assert process.poll() is None, process.stderr.read().decode()
    finally:
        os.killpg(process.pid, signal.SIGKILL)  # the sweep and its pool worker, mid-run
        process.wait()
    survived = out.read_bytes()
    finished = survived.count(b"\n")
    total = 2 * runs_per_memory
    assert 3 <= finished < total, f"killed after {finished} of {total} runs"
    complete = survived[: survived.rfind(b"\n") + 1]
    runs = figure_2b_runs(runs=runs_per_memory, episodes=episodes)
    resumed = run_sweep(runs, executor="local", workers=2, out=out, progress=False)
    journal = out.read_bytes()
    assert journal.startswith(complete)  # nothing that finished was redone or lost
    keys = [json.loads(line)["key"] for line in journal.splitlines()]
    assert len(keys) == total and sorted(keys) == sorted(run.key for run in runs)
    uninterrupted = run_sweep(runs, executor="serial", progress=False)
    assert resumed == uninterrupted
    assert [result.pr_exact for result in resumed] == [r.pr_exact for r in uninterrupted]


# ---------------------------------------------------------------------------------------------
# Failures, summary, figure


def test_failing_run_names_itself_and_keeps_the_rest(tmp_path):
    good = figure_2b_runs(runs=2, episodes=50)
    # e^710 overflows over 7 windows: q_learning refuses it, in the worker
    bad = Run(spec="F[0,6] G[0,1] (x>4 & y>4)", initial=START, memory="fmdp", episodes=10,
              seed=0, beta=710.0)
    out = tmp_path / "sweep.jsonl"
    with pytest.raises(SweepError, match=f"run {bad.key} failed in a worker: LearningError"):
        run_sweep([*good, bad], executor="local", workers=1, out=out, progress=False)
    assert all(result.key in {run.key for run in good} for result in load_results(out))


def test_bad_sweep_arguments():
    runs = figure_2b_runs(runs=1, episodes=10)
    for kwargs, message in [
        ({"executor": "threads"}, "executor: expected one of"),
        ({"workers": 0}, "workers: expected a positive integer"),
        ({"out": "table.txt"}, r"out: expected a path ending in \.csv"),
        ({"scheduler": "tcp://x:1"}, "scheduler: only executor='dask'"),
        ({"histogram": True}, "histogram=True needs out"),
    ]:
        with pytest.raises(SweepError, match=message):
            run_sweep(runs, **({"executor": "serial", "progress": False} | kwargs))
    with pytest.raises(SweepError, match="is given twice"):
        run_sweep(runs + runs, executor="serial", progress=False)
    with pytest.raises(SweepError, match="expected stlverify.sweep.Run"):
        run_sweep([runs[0].as_dict()], executor="serial", progress=False)


def test_summary_and_histogram(tmp_path, expected, pmax):
    results = run_sweep(small_runs(), executor="serial", out=tmp_path / "fig2b",
                        histogram=True, progress=False)
    assert (tmp_path / "fig2b-histogram.png").stat().st_size > 0
    assert (tmp_path / "fig2b-histogram.svg").stat().st_size > 0
    rows = summary(results)
    assert [row["memory"] for row in rows] == ["fmdp", "tau"]
    for row in rows:
        values = [numbers["pr_exact"] for key, numbers in expected.items()
                  if key.startswith(row["memory"] + "-")]
        assert row["runs"] == len(values) == 3
        assert row["mean"] == pytest.approx(sum(values) / 3, abs=1e-15)
        assert (row["min"], row["max"], row["pmax"]) == (min(values), max(values), pmax)
        assert row["at_optimum"] == pytest.approx(sum(v >= pmax - 1e-9 for v in values) / 3)
    figure = histogram_figure(results, bins=4)
    axes = figure.axes[0]
    heights = {}
    for bar in axes.patches:
        heights.setdefault(bar.get_gid(), []).append(bar.get_height())
    assert {gid: sum(h) for gid, h in heights.items()} == {
        "histogram:F-MDP": 3, "histogram:τ-MDP": 3}
    assert [line.get_gid() for line in axes.lines] == ["exact"]
    mixed = results + [run_one(dataclasses.replace(results[0].run, episodes=60))]
    with pytest.raises(SweepError, match="one configuration per memory"):
        histogram_figure(mixed)
    with pytest.raises(SweepError, match="one configuration per memory"):
        run_sweep([result.run for result in mixed], executor="serial", out=tmp_path / "x",
                  histogram=True, progress=False)


def test_results_compare_without_timings():
    result = run_one(figure_2b_runs(runs=1, episodes=20)[0])
    other = dataclasses.replace(result, train_seconds=9.0, seconds=9.0, worker="elsewhere:1")
    assert other == result and hash(other) == hash(result)
    assert dataclasses.replace(result, q_digest="0" * 16) != result
    assert RunResult.from_record(json.loads(json.dumps(result.as_record()))) == result
