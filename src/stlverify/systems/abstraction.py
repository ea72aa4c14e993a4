"""The interval MDP of a system over a partition: per-axis transition bounds for every cell and input.

For cell c and input u the image box ``[μ_lo, μ_hi]`` contains ``f(x, u)`` for every x in c
(:meth:`~stlverify.systems.system.System.image`). With noise independent per axis the
successor's axes are independent given the mean, so the probability of target cell
``c' = ∏ [e_k, e_{k+1})`` is a product of per-axis masses, each unimodal in that axis's mean;
its extremes over the box are exact (:func:`~stlverify.systems.gaussian.mass_bounds`).

What is stored, per row ``(c, u)`` and axis i (the "orthogonally decoupled" form of
Mathiesen, Lahijanian and Laurenti):

- a **window** of slabs ``start … start + length − 1``: those within ``z σ_i`` of the image,
  z chosen so that a slab outside it carries at most ``tolerance / (2n)`` from any mean in
  the box;
- bounds ``[lo, hi]`` on the mass of each slab of the window;
- bounds on the **rest**, the mass outside the window on that axis — outside the domain,
  or on the slabs trimmed for being negligible. Trimmed mass is never dropped: it is part of
  the rest's upper bound, and the rest counts as the sink (rejecting for the lower bound,
  accepting for the upper).

The joint intervals (products of per-axis bounds per target cell, plus the sink) are formed
from the same arrays by the backup kernel when asked for (:mod:`stlverify.systems.kernels`).

**Full covariance.** With ``w ~ N(0, Σ)``, ``Σ = d I + R``, ``R ⪰ 0``: ``w = w_d + w_R``,
independent. The box is widened by ``z_η`` residual standard deviations per axis; the
chance ``η`` that ``w_R`` leaves that widening (a union bound over axes) is
:attr:`Abstraction.escape`, charged as sink mass by the backup.

Examples
--------
>>> from stlverify.systems.system import system_from_dict
>>> from stlverify.systems.partition import uniform_partition
>>> system = system_from_dict({"states": ["x"], "domain": [[0, 4]],
...     "dynamics": {"A": [[1.0]], "B": [[1.0]]}, "inputs": [[0], [1]],
...     "noise": {"std": [0.3]}})
>>> model = abstract(system, uniform_partition([[0, 4]], 4))
>>> model.n_rows, model.window_sizes
(8, (4,))
>>> lo, hi = model.axis_bounds(0, 1 * 2 + 1)          # cell 1, input 1: [1, 2) -> [2, 3)
>>> bool(lo[2] <= 0.5 <= hi[2]), bool(hi[2] - lo[2] < 0.6)
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
from stlverify.errors import ArgumentError, ModelError
from stlverify.systems.gaussian import box_mass, tail_quantile
from stlverify.systems.partition import Partition
from stlverify.systems.system import System

__all__ = ["Abstraction", "abstract", "estimate_bytes", "chunk_cells", "DEFAULT_TOLERANCE",
           "CHUNK_CELLS", "CHUNK_BYTES"]

#: Mass a row may leave outside its windows per step, at most (it goes to the sink).
DEFAULT_TOLERANCE = 1e-9
#: Cells per chunk of the construction, at most.
CHUNK_CELLS = 20_000
#: Bytes of temporaries a chunk may take: fewer cells per chunk where rows are wide.
CHUNK_BYTES = 128 * 2**20
# bytes per row and axis while building (image box, window ends) and kept (start, length, rest)
_BUILD_BYTES_PER_ROW_AXIS = 160
_KEPT_BYTES_PER_ROW_AXIS = 4 + 2 + 16
# temporaries per bound entry of a chunk (a margin: the compiled kernel writes in place)
_TEMP_BYTES_PER_ENTRY = 16
# (N, n, n) temporaries of the affine image of a chunk of N cells
_PRODUCT_ARRAYS = 8


def _down(x):
    return np.nextafter(x, -np.inf)


def _up(x):
    return np.nextafter(x, np.inf)


@dataclass(frozen=True, eq=False)
class Abstraction:
    """Per-axis transition bounds of every (cell, input) row; row ``r = c · U + u``.

    Attributes
    ----------
    system : System
    partition : Partition
    starts : ndarray of int32, shape ``(n, R)``
        First slab of each row's window, per axis.
    lengths : ndarray of int16, shape ``(n, R)``
        Slabs in the window (0: everything is rest).
    bounds : ndarray of float64, shape ``(R, 2, K)``
        ``bounds[r, 0, offsets[i] + j]`` and ``bounds[r, 1, …]``: lower and upper bound on the
        mass of slab ``starts[i, r] + j`` of axis i; ``K = Σ_i K_i``, padded with zeros.
    offsets : ndarray of int64, shape ``(n + 1,)``
    rest : ndarray of float64, shape ``(n, R, 2)``
        Bounds on the mass outside each axis's window.
    escape : float
        Mass that may fall outside every bound (0 with diagonal noise).
    tolerance : float
    seconds : float
        Time the construction took.
    """

    system: System
    partition: Partition
    starts: np.ndarray
    lengths: np.ndarray
    bounds: np.ndarray
    offsets: np.ndarray
    rest: np.ndarray
    escape: float
    tolerance: float
    seconds: float = 0.0

    @property
    def n_rows(self) -> int:
        """R = C · U."""
        return self.starts.shape[1]

    @property
    def window_sizes(self) -> tuple[int, ...]:
        """K_i, the widest window per axis."""
        return tuple(int(k) for k in np.diff(self.offsets))

    @property
    def n_transitions(self) -> int:
        """Interval entries of the joint interval MDP: targets per row, plus its sink entry."""
        per_row = np.prod(self.lengths.astype(np.int64), axis=0)
        return int(per_row.sum() + self.n_rows)

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays."""
        return int(self.starts.nbytes + self.lengths.nbytes + self.bounds.nbytes
                   + self.rest.nbytes)

    def axis_bounds(self, axis: int, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper mass bounds of every slab of `axis` for `row` (0 outside the window)."""
        n_slabs = self.partition.shape[axis]
        lo, hi = np.zeros(n_slabs), np.zeros(n_slabs)
        start, length = int(self.starts[axis, row]), int(self.lengths[axis, row])
        window = slice(self.offsets[axis], self.offsets[axis] + length)
        lo[start:start + length] = self.bounds[row, 0, window]
        hi[start:start + length] = self.bounds[row, 1, window]
        return lo, hi


def _check_tolerance(tolerance: object) -> float:
    if isinstance(tolerance, bool) or not isinstance(tolerance, int | float) or \
            not 0 < tolerance < 0.5 or not math.isfinite(tolerance):
        raise ArgumentError(f"tolerance: expected a number in (0, 0.5), got {tolerance!r:.40}")
    return float(tolerance)


def _residual(system: System, tolerance: float) -> tuple[np.ndarray, float]:
    """Widening of the box per axis for the correlated noise, and its escape probability."""
    if system.diagonal_noise:
        return np.zeros(system.n_states), 0.0
    eta = tolerance
    z = tail_quantile(eta / (2 * system.n_states))
    return _up(system.residual_std * z), float(eta)


def estimate_bytes(system: System, partition: Partition, *,
                   tolerance: float = DEFAULT_TOLERANCE) -> int:
    """Bytes :func:`abstract` needs at its peak, from the sizes alone (an upper bound).

    Kept: per row ``(c, u)`` and axis i, the window's start, length and rest bounds
    (22 bytes) and two float64 bounds per slab of the widest window ``K_i`` — sparse rows,
    ``Σ_i K_i`` numbers instead of the ``∏_i K_i`` targets of a joint row. Building: one chunk
    of cells at a time (at most :data:`CHUNK_CELLS`, fewer if its temporaries would pass
    :data:`CHUNK_BYTES`: its image boxes, the ``n × n`` products of the
    affine image, the Gaussian bounds' temporaries). ``K_i`` is bounded, for affine dynamics,
    by the image of the widest cell plus the noise's reach in slabs of the narrowest width,
    and for the others by the axis's slab count.

    Examples
    --------
    >>> from stlverify.systems.system import system_from_dict
    >>> from stlverify.systems.partition import uniform_partition
    >>> system = system_from_dict({"states": ["x", "y"], "domain": [[0, 10], [0, 10]],
    ...     "dynamics": {"A": [[0.9, 0.05], [0.0, 0.9]], "B": [[1, 0], [0, 1]]},
    ...     "inputs": [[a / 10, b / 10] for a in range(-2, 3) for b in (-1, 1)],
    ...     "noise": {"std": [0.004, 0.004]}})
    >>> part = uniform_partition(system.domain, (1000, 1000))
    >>> part.n_cells * system.n_inputs                  # 10^6 cells x 10 inputs
    10000000
    >>> estimate_bytes(system, part) < 4 * 2**30         # the default budget
    True
    """
    windows, chunk, per_cell = _plan(system, partition, tolerance)
    rows = partition.n_cells * system.n_inputs
    kept = rows * (system.n_states * _KEPT_BYTES_PER_ROW_AXIS + 16 * sum(windows))
    return int(kept + chunk * per_cell)


def chunk_cells(system: System, partition: Partition, *,
                tolerance: float = DEFAULT_TOLERANCE) -> int:
    """Cells per chunk (a Dask task) of :func:`abstract` on `partition`."""
    return _plan(system, partition, tolerance)[1]


def _plan(system: System, partition: Partition, tolerance: float):
    """``(K_i bounds, cells per chunk, building bytes per cell of a chunk)``."""
    n = system.n_states
    z = tail_quantile(_check_tolerance(tolerance) / (2 * n))
    z_residual = 0.0 if system.diagonal_noise else tail_quantile(tolerance / (2 * n))
    widths = [np.diff(e) for e in partition.edges]
    windows = []
    for i in range(n):
        slabs = partition.shape[i]
        if system.kind == "affine":
            reach = float(np.abs(system.A[i]) @ np.array([w.max() for w in widths]))
            reach += 2 * z * system.noise_std[i] + 2 * z_residual * system.residual_std[i]
            windows.append(min(slabs, int(math.ceil(reach * (1 + 1e-9) / widths[i].min())) + 2))
        else:
            windows.append(slabs)
    per_cell = system.n_inputs * (n * _BUILD_BYTES_PER_ROW_AXIS + 16 * sum(windows)
                                  + _TEMP_BYTES_PER_ENTRY * max(windows))
    per_cell += n * n * 8 * _PRODUCT_ARRAYS
    chunk = max(1, min(CHUNK_CELLS, CHUNK_BYTES // per_cell, partition.n_cells))
    return windows, chunk, per_cell


def _windows(system, partition, cells, z, widen):
    """Image boxes (widened) and window ends of the given cells under every input."""
    lo, hi = partition.corners(cells)
    n, U = system.n_states, system.n_inputs
    image_lo = np.empty((U, len(cells), n))
    image_hi = np.empty((U, len(cells), n))
    for u in range(U):  # a loop over inputs
        a, b = system.image(lo, hi, u)
        image_lo[u], image_hi[u] = _down(a - widen), _up(b + widen)
    starts = np.empty((n, U, len(cells)), np.int64)
    lengths = np.empty((n, U, len(cells)), np.int64)
    for i, e in enumerate(partition.edges):  # a loop over axes
        reach = z * system.noise_std[i]
        low = image_lo[:, :, i] - reach
        high = image_hi[:, :, i] + reach
        k0 = np.clip(np.searchsorted(e, low, side="right") - 1, 0, len(e) - 2)
        k1 = np.clip(np.searchsorted(e, high, side="left"), 0, len(e) - 1)
        length = np.maximum(k1 - k0, 0)
        length[(high <= e[0]) | (low >= e[-1])] = 0
        starts[i], lengths[i] = k0, length
    return image_lo, image_hi, starts, lengths


def _axis_bounds_py(e, starts, lengths, mu_lo, mu_hi, sigma, bounds, offset, rest):
    """One axis of a chunk's rows: per-slab mass bounds of each window, and the rest's.

    ``bounds[r, 0 / 1, offset + j]`` for the window's slab ``starts[r] + j`` (zeros past its
    length); ``rest[r]`` bounds the mass outside the window. Compiled as
    :func:`_axis_bounds`; this plain twin is tested bit-identical.
    """
    width = bounds.shape[2]
    for r in range(starts.shape[0]):  # a loop over rows
        start, length = starts[r], lengths[r]
        for j in range(length):
            lo, hi = box_mass(e[start + j], e[start + j + 1], mu_lo[r], mu_hi[r], sigma)
            bounds[r, 0, offset + j] = lo
            bounds[r, 1, offset + j] = hi
        for j in range(offset + length, width):  # past the window: nothing
            bounds[r, 0, j] = 0.0
            bounds[r, 1, j] = 0.0
        if length == 0:  # everything is rest
            rest[r, 0] = 1.0
            rest[r, 1] = 1.0
        else:
            w_lo, w_hi = box_mass(e[start], e[start + length], mu_lo[r], mu_hi[r], sigma)
            rest[r, 0] = min(max(np.nextafter(1.0 - w_hi, -np.inf), 0.0), 1.0)
            rest[r, 1] = min(max(np.nextafter(1.0 - w_lo, np.inf), 0.0), 1.0)


_axis_bounds = njit(cache=True)(_axis_bounds_py)


def _chunk(system, partition, cells, z, widen, offsets, compiled=True):
    """The bounds of one chunk of cells: starts, lengths ``(n, U·N)``, bounds, rest."""
    image_lo, image_hi, starts, lengths = _windows(system, partition, cells, z, widen)
    n, U, N = system.n_states, system.n_inputs, len(cells)
    # rows of the chunk in the order r = c · U + u
    starts = starts.transpose(0, 2, 1).reshape(n, N * U)
    lengths = lengths.transpose(0, 2, 1).reshape(n, N * U)
    mu_lo = np.ascontiguousarray(image_lo.transpose(1, 0, 2).reshape(N * U, n).T)
    mu_hi = np.ascontiguousarray(image_hi.transpose(1, 0, 2).reshape(N * U, n).T)
    bounds = np.empty((N * U, 2, offsets[-1]))
    rest = np.empty((n, N * U, 2))
    kernel = _axis_bounds if compiled else _axis_bounds_py
    for i, e in enumerate(partition.edges):  # a loop over axes
        # the window's slabs [offsets[i], offsets[i + 1]) of this axis
        kernel(e, np.ascontiguousarray(starts[i]), np.ascontiguousarray(lengths[i]),
               mu_lo[i], mu_hi[i], float(system.noise_std[i]),
               bounds[:, :, : offsets[i + 1]], int(offsets[i]), rest[i])
    return starts.astype(np.int32), lengths.astype(np.int16), bounds, rest


def abstract(
    system: System,
    partition: Partition,
    *,
    tolerance: float = DEFAULT_TOLERANCE,
    memory_budget: int | MemoryBudget = DEFAULT_MEMORY_BUDGET,
    executor: str = "serial",
    scheduler: object = None,
    compiled: bool = True,
) -> Abstraction:
    """Build the per-axis interval bounds of every (cell, input) row.

    Parameters
    ----------
    system : System
    partition : Partition
        Over ``system.domain``.
    tolerance : float
        Mass per step a row may leave outside its windows (it is charged to the sink).
    memory_budget : int or MemoryBudget
        Checked before anything is allocated.
    executor : {"serial", "dask"}
        Where the chunks are computed; the result is the same.
    scheduler : optional
        For ``"dask"``: what the sweeps take (:func:`stlverify.sweep.run_sweep`), a scheduler
        address, a ``dask.distributed`` Client or cluster; default a local cluster of 2
        workers. The chunks of cells are the tasks; each is written into the
        result as it arrives, so the result is the serial one, bit for bit.
    compiled : bool
        The numba kernel of the per-slab bounds (default) or its plain twin (tests).

    Returns
    -------
    Abstraction

    Raises
    ------
    SizeError
        If the construction would pass the memory budget.
    ModelError
        If the partition does not span the domain, or a dynamics function fails.
    """
    import time

    start_time = time.perf_counter()
    tolerance = _check_tolerance(tolerance)
    budget = (memory_budget if isinstance(memory_budget, MemoryBudget)
              else MemoryBudget(memory_budget))
    n = system.n_states
    if partition.n_axes != n:
        raise ModelError(f"partition: expected {n} axes, got {partition.n_axes}")
    for i, e in enumerate(partition.edges):
        if e[0] != system.domain[i, 0] or e[-1] != system.domain[i, 1]:
            raise ModelError(f"partition axis {i}: expected edges from {system.domain[i, 0]} "
                             f"to {system.domain[i, 1]}, got {e[0]} to {e[-1]}")
    if executor not in ("serial", "dask"):
        raise ArgumentError(f"executor: expected 'serial' or 'dask', got {executor!r}")
    U, C = system.n_inputs, partition.n_cells
    budget.reserve(estimate_bytes(system, partition, tolerance=tolerance),
                   f"the abstraction of {C} cells x {U} inputs")
    z = tail_quantile(tolerance / (2 * n))
    widen, escape = _residual(system, tolerance)
    _, size, _ = _plan(system, partition, tolerance)
    chunks = [np.arange(s, min(s + size, C)) for s in range(0, C, size)]
    # pass 1: the windows' sizes (cheap), so that the bounds are allocated once
    K = np.zeros(n, np.int64)
    for cells in chunks:
        _, _, _, lengths = _windows(system, partition, cells, z, widen)
        K = np.maximum(K, lengths.reshape(n, -1).max(axis=1))
    offsets = np.concatenate([[0], np.cumsum(K)]).astype(np.int64)
    # the result's arrays, allocated once; each chunk is written into them and dropped
    R = C * U
    starts = np.empty((n, R), np.int32)
    lengths = np.empty((n, R), np.int16)
    bounds = np.empty((R, 2, int(offsets[-1])))
    rest = np.empty((n, R, 2))

    def store(cells, part):
        rows = slice(int(cells[0]) * U, (int(cells[-1]) + 1) * U)
        starts[:, rows], lengths[:, rows], bounds[rows], rest[:, rows] = part

    if executor == "dask":
        _dask_chunks(system, partition, chunks, z, widen, offsets, scheduler, store)
    else:
        for cells in chunks:  # a loop over chunks of cells
            store(cells, _chunk(system, partition, cells, z, widen, offsets, compiled))
    return Abstraction(system, partition, starts, lengths, bounds, offsets, rest, escape,
                       tolerance, time.perf_counter() - start_time)


def _dask_chunks(system, partition, chunks, z, widen, offsets, scheduler, store):
    """The chunks computed on a Dask cluster, each passed to `store` as it arrives."""
    try:
        from dask.distributed import as_completed
    except ImportError:  # pragma: no cover - dask is an extra
        raise ArgumentError("executor 'dask' needs dask[distributed] (pip install "
                            "stlverify[dask])") from None
    from stlverify.sweep.executors import dask_client  # the sweeps' executor

    client, owned = dask_client(scheduler, 2 if scheduler is None else None)
    try:
        futures = {client.submit(_chunk, system, partition, cells, z, widen, offsets,
                                 pure=False): k for k, cells in enumerate(chunks)}
        for future in as_completed(futures):
            store(chunks[futures[future]], future.result())
            future.release()
    finally:
        for thing in owned:
            thing.close()
