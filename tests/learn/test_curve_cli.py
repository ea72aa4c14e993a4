"""Tests of ``stlverify learn --curve --checkpoints --curve-policies``.

The curve's values are checked against ``stlverify evaluate --policy`` on each checkpoint's
policy file, to the bit; the run's final numbers against the same run without a curve.
"""

from __future__ import annotations

import csv
import json

import pytest

from stlverify.cli import main

CASE_2_H2 = "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))"
GRID = ["--grid", "6x6", "--init", "1.5,1.5"]


def run(argv, capsys):
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


@pytest.mark.parametrize(("spec", "learner"), [
    (CASE_2_H2, ["--beta", "50", "--learning-rate", "0.1"]),
    ("F[0,6] (x > 4 & y > 4)", ["--on", "automaton", "--epsilon", "0.5",
                                "--learning-rate", "0.3"]),
])
def test_the_curve_equals_evaluate_policy_on_its_checkpoint_files_to_the_bit(
        tmp_path, capsys, spec, learner):
    curve, folder = tmp_path / "curve.csv", tmp_path / "policies"
    base = ["learn", "--spec", spec, *GRID, "--episodes", "800", "--seed", "4", *learner,
            "--json"]
    status, out, _ = run([*base, "--curve", str(curve), "--checkpoints", "4",
                          "--curve-policies", str(folder)], capsys)
    assert status == 0
    report = json.loads(out)
    with open(curve, newline="") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["seed", "episode", "steps", "value", "pmax", "regret"]
    rows = [dict(zip(rows[0], row, strict=True)) for row in rows[1:]]
    assert [int(row["episode"]) for row in rows] == [200, 400, 600, 800]
    values = []
    for row in rows:
        path = folder / f"seed4-episode{row['episode']}.json"
        status, out, _ = run(["evaluate", "--spec", spec, *GRID, "--policy", str(path),
                              "--json"], capsys)
        assert status == 0
        assert json.loads(out)["probability"] == float(row["value"])  # to the bit
        assert float(row["regret"]) == float(row["pmax"]) - float(row["value"])
        values.append(float(row["value"]))
    assert float(rows[-1]["value"]) == report["pr_exact"]
    assert float(rows[0]["pmax"]) == report["pmax"]
    # the curve changes nothing: the same run without it reports the same numbers
    status, out, _ = run(base, capsys)
    plain = json.loads(out)
    for key in ("pr_exact", "pr_rollout", "pmax", "updates"):
        assert plain[key] == report[key]
    assert len(set(values)) > 1  # the curve moves


@pytest.mark.parametrize(("extra", "message"), [
    (["--checkpoints", "5"], "give one of them"),
    (["--curve", "c.csv", "--checkpoints", "0"], "expected 1..100"),
    (["--curve", "c.csv", "--checkpoints", "101"], "expected 1..100"),
    (["--on", "tau", "--curve-policies", "d"], "whole histories"),
    (["--curve", "/dev/null"], "--curve"),
])
def test_curve_flag_errors_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, extra,
                                                   message):
    monkeypatch.chdir(tmp_path)
    status, out, err = run(["learn", "--spec", CASE_2_H2, *GRID, "--episodes", "100",
                            "--beta", "50", "--seed", "0", *extra], capsys)
    assert status == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / "d").exists()
