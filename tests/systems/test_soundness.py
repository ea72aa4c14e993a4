"""Soundness: Monte Carlo of the returned controller on the true system lies in [lower, upper].

Random affine systems in 1-D and 2-D with diagonal Gaussian noise, random bounded formulas
(reach-avoid, G, F G, until); the controller file is simulated 10^5 times on the continuous
system, each trajectory judged by the STL semantics, and the estimate must lie within
``[lower − 4σ, upper + 4σ]``. The draws place the goal near where the largest input takes x0
by the horizon (± a few σ) and make ``G``'s safe band a few σ wide, so that most answers lie
strictly between 0 and 1, where the check can fail.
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


def _formula(kind: str, h: int, names, lo: float, hi: float, goal) -> str:
    x = names[0]
    safe = f"({x} > {lo} & {x} < {hi})"
    target = f"({x} > {goal[0]})"
    if len(names) == 2:
        y = names[1]
        safe = f"({x} > {lo} & {x} < {hi} & {y} > {lo} & {y} < {hi})"
        target = f"({x} > {goal[0]} & {y} > {goal[1]})"
    return {
        "reach-avoid": f"F[0,{h}] {target} & G[0,{h}] {safe}",
        "always": f"G[0,{h}] {safe}",
        "eventually-always": f"F[0,{max(h - 2, 0)}] G[0,2] {target}",
        "until": f"{safe} U[0,{h}] {target}",
    }[kind]


def _reach(a, c, step, x0, steps):
    """Per axis, where the largest input takes x0 in `steps` steps without noise (coupling
    ignored): the draws put the goal about there, so that the answer is neither 0 nor 1."""
    x = np.array(x0, dtype=float)
    for _ in range(steps):
        x = np.asarray(a) * x + np.asarray(c) + step
    return x


@st.composite
def problems(draw):
    """A system, a formula and x0 whose satisfaction probability is mostly strictly between 0
    and 1: goals near the point the largest input reaches by the horizon, ± a few noise
    standard deviations, and safe bands a few standard deviations wide for ``G``."""
    n = draw(st.sampled_from([1, 2]))
    a = [draw(st.floats(0.8, 1.05)) for _ in range(n)]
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
    if kind == "always":  # a band of a few σ around 5, x0 inside it
        width = draw(st.floats(1.0, 3.5)) * max(std)
        lo, hi = round(5.0 - width, 2), round(5.0 + width, 2)
        x0 = [draw(st.floats(lo + 0.1, hi - 0.1)) for _ in range(n)]
        goal = [7.0] * n
    else:
        lo = draw(st.sampled_from([0.5, 1.0]))
        hi = 9.5
        x0 = [draw(st.floats(1.5, 6.0)) for _ in range(n)]
        steps = max(h - 2, 0) if kind == "eventually-always" else h
        # with two axes the 2-D inputs move one axis per step: about half the steps each
        reached = _reach(a, c, step, x0, steps if n == 1 else (steps + 1) // 2)
        shift = [draw(st.floats(-1.5, 2.0)) * s * np.sqrt(steps + 1) for s in std]
        goal = [round(float(np.clip(r - d, lo + 0.5, 9.0)), 2) for r, d in zip(reached, shift)]
    spec = _formula(kind, h, system.states, lo, hi, goal)
    cells = draw(st.integers(40, 120)) if n == 1 else draw(st.integers(12, 24))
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


def test_share_of_nontrivial_draws(request):
    """At least 30 % of the recorded draws have an estimate strictly inside (0.02, 0.98) and a
    bound that says something. Measured over hypothesis seeds 0-59: at least 8/14 per run,
    0.89 on average; drawn without steering, 0.75 of the draws are non-trivial (the draws
    before the goals were placed by `_reach`: about 0.1, and a share of 0.2-0.3)."""
    TALLY.assert_ran(request, {"controller Monte Carlo":
                               test_monte_carlo_of_the_controller_lies_between_the_bounds},
                     share=0.3, least=10)
