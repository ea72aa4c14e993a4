"""One backward step over reachable product states, in NumPy and SciPy (the compiled kernel's twin).

Backward induction restricted to the product states the initial state reaches with Φ
undecided (:mod:`stlverify.solve.reachable`) handles a time layer as a sorted array of product
codes ``s · M + m``. One step computes, for every code of layer t and every action a,

    Q(s, m, a) = Σ_j P_a(s, j) · V_{t+1}(j, m'),   m' = next_monitor[class_of[s], m],

where ``V_{t+1}(j, m')`` is 1 or 0 if Φ is decided on entering ``(j, m')`` at t + 1 (the
verdict of docs/semantics.md, "Problems 1 and 3"), and otherwise the value of that code in
layer t + 1, found by binary search in its sorted codes. :mod:`stlverify.product.reachable_kernels`
does the same compiled; the tests hold the two equal to the last bit (the sums run in the same
order: the CSR row's, from 0). This module does not load numba.
"""

from __future__ import annotations

import numpy as np

from stlverify.stl.fragment import Decomposition

__all__ = [
    "ACCEPT_IF_SAT",
    "LAST_WINDOW",
    "NOT_DECIDED",
    "REJECT_IF_UNSAT",
    "layer_backup_twin",
    "layer_evaluate_twin",
    "successor_values",
    "verdict_mode",
]

#: How Φ's verdict reads a state entered at time t (docs/semantics.md, "Problems 1 and 3"):
#: no window ends at t ...
NOT_DECIDED = 0
#: ... the last window (t = T): 1 where the window is satisfied, 0 elsewhere ...
LAST_WINDOW = 1
#: ... a window of an outer F: 1 where satisfied, undecided elsewhere ...
ACCEPT_IF_SAT = 2
#: ... a window of an outer G: 0 where unsatisfied, undecided elsewhere.
REJECT_IF_UNSAT = 3


def verdict_mode(decomposition: Decomposition, t: int) -> int:
    """How :func:`stlverify.solve.objective.verdict` reads the states entered at time `t`.

    The same rule as ``verdict``, as one of the four constants the kernels take.

    Examples
    --------
    >>> from stlverify.stl.fragment import as_decomposition
    >>> parts = as_decomposition("G[1,2] G[0,0] x > 0")           # windows at t = 1, 2
    >>> [verdict_mode(parts, t) for t in range(3)] == [NOT_DECIDED, REJECT_IF_UNSAT, LAST_WINDOW]
    True
    """
    if t not in decomposition.window_times:
        return NOT_DECIDED
    if t == decomposition.T:
        return LAST_WINDOW
    return ACCEPT_IF_SAT if decomposition.outer == "F" else REJECT_IF_UNSAT


def successor_values(
    targets: np.ndarray,
    sat: np.ndarray,
    mode: int,
    next_codes: np.ndarray,
    next_values: np.ndarray,
) -> np.ndarray:
    """V_{t+1} of the product codes `targets`: the verdict where decided, else the layer's value.

    Parameters
    ----------
    targets : ndarray of int64
        Product codes ``s · M + m`` entered at t + 1.
    sat : ndarray of bool, shape ``(S · M,)``
        Whether the window ending in each product state is satisfied.
    mode : int
        :func:`verdict_mode` at t + 1.
    next_codes, next_values : ndarray of int64, ndarray of float64
        Layer t + 1's sorted undecided codes and their values.

    Returns
    -------
    ndarray of float64
        NaN for a code neither decided nor in the layer (which no successor of layer t is).
    """
    value = np.full(len(targets), np.nan)
    position = np.searchsorted(next_codes, targets)
    found = position < len(next_codes)
    found[found] = next_codes[position[found]] == targets[found]
    value[found] = next_values[position[found]]
    if mode == LAST_WINDOW:
        value = sat[targets].astype(np.float64)
    elif mode == ACCEPT_IF_SAT:
        value[sat[targets]] = 1.0
    elif mode == REJECT_IF_UNSAT:
        value[~sat[targets]] = 0.0
    return value


def _expected(matrix, class_of, next_monitor, sat, codes, next_codes, next_values, mode):
    """``Σ_j P(s, j) · V_{t+1}(j, m')`` for every code, summed in CSR row order from 0."""
    n_monitor = next_monitor.shape[1]
    s, m = np.divmod(codes, n_monitor)
    block = matrix[s].tocoo()
    m_next = next_monitor[class_of[s], m]
    targets = block.col.astype(np.int64) * n_monitor + m_next[block.row]
    value = successor_values(targets, sat, mode, next_codes, next_values)
    # bincount adds the weights in input order, row by row: the kernel's order
    return np.bincount(block.row, weights=block.data * value, minlength=len(codes))


def layer_backup_twin(
    transitions,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    sat: np.ndarray,
    codes: np.ndarray,
    next_codes: np.ndarray,
    next_values: np.ndarray,
    mode: int,
    maximise: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """One backward step over the codes of a layer: best expected V_{t+1} and its first action.

    Parameters
    ----------
    transitions : sequence of scipy.sparse.csr_matrix, each ``(S, S)``
        The MDP's ``P_a``.
    class_of : ndarray of int64, shape ``(S,)``
        Each MDP state's label class.
    next_monitor : ndarray of int64, shape ``(L, M)``
        The monitor's update per label class.
    sat : ndarray of bool, shape ``(S · M,)``
    codes : ndarray of int64
        Layer t's product codes ``s · M + m``.
    next_codes, next_values, mode
        As for :func:`successor_values`.
    maximise : bool

    Returns
    -------
    best : ndarray of float64, shape ``(len(codes),)``
    choice : ndarray of int16, shape ``(len(codes),)``
        The first action attaining `best`.

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> stay, move = sp.csr_matrix(np.eye(2)), sp.csr_matrix(np.array([[0.0, 1], [1, 0]]))
    >>> sat = np.array([False, True])                  # one monitor state; state 1 satisfies
    >>> best, choice = layer_backup_twin(
    ...     [stay, move], np.zeros(2, np.int64), np.zeros((1, 1), np.int64), sat,
    ...     np.array([0]), np.array([], np.int64), np.array([]), LAST_WINDOW, True)
    >>> best.tolist(), choice.tolist()
    ([1.0], [1])
    """
    best = np.empty(len(codes))
    choice = np.zeros(len(codes), np.int16)
    for action, matrix in enumerate(transitions):
        value = _expected(matrix, class_of, next_monitor, sat, codes, next_codes, next_values,
                          mode)
        if action == 0:
            better = np.ones(len(codes), bool)
        else:
            better = value > best if maximise else value < best
        best[better] = value[better]
        choice[better] = action
    return best, choice


def layer_evaluate_twin(
    transitions,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    sat: np.ndarray,
    codes: np.ndarray,
    chosen: np.ndarray,
    next_codes: np.ndarray,
    next_values: np.ndarray,
    mode: int,
) -> np.ndarray:
    """Expected V_{t+1} under the action `chosen[i]` in each code (see :func:`layer_backup_twin`)."""
    out = np.empty(len(codes))
    for action in np.unique(chosen):
        here = chosen == action
        out[here] = _expected(transitions[int(action)], class_of, next_monitor, sat, codes[here],
                              next_codes, next_values, mode)
    return out
