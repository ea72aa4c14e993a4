"""ChoiceMDP, Storm's layout of choices and branches, against the dense model it stores.

Random models with disabled actions, their choices numbered in a random order (Storm's order
is by state, but nothing may rely on it): the rows a reachable solver reads, the per-action
matrices and the enabled mask all equal those of the dense ``(A, S, S)`` array, entry by
entry, and equal what a plain :class:`MDP` of the same array answers.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import choice_model

from stlverify.mdp.model import MDP


@pytest.mark.parametrize("seed", range(8))
def test_the_rows_and_matrices_are_the_dense_models(seed):
    rng = np.random.default_rng(seed)
    S, A = int(rng.integers(2, 9)), int(rng.integers(2, 4))
    P, enabled, model = choice_model(rng, S, A)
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
