"""Disabled actions in every exact solver (docs/semantics.md, "Enabled actions").

Random models whose actions are disabled in some states (the rows emptied by
``conftest.masked_models``), against references that only ever consider the enabled actions:
the expectimax over histories (``conftest.brute_force_optimum``) and the dense count
induction (``conftest.dense_numbers``), on the every-state path (``every_state=True``) and
on the default one over the states the start reaches, with its kernels and their twins.
"""

import numpy as np
import pytest
from conftest import (
    Spec,
    Tally,
    brute_force_optimum,
    dense_numbers,
    masked_instances,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.errors import PolicyError
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import FlagMDP, exact_product
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import (
    evaluate_satisfaction,
    max_satisfaction,
    solve_reward,
    solve_satisfaction,
)
from stlverify.solve.backward import evaluate_probability, satisfaction
from stlverify.solve.lp import max_satisfaction_lp, reward_lp
from stlverify.solve.qualitative import zero_one_sets
from stlverify.solve.reachable import reachable_satisfaction
from stlverify.solve.unrolled import reachability_probability, unrolled_product

TALLY = Tally()


def masked_matters(mdp, formula, best):
    """Whether the mask changes the optimum: enabling the disabled actions, as a move to some
    state j, changes it for some j."""
    P = mdp.to_dense()
    masked = brute_force_optimum(mdp, formula, best=best)
    for j in range(mdp.n_states):  # a loop over targets
        full = P.copy()
        for a in range(P.shape[0]):
            full[a, ~(P[a] > 0).any(axis=1), j] = 1.0
        unmasked = MDP.from_dense(full, mdp.valuations, initial=mdp.initial)
        if abs(brute_force_optimum(unmasked, formula, best=best) - masked) > 1e-9:
            return True
    return False


def test_the_mask_is_the_empty_rows():
    mdp = MDP([[[0.0, 1.0], [0.5, 0.5]], [[0.0, 0.0], [1.0, 0.0]]], {"x": [0.0, 1.0]})
    np.testing.assert_array_equal(mdp.enabled, [[True, False], [True, True]])
    assert not mdp.all_enabled
    assert mdp.first_enabled.tolist() == [0, 0]
    assert mdp.enabled_actions(1).tolist() == [0, 1]


@settings(max_examples=60, deadline=None)
@given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1),
       st.booleans(), st.booleans(), st.booleans())
def test_exact_optimum_over_enabled_actions_equals_expectimax(instance, maximise, compiled,
                                                               keep_trivial):
    mdp, formula, mask = instance
    np.testing.assert_array_equal(mdp.enabled, mask)
    best = max if maximise else min
    expected = brute_force_optimum(mdp, formula, best=best)
    product = exact_product(mdp, formula)
    # the compiled kernel or its twin, on every product state
    result = solve_satisfaction(product, maximise=maximise, every_state=True)
    assert result.probability == pytest.approx(expected, abs=1e-12)
    _, choice = product.backup(np.full(product.shape, 0.5), maximise, compiled=compiled)
    assert mdp.enabled[np.arange(mdp.n_states)[:, None], choice].all()
    # the policy never names a disabled action, and evaluates to the optimum
    table = result.policy.actions
    assert mdp.enabled[np.arange(mdp.n_states)[None, :, None], table].all()
    assert evaluate_satisfaction(product, result.policy) == pytest.approx(expected, abs=1e-12)
    # over the states the start reaches: the kernels or their twins, and the policy they keep
    for kernels in (False, True):
        reached = reachable_satisfaction(product, product.initial_state(), maximise,
                                         compiled=kernels)
        assert reached.value == pytest.approx(expected, abs=1e-12)
    reached = solve_satisfaction(product, maximise=maximise)
    assert reached.probability == pytest.approx(expected, abs=1e-12)
    table = reached.policy.actions
    assert mdp.enabled[np.arange(mdp.n_states)[None, :, None], table].all()
    assert evaluate_satisfaction(product, reached.policy) == pytest.approx(expected, abs=1e-12)
    # the unrolled product's layer-by-layer induction
    unrolled = unrolled_product(mdp, formula)
    by_layers = reachability_probability(unrolled, maximise)[unrolled.initial]
    assert by_layers == pytest.approx(expected, abs=1e-12)
    TALLY.steer("expectimax", masked_matters(mdp, formula, best), keep_trivial)


@settings(max_examples=40, deadline=None)
@given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1),
       st.booleans())
def test_the_compiled_backup_equals_its_twin_with_masks(instance, maximise):
    mdp, formula, _ = instance
    product = exact_product(mdp, formula)
    values = np.random.default_rng(0).random(product.shape)
    best_c, choice_c = product.backup(values, maximise, compiled=True)
    best_p, choice_p = product.backup(values, maximise, compiled=False)
    np.testing.assert_array_equal(best_c, best_p)
    np.testing.assert_array_equal(choice_c, choice_p)
    # the best over the enabled actions, by hand
    q = product.q_values(values, disabled=-np.inf if maximise else np.inf)
    np.testing.assert_allclose(best_p, q.max(axis=0) if maximise else q.min(axis=0), atol=1e-15)


@settings(max_examples=25, deadline=None)
@given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1),
       st.booleans(), st.booleans())
def test_the_lp_equals_backward_induction_with_masks(instance, maximise, keep_trivial):
    mdp, formula, _ = instance
    by_lp = max_satisfaction_lp(mdp, formula, maximise=maximise)
    expected = brute_force_optimum(mdp, formula, best=max if maximise else min)
    assert by_lp.probability == pytest.approx(expected, abs=1e-7)
    backward = solve_satisfaction(exact_product(mdp, formula), maximise=maximise,
                                  every_state=True)
    assert by_lp.probability == pytest.approx(backward.probability, abs=1e-7)
    table = by_lp.policy.actions
    assert mdp.enabled[np.arange(mdp.n_states)[None, :, None], table].all()
    TALLY.steer("lp", masked_matters(mdp, formula, max if maximise else min), keep_trivial)


@settings(max_examples=30, deadline=None)
@given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1,
                        aligned=True))
def test_problem_3_with_masks_equals_the_dense_count(instance):
    mdp, formula, mask = instance
    flags = FlagMDP(mdp, formula)
    spec = Spec(formula)
    labels = spec.truth(mdp.valuations)
    _, count, _, _ = dense_numbers(mdp.to_dense(), labels, spec, mdp.initial, enabled=mask)
    result = solve_reward(flags, 1.0, action_sets=True)
    assert result.expected_count == pytest.approx(count, abs=1e-9)
    reached = solve_reward(flags, 1.0)  # over the states the start reaches
    assert reached.expected_count == pytest.approx(count, abs=1e-9)
    assert mask[np.arange(mdp.n_states)[None, :, None], reached.policy.actions].all()
    assert not (result.optimal_actions & ~mask[None, :, None, :]).any()
    assert mask[np.arange(mdp.n_states)[None, :, None], result.policy.actions].all()
    by_lp = reward_lp(flags, 1.0)
    assert by_lp.expected_count == pytest.approx(count, abs=1e-7)


@settings(max_examples=30, deadline=None)
@given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1),
       st.booleans())
def test_the_automaton_product_respects_masks(instance, maximise):
    mdp, formula, _ = instance
    best = max if maximise else min
    expected = brute_force_optimum(mdp, formula, best=best)
    product = AutomatonProduct(mdp, formula)
    result = satisfaction(mdp, formula, maximise=maximise)
    assert result.probability == pytest.approx(expected, abs=1e-12)
    table = result.policy.actions
    assert mdp.enabled[np.arange(mdp.n_states)[None, :, None], table].all()
    assert evaluate_probability(product, result.policy) == pytest.approx(expected, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1),
       st.booleans())
def test_the_zero_one_sets_with_masks_are_where_the_optimum_is_0_or_1(instance, maximise):
    mdp, formula, _ = instance
    product = exact_product(mdp, formula)
    values = solve_satisfaction(product, maximise=maximise, every_state=True).values
    sets = zero_one_sets(product, maximise)
    np.testing.assert_array_equal(sets.one[0], values >= 1 - 1e-12)
    np.testing.assert_array_equal(sets.zero[0], values <= 1e-12)


# a state with one enabled action: "go" is disabled in state 1
CHAIN = MDP([[[0.5, 0.5], [0.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]]], {"x": [0.0, 1.0]},
            actions=["go", "wait"], initial=0)


def test_a_policy_taking_a_disabled_action_is_refused_naming_it():
    product = exact_product(CHAIN, "F[0,2] G[0,0] x > 0")
    table = np.zeros((2, *product.shape), np.int16)  # "go" everywhere, also in state 1
    # Φ is decided in state 1, so nothing there: the policy only acts in state 0 (allowed)
    assert evaluate_satisfaction(product, Policy("exact", table)) == pytest.approx(0.75)
    product = exact_product(CHAIN, "F[2,2] G[0,0] x > 0")  # state 1 now undecided at t = 1
    with pytest.raises(
        PolicyError,
        match=r"^exact policy: at t = 1 in state 1 it takes action 'go', which is not enabled "
              r"there; expected one of 'wait'$",
    ):
        evaluate_satisfaction(product, Policy("exact", np.zeros((2, *product.shape), np.int16)))


def test_the_general_evaluation_refuses_a_disabled_action():
    # state 1 is entered at t = 1 with Φ open (the window of F[2,2] is still ahead), and
    # "go" is not enabled there
    product = AutomatonProduct(CHAIN, "G[0,2] x < 1 | F[2,2] x > 0")
    table = np.zeros((product.horizon, *product.shape), np.int16)
    with pytest.raises(PolicyError, match=r"at t = 1 in state 1 it takes action 'go'"):
        evaluate_probability(product, Policy("automaton", table), 0)


def test_max_satisfaction_on_a_masked_model_by_hand():
    # from state 0, "go" reaches x > 0 with 1/2 per step; state 1 can only wait
    result = max_satisfaction(CHAIN, "F[0,2] G[0,0] x > 0", every_state=True)
    assert result.probability == pytest.approx(0.75)
    worst = solve_satisfaction(exact_product(CHAIN, "F[0,2] G[0,0] x > 0"), maximise=False,
                               every_state=True)
    assert worst.probability == 0.0


def test_non_trivial_share(request):
    # fails, rather than passes, when a selected property test drew too little
    TALLY.assert_ran(request, {
        "expectimax": test_exact_optimum_over_enabled_actions_equals_expectimax,
        "lp": test_the_lp_equals_backward_induction_with_masks,
    }, share=0.3)
