"""Learning curves of a sweep (``Run(checkpoints=K)``, ``sweep --curve``) and sweeps on the
compiled monitor (``memory="automaton"``, ``sweep --on automaton``).

Every curve value is checked against the sum over trajectories of the greedy policy of a
shorter run (constant schedules: a prefix of the same training), judged by STL semantics;
episodes-to-ε against its definition; the executors against each other.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from conftest import extra, first_settled, value_over_trajectories

from stlverify.cli import main
from stlverify.errors import SweepError
from stlverify.learn.qlearning import greedy_automaton_policy, greedy_policy
from stlverify.mdp.io import load_model
from stlverify.problem import Problem
from stlverify.sweep import Run, load_results, plan, run_one, run_sweep
from stlverify.sweep.tables import SWEEP_CURVE_COLUMNS, curve_rows, write_sweep_curves

#: In the fragment (F-MDP) and outside it (compiled monitor), on the three-state model.
SPECS = {"fmdp": "F[0,3] G[0,0] x > 1", "automaton": "!F[0,2] x < -0.5 & F[0,3] x > 1"}


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """A start 0, a goal 1 reached by action 0 w.p. 0.7, a trap 2; action 1 reaches 1 w.p.
    0.4 and stays otherwise (the model of tests/learn/test_curves.py)."""
    path = tmp_path_factory.mktemp("model") / "three.json"
    path.write_text(json.dumps({
        "variables": ["x"], "states": [[0.0], [2.0], [-1.0]], "actions": ["a", "b"],
        "transitions": [[0, 0, 1, 0.7], [0, 0, 2, 0.3], [0, 1, 0, 0.6], [0, 1, 1, 0.4],
                        [1, 0, 1, 1.0], [1, 1, 1, 1.0], [2, 0, 2, 1.0], [2, 1, 2, 1.0]],
        "initial": 0,
    }))
    return path


def small_runs(model_file, memory, checkpoints=(1, 5)):
    return plan(spec=SPECS[memory], model=model_file, initial=0, memory=memory,
                seed=range(3), episodes=40, beta=None if memory == "automaton" else 2.0,
                learning_rate=0.3, epsilon=0.5, checkpoints=list(checkpoints))


@pytest.mark.parametrize("memory", ["fmdp", "automaton"])
def test_each_curve_value_is_the_trajectory_sum_of_a_shorter_runs_greedy_policy(model_file,
                                                                                memory):
    runs = small_runs(model_file, memory, checkpoints=(5,))
    results = run_sweep(runs, executor="serial", progress=False)
    problem = Problem(load_model(model_file), SPECS[memory], 0)
    product = problem.flag_mdp if memory == "fmdp" else problem.automaton_product
    greedy = greedy_policy if memory == "fmdp" else greedy_automaton_policy
    values = []
    for result in results:
        run = result.run
        assert [episode for episode, _, _ in result.curve] == [8, 16, 24, 32, 40]
        options = {"learning_rate": 0.3, "epsilon": 0.5, "seed": run.seed, "on": memory,
                   "gamma": run.gamma}
        if memory == "fmdp":
            options["beta"] = run.beta
        for episode, steps, value in result.curve:
            shorter = problem.q_learning(episode, **options)  # constant schedules: a prefix
            expected = value_over_trajectories(problem, greedy(product, shorter.q), memory)
            assert value == pytest.approx(expected, abs=1e-12)
            assert steps == int(shorter.episode_steps.sum())
            values.append(expected)
        # the last checkpoint is the end of the run: its value is the run's exact Pr
        assert result.curve[-1][2] == pytest.approx(result.pr_exact, abs=1e-15)
    assert len(set(np.round(values, 9))) > 1  # the curves move: the check has teeth


def test_automaton_runs_are_judged_exactly(model_file):
    results = run_sweep(small_runs(model_file, "automaton", checkpoints=(0,)),
                        executor="serial", progress=False)
    problem = Problem(load_model(model_file), SPECS["automaton"], 0)
    # Pmax by enumerating every deterministic history-dependent policy's trajectory sum
    from conftest import brute_force_optimum

    pmax = brute_force_optimum(problem.model, SPECS["automaton"], 0)
    for result in results:
        assert result.run.memory == "automaton" and result.curve is None
        assert (result.run.beta, result.run.gamma, result.run.reward) == (None, 1.0, "accept")
        assert result.pmax == pytest.approx(pmax, abs=1e-12)
        learned = problem.q_learning(40, learning_rate=0.3, epsilon=0.5, seed=result.run.seed)
        assert result.pr_exact == pytest.approx(
            value_over_trajectories(problem, learned.policy, "automaton"), abs=1e-12)
        assert 0.0 < result.pr_exact  # something learned


def test_the_executors_give_the_same_curves(model_file):
    runs = small_runs(model_file, "fmdp") + small_runs(model_file, "automaton")
    serial = run_sweep(runs, executor="serial", progress=False)
    local = run_sweep(runs, executor="local", workers=2, progress=False)
    assert serial == local  # RunResult equality compares the curves
    assert all(result.curve is not None for result in local)


@pytest.fixture(scope="module")
def cluster():
    distributed = extra("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as local:
        yield local


def test_a_dask_cluster_gives_the_same_curves(model_file, cluster):
    runs = small_runs(model_file, "fmdp") + small_runs(model_file, "automaton")
    on_cluster = run_sweep(runs, executor="dask", scheduler=cluster, progress=False)
    assert on_cluster == run_sweep(runs, executor="serial", progress=False)
    assert all(result.curve is not None for result in on_cluster)


def test_one_csv_for_many_seeds_to_the_bit_and_episodes_to_by_definition(model_file, tmp_path):
    results = run_sweep(small_runs(model_file, "fmdp", checkpoints=(8,)), executor="serial",
                        progress=False)
    path = tmp_path / "curves.csv"
    assert write_sweep_curves(path, results) == 3 * 8
    with open(path, newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert tuple(rows[0]) == SWEEP_CURVE_COLUMNS
    assert SWEEP_CURVE_COLUMNS[:6] == ("seed", "episode", "steps", "value", "pmax", "regret")
    for result in results:
        mine = [row for row in rows if row["key"] == result.key]
        assert [int(row["seed"]) for row in mine] == [result.run.seed] * 8
        assert [(int(r["episode"]), int(r["steps"]), float(r["value"])) for r in mine] == \
            list(result.curve)
        assert all(float(row["regret"]) == result.pmax - float(row["value"]) for row in mine)
        episodes = [int(row["episode"]) for row in mine]
        values = [float(row["value"]) for row in mine]
        for epsilon in (0.0, 0.05, 0.2, 1.0):
            assert result.episodes_to(epsilon) == first_settled(values, result.pmax, episodes,
                                                                epsilon)
    assert curve_rows(results) == curve_rows(load_results(_tables(results, tmp_path)))


def _tables(results, tmp_path):
    run_sweep([result.run for result in results], executor="serial", out=tmp_path / "t",
              progress=False)
    return tmp_path / "t.csv"


def test_curves_survive_the_journal_and_the_tables(model_file, tmp_path):
    runs = small_runs(model_file, "automaton")
    out = tmp_path / "sweep"
    results = run_sweep(runs, executor="serial", out=out, progress=False)
    for suffix in (".jsonl", ".csv", ".json"):
        assert load_results(out.with_suffix(suffix)) == results
    # a rerun resumes from the journal: nothing is learned again, the curves come back
    again = run_sweep(runs, executor="serial", out=out, progress=False)
    assert again == results
    assert [r.worker for r in again] == [r.worker for r in results]


def test_a_run_without_a_curve_keeps_its_key(model_file):
    plain = Run(spec=SPECS["fmdp"], model=model_file, initial=0, memory="fmdp", episodes=40,
                seed=0)
    assert "checkpoints" not in plain.as_dict()
    assert (plain.beta, plain.gamma, plain.reward) == (50.0, 0.9999, "paper")  # as before
    with_curve = Run(**{**plain.as_dict(), "checkpoints": 4})
    assert with_curve.key != plain.key and with_curve.as_dict()["checkpoints"] == 4
    assert run_one(plain).curve is None
    assert run_one(with_curve).pr_exact == run_one(plain).pr_exact  # the curve changes nothing
    with pytest.raises(SweepError, match="no learning curve"):
        run_one(plain).episodes_to(0.05)


@pytest.mark.parametrize(("changes", "message"), [
    ({"checkpoints": 41}, "checkpoints: expected at most one per episode"),
    ({"checkpoints": -1}, "checkpoints: expected a non-negative integer"),
    ({"memory": "automaton", "beta": 5.0}, "takes no β"),
    ({"memory": "automaton", "reward": "count"}, "rewarded 1 at acceptance"),
    ({"memory": "fmdp", "spec": SPECS["automaton"]}, "outermost operator"),
])
def test_bad_runs_are_refused(model_file, changes, message):
    data = {"spec": SPECS["fmdp"], "model": model_file, "initial": 0, "memory": "fmdp",
            "episodes": 40, "seed": 0, **changes}
    with pytest.raises(Exception, match=message):
        Run(**data)


def test_sweep_curve_on_the_command_line(model_file, tmp_path, capsys):
    curve = tmp_path / "c.csv"
    status = main(["sweep", "--spec", SPECS["automaton"], "--model", str(model_file),
                   "--init", "0", "--runs", "2", "--episodes", "30", "--executor", "serial",
                   "--curve", str(curve), "--checkpoints", "3", "--no-progress", "--json"])
    assert status == 0
    report = json.loads(capsys.readouterr().out)
    assert [row["memory"] for row in report["summary"]] == ["automaton"]  # outside: automaton
    with open(curve, newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == report["curve_rows"] == 2 * 3
    assert [row["seed"] for row in rows] == ["0"] * 3 + ["1"] * 3
    for entry in report["episodes_to"]:
        mine = [row for row in rows if row["key"] == entry["key"]]
        assert entry["final"] == float(mine[-1]["value"])
        assert entry["episodes_to"] == first_settled(
            [float(r["value"]) for r in mine], float(mine[0]["pmax"]),
            [int(r["episode"]) for r in mine], 0.05)


@pytest.mark.parametrize(("argv", "message"), [
    (["--spec", SPECS["fmdp"], "--checkpoints", "3"], "--checkpoints: it places"),
    (["--spec", SPECS["fmdp"], "--curve", "{tmp}/c.csv", "--checkpoints", "31"],
     "--checkpoints: expected 1..30"),
    (["--spec", SPECS["automaton"], "--on", "fmdp"], "--on fmdp: the paper's construction"),
    (["--spec", SPECS["fmdp"], "--on", "fmdp,bogus"], "--on: memory: expected one of"),
    (["--spec", SPECS["fmdp"], "--on", "fmdp,fmdp"], "--on: expected distinct"),
    (["--spec", SPECS["fmdp"], "--curve", "{tmp}/missing/c.csv", "--checkpoints", "3"],
     "--curve"),
])
def test_sweep_curve_flag_errors_are_one_line(model_file, tmp_path, capsys, argv, message):
    argv = [part.replace("{tmp}", str(tmp_path)) for part in argv]
    status = main(["sweep", *argv, "--model", str(model_file), "--init", "0", "--runs", "1",
                   "--episodes", "30", "--executor", "serial", "--no-progress"])
    err = capsys.readouterr().err
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1, err


def test_figure_2b_takes_no_on(capsys):
    assert main(["sweep", "--figure-2b", "--on", "automaton", "--runs", "1"]) == 2
    assert "it takes no --on" in capsys.readouterr().err
