"""Hostile input through the stlverify command, one subcommand at a time.

Every class of input the issue tried as an attacker — numbers of thousands of digits, devices
and FIFOs as input or output, symbolic links, folders and empty values as ``--out``, missing
parents, deep nesting, huge horizons, wide and BOM-prefixed traces, abbreviated, repeated and
negative flags, non-numbers — must end in exit status 2 with exactly one line on stderr, no
traceback, quickly and in little memory, with nothing on disk touched that was not meant to
be. Representative cases run as child processes, where peak memory is measured
(``os.wait4``); the rest run in-process, many drawn by hypothesis.

The 10 s timeout is a guard against hangs, not a timing assertion.
"""

from __future__ import annotations

import json
import os
import re
import signal
import stat
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from conftest import REQUIRE_EXTRAS, extra
from stlverify.cli import main
from stlverify.errors import SignalError
from stlverify.inputs import MAX_NUMBER_LENGTH
from stlverify.signals import MAX_SIGNAL_COLUMNS, read_signal_csv

HANG_GUARD = 10  # seconds
MODELS = Path(__file__).resolve().parent / "models"
DELIVERY = MODELS / "delivery.prism"
COUNTER = MODELS / "counter.jani"
GATHER = MODELS.parent.parent / "benchmarks" / "models" / "gather.prism"
# under CI a missing stormpy fails the PRISM and JANI cases instead of dropping them
HAVE_STORM = __import__("importlib").util.find_spec("stormpy") is not None or REQUIRE_EXTRAS
MEMORY_CEILING = 2**30  # bytes of peak RSS a refusal may take
CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
GRID = ["--grid", "6x6", "--init", "1"]
HUGE_HORIZON = "F[0,3] G[0,99999999] x>1"
SUBCOMMANDS = ("reproduce", "solve", "learn", "bound", "monitor", "export", "evaluate", "certify",
               "test")
QUICK = settings(
    max_examples=40, deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


# ---------------------------------------------------------------------------------------------
# The hostile files, made once


COIN = {"variables": ["x"], "states": [[0], [2]], "actions": ["a"],
        "transitions": [[0, 0, 0, 0.5], [0, 0, 1, 0.5], [1, 0, 1, 1.0]], "initial": 0}


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """Paths of every hostile file, and the state of the special files before the tests."""
    root = tmp_path_factory.mktemp("hostile")
    files = {"root": root}
    huge = json.dumps(COIN).replace('"initial": 0', '"initial": ' + "1" * 5001)
    files["huge_digits"] = root / "huge.json"
    files["huge_digits"].write_text(huge)
    files["huge_digits_column"] = huge.index("1" * 5001) + 1
    files["coin"] = root / "coin.json"
    files["coin"].write_text(json.dumps(COIN))
    files["bad_prism"] = root / "bad.prism"
    files["bad_prism"].write_text("mdp\nmodule m\n  x : [0..1] init 0;\n  [a] true -> true\nendmodule\n")
    files["fifo"] = root / "fifo"
    os.mkfifo(files["fifo"])
    files["wide"] = root / "wide.csv"
    width = 100_000
    files["wide"].write_text(
        ",".join(f"x{i}" for i in range(width)) + "\n" + ",".join(["1"] * width) + "\n"
    )
    files["bom"] = root / "bom.csv"
    files["bom"].write_bytes(b"\xef\xbb\xbfx\n2\n3\n")
    files["folder"] = root / "folder"
    files["folder"].mkdir()
    files["file"] = root / "existing.txt"
    files["file"].write_text("keep\n")
    # a symlink to a file, with neighbours that must stay as they are
    files["target"] = root / "linked" / "target.drn"
    files["target"].parent.mkdir()
    files["target"].write_text("old\n")
    files["neighbour"] = root / "linked" / "neighbour.txt"
    files["neighbour"].write_text("neighbour\n")
    files["link"] = root / "link.drn"
    files["link"].symlink_to(files["target"])
    if os.geteuid() == 0:
        # as root, a twin of /dev/null in the temporary folder: a regression must not be able
        # to replace the machine's own /dev/null
        files["device"] = root / "null"
        os.mknod(files["device"], 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    else:
        files["device"] = Path("/dev/null")
    files["device_before"] = os.stat(files["device"])
    files["dev_null_before"] = os.stat("/dev/null")
    yield files
    for name in ("device", "fifo"):
        assert files[name].exists()
    after = os.stat("/dev/null")
    before = files["dev_null_before"]
    assert (after.st_mode, after.st_rdev) == (before.st_mode, before.st_rdev)


def untouched(hostile) -> None:
    """The special files are what they were, and nothing stray was written beside them."""
    after = os.stat(hostile["device"])
    before = hostile["device_before"]
    assert stat.S_ISCHR(after.st_mode)
    assert (after.st_mode, after.st_rdev) == (before.st_mode, before.st_rdev)
    assert stat.S_ISFIFO(os.stat(hostile["fifo"]).st_mode)
    assert hostile["link"].is_symlink()
    assert hostile["neighbour"].read_text() == "neighbour\n"
    assert hostile["file"].read_text() == "keep\n"
    assert sorted(p.name for p in hostile["folder"].iterdir()) == []
    assert not [p for p in hostile["root"].rglob(".*") if p.is_file()], "a stray temporary file"


# ---------------------------------------------------------------------------------------------
# Child processes: exit status, stderr, hang guard, peak memory


# A child's peak RSS counts the memory of the process it was forked from (Linux keeps the high
# water mark across exec), and pytest is large by now: a small launcher runs the command and
# reports the grandchild's own figure, and enforces the hang guard.
LAUNCHER = r"""
import os, subprocess, sys, time
report, limit, argv = sys.argv[1], float(sys.argv[2]), sys.argv[3:]
child = subprocess.Popen(argv, stdin=subprocess.DEVNULL)
start = time.monotonic()
while True:
    pid, status, usage = os.wait4(child.pid, os.WNOHANG)
    if pid:
        outcome = os.waitstatus_to_exitcode(status)
        break
    if time.monotonic() - start > limit:
        child.kill()
        pid, status, usage = os.wait4(child.pid, 0)
        outcome = "hung"
        break
    time.sleep(0.005)
with open(report, "w") as stream:
    stream.write(f"{outcome} {usage.ru_maxrss}")
"""


def run_child(argv, cwd):
    """Run ``python -m stlverify.cli ARGV``; (status, stdout, stderr, peak RSS in bytes)."""
    with tempfile.TemporaryDirectory() as scratch:
        report = Path(scratch) / "report"
        out, err = Path(scratch) / "out", Path(scratch) / "err"
        with open(out, "wb") as stdout, open(err, "wb") as stderr:
            subprocess.run(
                [sys.executable, "-c", LAUNCHER, str(report), str(HANG_GUARD), sys.executable,
                 "-m", "stlverify.cli", *map(str, argv)],
                stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL, cwd=cwd,
                timeout=3 * HANG_GUARD, check=True,
            )
        outcome, rss = report.read_text().split()
        if outcome == "hung":
            pytest.fail(f"stlverify {' '.join(map(str, argv))[:200]} hung")
        return int(outcome), out.read_text(), err.read_text(), int(rss) * 1024


def assert_refused(outcome, pattern):
    status, out, err, rss = outcome
    assert status == 2, err
    assert out == ""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith("stlverify: error: ") and err.count("stlverify:") == 1, err
    assert "Traceback" not in err and "internal error" not in err
    assert re.search(pattern, err), err
    assert rss <= MEMORY_CEILING, f"peak RSS {rss / 2**20:.0f} MiB"


def child_cases(hostile):
    """(subcommand, class, argv, pattern of the one error line) for every subprocess case."""
    h = hostile
    column = h["huge_digits_column"]
    digits = rf"huge\.json:1:{column}: a number of 5001 characters; expected at most 400"
    zero = r"cannot read (model file|trace) /dev/zero: it is a character device"
    deep = "(" * 300 + "x > 1" + ")" * 300
    product = r"a product of 36 x 100000000 = 3600000000 states .*memory budget.*--memory-budget"
    learn = ["--episodes", "10", "--beta", "1", "--seed", "0"]
    drn = ["--format", "drn", "--out"]
    prism = ["--format", "prism", "--out"]
    certify = ["--samples", "10", "--delta", "0.1", "--seed", "0"]
    sprt = ["--threshold", "0.5", "--seed", "0"]
    return [
        ("solve", "huge digits", ["--spec", CASE_1, "--model", h["huge_digits"]], digits),
        ("solve", "/dev/zero input", ["--spec", CASE_1, "--model", "/dev/zero"], zero),
        ("solve", "FIFO input, no writer", ["--spec", CASE_1, "--model", h["fifo"]],
         r"fifo:1:1: invalid JSON"),
        ("solve", "huge horizon", ["--spec", HUGE_HORIZON, *GRID], product),
        ("solve", "deep nesting", ["--spec", deep, *GRID], r"nested more than 200 levels"),
        ("solve", "abbreviated flag", ["--spe", CASE_1, *GRID], r"--spec"),
        ("solve", "duplicated flag", ["--spec", CASE_1, "--spec", CASE_1, *GRID],
         r"argument --spec: given more than once \(see stlverify solve --help\)"),
        ("solve", "negative value", ["--spec", CASE_1, "--grid", "6x6", "--init", "-1,2"],
         r"point \(-1, 2\) is not strictly inside"),
        ("solve", "non-number", ["--spec", CASE_1, *GRID, "--p-intended", "abc"],
         r"argument --p-intended: invalid float value: 'abc'"),
        ("learn", "huge digits", ["--spec", CASE_1, "--model", h["huge_digits"], *learn], digits),
        ("learn", "huge horizon", ["--spec", HUGE_HORIZON, *GRID, *learn], product),
        ("learn", "negative value", ["--spec", CASE_1, *GRID, "--episodes", "10", "--beta",
                                     "-1e-3", "--seed", "0"],
         r"--beta: expected a positive finite number, got -0\.001$"),
        ("learn", "overflowing beta", ["--spec", CASE_1, *GRID, "--episodes", "10", "--beta",
                                       "1000", "--seed", "0"], r"use --reward count"),
        ("bound", "huge digits", ["--spec", CASE_1, "--model", h["huge_digits"], "--beta", "5"],
         digits),
        ("bound", "subnormal beta", ["--spec", CASE_1, *GRID, "--beta", "5e-324", "--json"],
         r"--beta: the gap log\(T - tau \+ 2\)/beta is not a finite number"),
        ("bound", "huge horizon", ["--spec", HUGE_HORIZON, *GRID, "--beta", "5"], product),
        ("monitor", "/dev/zero input", ["--spec", "x > 1", "--signal", "/dev/zero"], zero),
        ("monitor", "FIFO input, no writer", ["--spec", "x > 1", "--signal", h["fifo"]],
         r"empty file"),
        ("monitor", "wide CSV", ["--spec", "x1 > 0", "--signal", h["wide"]],
         rf"the header has 100000 columns; expected at most {MAX_SIGNAL_COLUMNS}"),
        ("monitor", "deep nesting", ["--spec", deep, "--signal", h["bom"]],
         r"nested more than 200 levels"),
        ("monitor", "negative value", ["--spec", "x > 1", "--signal", h["bom"], "--dt", "-.5"],
         r"--dt: expected a positive finite number, got -0\.5"),
        ("export", "huge digits", ["--spec", CASE_1, "--model", h["huge_digits"], *drn,
                                   h["root"] / "x.drn"], digits),
        ("export", "huge horizon", ["--spec", HUGE_HORIZON, *GRID, *drn, h["root"] / "x.drn"],
         product),
        ("export", "device as output", ["--spec", CASE_1, *GRID, *drn, h["device"]],
         r"is a character device, not a regular file; refusing to replace it"),
        ("export", "FIFO as output", ["--spec", CASE_1, *GRID, *drn, h["fifo"]],
         r"is a FIFO, not a regular file; refusing to replace it"),
        ("export", "folder as output", ["--spec", CASE_1, *GRID, *prism, f"{h['folder']}/"],
         r"names a folder; expected a file path"),
        ("export", "dot as output", ["--spec", CASE_1, *GRID, *prism, "."],
         r"'\.' names a folder"),
        ("export", "empty --out", ["--spec", CASE_1, *GRID, *drn, ""],
         r"--out: expected a path, got an empty value"),
        ("export", "missing parent", ["--spec", CASE_1, *GRID, *drn,
                                      h["root"] / "missing" / "x.drn"],
         r"--out: folder .*missing does not exist"),
        ("solve", "PRISM syntax error", ["--spec", CASE_1, "--prism", h["bad_prism"]],
         r"bad\.prism: Parsing error at 5:1"),
        ("evaluate", "not a policy file", ["--spec", CASE_1, *GRID, "--policy", h["coin"]],
         r"coin\.json: not a policy file: expected format 'stlverify-policy'"),
        ("evaluate", "/dev/zero policy", ["--spec", CASE_1, *GRID, "--policy", "/dev/zero"],
         r"cannot read policy file /dev/zero: it is a character device"),
        ("certify", "huge digits", ["--spec", CASE_1, "--model", h["huge_digits"], *certify],
         digits),
        ("certify", "/dev/zero input", ["--spec", CASE_1, "--model", "/dev/zero", *certify],
         zero),
        ("certify", "huge horizon", ["--spec", HUGE_HORIZON, *GRID, *certify], product),
        ("certify", "delta outside (0, 1)", ["--spec", CASE_1, *GRID, "--samples", "10",
                                             "--delta", "1.5", "--seed", "0"],
         r"--delta: expected a number in \(0, 1\), got 1\.5$"),
        ("certify", "zero samples", ["--spec", CASE_1, *GRID, "--samples", "0", "--delta",
                                     "0.1", "--seed", "0"],
         r"--samples: expected a positive integer, got 0$"),
        ("certify", "non-integer samples", ["--spec", CASE_1, *GRID, "--samples", "2.5",
                                            "--delta", "0.1", "--seed", "0"],
         r"argument --samples: invalid int value: '2\.5'"),
        ("test", "huge digits", ["--spec", CASE_1, "--model", h["huge_digits"], *sprt],
         digits),
        ("test", "huge horizon", ["--spec", HUGE_HORIZON, *GRID, *sprt], product),
        ("test", "threshold outside [0, 1]", ["--spec", CASE_1, *GRID, "--threshold", "-0.5",
                                              "--seed", "0"],
         r"--threshold: expected a number in \[0, 1\], got -0\.5$"),
        ("test", "duplicated flag", ["--spec", CASE_1, *GRID, *sprt, "--seed", "1"],
         r"argument --seed: given more than once"),
        *storm_cases(h),
        ("reproduce", "empty --out", ["--quick", "--out", ""], r"expected a path, got an empty"),
        ("reproduce", "missing parent", ["--quick", "--out", "/nonexistent/x"],
         r"--out: folder /nonexistent does not exist"),
        ("reproduce", "file as output", ["--quick", "--out", h["file"]],
         r"exists and is a regular file, not a folder"),
        ("reproduce", "abbreviated flag", ["--quic"], r"unrecognized arguments: --quic"),
        ("reproduce", "negative value", ["--seed", "-1e-3"], r"invalid int value: '-1e-3'"),
    ]


def storm_cases(h):
    """The child cases on PRISM and JANI models (none without stormpy)."""
    if not HAVE_STORM:
        return []
    prism, jani = ["--prism", DELIVERY], ["--jani", COUNTER]
    certify = ["--samples", "10", "--delta", "0.1", "--seed", "0"]
    sprt = ["--threshold", "0.5", "--seed", "0"]
    spec = "F[0,4] goal > 0.5"
    huge = ["--prism", GATHER, "--constants", "N=10,B=100000"]
    return [
        ("solve", "huge integer constant", ["--spec", spec, *prism, "--constants",
                                            "N=99999999999999999999999,p=0.5"],
         r"constant N: expected a 64-bit integer"),
        ("solve", "overflowing constant", ["--spec", spec, *prism, "--constants", "N=2,p=1e999"],
         r"constants: p: expected a finite number, got '1e999'"),
        ("solve", "build past the memory budget", ["--spec", "F[0,9] success > 0.5", *huge,
                                                   "--memory-budget", "64MiB"],
         r"gather\.prism: Storm's builder stopped at the memory budget of 64\.0 MiB after .* "
         r"--memory-budget raises the limit"),
        ("solve", "build past the timeout", ["--spec", "F[0,9] success > 0.5", *huge,
                                             "--timeout", "0.5"],
         r"had not finished the model after 0\.\d s .*--timeout raises the limit"),
        ("evaluate", "injected constant", ["--spec", spec, *prism, "--constants", "N=1;x,p=0.5",
                                           "--policy", h["coin"]],
         r"constants: N: expected a number or true/false, got '1;x'"),
        ("certify", "NaN constant", ["--spec", spec, *prism, "--constants", "N=2,p=nan",
                                     *certify], r"constants: p: expected a number"),
        ("certify", "JANI name not an identifier", ["--spec", spec, *jani, "--constants",
                                                    "K=1,1x=2", *certify],
         r"'1x' is not a constant name"),
        ("test", "duplicate constant", ["--spec", spec, *jani, "--constants", "K=1,K=2", *sprt],
         r"constants: 'K' given twice"),
        ("test", "unknown JANI constant", ["--spec", spec, *jani, "--constants", "K=1,Q=2",
                                           *sprt], r"unknown constant 'Q'"),
    ]


CHILD_CASES = 47 + (9 if HAVE_STORM else 0)


def test_every_subcommand_has_child_cases(hostile):
    covered = {case[0] for case in child_cases(hostile)}
    assert covered == set(SUBCOMMANDS)


@pytest.mark.parametrize("index", range(CHILD_CASES))
def test_hostile_input_in_a_child_process(hostile, index):
    cases = child_cases(hostile)
    assert len(cases) == CHILD_CASES
    command, _, argv, pattern = cases[index]
    assert_refused(run_child([command, *argv], hostile["root"]), pattern)
    untouched(hostile)


def test_a_symlink_as_output_is_followed_and_its_neighbours_untouched(hostile):
    status, out, err, rss = run_child(
        ["export", "--spec", CASE_1, *GRID, "--format", "drn", "--out", hostile["link"],
         "--json"], hostile["root"],
    )
    assert status == 0, err
    assert rss <= MEMORY_CEILING
    assert hostile["link"].is_symlink()
    assert os.readlink(hostile["link"]) == str(hostile["target"])
    from stlverify.mdp.io import read_drn

    matrices, _ = read_drn(hostile["target"])
    assert matrices[0].shape[0] == json.loads(out)["states"]
    untouched(hostile)


def test_a_bom_trace_reads_its_first_column_by_name(hostile):
    status, out, err, _ = run_child(
        ["monitor", "--spec", "x > 1", "--signal", hostile["bom"], "--json"], hostile["root"]
    )
    assert status == 0, err
    result = json.loads(out)
    assert result["variables"] == ["x"]
    assert result["robustness"] == 2 - 1  # x[0] - 1, by hand


# ---------------------------------------------------------------------------------------------
# In-process: the same contract over many drawn inputs


@pytest.fixture
def guard():
    """Turn a hang into a failure: SIGALRM after HANG_GUARD seconds."""

    def alarm(signum, frame):
        raise TimeoutError("hang guard")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, HANG_GUARD)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, previous)


def run(argv, capsys):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def refused(outcome, pattern):
    status, out, err = outcome
    assert status == 2, err
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith("stlverify: error: ") and err.count("stlverify:") == 1, err
    assert re.search(pattern, err), err


def flags_of(command):
    """The long flags a subcommand's --help lists (the public face of the parser)."""
    import contextlib
    import io

    text = io.StringIO()
    with contextlib.redirect_stdout(text), pytest.raises(SystemExit):
        main([command, "--help"])
    return sorted(set(re.findall(r"(--[a-z][a-z0-9-]*)", text.getvalue())) - {"--help"})


GOOD = {
    "reproduce": ["--quick", "--seed", "3", "--json", "--out", "{root}/r", "--memory-budget",
                  "2GiB"],
    "solve": ["--spec", CASE_1, "--grid", "6x6", "--init", "1", "--method", "lp", "--json",
              "--robustness-profile",
              "--p-intended", "0.9", "--memory-budget", "1GiB", "--max-input-size", "1MiB"],
    "learn": ["--spec", CASE_1, "--grid", "6x6", "--init", "1", "--episodes", "5", "--beta", "2",
              "--seed", "0", "--on", "tau", "--gamma", "0.9", "--epsilon", "0.2",
              "--learning-rate", "0.5", "--rollouts", "3", "--reward", "count", "--json",
              "--p-intended", "0.9", "--memory-budget", "1GiB", "--max-input-size", "1MiB",
              "--curve", "{root}/c.csv", "--checkpoints", "2", "--curve-policies", "{root}/cp"],
    "bound": ["--spec", CASE_1, "--grid", "6x6", "--init", "1", "--beta", "5", "--json",
              "--memory-budget", "1GiB", "--p-intended", "0.9", "--max-input-size", "1MiB"],
    "monitor": ["--spec", "x > 1", "--signal", "{root}/bom.csv", "--dt", "0.5", "--json",
                "--max-input-size", "1KiB"],
    "export": ["--spec", CASE_1, "--grid", "6x6", "--init", "1", "--format", "drn", "--out",
               "{root}/e.drn", "--json", "--memory-budget", "1GiB", "--p-intended", "0.9",
               "--max-input-size", "1MiB", "--policy", "{root}/e.json"],
    "evaluate": ["--spec", CASE_1, "--grid", "6x6", "--init", "1", "--policy",
                 "{root}/e.json", "--json", "--memory-budget", "1GiB", "--p-intended", "0.9",
                 "--max-input-size", "1MiB"],
}
GOOD["certify"] = ["--spec", CASE_1, "--grid", "6x6", "--init", "1", "--samples", "20",
                   "--delta", "0.1", "--seed", "0", "--method", "hoeffding", "--support",
                   "all", "--json", "--p-intended", "0.9", "--memory-budget", "1GiB",
                   "--max-input-size", "1MiB", "--policy", "{root}/e.json"]
GOOD["test"] = ["--spec", CASE_1, "--grid", "6x6", "--init", "1", "--threshold", "0.5",
                "--epsilon", "0.1", "--alpha", "0.1", "--beta", "0.1", "--seed", "0",
                "--max-samples", "50", "--learn", "5", "--on", "fmdp", "--json",
                "--p-intended", "0.9", "--memory-budget", "1GiB", "--max-input-size", "1MiB"]
#: Flags the valid command lines above cannot hold (they exclude one that is there).
_PRISM = {"--prism", "--jani", "--constants", "--timeout"}  # they need --prism or --jani
_MODEL = {"--model", "--property", *_PRISM}  # --property is the alternative to --spec
NOT_IN_GOOD = {"solve": {"--min", *_MODEL}, "learn": {"--policy", *_MODEL},
               "bound": {"--counterexample", *_MODEL}, "export": {"--min", *_MODEL},
               "evaluate": {"--agent", "--observation", "--time-in-observation", *_MODEL},
               "certify": {"--min-probability", *_MODEL}, "test": _MODEL}
# learn --certified's flags go without Q-learning's --episodes and --beta (tests/learn/
# test_certified_cli.py holds them)
NOT_IN_GOOD["learn"] |= {"--certified", "--gap", "--delta", "--max-samples", "--support",
                         "--min-probability"}


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_the_valid_command_lines_hold_every_flag(command):
    given_flags = {a for a in GOOD[command] if a.startswith("--")}
    assert set(flags_of(command)) - {"--version"} == given_flags | NOT_IN_GOOD.get(command, set())


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_no_flag_can_be_abbreviated(command, hostile, capsys, guard):
    argv = [a.format(root=hostile["root"]) for a in GOOD[command]]
    flags = [i for i, a in enumerate(argv) if a.startswith("--")]
    for i in flags:
        flag = argv[i]
        for prefix in {flag[:3], flag[: len(flag) // 2 + 1], flag[:-1]}:
            if len(prefix) < 3 or prefix in flags_of(command):
                continue
            changed = argv[:i] + [prefix] + argv[i + 1 :]
            refused(run([command, *changed], capsys),
                    rf"unrecognized arguments: {re.escape(prefix)}( |$| \(see)|"
                    rf"required: .*{re.escape(flag)}|{re.escape(flag)} .*is required")
    untouched(hostile)


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_flag_given_twice_is_refused(command, hostile, capsys, guard):
    argv = [a.format(root=hostile["root"]) for a in GOOD[command]]
    flags = [i for i, a in enumerate(argv) if a.startswith("--")]
    assert len(flags) >= 3
    for i in flags:
        takes_value = i + 1 < len(argv) and not argv[i + 1].startswith("--")
        again = argv[i : i + 2] if takes_value else argv[i : i + 1]
        refused(run([command, *argv, *again], capsys),
                rf"argument {re.escape(argv[i])}: given more than once "
                rf"\(see stlverify {command} --help\)")
    untouched(hostile)


negative_texts = st.builds(
    lambda value, form: form.format(value),
    st.floats(min_value=1e-300, max_value=1e300),
    st.sampled_from(["-{!r}", "-{:e}", "-{:.3f}", "-{:.0e}"]),
).filter(lambda text: float(text) < 0)


@QUICK
@given(text=negative_texts)
def test_negative_beta_reaches_the_value_check(text, capsys):
    for command, extra in (("learn", ["--episodes", "5", "--seed", "0"]), ("bound", [])):
        status, out, err = run([command, "--spec", CASE_1, *GRID, "--beta", text, *extra],
                               capsys)
        refused((status, out, err),
                rf"--beta: expected a positive finite number, got {re.escape(repr(float(text)))}$")


@QUICK
@given(x=st.floats(-1e6, -1e-3), y=st.floats(0.5, 5.5))
def test_negative_points_reach_the_grid_check(x, y, capsys):
    refused(run(["solve", "--spec", CASE_1, "--grid", "6x6", "--init", f"{x!r},{y!r}"], capsys),
            r"is not strictly inside the 6x6 grid")


numeric_flags = [
    ("solve", "--p-intended", "float"), ("learn", "--episodes", "int"),
    ("learn", "--gamma", "float"), ("learn", "--seed", "int"), ("bound", "--beta", "float"),
    ("monitor", "--dt", "float"), ("reproduce", "--seed", "int"),
    ("solve", "--memory-budget", "bytes"), ("monitor", "--max-input-size", "bytes"),
]


@QUICK
@given(flag=st.sampled_from(numeric_flags),
       text=st.text(st.characters(blacklist_categories=["Cs"], blacklist_characters="\0"),
                    min_size=1, max_size=12))
def test_non_numbers_are_refused_by_the_parser(flag, text, capsys):
    command, name, kind = flag
    try:
        {"int": int, "float": float, "bytes": float}[kind](text)
        assume(False)
    except ValueError:
        pass
    assume(not text.startswith("--") and not re.fullmatch(r"\s*[0-9.eE+-]+\s*[A-Za-z]*\s*", text))
    argv = [command, name, text]
    refused(run(argv, capsys), rf"argument {name}: ")


@QUICK
@given(
    where=st.sampled_from(["initial", "state", "probability", "action"]),
    digits=st.integers(MAX_NUMBER_LENGTH + 1, 6000),
    command=st.sampled_from(["solve", "learn", "bound", "export"]),
)
def test_numbers_of_thousands_of_digits_are_refused_where_they_are(
    tmp_path_factory, capsys, where, digits, command
):
    folder = tmp_path_factory.mktemp("digits")
    number = "7" * digits
    text = json.dumps(COIN, indent=1)
    old = {"initial": '"initial": 0', "state": "2", "probability": "1.0",
           "action": '"transitions": [\n  [\n   0,\n   0'}[where]
    new = {"initial": f'"initial": {number}', "state": number, "probability": f"0.{number}",
           "action": f'"transitions": [\n  [\n   0,\n   {number}'}[where]
    assert old in text
    text = text.replace(old, new, 1)
    offset = text.index(number if where != "probability" else f"0.{number}")
    line = text.count("\n", 0, offset) + 1
    column = offset - (text.rfind("\n", 0, offset) + 1) + 1
    length = digits + (2 if where == "probability" else 0)
    path = folder / "m.json"
    path.write_text(text)
    argv = [command, "--spec", CASE_1, "--model", path]
    argv += {"learn": ["--episodes", "5", "--beta", "1", "--seed", "0"], "bound": ["--beta", "5"],
             "export": ["--format", "drn", "--out", folder / "o.drn"]}.get(command, [])
    refused(run(argv, capsys), rf"m\.json:{line}:{column}: a number of {length} characters")
    assert not (folder / "o.drn").exists()


nestings = st.sampled_from([("(", ")"), ("!", ""), ("F[0,1] ", ""), ("G[0,0] ", ""),
                            ("(x > 0 & ", ")"), ("-", "")])


@QUICK
@given(kind=nestings, depth=st.integers(1, 3000))
def test_deep_nesting_is_refused_by_name_or_evaluated(kind, depth, capsys, hostile):
    opening, closing = kind
    spec = opening * depth + "x > 1" + closing * depth
    status, out, err = run(["monitor", f"--spec={spec}", "--signal", hostile["bom"], "--json"],
                           capsys)
    assert status in (0, 2), err
    if status == 2:
        assert err.count("\n") == 1 and "Traceback" not in err
        assert re.search(r"nested more than 200 levels|needs at least", err), err[:300]
    else:
        # the trace is x = 2, 3: robustness at t = 0 by hand, per kind of nesting
        expected = {
            "(": 2 - 1, "!": (-1) ** depth * (2 - 1), "F[0,1] ": max(2, 3) - 1,
            "G[0,0] ": 2 - 1, "(x > 0 & ": min(2 - 0, 2 - 1),
            "-": (-1) ** depth * 2 - 1,
        }[opening]
        assert json.loads(out)["robustness"] == expected
    if depth > 1000:
        assert status == 2


@QUICK
@given(width=st.integers(MAX_SIGNAL_COLUMNS + 1, 3 * MAX_SIGNAL_COLUMNS))
def test_wide_traces_are_refused_by_their_width(tmp_path_factory, width, capsys):
    path = tmp_path_factory.mktemp("wide") / "w.csv"
    path.write_text(",".join(f"v{i}" for i in range(width)) + "\n" + "1," * (width - 1) + "1\n")
    refused(run(["monitor", "--spec", "v0 > 0", "--signal", path], capsys),
            rf"the header has {width} columns")


cells = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=64).map(repr),
    st.integers(-10**6, 10**6).map(str),
    st.floats(-1e3, 1e3).map(lambda v: f" {v:.4f} "),
    st.floats(-1e3, 1e3).map(lambda v: f'"{v!r}"'),
)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    table=st.integers(1, 4).flatmap(
        lambda width: st.lists(st.lists(cells, min_size=width, max_size=width), min_size=1,
                               max_size=8)
    ),
    blank_after=st.sets(st.integers(0, 8)),
    bom=st.booleans(),
    ending=st.sampled_from(["\n", "\r\n"]),
)
def test_the_fast_reader_reads_what_the_csv_module_and_float_read(
    tmp_path_factory, table, blank_after, bom, ending
):
    import csv
    import io

    width = len(table[0])
    header = [f"v{i}" for i in range(width)]
    lines = [",".join(header)]
    for i, row in enumerate(table):
        lines.append(",".join(row))
        if i in blank_after:
            lines.append("")
    text = ending.join(lines) + ending
    path = tmp_path_factory.mktemp("csv") / "t.csv"
    path.write_bytes(("\ufeff" if bom else "").encode() + text.encode())
    # the definition: csv module, then float() of every cell of every non-blank row
    rows = [r for r in csv.reader(io.StringIO(text, newline="")) if any(c.strip() for c in r)]
    expected = np.array([[float(c) for c in r] for r in rows[1:]])
    signal_, time_ = read_signal_csv(str(path))
    assert time_ is None and list(signal_) == header
    assert np.array_equal(np.column_stack([signal_[name] for name in header]), expected)
    # the fast path took the plain files (no quotes, no blanks): make sure both paths ran
    quoted = any('"' in c for row in table for c in row)
    if not quoted and not blank_after:
        assert expected.shape == (len(table), width)


@pytest.mark.parametrize(
    "text, pattern",
    [
        ("x,y\n1,2\n\n3\n", r"line 4: expected 2 values, got 1"),
        ("x\n1\n\nabc\n", r"line 4, column 'x': expected a number, got 'abc'"),
        ("\ufeffx\n1\ninf\n", r"line 3, column 'x': expected a finite number, got 'inf'"),
        ("\n\nx\n", r"no samples after the header"),
        ("\n\n1,2\n", r"line 3: expected a header of variable names"),
        ("x,x\n1,2\n", r"line 1: duplicate column 'x'"),
    ],
)
def test_slow_path_names_the_true_line(tmp_path, text, pattern):
    path = tmp_path / "t.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(SignalError, match=pattern):
        read_signal_csv(str(path))


# ---------------------------------------------------------------------------------------------
# Inputs: pipes are read, bounded; nothing blocks


def test_a_pipe_is_read_up_to_the_limit_and_refused_past_it():
    """What a shell's <(...) passes: /dev/fd/N of a pipe someone writes to."""
    import threading

    from stlverify.errors import ModelError
    from stlverify.inputs import read_bytes

    limit = 100_000
    for size, ok in ((limit, True), (limit + 1, False), (50 * limit, False)):
        read_end, write_end = os.pipe()

        def feed(size=size, write_end=write_end):
            try:
                with os.fdopen(write_end, "wb") as stream:
                    stream.write(b"7" * size)
            except BrokenPipeError:  # the reader refused and went away
                pass

        writer = threading.Thread(target=feed)
        writer.start()
        try:
            path = f"/proc/self/fd/{read_end}"
            if ok:
                content = read_bytes(path, what="model file", error=ModelError,
                                     max_input_size=limit)
                assert content == b"7" * size
            else:
                with pytest.raises(ModelError, match=r"is over the input size limit of 97\.7 KiB"):
                    read_bytes(path, what="model file", error=ModelError, max_input_size=limit)
        finally:
            os.close(read_end)
            writer.join(HANG_GUARD)
        assert not writer.is_alive()


def test_a_regular_file_over_the_limit_is_refused_by_its_size(tmp_path, capsys):
    path = tmp_path / "coin.json"
    path.write_text(json.dumps(COIN))
    size = path.stat().st_size
    refused(run(["solve", "--spec", CASE_1, "--model", path, "--max-input-size", str(size - 1)],
                capsys),
            rf"model file .*coin\.json is {size} B, over the input size limit of {size - 1} B "
            r"\(raise it with --max-input-size\)$")
    status, out, err = run(
        ["solve", "--spec", "F[0,1] G[0,0] x >= 2", "--model", path, "--max-input-size", str(size),
         "--json"], capsys)
    assert status == 0, err
    # from state 0 (x = 0), x >= 2 holds at t = 1 iff the one step went to state 1: 0.5
    assert json.loads(out)["probability"] == pytest.approx(0.5, abs=1e-12)


@pytest.mark.parametrize("depth", [10_000, 200_000])
def test_json_nested_past_the_recursion_limit_is_a_model_error(tmp_path, capsys, depth):
    path = tmp_path / "deep.json"
    path.write_text("[" * depth + "]" * depth)
    refused(run(["solve", "--spec", CASE_1, "--model", path], capsys),
            r"deep\.json: invalid model: JSON nested too deeply")


# ---------------------------------------------------------------------------------------------
# Errors that name what is missing, in the library the CLI stands on


def test_a_policy_asked_without_its_memory_names_the_argument():
    from stlverify.policy import Policy, PolicyError

    table = np.arange(12).reshape(4, 3) % 2
    for memory in ("flags", "exact"):
        policy = Policy(memory, table)
        with pytest.raises(PolicyError, match=rf"^{memory} policy: action\(\) needs memory="):
            policy.action(0, state=1)
        assert policy.action(0, state=1, memory=2) == table[1, 2]
    assert Policy("tau", np.array([1, 0, 1])).action(0, state=2) == 1


# ---------------------------------------------------------------------------------------------
# --constants drawn as an attacker would: every outcome is a result or one line, never a crash

constant_values = st.one_of(
    st.integers(-(2**80), 2**80).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["1e999", "-1e999", "1e-99999", "nan", "inf", "0x10", "1_0", "1/2", "1;x",
                     "\u0663", "true", "false", "", " ", "0.5e", ".5", "5.", "+3", "-0"]),
    st.text(alphabet="0123456789.eE+-_;=, x", max_size=12),
)
constant_names = st.one_of(st.sampled_from(["N", "p", "TRIES", "q", "1x", "N x", "", "N;"]),
                           st.text(max_size=4))


@QUICK
@given(pairs=st.lists(st.tuples(constant_names, constant_values), min_size=1, max_size=3))
def test_hostile_constants_end_in_a_result_or_one_line(pairs, capsys):
    extra("stormpy")  # skips without it on a developer's machine, fails under CI
    text = ",".join(f"{name}={value}" for name, value in pairs)
    assume(not text.startswith("-"))  # argparse would read it as a flag
    status = main(["solve", "--prism", str(DELIVERY), "--constants", text, "--spec",
                   "F[0,2] goal > 0.5", "--json", "--timeout", "5",
                   "--memory-budget", "256MiB"])
    out, err = capsys.readouterr()
    assert status in (0, 2), err
    if status == 2:
        assert out == "" and err.count("\n") == 1 and "internal error" not in err, err
    else:
        assert 0 <= json.loads(out)["probability"] <= 1


# ---------------------------------------------------------------------------------------------
# --property drawn as an attacker would: a result or one line, never a crash

properties = st.one_of(
    st.builds(lambda op, bound, label: f'{op}=? [F<={bound} "{label}"]',
              st.sampled_from(["Pmax", "Pmin", "P", "Pmax ", "R", "Pmaxx", ""]),
              st.sampled_from(["3", "0", "-1", "1e999", "99999999999", "2.5", "nan", "K", "",
                               "\u0663", "3 & 4"]),
              st.sampled_from(["goal", "nowhere", "", "goal\"]", "init", "x", "\u00e9"])),
    st.sampled_from(['Pmax=? [!"goal" U<=3 "goal"]', 'Pmax=? [G<=3 "goal"]',
                     'Pmax=? [F "goal"]', 'Pmax=? [X "goal"]', 'Pmax=? [F<=3 x>1]',
                     'Pmax=? [F<=3 "goal"] ; Pmin=? [F<=3 "goal"]', "Pmax=? [F<=3", "[]",
                     'filter(max, Pmax=? [F<=3 "goal"])', 'Pmax>=0.5 [F<=3 "goal"]']),
    st.text(alphabet='PmaxinF<=[]"goalU!&| 0123456789?=', max_size=30),
)


@pytest.mark.skipif(not HAVE_STORM, reason="needs stormpy")
@QUICK
@given(prop=properties)
def test_hostile_properties_end_in_a_result_or_one_line(prop, capsys):
    assume(not prop.startswith("-"))  # argparse would read it as a flag
    status = main(["solve", "--prism", str(DELIVERY), "--property", prop, "--json",
                   "--timeout", "5", "--memory-budget", "256MiB"])
    out, err = capsys.readouterr()
    assert status in (0, 2), err
    if status == 2:
        assert out == "" and err.count("\n") == 1 and "internal error" not in err, err
    else:
        assert 0 <= json.loads(out)["probability"] <= 1 + 1e-12


def test_a_property_on_a_grid_names_its_missing_label(capsys):
    refused(run(["solve", "--property", 'Pmax=? [F<=3 "goal"]', *GRID], capsys), "goal")
