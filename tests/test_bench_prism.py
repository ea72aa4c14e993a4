"""The rows of benchmarks/bench_prism.py pose one question to both tools.

Every check sets two independent computations against each other: Storm's builder and
step-bounded check of the row's property on the PRISM program, and stlverify's engine on the
row's STL formula over the model Storm builds. Here on the models' small constants, with
horizons from the benchmark's and around them; the benchmark itself compares the large ones.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
from conftest import extra

stormpy = extra("stormpy")

from stlverify import Problem  # noqa: E402
from stlverify.mdp.prism import load_prism  # noqa: E402

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_prism.py"
_spec = importlib.util.spec_from_file_location("bench_prism", _PATH)
bench = importlib.util.module_from_spec(_spec)
sys.modules["bench_prism"] = bench  # dataclasses look their module up while the class is made
_spec.loader.exec_module(bench)

#: Small constants of each model, and the labels its properties read.
SMALL = {
    "grid.prism": ("N=15", "goal", "hazard", False),
    "csma.prism": ("D=1,W=2", "delivered", "backoff", False),
    "brp.prism": ("N=6,MAX=2", "failed", "retrying", True),
    "gather.prism": ("N=6,B=1", "success", None, False),
}


def cases():
    for model, (constants, goal, avoid, dtmc) in SMALL.items():
        for k in (0, 3, 9, 25, 60):
            yield model, constants, bench._reach(goal, k, dtmc)
            if avoid is None:  # the gathering rows' until reads a variable, as the bench's
                yield model, constants, (f"x < 4.5 U[0,{k}] success > 0.5",
                                         f'Pmax=? [x<=4 U<={k} "success"]')
            else:
                yield model, constants, bench._until(avoid, goal, k, dtmc)


CASES = list(cases())


@pytest.fixture(scope="module")
def values():
    found = {}
    for model, constants, (spec, prop) in CASES:
        storm = bench.storm_check(str(bench.MODELS / model), constants, prop)["value"]
        mdp = load_prism(bench.MODELS / model, constants)
        ours = Problem(mdp, spec, mdp.initial).max_probability().probability
        found[(model, prop)] = (storm, ours)
    return found


def test_each_property_and_its_formula_agree(values):
    for (model, prop), (storm, ours) in values.items():
        assert ours == pytest.approx(storm, abs=1e-9), (model, prop)


def test_the_comparisons_are_not_trivial(values):
    inside = [key for key, (storm, _) in values.items() if 1e-9 < storm < 1 - 1e-9]
    assert len(inside) >= len(values) // 3, inside
    for model in SMALL:  # every model, not one of them only
        assert any(key[0] == model for key in inside), model


def test_a_shifted_horizon_disagrees():
    """The comparison can fail: a property one step longer differs somewhere."""
    differs = 0
    for model, (constants, goal, _, dtmc) in SMALL.items():
        spec, _ = bench._reach(goal, 25, dtmc)
        _, longer = bench._reach(goal, 26, dtmc)
        storm = bench.storm_check(str(bench.MODELS / model), constants, longer)["value"]
        mdp = load_prism(bench.MODELS / model, constants)
        differs += abs(Problem(mdp, spec, mdp.initial).max_probability().probability
                       - storm) > 1e-9
    assert differs >= 3


def test_the_rows_scale_from_hundreds_to_over_100_000_states():
    sizes = {}
    for row in bench.ROWS:
        if row.model == "grid.prism":  # N x N cells, all reachable from the corner
            sizes[row.name] = int(row.constants.removeprefix("N=")) ** 2
    assert min(sizes.values()) < 1000 and max(sizes.values()) >= 100_000
    assert {row.model for row in bench.ROWS} == set(SMALL)
    # every row of a doubling group doubles its predecessor's horizon
    groups = {}
    for row in bench.ROWS:
        if row.group:
            groups.setdefault(row.group, []).append(row)
    assert len(groups) >= 3
    for members in groups.values():
        horizons = [int(row.name.rsplit("U", 1)[1]) for row in members]
        assert all(b == 2 * a for a, b in zip(horizons, horizons[1:])), horizons
    # formulas Storm cannot state are there, stlverify's alone
    assert sum(row.storm is None for row in bench.ROWS) >= 3
    assert set(bench.QUICK) <= {row.name for row in bench.ROWS}
    assert bench.STARTUP in {row.name for row in bench.ROWS}


def test_a_formula_storm_cannot_state_is_checked_on_the_exported_product(tmp_path):
    row = next(row for row in bench.ROWS if row.name == "gather-8-3-G100")
    small = bench.Row("small-G", row.model, "N=5,B=1",
                      "F[0,20] success > 0.5 & G[0,20] (carrying > 0.5 -> F[0,7] home > 0.5)",
                      None)
    second = bench.export_check(small, tmp_path)
    mdp = load_prism(small.path, small.constants)
    ours = Problem(mdp, small.spec, mdp.initial).max_probability().probability
    assert second is not None and 1e-6 < second < 1 - 1e-6
    assert ours == pytest.approx(second, abs=1e-9)
