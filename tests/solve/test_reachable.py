"""Tests of stlverify.solve.reachable: backward induction over the reachable product states.

Every reference is computed another way: the full layers of ``every_state=True`` (every
product state of every layer, another code path), forward search on the explicit product
matrices (:meth:`Product.transition_matrix`, breadth first, with the verdict applied from its
definition), and exact evaluation of the returned policy on full layers. The compiled kernels
are held to their NumPy twins to the last bit.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import exact_product
from stlverify.product.reachable import (
    layer_backup_twin,
    layer_evaluate_twin,
    verdict_mode,
)
from stlverify.product.reachable_kernels import (
    forward_layers,
    layer_backup,
    layer_evaluate,
    reachable_tables,
)
from stlverify.solve.backward import evaluate_satisfaction, solve_satisfaction
from stlverify.solve.objective import decide, verdict
from stlverify.solve.qualitative import reachable_undecided
from stlverify.solve.reachable import reachable_evaluation, reachable_satisfaction
from stlverify.strategies import fragment_formulas

PROPERTY = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def random_mdp(rng: np.random.Generator, S: int, A: int) -> MDP:
    """A sparse random MDP: each row 1-3 successors, small integer x, y."""
    P = np.zeros((A, S, S))
    for a in range(A):
        for s in range(S):
            k = rng.integers(1, min(3, S) + 1)
            targets = rng.choice(S, size=k, replace=False)
            P[a, s, targets] = rng.integers(1, 4, size=k)
    P /= P.sum(axis=2, keepdims=True)
    valuations = {"x": rng.integers(0, 3, S).astype(float), "y": rng.integers(0, 3, S).astype(float)}
    return MDP.from_dense(P, valuations)


@st.composite
def cases(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng, draw(st.integers(2, 9)), draw(st.integers(1, 3)))
    formula = draw(fragment_formulas(("x", "y"), max_subformulas=2, max_bound=3))
    return mdp, formula, draw(st.integers(0, mdp.n_states - 1))


def explicit_layers(product, start):
    """Undecided product states per time, by BFS on the explicit product matrices."""
    decomposition = product.decomposition
    sat = product.sat.ravel()
    union = sum(product.transition_matrix(a) for a in range(product.n_actions)).tocsr()
    layers = [np.array([start])]
    layers[0] = layers[0][verdict(decomposition, 0, sat[layers[0]]) == 0]
    for t in range(1, decomposition.T + 1):
        here = set()
        for code in layers[-1]:
            for target in union.indices[union.indptr[code]:union.indptr[code + 1]]:
                if union[code, target] > 0 and verdict(decomposition, t, sat[[target]])[0] == 0:
                    here.add(int(target))
        layers.append(np.array(sorted(here), np.int64))
    return layers


@PROPERTY
@given(case=cases(), maximise=st.booleans())
def test_reachable_optimum_equals_every_state_and_its_policy_attains_it(case, maximise):
    mdp, formula, s0 = case
    product = exact_product(mdp, formula)
    everywhere = solve_satisfaction(product, s0, maximise, every_state=True)
    start = product.initial_state(s0)
    S0, M0 = product.decode(start)
    for compiled in (False, True):
        result = reachable_satisfaction(product, start, maximise, compiled=compiled)
        assert abs(np.clip(result.value, 0, 1) - everywhere.values[S0, M0]) <= 1e-12
    reached = solve_satisfaction(product, s0, maximise)
    assert abs(reached.probability - everywhere.probability) <= 1e-12
    # the policy table is filled where it matters: judged on full layers, it attains the optimum
    judged = full_layer_evaluation(product, reached.policy, s0)
    assert abs(judged - reached.probability) <= 1e-12


FORMULAS = [
    "F[0,3] G[0,1] x > 1",
    "G[0,3] F[0,2] y > 0",
    "G[1,3] (F[0,2] x > 1 & F[0,2] y > 1)",
    "F[0,2] (G[1,2] x > 0 | F[0,1] y > 1)",
    "G[0,2] (F[1,2] x < 1 & G[0,1] y > 0)",
]


def test_share_of_non_trivial_draws_in_a_seeded_sweep():
    # the same comparison on a fixed sweep, asserting that it is not all 0s and 1s
    rng = np.random.default_rng(12)
    interior, total = 0, 0
    for i in range(40):
        mdp = random_mdp(rng, int(rng.integers(3, 9)), int(rng.integers(2, 4)))
        product = exact_product(mdp, FORMULAS[i % len(FORMULAS)])
        s0 = int(rng.integers(0, mdp.n_states))
        for maximise in (True, False):
            everywhere = solve_satisfaction(product, s0, maximise, every_state=True)
            reached = solve_satisfaction(product, s0, maximise)
            assert abs(reached.probability - everywhere.probability) <= 1e-12
            interior += 0 < reached.probability < 1
            total += 1
    assert interior >= total // 4, (interior, total)




@pytest.mark.parametrize("spec", FORMULAS)
def test_forward_layers_equal_explicit_search(spec):
    rng = np.random.default_rng(3)
    for _ in range(3):
        mdp = random_mdp(rng, 7, 2)
        product = exact_product(mdp, spec)
        start = product.initial_state(int(rng.integers(0, 7)))
        expected = explicit_layers(product, start)
        decomposition = product.decomposition
        modes = [verdict_mode(decomposition, t) for t in range(decomposition.T + 1)]
        compiled = forward_layers(reachable_tables(mdp), product.labelling.class_of,
                                  product.next_monitor, product.sat.ravel(), start, modes)
        plain = reachable_undecided(product, start)
        for layers in (compiled, plain):
            assert [layer.tolist() for layer in layers] == [e.tolist() for e in expected]


def test_kernels_equal_their_twins_to_the_last_bit():
    rng = np.random.default_rng(5)
    for spec in FORMULAS:
        mdp = random_mdp(rng, 9, 3)
        product = exact_product(mdp, spec)
        tables = reachable_tables(mdp)
        start = product.initial_state(0)
        layers = reachable_undecided(product, start)
        sat = product.sat.ravel()
        args = (product.labelling.class_of, product.next_monitor, sat)
        decomposition = product.decomposition
        for t in range(decomposition.T):
            codes, following = layers[t], layers[t + 1]
            values = rng.random(len(following))
            mode = verdict_mode(decomposition, t + 1)
            for maximise in (True, False):
                compiled = layer_backup(tables, mdp.n_actions, *args, codes, following, values,
                                        mode, maximise)
                plain = layer_backup_twin(mdp.transitions, *args, codes, following, values,
                                          mode, maximise)
                np.testing.assert_array_equal(compiled[0], plain[0])
                np.testing.assert_array_equal(compiled[1], plain[1])
            chosen = rng.integers(0, mdp.n_actions, len(codes))
            np.testing.assert_array_equal(
                layer_evaluate(tables, *args, codes, chosen, following, values, mode),
                layer_evaluate_twin(mdp.transitions, *args, codes, chosen, following, values,
                                    mode),
            )


def full_layer_evaluation(product, policy, s0):
    """Pr^π[Φ] by backward induction over every product state of every layer."""
    decomposition = product.decomposition
    values = decide(decomposition, decomposition.T, product.sat, np.zeros(product.shape))
    for t in range(decomposition.T - 1, -1, -1):
        values = decide(decomposition, t, product.sat,
                        product.evaluate_step(values, policy.table(t)))
    S0, M0 = product.decode(product.initial_state(s0))
    return float(np.clip(values[S0, M0], 0, 1))


@pytest.mark.parametrize("compiled", [False, True])
def test_reachable_evaluation_equals_full_layer_evaluation(compiled):
    rng = np.random.default_rng(8)
    for spec in FORMULAS:
        mdp = random_mdp(rng, 8, 3)
        product = exact_product(mdp, spec)
        T = product.decomposition.T
        policy = Policy("exact", rng.integers(0, 3, (T, *product.shape)))
        start = product.initial_state(2)
        expected = full_layer_evaluation(product, policy, 2)
        assert abs(evaluate_satisfaction(product, policy, 2) - expected) <= 1e-12
        result = reachable_evaluation(product, start, lambda t, s, m, table=policy.actions: table[t, s, m],
                                      compiled=compiled)
        assert abs(np.clip(result.value, 0, 1) - expected) <= 1e-12


def test_the_paper_grid_counts_far_fewer_reachable_states_than_full_layers():
    world = GridWorld(12, 12)
    spec = "G[0,10] (F[0,4] (x>1 & x<2 & y>3 & y<4) & F[0,4] (x>2 & x<3 & y>2 & y<3))"
    product = exact_product(world, spec)
    start = product.initial_state(world.cell_of(1.5, 1.5))
    result = reachable_satisfaction(product, start, compiled=True)
    everywhere = solve_satisfaction(product, world.cell_of(1.5, 1.5), every_state=True)
    assert abs(result.value - everywhere.probability) <= 1e-12
    assert 0 < everywhere.probability < 1
    layers = explicit_layers(product, start)
    assert result.layer_sizes == tuple(len(layer) for layer in layers)
    assert result.reachable_states < (product.decomposition.T + 1) * product.n_states / 5


def test_the_dense_policy_table_is_dropped_when_it_alone_would_not_fit():
    world = GridWorld(40, 40)
    spec = "G[0,20] (F[0,8] (x>1 & x<2 & y>3 & y<4) & F[0,8] (x>2 & x<3 & y>2 & y<3))"
    product = exact_product(world, spec)
    start = world.cell_of(1.5, 1.5)
    everywhere = solve_satisfaction(product, start, every_state=True)
    S, M = product.shape
    table = product.decomposition.T * S * M * 2
    tight = solve_satisfaction(product, start, memory_budget=product.memory_bytes + table - 1)
    assert tight.policy is None
    assert abs(tight.probability - everywhere.probability) <= 1e-12
    assert tight.memory_bytes < product.memory_bytes + table
    roomy = solve_satisfaction(product, start, memory_budget=product.memory_bytes + 4 * table)
    assert roomy.policy is not None
    assert roomy.policy.actions.shape == (product.decomposition.T, S, M)
