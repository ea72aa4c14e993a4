"""The memory budget bounds what is allocated: measured peaks against the estimates.

Each test runs a computation under a budget a few per cent above its own estimate, measures
its peak with tracemalloc (numpy and scipy report their buffers to it) and checks that the
peak stays under the estimate; then gives it a budget just below the estimate and checks that
it refuses with SizeError having allocated no more than that budget. The instances are small
(budgets of a few MB to tens of MB) so that the tests stay fast.
"""

import tracemalloc

import numpy as np
import pytest

from stlverify.budget import MemoryBudget, model_bytes
from stlverify.errors import SizeError
from stlverify.mdp.gridworld import GridWorld
from stlverify.product import FlagMDP, TauMDP, exact_product
from stlverify.solve.backward import solve_reward, solve_satisfaction

SPEC = "G[0,20] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"


@pytest.fixture(scope="module", autouse=True)
def compiled_kernel():
    # numba's first call allocates its own objects; load it before anything is measured
    warm = exact_product(GridWorld(3, 3), "G[0,2] F[0,1] x > 1")
    warm.backup(np.zeros(warm.shape), compiled=True)
    warm.backup(np.zeros(warm.shape), compiled=False)


def traced(function):
    """(result, peak bytes traced while `function` ran, counting what was held before)."""
    tracemalloc.reset_peak()
    result = function()
    return result, tracemalloc.get_traced_memory()[1]


@pytest.fixture
def tracing():
    tracemalloc.start()
    yield
    tracemalloc.stop()


def test_a_budget_is_a_running_total():
    budget = MemoryBudget(100, used=40)
    budget.reserve(60, "a")
    with pytest.raises(SizeError, match="b would need 101 B"):
        budget.reserve(1, "b")
    budget.release(50)
    budget.reserve(30, "c")
    assert (budget.used, budget.peak) == (80, 100)


def test_the_grid_world_estimate_bounds_its_construction(tracing):
    probe = GridWorld(80, 80)
    held = tracemalloc.get_traced_memory()[0]
    estimate = None
    with pytest.raises(SizeError) as refused:
        GridWorld(80, 80, memory_budget=1)
    estimate = refused.value.needed
    world, peak = traced(lambda: GridWorld(80, 80, memory_budget=int(estimate * 1.05)))
    assert world.n_states == probe.n_states
    assert peak - held <= estimate
    start = tracemalloc.get_traced_memory()[0]
    with pytest.raises(SizeError):
        traced(lambda: GridWorld(80, 80, memory_budget=estimate - 1))
    assert tracemalloc.get_traced_memory()[1] - start < estimate / 10  # refused before


@pytest.mark.parametrize("every_state", [False, True])
@pytest.mark.parametrize("side, h", [(40, 3), (70, 2)])
def test_the_solve_estimate_bounds_product_and_backward_induction(tracing, side, h,
                                                                  every_state):
    world = GridWorld(side, side)
    spec = SPEC.format(h=h)
    start = world.cell_of(1.5, 1.5)
    # a dry run gives the estimate: the model, the product, the solve's largest reservation
    estimate = solve_satisfaction(exact_product(world, spec), start,
                                  every_state=every_state).memory_bytes
    base = tracemalloc.get_traced_memory()[0] - model_bytes(world)  # everything but the model
    budget = int(estimate * 1.05)

    def solve():
        product = exact_product(world, spec, budget)
        return solve_satisfaction(product, start, every_state=every_state)

    result, peak = traced(solve)
    assert result.memory_bytes <= budget
    assert peak - base <= result.memory_bytes
    # just below: refused, and nothing past that budget was allocated
    with pytest.raises(SizeError, match="would need"):
        traced(lambda: solve_satisfaction(exact_product(world, spec, estimate - 1), start,
                                          every_state=every_state))
    assert tracemalloc.get_traced_memory()[1] - base <= estimate - 1


def test_the_reward_estimate_bounds_problem_3(tracing):
    world = GridWorld(50, 50)
    spec = SPEC.format(h=3)
    estimate = solve_reward(FlagMDP(world, spec), 2.0, world.cell_of(1.5, 1.5)).memory_bytes
    base = tracemalloc.get_traced_memory()[0] - model_bytes(world)
    budget = int(estimate * 1.05)
    result, peak = traced(lambda: solve_reward(FlagMDP(world, spec, budget), 2.0,
                                               world.cell_of(1.5, 1.5)))
    assert peak - base <= result.memory_bytes <= budget
    with pytest.raises(SizeError):
        solve_reward(FlagMDP(world, spec, estimate - 1), 2.0, world.cell_of(1.5, 1.5))
    assert tracemalloc.get_traced_memory()[1] - base <= estimate - 1


@pytest.mark.parametrize("memory", ["fmdp", "tau"])
def test_the_q_learning_estimate_bounds_its_tables(tracing, memory):
    from stlverify.learn import Constant, q_learning

    world = GridWorld(30, 30)
    spec = SPEC.format(h=2) if memory == "fmdp" else "F[0,6] G[0,1] (x>4 & y>4)"
    product = FlagMDP(world, spec) if memory == "fmdp" else TauMDP(world, spec)
    start = world.cell_of(1.5, 1.5)

    def learn(budget):
        return q_learning(product, 300, 2.0, 0.99, Constant(0.1), Constant(0.1), seed=0,
                          initial=start, memory_budget=budget)

    learn(None)  # the kernel compiled
    with pytest.raises(SizeError) as refused:
        learn(1)
    estimate = refused.value.needed
    base = tracemalloc.get_traced_memory()[0] - getattr(product, "memory_bytes", 0)
    result, peak = traced(lambda: learn(int(estimate * 1.05)))
    assert result.updates == 300 * (product.decomposition.T + 1)
    assert peak - base <= estimate
    start_bytes = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    with pytest.raises(SizeError):
        learn(estimate - 1)
    assert tracemalloc.get_traced_memory()[1] - start_bytes < estimate / 10


def test_the_tau_mdp_estimate_bounds_its_construction(tracing):
    world = GridWorld(12, 12)
    spec = "F[0,6] G[0,2] (x>4 & y>4)"
    with pytest.raises(SizeError) as refused:
        TauMDP(world, spec, memory_budget=1)
    estimate = refused.value.needed
    base = tracemalloc.get_traced_memory()[0]
    tau, peak = traced(lambda: TauMDP(world, spec, memory_budget=int(estimate * 1.05)))
    assert tau.n_states > 1000
    assert peak - base <= estimate
    with pytest.raises(SizeError):
        traced(lambda: TauMDP(world, spec, memory_budget=estimate - 1))


@pytest.mark.parametrize("side, spec, at", [
    (30, "F[0,12] G[0,3] (x>25 & y>25)", (15.5, 15.5)),
    (40, SPEC.format(h=2).replace("G[0,20]", "G[0,10]"), (1.5, 1.5)),
])
def test_the_unrolled_estimate_bounds_its_construction(tracing, side, spec, at):
    from stlverify.solve.unrolled import unrolled_product

    world = GridWorld(side, side)
    start = world.cell_of(*at)
    estimate = unrolled_product(world, spec, start).memory_bytes  # a dry run
    base = tracemalloc.get_traced_memory()[0] - model_bytes(world)
    unrolled, peak = traced(lambda: unrolled_product(world, spec, start, int(estimate * 1.05)))
    assert unrolled.n_transitions > 2000
    assert peak - base <= unrolled.memory_bytes == estimate
    del unrolled
    with pytest.raises(SizeError, match="would need"):
        traced(lambda: unrolled_product(world, spec, start, estimate - 1))
    assert tracemalloc.get_traced_memory()[1] - base <= estimate - 1


def test_the_tau_mdp_counts_what_it_holds_and_q_learning_starts_there(tracing):
    from stlverify.learn import Constant, q_learning

    world = GridWorld(12, 12)
    held_before = tracemalloc.get_traced_memory()[0]
    tau = TauMDP(world, "F[0,6] G[0,2] (x>4 & y>4)")
    held = tracemalloc.get_traced_memory()[0] - held_before + model_bytes(world)
    assert tau.n_states > 1000
    assert held <= tau.memory_bytes
    with pytest.raises(SizeError) as refused:
        q_learning(tau, 10, 2.0, 0.99, Constant(0.1), Constant(0.1), seed=0,
                   initial=world.cell_of(1.5, 1.5), memory_budget=1)
    # the learner's total starts from the τ-MDP's bytes and adds at least its Q-table
    assert refused.value.needed >= tau.memory_bytes + tau.n_states * tau.n_actions * 8


def test_the_rollout_estimate_bounds_the_simulation(tracing):
    from stlverify.learn.rollout import rollout, simulation_bytes
    from stlverify.solve.backward import max_satisfaction

    world = GridWorld(10, 10)
    spec = SPEC.format(h=3)
    start = world.cell_of(1.5, 1.5)
    best = max_satisfaction(world, spec, start)
    product = exact_product(world, spec)

    def run(n, budget):
        return rollout(world, spec, best.policy, n=n, seed=0, initial=start, product=product,
                       memory_budget=budget)

    run(50, 2**30)  # caches filled
    n = 8000
    with pytest.raises(SizeError) as refused:
        run(n, 1)
    estimate = refused.value.needed
    assert estimate == product.memory_bytes + simulation_bytes(spec, n)
    base = tracemalloc.get_traced_memory()[0] - product.memory_bytes
    result, peak = traced(lambda: run(n, int(estimate * 1.05)))
    assert result.trajectories.shape == (n, 24)
    assert peak - base <= estimate
    del result
    start_bytes = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    with pytest.raises(SizeError):
        run(n, estimate - 1)
    assert tracemalloc.get_traced_memory()[1] - start_bytes < estimate / 10
