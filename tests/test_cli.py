"""Tests of the stlverify command: monitor, JSON output, and one-line errors with exit status 2."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def run(argv, capsys):
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


def write(tmp_path, text, name="trace.csv"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_monitor_json_on_a_hand_checked_trace(tmp_path, capsys):
    path = write(tmp_path, "x,y\n0,0\n0.5,1\n1.5,1\n0,1.5\n")
    status, out, err = run(
        ["monitor", "--spec", "F[0,2] (x > 1) & G[0,3] (y < 2)", "--signal", path, "--json"],
        capsys,
    )
    assert status == 0 and err == ""
    result = json.loads(out)
    # F[0,2] x>1 at 0: max(x[0:3]) - 1 = 0.5;  G[0,3] y<2 at 0: min(2 - y[0:4]) = 0.5
    assert result["robustness"] == pytest.approx(0.5, abs=1e-12)
    assert result["satisfied"] is True
    assert result["horizon"] == 3 and result["samples"] == 4
    assert result["robustness_trace"] == pytest.approx([0.5])
    assert result["time"] == [0]


def test_monitor_per_time_robustness(tmp_path, capsys):
    path = write(tmp_path, "time,x\n0.0,1\n0.5,3\n1.0,2\n1.5,-1\n2.0,0\n")
    status, out, _ = run(["monitor", "--spec", "F[0,1] x > 1.5", "--signal", path, "--json"],
                         capsys)
    result = json.loads(out)
    x = np.array([1, 3, 2, -1, 0])
    expected = [max(x[t], x[t + 1]) - 1.5 for t in range(4)]
    assert status == 0
    assert result["robustness_trace"] == pytest.approx(expected, abs=1e-12)
    assert result["satisfied_trace"] == [e > 0 for e in expected]
    assert result["time"] == [0.0, 0.5, 1.0, 1.5]


def test_monitor_text_output(capsys):
    status, out, _ = run(
        ["monitor", "--spec",
         "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))",
         "--signal", str(EXAMPLES / "patrol.csv")],
        capsys,
    )
    assert status == 0
    assert "satisfied at t = 0, robustness 0.5" in out


def test_monitor_strictness_at_equality(tmp_path, capsys):
    path = write(tmp_path, "x\n1\n")
    _, out, _ = run(["monitor", "--spec", "x > 1", "--signal", path, "--json"], capsys)
    assert json.loads(out)["satisfied"] is False
    _, out, _ = run(["monitor", "--spec", "x >= 1", "--signal", path, "--json"], capsys)
    assert json.loads(out)["satisfied"] is True


@pytest.mark.parametrize(
    "spec, trace, message",
    [
        ("F[0,2] (x >", "x\n1\n2\n3\n", "1:12: expected"),
        ("F[0,2] z > 1", "x\n1\n2\n3\n", "z"),
        ("F[0,5] x > 1", "x\n1\n2\n3\n", "needs at least 6"),
        ("x > 1", "x\n1\nabc\n", "line 3, column 'x': expected a number"),
        ("x > 1", "x,y\n1,2\n3\n", "line 3: expected 2 values, got 1"),
        ("x > 1", "", "empty file"),
        ("x > 1", "x\n", "no samples"),
        ("x > 1", "x,x\n1,2\n", "duplicate column 'x'"),
        ("x > 1", "x\nnan\n", "finite number"),
        ("x > 1", "time,x\n0,1\n0,2\n", "time column must increase"),
        ("x > 1", "time,x\n0,1\n1,2\n3,2\n", "constant step"),
        ("x > 1", "1,2\n3,4\n", "header of variable names"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(tmp_path, capsys, spec, trace, message):
    path = write(tmp_path, trace)
    status, out, err = run(["monitor", "--spec", spec, "--signal", path], capsys)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and message in err
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["monitor", "--spec", "x > 1", "--signal", "/nonexistent/trace.csv"], "No such file or directory"),
        (["monitor", "--spec", "x > 1"], "required: --signal"),
        (["monitor", "--signal", "t.csv", "--spec"], "expected one argument"),
        (["frobnicate"], "invalid choice"),
        ([], "expected a command"),
        (["monitor", "--spec", "x > 1", "--signal", "t.csv", "--dt", "abc"], "invalid float"),
    ],
)
def test_usage_errors_are_one_line_and_exit_2(capsys, argv, message):
    status, out, err = run(argv, capsys)
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and message in err


_SPEC_PIECES = ["F[0,2]", "G[1,3]", "(", ")", "x", "y", ">", "<", "1", "&", "|", "!", "->",
                "U[0,1]", "]", "[", ",", "2.5", "-", "*", " "]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                     HealthCheck.function_scoped_fixture])
@given(st.one_of(st.text(max_size=30), st.lists(st.sampled_from(_SPEC_PIECES), max_size=20)
                 .map("".join)))
def test_random_specs_either_run_or_exit_2_with_one_line(tmp_path, capsys, spec):
    path = write(tmp_path, "x,y\n" + "\n".join(f"{i % 3},{i % 2}" for i in range(12)) + "\n")
    status, out, err = run(["monitor", "--spec", spec, "--signal", path, "--json"], capsys)
    if status == 0:
        assert err == "" and "robustness" in json.loads(out)
    else:
        assert status == 2, err
        assert out == "" and err.count("\n") == 1 and "Traceback" not in err


def test_console_script_and_json_on_stdout(tmp_path):
    path = write(tmp_path, "x\n0\n2\n")
    done = subprocess.run(
        [sys.executable, "-m", "stlverify.cli", "monitor", "--spec", "F[0,1] x > 1",
         "--signal", path, "--json"],
        capture_output=True, text=True, check=False,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["robustness"] == pytest.approx(1.0)
    bad = subprocess.run(
        [sys.executable, "-m", "stlverify.cli", "monitor", "--spec", "F[0,1 x > 1",
         "--signal", path],
        capture_output=True, text=True, check=False,
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and bad.stdout == ""


def test_an_overflowing_robustness_is_refused_by_name(tmp_path, capsys):
    path = write(tmp_path, "x\n1e10\n")
    argv = ["monitor", "--spec", "1e300 * x > 0", "--signal", path]
    for extra in ([], ["--json"]):
        status, out, err = run(argv + extra, capsys)
        assert status == 2 and out == "" and err.count("\n") == 1
        assert "the expression overflows float64 at sample 0" in err


def test_json_never_carries_null_for_a_number(tmp_path, capsys, monkeypatch):
    from stlverify.cli import monitor

    path = write(tmp_path, "x\n1\n")
    real = monitor.run
    monkeypatch.setattr(monitor, "run", lambda args: {**real(args), "robustness": float("-inf")})
    status, out, err = run(["monitor", "--spec", "x > 1", "--signal", path, "--json"], capsys)
    assert status == 2 and out == "" and err.count("\n") == 1
    assert "--json: the result's robustness is -inf (an overflow)" in err


def test_a_value_may_start_with_a_minus(tmp_path, capsys):
    path = write(tmp_path, "x\n-3\n")
    status, out, err = run(["monitor", "--spec", "-x>1", "--signal", path, "--json"], capsys)
    assert status == 0, err
    assert json.loads(out)["robustness"] == pytest.approx(3 - 1)  # -x - 1 at x = -3


def test_unknown_arguments_point_at_the_subcommand_help(tmp_path, capsys):
    path = write(tmp_path, "x\n1\n")
    status, out, err = run(["monitor", "--spec", "x>1", "--signal", path, "-s"], capsys)
    assert status == 2 and out == ""
    assert err == "stlverify: error: unrecognized arguments: -s (see stlverify monitor --help)\n"


def test_a_command_line_naming_a_subcommand_parses_as_the_whole_parser_does():
    # main() builds the named subcommand's parser alone; its parse is the whole parser's
    from stlverify.cli import build_parser

    for words in (["solve", "--spec", "F[0,2] x > 1", "--grid", "3x3", "--min", "--json"],
                  ["certify", "--grid", "4x4", "--spec", "F[0,2] x > 1", "--samples", "10",
                   "--delta", "0.1", "--seed", "3"],
                  ["monitor", "--spec", "G[0,1] x > 0", "--signal", "trace.csv"]):
        whole = vars(build_parser().parse_args(words))
        alone = vars(build_parser(only=words[0]).parse_args(words))
        assert whole == alone and whole["run"].__module__ == f"stlverify.cli.{words[0]}"
