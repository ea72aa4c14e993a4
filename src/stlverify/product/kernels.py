"""Compiled kernels (numba) for the products' hot loops, each with a plain NumPy/SciPy twin.

The Bellman backup of an implicit product is ``max_a P_a[rows_ℓ] @ V_next[:, update[ℓ]]`` per
label class ℓ. SciPy does each product well but then every action's ``(S, M)`` result must be
allocated and compared, which costs more than the arithmetic; the kernel below does the
products, the maximum and the arg-maximum in one pass over each row, on every core. The twin in
:class:`stlverify.product.Product` (``backup(..., compiled=False)``) is the reference the tests
hold it to.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = ["backup_kernel", "stack_transitions", "PARALLEL_FROM"]

#: Work (multiply-adds) from which the backup runs on every core: below it, waking the
#: thread pool costs more than it saves, most of all on a loaded machine.
PARALLEL_FROM = 5_000_000


def stack_transitions(matrices: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One CSR structure for all actions: row ``a · S + s`` is action a's row s.

    Parameters
    ----------
    matrices : sequence of scipy.sparse.csr_matrix, each ``(S, S)``

    Returns
    -------
    indptr : ndarray of int64, shape ``(A · S + 1,)``
    indices : ndarray of int64
    data : ndarray of float64

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> indptr, indices, data = stack_transitions([sp.eye(2, format="csr")] * 2)
    >>> indptr.tolist(), indices.tolist()
    ([0, 1, 2, 3, 4], [0, 1, 0, 1])
    """
    indptr = [np.zeros(1, np.int64)]
    offset = 0
    for matrix in matrices:
        indptr.append(matrix.indptr[1:].astype(np.int64) + offset)
        offset += matrix.nnz
    indices = np.concatenate([matrix.indices for matrix in matrices]).astype(np.int64)
    data = np.concatenate([matrix.data for matrix in matrices]).astype(np.float64)
    return np.concatenate(indptr), indices, data


def _backup(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    n_actions: int,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    values_next: np.ndarray,
    maximise: bool,
    rows: np.ndarray,
    best: np.ndarray,
    choice: np.ndarray,
) -> None:  # pragma: no cover - compiled; checked against its twin in the tests
    """``best[i, m] = max_a Σ_j P_a(s, j) · V_next[j, next_monitor[class_of[s], m]]``, s = rows[i].

    Compiled twice below, for one core and for all. The maximum (or minimum) runs over the
    actions enabled in s, those whose row is not empty; every state has one.

    Writes `best` (float64, ``(R, M)``) and `choice` (int16, ``(R, M)``, the first enabled action
    attaining it). The sums run in the same order as SciPy's CSR product, so results agree
    with the twin to the last bit.
    """
    n_states, n_monitor = values_next.shape
    for i in prange(len(rows)):
        s = rows[i]
        update = next_monitor[class_of[s]]
        total = np.empty(n_monitor)
        first = True
        for a in range(n_actions):
            row = a * n_states + s
            if indptr[row] == indptr[row + 1]:
                continue  # an empty row: a not enabled in s (docs/semantics.md, "Model files")
            total[:] = 0.0
            for j in range(indptr[row], indptr[row + 1]):
                p = data[j]
                target = values_next[indices[j]]
                for m in range(n_monitor):
                    total[m] += p * target[update[m]]
            if first:
                first = False
                for m in range(n_monitor):
                    best[i, m] = total[m]
                    choice[i, m] = a
            else:
                for m in range(n_monitor):
                    better = total[m] > best[i, m] if maximise else total[m] < best[i, m]
                    if better:
                        best[i, m] = total[m]
                        choice[i, m] = a


_backup_serial = njit(cache=True)(_backup)
_backup_parallel = njit(parallel=True, cache=True)(_backup)


def backup_kernel(
    indptr: np.ndarray,
    indices: np.ndarray,
    data: np.ndarray,
    n_actions: int,
    class_of: np.ndarray,
    next_monitor: np.ndarray,
    values_next: np.ndarray,
    maximise: bool,
    rows: np.ndarray,
    best: np.ndarray,
    choice: np.ndarray,
) -> None:
    """The compiled backup, on one core or on all of them by the amount of work.

    Parameters and results as in the compiled body: ``best[i, m] = max_a Σ_j P_a(s, j) ·
    V_next[j, next_monitor[class_of[s], m]]`` for ``s = rows[i]``, and `choice` the first
    action attaining it.
    """
    n_states = values_next.shape[0]
    per_row = (indptr[-1] / max(n_states, 1)) * values_next.shape[1]
    kernel = _backup_parallel if len(rows) * per_row >= PARALLEL_FROM else _backup_serial
    kernel(indptr, indices, data, n_actions, class_of, next_monitor, values_next, maximise,
           rows, best, choice)
