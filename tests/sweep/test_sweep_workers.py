"""A killed sweep leaves no process behind: not its pool workers, not the fork server.

The sweep runs as a subprocess; its descendants are found through ``/proc`` (each process's
parent id), snapshotted once the workers are busy, and after the sweep's main process is sent
SIGINT, SIGTERM or SIGKILL, every one of them must be gone. The only bound on time is a hang
guard (a process counts as gone the moment it is seen dead).
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(),
                                reason="needs Linux's /proc to find the workers")

HANG_GUARD = 10.0  # seconds: how long to wait before declaring a process left behind


def stat(pid):
    """``(parent pid, state, start time)`` of a process from /proc, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    fields = text[text.rindex(")") + 2:].split()  # the name may hold spaces and parentheses
    return int(fields[1]), fields[0], int(fields[19])


def descendants(root):
    """``{pid: start time}`` of every live descendant of `root`."""
    children = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            info = stat(int(entry.name))
            if info is not None and info[1] not in "ZX":
                children.setdefault(info[0], []).append((int(entry.name), info[2]))
    found, todo = {}, [root]
    while todo:
        for pid, start in children.get(todo.pop(), []):
            found[pid] = start
            todo.append(pid)
    return found


def alive(pid, start):
    """Whether the process `pid` that started at `start` still runs (a zombie does not)."""
    info = stat(pid)
    return info is not None and info[2] == start and info[1] not in "ZX"


def start_sweep(tmp_path):
    out = tmp_path / "sweep"
    argv = [sys.executable, "-m", "stlverify.cli", "sweep", "--figure-2b", "--runs", "400",
            "--episodes", "50000", "--workers", "2", "--out", str(out), "--no-progress"]
    process = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE)
    return process, out.with_suffix(".jsonl")


def wait_for_busy_workers(process, journal):
    """The sweep's descendants once two runs have finished and two workers exist."""
    deadline = time.monotonic() + 120  # a hang guard: starting the pool takes seconds
    while time.monotonic() < deadline:
        assert process.poll() is None, process.stderr.read().decode()
        family = descendants(process.pid)
        finished = journal.read_bytes().count(b"\n") if journal.exists() else 0
        # the fork server and two workers below it (and multiprocessing's resource tracker)
        workers = [pid for pid in family if stat(pid) and stat(pid)[0] != process.pid]
        if finished >= 2 and len(workers) >= 2:
            return family, workers
        time.sleep(0.02)
    pytest.fail("the sweep did not start two workers")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL],
                         ids=["SIGINT", "SIGTERM", "SIGKILL"])
def test_killing_the_sweep_leaves_no_worker_alive(tmp_path, sig):
    process, journal = start_sweep(tmp_path)
    family = {}
    try:
        family, workers = wait_for_busy_workers(process, journal)
        assert len(workers) >= 2
        os.kill(process.pid, sig)  # the main process only, not its process group
        status = process.wait(timeout=60)
        deadline = time.monotonic() + HANG_GUARD
        left = dict(family)
        while left and time.monotonic() < deadline:
            left = {pid: start for pid, start in left.items() if alive(pid, start)}
            time.sleep(0.05)
        assert not left, f"left alive after {sig.name}: {sorted(left)} of {sorted(family)}"
        assert status == {signal.SIGINT: 130}.get(sig, -sig)
    finally:
        for pid, start in family.items():  # clean up only what this test started
            if alive(pid, start):
                os.kill(pid, signal.SIGKILL)
        if process.poll() is None:
            process.kill()
            process.wait()
    # whatever finished before the kill is whole in the journal
    lines = journal.read_bytes().split(b"\n")
    assert len(lines) >= 3
    for line in lines[:-1]:
        assert json.loads(line)["key"].startswith(("fmdp-", "tau-"))
