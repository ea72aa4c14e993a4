"""Tests of stlverify solve and export: JSON keys, values checked independently, bad models."""

import json

import numpy as np
import pytest

from stlverify.cli import main
from stlverify.mdp.io import read_drn

CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
CASE_2 = "G[0,12] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"


def run(argv, capsys):
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def chain_model(tmp_path, p_stay=0.5, extra=None):
    """Two actions on a 3-state chain: 'go' moves right w.p. 1 - p_stay, 'wait' stays."""
    transitions = []
    for s in range(3):
        right = min(s + 1, 2)
        if right == s:
            transitions.append([s, 0, s, 1.0])
        else:
            transitions += [[s, 0, s, p_stay], [s, 0, right, 1 - p_stay]]
        transitions.append([s, 1, s, 1.0])
    model = {"variables": ["x"], "states": [[0], [1], [2]], "actions": ["go", "wait"],
             "transitions": transitions, "initial": 0}
    if extra:
        model.update(extra)
    path = tmp_path / "chain.json"
    path.write_text(json.dumps(model))
    return str(path)


def test_solve_json_on_a_model_file_matches_a_hand_computation(tmp_path, capsys):
    # reach x >= 2 within the window [0, 3]: with 'go' always, the chain needs two successes
    # in three tries (each 1/2): Pr = P(at least 2 of 3) = 4/8 = 0.5
    path = chain_model(tmp_path)
    status, out, err = run(["solve", "--spec", "F[0,3] G[0,0] (x >= 2)", "--model", path,
                            "--json"], capsys)
    assert status == 0, err
    result = json.loads(out)
    assert result["probability"] == pytest.approx(0.5, abs=1e-12)
    assert result["initial"] == 0
    assert result["product_states"] == 3
    assert result["seconds"] >= 0
    status, out, _ = run(["solve", "--spec", "F[0,3] G[0,0] (x >= 2)", "--model", path,
                          "--json", "--min"], capsys)
    assert json.loads(out)["probability"] == 0.0  # 'wait' forever


def test_solve_methods_agree_on_the_grid(capsys):
    values = {}
    for method in ("backward", "lp"):
        status, out, err = run(["solve", "--spec", CASE_2.format(h=2), "--grid", "6x6",
                                "--init", "1.5,1.5", "--method", method, "--json"], capsys)
        assert status == 0, err
        values[method] = json.loads(out)
        assert values[method]["initial"] == 7  # row 1, col 1 of the 6 x 6 grid
        assert values[method]["product_states"] == 324
    assert values["lp"]["probability"] == pytest.approx(values["backward"]["probability"],
                                                        abs=1e-7)


def test_init_by_index_and_by_point_agree(capsys):
    by_point = json.loads(run(["solve", "--spec", CASE_1, "--grid", "6x6", "--init", "2.5,0.5",
                               "--json"], capsys)[1])
    by_index = json.loads(run(["solve", "--spec", CASE_1, "--grid", "6x6", "--init", "2",
                               "--json"], capsys)[1])
    assert by_point["initial"] == by_index["initial"] == 2
    assert by_point["probability"] == by_index["probability"]


def test_export_drn_reads_back_with_the_counts_reported(tmp_path, capsys):
    out_path = tmp_path / "cs2.drn"
    status, out, err = run(["export", "--spec", CASE_2.format(h=2), "--grid", "6x6", "--init",
                            "1.5,1.5", "--format", "drn", "--out", str(out_path), "--json"],
                           capsys)
    assert status == 0, err
    result = json.loads(out)
    matrices, labels = read_drn(out_path)
    assert result["path"] == str(out_path)
    assert result["states"] == matrices[0].shape[0]
    assert result["transitions"] == sum(matrix.nnz for matrix in matrices)
    assert labels["init"].sum() == 1
    for matrix in matrices:
        assert np.allclose(matrix.sum(axis=1), 1.0)


def test_export_prism_writes_three_files(tmp_path, capsys):
    prefix = tmp_path / "cs1"
    status, out, err = run(["export", "--spec", CASE_1, "--grid", "6x6", "--init", "1.5,1.5",
                            "--format", "prism", "--out", str(prefix), "--json"], capsys)
    assert status == 0, err
    for suffix in (".tra", ".sta", ".lab"):
        assert (tmp_path / f"cs1{suffix}").exists()
    header = (tmp_path / "cs1.tra").read_text().splitlines()[0].split()
    assert int(header[0]) == json.loads(out)["states"]
    assert int(header[2]) == json.loads(out)["transitions"]


BAD_MODELS = [
    ({"transitions": [[0, 0, 0, 0.5], [0, 0, 1, 0.4], [0, 1, 0, 1.0], [1, 0, 1, 1.0],
                      [1, 1, 1, 1.0], [2, 0, 2, 1.0], [2, 1, 2, 1.0]]}, "sums to 0.9"),
    ({"transitions": [[0, 0, 0, -0.5], [0, 0, 1, 1.5]]}, "transitions\\[0\\]"),
    ({"transitions": [[0, 7, 0, 1.0]]}, "action 7"),
    ({"transitions": [[0, 0, 9, 1.0]]}, "9"),
    ({"states": [[0], [1]]}, "next state 2 out of range 0..1"),
    ({"states": [[0, 1], [1], [2]]}, "states\\[0\\]"),
    ({"initial": 5}, "initial"),
    # state 2 has no transition at all: a deadlock, named
    ({"transitions": [[0, 0, 1, 1.0], [0, 1, 0, 1.0], [1, 0, 2, 1.0], [1, 1, 1, 1.0]]},
     r"chain\.json: state 2 has no enabled action \(every action's row is empty\)"),
]


@pytest.mark.parametrize("change, message", BAD_MODELS)
@pytest.mark.parametrize("command", ["solve", "export"])
def test_bad_models_exit_2_with_one_line(tmp_path, capsys, change, message, command):
    import re

    path = chain_model(tmp_path, extra=change)
    argv = [command, "--spec", "F[0,3] G[0,0] (x >= 2)", "--model", path]
    if command == "export":
        argv += ["--format", "drn", "--out", str(tmp_path / "x.drn")]
    status, out, err = run(argv, capsys)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert re.search(message, err), err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["solve", "--spec", CASE_1, "--grid", "6x6", "--init", "3,1"], "edge"),
        (["solve", "--spec", CASE_1, "--grid", "6x6", "--init", "99"], "out of range"),
        (["solve", "--spec", CASE_1, "--grid", "6x6", "--init", "a,b"], "two numbers"),
        (["solve", "--spec", CASE_1, "--grid", "6y6", "--init", "1"], "NXxNY"),
        # any bounded formula solves, by value iteration and by the LP (on the unrolled
        # automaton product); Theorem 1 stays posed on the fragment
        (["bound", "--spec", "F[0,6] (x > 4)", "--grid", "6x6", "--init", "1", "--beta", "5"],
         "layer phi"),
        (["solve", "--spec", "F[0,6] G[0,1] z > 4", "--grid", "6x6", "--init", "1"], "'z'"),
        (["solve", "--spec", CASE_1, "--grid", "6x6"], "no initial state"),
        (["solve", "--spec", CASE_1, "--grid", "6x6", "--model", "m.json"], "not allowed"),
        (["solve", "--spec", CASE_1, "--model", "/nonexistent.json", "--init", "0"], "cannot"),
        (["export", "--spec", CASE_1, "--grid", "6x6", "--init", "1", "--format", "drn",
          "--out", "/nonexistent/dir/x.drn"], "folder /nonexistent/dir does not exist"),
        (["export", "--spec", CASE_1, "--grid", "6x6", "--init", "1", "--format", "xml",
          "--out", "x"], "invalid choice"),
    ],
)
def test_model_command_usage_errors(capsys, argv, message):
    status, out, err = run(argv, capsys)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and message in err, err


def test_sweep_writes_a_journal_and_resumes(tmp_path, capsys):
    out = tmp_path / "sweep"
    argv = ["sweep", "--figure-2b", "--runs", "2", "--episodes", "200", "--executor", "serial",
            "--out", str(out), "--no-progress", "--json"]
    status, stdout, err = run(argv, capsys)
    assert status == 0, err
    assert json.loads(stdout)["runs"] == 4  # 2 seeds x {F-MDP, tau-MDP}
    journal = (tmp_path / "sweep.jsonl").read_text().splitlines()
    assert len(journal) == 4
    status, stdout, err = run(argv, capsys)  # everything finished: nothing is redone
    assert status == 0, err
    assert (tmp_path / "sweep.jsonl").read_text().splitlines() == journal


def test_sweep_usage_errors(capsys):
    status, out, err = run(["sweep", "--figure-2b", "--runs", "0"], capsys)
    assert status == 2 and err.count("\n") == 1
    status, out, err = run(["sweep"], capsys)
    assert status == 2 and "one of the arguments" in err


# ---------------------------------------------------------------------------------------------
# --memory-budget reaches every product, --reward reaches Q-learning


@pytest.mark.parametrize(
    "command, extra",
    [
        ("solve", []),
        ("solve", ["--method", "lp"]),
        ("solve", ["--min"]),
        ("learn", ["--episodes", "5", "--beta", "1", "--seed", "0"]),
        ("learn", ["--episodes", "5", "--beta", "1", "--seed", "0", "--on", "tau"]),
        ("bound", ["--beta", "5"]),
        ("export", ["--format", "drn", "--out", "{tmp}/x.drn"]),
    ],
)
@pytest.mark.parametrize("budget, shown", [("1KiB", "1.0 KiB"), ("1500", "1.5 KiB"),
                                           ("1kB", "1000 B")])
def test_the_memory_budget_reaches_the_product(tmp_path, capsys, command, extra, budget, shown):
    argv = [command, "--spec", CASE_1, "--grid", "6x6", "--init", "1", "--memory-budget", budget]
    status, out, err = run(argv + [a.format(tmp=tmp_path) for a in extra], capsys)
    assert status == 2 and out == "" and err.count("\n") == 1
    assert f"over the memory budget of {shown} (raise it with --memory-budget)" in err, err
    assert not (tmp_path / "x.drn").exists()


@pytest.mark.parametrize(
    "text, expected",
    [("4GiB", 4 * 2**30), ("500MB", 500 * 10**6), ("1.5 GiB", 3 * 2**29), ("4e9", 4 * 10**9),
     ("123", 123), ("2tib", 2 * 2**40), ("7 B", 7)],
)
def test_byte_counts_with_units(capsys, text, expected):
    from stlverify.errors import format_bytes

    # a budget one byte short of what case study 1's product needs would be refused; here the
    # value itself is shown back in the refusal of a tiny product under that budget
    status, _, err = run(["solve", "--spec", CASE_2.format(h=5), "--grid", "6x6", "--init", "1",
                          "--memory-budget", text, "--max-input-size", text], capsys)
    if status == 2:
        assert f"memory budget of {format_bytes(expected)}" in err, err
    else:
        assert status == 0 and expected >= 10**5


@pytest.mark.parametrize("text", ["0", "-1GiB", "4 GB GB", "4XB", "GiB", "", "1e400", "nan"])
def test_bad_byte_counts_are_refused_by_the_parser(capsys, text):
    status, _, err = run(["solve", "--spec", CASE_1, "--grid", "6x6", "--init", "1",
                          "--memory-budget", text], capsys)
    assert status == 2 and err.count("\n") == 1
    assert "argument --memory-budget: expected a number of bytes" in err, err


def test_reward_count_is_what_q_learning_learns_with(capsys):
    from stlverify.learn import Constant, Exponential, q_learning
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.product import FlagMDP
    from stlverify.solve.backward import satisfaction_probability

    argv = ["learn", "--spec", CASE_1, "--grid", "6x6", "--init", "1", "--episodes", "300",
            "--beta", "2", "--seed", "4", "--json"]
    results = {}
    for reward in ("paper", "count"):
        status, out, err = run(argv + ["--reward", reward], capsys)
        assert status == 0, err
        results[reward] = json.loads(out)
        assert results[reward]["reward"] == reward
        world = GridWorld(6, 6)
        learned = q_learning(FlagMDP(world, CASE_1), 300, 2.0, 0.9999, Exponential(0.95),
                             Constant(0.1), 4, initial=1, reward=reward)
        assert results[reward]["pr_exact"] == satisfaction_probability(
            world, CASE_1, learned.policy, 1
        )


def test_the_minimum_by_the_lp_equals_backward_induction(capsys):
    # the LP is a second solver of the minimum (it was refused before the Problem object)
    values = {}
    for method in ("backward", "lp"):  # from inside the goal: leaving it is not certain
        status, out, err = run(["solve", "--spec", CASE_1, "--grid", "6x6", "--init",
                                "4.5,4.5", "--min", "--method", method, "--json"], capsys)
        assert status == 0, err
        values[method] = json.loads(out)["probability"]
    assert 0 < values["backward"] < 1
    assert values["lp"] == pytest.approx(values["backward"], abs=1e-9)


def test_a_model_file_with_disabled_actions_solves(tmp_path, capsys):
    # state 0 offers only 'go' (1/2 to state 1), state 2 only 'wait': F[0,3] x >= 1 is
    # reached unless three tosses all fail, Pmax = Pmin = 1 - 1/8, by hand; a minimiser
    # allowed to 'wait' in state 0 would get 0
    transitions = [[0, 0, 0, 0.5], [0, 0, 1, 0.5], [1, 0, 2, 1.0], [1, 1, 1, 1.0],
                   [2, "wait", 2, 1.0]]
    path = tmp_path / "masked.json"
    path.write_text(json.dumps({"variables": ["x"], "states": [[0], [1], [2]],
                                "actions": ["go", "wait"], "transitions": transitions,
                                "initial": 0}))
    spec = "F[0,3] G[0,0] (x >= 1)"
    for extra in ([], ["--method", "lp"], ["--method", "lp", "--min"]):
        status, out, err = run(["solve", "--spec", spec, "--model", str(path), "--json",
                                *extra], capsys)
        assert status == 0, err
        assert json.loads(out)["probability"] == pytest.approx(0.875, abs=1e-9), extra
    from stlverify.mdp.io import load_model
    from stlverify.solve.backward import min_satisfaction

    mdp = load_model(path)
    assert mdp.enabled.tolist() == [[True, False], [True, True], [False, True]]
    assert min_satisfaction(mdp, spec, every_state=True).probability == pytest.approx(0.875)
