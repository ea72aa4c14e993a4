"""Tests of stlverify.solve.backward's compiled-monitor solvers and stlverify.product.automaton: any bounded formula, exactly.

Every number is checked a second way: expectimax over whole state histories whose leaves are
judged by :func:`stlverify.stl.semantics.satisfies` (nothing of the monitors or products is used
there), the sum over trajectories for a fixed policy, the exact counter monitor's backward
induction on the paper's fragment, and Storm on the exported unrolled product.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import extra
from histories import (  # tests/solve/histories.py, the brute-force reference
    open_formulas,
    optimum_over_histories,
    policy_value_over_trajectories,
    satisfied,
    small_mdps,
)
from hypothesis import given, settings, target
from hypothesis import strategies as st

from stlverify.errors import ModelError, PolicyError, SizeError, StlVerifyError
from stlverify.experiments.case_studies import CASE_STUDIES
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.io import export_drn
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import max_satisfaction, min_satisfaction
from stlverify.solve.backward import (
    evaluate_probability,
    max_probability,
    min_probability,
    probability_of_policy,
    satisfaction,
    solve_probability,
)
from stlverify.solve.unrolled import (
    reachability_probability,
    unroll_automaton,
    unrolled_automaton_product,
)
from stlverify.stl.ast import Predicate, horizon
from stlverify.stl.parse import parse
from stlverify.strategies import bounded_formulas, instances

#: The six formulas of issue 13, each refused by the fragment's constructions.
SIX = (
    "F[0,6] (x>4 & y>4)",
    "G[0,10] (x > 1 -> F[0,3] y > 2)",
    "F[0,5] (x>1 U[0,2] y>2)",
    "!F[0,3] x>4",
    "G[0,5] F[0,2] G[0,1] x > 1",
    "G[0,4] (F[0,2] x>1 | !G[0,1] y>1)",
)

#: Atoms of the random formulas; x >= 3 implies x > 1, so not every truth vector occurs.
POOL = (
    Predicate.of({"x": 1}, ">", 1),
    Predicate.of({"x": 1}, ">=", 3),
    Predicate.of({"y": 1}, ">", 0.5),
)


# ---------------------------------------------------------------------------------------------
# 1. Pmax and Pmin against expectimax over histories, random MDPs and formulas


def test_pmax_and_pmin_are_expectimax_over_histories_and_most_draws_are_nontrivial():
    shares = []

    @settings(max_examples=60, deadline=None)
    @given(mdp=small_mdps(),
           formula=open_formulas(bounded_formulas(POOL, max_depth=3, max_horizon=6)))
    def check(mdp, formula):
        T = horizon(formula)
        s0 = mdp.initial
        product = AutomatonProduct(mdp, formula)
        best = solve_probability(product, s0)
        worst = solve_probability(product, s0, maximise=False)
        leaf = satisfied(mdp, formula)
        assert best.probability == pytest.approx(
            optimum_over_histories(mdp, T, leaf, s0, max), abs=1e-9)
        assert worst.probability == pytest.approx(
            optimum_over_histories(mdp, T, leaf, s0, min), abs=1e-9)
        # the optimal policies attain their values, evaluated exactly and trajectory by trajectory
        for result in (best, worst):
            assert evaluate_probability(product, result.policy, s0) == pytest.approx(
                result.probability, abs=1e-12)
            assert policy_value_over_trajectories(mdp, product, result.policy, leaf, s0) == \
                pytest.approx(result.probability, abs=1e-9)
        nontrivial = 0 < best.probability < 1 or worst.probability != best.probability
        target(float(nontrivial), label="non-trivial draw")  # steer towards open questions
        shares.append(nontrivial)

    check()
    assert np.mean(shares) >= 0.3, f"only {np.mean(shares):.0%} of the draws were non-trivial"


@settings(max_examples=30, deadline=None)
@given(mdp=small_mdps(), formula=bounded_formulas(POOL, max_depth=3, max_horizon=4),
       other=bounded_formulas(POOL, max_depth=2, max_horizon=4), data=st.data())
def test_any_policy_judged_against_another_formula_is_the_sum_over_trajectories(
    mdp, formula, other, data
):
    # a random policy reading the monitor of `other`, judged against `formula`
    reads = AutomatonProduct(mdp, other)
    T = horizon(formula)
    S, M = reads.shape
    seed = data.draw(st.integers(0, 2**16))
    actions = np.random.default_rng(seed).integers(0, mdp.n_actions, size=(T, S, M))
    policy = Policy("automaton", actions)
    product = AutomatonProduct(mdp, formula)
    judged = evaluate_probability(product, policy, mdp.initial, reads=reads)
    # the reader's monitor is fed every state read so far, past its own horizon too
    expected = policy_value_over_trajectories(mdp, reads, policy, satisfied(mdp, formula),
                                              mdp.initial, T)
    assert judged == pytest.approx(expected, abs=1e-9)


# ---------------------------------------------------------------------------------------------
# 2. on the paper's fragment: the exact counter monitor's values


@pytest.mark.parametrize("study", CASE_STUDIES, ids=lambda study: study.name)
def test_case_studies_equal_the_exact_monitor(study):
    world = GridWorld(6, 6)
    start = world.cell_of(*study.initial_point)
    for maximise, reference in ((True, max_satisfaction), (False, min_satisfaction)):
        value = satisfaction(world, study.spec, start, maximise=maximise).probability
        assert value == pytest.approx(reference(world, study.spec, start).probability, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(instance=instances(n_states=(2, 4), n_actions=(1, 3), max_bound=3))
def test_random_fragment_instances_equal_the_exact_monitor(instance):
    mdp, formula, _ = instance
    for maximise, reference in ((True, max_satisfaction), (False, min_satisfaction)):
        value = satisfaction(mdp, formula, maximise=maximise).probability
        assert value == pytest.approx(reference(mdp, formula).probability, abs=1e-12)


def test_reaching_the_goal_is_the_fragment_formula_with_a_point_window():
    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    general = max_probability(world, "F[0,6] (x>4 & y>4)", start).probability
    fragment = max_satisfaction(world, "F[0,6] G[0,0] (x>4 & y>4)", start).probability
    assert general == pytest.approx(fragment, abs=1e-12)
    assert 0.9 < general < 1


# ---------------------------------------------------------------------------------------------
# 3. the six formulas on the paper's grid, and the unrolled product in Storm


@pytest.mark.parametrize("text", SIX)
def test_six_formulas_solve_and_their_unrolled_product_agrees(text):
    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    product = AutomatonProduct(world, text)
    unrolled = unroll_automaton(product, start)
    for maximise in (True, False):
        value = solve_probability(product, start, maximise).probability
        reference = reachability_probability(unrolled, maximise)[unrolled.initial]
        assert value == pytest.approx(reference, abs=1e-12)
    assert unrolled.layer_bounds[-1] == unrolled.n_states
    # every unrolled state is open after reading its MDP state
    inner = slice(2, None)
    after = product.after_reading(unrolled.state[inner], unrolled.monitor_state[inner])
    assert (product.monitor.verdict[after] == 0).all()


@pytest.mark.parametrize("text", SIX)
def test_storm_checks_the_exported_unrolled_product(text, tmp_path):
    stormpy = extra("stormpy")
    from stlverify.storm import check_drn

    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    unrolled = unrolled_automaton_product(world, text, start)
    path = tmp_path / "general.drn"
    export_drn(unrolled.mdp, path, unrolled.labels)
    assert stormpy is not None
    for prop, maximise in (('Pmax=? [F "accept"]', True), ('Pmin=? [F "accept"]', False)):
        storm = check_drn(path, prop)
        assert storm.states == unrolled.n_states
        value = satisfaction(world, text, start, maximise=maximise).probability
        assert storm.value == pytest.approx(value, abs=1e-9)


def test_a_chain_whose_probability_is_counted_by_hand():
    # x: 0 → (1/2: 0, 1/2: 2) on a coin; F[0,2] x > 1 fails only if both flips land on 0
    coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 2.0]}, initial=0)
    assert max_probability(coin, "F[0,2] x > 1").probability == 0.75
    assert max_probability(coin, "!F[0,2] x > 1").probability == 0.25
    # x > 1 U[1,2] ... : the left side must hold at t = 0, which it does not
    assert max_probability(coin, "x > 1 U[1,2] x > 1").probability == 0.0
    assert max_probability(coin, "x < 1 U[1,2] x > 1").probability == 0.75


def test_an_initial_state_already_decided_unrolls_to_accept_or_reject():
    # over the model's only letter, x > 1, the monitor decides on reading the first state
    loop = MDP([[[1.0]]], {"x": [2.0]}, initial=0)
    unrolled = unrolled_automaton_product(loop, "G[0,3] x > 1")
    assert unrolled.n_states == 2 and unrolled.labels["accept"][unrolled.initial]
    unrolled = unrolled_automaton_product(loop, "F[0,3] x < 1")
    assert unrolled.n_states == 2 and unrolled.labels["reject"][unrolled.initial]
    # in the coin, x > 1 and x <= 1 both occur: state 1 keeps G[0,3] x > 1 open, though certain
    coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 2.0]}, initial=1)
    assert unrolled_automaton_product(coin, "G[0,3] x > 1").n_states == 2 + 3
    assert max_probability(coin, "G[0,3] x > 1").probability == 1.0


# ---------------------------------------------------------------------------------------------
# 4. sizes and inputs


def test_memory_budget_refuses_before_building():
    world = GridWorld(6, 6)
    with pytest.raises(SizeError, match="budget"):
        AutomatonProduct(world, SIX[1], memory_budget=20_000)
    product = AutomatonProduct(world, SIX[1])
    # no dense (T, S, M) policy table: one action per reached state
    result = solve_probability(product, 0)
    stored = sum(len(choice) for choice in result.policy.choices)
    assert stored <= result.reachable_states < product.horizon * product.n_states / 3
    with pytest.raises(SizeError, match="budget"):
        solve_probability(product, 0, memory_budget=product.memory_bytes + 1000)
    with pytest.raises(SizeError, match="unrolled"):
        unroll_automaton(product, 0, memory_budget=product.memory_bytes + 1000)


def test_bad_inputs_name_what_was_expected():
    world = GridWorld(6, 6)
    product = AutomatonProduct(world, SIX[3])
    with pytest.raises(StlVerifyError, match="automaton"):
        evaluate_probability(product, Policy("exact", np.zeros((3, 36, 6), int)), 0)
    with pytest.raises(PolicyError, match="shape"):
        evaluate_probability(product, Policy("automaton", np.zeros((3, 36, 2), int)), 0)
    with pytest.raises(StlVerifyError, match="AutomatonProduct"):
        solve_probability("F[0,1] x > 1")
    with pytest.raises(ModelError, match="shape"):
        AutomatonProduct(world, SIX[3], truth=np.zeros((36, 2), bool))
    with pytest.raises(ModelError, match="'z'"):
        AutomatonProduct(world, "F[0,1] z > 1")
    with pytest.raises(ModelError, match="out of range"):
        max_probability(world, SIX[3], 99)
    with pytest.raises(StlVerifyError, match="same MDP"):
        evaluate_probability(product, Policy("automaton", np.zeros((3, 36, 6), int)), 0,
                             reads=AutomatonProduct(GridWorld(6, 6), SIX[3]))


def test_probability_of_policy_rebuilds_the_monitor_the_policy_reads():
    world = GridWorld(6, 6)
    best = min_probability(world, SIX[4], 7)
    assert probability_of_policy(world, SIX[4], best.policy, 7) == best.probability
    assert best.policy.actions.shape == (best.horizon, 36, best.monitor_states)


def test_transition_matrix_rows_are_distributions_and_agree_with_the_backup():
    world = GridWorld(3, 3)
    product = AutomatonProduct(world, "F[0,2] (x > 1 U[0,1] y > 1)")
    S, M = product.shape
    rng = np.random.default_rng(0)
    values = rng.random((S, M))
    for action in range(product.n_actions):
        matrix = product.transition_matrix(action)
        assert np.allclose(matrix.sum(axis=1), 1.0)
        table = np.full((S, M), action)
        expected = (matrix @ values.ravel()).reshape(S, M)
        assert np.allclose(product.evaluate_step(values, table, np.arange(M)), expected)
    best, _ = product.backup(values, np.arange(M))
    stacked = np.stack([(product.transition_matrix(a) @ values.ravel()).reshape(S, M)
                        for a in range(product.n_actions)])
    assert np.allclose(best, stacked.max(axis=0))


def test_enumerated_histories_reference_counts_a_coin_correctly():
    # the reference itself: two flips, F[0,1] x > 1 from x = 0 is 1/2
    coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 2.0]}, initial=0)
    formula = parse("F[0,1] x > 1")
    assert optimum_over_histories(coin, 1, satisfied(coin, formula), 0, max) == 0.5
