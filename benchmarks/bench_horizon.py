"""Work linear in the horizon: doubling k at most doubles the solve's time and peak memory.

Usage::

    python benchmarks/bench_horizon.py                  # k = 300 and 600, best of 3
    python benchmarks/bench_horizon.py --repeat 1       # one run each
    python benchmarks/bench_horizon.py --horizons 150,300,600
    python benchmarks/bench_horizon.py --json OUT.json  # also write every measurement

The model is the gathering robot of ``benchmarks/models/gather.prism`` with ``N = 32`` and
``B = 1``: 4 096 states, of which 3 072 are reachable from the start. The properties are an
until, ``!(x > 20 & y < 5) U[0,k] success > 0.5`` (reach the stored state while keeping out of
a corner of the field; Storm's ``Pmax=? [!(x>20 & y<5) U<=k "success"]``), and the shape
of issue 20's ``G[0,1000] (request -> F[0,20] grant)``, here
``G[0,k] (carrying > 0.5 -> F[0,10] x < 1)`` (carrying an item, be in the home column within
10 steps), which Storm cannot state as a step-bounded property; its compiled monitor has about
11 states per layer (one per pending window), whatever k.

Each run is a whole process, as a user runs it: ``stlverify solve --prism … --json``, with
the wall time from spawning to exit, the JSON's ``seconds`` (the solve after loading), and the
child's peak resident memory (``ru_maxrss`` from ``os.wait4``, taken by a small launcher so
that the benchmark's own size does not leak into it). The best of ``--repeat`` runs is kept.
For each property the script prints the ratios of consecutive horizons; doubling k must at
most double the process time, the solve's time and the peak memory (exit status 1 otherwise,
and 1 if any run failed or two horizons' values are not both in [0, 1]).

Before the one engine (issue 20) the compiled monitor's every-state induction cost
O(k² · S): an until on a 4 093-state model took 1.6 s and 842 MB at k = 300, 5.4 s and 3.0 GB
at k = 600. On the layer engine each layer holds only the monitor states reachable at its time
(one for the until), so the work is O(k · reached states), and the layers of a long window
settle (the same states under the same tables) and share their step.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
MODEL = HERE / "models" / "gather.prism"
CONSTANTS = "N=32,B=1"
PROPERTIES = {
    "until": "!(x > 20 & y < 5) U[0,{k}] success > 0.5",
    "response": "G[0,{k}] (carrying > 0.5 -> F[0,10] x < 1)",
}
#: Doubling the horizon may at most double these (the issue's target).
LIMIT = 2.0

# A child's ru_maxrss starts from the resident size of the process that spawned it, so the
# children are spawned by this small launcher, not by the benchmark process.
LAUNCHER = """
import json, os, sys, time
start = time.perf_counter()
pid = os.posix_spawnp(sys.argv[2], sys.argv[2:], os.environ)
_, status, usage = os.wait4(pid, 0)
seconds = time.perf_counter() - start
with open(sys.argv[1], "w") as out:
    json.dump({"seconds": seconds, "peak_kib": usage.ru_maxrss,
               "returncode": os.waitstatus_to_exitcode(status)}, out)
"""


def stlverify_command() -> list[str]:
    """The installed ``stlverify`` script (next to this interpreter, else on PATH)."""
    beside = Path(sys.executable).with_name("stlverify")
    found = str(beside) if beside.exists() else shutil.which("stlverify")
    if found is None:
        raise SystemExit("the stlverify command is not installed (pip install -e .)")
    return [found]


def run_process(argv: list[str]) -> dict:
    """Run a command to its end: wall seconds, the child's peak RSS (MiB), exit status, stdout."""
    with (
        tempfile.TemporaryFile("w+") as out,
        tempfile.TemporaryFile("w+") as err,
        tempfile.TemporaryDirectory() as folder,
    ):
        measured = Path(folder) / "measured.json"
        subprocess.run([sys.executable, "-c", LAUNCHER, str(measured), *argv], stdout=out,
                       stderr=err, check=True)
        usage = json.loads(measured.read_text())
        out.seek(0)
        err.seek(0)
        return {"seconds": usage["seconds"], "peak_mib": usage["peak_kib"] / 1024,
                "returncode": usage["returncode"], "stdout": out.read(), "stderr": err.read()}


def measure(name: str, k: int, repeat: int) -> dict:
    """The best of `repeat` whole-process runs of one property at horizon k."""
    spec = PROPERTIES[name].format(k=k)
    argv = [*stlverify_command(), "solve", "--prism", str(MODEL), "--constants", CONSTANTS,
            "--spec", spec, "--json"]
    best: dict | None = None
    for _ in range(repeat):  # a loop over repetitions
        run = run_process(argv)
        if run["returncode"] != 0:
            tail = run["stderr"].strip().splitlines()[-1:] or ["(no output)"]
            raise RuntimeError(f"{name} at k = {k} exited with {run['returncode']}: {tail[0]}")
        result = json.loads(run["stdout"])
        row = {"property": name, "k": k, "spec": spec, "probability": result["probability"],
               "process_seconds": run["seconds"], "solve_seconds": result["seconds"],
               "peak_mib": run["peak_mib"], "reachable_states": result["reachable_states"]}
        if best is None:
            best = row
        else:  # best of each measure
            for key in ("process_seconds", "solve_seconds", "peak_mib"):
                best[key] = min(best[key], row[key])
    assert best is not None
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--horizons", default="300,600", metavar="K,...",
                        help="horizons, ascending (300,600)")
    parser.add_argument("--repeat", type=int, default=3, metavar="N", help="best of N (3)")
    parser.add_argument("--json", metavar="OUT", help="write every measurement here")
    args = parser.parse_args(argv)
    horizons = [int(k) for k in args.horizons.split(",")]
    load = os.getloadavg()
    print(f"Machine: {os.cpu_count()} cores, load average {load[0]:.1f}, {load[1]:.1f}, "
          f"{load[2]:.1f} at the start; best of {args.repeat}; model {MODEL.name} "
          f"({CONSTANTS}).\n")
    rows, failed = [], False
    for name in PROPERTIES:  # a loop over properties
        for k in horizons:  # a loop over horizons
            try:
                rows.append(measure(name, k, args.repeat))
            except RuntimeError as error:
                print(f"FAILED: {error}")
                failed = True
    print("| property | k | Pmax | reached (t, s, m) | process (s) | solve (s) | peak (MiB) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for row in rows:
        print(f"| {row['property']} | {row['k']} | {row['probability']:.9f} | "
              f"{row['reachable_states']:,} | {row['process_seconds']:.2f} | "
              f"{row['solve_seconds']:.3f} | {row['peak_mib']:.0f} |")
    print(f"\nRatios of consecutive horizons (target: at most {LIMIT:.1f}x when k doubles):\n")
    for name in PROPERTIES:  # a loop over properties
        mine = [row for row in rows if row["property"] == name]
        for low, high in zip(mine, mine[1:]):
            factor = high["k"] / low["k"]
            ratios = {key: high[key] / low[key]
                      for key in ("process_seconds", "solve_seconds", "peak_mib")}
            ok = all(ratio <= LIMIT * factor / 2 for ratio in ratios.values())
            ok &= all(0.0 <= row["probability"] <= 1.0 for row in (low, high))
            failed |= not ok
            print(f"- {name}, k {low['k']} -> {high['k']}: process {ratios['process_seconds']:.2f}x"
                  f", solve {ratios['solve_seconds']:.2f}x, peak memory "
                  f"{ratios['peak_mib']:.2f}x: {'met' if ok else 'MISSED'}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
