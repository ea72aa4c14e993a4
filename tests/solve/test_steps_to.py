"""``steps_to``, the step-bounded Prob0 analysis the engine prunes its layers with, against a
breadth-first search over the dense model written out here.

Three ways the engine reads a model's graph: a Storm-built :class:`ChoiceMDP` (each state's
choices consecutive, in the order of states), a ChoiceMDP whose choices are numbered in any
order, and a plain :class:`MDP`'s matrices. Each must give every state's fewest steps to the
goal, ``limit + 1`` beyond the limit, on models whose states are sometimes near, sometimes
far and sometimes cut off from the goal.
"""

from __future__ import annotations

import numpy as np
import pytest

from stlverify.mdp.choices import ChoiceMDP
from stlverify.mdp.model import MDP
from stlverify.product.reachable import steps_to


def fewest_steps(P: np.ndarray, goal: np.ndarray, limit: int) -> list[int]:
    """The definition, state by state: the first k with a goal state among the states some
    actions reach in exactly k steps (0 for a goal state), else limit + 1."""
    A, S, _ = P.shape
    out = []
    for s in range(S):
        reached, k = {s}, 0
        while not any(goal[r] for r in reached) and k <= limit:
            reached = {int(r) for q in reached for a in range(A) for r in np.flatnonzero(P[a, q])}
            k += 1
        out.append(min(k, limit + 1))
    return out


def choice_model(rng, S: int, A: int, storm_order: bool):
    """A random (A, S, S) model with disabled actions, as a ChoiceMDP whose choices go state
    by state (as Storm numbers them) or in a random order; supports of 1–2 states, so that
    distances spread out."""
    P = np.zeros((A, S, S))
    enabled = rng.random((S, A)) < 0.6
    enabled[np.arange(S), rng.integers(0, A, S)] = True
    pairs = [(a, s) for s in range(S) for a in range(A) if enabled[s, a]]
    order = np.arange(len(pairs)) if storm_order else rng.permutation(len(pairs))
    choice_of = np.full((A, S), -1, np.int64)
    branches, targets, probabilities = [0], [], []
    for c, k in enumerate(order):
        a, s = pairs[k]
        choice_of[a, s] = c
        support = np.sort(rng.choice(S, rng.integers(1, 3), replace=False))
        weights = rng.random(len(support)) + 0.1
        weights /= weights.sum()
        P[a, s, support] = weights
        targets += support.tolist()
        probabilities += weights.tolist()
        branches.append(len(targets))
    model = ChoiceMDP(choice_of, np.array(branches, np.int32), np.array(targets, np.int32),
                      np.array(probabilities), {}, tuple(f"a{i}" for i in range(A)))
    return P, model


@pytest.mark.parametrize("layout", ["storm", "shuffled", "matrices"])
def test_steps_to_is_the_fewest_steps_to_the_goal(layout):
    rng = np.random.default_rng(20261222)
    far = cut = 0  # models with a state 2 or more steps away, and with one beyond the limit
    for _ in range(40):
        S, A = int(rng.integers(3, 14)), int(rng.integers(1, 4))
        P, model = choice_model(rng, S, A, storm_order=layout == "storm")
        if layout == "matrices":
            model = MDP([P[a] for a in range(A)], {})  # (a zero row: the action disabled)
        goal = np.zeros(S, bool)
        goal[rng.choice(S, int(rng.integers(0, 3)), replace=False)] = True
        limit = int(rng.integers(0, 7))
        expected = fewest_steps(P, goal, limit)
        assert steps_to(model, goal, limit).tolist() == expected
        far += any(2 <= k <= limit for k in expected)
        cut += max(expected) == limit + 1
    assert far >= 12 and cut >= 12, (far, cut)
