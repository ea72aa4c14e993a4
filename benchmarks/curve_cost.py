"""What an exact learning curve costs: ``stlverify learn`` with and without ``--curve``.

Usage::

    python benchmarks/curve_cost.py                       # 20 seeds, the paper's schedule
    python benchmarks/curve_cost.py --learning-rate 0.1   # a constant rate: the policy moves
    python benchmarks/curve_cost.py --seeds 3 --in-process-only

The problem is case study 2 with h = 4, ``G[0,12] (F[0,4] A & F[0,4] B)`` on the paper's 6 × 6
grid from (1.5, 1.5), learned on the F-MDP for 10 000 episodes with β = 50 (issue 21's target:
50 checkpoints add at most 20 % to the ``learn`` command's wall time, for each of 20 seeds).
For each seed the command runs as a fresh process, ``stlverify learn ... --json`` and the
same with ``--curve OUT.csv --checkpoints 50``, in alternating order, ``--repeats`` times
each (3 by default); the ratio of their fastest wall times is printed per seed, with the
largest, and the ratio of the two commands' least CPU times (user + system), which a shared
machine's load distorts less. (On a loaded machine one run of a 2 s process varies by ±30 %:
the fastest of a few runs is what the command costs when it is not preempted.) Beside it the same two commands run in this
process (``stlverify.cli.main``, everything loaded and compiled already), which leaves out the
start-up both share and so is the stricter ratio. The curve file is checked to have 50 rows
and its last value to be the run's ``pr_exact``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

SPEC = "G[0,12] (F[0,4] (x>1 & x<2 & y>3 & y<4) & F[0,4] (x>2 & x<3 & y>2 & y<3))"
TARGET = 1.20


def command(seed: int, learning_rate: float | None, curve: str | None) -> list[str]:
    argv = ["learn", "--spec", SPEC, "--grid", "6x6", "--init", "1.5,1.5", "--episodes",
            "10000", "--beta", "50", "--seed", str(seed), "--json"]
    if learning_rate is not None:
        argv += ["--learning-rate", str(learning_rate)]
    if curve is not None:
        argv += ["--curve", curve, "--checkpoints", "50"]
    return argv


def check_curve(path: str, report: dict) -> None:
    with open(path, newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 50, len(rows)
    assert float(rows[-1]["value"]) == report["pr_exact"]


def in_process(argv: list[str]) -> tuple[float, dict]:
    from stlverify.cli import main

    out = io.StringIO()
    start = time.perf_counter()
    with contextlib.redirect_stdout(out):
        status = main(argv)
    seconds = time.perf_counter() - start
    assert status == 0
    return seconds, json.loads(out.getvalue())


def as_process(argv: list[str]) -> tuple[float, dict, float]:
    """Wall seconds, the JSON printed, and the child's CPU seconds (user + system)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "stlverify", *argv], capture_output=True,
                          text=True, check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, json.loads(done.stdout), cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--learning-rate", type=float, default=None,
                        help="a constant rate instead of the paper's 0.95^k")
    parser.add_argument("--in-process-only", action="store_true")
    parser.add_argument("--repeats", type=int, default=3,
                        help="fresh processes per command and seed; the fastest is taken")
    args = parser.parse_args()
    folder = tempfile.mkdtemp(prefix="curve-cost-")
    curve = os.path.join(folder, "curve.csv")
    in_process(command(0, args.learning_rate, None))  # load and compile once
    in_process(command(0, args.learning_rate, curve))
    print(f"case study 2, h = 4, 10 000 episodes, 50 checkpoints; learning rate "
          f"{args.learning_rate if args.learning_rate is not None else '0.95^k (paper)'}")
    print(f"{'seed':>4} {'process s':>10} {'+curve s':>9} {'ratio':>6} {'CPU ratio':>9}   "
          f"{'in-process s':>12} {'+curve s':>9} {'ratio':>6}  {'final value':>11}")
    process_ratios, cpu_ratios, inner_ratios = [], [], []
    for seed in range(args.seeds):
        inner = []
        for extra in ((None, curve) if seed % 2 == 0 else (curve, None)):
            inner.append((extra, in_process(command(seed, args.learning_rate, extra))))
        plain = next(r for e, r in inner if e is None)
        with_curve = next(r for e, r in inner if e is not None)
        check_curve(curve, with_curve[1])
        inner_ratios.append(with_curve[0] / plain[0])
        cells = ["", "", "", ""]
        if not args.in_process_only:
            walls, cpus = {True: [], False: []}, {True: [], False: []}
            for repeat in range(args.repeats):
                order = (None, curve) if (seed + repeat) % 2 == 0 else (curve, None)
                for extra in order:
                    wall, report, cpu = as_process(command(seed, args.learning_rate, extra))
                    walls[extra is None].append(wall)
                    cpus[extra is None].append(cpu)
                    if extra is not None:
                        check_curve(curve, report)
            timed = {plain: (min(walls[plain]), None, min(cpus[plain])) for plain in walls}
            ratio = timed[False][0] / timed[True][0]
            process_ratios.append(ratio)
            cpu_ratios.append(timed[False][2] / timed[True][2])
            cells = [f"{timed[True][0]:10.3f}", f"{timed[False][0]:9.3f}", f"{ratio:6.3f}",
                     f"{cpu_ratios[-1]:9.3f}"]
        print(f"{seed:4d} {cells[0]:>10} {cells[1]:>9} {cells[2]:>6} {cells[3]:>9}   "
              f"{plain[0]:12.3f} "
              f"{with_curve[0]:9.3f} {inner_ratios[-1]:6.3f}  {with_curve[1]['pr_exact']:11.6f}")
    if process_ratios:
        worst = max(process_ratios)
        print(f"whole process: largest ratio {worst:.3f} (median "
              f"{statistics.median(process_ratios):.3f}); target <= {TARGET:.2f}: "
              f"{'met' if worst <= TARGET else 'NOT met'}")
        worst = max(cpu_ratios)
        print(f"whole process, CPU time (what a quiet machine's wall time would be): largest "
              f"ratio {worst:.3f} (median {statistics.median(cpu_ratios):.3f}); target <= "
              f"{TARGET:.2f}: {'met' if worst <= TARGET else 'NOT met'}")
    print(f"in process: largest ratio {max(inner_ratios):.3f} (median "
          f"{statistics.median(inner_ratios):.3f})")


if __name__ == "__main__":
    main()
