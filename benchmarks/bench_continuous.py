"""Continuous stochastic systems: certified bounds on ARCH-COMP's stochastic benchmarks.

Usage::

    python benchmarks/bench_continuous.py                 # the table
    python benchmarks/bench_continuous.py --quick         # coarser partitions
    python benchmarks/bench_continuous.py --markdown OUT  # also write the table (Markdown)
    python benchmarks/bench_continuous.py --tightness     # the 1-D tightness table only

Every benchmark runs as its users pose it: one ``stlverify abstract --json`` process on a
system file of benchmarks/systems/, timed from its start to its end (interpreter start, numba's
cached kernels loaded, abstraction, both inductions), its peak memory the process's own
``ru_maxrss`` (``os.wait4``). The exact variant of each system is pinned in its file's
``description`` (dynamics, noise, inputs, domain) and here (formula, partition, initial
state). Published figures stand beside ours for orientation only: their variants, initial
sets and machines differ (see docs/continuous.md).

**Asserted** (exit 1 otherwise): on anaesthesia, from the documented initial state
(3.5, 5, 5), the certified lower bound is at least 0.99 and the whole process takes at most
120 s. Everything else is reported, not asserted.

The tightness table (``--tightness``) is tests/systems/test_tightness.py's 1-D system at
250 … 4000 cells against its quadrature of the optimal value function.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = ROOT / "benchmarks" / "systems"

ANAESTHESIA_INIT = (3.5, 5.0, 5.0)
ANAESTHESIA_LOWER = 0.99
ANAESTHESIA_SECONDS = 120.0


@dataclass(frozen=True)
class Benchmark:
    """One row of the table: a system file, a formula, a partition, an initial state."""

    name: str
    system: str
    spec: str
    cells: tuple[int, ...]
    quick_cells: tuple[int, ...]
    init: tuple[float, ...]
    published: str


SAFE_3 = "x1 > 1 & x1 < 6 & x2 > 0 & x2 < 10 & x3 > 0 & x3 < 10"


def _box(names, lo, hi) -> str:
    return " & ".join(f"{v} > {lo} & {v} < {hi}" for v in names)


BENCHMARKS = (
    Benchmark(
        "anaesthesia 3-D", "anaesthesia.json", f"G[0,10] ({SAFE_3})",
        (30, 30, 30), (30, 30, 30), ANAESTHESIA_INIT,
        "IntervalMDP.jl (ARCH-COMP25): lower bound 0.9998 on 12 x 20 x 20 cells",
    ),
    Benchmark(
        "paper's robot 2-D", "robot.json", "F[0,6] G[0,1] (x > 4 & y > 4)",
        (36, 36), (24, 24), (1.5, 1.5),
        "paper, 6 x 6 grid MDP: 0.996 (500 runs of the learned policy)",
    ),
    Benchmark(
        "building automation 4-D", "bas4d.json",
        "G[0,6] (x1 > 19.5 & x1 < 20.5 & x2 > 19.5 & x2 < 20.5)",
        (10, 10, 8, 8), (5, 5, 7, 7), (20.0, 20.0, 33.0, 33.0),
        "IntervalMDP.jl (ARCH-COMP25) uses 5 x 5 x 7 x 7 cells, 4 inputs",
    ),
    Benchmark(
        "integrator chain n = 2", "integrator2.json",
        f"G[0,5] ({_box(['x1', 'x2'], -10, 10)}) & F[5,5] ({_box(['x1', 'x2'], -8, 8)})",
        (40, 40), (20, 20), (0.0, 0.0),
        "IntervalMDP.jl (ARCH-COMP25) uses 20 cells per axis, 10 inputs",
    ),
    Benchmark(
        "integrator chain n = 3", "integrator3.json",
        f"G[0,5] ({_box(['x1', 'x2', 'x3'], -10, 10)}) & "
        f"F[5,5] ({_box(['x1', 'x2', 'x3'], -8, 8)})",
        (20, 20, 20), (12, 12, 12), (0.0, 0.0, 0.0),
        "IntervalMDP.jl (ARCH-COMP25) uses 20 cells per axis, 10 inputs",
    ),
    Benchmark(
        "Van der Pol 2-D (nonlinear)", "van_der_pol.json",
        f"({_box(['x1', 'x2'], -5, 5)}) U[0,10] "
        "(x1 > -1.2 & x1 < -0.9 & x2 > -2.9 & x2 < -2)",
        (50, 50), (30, 30), (-1.0, -1.0),
        "IntervalMDP.jl (ARCH-COMP25) uses 50 x 50 cells, 10 inputs, unbounded horizon",
    ),
)


def run_measured(arguments: list[str]) -> tuple[dict, float, int]:
    """Run ``stlverify`` in a fresh process: its JSON, wall seconds and its own peak RSS."""
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    with open(os.devnull, "wb") as devnull, \
            subprocess.Popen([sys.executable, "-m", "stlverify.cli", *arguments],
                             stdout=subprocess.PIPE, stderr=devnull, env=env) as process:
        start = time.perf_counter()
        out = process.stdout.read()
        _, status, usage = os.wait4(process.pid, 0)
        seconds = time.perf_counter() - start
        process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise RuntimeError(f"stlverify {' '.join(arguments[:3])} exited "
                           f"{process.returncode}")
    return json.loads(out), seconds, usage.ru_maxrss * 1024


def run_benchmark(bench: Benchmark, quick: bool) -> dict:
    """One row: the CLI's answer plus the process's time and peak memory."""
    cells = bench.quick_cells if quick else bench.cells
    result, seconds, peak = run_measured([
        "abstract", "--system", str(SYSTEMS / bench.system), "--spec", bench.spec,
        "--cells", ",".join(map(str, cells)), "--init", ",".join(map(str, bench.init)),
        "--json"])
    return {"name": bench.name, "lower": result["lower"], "upper": result["upper"],
            "cells": result["cells"], "inputs": result["inputs"],
            "transitions": result["transitions"], "seconds": seconds,
            "peak_mib": peak / 2**20, "published": bench.published,
            "init": bench.init, "partition": result["partition"]}


def tightness_rows(cell_counts=(250, 500, 1000, 2000, 4000)) -> list[dict]:
    """The 1-D tightness table: bounds at x0 = 5 against the quadrature, per cell count."""
    sys.path.insert(0, str(ROOT / "tests" / "systems"))
    sys.path.insert(0, str(ROOT / "src"))
    import test_tightness as reference

    from stlverify.stl.parse import parse
    from stlverify.systems import abstract, certify_system, uniform_partition

    system = reference.tightness_system()
    exact = reference.quadrature_value(reference.X0)
    rows = []
    for cells in cell_counts:
        start = time.perf_counter()
        partition = uniform_partition(system.domain, cells, parse(reference.SPEC),
                                      system.states)
        lower, upper, _ = certify_system(abstract(system, partition), reference.SPEC).at(
            [reference.X0])
        rows.append({"cells": partition.n_cells, "lower": lower, "quadrature": exact,
                     "upper": upper, "gap": upper - lower,
                     "seconds": time.perf_counter() - start})
    return rows


def markdown(rows: list[dict], tight: list[dict] | None) -> str:
    lines = []
    if rows:
        lines += ["| benchmark | x0 | cells | inputs | transitions | lower | upper | time (s) "
                  "| peak (MiB) | published |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            shape = " × ".join(map(str, r["partition"]))
            lines.append(f"| {r['name']} | {tuple(r['init'])} | {r['cells']} ({shape}) | "
                         f"{r['inputs']} | {r['transitions']:,} | {r['lower']:.6f} | "
                         f"{r['upper']:.6f} | {r['seconds']:.1f} | {r['peak_mib']:.0f} | "
                         f"{r['published']} |")
    if tight:
        lines += ["", "| cells | lower | quadrature | upper | gap | time (s) |",
                  "|---|---|---|---|---|---|"]
        for r in tight:
            lines.append(f"| {r['cells']} | {r['lower']:.6f} | {r['quadrature']:.6f} | "
                         f"{r['upper']:.6f} | {r['gap']:.4f} | {r['seconds']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="coarser partitions")
    parser.add_argument("--markdown", default=None, help="also write the tables here")
    parser.add_argument("--tightness", action="store_true", help="only the tightness table")
    parser.add_argument("--only", default=None, help="only benchmarks whose name has this")
    args = parser.parse_args(argv)
    rows = []
    failed = False
    if not args.tightness:
        for bench in BENCHMARKS:
            if args.only and args.only not in bench.name:
                continue
            row = run_benchmark(bench, args.quick)
            rows.append(row)
            print(f"{row['name']:30s} lower {row['lower']:.6f} upper {row['upper']:.6f} "
                  f"cells {row['cells']:>7} transitions {row['transitions']:>11,} "
                  f"{row['seconds']:6.1f} s {row['peak_mib']:6.0f} MiB   "
                  f"[{row['published']}]", flush=True)
            if bench.system == "anaesthesia.json":
                ok = row["lower"] >= ANAESTHESIA_LOWER and row["seconds"] <= ANAESTHESIA_SECONDS
                print(f"  anaesthesia from {ANAESTHESIA_INIT}: lower {row['lower']:.6f} "
                      f">= {ANAESTHESIA_LOWER} and {row['seconds']:.1f} s <= "
                      f"{ANAESTHESIA_SECONDS:.0f} s: {'holds' if ok else 'FAILS'}", flush=True)
                failed |= not ok
    tight = None
    if args.tightness or not args.quick:
        tight = tightness_rows((250, 1000) if args.quick else (250, 500, 1000, 2000, 4000))
        for r in tight:
            print(f"tightness {r['cells']:>5} cells: [{r['lower']:.6f}, {r['upper']:.6f}] "
                  f"quadrature {r['quadrature']:.6f} gap {r['gap']:.4f} "
                  f"{r['seconds']:.1f} s", flush=True)
    if args.markdown:
        Path(args.markdown).write_text(markdown(rows, tight))
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
