"""Scale: the memory estimate bounds the build, 10^6 cells x 10 inputs fit, Dask equals serial.

The estimate is checked against what the build really allocates (tracemalloc sees numpy's
buffers) on partitions of several chunks, so that "fits the budget" at 10^6 cells is a claim
about an upper bound, not about a guess. The 10^6-cell partition itself is only estimated.
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from conftest import extra

from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.errors import SizeError
from stlverify.systems import abstract, estimate_bytes, system_from_dict, uniform_partition
from stlverify.systems import abstraction
from stlverify.systems.abstraction import chunk_cells


def _plane(side: float, std: float, inputs: int = 10, cov=None):
    """A coupled 2-D affine system on [0, side]^2 with `inputs` inputs."""
    return system_from_dict({
        "states": ["x", "y"], "domain": [[0, side], [0, side]],
        "dynamics": {"A": [[0.9, 0.05], [0.0, 0.9]], "B": [[1, 0], [0, 1]]},
        "inputs": [[a / 10, b / 10] for a in range(-2, 3) for b in (-1, 1)][:inputs],
        "noise": {"cov": cov} if cov is not None else {"std": [std, std]}})


def _peak(function):
    tracemalloc.start()
    try:
        result = function()
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_million_cells_by_ten_inputs_fit_the_default_budget_with_sparse_rows():
    system = _plane(10.0, 0.004)
    partition = uniform_partition(system.domain, (1000, 1000))
    assert partition.n_cells * system.n_inputs == 10**7
    estimate = estimate_bytes(system, partition)
    assert estimate <= DEFAULT_MEMORY_BUDGET
    # joint rows would hold every target cell of the window box: they would not fit
    small = abstract(_plane(1.0, 0.004), uniform_partition([[0, 1], [0, 1]], (100, 100)))
    targets = np.prod(small.window_sizes)
    assert 10**7 * targets * 16 > DEFAULT_MEMORY_BUDGET
    # and abstract refuses it under a budget below the estimate, before building anything
    tracemalloc.start()
    try:
        with pytest.raises(SizeError, match=r"the abstraction of 1000000 cells x 10 inputs"):
            abstract(system, partition, memory_budget=estimate - 1)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20  # the edges and the widths, nothing of the size of a row


@pytest.mark.parametrize("case", ["coupled", "wide noise", "full covariance", "three axes"])
def test_the_estimate_bounds_what_the_build_allocates(case, monkeypatch):
    monkeypatch.setattr(abstraction, "CHUNK_BYTES", 16 * 2**20)  # several chunks, and quick
    if case == "coupled":
        system, cells = _plane(1.0, 0.004, inputs=4), (80, 90)
    elif case == "wide noise":
        system, cells = _plane(1.0, 0.05, inputs=4), (60, 90)
    elif case == "full covariance":
        system, cells = _plane(1.0, 0.0, inputs=3, cov=[[4e-4, 1e-4], [1e-4, 2e-4]]), (80, 70)
    else:
        system = system_from_dict({
            "states": ["x", "y", "z"], "domain": [[0, 1]] * 3,
            "dynamics": {"A": [[0.8, 0.1, 0.0], [0.0, 0.9, 0.1], [0.05, 0.0, 0.95]],
                         "B": [[1], [0], [0]]},
            "inputs": [[-0.1], [0.0], [0.1]], "noise": {"std": [0.01, 0.02, 0.015]}})
        cells = (30, 20, 25)
    partition = uniform_partition(system.domain, cells)
    assert partition.n_cells > chunk_cells(system, partition)  # several chunks
    model, peak = _peak(lambda: abstract(system, partition))
    estimate = estimate_bytes(system, partition)
    assert model.nbytes <= peak <= estimate, (model.nbytes, peak, estimate)
    assert estimate < 4 * peak  # an upper bound, not a wild one


def test_dask_gives_the_serial_result_bit_for_bit(monkeypatch):
    distributed = extra("distributed")
    monkeypatch.setattr(abstraction, "CHUNK_BYTES", 8 * 2**20)  # tasks arrive out of order
    system = _plane(1.0, 0.01, inputs=3)
    partition = uniform_partition(system.domain, (60, 70))
    assert partition.n_cells > chunk_cells(system, partition)
    serial = abstract(system, partition)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        remote = abstract(system, partition, executor="dask", scheduler=client)
    for name in ("starts", "lengths", "bounds", "offsets", "rest"):
        assert np.array_equal(getattr(serial, name), getattr(remote, name)), name
    assert serial.escape == remote.escape
