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
    formula_of,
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
    command.add_argument("--episodes", type=int, default=None,
                         help="training episodes (required, except with --certified)")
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
    command.add_argument(
        "--curve", metavar="OUT.csv",
        help="write the exact learning curve: the greedy policy's exact Pr at each checkpoint, "
        "columns seed, episode, steps, value, pmax, regret (docs/learning.md, \"Learning "
        "curves\")",
    )
    command.add_argument(
        "--checkpoints", type=int, default=None, metavar="K",
        help="checkpoints of --curve and --curve-policies: episodes EPISODES/K, 2 EPISODES/K, "
        "... EPISODES (50)",
    )
    command.add_argument(
        "--curve-policies", metavar="DIR",
        help="write each checkpoint's greedy policy as the policy file "
        "DIR/seed{S}-episode{E}.json (F-MDP and compiled monitor only)",
    )
    from stlverify.cli import learn_certified

    learn_certified.add_arguments(command)
    return command


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``stlverify learn`` on the parsed `args`: the result, ready for JSON."""
    if getattr(args, "certified", False):
        from stlverify.cli import learn_certified

        return learn_certified.run(args)
    for flag, value in (("--gap", args.gap), ("--delta", args.delta),
                        ("--max-samples", args.max_samples), ("--support", args.support),
                        ("--min-probability", args.min_probability)):
        if value is not None:
            raise UsageError(f"{flag}: goes with --certified")
    if args.episodes is None:
        raise UsageError("--episodes: expected a positive number, got none")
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
    formula, _ = formula_of(args, ("max",))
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
    checkpoints = _check_curve_flags(args, on)
    # built first, so that an oversized product is refused before the learner is even loaded
    if automaton:
        product = problem.automaton_product
    else:
        product = problem.flag_mdp if on == "fmdp" else problem.tau_mdp
    from stlverify.learn import Constant, Exponential

    if automaton:
        gamma = 1.0 if args.gamma is None else args.gamma
        rate = Constant(0.1 if args.learning_rate is None else args.learning_rate)
        learner = {"beta": None, "reward": "paper"}
    else:
        gamma = 0.9999 if args.gamma is None else args.gamma
        rate = Exponential(0.95) if args.learning_rate is None else Constant(args.learning_rate)
        learner = {"beta": args.beta, "reward": args.reward or "paper"}
    learner.update(gamma=gamma, learning_rate=rate, epsilon=Constant(args.epsilon),
                   seed=args.seed, on=on)
    curve = None
    if checkpoints is None:
        learned = problem.q_learning(args.episodes, **learner)
    else:  # the same training, its greedy policy evaluated exactly at each checkpoint
        curve = problem.learning_curve(args.episodes, checkpoints=checkpoints,
                                       keep_policies=args.curve_policies is not None, **learner)
        learned = curve.result
    q_entries = learned.q_entries if automaton else product.n_q_entries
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
    if curve is not None:
        written.update(_write_curve(args, problem, curve))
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


def _check_curve_flags(args: argparse.Namespace, on: str) -> int | None:
    """The number of checkpoints (None: no curve), after checking the curve flags' paths."""
    wanted = args.curve is not None or args.curve_policies is not None
    if args.checkpoints is not None and not wanted:
        raise UsageError("--checkpoints: it places the checkpoints of --curve or "
                         "--curve-policies; give one of them")
    if not wanted:
        return None
    checkpoints = 50 if args.checkpoints is None else args.checkpoints
    if not 1 <= checkpoints <= args.episodes:
        raise UsageError(f"--checkpoints: expected 1..{args.episodes} (at most one checkpoint "
                         f"an episode), got {checkpoints}")
    if args.curve_policies is not None and on == "tau":
        raise UsageError("--curve-policies: a tau-MDP policy reads whole histories; policy "
                         "files hold F-MDP and compiled-monitor policies (--on fmdp or automaton)")
    from stlverify.files import output_file, output_folder

    if args.curve is not None:
        output_file(args.curve, "--curve")
    if args.curve_policies is not None:
        output_folder(args.curve_policies, "--curve-policies")
    return checkpoints


def _write_curve(args: argparse.Namespace, problem, curve) -> dict[str, Any]:
    """Write the curve's CSV and its checkpoint policies; what the JSON reports of them."""
    import os

    from stlverify.files import output_folder
    from stlverify.learn.curves import write_curve_csv

    written: dict[str, Any] = {
        "checkpoints": len(curve.episodes),
        "episodes_to_0.05": curve.episodes_to(0.05),
        "final_regret": float(curve.regret[-1]),
        "cumulative_regret": float(curve.cumulative_regret[-1]),
    }
    try:
        if args.curve is not None:
            write_curve_csv(args.curve, [curve])
            written["curve"] = args.curve
        if args.curve_policies is not None:
            from stlverify.policy_io import save_policy

            folder = output_folder(args.curve_policies, "--curve-policies")
            folder.mkdir(exist_ok=True)
            for episode, policy in zip(curve.episodes, curve.policies, strict=True):
                save_policy(problem, policy,
                            os.path.join(folder, f"seed{args.seed}-episode{int(episode)}.json"))
            written["curve_policies"] = args.curve_policies
    except OSError as error:
        raise UsageError(f"--curve: cannot write {error.filename or ''}: "
                         f"{error.strerror or error}") from None
    return written


def render(result: dict[str, Any]) -> str:
    """The text report of `result`, what ``stlverify learn`` prints without ``--json``."""
    if "certified" in result:
        from stlverify.cli import learn_certified

        return learn_certified.render(result)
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
        + (f"\n  learning curve: {result['checkpoints']} checkpoints, "
           + ("not within 0.05 of Pmax at the end" if result["episodes_to_0.05"] is None
              else f"within 0.05 of Pmax from episode {result['episodes_to_0.05']} on")
           + "".join(f", wrote {result[key]}" for key in ("curve", "curve_policies")
                     if key in result)
           if "checkpoints" in result else "")
    )
