"""``stlverify solve``: the exact maximal (or minimal) satisfaction probability, Problem 1."""

from __future__ import annotations

import argparse
import time
from typing import Any

from stlverify.cli.common import add_model_arguments, formula_of, load_world, memory_budget
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``solve`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "solve",
        help="exact maximal (or minimal) satisfaction probability (Problem 1)",
        description="Compute max (or min) over policies of Pr[s_0..s_T satisfies SPEC] "
        "exactly: by backward induction on MDP x exact monitor x time, or as a linear "
        "program, for a formula of the paper's fragment; by backward induction on MDP x the "
        "monitor compiled from SPEC for any other bounded formula.",
    )
    add_model_arguments(command)
    command.add_argument("--method", choices=("backward", "lp"), default="backward")
    command.add_argument("--min", action="store_true", help="the minimum over policies instead")
    command.add_argument(
        "--robustness-profile", action="store_true",
        help="also the exact step function r -> max (min) Pr[robustness >= r] and "
        "Pr[robustness > r] at its breakpoints",
    )
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify solve`` on the parsed `args`: the result, ready for JSON."""
    read: dict[str, Any] = {}

    def signals():  # the formula, read while Storm starts on a PRISM or JANI model
        formula, direction = formula_of(args)
        if direction is not None:
            if args.min and direction == "max":
                raise UsageError("--min contradicts the Pmax=? of --property; leave one out")
            args.min = direction == "min"
        read["formula"] = formula
        return formula.variables()

    def terminal():  # the model is built only as far as the formula needs (not the profile's)
        return None if args.robustness_profile else read["formula"]

    started = time.perf_counter()
    mdp, initial = load_world(args, signals=signals, terminal=terminal)
    load_seconds = time.perf_counter() - started
    formula = read["formula"]
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **memory_budget(args))
    if args.min:
        result = problem.min_probability(method=args.method)
    else:
        result = problem.max_probability(method=args.method)
    report = {
        "spec": str(formula),
        "probability": result.probability,
        "optimum": "min" if args.min else "max",
        "initial": result.initial,
        "product_states": result.product_states,
        "mdp_states": mdp.n_states,
        "monitor_states": result.monitor_states,
        "monitor": "exact" if problem.in_fragment else "compiled",
        "horizon": result.horizon,
        "method": result.method,
        "seconds": result.seconds,
        "load_seconds": load_seconds,
    }
    reachable = getattr(result, "reachable_states", None)
    if reachable is not None:
        report["reachable_states"] = reachable
    if args.robustness_profile:
        profile = problem.robustness_profile(maximise=not args.min)
        report["robustness_profile"] = {
            "breakpoints": profile.breakpoints.tolist(),
            "at_least": profile.values.tolist(),
            "greater_than": profile.greater_values.tolist(),
        }
    return report


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify solve`` prints without ``--json``."""
    text = (
        f"{result['optimum']} Pr[{result['spec']}] = {result['probability']:.12g}\n"
        f"  from state {result['initial']}; {result['mdp_states']} MDP states x "
        f"{result['monitor_states']} {result['monitor']} monitor states = "
        f"{result['product_states']} product states per step, T = {result['horizon']}; "
        f"{result['method']} in {result['seconds']:.3g} s"
    )
    if "reachable_states" in result:
        text += (f"\n  over the {result['reachable_states']} product states (t, s, m) the start "
                 "reaches with the formula undecided")
    profile = result.get("robustness_profile")
    if profile:
        text += f"\n  robustness profile, {result['optimum']} over policies:"
        for r, at_least, greater in zip(
            profile["breakpoints"], profile["at_least"], profile["greater_than"], strict=True
        ):
            text += f"\n    r = {r:<10.6g} Pr[rho >= r] = {at_least:.9f}   Pr[rho > r] = {greater:.9f}"
    return text
