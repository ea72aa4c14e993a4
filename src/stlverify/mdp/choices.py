"""An MDP kept as Storm keeps it: states, their choices, each choice's branches.

A model built by Storm (:mod:`stlverify.mdp.prism`) arrives as three offset arrays, the layout
of Storm's sparse matrix: ``choice_of[a, s]`` names the choice of action ``a`` in state ``s``
(or -1), ``branches[c] : branches[c + 1]`` are that choice's entries in ``targets`` and
``probabilities``. :class:`ChoiceMDP` answers the solvers from these arrays: :meth:`rows`
reads the batch of reached states a solver asks for, and the per-action CSR matrices of
:attr:`MDP.transitions` are built only when something reads them (which also imports SciPy:
a solve over the reachable states needs neither).

Examples
--------
>>> import numpy as np
>>> mdp = ChoiceMDP(
...     choice_of=np.array([[0, 2], [1, -1]]),         # a0 in both states, a1 only in state 0
...     branches=np.array([0, 2, 3, 4]),
...     targets=np.array([0, 1, 1, 1]),
...     probabilities=np.array([0.5, 0.5, 1.0, 1.0]),
...     valuations={"x": [0.0, 1.0]}, actions=("a0", "a1"), initial=0)
>>> mdp.enabled.tolist(), mdp.n_transitions, mdp.transitions_built
([[True, True], [True, False]], 4, False)
>>> mdp.rows(np.array([0])).probabilities.tolist()
[[[0.5, 0.5], [0.0, 1.0]]]
>>> mdp.transition_matrix("a0").toarray().tolist()
[[0.5, 0.5], [0.0, 1.0]]
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from stlverify.errors import ModelError
from stlverify.lazy import lazy_module
from stlverify.mdp.model import MDP, ROW_SUM_TOLERANCE, freeze_matrix
from stlverify.mdp.rows import Rows, padded_rows

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = ["ChoiceMDP"]


class ChoiceMDP(MDP):
    """An :class:`MDP` stored by choices (see the module docstring).

    Parameters
    ----------
    choice_of : int array of shape (A, S)
        The choice of action ``a`` in state ``s``, or -1 where the state does not offer it;
        every state offers at least one action.
    branches : int array of shape (C + 1,)
        Offsets of each choice's entries, ascending from 0.
    targets : int array of shape (B,)
        The next state of each entry; within a choice ascending and without repeats.
    probabilities : float array of shape (B,)
        Positive; each choice's sum 1 within :data:`~stlverify.mdp.model.ROW_SUM_TOLERANCE`.
    valuations, actions, initial, state_names
        As for :class:`MDP`.

    Notes
    -----
    The arrays are taken as they are, not copied: the model's are read-only views of them.

    Raises
    ------
    ModelError
        For arrays of the wrong shapes, a state without an action, or a choice whose
        probabilities do not sum to 1.
    """

    def __init__(
        self,
        choice_of: np.ndarray,
        branches: np.ndarray,
        targets: np.ndarray,
        probabilities: np.ndarray,
        valuations: Mapping[str, Any],
        actions: Sequence[str],
        initial: int | None = None,
        state_names: Sequence[str] | None = None,
    ) -> None:
        choice_of = np.asarray(choice_of)
        if choice_of.ndim != 2 or choice_of.shape[0] != len(actions) or choice_of.shape[1] < 1:
            raise ModelError(f"choice_of: expected shape ({len(actions)}, S), got "
                             f"{choice_of.shape}")
        self._choice_of = _frozen(choice_of)
        self._branches = _frozen(np.asarray(branches))
        self._targets = _frozen(np.asarray(targets))
        self._probabilities = _frozen(np.asarray(probabilities, np.float64))
        C = self._branches.size - 1
        if (C < 1 or self._branches[0] != 0 or self._branches[-1] != self._targets.size
                or self._probabilities.size != self._targets.size
                or int(choice_of.max()) >= C):
            raise ModelError("branches, targets, probabilities: offsets and entries disagree")
        self._built: tuple[Any, ...] | None = None
        self._setup(None, valuations, actions, initial, state_names)
        enabled = (self._choice_of >= 0).T.copy()
        lonely = np.flatnonzero(~enabled.any(axis=1))
        if lonely.size:
            raise ModelError(f"state {int(lonely[0])} has no enabled action")
        sums = np.add.reduceat(self._probabilities, self._branches[:-1].astype(np.int64))
        bad = ~(np.abs(sums - 1.0) <= ROW_SUM_TOLERANCE) | (np.diff(self._branches) == 0)
        if bad.any():
            c = int(np.argmax(bad))
            raise ModelError(f"choice {c} sums to {float(sums[c]):.12g}, expected 1 "
                             "(tolerance 1e-9)")
        enabled.flags.writeable = False
        self._enabled = enabled
        self._all_enabled = bool(enabled.all())

    @property
    def n_states(self) -> int:
        """``S``, the number of states."""
        return self._choice_of.shape[1]

    @property
    def n_actions(self) -> int:
        """``A``, the number of actions."""
        return self._choice_of.shape[0]

    @property
    def n_transitions(self) -> int:
        """The number of positive probabilities ``P_a[s, s']``, summed over actions."""
        return int(self._targets.size)

    @property
    def transitions_built(self) -> bool:
        """Whether the per-action CSR matrices exist yet (they are built on first use)."""
        return self._built is not None

    @property
    def _transitions(self) -> tuple[Any, ...]:
        # MDP's methods read the matrices here: built once, on the first read
        if self._built is None:
            self._built = tuple(self._matrix(a) for a in range(self.n_actions))
        return self._built

    @_transitions.setter
    def _transitions(self, matrices) -> None:
        self._built = None if matrices is None else tuple(matrices)

    def _matrix(self, a: int):
        S = self.n_states
        choice = self._choice_of[a]
        states = np.flatnonzero(choice >= 0)
        chosen = choice[states].astype(np.int64)
        starts = self._branches[chosen].astype(np.int64)
        lengths = self._branches[chosen + 1].astype(np.int64) - starts
        indptr = np.zeros(S + 1, np.int64)
        indptr[states + 1] = lengths
        np.cumsum(indptr, out=indptr)
        # each chosen choice's range of entries, concatenated
        taken = np.arange(int(indptr[-1]), dtype=np.int64) + np.repeat(
            starts - indptr[states], lengths)
        index = np.int32 if max(S, taken.size) < 2**31 - 1 else np.int64
        matrix = sp.csr_matrix(
            (self._probabilities[taken], self._targets[taken].astype(index),
             indptr.astype(index)), shape=(S, S))
        if not matrix.has_canonical_format:
            matrix.sum_duplicates()
        freeze_matrix(matrix)
        return matrix

    def rows(self, states: np.ndarray) -> Rows:
        """The transitions out of `states`, read from the choices (no matrix is built).

        Examples
        --------
        >>> mdp = ChoiceMDP(np.array([[0, 1]]), np.array([0, 2, 3]), np.array([0, 1, 1]),
        ...                 np.array([0.25, 0.75, 1.0]), {}, ("go",))
        >>> rows = mdp.rows(np.array([1, 0]))
        >>> rows.successors.tolist(), rows.probabilities.tolist()
        ([[1, -1], [0, 1]], [[[1.0, 0.0]], [[0.25, 0.75]]])
        """
        states = np.asarray(states, np.int64)
        columns, weights, action_of = [], [], []
        for a in range(self.n_actions):  # a loop over actions
            choice = self._choice_of[a][states].astype(np.int64)
            offered = choice >= 0
            choice = np.where(offered, choice, 0)
            start = self._branches[choice].astype(np.int64)
            degree = np.where(offered, self._branches[choice + 1].astype(np.int64) - start, 0)
            width = int(degree.max(initial=0))
            offsets = np.arange(width)
            inside = offsets[None, :] < degree[:, None]
            position = np.where(inside, start[:, None] + offsets[None, :], 0)
            columns.append(np.where(inside, self._targets[position], -1).astype(np.int64))
            weights.append(np.where(inside, self._probabilities[position], 0.0))
            action_of.append(np.full(width, a, np.int64))
        return padded_rows(states, np.concatenate(columns, axis=1),
                           np.concatenate(weights, axis=1), self.n_actions,
                           np.concatenate(action_of))

    def __setstate__(self, state: dict[str, Any]) -> None:
        for name in ("_choice_of", "_branches", "_targets", "_probabilities"):
            state[name].flags.writeable = False
        super().__setstate__(state)


def _frozen(array: np.ndarray) -> np.ndarray:
    """A read-only view of `array` (taken, not copied)."""
    view = array.view()
    view.flags.writeable = False
    return view
