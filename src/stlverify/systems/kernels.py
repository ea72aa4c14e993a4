"""The robust backup of an abstraction's rows: a numba kernel and its plain-Python twin.

One row ``(c, u)`` and next-step values ``V`` over the cells (the sink worth ``v_sink``: 0
for the lower bound, 1 for the upper) give ``min`` (pessimistic) or ``max`` (optimistic) of
``E[V(c')]`` over the successor distributions the bounds allow:

- **decoupled** (default): the successor is a product of per-axis distributions, each
  inside its axis's bounds (window slabs and the rest). The expectation is reduced one axis
  at a time, last axis first; at each step the adversary picks that axis's distribution
  anew for every value of the axes before it, which can only help it, so the result is a
  sound bound, and never looser than the joint one (every such nested choice is a joint
  distribution inside the joint intervals).
- **joint**: one distribution over the window's target cells and the sink, each entry inside
  the product of its per-axis bounds.

Every reduction is the optimum over ``{l ≤ p ≤ u, Σ p = 1}`` of ``Σ p_j v_j``. The greedy
sort of :mod:`stlverify.certify.kernels` finds the critical value λ; the bound returned is
the dual value ``λ + Σ_j min((v_j − λ) l_j, (v_j − λ) u_j)`` (pessimistic; max for the
optimistic side), which bounds ``Σ p_j v_j`` for every p of the set whatever λ is (weak
duality), and equals the optimum at the greedy's λ. Its floating-point error is at most
``(k + 3) 2⁻⁵² (|λ| + Σ |terms|)`` for k entries; that is subtracted (added), so every
reduction is rounded outward. The joint entries' products are rounded outward the same way.

:func:`q_values` runs the compiled kernel; :func:`q_values_plain` the same code uncompiled
(tests hold the two bit-identical).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import register_jitable

__all__ = ["q_values", "q_values_plain", "bound_row", "DECOUPLED", "JOINT"]

#: Interval forms of the backup.
DECOUPLED, JOINT = "decoupled", "joint"

_UNIT = 2.0**-52
_TINY = 1e-300


@register_jitable
def _sort_order(values, k, pessimistic, order):
    """Stable order of ``values[:k]``: ascending (pessimistic) or descending, into `order`.

    A stable order is unique (ties by index), so the two methods below agree exactly.
    """
    if k > 32:  # long rows: merge sort
        if pessimistic:
            order[:k] = np.argsort(values[:k], kind="mergesort")
        else:
            order[:k] = np.argsort(-values[:k], kind="mergesort")
        return
    for j in range(k):
        order[j] = j
    for j in range(1, k):  # insertion sort: rows are short, and it allocates nothing
        current = order[j]
        v = values[current]
        position = j - 1
        while position >= 0 and ((values[order[position]] > v) if pessimistic
                                 else (values[order[position]] < v)):
            order[position + 1] = order[position]
            position -= 1
        order[position + 1] = current


@register_jitable
def _bound_row(values, lo, hi, k, pessimistic, order):
    """Outward-rounded optimum of ``Σ p_j v_j`` over ``lo ≤ p ≤ hi``, ``Σ p = 1`` (k entries)."""
    _sort_order(values, k, pessimistic, order)
    remaining = 1.0
    for j in range(k):
        remaining -= lo[j]
    critical = values[order[k - 1]]
    for position in range(k):
        j = order[position]
        room = hi[j] - lo[j]
        if room >= remaining:
            critical = values[j]
            break
        remaining -= room
    total = critical
    size = abs(critical)
    for j in range(k):
        d = values[j] - critical
        if pessimistic:
            term = d * lo[j] if d > 0.0 else d * hi[j]
        else:
            term = d * hi[j] if d > 0.0 else d * lo[j]
        total += term
        size += abs(term)
    error = (k + 3) * _UNIT * size + (k + 1) * _TINY
    if pessimistic:
        return max(np.nextafter(total - error, -np.inf), 0.0)
    return min(np.nextafter(total + error, np.inf), 1.0)


@register_jitable
def _row_value(V, sink, starts, lengths, bounds, offsets, rest, strides, r, pessimistic,
               joint, escape, values, low, high, index, order, group, glow, ghigh):
    """The backup of one row (see the module docstring); buffers passed in."""
    n = starts.shape[0]
    total = 1
    for i in range(n):
        total *= lengths[i, r]
    if total == 0:  # some axis puts all its mass in its rest: the sink
        return sink
    for i in range(n):
        index[i] = 0
    # gather V over the window box, C order (last axis fastest)
    for p in range(total):
        cell = 0
        for i in range(n):
            cell += (starts[i, r] + index[i]) * strides[i]
        values[p] = V[cell]
        if joint:
            a = 1.0
            b = 1.0
            for i in range(n):
                a = np.nextafter(a * bounds[r, 0, offsets[i] + index[i]], -np.inf)
                b = np.nextafter(b * bounds[r, 1, offsets[i] + index[i]], np.inf)
            low[p] = max(a, 0.0)
            high[p] = min(b, 1.0)
        i = n - 1
        while i >= 0:
            index[i] += 1
            if index[i] < lengths[i, r]:
                break
            index[i] = 0
            i -= 1
    if joint:
        # Pr[no axis in its rest] lies in [prod (1 - rest_hi), prod (1 - rest_lo)]
        stay_hi = 1.0
        stay_lo = 1.0
        for i in range(n):
            stay_hi = np.nextafter(stay_hi * np.nextafter(1.0 - rest[i, r, 0], np.inf),
                                   np.inf)
            stay_lo = np.nextafter(stay_lo * np.nextafter(1.0 - rest[i, r, 1], -np.inf),
                                   -np.inf)
        values[total] = sink
        low[total] = max(np.nextafter(1.0 - min(stay_hi, 1.0), -np.inf), 0.0)
        high[total] = min(np.nextafter(1.0 - max(stay_lo, 0.0), np.inf), 1.0)
        result = _bound_row(values, low, high, total + 1, pessimistic, order)
    else:
        size = total
        for i in range(n - 1, -1, -1):  # reduce the last axis first
            k = lengths[i, r]
            groups = size // k
            for j in range(k):
                glow[j] = bounds[r, 0, offsets[i] + j]
                ghigh[j] = bounds[r, 1, offsets[i] + j]
            glow[k] = rest[i, r, 0]
            ghigh[k] = rest[i, r, 1]
            for g in range(groups):
                for j in range(k):
                    group[j] = values[g * k + j]
                group[k] = sink
                values[g] = _bound_row(group, glow, ghigh, k + 1, pessimistic, order)
            size = groups
        result = values[0]
    if escape > 0.0:  # the correlated noise's escape mass goes to the sink
        if pessimistic:
            result = max(np.nextafter(result - np.nextafter(escape * result, np.inf),
                                      -np.inf), 0.0)
        else:
            result = min(np.nextafter(result + escape, np.inf), 1.0)
    return result




def _q_values_py(V, sink, starts, lengths, bounds, offsets, rest, strides, cells, n_inputs,
                 pessimistic, joint, escape, capacity, widest, out):
    n = starts.shape[0]
    values = np.empty(capacity + 1)
    low = np.empty(capacity + 1)
    high = np.empty(capacity + 1)
    order = np.empty(capacity + 1, np.int64)
    group = np.empty(widest + 1)
    glow = np.empty(widest + 1)
    ghigh = np.empty(widest + 1)
    index = np.empty(n, np.int64)
    for i in range(cells.shape[0]):
        for u in range(n_inputs):
            r = cells[i] * n_inputs + u
            out[i, u] = _row_value(V, sink, starts, lengths, bounds, offsets, rest, strides, r,
                                   pessimistic, joint, escape, values, low, high, index, order,
                                   group, glow, ghigh)


_q_values_compiled = njit(cache=True)(_q_values_py)


def bound_row(values, lo, hi, pessimistic: bool = True) -> float:
    """The outward-rounded optimum of one row (compiled); see the module docstring.

    Examples
    --------
    >>> round(bound_row(np.array([0.0, 1.0]), np.array([0.2, 0.3]), np.array([0.7, 0.8])), 9)
    0.3
    """
    values = np.ascontiguousarray(values, np.float64)
    return float(_bound_row_compiled(values, np.ascontiguousarray(lo, np.float64),
                                     np.ascontiguousarray(hi, np.float64), len(values),
                                     bool(pessimistic), np.empty(len(values), np.int64)))


@njit(cache=True)
def _bound_row_compiled(values, lo, hi, k, pessimistic, order):  # pragma: no cover
    return _bound_row(values, lo, hi, k, pessimistic, order)


def _arguments(model, V, cells):
    capacity = int(np.prod(np.maximum(model.window_sizes, 1)))
    strides = model.partition.strides
    return (np.ascontiguousarray(V, np.float64), model.starts, model.lengths, model.bounds,
            model.offsets, model.rest, strides, np.ascontiguousarray(cells, np.int64),
            capacity)


def q_values(model, V: np.ndarray, cells: np.ndarray, *, pessimistic: bool,
             intervals: str = DECOUPLED) -> np.ndarray:
    """``q[i, u]``: the adversary's optimum of ``E[V]`` from cell ``cells[i]`` under input u.

    Parameters
    ----------
    model : Abstraction
    V : ndarray of float64, shape ``(C,)``
        Next-step values of the cells.
    cells : ndarray of int64
    pessimistic : bool
        Nature minimises (the sink worth 0) or maximises (the sink worth 1).
    intervals : {"decoupled", "joint"}

    Returns
    -------
    ndarray of float64, shape ``(len(cells), U)``
    """
    V, starts, lengths, bounds, offsets, rest, strides, cells, capacity = _arguments(
        model, V, cells)
    U = model.system.n_inputs
    out = np.empty((len(cells), U))
    _q_values_compiled(V, 0.0 if pessimistic else 1.0, starts, lengths, bounds, offsets, rest,
                       strides, cells, U, bool(pessimistic), intervals == JOINT,
                       float(model.escape), capacity, max(max(model.window_sizes), 1), out)
    return out


def q_values_plain(model, V: np.ndarray, cells: np.ndarray, *, pessimistic: bool,
                   intervals: str = DECOUPLED) -> np.ndarray:
    """The plain-Python twin of :func:`q_values` (tests only; slow)."""
    V, starts, lengths, bounds, offsets, rest, strides, cells, capacity = _arguments(
        model, V, cells)
    U = model.system.n_inputs
    out = np.empty((len(cells), U))
    _q_values_py(V, 0.0 if pessimistic else 1.0, starts, lengths, bounds, offsets, rest,
                 strides, cells, U, bool(pessimistic), intervals == JOINT,
                 float(model.escape), capacity, max(max(model.window_sizes), 1), out)
    return out
