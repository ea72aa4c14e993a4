"""``stlverify simulate``: Monte Carlo of a controller file on the true continuous system."""

from __future__ import annotations

import argparse
from typing import Any

from stlverify.cli.abstract import parse_numbers
from stlverify.cli.common import add_limits, memory_budget, parse_spec
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``simulate`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "simulate",
        help="Monte Carlo of a controller file on a continuous system, judged by STL",
        description="Run the true system x+ = f(x, u) + w under a controller file from "
        "stlverify abstract; each continuous trajectory is judged by the STL semantics. "
        "Prints the estimate with a 99.9 % Clopper-Pearson interval.",
    )
    command.add_argument("--system", required=True, metavar="FILE", help="the system file")
    command.add_argument("--controller", required=True, metavar="FILE",
                         help="the controller file (stlverify-controller/1)")
    command.add_argument("--spec", required=True, help="the STL formula")
    command.add_argument("--init", required=True, metavar="x1,x2,...", help="the initial state")
    command.add_argument("--runs", type=int, default=10_000, help="trajectories (default 10000)")
    command.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    command.add_argument("--json", action="store_true", help="print one JSON object")
    add_limits(command)
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify simulate`` on the parsed `args`: the result, ready for JSON."""
    if not 1 <= args.runs <= 10**8:
        raise UsageError(f"--runs: expected a whole number from 1 to 10^8, got {args.runs}")
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    x0 = parse_numbers(args.init, "--init")
    formula = parse_spec(args.spec)
    from stlverify.systems.controller import load_controller
    from stlverify.systems.system import load_system

    system = load_system(args.system, max_input_size=args.max_input_size)
    controller = load_controller(args.controller, max_input_size=args.max_input_size,
                                 **memory_budget(args))
    if len(x0) != system.n_states:
        raise UsageError(f"--init: expected {system.n_states} coordinates, got {len(x0)}")
    from stlverify.systems.simulate import simulate
    result = simulate(system, controller, formula, x0, runs=args.runs, seed=args.seed,
                      **memory_budget(args))
    return {
        "system": args.system,
        "controller": args.controller,
        "spec": str(formula),
        "init": x0,
        "estimate": result.estimate,
        "interval": [result.low, result.high],
        "confidence": result.confidence,
        "runs": result.runs,
        "successes": result.successes,
        "seconds": result.seconds,
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify simulate`` prints without ``--json``."""
    low, high = result["interval"]
    return (
        f"{result['spec']} on {result['system']} from {result['init']} under "
        f"{result['controller']}\n"
        f"  Pr ≈ {result['estimate']:.6g}, {100 * result['confidence']:.1f} % interval "
        f"[{low:.6g}, {high:.6g}] ({result['successes']}/{result['runs']} runs, "
        f"{result['seconds']:.2f} s)"
    )
