"""Gaussian masses of intervals, and their extremes over a box of means, rounded outward.

For ``X ~ N(μ, σ²)`` and an interval ``[a, b]`` (a or b may be infinite) the mass is
``g(μ) = Φ((b − μ)/σ) − Φ((a − μ)/σ)``. It is unimodal in μ with its maximum at the
midpoint ``(a + b)/2``, so over ``μ ∈ [μ_lo, μ_hi]`` its minimum is ``min(g(μ_lo), g(μ_hi))``
and its maximum is ``g`` at the midpoint clipped into the box — both exact.

**Rounding.** Every bound is rounded outward. Differences and quotients are enclosed by
``np.nextafter`` after each operation (a result rounded to nearest is within one ulp of the
real one, so one step outward encloses it). The normal tails use ``math.erfc``, the C
library's ``erfc`` (the same function compiled and plain: numba calls it too); glibc's table of
known maximum errors lists at most 5 ulp for it on x86-64. Each value is widened by the
relative error :data:`ERFC_RELATIVE_ERROR` ``= 1e-12`` (about 4 500 ulp) and by the absolute
:data:`ERFC_ABSOLUTE_ERROR` ``= 1e-300`` (for subnormal results and underflow), then rounded
outward. Masses are formed from whichever tails are small (``Q(a) − Q(b)`` right of the mean,
``Φ(b) − Φ(a)`` left of it) so that no bound is a difference of two numbers near 1.
tests/systems/test_gaussian.py recomputes samples with mpmath at 50 digits.

The scalar functions (``point_mass``, ``box_mass``) are numba-jitable: the abstraction's
compiled kernel calls them per slab, and the vectorised :func:`point_mass_bounds` and
:func:`mass_bounds` loop over them in compiled code.

Examples
--------
>>> lo, hi = mass_bounds(np.array([-1.0]), np.array([1.0]), np.array([0.0]), np.array([0.0]),
...                      1.0)
>>> bool(lo[0] <= 0.6826894921370859 <= hi[0]), float(hi[0] - lo[0]) < 1e-11
(True, True)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable

__all__ = ["ERFC_RELATIVE_ERROR", "ERFC_ABSOLUTE_ERROR", "point_mass_bounds", "mass_bounds",
           "point_mass", "box_mass", "tail_quantile"]

#: Relative error assumed for ``math.erfc`` (glibc: at most 5 ulp known).
ERFC_RELATIVE_ERROR = 1e-12
#: Absolute error added besides: subnormal results lose relative precision, and erfc
#: underflows to 0 past w ≈ 26.5 where the true value is below 1e-300.
ERFC_ABSOLUTE_ERROR = 1e-300


@register_jitable
def _down(x):
    return np.nextafter(x, -np.inf)


@register_jitable
def _up(x):
    return np.nextafter(x, np.inf)


@register_jitable
def _scale(sigma):
    """An enclosure of ``σ √2``."""
    root = math.sqrt(2.0)
    return _down(sigma * _down(root)), _up(sigma * _up(root))


@register_jitable
def _quotient(low, high, s_lo, s_hi):
    """An enclosure of ``d / s`` for ``d ∈ [low, high]``, ``s ∈ [s_lo, s_hi]``, ``s > 0``."""
    return (_down(low / (s_lo if low < 0 else s_hi)),
            _up(high / (s_hi if high < 0 else s_lo)))


@register_jitable
def _half_erfc(w, upward):
    """An outer bound of ``erfc(w) / 2``: ``Q(w √2)``, decreasing in w."""
    value = math.erfc(w) * 0.5
    if upward:
        return min(_up(value * (1.0 + ERFC_RELATIVE_ERROR) + ERFC_ABSOLUTE_ERROR), 1.0)
    return max(_down(value * (1.0 - ERFC_RELATIVE_ERROR) - ERFC_ABSOLUTE_ERROR), 0.0)


@register_jitable
def _clip(x):
    return min(max(x, 0.0), 1.0)


@register_jitable
def point_mass(a, b, mu, sigma):
    """Enclosure ``(lo, hi)`` of ``Pr[a ≤ X ≤ b]``, ``X ~ N(mu, sigma²)``, for scalars.

    ``a < b`` (``-inf`` and ``+inf`` allowed), ``sigma > 0``. Numba-jitable.
    """
    s_lo, s_hi = _scale(sigma)
    if a == -np.inf:
        da_lo, da_hi = -np.inf, -np.inf
    else:
        da_lo, da_hi = _down(a - mu), _up(a - mu)
    if b == np.inf:
        db_lo, db_hi = np.inf, np.inf
    else:
        db_lo, db_hi = _down(b - mu), _up(b - mu)
    wa_lo, wa_hi = _quotient(da_lo, da_hi, s_lo, s_hi)
    wb_lo, wb_hi = _quotient(db_lo, db_hi, s_lo, s_hi)
    # Q(z) = erfc(w)/2 and Φ(z) = erfc(−w)/2 with w = z / √2
    if da_lo >= 0:  # the interval right of the mean: Q(a) − Q(b)
        lo = _down(_half_erfc(wa_hi, False) - _half_erfc(wb_lo, True))
        hi = _up(_half_erfc(wa_lo, True) - _half_erfc(wb_hi, False))
    elif db_hi <= 0:  # left of it: Φ(b) − Φ(a)
        lo = _down(_half_erfc(-wb_lo, False) - _half_erfc(-wa_hi, True))
        hi = _up(_half_erfc(-wb_hi, True) - _half_erfc(-wa_lo, False))
    else:  # around it: 1 − Φ(a) − Q(b)
        lo = _down(_down(1.0 - _half_erfc(-wa_hi, True)) - _half_erfc(wb_lo, True))
        hi = _up(_up(1.0 - _half_erfc(-wa_lo, False)) - _half_erfc(wb_hi, False))
    return _clip(lo), _clip(hi)


@register_jitable
def box_mass(a, b, mu_lo, mu_hi, sigma):
    """``(lo, hi)`` with ``lo ≤ min`` and ``hi ≥ max`` of ``Pr[a ≤ X ≤ b]`` over ``μ ∈ [mu_lo, mu_hi]``.

    Scalars; numba-jitable. The mass is unimodal in μ: the minimum is at an end, the maximum
    at the midpoint ``(a + b)/2`` clipped into the box.
    """
    low_at_lo, high_at_lo = point_mass(a, b, mu_lo, sigma)
    low_at_hi, high_at_hi = point_mass(a, b, mu_hi, sigma)
    lo = min(low_at_lo, low_at_hi)
    middle_lo = _down(_down(a + b) / 2.0)
    middle_hi = _up(_up(a + b) / 2.0)
    if math.isfinite(a) and math.isfinite(b) and middle_hi >= mu_lo and middle_lo <= mu_hi:
        # the global maximum, at the midpoint: 1 − 2 Q(h / σ), h = (b − a) / 2
        half = _up(_up(b - a) / 2.0)
        s_lo, s_hi = _scale(sigma)
        return lo, _clip(_up(1.0 - 2.0 * _half_erfc(_up(half / s_lo), False)))
    return lo, (high_at_lo if middle_hi < mu_lo else high_at_hi)


@njit(cache=True)
def _point_loop(a, b, mu, sigma, lo, hi):  # pragma: no cover - compiled
    for k in range(a.shape[0]):
        lo[k], hi[k] = point_mass(a[k], b[k], mu[k], sigma)


@njit(cache=True)
def _box_loop(a, b, mu_lo, mu_hi, sigma, lo, hi):  # pragma: no cover - compiled
    for k in range(a.shape[0]):
        lo[k], hi[k] = box_mass(a[k], b[k], mu_lo[k], mu_hi[k], sigma)


def _flat(*arrays):
    shaped = np.broadcast_arrays(*[np.asarray(x, dtype=np.float64) for x in arrays])
    return shaped[0].shape, [np.ascontiguousarray(x).ravel() for x in shaped]


def point_mass_bounds(a: np.ndarray, b: np.ndarray, mu: np.ndarray, sigma: float):
    """Enclosure ``[lo, hi]`` of ``Pr[a ≤ X ≤ b]``, ``X ~ N(mu, sigma²)``, elementwise.

    Parameters
    ----------
    a, b : ndarray of float64
        ``a < b``; ``-inf`` and ``+inf`` allowed.
    mu : ndarray of float64
        Means, broadcast with a and b.
    sigma : float
        ``> 0``.

    Returns
    -------
    lo, hi : ndarray of float64
        ``0 ≤ lo ≤ Pr ≤ hi ≤ 1``.
    """
    shape, (a, b, mu) = _flat(a, b, mu)
    lo, hi = np.empty(a.shape), np.empty(a.shape)
    _point_loop(a, b, mu, float(sigma), lo, hi)
    return lo.reshape(shape), hi.reshape(shape)


def mass_bounds(a: np.ndarray, b: np.ndarray, mu_lo: np.ndarray, mu_hi: np.ndarray,
                sigma: float):
    """Lower bound of ``min`` and upper bound of ``max`` of ``Pr[a ≤ X ≤ b]`` over means in a box.

    Parameters
    ----------
    a, b : ndarray of float64
        The intervals, ``a < b`` (infinite ends allowed).
    mu_lo, mu_hi : ndarray of float64
        The box of means ``[mu_lo, mu_hi]``, broadcast with a and b.
    sigma : float

    Returns
    -------
    lo, hi : ndarray of float64
        ``lo ≤ min_μ Pr`` and ``hi ≥ max_μ Pr``.
    """
    shape, (a, b, mu_lo, mu_hi) = _flat(a, b, mu_lo, mu_hi)
    lo, hi = np.empty(a.shape), np.empty(a.shape)
    _box_loop(a, b, mu_lo, mu_hi, float(sigma), lo, hi)
    return lo.reshape(shape), hi.reshape(shape)


def tail_quantile(probability: float) -> float:
    """z with ``Q(z) ≤ probability`` (a slightly larger z than the exact quantile)."""
    from scipy.special import ndtri

    return float(-ndtri(probability)) * (1 + 1e-9) + 1e-9
