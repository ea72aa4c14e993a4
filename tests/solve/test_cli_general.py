"""`stlverify solve` and `export` on formulas outside the paper's fragment (issue: any bounded STL)."""

import json

import numpy as np
import pytest

from stlverify.cli import main
from stlverify.mdp.gridworld import GridWorld
from stlverify.stl.parse import parse
from histories import optimum_over_histories, satisfied  # tests/solve/histories.py

#: The formulas users write first, each outside the fragment.
GENERAL = [
    "F[0,6] (x>4 & y>4)",
    "G[0,10] (x > 1 -> F[0,3] y > 2)",
    "F[0,5] (x>1 U[0,2] y>2)",
    "!F[0,3] x>4",
    "G[0,5] F[0,2] G[0,1] x > 1",
    "G[0,4] (F[0,2] x>1 | !G[0,1] y>1)",
]


def solve(argv, capsys):
    status = main(["solve", *argv, "--json"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    return json.loads(captured.out)


@pytest.mark.parametrize("spec", GENERAL)
def test_each_formula_users_write_first_solves(spec, capsys):
    best = solve(["--spec", spec, "--grid", "6x6", "--init", "1.5,1.5"], capsys)
    worst = solve(["--spec", spec, "--grid", "6x6", "--init", "1.5,1.5", "--min"], capsys)
    assert best["monitor"] == "compiled" and best["monitor_states"] >= 2
    assert 0.0 <= worst["probability"] <= best["probability"] <= 1.0
    assert best["product_states"] == 36 * best["monitor_states"]


def test_plain_reachability_equals_its_fragment_spelling(capsys):
    plain = solve(["--spec", "F[0,6] (x>4 & y>4)", "--grid", "6x6", "--init", "1.5,1.5"],
                  capsys)
    fragment = solve(["--spec", "F[0,6] G[0,0] (x>4 & y>4)", "--grid", "6x6", "--init",
                      "1.5,1.5"], capsys)
    assert fragment["monitor"] == "exact"
    assert plain["probability"] == fragment["probability"]


@pytest.mark.parametrize("spec", ["!F[0,2] x > 2", "F[0,2] (x > 1 U[0,1] y > 1)",
                                  "G[0,2] (x > 1 -> F[0,1] y > 2)"])
def test_small_grid_values_equal_an_expectimax_over_histories(spec, capsys):
    # a 3 x 3 grid keeps the brute force (every history, judged by `satisfies`) small
    world = GridWorld(3, 3)
    formula = parse(spec)
    start = world.cell_of(0.5, 0.5)
    for flag, maximise in (([], True), (["--min"], False)):
        result = solve(["--spec", spec, "--grid", "3x3", "--init", "0.5,0.5", *flag], capsys)
        expected = optimum_over_histories(world, formula.horizon, satisfied(world, formula),
                                          start, max if maximise else min)
        assert result["probability"] == pytest.approx(expected, abs=1e-9)


def test_robustness_profile_at_zero_is_pmax_of_a_strict_formula(capsys):
    spec = "F[0,4] (x > 3 & y > 2)"
    result = solve(["--spec", spec, "--grid", "6x6", "--init", "1.5,1.5",
                    "--robustness-profile"], capsys)
    profile = result["robustness_profile"]
    breakpoints = np.array(profile["breakpoints"])
    at_least = np.array(profile["at_least"])
    assert np.all(np.diff(breakpoints) > 0) and np.all(np.diff(at_least) <= 1e-12)
    # ρ takes only breakpoint values, so Pr[ρ > 0] = Pr[ρ ≥ the first breakpoint above 0];
    # with strict atoms, ρ > 0 is Φ itself (docs/semantics.md, "Beyond the fragment")
    first_positive = int(np.argmax(breakpoints > 0))
    assert at_least[first_positive] == pytest.approx(result["probability"], abs=1e-12)


def test_an_oversized_compiled_monitor_is_refused(capsys):
    status = main(["solve", "--spec", "G[0,40] (F[0,20] x > 1 | G[0,20] y > 1 | F[0,9] x < 1)",
                   "--grid", "6x6", "--init", "1.5,1.5", "--memory-budget", "2MiB"])
    captured = capsys.readouterr()
    assert status == 2 and captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "memory budget" in lines[0] and "--memory-budget" in lines[0]
