"""Distinct values and rows of arrays without ``np.unique``, and the engine's integer types.

NumPy 2's ``np.unique`` imports ``numpy.ma`` on its first call, which costs a fresh process
10–20 ms — as much as a small model's whole solve. The solve path numbers a model's label
classes and a layer's states with these instead; they return what ``np.unique`` returns.

Examples
--------
>>> import numpy as np
>>> distinct(np.array([3, 1, 3, 2])).tolist()
[1, 2, 3]
>>> rows, inverse = distinct_rows(np.array([[True, False], [False, False], [True, False]]))
>>> rows.tolist(), inverse.tolist()
([[False, False], [True, False]], [1, 0, 1])
"""

from __future__ import annotations

import numpy as np

__all__ = ["choice_type", "code_type", "distinct", "distinct_rows", "first_of_runs"]

#: Boolean rows of up to this many columns are numbered by packing each into an int64 …
PACKED_COLUMNS = 62
#: … and of up to this many by counting the packed values, without a sort.
COUNTED_COLUMNS = 20


def first_of_runs(ordered: np.ndarray) -> np.ndarray:
    """A mask of the entries of a sorted 1-D array that differ from the one before.

    Examples
    --------
    >>> first_of_runs(np.array([1, 1, 2, 5, 5])).tolist()
    [True, False, True, True, False]
    """
    keep = np.empty(len(ordered), bool)
    if len(ordered):
        keep[0] = True
        np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
    return keep


def distinct(values: np.ndarray) -> np.ndarray:
    """The distinct values of an array, flattened and ascending (``np.unique(values)``).

    Examples
    --------
    >>> distinct(np.array([2, 2, 0])).tolist()
    [0, 2]
    """
    ordered = np.sort(values, axis=None)
    return ordered[first_of_runs(ordered)]


def distinct_rows(truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a boolean ``(S, n)`` array and each row's index among them.

    As ``np.unique(truth, axis=0, return_inverse=True)`` (rows in lexicographic order, False
    before True, column 0 first), with the inverse as int64 of shape ``(S,)``. Each row is
    packed into one integer, column 0 the most significant bit, so that the integers sort as
    the rows do; up to :data:`COUNTED_COLUMNS` columns they are counted (O(S)), up to
    :data:`PACKED_COLUMNS` sorted, and wider rows go to ``np.unique``.

    Examples
    --------
    >>> rows, inverse = distinct_rows(np.array([[1, 1], [0, 1], [1, 1]], bool))
    >>> rows.astype(int).tolist(), inverse.tolist()
    ([[0, 1], [1, 1]], [1, 0, 1])
    """
    truth = np.asarray(truth, dtype=bool)
    n = truth.shape[1]
    if not 0 < n <= PACKED_COLUMNS:
        rows, inverse = np.unique(truth, axis=0, return_inverse=True)
        return rows, inverse.ravel().astype(np.int64)
    shifts = np.arange(n - 1, -1, -1, dtype=np.int64)
    keys = truth.astype(np.int64) @ np.left_shift(np.int64(1), shifts)
    if n <= COUNTED_COLUMNS:
        present = np.zeros(2**n, bool)
        present[keys] = True
        values = np.flatnonzero(present)
        inverse = (np.cumsum(present) - 1)[keys]
    else:
        order = np.argsort(keys, kind="stable")
        first = first_of_runs(keys[order])
        values = keys[order[first]]
        inverse = np.empty(len(keys), np.int64)
        inverse[order] = np.cumsum(first) - 1
    rows = ((values[:, None] >> shifts) & 1).astype(bool)
    return rows, inverse.astype(np.int64)


def code_type(n_states: int, width: int):
    """The integer type of the engine's local codes ``ℓ · W + i``: int32 where every code of
    `n_states` MDP states and `width` monitor positions fits (``S · W < 2³¹``), else int64.

    Examples
    --------
    >>> code_type(100_000, 400).__name__, code_type(2**30, 4).__name__
    ('int32', 'int64')
    """
    return np.int32 if n_states * max(width, 1) < 2**31 else np.int64


def choice_type(n_actions: int):
    """The integer type of the actions a policy keeps: int8 for at most 127 actions, else
    int16.

    Examples
    --------
    >>> choice_type(12).__name__, choice_type(300).__name__
    ('int8', 'int16')
    """
    return np.int8 if n_actions <= 127 else np.int16
