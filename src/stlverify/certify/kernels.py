"""The robust Bellman backup on interval MDP × monitor: a numba kernel and its plain twin.

For one row — a product state ``(s, m)`` and an action a, whose successors ``(j, m')`` have
values ``v_j`` and intervals ``[l_j, u_j]`` — the adversary's best transition function inside
the intervals is found exactly by the greedy sort: order the successors by value (ascending
for the pessimistic adversary, descending for the optimistic one), give every successor its
lower bound, then the remaining mass ``1 − Σ l`` to the successors in that order, each up to
its upper bound. It is optimal because the feasible set is a box cut by one equality, whose
optimum over a linear objective fills the cheapest coordinates first (a fractional knapsack).

A row may instead carry an L1 ball ``‖p − p̂‖₁ ≤ r`` around its centre p̂ (radius ``r ≥ 0``;
``r < 0`` marks an interval row). Its optimum is the greedy of Jaksch et al. (UCRL2): move
``min(r/2, 1 − p̂_w)`` of mass onto the worst (resp. best) successor w, taking it from the
successors in the opposite order of value, each down to 0.

:func:`robust_q_values` computes ``q[i, m, a]`` for all rows at once, compiled;
:func:`robust_q_values_plain` is the same arithmetic in plain Python, used only by the tests,
which hold the two bit-identical. Both sort with a stable merge sort and add the terms in
the sorted order.

Examples
--------
>>> import numpy as np
>>> values, low, high = np.array([0.0, 1.0]), np.array([0.2, 0.3]), np.array([0.7, 0.8])
>>> round(robust_row(values, low, high, True), 12), robust_row(values, low, high, False)
(0.3, 0.8)
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["robust_layer_backup", "robust_row", "robust_q_values", "robust_q_values_plain",
           "stack_bounds"]


def _ball_row(values: np.ndarray, centre: np.ndarray, radius: float, order: np.ndarray) -> float:
    """The optimum over ``‖p − p̂‖₁ ≤ r``, ``Σ p = 1``, `order` from the adversary's favourite."""
    k = values.shape[0]
    p = centre.copy()
    target = order[0]
    moved = min(radius / 2.0, 1.0 - p[target])
    p[target] += moved
    for position in range(k - 1, 0, -1):  # take it back from the other end
        j = order[position]
        taken = min(p[j], moved)
        p[j] -= taken
        moved -= taken
    total = 0.0
    for position in range(k):
        j = order[position]
        total += p[j] * values[j]
    return total


def _robust_row(
    values: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    pessimistic: bool,
    centre: np.ndarray,
    radius: float,
) -> float:
    """``min`` (pessimistic) or ``max`` of ``Σ p_j v_j`` over ``l ≤ p ≤ u``, ``Σ p = 1``.

    With ``radius ≥ 0``, over the L1 ball ``‖p − centre‖₁ ≤ radius`` instead.
    """
    k = values.shape[0]
    if pessimistic:
        order = np.argsort(values, kind="mergesort")
    else:
        order = np.argsort(-values, kind="mergesort")
    if radius >= 0.0:
        return _ball_row(values, centre, radius, order)
    remaining = 1.0
    for j in range(k):
        remaining -= low[j]
    remaining = max(remaining, 0.0)
    total = 0.0
    for position in range(k):
        j = order[position]
        extra = max(min(high[j] - low[j], remaining), 0.0)
        remaining -= extra
        total += (low[j] + extra) * values[j]
    return total


_ball_row_compiled = njit(cache=True)(_ball_row)


@njit(cache=True)
def _robust_row_compiled(values, low, high, pessimistic, centre, radius):  # pragma: no cover
    k = values.shape[0]
    if pessimistic:
        order = np.argsort(values, kind="mergesort")
    else:
        order = np.argsort(-values, kind="mergesort")
    if radius >= 0.0:
        return _ball_row_compiled(values, centre, radius, order)
    remaining = 1.0
    for j in range(k):
        remaining -= low[j]
    remaining = max(remaining, 0.0)
    total = 0.0
    for position in range(k):
        j = order[position]
        extra = max(min(high[j] - low[j], remaining), 0.0)
        remaining -= extra
        total += (low[j] + extra) * values[j]
    return total


def robust_row(
    values: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    pessimistic: bool,
    centre: np.ndarray | None = None,
    radius: float = -1.0,
) -> float:
    """The adversary's optimum on one row (compiled): see the module docstring."""
    values = np.ascontiguousarray(values, np.float64)
    centre = np.zeros_like(values) if centre is None else np.ascontiguousarray(centre, np.float64)
    return float(_robust_row_compiled(values, np.ascontiguousarray(low, np.float64),
                                      np.ascontiguousarray(high, np.float64), bool(pessimistic),
                                      centre, float(radius)))


def stack_bounds(
    lower: tuple, upper: tuple, centre: tuple | None = None, radius: np.ndarray | None = None
) -> tuple[np.ndarray, ...]:
    """One CSR structure for all actions (row ``a · S + s``), with the rows' data.

    Parameters
    ----------
    lower, upper : tuple of csr_matrix
        Per action, on one structure.
    centre : tuple of csr_matrix, optional
        Per action, the L1 balls' centres on the same structure (zeros if not given).
    radius : ndarray of float, shape ``(A, S)``, optional
        The balls' radii; −1 (interval rows) if not given.

    Returns
    -------
    indptr, indices : ndarray of int64
    low, high, centre : ndarray of float64, per entry
    radius : ndarray of float64, per stacked row
    """
    indptr = [np.zeros(1, np.int64)]
    offset = 0
    for matrix in upper:
        indptr.append(matrix.indptr[1:].astype(np.int64) + offset)
        offset += matrix.nnz
    indices = np.concatenate([matrix.indices for matrix in upper]).astype(np.int64)
    low = np.concatenate([matrix.data for matrix in lower]).astype(np.float64)
    high = np.concatenate([matrix.data for matrix in upper]).astype(np.float64)
    if centre is None:
        centres = np.zeros_like(high)
    else:
        centres = np.concatenate([
            np.asarray(c[np.repeat(np.arange(u.shape[0]), np.diff(u.indptr)), u.indices]).ravel()
            for c, u in zip(centre, upper)
        ]).astype(np.float64)
    rows = sum(matrix.shape[0] for matrix in upper)
    radii = np.full(rows, -1.0) if radius is None else np.asarray(radius, np.float64).ravel()
    return np.concatenate(indptr), indices, low, high, centres, radii


def _q_values(
    indptr: np.ndarray,
    indices: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    centre: np.ndarray,
    radius: np.ndarray,
    n_actions: int,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    values_next: np.ndarray,
    pessimistic: bool,
    rows: np.ndarray,
    out: np.ndarray,
    row_function,
) -> None:
    n_states, n_monitor = values_next.shape
    for i in range(rows.shape[0]):
        s = rows[i]
        update = next_monitor[class_of[s]]
        for a in range(n_actions):
            row = a * n_states + s
            start, end = indptr[row], indptr[row + 1]
            if start == end:  # a disabled action: no value (the callers mask it)
                for m in range(n_monitor):
                    out[i, m, a] = np.nan
                continue
            successors = indices[start:end]
            buffer = np.empty(end - start)
            for m in range(n_monitor):
                column = update[m]
                for j in range(end - start):
                    buffer[j] = values_next[successors[j], column]
                out[i, m, a] = row_function(buffer, low[start:end], high[start:end],
                                            pessimistic, centre[start:end], radius[row])


@njit(cache=True)
def _q_values_compiled(indptr, indices, low, high, centre, radius, n_actions, class_of,
                       next_monitor, values_next, pessimistic, rows, out):  # pragma: no cover
    n_states, n_monitor = values_next.shape
    for i in range(rows.shape[0]):
        s = rows[i]
        update = next_monitor[class_of[s]]
        for a in range(n_actions):
            row = a * n_states + s
            start, end = indptr[row], indptr[row + 1]
            if start == end:  # a disabled action: no value (the callers mask it)
                for m in range(n_monitor):
                    out[i, m, a] = np.nan
                continue
            successors = indices[start:end]
            buffer = np.empty(end - start)
            for m in range(n_monitor):
                column = update[m]
                for j in range(end - start):
                    buffer[j] = values_next[successors[j], column]
                out[i, m, a] = _robust_row_compiled(buffer, low[start:end], high[start:end],
                                                    pessimistic, centre[start:end], radius[row])


def robust_q_values(
    indptr: np.ndarray,
    indices: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    centre: np.ndarray,
    radius: np.ndarray,
    n_actions: int,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    values_next: np.ndarray,
    pessimistic: bool,
    rows: np.ndarray,
) -> np.ndarray:
    """``q[i, m, a]``: the adversary's optimum of ``E[V_next]`` from ``(rows[i], m)`` under a.

    Parameters
    ----------
    indptr, indices, low, high, centre, radius
        From :func:`stack_bounds`: row ``a · S + s`` is action a's row s; a row with a
        radius ``≥ 0`` is an L1 ball around its centre, the others are intervals.
    n_actions : int
    class_of : ndarray of int64, shape ``(S,)``
        The label class of each MDP state.
    next_monitor : ndarray of int64, shape ``(L, M)``
        The monitor state after leaving a state of class ℓ in monitor state m.
    values_next : ndarray of float64, shape ``(S, M)``
    pessimistic : bool
        The adversary minimises (True) or maximises.
    rows : ndarray of int64
        The MDP states to compute.

    Returns
    -------
    ndarray of float64, shape ``(len(rows), M, A)``
        NaN where the action is disabled in the row's state (an empty row).
    """
    out = np.empty((len(rows), values_next.shape[1], n_actions))
    _q_values_compiled(indptr, indices, low, high, centre, radius, n_actions, class_of,
                       next_monitor,
                       np.ascontiguousarray(values_next, np.float64), bool(pessimistic),
                       np.asarray(rows, np.int64), out)
    return out


def robust_q_values_plain(
    indptr: np.ndarray,
    indices: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    centre: np.ndarray,
    radius: np.ndarray,
    n_actions: int,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    values_next: np.ndarray,
    pessimistic: bool,
    rows: np.ndarray,
) -> np.ndarray:
    """The plain-Python twin of :func:`robust_q_values` (tests only; slow)."""
    out = np.empty((len(rows), values_next.shape[1], n_actions))
    _q_values(indptr, indices, low, high, centre, radius, n_actions, class_of, next_monitor,
              np.ascontiguousarray(values_next, np.float64), bool(pessimistic),
              np.asarray(rows, np.int64), out, _robust_row)
    return out


@njit(cache=True)
def _layer_q_compiled(indptr, indices, low, high, centre, radius, n_states, n_actions,
                      class_of, next_monitor, decision, width, codes, next_dense, pessimistic,
                      maximise, chosen, best, choice):  # pragma: no cover - compiled
    """The robust backup of one layer's codes ``s · W + i`` (its ``py_func`` is the plain twin).

    A successor ``j`` entered in monitor position ``i' = next_monitor[class(s), i]`` is worth
    its verdict where ``decision[class(j), i']`` decides Φ, else its value in the next layer
    (``next_dense[j · W + i']``, 0 where the layer does not hold it). With ``chosen[k] ≥ 0``
    only that action is backed up; with ``chosen[k] < 0`` the first enabled best one (a later
    action replaces the best only if strictly better). A code whose action is disabled (an
    empty row) gets NaN.
    """
    for k in range(codes.shape[0]):
        s = codes[k] // width
        m_next = next_monitor[class_of[s], codes[k] % width]
        first = True
        best[k] = np.nan
        for a in range(n_actions):
            if chosen[k] >= 0 and a != chosen[k]:
                continue
            row = a * n_states + s
            start, end = indptr[row], indptr[row + 1]
            if start == end:
                continue
            buffer = np.empty(end - start)
            for e in range(start, end):
                target = indices[e]
                judged = decision[class_of[target], m_next]
                if judged != 0:
                    buffer[e - start] = 1.0 if judged > 0 else 0.0
                    continue
                buffer[e - start] = next_dense[target * width + m_next]
            q = _robust_row_compiled(buffer, low[start:end], high[start:end], pessimistic,
                                     centre[start:end], radius[row])
            if first or (q > best[k] if maximise else q < best[k]):
                best[k] = q
                choice[k] = a
                first = False


def robust_layer_backup(
    bounds: tuple[np.ndarray, ...],
    n_states: int,
    n_actions: int,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    decision: np.ndarray,
    width: int,
    codes: np.ndarray,
    next_codes: np.ndarray,
    next_values: np.ndarray,
    pessimistic: bool,
    maximise: bool = True,
    chosen: np.ndarray | None = None,
    compiled: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The robust backup of one time layer of reached product states (the codes ``s · W + i``).

    Parameters
    ----------
    bounds : tuple of ndarray
        :func:`stack_bounds`'s rows (row ``a · S + s``).
    n_states, n_actions : int
    class_of : ndarray of int64, shape ``(S,)``
    next_monitor : ndarray of int64, shape ``(L, W)``
        The monitor position after leaving a state of class ℓ from position i.
    decision : ndarray of int8, shape ``(L, W)``
        Φ's verdict on entering a state of class ℓ in position i' at the next time (0: open).
    width : int
        W.
    codes, next_codes : ndarray of int64
        This layer's codes, and the next layer's, sorted.
    next_values : ndarray of float64
        The next layer's values, in the order of `next_codes`.
    pessimistic, maximise : bool
        The adversary minimises (True) or maximises; the policy maximises or minimises.
    chosen : ndarray of int64, optional
        An action per code (a policy's); by default the policy's best.
    compiled : bool
        The numba kernel (default) or the same loop in the interpreter (tests), equal to
        the bit.

    Returns
    -------
    best : ndarray of float64
        NaN where the chosen action is disabled.
    choice : ndarray of int16
    """
    n = len(codes)
    best, choice = np.empty(n), np.zeros(n, np.int16)
    # the next layer's values at their codes, one read away (its memory is the caller's to
    # reserve: S · W doubles)
    next_dense = np.zeros(int(n_states) * int(width))
    next_dense[np.asarray(next_codes, np.int64)] = next_values
    chosen = np.full(n, -1, np.int64) if chosen is None else np.asarray(chosen, np.int64)
    arguments = (*bounds, int(n_states), int(n_actions),
                 np.ascontiguousarray(class_of, np.int64),
                 np.ascontiguousarray(next_monitor, np.int64),
                 np.ascontiguousarray(decision, np.int8), int(width),
                 np.ascontiguousarray(codes, np.int64), next_dense, bool(pessimistic),
                 bool(maximise), chosen, best, choice)
    if compiled:
        _layer_q_compiled(*arguments)
    else:  # the same loop run by the interpreter (the rows still by the compiled greedy)
        _layer_q_compiled.py_func(*arguments)
    return best, choice
