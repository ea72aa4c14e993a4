"""``stlverify learn --certified``: the certified learner (:mod:`stlverify.learn.certified`).

The flags are added to ``learn``'s parser by :func:`add_arguments`; ``learn`` hands a run with
``--certified`` to :func:`run` and its result to :func:`render`.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from stlverify.cli.common import check_open_unit, check_range, formula_of, load_world, memory_budget
from stlverify.errors import UsageError

__all__ = ["add_arguments", "render", "run"]

#: ``learn``'s flags that the certified learner does not take (it plans, it does not Q-learn).
Q_LEARNING_FLAGS = ("episodes", "beta", "on", "gamma", "learning_rate", "reward", "policy",
                    "curve", "checkpoints", "curve_policies")


def add_arguments(command: argparse.ArgumentParser) -> None:
    """Add ``--certified`` and its flags to ``learn``'s parser."""
    group = command.add_argument_group(
        "certified learning",
        "--certified: model-based, from sampled episodes (MBIE, Strehl and Littman 2008, on "
        "MDP x exact monitor): optimistic interval-MDP planning chooses where to sample; the "
        "pessimistic robust policy is returned with its certified lower bound "
        "(docs/certify.md, \"Certified learning\")",
    )
    group.add_argument("--certified", action="store_true",
                       help="learn until lower(policy) >= upper(Pmax) - GAP, or the budget ends")
    group.add_argument("--gap", type=float, help="the certified gap to reach (with --certified)")
    group.add_argument("--delta", type=float,
                       help="the bounds hold with probability 1 - DELTA (with --certified)")
    group.add_argument("--max-samples", type=int, metavar="N",
                       help="the transition budget (with --certified)")
    group.add_argument("--support", choices=("all", "declared", "observed"), default=None,
                       help="successors an interval may give mass to: every state (default, "
                       "no assumption), the model's successor sets, or those observed")
    group.add_argument("--min-probability", type=float, metavar="P",
                       help="assume every true successor has probability >= P")


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify learn --certified`` on the parsed `args`: the result, ready for JSON."""
    for name in Q_LEARNING_FLAGS:
        if getattr(args, name, None) is not None:
            flag = "--" + name.replace("_", "-")
            raise UsageError(f"{flag}: the certified learner plans on interval MDPs; it takes "
                             f"no {flag}")
    for flag, value in (("--gap", args.gap), ("--delta", args.delta),
                        ("--max-samples", args.max_samples)):
        if value is None:
            raise UsageError(f"{flag}: expected a value with --certified, got none")
    check_range(args.gap, "--gap", 0.0, 1.0)
    check_open_unit(args.delta, "--delta")
    if args.max_samples < 1:
        raise UsageError(f"--max-samples: expected a positive integer, got {args.max_samples}")
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    support = args.support or "all"
    if args.min_probability is not None:
        check_range(args.min_probability, "--min-probability", 0.0, 1.0)
        if support == "observed":
            raise UsageError("--min-probability: expected --support all or declared, got "
                             "observed (which already assumes every successor was seen)")
    formula, _ = formula_of(args, ("max",))
    mdp, initial = load_world(args)
    from stlverify.certify import mdp_sampler
    from stlverify.errors import ArgumentError
    from stlverify.learn.certified import certified_learning
    from stlverify.solve import max_satisfaction, satisfaction_probability

    start = time.perf_counter()
    try:
        result = certified_learning(
            mdp_sampler(mdp), formula, mdp, gap=args.gap, delta=args.delta,
            max_samples=args.max_samples, support=support,
            min_probability=args.min_probability, initial=initial, seed=args.seed,
            **memory_budget(args),
        )
    except ArgumentError as error:
        text = str(error)
        for name in ("max_samples", "min_probability"):
            if text.startswith(name):
                raise UsageError("--" + name.replace("_", "-") + text[len(name):]) from None
        raise
    seconds = time.perf_counter() - start
    return {
        "spec": str(formula),
        "initial": initial,
        "lower": result.lower,
        "upper": result.upper,
        "certified": result.certified,
        "gap": args.gap,
        "delta": args.delta,
        "samples": result.samples,
        "episodes": result.episodes,
        "rounds": result.rounds,
        "max_samples": args.max_samples,
        "support": support,
        "min_probability": args.min_probability,
        "min_probability_samples": result.min_probability_samples,
        "assumptions": list(result.assumptions),
        # the model is known here, so the exact values can be printed beside
        "policy_exact": satisfaction_probability(mdp, formula, result.policy, initial),
        "pmax_exact": max_satisfaction(mdp, formula, initial).probability,
        "seed": args.seed,
        "seconds": seconds,
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`."""
    verdict = (f"certified: lower >= upper - {result['gap']:g}" if result["certified"]
               else f"not certified within {result['max_samples']} samples")
    return (
        f"certified learning of {result['spec']}: {verdict} (confidence "
        f"{1 - result['delta']:g})\n"
        f"  policy: Pr >= {result['lower']:.6f}; Pmax <= {result['upper']:.6f}\n"
        f"  {result['samples']} samples, {result['episodes']} episodes, {result['rounds']} "
        f"rounds\n"
        f"  exactly (the model is known): the policy's Pr = {result['policy_exact']:.6f}, "
        f"Pmax = {result['pmax_exact']:.6f}\n"
        "  rests on:\n" + "\n".join(f"    - {line}" for line in result["assumptions"])
    )
