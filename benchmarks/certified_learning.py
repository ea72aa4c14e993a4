"""The certified learner's audit and its cost, against certify's uniform sampling and Q-learning.

Usage::

    python benchmarks/certified_learning.py --problem cs2 --support declared --seeds 100
    python benchmarks/certified_learning.py --problem cs2 --support all --seeds 100
    python benchmarks/certified_learning.py --problem random --seeds 100
    python benchmarks/certified_learning.py --problem cs2 --uniform 3    # certify's n per pair
    python benchmarks/certified_learning.py --problem cs2 --qlearning 5  # Q-learning's episodes

``--problem cs2`` is the paper's case study 2 with h = 2 (``G[0,12] (F[0,2] A & F[0,2] B)``
on the 6 × 6 grid from (1.5, 1.5)); ``--problem random`` draws, for seed i, a random model
from seed i (6 states, 2 actions, every row with a rare successor of probability 10⁻⁴ to
10⁻² into a trap, as ``certify_coverage.py --rare`` does) and learns
``F[0,3] G[0,1] (x > 0.5)`` on it with learner seed i.

For every seed, :func:`stlverify.learn.certified.certified_learning` runs on the problem's
sampler (:func:`~stlverify.certify.intervals.mdp_sampler` of the true model, which the learner
never reads), and the exact engine gives the returned policy's exact value ``policy_exact``
and ``pmax_exact`` on the true model. A seed is a **violation** when ``policy_exact < lower``,
``upper < pmax_exact``, or the result is certified and ``policy_exact < pmax_exact − gap``;
the claim is that the share of violations is at most δ. Printed: the violations, their share
and Clopper–Pearson's one-sided 95 % upper bound on it; how many seeds certified; the median
(and quartiles) of the samples and episodes used.

``--uniform K`` finds, for certify's uniform sampling (the same support, Clopper–Pearson,
δ), the fewest samples per (state, action) on a grid of sizes whose Pmax interval is at most
the gap wide in each of K seeds, and prints the total samples (times the enabled pairs).
``--qlearning K`` runs the Q-learning of ``learn`` (F-MDP, β = 50, constant rate 0.1,
ε = 0.1, 30 000 episodes, 300 checkpoints) for K seeds and prints the episodes and
environment steps (the transitions it sampled) at the first checkpoint where the greedy
policy's exact value is within the gap of Pmax, and at the one after which it stays within it
(:meth:`stlverify.learn.curves.LearningCurve.episodes_to`). Q-learning certifies nothing: the
gap is read off the exact engine, which needs the model.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.stats import beta as beta_distribution

from stlverify.certify import certify, mdp_sampler, sample_interval_mdp
from stlverify.experiments.case_studies import patrol_spec
from stlverify.learn.certified import certified_learning
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.solve import max_satisfaction, satisfaction_probability

TOLERANCE = 1e-9  # the exact engine's rounding, in the violation tests


def random_model(seed: int) -> MDP:
    """6 states, 2 actions; every row of states 0..4 has a rare successor into the trap 5."""
    rng = np.random.default_rng(seed)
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
    return MDP(matrices, {"x": [0, 0, 0, 1, 1, 0], "y": [0, 0, 0, 0, 0, 1]}, initial=0)


def problem(name: str, seed: int):
    """(model, formula, initial state) of the problem for this seed."""
    if name == "cs2":
        world = GridWorld(6, 6)
        return world, patrol_spec(2), world.cell_of(1.5, 1.5)
    return random_model(seed), "F[0,3] G[0,1] (x > 0.5)", 0


def upper_share(wrong: int, seeds: int) -> float:
    """Clopper–Pearson's one-sided 95 % upper bound on a share of `wrong` in `seeds`."""
    return 1.0 if wrong == seeds else float(beta_distribution.ppf(0.95, wrong + 1, seeds - wrong))


def audit(args) -> None:
    rows = []
    start = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        mdp, formula, initial = problem(args.problem, seed)
        began = time.perf_counter()
        result = certified_learning(
            mdp_sampler(mdp), formula, mdp, gap=args.gap, delta=args.delta,
            max_samples=args.max_samples, support=args.support,
            min_probability=args.min_probability, initial=initial, seed=seed,
        )
        seconds = time.perf_counter() - began
        policy_exact = satisfaction_probability(mdp, formula, result.policy, initial)
        pmax = max_satisfaction(mdp, formula, initial).probability
        low = policy_exact < result.lower - TOLERANCE
        high = result.upper < pmax - TOLERANCE
        suboptimal = result.certified and policy_exact < pmax - args.gap - TOLERANCE
        rows.append((seed, result, policy_exact, pmax, low, high, suboptimal))
        if args.verbose:
            print(f"seed {seed:3d}: lower {result.lower:.6f} upper {result.upper:.6f} "
                  f"certified {result.certified!s:5} samples {result.samples:9d} episodes "
                  f"{result.episodes:8d} policy_exact {policy_exact:.6f} pmax {pmax:.6f} "
                  f"{'VIOLATION' if low or high or suboptimal else ''} ({seconds:.1f} s)",
                  flush=True)
    wall = time.perf_counter() - start
    n = len(rows)
    wrong = sum(any(row[4:]) for row in rows)
    certified = [row[1] for row in rows if row[1].certified]
    print(f"problem {args.problem}, support {args.support}, min_probability "
          f"{args.min_probability}, gap {args.gap}, delta {args.delta}, max_samples "
          f"{args.max_samples}, seeds {args.first_seed}..{args.first_seed + n - 1}")
    print(f"violations: {wrong} of {n} (policy_exact < lower: {sum(r[4] for r in rows)}, "
          f"upper < pmax: {sum(r[5] for r in rows)}, certified and policy_exact < pmax - gap: "
          f"{sum(r[6] for r in rows)}); share {wrong / n:.3f}, 95 % upper bound "
          f"{upper_share(wrong, n):.3f}, delta {args.delta}")
    print(f"certified: {len(certified)} of {n}")
    for what, values in (("samples", [r.samples for r in certified]),
                         ("episodes", [r.episodes for r in certified])):
        if values:
            q = np.percentile(values, [25, 50, 75])
            print(f"  {what} of the certified seeds: median {statistics.median(values):.0f} "
                  f"(quartiles {q[0]:.0f}, {q[2]:.0f}; min {min(values)}, max {max(values)})")
    widths = [row[1].upper - row[1].lower for row in rows]
    print(f"  final width upper - lower: median {statistics.median(widths):.4f}, max "
          f"{max(widths):.4f}; true gap pmax - policy_exact: max "
          f"{max(row[3] - row[2] for row in rows):.2e}")
    print(f"wall {wall:.0f} s, {wall / n:.1f} s per seed")


def uniform(args) -> None:
    """Certify's uniform sampling: the fewest n per pair (on a grid) for a width <= gap."""
    sizes = [1000, 2000, 3000, 5000, 7000, 10_000, 15_000, 20_000, 30_000, 50_000, 70_000,
             100_000, 150_000, 200_000, 300_000]
    mdp, formula, initial = problem(args.problem, 0)
    pairs = int(mdp.enabled.sum())
    for n in sizes:
        widths = []
        for seed in range(args.uniform):
            model = sample_interval_mdp(mdp_sampler(mdp), n, like=mdp, delta=args.delta,
                                        support=args.support,
                                        min_probability=args.min_probability, seed=seed)
            certificate = certify(model, formula, initial=initial)
            widths.append(certificate.upper - certificate.lower)
        print(f"certify, support {args.support}: {n} per pair ({n * pairs} samples): width "
              f"max {max(widths):.4f} over {args.uniform} seeds", flush=True)
        if max(widths) <= args.gap:
            print(f"uniform sampling reaches width <= {args.gap} at {n} per pair, "
                  f"{n * pairs} samples ({pairs} pairs)")
            return
    print(f"uniform sampling: width > {args.gap} up to {sizes[-1]} per pair")


def qlearning(args) -> None:
    """Q-learning's episodes to stay within the gap of Pmax, exactly (learning curves)."""
    from stlverify.problem import Problem

    mdp, formula, initial = problem(args.problem, 0)
    prob = Problem(mdp, formula, initial)
    first, stays = [], []
    for seed in range(args.qlearning):
        curve = prob.learning_curve(30_000, checkpoints=300, beta=50.0, learning_rate=0.1,
                                    seed=seed)
        within = np.flatnonzero(curve.pmax - np.asarray(curve.value) <= args.gap)
        reached = None if not len(within) else (int(curve.episodes[within[0]]),
                                                int(curve.steps[within[0]]))
        kept = curve.episodes_to(args.gap)
        kept = None if kept is None else (kept, int(
            curve.steps[list(curve.episodes).index(kept)]))
        print(f"Q-learning seed {seed}: first within {args.gap} of Pmax at (episode, steps) "
              f"{reached}; within it from then to episode 30000: {kept}", flush=True)
        if reached is not None:
            first.append(reached)
        if kept is not None:
            stays.append(kept)
    for what, pairs in (("first within the gap", first), ("within it to the end", stays)):
        if pairs:
            print(f"Q-learning, {what}: {len(pairs)} of {args.qlearning} seeds; median "
                  f"{statistics.median(p[0] for p in pairs):.0f} episodes, "
                  f"{statistics.median(p[1] for p in pairs):.0f} steps")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", choices=("cs2", "random"), default="cs2")
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--gap", type=float, default=0.05)
    parser.add_argument("--delta", type=float, default=0.05)
    parser.add_argument("--max-samples", type=int, default=10_000_000)
    parser.add_argument("--support", choices=("all", "declared", "observed"), default="declared")
    parser.add_argument("--min-probability", type=float, default=None)
    parser.add_argument("--uniform", type=int, default=0, metavar="K",
                        help="certify's uniform sampling over K seeds instead of the audit")
    parser.add_argument("--qlearning", type=int, default=0, metavar="K",
                        help="Q-learning's episodes to the gap over K seeds instead")
    parser.add_argument("--verbose", action="store_true", help="one line per seed")
    args = parser.parse_args()
    if not (0 < args.gap <= 1 and 0 < args.delta < 1 and args.seeds >= 1):
        parser.error("expected 0 < gap <= 1, 0 < delta < 1 and at least one seed")
    if args.uniform:
        uniform(args)
    elif args.qlearning:
        qlearning(args)
    else:
        audit(args)


if __name__ == "__main__":
    main()
