"""Scaling of exact backward induction, and the same problems in Storm, timed in one run.

Usage::

    python benchmarks/bench_solve.py            # the table, plus Storm if stormpy is installed
    python benchmarks/bench_solve.py --quick    # a few small sizes
    python benchmarks/bench_solve.py --markdown docs/benchmarks.md   # also write the table
    python benchmarks/bench_solve.py --reachable   # only the long-horizon patrolling table

Every configuration runs in a fresh subprocess so that its peak memory (``ru_maxrss``) is its
own. The problem is the paper's patrolling specification stretched over a larger grid,
``G[0,50] (F[0,h] A & F[0,h] B)`` with A and B the paper's cells, from (1.5, 1.5), so a time
layer of the product has ``side² · (h + 1)²`` states. "stlverify" is ``max_satisfaction``
end to end (product, precomputation, backward induction), numba's kernel already loaded,
which computes only the rows the initial state reaches with Φ undecided; "every state" is the
same with ``every_state=True``, every product state of every layer (the optimum from all
initial states at once); peak memory is the larger of the two;
"Storm" is export of the unrolled product to DRN + ``build_model_from_drn`` + sound value
iteration to 1e-12 — the same problem, the two values compared. Ratios are of times measured
in the same run; absolute times depend on the machine and its load.

"Long horizon" is ``G[0,T] (F[0,h] A & F[0,h] B)`` with ``T = 100`` on 100 × 100 and 200 × 200
grids, where the reachable product states are a small share of the layers: it reports the
undecided product states reachable over all layers (what the solve visits), the end-to-end
time of ``max_satisfaction`` (product, forward search, backward induction, the policy table)
and the process's peak memory, with a 16 GiB budget so that the ``(T, S, M)`` policy table is
kept.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SPEC = "G[0,50] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"
FULL_GRID = [(side, h) for side in (10, 25, 50, 100) for h in (2, 5, 10, 15)]
QUICK_GRID = [(10, 2), (25, 5), (50, 10)]
STORM_FULL = [(10, 5), (25, 5), (50, 10), (100, 10)]
STORM_QUICK = [(10, 5), (25, 5)]
LONG_SPEC = "G[0,{T}] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"
LONG_GRID = [(100, 10, 100), (200, 20, 100)]
LONG_QUICK = [(50, 10, 50)]
LONG_BUDGET = 16 * 2**30


def run_one(side: int, h: int, storm: bool) -> dict:
    """Solve one configuration in this process; report times, sizes and peak memory."""
    import numpy as np

    from stlverify.mdp.gridworld import GridWorld
    from stlverify.product import exact_product
    from stlverify.solve import max_satisfaction

    world = GridWorld(side, side)
    initial = world.cell_of(1.5, 1.5)
    from stlverify.product import kernels

    warm = exact_product(GridWorld(3, 3), "G[0,2] F[0,1] x > 1")
    for threshold in (0, 10**18):  # load both compiled variants, parallel and serial
        kernels.PARALLEL_FROM = threshold
        warm.backup(np.zeros(warm.shape), compiled=True)
    kernels.PARALLEL_FROM = 5_000_000
    spec = SPEC.format(h=h)
    start = time.perf_counter()
    result = max_satisfaction(world, spec, initial)
    ours = time.perf_counter() - start
    start = time.perf_counter()
    everywhere = max_satisfaction(world, spec, initial, every_state=True)
    every_seconds = time.perf_counter() - start
    assert abs(everywhere.probability - result.probability) < 1e-12
    row = {
        "every_state_seconds": every_seconds,
        "side": side,
        "h": h,
        "product_states": result.product_states,
        "layers": result.horizon + 1,
        "probability": result.probability,
        "seconds": ours,
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }
    if storm:
        from stlverify.mdp.io import export_drn
        from stlverify.storm import check_drn
        from stlverify.solve.unrolled import unrolled_product

        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "product.drn"
            start = time.perf_counter()
            unrolled = unrolled_product(world, spec, initial)
            counts = export_drn(unrolled.mdp, path, unrolled.labels)
            exported = time.perf_counter() - start
            checked = check_drn(path)
        row.update(
            unrolled_states=counts.states,
            unrolled_transitions=counts.transitions,
            storm_export_seconds=exported,
            storm_build_seconds=checked.build_seconds,
            storm_check_seconds=checked.check_seconds,
            storm_seconds=exported + checked.build_seconds + checked.check_seconds,
            storm_probability=checked.value,
            difference=abs(checked.value - result.probability),
        )
        row["ratio"] = row["storm_seconds"] / ours
    return row


def run_long(side: int, h: int, T: int) -> dict:
    """One long-horizon configuration in this process: time, peak memory, reachable states."""
    import numpy as np

    from stlverify.mdp.gridworld import GridWorld
    from stlverify.product import exact_product
    from stlverify.solve import max_satisfaction

    world = GridWorld(side, side)
    initial = world.cell_of(1.5, 1.5)
    spec = LONG_SPEC.format(h=h, T=T)
    # load the compiled kernels (numba's disk cache) beforehand, in every version
    warm = exact_product(GridWorld(6, 6), LONG_SPEC.format(h=2, T=3))
    warm.backup(np.zeros(warm.shape), compiled=True)
    try:
        from stlverify.solve.reachable import reachable_satisfaction
    except ImportError:  # a version before the reachable solve
        reachable_satisfaction = None
    else:
        reachable_satisfaction(warm, warm.initial_state(0), compiled=True)
    start = time.perf_counter()
    result = max_satisfaction(world, spec, initial, memory_budget=LONG_BUDGET)
    seconds = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    row = {
        "side": side, "h": h, "T": T, "probability": result.probability, "seconds": seconds,
        "peak_mib": peak, "reserved_mib": result.memory_bytes / 2**20,
        "product_states": result.product_states, "layers": result.horizon + 1,
        "policy_kept": result.policy is not None,
    }
    if reachable_satisfaction is None:
        return row
    product = exact_product(world, spec, LONG_BUDGET)
    reached = reachable_satisfaction(product, product.initial_state(initial))
    row["reachable_states"] = reached.reachable_states
    row["widest_layer"] = max(reached.layer_sizes)
    return row


def long_table(rows: list[dict]) -> str:
    lines = [
        ("| grid | h | T | product states per layer × layers | reachable undecided (all layers) "
         "| widest layer | Pmax | time (s) | peak memory (MiB) |"),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['side']}² | {row['h']} | {row['T']} | {row['error']} "
                         "| | | | | |")
            continue
        lines.append(
            f"| {row['side']}×{row['side']} | {row['h']} | {row['T']} | "
            f"{row['product_states']:,} × {row['layers']} | {row.get('reachable_states', 0):,} | "
            f"{row.get('widest_layer', 0):,} | {row['probability']:.9f} | "
            f"{row['seconds']:.2f} | {row['peak_mib']:.0f} |"
        )
    return "\n".join(lines)


def measure_long(side: int, h: int, T: int) -> dict:
    done = subprocess.run(
        [sys.executable, __file__, "--long", str(side), str(h), str(T)],
        capture_output=True, text=True, check=False,
    )
    if done.returncode != 0:
        return {"side": side, "h": h, "T": T, "error": done.stderr.strip().splitlines()[-1]}
    return json.loads(done.stdout)


def measure(side: int, h: int, storm: bool) -> dict:
    done = subprocess.run(
        [sys.executable, __file__, "--one", str(side), str(h)] + (["--storm"] if storm else []),
        capture_output=True, text=True, check=False,
    )
    if done.returncode != 0:
        return {"side": side, "h": h, "error": done.stderr.strip().splitlines()[-1]}
    return json.loads(done.stdout)


def scaling_table(rows: list[dict]) -> str:
    lines = [
        "| grid | h | product states per layer | layers | Pmax | time (s) | time, every state (s) "
        "| peak memory (MiB) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['side']}² | {row['h']} | — | — | — | {row['error']} | — | — |")
            continue
        lines.append(
            f"| {row['side']}×{row['side']} | {row['h']} | {row['product_states']:,} | "
            f"{row['layers']} | {row['probability']:.9f} | {row['seconds']:.3f} | "
            f"{row['every_state_seconds']:.2f} | {row['peak_mib']:.0f} |"
        )
    return "\n".join(lines)


def storm_table(rows: list[dict]) -> str:
    lines = [
        "| grid | h | unrolled states | transitions | stlverify (s) | Storm export + build + "
        "check (s) | ratio | abs. difference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        if "error" in row:
            lines.append(f"| {row['side']}² | {row['h']} | {row['error']} | | | | | |")
            continue
        lines.append(
            f"| {row['side']}×{row['side']} | {row['h']} | {row['unrolled_states']:,} | "
            f"{row['unrolled_transitions']:,} | {row['seconds']:.3f} | "
            f"{row['storm_export_seconds']:.2f} + {row['storm_build_seconds']:.2f} + "
            f"{row['storm_check_seconds']:.2f} = {row['storm_seconds']:.2f} | "
            f"{row['ratio']:.1f}× | {row['difference']:.1e} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--markdown", metavar="PATH", help="also write the tables here")
    parser.add_argument("--one", nargs=2, type=int, help=argparse.SUPPRESS)
    parser.add_argument("--storm", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--long", nargs=3, type=int, help=argparse.SUPPRESS)
    parser.add_argument("--reachable", action="store_true",
                        help="only the long-horizon table")
    args = parser.parse_args()
    if args.one:
        print(json.dumps(run_one(*args.one, storm=args.storm)))
        return
    if args.long:
        print(json.dumps(run_long(*args.long)))
        return
    long_rows = []
    for side, h, T in LONG_QUICK if args.quick else LONG_GRID:
        long_rows.append(measure_long(side, h, T))
        print(json.dumps(long_rows[-1]), file=sys.stderr)
    long_text = "## Long horizon: the reachable product states only\n\n" + long_table(long_rows)
    if args.reachable:
        print(long_text)
        if args.markdown:
            Path(args.markdown).write_text(long_text + "\n")
        return
    try:
        import stormpy  # noqa: F401
        have_storm = True
    except ImportError:
        have_storm = False
    grid = QUICK_GRID if args.quick else FULL_GRID
    rows = []
    for side, h in grid:
        rows.append(measure(side, h, storm=False))
        print(json.dumps(rows[-1]), file=sys.stderr)
    text = "## Exact backward induction: scaling\n\n" + scaling_table(rows) + "\n"
    if have_storm:
        storm_rows = []
        for side, h in STORM_QUICK if args.quick else STORM_FULL:
            storm_rows.append(measure(side, h, storm=True))
            print(json.dumps(storm_rows[-1]), file=sys.stderr)
        text += "\n## Against Storm, same run\n\n" + storm_table(storm_rows) + "\n"
    else:
        text += "\n(stormpy is not installed: pip install 'stlverify[storm]' for the comparison)\n"
    text += "\n" + long_text + "\n"
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text)


if __name__ == "__main__":
    main()
