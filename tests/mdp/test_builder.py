"""The builder the ``stlverify`` script starts before reading its arguments
(:mod:`stlverify.mdp.builder`): the same answers and the same errors as a builder forked at
load time, and no process left behind.

Run through the script's own entry (``stlverify.command:main``) in fresh processes, as a user
runs the command; values are Storm's, computed by ``conftest.storm_value`` without stlverify.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import extra, storm_value

extra("stormpy")

MODELS = Path(__file__).resolve().parents[2] / "benchmarks" / "models"
GATHER = MODELS / "gather.prism"
ENTRY = "import sys; from stlverify.command import main; sys.exit(main())"


def command(*argv: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """The ``stlverify`` script's entry on `argv`, in a fresh process."""
    return subprocess.run([sys.executable, "-c", ENTRY, *argv], capture_output=True,
                          text=True, timeout=timeout)


def one_line(outcome: subprocess.CompletedProcess) -> str:
    assert outcome.returncode == 2, outcome.stderr
    lines = outcome.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in outcome.stderr, outcome.stderr
    return lines[0]


@pytest.mark.parametrize("spec, prop", [
    ("F[0,12] success > 0.5", 'Pmax=? [F<=12 "success"]'),
    ("x < 2.5 U[0,12] success > 0.5", 'Pmax=? [x<=2 U<=12 "success"]'),
])
def test_the_early_builder_answers_as_storm(spec, prop):
    outcome = command("solve", "--prism", str(GATHER), "--constants", "N=3,B=2", "--spec",
                      spec, "--json")
    assert outcome.returncode == 0, outcome.stderr
    value = json.loads(outcome.stdout)["probability"]
    assert value == pytest.approx(storm_value(GATHER, prop, {"N": 3, "B": 2}), abs=1e-12)


def test_the_first_load_takes_the_early_builder_and_forks_no_other(tmp_path):
    script = tmp_path / "probe.py"
    script.write_text(textwrap.dedent(f"""
        import os, sys
        from stlverify.mdp import builder
        from stlverify.mdp.prism import serve_early_job
        builder.start(serve_early_job)
        forks = []
        fork = os.fork
        os.fork = lambda: forks.append(1) or fork()
        from stlverify.mdp.prism import load_prism
        first = load_prism({str(GATHER)!r}, "N=3,B=2", signals=lambda: ["success"])
        assert builder.take() is None and not forks, forks
        second = load_prism({str(GATHER)!r}, "N=3,B=2", signals=["success"])
        assert len(forks) == 1
        assert (first.n_states, first.n_transitions) == (second.n_states, second.n_transitions)
        print(first.n_states)
    """))
    outcome = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                             timeout=120)
    assert outcome.returncode == 0, outcome.stderr
    assert int(outcome.stdout) > 1


def test_a_builder_killed_before_its_job_is_replaced_by_one_forked_then(tmp_path):
    script = tmp_path / "probe.py"
    script.write_text(textwrap.dedent(f"""
        import os, signal, time
        from stlverify.mdp import builder
        from stlverify.mdp.prism import load_prism, serve_early_job
        builder.start(serve_early_job)
        os.kill(builder._started.pid, signal.SIGKILL)
        time.sleep(0.2)
        print(load_prism({str(GATHER)!r}, "N=3,B=2", signals=["success"]).n_states)
    """))
    outcome = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                             timeout=120)
    assert outcome.returncode == 0, outcome.stderr
    assert int(outcome.stdout) == storm_states(GATHER, "N=3,B=2")


def storm_states(path: Path, constants: str) -> int:
    """The states of Storm's whole build of `path`, without stlverify."""
    import stormpy

    program = stormpy.parse_prism_program(str(path), prism_compatibility=True)
    program, _ = stormpy.instantiate_constants(program, constants)
    return stormpy.build_model(program).nr_states


@pytest.mark.parametrize("argv, message", [
    (["--constants", "N=3,B=x"], r"constants: B: expected a number"),
    (["--constants", "N=3"], r"undefined constant B \(int\)"),
    (["--constants", "N=3,B=2,C=1"], r"unknown constant 'C'"),
    (["--constants", "N=3,B=2", "--timeout", "0"], r"--timeout"),
], ids=["bad-value", "undefined", "unknown", "timeout"])
def test_errors_before_and_during_the_build_are_one_line(argv, message):
    outcome = command("solve", "--prism", str(GATHER), "--spec", "F[0,5] success > 0.5", *argv)
    assert re.search(message, one_line(outcome))


def exited(pid: int) -> bool:
    """Whether process `pid` has exited (gone, or a zombie not reaped by its new parent)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "State:\tZ" in status


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")
@pytest.mark.parametrize("flags, message", [
    (["--spec", "F[0,5] nosuch > 0.5"], "nosuch"),  # the builder has its job: killed
    (["--spec", "F[0,5] success > 0.5", "--memory-budget", "-1"], "memory-budget"),  # none
], ids=["formula", "flag"])
def test_a_command_that_fails_before_its_build_leaves_no_builder_behind(tmp_path, flags,
                                                                        message):
    script = tmp_path / "probe.py"
    script.write_text(textwrap.dedent(f"""
        import sys
        from stlverify.mdp import builder
        from stlverify.mdp.prism import serve_early_job
        builder.start(serve_early_job)
        print(builder._started.pid, flush=True)
        from stlverify.cli import main
        sys.exit(main(["solve", "--prism", {str(GATHER)!r}, "--constants", "N=3,B=2",
                       *{flags!r}]))
    """))
    outcome = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                             timeout=120)
    assert message in one_line(outcome)
    pid = int(outcome.stdout)
    deadline = time.monotonic() + 30
    while not exited(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert exited(pid)


def test_the_build_budget_holds_for_the_early_builder():
    outcome = command("solve", "--prism", str(GATHER), "--constants", "N=10,B=100000",
                      "--spec", "F[0,100] success > 0.5", "--memory-budget", "256MiB")
    assert re.search(r"memory budget of 256\.0 MiB.*--memory-budget", one_line(outcome))


def test_a_command_that_loads_nothing_exits_at_once():
    outcome = command("solve", "--prism", str(GATHER), "--help")
    assert outcome.returncode == 0 and "--prism" in outcome.stdout



def test_the_script_leaves_fast_but_runs_exit_handlers_and_waits_for_threads(tmp_path):
    """The script exits without the interpreter's teardown (stlverify.command._leave): the
    output and the exit handlers still come, and a thread still running keeps it to the
    normal exit, which waits for the thread."""
    script = tmp_path / "probe.py"
    script.write_text(textwrap.dedent(f"""
        import atexit, sys, threading, time
        from pathlib import Path
        folder = Path({str(tmp_path)!r})
        atexit.register(lambda: (folder / "handler").write_text("ran"))
        if sys.argv[1] == "thread":
            def late():
                time.sleep(0.5)
                (folder / "thread").write_text("done")
            threading.Thread(target=late).start()
        sys.argv = ["stlverify", "solve", "--grid", "6x6", "--spec",
                    "F[0,6] G[0,1] (x>4 & y>4)", "--init", "1.5,1.5", "--json"]
        from stlverify.command import main
        sys.exit(main())
    """))
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.solve import max_satisfaction

    world = GridWorld(6, 6)
    here = max_satisfaction(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    for mode in ("alone", "thread"):
        outcome = subprocess.run([sys.executable, str(script), mode], capture_output=True,
                                 text=True, timeout=120)
        assert outcome.returncode == 0, outcome.stderr
        # the whole JSON arrived: the answer this process computes
        assert json.loads(outcome.stdout)["probability"] == here.probability
        assert (tmp_path / "handler").read_text() == "ran"
        (tmp_path / "handler").unlink()
    assert (tmp_path / "thread").read_text() == "done"
