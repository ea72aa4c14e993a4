"""Soundness: Monte Carlo of the returned controller on the true system lies in [lower, upper].

Random affine systems in 1-D and 2-D with diagonal Gaussian noise, random bounded formulas
(reach-avoid, G, F G, until); the controller file is simulated 10^5 times on the continuous
system, each trajectory judged by the STL semantics, and the estimate must lie within
``[lower − 4σ, upper + 4σ]``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import Tally
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.systems import abstract, certify_system, system_from_dict, uniform_partition
from stlverify.systems.controller import Controller, controller_document
from stlverify.systems.simulate import judge_runs, simulate_trajectories

TALLY = Tally()
RUNS = 100_000


def _formula(kind: str, h: int, names, lo: float, hi: float, goal: float) -> str:
    x = names[0]
    safe = f"({x} > {lo} & {x} < {hi})"
    target = f"({x} > {goal})"
    if len(names) == 2:
        y = names[1]
        safe = f"({x} > {lo} & {x} < {hi} & {y} > {lo} & {y} < {hi})"
        target = f"({x} > {goal} & {y} > {goal})"
    return {
        "reach-avoid": f"F[0,{h}] {target} & G[0,{h}] {safe}",
        "always": f"G[0,{h}] {safe}",
        "eventually-always": f"F[0,{max(h - 2, 0)}] G[0,2] {target}",
        "until": f"{safe} U[0,{h}] {target}",
    }[kind]


@st.composite
def problems(draw):
    n = draw(st.sampled_from([1, 2]))
    a = [draw(st.floats(0.6, 1.05)) for _ in range(n)]
    coupling = draw(st.floats(-0.1, 0.1)) if n == 2 else 0.0
    A = np.diag(a)
    if n == 2:
        A[0, 1] = coupling
    step = draw(st.floats(0.3, 1.5))
    if n == 1:
        inputs = [[-step], [0.0], [step]]
    else:
        inputs = [[0.0, 0.0], [step, 0.0], [0.0, step], [-step, 0.0], [0.0, -step]]
    std = [draw(st.floats(0.15, 0.8)) for _ in range(n)]
    c = [draw(st.floats(0.0, 1.0)) for _ in range(n)]
    system = system_from_dict({
        "states": ["x", "y"][:n], "domain": [[0.0, 10.0]] * n,
        "dynamics": {"A": A.tolist(), "B": np.eye(n).tolist(), "c": c},
        "inputs": inputs, "noise": {"std": std}})
    kind = draw(st.sampled_from(["reach-avoid", "always", "eventually-always", "until"]))
    h = draw(st.integers(2, 5))
    lo = draw(st.sampled_from([0.5, 1.0, 2.0]))
    hi = draw(st.sampled_from([8.0, 9.0, 9.5]))
    goal = draw(st.sampled_from([5.0, 6.0, 7.0]))
    spec = _formula(kind, h, system.states, lo, hi, goal)
    cells = draw(st.integers(40, 120)) if n == 1 else draw(st.integers(12, 24))
    x0 = [draw(st.floats(1.0, 8.0)) for _ in range(n)]
    intervals = draw(st.sampled_from(["decoupled", "joint"]))
    seed = draw(st.integers(0, 2**31))
    keep = draw(st.booleans())
    return system, spec, cells, x0, intervals, seed, keep


@settings(max_examples=14, database=None)
@given(problems())
def test_monte_carlo_of_the_controller_lies_between_the_bounds(problem):
    system, spec, cells, x0, intervals, seed, keep = problem
    formula = parse(spec)
    partition = uniform_partition(system.domain, cells, formula, system.states)
    result = certify_system(abstract(system, partition), formula, intervals=intervals)
    try:
        lower, upper, _ = result.at(x0)
    except Exception:  # x0 on a threshold: draw again
        from hypothesis import reject

        reject()
    controller = Controller.from_document(controller_document(result))
    trajectory = simulate_trajectories(system, controller, x0, RUNS, formula.horizon,
                                       np.random.default_rng(seed))
    verdicts = judge_runs(formula, system.states, trajectory)
    estimate = verdicts.mean()
    sigma = np.sqrt(max(estimate * (1 - estimate), 1.0 / RUNS) / RUNS)
    assert lower <= upper
    assert lower - 4 * sigma <= estimate <= upper + 4 * sigma, (spec, lower, estimate, upper)
    nontrivial = 0.02 < estimate < 0.98 and (lower > 0.02 or upper < 0.98)
    TALLY.steer("controller Monte Carlo", nontrivial, keep)


def test_the_runs_are_judged_as_satisfies_judges_each_one():
    system = system_from_dict({
        "states": ["x", "y"], "domain": [[0, 10], [0, 10]],
        "dynamics": {"A": [[1, 0], [0, 1]], "B": [[1, 0], [0, 1]]},
        "inputs": [[0, 0], [1, 0], [0, 1]], "noise": {"std": [0.7, 0.7]}})
    spec = parse("(x < 8 & y < 8) U[0,4] (x > 5 & y > 5)")
    result = certify_system(abstract(system, uniform_partition(system.domain, 10, spec,
                                                               system.states)), spec)
    controller = Controller.from_document(controller_document(result))
    trajectory = simulate_trajectories(system, controller, [3, 3], 300, spec.horizon,
                                       np.random.default_rng(1))
    fast = judge_runs(spec, system.states, trajectory)
    slow = [satisfies(spec, {"x": run[:, 0], "y": run[:, 1]}) for run in trajectory]
    assert fast.tolist() == slow
    assert 0 < fast.sum() < len(fast)


def test_share_of_nontrivial_draws():
    TALLY.assert_share(0.3, least=5)
