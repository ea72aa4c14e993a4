"""stlverify.arrays against np.unique, the definition it stands in for."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.arrays import distinct, distinct_rows, first_of_runs


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 50), st.integers(1, 4), st.integers(1, 30), st.integers(0, 2**32 - 1))
def test_distinct_is_numpys_unique(n, ndim, spread, seed):
    rng = np.random.default_rng(seed)
    shape = (n,) if ndim == 1 else (n, ndim)
    values = rng.integers(-spread, spread, shape)
    assert np.array_equal(distinct(values), np.unique(values))
    ordered = np.sort(values, axis=None)
    keep = first_of_runs(ordered)
    assert np.array_equal(np.flatnonzero(keep), np.unique(ordered, return_index=True)[1])


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 70), st.integers(1, 40), st.floats(0.0, 1.0), st.integers(0, 2**32 - 1))
def test_distinct_rows_are_numpys_unique_rows(n_columns, n_rows, share, seed):
    # every branch: counted (≤ 20 columns), packed and sorted (≤ 62), np.unique (0 or > 62)
    rng = np.random.default_rng(seed)
    truth = rng.random((n_rows, n_columns)) < share
    rows, inverse = distinct_rows(truth)
    expected, expected_inverse = np.unique(truth, axis=0, return_inverse=True)
    assert np.array_equal(rows, expected)
    assert inverse.dtype == np.int64 and np.array_equal(inverse, expected_inverse.ravel())
