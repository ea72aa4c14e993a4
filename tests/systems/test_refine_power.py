"""The refinement splits the slabs that carry most of the gap, as docs/continuous.md says.

`slabs_to_split` is checked against a brute-force reading of the rule: score every slab of
every axis by the sum of the gap over its cells; per axis the best max(1, ⌊slabs/4⌋) slabs
with a positive score are candidates; the candidates, best first, are halved while the
partition stays within the cell budget. Gaps are drawn with distinct scores (no ties).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from stlverify.stl.parse import parse
from stlverify.systems import abstract, certify_system, system_from_dict, uniform_partition
from stlverify.systems.partition import Partition
from stlverify.systems.refine import refine, slabs_to_split


def reference_split(shape, gap, max_cells):
    """The rule, with explicit loops over slabs and cells."""
    scores = [[0.0] * k for k in shape]
    for index in itertools.product(*[range(k) for k in shape]):
        for axis, slab in enumerate(index):
            scores[axis][slab] += gap[index]
    candidates = []
    for axis, k in enumerate(shape):
        best = sorted(range(k), key=lambda s: -scores[axis][s])[: max(1, k // 4)]
        candidates += [(scores[axis][s], axis, s) for s in best if scores[axis][s] > 0]
    chosen = [[] for _ in shape]
    counts = list(shape)
    for _, axis, slab in sorted(candidates, reverse=True):
        if np.prod(counts) / counts[axis] * (counts[axis] + 1) <= max_cells:
            counts[axis] += 1
            chosen[axis].append(slab)
    return [sorted(c) for c in chosen]


@pytest.mark.parametrize("seed", range(12))
def test_the_slabs_split_are_those_of_the_rule(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(int(k) for k in rng.integers(2, 13, rng.integers(1, 4)))
    edges = tuple(np.linspace(0.0, 1.0, k + 1) for k in shape)
    partition = Partition(edges)
    # a gap concentrated on a few cells, zero elsewhere, as a certificate's is
    gap = np.where(rng.random(shape) < 0.4, rng.random(shape), 0.0)
    cells = int(np.prod(shape))
    for max_cells in (cells, cells + 3, int(cells * 1.3), cells * 10):
        got = [sorted(c) for c in slabs_to_split(partition, gap.ravel(), max_cells)]
        assert got == reference_split(shape, gap, max_cells), (shape, max_cells)
    assert sum(map(len, reference_split(shape, gap, cells * 10))) > 0


def test_the_refinement_keeps_the_edges_the_budget_and_reports_its_last_certificate():
    """Edges only ever added (thresholds stay edges), the cell budget kept, each round's cells
    and bounds at x0 as a fresh abstraction of that round's partition gives them."""
    system = system_from_dict({"states": ["x", "y"], "domain": [[0, 10], [0, 4]],
                               "dynamics": {"A": [[1.0, 0.0], [0.0, 1.0]],
                                            "B": [[1.0, 0.0], [0.0, 1.0]]},
                               "inputs": [[0, 0], [1, 0], [0, 1]],
                               "noise": {"std": [0.5, 0.3]}})
    spec = parse("F[0,3] (x > 6.5 & y > 1.5)")
    start = uniform_partition(system.domain, (5, 3), spec, system.states)
    refined = refine(system, spec, start, [4.2, 1.0], gap=0.0, max_cells=60, max_rounds=4)
    edges = refined.model.partition.edges
    for old, new in zip(start.edges, edges, strict=True):
        assert np.isin(old, new).all()
    assert 6.5 in edges[0] and 1.5 in edges[1]
    assert refined.rounds == len(refined.history) - 1 >= 2
    cells = [c for c, _, _ in refined.history]
    assert cells[0] == start.n_cells and all(b > a for a, b in zip(cells, cells[1:]))
    assert cells[-1] == refined.model.partition.n_cells <= 60
    again = certify_system(abstract(system, refined.model.partition), spec).at([4.2, 1.0])
    assert (refined.lower, refined.upper) == again[:2] == refined.history[-1][1:]
    assert refined.gap == refined.upper - refined.lower > 0
