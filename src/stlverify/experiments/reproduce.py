"""Reproduce the paper's case studies end to end, with the exact numbers beside the learned ones.

For each case study: the exact maximal satisfaction probability (Problem 1), Q-learning on the
F-MDP with the paper's parameters, the learned policy's exact satisfaction probability and its
500-roll-out estimate with a confidence interval, the paper's reported value, the F-MDP's and
τ-MDP's sizes, and Q-learning on the τ-MDP too (τ = 6 included, which the paper's MATLAB could
not allocate). Then the paper's Fig. 2b: the distribution of the learned policy's satisfaction
probability over independent runs, F-MDP against τ-MDP, for τ = 3. Last, exact learning
curves on case study 2 (h = 2, 4, 5): the F-MDP's greedy policy judged exactly at
checkpoints, the paper's α_k = 0.95^k against the tuned schedule, over a few seeds
(:mod:`stlverify.experiments.curves`, which also gives docs/learning.md's full comparison).

The paper's parameters are in :mod:`stlverify.experiments.case_studies`; the one it leaves
open is the exploration rate:

>>> EPSILON, HISTOGRAM_RUNS, CURVE_SEEDS
(0.1, 75, 10)
>>> report = reproduce(quick=True)          # doctest: +SKIP
>>> print(markdown_table(report))           # doctest: +SKIP
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from stlverify.experiments.case_studies import (
    BETA,
    CASE_STUDIES,
    GAMMA,
    LEARNING_RATE_BASE,
    TUNED_EPSILON,
    TUNED_LEARNING_RATE,
    CaseStudy,
)
from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.files import write_atomically

__all__ = ["reproduce", "Report", "EPSILON", "HISTOGRAM_RUNS", "CURVE_SEEDS"]

#: Exploration rate: the paper does not print one.
EPSILON = 0.1
#: Independent runs per memory in the histogram of Fig. 2b (paper: 75).
HISTOGRAM_RUNS = 75
#: Seeds per schedule of the learning curves (3 with ``quick``); 20 in docs/learning.md.
CURVE_SEEDS = 10
#: Checkpoints of each learning curve.
CURVE_CHECKPOINTS = 20


@dataclass(frozen=True)
class Report:
    """What :func:`reproduce` computed; ``as_json()`` is what ``stlverify reproduce`` prints."""

    case_studies: list[dict]
    histogram: dict
    parameters: dict
    seconds: float
    files: list[str] = field(default_factory=list)
    #: Rows of :func:`stlverify.experiments.curves.comparison`: per h and schedule, the final
    #: exact value and the episodes to 0.05 of Pmax over the seeds.
    curves: list[dict] = field(default_factory=list)

    def as_json(self) -> dict:
        """A JSON-ready dictionary (sample trajectories left out)."""
        data = asdict(self)
        for name in ("case_studies", "curves"):
            data[name] = [
                {key: value for key, value in row.items() if not key.startswith("_")}
                for row in data[name]
            ]
        return data


def _learn_and_judge(
    world, study: CaseStudy, initial: int, product, episodes: int, seed: int, tuned: bool,
    budget: int,
):
    from stlverify.learn import Constant, Exponential, Linear, q_learning
    from stlverify.solve import satisfaction_probability

    if tuned:
        rate, epsilon = Constant(TUNED_LEARNING_RATE), Linear(*TUNED_EPSILON)
    else:
        rate, epsilon = Exponential(LEARNING_RATE_BASE), Constant(EPSILON)
    learned = q_learning(
        product, episodes, BETA, GAMMA, rate, epsilon, seed, initial=initial, progress=False,
        memory_budget=budget,
    )
    exact = satisfaction_probability(world, study.spec, learned.policy, initial, budget)
    return learned, exact


def _case_study_row(
    world, study: CaseStudy, index: int, quick: bool, seed: int, budget: int
) -> dict:
    from stlverify.learn import rollout
    from stlverify.product import FlagMDP, TauMDP
    from stlverify.solve import max_satisfaction

    initial = int(world.cell_of(*study.initial_point))
    best = max_satisfaction(world, study.spec, initial, memory_budget=budget)
    fmdp = FlagMDP(world, study.spec, budget)
    episodes = max(study.episodes // 10, 200) if quick else study.episodes
    learned, exact = _learn_and_judge(world, study, initial, fmdp, episodes, seed + index,
                                      tuned=False, budget=budget)
    rolled = rollout(world, study.spec, learned.policy, n=500, seed=seed + 1000 + index,
                     initial=initial, memory_budget=budget)
    tuned, tuned_exact = _learn_and_judge(world, study, initial, fmdp, episodes,
                                          seed + 3000 + index, tuned=True, budget=budget)
    tuned_rolled = rollout(world, study.spec, tuned.policy, n=500, seed=seed + 4000 + index,
                           initial=initial, memory_budget=budget)
    tau = TauMDP(world, study.spec, budget)
    tau_learned, tau_exact = _learn_and_judge(world, study, initial, tau, episodes,
                                              seed + 2000 + index, tuned=True, budget=budget)
    return {
        "name": study.name,
        "spec": study.spec,
        "initial": initial,
        "initial_point": list(study.initial_point),
        "pmax": best.probability,
        "pr_learned_exact": exact,
        "pr_learned_rollout": rolled.estimate,
        "rollout_interval": list(rolled.interval),
        "rollouts": rolled.n,
        "paper_value": study.paper_value,
        "episodes": episodes,
        "fmdp_states": fmdp.n_states,
        "fmdp_q_entries": fmdp.n_q_entries,
        "fmdp_train_seconds": learned.train_seconds,
        "fmdp_updates": learned.updates,
        "tau": tau.tau,
        "tau_mdp_states": tau.n_full_histories,
        "tau_mdp_states_with_prefixes": tau.n_states,
        "tau_q_entries": tau.n_q_entries,
        "tuned_pr_learned_exact": tuned_exact,
        "tuned_pr_learned_rollout": tuned_rolled.estimate,
        "tuned_rollout_interval": list(tuned_rolled.interval),
        "tau_train_seconds": tau_learned.train_seconds,
        "tau_pr_learned_exact": tau_exact,
        "_trajectory": tuned_rolled.trajectories[int(np.argmax(tuned_rolled.satisfied))].tolist()
        if tuned_rolled.successes else tuned_rolled.trajectories[0].tolist(),
    }


def _histogram(world, quick: bool, seed: int, budget: int) -> dict:
    from stlverify.product import FlagMDP, TauMDP
    from stlverify.solve import max_satisfaction

    study = CASE_STUDIES[1]  # case study 2 with h = 2: tau = 3, as in the paper's Fig. 2b
    initial = int(world.cell_of(*study.initial_point))
    runs = 15 if quick else HISTOGRAM_RUNS
    episodes = 2000 if quick else study.episodes
    samples: dict[str, list[float]] = {"F-MDP": [], "tau-MDP": []}
    products = {"F-MDP": FlagMDP(world, study.spec, budget),
                "tau-MDP": TauMDP(world, study.spec, budget)}
    for run in range(runs):  # independent runs: one learning problem each
        for label, product in products.items():
            offset = 0 if label == "F-MDP" else 500_000
            _, exact = _learn_and_judge(world, study, initial, product, episodes,
                                        seed + 10_000 + offset + run, tuned=True, budget=budget)
            samples[label].append(exact)
    return {
        "name": study.name,
        "runs": runs,
        "episodes": episodes,
        "pmax": max_satisfaction(world, study.spec, initial, memory_budget=budget).probability,
        "samples": samples,
        "mean": {label: float(np.mean(values)) for label, values in samples.items()},
    }


def markdown_table(report: Report) -> str:
    """The case-study table in Markdown."""
    lines = [
        "| case study | initial | exact Pmax | paper's parameters: learned, exact "
        "| … 500 roll-outs (95% CI) | paper | tuned: learned, exact | … 500 roll-outs "
        "| τ-MDP tuned, exact | F-MDP states | τ-MDP states (τ) | Q entries F / τ "
        "| train F / τ (ms) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in report.case_studies:
        low, high = row["rollout_interval"]
        tuned_low, tuned_high = row["tuned_rollout_interval"]
        lines.append(
            f"| {row['name']} | {row['initial']} {tuple(row['initial_point'])} | "
            f"{row['pmax']:.4f} | {row['pr_learned_exact']:.4f} | "
            f"{row['pr_learned_rollout']:.4f} [{low:.4f}, {high:.4f}] | {row['paper_value']} | "
            f"{row['tuned_pr_learned_exact']:.4f} | {row['tuned_pr_learned_rollout']:.4f} "
            f"[{tuned_low:.4f}, {tuned_high:.4f}] | {row['tau_pr_learned_exact']:.4f} | "
            f"{row['fmdp_states']:,} | {row['tau_mdp_states']:,} ({row['tau']}) | "
            f"{row['fmdp_q_entries']:,} / {row['tau_q_entries']:,} | "
            f"{1000 * row['fmdp_train_seconds']:.1f} / {1000 * row['tau_train_seconds']:.1f} |"
        )
    histogram = report.histogram
    means = histogram["mean"]
    lines += [
        "",
        "Paper's parameters: β = 50, γ = 0.9999, α_k = 0.95^k per episode, ε = 0.1 (the paper "
        "gives none). Tuned: the same with α = 0.1 and ε falling linearly from 1 to 0.05.",
        "",
        f"Fig. 2b ({histogram['name']}, τ = 3, tuned): exact satisfaction probability of the "
        f"learned policy over {histogram['runs']} independent runs of {histogram['episodes']} "
        "episodes; "
        f"mean {means['F-MDP']:.4f} on the F-MDP, {means['tau-MDP']:.4f} on the τ-MDP; "
        f"exact Pmax {histogram['pmax']:.4f}.",
    ]
    if report.curves:
        from stlverify.experiments.curves import comparison_markdown

        first = report.curves[0]
        lines += [
            "",
            f"Exact learning curves (case study 2, F-MDP, {first['seeds']} seeds, "
            f"{first['episodes']} episodes, {first['checkpoints']} checkpoints): the greedy "
            "policy's exact Pr at each checkpoint; episodes to 0.05 of Pmax is the first "
            "checkpoint after which it stays within 0.05.",
            "",
            comparison_markdown(report.curves).rstrip("\n"),
        ]
    return "\n".join(lines) + "\n"


def _figures(world, report: Report, out: Path) -> list[str]:
    from stlverify.experiments.case_studies import CASE_STUDIES as studies
    from stlverify.plot import grid_figure, satisfaction_histogram, save

    files = []
    for study, row in zip(studies, report.case_studies, strict=True):
        figure = grid_figure(
            world, study.regions, trajectory=np.array(row["_trajectory"]),
            initial=row["initial"], title=f"{row['name']}: a sample trajectory",
        )
        stem = out / row["name"].replace(",", "").replace(" = ", "").replace(" ", "_")
        files += [str(path) for path in save(figure, stem)]
    histogram = report.histogram
    figure = satisfaction_histogram(
        {label: np.array(values) for label, values in histogram["samples"].items()},
        exact=histogram["pmax"],
        title=f"{histogram['name']}: Pr over {histogram['runs']} runs (τ = 3, tuned)",
    )
    files += [str(path) for path in save(figure, out / "fig2b_histogram")]
    if report.curves and "_curves" in report.curves[0]:
        from stlverify.experiments.curves import comparison_figure

        figure = comparison_figure(report.curves)
        files += [str(path) for path in save(figure, out / "learning_curves")]
    return files


def _curves(quick: bool, seed: int, budget: int) -> list[dict]:
    from stlverify.experiments.curves import comparison

    study = CASE_STUDIES[1]
    return comparison(
        hs=(2, 4, 5), learners=("fmdp",), schedules=("paper", "constant"),
        seeds=3 if quick else CURVE_SEEDS,
        episodes=max(study.episodes // 10, 200) if quick else study.episodes,
        checkpoints=CURVE_CHECKPOINTS, keep_curves=True, first_seed=seed + 20_000,
        memory_budget=budget,
    )


def reproduce(
    quick: bool = False, out: str | os.PathLike[str] | None = None, seed: int = 0,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> Report:
    """Run the paper's case studies and compare with the exact numbers.

    Parameters
    ----------
    quick : bool
        Fewer episodes and runs (about a tenth; 3 seeds of curves): a smoke run in seconds.
    out : path, optional
        Folder for ``results.md``, ``results.json`` and the figures (PNG and SVG).
    seed : int
        Base seed; every learning run and roll-out batch derives its own from it.
    memory_budget : int, optional
        Bytes each product, solve and learning run may take (default 4 GiB).

    Returns
    -------
    Report
    """
    from stlverify.mdp.gridworld import GridWorld

    start = time.perf_counter()
    world = GridWorld(6, 6, memory_budget=memory_budget)
    rows = [
        _case_study_row(world, study, index, quick, seed, memory_budget)
        for index, study in enumerate(CASE_STUDIES)
    ]
    histogram = _histogram(world, quick, seed, memory_budget)
    curves = _curves(quick, seed, memory_budget)
    parameters = {
        "beta": BETA, "gamma": GAMMA, "learning_rate": f"{LEARNING_RATE_BASE}^k",
        "epsilon": EPSILON, "seed": seed, "quick": quick, "grid": "6x6, p_intended 0.93",
        "tuned_learning_rate": TUNED_LEARNING_RATE,
        "tuned_epsilon": f"linear {TUNED_EPSILON[0]} -> {TUNED_EPSILON[1]}",
    }
    report = Report(rows, histogram, parameters, time.perf_counter() - start, curves=curves)
    files: list[str] = []
    if out is not None:
        folder = Path(out)
        folder.mkdir(parents=True, exist_ok=True)
        files = _figures(world, report, folder)
        table = folder / "results.md"
        write_atomically(table, "# stlverify reproduce\n\n" + markdown_table(report))
        files.append(str(table))
        data = folder / "results.json"
        files.append(str(data))
        report = Report(rows, histogram, parameters, time.perf_counter() - start, files, curves)
        write_atomically(data, json.dumps(report.as_json(), indent=2))
    return report
