"""``stlverify sweep`` refuses bad input in one line with exit status 2, before any work.

Bad scheduler addresses (malformed, or closed ports of 127.0.0.1 — never another host), bad
``--out`` paths (a device, a FIFO, a folder, an empty value, a missing folder), bad numbers.
"""

import os
import socket
import subprocess
import sys

import pytest
from conftest import extra

from stlverify.cli import main
from stlverify.errors import SweepError
from stlverify.sweep.executors import check_scheduler_address

SMALL = ["sweep", "--figure-2b", "--runs", "1", "--episodes", "20", "--no-progress"]


def refused(argv, capsys):
    """The one line a refused command prints; it must exit 2 and print nothing else."""
    status = main(argv)
    out, err = capsys.readouterr()
    assert status == 2, (status, out, err)
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("stlverify: error: "), err
    return lines[0]


def closed_port():
    """A port of 127.0.0.1 that nothing listens on: bound by us a moment ago, then released."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


MALFORMED = [
    "bogus", "", " ", "tcp://", "tcp://127.0.0.1", "tcp://127.0.0.1:", "tcp://:8786",
    "127.0.0.1:8786", "tcp://127.0.0.1:0", "tcp://127.0.0.1:65536", "tcp://127.0.0.1:99999999",
    "tcp://127.0.0.1:-1", "tcp://127.0.0.1:80x", "tcp://127.0.0.1:8786/extra", "http://127.0.0.1:80",
    "inproc://127.0.0.1:1", "tcp://user@127.0.0.1:8786", "tcp://a b:1", "tcp://127.0.0.1:８７８６",
    "tcp://[::1:1", "tcp:/127.0.0.1:1", "://127.0.0.1:1", "tcp://127.0.0.1:1\n", " tcp://127.0.0.1:1",
]


@pytest.mark.parametrize("address", MALFORMED)
def test_a_malformed_scheduler_address_is_refused_by_its_form(address, capsys):
    with pytest.raises(SweepError, match="scheduler"):
        check_scheduler_address(address)
    line = refused([*SMALL, "--scheduler", address], capsys)
    assert "--scheduler" in line and "--out" not in line
    if address.strip():
        assert repr(address) in line or address.strip() in line


def test_well_formed_addresses_are_read_as_scheme_host_port():
    assert check_scheduler_address("tcp://127.0.0.1:8786") == ("tcp", "127.0.0.1", 8786)
    assert check_scheduler_address("TLS://scheduler.example:1") == ("tls", "scheduler.example", 1)
    assert check_scheduler_address("tcp://[::1]:65535") == ("tcp", "::1", 65535)
    assert check_scheduler_address("ws://h:80/") == ("ws", "h", 80)


def test_a_closed_port_fails_in_one_line_naming_the_address(capsys):
    extra("distributed")
    for port in (closed_port(), 1):
        address = f"tcp://127.0.0.1:{port}"
        line = refused([*SMALL, "--scheduler", address], capsys)
        assert address in line and "cannot connect" in line and "--out" not in line


def test_a_closed_port_fails_without_hanging(tmp_path):
    extra("distributed")
    address = f"tcp://127.0.0.1:{closed_port()}"
    result = subprocess.run(
        [sys.executable, "-m", "stlverify.cli", *SMALL, "--scheduler", address,
         "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=120, check=False,  # the timeout: a hang guard
    )
    assert result.returncode == 2, result.stderr
    assert result.stdout == "" and len(result.stderr.splitlines()) == 1
    assert address in result.stderr and "--out" not in result.stderr
    # refused before any run: the journal holds nothing
    assert (tmp_path / "out.jsonl").read_bytes() == b""


def bad_outs(tmp_path):
    fifo = tmp_path / "fifo.jsonl"
    os.mkfifo(fifo)
    (tmp_path / "folder.json").mkdir()
    return {
        "a device": ("/dev/null", "character device"),
        "a FIFO": (str(tmp_path / "fifo"), "FIFO"),
        "a folder": (str(tmp_path), "folder"),
        "a folder where a table goes": (str(tmp_path / "folder"), "folder"),
        "a path ending in /": (str(tmp_path / "new") + "/", "folder"),
        "empty": ("", "empty"),
        "blank": ("   ", "empty"),
        "a missing folder": (str(tmp_path / "missing" / "out"), "does not exist"),
        "another suffix": (str(tmp_path / "out.txt"), "expected a path ending in"),
        "a NUL byte": ("out\0x", "NUL"),
    }


def test_bad_out_is_refused_before_any_work(tmp_path, capsys):
    before = sorted(os.listdir(tmp_path))
    for what, (out, message) in bad_outs(tmp_path).items():
        before = sorted(os.listdir(tmp_path))
        line = refused([*SMALL, "--executor", "serial", "--out", out], capsys)
        assert "--out" in line and message in line, (what, line)
        assert sorted(os.listdir(tmp_path)) == before, what  # nothing written
    assert (tmp_path / "fifo.jsonl").is_fifo()


@pytest.mark.parametrize("flag, value, message", [
    ("--runs", "0", "--runs: expected a positive integer"),
    ("--runs", "-3", "--runs: expected a positive integer"),
    ("--runs", "1.5", "invalid int value"),
    ("--runs", "many", "invalid int value"),
    ("--episodes", "0", "--episodes: expected a positive integer"),
    ("--first-seed", "-1", "--first-seed: expected a non-negative integer"),
    ("--workers", "0", "--workers: expected a positive integer"),
    ("--beta", "nan", "--beta: expected a positive finite number"),
    ("--beta", "inf", "--beta: expected a positive finite number"),
    ("--beta", "-1", "--beta: expected a positive finite number"),
    ("--beta", "0", "--beta: expected a positive finite number"),
    ("--memory-budget", "0", "--memory-budget: expected a number of bytes"),
    ("--memory-budget", "-1GiB", "--memory-budget: expected a number of bytes"),
    ("--memory-budget", "4XB", "--memory-budget: expected a number of bytes"),
    ("--memory-budget", "lots", "--memory-budget: expected a number of bytes"),
    ("--memory-budget", "nan", "--memory-budget: expected a number of bytes"),
])
def test_bad_numbers(flag, value, message, capsys, tmp_path):
    base = list(SMALL)
    if flag in base:  # a flag given twice is refused as such: replace SMALL's value instead
        del base[base.index(flag):base.index(flag) + 2]
    line = refused([*base, "--executor", "serial", "--out", str(tmp_path / "o"),
                    f"{flag}={value}"], capsys)
    assert message in line
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("argv, message", [
    (["--figure-2b", "--grid", "6x6"], "takes no --grid"),
    (["--figure-2b", "--init", "3"], "takes no --grid, --model, --prism, --jani or --init"),
    (["--spec", "F[0,6] G[0,1] (x>4 & y>4)", "--grid", "6x6", "--model", "m.json"],
     "not allowed with argument"),
    (["--spec", "F[0,6] G[0,1] (x>4 & y>4)", "--model", "/nonexistent/m.json"],
     "/nonexistent/m.json"),
    (["--spec", "F[0,6] G[0,1] (x>4 & y>4)", "--grid", "6x6", "--init", "36"],
     "out of range"),
    (["--spec", "F[0,6] G[0,1] (z>4)"], "variable 'z'"),
    (["--spec", "F[0,6] G[0,1] (x>4)", "--on", "fmdp,qmdp"], "memory: expected one of"),
    (["--figure-2b", "--append"], "--append needs --out"),
    (["--figure-2b", "--histogram"], "--histogram needs --out"),
])
def test_bad_combinations(argv, message, capsys):
    line = refused(["sweep", *argv, "--runs", "1", "--episodes", "20", "--no-progress",
                    "--executor", "serial"], capsys)
    assert message in line


def limited_memory():
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_a_model_that_is_not_a_regular_file_is_refused_unread(tmp_path):
    fifo = tmp_path / "model.json"
    os.mkfifo(fifo)
    for model in ("/dev/zero", str(fifo)):  # read, one would never end and one never start
        result = subprocess.run(
            [sys.executable, "-m", "stlverify.cli", "sweep", "--spec", "F[0,6] G[0,1] (x>4)",
             "--model", model, "--runs", "1", "--episodes", "5", "--no-progress"],
            capture_output=True, text=True, timeout=120, check=False,  # guards: time, memory
            preexec_fn=limited_memory,
        )
        assert result.returncode == 2, result.stderr
        assert result.stderr.splitlines() == [
            f"stlverify: error: --model: {model} is not a regular file"]
    code = ("from stlverify.sweep import Run\n"
            "try:\n"
            "    Run(spec='F[0,6] G[0,1] (x>4)', model='/dev/zero', initial=0, memory='fmdp',"
            " episodes=5, seed=0)\n"
            "except Exception as error:\n"
            "    print(type(error).__name__, error)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=120, check=True, preexec_fn=limited_memory)
    assert result.stdout == "SweepError model: /dev/zero is not a regular file\n"


def test_an_unreachable_scheduler_prints_no_progress_bar(tmp_path):
    # the bar starts once the scheduler answers: here its one error line is all of stderr
    extra("distributed")
    address = f"tcp://127.0.0.1:{closed_port()}"
    argv = [arg for arg in SMALL if arg != "--no-progress"]
    result = subprocess.run(
        [sys.executable, "-m", "stlverify.cli", *argv, "--scheduler", address],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith("stlverify: error: ") and address in result.stderr
    assert "sweep:" not in result.stderr and "run/s" not in result.stderr


def test_a_sweep_that_runs_shows_its_progress_bar(tmp_path):
    # the same command on the serial executor: the bar is there, so the test above can fail
    argv = [arg for arg in SMALL if arg != "--no-progress"]
    result = subprocess.run(
        [sys.executable, "-m", "stlverify.cli", *argv, "--executor", "serial"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert result.returncode == 0, result.stderr
    assert "sweep:" in result.stderr and "2/2" in result.stderr
