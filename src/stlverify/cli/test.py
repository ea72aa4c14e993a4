"""``stlverify test``: Wald's sequential test of Pr >= THRESHOLD on roll-outs of a policy."""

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
    """The ``test`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "test",
        help="Wald's sequential test of Pr >= THRESHOLD on roll-outs of the optimal policy",
        description="Run Wald's SPRT of Pr >= THRESHOLD against Pr <= THRESHOLD - EPSILON "
        "with error probabilities ALPHA and BETA on roll-outs of a policy (the exact optimum "
        "of Problem 1, or with --learn N the greedy policy of N episodes of Q-learning on "
        "the F-MDP or, for any bounded formula, on the compiled monitor), stopping as soon "
        "as it can decide; the policy's exact probability is printed beside.",
    )
    add_model_arguments(command)
    command.add_argument("--threshold", type=float, required=True, help="θ in [0, 1]")
    command.add_argument("--epsilon", type=float, default=0.05,
                         help="indifference region: Pr <= θ - ε is the alternative (0.05)")
    command.add_argument("--alpha", type=float, default=0.05,
                         help="probability of rejecting when Pr >= θ (0.05)")
    command.add_argument("--beta", type=float, default=0.05,
                         help="probability of accepting when Pr <= θ - ε (0.05)")
    command.add_argument("--seed", type=int, required=True, help="seed of the roll-outs")
    command.add_argument("--max-samples", type=int, default=1_000_000,
                         help="roll-outs at most before giving up undecided (1000000)")
    command.add_argument("--learn", type=int, default=None, metavar="EPISODES",
                         help="test a Q-learned policy instead of the optimum")
    command.add_argument(
        "--on", choices=("fmdp", "automaton"), default=None,
        help="with --learn: learn on the F-MDP (the default in the paper's fragment) or on "
        "the compiled monitor, reward 1 at acceptance (the default, and the only choice, "
        "outside it)")
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify test`` on the parsed `args`: the result, ready for JSON."""
    check_range(args.threshold, "--threshold", 0, 1, low_open=False)
    for flag, value in (("--alpha", args.alpha), ("--beta", args.beta)):
        check_open_unit(value, flag)
    check_range(args.epsilon, "--epsilon", 0, 1)
    if args.epsilon > args.threshold:
        raise UsageError(
            f"--epsilon: expected at most --threshold ({args.threshold:g}) so that "
            f"θ - ε >= 0, got {args.epsilon!r}"
        )
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.max_samples < 1:
        raise UsageError(f"--max-samples: expected a positive integer, got {args.max_samples}")
    if args.learn is not None and args.learn < 1:
        raise UsageError(f"--learn: expected a positive number of episodes, got {args.learn}")
    if args.on is not None and args.learn is None:
        raise UsageError("--on: it chooses what --learn learns on; give --learn")
    formula, _ = formula_of(args)
    mdp, initial = load_world(args)
    from stlverify.certify import policy_sampler, sprt
    from stlverify.problem import Problem
    from stlverify.solve import max_satisfaction, satisfaction_probability

    problem = Problem(mdp, formula, initial, **memory_budget(args))
    on = args.on or ("fmdp" if problem.in_fragment else "automaton")
    if on == "fmdp" and not problem.in_fragment:
        raise UsageError(
            f"--on fmdp: the F-MDP is the paper's construction for its fragment, and "
            f"{problem.formula} is outside it; use --on automaton (the default outside the "
            "fragment)")
    if on == "automaton":  # any bounded formula, on MDP x compiled monitor
        return _run_any_formula(args, problem)
    if args.learn is None:
        policy = max_satisfaction(mdp, formula, initial, **memory_budget(args)).policy
        which = "optimal"
    else:
        from stlverify.experiments.case_studies import TUNED_EPSILON, TUNED_LEARNING_RATE
        from stlverify.learn import Constant, Linear, q_learning
        from stlverify.product import FlagMDP

        learned = q_learning(
            FlagMDP(mdp, formula, **memory_budget(args)), args.learn, 50.0, 0.9999,
            Constant(TUNED_LEARNING_RATE), Linear(*TUNED_EPSILON), seed=args.seed,
            initial=initial, progress=False,
        )
        policy, which = learned.policy, "learned"
    result = sprt(
        policy_sampler(mdp, formula, policy, initial), args.threshold, args.epsilon,
        args.alpha, args.beta, seed=args.seed, max_samples=args.max_samples,
    )
    decision = {True: "accept", False: "reject", None: "undecided"}[result.accepted]
    return {
        "spec": str(formula),
        "initial": initial,
        "policy": which,
        "threshold": args.threshold,
        "epsilon": args.epsilon,
        "alpha": args.alpha,
        "beta": args.beta,
        "decision": decision,
        "samples": result.samples,
        "successes": result.successes,
        "estimate": result.successes / result.samples if result.samples else 0.0,
        "policy_exact": satisfaction_probability(mdp, formula, policy, initial),
    }


def _run_any_formula(args: argparse.Namespace, problem) -> dict[str, Any]:
    """The test of a policy on the compiled monitor: the optimum or, with --learn, Q-learned
    with reward 1 at acceptance; roll-outs judged by STL semantics, the value exact."""
    import numpy as np

    from stlverify.certify import sprt

    if args.learn is None:
        policy, which = problem.max_probability().policy, "optimal"
    else:
        from stlverify.experiments.case_studies import TUNED_EPSILON, TUNED_LEARNING_RATE
        from stlverify.learn import Constant, Linear

        policy = problem.q_learning(
            args.learn, on="automaton", learning_rate=Constant(TUNED_LEARNING_RATE),
            epsilon=Linear(*TUNED_EPSILON), seed=args.seed).policy
        which = "learned"

    def sampler(n: int, rng: np.random.Generator) -> np.ndarray:
        return np.array(problem.rollout(policy, n, seed=rng).satisfied)

    result = sprt(sampler, args.threshold, args.epsilon, args.alpha, args.beta,
                  seed=args.seed, max_samples=args.max_samples)
    return {
        "spec": str(problem.formula),
        "initial": problem.initial,
        "policy": which,
        "on": "automaton",
        "threshold": args.threshold,
        "epsilon": args.epsilon,
        "alpha": args.alpha,
        "beta": args.beta,
        "decision": {True: "accept", False: "reject", None: "undecided"}[result.accepted],
        "samples": result.samples,
        "successes": result.successes,
        "estimate": result.successes / result.samples if result.samples else 0.0,
        "policy_exact": problem.probability(policy),
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify test`` prints without ``--json``."""
    verdict = {
        "accept": f"Pr >= {result['threshold']:g} accepted",
        "reject": f"Pr <= {result['threshold'] - result['epsilon']:g} accepted "
                  f"(Pr >= {result['threshold']:g} rejected)",
        "undecided": "undecided",
    }[result["decision"]]
    return (
        f"SPRT on the {result['policy']} policy for {result['spec']}: {verdict} after "
        f"{result['samples']} roll-outs ({result['successes']} satisfied; alpha "
        f"{result['alpha']:g}, beta {result['beta']:g})\n"
        f"  the policy's exact Pr = {result['policy_exact']:.6f}"
    )
