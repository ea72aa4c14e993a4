"""Tests of stlverify.solve.reachable.EvaluationCache: many policies on one product, one
forward exploration.

Each cached value is held to the same evaluation without a cache, to the bit, and to the sum
over trajectories judged by STL semantics (tests/conftest.py's value_over_trajectories, no
solver). The memory it keeps is held to its budget by trying limits between the evaluation's
own peak and the peak with the structure kept.
"""

import numpy as np
import pytest
from conftest import value_over_trajectories

from stlverify import Problem
from stlverify.budget import MemoryBudget
from stlverify.errors import PolicyError, SizeError
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import exact_product
from stlverify.product.reachable import StepPlan
from stlverify.solve import reachable as reachable_module
from stlverify.solve.backward import evaluate_probability, evaluate_satisfaction
from stlverify.solve.reachable import EvaluationCache, reachable_evaluation

FORMULAS = [
    "F[0,3] G[0,1] x > 1",
    "G[0,3] F[0,2] y > 0",
    "G[1,3] (F[0,1] x > 1 & F[0,1] y > 1)",
    "F[0,2] (G[1,2] x > 0 | F[0,1] y > 1)",
]


def random_mdp(rng, S, A):
    """A sparse random MDP: each row 1-3 successors, small integer x, y."""
    P = np.zeros((A, S, S))
    for a in range(A):
        for s in range(S):
            k = rng.integers(1, min(3, S) + 1)
            P[a, s, rng.choice(S, size=k, replace=False)] = rng.integers(1, 4, size=k)
    P /= P.sum(axis=2, keepdims=True)
    valuations = {"x": rng.integers(0, 3, S).astype(float),
                  "y": rng.integers(0, 3, S).astype(float)}
    return MDP.from_dense(P, valuations)


def random_policy(rng, memory, shape, A, T):
    """A stationary or a time-indexed table of random actions."""
    table_shape = shape if rng.random() < 0.5 else (T, *shape)
    return Policy(memory, rng.integers(0, A, table_shape))


@pytest.fixture
def explorations(monkeypatch):
    """Counts the forward explorations the engine runs."""
    count = [0]
    explore = reachable_module._explore

    def counted(*args, **kwargs):
        count[0] += 1
        return explore(*args, **kwargs)

    monkeypatch.setattr(reachable_module, "_explore", counted)
    return count


def test_problem_probability_explores_once_and_each_value_is_the_uncached_one(explorations):
    rng = np.random.default_rng(21)
    interior = total = 0
    for spec in FORMULAS:
        for _ in range(3):
            mdp = random_mdp(rng, int(rng.integers(3, 6)), int(rng.integers(2, 4)))
            problem = Problem(mdp, spec, int(rng.integers(0, mdp.n_states)))
            flags, automaton = problem.flag_mdp, problem.automaton_product
            judged = problem.judged
            before = explorations[0]
            for k in range(6):
                on = "fmdp" if k % 2 == 0 else "automaton"
                if on == "fmdp":
                    policy = random_policy(rng, "flags", flags.shape, mdp.n_actions,
                                           problem.horizon)
                    plain = evaluate_satisfaction(flags, policy, problem.initial, judged=judged)
                else:
                    policy = random_policy(rng, "automaton", automaton.shape, mdp.n_actions,
                                           problem.horizon)
                    plain = evaluate_probability(automaton, policy, problem.initial)
                cached = problem.probability(policy)
                assert cached == plain  # to the bit
                assert abs(cached - value_over_trajectories(problem, policy, on)) <= 1e-12
                interior += 0 < cached < 1
                total += 1
            # six uncached evaluations, and the cached ones explored each product once
            assert explorations[0] - before == 6 + 2
            assert len(problem.evaluations) == 2
    assert interior >= total // 4, (interior, total)


@pytest.mark.parametrize("compiled", [False, True])
def test_reused_structure_gives_the_uncached_bits_with_twins_and_kernels(compiled,
                                                                         explorations):
    rng = np.random.default_rng(5)
    world = GridWorld(5, 5)
    product = exact_product(world, "G[0,6] (F[0,3] (x>1 & x<2) & F[0,3] (y>3 & y<4))")
    T, start = product.decomposition.T, product.initial_state(world.cell_of(1.5, 1.5))
    cache = EvaluationCache()
    interior = 0
    for _ in range(8):
        policy = Policy("exact", rng.integers(0, world.n_actions, (T, *product.shape)))
        table_of = (lambda t, s, m, table=policy.actions: table[t, s, m])
        plain = reachable_evaluation(product, start, table_of, compiled=compiled)
        cached = reachable_evaluation(product, start, table_of, compiled=compiled, cache=cache)
        assert cached.value == plain.value
        assert [len(layer) for layer in cached.layers] == [len(layer) for layer in plain.layers]
        interior += 0 < plain.value < 1
    assert interior >= 4
    assert explorations[0] == 8 + 1 and len(cache) == 1


def _held_bytes(entry):
    """Bytes of the distinct arrays a kept structure references, found by walking it."""
    arrays = {}

    def add(value):
        if isinstance(value, np.ndarray):
            arrays[id(value)] = value.nbytes

    for layer in entry.layers:
        add(layer)
    for value in vars(entry.passes.local).values():
        if not isinstance(value, np.ndarray) or value is not entry.passes.local.class_of:
            add(value)  # the class table is the product's own
    add(entry.passes.marks)
    add(entry.passes.flags)
    for step in entry.steps:
        for value in step[:3]:
            add(value)
        if step[3] is not None:
            for value in vars(step[3]).values():
                add(value)
    return sum(arrays.values())


def test_the_structure_is_kept_only_where_it_fits_and_every_value_stands(explorations,
                                                                        monkeypatch):
    # the twins, whose plans are kept (the kernels build none), each step's plan gathering
    # its own rows: a plan that sums the local model's shared matrix instead (StepPlan.pick,
    # the choice once scipy is loaded) keeps almost nothing, and there would be no structure
    # whose bytes could crowd an evaluation out
    monkeypatch.setattr(StepPlan, "PICK_FROM", np.inf)
    rng = np.random.default_rng(9)
    world = GridWorld(6, 6)
    product = exact_product(world, "F[0,10] G[0,4] x>3")
    T, start = product.decomposition.T, product.initial_state(world.cell_of(1.5, 1.5))
    policy = Policy("exact", rng.integers(0, world.n_actions, (T, *product.shape)))
    table_of = (lambda t, s, m, table=policy.actions: table[t, s, m])
    unlimited = MemoryBudget(2**40)
    expected = reachable_evaluation(product, start, table_of, unlimited, False).value
    assert 0 < expected < 1
    alone = unlimited.peak
    keeping, cache = MemoryBudget(2**40), EvaluationCache()
    assert reachable_evaluation(product, start, table_of, keeping, False,
                                cache=cache).value == expected
    with_structure = keeping.peak
    entry = cache.get(product, start, False)
    assert entry is not None and entry.nbytes >= _held_bytes(entry) > 0
    assert with_structure > alone
    for limit in np.linspace(alone, with_structure, 6).astype(np.int64).tolist():
        cache = EvaluationCache()
        budget = MemoryBudget(limit)
        assert reachable_evaluation(product, start, table_of, budget, False,
                                    cache=cache).value == (
            expected)
        assert budget.peak <= limit
        assert len(cache) == (limit >= with_structure)
    # reused: its bytes are reserved in the next evaluation's budget, within the same limit
    budget = MemoryBudget(with_structure)
    other = Policy("exact", rng.integers(0, world.n_actions, (T, *product.shape)))
    before = explorations[0]
    value = reachable_evaluation(product, start,
                                 lambda t, s, m, table=other.actions: table[t, s, m], budget,
                                 False, cache=cache).value
    assert explorations[0] == before  # the backward pass only
    assert value == reachable_evaluation(product, start,
                                         lambda t, s, m, table=other.actions: table[t, s, m],
                                         compiled=False).value
    assert entry.nbytes <= budget.peak <= with_structure
    # a budget that cannot hold it beside the evaluation drops it and explores again
    budget = MemoryBudget(entry.nbytes - 1)
    with pytest.raises(SizeError):
        reachable_evaluation(product, start, table_of, budget, False, cache=cache)
    assert len(cache) == 0


def test_a_policy_error_leaves_nothing_half_kept():
    world = GridWorld(4, 4)
    product = exact_product(world, "F[0,3] G[0,0] (x>2 & y>2)")
    start = product.initial_state(0)
    cache = EvaluationCache()
    with pytest.raises(PolicyError, match="does not offer"):
        reachable_evaluation(product, start, lambda t, s, m: np.full(len(s), 99), cache=cache)
    assert len(cache) == 0


def test_a_problem_keeps_at_most_half_its_budget():
    world = GridWorld(6, 6)
    spec = "F[0,10] G[0,4] x>3"
    roomy = Problem(world, spec, world.cell_of(1.5, 1.5))
    best = roomy.max_probability()
    assert best.policy.memory == "exact"
    value = roomy.probability(best.policy)
    assert abs(value - best.probability) <= 1e-12 and 0 < value < 1
    kept = roomy.evaluations.nbytes
    assert 0 < kept <= roomy.memory_budget // 2
    # a budget under twice what it keeps: every evaluation runs, nothing is kept
    tight = Problem(world, spec, world.cell_of(1.5, 1.5), memory_budget=2 * kept - 2)
    assert tight.probability(best.policy) == value
    assert len(tight.evaluations) == 0
