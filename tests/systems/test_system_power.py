"""The image box of a cell under the dynamics: it contains the exact image, and not much more.

For affine dynamics the exact image of a box is spanned by its corners; each corner's image is
computed in exact rational arithmetic (fractions), so the check does not share the library's
floating-point rounding. Matrices have entries of both signs.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest

from stlverify.systems import system_from_dict


def exact_corner_images(A, B, c, u, lo, hi):
    """Exact ``A x + B u + c`` at every corner of ``[lo, hi]``, as lists of Fractions."""
    n = len(lo)
    images = []
    for corner in itertools.product(*[(Fraction(lo[j]), Fraction(hi[j])) for j in range(n)]):
        images.append([sum(Fraction(A[i][j]) * corner[j] for j in range(n))
                       + sum(Fraction(B[i][k]) * Fraction(u[k]) for k in range(len(u)))
                       + Fraction(c[i]) for i in range(n)])
    return images


@pytest.mark.parametrize("seed", range(6))
def test_the_affine_image_contains_the_exact_image_and_is_tight(seed):
    rng = np.random.default_rng(seed)
    n = 1 + seed % 3
    A = rng.uniform(-1.5, 1.5, (n, n))
    A[0, -1] = -abs(A[0, -1])  # an entry of each sign: it decides which corner is the minimum
    A[-1, 0] = abs(A[-1, 0]) if n > 1 else A[-1, 0]
    B = rng.uniform(-1, 1, (n, 2))
    c = rng.uniform(-0.5, 0.5, n)
    inputs = rng.uniform(-1, 1, (3, 2))
    system = system_from_dict({
        "states": [f"x{i}" for i in range(n)], "domain": [[-5, 5]] * n,
        "dynamics": {"A": A.tolist(), "B": B.tolist(), "c": c.tolist()},
        "inputs": inputs.tolist(), "noise": {"std": [0.1] * n}})
    lo = rng.uniform(-5, 4, (20, n))
    hi = lo + rng.uniform(1e-3, 1, (20, n))
    for u in range(len(inputs)):
        low, high = system.image(lo, hi, u)
        for box in range(len(lo)):
            images = exact_corner_images(A, B, c, inputs[u], lo[box], hi[box])
            for i in range(n):
                least = min(image[i] for image in images)
                most = max(image[i] for image in images)
                assert Fraction(low[box, i]) <= least and most <= Fraction(high[box, i])
                # outward rounding only: within 1e-12 of the exact extremes
                assert float(least - Fraction(low[box, i])) < 1e-12
                assert float(Fraction(high[box, i]) - most) < 1e-12
