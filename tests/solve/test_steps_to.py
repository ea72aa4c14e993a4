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
from conftest import choice_model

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


@pytest.mark.parametrize("layout", ["storm", "shuffled", "matrices"])
def test_steps_to_is_the_fewest_steps_to_the_goal(layout):
    rng = np.random.default_rng(20261222)
    far = cut = 0  # models with a state 2 or more steps away, and with one beyond the limit
    for _ in range(40):
        S, A = int(rng.integers(3, 14)), int(rng.integers(1, 4))
        P, _, model = choice_model(rng, S, A, storm_order=layout == "storm", max_support=2)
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


def test_a_search_reads_every_row_at_once_only_where_the_budget_leaves_room():
    """LocalModel.expand(layers_left=) reads every state's rows in one batch where that is
    cheaper, but not past half of what the budget has left: a search that meets few states
    of a large model keeps to the rows it meets."""
    from stlverify.budget import MemoryBudget
    from stlverify.product.reachable import LocalModel

    rng = np.random.default_rng(7)
    _, _, model = choice_model(rng, 400, 3, storm_order=True)
    classes = np.zeros(model.n_states, np.int64)
    roomy = LocalModel(model, classes, 1, MemoryBudget(2**30))
    roomy.add(np.array([0]))
    roomy.expand(np.array([0]), layers_left=100)
    assert roomy.expanded[: roomy.n_local].all() and roomy.n_local == model.n_states
    tight = LocalModel(model, classes, 1, MemoryBudget(300_000))
    tight.add(np.array([0]))
    tight.expand(np.array([0]), layers_left=100)
    assert int(tight.expanded.sum()) == 1 and tight.n_local < model.n_states
    few = LocalModel(model, classes, 1, MemoryBudget(2**30))
    few.add(np.array([0]))
    few.expand(np.array([0]), layers_left=3)  # 3 layers left: 300 rows at most, 399 unread
    assert int(few.expanded.sum()) == 1
