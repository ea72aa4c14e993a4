"""``stlverify certify``: certified bounds on Pmax and on a policy from sampled transitions."""

from __future__ import annotations

import argparse
from typing import Any

from stlverify.cli.common import (
    add_model_arguments,
    check_open_unit,
    check_range,
    load_world,
    memory_budget,
    formula_of,
)
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``certify`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "certify",
        help="certified bounds on Pmax and on a policy from sampled transitions",
        description="Sample N transitions per (state, action) of the model, build an interval "
        "MDP at joint confidence 1 - DELTA, and certify by robust backward induction: a lower "
        "and an upper bound on Pmax, the robust policy's certified lower bound and the "
        "certified optimality gap. The model being known here, the exact Pmax and the "
        "certified policy's exact probability are printed beside (docs/certify.md). By "
        "default nothing is assumed about successors never sampled; every assumption made "
        "is printed with the result.",
    )
    add_model_arguments(command)
    command.add_argument("--samples", type=int, required=True,
                         help="transitions sampled per (state, action) pair")
    command.add_argument("--delta", type=float, required=True,
                         help="the bounds hold jointly with probability 1 - DELTA")
    command.add_argument("--seed", type=int, required=True, help="seed of the sampling")
    command.add_argument("--method", choices=("clopper-pearson", "hoeffding", "l1"),
                         default="clopper-pearson",
                         help="interval per entry (Clopper-Pearson, Hoeffding; union bound) or "
                         "an L1 ball per pair (default clopper-pearson)")
    command.add_argument("--support", choices=("all", "declared", "observed"), default="all",
                         help="successors an interval may give mass to: every state (default, "
                         "no assumption), the model's successor sets (declared: assumes the "
                         "topology is known), or those observed (assumes every true successor "
                         "was sampled)")
    command.add_argument("--min-probability", type=float, metavar="P",
                         help="assume every true successor has probability >= P: unseen "
                         "successors are excluded and the chance (1 - P)^N of missing one is "
                         "charged to DELTA (with --support all or declared)")
    command.add_argument("--policy", metavar="FILE",
                         help="certify this policy file's policy (from 'stlverify export "
                         "--policy') instead of the robust one")
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify certify`` on the parsed `args`: the result, ready for JSON."""
    if args.samples < 1:
        raise UsageError(f"--samples: expected a positive integer, got {args.samples}")
    check_open_unit(args.delta, "--delta")
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.min_probability is not None:
        check_range(args.min_probability, "--min-probability", 0.0, 1.0)
        if args.support == "observed":
            raise UsageError("--min-probability: expected --support all or declared, got "
                             "observed (which already assumes every successor was seen)")
    formula, _ = formula_of(args, ("max",))
    mdp, initial = load_world(args)
    import time

    import numpy as np

    from stlverify.certify import certify_known
    from stlverify.solve import satisfaction_probability

    given = None
    if args.policy is not None:
        from stlverify.policy_io import load_policy
        from stlverify.problem import Problem

        problem = Problem(mdp, formula, initial, **memory_budget(args))
        given = load_policy(args.policy, problem, max_input_size=args.max_input_size)
        if given.memory not in ("exact", "flags"):
            raise UsageError(
                f"--policy: certify takes a policy of the exact monitor or the flags (a "
                f"formula of the paper's fragment), got a {given.memory.value!r} policy"
            )
    from stlverify.errors import ArgumentError

    start = time.perf_counter()
    try:
        check = certify_known(
            mdp, formula, args.samples, given, initial, delta=args.delta, method=args.method,
            support=args.support, min_probability=args.min_probability, seed=args.seed,
            **memory_budget(args),
        )
    except ArgumentError as error:
        if str(error).startswith("min_probability"):  # too few samples, or data against P
            raise UsageError("--min-probability" + str(error)[len("min_probability"):]) from None
        raise
    certificate = check.certificate
    if given is None:
        # the certified policy is the robust one, which attains the lower bound on Pmax
        policy_lower = certificate.lower
        robust_exact = satisfaction_probability(mdp, formula, certificate.robust_policy, initial)
    else:
        policy_lower, robust_exact = certificate.policy_lower, check.policy_exact
    return {
        "spec": str(formula),
        "initial": initial,
        "lower": certificate.lower,
        "upper": certificate.upper,
        "policy_lower": policy_lower,
        "gap": certificate.upper - policy_lower,
        "samples": args.samples,
        "samples_total": int(np.sum(certificate.samples)),
        "delta": certificate.delta,
        "method": args.method,
        "support": args.support,
        "min_probability": args.min_probability,
        "delta_support": check.model.delta_support,
        "assumptions": list(certificate.assumptions),
        "pmax_exact": check.pmax_exact,
        "policy_exact": robust_exact,
        "contains_pmax": certificate.lower - 1e-12 <= check.pmax_exact
        <= certificate.upper + 1e-12,
        "policy_bound_holds": policy_lower <= robust_exact + 1e-12,
        "policy": "robust" if given is None else args.policy,
        "seconds": time.perf_counter() - start,
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify certify`` prints without ``--json``."""
    which = "robust" if result["policy"] == "robust" else "given"
    return (
        f"Pmax[{result['spec']}] in [{result['lower']:.6f}, {result['upper']:.6f}] with "
        f"confidence {1 - result['delta']:g} ({result['samples']} samples per pair, "
        f"{result['method']})\n"
        f"  {which} policy: Pr >= {result['policy_lower']:.6f}, certified gap "
        f"{result['gap']:.6f}\n"
        f"  exactly (the model is known): Pmax = {result['pmax_exact']:.6f}, the {which} "
        f"policy's Pr = {result['policy_exact']:.6f}\n"
        "  rests on:\n" + "\n".join(f"    - {line}" for line in result["assumptions"])
    )
