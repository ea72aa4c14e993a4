"""The robust backup and the induction of a continuous system, against linear programs.

Every backup of :mod:`stlverify.systems.kernels` is an optimum over ``{l ≤ p ≤ u, Σ p = 1}``
(per axis, last axis first, for the decoupled form; over the window's boxes and the sink for
the joint one): here each is solved by ``scipy.optimize.linprog`` from the abstraction's own
bounds (``axis_bounds``, ``rest``), and the whole induction is redone as a plain dynamic
program over every monitor state with those LPs. The sink (leaving the domain) is worth 0 to
the pessimistic side and 1 to the optimistic one. The Clopper–Pearson interval of the Monte
Carlo is checked against scipy's exact binomial interval.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.stats import binomtest

from stlverify.monitors.compiled import Verdict
from stlverify.stl.parse import parse
from stlverify.systems import abstract, certify_system, system_from_dict, uniform_partition
from stlverify.systems.kernels import q_values
from stlverify.systems.simulate import clopper_pearson

LP_TOLERANCE = 1e-8


def optimum(values, lo, hi, pessimistic):
    """min (max) of Σ p_j v_j over lo ≤ p ≤ hi, Σ p = 1, by an LP."""
    sign = 1.0 if pessimistic else -1.0
    found = linprog(sign * np.asarray(values, float), A_eq=np.ones((1, len(values))), b_eq=[1.0],
                    bounds=list(zip(lo, hi)), method="highs")
    assert found.status == 0, found.message
    return sign * found.fun


def reference_backup(model, V, cell, u, pessimistic, joint):
    """The backup of row (cell, u) over next values V (C order over the cells)."""
    sink = 0.0 if pessimistic else 1.0
    row = cell * model.system.n_inputs + u
    shape = model.partition.shape
    bounds = [model.axis_bounds(axis, row) for axis in range(len(shape))]
    rest = [model.rest[axis, row] for axis in range(len(shape))]
    grid = np.asarray(V, float).reshape(shape)
    if joint:
        values, lo, hi = [], [], []
        for index in itertools.product(*[range(k) for k in shape]):
            values.append(grid[index])
            lo.append(np.prod([bounds[a][0][k] for a, k in enumerate(index)]))
            hi.append(np.prod([bounds[a][1][k] for a, k in enumerate(index)]))
        values.append(sink)
        lo.append(1 - np.prod([1 - r[0] for r in rest]))
        hi.append(1 - np.prod([1 - r[1] for r in rest]))
        return optimum(values, lo, hi, pessimistic)
    # decoupled: reduce the last axis first, anew for every index of the axes before it
    for axis in range(len(shape) - 1, -1, -1):
        lo = np.append(bounds[axis][0], rest[axis][0])
        hi = np.append(bounds[axis][1], rest[axis][1])
        grid = np.apply_along_axis(lambda v: optimum(np.append(v, sink), lo, hi, pessimistic),
                                   axis, grid)
    return float(grid)


def _system(n):
    if n == 1:
        return system_from_dict({"states": ["x"], "domain": [[0, 6]],
                                 "dynamics": {"A": [[0.95]], "B": [[1.0]], "c": [0.2]},
                                 "inputs": [[-0.8], [0.0], [0.8]], "noise": {"std": [0.45]}})
    return system_from_dict({"states": ["x", "y"], "domain": [[0, 5], [0, 4]],
                             "dynamics": {"A": [[1.0, 0.05], [0.0, 0.9]], "B": [[1, 0], [0, 1]]},
                             "inputs": [[0, 0], [0.7, 0], [0, 0.6], [-0.7, 0]],
                             "noise": {"std": [0.35, 0.3]}})


@pytest.mark.parametrize("n, intervals", [(1, "decoupled"), (1, "joint"), (2, "decoupled"),
                                          (2, "joint")])
def test_every_backup_is_the_lp_optimum_rounded_outward(n, intervals):
    system = _system(n)
    model = abstract(system, uniform_partition(system.domain, 14 if n == 1 else (6, 5)))
    rng = np.random.default_rng(n)
    C = model.partition.n_cells
    cells = np.arange(C)
    escaping = 0
    for pessimistic in (True, False):
        V = rng.random(C)
        q = q_values(model, V, cells, pessimistic=pessimistic, intervals=intervals)
        for c in cells:
            for u in range(system.n_inputs):
                exact = reference_backup(model, V, c, u, pessimistic, intervals == "joint")
                if pessimistic:
                    assert exact - 1e-9 <= q[c, u] <= exact + LP_TOLERANCE
                else:
                    assert exact - LP_TOLERANCE <= q[c, u] <= exact + 1e-9
                row = c * system.n_inputs + u
                escaping += max(model.rest[:, row, 1]) > 1e-3
    assert escaping > 10  # rows whose mass may leave the domain: the sink's worth matters


def reference_induction(result, pessimistic):
    """J_0(c, initial) by a plain dynamic program over every monitor state and LP backups."""
    model, monitor, letters = result.model, result.monitor, result.letters
    C, U, T = model.partition.n_cells, model.system.n_inputs, result.horizon
    M = monitor.n_states
    accepted = monitor.verdict == Verdict.ACCEPTED
    following = None
    for t in range(T, -1, -1):
        values = np.zeros((C, M))
        for c in range(C):
            for m in range(M):
                after = monitor.next_state[m, letters[c]]
                if monitor.verdict[after] != Verdict.OPEN:
                    values[c, m] = float(accepted[after])
                elif t < T:
                    values[c, m] = max(reference_backup(model, following[:, after], c, u,
                                                        pessimistic, result.intervals == "joint")
                                       for u in range(U))
        following = values
    return following[:, monitor.initial]


@pytest.mark.parametrize("spec, intervals", [
    ("F[0,3] (x > 4)", "decoupled"),
    ("(x > 1) U[0,3] (x > 4.2)", "joint"),
    ("F[0,1] G[0,2] (x > 3.5)", "decoupled"),
])
def test_the_induction_is_the_dynamic_program_over_every_monitor_state(spec, intervals):
    system = _system(1)
    formula = parse(spec)
    model = abstract(system, uniform_partition(system.domain, 10, formula, system.states))
    result = certify_system(model, formula, intervals=intervals)
    lower = reference_induction(result, True)
    upper = reference_induction(result, False)
    assert np.all(result.lower <= lower + LP_TOLERANCE)
    assert np.all(result.lower >= lower - 1e-7)
    assert np.all(result.upper >= upper - LP_TOLERANCE)
    assert np.all(result.upper <= upper + 1e-7)
    strict = (lower > 1e-6) & (upper < 1 - 1e-6) & (upper - lower > 1e-3)
    assert strict.sum() >= 3  # cells with informative, distinct bounds


@pytest.mark.parametrize("successes, runs, confidence", [
    (0, 50, 0.999), (1, 50, 0.999), (17, 40, 0.95), (50, 100, 0.999), (999, 1000, 0.99),
    (1000, 1000, 0.999), (3, 100_000, 0.999)])
def test_the_monte_carlo_interval_is_the_exact_binomial_one(successes, runs, confidence):
    low, high = clopper_pearson(successes, runs, confidence)
    exact = binomtest(successes, runs).proportion_ci(confidence_level=confidence, method="exact")
    assert low == pytest.approx(exact.low, rel=1e-9, abs=1e-15)
    assert high == pytest.approx(exact.high, rel=1e-9, abs=1e-15)
