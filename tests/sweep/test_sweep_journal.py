"""A journal holds one sweep's runs: other parameters are refused unless appended on purpose."""

import json
import re

import pytest

from stlverify.cli import main
from stlverify.errors import SweepError
from stlverify.experiments import figure_2b_runs
from stlverify.sweep import load_results, run_sweep
from stlverify.sweep.runs import run_one


def files(out):
    return {suffix: out.with_name(out.name + suffix).read_bytes()
            for suffix in (".jsonl", ".csv", ".json")}


def test_other_parameters_are_refused_and_nothing_is_touched(tmp_path):
    out = tmp_path / "sweep"
    first = figure_2b_runs(runs=2, episodes=120)
    run_sweep(first, executor="serial", out=out, progress=False)
    before = files(out)
    journal = re.escape(str(out.with_name("sweep.jsonl")))
    cases = [  # the runs, how many of the journal's are foreign to them, what differs
        (figure_2b_runs(runs=2, episodes=90), 4, "has episodes 120 where this sweep has 90"),
        (figure_2b_runs(runs=1, episodes=120), 2, "has seed 1, which this sweep does not"),
        ([run for run in first if run.memory == "fmdp"], 2,
         "has memory 'tau' where this sweep has 'fmdp'"),
    ]
    for runs, foreign, difference in cases:
        with pytest.raises(SweepError, match=f"^{journal} holds {foreign} runs that are not in "
                           f"this sweep \\(run [a-z]+-[0-9a-f]{{10}}-s00000[01] {difference}\\)"):
            run_sweep(runs, executor="serial", out=out, progress=False)
        assert files(out) == before
    # the same runs again, or some of them plus new seeds: resumed, nothing refused
    resumed = run_sweep(figure_2b_runs(runs=3, episodes=120), executor="serial", out=out,
                        progress=False)
    assert len(resumed) == 6 and files(out)[".jsonl"].startswith(before[".jsonl"])


def test_append_keeps_both_sweeps_and_tabulates_the_whole_journal(tmp_path):
    out = tmp_path / "sweep"
    first_runs = figure_2b_runs(runs=2, episodes=120)
    other_runs = figure_2b_runs(runs=1, episodes=60, first_seed=5)
    first = run_sweep(first_runs, executor="serial", out=out, progress=False)
    other = run_sweep(other_runs, executor="serial", out=out, progress=False, append=True)
    assert [result.run for result in other] == sorted(other_runs, key=lambda run: run.key)
    for result in other:  # each result is the run's, done on its own
        assert result == run_one(result.run)
    everything = sorted(first + other, key=lambda result: result.key)
    assert load_results(out.with_name("sweep.csv")) == everything
    assert load_results(out.with_name("sweep.json")) == everything
    lines = out.with_name("sweep.jsonl").read_text().splitlines()
    assert len(lines) == 6 and {json.loads(line)["key"] for line in lines} == {
        result.key for result in everything}


def test_the_command_line_refuses_then_appends(tmp_path, capsys):
    out = tmp_path / "sweep"
    base = ["sweep", "--figure-2b", "--runs", "1", "--executor", "serial", "--no-progress",
            "--out", str(out)]
    assert main([*base, "--episodes", "80"]) == 0
    capsys.readouterr()
    before = files(out)
    assert main([*base, "--episodes", "40"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and len(captured.err.splitlines()) == 1
    assert str(out.with_name("sweep.jsonl")) in captured.err
    assert "episodes 80 where this sweep has 40" in captured.err and "--append" in captured.err
    assert files(out) == before
    assert main([*base, "--episodes", "40", "--append", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["runs"] == 2
    assert len(load_results(out.with_name("sweep.csv"))) == 4


def test_a_table_without_its_journal_is_not_replaced(tmp_path):
    out = tmp_path / "sweep"
    runs = figure_2b_runs(runs=1, episodes=60)
    run_sweep(runs, executor="serial", out=out, progress=False)
    before = files(out)
    out.with_name("sweep.jsonl").unlink()
    with pytest.raises(SweepError, match=r"sweep\.csv exists but its journal .*sweep\.jsonl "
                       "holds no run"):
        run_sweep(runs, executor="serial", out=out, progress=False)
    assert out.with_name("sweep.csv").read_bytes() == before[".csv"]
    assert out.with_name("sweep.json").read_bytes() == before[".json"]


def test_tables_written_before_model_files_existed_still_load(tmp_path):
    import csv

    out = tmp_path / "sweep"
    results = run_sweep(figure_2b_runs(runs=1, episodes=60), executor="serial", out=out,
                        progress=False)
    # the journal of a grid run has no model keys, as before
    for line in out.with_name("sweep.jsonl").read_text().splitlines():
        assert not {"model", "model_digest"} & set(json.loads(line))
    # a CSV without the two columns, as the previous version wrote it
    with open(out.with_name("sweep.csv"), newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert {row["model"] for row in rows} == {row["model_digest"] for row in rows} == {""}
    old = tmp_path / "old.csv"
    with open(old, "w", newline="") as stream:
        fields = [name for name in rows[0] if name not in ("model", "model_digest")]
        writer = csv.DictWriter(stream, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    assert load_results(old) == results
