"""Robust backward induction on an abstraction × the compiled monitor, over the reached layers.

The monitor (:class:`~stlverify.monitors.compiled.CompiledMonitor`, over the label classes
of the cells) reads ``x_0 … x_T``, ``T = hrz(Φ)``. ``J_t(c, m)`` is the value of being in cell
c at time t with monitor state m (after ``x_0 … x_{t−1}``), ``m ∈ layers[t]``:

- ``n = next[m, label(c)]``; if n is decided, ``J_t(c, m)`` is 1 (accepted) or 0;
- else ``J_t(c, m) = max_u  opt_P  E_P[J_{t+1}(c', n)]``, the sink worth 0 (lower bound,
  nature minimising) or 1 (upper bound, nature maximising), computed by
  :func:`stlverify.systems.kernels.q_values` for the cells whose label leads to n only.

The **claim** (docs/semantics.md, "Continuous systems"): for every ``x_0`` in cell c with
the cell's label, the returned controller's satisfaction probability on the true system is
at least ``lower[c] = J_0(c, initial)`` of the pessimistic pass, and no controller, history
dependent or not, does better than ``upper[c]`` of the optimistic pass. It holds because the
true transition law of every state in c lies inside the bounds of c's row, the sink's value
is the worst (best) a trajectory leaving the domain can have, and every bound is rounded
outward.

Examples
--------
>>> from stlverify.systems.system import system_from_dict
>>> from stlverify.systems.partition import uniform_partition
>>> from stlverify.systems.abstraction import abstract
>>> system = system_from_dict({"states": ["x"], "domain": [[0, 10]],
...     "dynamics": {"A": [[1.0]], "B": [[1.0]]}, "inputs": [[-1], [0], [1]],
...     "noise": {"std": [0.2]}})
>>> spec = "F[0,5] (x > 7)"
>>> model = abstract(system, uniform_partition(system.domain, 200, parse(spec), system.states))
>>> result = certify_system(model, spec)
>>> c = int(model.partition.cell_of([[4.0]])[0])
>>> bool(0.9 < result.lower[c] <= result.upper[c]), int(result.input_at(0, c))
(True, 2)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
from stlverify.errors import ArgumentError, ModelError, SizeError
from stlverify.monitors.compiled import CompiledMonitor, Verdict, atom_truth
from stlverify.stl.ast import Formula
from stlverify.stl.parse import parse
from stlverify.systems.abstraction import Abstraction
from stlverify.systems.kernels import DECOUPLED, JOINT, q_values, q_values_plain
from stlverify.systems.partition import axis_thresholds

__all__ = ["SystemCertificate", "certify_system", "cell_labels", "realizable_letters"]


def realizable_letters(formula: Formula, states, memory_budget: int = DEFAULT_MEMORY_BUDGET
                       ) -> np.ndarray:
    """Every truth vector of `formula`'s atoms that some point of ℝⁿ has, ``(L, n_atoms)``.

    The monitor reads these letters, not only those of the domain's cells: a trajectory that
    leaves the domain may go on with any of them, so a verdict is decided only when it holds
    whatever the rest of the trajectory does, inside the domain or not. Atoms are
    axis-aligned, so a point's letter is the product of one pattern per axis; per axis, the
    thresholds, the midpoints between them and a point beyond each end show every pattern.
    """
    thresholds = axis_thresholds(formula, states)
    axes = []
    for found in thresholds:
        t = np.unique(np.asarray(found, dtype=np.float64))
        if len(t) == 0:
            axes.append(np.zeros(1))
            continue
        points = np.concatenate([t, (t[1:] + t[:-1]) / 2.0, [t[0] - 1.0, t[-1] + 1.0]])
        axes.append(np.unique(points))
    count = int(np.prod([len(a) for a in axes], dtype=np.float64))
    if count * (len(states) + 1) * 8 > memory_budget:
        raise SizeError(f"the letters of {formula}", count * (len(states) + 1) * 8,
                        memory_budget)
    grid = np.meshgrid(*axes, indexing="ij")
    signal = {name: g.ravel() for name, g in zip(states, grid)}
    truth = atom_truth(formula, signal)
    return np.unique(truth, axis=0)


def cell_labels(model: Abstraction, formula: Formula) -> np.ndarray:
    """Truth of each atom of `formula` on each cell (read at its centre), ``(C, n_atoms)``."""
    centres = model.partition.centres()
    signal = {name: centres[:, i] for i, name in enumerate(model.system.states)}
    return atom_truth(formula, signal)


@dataclass(frozen=True, eq=False)
class SystemCertificate:
    """Certified bounds per initial cell and the controller that attains the lower one.

    Attributes
    ----------
    model : Abstraction
    formula : Formula
    monitor : CompiledMonitor
    letters : ndarray of int64, shape ``(C,)``
        Each cell's label class (a letter of the monitor).
    lower, upper : ndarray of float64, shape ``(C,)``
        Per initial cell, from the monitor's initial state.
    table : tuple of ndarray of int16
        ``table[t][p, c]``: the input at time t in cell c with monitor state
        ``monitor.layers[t][p]``, for t = 0 … T − 1 (−1 where the monitor is decided there).
    intervals : str
    seconds : float
    upper_table : tuple of ndarray of int16, or None
        Like `table`, the inputs that attain the upper bound (optimistic nature), kept only
        when asked for (``certify_system(..., upper_policy=True)``; refinement reads it).
    """

    model: Abstraction
    formula: Formula
    monitor: CompiledMonitor
    letters: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    table: tuple[np.ndarray, ...]
    intervals: str
    seconds: float
    upper_table: tuple[np.ndarray, ...] | None = None

    @property
    def horizon(self) -> int:
        """T."""
        return self.monitor.horizon

    def input_at(self, t: int, cell: int, monitor_state: int | None = None) -> int:
        """The controller's input index at time t, in `cell`, monitor state (default initial)."""
        m = self.monitor.initial if monitor_state is None else monitor_state
        position = int(np.searchsorted(self.monitor.layers[t], m))
        return int(self.table[t][position, cell])

    def at(self, x0) -> tuple[float, float, int]:
        """``(lower, upper, cell)`` for the initial state x0.

        Raises
        ------
        ArgumentError
            If x0 is outside the domain, or on a threshold where its own label is not its
            cell's (move it off the threshold).
        """
        x0 = np.asarray(x0, dtype=np.float64).reshape(1, -1)
        if x0.shape[1] != self.model.system.n_states:
            raise ArgumentError(f"init: expected {self.model.system.n_states} coordinates, "
                                f"got {x0.shape[1]}")
        cell = int(self.model.partition.cell_of(x0)[0])
        if cell < 0:
            raise ArgumentError(f"init: {x0[0].tolist()} is outside the domain "
                                f"{self.model.system.domain.tolist()}")
        signal = {name: x0[:, i] for i, name in enumerate(self.model.system.states)}
        own = atom_truth(self.formula, signal)[0] if self.monitor.n_atoms else np.zeros(0, bool)
        if not np.array_equal(own, self.monitor.classes[self.letters[cell]]):
            raise ArgumentError(f"init: {x0[0].tolist()} lies on a threshold of the formula's "
                                "predicates, where its label differs from its cell's; move it "
                                "off the threshold")
        return float(self.lower[cell]), float(self.upper[cell]), cell


def _induction(model, monitor, letters, pessimistic, intervals, compiled, keep_policy):
    C = model.partition.n_cells
    T = monitor.horizon
    kernel = q_values if compiled else q_values_plain
    verdict = monitor.verdict
    accepted = (verdict == Verdict.ACCEPTED).astype(np.float64)
    table: list[np.ndarray] = [np.empty((0, 0), np.int16)] * T
    following = None  # J_{t+1}, shape (C, len(layers[t + 1]))
    for t in range(T, -1, -1):  # a loop over time steps, each a whole layer
        layer = monitor.layers[t]
        values = np.empty((C, len(layer)))
        if keep_policy and t < T:
            table[t] = np.full((len(layer), C), -1, np.int16)
        after = monitor.next_state[layer][:, letters]  # (len(layer), C): n per (m, c)
        open_after = verdict[after] == Verdict.OPEN
        values[:] = accepted[after].T
        if t < T and open_after.any():
            following_layer = monitor.layers[t + 1]
            for n in np.unique(after[open_after]):  # a loop over monitor states
                rows, cells = np.nonzero(after == n)
                needed = np.unique(cells)
                column = int(np.searchsorted(following_layer, n))
                q = kernel(model, following[:, column], needed, pessimistic=pessimistic,
                           intervals=intervals)
                best = np.argmax(q, axis=1)
                value = q[np.arange(len(needed)), best]
                where = np.searchsorted(needed, cells)
                values[cells, rows] = value[where]
                if keep_policy:
                    table[t][rows, cells] = best[where]
        else:
            assert not open_after.any(), "an open monitor state after T + 1 states"
        following = values
    position = int(np.searchsorted(monitor.layers[0], monitor.initial))
    return following[:, position], tuple(table)


def certify_system(
    model: Abstraction,
    formula: Formula | str,
    *,
    intervals: str = DECOUPLED,
    compiled: bool = True,
    memory_budget: int | MemoryBudget = DEFAULT_MEMORY_BUDGET,
    upper_policy: bool = False,
) -> SystemCertificate:
    """Certified lower and upper bounds per initial cell, and the lower bound's controller.

    Parameters
    ----------
    model : Abstraction
    formula : Formula or str
        A bounded STL formula over the system's states, axis-aligned predicates only.
    intervals : {"decoupled", "joint"}
        The adversary's form (:mod:`stlverify.systems.kernels`).
    compiled : bool
        The numba kernel (default) or its plain twin (tests).
    memory_budget : int or MemoryBudget
    upper_policy : bool
        Also keep the inputs that attain the upper bound (``upper_table``).

    Returns
    -------
    SystemCertificate

    Raises
    ------
    FormulaError
        For a predicate that is not axis-aligned.
    SizeError
        If the value layers and the controller table would pass the budget.
    """
    start = time.perf_counter()
    if intervals not in (DECOUPLED, JOINT):
        raise ArgumentError(f"intervals: expected 'decoupled' or 'joint', got {intervals!r}")
    if isinstance(formula, str):
        formula = parse(formula)
    # refuses a predicate that is not axis-aligned, and a threshold that is not an edge
    for axis, found in enumerate(axis_thresholds(formula, model.system.states)):
        edges = model.partition.edges[axis]
        for threshold in found:
            if edges[0] < threshold < edges[-1] and threshold not in edges:
                raise ModelError(f"partition: threshold {threshold} of "
                                 f"{model.system.states[axis]} is not an edge, so a cell's "
                                 "label would not be constant (uniform_partition adds it)")
    budget = (memory_budget if isinstance(memory_budget, MemoryBudget)
              else MemoryBudget(memory_budget))
    truth = cell_labels(model, formula)
    if truth.shape[1]:
        classes = realizable_letters(formula, model.system.states, budget.limit)
        monitor = CompiledMonitor(formula, classes, memory_budget=budget.limit)
        letters = monitor.classify(truth)
    else:
        monitor = CompiledMonitor(formula, np.zeros((1, 0), bool), memory_budget=budget.limit)
        letters = np.zeros(model.partition.n_cells, np.int64)
    C = model.partition.n_cells
    widest = max(monitor.layer_sizes)
    policy_bytes = sum(monitor.layer_sizes[:-1]) * C * 2 * (2 if upper_policy else 1)
    budget.reserve(policy_bytes + 4 * widest * C * 8 + C * 8 * 8,
                   f"the value layers and controller table of {C} cells x "
                   f"{monitor.n_states} monitor states")
    lower, table = _induction(model, monitor, letters, True, intervals, compiled, True)
    upper, upper_table = _induction(model, monitor, letters, False, intervals, compiled,
                                    upper_policy)
    return SystemCertificate(model, formula, monitor, letters, lower, upper, table, intervals,
                             time.perf_counter() - start,
                             upper_table if upper_policy else None)
