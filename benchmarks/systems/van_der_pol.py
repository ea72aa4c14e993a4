"""The Van der Pol benchmark's mean and an exact interval extension of it (numpy, vectorised).

``x1⁺ = x1 + τ x2`` and ``x2⁺ = x2 (1 + τ (1 − x1²)) − τ x1 + u`` with ``τ = 0.1``. Over a box
each of x1 and x2 occurs once per factor, so the interval evaluation below is the exact range
of each coordinate (up to floating-point rounding; stlverify widens a user's bounds by a
relative 1e-12).
"""

import numpy as np

TAU = 0.1


def mean(x, u):
    """The mean for states ``x`` of shape ``(N, 2)`` under input ``u`` of shape ``(1,)``."""
    x1, x2 = x[:, 0], x[:, 1]
    return np.stack([x1 + TAU * x2, x2 * (1 + TAU * (1 - x1**2)) - TAU * x1 + u[0]], axis=1)


def bounds(lo, hi, u):
    """A box containing ``mean(x, u)`` for every x in each box ``[lo, hi]``, ``(N, 2)`` each."""
    a1, b1, a2, b2 = lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]
    square_lo = np.where((a1 <= 0) & (b1 >= 0), 0.0, np.minimum(a1**2, b1**2))
    square_hi = np.maximum(a1**2, b1**2)
    gain_lo, gain_hi = 1 + TAU * (1 - square_hi), 1 + TAU * (1 - square_lo)
    products = np.stack([gain_lo * a2, gain_lo * b2, gain_hi * a2, gain_hi * b2])
    first_lo, first_hi = a1 + TAU * a2, b1 + TAU * b2
    second_lo = products.min(axis=0) - TAU * b1 + u[0]
    second_hi = products.max(axis=0) - TAU * a1 + u[0]
    return (np.stack([first_lo, second_lo], axis=1), np.stack([first_hi, second_hi], axis=1))
