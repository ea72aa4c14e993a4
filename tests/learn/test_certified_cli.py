"""`stlverify learn --certified`: JSON keys, numbers against the library and the LP, bad input."""

import json

import pytest

from stlverify.certify import mdp_sampler
from stlverify.cli import main
from stlverify.learn.certified import certified_learning
from stlverify.mdp.gridworld import GridWorld
from stlverify.solve import satisfaction_probability
from stlverify.solve.lp import max_satisfaction_lp

SPEC = "F[0,3] G[0,0] (x > 2 & y > 2)"
BASE = ["learn", "--certified", "--grid", "3x3", "--init", "0.5,0.5", "--spec", SPEC,
        "--gap", "0.1", "--delta", "0.05", "--max-samples", "300000", "--seed", "2"]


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


def test_json_keys_and_numbers_against_the_library_and_the_lp(capsys):
    status, out, _ = run(BASE + ["--support", "declared", "--json"], capsys)
    assert status == 0
    result = json.loads(out)
    for key in ("lower", "upper", "certified", "samples", "episodes", "policy_exact",
                "pmax_exact", "assumptions"):
        assert key in result, key
    world = GridWorld(3, 3)
    start = world.cell_of(0.5, 0.5)
    # the same run in the library: the same bounds and cost; its policy's exact value
    again = certified_learning(mdp_sampler(world), SPEC, world, gap=0.1, delta=0.05,
                               max_samples=300_000, support="declared", initial=start, seed=2)
    assert (result["lower"], result["upper"], result["samples"], result["episodes"]) == (
        again.lower, again.upper, again.samples, again.episodes)
    assert result["policy_exact"] == satisfaction_probability(world, SPEC, again.policy, start)
    pmax = max_satisfaction_lp(world, SPEC, start).probability  # a second solver
    assert result["pmax_exact"] == pytest.approx(pmax, abs=1e-9)
    assert result["certified"] is True and result["upper"] - result["lower"] <= 0.1
    assert result["lower"] <= result["policy_exact"] <= pmax + 1e-9 <= result["upper"] + 2e-9
    assert result["assumptions"] == list(again.assumptions)
    assert any("support declared: ASSUMED" in line for line in result["assumptions"])


def test_default_support_assumes_nothing_and_the_text_report_names_it(capsys):
    status, out, _ = run(BASE, capsys)
    assert status == 0
    assert "certified learning of" in out and "rests on:" in out
    assert "support all: no assumption on unseen successors" in out
    assert "ASSUMED" not in out
    status, out, _ = run(BASE + ["--support", "declared", "--min-probability", "0.01"], capsys)
    assert status == 0 and "min-probability 0.01: ASSUMED" in out


@pytest.mark.parametrize("extra, pattern", [
    (["--episodes", "100"], "--episodes: the certified learner"),
    (["--beta", "50"], "--beta: the certified learner"),
    (["--curve", "out.csv"], "--curve: the certified learner"),
    (["--gap", "0"], "--gap"),
    (["--delta", "1"], "--delta"),
    (["--max-samples", "0"], "--max-samples"),
    (["--max-samples", "10"], "--max-samples: expected at least one sample per enabled"),
    (["--support", "observed", "--min-probability", "0.1"], "--min-probability"),
    (["--min-probability", "1.5"], "--min-probability"),
])
def test_bad_flags_are_one_line(extra, pattern, capsys):
    argv = list(BASE)
    for flag, value in zip(extra[::2], extra[1::2]):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    assert pattern in refused(argv, capsys)


def test_certified_flags_need_certified_and_q_learning_needs_episodes(capsys):
    plain = ["learn", "--grid", "3x3", "--init", "0.5,0.5", "--spec", SPEC, "--seed", "0"]
    assert "--gap: goes with --certified" in refused(plain + ["--episodes", "10", "--gap",
                                                              "0.1", "--beta", "5"], capsys)
    assert "--episodes" in refused(plain + ["--beta", "5"], capsys)
    missing = [flag for flag in BASE if flag not in ("--gap", "0.1")]
    assert "--gap: expected a value with --certified" in refused(missing, capsys)
