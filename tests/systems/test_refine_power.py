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
from stlverify.systems.refine import gap_contributions, refine, slabs_to_split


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


def reference_contributions(result, x0):
    """gap_contributions with explicit loops over time, monitor states, cells and targets."""
    model, monitor = result.model, result.monitor
    shape, n = model.partition.shape, model.partition.n_axes
    U = model.system.n_inputs
    start = int(model.partition.cell_of(np.asarray([x0], float))[0])
    score = np.zeros(model.partition.n_cells)
    for table in (result.table, result.upper_table):
        mass = {(monitor.initial, start): 1.0}
        for t in range(monitor.horizon):
            following = {}
            for (m, c), p in mass.items():
                after = int(monitor.next_state[m, result.letters[c]])
                if monitor.verdict[after] != 0 or p == 0:  # 0: open
                    continue
                u = int(table[t][int(np.searchsorted(monitor.layers[t], m)), c])
                row = c * U + u
                axes, width = [], model.escape
                for axis in range(n):
                    lo, hi = model.axis_bounds(axis, row)
                    rest = model.rest[axis, row]
                    width += float((hi - lo).sum() + rest[1] - rest[0])
                    middle = (lo + hi) / 2
                    axes.append(middle / (middle.sum() + (rest[0] + rest[1]) / 2))
                score[c] += p * width
                for target in itertools.product(*[range(k) for k in shape]):
                    q = p * np.prod([axes[i][target[i]] for i in range(n)])
                    cell = int(np.ravel_multi_index(target, shape))
                    following[after, cell] = following.get((after, cell), 0.0) + q
            mass = following
    return score


@pytest.mark.parametrize("spec, x0", [("F[0,3] (x > 6.5 & y > 1.5)", [4.2, 1.0]),
                                      ("(x > 1) U[0,3] (x > 6.5 | y > 3)", [3.1, 0.7])])
def test_the_contributions_are_those_of_the_rule(spec, x0):
    """Each cell's occupation under both controllers times its row's interval width, against
    explicit loops (a 2-D system, so the product over axes and several monitor states)."""
    system = system_from_dict({"states": ["x", "y"], "domain": [[0, 10], [0, 4]],
                               "dynamics": {"A": [[1.0, 0.05], [0.0, 0.9]],
                                            "B": [[1.0, 0.0], [0.0, 1.0]]},
                               "inputs": [[0, 0], [1, 0], [0, 1], [-1, 0]],
                               "noise": {"std": [0.5, 0.3]}})
    formula = parse(spec)
    model = abstract(system, uniform_partition(system.domain, (9, 5), formula, system.states))
    result = certify_system(model, formula, upper_policy=True)
    got = gap_contributions(result, x0)
    expected = reference_contributions(result, x0)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-15)
    assert (expected > 0).sum() >= 10
    # the lower bound's table alone: the same rule, fewer paths
    lower_only = gap_contributions(certify_system(model, formula), x0)
    assert (lower_only <= got + 1e-12).all() and lower_only.sum() < got.sum()


ONE_D = {"states": ["x"], "domain": [[0, 10]], "dynamics": {"A": [[1.0]], "B": [[1.0]]},
         "inputs": [[-1], [0], [1]]}


@pytest.mark.parametrize("std, spec, x0, cells", [
    (0.5, "F[0,4] (x > 7)", 4.2, 300),  # the reviewer's case: 10 -> 300 cells left 0.663
    (0.5, "F[0,4] (x > 7)", 4.2, 60),
    (0.4, "(x > 0.5) U[0,5] (x > 8)", 3.3, 150),
    (0.3, "F[0,5] (x > 2 & x < 3) & G[0,5] (x < 9)", 6.1, 200),
])
def test_refining_to_n_cells_is_no_worse_than_n_uniform_cells(std, spec, x0, cells):
    """The gap at x0 after refining 10 cells up to N is at most that of a uniform partition
    with as many cells, computed by abstracting and certifying that uniform partition."""
    system = system_from_dict({**ONE_D, "noise": {"std": [std]}})
    formula = parse(spec)
    start = uniform_partition(system.domain, 10, formula, system.states)
    refined = refine(system, formula, start, [x0], gap=0.0, max_cells=cells)
    n = refined.model.partition.n_cells
    assert cells * 0.9 <= n <= cells
    uniform = uniform_partition(system.domain, n, formula, system.states)
    lower, upper, _ = certify_system(abstract(system, uniform), formula).at([x0])
    assert 0.02 < upper - lower < 0.5  # a case where the cells matter
    assert refined.lower <= upper and lower <= refined.upper  # both bracket the true value
    assert refined.gap <= upper - lower, (refined.history[-1], (n, lower, upper))
