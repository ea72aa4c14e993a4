"""Tests of stlverify reproduce and stlverify learn, end to end through the command line.

Every number checked here is computed a second way, in this file or in tests/conftest.py:

- Pmax by a dense backward induction on MDP × the paper's flags (``dense_numbers``), with the
  regions' labels judged by STL semantics state by state;
- the F-MDP's and τ-MDP's sizes from the formula's intervals, and the τ-MDP's histories by
  counting walks on the grid's adjacency, built here from the cells' geometry;
- the roll-out interval by Wilson's formula written out, and the learned policy's exact value
  against it and against a Hoeffding bound at 1 − 10⁻⁶;
- the learning-rate finding by learning again with both schedules and judging the policies by
  the dense induction's optimum;
- the paper's reported values from the paper's text (§5).

``stlverify reproduce --quick`` runs twice, in two processes (a child and the test's own), and
the two ``results.json`` must agree in everything but the timings.
"""

import contextlib
import io
import json
import math
import subprocess
import sys
from statistics import NormalDist

import numpy as np
import pytest
from conftest import Spec, dense_numbers

from stlverify.cli import main
from stlverify.experiments.case_studies import CASE_STUDIES
from stlverify.learn import Constant, Exponential, Linear, q_learning
from stlverify.mdp.gridworld import GridWorld
from stlverify.product import FlagMDP
from stlverify.solve import satisfaction_probability

A_REGION = "(x>1 & x<2 & y>3 & y<4)"
B_REGION = "(x>2 & x<3 & y>2 & y<3)"
CASE_2_H2 = f"G[0,12] (F[0,2] {A_REGION} & F[0,2] {B_REGION})"
# The paper's §5, as printed: case study 1, then case study 2 with h = 2, 4, 5.
PAPER_VALUES = [0.996, 0.6794, 0.8237, 0.8432]
# The fields of results.json that are wall-clock measurements, named explicitly: everything
# else must be the same in two runs.
TIMING_FIELDS = {"seconds", "fmdp_train_seconds", "tau_train_seconds"}
# Hang guard for the child `stlverify reproduce --quick` (about 15 s): only so CI cannot block.
HANG_GUARD = 900
ACTIONS = 9  # the grid world's moves: eight directions and staying


def run(argv, capsys):
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


# ---------------------------------------------------------------------------------------------
# References


def king_adjacency(side=6):
    """Cells of a side × side grid joined to their 8 neighbours and themselves, from geometry."""
    S = side * side
    adjacency = np.zeros((S, S), dtype=bool)
    for s in range(S):
        row, col = divmod(s, side)
        for d_row in (-1, 0, 1):
            for d_col in (-1, 0, 1):
                if 0 <= row + d_row < side and 0 <= col + d_col < side:
                    adjacency[s, (row + d_row) * side + col + d_col] = True
    return adjacency


def walks_by_length(adjacency, most):
    """``[number of walks of n states for n = 1 … most]``: ends of walks counted step by step."""
    ends = [1] * len(adjacency)  # one walk of a single state ending in each state
    counts = [sum(ends)]
    successors = [np.flatnonzero(row).tolist() for row in adjacency]
    for _ in range(most - 1):
        following = [0] * len(adjacency)
        for s, count in enumerate(ends):
            for v in successors[s]:
                following[v] += count
        ends = following
        counts.append(sum(ends))
    return counts


def grid_pmax(world, spec, initial):
    """Problem 1's optimum by the dense induction of tests/conftest.py."""
    spec = Spec(spec)
    valuations = {name: np.asarray(column, float) for name, column in world.valuations.items()}
    return dense_numbers(world.to_dense(), spec.truth(valuations), spec, initial)[0]


def wilson(successes, n, confidence=0.95):
    """Wilson's score interval for a binomial proportion, written out."""
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


def hoeffding(n, delta=1e-6):
    """``ε`` with ``Pr[|p̂ − p| > ε] ≤ δ`` for the mean of n independent 0/1 outcomes."""
    return math.sqrt(math.log(2 / delta) / (2 * n))


def without_timings(value):
    if isinstance(value, dict):
        return {key: without_timings(item) for key, item in value.items()
                if key not in TIMING_FIELDS}
    if isinstance(value, list):
        return [without_timings(item) for item in value]
    return value


def keys_of(value):
    if isinstance(value, dict):
        return set(value) | {key for item in value.values() for key in keys_of(item)}
    if isinstance(value, list):
        return {key for item in value for key in keys_of(item)}
    return set()


# ---------------------------------------------------------------------------------------------
# stlverify reproduce --quick, twice, in two processes


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """Both runs' folders and printed reports: one in a child process, one in this process
    (so two processes, with their own hash seeds), each writing ``out/`` relative to its own
    working folder. The child starts first, so the two run side by side."""
    folders = [tmp_path_factory.mktemp(f"reproduce_{i}") for i in (1, 2)]
    arguments = ["reproduce", "--quick", "--json", "--out", "out"]
    child = subprocess.Popen([sys.executable, "-m", "stlverify.cli", *arguments],
                             cwd=folders[0], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        printed = io.StringIO()
        with contextlib.chdir(folders[1]), contextlib.redirect_stdout(printed):
            assert main(arguments) == 0
        out, err = child.communicate(timeout=HANG_GUARD)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 0, err
    return folders, [json.loads(out), json.loads(printed.getvalue())]


@pytest.fixture(scope="module")
def quick_report(two_runs):
    folders, _ = two_runs
    return folders[0] / "out"


@pytest.fixture(scope="module")
def rows(quick_report):
    return json.loads((quick_report / "results.json").read_text())["case_studies"]


def test_reproduce_is_deterministic_across_processes(two_runs):
    folders, printed = two_runs
    first, second = (json.loads((folder / "out" / "results.json").read_text())
                     for folder in folders)
    assert TIMING_FIELDS == {key for key in keys_of(first) if key.endswith("seconds")}
    assert without_timings(first) == without_timings(second)
    # what --json printed is the same report
    assert without_timings(printed[0]) == without_timings(printed[1]) == without_timings(first)


def test_reproduce_quick_reports_every_case_study(rows):
    assert [row["name"] for row in rows] == [study.name for study in CASE_STUDIES]
    for row in rows:
        for key in ("name", "spec", "initial", "pmax", "pr_learned_exact",
                    "pr_learned_rollout", "paper_value", "fmdp_states", "tau_mdp_states"):
            assert key in row
    # the paper's case studies: the specifications and the start cell (1.5, 1.5) = row 1, col 1
    assert rows[0]["spec"] == "F[0,6] G[0,1] (x>4 & y>4)"
    assert [row["spec"] for row in rows[1:]] == [
        f"G[0,12] (F[0,{h}] {A_REGION} & F[0,{h}] {B_REGION})" for h in (2, 4, 5)
    ]
    assert [row["initial"] for row in rows] == [1 * 6 + 1] * 4
    assert [row["paper_value"] for row in rows] == PAPER_VALUES


def test_reproduce_pmax_equals_a_dense_induction(rows):
    world = GridWorld(6, 6)
    for row in rows:
        assert row["pmax"] == pytest.approx(grid_pmax(world, row["spec"], row["initial"]),
                                            abs=1e-12)


def test_reproduce_sizes_are_counted_from_the_formula_and_the_grid(rows):
    world = GridWorld(6, 6)
    adjacency = king_adjacency()
    # the grid world's moves reach exactly the king-move neighbours (and the cell itself)
    np.testing.assert_array_equal(world.to_dense().max(axis=0) > 0, adjacency)
    walks = walks_by_length(adjacency, 6)
    assert walks[:2] == [36, 4 * 4 + 16 * 6 + 16 * 9]  # corner, edge and inner cells' moves
    for row in rows:
        spec = Spec(row["spec"])
        tau = spec.H + 1
        flags = math.prod(spec.flag_sizes)
        assert row["tau"] == tau
        assert row["fmdp_states"] == 36 * flags
        assert row["fmdp_q_entries"] == 36 * flags * ACTIONS
        assert row["tau_mdp_states"] == walks[tau - 1]
        assert row["tau_mdp_states_with_prefixes"] == sum(walks[:tau])
        assert row["tau_q_entries"] == sum(walks[:tau]) * ACTIONS
    assert [row["tau"] for row in rows] == [2, 3, 5, 6]


def test_reproduce_rollouts_contain_the_exact_value(rows):
    checked = []
    for row in rows:
        for prefix in ("", "tuned_"):
            exact = row[f"{prefix}pr_learned_exact"]
            estimate = row[f"{prefix}pr_learned_rollout"]
            low, high = row[f"{prefix}rollout_interval"]
            n = row["rollouts"]
            successes = round(estimate * n)
            assert successes == pytest.approx(estimate * n, abs=1e-9)
            assert (low, high) == pytest.approx(wilson(successes, n), abs=1e-12)
            # A 95% interval misses 1 time in 20 over seeds; reproduce's seeds are fixed, so
            # this is one draw, the same every run (see the determinism test) ...
            assert low <= exact <= high
            # ... and, for any seed, 500 roll-outs are within ε of the exact value but with
            # probability 1e-6
            assert abs(estimate - exact) <= hoeffding(n)
            checked.append(exact)
    # not vacuous: some policies are neither sure to fail nor sure to succeed
    assert sum(0.05 < value < 0.95 for value in checked) >= 2


def test_reproduce_learned_policies_are_at_most_the_optimum(rows):
    for row in rows:
        for key in ("pr_learned_exact", "tuned_pr_learned_exact", "tau_pr_learned_exact"):
            assert -1e-12 <= row[key] <= row["pmax"] + 1e-12


def test_reproduce_writes_table_and_figures(quick_report, rows):
    names = {path.name for path in quick_report.iterdir()}
    assert "results.md" in names and "results.json" in names
    assert {"fig2b_histogram.png", "fig2b_histogram.svg", "case_study_1.png"} <= names
    assert (quick_report / "fig2b_histogram.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (quick_report / "results.md").read_text()
    lines = table.splitlines()
    for row in rows:  # one line per case study, with its exact Pmax
        (line,) = [line for line in lines if line.startswith(f"| {row['name']} |")]
        assert f"| {row['pmax']:.4f} |" in line


def test_reproduce_refuses_a_file_as_out(tmp_path, capsys):
    path = tmp_path / "file"
    path.write_text("x")
    status, out, err = run(["reproduce", "--quick", "--out", str(path)], capsys)
    assert status == 2 and out == "" and err.count("\n") == 1 and "not a folder" in err


# ---------------------------------------------------------------------------------------------
# The learning-rate finding


def test_reproduce_states_the_schedules_it_learns_with(quick_report):
    parameters = json.loads((quick_report / "results.json").read_text())["parameters"]
    # the paper's (§5, and ε, which it does not print) and the tuned schedule beside it
    assert {key: parameters[key] for key in ("beta", "gamma", "learning_rate", "epsilon")} == {
        "beta": 50, "gamma": 0.9999, "learning_rate": "0.95^k", "epsilon": 0.1,
    }
    assert parameters["tuned_learning_rate"] == 0.1
    assert parameters["tuned_epsilon"] == "linear 1.0 -> 0.05"


def test_reproduce_the_papers_learning_rate_learns_nothing_on_case_study_2(rows):
    # α_k = 0.95^k per episode is below 1e-4 after 200 episodes: the greedy policy is
    # (almost) the first one, which never satisfies Φ2, though Pmax is 0.8 to 0.9998
    for row in rows[1:]:
        assert row["pmax"] > 0.8
        assert row["pr_learned_exact"] <= 1e-4
        assert row["pr_learned_rollout"] == 0.0


def test_reproduce_curves_end_where_learning_again_ends(quick_report):
    # the curves' final values, learned again without checkpoints and judged by backward
    # induction; Pmax by the dense induction; the table's rows one per h and schedule
    report = json.loads((quick_report / "results.json").read_text())
    curves = report["curves"]
    assert [(row["h"], row["schedule"]) for row in curves] == [
        (h, schedule) for h in (2, 4, 5) for schedule in ("paper", "constant")]
    assert "learning_curves.png" in {path.name for path in quick_report.iterdir()}
    world, start = GridWorld(6, 6), 7
    schedules = {"paper": (Exponential(0.95), Constant(0.1)),
                 "constant": (Constant(0.1), Linear(1.0, 0.05))}
    for row in curves:
        spec = f"G[0,12] (F[0,{row['h']}] {A_REGION} & F[0,{row['h']}] {B_REGION})"
        assert row["pmax"] == pytest.approx(grid_pmax(world, spec, start), abs=1e-12)
        rate, epsilon = schedules[row["schedule"]]
        finals = []
        for seed in range(20_000, 20_000 + row["seeds"]):  # reproduce's seeds, from --seed 0
            learned = q_learning(FlagMDP(world, spec), row["episodes"], 50, 0.9999, rate,
                                 epsilon, seed=seed, initial=start, progress=False)
            finals.append(satisfaction_probability(world, spec, learned.policy, start))
        assert row["final_median"] == pytest.approx(float(np.median(finals)), abs=1e-12)
        assert row["reached"] == sum(row["pmax"] - value <= 0.05 for value in finals)
        assert len(row["episodes_to"]) == row["seeds"]
    table = (quick_report / "results.md").read_text()
    assert table.count("| F-MDP |") == len(curves)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learning_rate_finding_by_learning_again(seed):
    # The finding, independently of reproduce's own runs: the paper's parameters with the
    # paper's 10 000 episodes learn a policy that never satisfies case study 2; the tuned
    # schedule (α = 0.1, ε from 1 to 0.05) reaches the optimum within 0.02 on h = 2.
    world = GridWorld(6, 6)
    start = 1 * 6 + 1
    episodes, beta, gamma = 10_000, 50, 0.9999
    for h in (2, 4, 5):
        spec = f"G[0,12] (F[0,{h}] {A_REGION} & F[0,{h}] {B_REGION})"
        paper = q_learning(FlagMDP(world, spec), episodes, beta, gamma, Exponential(0.95),
                           Constant(0.1), seed=seed, initial=start, progress=False)
        assert satisfaction_probability(world, spec, paper.policy, start) <= 1e-4
    pmax = grid_pmax(world, CASE_2_H2, start)
    tuned = q_learning(FlagMDP(world, CASE_2_H2), episodes, beta, gamma, Constant(0.1),
                       Linear(1.0, 0.05), seed=seed, initial=start, progress=False)
    assert satisfaction_probability(world, CASE_2_H2, tuned.policy, start) >= pmax - 0.02


# ---------------------------------------------------------------------------------------------
# stlverify learn --json


@pytest.fixture(scope="module")
def case_2_h2_pmax():
    return grid_pmax(GridWorld(6, 6), CASE_2_H2, 7)


@pytest.mark.parametrize("on", ["fmdp", "tau"])
def test_learn_json(capsys, on, case_2_h2_pmax):
    status, out, err = run(["learn", "--spec", CASE_2_H2, "--grid", "6x6", "--init", "1.5,1.5",
                            "--episodes", "3000", "--beta", "50", "--seed", "3", "--on", on,
                            "--learning-rate", "0.1", "--json"], capsys)
    assert status == 0, err
    result = json.loads(out)
    for key in ("pr_exact", "pr_rollout", "rollout_interval", "pmax", "train_seconds",
                "updates", "q_entries"):
        assert key in result
    assert result["pmax"] == pytest.approx(case_2_h2_pmax, abs=1e-12)
    assert -1e-12 <= result["pr_exact"] <= result["pmax"] + 1e-12
    n = result["rollouts"]
    assert abs(result["pr_rollout"] - result["pr_exact"]) <= hoeffding(n)
    assert result["updates"] == 3000 * (14 + 1)  # T = 12 + 2, one update per step t = 0..T
    spec = Spec(CASE_2_H2)
    if on == "fmdp":
        assert result["q_entries"] == 36 * math.prod(spec.flag_sizes) * ACTIONS
    else:
        histories = sum(walks_by_length(king_adjacency(), spec.H + 1))
        assert result["q_entries"] == histories * ACTIONS


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--episodes", "0"], "--episodes"),
        (["--episodes", "10", "--rollouts", "0"], "--rollouts"),
        (["--episodes", "10", "--beta", "-1"], "beta"),
        (["--episodes", "10", "--gamma", "2"], "gamma"),
    ],
)
def test_learn_bad_arguments_exit_2(capsys, argv, message):
    base = ["learn", "--spec", CASE_2_H2, "--grid", "6x6", "--init", "1.5,1.5", "--seed", "1"]
    if "--beta" not in argv:
        base += ["--beta", "50"]
    status, out, err = run(base + argv, capsys)
    assert status == 2 and out == "" and err.count("\n") == 1, err
    assert message in err, err
