"""ChoiceMDP, Storm's layout of choices and branches, against the dense model it stores.

Random models with disabled actions, their choices numbered in a random order (Storm's order
is by state, but nothing may rely on it): the rows a reachable solver reads, the per-action
matrices and the enabled mask all equal those of the dense ``(A, S, S)`` array, entry by
entry, and equal what a plain :class:`MDP` of the same array answers.
"""

from __future__ import annotations

import numpy as np
import pytest

from stlverify.mdp.choices import ChoiceMDP
from stlverify.mdp.model import MDP


def random_model(rng, S, A):
    """A dense (A, S, S) array with some actions disabled, and its choice arrays."""
    P = np.zeros((A, S, S))
    enabled = rng.random((S, A)) < 0.6
    enabled[np.arange(S), rng.integers(0, A, S)] = True  # every state offers an action
    pairs = [(a, s) for s in range(S) for a in range(A) if enabled[s, a]]
    order = rng.permutation(len(pairs))  # choice numbers in a random order
    choice_of = np.full((A, S), -1, np.int64)
    branches, targets, probabilities = [0], [], []
    for c, k in enumerate(order):
        a, s = pairs[k]
        choice_of[a, s] = c
        support = np.sort(rng.choice(S, rng.integers(1, min(S, 4) + 1), replace=False))
        weights = rng.random(len(support)) + 0.1
        weights /= weights.sum()
        P[a, s, support] = weights
        targets += support.tolist()
        probabilities += weights.tolist()
        branches.append(len(targets))
    model = ChoiceMDP(choice_of, np.array(branches), np.array(targets),
                      np.array(probabilities), {"x": np.arange(S, dtype=float)},
                      tuple(f"a{i}" for i in range(A)), initial=0)
    return P, enabled, model


@pytest.mark.parametrize("seed", range(8))
def test_the_rows_and_matrices_are_the_dense_models(seed):
    rng = np.random.default_rng(seed)
    S, A = int(rng.integers(2, 9)), int(rng.integers(2, 4))
    P, enabled, model = random_model(rng, S, A)
    assert model.enabled.tolist() == enabled.tolist()
    assert model.n_transitions == int((P > 0).sum())
    plain = MDP([P[a] for a in range(A)], {"x": np.arange(S, dtype=float)},
                actions=[f"a{i}" for i in range(A)], initial=0)
    for _ in range(5):
        states = rng.choice(S, rng.integers(1, S + 1), replace=True)
        rows = model.rows(states)
        reference = plain.rows(states)
        assert rows.states.tolist() == states.tolist()
        assert rows.enabled.tolist() == enabled[states].tolist()
        for i, s in enumerate(states):
            successors = rows.successors[i][rows.successors[i] >= 0]
            assert successors.tolist() == np.flatnonzero(P[:, s].sum(axis=0) > 0).tolist()
            for a in range(A):
                got = np.zeros(S)
                got[successors] = rows.probabilities[i, a, :len(successors)]
                assert got.tolist() == P[a, s].tolist()
                assert not rows.probabilities[i, a, len(successors):].any()
        assert rows.successors.tolist() == reference.successors.tolist()
        assert rows.probabilities.tolist() == reference.probabilities.tolist()
    assert not model.transitions_built  # the rows were read without building matrices
    for a in range(A):
        assert model.transition_matrix(f"a{a}").toarray().tolist() == P[a].tolist()
    assert (~enabled).any()  # an action a state does not offer: its row is empty
