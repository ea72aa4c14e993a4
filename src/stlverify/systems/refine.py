"""Refinement: split, along an axis, the slabs that carry most of the gap, until it is small.

Each round abstracts and certifies the current partition; if the gap ``upper − lower`` at
the initial state is above the target, every cell is scored by its **contribution** to that
gap (:func:`gap_contributions`), every slab of every axis by the sum of the contributions of
its cells, and the best-scored slabs are halved (at most a quarter of an axis's slabs per
round), as long as the partition stays within ``max_cells``. Existing edges are kept, so the
formula's thresholds stay edges.

The contribution of a cell is ``Σ_t Pr[x_t in c, monitor open] · w(c, u_t)``: how much of
the initial state's probability mass reaches it while the formula is still undecided, times
the width ``w`` of its row's transition intervals (the sum over axes of ``upper − lower``
over every slab, the rest and the escape mass), summed over two controllers: the lower
bound's (whose paths make ``true − lower``) and the upper bound's (whose paths make
``upper − true``; it may head elsewhere, e.g. to the domain's edge, where leaving counts as
satisfying). Splitting a cell narrows its intervals, and the gap at x0 is made of those
widths along the paths from x0. A cell's own gap is not the measure, because part of it
cannot shrink: near the domain's edge the mass that surely leaves for the sink (worth 0
below and 1 above) keeps the gap near 1 however fine the cells, and scoring by it spent
the whole budget there.
The mass is moved by a nominal law inside the bounds: per axis, the midpoints of the slab
bounds, normalised with the rest's midpoint (which goes to the sink).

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
>>> refined.rounds > 0, refined.gap <= 0.05 < refined.history[0][2] - refined.history[0][1]
(True, True)
>>> uniform = uniform_partition([[0, 10]], refined.model.partition.n_cells, parse(spec),
...                             system.states)
>>> lower, upper, _ = certify_system(abstract(system, uniform), spec).at([4.2])
>>> bool(refined.gap <= upper - lower)
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.errors import ArgumentError
from stlverify.monitors.compiled import Verdict
from stlverify.stl.ast import Formula
from stlverify.stl.parse import parse
from stlverify.systems.abstraction import DEFAULT_TOLERANCE, Abstraction, abstract
from stlverify.systems.induction import SystemCertificate, certify_system
from stlverify.systems.partition import MAX_CELLS, Partition
from stlverify.systems.system import System

__all__ = ["Refinement", "gap_contributions", "refine", "slabs_to_split"]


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


def _row_widths(model: Abstraction) -> np.ndarray:
    """``w`` per row: Σ over axes of the interval widths of its slabs and rest, plus escape."""
    widths = np.full(model.n_rows, float(model.escape))
    for axis in range(model.partition.n_axes):
        window = slice(model.offsets[axis], model.offsets[axis + 1])
        widths += (model.bounds[:, 1, window] - model.bounds[:, 0, window]).sum(axis=1)
        widths += model.rest[axis, :, 1] - model.rest[axis, :, 0]
    return widths


def _nominal_step(model: Abstraction, rows: np.ndarray, mass: np.ndarray, chunk: int):
    """Targets and masses of `mass` on `rows` moved one step by the nominal law, in chunks."""
    n = model.partition.n_axes
    strides = model.partition.strides
    shape = model.partition.shape
    for begin in range(0, len(rows), chunk):
        r = rows[begin:begin + chunk]
        cells = np.zeros((len(r), 1), np.int64)
        weight = mass[begin:begin + chunk, None]
        for axis in range(n):
            window = slice(model.offsets[axis], model.offsets[axis + 1])
            middle = (model.bounds[r, 0, window] + model.bounds[r, 1, window]) / 2.0
            k = middle.shape[1]
            inside = np.arange(k)[None, :] < model.lengths[axis, r][:, None]
            middle = np.where(inside, middle, 0.0)
            total = middle.sum(axis=1) + (model.rest[axis, r, 0] + model.rest[axis, r, 1]) / 2
            middle = middle / np.where(total > 0, total, 1.0)[:, None]
            slab = np.minimum(model.starts[axis, r][:, None] + np.arange(k)[None, :],
                              shape[axis] - 1)
            cells = (cells[:, :, None] + slab[:, None, :] * strides[axis]).reshape(len(r), -1)
            weight = (weight[:, :, None] * middle[:, None, :]).reshape(len(r), -1)
        yield begin, cells, weight


def gap_contributions(result: SystemCertificate, x0, *, memory_budget: int =
                      DEFAULT_MEMORY_BUDGET) -> np.ndarray:
    """Each cell's contribution to the gap at x0, shape ``(C,)`` (see the module docstring).

    Parameters
    ----------
    result : SystemCertificate
    x0 : array_like, shape ``(n,)``
    memory_budget : int
        Bounds the batch of rows moved at once.

    Returns
    -------
    ndarray of float64, shape ``(C,)``
        ``Σ_t Σ_m Pr[x_t in c, m_t = m, m open after x_t] · w(c, table[t][m][c])``, summed
        over ``result.table`` and, if kept, ``result.upper_table``.

    Examples
    --------
    >>> from stlverify.systems.system import system_from_dict
    >>> from stlverify.systems.partition import uniform_partition
    >>> from stlverify.systems.abstraction import abstract
    >>> system = system_from_dict({"states": ["x"], "domain": [[0, 10]],
    ...     "dynamics": {"A": [[1.0]], "B": [[1.0]]}, "inputs": [[-1], [0], [1]],
    ...     "noise": {"std": [0.5]}})
    >>> spec = parse("F[0,4] (x > 7)")
    >>> model = abstract(system, uniform_partition(system.domain, 10, spec, system.states))
    >>> result = certify_system(model, spec, upper_policy=True)
    >>> score = gap_contributions(result, [4.2])
    >>> int(np.argmax(score)), bool(score[7:].sum() == 0)  # x0's cell; x > 7 is decided
    (4, True)
    """
    model = result.model
    tables = [result.table] + ([result.upper_table] if result.upper_table is not None else [])
    widths = _row_widths(model)
    _, _, start = result.at(x0)
    targets = int(np.prod(np.maximum(model.window_sizes, 1)))
    chunk = max(1, memory_budget // (64 * targets))
    score = np.zeros(model.partition.n_cells)
    for table in tables:  # the lower bound's controller, then the upper bound's
        score += _occupied_width(result, table, widths, start, chunk)
    return score


def _occupied_width(result, table, widths, start, chunk) -> np.ndarray:
    """``Σ_t Σ_m Pr[x_t in c, m_t = m, open] · w(c, table[t][m][c])`` under `table`."""
    model = result.model
    monitor = result.monitor
    C = model.partition.n_cells
    U = model.system.n_inputs
    position = int(np.searchsorted(monitor.layers[0], monitor.initial))
    occupancy = np.zeros((len(monitor.layers[0]), C))
    occupancy[position, start] = 1.0
    score = np.zeros(C)
    for t in range(monitor.horizon):  # a loop over time steps, each a whole layer
        after = monitor.next_state[monitor.layers[t]][:, result.letters]
        positions, cells = np.nonzero((occupancy > 0) & (monitor.verdict[after] == Verdict.OPEN))
        mass = occupancy[positions, cells]
        rows = cells * U + table[t][positions, cells].astype(np.int64)
        np.add.at(score, cells, mass * widths[rows])
        following = monitor.layers[t + 1]
        column = np.searchsorted(following, after[positions, cells])
        occupancy = np.zeros(len(following) * C)
        for begin, reached, weight in _nominal_step(model, rows, mass, chunk):
            keys = column[begin:begin + len(reached), None] * C + reached
            occupancy += np.bincount(keys.ravel(), weight.ravel(), minlength=len(occupancy))
        occupancy = occupancy.reshape(len(following), C)
    return score


def slabs_to_split(partition: Partition, score: np.ndarray, max_cells: int) -> list[list[int]]:
    """The slabs to halve this round, per axis, from each cell's `score` (module docstring)."""
    shape = partition.shape
    per_cell = score.reshape(shape)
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
                                memory_budget=memory_budget, upper_policy=True)
        lower, upper, _ = result.at(x0)
        history.append((partition.n_cells, lower, upper))
        if upper - lower <= gap or rounds >= max_rounds:
            break
        score = gap_contributions(result, x0, memory_budget=memory_budget)
        chosen = slabs_to_split(partition, score, max_cells)
        if not any(chosen):
            break
        partition = partition.split(chosen)
        rounds += 1
    return Refinement(model, result, lower, upper, upper - lower, rounds, history)
