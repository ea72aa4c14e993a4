"""`stlverify certify` and `stlverify test`: keys, numbers against other solvers, bad input."""

import json
from pathlib import Path

import pytest

from conftest import extra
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
    # and from below, with margins (measured: the robust policy is optimal, 0.8003, and its
    # certificate 0.6568 is 0.144 under its exact value): a policy or a certificate that
    # merely lies in the range fails
    assert result["policy_exact"] >= patrol_pmax - 0.02
    assert result["policy_lower"] >= result["policy_exact"] - 0.2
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


# -- support modes and the assumptions every certificate names --------------------------------

RARE_SPEC = "F[0,1] G[0,0] (x > 0.5)"


@pytest.fixture
def rare_model(tmp_path):
    """The issue's model: the goal with probability 0.999, a trap with 0.001."""
    path = tmp_path / "rare.json"
    path.write_text(json.dumps({
        "variables": ["x"], "states": [[0], [1], [0]], "actions": ["go"],
        "transitions": [[0, 0, 1, 0.999], [0, 0, 2, 0.001], [1, 0, 1, 1.0], [2, 0, 2, 1.0]],
        "initial": 0}))
    return str(path)


def certify_json(argv, capsys):
    status, out, err = run(["certify", *argv, "--json"], capsys)
    assert status == 0, err
    return json.loads(out)


def test_the_default_holds_on_a_rare_failure_and_observed_says_what_it_assumed(
        capsys, rare_model):
    from stlverify.mdp.io import load_model

    pmax = max_satisfaction_lp(load_model(rare_model), RARE_SPEC, 0).probability
    assert abs(pmax - 0.999) < 1e-12  # the LP: a second solver beside the CLI's
    wrong = {"all": 0, "observed": 0}
    for seed in range(20):
        for support in wrong:
            extra = [] if support == "all" else ["--support", support]
            result = certify_json(["--model", rare_model, "--spec", RARE_SPEC, "--samples",
                                   "200", "--delta", "0.05", "--seed", str(seed), *extra],
                                  capsys)
            wrong[support] += not result["lower"] <= pmax <= result["upper"]
            assert result["support"] == support
            named = "\n".join(result["assumptions"])
            if support == "all":
                assert "support all: no assumption" in named and "ASSUMED" not in named
            else:
                assert "ASSUMED that every true successor was observed" in named
    # the trap is unseen in 200 samples with probability 0.999^200 = 0.82: the observed
    # support then certifies lower = upper = 1, wrong; the default never is here
    assert wrong["all"] == 0 and wrong["observed"] >= 10
    status, out, _ = run(["certify", "--model", rare_model, "--spec", RARE_SPEC, "--samples",
                          "200", "--delta", "0.05", "--seed", "0", "--support", "observed"],
                         capsys)
    assert "rests on:" in out and "ASSUMED that every true successor was observed" in out


def test_declared_and_min_probability_name_their_assumption_and_split_delta(
        capsys, rare_model):
    base = ["--model", rare_model, "--spec", RARE_SPEC, "--delta", "0.05", "--seed", "3"]
    declared = certify_json([*base, "--samples", "2000", "--support", "declared"], capsys)
    full = certify_json([*base, "--samples", "2000"], capsys)
    assert any("support declared: ASSUMED" in line for line in declared["assumptions"])
    # the topology known: narrower than every state possible, and still around Pmax
    assert declared["upper"] - declared["lower"] < full["upper"] - full["lower"]
    assert declared["lower"] <= 0.999 <= declared["upper"]
    assumed = certify_json([*base, "--samples", "20000", "--min-probability", "0.001"],
                           capsys)
    assert assumed["min_probability"] == 0.001
    # three pairs, at most min(3 candidates, 1/P) true successors each, (1 - P)^n apiece
    assert assumed["delta_support"] == pytest.approx(9 * 0.999**20000, rel=1e-9)
    named = "\n".join(assumed["assumptions"])
    assert "probability >= 0.001" in named and "to missing a successor" in named
    # the seen trap's lower bound is raised to P: the upper bound is Pmax itself
    assert assumed["lower"] <= 0.999 and assumed["upper"] == pytest.approx(0.999, abs=1e-12)


@pytest.mark.parametrize("extra, message", [
    (["--samples", "200", "--min-probability", "0.001"],
     r"--min-probability 0.001: the chance of never seeing a successor .* expected about "
     r"\d+ samples per"),
    (["--samples", "200", "--min-probability", "0"], r"--min-probability: expected a number"),
    (["--samples", "200", "--min-probability", "1.5"], r"--min-probability: expected a number"),
    (["--samples", "20000", "--min-probability", "0.01", "--support", "observed"],
     r"--min-probability: expected --support all or declared"),
    (["--samples", "200", "--support", "guessed"], r"invalid choice: 'guessed'"),
])
def test_certify_refuses_an_assumption_it_cannot_use(extra, message, capsys, rare_model):
    import re

    line = refused(["certify", "--model", rare_model, "--spec", RARE_SPEC, "--delta", "0.05",
                    "--seed", "0", *extra], capsys)
    assert re.search(message, line), line


def test_policy_prism_and_jani_certificates_name_their_assumptions(capsys, tmp_path):
    extra("stormpy")
    models = Path(__file__).resolve().parent / "models"
    for model in (["--grid", "6x6", "--init", "1.5,1.5", "--spec", CASE_1],
                  ["--prism", str(models / "delivery.prism"), "--constants", "N=3,p=0.7",
                   "--spec", "F[0,8] G[0,0] goal > 0.5"],
                  ["--jani", str(models / "counter.jani"), "--constants", "K=3", "--spec",
                   "F[0,6] G[0,0] goal > 0.5"]):
        policy = tmp_path / "p.json"
        status, _, err = run(["export", *model, "--policy", str(policy)], capsys)
        assert status == 0, err
        for flags in ([], ["--policy", str(policy)], ["--support", "declared"]):
            result = certify_json([*model, "--samples", "500", "--delta", "0.1", "--seed",
                                   "0", *flags], capsys)
            support = "declared" if "--support" in flags else "all"
            assert result["assumptions"][1].startswith(f"support {support}")
            assert any(line.startswith("intervals: Clopper-Pearson") for line in
                       result["assumptions"])
            assert result["lower"] <= result["pmax_exact"] <= result["upper"]
            assert result["policy_lower"] <= result["policy_exact"] + 1e-12
