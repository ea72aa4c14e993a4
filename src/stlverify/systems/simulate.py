"""Monte Carlo of a controller on the true system, each trajectory judged by the STL semantics.

The runs are simulated together, one array per time step. A trajectory ``x_0 … x_T``
(``T = hrz(Φ)``) is judged by :func:`stlverify.stl.semantics.satisfaction_trace` on the runs
laid end to end: the verdict at time ``k (T + 1)`` reads samples ``k (T + 1) … k (T + 1) + T``
only, which are run k's, so it is exactly ``satisfies(Φ, run k)`` — a test holds the two
equal. The estimate comes with a two-sided Clopper–Pearson interval.

Examples
--------
>>> from stlverify.systems.system import system_from_dict
>>> from stlverify.systems.partition import uniform_partition
>>> from stlverify.systems.abstraction import abstract
>>> from stlverify.systems.induction import certify_system
>>> from stlverify.systems.controller import Controller, controller_document
>>> system = system_from_dict({"states": ["x"], "domain": [[0, 10]],
...     "dynamics": {"A": [[1.0]], "B": [[1.0]]}, "inputs": [[-1], [0], [1]],
...     "noise": {"std": [0.2]}})
>>> result = certify_system(abstract(system, uniform_partition([[0, 10]], 100)), "F[0,5] x > 7")
>>> controller = Controller.from_document(controller_document(result))
>>> run = simulate(system, controller, "F[0,5] x > 7", [4.0], runs=2000, seed=0)
>>> bool(run.low <= run.estimate <= run.high), bool(run.high >= result.at([4.0])[0])
(True, True)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
from stlverify.errors import ArgumentError, PolicyError
from stlverify.stl.ast import Formula, horizon
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfaction_trace
from stlverify.systems.controller import Controller
from stlverify.systems.system import System
from stlverify.validation import as_generator

__all__ = ["SimulationResult", "simulate", "simulate_trajectories", "judge_runs",
           "clopper_pearson"]

#: Confidence of the reported interval.
CONFIDENCE = 0.999


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """An estimate of ``Pr[x_{0:T} ⊨ Φ]`` under the controller, with its interval.

    Attributes
    ----------
    estimate : float
    low, high : float
        The two-sided Clopper–Pearson interval at :data:`CONFIDENCE`.
    runs, successes : int
    confidence : float
    seconds : float
    """

    estimate: float
    low: float
    high: float
    runs: int
    successes: int
    confidence: float
    seconds: float


def clopper_pearson(successes: int, runs: int, confidence: float = CONFIDENCE):
    """The two-sided Clopper–Pearson interval of `successes` out of `runs`.

    Examples
    --------
    >>> [round(v, 4) for v in clopper_pearson(50, 100, 0.95)]
    [0.3983, 0.6017]
    """
    from scipy.stats import beta as beta_distribution  # scipy.stats loads in seconds

    alpha = 1.0 - confidence
    low = 0.0 if successes == 0 else float(beta_distribution.ppf(alpha / 2, successes,
                                                                 runs - successes + 1))
    high = 1.0 if successes == runs else float(beta_distribution.ppf(1 - alpha / 2,
                                                                     successes + 1,
                                                                     runs - successes))
    return low, high


def _check(system: System, controller: Controller, formula: Formula) -> None:
    if tuple(controller.states) != tuple(system.states):
        raise PolicyError(f"controller: states {list(controller.states)} are not the system's "
                          f"{list(system.states)}")
    if controller.inputs.shape != system.inputs.shape or \
            not np.array_equal(controller.inputs, system.inputs):
        raise PolicyError("controller: its inputs are not the system's")
    if controller.horizon != horizon(formula):
        raise PolicyError(f"controller: it has {controller.horizon} steps, the formula "
                          f"{formula} needs hrz = {horizon(formula)}")


def simulate_trajectories(system: System, controller: Controller, x0, runs: int,
                          steps: int, rng: np.random.Generator) -> np.ndarray:
    """Trajectories ``(runs, steps + 1, n)`` of the true system under the controller."""
    x = np.repeat(np.asarray(x0, dtype=np.float64).reshape(1, -1), runs, axis=0)
    trajectory = np.empty((runs, steps + 1, system.n_states))
    trajectory[:, 0] = x
    m = np.full(runs, controller.initial, np.int64)
    for t in range(steps):  # a loop over time steps; each one is all runs at once
        u = controller.choose(t, m, x)
        m = controller.read(m, x)
        x = system.step(x, u, rng)
        trajectory[:, t + 1] = x
    return trajectory


def judge_runs(formula: Formula, states, trajectory: np.ndarray) -> np.ndarray:
    """``satisfies(Φ, run k)`` for each run of ``(runs, T + 1, n)``, as a bool array."""
    runs, length, n = trajectory.shape
    signal = {name: trajectory[:, :, i].ravel() for i, name in enumerate(states)}
    for name in formula.variables() - set(states):
        raise ArgumentError(f"the formula reads {name!r}, which is not a state")
    trace = satisfaction_trace(formula, signal)
    return trace[::length][:runs]


def simulate(
    system: System,
    controller: Controller,
    formula: Formula | str,
    x0,
    *,
    runs: int = 10_000,
    seed: object = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> SimulationResult:
    """Estimate the controller's satisfaction probability on the true system from x0.

    Raises
    ------
    PolicyError
        If the controller does not fit the system or the formula.
    ArgumentError
        For a bad x0, run count or seed.
    SizeError
        If the trajectories would pass the memory budget.
    """
    start = time.perf_counter()
    if isinstance(formula, str):
        formula = parse(formula)
    _check(system, controller, formula)
    if isinstance(runs, bool) or not isinstance(runs, int | np.integer) or not \
            1 <= runs <= 10**9:
        raise ArgumentError(f"runs: expected a whole number from 1 to 10^9, got {runs!r:.40}")
    x0 = np.asarray(x0, dtype=np.float64).ravel()
    if x0.shape != (system.n_states,) or not np.isfinite(x0).all():
        raise ArgumentError(f"init: expected {system.n_states} finite coordinates, "
                            f"got {x0.tolist()}")
    rng = as_generator(seed)
    T = horizon(formula)
    MemoryBudget(memory_budget).reserve(int(runs) * (T + 1) * (system.n_states * 8 * 3 + 16),
                                        f"{runs} trajectories of {T + 1} states")
    trajectory = simulate_trajectories(system, controller, x0, int(runs), T, rng)
    verdicts = judge_runs(formula, system.states, trajectory)
    successes = int(verdicts.sum())
    low, high = clopper_pearson(successes, int(runs))
    return SimulationResult(successes / int(runs), low, high, int(runs), successes, CONFIDENCE,
                            time.perf_counter() - start)
