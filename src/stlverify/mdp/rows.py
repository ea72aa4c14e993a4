"""The transitions out of a few states of a model, padded into dense arrays.

Solvers that visit only the states reachable from an initial state (docs/semantics.md,
"Implicit product") ask a model for the rows of the states they reach, a batch at a time, and
never for its whole transition matrices. A batch is a :class:`Rows`: for each asked state the
union of its actions' successors, ascending, padded with ``-1`` to a common width ``D``, and
each action's probability of each of them. :meth:`stlverify.mdp.MDP.rows` reads them from the
CSR matrices; :meth:`stlverify.mdp.GridWorld.rows` computes them from the grid's geometry
without building any matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Rows", "csr_rows", "padded_rows", "rows_bytes"]


@dataclass(frozen=True, eq=False)
class Rows:
    """The transitions out of a batch of states.

    Attributes
    ----------
    states : ndarray of int64, shape ``(n,)``
        The states asked for, in the order asked.
    successors : ndarray of int64, shape ``(n, D)``
        Row i: the states some action reaches from ``states[i]`` with positive probability,
        ascending, then ``-1`` up to the width ``D`` (the widest row of the batch).
    probabilities : ndarray of float64, shape ``(n, A, D)``
        ``P_a(states[i], successors[i, d])``; 0 at the padding.
    enabled : ndarray of bool, shape ``(n, A)``
        Whether action a has transitions from ``states[i]`` (docs/semantics.md, "Model
        files": an action without transitions from a state is not offered there).
    """

    states: np.ndarray
    successors: np.ndarray
    probabilities: np.ndarray
    enabled: np.ndarray

    @property
    def width(self) -> int:
        """``D``, the padded row width."""
        return self.successors.shape[1]

    @property
    def nbytes(self) -> int:
        """Bytes the batch holds."""
        return sum(array.nbytes for array in (self.states, self.successors, self.probabilities,
                                              self.enabled))


def rows_bytes(n_states: int, n_actions: int, width: int) -> int:
    """Bytes a :class:`Rows` batch of `n_states` rows of `width` holds."""
    return n_states * (8 + width * 8 + n_actions * width * 8 + n_actions)


def padded_rows(
    states: np.ndarray, targets: np.ndarray, weights: np.ndarray, n_actions: int,
    action_of: np.ndarray,
) -> Rows:
    """Pad per-state candidate transitions into a :class:`Rows` batch.

    Parameters
    ----------
    states : ndarray of int64, shape ``(n,)``
    targets : ndarray of int64, shape ``(n, K)``
        Column k: the next state of candidate transition k from each state (duplicates are
        summed; ``-1`` for none).
    weights : ndarray of float64, shape ``(n, K)``
        Their probabilities (0 for none).
    n_actions : int
    action_of : ndarray of int64, shape ``(K,)``
        The action of each candidate column.

    Examples
    --------
    >>> import numpy as np
    >>> rows = padded_rows(np.array([0]), np.array([[1, 0, 1]]), np.array([[0.5, 0.5, 1.0]]),
    ...                    2, np.array([0, 0, 1]))
    >>> rows.successors.tolist(), rows.probabilities.tolist(), rows.enabled.tolist()
    ([[0, 1]], [[[0.5, 0.5], [0.0, 1.0]]], [[True, True]])
    """
    n = len(states)
    present = weights > 0
    # the union of each row's targets, ascending, padded with -1: sort with absent targets
    # last, then drop repeats
    big = np.iinfo(np.int64).max
    keyed = np.where(present, targets, big)
    ordered = np.sort(keyed, axis=1)
    repeat = np.zeros_like(present)
    repeat[:, 1:] = ordered[:, 1:] == ordered[:, :-1]
    keep = (ordered != big) & ~repeat
    width = max(int(keep.sum(axis=1).max(initial=0)), 1)
    successors = np.full((n, width), -1, np.int64)
    slot_of = np.cumsum(keep, axis=1) - 1
    row_index = np.broadcast_to(np.arange(n)[:, None], keep.shape)
    successors[row_index[keep], slot_of[keep]] = ordered[keep]
    # the slot of each candidate in its row's union: how many union members are smaller
    union = np.where(successors >= 0, successors, big)
    slot = (union[:, None, :] < targets[:, :, None]).sum(axis=2)
    action = np.broadcast_to(np.asarray(action_of, np.int64)[None, :], targets.shape)
    row = np.broadcast_to(np.arange(n)[:, None], targets.shape)
    flat = ((row * n_actions + action) * width + slot)[present]
    # bincount adds a cell's candidates in input order: row by row, candidates ascending
    probabilities = np.bincount(flat, weights=weights[present],
                                minlength=n * n_actions * width).reshape(n, n_actions, width)
    enabled = np.zeros(n * n_actions, bool)
    enabled[(row * n_actions + action)[present]] = True
    enabled = enabled.reshape(n, n_actions)
    return Rows(np.asarray(states, np.int64), successors, probabilities, enabled)


def csr_rows(transitions, states: np.ndarray) -> Rows:
    """The rows of `states` read from per-action CSR matrices.

    Parameters
    ----------
    transitions : sequence of scipy.sparse.csr_matrix
        ``P_a``, each ``(S, S)``, sorted indices.
    states : ndarray of int

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> P = [sp.csr_matrix(np.array([[0.5, 0.5], [0.0, 1.0]])), sp.csr_matrix((2, 2))]
    >>> rows = csr_rows(P, np.array([1, 0]))
    >>> rows.successors.tolist(), rows.enabled.tolist()
    ([[1, -1], [0, 1]], [[True, False], [True, False]])
    """
    states = np.asarray(states, np.int64)
    columns, weights, action_of = [], [], []
    for a, matrix in enumerate(transitions):  # a loop over actions
        start = matrix.indptr[states].astype(np.int64)
        degree = matrix.indptr[states + 1].astype(np.int64) - start
        width = int(degree.max(initial=0))
        offsets = np.arange(width)
        inside = offsets[None, :] < degree[:, None]
        position = np.where(inside, start[:, None] + offsets[None, :], 0)
        if matrix.nnz:
            columns.append(np.where(inside, matrix.indices[position], -1).astype(np.int64))
            weights.append(np.where(inside, matrix.data[position], 0.0))
        else:
            columns.append(np.full((len(states), width), -1, np.int64))
            weights.append(np.zeros((len(states), width)))
        action_of.append(np.full(width, a, np.int64))
    return padded_rows(states, np.concatenate(columns, axis=1), np.concatenate(weights, axis=1),
                       len(transitions), np.concatenate(action_of))
