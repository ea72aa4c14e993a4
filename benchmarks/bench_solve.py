"""Scaling of exact backward induction, and the same problems in Storm, timed in one run.

Usage::

    python benchmarks/bench_solve.py            # the table, plus Storm if stormpy is installed
    python benchmarks/bench_solve.py --quick    # a few small sizes
    python benchmarks/bench_solve.py --markdown docs/benchmarks.md   # also write the table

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
    args = parser.parse_args()
    if args.one:
        print(json.dumps(run_one(*args.one, storm=args.storm)))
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
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text)


if __name__ == "__main__":
    main()
