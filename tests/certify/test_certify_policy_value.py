"""The certified value of any policy (stlverify.certify.robust.robust_evaluate), two-sided.

- With degenerate intervals (``IntervalMDP.exact(m)``, ``l = u = P``) the robust value of a
  random policy, pessimistic and optimistic, *equals* its exact value
  (``satisfaction_probability``), and both equal the sum over the policy's trajectories
  (conftest's :func:`flag_policy_value`, the paper's flags and STL semantics only).
- With intervals drawn around the truth, the pessimistic value is at most the true one and the
  optimistic at least; and no model drawn inside the intervals (vertices and mixtures) breaks
  that bracket.

Models, formulas and policies are random and steered: policies choose among each state's
enabled actions, values strictly between 0 and 1 are counted (:class:`Tally`), and the
interval draws count when they widen the bracket.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Spec, Tally, flag_policy_value, is_strict, masked_models, split_formulas
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.certify.intervals import IntervalMDP
from stlverify.certify.robust import robust_evaluate
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import FlagMDP, exact_product
from stlverify.solve.backward import satisfaction_probability

PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TALLY = Tally()
TOLERANCE = 1e-9


@st.composite
def policy_problems(draw):
    """``(mdp, P, valuations, s0, formula, policy)``: a masked model, a fragment formula and a
    random deterministic policy over the flags or the exact monitor, stationary or not, that
    takes only enabled actions."""
    P, valuations, s0, mask = draw(masked_models(n_states=(2, 3), n_actions=(2, 3)))
    mdp = MDP.from_dense(P, valuations, initial=s0)
    formula = draw(split_formulas(("x", "y"), max_subformulas=2, max_bound=2))
    memory = draw(st.sampled_from(["flags", "exact"]))
    product = FlagMDP(mdp, formula) if memory == "flags" else exact_product(mdp, formula)
    S, M = product.shape
    T = Spec(formula).T
    layers = 1 if draw(st.booleans()) else T
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    # per (t, s, m): a uniformly random enabled action of s
    choice = rng.random((layers, S, M, mask.shape[1])) * mask[None, :, None, :]
    actions = choice.argmax(axis=3)
    policy = Policy(memory, actions[0] if layers == 1 else actions)
    return mdp, P, valuations, s0, formula, policy


@PROPERTY
@given(policy_problems(), st.booleans())
def test_with_exact_intervals_the_certified_value_is_the_exact_value(problem, keep_trivial):
    mdp, P, valuations, s0, formula, policy = problem
    exact = satisfaction_probability(mdp, formula, policy, s0)
    model = IntervalMDP.exact(mdp)
    for pessimistic in (True, False):
        robust = robust_evaluate(model, formula, policy, s0, pessimistic=pessimistic)
        assert robust == pytest.approx(exact, abs=TOLERANCE)
    if policy.memory == "flags":  # a second way: the policy followed over its trajectories
        assert exact == pytest.approx(
            flag_policy_value(P, Spec(formula), valuations, policy, s0), abs=TOLERANCE)
    TALLY.steer("exact intervals", is_strict(exact), keep_trivial)


def intervals_around(mdp, rng, widest):
    """An interval MDP containing `mdp`: each supported entry widened by random amounts up to
    `widest` on either side (clipped to [0, 1]); the support is the model's."""
    lower, upper = [], []
    for matrix in mdp.transitions:
        dense = matrix.toarray()
        support = dense > 0
        below = rng.random(dense.shape) * widest
        above = rng.random(dense.shape) * widest
        lower.append(np.where(support, np.clip(dense - below, 0.0, 1.0), 0.0))
        upper.append(np.where(support, np.clip(dense + above, 0.0, 1.0), 0.0))
    return IntervalMDP.from_bounds(lower, upper, mdp)


@PROPERTY
@given(policy_problems(), st.integers(0, 2**32 - 1), st.sampled_from([0.05, 0.2, 0.5]),
       st.booleans())
def test_with_intervals_around_the_truth_the_value_is_bracketed(problem, seed, widest,
                                                               keep_trivial):
    mdp, _, _, s0, formula, policy = problem
    rng = np.random.default_rng(seed)
    model = intervals_around(mdp, rng, widest)
    assert model.contains(mdp)
    truth = satisfaction_probability(mdp, formula, policy, s0)
    low = robust_evaluate(model, formula, policy, s0, pessimistic=True)
    high = robust_evaluate(model, formula, policy, s0, pessimistic=False)
    assert low - TOLERANCE <= truth <= high + TOLERANCE
    # try to break the bracket with members of the intervals: vertices and mixtures
    for k in range(6):
        member = model.draw_model(rng, vertex=k % 2 == 0)
        assert model.contains(member)
        value = satisfaction_probability(member, formula, policy, s0)
        assert low - TOLERANCE <= value <= high + TOLERANCE, (k, low, value, high)
    TALLY.steer("bracket", is_strict(truth) and high - low > 1e-6, keep_trivial)


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial(request):
    TALLY.assert_ran(request, {
        "exact intervals": test_with_exact_intervals_the_certified_value_is_the_exact_value,
        "bracket": test_with_intervals_around_the_truth_the_value_is_bracketed,
    }, share=0.5)
