"""Gaussian masses of intervals, and their extremes over a box of means, rounded outward.

For ``X ~ N(μ, σ²)`` and an interval ``[a, b]`` (a or b may be infinite) the mass is
``g(μ) = Φ((b − μ)/σ) − Φ((a − μ)/σ)``. It is unimodal in μ with its maximum at the
midpoint ``(a + b)/2``, so over ``μ ∈ [μ_lo, μ_hi]`` its minimum is ``min(g(μ_lo), g(μ_hi))``
and its maximum is ``g`` at the midpoint clipped into the box — both exact.

**Rounding.** Every bound is rounded outward. Differences and quotients are enclosed by
``np.nextafter`` after each operation (a result rounded to nearest is within one ulp of the
real one, so one step outward encloses it). The normal tails use ``scipy.special.erfc``
(Cephes), whose documented peak relative error on IEEE doubles is ``5.7e-14``; each value is
widened by the relative error :data:`ERFC_RELATIVE_ERROR` ``= 1e-12``, seventeen times that
bound, and by the absolute :data:`ERFC_ABSOLUTE_ERROR` ``= 1e-300`` (for subnormal results and
underflow), then rounded outward. Masses are formed from whichever tails are small (``Q(a) − Q(b)``
right of the mean, ``Φ(b) − Φ(a)`` left of it) so that no bound is a difference of two
numbers near 1. tests/systems/test_gaussian.py recomputes samples with mpmath at 50 digits.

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
from scipy.special import erfc

__all__ = ["ERFC_RELATIVE_ERROR", "ERFC_ABSOLUTE_ERROR", "point_mass_bounds", "mass_bounds", "tail_quantile"]

#: Relative error assumed for ``scipy.special.erfc`` (documented peak: 5.7e-14).
ERFC_RELATIVE_ERROR = 1e-12
#: Absolute error added besides: subnormal results lose relative precision, and erfc
#: underflows to 0 past w ≈ 26.5 where the true value is below 1e-300.
ERFC_ABSOLUTE_ERROR = 1e-300


def _down(x):
    return np.nextafter(x, -np.inf)


def _up(x):
    return np.nextafter(x, np.inf)


def _scale(sigma: float) -> tuple[float, float]:
    """An enclosure of ``σ √2``."""
    root = math.sqrt(2.0)
    return float(_down(sigma * float(_down(root)))), float(_up(sigma * float(_up(root))))


def _quotient(low: np.ndarray, high: np.ndarray, s_lo: float, s_hi: float):
    """An enclosure of ``d / s`` for ``d ∈ [low, high]``, ``s ∈ [s_lo, s_hi]``, ``s > 0``."""
    with np.errstate(invalid="ignore"):
        w_lo = _down(low / np.where(low < 0, s_lo, s_hi))
        w_hi = _up(high / np.where(high < 0, s_hi, s_lo))
    return w_lo, w_hi


def _half_erfc(w: np.ndarray, upward: bool) -> np.ndarray:
    """An outer bound of ``erfc(w) / 2``: ``Q(w √2)``, decreasing in w."""
    value = erfc(w) * 0.5
    if upward:
        return np.minimum(_up(value * (1.0 + ERFC_RELATIVE_ERROR) + ERFC_ABSOLUTE_ERROR), 1.0)
    return np.maximum(_down(value * (1.0 - ERFC_RELATIVE_ERROR) - ERFC_ABSOLUTE_ERROR), 0.0)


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
    s_lo, s_hi = _scale(sigma)
    with np.errstate(invalid="ignore"):
        da_lo, da_hi = _down(a - mu), _up(a - mu)
        db_lo, db_hi = _down(b - mu), _up(b - mu)
    da_lo = np.where(np.isneginf(a), -np.inf, da_lo)
    da_hi = np.where(np.isneginf(a), -np.inf, da_hi)
    db_lo = np.where(np.isposinf(b), np.inf, db_lo)
    db_hi = np.where(np.isposinf(b), np.inf, db_hi)
    wa_lo, wa_hi = _quotient(da_lo, da_hi, s_lo, s_hi)
    wb_lo, wb_hi = _quotient(db_lo, db_hi, s_lo, s_hi)
    # Q(z) = erfc(w)/2 and Φ(z) = erfc(−w)/2 with w = z / √2
    qa_lo, qa_hi = _half_erfc(wa_hi, False), _half_erfc(wa_lo, True)
    qb_lo, qb_hi = _half_erfc(wb_hi, False), _half_erfc(wb_lo, True)
    pa_lo, pa_hi = _half_erfc(-wa_lo, False), _half_erfc(-wa_hi, True)
    pb_lo, pb_hi = _half_erfc(-wb_lo, False), _half_erfc(-wb_hi, True)
    right = da_lo >= 0  # the interval right of the mean: Q(a) − Q(b)
    left = db_hi <= 0  # left of it: Φ(b) − Φ(a)
    lo = np.where(right, _down(qa_lo - qb_hi),
                  np.where(left, _down(pb_lo - pa_hi), _down(_down(1.0 - pa_hi) - qb_hi)))
    hi = np.where(right, _up(qa_hi - qb_lo),
                  np.where(left, _up(pb_hi - pa_lo), _up(_up(1.0 - pa_lo) - qb_lo)))
    return np.clip(lo, 0.0, 1.0), np.clip(hi, 0.0, 1.0)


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
    low_at_lo, high_at_lo = point_mass_bounds(a, b, mu_lo, sigma)
    low_at_hi, high_at_hi = point_mass_bounds(a, b, mu_hi, sigma)
    lo = np.minimum(low_at_lo, low_at_hi)  # unimodal: the minimum is at an end
    with np.errstate(invalid="ignore"):
        middle_lo = _down(_down(a + b) / 2.0)
        middle_hi = _up(_up(a + b) / 2.0)
    finite = np.isfinite(a) & np.isfinite(b)
    inside = finite & (middle_hi >= mu_lo) & (middle_lo <= mu_hi)
    # the global maximum, at the midpoint: 1 − 2 Q(h / σ), h = (b − a) / 2
    half = np.where(finite, _up(_up(b - a) / 2.0), 1.0)
    s_lo, s_hi = _scale(sigma)
    w_hi = _up(half / s_lo)
    peak = np.clip(_up(1.0 - 2.0 * _half_erfc(w_hi, False)), 0.0, 1.0)
    nearest = np.where(middle_hi < mu_lo, high_at_lo, high_at_hi)
    hi = np.where(inside, peak, nearest)
    return lo, hi


def tail_quantile(probability: float) -> float:
    """z with ``Q(z) ≤ probability`` (a slightly larger z than the exact quantile)."""
    from scipy.special import ndtri

    return float(-ndtri(probability)) * (1 + 1e-9) + 1e-9
