"""Refinement: split, along an axis, the slabs that carry most of the gap, until it is small.

Each round abstracts and certifies the current partition; if the gap ``upper − lower`` at
the initial state is above the target, every slab of every axis is scored by the sum of the
gap over its cells, and the best-scored slabs are halved (at most a quarter of an axis's
slabs per round), as long as the partition stays within ``max_cells``. Existing edges are
kept, so the formula's thresholds stay edges.

Examples
--------
>>> from stlverify.systems.system import system_from_dict
>>> from stlverify.systems.partition import uniform_partition
>>> system = system_from_dict({"states": ["x"], "domain": [[0, 10]],
...     "dynamics": {"A": [[1.0]], "B": [[1.0]]}, "inputs": [[-1], [0], [1]],
...     "noise": {"std": [0.5]}})
>>> spec = "F[0,4] (x > 7)"
>>> start = uniform_partition([[0, 10]], 10, parse(spec), system.states)
>>> refined = refine(system, spec, start, [4.2], gap=0.05, max_cells=400)
>>> refined.rounds > 0, refined.gap < refined.history[0][2]
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.errors import ArgumentError
from stlverify.stl.ast import Formula
from stlverify.stl.parse import parse
from stlverify.systems.abstraction import DEFAULT_TOLERANCE, Abstraction, abstract
from stlverify.systems.induction import SystemCertificate, certify_system
from stlverify.systems.partition import MAX_CELLS, Partition
from stlverify.systems.system import System

__all__ = ["Refinement", "refine", "slabs_to_split"]


@dataclass(frozen=True, eq=False)
class Refinement:
    """The last round's abstraction and certificate, and each round's (cells, lower, upper).

    Attributes
    ----------
    model : Abstraction
    result : SystemCertificate
    lower, upper, gap : float
        At the initial state, from the last round.
    rounds : int
        Rounds that split something.
    history : list of tuple
        ``(cells, lower, upper)`` per round.
    """

    model: Abstraction
    result: SystemCertificate
    lower: float
    upper: float
    gap: float
    rounds: int
    history: list


def slabs_to_split(partition: Partition, gap: np.ndarray, max_cells: int) -> list[list[int]]:
    """The slabs to halve this round, per axis (see the module docstring)."""
    shape = partition.shape
    per_cell = gap.reshape(shape)
    candidates = []
    for axis in range(len(shape)):
        others = tuple(i for i in range(len(shape)) if i != axis)
        score = per_cell.sum(axis=others) if others else per_cell
        for slab in np.argsort(-score, kind="stable")[: max(1, shape[axis] // 4)]:
            if score[slab] > 0:
                candidates.append((float(score[slab]), axis, int(slab)))
    candidates.sort(key=lambda c: -c[0])
    counts = list(shape)
    chosen: list[list[int]] = [[] for _ in shape]
    for _, axis, slab in candidates:
        counts[axis] += 1
        if int(np.prod(counts, dtype=np.float64)) > max_cells:
            counts[axis] -= 1
            continue
        chosen[axis].append(slab)
    return chosen


def refine(
    system: System,
    formula: Formula | str,
    partition: Partition,
    x0,
    *,
    gap: float,
    max_cells: int,
    intervals: str = "decoupled",
    tolerance: float = DEFAULT_TOLERANCE,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
    max_rounds: int = 20,
) -> Refinement:
    """Refine `partition` until the gap at x0 is at most `gap` or `max_cells` is reached.

    Raises
    ------
    ArgumentError
        For a gap outside [0, 1] or a bad cell budget.
    """
    if isinstance(formula, str):
        formula = parse(formula)
    if isinstance(gap, bool) or not isinstance(gap, int | float) or not 0 <= gap <= 1:
        raise ArgumentError(f"gap: expected a number in [0, 1], got {gap!r:.40}")
    if isinstance(max_cells, bool) or not isinstance(max_cells, int) or \
            not 1 <= max_cells <= MAX_CELLS:
        raise ArgumentError(f"max cells: expected a whole number from 1 to {MAX_CELLS}, "
                            f"got {max_cells!r:.40}")
    history = []
    rounds = 0
    while True:
        model = abstract(system, partition, tolerance=tolerance, memory_budget=memory_budget)
        result = certify_system(model, formula, intervals=intervals,
                                memory_budget=memory_budget)
        lower, upper, _ = result.at(x0)
        history.append((partition.n_cells, lower, upper))
        if upper - lower <= gap or rounds >= max_rounds:
            break
        chosen = slabs_to_split(partition, result.upper - result.lower, max_cells)
        if not any(chosen):
            break
        partition = partition.split(chosen)
        rounds += 1
    return Refinement(model, result, lower, upper, upper - lower, rounds, history)
