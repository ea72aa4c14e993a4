"""Which cell a point is in: the partition and the controller file against a brute-force reading.

A cell is ``[e_k, e_{k+1})`` per axis, closed at the domain's upper end, numbered in C order
(docs/continuous.md, the controller file). The points are drawn on the edges as often as
inside the slabs, and the domain's corners are always among them: that is where an
off-by-one in a ``searchsorted`` shows.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from stlverify.stl.parse import parse
from stlverify.systems import abstract, certify_system, system_from_dict, uniform_partition
from stlverify.systems.controller import (Controller, controller_document, load_controller,
                                          write_controller)
from stlverify.systems.partition import Partition


def reference_cell(edges, point):
    """The cell of `point` by the definition, one comparison at a time; -1 outside."""
    cell = 0
    for e, x in zip(edges, point, strict=True):
        slabs = len(e) - 1
        if not e[0] <= x <= e[-1]:
            return -1
        k = slabs - 1 if x == e[-1] else next(j for j in range(slabs) if e[j] <= x < e[j + 1])
        cell = cell * slabs + k
    return cell


def points_on_and_between_edges(edges, rng, count):
    """Random points: each coordinate an edge, a point inside a slab, or outside the domain."""
    columns = []
    for e in edges:
        inside = rng.uniform(e[0], e[-1], count)
        on_edge = rng.choice(e, count)
        outside = np.where(rng.random(count) < 0.5, e[0] - 1.0, e[-1] + 0.5)
        kind = rng.choice(3, count, p=[0.45, 0.45, 0.1])
        columns.append(np.choose(kind, [inside, on_edge, outside]))
    corners = np.array(np.meshgrid(*[[e[0], e[-1]] for e in edges], indexing="ij"))
    corners = corners.reshape(len(edges), -1).T
    return np.vstack([np.stack(columns, axis=1), corners])


@pytest.mark.parametrize("seed", range(4))
def test_the_partition_puts_each_point_in_the_cell_of_the_definition(seed):
    rng = np.random.default_rng(seed)
    n = 1 + seed % 3
    edges = tuple(np.unique(np.round(rng.uniform(-3, 3, rng.integers(3, 9)), 1)) for _ in range(n))
    partition = Partition(edges)
    points = points_on_and_between_edges(edges, rng, 300)
    expected = [reference_cell(edges, p) for p in points]
    assert partition.cell_of(points).tolist() == expected
    # the upper corner is in the last cell, the lower one in the first
    assert partition.cell_of(np.array([[e[-1] for e in edges]]))[0] == partition.n_cells - 1
    assert partition.cell_of(np.array([[e[0] for e in edges]]))[0] == 0
    assert 0.2 < np.mean(np.array(expected) >= 0) < 1  # both inside and outside points


@pytest.fixture(scope="module")
def certificate():
    system = system_from_dict({
        "states": ["x", "y"], "domain": [[0, 6], [0, 4]],
        "dynamics": {"A": [[1, 0], [0, 1]], "B": [[1, 0], [0, 1]]},
        "inputs": [[0, 0], [1, 0], [0, 1], [-1, 0]], "noise": {"std": [0.4, 0.3]}})
    spec = parse("(x < 5.5) U[0,3] (x > 3 & y > 2)")
    model = abstract(system, uniform_partition(system.domain, (9, 7), spec, system.states))
    return certify_system(model, spec)


def test_the_controller_file_reads_cells_as_the_partition_defines_them(certificate, tmp_path):
    edges = certificate.model.partition.edges
    path = tmp_path / "controller.json"
    write_controller(certificate, path)
    controller = load_controller(path)
    assert [e.tolist() for e in controller.edges] == [e.tolist() for e in edges]
    points = points_on_and_between_edges(edges, np.random.default_rng(7), 400)
    assert controller.cells(points).tolist() == [reference_cell(edges, p) for p in points]


def test_the_controller_chooses_what_the_certificate_chose_in_every_cell(certificate):
    """Inputs at every (t, open monitor state, cell), read at the cells' corners and inside."""
    controller = Controller.from_document(json.loads(json.dumps(controller_document(
        certificate))))
    partition = certificate.model.partition
    monitor = certificate.monitor
    lo, hi = partition.corners(np.arange(partition.n_cells))
    rng = np.random.default_rng(3)
    inside = lo + rng.uniform(0.05, 0.95, lo.shape) * (hi - lo)
    checked = distinct = 0
    for t in range(certificate.horizon):
        for position, m in enumerate(monitor.layers[t].tolist()):
            chosen = certificate.table[t][position]
            if not (chosen >= 0).any():
                continue
            for points in (lo, inside):  # a lower corner belongs to its own cell
                got = controller.choose(t, np.full(len(points), m), points)
                cells = np.flatnonzero(chosen >= 0)
                assert got[cells].tolist() == chosen[cells].tolist()
                checked += len(cells)
            distinct += len(np.unique(chosen[chosen >= 0])) > 1
    assert checked > 200 and distinct >= 2  # the table uses more than one input
