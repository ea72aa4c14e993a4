"""Coverage and width of the certified bounds on the paper's case studies 1 and 2 (h = 2).

Usage::

    python benchmarks/certify_coverage.py                 # 100 seeds at 10^5 samples per pair
    python benchmarks/certify_coverage.py --seeds 20 --quick
    python benchmarks/certify_coverage.py --case 1 --methods clopper-pearson \
        --plot docs/certify-widths.png                    # the figure of docs/certify.md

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

Printed: per interval construction and sample size, the share of seeds where
``lower ≤ Pmax ≤ upper``, the share where ``policy_lower ≤ Pr^π``, the mean and largest
width ``upper − lower``, the mean certified gap ``upper − policy_lower``, and the true gap.
With ``--plot PATH``, the mean width against the samples per pair is drawn (log-log), one
line per case study and construction, and saved as a PNG.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stlverify.certify import certify, mdp_sampler, sample_interval_mdp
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
    parser.add_argument("--quick", action="store_true", help="3 seeds, 10^4 samples")
    args = parser.parse_args()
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
                                            delta=args.delta, method=method, seed=seed)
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
