"""Tests of stlverify.solve.robustness: the exact robustness profile and distribution.

References: expectimax over whole histories whose leaves are ``robustness(Φ, history) > r``
(or ``>= r``) by :func:`stlverify.stl.semantics.robustness`; Pmax of the tightened formula
written out by hand and solved directly; Monte-Carlo roll-outs of a fixed policy.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Tally
from histories import optimum_over_histories, satisfied, signal_of, small_mdps
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.errors import FormulaError, PolicyError, SizeError, StlVerifyError
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import max_probability
from stlverify.solve.robustness import (
    negation_normal_form,
    robustness_distribution,
    robustness_profile,
)
from stlverify.stl.ast import Constant, Predicate, Proposition, format_number, horizon
from stlverify.stl.parse import parse
from stlverify.stl.transform import simplify_constants
from stlverify.stl.semantics import robustness, satisfies
from stlverify.strategies import bounded_formulas, formulas, signals_for

#: x >= 3 meets x = 3 exactly (robustness 0): the convention at the breakpoints is exercised.
POOL = (
    Predicate.of({"x": 1}, ">", 1),
    Predicate.of({"x": 1}, ">=", 3),
    Predicate.of({"y": 1}, ">", 0.5),
)


def robust(mdp, formula, test):
    return lambda history: test(robustness(formula, signal_of(mdp, history)))


@settings(max_examples=40, deadline=None)
@given(mdp=small_mdps(), formula=bounded_formulas(POOL, max_depth=3, max_horizon=4))
def test_profile_at_every_breakpoint_is_expectimax_over_histories(mdp, formula):
    T, s0 = horizon(formula), mdp.initial
    for maximise, best in ((True, max), (False, min)):
        profile = robustness_profile(mdp, formula, s0, maximise=maximise)
        for level, at_least, greater in zip(profile.breakpoints, profile.values,
                                            profile.greater_values):
            assert greater == pytest.approx(optimum_over_histories(
                mdp, T, robust(mdp, formula, lambda rho, level=level: rho > level), s0, best), abs=1e-9)
            assert at_least == pytest.approx(optimum_over_histories(
                mdp, T, robust(mdp, formula, lambda rho, level=level: rho >= level), s0, best), abs=1e-9)
        assert (np.diff(profile.values) <= 1e-12).all()
        # Pr[ρ > 0] <= Pr[Φ] <= Pr[ρ >= 0] for every policy, so for the optimum too
        value = optimum_over_histories(mdp, T, satisfied(mdp, formula), s0, best)
        assert profile.greater_than(0.0) - 1e-9 <= value <= profile.at_least(0.0) + 1e-9


@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_normal_form_keeps_the_boolean_semantics_and_the_robustness(data):
    formula = data.draw(formulas(("x", "y"), max_depth=3, max_bound=2))
    signal = data.draw(signals_for(formula))
    normal = negation_normal_form(formula)
    assert "!" not in str(normal) and "->" not in str(normal)
    assert horizon(normal) <= horizon(formula)
    assert satisfies(normal, signal) == satisfies(formula, signal)
    assert robustness(normal, signal) == pytest.approx(robustness(formula, signal), abs=1e-12)


def tightened_patrol(r):
    """``G[0,4] (F[0,2] x>1 | !G[0,1] y>1)`` with its atoms tightened by r, written by hand:
    the normal form is ``G[0,4] (F[0,2] x > 1 | F[0,1] y <= 1)``, robustness x − 1 and 1 − y."""
    return f"G[0,4] (F[0,2] x > {format_number(1 + r)} | F[0,1] y < {format_number(1 - r)})"


def tightened_goal(r):
    """``F[0,6] (x>4 & y>4)`` tightened by r."""
    return f"F[0,6] (x > {format_number(4 + r)} & y > {format_number(4 + r)})"


@pytest.mark.parametrize("spec, tightened", [
    ("G[0,4] (F[0,2] x>1 | !G[0,1] y>1)", tightened_patrol),
    ("F[0,6] (x>4 & y>4)", tightened_goal),
])
def test_profile_on_the_grid_is_pmax_of_the_tightened_formula(spec, tightened):
    world = GridWorld(6, 6)
    start = world.cell_of(3.5, 1.5)
    profile = robustness_profile(world, spec, start)
    # the grid's centres are 0.5 … 5.5: the atoms' values are the half-integers they reach
    assert set(profile.breakpoints) <= {k + 0.5 for k in range(-6, 6)}
    assert len(profile.breakpoints) >= 6
    for level, greater in zip(profile.breakpoints, profile.greater_values):
        direct = max_probability(world, tightened(float(level)), start).probability
        assert greater == pytest.approx(direct, abs=1e-12)
    # no state sits on a bound, so Pmax of Φ is the profile at 0 from either side
    pmax = max_probability(world, spec, start).probability
    assert profile.greater_than(0.0) == pytest.approx(pmax, abs=1e-12)
    assert profile.at_least(0.0) == pytest.approx(pmax, abs=1e-12)
    assert 0 < pmax


TALLY = Tally()

#: POOL with the Boolean atom y (small_mdps' y is 0 or 1): robustness ±1/2, never 0; drawn
#: as often as the rest together.
BOOLEAN_POOL = (*POOL, *[Proposition("y")] * len(POOL))


@settings(max_examples=40, deadline=None)
@given(mdp=small_mdps(), formula=bounded_formulas(BOOLEAN_POOL, max_depth=3, max_horizon=4,
                                                  constants=True),
       keep_trivial=st.booleans())
def test_profile_with_boolean_atoms_and_constants(mdp, formula, keep_trivial):
    T, s0 = horizon(formula), mdp.initial
    folded = simplify_constants(formula)
    if isinstance(folded, Constant):  # robustness ±inf on every trajectory: no profile
        with pytest.raises(FormulaError, match=r"is equivalent to (true|false)"):
            robustness_profile(mdp, formula, s0)
        return
    profile = robustness_profile(mdp, formula, s0)
    for level, at_least, greater in zip(profile.breakpoints, profile.values,
                                        profile.greater_values):
        assert greater == pytest.approx(optimum_over_histories(
            mdp, T, robust(mdp, formula, lambda rho, level=level: rho > level), s0, max), abs=1e-9)
        assert at_least == pytest.approx(optimum_over_histories(
            mdp, T, robust(mdp, formula, lambda rho, level=level: rho >= level), s0, max),
            abs=1e-9)
    pmax = optimum_over_histories(mdp, T, satisfied(mdp, formula), s0, max)
    atoms = [node for node in negation_normal_form(folded).walk() if isinstance(node, Predicate)]
    strict = all(isinstance(a, Proposition) or a.op in ("<", ">", "!=") for a in atoms)
    loose = all(isinstance(a, Proposition) or a.op in ("<=", ">=", "==") for a in atoms)
    # docs/stl.md, "Equality and the robustness-based answers": which end is Pmax
    if strict:
        assert profile.greater_than(0.0) == pytest.approx(pmax, abs=1e-9)
    if loose:
        assert profile.at_least(0.0) == pytest.approx(pmax, abs=1e-9)
    TALLY.steer("boolean atoms", any(isinstance(a, Proposition) for a in atoms)
                and 1e-9 < pmax < 1 - 1e-9, keep_trivial)


def test_strict_and_non_strict_atoms_at_the_ends():
    # a coin from x = 1 to x = 2 (absorbing); two steps: x = 2 is reached with probability 3/4
    coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [1.0, 2.0]}, initial=0)
    strict = robustness_profile(coin, "F[0,2] x > 1")          # ρ is 0 or 1
    assert strict.breakpoints.tolist() == [0.0, 1.0]
    assert max_probability(coin, "F[0,2] x > 1").probability == 0.75
    assert strict.greater_than(0.0) == 0.75 and strict.at_least(0.0) == 1.0
    loose = robustness_profile(coin, "F[0,2] x >= 2")          # ρ is -1 or 0
    assert max_probability(coin, "F[0,2] x >= 2").probability == 0.75
    assert loose.at_least(0.0) == 0.75 and loose.greater_than(0.0) == 0.0
    # the step function between and beyond the breakpoints
    assert strict.at_least(np.array([-5.0, 0.0, 0.5, 1.0, 1.5])).tolist() == [1, 1, .75, .75, 0]
    assert strict.greater_than(np.array([-5.0, 0.0, 0.5, 1.0])).tolist() == [1, .75, .75, 0]


def test_distribution_under_the_optimal_policy_matches_monte_carlo():
    world = GridWorld(6, 6)
    spec = parse("G[0,10] (x > 1 -> F[0,3] y > 2)")
    start = world.cell_of(1.5, 1.5)
    best = max_probability(world, spec, start)
    distribution = robustness_distribution(world, spec, best.policy, start)
    assert distribution.probabilities.sum() == pytest.approx(1.0, abs=1e-12)
    assert distribution.greater_than(0.0) == pytest.approx(best.probability, abs=1e-12)
    # roll-outs: the policy reads the compiled monitor, moved on leaving each state
    product = AutomatonProduct(world, spec)
    rng = np.random.default_rng(20261216)
    n, T = 4000, horizon(spec)
    samples = np.empty(n)
    for i in range(n):
        s, m, path = start, product.monitor.initial, [start]
        for t in range(T):
            action = best.policy.action(t, s, m)
            m = int(product.after_reading(np.array([s]), np.array([m]))[0])
            s = int(world.step(s, action, rng))
            path.append(s)
        samples[i] = robustness(spec, signal_of(world, path))
    assert set(np.unique(samples)) <= set(distribution.support)
    for level in distribution.support:
        p = distribution.greater_than(level)
        estimate = float(np.mean(samples > level))
        half_width = 3.29 * np.sqrt(p * (1 - p) / n) + 1 / n  # 99.9 %
        assert abs(estimate - p) <= half_width, (level, p, estimate)
    assert len([p for p in distribution.probabilities if p > 0.01]) >= 2  # not a point mass


def test_distribution_of_a_policy_against_another_formula_and_bad_policies():
    world = GridWorld(6, 6)
    spec = "F[0,5] (x>1 U[0,2] y>2)"
    other = "G[0,10] (x > 1 -> F[0,3] y > 2)"             # T = 13 >= 7: acts long enough
    best = max_probability(world, other, 0)
    reads = AutomatonProduct(world, other)
    distribution = robustness_distribution(world, spec, best.policy, 0, reads=reads)
    assert distribution.probabilities.sum() == pytest.approx(1.0, abs=1e-12)
    short = max_probability(world, "!F[0,3] x>4", 0)              # T = 3 < 7
    with pytest.raises(PolicyError, match="T = 7"):
        robustness_distribution(world, spec, short.policy, 0,
                                reads=AutomatonProduct(world, "!F[0,3] x>4"))
    with pytest.raises(StlVerifyError, match="automaton"):
        robustness_distribution(world, spec, Policy("exact", np.zeros((7, 36, 2), int)), 0)


def test_profile_refuses_a_budget_it_cannot_meet():
    world = GridWorld(6, 6)
    with pytest.raises(SizeError, match="budget"):
        robustness_profile(world, "G[0,10] (x > 1 -> F[0,3] y > 2)", 0, memory_budget=20_000)


def test_property_draws_were_mostly_non_trivial(request):
    TALLY.assert_ran(request, {"boolean atoms": test_profile_with_boolean_atoms_and_constants})
