"""``stlverify test`` on the compiled monitor: the SPRT on the optimum or on a policy learned
for any bounded formula (``--learn N``, ``--on automaton``).

The exact value printed is checked against the sum over trajectories of the same policy,
learned again here, judged by STL semantics; the roll-outs against it by a binomial bound;
the decisions against thresholds far on either side of it.
"""

from __future__ import annotations

import json

import pytest
from conftest import brute_force_optimum, value_over_trajectories
from scipy import stats

from stlverify.cli import main
from stlverify.learn import Constant, Linear
from stlverify.mdp.io import load_model
from stlverify.problem import Problem

#: Outside the paper's fragment (a conjunction at the top).
SPEC = "!F[0,2] x < -0.5 & F[0,3] x > 1"


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    """A start 0, a goal 1 reached by action 0 w.p. 0.7, a trap 2 w.p. 0.3; action 1 reaches
    the goal w.p. 0.4 and stays otherwise: the optimum waits on action 1 (0.4 + 0.6·0.4 + …)."""
    path = tmp_path_factory.mktemp("model") / "three.json"
    path.write_text(json.dumps({
        "variables": ["x"], "states": [[0.0], [2.0], [-1.0]], "actions": ["a", "b"],
        "transitions": [[0, 0, 1, 0.7], [0, 0, 2, 0.3], [0, 1, 0, 0.6], [0, 1, 1, 0.4],
                        [1, 0, 1, 1.0], [1, 1, 1, 1.0], [2, 0, 2, 1.0], [2, 1, 2, 1.0]],
        "initial": 0,
    }))
    return path


def run_test(model_file, capsys, *extra):
    status = main(["test", "--model", str(model_file), "--init", "0", "--spec", SPEC,
                   "--json", *extra])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    return json.loads(captured.out)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_learned_policys_exact_value_is_its_trajectory_sum(model_file, capsys, seed):
    episodes = 30
    result = run_test(model_file, capsys, "--threshold", "0.5", "--seed", str(seed),
                      "--learn", str(episodes))
    assert (result["policy"], result["on"]) == ("learned", "automaton")
    problem = Problem(load_model(model_file), SPEC, 0)
    learned = problem.q_learning(episodes, on="automaton", learning_rate=Constant(0.1),
                                 epsilon=Linear(1.0, 0.05), seed=seed)
    expected = value_over_trajectories(problem, learned.policy, "automaton")
    assert result["policy_exact"] == pytest.approx(expected, abs=1e-12)
    # the roll-outs are of that policy: their count is a binomial draw of its value
    n, k = result["samples"], result["successes"]
    assert stats.binom.cdf(k, n, expected) > 1e-6 and stats.binom.sf(k - 1, n, expected) > 1e-6


def test_the_optimum_for_any_formula(model_file, capsys):
    pmax = brute_force_optimum(load_model(model_file), SPEC, 0)
    assert 0.5 < pmax < 0.99  # neither trivial nor certain
    accepted = run_test(model_file, capsys, "--threshold", f"{pmax - 0.2:.3f}", "--seed", "3")
    assert accepted["policy"] == "optimal" and accepted["decision"] == "accept"
    assert accepted["policy_exact"] == pytest.approx(pmax, abs=1e-12)
    rejected = run_test(model_file, capsys, "--threshold", f"{min(pmax + 0.2, 1):.3f}",
                        "--epsilon", "0.1", "--seed", "3")
    assert rejected["decision"] == "reject"


def test_learned_decisions_follow_the_exact_value(model_file, capsys):
    low = run_test(model_file, capsys, "--threshold", "0.1", "--seed", "4", "--learn", "200")
    high = run_test(model_file, capsys, "--threshold", "1.0", "--epsilon", "0.01", "--seed",
                    "4", "--learn", "200")
    exact = low["policy_exact"]
    assert exact == high["policy_exact"] and 0.3 < exact < 0.99
    assert low["decision"] == "accept" and high["decision"] == "reject"


def test_inside_the_fragment_the_automaton_is_asked_for(model_file, capsys):
    spec = "F[0,3] G[0,0] x > 1"
    status = main(["test", "--model", str(model_file), "--init", "0", "--spec", spec,
                   "--threshold", "0.5", "--seed", "0", "--learn", "40", "--on", "automaton",
                   "--json"])
    assert status == 0
    result = json.loads(capsys.readouterr().out)
    problem = Problem(load_model(model_file), spec, 0)
    learned = problem.q_learning(40, on="automaton", learning_rate=Constant(0.1),
                                 epsilon=Linear(1.0, 0.05), seed=0)
    assert result["on"] == "automaton"
    assert result["policy_exact"] == pytest.approx(
        value_over_trajectories(problem, learned.policy, "automaton"), abs=1e-12)


@pytest.mark.parametrize(("extra", "message"), [
    (["--spec", SPEC, "--learn", "10", "--on", "fmdp"], "--on fmdp: the F-MDP is the paper's"),
    (["--spec", SPEC, "--on", "automaton"], "--on: it chooses what --learn learns on"),
])
def test_bad_combinations_are_one_line(model_file, capsys, extra, message):
    status = main(["test", "--model", str(model_file), "--init", "0", "--threshold", "0.5",
                   "--seed", "0", *extra])
    err = capsys.readouterr().err
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1, err
