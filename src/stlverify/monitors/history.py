"""The τ-MDP's memory: the last τ = H + 1 states, feasible histories only, indexed compactly.

Aksaray et al. (CDC 2016) learn on histories ``σ_{t−τ+1:t}``. Only *feasible* histories occur —
each consecutive pair is a move some action makes with positive probability — so there are
``1ᵀ · Adj^(τ−1) · 1`` of them rather than ``|Σ|^τ`` (the paper's "pruned based on
feasibility"). They are enumerated level by level (length 1, 2, …, τ; the shorter ones are the
first τ − 1 steps of a trajectory from ``s_0``), each encoded as an integer in base ``|Σ|`` and
kept sorted, so looking a history up is a binary search and no ``|Σ|^τ`` array ever exists.

Whether a full history satisfies φ is computed straight from STL's semantics of φ on the
window, from the truth table of the state formulas: this is the brute-force reference the
counter monitors are checked against.
"""

from __future__ import annotations

import numpy as np

from stlverify.lazy import lazy_module
from stlverify.errors import SizeError
from stlverify.monitors.counter import DEFAULT_MEMORY_BUDGET
from stlverify.stl.fragment import Decomposition

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = ["HistoryMonitor", "count_feasible_histories"]


def count_feasible_histories(adjacency: sp.spmatrix, length: int) -> int:
    """Number of feasible histories of `length` states: ``1ᵀ · Adj^(length−1) · 1``.

    Parameters
    ----------
    adjacency : sparse matrix, shape ``(S, S)``
        ``adjacency[s, s']`` true when some action moves from s to s' with positive
        probability.
    length : int
        Number of states in a history, at least 1.

    Returns
    -------
    int
        Exact count (Python integers, no overflow).

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> chain = sp.csr_matrix([[1, 1], [0, 1]])   # 0 -> 0, 0 -> 1, 1 -> 1
    >>> [count_feasible_histories(chain, n) for n in (1, 2, 3)]
    [2, 3, 4]
    """
    if length < 1:
        raise ValueError(f"expected a history length >= 1, got {length}")
    pattern = sp.csr_matrix(adjacency, dtype=bool)
    counts = np.ones(pattern.shape[0], dtype=object)
    rows = np.repeat(np.arange(pattern.shape[0]), np.diff(pattern.indptr))
    for _ in range(length - 1):
        summed = np.zeros(pattern.shape[0], dtype=object)
        np.add.at(summed, rows, counts[pattern.indices])
        counts = summed
    return int(counts.sum())


class HistoryMonitor:
    """Feasible histories of up to τ = H + 1 states of an MDP, for a formula of the fragment.

    Parameters
    ----------
    adjacency : sparse matrix, shape ``(S, S)``
        Feasible moves (:meth:`stlverify.mdp.model.MDP.adjacency`).
    decomposition : Decomposition
        The formula's layers.
    truth : ndarray of bool, shape ``(S, n)``
        ``truth[s, i]``: whether state s satisfies the state formula ϕ_i.
    memory_budget : int, optional
        Bytes the histories may use; more raises :class:`SizeError` before enumerating.
    n_actions : int, optional
        Actions of the τ-MDP built on these histories, counted in the estimate.
    used : int, optional
        Bytes already held (the model, its labelling), counted against `memory_budget` too.

    Attributes
    ----------
    tau : int
        History length τ = H + 1.
    n_states : int
        Number of histories of every length 1 … τ.
    n_full : int
        Number of full histories (length τ), ``1ᵀ · Adj^(τ−1) · 1``.
    length, last : ndarray of int64, shape ``(n_states,)``
        Length and current (last) state of each history.
    sat : ndarray of bool, shape ``(n_states,)``
        Whether the window of each full history satisfies φ (False for shorter ones).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> from stlverify.stl.parse import parse
    >>> from stlverify.stl.fragment import decompose
    >>> both_ways = sp.csr_matrix(np.ones((2, 2)))
    >>> parts = decompose(parse("F[0,3] G[0,1] x > 0"))
    >>> histories = HistoryMonitor(both_ways, parts, truth=np.array([[False], [True]]))
    >>> histories.tau, histories.n_full, histories.n_states     # 2 + 4 histories
    (2, 4, 6)
    >>> histories.history(histories.n_states - 1), bool(histories.sat[-1])
    ((1, 1), True)
    """

    is_exact = True

    def __init__(
        self,
        adjacency: sp.spmatrix,
        decomposition: Decomposition,
        truth: np.ndarray,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
        n_actions: int = 1,
        used: int = 0,
    ) -> None:
        pattern = sp.csr_matrix(adjacency, dtype=bool)
        pattern.sort_indices()
        n_mdp = pattern.shape[0]
        self.decomposition = decomposition
        self.tau = decomposition.H + 1
        self.n_mdp_states = n_mdp
        self.n_full = count_feasible_histories(pattern, self.tau)
        sizes = [count_feasible_histories(pattern, n) for n in range(1, self.tau + 1)]
        total = sum(sizes)
        # codes, lengths, last states and sat per history; per move, the temporaries of
        # successors() (about eleven int64 arrays) and, for a tau-MDP of `n_actions` actions,
        # a probability and a CSR entry per action
        degree = pattern.nnz / max(n_mdp, 1)
        needed = int(total * (8 + 8 + 8 + 1) + total * degree * (88 + 20 * n_actions))
        if used + needed > memory_budget:
            raise SizeError(
                f"a tau-MDP with {total} histories (tau = {self.tau})", used + needed,
                memory_budget,
            )
        #: the running total after the histories and their moves: `used` plus their estimate
        self.memory_bytes = used + needed
        if float(n_mdp) ** self.tau >= 2.0**62:
            raise SizeError(
                f"history codes for {n_mdp} states and tau = {self.tau} (base-|S| integers "
                "beyond 62 bits)", 8 * n_mdp**self.tau, memory_budget
            )
        self._pattern = pattern
        self._base = n_mdp
        # level by level: histories of length n, as sorted base-|S| codes
        levels = [np.arange(n_mdp, dtype=np.int64)]
        for _ in range(self.tau - 1):
            previous = levels[-1]
            last = previous % n_mdp
            degree_of = np.diff(pattern.indptr)[last]
            parents = np.repeat(previous, degree_of)
            starts = np.repeat(pattern.indptr[last], degree_of)
            within = np.arange(len(parents)) - np.repeat(np.cumsum(degree_of) - degree_of,
                                                        degree_of)
            children = pattern.indices[starts + within]
            levels.append(parents * n_mdp + children)
        self._levels = levels
        self._offsets = np.concatenate([[0], np.cumsum([len(level) for level in levels])])
        self.n_states = int(self._offsets[-1])
        self.codes = np.concatenate(levels)
        self.length = np.repeat(np.arange(1, self.tau + 1), [len(level) for level in levels])
        self.last = self.codes % n_mdp
        self.sat = np.zeros(self.n_states, bool)
        self.sat[self._offsets[-2]:] = self._window_satisfied(levels[-1], np.asarray(truth, bool))

    def _window_satisfied(self, full: np.ndarray, truth: np.ndarray) -> np.ndarray:
        """STL semantics of φ at the start of each full history's window."""
        tau, base = self.tau, self._base
        # states[p] = state at position p of every history (p = 0 is the oldest)
        states = [(full // base ** (tau - 1 - p)) % base for p in range(tau)]
        bits = np.empty((len(self.decomposition.subformulas), len(full)), bool)
        for sub in self.decomposition.subformulas:
            held = np.stack([truth[states[p], sub.index] for p in range(sub.c, sub.d + 1)])
            bits[sub.index] = held.any(axis=0) if sub.operator == "F" else held.all(axis=0)
        return self.decomposition.combine(bits)

    def index(self, histories: np.ndarray | list) -> np.ndarray:
        """Indices of histories given as sequences of states (all of one length).

        Raises
        ------
        KeyError
            If a history is infeasible or longer than τ.
        """
        histories = np.atleast_2d(np.asarray(histories, dtype=np.int64))
        n = histories.shape[1]
        if not 1 <= n <= self.tau:
            raise KeyError(f"expected histories of 1 to {self.tau} states, got {n}")
        codes = np.zeros(len(histories), np.int64)
        for p in range(n):
            codes = codes * self._base + histories[:, p]
        return self._lookup(codes, n)

    def _lookup(self, codes: np.ndarray, n: int) -> np.ndarray:
        level = self._levels[n - 1]
        position = np.searchsorted(level, codes)
        found = (position < len(level)) & (level[np.minimum(position, len(level) - 1)] == codes)
        if not np.all(found):
            raise KeyError(f"infeasible history (code {codes[~found][0]} of length {n})")
        return self._offsets[n - 1] + position

    def initial_state(self, state: int) -> int:
        """Index of the one-state history ``(state,)``: where a trajectory from it starts."""
        return int(self._offsets[0] + state)

    def history(self, index: int) -> tuple[int, ...]:
        """The states of history `index`, oldest first."""
        n = int(self.length[index])
        code = int(self.codes[index])
        return tuple((code // self._base ** (n - 1 - p)) % self._base for p in range(n))

    def successors(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every feasible move of every history, as a CSR structure over histories.

        Returns
        -------
        indptr : ndarray of int64, shape ``(n_states + 1,)``
            Moves of history h are entries ``indptr[h] : indptr[h + 1]``.
        next_mdp_state : ndarray of int64
            The MDP state moved to.
        next_history : ndarray of int64
            The history after the move: the state appended, the oldest dropped once full.
        """
        pattern, base, tau = self._pattern, self._base, self.tau
        degree = np.diff(pattern.indptr)[self.last]
        indptr = np.concatenate([[0], np.cumsum(degree)])
        starts = np.repeat(pattern.indptr[self.last], degree)
        within = np.arange(indptr[-1]) - np.repeat(indptr[:-1], degree)
        next_mdp_state = pattern.indices[starts + within].astype(np.int64)
        source = np.repeat(np.arange(self.n_states), degree)
        length = self.length[source]
        codes = self.codes[source]
        kept = np.where(length == tau, codes % base ** (tau - 1), codes)
        new_codes = kept * base + next_mdp_state
        new_length = np.minimum(length + 1, tau)
        next_history = np.empty_like(new_codes)
        for n in range(1, tau + 1):  # a loop over history lengths, not histories
            rows = new_length == n
            next_history[rows] = self._lookup(new_codes[rows], n)
        return indptr, next_mdp_state, next_history

    def __repr__(self) -> str:
        return (
            f"HistoryMonitor(tau={self.tau}, {self.n_full} full histories, "
            f"{self.n_states} in all)"
        )
