"""``stlverify learn``: Q-learning on the F-MDP, the tau-MDP or the compiled monitor."""

from __future__ import annotations

import argparse
import math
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
    """The ``learn`` subcommand's parser, added to `commands`."""
    command = commands.add_parser(
        "learn",
        help="Q-learning on the F-MDP, the tau-MDP or the compiled monitor, judged exactly",
        description="Learn a stationary policy by tabular Q-learning (the paper's eq. 5, reward "
        "e^(beta sat) at window times, on the F-MDP or the tau-MDP; or, for any bounded "
        "formula, reward 1 when the compiled monitor accepts, on MDP x monitor), then report "
        "its exact satisfaction probability, a roll-out estimate with a 95% interval, and the "
        "exact maximum.",
    )
    add_model_arguments(command)
    command.add_argument("--episodes", type=int, required=True)
    command.add_argument("--beta", type=float, default=None,
                         help="log-sum-exp constant (required with --on fmdp or tau)")
    command.add_argument("--seed", type=int, required=True)
    command.add_argument(
        "--on", choices=("fmdp", "tau", "automaton"), default=None,
        help="learn on the F-MDP (the default in the paper's fragment), the tau-MDP, or the "
        "compiled monitor with reward 1 at acceptance (the default, and the only choice, "
        "outside the fragment)",
    )
    command.add_argument("--gamma", type=float, default=None,
                         help="discount (0.9999; 1 with --on automaton)")
    command.add_argument("--epsilon", type=float, default=0.1,
                         help="exploration rate, constant (0.1)")
    command.add_argument("--learning-rate", type=float, default=None,
                         help="constant learning rate (default: the paper's 0.95^k; 0.1 with "
                         "--on automaton)")
    command.add_argument("--rollouts", type=int, default=500,
                         help="trajectories for the Monte-Carlo estimate (500)")
    command.add_argument(
        "--reward", choices=("paper", "count"), default=None,
        help="paper: e^(beta sat) at window times (default); count: sat, which never "
        "overflows (docs/semantics.md, \"Rewards and the count form\"); F-MDP and tau-MDP only",
    )
    command.add_argument(
        "--policy", metavar="OUT.json",
        help="write the learned policy with its monitor (F-MDP only; docs/models.md, "
        "\"Policy files\")",
    )
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify learn`` on the parsed `args`: the result, ready for JSON."""
    if args.beta is not None:
        check_range(args.beta, "--beta", 0, math.inf)
    if args.gamma is not None:
        check_range(args.gamma, "--gamma", 0, 1)
    check_range(args.epsilon, "--epsilon", 0, 1, low_open=False)
    if args.learning_rate is not None:
        check_range(args.learning_rate, "--learning-rate", 0, 1)
    if args.episodes < 1:
        raise UsageError(f"--episodes: expected a positive number, got {args.episodes}")
    if args.rollouts < 1:
        raise UsageError(f"--rollouts: expected a positive number, got {args.rollouts}")
    if args.seed < 0:
        raise UsageError(f"--seed: expected a non-negative integer, got {args.seed}")
    formula = parse_spec(args.spec)
    mdp, initial = load_world(args)
    from stlverify.problem import Problem

    problem = Problem(mdp, formula, initial, **memory_budget(args))
    on = args.on or ("fmdp" if problem.in_fragment else "automaton")
    automaton = on == "automaton"
    if automaton:
        for flag, value in (("--beta", args.beta), ("--reward", args.reward)):
            if value is not None:
                raise UsageError(
                    f"{flag}: learning on the compiled monitor rewards acceptance with 1; it "
                    f"takes no {flag}, got {value!r}"
                )
    elif not problem.in_fragment:
        raise UsageError(
            f"--on {on}: the {'F-MDP' if on == 'fmdp' else 'tau-MDP'} is the paper's "
            f"construction for its fragment, and {problem.formula} is outside it; use "
            "--on automaton (the default outside the fragment)"
        )
    elif args.beta is None:
        raise UsageError(f"--beta: expected a positive finite number with --on {on}, got none")
    if args.policy is not None:
        if on == "tau":
            raise UsageError("--policy: a tau-MDP policy reads whole histories; policy files "
                             "hold F-MDP and compiled-monitor policies (--on fmdp or automaton)")
        from stlverify.files import output_file

        output_file(args.policy, "--policy")
    # built first, so that an oversized product is refused before the learner is even loaded
    if automaton:
        product = problem.automaton_product
    else:
        product = problem.flag_mdp if on == "fmdp" else problem.tau_mdp
    from stlverify.learn import Constant, Exponential

    if automaton:
        gamma = 1.0 if args.gamma is None else args.gamma
        rate = Constant(0.1 if args.learning_rate is None else args.learning_rate)
        learned = problem.q_learning(
            args.episodes, None, gamma, rate, Constant(args.epsilon), args.seed, on=on,
        )
        q_entries = learned.q_entries
    else:
        gamma = 0.9999 if args.gamma is None else args.gamma
        rate = Exponential(0.95) if args.learning_rate is None else Constant(args.learning_rate)
        learned = problem.q_learning(
            args.episodes, args.beta, gamma, rate, Constant(args.epsilon), args.seed,
            on=on, reward=args.reward or "paper",
        )
        q_entries = product.n_q_entries
    exact = problem.probability(learned.policy)
    rolled = problem.rollout(learned.policy, args.rollouts, seed=args.seed + 1)
    best = problem.max_probability()
    written = {}
    if args.policy is not None:
        from stlverify.policy_io import save_policy

        try:
            entries = save_policy(problem, learned.policy, args.policy).entries
        except OSError as error:
            raise UsageError(f"--policy: cannot write {args.policy}: "
                             f"{error.strerror or error}") from None
        written = {"policy": args.policy, "policy_entries": entries}
    return {
        **written,
        "spec": str(formula),
        "on": on,
        "initial": initial,
        "pr_exact": exact,
        "pr_rollout": rolled.estimate,
        "rollout_interval": list(rolled.interval),
        "rollouts": rolled.n,
        "pmax": best.probability,
        "train_seconds": learned.train_seconds,
        "updates": learned.updates,
        "q_entries": q_entries,
        "product_states": product.n_states,
        "episodes": args.episodes,
        "beta": args.beta,
        "reward": learned.reward,
        "gamma": gamma,
        "epsilon": args.epsilon,
        "seed": args.seed,
    }


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify learn`` prints without ``--json``."""
    low, high = result["rollout_interval"]
    return (
        f"Q-learning on the "
        f"{ {'fmdp': 'F-MDP', 'tau': 'tau-MDP'}.get(result['on'], 'compiled monitor')} "
        f"({result['product_states']} states, {result['q_entries']} Q entries): "
        f"{result['episodes']} episodes, {result['updates']} updates in "
        f"{1000 * result['train_seconds']:.2f} ms\n"
        f"  learned policy: Pr = {result['pr_exact']:.6f} exactly, "
        f"{result['pr_rollout']:.4f} [{low:.4f}, {high:.4f}] over {result['rollouts']} roll-outs\n"
        f"  optimum: Pmax = {result['pmax']:.6f}"
        + (f"\n  wrote {result['policy']}: {result['policy_entries']} entries"
           if "policy" in result else "")
    )
