"""Rounding: every Gaussian mass bound, recomputed at 50 digits with mpmath, brackets the exact value."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from stlverify.systems import abstract, system_from_dict, uniform_partition
from stlverify.systems.gaussian import mass_bounds, point_mass_bounds

mpmath.mp.dps = 50


def exact_mass(a: float, b: float, mu: float, sigma: float) -> mpmath.mpf:
    """Pr[a <= X <= b], X ~ N(mu, sigma^2), at 50 digits (independent of scipy)."""
    def upper_tail(z):  # Pr[X > z] via erfc: no cancellation in either tail
        if z == np.inf:
            return mpmath.mpf(0)
        if z == -np.inf:
            return mpmath.mpf(1)
        w = (mpmath.mpf(z) - mpmath.mpf(mu)) / (mpmath.mpf(sigma) * mpmath.sqrt(2))
        return mpmath.erfc(w) / 2
    def lower_tail(z):  # Pr[X < z]
        if z == np.inf:
            return mpmath.mpf(1)
        if z == -np.inf:
            return mpmath.mpf(0)
        w = (mpmath.mpf(z) - mpmath.mpf(mu)) / (mpmath.mpf(sigma) * mpmath.sqrt(2))
        return mpmath.erfc(-w) / 2
    if a >= mu:
        return upper_tail(a) - upper_tail(b)
    if b <= mu:
        return lower_tail(b) - lower_tail(a)
    return 1 - lower_tail(a) - upper_tail(b)


def _draws(rng, count):
    mu = rng.uniform(-5, 5, count)
    sigma = 10.0 ** rng.uniform(-3, 1, count)
    # interval ends from the body to 40 standard deviations out, and infinite ones
    a = mu + sigma * rng.choice([-40, -8, -3, -1, 0, 0.5, 2, 6, 30], count) \
        + sigma * rng.uniform(-0.5, 0.5, count)
    width = sigma * 10.0 ** rng.uniform(-4, 1.5, count)
    b = a + width
    a = np.where(rng.random(count) < 0.1, -np.inf, a)
    b = np.where(rng.random(count) < 0.1, np.inf, b)
    return a, b, mu, sigma


def test_point_bounds_bracket_the_exact_mass():
    rng = np.random.default_rng(0)
    a, b, mu, sigma = _draws(rng, 400)
    checked = 0
    for i in range(len(a)):
        lo, hi = point_mass_bounds(a[i:i + 1], b[i:i + 1], mu[i:i + 1], float(sigma[i]))
        exact = exact_mass(a[i], b[i], mu[i], sigma[i])
        assert mpmath.mpf(float(lo[0])) <= exact <= mpmath.mpf(float(hi[0])), (a[i], b[i], mu[i])
        # and tight: within 1e-10 relative (or absolute, for tiny masses)
        assert float(hi[0]) - float(lo[0]) <= 1e-10 * max(float(exact), 1e-290) + 1e-290 \
            or float(hi[0] - lo[0]) < 1e-11
        checked += exact > 1e-300
    assert checked > 250


def test_box_bounds_bracket_the_exact_extremes():
    rng = np.random.default_rng(1)
    a, b, mu, sigma = _draws(rng, 250)
    spread = sigma * 10.0 ** rng.uniform(-2, 1, len(a))
    for i in range(len(a)):
        mu_lo, mu_hi = mu[i] - spread[i], mu[i] + spread[i]
        lo, hi = mass_bounds(a[i:i + 1], b[i:i + 1], np.array([mu_lo]), np.array([mu_hi]),
                             float(sigma[i]))
        # exact extremes: the minimum at an end, the maximum at the clipped midpoint
        ends = [exact_mass(a[i], b[i], m, sigma[i]) for m in (mu_lo, mu_hi)]
        middle = (mpmath.mpf(a[i]) + mpmath.mpf(b[i])) / 2 if np.isfinite(a[i]) and np.isfinite(b[i]) else None
        if middle is None:
            peak = max(ends)
        else:
            m = min(max(middle, mpmath.mpf(mu_lo)), mpmath.mpf(mu_hi))
            peak = exact_mass(a[i], b[i], float(m), sigma[i])
            # the float midpoint can sit an ulp off: the true peak is the larger of the two
            root = mpmath.sqrt(2) * mpmath.mpf(sigma[i])
            peak = max(peak, (mpmath.erfc((mpmath.mpf(a[i]) - m) / root)
                              - mpmath.erfc((mpmath.mpf(b[i]) - m) / root)) / 2)
        # a dense scan of the box never goes below lo nor above hi
        scan = [exact_mass(a[i], b[i], float(m), sigma[i])
                for m in np.linspace(mu_lo, mu_hi, 9)]
        assert mpmath.mpf(float(lo[0])) <= min(ends + scan)
        assert max([peak] + scan) <= mpmath.mpf(float(hi[0]))


@pytest.mark.parametrize("intervals_seed", [0, 1])
def test_the_abstraction_bounds_contain_the_mass_from_points_of_the_cell(intervals_seed):
    """For sampled rows and points x of the cell, the true per-axis mass lies in the bounds."""
    rng = np.random.default_rng(intervals_seed)
    system = system_from_dict({
        "states": ["x", "y"], "domain": [[0, 5], [-1, 2]],
        "dynamics": {"A": [[0.9, 0.2], [-0.1, 1.0]], "B": [[1.0], [0.3]], "c": [0.1, -0.05]},
        "inputs": [[-0.5], [0.0], [0.7]], "noise": {"std": [0.15, 0.05]}})
    model = abstract(system, uniform_partition(system.domain, (13, 9)))
    for row in rng.choice(model.n_rows, 25, replace=False):
        cell, u = divmod(int(row), system.n_inputs)
        lo_corner, hi_corner = model.partition.corners(np.array([cell]))
        for _ in range(3):
            x = rng.uniform(lo_corner[0], hi_corner[0])
            mean = np.asarray(system.A, float) @ x + np.asarray(system.B) @ system.inputs[u] \
                + system.c
            for axis, edges in enumerate(model.partition.edges):
                low, high = model.axis_bounds(axis, int(row))
                sigma = system.noise_std[axis]
                for k in range(len(edges) - 1):
                    exact = exact_mass(edges[k], edges[k + 1], mean[axis], sigma)
                    assert exact <= mpmath.mpf(float(high[k])) + 0 or (
                        high[k] == 0 and exact < model.tolerance)
                    assert mpmath.mpf(float(low[k])) <= exact
                # the rest (outside the window) holds whatever the window does not
                start = model.starts[axis, row]
                end = start + model.lengths[axis, row]
                window = exact_mass(edges[start], edges[end], mean[axis], sigma)
                rest_lo, rest_hi = model.rest[axis, row]
                assert mpmath.mpf(float(rest_lo)) <= 1 - window <= mpmath.mpf(float(rest_hi))
