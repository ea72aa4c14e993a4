"""The linear programs' memory estimate bounds their peak, measured as RSS of a child process.

HiGHS allocates in C++, where tracemalloc cannot see, so each measurement runs in a fresh
Python process: it loads cvxpy and HiGHS and solves a tiny program (their one-off costs), then
resets its peak resident set to the current one (``/proc/self/clear_refs``), builds and solves
the instance under the given budget, and reports how far the peak (``VmHWM``) grew. The estimate comes from a dry
run here (``result.memory_bytes``); the child runs a few per cent above it, and just below it
(refused before anything is built).
"""

import json
import subprocess
import sys
import textwrap

import pytest

from stlverify.mdp.gridworld import GridWorld
from stlverify.solve.lp import max_expected_reward_lp, max_satisfaction_lp

CHILD = textwrap.dedent(
    """
    import json, sys
    from stlverify.errors import SizeError
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.solve.lp import max_expected_reward_lp, max_satisfaction_lp

    problem, side, spec, x, y, budget = sys.argv[1:]
    solve = max_satisfaction_lp if problem == "satisfaction" else max_expected_reward_lp
    extra = {} if problem == "satisfaction" else {"beta": 2.0}
    tiny = GridWorld(4, 4)
    solve(tiny, "F[0,3] G[0,1] (x>2 & y>2)", initial=0, **extra)  # cvxpy and HiGHS loaded
    world = GridWorld(int(side), int(side))
    start = world.cell_of(float(x), float(y))

    def status(field):
        with open("/proc/self/status") as lines:
            return next(int(line.split()[1]) * 1024 for line in lines if line.startswith(field))

    with open("/proc/self/clear_refs", "w") as clear:
        clear.write("5")  # the peak resident set (VmHWM) restarts from the current one
    before = status("VmRSS:")
    assert status("VmHWM:") - before < 2**20
    try:
        result = solve(world, spec, initial=start, memory_budget=int(budget), **extra)
        outcome = {"memory_bytes": result.memory_bytes}
    except SizeError as error:
        outcome = {"refused": str(error)}
    outcome["peak"] = status("VmHWM:") - before
    print(json.dumps(outcome))
    """
)


def child(problem, side, spec, at, budget):
    completed = subprocess.run(
        [sys.executable, "-c", CHILD, problem, str(side), spec, *map(str, at), str(budget)],
        capture_output=True, text=True, check=True,
    )
    return json.loads(completed.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
@pytest.mark.parametrize("problem", ["satisfaction", "reward"])
def test_the_lp_estimate_bounds_the_peak_resident_set(problem):
    side, spec, at = 20, "F[0,12] G[0,3] (x>15 & y>15)", (10.5, 10.5)
    world = GridWorld(side, side)
    start = world.cell_of(*at)
    if problem == "satisfaction":
        dry = max_satisfaction_lp(world, spec, start)
    else:
        dry = max_expected_reward_lp(world, spec, 2.0, start)
    estimate = dry.memory_bytes
    assert 2**24 < estimate < 2**28  # tens of MB: the solver's share is measurable
    near = child(problem, side, spec, at, int(estimate * 1.05))
    assert near["memory_bytes"] == estimate
    assert near["peak"] <= estimate
    below = child(problem, side, spec, at, estimate - 1)
    assert "linear program" in below["refused"]
    assert below["peak"] < near["peak"] / 2  # refused before the program was built
