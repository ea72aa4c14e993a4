"""``stlverify monitor``: the Boolean verdict and robustness of a formula on a trace."""

from __future__ import annotations

import argparse
import math
from typing import Any

from stlverify.cli.common import add_limits, check_range, parse_spec
from stlverify.errors import SignalError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``monitor`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "monitor",
        help="Boolean verdict and robustness of a formula on a trace",
        description="Evaluate an STL formula on a trace (CSV: a header of variable names, "
        "one row per time step, an optional 'time' column). Prints the verdict and the "
        "robustness at t = 0; --json adds the robustness at every time.",
    )
    command.add_argument("--spec", required=True, help="the STL formula")
    command.add_argument("--signal", required=True, metavar="FILE.csv", help="the trace")
    command.add_argument(
        "--dt", type=float, default=None,
        help="sampling period: time bounds in the spec are then real times, "
        "converted to steps by ceiling",
    )
    command.add_argument("--json", action="store_true", help="print one JSON object")
    add_limits(command, products=False)
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify monitor`` on the parsed `args`: the result, ready for JSON."""
    if args.dt is not None:
        check_range(args.dt, "--dt", 0, math.inf)
    import numpy as np

    from stlverify.signals import read_signal_csv
    from stlverify.stl.semantics import robustness_trace, satisfaction_trace

    formula = parse_spec(args.spec, args.dt)
    signal, time = read_signal_csv(args.signal, max_input_size=args.max_input_size)
    samples = len(next(iter(signal.values())))
    needed = formula.horizon + 1
    if samples < needed:
        raise SignalError(
            f"{args.signal}: the trace has {samples} samples; {formula} needs at least "
            f"{needed} (its horizon {formula.horizon} + 1)"
        )
    rho = robustness_trace(formula, signal)
    verdicts = satisfaction_trace(formula, signal)
    times = time[: len(rho)] if time is not None else np.arange(len(rho))
    return {
        "spec": str(formula),
        "satisfied": bool(verdicts[0]),
        "robustness": float(rho[0]),
        "horizon": formula.horizon,
        "samples": samples,
        "variables": sorted(formula.variables()),
        "time": times.tolist(),
        "robustness_trace": rho.tolist(),
        "satisfied_trace": verdicts.tolist(),
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify monitor`` prints without ``--json``."""
    verdict = "satisfied" if result["satisfied"] else "violated"
    return (
        f"{result['spec']}\n"
        f"  {verdict} at t = 0, robustness {result['robustness']:.6g}\n"
        f"  horizon {result['horizon']}, {result['samples']} samples, "
        f"robustness known for t = 0..{len(result['robustness_trace']) - 1}"
    )
