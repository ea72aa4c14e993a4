"""``stlverify evaluate``: the exact satisfaction probability of a policy file's policy."""

from __future__ import annotations

import argparse
from typing import Any

from stlverify.cli.common import add_model_arguments, load_world, memory_budget, parse_spec

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``evaluate`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "evaluate",
        help="the exact probability that a policy file's policy satisfies SPEC",
        description="Read a policy written by 'stlverify export --policy' (docs/models.md, "
        "\"Policy files\"), check that it was written for this model, SPEC and initial state, "
        "and compute Pr[s_0..s_T satisfies SPEC] under it exactly.",
    )
    add_model_arguments(command)
    command.add_argument("--policy", required=True, metavar="FILE",
                         help="the policy file")
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify evaluate`` on the parsed `args`: the result, ready for JSON."""
    formula = parse_spec(args.spec)
    mdp, initial = load_world(args)
    from stlverify.policy_io import load_policy
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **memory_budget(args))
    policy = load_policy(args.policy, problem, max_input_size=args.max_input_size)
    return {
        "spec": str(formula),
        "initial": initial,
        "policy": args.policy,
        "memory": policy.memory.value,
        "probability": problem.probability(policy),
        "horizon": problem.horizon,
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify evaluate`` prints without ``--json``."""
    return (
        f"Pr[{result['spec']}] = {result['probability']:.12g} under the policy of "
        f"{result['policy']} ({result['memory']} monitor), from state {result['initial']}"
    )
