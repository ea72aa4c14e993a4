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
    command.add_argument(
        "--on", default=None,
        help="what to learn on, comma-separated: fmdp, tau, automaton (the compiled monitor, "
        "reward 1 at acceptance, any bounded formula); default fmdp,tau in the paper's "
        "fragment, automaton outside it")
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
    command.add_argument(
        "--curve", metavar="OUT.csv",
        help="also record each run's exact learning curve and write them all to one CSV, "
        "columns seed, episode, steps, value, pmax, regret, memory, key (docs/learning.md, "
        "\"Learning curves\")")
    command.add_argument(
        "--checkpoints", type=int, default=None, metavar="K",
        help="checkpoints of --curve: episodes EPISODES/K, 2 EPISODES/K, ... EPISODES (50)")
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
    checkpoints = _checkpoints(args)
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
        if args.on is not None:
            raise UsageError("--figure-2b learns on the F-MDP and the tau-MDP; it takes no --on")
        runs = figure_2b_runs(args.runs, args.episodes, args.first_seed)
        if checkpoints:
            import dataclasses

            runs = [dataclasses.replace(run, checkpoints=checkpoints) for run in runs]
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
        memories = _memories(args.on, formula)
        runs = []
        for memory in memories:  # β only where the reward has it (not on the compiled monitor)
            runs += plan(
                spec=str(formula), initial=initial,
                seed=range(args.first_seed, args.first_seed + args.runs),
                episodes=args.episodes, memory=memory,
                beta=None if memory == "automaton" else args.beta,
                learning_rate={"kind": "constant", "value": TUNED_LEARNING_RATE},
                epsilon={"kind": "linear", "start": TUNED_EPSILON[0], "end": TUNED_EPSILON[1]},
                checkpoints=checkpoints,
                **({"grid": (mdp.nx, mdp.ny)} if path is None else {
                    "model": path, "model_format": model_format,
                    "constants": args.constants}),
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
    report = {
        "runs": len(results),
        "executor": executor,
        "out": args.out,
        "model": args.model or args.prism or args.jani,
        "summary": summary(results),
    }
    if args.curve is not None:
        from stlverify.sweep.tables import episodes_to_rows, write_sweep_curves

        try:
            rows = write_sweep_curves(args.curve, results)
        except OSError as error:
            raise UsageError(f"--curve: cannot write {args.curve}: {error.strerror or error}"
                             ) from None
        report.update(curve=args.curve, curve_rows=rows, checkpoints=checkpoints,
                      episodes_to_epsilon=EPSILON_TO,
                      episodes_to=episodes_to_rows(results, EPSILON_TO))
    return report


#: The ε of the episodes-to-ε that ``sweep --curve`` reports per run.
EPSILON_TO = 0.05


def _checkpoints(args: argparse.Namespace) -> int:
    """The checkpoints of each run's curve (0: none), after checking --curve's path."""
    if args.curve is None:
        if args.checkpoints is not None:
            raise UsageError("--checkpoints: it places the checkpoints of --curve; give --curve")
        return 0
    checkpoints = 50 if args.checkpoints is None else args.checkpoints
    if not 1 <= checkpoints <= args.episodes:
        raise UsageError(f"--checkpoints: expected 1..{args.episodes} (at most one checkpoint "
                         f"an episode), got {checkpoints}")
    from stlverify.files import output_file

    output_file(args.curve, "--curve")
    return checkpoints


def _memories(on: str | None, formula) -> list[str]:
    """--on as a list of memories; by default the paper's two in its fragment, else automaton."""
    from stlverify.errors import FragmentError
    from stlverify.product import as_decomposition
    from stlverify.sweep import MEMORIES

    try:
        as_decomposition(formula)
        inside = True
    except FragmentError as error:
        inside, reason = False, error
    if on is None:
        return ["fmdp", "tau"] if inside else ["automaton"]
    memories = [part.strip() for part in on.split(",") if part.strip()]
    for memory in memories:
        if memory not in MEMORIES:
            raise UsageError(f"--on: memory: expected one of {MEMORIES} (comma-separated), "
                             f"got {memory!r}")
        if memory != "automaton" and not inside:
            raise UsageError(f"--on {memory}: the paper's construction for its fragment, and "
                             f"{formula} is outside it ({reason}); use --on automaton")
    if not memories or len(set(memories)) != len(memories):
        raise UsageError(f"--on: expected distinct memories among {', '.join(MEMORIES)}, "
                         f"got {on!r}")
    return memories


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify sweep`` prints without ``--json``."""
    lines = [f"{result['runs']} runs on the {result['executor']} executor"]
    for row in result["summary"]:
        lines.append("  " + ", ".join(f"{key} {value}" for key, value in row.items()))
    if "curve" in result:
        within = [row for row in result["episodes_to"] if row["episodes_to"] is not None]
        lines.append(f"  learning curves: {result['checkpoints']} checkpoints a run, "
                     f"{result['curve_rows']} rows in {result['curve']}; "
                     f"{len(within)} of {len(result['episodes_to'])} runs within "
                     f"{result['episodes_to_epsilon']:g} of Pmax at the end")
    return "\n".join(lines)
