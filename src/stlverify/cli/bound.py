"""``stlverify bound``: Theorem 1 of the paper on one instance, or a counterexample re-checked."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from stlverify.cli.common import (
    add_model_arguments,
    check_range,
    load_world,
    memory_budget,
    parse_spec,
)
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``bound`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "bound",
        help="check the paper's Theorem 1 on one instance, with exact numbers",
        description="Compare Pr of the true optimum (Problem 1) with Pr of every policy optimal "
        "for the log-sum-exp surrogate on the F-MDP (Problem 3): Theorem 1 claims "
        "Pr1 - log(T - tau + 2)/beta <= Pr3 <= Pr1. Reports both sides and whether it holds "
        "for every Problem-3-optimal policy.",
    )
    add_model_arguments(command)
    command.add_argument("--beta", type=float, required=True, help="log-sum-exp constant")
    _add_counterexample_replay(command)
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify bound`` on the parsed `args`: the result, ready for JSON."""
    if args.counterexample is not None:
        return _replay_counterexample(args)
    check_range(args.beta, "--beta", 0, math.inf)
    formula = parse_spec(args.spec)
    mdp, initial = load_world(args)
    from dataclasses import asdict

    from stlverify.problem import Problem

    check = Problem(mdp, formula, initial, **memory_budget(args)).check_bound(args.beta)
    if not math.isfinite(check.gap):
        # log(T - tau + 2) / beta overflows only for a subnormal beta: no bound to check
        raise UsageError(
            f"--beta: the gap log(T - tau + 2)/beta is not a finite number for beta = "
            f"{args.beta!r}; expected beta >= "
            f"{math.log(check.T - check.tau + 2) / sys.float_info.max:.3g}"
        )
    return {"spec": str(formula), **asdict(check)}


class _CounterexampleFile(argparse.Action):
    """``--counterexample FILE``: the file names the model, Φ, β and the initial state."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, values)
        # what the file gives is no longer required on the command line (run refuses it)
        for action in parser._actions:
            action.required = False
        for group in parser._mutually_exclusive_groups:
            group.required = False


def _add_counterexample_replay(command: argparse.ArgumentParser) -> None:
    command.add_argument(
        "--counterexample", metavar="FILE", action=_CounterexampleFile,
        help="re-check a counterexample written by the search (its folder, or its case.json) "
        "instead of --model/--grid, --spec, --beta and --init",
    )


def _replay_counterexample(args: argparse.Namespace) -> dict[str, Any]:
    from dataclasses import asdict

    from stlverify.theorem.counterexample import load_counterexample

    given = [option for option, value in (("--spec", args.spec), ("--grid", args.grid),
                                          ("--model", args.model), ("--beta", args.beta),
                                          ("--init", args.init)) if value is not None]
    if given:
        raise UsageError(
            f"--counterexample: the file gives the model, spec, beta and initial state; "
            f"expected none of them on the command line, got {given[0]}"
        )
    case = load_counterexample(args.counterexample)
    return {"spec": str(case.formula), **asdict(case.recheck())}


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify bound`` prints without ``--json``."""
    verdict = "holds" if result["holds"] else "FAILS"
    some = "" if result["holds"] or not result["lower_holds_for_some"] else (
        " (it holds for some Problem-3-optimal policies)"
    )
    exact = "" if result["range_exact"] else (
        "\n  the formula is misaligned: the range is over policies that may read the exact "
        "monitor too; flag policies attain ["
        f"{result['pr_lse_min_attained']:.9f}, {result['pr_lse_max_attained']:.9f}]"
        + ("" if result["certain"] else "; the verdict is not certain for flag policies")
    )
    return (
        f"Theorem 1 on {result['spec']} from state {result['initial']}, beta = "
        f"{result['beta']:g}: {verdict}{some}\n"
        f"  Pr(pi1*) = {result['pr_optimal']:.9f}, gap log(T - tau + 2)/beta = "
        f"{result['gap']:.6g}, lower bound {result['lower_bound']:.9f}\n"
        f"  Pr(pi3*) over Problem-3-optimal policies: [{result['pr_lse_min']:.9f}, "
        f"{result['pr_lse_max']:.9f}]" + exact
    )
