"""``stlverify evaluate``: the exact satisfaction probability of a policy file's policy."""

from __future__ import annotations

import argparse
from typing import Any

from stlverify.cli.common import add_model_arguments, formula_of, load_world, memory_budget
from stlverify.errors import UsageError

__all__ = ["add", "render", "run"]


def add(commands: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """The ``evaluate`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "evaluate",
        help="the exact probability that a policy file's policy, or an agent, satisfies SPEC",
        description="Read a policy written by 'stlverify export --policy' (docs/models.md, "
        "\"Policy files\"), check that it was written for this model, SPEC and initial state, "
        "and compute Pr[s_0..s_T satisfies SPEC] under it exactly. Or import an agent, a "
        "callable from a batch of observations to a batch of actions (docs/learning.md, "
        "\"Any agent, exactly\"), and evaluate it exactly over the states it reaches, calling "
        "it once per time layer.",
    )
    add_model_arguments(command)
    which = command.add_mutually_exclusive_group(required=True)
    which.add_argument("--policy", metavar="FILE", help="the policy file")
    which.add_argument("--agent", metavar="MODULE:CALLABLE",
                       help="an agent: module:callable or path/to/file.py:callable")
    command.add_argument(
        "--observation", choices=("fmdp", "tau", "automaton"), default=None,
        help="with --agent: the environment whose observations it reads (fmdp in the "
        "paper's fragment, automaton outside it)",
    )
    command.add_argument("--time-in-observation", action="store_true",
                         help="with --agent: observations {'state': ..., 't': ...}")
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify evaluate`` on the parsed `args`: the result, ready for JSON."""
    formula, _ = formula_of(args)
    mdp, initial = load_world(args)
    from stlverify.policy_io import load_policy
    from stlverify.problem import Problem

    if args.agent is None and (args.observation is not None or args.time_in_observation):
        raise UsageError(f"{'--observation' if args.observation else '--time-in-observation'}: "
                         "it says what an agent observes; give --agent")
    problem = Problem(mdp, formula, initial, **memory_budget(args))
    if args.agent is not None:
        return _evaluate_agent(args, problem, formula, initial)
    policy = load_policy(args.policy, problem, max_input_size=args.max_input_size)
    return {
        "spec": str(formula),
        "initial": initial,
        "policy": args.policy,
        "memory": policy.memory.value,
        "probability": problem.probability(policy),
        "horizon": problem.horizon,
    }


def _evaluate_agent(args: argparse.Namespace, problem, formula, initial: int) -> dict[str, Any]:
    from stlverify.learn.agents import agent_policy, load_agent

    agent = load_agent(args.agent)
    followed = agent_policy(problem, agent, args.observation,
                            time_in_observation=args.time_in_observation)
    return {
        "spec": str(formula),
        "initial": initial,
        "agent": args.agent,
        "observation": followed.observation,
        "time_in_observation": args.time_in_observation,
        "memory": followed.policy.memory.value,
        "probability": problem.probability(followed.policy),
        "agent_calls": followed.calls,
        "observations": followed.observations,
        "horizon": problem.horizon,
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify evaluate`` prints without ``--json``."""
    if "agent" in result:
        return (
            f"Pr[{result['spec']}] = {result['probability']:.12g} under the agent "
            f"{result['agent']} ({result['observation']} observations; {result['agent_calls']} "
            f"calls, {result['observations']} observations), from state {result['initial']}"
        )
    return (
        f"Pr[{result['spec']}] = {result['probability']:.12g} under the policy of "
        f"{result['policy']} ({result['memory']} monitor), from state {result['initial']}"
    )
