"""Coverage and width of the certified bounds on the paper's case studies 1 and 2 (h = 2).

Usage::

    python benchmarks/certify_coverage.py                 # 100 seeds at 10^5 samples per pair
    python benchmarks/certify_coverage.py --seeds 20 --quick
    python benchmarks/certify_coverage.py --case 1 --methods clopper-pearson \
        --plot docs/certify-widths.png                    # the figure of docs/certify.md
    python benchmarks/certify_coverage.py --rare --seeds 200   # rare successors, every mode
    python benchmarks/certify_coverage.py --supports --seeds 20  # case study 2, every mode

The world is the paper's 6 × 6 grid (``GridWorld(6, 6)``); the specification case study 1
(``F[0,6] G[0,1] (x>4 & y>4)``) or case study 2 with h = 2
(``G[0,12] (F[0,2] A & F[0,2] B)``), both from (1.5, 1.5) (``--case 1``, ``2`` or
``both``, the default). For every seed, ``n``
transitions are sampled from every (state, action) pair of the true grid, the interval MDP is
built at δ = 0.05, and :func:`stlverify.certify.certify` gives ``lower``/``upper`` on Pmax and
``policy_lower`` for a given policy: Problem 3's optimum at β = 50
(:func:`stlverify.solve.max_expected_reward`), the time-indexed flag policy that the paper's
Q-learning aims at (with ``--policy qlearning``, the paper's Q-learning itself: 10 000 episodes,
β = 50, γ = 0.9999, α_k = 0.95^k, seed 0). The exact Pmax and the policy's exact ``Pr`` come
from the package's exact solvers on the true grid.

``--rare`` measures, over ``--seeds`` seeds per model (200 or more for the issue's claim),
how often a certificate is wrong on three small models with rare successors (below), with
the default flags and with each other support mode: ``lower > Pmax``, ``upper < Pmax``,
``policy_lower > Pr^π`` (π the exact optimum) or ``lower > Pr`` of the robust policy, each
against the exact solvers on the true model. ``--supports`` prints, for case study 2, the
coverage and width of every support mode at 10³, 10⁴ and 10⁵ samples per pair.

Printed: per interval construction and sample size, the share of seeds where
``lower ≤ Pmax ≤ upper``, the share where ``policy_lower ≤ Pr^π``, the mean and largest
width ``upper − lower``, the mean certified gap ``upper − policy_lower``, and the true gap.
With ``--plot PATH``, the mean width against the samples per pair is drawn (log-log), one
line per case study and construction, and saved as a PNG.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.stats import beta as beta_distribution

from stlverify.certify import certify, mdp_sampler, sample_interval_mdp
from stlverify.errors import ArgumentError
from stlverify.experiments.case_studies import (
    BETA,
    CASE_STUDIES,
    GAMMA,
    LEARNING_RATE_BASE,
    patrol_spec,
)
from stlverify.learn.qlearning import q_learning
from stlverify.learn.schedules import Exponential
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.product import FlagMDP
from stlverify.solve import max_expected_reward, max_satisfaction, satisfaction_probability


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=("1", "2", "both"), default="both",
                        help="case study 1, case study 2 with h = 2, or both")
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--samples", default="1000,10000,100000",
                        help="samples per (state, action), comma-separated")
    parser.add_argument("--coverage-at", type=int, default=100_000,
                        help="the sample size run over every seed (others: --width-seeds)")
    parser.add_argument("--width-seeds", type=int, default=10)
    parser.add_argument("--methods", default="clopper-pearson,hoeffding,l1")
    parser.add_argument("--delta", type=float, default=0.05)
    parser.add_argument("--policy", choices=("problem3", "qlearning"), default="problem3")
    parser.add_argument("--plot", metavar="PATH", help="save mean width against samples (PNG)")
    parser.add_argument("--support", default="all",
                        help="support mode of the method tables (default all)")
    parser.add_argument("--rare", action="store_true",
                        help="wrong certificates on models with rare successors, every mode")
    parser.add_argument("--supports", action="store_true",
                        help="case study 2: coverage and width of every support mode")
    parser.add_argument("--modes", default="all,declared,min-probability,observed",
                        help="with --supports: the support modes to run, comma-separated")
    parser.add_argument("--quick", action="store_true", help="3 seeds, 10^4 samples")
    args = parser.parse_args()
    if args.rare:
        run_rare(args)
        return
    if args.supports:
        run_supports(args)
        return
    if args.quick:
        args.seeds, args.samples, args.coverage_at, args.width_seeds = 3, "10000", 10_000, 3

    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    cases = {"1": [("case study 1", CASE_STUDIES[0].spec, CASE_STUDIES[0].episodes)],
             "2": [("case study 2, h = 2", patrol_spec(2), 10_000)]}
    cases["both"] = cases["1"] + cases["2"]
    widths_by_line = {}
    for name, spec, episodes in cases[args.case]:
        widths_by_line.update(run_case(args, world, start, name, spec, episodes))
    if args.plot:
        save_plot(widths_by_line, args.plot)


def run_case(args, world, start, name, spec, episodes):
    """Print the table of one case study; return ``{(case, method): [(n, mean width)]}``."""
    pmax = max_satisfaction(world, spec, start).probability
    if args.policy == "qlearning":
        learned = q_learning(FlagMDP(world, spec), episodes, BETA, GAMMA,
                             Exponential(LEARNING_RATE_BASE), seed=0, initial=start).policy
    else:
        learned = max_expected_reward(world, spec, BETA, start).policy
    pr_policy = satisfaction_probability(world, spec, learned, start)
    print(f"{name}, from (1.5, 1.5): Pmax = {pmax:.6f}; "
          f"{args.policy} policy Pr = {pr_policy:.6f}; delta = {args.delta}")
    print()
    header = (f"{'method':<16} {'n/pair':>8} {'seeds':>5} {'Pmax in':>8} {'pol ok':>7} "
              f"{'mean width':>10} {'max width':>9} {'mean gap':>8} {'secs/seed':>9}")
    print(header)
    print("-" * len(header))
    lines = {}
    for method in args.methods.split(","):
        for n in (int(x) for x in args.samples.split(",")):
            seeds = args.seeds if n == args.coverage_at else args.width_seeds
            inside = policy_ok = 0
            widths, gaps = [], []
            began = time.perf_counter()
            for seed in range(seeds):
                model = sample_interval_mdp(mdp_sampler(world), n, like=world,
                                            delta=args.delta, method=method, seed=seed,
                                            support=args.support)
                result = certify(model, spec, learned, start)
                inside += result.lower <= pmax <= result.upper
                policy_ok += result.policy_lower <= pr_policy
                widths.append(result.width)
                gaps.append(result.gap)
            seconds = (time.perf_counter() - began) / seeds
            print(f"{method:<16} {n:>8} {seeds:>5} {inside / seeds:>8.2f} "
                  f"{policy_ok / seeds:>7.2f} {np.mean(widths):>10.3g} {np.max(widths):>9.3g} "
                  f"{np.mean(gaps):>8.3g} {seconds:>9.2f}", flush=True)
            lines.setdefault((name, method), []).append((n, float(np.mean(widths))))
    print()
    print(f"true gap Pmax - Pr(policy) = {pmax - pr_policy:.6f}")
    print()
    return lines


#: The support modes compared: (name, support, min_probability).
MODES = (("all (default)", "all", None), ("declared", "declared", None),
         ("min-probability 0.02", "all", 0.02), ("observed", "observed", None))


def rare_models():
    """Three small models with rare successors: (name, MDP, formula, samples per pair)."""
    trap = MDP([[[0, 0.999, 0.001], [0, 1, 0], [0, 0, 1]]],
               {"x": [0, 1, 0], "y": [0, 0, 1]}, initial=0)
    # two routes: safe (goal 0.95, else retry) or risky (goal 0.9995, trap 0.0005); the goal
    # leaks to the trap with 10^-4
    routes = MDP([[[0.05, 0.95, 0, 0], [0, 1 - 1e-4, 1e-4, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
                  [[0, 0.9995, 5e-4, 0], [0, 1 - 1e-4, 1e-4, 0], [0, 0, 1, 0], [0, 0, 0, 1]]],
                 {"x": [0, 1, 0, 0], "y": [0, 0, 1, 0]}, actions=["safe", "risky"], initial=0)
    # random: 6 states, 2 actions, every row of states 0..4 with one rare successor (10^-4
    # to 10^-2, log-uniform) into the trap 5; goals 3 and 4
    rng = np.random.default_rng(0)
    matrices = []
    for _ in range(2):
        rows = np.zeros((6, 6))
        for s in range(5):
            rare = 10.0 ** rng.uniform(-4, -2)
            weights = rng.dirichlet(np.ones(5)) * (rng.random(5) < 0.6)
            weights = weights if weights.sum() > 0 else np.eye(5)[s]
            rows[s, :5] = (1 - rare) * weights / weights.sum()
            rows[s, 5] = rare
        rows[5, 5] = 1.0
        matrices.append(rows)
    random = MDP(matrices, {"x": [0, 0, 0, 1, 1, 0], "y": [0, 0, 0, 0, 0, 1]}, initial=0)
    return [("trap (the issue's)", trap, "F[0,1] G[0,0] (x > 0.5)", 200),
            ("two routes", routes, "F[0,2] G[0,1] (x > 0.5)", 1000),
            ("random, 6 states", random, "F[0,3] G[0,1] (x > 0.5)", 1000)]


def wrong_share_bound(wrong, seeds):
    """Clopper–Pearson's one-sided 95 % upper bound on the share of wrong certificates."""
    return 1.0 if wrong == seeds else float(beta_distribution.ppf(0.95, wrong + 1, seeds - wrong))


def run_rare(args):
    """Wrong certificates per model and support mode over ``args.seeds`` seeds."""
    print(f"wrong certificates over {args.seeds} seeds per model, delta = {args.delta}, "
          "Clopper-Pearson")
    print()
    header = (f"{'model':<20} {'n/pair':>6} {'Pmax':>8} {'mode':<23} {'lower>':>6} "
              f"{'upper<':>6} {'policy':>6} {'robust':>6} {'wrong':>6} {'95% up':>7} "
              f"{'width':>8}")
    print(header)
    print("-" * len(header))
    for name, mdp, spec, n in rare_models():
        best = max_satisfaction(mdp, spec)
        pmax = best.probability
        smallest = min(float(m.data[m.data > 0].min()) for m in mdp.transitions)
        modes = [("all (default)", "all", None, n), ("declared", "declared", None, n)]
        # P the model's smallest probability (the assumption true), with enough samples that
        # missing a successor costs at most delta/2
        pairs = mdp.n_states * mdp.n_actions
        needed = math.ceil(math.log(2 * pairs * mdp.n_states / args.delta)
                           / -math.log1p(-smallest))
        modes.append((f"min-probability {smallest:.2g}", "all", smallest, max(n, needed)))
        modes.append(("observed", "observed", None, n))
        for label, support, P, n in modes:
            counts = np.zeros(4, int)
            wrong = 0
            widths = []
            refused = False
            for seed in range(args.seeds):
                try:
                    model = sample_interval_mdp(mdp_sampler(mdp), n, like=mdp,
                                                delta=args.delta, support=support,
                                                min_probability=P, seed=seed)
                except ArgumentError as error:  # too few samples for P
                    refused = str(error).split(";")[-1].strip()
                    break
                result = certify(model, spec, best.policy)
                robust = satisfaction_probability(mdp, spec, result.robust_policy)
                flags = np.array([result.lower > pmax + 1e-12, result.upper < pmax - 1e-12,
                                  result.policy_lower > pmax + 1e-12,
                                  result.lower > robust + 1e-12])
                counts += flags
                wrong += flags.any()
                widths.append(result.width)
            if refused:
                print(f"{name:<20} {n:>6} {pmax:>8.6f} {label:<23} refused: {refused}")
                continue
            print(f"{name:<20} {n:>6} {pmax:>8.6f} {label:<23} {counts[0]:>6} {counts[1]:>6} "
                  f"{counts[2]:>6} {counts[3]:>6} {wrong / args.seeds:>6.3f} "
                  f"{wrong_share_bound(wrong, args.seeds):>7.3f} {np.mean(widths):>8.4f}",
                  flush=True)
    print()
    print("lower>/upper<: lower > Pmax, upper < Pmax; policy: policy_lower > Pr of the exact "
          "optimum; robust: lower > Pr of the robust policy; wrong: share of seeds with any; "
          "95% up: its one-sided Clopper-Pearson upper bound; min-probability at the model's "
          "smallest probability (the assumption true), samples raised so that missing a "
          "successor costs at most delta/2")


def run_supports(args):
    """Case study 2 (h = 2): coverage and width per support mode at 10^3, 10^4, 10^5."""
    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    spec = patrol_spec(2)
    pmax = max_satisfaction(world, spec, start).probability
    policy = max_expected_reward(world, spec, BETA, start).policy
    pr_policy = satisfaction_probability(world, spec, policy, start)
    print(f"case study 2, h = 2, from (1.5, 1.5): Pmax = {pmax:.6f}; Problem 3's policy "
          f"Pr = {pr_policy:.6f}; delta = {args.delta}; {args.seeds} seeds")
    print()
    header = (f"{'mode':<23} {'n/pair':>7} {'entries':>7} {'Pmax in':>8} {'pol ok':>7} "
              f"{'mean width':>10} {'max width':>9} {'secs/seed':>9}")
    print(header)
    print("-" * len(header))
    chosen = args.modes.split(",")
    for label, support, P in MODES:
        if label.split()[0] not in chosen:
            continue
        for n in (int(x) for x in args.samples.split(",")):
            inside = policy_ok = 0
            widths = []
            began = time.perf_counter()
            try:
                sample_interval_mdp(mdp_sampler(world), n, like=world, delta=args.delta,
                                    support=support, min_probability=P, seed=0)
            except ArgumentError as error:  # too few samples for P
                print(f"{label:<21} {n:>7} refused: {str(error).split(';')[-1].strip()}")
                continue
            for seed in range(args.seeds):
                model = sample_interval_mdp(mdp_sampler(world), n, like=world,
                                            delta=args.delta, support=support,
                                            min_probability=P, seed=seed)
                result = certify(model, spec, policy, start)
                inside += result.lower <= pmax <= result.upper
                policy_ok += result.policy_lower <= pr_policy
                widths.append(result.width)
            seconds = (time.perf_counter() - began) / args.seeds
            print(f"{label:<21} {n:>7} {model.n_entries:>7} {inside:>5}/{args.seeds:<2} "
                  f"{policy_ok:>4}/{args.seeds:<2} {np.mean(widths):>10.4f} "
                  f"{np.max(widths):>9.4f} {seconds:>9.2f}", flush=True)
    print()
    default = sample_interval_mdp(mdp_sampler(world), 1000, like=world, seed=0)
    print("the default's assumptions:", *default.assumptions, sep="\n  ")


def save_plot(lines, path):
    """Mean width ``upper − lower`` against samples per pair, log-log, one line each."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    figure = Figure(figsize=(5.0, 3.4), dpi=90)
    ax = figure.add_subplot()
    methods = sorted({method for _, method in lines})
    names = sorted({name for name, _ in lines})
    for (name, method), points in lines.items():
        n, width = np.array(points).T
        ax.loglog(n, width, color=f"C{methods.index(method)}",
                  linestyle=("-", "--")[names.index(name) % 2],
                  marker=("o", "s")[names.index(name) % 2], markersize=4,
                  label=f"{name}, {method}")
    ax.set_xlabel("samples per (state, action)")
    ax.set_ylabel("mean width upper − lower")
    ax.set_title("certified Pmax interval, δ = 0.05")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, format="png")


if __name__ == "__main__":
    main()
