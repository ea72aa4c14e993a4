"""A rectilinear partition of a box: edges per axis, every predicate threshold among them.

Cells are numbered in C order over the axes, the last axis fastest. A cell is the half-open
box ``[e_k, e_{k+1})`` per axis (closed at the domain's upper end), so every point of the
domain lies in exactly one cell. Each threshold of the formula's atomic predicates is an
edge, so an atom's truth is constant on a cell's interior; it is read at the cell's centre.
Predicates must be axis-aligned (one state variable, ``x1 > 2.5``); any other is refused.

Examples
--------
>>> from stlverify.stl.parse import parse
>>> part = uniform_partition([[0, 4], [0, 2]], (4, 2), parse("F[0,3] (x > 2.5 & y < 1)"),
...                          ("x", "y"))
>>> [edges.tolist() for edges in part.edges]
[[0.0, 1.0, 2.0, 2.5, 3.0, 4.0], [0.0, 1.0, 2.0]]
>>> part.shape, part.n_cells, int(part.cell_of([[2.7, 0.5]])[0])
((5, 2), 10, 6)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
from stlverify.errors import ArgumentError, FormulaError, ModelError
from stlverify.monitors.progression import atoms_of
from stlverify.stl.ast import Formula, Predicate

__all__ = ["Partition", "uniform_partition", "axis_thresholds", "check_cells", "MAX_CELLS"]

#: No partition has more cells than this (a guard before any estimate).
MAX_CELLS = 10**9


def axis_thresholds(formula: Formula, states: Sequence[str]) -> list[list[float]]:
    """The thresholds of `formula`'s atoms, per axis.

    Raises
    ------
    FormulaError
        For a predicate that reads more than one variable (not axis-aligned), naming it.
    ModelError
        For a predicate on a variable that is not a state.
    """
    index = {name: i for i, name in enumerate(states)}
    found: list[list[float]] = [[] for _ in states]
    for atom in atoms_of(formula):
        if not isinstance(atom, Predicate) or len(atom.terms) != 1:
            raise FormulaError(
                f"predicate '{atom}' is not axis-aligned: a rectilinear partition decides only "
                "predicates on one state variable, such as x1 > 2.5"
            )
        (name, coefficient), = atom.terms
        if name not in index:
            raise ModelError(f"predicate '{atom}' reads {name!r}, which is not a state of the "
                             f"system (states: {', '.join(states)})")
        found[index[name]].append(atom.bound / coefficient)
    return found


def check_cells(cells: object, n: int) -> tuple[int, ...]:
    """Cells per axis from an int or a sequence of ints, each in 1 … MAX_CELLS."""
    if isinstance(cells, int | np.integer) and not isinstance(cells, bool):
        cells = (int(cells),) * n
    if not isinstance(cells, Sequence) or len(cells) != n:
        raise ArgumentError(f"cells: expected {n} counts, one per axis, got {cells!r:.80}")
    counts = []
    for count in cells:
        if isinstance(count, bool) or not isinstance(count, int | np.integer) or not \
                1 <= count <= MAX_CELLS:
            raise ArgumentError(f"cells: expected whole numbers from 1 to {MAX_CELLS}, "
                                f"got {count!r:.40}")
        counts.append(int(count))
    total = 1
    for count in counts:
        total *= count
    if total > MAX_CELLS:
        raise ArgumentError(f"cells: {' x '.join(map(str, counts))} = {total} cells, over the "
                            f"limit of {MAX_CELLS}")
    return tuple(counts)


@dataclass(frozen=True, eq=False)
class Partition:
    """Edges per axis of a rectilinear partition of the domain.

    Attributes
    ----------
    edges : tuple of ndarray of float64
        Strictly increasing, from the domain's lower to its upper bound, one per axis.
    """

    edges: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        for i, e in enumerate(self.edges):
            if e.ndim != 1 or len(e) < 2 or not (np.diff(e) > 0).all() or \
                    not np.isfinite(e).all():
                raise ModelError(f"edges[{i}]: expected at least two increasing finite numbers")

    @property
    def n_axes(self) -> int:
        """n."""
        return len(self.edges)

    @property
    def shape(self) -> tuple[int, ...]:
        """Cells per axis."""
        return tuple(len(e) - 1 for e in self.edges)

    @property
    def n_cells(self) -> int:
        """C."""
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def strides(self) -> np.ndarray:
        """Index step of each axis in the C-ordered numbering, shape ``(n,)``."""
        shape = self.shape
        return np.array([int(np.prod(shape[i + 1:], dtype=np.int64)) for i in range(len(shape))],
                        dtype=np.int64)

    def axis_index(self, x: np.ndarray) -> np.ndarray:
        """Per axis, the slab each point lies in, or −1 outside the domain; ``(N, n)``."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        out = np.empty(x.shape, dtype=np.int64)
        for i, e in enumerate(self.edges):
            k = np.searchsorted(e, x[:, i], side="right") - 1
            k[x[:, i] == e[-1]] = len(e) - 2  # closed at the upper end
            k[(x[:, i] < e[0]) | (x[:, i] > e[-1]) | np.isnan(x[:, i])] = -1
            out[:, i] = k
        return out

    def cell_of(self, x: np.ndarray) -> np.ndarray:
        """The cell of each point ``(N, n)``, −1 outside the domain; shape ``(N,)``."""
        slabs = self.axis_index(x)
        cells = slabs @ self.strides
        cells[(slabs < 0).any(axis=1)] = -1
        return cells

    def multi_index(self, cells: np.ndarray) -> np.ndarray:
        """Slab per axis of each cell, ``(N, n)``."""
        return np.stack(np.unravel_index(np.asarray(cells, np.int64), self.shape), axis=1)

    def corners(self, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the given cells, each ``(N, n)``."""
        k = self.multi_index(cells)
        lo = np.stack([e[k[:, i]] for i, e in enumerate(self.edges)], axis=1)
        hi = np.stack([e[k[:, i] + 1] for i, e in enumerate(self.edges)], axis=1)
        return lo, hi

    def centres(self, cells: np.ndarray | None = None) -> np.ndarray:
        """Centres of the given cells (default: all), ``(N, n)``."""
        if cells is None:
            cells = np.arange(self.n_cells)
        lo, hi = self.corners(cells)
        return (lo + hi) / 2.0

    def split(self, slabs: Sequence[Sequence[int]]) -> Partition:
        """The partition with the given slabs of each axis halved at their midpoints."""
        edges = []
        for e, chosen in zip(self.edges, slabs, strict=True):
            chosen = np.unique(np.asarray(chosen, dtype=np.int64))
            middles = (e[chosen] + e[chosen + 1]) / 2.0
            edges.append(np.union1d(e, middles))
        return Partition(tuple(edges))


def uniform_partition(
    domain: np.ndarray | Sequence[Sequence[float]],
    cells: int | Sequence[int],
    formula: Formula | None = None,
    states: Sequence[str] | None = None,
    *,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> Partition:
    """Uniform edges from `cells` per axis, plus every threshold of `formula` inside the domain.

    Raises
    ------
    ArgumentError
        For a bad cell count.
    SizeError
        If the edges alone would pass `memory_budget`.
    FormulaError
        For a predicate that is not axis-aligned.
    """
    domain = np.asarray(domain, dtype=np.float64)
    counts = check_cells(cells, len(domain))
    # the edges, their widths and linspace's temporary, before any is built
    MemoryBudget(memory_budget).reserve(
        24 * sum(count + 1 for count in counts),
        f"the edges of a partition of {' x '.join(map(str, counts))} cells")
    thresholds = (axis_thresholds(formula, states) if formula is not None
                  else [[] for _ in domain])
    edges = []
    for (lo, hi), count, extra in zip(domain, counts, thresholds, strict=True):
        uniform = np.linspace(lo, hi, count + 1)
        uniform[0], uniform[-1] = lo, hi
        inside = [t for t in extra if lo < t < hi]
        edges.append(np.union1d(uniform, np.array(inside, dtype=np.float64)))
    return Partition(tuple(edges))
