"""``stlverify sweep``: many independent learning runs on a local pool or a Dask cluster."""

from __future__ import annotations

import argparse
import math
import os
from typing import Any

from stlverify.cli.common import add_limits, load_world, memory_budget, parse_spec
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``sweep`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "sweep",
        help="many independent learning runs on a local pool or a Dask cluster",
        description="Run R independent Q-learning runs (seeds x parameters), each judged by "
        "its exact satisfaction probability, on a local process pool (default) or a Dask "
        "cluster. Results are journalled as they finish (OUT.jsonl) and a rerun with the same "
        "--out resumes without redoing finished runs; the table goes to OUT.csv and OUT.json. "
        "A journal that holds runs of other parameters is refused unless --append.",
    )
    what = command.add_mutually_exclusive_group(required=True)
    what.add_argument("--figure-2b", action="store_true",
                      help="the paper's Fig. 2b: case study 2, h = 2, F-MDP and tau-MDP")
    what.add_argument("--spec", help="the STL formula, on --grid or --model")
    where = command.add_mutually_exclusive_group()
    where.add_argument("--grid", metavar="NXxNY", help="grid world (default 6x6)")
    where.add_argument("--model", metavar="FILE", help="a JSON model file instead of a grid")
    where.add_argument("--prism", metavar="FILE",
                       help="a PRISM program (mdp or dtmc), built by Storm in each worker")
    where.add_argument("--jani", metavar="FILE", help="a JANI model, built by Storm")
    command.add_argument(
        "--constants", metavar="N=V,...",
        help="PRISM/JANI only: values of the constants the file leaves undefined",
    )
    command.add_argument("--init", default=None, metavar="I",
                         help="initial state: index, or x,y on a grid (default 1.5,1.5 on a "
                         "grid, the model's initial state for --model)")
    command.add_argument("--on", default="fmdp,tau", help="memories: fmdp, tau or both")
    command.add_argument("--runs", type=int, default=75, help="seeds per configuration (75)")
    command.add_argument("--first-seed", type=int, default=0)
    command.add_argument("--episodes", type=int, default=10_000)
    command.add_argument("--beta", type=float, default=50.0)
    command.add_argument("--executor", choices=("local", "dask", "serial"), default="local")
    command.add_argument("--scheduler", metavar="ADDRESS",
                         help="a Dask scheduler address scheme://host:port "
                         "(implies --executor dask)")
    command.add_argument("--workers", type=int, default=None)
    command.add_argument("--out", metavar="PATH", help="journal and table stem")
    command.add_argument("--append", action="store_true",
                         help="add to an --out journal that holds runs of other parameters")
    add_limits(command)
    command.add_argument("--histogram", action="store_true", help="also draw Fig. 2b")
    command.add_argument("--no-progress", action="store_true")
    command.add_argument("--json", action="store_true", help="print one JSON object")
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify sweep`` on the parsed `args`: the result, ready for JSON."""
    from stlverify.experiments.case_studies import (
        TUNED_EPSILON,
        TUNED_LEARNING_RATE,
        figure_2b_runs,
    )
    from stlverify.sweep import plan, run_sweep, summary
    from stlverify.sweep.executors import check_scheduler_address
    from stlverify.sweep.journal import output_paths

    # everything the user typed is checked before anything is planned, run or written
    for flag, value, low in (("--runs", args.runs, 1), ("--episodes", args.episodes, 1),
                             ("--first-seed", args.first_seed, 0),
                             ("--workers", args.workers, 1)):
        if value is not None and value < low:
            bound = "a positive" if low == 1 else "a non-negative"
            raise UsageError(f"{flag}: expected {bound} integer, got {value}")
    if not (math.isfinite(args.beta) and args.beta > 0):
        raise UsageError(f"--beta: expected a positive finite number, got {args.beta}")
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler, "--scheduler")
    if args.out is not None:
        output_paths(args.out, option="--out", histogram=args.histogram)
    elif args.histogram or args.append:
        raise UsageError(f"{'--histogram' if args.histogram else '--append'} needs --out")
    if args.figure_2b:
        if (args.grid is not None or args.model is not None or args.prism is not None
                or args.jani is not None or args.init is not None):
            raise UsageError("--figure-2b is the paper's 6x6 grid from (1.5, 1.5); it takes no "
                             "--grid, --model, --prism, --jani or --init")
        if args.constants is not None:
            raise UsageError("--constants needs --prism or --jani")
        runs = figure_2b_runs(args.runs, args.episodes, args.first_seed)
    else:
        formula = parse_spec(args.spec)
        flag, path, model_format = next(
            ((flag, path, kind) for flag, path, kind in (
                ("--model", args.model, "json"), ("--prism", args.prism, "prism"),
                ("--jani", args.jani, "jani")) if path is not None),
            (None, None, "json"))
        if path is None:
            args.grid = args.grid or "6x6"
            args.init = args.init or "1.5,1.5"
        elif os.path.exists(path) and not os.path.isfile(path):
            # a device or a FIFO would be read forever (or block) by the model reader
            raise UsageError(f"{flag}: {path} is not a regular file")
        args.p_intended = 0.93  # the grid of a Run has the paper's defaults
        mdp, initial = load_world(args)
        memories = [part.strip() for part in args.on.split(",") if part.strip()]
        runs = plan(
            spec=str(formula), initial=initial,
            seed=range(args.first_seed, args.first_seed + args.runs),
            episodes=args.episodes, memory=memories, beta=args.beta,
            learning_rate={"kind": "constant", "value": TUNED_LEARNING_RATE},
            epsilon={"kind": "linear", "start": TUNED_EPSILON[0], "end": TUNED_EPSILON[1]},
            **({"grid": (mdp.nx, mdp.ny)} if path is None else {
                "model": path, "model_format": model_format, "constants": args.constants}),
        )
    executor = "dask" if args.scheduler else args.executor
    budget = memory_budget(args)
    try:
        results = run_sweep(runs, executor=executor, scheduler=args.scheduler,
                            workers=args.workers, out=args.out,
                            progress=not args.no_progress, histogram=args.histogram,
                            append=args.append, **budget)
    except OSError as error:
        if error.filename is None:
            raise UsageError(f"cannot run the sweep: {error.strerror or error}") from None
        raise UsageError(f"--out: cannot write {error.filename}: {error.strerror or error}"
                         ) from None
    return {
        "runs": len(results),
        "executor": executor,
        "out": args.out,
        "model": args.model or args.prism or args.jani,
        "summary": summary(results),
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify sweep`` prints without ``--json``."""
    lines = [f"{result['runs']} runs on the {result['executor']} executor"]
    for row in result["summary"]:
        lines.append("  " + ", ".join(f"{key} {value}" for key, value in row.items()))
    return "\n".join(lines)
