"""Check an exported product with Storm (the optional ``storm`` extra, stormpy).

stlverify's own answers are checked against Storm in the tests and timed against it in
``benchmarks/bench_solve.py``; this module is the one place that talks to stormpy.

Examples
--------
>>> import tempfile, pathlib
>>> from stlverify.mdp.gridworld import GridWorld
>>> from stlverify.mdp.io import export_drn
>>> from stlverify.solve.unrolled import unrolled_product
>>> unrolled = unrolled_product(GridWorld(6, 6), "F[0,6] G[0,1] (x>4 & y>4)", 7)
>>> path = pathlib.Path(tempfile.mkdtemp()) / "cs1.drn"
>>> _ = export_drn(unrolled.mdp, path, unrolled.labels)
>>> round(check_drn(path).value, 9)
0.99988666
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from fractions import Fraction

from stlverify.errors import StlVerifyError

__all__ = ["StormResult", "storm_environment", "check_drn", "PROPERTY"]

#: Problem 1 on the exported product.
PROPERTY = 'Pmax=? [F "accept"]'


def _stormpy():
    try:
        import stormpy
    except ImportError:
        raise StlVerifyError(
            "Storm is not installed: pip install 'stlverify[storm]' (stormpy)"
        ) from None
    return stormpy


def storm_environment(precision: float = 1e-12):
    """Storm settings whose answer is within `precision` (absolute) of the true value.

    Storm's default for double models stops value iteration at a *relative* difference of
    1e-6 between iterates, which bounds nothing; sound value iteration brackets the value from
    both sides and stops when the bracket is narrower than `precision`.
    """
    stormpy = _stormpy()
    env = stormpy.Environment()
    bound = stormpy.Rational(Fraction(precision).limit_denominator(10**15))
    if hasattr(env, "solver_environment"):  # stormpy 1.x
        solver = env.solver_environment
        solver.set_force_sound()
        minmax = solver.minmax_solver_environment
        minmax.method = stormpy.MinMaxMethod.sound_value_iteration
    else:  # stormpy 2.x
        solver = env.solver()
        solver.force_soundness = True
        minmax = solver.min_max()
        minmax.method = stormpy.environments.MinMaxMethod.SOUND_VALUE_ITERATION
    minmax.precision = bound
    minmax.relative_termination_criterion = False
    return env


@dataclass(frozen=True)
class StormResult:
    """Storm's answer on a DRN file, and how long it took."""

    value: float
    states: int
    transitions: int
    build_seconds: float
    check_seconds: float


def check_drn(
    path: str | os.PathLike[str], prop: str = PROPERTY, precision: float | None = 1e-12
) -> StormResult:
    """Load a DRN file in Storm and check `prop` at its initial state.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`stlverify.mdp.io.export_drn`.
    prop : str
        A PRISM-syntax property, by default ``Pmax=? [F "accept"]``.
    precision : float or None
        Absolute precision of sound value iteration; None for Storm's default settings.

    Returns
    -------
    StormResult

    Raises
    ------
    StlVerifyError
        If stormpy is not installed.
    """
    stormpy = _stormpy()
    start = time.perf_counter()
    model = stormpy.build_model_from_drn(str(path))
    built = time.perf_counter()
    formula = stormpy.parse_properties(prop)[0]
    if precision is None:
        result = stormpy.model_checking(model, formula)
    else:
        result = stormpy.model_checking(model, formula, environment=storm_environment(precision))
    (initial,) = list(model.initial_states)
    value = result.get_value(initial) if hasattr(result, "get_value") else result.at(initial)
    done = time.perf_counter()
    return StormResult(
        value=float(value),
        states=model.nr_states,
        transitions=model.nr_transitions,
        build_seconds=built - start,
        check_seconds=done - built,
    )
