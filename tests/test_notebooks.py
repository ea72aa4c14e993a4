"""The notebooks in ``notebooks/`` run from top to bottom, check their numbers, and are stripped.

Each notebook checks what it prints in its own ``# Check`` cells, against a second computation
(the linear program beside backward induction, numbers worked by hand, roll-outs judged by STL
semantics); a failing ``assert`` there fails the test. The test also reads the printed Pmax
table of case study 2 and compares it with a dense induction of tests/conftest.py.

Executing needs the ``notebooks`` extra (nbclient, nbformat, ipykernel); without it those tests
are skipped. The check that the files on disk carry no outputs needs nothing but ``json``.
"""

import json
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import Spec, dense_numbers, extra

from stlverify.mdp.gridworld import GridWorld

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
EXPECTED = {"case_study_1.ipynb", "case_study_2.ipynb", "certify.ipynb", "continuous.ipynb",
            "general_stl.ipynb", "learning.ipynb", "properties.ipynb", "theorem.ipynb"}
# A hang guard per cell, not a speed requirement: only so that CI cannot block.
CELL_HANG_GUARD = 900
PATROL = "G[0,12] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"


def _ids(path):
    return path.name


def test_the_notebooks_are_there():
    assert EXPECTED <= {path.name for path in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids)
def test_outputs_are_stripped_on_disk(path):
    notebook = json.loads(path.read_text(encoding="utf-8"))
    assert notebook["nbformat"] == 4
    dirty = []
    for number, cell in enumerate(notebook["cells"]):
        if cell["cell_type"] != "code":
            continue
        if cell.get("outputs"):
            dirty.append(f"cell {number}: {len(cell['outputs'])} outputs")
        if cell.get("execution_count") is not None:
            dirty.append(f"cell {number}: execution_count {cell['execution_count']}")
        if set(cell.get("metadata", {})) & {"execution", "collapsed", "scrolled"}:
            dirty.append(f"cell {number}: metadata {sorted(cell['metadata'])}")
    assert not dirty, f"{path.name} is not stripped (clear all outputs before saving): {dirty}"
    assert "widgets" not in notebook.get("metadata", {}), f"{path.name} stores widget state"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids)
def test_notebooks_check_their_numbers(path):
    notebook = json.loads(path.read_text(encoding="utf-8"))
    checks = ["".join(cell["source"]) for cell in notebook["cells"]
              if cell["cell_type"] == "code" and "".join(cell["source"]).startswith("# Check")]
    assert len(checks) >= 3, f"{path.name}: {len(checks)} check cells"
    assert all("assert " in check for check in checks)


@pytest.fixture(scope="module")
def executed():
    """Every notebook, executed once: name -> the executed notebook."""
    nbformat = extra("nbformat")
    nbclient = extra("nbclient")
    extra("ipykernel")
    done = {}
    for path in NOTEBOOKS:
        notebook = nbformat.read(path, as_version=4)
        nbformat.validate(notebook)
        client = nbclient.NotebookClient(
            notebook,
            timeout=CELL_HANG_GUARD,
            kernel_name="python3",
            resources={"metadata": {"path": str(NOTEBOOK_DIR)}},
        )
        try:
            client.execute()
        except nbclient.exceptions.CellExecutionError as error:
            done[path.name] = error  # reported by the test of that notebook
        else:
            done[path.name] = notebook
    return done


@pytest.mark.parametrize("path", NOTEBOOKS, ids=_ids)
def test_notebook_runs_without_errors(path, executed):
    notebook = executed[path.name]
    if isinstance(notebook, Exception):  # the first failing cell, with its traceback
        pytest.fail(f"{path.name}: {notebook}")
    outputs = [output for cell in notebook.cells if cell.cell_type == "code"
               for output in cell.outputs]
    errors = [f"{output.ename}: {output.evalue}" for output in outputs
              if output.output_type == "error"]
    assert not errors, errors
    stderr = [output.text for output in outputs
              if output.output_type == "stream" and output.name == "stderr"]
    assert not stderr, f"{path.name} wrote to stderr: {stderr}"
    figures = [output for output in outputs if "image/png" in output.get("data", {})]
    assert figures, f"{path.name} displayed no figure"


def printed(notebook):
    return "".join(output.text for cell in notebook.cells if cell.cell_type == "code"
                   for output in cell.outputs
                   if output.output_type == "stream" and output.name == "stdout")


def test_case_study_2_table_against_a_dense_induction(executed):
    notebook = executed["case_study_2.ipynb"]
    if isinstance(notebook, Exception):
        pytest.fail(str(notebook))
    rows = re.findall(r"^ (\d)   (\d\.\d{6})  (\d\.\d{4})\s+([\d,]+)\s+([\d,]+)$",
                      printed(notebook), flags=re.MULTILINE)
    assert [int(h) for h, *_ in rows] == [2, 4, 5]
    world = GridWorld(6, 6)
    valuations = {name: np.asarray(column, float) for name, column in world.valuations.items()}
    start = 1 * 6 + 1  # the cell of (1.5, 1.5)
    paper = {2: 0.6794, 4: 0.8237, 5: 0.8432}  # the paper's §5
    for h, pmax, reported, fmdp_states, histories in rows:
        h = int(h)
        spec = Spec(PATROL.format(h=h))
        pr1 = dense_numbers(world.to_dense(), spec.truth(valuations), spec, start)[0]
        assert float(pmax) == pytest.approx(pr1, abs=5e-7)
        assert float(reported) == paper[h]
        assert int(fmdp_states.replace(",", "")) == 36 * (h + 1) ** 2
        # walks of h + 1 cells, each step to one of the (up to) 8 neighbours or staying
        ends = np.ones(36, dtype=np.int64)
        cells = [(s % 6, s // 6) for s in range(36)]
        for _ in range(h):
            ends = np.array([sum(ends[u] for u in range(36)
                                 if max(abs(cells[u][0] - cells[v][0]),
                                        abs(cells[u][1] - cells[v][1])) <= 1)
                             for v in range(36)])
        assert int(histories.replace(",", "")) == int(ends.sum())
