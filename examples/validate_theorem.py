"""Validate the paper's Theorem 1 with exact numbers: its case studies, then a counterexample search.

Theorem 1 (Venkataraman, Aksaray, Seiler, L4DC 2020) claims that every policy optimal for the
log-sum-exp surrogate on the F-MDP (Problem 3) satisfies Φ with probability at least
``Pr1 − log(T − τ + 2)/β``, Pr1 the true optimum (Problem 1). This script prints, per instance,
both sides — Pr1 by backward induction, and the least and greatest Pr over all
Problem-3-optimal policies — and whether the inequality holds for all of them and for some;
then it searches small random MDPs for violations, shrinks them, and prints each with the
``stlverify bound`` command that replays it.

Usage::

    python examples/validate_theorem.py            # about 20 s (2000 random instances)
    python examples/validate_theorem.py --quick    # a few seconds
    python examples/validate_theorem.py --out results/theorem   # also write tables, models

Nothing is written without ``--out``.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from dataclasses import asdict
from pathlib import Path

from stlverify.experiments.case_studies import (
    BETA,
    CASE_STUDIES,
    GAMMA,
    LEARNING_RATE_BASE,
)
from stlverify.experiments.reproduce import EPSILON, TUNED_EPSILON, TUNED_LEARNING_RATE
from stlverify.learn import Constant, Exponential, Linear, q_learning
from stlverify.mdp.gridworld import GridWorld
from stlverify.product import FlagMDP
from stlverify.theorem import check_bound, search_counterexamples

#: β values per case study (the paper's 50 among them).
BETAS = (1.0, 10.0, 50.0, 500.0, 1e4, 1e5)
QUICK_BETAS = (10.0, 50.0, 1e5)
#: A grid world that is not the paper's: moves go as intended with probability 0.65 only. There
#: Problem 3's optimal policies lose probability on case study 2 with h = 4, and the theorem
#: fails once β is large enough (about 840).
SLIPPERY = 0.65
SLIPPERY_BETAS = (50.0, 500.0, 1000.0, 1e4)


def parse_arguments(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Check Theorem 1 of the F-MDP paper on its case studies and on small "
        "random MDPs, with exact numbers.",
    )
    parser.add_argument("--quick", action="store_true", help="fewer β values and draws")
    parser.add_argument("--out", metavar="DIR", help="write results.md, results.json and the "
                        "counterexamples' model files into DIR")
    parser.add_argument("--seed", type=int, default=0, help="seed of the search and of "
                        "Q-learning (0)")
    parser.add_argument("--draws", type=int, help="random instances searched (default 2000, "
                        "--quick 300)")
    parser.add_argument("--no-learn", action="store_true", help="skip Q-learning")
    args = parser.parse_args(argv)
    if args.draws is not None and args.draws < 0:
        parser.error(f"--draws: expected a number >= 0, got {args.draws}")
    return args


def learned_policies(world: GridWorld, study, initial: int, episodes: int, seed: int) -> dict:
    """The greedy policies Q-learning finds on the F-MDP: paper's parameters and tuned."""
    product = FlagMDP(world, study.spec)
    configurations = {
        "paper": (Exponential(LEARNING_RATE_BASE), Constant(EPSILON)),
        "tuned": (Constant(TUNED_LEARNING_RATE), Linear(*TUNED_EPSILON)),
    }
    return {
        name: q_learning(product, episodes, BETA, GAMMA, rate, epsilon, seed,
                         initial=initial, progress=False).policy
        for name, (rate, epsilon) in configurations.items()
    }


def case_study_rows(betas, learn: bool, quick: bool, seed: int) -> list[dict]:
    rows = []
    worlds = [
        ("6x6", GridWorld(6, 6), CASE_STUDIES, betas),
        (f"6x6, p = {SLIPPERY}", GridWorld(6, 6, p_intended=SLIPPERY), CASE_STUDIES[2:3],
         SLIPPERY_BETAS),
    ]
    for label, world, studies, world_betas in worlds:
        for study in studies:
            initial = int(world.cell_of(*study.initial_point))
            policies = {}
            if learn and label == "6x6":
                episodes = study.episodes // 10 if quick else study.episodes
                policies = learned_policies(world, study, initial, episodes, seed)
            for beta in world_betas:
                check = check_bound(world, study.spec, beta, initial)
                learned = {
                    name: check_bound(world, study.spec, beta, initial, learned=policy)
                    for name, policy in policies.items()
                }
                rows.append({
                    "world": label, "name": study.name, "spec": study.spec,
                    "initial": initial, **asdict(check),
                    "pr_learned": {name: c.pr_learned for name, c in learned.items()},
                    "learned_lower_holds": {
                        name: c.learned_lower_holds for name, c in learned.items()
                    },
                })
    return rows


def verdict(row: dict) -> str:
    if row["holds"]:
        return "holds"
    return "FAILS (some hold)" if row["lower_holds_for_some"] else "FAILS (all)"


def case_study_table(rows: list[dict]) -> str:
    lines = [
        ("| world | instance | β | Pr1 | [Pr3 min, max] | gap | lower bound | Theorem 1 | "
         "Pr learned: paper α / tuned |"),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        learned = row["pr_learned"]
        learned_text = (
            " / ".join(f"{learned[name]:.4f}" for name in ("paper", "tuned"))
            if learned else "–"
        )
        lines.append(
            f"| {row['world']} | {row['name']} | {row['beta']:g} | {row['pr_optimal']:.6f} | "
            f"[{row['pr_lse_min']:.6f}, {row['pr_lse_max']:.6f}] | {row['gap']:.3g} | "
            f"{row['lower_bound']:.6f} | {verdict(row)} | {learned_text} |"
        )
    return "\n".join(lines)


def describe_model(mdp) -> str:
    """The transitions of a small model, one line per state and action."""
    P = mdp.to_dense()
    lines = []
    for s in range(mdp.n_states):
        value = ", ".join(f"{name}={column[s]:g}" for name, column in mdp.valuations.items())
        moves = "; ".join(
            f"{mdp.actions[a]}: " + ", ".join(
                f"{P[a, s, t]:g}→s{t}" for t in range(mdp.n_states) if P[a, s, t] > 0
            )
            for a in range(mdp.n_actions)
        )
        lines.append(f"    s{s} ({value}): {moves}")
    return "\n".join(lines)


def counterexample_table(cases) -> str:
    lines = [
        ("| # | states | actions | Φ | aligned | β | Pr1 | [Pr3 min, max] | gap | fails for β > "
         "| all fail | draws |"),
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for number, case in enumerate(cases, start=1):
        check = case.check
        spec = case.spec.replace("|", r"\|")  # a | in a table cell, even in code, splits it
        lines.append(
            f"| {number} | {case.mdp.n_states} | {case.mdp.n_actions} | `{spec}` | "
            f"{'yes' if check.aligned else 'no'} | {case.beta:g} | {check.pr_optimal:.6g} | "
            f"[{check.pr_lse_min:.6g}, {check.pr_lse_max:.6g}] | {check.gap:.3g} | "
            f"{case.beta_threshold:.4g} | {'yes' if case.fails_for_all else 'no'} | "
            f"{len(case.draws)} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = parse_arguments(argv)
    start = time.perf_counter()
    draws = args.draws if args.draws is not None else (300 if args.quick else 2000)
    betas = QUICK_BETAS if args.quick else BETAS

    print("Theorem 1: Pr1 − log(T − τ + 2)/β ≤ Pr[Φ] of every Problem-3-optimal policy ≤ Pr1")
    print("\n## The paper's case studies (6×6 grid world, initial cell (1.5, 1.5))\n")
    rows = case_study_rows(betas, not args.no_learn, args.quick, args.seed)
    table = case_study_table(rows)
    print(table)
    print(
        "\nPr learned: the exact Pr of the greedy F-MDP policy Q-learning finds with β = 50 "
        "(the paper's α_k = 0.95^k, ε = 0.1; tuned: α = 0.1, ε 1 → 0.05); it is not a "
        "Problem-3-optimal policy, so it does not test the theorem."
    )

    searched = time.perf_counter()
    cases = search_counterexamples(n=draws, seed=args.seed)
    search_seconds = time.perf_counter() - searched
    violations = sum(len(case.draws) for case in cases)
    aligned = [case for case in cases if case.check.aligned]
    misaligned = [case for case in cases if not case.check.aligned]
    print(
        f"\n## Search: {draws} random instances (2–4 states, 2–3 actions, probabilities k/8, "
        f"intervals from 0, bounds ≤ 2, ≤ 2 sub-formulae; seed {args.seed}; "
        f"{search_seconds:.1f} s)\n"
    )
    print(
        f"{violations} draws violate the theorem, shrunk to {len(cases)} distinct instances, "
        f"{len(aligned)} of them with an aligned formula (the flags exact: the proof's error "
        f"alone); upper inequality violated: "
        f"{'never' if all(case.check.upper_holds for case in cases) else 'YES'}.\n"
    )
    print(counterexample_table(cases))
    out = Path(args.out) if args.out else None
    folders = {}
    for number, case in enumerate(cases, start=1):
        folder = (out / "counterexamples" / f"{number:02d}") if out else Path(f"cex-{number:02d}")
        folders[number] = folder
    for title, chosen in (("aligned (the proof's error alone)", aligned),
                          ("misaligned (the flags are not exact either)", misaligned)):
        if not chosen:
            continue
        case = chosen[0]
        number = cases.index(case) + 1
        print(f"\nSmallest counterexample, {title}: #{number}, Φ = {case.spec}, "
              f"initial state s0, β = {case.beta:g}")
        print(describe_model(case.mdp))
        check = case.check
        print(f"    Pr1 = {check.pr_optimal:.6g}; Problem 3: expected satisfied windows "
              f"{check.expected_count:.6g} of {check.n_windows}, Pr[Φ] ∈ "
              f"[{check.pr_lse_min:.6g}, {check.pr_lse_max:.6g}]; claimed gap "
              f"log({check.T - check.tau + 2})/β = {check.gap:.4g}; fails for every "
              f"β > {case.beta_threshold:.4g}")
        print(f"    {case.command(folders[number] / 'model.json')}")
        replay = shlex.join(["stlverify", "bound", "--counterexample", str(folders[number])])
        print(f"    {replay}   (the same check)")
    if not out:
        print("\n(the commands read the folders that --out DIR writes)")

    seconds = time.perf_counter() - start
    if out:
        out.mkdir(parents=True, exist_ok=True)
        for number, case in enumerate(cases, start=1):
            case.write(folders[number])
        (out / "results.md").write_text(
            "# Theorem 1, checked\n\n## Case studies\n\n" + table + "\n\n## Search\n\n"
            + counterexample_table(cases) + "\n", encoding="utf-8",
        )
        results = {
            "case_studies": rows,
            "search": {
                "draws": draws, "seed": args.seed, "violations": violations,
                "seconds": search_seconds,
                "counterexamples": [
                    {"folder": str(folders[number]), "spec": case.spec, "beta": case.beta,
                     "states": case.mdp.n_states, "actions": case.mdp.n_actions,
                     "beta_threshold": case.beta_threshold, "draws": list(case.draws),
                     "command": case.command(folders[number] / "model.json"),
                     **asdict(case.check)}
                    for number, case in enumerate(cases, start=1)
                ],
            },
            "seconds": seconds,
        }
        (out / "results.json").write_text(
            json.dumps(results, indent=2, default=_finite) + "\n", encoding="utf-8"
        )
        print(f"\nwrote {out}/results.md, results.json and {len(cases)} counterexample folders")
    print(f"\n{seconds:.1f} s")
    return 0


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    raise TypeError(f"not JSON: {value!r}")


if __name__ == "__main__":
    sys.exit(main())
