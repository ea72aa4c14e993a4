"""Counterexample files: written atomically, read back, and replayed by ``stlverify bound``.

The instance is the hand-worked one of docs/theorem.md (``G[0,2] ϕ`` from a ϕ-state: a 1/2
gamble twice, Pr1 = 1/4, against a sure detour that Problem 3 prefers, Pr 0), so the numbers
the replay prints are checked against values worked out by hand, not only against the file.
"""

import json
import math
import os
import shlex
import subprocess
import sys

import numpy as np
import pytest

from stlverify.cli import main
from stlverify.errors import ModelError, OutputError, ParseError, StlVerifyError
from stlverify.mdp.io import load_model
from stlverify.mdp.model import MDP
from stlverify.theorem import Counterexample, check_bound, load_counterexample

SPEC = "G[0,2] G[0,0] (x > 0.5)"


def risky_or_detour():
    P = np.zeros((2, 3, 3))
    P[0, 0, 0] = P[0, 0, 1] = 0.5      # risky: stay good, or fall into the trap s1
    P[1, 0, 2] = 1.0                   # detour: through the bad state s2 ...
    P[:, 1, 1] = 1.0                   # the trap
    P[0, 2, 0] = 1.0                   # ... and back
    P[1, 2, 2] = 1.0
    return MDP.from_dense(P, {"x": [1, 0, 0]}, initial=0)


@pytest.fixture
def case():
    mdp = risky_or_detour()
    return Counterexample(mdp, SPEC, 10.0, 0, check_bound(mdp, SPEC, 10.0), draws=(4, 10))


@pytest.fixture
def folder(case, tmp_path):
    return case.write(tmp_path / "case")


def run(capsys, *arguments):
    status = main(list(arguments))
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_replay_prints_the_report_of_the_stored_command(folder, capsys):
    stored = json.loads((folder / "case.json").read_text())
    words = shlex.split(stored["command"])
    assert words[0] == "stlverify"
    for json_flag in ([], ["--json"]):
        arguments = [w for w in words[1:] if w != "--json"] + json_flag
        status, expected, _ = run(capsys, *arguments)
        assert status == 0
        for target in (folder, folder / "case.json"):
            replayed = run(capsys, "bound", "--counterexample", str(target), *json_flag)
            assert replayed == (0, expected, "")


def test_replayed_numbers_are_the_hand_worked_ones(folder, capsys):
    status, out, _ = run(capsys, "bound", "--counterexample", str(folder), "--json")
    assert status == 0
    printed = json.loads(out)
    # Pr1 = 1/4 (risky twice); every Problem-3-optimal policy detours (2 windows of 3): Pr 0
    assert (printed["pr_optimal"], printed["pr_lse_min"], printed["pr_lse_max"]) == (0.25, 0, 0)
    assert printed["gap"] == pytest.approx(math.log(3) / 10, rel=1e-15)
    assert printed["expected_count"] == 2.0 and printed["holds"] is False
    assert printed["spec"] == SPEC and printed["initial"] == 0 and printed["beta"] == 10.0
    stored = json.loads((folder / "case.json").read_text())["expected"]
    assert {key: printed[key] for key in stored} == stored


def test_replay_as_a_command(folder):
    result = subprocess.run(
        [sys.executable, "-m", "stlverify.cli", "bound", "--counterexample", str(folder)],
        capture_output=True, text=True, check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "FAILS" in result.stdout and "Pr(pi1*) = 0.250000000" in result.stdout


@pytest.mark.parametrize(
    "extra", [["--spec", SPEC], ["--beta", "10"], ["--init", "0"], ["--grid", "3x3"]]
)
def test_replay_refuses_what_the_file_gives(folder, capsys, extra):
    status, out, err = run(capsys, "bound", "--counterexample", str(folder), *extra)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and f"got {extra[0]}" in err


def test_bound_without_a_counterexample_still_needs_its_arguments(capsys):
    status, _, err = run(capsys, "bound", "--spec", SPEC, "--beta", "1")
    assert status == 2 and "one of the arguments --grid --model --prism --jani is required" in err


# ---------------------------------------------------------------------------------------------
# the files


def test_written_files_read_back(case, folder):
    assert sorted(os.listdir(folder)) == ["case.json", "model.json"]  # no temporary left
    assert load_model(folder / "model.json") == case.mdp.with_initial(0)
    again = load_counterexample(folder)
    assert again.mdp == case.mdp and again.spec == case.spec and again.beta == case.beta
    assert again.initial == case.initial and again.draws == (4, 10)
    assert again.check == case.check == again.recheck()
    assert again.loss == case.loss == 0.25


def test_rewriting_replaces_the_files(case, folder):
    other = Counterexample(case.mdp, "G[0,1] G[0,0] (x > 0.5)", 10.0, 0,
                           check_bound(case.mdp, "G[0,1] G[0,0] (x > 0.5)", 10.0))
    other.write(folder)
    assert sorted(os.listdir(folder)) == ["case.json", "model.json"]
    assert load_counterexample(folder).spec == "G[0,1] G[0,0] (x > 0.5)"


def test_a_folder_in_place_of_case_json_is_refused(case, tmp_path):
    (tmp_path / "case" / "case.json").mkdir(parents=True)
    with pytest.raises(OutputError, match="case.json"):
        case.write(tmp_path / "case")


def edit(folder, change):
    path = folder / "case.json"
    case = json.loads(path.read_text())
    change(case)
    path.write_text(json.dumps(case))


@pytest.mark.parametrize(
    ("change", "error", "match"),
    [
        (lambda c: c.pop("spec"), ModelError, "expected an entry 'spec'"),
        (lambda c: c.update(beta="ten"), ModelError, "beta: expected a number"),
        (lambda c: c.update(beta=-1.0), StlVerifyError, "beta: expected a positive"),
        (lambda c: c.update(initial=7), ModelError, "initial: state 7 out of range 0..2"),
        (lambda c: c.update(initial=True), ModelError, "initial: expected an integer"),
        (lambda c: c.update(spec="G[0,2] (x >"), ParseError, "expected"),
        (lambda c: c["expected"].pop("gap"), ModelError, "missing 'gap'"),
        (lambda c: c["expected"].update(extra=1), ModelError, "unknown 'extra'"),
        (lambda c: c.update(draws=[1.5]), ModelError, "draws: expected a list of integers"),
    ],
)
def test_bad_case_files_are_named(folder, change, error, match):
    edit(folder, change)
    with pytest.raises(error, match=match):
        load_counterexample(folder)


def test_unreadable_files_are_named(folder, tmp_path, capsys):
    (folder / "case.json").write_text("{not json")
    with pytest.raises(ModelError, match=r"case.json:1:2: not JSON"):
        load_counterexample(folder / "case.json")
    with pytest.raises(ModelError, match="cannot read counterexample file"):
        load_counterexample(tmp_path / "missing")
    status, _, err = run(capsys, "bound", "--counterexample", str(tmp_path / "missing"))
    assert status == 2 and err.startswith("stlverify: error: cannot read counterexample file")


def test_missing_model_file_is_named(folder, capsys):
    (folder / "model.json").unlink()
    status, _, err = run(capsys, "bound", "--counterexample", str(folder), "--json")
    assert status == 2 and "model.json" in err and err.count("\n") == 1
