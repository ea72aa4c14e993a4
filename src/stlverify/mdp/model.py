"""Finite Markov decision processes: one sparse transition matrix per action, and state valuations.

An :class:`MDP` has ``S`` states and ``A`` actions. Action ``a`` moves state ``s`` to state
``s'`` with probability ``P_a[s, s']``, stored as one ``scipy.sparse.csr_matrix`` of shape
``(S, S)`` per action. An action is *disabled* in state ``s`` exactly when its row ``P_a[s]`` is
empty (:attr:`MDP.enabled`); every other row sums to 1, and every state has an enabled action
(docs/semantics.md, "Model files"). Every state carries a *valuation*: named real variables (for a grid world,
the cell's centroid ``x``, ``y``), which are the signal STL predicates read. The model knows
nothing of formulas; :attr:`MDP.signal` hands the valuations to whoever evaluates them.

An MDP is immutable: its arrays are read-only, and validation happens once, in the constructor.
"""

from __future__ import annotations

import copy
import math
import numbers
import operator
from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np

from stlverify.lazy import lazy_module
from stlverify.errors import ModelError
from stlverify.mdp.rows import Rows, csr_rows

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = ["DEADLOCKS", "MDP", "ROW_SUM_TOLERANCE"]

#: How far a row of a transition matrix may sum from 1 (absolute); docs/semantics.md, "Model files".
ROW_SUM_TOLERANCE = 1e-9
_TOLERANCE_TEXT = "1e-9"

#: What a state without an enabled action may be: an error, or Storm's self-loop under action 0.
DEADLOCKS = ("error", "self-loop")


class MDP:
    """A finite Markov decision process with named actions and valued states.

    Parameters
    ----------
    transitions : sequence of A matrices, each of shape (S, S)
        ``transitions[a][s, s']`` is the probability that action ``a`` moves state ``s`` to
        ``s'``. Sparse matrices (any scipy format) or dense arrays; a dense ``(A, S, S)`` array
        works too. A row with no positive entry means that the action is disabled in that state;
        every other row must sum to 1 within :data:`ROW_SUM_TOLERANCE`.
    valuations : mapping of str to array of shape (S,)
        The state valuations, variable name -> one finite real value per state.
    actions : sequence of A str, optional
        Action names, unique; default ``"a0"``, ``"a1"``, ...
    initial : int, optional
        The initial state, if the model has one.
    state_names : sequence of S str, optional
        Unique state names.
    deadlocks : {"error", "self-loop"}, keyword-only
        What a state without any enabled action (a deadlock) is: a :class:`ModelError`
        (default), or, Storm's convention, a state where action 0 loops back with probability 1.

    Raises
    ------
    ModelError
        If anything is invalid. The message names the first bad entry, checking the transition
        matrices in order of action, then state (row), then next state (column); a row's entries
        are checked before its sum. A deadlock is reported last, naming the first such state.

    See Also
    --------
    MDP.from_dense, MDP.from_transitions, stlverify.mdp.GridWorld, stlverify.mdp.load_model

    Examples
    --------
    Two states; ``go`` moves from state 0 to state 1 with probability 0.9:

    >>> mdp = MDP(
    ...     [[[0.1, 0.9], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]],
    ...     {"x": [0.0, 1.0]},
    ...     actions=["go", "wait"],
    ...     initial=0,
    ... )
    >>> mdp
    MDP(n_states=2, actions=('go', 'wait'), n_transitions=5, variables=('x',), initial=0)
    >>> mdp.transitions[0].toarray()
    array([[0.1, 0.9],
           [0. , 1. ]])
    >>> mdp.signal["x"]
    array([0., 1.])

    An empty row disables the action in that state; :attr:`enabled` tells which are enabled:

    >>> mdp = MDP([[[0.0, 1.0], [0.0, 1.0]], [[0.0, 0.0], [0.0, 1.0]]], {}, actions=["go", "wait"])
    >>> mdp.enabled
    array([[ True, False],
           [ True,  True]])

    Invalid models are refused, naming the first bad entry:

    >>> MDP([[[0.5, 0.4], [0.0, 1.0]]], {"x": [0.0, 1.0]})
    Traceback (most recent call last):
    ...
    stlverify.errors.ModelError: row (state 0, action 'a0') sums to 0.9, expected 1 (tolerance 1e-9)

    A state without an enabled action is refused, unless a self-loop is asked for:

    >>> MDP([[[0.0, 1.0], [0.0, 0.0]]], {})
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    stlverify.errors.ModelError: state 1 has no enabled action (every action's row is empty)...
    >>> MDP([[[0.0, 1.0], [0.0, 0.0]]], {}, deadlocks="self-loop").transitions[0].toarray()
    array([[0., 1.],
           [0., 1.]])
    """

    def __init__(
        self,
        transitions: Sequence[Any],
        valuations: Mapping[str, Any],
        actions: Sequence[str] | None = None,
        initial: int | None = None,
        state_names: Sequence[str] | None = None,
        *,
        deadlocks: str = "error",
    ) -> None:
        matrices = _convert_transitions(transitions)
        self._setup(matrices, valuations, actions, initial, state_names, deadlocks)

    def _setup(
        self,
        matrices: list[sp.csr_matrix],
        valuations: Mapping[str, Any],
        actions: Sequence[str] | None,
        initial: int | None,
        state_names: Sequence[str] | None,
        deadlocks: str = "error",
    ) -> None:
        """Validate and store freshly converted CSR matrices (owned by this object from now on)."""
        if deadlocks not in DEADLOCKS:
            raise ModelError(
                f"deadlocks: expected one of {', '.join(map(repr, DEADLOCKS))}, got "
                f"{describe(deadlocks)}"
            )
        if matrices is None:  # a subclass that builds its matrices on first use
            n_states, n_actions = self.n_states, self.n_actions
        else:
            n_states, n_actions = matrices[0].shape[0], len(matrices)
        action_names = check_action_names(actions, n_actions)
        if matrices is not None:
            for matrix in matrices:
                matrix.eliminate_zeros()  # a row of zeros is an empty row: a disabled action
            _check_probabilities(matrices, action_names)
        self._actions = action_names
        self._action_index = {name: a for a, name in enumerate(action_names)}
        self._valuations = _check_valuations(valuations, n_states)
        self._signal = MappingProxyType(self._valuations)
        self._state_names = check_state_names(state_names, n_states)
        self._initial = check_state_index(initial, n_states, "initial state", optional=True)
        if matrices is None:  # such a subclass (the grid world) offers every action everywhere
            enabled = np.ones((n_states, n_actions), bool)
        else:
            enabled = self._fix_deadlocks(matrices, deadlocks)
            for matrix in matrices:
                freeze_matrix(matrix)
        enabled.flags.writeable = False
        self._transitions = None if matrices is None else tuple(matrices)
        self._enabled = enabled
        self._all_enabled = bool(enabled.all())
        self._adjacency: sp.csr_matrix | None = None
        self._cumulative: list[np.ndarray | None] = [None] * n_actions

    def _fix_deadlocks(self, matrices: list[sp.csr_matrix], deadlocks: str) -> np.ndarray:
        """The ``(S, A)`` mask of `matrices`; a state with no enabled action is a
        :class:`ModelError`, or with ``deadlocks="self-loop"`` gets a self-loop under action 0
        (Storm's convention), written into ``matrices[0]``."""
        enabled = _enabled_of(matrices)
        deadlocked = np.flatnonzero(~enabled.any(axis=1))
        if deadlocked.size and deadlocks == "error":
            s = int(deadlocked[0])
            name = "" if self._state_names is None else f" ({self._state_names[s]!r})"
            more = f" (and {deadlocked.size - 1} more)" if deadlocked.size > 1 else ""
            raise ModelError(
                f"state {s}{name}{more} has no enabled action (every action's row is empty), "
                f"expected at least one; deadlocks='self-loop' gives such states a self-loop "
                f"under action {self._actions[0]!r}"
            )
        if deadlocked.size:  # Storm's convention: action 0 loops with probability 1
            loops = sp.csr_matrix(
                (np.ones(deadlocked.size), (deadlocked, deadlocked)), shape=matrices[0].shape
            )
            matrices[0] = (matrices[0] + loops).tocsr()
            matrices[0].sort_indices()
            enabled[deadlocked, 0] = True
        return enabled

    # ----------------------------------------------------------------------------------------
    # Other constructors

    @staticmethod
    def from_dense(
        P: Any,
        valuations: Mapping[str, Any],
        actions: Sequence[str] | None = None,
        initial: int | None = None,
        state_names: Sequence[str] | None = None,
        *,
        deadlocks: str = "error",
    ) -> MDP:
        """Build an MDP from a dense array of transition probabilities.

        Parameters
        ----------
        P : array of shape (A, S, S)
            ``P[a, s, s']`` is the probability that action ``a`` moves ``s`` to ``s'``.
        valuations, actions, initial, state_names, deadlocks
            As for :class:`MDP`; a row of zeros disables the action in that state.

        Returns
        -------
        MDP

        Raises
        ------
        ModelError
            If `P` is not a real ``(A, S, S)`` array, or as for :class:`MDP`.

        Examples
        --------
        >>> import numpy as np
        >>> mdp = MDP.from_dense(np.array([[[0.0, 1.0], [1.0, 0.0]]]), {"x": [0, 1]})
        >>> mdp.n_states, mdp.n_actions, mdp.actions
        (2, 1, ('a0',))
        """
        array = _as_real_array(P, "P")
        if array.ndim != 3 or array.shape[1] != array.shape[2]:
            raise ModelError(f"P: expected an array of shape (A, S, S), got shape {array.shape}")
        return MDP(list(array), valuations, actions, initial, state_names, deadlocks=deadlocks)

    @staticmethod
    def from_transitions(
        n_states: int,
        actions: int | Sequence[str],
        entries: Iterable[Sequence[Any]],
        valuations: Mapping[str, Any],
        initial: int | None = None,
        state_names: Sequence[str] | None = None,
        *,
        deadlocks: str = "error",
    ) -> MDP:
        """Build an MDP from a list of ``(state, action, next_state, probability)`` entries.

        Parameters
        ----------
        n_states : int
            ``S``, the number of states.
        actions : int or sequence of str
            The number of actions (named ``"a0"``, ``"a1"``, ...) or their names.
        entries : iterable of (int, int or str, int, float)
            One entry per positive transition probability. The action is an index or a name.
            Each ``(state, action, next_state)`` may appear only once: duplicates are refused
            rather than summed, since they are almost always a mistake in generated files.
            Pairs that never appear have probability 0; an action with no entry from a state
            is disabled there.
        valuations, initial, state_names, deadlocks
            As for :class:`MDP`.

        Returns
        -------
        MDP

        Raises
        ------
        ModelError
            Naming the first bad entry as ``entries[i]``: wrong shape or type, index out of range,
            probability not in [0, 1], or a duplicate (naming both entries); then, as for
            :class:`MDP`, the first row (by action, then state) not summing to 1.

        Examples
        --------
        >>> mdp = MDP.from_transitions(
        ...     2, ["go", "wait"],
        ...     [(0, "go", 1, 0.9), (0, "go", 0, 0.1), (1, "go", 1, 1.0),
        ...      (0, "wait", 0, 1.0), (1, 1, 1, 1.0)],
        ...     {"x": [0.0, 1.0]},
        ... )
        >>> mdp.transitions[0].toarray()
        array([[0.1, 0.9],
               [0. , 1. ]])
        >>> MDP.from_transitions(2, 1, [(0, 0, 1, 1.0), (1, 0, 1, 1.0), (0, 0, 1, 0.5)], {})
        ... # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        stlverify.errors.ModelError: entries[2]: duplicate of entries[0] (state 0, ...)
        """
        n_states = _check_count(n_states, "n_states")
        if isinstance(actions, numbers.Integral) and not isinstance(actions, bool):
            action_names = check_action_names(None, _check_count(actions, "actions"))
        else:
            if isinstance(actions, str) or not isinstance(actions, Sequence):
                raise ModelError(
                    f"actions: expected a number of actions or a list of names, got {actions!r}"
                )
            action_names = check_action_names(actions, len(actions))
        matrices = matrices_from_entries(n_states, action_names, entries, "entries")
        return MDP.from_checked(
            matrices, valuations, action_names, initial, state_names, deadlocks=deadlocks
        )

    @classmethod
    def from_checked(
        cls,
        matrices: list[sp.csr_matrix],
        valuations: Mapping[str, Any],
        actions: tuple[str, ...],
        initial: int | None = None,
        state_names: Sequence[str] | None = None,
        *,
        deadlocks: str = "error",
    ) -> MDP:
        """An MDP from CSR matrices already converted (by :func:`matrices_from_entries`).

        The model readers' way in: the matrices are taken as they are, not copied or
        converted again; everything else is checked as by :class:`MDP`.

        Parameters
        ----------
        matrices : list of scipy.sparse.csr_matrix, each ``(S, S)``
            One per action, float64, as :func:`matrices_from_entries` returns them.
        valuations, initial, state_names, deadlocks
            As for :class:`MDP`.
        actions : tuple of str
            Checked action names (:func:`check_action_names`).

        Returns
        -------
        MDP
        """
        mdp = cls.__new__(cls)
        mdp._setup(matrices, valuations, actions, initial, state_names, deadlocks)
        return mdp

    # ----------------------------------------------------------------------------------------
    # Read-only views

    @property
    def n_states(self) -> int:
        """``S``, the number of states."""
        return self._transitions[0].shape[0]

    @property
    def n_actions(self) -> int:
        """``A``, the number of actions."""
        return len(self._transitions)

    @property
    def n_transitions(self) -> int:
        """The number of positive probabilities ``P_a[s, s']``, summed over actions."""
        return sum(matrix.nnz for matrix in self._transitions)

    @property
    def actions(self) -> tuple[str, ...]:
        """The action names, in the order of :attr:`transitions`."""
        return self._actions

    @property
    def transitions(self) -> tuple[sp.csr_matrix, ...]:
        """One read-only ``(S, S)`` CSR matrix per action (sorted indices, no stored zeros)."""
        return self._transitions

    @property
    def enabled(self) -> np.ndarray:
        """Which actions each state offers: read-only bool array of shape (S, A).

        ``enabled[s, a]`` is false exactly when the row ``P_a[s]`` is empty; every state has at
        least one enabled action (docs/semantics.md, "Model files").
        """
        return self._enabled

    @property
    def all_enabled(self) -> bool:
        """Whether every action is enabled in every state (the solvers' fast paths)."""
        return self._all_enabled

    @property
    def first_enabled(self) -> np.ndarray:
        """The first enabled action of each state, int16 array of shape (S,).

        What the solvers' policy tables hold where nothing was computed, so that no table
        names a disabled action.
        """
        return np.argmax(self._enabled, axis=1).astype(np.int16)

    def enabled_actions(self, state: int) -> np.ndarray:
        """The indices of the actions `state` offers, ascending.

        Examples
        --------
        >>> mdp = MDP([[[1.0, 0.0], [0.0, 1.0]], [[0.0, 0.0], [1.0, 0.0]]], {})
        >>> mdp.enabled_actions(0), mdp.enabled_actions(1)
        (array([0]), array([0, 1]))
        """
        return np.flatnonzero(self._enabled[_check_index(state, self.n_states, "state")])

    @property
    def variables(self) -> tuple[str, ...]:
        """The names of the state variables."""
        return tuple(self._valuations)

    @property
    def valuations(self) -> dict[str, np.ndarray]:
        """The state valuations: variable name -> read-only float array of shape (S,)."""
        return dict(self._valuations)

    @property
    def signal(self) -> Mapping[str, np.ndarray]:
        """The valuations as a read-only mapping variable -> array of shape (S,).

        The state index plays the role of time: evaluating a state formula (one without temporal
        operators) on this signal at "time" ``s`` evaluates it on state ``s``, so the STL
        semantics labels every state at once.
        """
        return self._signal

    @property
    def initial(self) -> int | None:
        """The initial state, or None if the model has none."""
        return self._initial

    @property
    def state_names(self) -> tuple[str, ...] | None:
        """The state names, or None if the states are unnamed."""
        return self._state_names

    def action_index(self, action: int | str) -> int:
        """The index of an action given by name or index.

        Examples
        --------
        >>> mdp = MDP([[[1.0]], [[1.0]]], {}, actions=["left", "right"])
        >>> mdp.action_index("right"), mdp.action_index(0)
        (1, 0)
        """
        if isinstance(action, str):
            try:
                return self._action_index[action]
            except KeyError:
                raise ModelError(
                    f"unknown action {action!r}, expected one of {', '.join(self._actions)}"
                ) from None
        return _check_index(action, self.n_actions, "action")

    def disabled_message(self, state: int, action: int) -> str:
        """The text of an error for choosing `action` where `state` does not offer it."""
        offered = ", ".join(repr(self._actions[a]) for a in np.flatnonzero(self._enabled[state]))
        return (
            f"action {self._actions[action]!r} is not enabled in state {state}, expected one "
            f"of {offered}"
        )

    def transition_matrix(self, action: int | str) -> sp.csr_matrix:
        """The read-only ``(S, S)`` transition matrix of one action, given by name or index."""
        return self._transitions[self.action_index(action)]

    def distribution(self, state: int, action: int | str) -> tuple[np.ndarray, np.ndarray]:
        """The successor distribution of a state under an action.

        Returns
        -------
        next_states : int array of shape (k,)
            The states reached with positive probability, ascending.
        probabilities : float array of shape (k,)
            Their probabilities.

        Examples
        --------
        >>> mdp = MDP([[[0.25, 0.75], [0.0, 1.0]]], {})
        >>> mdp.distribution(0, 0)
        (array([0, 1], dtype=int32), array([0.25, 0.75]))
        """
        matrix = self._transitions[self.action_index(action)]
        s = _check_index(state, self.n_states, "state")
        start, end = matrix.indptr[s], matrix.indptr[s + 1]
        return matrix.indices[start:end], matrix.data[start:end]

    def adjacency(self) -> sp.csr_matrix:
        """The state graph: a boolean ``(S, S)`` CSR matrix, true where some action moves there.

        Entry ``[s, s']`` is true iff ``P_a[s, s'] > 0`` for some action ``a``. The matrix is
        computed once and read-only.

        Examples
        --------
        >>> mdp = MDP([[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]], {})
        >>> mdp.adjacency().toarray()
        array([[ True,  True],
               [False,  True]])
        """
        if self._adjacency is None:
            n = self.n_states
            total = sp.csr_matrix((n, n), dtype=np.int64)
            for matrix in self._transitions:
                pattern = sp.csr_matrix(
                    (np.ones(matrix.nnz, dtype=np.int64), matrix.indices, matrix.indptr),
                    shape=(n, n),
                )
                total = total + pattern
            adjacency = total.astype(bool).tocsr()
            adjacency.sort_indices()
            freeze_matrix(adjacency)
            self._adjacency = adjacency
        return self._adjacency

    def successors(self, state: int) -> np.ndarray:
        """The states some action reaches from `state` with positive probability, ascending.

        Examples
        --------
        >>> mdp = MDP([[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]], {})
        >>> mdp.successors(0)
        array([0, 1], dtype=int32)
        """
        s = _check_index(state, self.n_states, "state")
        adjacency = self.adjacency()
        return adjacency.indices[adjacency.indptr[s] : adjacency.indptr[s + 1]]

    def rows(self, states: np.ndarray) -> Rows:
        """The transitions out of `states`, padded into dense arrays (:class:`Rows`).

        What solvers over the states reachable from a start read instead of whole matrices.

        Examples
        --------
        >>> mdp = MDP([[[0.25, 0.75], [0.0, 1.0]]], {})
        >>> rows = mdp.rows(np.array([0]))
        >>> rows.successors.tolist(), rows.probabilities.tolist()
        ([[0, 1]], [[[0.25, 0.75]]])
        """
        return csr_rows(self._transitions, states)

    def to_dense(self) -> np.ndarray:
        """All transition probabilities as a dense ``(A, S, S)`` float array (a new copy)."""
        return np.stack([matrix.toarray() for matrix in self._transitions])

    def with_initial(self, initial: int | None) -> MDP:
        """The same model with another initial state (no copy of the matrices).

        Examples
        --------
        >>> MDP([[[0.0, 1.0], [1.0, 0.0]]], {}).with_initial(1).initial
        1
        """
        check_state_index(initial, self.n_states, "initial state", optional=True)
        other = copy.copy(self)
        other._initial = None if initial is None else operator.index(initial)
        return other

    # ----------------------------------------------------------------------------------------
    # Sampling

    def step(self, state: Any, action: Any, rng: np.random.Generator) -> Any:
        """Sample the next state.

        Parameters
        ----------
        state : int or int array
            The current state(s).
        action : int, str, or int array
            The action(s), by index or name; broadcast against `state`.
        rng : numpy.random.Generator
            The only source of randomness; one uniform number is drawn per sample.

        Returns
        -------
        int, or int array of the broadcast shape of `state` and `action`

        Raises
        ------
        ModelError
            For a state or action out of range, or an action not enabled in its state.

        Examples
        --------
        >>> import numpy as np
        >>> mdp = MDP([[[0.0, 1.0], [0.0, 1.0]]], {})
        >>> mdp.step(0, 0, np.random.default_rng(0))
        1
        >>> mdp.step(np.array([0, 1, 0]), 0, np.random.default_rng(0))
        array([1, 1, 1])
        """
        if np.ndim(state) == 0 and np.ndim(action) == 0:
            a = self.action_index(action)
            s = _check_index(state, self.n_states, "state")
            if not self._enabled[s, a]:
                raise ModelError(self.disabled_message(s, a))
            matrix = self._transitions[a]
            cumulative = self._cumulative_of(a)
            start, end = int(matrix.indptr[s]), int(matrix.indptr[s + 1])
            target = rng.random() * cumulative[end - 1]
            k = start + int(np.searchsorted(cumulative[start:end], target, side="right"))
            return int(matrix.indices[min(k, end - 1)])
        return self._step_many(state, action, rng)

    def _step_many(self, state: Any, action: Any, rng: np.random.Generator) -> np.ndarray:
        if isinstance(action, str):
            action = self.action_index(action)
        states, actions = np.broadcast_arrays(np.asarray(state), np.asarray(action))
        if not (
            np.issubdtype(states.dtype, np.integer) and np.issubdtype(actions.dtype, np.integer)
        ):
            raise ModelError("step: expected integer states and action indices")
        if states.size and (states.min() < 0 or states.max() >= self.n_states):
            raise ModelError(f"step: state out of range 0..{self.n_states - 1}")
        if actions.size and (actions.min() < 0 or actions.max() >= self.n_actions):
            raise ModelError(f"step: action out of range 0..{self.n_actions - 1}")
        if not self._all_enabled:
            disabled = ~self._enabled[states, actions]
            if disabled.any():
                first = np.unravel_index(int(np.argmax(disabled)), disabled.shape)
                raise ModelError(
                    "step: " + self.disabled_message(int(states[first]), int(actions[first]))
                )
        uniform = rng.random(states.shape)
        result = np.empty(states.shape, dtype=np.int64)
        for a in np.unique(actions):
            where = actions == a
            matrix = self._transitions[a]
            cumulative = self._cumulative_of(int(a))
            s = states[where]
            low = matrix.indptr[s].astype(np.int64)
            high = matrix.indptr[s + 1].astype(np.int64) - 1
            target = uniform[where] * cumulative[high]
            # Vectorised binary search for the first k in [low, high] with cumulative[k] > target.
            while True:
                open_ = low < high
                if not open_.any():
                    break
                middle = (low + high) // 2
                right = cumulative[middle] <= target
                low = np.where(open_ & right, middle + 1, low)
                high = np.where(open_ & ~right, middle, high)
            result[where] = matrix.indices[low]
        return result

    def _cumulative_of(self, a: int) -> np.ndarray:
        """Per-row running sums of ``P_a``'s stored probabilities, computed on first use."""
        cumulative = self._cumulative[a]
        if cumulative is None:
            cumulative = _row_cumulative_sums(self._transitions[a])
            cumulative.flags.writeable = False
            self._cumulative[a] = cumulative
        return cumulative

    # ----------------------------------------------------------------------------------------
    # Python protocol

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(n_states={self.n_states}, actions={self._actions}, "
            f"n_transitions={self.n_transitions}, variables={self.variables}, "
            f"initial={self._initial})"
        )

    def __eq__(self, other: object) -> bool:
        """Equal if states, actions, names, initial state, valuations and probabilities are."""
        if not isinstance(other, MDP):
            return NotImplemented
        if (
            self.n_states != other.n_states
            or self._actions != other._actions
            or self._initial != other._initial
            or self._state_names != other._state_names
            or list(self._valuations) != list(other._valuations)
        ):
            return False
        if not all(
            np.array_equal(values, other._valuations[name])
            for name, values in self._valuations.items()
        ):
            return False
        # Both are in canonical CSR form without stored zeros, so equal iff the arrays are.
        return all(
            np.array_equal(m.indptr, o.indptr)
            and np.array_equal(m.indices, o.indices)
            and np.array_equal(m.data, o.data)
            for m, o in zip(self._transitions, other._transitions)
        )

    def __hash__(self) -> int:
        return hash((self.n_states, self._actions, self._initial, self.n_transitions))

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_adjacency"] = None
        state["_cumulative"] = [None] * self.n_actions
        del state["_signal"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        # Unpickled arrays come back writeable; make them read-only again.
        self.__dict__.update(state)
        for matrix in state.get("_transitions") or state.get("_built") or ():
            freeze_matrix(matrix)
        for values in self._valuations.values():
            values.flags.writeable = False
        if "_enabled" not in state:  # pickled before enabled actions existed
            self._enabled = _enabled_of(list(self._transitions))
            self._all_enabled = bool(self._enabled.all())
        self._enabled.flags.writeable = False
        self._signal = MappingProxyType(self._valuations)

    # ----------------------------------------------------------------------------------------
    # networkx

    def to_networkx(self) -> Any:
        """The MDP as a ``networkx.MultiDiGraph``: states as nodes, one edge per ``P_a[s, s'] > 0``.

        Node ``s`` (the state index) has the attribute ``valuation``, a dict variable -> value,
        and ``name`` if the states are named. Edge ``(s, s', key=action name)`` has the
        attributes ``action`` (the name) and ``probability``. The graph attributes ``actions``,
        ``variables`` (both lists, in order) and ``initial`` (a state or None) complete it, so
        that :meth:`from_networkx` gives back an equal MDP.

        Returns
        -------
        networkx.MultiDiGraph

        Examples
        --------
        >>> mdp = MDP([[[0.25, 0.75], [0.0, 1.0]]], {"x": [0.0, 1.0]}, actions=["go"], initial=0)
        >>> graph = mdp.to_networkx()
        >>> sorted(graph.edges(keys=True, data="probability"))
        [(0, 0, 'go', 0.25), (0, 1, 'go', 0.75), (1, 1, 'go', 1.0)]
        >>> graph.nodes[1], graph.graph["initial"]
        ({'valuation': {'x': 1.0}}, 0)
        >>> MDP.from_networkx(graph) == mdp
        True
        """
        import networkx as nx

        graph = nx.MultiDiGraph(
            actions=list(self._actions), variables=list(self._valuations), initial=self._initial
        )
        columns = {name: values.tolist() for name, values in self._valuations.items()}
        names = self._state_names
        graph.add_nodes_from(
            (s, {"valuation": {name: values[s] for name, values in columns.items()}}
             | ({} if names is None else {"name": names[s]}))
            for s in range(self.n_states)
        )
        for name, matrix in zip(self._actions, self._transitions):
            entries = matrix.tocoo()
            graph.add_edges_from(
                (s, t, name, {"action": name, "probability": p})
                for s, t, p in zip(entries.row.tolist(), entries.col.tolist(),
                                   entries.data.tolist())
            )
        return graph

    @classmethod
    def from_networkx(cls, graph: Any) -> MDP:
        """Build an MDP from a directed networkx graph, such as :meth:`to_networkx` makes.

        Each edge is one transition probability: its ``probability`` attribute, under the
        action named by its ``action`` attribute (in a multigraph the edge key stands in when
        there is none). Nodes carry a ``valuation`` dict (variable -> value) and optionally a
        ``name``. If the nodes are the integers ``0 … S−1`` they are the state indices;
        otherwise states are numbered in the graph's node order and, unless every node has a
        ``name``, named ``str(node)``. The graph attributes ``actions`` and ``variables`` fix
        the orders (default: order of first appearance) and ``initial``, a node, the initial
        state.

        Parameters
        ----------
        graph : networkx.DiGraph or networkx.MultiDiGraph

        Returns
        -------
        MDP
            A plain :class:`MDP`, whatever class it is called on.

        Raises
        ------
        ModelError
            For an undirected graph, a missing attribute (naming the node or edge), or anything
            :meth:`from_transitions` refuses, such as a row not summing to 1.

        Examples
        --------
        >>> import networkx as nx
        >>> graph = nx.MultiDiGraph(initial="home")
        >>> graph.add_node("home", valuation={"x": 0.0})
        >>> graph.add_node("away", valuation={"x": 1.0})
        >>> for u, v, p in [("home", "away", 0.5), ("home", "home", 0.5), ("away", "away", 1.0)]:
        ...     _ = graph.add_edge(u, v, action="go", probability=p)
        >>> mdp = MDP.from_networkx(graph)
        >>> mdp.state_names, mdp.initial, mdp.transitions[0].toarray().tolist()
        (('home', 'away'), 0, [[0.5, 0.5], [0.0, 1.0]])
        """
        import networkx as nx

        if not isinstance(graph, nx.DiGraph):
            raise ModelError(
                "graph: expected a networkx DiGraph or MultiDiGraph, got "
                f"{type(graph).__name__}"
            )
        nodes = list(graph.nodes)
        if not nodes:
            raise ModelError("graph: expected at least one node, got none")
        by_index = all(is_integer(node) for node in nodes) and set(nodes) == set(
            range(len(nodes))
        )
        index = {node: (int(node) if by_index else s) for s, node in enumerate(nodes)}
        order = sorted(nodes, key=index.__getitem__)
        names = [graph.nodes[node].get("name") for node in order]
        if all(name is None for name in names):
            state_names = None if by_index else [str(node) for node in order]
        elif any(name is None for name in names):
            missing = order[names.index(None)]
            raise ModelError(f"node {missing!r}: no 'name', while other nodes have one")
        else:
            state_names = names
        valuation_of = {}
        for node in order:
            valuation = graph.nodes[node].get("valuation", {})
            if not isinstance(valuation, Mapping):
                raise ModelError(
                    f"node {node!r}: expected a 'valuation' dict variable -> value, "
                    f"got {describe(valuation)}"
                )
            valuation_of[node] = valuation
        variables = graph.graph.get("variables")
        if variables is None:
            variables = list(dict.fromkeys(v for node in order for v in valuation_of[node]))
        valuations = {}
        for name in variables:
            for node in order:
                if name not in valuation_of[node]:
                    raise ModelError(f"node {node!r}: no value of variable {name!r}")
            valuations[name] = [valuation_of[node][name] for node in order]
        multigraph = graph.is_multigraph()
        entries = []
        edges = graph.edges(keys=True, data=True) if multigraph else graph.edges(data=True)
        for edge in edges:
            u, v, data = edge[0], edge[1], edge[-1]
            action = data.get("action", edge[2] if multigraph else None)
            if action is None:
                raise ModelError(f"edge {edge[:-1]!r}: no 'action'")
            if "probability" not in data:
                raise ModelError(f"edge {edge[:-1]!r}: no 'probability'")
            entries.append((index[u], action, index[v], data["probability"]))
        actions = graph.graph.get("actions")
        if actions is None:
            actions = list(dict.fromkeys(action for _, action, _, _ in entries))
            if not actions:
                raise ModelError("graph: expected edges with actions, got no edges")
        action_names = check_action_names(actions, len(actions))
        matrices = matrices_from_entries(len(nodes), action_names, entries, "edges")
        initial = graph.graph.get("initial")
        if initial is not None:
            if initial not in index:
                raise ModelError(f"graph: initial state {initial!r} is not a node")
            initial = index[initial]
        return MDP.from_checked(matrices, valuations, action_names, initial, state_names)


# --------------------------------------------------------------------------------------------
# Validation helpers, public for stlverify.mdp.io and stlverify.mdp.gridworld (not in __all__)


def format_number(value: float) -> str:
    """Shortest text that reads back as `value`, without a trailing ``.0`` for whole numbers."""
    value = float(value)
    if value.is_integer():
        return str(int(value))
    return repr(value)


def describe(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_integer(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_real(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _check_count(value: Any, what: str) -> int:
    if not is_integer(value) or value < 1:
        raise ModelError(f"{what}: expected a positive integer, got {describe(value)}")
    return int(value)


def _check_index(value: Any, size: int, what: str) -> int:
    if not is_integer(value):
        raise ModelError(f"{what}: expected an integer index, got {describe(value)}")
    if not 0 <= value < size:
        raise ModelError(f"{what} {int(value)} out of range 0..{size - 1}")
    return int(value)


def check_state_index(value: Any, n_states: int, what: str, optional: bool) -> int | None:
    if value is None and optional:
        return None
    return _check_index(value, n_states, what)


def _as_real_array(value: Any, what: str) -> np.ndarray:
    try:
        array = np.asarray(value)
    except (ValueError, TypeError) as err:
        raise ModelError(f"{what}: expected an array of numbers ({err})") from None
    if array.dtype.kind == "O":  # e.g. a list mixing ints, floats and Fractions
        try:
            array = array.astype(np.float64)
        except (ValueError, TypeError):
            raise ModelError(f"{what}: expected real numbers, got {describe(value)}") from None
    elif array.dtype.kind not in "biuf":
        raise ModelError(f"{what}: expected real numbers, got an array of {array.dtype}")
    return array.astype(np.float64, copy=False)


def _convert_transitions(transitions: Any) -> list[sp.csr_matrix]:
    """Fresh CSR float64 copies in canonical form, after checking count and shapes."""
    if isinstance(transitions, np.ndarray):
        if transitions.ndim != 3:
            raise ModelError(
                f"transitions: expected A matrices (S, S) or an (A, S, S) array, "
                f"got an array of shape {transitions.shape}"
            )
        transitions = list(transitions)
    elif isinstance(transitions, (str, bytes, Mapping)) or not isinstance(transitions, Sequence):
        raise ModelError(
            f"transitions: expected a sequence of (S, S) matrices, got {describe(transitions)}"
        )
    if len(transitions) == 0:
        raise ModelError("transitions: expected at least one action, got none")
    matrices = []
    for a, given in enumerate(transitions):
        where = f"transitions[{a}]"
        if sp.issparse(given):
            if given.dtype.kind not in "biuf":
                raise ModelError(f"{where}: expected real numbers, got a matrix of {given.dtype}")
            matrix = sp.csr_matrix(given, dtype=np.float64, copy=True)
        else:
            array = _as_real_array(given, where)
            if array.ndim != 2:
                raise ModelError(f"{where}: expected a matrix (S, S), got shape {array.shape}")
            matrix = sp.csr_matrix(array)
        if matrix.shape[0] != matrix.shape[1] or matrix.shape[0] == 0:
            raise ModelError(
                f"{where}: expected a non-empty square matrix (S, S), got shape {matrix.shape}"
            )
        if a > 0 and matrix.shape != matrices[0].shape:
            raise ModelError(
                f"{where}: expected shape {matrices[0].shape} like transitions[0], "
                f"got {matrix.shape}"
            )
        matrix.sum_duplicates()  # also sorts the indices
        matrices.append(matrix)
    return matrices


def check_action_names(actions: Sequence[str] | None, n_actions: int) -> tuple[str, ...]:
    if actions is None:
        return tuple(f"a{a}" for a in range(n_actions))
    if isinstance(actions, str) or not isinstance(actions, Sequence):
        raise ModelError(f"actions: expected a list of names, got {describe(actions)}")
    if len(actions) != n_actions:
        raise ModelError(
            f"actions: expected {n_actions} action names (one per transition matrix), "
            f"got {len(actions)}"
        )
    seen: dict[str, int] = {}
    for a, name in enumerate(actions):
        if not isinstance(name, str) or not name:
            raise ModelError(f"actions[{a}]: expected a non-empty string, got {describe(name)}")
        if name in seen:
            raise ModelError(
                f"actions[{a}]: duplicate action name {name!r} (also actions[{seen[name]}])"
            )
        seen[name] = a
    return tuple(actions)


def _check_probabilities(matrices: list[sp.csr_matrix], actions: tuple[str, ...]) -> None:
    """Raise for the first bad entry or row, by action, then row, then column."""
    for a, matrix in enumerate(matrices):
        data = matrix.data
        bad_entries = ~np.isfinite(data) | (data < 0) | (data > 1)
        first_entry = int(np.argmax(bad_entries)) if bad_entries.any() else None
        entry_row = (
            int(np.searchsorted(matrix.indptr, first_entry, side="right")) - 1
            if first_entry is not None
            else None
        )
        sums = np.zeros(matrix.shape[0])
        nonempty = np.diff(matrix.indptr) > 0
        if data.size:
            sums[nonempty] = np.add.reduceat(data, matrix.indptr[:-1][nonempty])
        bad_rows = nonempty & ~(np.abs(sums - 1.0) <= ROW_SUM_TOLERANCE)  # empty: disabled
        first_row = int(np.argmax(bad_rows)) if bad_rows.any() else None
        if entry_row is not None and (first_row is None or entry_row <= first_row):
            value = float(data[first_entry])
            which = (
                f"probability {format_number(value)} of (state {entry_row}, action "
                f"{actions[a]!r}, next state {int(matrix.indices[first_entry])})"
            )
            if not math.isfinite(value):
                raise ModelError(f"{which} is not finite")
            if value < 0:
                raise ModelError(f"{which} is negative")
            raise ModelError(f"{which} exceeds 1")
        if first_row is not None:
            total = float(sums[first_row])
            raise ModelError(
                f"row (state {first_row}, action {actions[a]!r}) sums to "
                f"{total:.12g}, expected 1 (tolerance {_TOLERANCE_TEXT})"
            )


def _check_valuations(valuations: Any, n_states: int) -> dict[str, np.ndarray]:
    if not isinstance(valuations, Mapping):
        raise ModelError(
            f"valuations: expected a mapping variable -> values, got {describe(valuations)}"
        )
    checked = {}
    for name, values in valuations.items():
        if not isinstance(name, str) or not name:
            raise ModelError(
                f"valuations: expected non-empty variable names, got {describe(name)}"
            )
        array = _as_real_array(values, f"valuation {name!r}")
        if array.shape != (n_states,):
            got = f"{array.shape[0]}" if array.ndim == 1 else f"an array of shape {array.shape}"
            raise ModelError(
                f"valuation {name!r}: expected {n_states} values (one per state), got {got}"
            )
        bad = ~np.isfinite(array)
        if bad.any():
            s = int(np.argmax(bad))
            raise ModelError(
                f"valuation {name!r} of state {s} is {array[s]}, expected a finite number"
            )
        array = array.copy()
        array.flags.writeable = False
        checked[name] = array
    return checked


def check_state_names(state_names: Any, n_states: int) -> tuple[str, ...] | None:
    if state_names is None:
        return None
    if isinstance(state_names, str) or not isinstance(state_names, Sequence):
        raise ModelError(f"state_names: expected a list of names, got {describe(state_names)}")
    if len(state_names) != n_states:
        raise ModelError(f"state_names: expected {n_states} names, got {len(state_names)}")
    seen: dict[str, int] = {}
    for s, name in enumerate(state_names):
        if not isinstance(name, str) or not name:
            raise ModelError(
                f"state_names[{s}]: expected a non-empty string, got {describe(name)}"
            )
        if name in seen:
            raise ModelError(
                f"state_names[{s}]: duplicate state name {name!r} (also state {seen[name]})"
            )
        seen[name] = s
    return tuple(state_names)


def matrices_from_entries(
    n_states: int, actions: tuple[str, ...], entries: Iterable[Any], where: str
) -> list[sp.csr_matrix]:
    """CSR matrices from ``(state, action, next_state, probability)`` entries.

    Checks each entry in order (naming it ``where[i]``), then duplicates; row sums are left to
    :class:`MDP`. Actions are indices or names.
    """
    if isinstance(entries, (str, bytes, Mapping)) or not isinstance(entries, Iterable):
        raise ModelError(
            f"{where}: expected a list of [state, action, next_state, probability], "
            f"got {describe(entries)}"
        )
    n_actions = len(actions)
    index_of = {name: a for a, name in enumerate(actions)}
    states: list[int] = []
    action_indices: list[int] = []
    next_states: list[int] = []
    probabilities: list[float] = []
    for i, entry in enumerate(entries):
        here = f"{where}[{i}]"
        if (
            isinstance(entry, (str, bytes, Mapping))
            or not isinstance(entry, Sequence)
            or len(entry) != 4
        ):
            raise ModelError(
                f"{here}: expected [state, action, next_state, probability], got {describe(entry)}"
            )
        s, a, t, p = entry
        if not is_integer(s):
            raise ModelError(f"{here}: state {describe(s)} is not an integer")
        if not 0 <= s < n_states:
            raise ModelError(f"{here}: state {s} out of range 0..{n_states - 1}")
        if isinstance(a, str):
            if a not in index_of:
                raise ModelError(
                    f"{here}: unknown action {a!r}, expected one of {', '.join(actions)}"
                )
            a = index_of[a]
        elif not is_integer(a):
            raise ModelError(f"{here}: action {describe(a)} is neither an index nor a name")
        elif not 0 <= a < n_actions:
            raise ModelError(f"{here}: action {a} out of range 0..{n_actions - 1}")
        if not is_integer(t):
            raise ModelError(f"{here}: next state {describe(t)} is not an integer")
        if not 0 <= t < n_states:
            raise ModelError(f"{here}: next state {t} out of range 0..{n_states - 1}")
        if not is_real(p):
            raise ModelError(f"{here}: probability {describe(p)} is not a number")
        p = float(p)
        if not math.isfinite(p):
            raise ModelError(f"{here}: probability {p} is not finite")
        if p < 0:
            raise ModelError(f"{here}: probability {format_number(p)} is negative")
        if p > 1:
            raise ModelError(f"{here}: probability {format_number(p)} exceeds 1")
        states.append(int(s))
        action_indices.append(int(a))
        next_states.append(int(t))
        probabilities.append(p)

    s_arr = np.array(states, dtype=np.int64)
    a_arr = np.array(action_indices, dtype=np.int64)
    t_arr = np.array(next_states, dtype=np.int64)
    p_arr = np.array(probabilities, dtype=np.float64)

    # Duplicates: sort stably by (action, state, next state); a later copy is flagged, and the
    # one with the smallest entry index is reported together with the first copy of its key.
    order = np.lexsort((t_arr, s_arr, a_arr))
    same = (
        (a_arr[order][1:] == a_arr[order][:-1])
        & (s_arr[order][1:] == s_arr[order][:-1])
        & (t_arr[order][1:] == t_arr[order][:-1])
    )
    if same.any():
        group_start = np.where(np.concatenate(([True], ~same)), np.arange(order.size), 0)
        group_start = np.maximum.accumulate(group_start)
        copies = np.nonzero(np.concatenate(([False], same)))[0]
        later = copies[np.argmin(order[copies])]
        j, i = int(order[later]), int(order[group_start[later]])
        raise ModelError(
            f"{where}[{j}]: duplicate of {where}[{i}] (state {s_arr[j]}, action "
            f"{actions[a_arr[j]]!r}, next state {t_arr[j]})"
        )

    matrices = []
    for a in range(n_actions):
        mine = a_arr == a
        matrix = sp.csr_matrix(
            (p_arr[mine], (s_arr[mine], t_arr[mine])), shape=(n_states, n_states)
        )
        matrix.sum_duplicates()
        matrices.append(matrix)
    return matrices


def _enabled_of(matrices: list[sp.csr_matrix]) -> np.ndarray:
    """``(S, A)`` bool: where a matrix's row has a stored entry (zeros already eliminated)."""
    return np.stack([np.diff(matrix.indptr) > 0 for matrix in matrices], axis=1)


def freeze_matrix(matrix: sp.csr_matrix) -> None:
    """Make a CSR matrix's arrays read-only."""
    for array in (matrix.data, matrix.indices, matrix.indptr):
        array.flags.writeable = False


def _row_cumulative_sums(matrix: sp.csr_matrix) -> np.ndarray:
    """Running sums of the stored values within each row (an inclusive segmented scan).

    A plain cumulative sum over all rows, minus each row's offset, would lose the small
    probabilities of late rows to rounding; the Hillis-Steele scan adds only within a row.
    """
    cumulative = matrix.data.astype(np.float64, copy=True)
    lengths = np.diff(matrix.indptr)
    position = np.arange(matrix.nnz) - np.repeat(matrix.indptr[:-1], lengths)
    longest = int(lengths.max(initial=0))
    shift = 1
    while shift < longest:
        has_left = np.nonzero(position >= shift)[0]
        cumulative[has_left] = cumulative[has_left] + cumulative[has_left - shift]
        shift *= 2
    return cumulative
