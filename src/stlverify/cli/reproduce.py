"""``stlverify reproduce``: the paper's case studies end to end."""

from __future__ import annotations

import argparse
from typing import Any

from stlverify.cli.common import byte_count, memory_budget
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``reproduce`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "reproduce",
        help="the paper's case studies end to end, exact numbers beside the learned ones",
        description="Run case study 1 and case study 2 (h = 2, 4, 5) on the paper's 6x6 grid: "
        "exact Pmax, Q-learning on the F-MDP and the tau-MDP with the paper's parameters, the "
        "learned policy's exact and roll-out satisfaction probability, sizes, times; then the "
        "histogram of Fig. 2b. With --out, a Markdown table, JSON and figures go to DIR.",
    )
    command.add_argument("--quick", action="store_true", help="a tenth of the work")
    command.add_argument("--out", metavar="DIR", help="folder for results.md, .json, figures")
    command.add_argument("--seed", type=int, default=0, help="base seed (0)")
    command.add_argument("--json", action="store_true", help="print one JSON object")
    command.add_argument(
        "--memory-budget", type=byte_count, default=None, metavar="BYTES",
        help="memory each product, solve and learning run may take (default 4GiB)",
    )
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify reproduce`` on the parsed `args`: the result, ready for JSON."""
    if args.out is not None:
        from stlverify.files import output_folder

        output_folder(args.out, "--out")
    from stlverify.experiments import reproduce

    try:
        report = reproduce(quick=args.quick, out=args.out, seed=args.seed, **memory_budget(args))
    except OSError as error:
        raise UsageError(f"--out: cannot write to {args.out}: {error.strerror or error}") from None
    return report.as_json()


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify reproduce`` prints without ``--json``."""
    from stlverify.experiments.reproduce import Report, markdown_table

    report = Report(**result)
    files = f"\nwrote {', '.join(result['files'])}" if result["files"] else ""
    return markdown_table(report) + f"\n{result['seconds']:.1f} s" + files
