"""The PRISM program of benchmarks/bench_storm.py: Storm, reading it, agrees with stlverify.

Every check here sets two independent computations against each other: Storm's sparse builder
and step-bounded MDP check on the generated PRISM program, and stlverify's ``GridWorld`` and
``max_satisfaction`` on the STL formula.
"""

from __future__ import annotations

import importlib.util
import json
import random
import sys
from pathlib import Path

import pytest
from conftest import extra

from stlverify.mdp.gridworld import ACTIONS, GridWorld
from stlverify.solve import max_satisfaction

stormpy = extra("stormpy")

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_storm.py"
_spec = importlib.util.spec_from_file_location("bench_storm", _PATH)
bench = importlib.util.module_from_spec(_spec)
sys.modules["bench_storm"] = bench  # dataclasses look their module up while the class is made
_spec.loader.exec_module(bench)


def random_box(rng: random.Random, nx: int, ny: int):
    """A box of up to 3 × 3 cells anywhere in the grid, often on its boundary."""
    col0, row0 = rng.randrange(nx), rng.randrange(ny)
    col1 = rng.randint(col0, min(nx - 1, col0 + 2))
    row1 = rng.randint(row0, min(ny - 1, row0 + 2))
    return bench.Box(col0, col1, row0, row1)


def random_instances(count: int, seed: int) -> list:
    """Small instances with the boxes and the start anywhere."""
    rng = random.Random(seed)
    instances = []
    for n in range(count):
        nx, ny = rng.randint(2, 8), rng.randint(2, 8)
        h, T = rng.randint(1, 4), rng.randint(0, 6)
        a, b = random_box(rng, nx, ny), random_box(rng, nx, ny)
        start = (rng.randrange(nx), rng.randrange(ny))
        instances.append(bench.Instance(f"random-{n}", nx, ny, h, T, a, b, start))
    return instances


def storm_pmax(instance, tmp_path: Path, prop: str | None = None) -> float:
    """1 − Storm's value of the violation property on the generated program."""
    path = tmp_path / f"{instance.name}.prism"
    path.write_text(bench.prism_program(instance))
    return 1 - bench.storm_check(path, prop or instance.violation)["value"]


def stlverify_pmax(instance) -> float:
    world = GridWorld(instance.nx, instance.ny)
    return max_satisfaction(world, instance.spec, world.state_of(*instance.start)).probability


INSTANCES = random_instances(40, seed=12) + [
    bench.corner("corner", 12, 9, 3, 4),
    bench.centred("centred-in-A", 10, 4, 5, start_in_a=True),
]


@pytest.fixture(scope="module")
def values(tmp_path_factory) -> dict[str, tuple[float, float]]:
    folder = tmp_path_factory.mktemp("prism")
    return {i.name: (storm_pmax(i, folder), stlverify_pmax(i)) for i in INSTANCES}


def test_storm_agrees_with_stlverify(values):
    for name, (storm, ours) in values.items():
        assert storm == pytest.approx(ours, abs=1e-9), name


def test_the_instances_are_not_trivial(values):
    strictly_between = [name for name, (storm, _) in values.items() if 1e-6 < storm < 1 - 1e-6]
    assert len(strictly_between) >= len(values) // 4


@pytest.mark.parametrize(
    "window",
    [
        lambda i: (i.h - 1, i.T + i.h),
        lambda i: (i.h + 1, i.T + i.h),
        lambda i: (i.h, i.T + i.h - 1),
        lambda i: (i.h, i.T + i.h + 1),
        lambda i: (0, i.T),
    ],
)
def test_a_shifted_window_disagrees(window, tmp_path):
    """The comparison can fail: Storm judging any other steps than [h, T + h] differs somewhere."""
    differs = 0
    for instance in INSTANCES[:20]:
        first, last = window(instance)
        prop = f'Pmin=? [F[{max(first, 0)},{last}] !"sat"]'
        differs += abs(storm_pmax(instance, tmp_path, prop) - stlverify_pmax(instance)) > 1e-6
    assert differs > 0


@pytest.mark.parametrize("nx, ny", [(2, 2), (2, 5), (5, 2), (4, 3)])
def test_the_grid_dynamics_are_the_paper_grid_world(nx, ny, tmp_path):
    """Storm's transitions, read back by cell, are GridWorld's, boundary and corners included."""
    corner_a, corner_b = bench.Box(0, 0, 0, 0), bench.Box(nx - 1, nx - 1, ny - 1, ny - 1)
    instance = bench.Instance("dynamics", nx, ny, 2, 1, corner_a, corner_b, (0, 0))
    path = tmp_path / "dynamics.prism"
    path.write_text(bench.prism_program(instance))
    options = stormpy.BuilderOptions()
    options.set_build_state_valuations()
    options.set_build_choice_labels()
    model = stormpy.build_model(stormpy.parse_prism_program(str(path)), options=options)
    cell = [json.loads(str(model.state_valuations.to_json(s))) for s in range(model.nr_states)]
    world = GridWorld(nx, ny)
    matrix = model.transition_matrix
    checked = 0
    for state in range(model.nr_states):
        here = world.state_of(cell[state]["x"], cell[state]["y"])
        start, end = matrix.get_row_group_start(state), matrix.get_row_group_end(state)
        assert end - start == len(ACTIONS)
        for row in range(start, end):
            (action,) = model.choice_labeling.get_labels_of_choice(row)
            storm = {}
            for entry in matrix.get_row(row):
                target = cell[entry.column]
                there = world.state_of(target["x"], target["y"])
                storm[there] = storm.get(there, 0.0) + entry.value
            next_states, probabilities = world.distribution(here, action)
            expected = {int(s): float(p) for s, p in zip(next_states, probabilities) if p > 0}
            assert storm.keys() == expected.keys(), (cell[state], action)
            for s, p in expected.items():
                assert storm[s] == pytest.approx(p, abs=1e-12)
            checked += 1
    assert checked >= nx * ny * len(ACTIONS)


def test_grids_storm_misreads_are_refused():
    with pytest.raises(ValueError, match="at least 2x2"):
        bench.Instance("thin", 1, 4, 2, 1, bench.Box(0, 0, 0, 0), bench.Box(0, 0, 2, 2), (0, 1))
