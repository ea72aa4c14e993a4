"""`stlverify certify` and `stlverify test`: keys, numbers against other solvers, bad input."""

import json

import pytest

from stlverify.cli import main
from stlverify.mdp.gridworld import GridWorld
from stlverify.solve.lp import max_satisfaction_lp

CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
PATROL = "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))"


def run(argv, capsys):
    status = main(argv)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def refused(argv, capsys):
    status, out, err = run(argv, capsys)
    assert status == 2 and out == "", (status, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.fixture(scope="module")
def patrol_pmax():
    world = GridWorld(6, 6)
    # the LP, a second solver: the CLI's exact numbers come from backward induction
    return max_satisfaction_lp(world, PATROL, world.cell_of(1.5, 1.5)).probability


def test_certify_brackets_the_exact_optimum(capsys, patrol_pmax):
    status, out, _ = run(["certify", "--spec", PATROL, "--grid", "6x6", "--init", "1.5,1.5",
                          "--samples", "20000", "--delta", "0.05", "--seed", "4", "--json"],
                         capsys)
    assert status == 0
    result = json.loads(out)
    for key in ("lower", "upper", "policy_lower", "gap", "samples", "delta", "pmax_exact",
                "policy_exact"):
        assert isinstance(result[key], int | float), key
    assert result["samples"] == 20000 and result["delta"] == 0.05
    assert result["samples_total"] == 20000 * 36 * 9
    assert result["pmax_exact"] == pytest.approx(patrol_pmax, abs=1e-9)
    # the exact optimum lies inside the certified interval; the robust policy is no better
    # than the optimum and no worse than its certificate
    assert result["lower"] <= patrol_pmax <= result["upper"]
    assert result["policy_lower"] <= result["policy_exact"] <= patrol_pmax + 1e-9
    assert result["gap"] == pytest.approx(result["upper"] - result["policy_lower"])
    assert 0 < result["upper"] - result["lower"] < 0.2  # informative at 20 000 samples


def test_certify_narrows_as_samples_grow(capsys):
    widths = []
    for samples in ("500", "50000"):
        status, out, _ = run(["certify", "--spec", PATROL, "--grid", "6x6", "--init",
                              "1.5,1.5", "--samples", samples, "--delta", "0.05", "--seed",
                              "1", "--json"], capsys)
        assert status == 0
        result = json.loads(out)
        widths.append(result["upper"] - result["lower"])
    assert widths[1] < widths[0] / 3  # Clopper-Pearson widths shrink like 1/sqrt(n)


def test_sequential_test_decides_planted_cases(capsys):
    # case study 1's optimum satisfies with 0.9999 (the LP says so): far above 0.9, so the
    # test must accept; the patrol optimum's 0.8003 is far below 0.95 - 0.05, so it rejects
    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    assert max_satisfaction_lp(world, CASE_1, start).probability > 0.999
    status, out, _ = run(["test", "--spec", CASE_1, "--grid", "6x6", "--init", "1.5,1.5",
                          "--threshold", "0.9", "--seed", "2", "--json"], capsys)
    assert status == 0
    result = json.loads(out)
    assert result["decision"] == "accept"
    assert 0 < result["samples"] and 0 <= result["successes"] <= result["samples"]
    status, out, _ = run(["test", "--spec", PATROL, "--grid", "6x6", "--init", "1.5,1.5",
                          "--threshold", "0.95", "--seed", "2", "--json"], capsys)
    assert status == 0 and json.loads(out)["decision"] == "reject"


@pytest.mark.parametrize("extra, message", [
    (["--delta", "0"], "--delta: expected a number in (0, 1), got 0.0"),
    (["--delta", "1"], "--delta: expected a number in (0, 1), got 1.0"),
    (["--delta", "-0.5"], "--delta: expected a number in (0, 1)"),
    (["--delta", "nan"], "--delta: expected a number in (0, 1)"),
])
def test_certify_refuses_a_bad_delta(extra, message, capsys):
    line = refused(["certify", "--spec", CASE_1, "--grid", "6x6", "--samples", "10",
                    "--seed", "0", *extra], capsys)
    assert message in line


@pytest.mark.parametrize("samples, message", [
    ("0", "--samples: expected a positive integer, got 0"),
    ("1.5", "invalid int value: '1.5'"),
    ("many", "invalid int value: 'many'"),
])
def test_certify_refuses_bad_sample_counts(samples, message, capsys):
    line = refused(["certify", "--spec", CASE_1, "--grid", "6x6", "--samples", samples,
                    "--delta", "0.1", "--seed", "0"], capsys)
    assert message in line


@pytest.mark.parametrize("extra, message", [
    (["--threshold", "1.5"], "--threshold: expected a number in [0, 1], got 1.5"),
    (["--threshold", "-0.1"], "--threshold: expected a number in [0, 1]"),
    (["--threshold", "0.9", "--alpha", "0"], "--alpha: expected a number in (0, 1)"),
    (["--threshold", "0.9", "--beta", "1"], "--beta: expected a number in (0, 1)"),
    (["--threshold", "0.01", "--epsilon", "0.05"], "--epsilon: expected at most --threshold"),
])
def test_sequential_test_refuses_bad_parameters(extra, message, capsys):
    line = refused(["test", "--spec", CASE_1, "--grid", "6x6", "--seed", "0", *extra], capsys)
    assert message in line
