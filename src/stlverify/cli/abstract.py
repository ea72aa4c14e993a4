"""``stlverify abstract``: certified bounds and a controller for a continuous stochastic system."""

from __future__ import annotations

import argparse
import time
from typing import Any

from stlverify.cli.common import add_limits, memory_budget, parse_spec
from stlverify.errors import UsageError

__all__ = ["add", "render", "run", "parse_numbers"]


def parse_numbers(text: str, flag: str, kind: type = float) -> list:
    """``1,2.5,3`` -> numbers (``kind`` int or float), or a one-line UsageError naming `flag`."""
    import math

    parts = text.split(",")
    if len(parts) > 64:
        raise UsageError(f"{flag}: expected at most 64 comma-separated numbers")
    values = []
    for part in parts:
        try:
            value = kind(part.strip())
        except ValueError:
            raise UsageError(f"{flag}: expected comma-separated {'whole numbers' if kind is int else 'numbers'}, "
                             f"got {text!r:.60}") from None
        if kind is float and not math.isfinite(value):
            raise UsageError(f"{flag}: expected finite numbers, got {text!r:.60}")
        values.append(value)
    return values


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``abstract`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "abstract",
        help="certified Pr[spec] bounds and a controller for a continuous stochastic system",
        description="Abstract a system x+ = f(x, u) + w (a JSON system file, docs/continuous.md) "
        "into an interval MDP over a rectilinear partition and run robust backward induction "
        "with the formula's monitor: a lower bound attained by the returned controller from "
        "every point of the initial cell, and an upper bound no controller beats.",
    )
    command.add_argument("--system", required=True, metavar="FILE", help="the system file")
    command.add_argument("--spec", required=True, help="the STL formula (axis-aligned predicates)")
    command.add_argument("--cells", required=True, metavar="N1,N2,...",
                         help="cells per axis of the uniform partition (thresholds are added)")
    command.add_argument("--init", required=True, metavar="x1,x2,...", help="the initial state")
    command.add_argument("--refine-to", type=float, default=None, metavar="GAP",
                         help="split slabs until upper - lower at --init is at most GAP")
    command.add_argument("--max-cells", type=int, default=None, metavar="N",
                         help="cell budget of the refinement (default 4 x the initial cells)")
    command.add_argument("--intervals", choices=("decoupled", "joint"), default="decoupled",
                         help="per-axis (decoupled, default) or joint transition intervals")
    command.add_argument("--tolerance", type=float, default=None, metavar="EPS",
                         help="mass per step a row may trim into the sink (default 1e-9)")
    command.add_argument("--controller", default=None, metavar="OUT.json",
                         help="write the controller file (stlverify-controller/1)")
    command.add_argument("--figure", default=None, metavar="OUT.png",
                         help="for a 2-D system: partition, lower bounds, inputs at t = 0 and "
                         "a few simulated runs")
    command.add_argument("--executor", choices=("serial", "dask"), default="serial",
                         help="where the transition bounds are computed (same result)")
    command.add_argument("--seed", type=int, default=0, help="seed of the figure's runs")
    command.add_argument("--json", action="store_true", help="print one JSON object")
    add_limits(command)
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify abstract`` on the parsed `args`: the result, ready for JSON."""
    start = time.perf_counter()
    from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
    from stlverify.files import output_file

    for path, flag in ((args.controller, "--controller"), (args.figure, "--figure")):
        if path is not None:
            output_file(path, flag)
    if args.refine_to is not None and not 0 <= args.refine_to <= 1:
        raise UsageError(f"--refine-to: expected a number in [0, 1], got {args.refine_to!r}")
    if args.max_cells is not None and args.refine_to is None:
        raise UsageError("--max-cells: only with --refine-to")
    cells = parse_numbers(args.cells, "--cells", int)
    x0 = parse_numbers(args.init, "--init")
    formula = parse_spec(args.spec)

    from stlverify.systems.system import load_system

    system = load_system(args.system, max_input_size=args.max_input_size)  # before numba loads
    from stlverify.systems.abstraction import DEFAULT_TOLERANCE, abstract, estimate_bytes
    from stlverify.systems.induction import certify_system
    from stlverify.systems.partition import axis_thresholds, check_cells, uniform_partition

    if len(x0) != system.n_states:
        raise UsageError(f"--init: expected {system.n_states} coordinates "
                         f"({','.join(system.states)}), got {len(x0)}")
    if len(cells) == 1:
        cells = cells * system.n_states
    check_cells(tuple(cells), system.n_states)
    axis_thresholds(formula, system.states)  # refuses a predicate that is not axis-aligned
    limit = memory_budget(args).get("memory_budget", DEFAULT_MEMORY_BUDGET)
    tolerance = DEFAULT_TOLERANCE if args.tolerance is None else args.tolerance
    partition = uniform_partition(system.domain, tuple(cells), formula, system.states,
                                  memory_budget=limit)
    MemoryBudget(limit).reserve(estimate_bytes(system, partition, tolerance=tolerance),
                                f"the abstraction of {partition.n_cells} cells x "
                                f"{system.n_inputs} inputs")
    rounds = 0
    if args.refine_to is not None:
        from stlverify.systems.refine import refine

        max_cells = args.max_cells if args.max_cells is not None else 4 * partition.n_cells
        refined = refine(system, formula, partition, x0, gap=args.refine_to,
                         max_cells=max_cells, intervals=args.intervals, tolerance=tolerance,
                         memory_budget=limit)
        model, result, rounds = refined.model, refined.result, refined.rounds
    else:
        model = abstract(system, partition, tolerance=tolerance, memory_budget=limit,
                         executor=args.executor)
        result = certify_system(model, formula, intervals=args.intervals, memory_budget=limit)
    lower, upper, cell = result.at(x0)
    if args.controller is not None:
        from stlverify.systems.controller import write_controller

        write_controller(result, args.controller)
    if args.figure is not None:
        _figure(args, system, result, x0)
    return {
        "system": args.system,
        "spec": str(formula),
        "init": x0,
        "cell": cell,
        "lower": lower,
        "upper": upper,
        "gap": upper - lower,
        "cells": model.partition.n_cells,
        "partition": list(model.partition.shape),
        "inputs": system.n_inputs,
        "transitions": model.n_transitions,
        "intervals": args.intervals,
        "monitor_states": result.monitor.n_states,
        "horizon": result.horizon,
        "refinement_rounds": rounds,
        "abstraction_bytes": model.nbytes,
        "controller": args.controller,
        "figure": args.figure,
        "seconds": time.perf_counter() - start,
    }


def _figure(args, system, result, x0) -> None:
    from stlverify.plot import abstraction_figure
    from stlverify.systems.controller import Controller, controller_document
    from stlverify.systems.simulate import simulate_trajectories
    from stlverify.validation import as_generator

    if system.n_states != 2:
        raise UsageError(f"--figure: expected a 2-D system, got {system.n_states} states")
    controller = Controller.from_document(controller_document(result))
    runs = simulate_trajectories(system, controller, x0, 5, result.horizon,
                                 as_generator(args.seed))
    figure = abstraction_figure(result, trajectories=runs)
    from stlverify.files import write_atomically

    write_atomically(args.figure, lambda stream: figure.savefig(stream, format="png", dpi=110))


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify abstract`` prints without ``--json``."""
    lines = [
        f"{result['spec']} on {result['system']} from {result['init']}",
        f"  Pr in [{result['lower']:.6g}, {result['upper']:.6g}] (gap {result['gap']:.3g}), "
        "certified for every x0 in the initial cell",
        f"  {result['cells']} cells {tuple(result['partition'])} x {result['inputs']} inputs, "
        f"{result['transitions']} interval transitions ({result['intervals']}), "
        f"{result['seconds']:.2f} s",
    ]
    if result["controller"]:
        lines.append(f"  controller written to {result['controller']}")
    if result["figure"]:
        lines.append(f"  figure written to {result['figure']}")
    return "\n".join(lines)
