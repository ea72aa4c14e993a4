"""Roll-outs of "automaton" policies (any bounded formula): stlverify.learn.rollout.

The estimate is compared with the exact value of the policy (the solver's, itself checked by
expectimax in tests/solve) within a 99.9% interval; each trajectory's verdict with ``satisfies``
on it; the actions taken with the policy fed the monitor's run on the trajectory.
"""

from __future__ import annotations

import numpy as np
import pytest

from stlverify.errors import FragmentError, PolicyError, RolloutError
from stlverify.learn.rollout import rollout
from stlverify.mdp.gridworld import GridWorld
from stlverify.policy import Policy
from stlverify.problem import Problem
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import evaluate_probability, solve_probability
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies

RESPONSE = "G[0,10] (x > 1 -> F[0,3] y > 2)"


@pytest.fixture(scope="module")
def world():
    return GridWorld(6, 6)


def test_the_estimate_of_a_random_policy_contains_its_exact_value(world):
    # the optimum with 90 % of its entries replaced by random actions: a probability well
    # inside (0, 1), so the interval can miss
    product = AutomatonProduct(world, RESPONSE)
    start = world.cell_of(2.5, 2.5)
    rng = np.random.default_rng(3)
    actions = np.array(solve_probability(product, start).policy.actions)
    spoiled = rng.random(actions.shape) < 0.9
    actions[spoiled] = rng.integers(0, 9, size=int(spoiled.sum()))
    policy = Policy("automaton", actions)
    exact = evaluate_probability(product, policy, start)
    assert 0.05 < exact < 0.95
    result = rollout(world, RESPONSE, policy, 4000, seed=1, initial=start, confidence=0.999)
    assert result.contains(exact)
    # and each verdict is STL's on the trajectory's own signal
    formula = parse(RESPONSE)
    for trajectory, verdict in zip(result.trajectories[:50], result.satisfied[:50]):
        signal = {name: values[trajectory] for name, values in world.signal.items()}
        assert verdict == satisfies(formula, signal)


def test_the_policy_is_fed_the_monitor_state_of_the_trajectory_so_far(world):
    # a deterministic grid (no slip) makes each move the action's: the path shows the actions
    exact = GridWorld(6, 6, p_intended=1.0)
    product = AutomatonProduct(exact, RESPONSE)
    T = product.horizon
    actions = np.random.default_rng(4).integers(0, 9, size=(T, *product.shape))
    policy = Policy("automaton", actions)
    result = rollout(exact, RESPONSE, policy, 5, seed=0, initial=exact.cell_of(2.5, 2.5))
    truth = product.labelling.truth
    for path in result.trajectories:
        states, _ = product.monitor.run(truth[path[:-1]])  # after s_0 … s_{t−1}, t = 0 … T
        for t in range(T):
            action = int(actions[t, path[t], states[t]])
            assert exact.step(np.array([path[t]]), np.array([action]),
                              np.random.default_rng(0))[0] == path[t + 1]


def test_problem_rolls_out_automaton_policies_for_any_formula(world):
    start = world.cell_of(1.5, 1.5)
    general = Problem(world, "F[0,5] (x>1 U[0,2] y>2)", start)
    best = general.max_probability()
    ours = general.rollout(best.policy, 300, seed=2)
    theirs = rollout(world, general.formula, best.policy, 300, seed=2, initial=start)
    assert np.array_equal(ours.trajectories, theirs.trajectories)
    assert ours.successes == theirs.successes
    fragment = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", start)
    learned = fragment.q_learning(500, seed=0, on="automaton")
    assert fragment.rollout(learned.policy, 200, seed=0).n == 200


def test_a_mismatched_product_or_policy_is_refused(world):
    product = AutomatonProduct(world, "F[0,2] x > 1")
    policy = Policy("automaton", np.zeros(product.shape, int))
    with pytest.raises(RolloutError, match="built for"):
        rollout(world, "F[0,3] x > 1", policy, 5, initial=0, product=product)
    with pytest.raises(RolloutError, match="reads an AutomatonProduct"):
        rollout(world, "F[0,2] x > 1", policy, 5, initial=0, product="product")
    with pytest.raises(PolicyError, match="expected an action table of shape"):
        rollout(world, "F[0,2] x > 1", Policy("automaton", np.zeros((36, 2), int)), 5,
                initial=0)
    # a policy of another memory still needs the fragment
    with pytest.raises(FragmentError):
        rollout(world, "F[0,2] x > 1", Policy("exact", np.zeros((36, 2), int)), 5, initial=0)
