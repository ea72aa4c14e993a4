"""Tests of stlverify.solve.lp: the linear programs against backward induction.

The references are backward induction (:mod:`stlverify.solve.backward`, itself tested against
brute force over histories) and, for the policies the programs return, exact evaluation: Problem
1's with :func:`satisfaction_probability`, Problem 3's with a forward pass over the explicit
F-MDP written out here.
"""

import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import Tally, is_strict, mixing_models, steered_formulas
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.errors import SizeError, StlVerifyError
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.product import FlagMDP
from stlverify.solve import lp
from stlverify.solve.backward import (
    max_expected_reward,
    max_satisfaction,
    min_satisfaction,
    satisfaction_probability,
)
from stlverify.solve.lp import (
    LinearProgramError,
    LinearProgramSizeError,
    max_expected_reward_lp,
    max_satisfaction_lp,
)
from stlverify.stl.fragment import decompose

AGREEMENT = 1e-7
PROPERTY = settings(max_examples=30, suppress_health_check=[HealthCheck.too_slow,
                                                      HealthCheck.filter_too_much])

WORLD = GridWorld(6, 6)
CASE_STUDY_1 = "F[0,6] G[0,1] (x>4 & y>4)"
A = "(x>1 & x<2 & y>3 & y<4)"
B = "(x>2 & x<3 & y>2 & y<3)"


def case_study_2(h):
    return f"G[0,12] (F[0,{h}] {A} & F[0,{h}] {B})"


def expected_count_of(mdp, formula, policy, initial):
    """``E^π[#satisfied windows]`` of a time-indexed flag policy, by a forward pass."""
    fmdp = FlagMDP(mdp, formula)
    parts = fmdp.decomposition
    matrices = [fmdp.transition_matrix(a) for a in range(mdp.n_actions)]
    sat = fmdp.sat.ravel().astype(float)
    distribution = np.zeros(fmdp.n_states)
    distribution[fmdp.initial_state(initial)] = 1.0
    count = 0.0
    for t in range(parts.T + 1):
        if t in parts.window_times:
            count += distribution @ sat
        if t < parts.T:
            table = policy.actions[t].ravel()
            distribution = sum(
                (distribution * (table == a)) @ matrices[a] for a in range(mdp.n_actions)
            )
    return float(count)


def check_against_backward(mdp, formula, initial):
    """Max, min and Problem 3 by LP equal backward induction; LP policies achieve their value."""
    best = max_satisfaction_lp(mdp, formula, initial)
    reference = max_satisfaction(mdp, formula, initial, method="backward")
    assert best.method == "lp"
    assert abs(best.probability - reference.probability) < AGREEMENT
    assert (best.product_states, best.monitor_states, best.horizon) == (
        reference.product_states,
        reference.monitor_states,
        reference.horizon,
    )
    assert best.policy.actions.shape == reference.policy.actions.shape
    achieved = satisfaction_probability(mdp, formula, best.policy, initial)
    assert abs(achieved - best.probability) < AGREEMENT

    worst = max_satisfaction_lp(mdp, formula, initial, maximise=False)
    assert not worst.maximise
    assert abs(worst.probability - min_satisfaction(mdp, formula, initial).probability) < AGREEMENT
    achieved = satisfaction_probability(mdp, formula, worst.policy, initial)
    assert abs(achieved - worst.probability) < AGREEMENT

    reward = max_expected_reward_lp(mdp, formula, beta=3.0, initial=initial)
    reward_reference = max_expected_reward(mdp, formula, beta=3.0, initial=initial)
    assert abs(reward.expected_count - reward_reference.expected_count) < AGREEMENT
    assert math.isclose(
        reward.expected_reward, reward_reference.expected_reward, rel_tol=1e-9, abs_tol=1e-6
    )
    assert reward.n_windows == reward_reference.n_windows
    assert reward.policy.memory == "flags" and reward.optimal_actions is None
    assert reward.policy.actions.shape == reward_reference.policy.actions.shape
    achieved = expected_count_of(mdp, formula, reward.policy, initial)
    assert abs(achieved - reward.expected_count) < AGREEMENT
    return best, reward


# ---------------------------------------------------------------------------------------------
# 1. The paper's case studies


def test_case_study_1():
    start = WORLD.cell_of(1.5, 1.5)
    best, reward = check_against_backward(WORLD, CASE_STUDY_1, start)
    S0, M0 = divmod(best.initial_product_state, best.monitor_states)
    assert best.values[S0, M0] == best.probability
    assert np.isnan(best.values).sum() == best.values.size - 1
    assert (best.initial, reward.initial) == (start, start)


@pytest.mark.parametrize("h", [2, 4, 5])
@pytest.mark.parametrize("point", [(0.5, 0.5), (1.5, 3.5)])
def test_case_study_2(h, point):
    check_against_backward(WORLD, case_study_2(h), WORLD.cell_of(*point))


def test_clarabel_agrees_with_highs():
    start = WORLD.cell_of(1.5, 1.5)
    by_highs = max_satisfaction_lp(WORLD, CASE_STUDY_1, start, solver="HIGHS")
    by_clarabel = max_satisfaction_lp(WORLD, CASE_STUDY_1, start, solver="clarabel")
    assert abs(by_highs.probability - by_clarabel.probability) < AGREEMENT
    achieved = satisfaction_probability(WORLD, CASE_STUDY_1, by_clarabel.policy, start)
    assert abs(achieved - by_clarabel.probability) < AGREEMENT


def test_falls_back_to_clarabel_when_highs_fails(monkeypatch):
    # HiGHS stopped before its first iteration reports a user limit, not an optimum
    stopped = {"simplex_iteration_limit": 0, "presolve": "off"}
    monkeypatch.setitem(lp.DEFAULT_SOLVER_OPTIONS, "HIGHS", stopped)
    start = WORLD.cell_of(1.5, 1.5)
    with pytest.raises(LinearProgramError):
        max_satisfaction_lp(WORLD, CASE_STUDY_1, start, solver="HIGHS")
    fallback = max_satisfaction_lp(WORLD, CASE_STUDY_1, start)
    assert abs(fallback.probability - max_satisfaction(WORLD, CASE_STUDY_1, start).probability) < (
        AGREEMENT
    )


# ---------------------------------------------------------------------------------------------
# 2. Random small models and formulas


def small_models():
    """(mdp, s0): 2-4 states, 2-3 actions, rows that mix, x and y in {0, 1, 2} (conftest)."""
    build = lambda model: (MDP.from_dense(model[0], model[1]), model[2])
    return mixing_models(n_states=(2, 4), n_actions=(2, 3)).map(build)


# Steering: a draw with Pmax and Pmin in {0, 1} is kept one time in three; the share of the
# others is asserted at the end of this file.
TALLY = Tally()


@pytest.mark.parametrize("outer, aligned", [("F", True), ("F", False), ("G", True), ("G", False)])
@PROPERTY
@given(data=st.data())
def test_random_models_agree_with_backward(outer, aligned, data):
    mdp, s0 = data.draw(small_models())
    formula = data.draw(
        steered_formulas(aligned=aligned, outer=outer, max_subformulas=2, max_bound=2)
    )
    assert decompose(formula).is_aligned == aligned
    check_against_backward(mdp, formula, s0)
    high = max_satisfaction(mdp, formula, s0).probability
    low = min_satisfaction(mdp, formula, s0).probability
    TALLY.steer("random models", is_strict(high) or is_strict(low),
                data.draw(st.integers(0, 2)) == 0)


# ---------------------------------------------------------------------------------------------
# 3. Edge cases: decided at t = 0, T = 0, rewards for outer G and huge β

COIN = MDP([[[0.5, 0.5], [0.5, 0.5]], [[1.0, 0.0], [0.0, 1.0]]], {"x": [0.0, 1.0]})


@pytest.mark.parametrize("start, expected", [(0, 0.0), (1, 1.0)])
def test_initial_state_already_decided(start, expected):
    result = max_satisfaction_lp(COIN, "F[0,0] G[0,0] x > 0", start)
    assert result.probability == expected and result.horizon == 0
    assert result.policy.actions.shape == (0, 2, 1)
    reward = max_expected_reward_lp(COIN, "F[0,0] G[0,0] x > 0", initial=start)
    assert reward.expected_count == expected and reward.n_windows == 1


def test_reward_for_outer_g_and_overflowing_beta():
    spec = "G[0,3] F[0,1] x > 0"
    for beta in (0.5, 50.0):
        by_lp = max_expected_reward_lp(COIN, spec, beta=beta, initial=0)
        reference = max_expected_reward(COIN, spec, beta=beta, initial=0)
        assert math.isclose(by_lp.expected_reward, reference.expected_reward, rel_tol=1e-9)
    spec = "F[0,3] F[0,1] x > 0"
    huge = max_expected_reward_lp(COIN, spec, beta=1000.0, initial=0)
    reference = max_expected_reward(COIN, spec, beta=1000.0, initial=0)
    assert huge.expected_reward == math.inf
    assert abs(huge.expected_count - reference.expected_count) < AGREEMENT


def test_bad_beta_is_refused():
    with pytest.raises(StlVerifyError, match="beta"):
        max_expected_reward_lp(COIN, "F[0,1] G[0,0] x > 0", beta=-1.0, initial=0)


# ---------------------------------------------------------------------------------------------
# 4. Errors and dispatch


def test_size_limit_refuses_and_names_the_count():
    start = WORLD.cell_of(1.5, 1.5)
    with pytest.raises(SizeError, match=r"173 states.*limit of 100.*backward"):
        max_satisfaction_lp(WORLD, CASE_STUDY_1, start, max_states=100)
    with pytest.raises(LinearProgramSizeError, match="limit of 10 "):
        max_expected_reward_lp(WORLD, CASE_STUDY_1, initial=start, max_states=10)
    assert lp.LP_MAX_STATES == 100_000


def test_unknown_solver_is_a_clear_error():
    with pytest.raises(LinearProgramError, match=r"installed cvxpy solvers .* got 'nope'"):
        max_satisfaction_lp(WORLD, CASE_STUDY_1, 0, solver="nope")


def test_solver_status_is_reported():
    stopped = {"simplex_iteration_limit": 0, "presolve": "off"}
    with pytest.raises(LinearProgramError, match="user_limit") as error:
        max_satisfaction_lp(
            WORLD, CASE_STUDY_1, WORLD.cell_of(1.5, 1.5), solver="HIGHS", solver_options=stopped
        )
    assert error.value.status == "user_limit"
    with pytest.raises(LinearProgramError, match="bogus_option"):
        max_satisfaction_lp(
            WORLD, CASE_STUDY_1, 0, solver="HIGHS", solver_options={"bogus_option": 1}
        )


def test_max_satisfaction_dispatches_to_lp():
    start = WORLD.cell_of(1.5, 1.5)
    result = max_satisfaction(WORLD, CASE_STUDY_1, start, method="lp")
    assert result.method == "lp"
    assert abs(result.probability - max_satisfaction(WORLD, CASE_STUDY_1, start).probability) < (
        AGREEMENT
    )
    with pytest.raises(StlVerifyError, match="'nope'"):
        max_satisfaction(WORLD, CASE_STUDY_1, start, method="nope")


def test_nothing_is_printed_on_stdout():
    # HiGHS prints a banner once per process; it must not reach stdout (the CLI's --json)
    code = (
        "from stlverify.mdp.gridworld import GridWorld\n"
        "from stlverify.solve.lp import max_satisfaction_lp\n"
        f"max_satisfaction_lp(GridWorld(6, 6), {CASE_STUDY_1!r}, 7)\n"
    )
    run = subprocess.run(  # the timeout is a hang guard for CI, not a speed requirement
        [sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=900
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout == ""


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")
