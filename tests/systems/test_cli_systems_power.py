"""``stlverify abstract`` and ``stlverify simulate`` give what the library gives for their flags.

Each flag is checked where it changes the answer: ``--intervals joint`` gives other bounds
than the default decoupled form, and those of ``certify_system(..., intervals="joint")``;
``--seed`` fixes the Monte Carlo (two seeds differ, one seed repeats and equals
``simulate(..., seed=)``); the controller file is the library's document.
"""

from __future__ import annotations

import json

import pytest

from stlverify.cli import main
from stlverify.stl.parse import parse
from stlverify.systems import abstract, certify_system, load_system, uniform_partition
from stlverify.systems.controller import controller_document, load_controller
from stlverify.systems.simulate import simulate

SYSTEM = {
    "states": ["x", "y"], "domain": [[0, 5], [0, 4]],
    "dynamics": {"A": [[1.0, 0.05], [0.0, 0.9]], "B": [[1, 0], [0, 1]]},
    "inputs": [[0, 0], [0.7, 0], [0, 0.6], [-0.7, 0]], "noise": {"std": [0.35, 0.3]},
}
SPEC = "(x < 4.8) U[0,3] (x > 3 & y > 1.5)"
INIT = [1.7, 1.2]


def run(argv, capsys):
    status = main(argv)
    out, err = capsys.readouterr()
    assert status == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def system_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("system") / "system.json"
    path.write_text(json.dumps(SYSTEM))
    return path


@pytest.mark.parametrize("intervals", ["decoupled", "joint"])
def test_abstract_gives_the_library_bounds_for_its_intervals(system_file, tmp_path, capsys,
                                                             intervals):
    out = run(["abstract", "--system", str(system_file), "--spec", SPEC, "--cells", "8,6",
               "--init", ",".join(map(str, INIT)), "--intervals", intervals,
               "--controller", str(tmp_path / "c.json"), "--json"], capsys)
    system = load_system(system_file)
    formula = parse(SPEC)
    model = abstract(system, uniform_partition(system.domain, (8, 6), formula, system.states))
    result = certify_system(model, formula, intervals=intervals)
    lower, upper, cell = result.at(INIT)
    assert (out["lower"], out["upper"], out["cell"]) == (lower, upper, cell)
    assert out["intervals"] == intervals and out["cells"] == model.partition.n_cells
    assert json.loads((tmp_path / "c.json").read_text()) == json.loads(json.dumps(
        controller_document(result)))
    # the two forms differ here (joint is never tighter), so the flag is seen
    other = certify_system(model, formula, intervals="joint" if intervals == "decoupled"
                           else "decoupled").at(INIT)
    decoupled, joint = ((lower, upper), other[:2]) if intervals == "decoupled" else \
        (other[:2], (lower, upper))
    assert joint[0] < decoupled[0] - 1e-6 and decoupled[0] <= decoupled[1] <= joint[1]


def test_simulate_follows_its_seed(system_file, tmp_path, capsys):
    controller = tmp_path / "c.json"
    run(["abstract", "--system", str(system_file), "--spec", SPEC, "--cells", "8,6",
         "--init", ",".join(map(str, INIT)), "--controller", str(controller), "--json"], capsys)

    def estimate(seed):
        out = run(["simulate", "--system", str(system_file), "--controller", str(controller),
                   "--spec", SPEC, "--init", ",".join(map(str, INIT)), "--runs", "3000",
                   "--seed", str(seed), "--json"], capsys)
        return out["successes"], out["interval"]

    library = simulate(load_system(system_file), load_controller(controller), SPEC, INIT,
                       runs=3000, seed=5)
    assert estimate(5) == estimate(5) == (library.successes, [library.low, library.high])
    assert len({estimate(seed)[0] for seed in (1, 2, 3)}) > 1
    assert 0 < library.successes < 3000
