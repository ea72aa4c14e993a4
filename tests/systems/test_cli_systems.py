"""``stlverify abstract`` and ``simulate`` end to end: the JSON contract, files, refinement.

Each number is checked against a second computation: the library called directly, the
Monte Carlo of the controller on the true system, the figure read back as a PNG.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from stlverify.cli import main
from stlverify.stl.parse import parse
from stlverify.systems import abstract, certify_system, load_system, uniform_partition

SYSTEM = {"states": ["x", "y"], "domain": [[0, 4], [0, 4]],
          "dynamics": {"A": [[0.95, 0.02], [0.0, 0.95]], "B": [[1, 0], [0, 1]]},
          "inputs": [[0, 0], [0.5, 0], [0, 0.5], [0.4, 0.4]], "noise": {"std": [0.2, 0.25]}}
SPEC = "F[0,6] (x > 3 & y > 3) & G[0,6] (x > 0.5)"


@pytest.fixture(scope="module")
def system_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli") / "system.json"
    path.write_text(json.dumps(SYSTEM))
    return path


def _run(argv, capsys):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert status == 0, err
    return out


def test_abstract_prints_the_contracted_keys_and_the_library_agrees(system_file, tmp_path,
                                                                     capsys):
    controller, figure = tmp_path / "c.json", tmp_path / "f.png"
    result = json.loads(_run(["abstract", "--system", system_file, "--spec", SPEC, "--cells",
                              "12,10", "--init", "2,2.2", "--controller", controller,
                              "--figure", figure, "--json"], capsys))
    for key in ("lower", "upper", "gap", "cells", "transitions", "seconds"):
        assert key in result
    system = load_system(system_file)
    model = abstract(system, uniform_partition(system.domain, (12, 10), parse(SPEC),
                                               system.states))
    lower, upper, _ = certify_system(model, SPEC).at([2.0, 2.2])
    assert (result["lower"], result["upper"]) == (lower, upper)
    assert result["gap"] == upper - lower and result["cells"] == model.partition.n_cells
    assert result["transitions"] == model.n_transitions
    assert 0.05 < lower < upper < 1  # a case the bounds must work for
    assert json.loads(controller.read_text())["format"] == "stlverify-controller/1"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the text report says the same
    text = _run(["abstract", "--system", system_file, "--spec", SPEC, "--cells", "12,10",
                 "--init", "2,2.2"], capsys)
    assert f"Pr in [{lower:.6g}, {upper:.6g}]" in text

    # simulate: the controller on the true system lands inside the bounds
    sim = json.loads(_run(["simulate", "--system", system_file, "--controller", controller,
                           "--spec", SPEC, "--init", "2,2.2", "--runs", "20000", "--seed", "3",
                           "--json"], capsys))
    sigma = np.sqrt(sim["estimate"] * (1 - sim["estimate"]) / sim["runs"])
    assert lower - 4 * sigma <= sim["estimate"] <= upper + 4 * sigma
    low, high = sim["interval"]
    assert low <= sim["estimate"] <= high and sim["confidence"] == 0.999


def test_refinement_narrows_the_gap_within_the_cell_budget(system_file, capsys):
    coarse = json.loads(_run(["abstract", "--system", system_file, "--spec", SPEC, "--cells",
                              "6,6", "--init", "2,2.2", "--json"], capsys))
    refined = json.loads(_run(["abstract", "--system", system_file, "--spec", SPEC, "--cells",
                               "6,6", "--init", "2,2.2", "--refine-to", "0.01",
                               "--max-cells", "400", "--json"], capsys))
    assert refined["refinement_rounds"] > 0
    assert refined["cells"] <= 400
    assert refined["gap"] < coarse["gap"]


def test_the_dask_executor_prints_what_serial_prints(system_file, capsys):
    pytest.importorskip("distributed")
    argv = ["abstract", "--system", system_file, "--spec", SPEC, "--cells", "10,10", "--init",
            "2,2.2", "--json"]
    serial = json.loads(_run(argv, capsys))
    remote = json.loads(_run([*argv, "--executor", "dask"], capsys))
    for key in ("lower", "upper", "cells", "transitions"):
        assert serial[key] == remote[key]
