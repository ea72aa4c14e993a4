"""Sweeps on JSON model files: judged exactly, keyed by the file's content, memory-bounded."""

import hashlib
import itertools
import json
import shutil

import numpy as np
import pytest

from stlverify.cli import main
from stlverify.errors import ModelError, SizeError, SweepError
from stlverify.learn import Constant, Linear, q_learning
from stlverify.mdp.io import load_model
from stlverify.product import FlagMDP, TauMDP
from stlverify.solve import satisfaction_probability
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.sweep import Run, load_results, plan, run_sweep

# States 0, 1, 2 on a line (x = 0, 1, 2) and a trap (x = -1). 'go' moves one step right with
# probability 0.8 from 0 and 0.7 from 1; 'jump' goes from 0 straight to 2 with probability 0.5,
# else into the trap. Reaching x = 2 within 3 steps: go twice when there is time, jump when
# there is not, so the optimum depends on the time.
CHAIN = {
    "variables": ["x"],
    "states": [[0], [1], [2], [-1]],
    "actions": ["go", "jump"],
    "transitions": [
        [0, "go", 1, 0.8], [0, "go", 0, 0.2], [0, "jump", 2, 0.5], [0, "jump", 3, 0.5],
        [1, "go", 2, 0.7], [1, "go", 1, 0.3], [1, "jump", 1, 1.0],
        [2, "go", 2, 1.0], [2, "jump", 2, 1.0], [3, "go", 3, 1.0], [3, "jump", 3, 1.0],
    ],
    "initial": 0,
}
SPEC = "F[0,3] G[0,0] (x > 1.5)"
# by hand: go first; from 1 with two steps left go (0.7 + 0.3 · 0.7 = 0.91); from 0 with two
# steps left go then jump if still at 0 (0.8 · 0.7 + 0.2 · 0.5 = 0.66): 0.8 · 0.91 + 0.2 · 0.66
PMAX_BY_HAND = 0.8 * 0.91 + 0.2 * 0.66


def write_chain(path, model=CHAIN):
    path.write_text(json.dumps(model))
    return path


def brute_force_pmax(model, spec, initial):
    """max over history-dependent policies of Pr[trajectory ⊨ spec], by enumerating histories."""
    formula = parse(spec)
    steps = formula.horizon
    actions = model["actions"]
    moves = {}
    for state, action, target, probability in model["transitions"]:
        moves.setdefault((state, actions.index(action) if isinstance(action, str) else action),
                         []).append((target, probability))

    def value(history):
        if len(history) == steps + 1:
            signal = {"x": np.array([model["states"][s][0] for s in history], dtype=float)}
            return float(satisfies(formula, signal))
        return max(sum(p * value(history + (target,)) for target, p in moves[(history[-1], a)])
                   for a in range(len(actions)))

    return value((initial,))


def learned_directly(path, memory, seed, episodes):
    """The learner's own API on the file, none of the sweep's code: what a run must give."""
    mdp = load_model(path)
    product = (FlagMDP if memory == "fmdp" else TauMDP)(mdp, SPEC)
    learned = q_learning(product, episodes, 50.0, 0.9999, Constant(0.1), Linear(1.0, 0.05),
                         seed, initial=0, progress=False)
    q = np.ascontiguousarray(learned.q, dtype=np.float64)
    return {
        "pr_exact": satisfaction_probability(mdp, SPEC, learned.policy, 0),
        "q_digest": hashlib.sha256(q.tobytes()).hexdigest()[:16],
        "updates": learned.updates,
        "q_entries": q.size,
    }


def chain_runs(path, seeds=range(4), episodes=300):
    return plan(spec=SPEC, model=path, initial=0, seed=seeds, episodes=episodes,
                learning_rate=0.1, epsilon=Linear(1.0, 0.05))


def test_brute_force_agrees_with_the_hand_computation():
    assert brute_force_pmax(CHAIN, SPEC, 0) == pytest.approx(PMAX_BY_HAND, abs=1e-12)


def test_a_sweep_on_a_model_file_is_the_learner_judged_exactly(tmp_path):
    path = write_chain(tmp_path / "chain.json")
    runs = chain_runs(path)
    results = run_sweep(runs, executor="local", workers=2, out=tmp_path / "out",
                        progress=False)
    assert len(results) == 8
    for result in results:
        assert result.pmax == pytest.approx(PMAX_BY_HAND, abs=1e-12)
        expected = learned_directly(path, result.run.memory, result.run.seed, 300)
        assert {name: getattr(result, name) for name in expected} == expected
        assert result.updates == 300 * 4  # T + 1 = 4 steps per episode
    # a stationary policy cannot tell the time, and the optimum needs it
    assert all(result.pr_exact < result.pmax - 1e-6 for result in results)
    assert load_results(tmp_path / "out.csv") == results == load_results(tmp_path / "out.json")


def test_the_key_follows_the_content_not_the_path(tmp_path):
    path = write_chain(tmp_path / "chain.json")
    run = chain_runs(path, seeds=[3])[0]
    assert run.grid is None and run.model == str(path.resolve())
    assert run.model_digest == hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    copy = tmp_path / "elsewhere" / "same.json"
    copy.parent.mkdir()
    shutil.copy(path, copy)
    moved = chain_runs(copy, seeds=[3])[0]
    assert moved.key == run.key and moved == run and moved.model != run.model
    changed = write_chain(tmp_path / "changed.json",
                          CHAIN | {"transitions": [t if t[:2] != [1, "go"] else t[:3] + [
                              0.6 if t[2] == 2 else 0.4] for t in CHAIN["transitions"]]})
    assert chain_runs(changed, seeds=[3])[0].key != run.key
    # the record names the file and its digest; it reads back without the file
    data = json.loads(json.dumps(run.as_dict()))
    assert (data["grid"], data["model"], data["model_digest"]) == (
        None, run.model, run.model_digest)
    path.unlink()
    assert Run.from_dict(data) == run


def test_a_changed_file_is_neither_resumed_nor_run(tmp_path):
    path = write_chain(tmp_path / "chain.json")
    out = tmp_path / "out"
    run_sweep(chain_runs(path, seeds=range(2)), executor="serial", out=out, progress=False)
    planned = chain_runs(path, seeds=range(2))
    write_chain(path, CHAIN | {"initial": 1})  # other bytes, the same MDP from state 0
    again = chain_runs(path, seeds=range(2))
    assert {run.key for run in again}.isdisjoint(run.key for run in planned)
    with pytest.raises(SweepError, match=r"out\.jsonl holds 4 runs .* has model_digest"):
        run_sweep(again, executor="serial", out=out, progress=False)
    # runs planned before the change are refused by the worker that would do them
    with pytest.raises(SweepError, match="the file changed since the run was planned"):
        run_sweep(planned[:1], executor="local", workers=1, progress=False)


@pytest.mark.parametrize("change, error, message", [
    ({"grid": (6, 6)}, SweepError, "grid and model: a run learns on one of them"),
    ({"initial": 4}, SweepError, r"initial state 4 out of range 0\.\.3 of the model"),
    ({"spec": "F[0,3] G[0,0] (y > 1.5)"}, ModelError, "reads variable 'y'"),
    ({"model": "missing.json"}, SweepError, "model: cannot read .*missing.json"),
    ({"model": ""}, SweepError, "model: expected the path of a model file"),
    ({"model_digest": "xyz"}, SweepError, "model_digest: expected 16 hex digits"),
])
def test_bad_model_runs(tmp_path, change, error, message):
    path = write_chain(tmp_path / "chain.json")
    good = {"spec": SPEC, "model": str(path), "initial": 0, "memory": "fmdp", "episodes": 5,
            "seed": 0}
    with pytest.raises(error, match=message):
        Run(**(good | change))


def test_the_memory_budget_reaches_the_products(tmp_path, capsys):
    path = write_chain(tmp_path / "chain.json")
    runs = chain_runs(path, seeds=range(2))
    with pytest.raises(SizeError, match=r"over the memory budget of 1\.0 KiB"):
        run_sweep(runs, executor="serial", memory_budget=1024, progress=False)
    with pytest.raises(SweepError, match=r"failed in a worker: SizeError: .* 1\.0 KiB"):
        run_sweep(runs, executor="local", workers=1, memory_budget=1024, progress=False)
    roomy = run_sweep(runs, executor="serial", memory_budget=2**30, progress=False)
    assert roomy == run_sweep(runs, executor="serial", progress=False)
    argv = ["sweep", "--spec", SPEC, "--model", str(path), "--runs", "1", "--episodes", "50",
            "--executor", "serial", "--no-progress"]
    assert main([*argv, "--memory-budget", "1KiB"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.splitlines()) == 1
    assert "memory budget of 1.0 KiB" in captured.err


def test_the_command_line_sweeps_a_model_file(tmp_path, capsys):
    path = write_chain(tmp_path / "chain.json")
    argv = ["sweep", "--spec", SPEC, "--model", str(path), "--runs", "2", "--episodes", "200",
            "--executor", "serial", "--no-progress", "--json", "--out", str(tmp_path / "o")]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["runs"] == 4 and report["model"] == str(path)
    assert [row["memory"] for row in report["summary"]] == ["fmdp", "tau"]
    for row in report["summary"]:
        assert row["pmax"] == pytest.approx(brute_force_pmax(CHAIN, SPEC, 0), abs=1e-12)
        assert row["runs"] == 2
    records = [json.loads(line) for line in (tmp_path / "o.jsonl").read_text().splitlines()]
    assert {record["model"] for record in records} == {str(path.resolve())}
    for record, (memory, seed) in zip(sorted(records, key=lambda r: r["key"]),
                                      itertools.product(("fmdp", "tau"), range(2)), strict=True):
        assert (record["memory"], record["seed"]) == (memory, seed)
        assert record["pr_exact"] == learned_directly(path, memory, seed, 200)["pr_exact"]
