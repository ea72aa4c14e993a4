"""Tightness: on a 1-D affine system, fine partitions bracket a quadrature of the optimal value.

System ``x⁺ = x + u + w``, ``u ∈ {−0.5, 0, 0.5}``, ``w ~ N(0, 0.3²)``; formula
``(x > 0) U[0,5] (x > 7)``. Its optimal value ``W_t(x)`` (1 above 7, 0 at or below 0,
``max_u E[W_{t+1}(x + u + w)]`` between, ``W_5 = [x > 7]``) is a dynamic programme over the
continuous state, computed here independently on a grid of step 0.001 with the exact
Gaussian mass of each grid interval (a midpoint rule in the value).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import fftconvolve
from scipy.special import ndtr

from stlverify.stl.parse import parse
from stlverify.systems import abstract, certify_system, system_from_dict, uniform_partition

SPEC = "(x > 0) U[0,5] (x > 7)"
INPUTS = (-0.5, 0.0, 0.5)
SIGMA = 0.3
X0 = 5.0


def quadrature_value(x0: float, step: float = 0.001) -> float:
    """``W_0(x0)`` by backward induction on a grid of (0, 7] (see the module docstring)."""
    edges = np.arange(0.0, 7.0 + step / 2, step)
    middles = (edges[1:] + edges[:-1]) / 2
    W = np.zeros(len(middles))  # W_5 on (0, 7]
    for _ in range(5):
        best = np.zeros(len(middles))
        for u in INPUTS:
            mean = middles + u
            # mass of each grid interval from each grid point: a banded (Toeplitz) matrix
            offsets = np.arange(-len(middles) + 1, len(middles))
            reach = int(np.ceil(9 * SIGMA / step))
            offsets = offsets[np.abs(offsets) <= reach]
            kernel = ndtr((offsets * step + step / 2 - u) / SIGMA) \
                - ndtr((offsets * step - step / 2 - u) / SIGMA)
            inside = fftconvolve(W, kernel[::-1], mode="same")
            above = 1 - ndtr((7.0 - mean) / SIGMA)
            best = np.maximum(best, inside + above)
        W = best
    return float(np.interp(x0, middles, W))


def tightness_system():
    """The system of the module docstring, on the domain [-1, 10] (leaving it: the sink)."""
    return system_from_dict({
        "states": ["x"], "domain": [[-1.0, 10.0]], "dynamics": {"A": [[1.0]], "B": [[1.0]]},
        "inputs": [[u] for u in INPUTS], "noise": {"std": [SIGMA]}})


def test_the_quadrature_has_converged():
    """Halving the step moves the reference by less than the tolerance the test allows."""
    assert abs(quadrature_value(X0, 0.001) - quadrature_value(X0, 0.0005)) < 2e-6


def test_fine_partitions_bracket_the_quadrature_and_the_gap_shrinks():
    system = tightness_system()
    reference = quadrature_value(X0)
    assert 0.2 < reference < 0.95  # a value the bounds must work for
    gaps = []
    for cells in (250, 1000, 2200):
        model = abstract(system, uniform_partition(system.domain, cells, parse(SPEC), system.states))
        lower, upper, _ = certify_system(model, SPEC).at([X0])
        assert lower <= reference + 1e-5 and reference - 1e-5 <= upper, (cells, lower, upper)
        gaps.append(upper - lower)
    assert gaps[0] > gaps[1] > gaps[2]
    assert gaps[2] < 0.05
