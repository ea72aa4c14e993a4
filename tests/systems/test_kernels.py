"""The backup kernel: compiled and plain twins bit-identical, each row against a linear program."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from stlverify.stl.parse import parse
from stlverify.systems import abstract, certify_system, system_from_dict, uniform_partition
from stlverify.systems.kernels import bound_row, q_values, q_values_plain


def _system(n, seed):
    rng = np.random.default_rng(seed)
    A = np.eye(n) * rng.uniform(0.7, 1.0, n) + rng.uniform(-0.1, 0.1, (n, n)) * (1 - np.eye(n))
    return system_from_dict({
        "states": ["x", "y", "z"][:n], "domain": [[0, 4]] * n,
        "dynamics": {"A": A.tolist(), "B": np.eye(n).tolist()},
        "inputs": [[0.0] * n, [0.4] * n, [-0.3] * n],
        "noise": {"std": rng.uniform(0.1, 0.5, n).tolist()}})


@pytest.mark.parametrize("n, cells", [(1, 30), (1, 300), (2, 9), (2, 80), (3, 5)])
@pytest.mark.parametrize("intervals", ["decoupled", "joint"])
def test_compiled_and_plain_agree_bit_for_bit(n, cells, intervals):
    system = _system(n, n)
    model = abstract(system, uniform_partition(system.domain, cells))
    if cells >= 80:  # rows longer than 32 entries take the merge sort
        longest = (max(model.window_sizes) if intervals == "decoupled"
                   else np.prod(model.window_sizes))
        assert longest > 32
    rng = np.random.default_rng(0)
    V = rng.random(model.partition.n_cells)
    cells = rng.choice(model.partition.n_cells, min(40, model.partition.n_cells), replace=False)
    for pessimistic in (True, False):
        fast = q_values(model, V, cells, pessimistic=pessimistic, intervals=intervals)
        slow = q_values_plain(model, V, cells, pessimistic=pessimistic, intervals=intervals)
        assert np.array_equal(fast, slow)


def _linear_program(values, lo, hi, pessimistic):
    sign = 1.0 if pessimistic else -1.0
    result = linprog(sign * values, A_eq=np.ones((1, len(values))), b_eq=[1.0],
                     bounds=list(zip(lo, hi)), method="highs")
    assert result.status == 0
    return sign * result.fun


@settings(max_examples=60, database=None)
@given(st.integers(2, 12), st.integers(0, 2**31), st.booleans())
def test_a_row_bounds_its_linear_program_tightly(k, seed, pessimistic):
    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.ones(k))
    lo = np.clip(p - rng.uniform(0, 0.2, k), 0, 1)
    hi = np.clip(p + rng.uniform(0, 0.2, k), 0, 1)
    values = rng.random(k)
    values[rng.random(k) < 0.3] = values[0]  # ties
    exact = _linear_program(values, lo, hi, pessimistic)
    bound = bound_row(values, lo, hi, pessimistic)
    if pessimistic:
        assert exact - 1e-9 <= bound <= exact + 1e-15
    else:
        assert exact - 1e-15 <= bound <= exact + 1e-9


def test_decoupled_is_never_looser_than_joint():
    """Every nested per-axis choice is a joint distribution: decoupled bounds are inside."""
    system = _system(2, 5)
    spec = "F[0,4] (x > 3 & y > 3) & G[0,4] (x > 0.5)"
    model = abstract(system, uniform_partition(system.domain, 12, parse(spec), system.states))
    decoupled = certify_system(model, spec, intervals="decoupled")
    joint = certify_system(model, spec, intervals="joint")
    assert (decoupled.lower >= joint.lower - 1e-12).all()
    assert (decoupled.upper <= joint.upper + 1e-12).all()
    assert (decoupled.lower > joint.lower + 1e-3).any()  # and strictly tighter somewhere


@pytest.mark.parametrize("n", [1, 2, 3])
def test_the_per_slab_bounds_compiled_and_plain_agree_bit_for_bit(n):
    """The abstraction's compiled kernel and its plain twin build the same arrays."""
    system = _system(n, 10 + n)
    partition = uniform_partition(system.domain, {1: 40, 2: 9, 3: 4}[n])
    fast = abstract(system, partition)
    slow = abstract(system, partition, compiled=False)
    for name in ("starts", "lengths", "bounds", "offsets", "rest"):
        assert np.array_equal(getattr(fast, name), getattr(slow, name)), name


def test_the_per_slab_bounds_are_the_masses_of_the_window_slabs():
    """A row's bounds, from the compiled kernel, against mass_bounds slab by slab and sums."""
    from stlverify.systems.gaussian import mass_bounds

    system = _system(2, 4)
    model = abstract(system, uniform_partition(system.domain, 10))
    lo_corner, hi_corner = model.partition.corners(np.arange(model.partition.n_cells))
    rng = np.random.default_rng(1)
    checked = 0
    for r in rng.choice(model.n_rows, 40, replace=False):
        c, u = divmod(int(r), system.n_inputs)
        mu_lo, mu_hi = system.image(lo_corner[c:c + 1], hi_corner[c:c + 1], u)
        # abstract widens the image by the correlated noise's reach (0 here), rounding outward
        mu_lo, mu_hi = np.nextafter(mu_lo - 0.0, -np.inf), np.nextafter(mu_hi + 0.0, np.inf)
        for axis, e in enumerate(model.partition.edges):
            lo, hi = model.axis_bounds(axis, int(r))
            start, length = int(model.starts[axis, r]), int(model.lengths[axis, r])
            slabs = np.arange(start, start + length)
            want_lo, want_hi = mass_bounds(e[slabs], e[slabs + 1], mu_lo[0, axis],
                                           mu_hi[0, axis], float(system.noise_std[axis]))
            assert np.array_equal(lo[slabs], want_lo) and np.array_equal(hi[slabs], want_hi)
            assert not lo[:start].any() and not lo[start + length:].any()
            # the window and its rest hold all the mass: sum of lows + rest low <= 1 <= ...
            assert lo[slabs].sum() + model.rest[axis, r, 0] <= 1 + 1e-12
            assert hi[slabs].sum() + model.rest[axis, r, 1] >= 1 - 1e-12
            checked += length
    assert checked > 100
