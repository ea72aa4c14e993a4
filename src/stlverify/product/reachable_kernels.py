"""Compiled kernels (numba) for one backward step over reachable product states.

The compiled counterparts of :func:`stlverify.product.reachable.layer_backup_twin` and
:func:`~stlverify.product.reachable.layer_evaluate_twin`, held equal to them to the last bit by
the tests: the sums run in CSR row order from 0, and ``V_{t+1}`` of a successor is its verdict
where Φ is decided on entering it, else its value in layer t + 1, found by binary search.

Each code's successors are looked up once, over the union of the actions' supports (the
MDP's adjacency row), and every action's row reads them through :func:`adjacency_slots`:
about A times fewer searches than one per transition.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from stlverify.budget import MemoryBudget
from stlverify.product.reachable import (
    ACCEPT_IF_SAT,
    LAST_WINDOW,
    NOT_DECIDED,
    REJECT_IF_UNSAT,
)

__all__ = [
    "ReachableTables",
    "forward_layers",
    "layer_backup",
    "layer_evaluate",
    "reachable_tables",
    "table_bytes",
]


class ReachableTables:
    """The MDP's transitions as the kernels read them (:func:`reachable_tables`).

    Attributes
    ----------
    adjacency_indptr, adjacency_indices : ndarray of int64
        The union of the actions' supports, CSR ``(S, S)``, columns ascending.
    indptr : ndarray of int64, shape ``(A · S + 1,)``
        Row ``a · S + s`` is action a's row s.
    slot : ndarray of int64
        For each transition, the position of its next state in its adjacency row.
    data : ndarray of float64
        Its probability.
    """

    def __init__(self, adjacency_indptr, adjacency_indices, indptr, slot, data):
        self.adjacency_indptr = adjacency_indptr
        self.adjacency_indices = adjacency_indices
        self.indptr = indptr
        self.slot = slot
        self.data = data

    @property
    def nbytes(self) -> int:
        """Bytes the tables hold."""
        return sum(array.nbytes for array in (self.adjacency_indptr, self.adjacency_indices,
                                              self.indptr, self.slot, self.data))


def table_bytes(mdp) -> int:
    """Bytes :func:`reachable_tables` allocates for `mdp` at most (tables and temporaries)."""
    entries = sum(matrix.nnz for matrix in mdp.transitions)
    # stacked indices, data, slots and the search keys (int64 each), the adjacency's copies
    return entries * 48 + (mdp.n_actions + 1) * (mdp.n_states + 1) * 8 + entries * 16


def reachable_tables(mdp) -> ReachableTables:
    """Stack every action's transitions and point each at its slot in the adjacency row.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> chain = MDP([[[0.5, 0.5], [0.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]]], {})
    >>> tables = reachable_tables(chain)
    >>> tables.adjacency_indices.tolist(), tables.slot.tolist()
    ([0, 1, 0, 1], [0, 1, 1, 1, 0])
    """
    adjacency = mdp.adjacency()
    S = mdp.n_states
    adjacency_indptr = adjacency.indptr.astype(np.int64)
    adjacency_indices = adjacency.indices.astype(np.int64)
    rows_of = np.repeat(np.arange(S, dtype=np.int64), np.diff(adjacency_indptr))
    keys = rows_of * S + adjacency_indices  # ascending: rows in order, columns ascending
    indptr, slot, data = [np.zeros(1, np.int64)], [], []
    offset = 0
    for matrix in mdp.transitions:
        rows = np.repeat(np.arange(S, dtype=np.int64), np.diff(matrix.indptr))
        columns = matrix.indices.astype(np.int64)
        slot.append(np.searchsorted(keys, rows * S + columns) - adjacency_indptr[rows])
        data.append(matrix.data.astype(np.float64))
        indptr.append(matrix.indptr[1:].astype(np.int64) + offset)
        offset += matrix.nnz
    return ReachableTables(adjacency_indptr, adjacency_indices, np.concatenate(indptr),
                           np.concatenate(slot), np.concatenate(data))


@njit(cache=True)
def _forward_step(
    adjacency_indptr, adjacency_indices, class_of, next_monitor, sat, mode, codes, seen, out,
):  # pragma: no cover - compiled; checked against reachable_undecided in the tests
    """The distinct undecided successors of `codes` (unsorted) into `out`; returns how many."""
    n_monitor = next_monitor.shape[1]
    count = 0
    for i in range(len(codes)):
        s = codes[i] // n_monitor
        m_next = next_monitor[class_of[s], codes[i] % n_monitor]
        for k in range(adjacency_indptr[s], adjacency_indptr[s + 1]):
            code = adjacency_indices[k] * n_monitor + m_next
            if mode == LAST_WINDOW:
                continue
            if mode == ACCEPT_IF_SAT and sat[code]:
                continue
            if mode == REJECT_IF_UNSAT and not sat[code]:
                continue
            if not seen[code]:
                seen[code] = True
                out[count] = code
                count += 1
    for i in range(count):  # leave the marks clear for the next layer
        seen[out[i]] = False
    return count


def forward_layers(
    tables: ReachableTables,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    sat: np.ndarray,
    start: int,
    modes: list[int],
    budget: MemoryBudget | None = None,
) -> list[np.ndarray]:
    """The undecided product states reachable at each time, compiled.

    What :func:`stlverify.solve.qualitative.reachable_undecided` computes, with one byte of
    marks per product state instead of a sort of every layer's moves.

    Parameters
    ----------
    tables : ReachableTables
    class_of, next_monitor, sat
        As for :func:`layer_backup`.
    start : int
        The product state at t = 0.
    modes : list of int
        :func:`stlverify.product.reachable.verdict_mode` at ``t = 0 … T``.
    budget : MemoryBudget, optional
        The marks, each step's moves and the layers kept are reserved here first.

    Returns
    -------
    list of ndarray of int64
        ``layers[t]``: the sorted undecided product states of time t.
    """
    code = int(start)
    undecided = modes[0] == NOT_DECIDED or (
        modes[0] == ACCEPT_IF_SAT and not sat[code]) or (
        modes[0] == REJECT_IF_UNSAT and sat[code])
    layers = [np.array([code] if undecided else [], np.int64)]
    if budget is not None:
        budget.reserve(len(sat) + 8, f"marks for {len(sat)} product states")
    seen = np.zeros(len(sat), np.bool_)
    degree = np.diff(tables.adjacency_indptr)
    n_monitor = next_monitor.shape[1]
    for t in range(1, len(modes)):  # a loop over time layers
        codes = layers[-1]
        moves = int(degree[codes // n_monitor].sum())
        if budget is not None:
            budget.reserve(moves * 16 + len(codes) * 16, f"layer {t} of the forward search")
        out = np.empty(moves, np.int64)
        count = _forward_step(tables.adjacency_indptr, tables.adjacency_indices, class_of,
                              next_monitor, sat, modes[t], codes, seen, out)
        layers.append(np.sort(out[:count]))
        if budget is not None:
            budget.release(moves * 16 + len(codes) * 16 - layers[-1].nbytes)
    return layers


@njit(cache=True)
def _successor_values(
    adjacency_indptr, adjacency_indices, s, m_next, n_monitor, sat, mode, next_codes,
    next_values, out,
):  # pragma: no cover - compiled
    """V_{t+1} of ``(s', m_next)`` for the adjacency row of s, into ``out[:degree]``."""
    lo = 0
    n = len(next_codes)
    for k in range(adjacency_indptr[s + 1] - adjacency_indptr[s]):
        code = adjacency_indices[adjacency_indptr[s] + k] * n_monitor + m_next
        if mode == LAST_WINDOW:
            out[k] = 1.0 if sat[code] else 0.0
            continue
        if mode == ACCEPT_IF_SAT and sat[code]:
            out[k] = 1.0
            continue
        if mode == REJECT_IF_UNSAT and not sat[code]:
            out[k] = 0.0
            continue
        # the row's codes ascend, so each search starts where the last one ended, galloping
        # out from there first: the next successor is rarely far along the layer
        step = 1
        hi = lo
        while hi < n and next_codes[hi] < code:
            lo = hi + 1
            hi = lo + step
            step *= 2
        hi = min(hi, n)
        while lo < hi:
            mid = (lo + hi) // 2
            if next_codes[mid] < code:
                lo = mid + 1
            else:
                hi = mid
        if lo < n and next_codes[lo] == code:
            out[k] = next_values[lo]
        else:
            out[k] = np.nan  # neither decided nor reachable: no successor of layer t is


@njit(cache=True)
def _layer_backup(
    adjacency_indptr, adjacency_indices, indptr, slot, data, n_actions, class_of, next_monitor,
    sat, codes, next_codes, next_values, mode, maximise, best, choice,
):  # pragma: no cover - compiled; checked against its twin in the tests
    n_states = len(class_of)
    n_monitor = next_monitor.shape[1]
    widest = 0
    for s in range(n_states):
        widest = max(widest, adjacency_indptr[s + 1] - adjacency_indptr[s])
    value = np.empty(widest)
    for i in range(len(codes)):
        s = codes[i] // n_monitor
        m_next = next_monitor[class_of[s], codes[i] % n_monitor]
        _successor_values(adjacency_indptr, adjacency_indices, s, m_next, n_monitor, sat, mode,
                          next_codes, next_values, value)
        for a in range(n_actions):
            row = a * n_states + s
            total = 0.0
            for j in range(indptr[row], indptr[row + 1]):
                total += data[j] * value[slot[j]]
            if a == 0 or (total > best[i] if maximise else total < best[i]):
                best[i] = total
                choice[i] = a


@njit(cache=True)
def _layer_evaluate(
    adjacency_indptr, adjacency_indices, indptr, slot, data, class_of, next_monitor, sat, codes,
    chosen, next_codes, next_values, mode, out,
):  # pragma: no cover - compiled; checked against its twin in the tests
    n_states = len(class_of)
    n_monitor = next_monitor.shape[1]
    widest = 0
    for s in range(n_states):
        widest = max(widest, adjacency_indptr[s + 1] - adjacency_indptr[s])
    value = np.empty(widest)
    for i in range(len(codes)):
        s = codes[i] // n_monitor
        m_next = next_monitor[class_of[s], codes[i] % n_monitor]
        _successor_values(adjacency_indptr, adjacency_indices, s, m_next, n_monitor, sat, mode,
                          next_codes, next_values, value)
        row = chosen[i] * n_states + s
        total = 0.0
        for j in range(indptr[row], indptr[row + 1]):
            total += data[j] * value[slot[j]]
        out[i] = total


def layer_backup(
    tables: ReachableTables,
    n_actions: int,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    sat: np.ndarray,
    codes: np.ndarray,
    next_codes: np.ndarray,
    next_values: np.ndarray,
    mode: int,
    maximise: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """One backward step over the codes of a layer, compiled.

    Parameters
    ----------
    tables : ReachableTables
        From :func:`reachable_tables`.
    n_actions : int
    class_of, next_monitor, sat, codes, next_codes, next_values, mode, maximise
        As for :func:`stlverify.product.reachable.layer_backup_twin`; `class_of`,
        `next_monitor` int64, `sat` bool of shape ``(S · M,)``, the codes sorted int64.

    Returns
    -------
    best : ndarray of float64, shape ``(len(codes),)``
    choice : ndarray of int16, shape ``(len(codes),)``
    """
    best = np.empty(len(codes))
    choice = np.empty(len(codes), np.int16)
    _layer_backup(tables.adjacency_indptr, tables.adjacency_indices, tables.indptr, tables.slot,
                  tables.data, n_actions, class_of, next_monitor, sat, codes, next_codes,
                  next_values, mode, maximise, best, choice)
    return best, choice


def layer_evaluate(
    tables: ReachableTables,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    sat: np.ndarray,
    codes: np.ndarray,
    chosen: np.ndarray,
    next_codes: np.ndarray,
    next_values: np.ndarray,
    mode: int,
) -> np.ndarray:
    """Expected V_{t+1} under the action `chosen[i]` in each code, compiled.

    As :func:`stlverify.product.reachable.layer_evaluate_twin`.
    """
    out = np.empty(len(codes))
    _layer_evaluate(tables.adjacency_indptr, tables.adjacency_indices, tables.indptr,
                    tables.slot, tables.data, class_of, next_monitor, sat, codes,
                    np.asarray(chosen, np.int64), next_codes, next_values, mode, out)
    return out
