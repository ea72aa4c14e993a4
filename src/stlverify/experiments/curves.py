"""The paper's learning comparison answered exactly: learning curves over seeds, F-MDP against
τ-MDP, the paper's α_k = 0.95^k against tuned schedules, on case study 2.

For each case study 2 instance (h = 2, 4, 5), learner (the F-MDP, the τ-MDP) and schedule,
:func:`comparison` learns from 20 seeds with exact learning curves
(:func:`stlverify.learn.curves.learning_curve`) and reports, over the seeds, the median and the
10–90 % range of the final exact value and of the episodes after which the greedy policy stays
within 0.05 of Pmax (:meth:`LearningCurve.episodes_to
<stlverify.learn.curves.LearningCurve.episodes_to>`; a seed that is not within 0.05 at the end
counts as never). :func:`comparison_markdown` writes the table, :func:`comparison_figure` the
figure; ``python -m stlverify.experiments.curves --out DIR`` writes both (what
docs/learning.md shows).

The schedules (β = 50, γ = 0.9999 throughout, as the paper):

- ``paper``: ``α_k = 0.95^k``, ε = 0.1 (the paper gives no ε);
- ``constant``: α = 0.1, ε falling linearly from 1 to 0.05 (``reproduce``'s "tuned");
- ``power``: ``α_k = 1 / k^0.6``, ε falling linearly from 1 to 0.05 (a Robbins–Monro rate).

Examples
--------
>>> rows = comparison(hs=(2,), learners=("fmdp",), schedules=("constant",), seeds=2,
...                   episodes=400, checkpoints=4)
>>> [(row["h"], row["learner"], row["schedule"], row["seeds"]) for row in rows]
[(2, 'fmdp', 'constant', 2)]
>>> 0 <= rows[0]["final_median"] <= rows[0]["pmax"] + 1e-12
True
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from stlverify.experiments.case_studies import BETA, CASE_STUDIES, GAMMA, patrol_spec

__all__ = [
    "SCHEDULES",
    "EPSILON_TO",
    "comparison_curves",
    "comparison",
    "comparison_markdown",
    "comparison_figure",
]

#: The schedules compared: name → (learning rate, exploration), as spec mappings.
SCHEDULES = {
    "paper": ({"kind": "exponential", "base": 0.95}, {"kind": "constant", "value": 0.1}),
    "constant": ({"kind": "constant", "value": 0.1}, {"kind": "linear", "start": 1.0,
                                                      "end": 0.05}),
    "power": ({"kind": "power", "omega": 0.6}, {"kind": "linear", "start": 1.0, "end": 0.05}),
}
#: How close to Pmax a curve must stay: episodes to 0.05 of Pmax.
EPSILON_TO = 0.05
#: How the table names the schedules and learners.
SCHEDULE_LABELS = {"paper": "α_k = 0.95^k, ε = 0.1 (paper)",
                   "constant": "α = 0.1, ε 1 → 0.05",
                   "power": "α_k = k^-0.6, ε 1 → 0.05"}
LEARNER_LABELS = {"fmdp": "F-MDP", "tau": "τ-MDP"}


def _problem(h: int, memory_budget: int | None = None):
    from stlverify.budget import DEFAULT_MEMORY_BUDGET
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.problem import Problem

    budget = DEFAULT_MEMORY_BUDGET if memory_budget is None else memory_budget
    world = GridWorld(6, 6, memory_budget=budget)
    return Problem(world, patrol_spec(h), world.cell_of(1.5, 1.5), memory_budget=budget)


def comparison_curves(problem, learner: str, schedule: str, seeds: Sequence[int],
                      episodes: int, checkpoints: int) -> list:
    """One exact learning curve per seed for a learner and a schedule of :data:`SCHEDULES`."""
    from stlverify.learn.schedules import schedule_from_spec

    rate, epsilon = (schedule_from_spec(spec) for spec in SCHEDULES[schedule])
    return [
        problem.learning_curve(episodes, checkpoints=checkpoints, on=learner, beta=BETA,
                               gamma=GAMMA, learning_rate=rate, epsilon=epsilon, seed=seed)
        for seed in seeds
    ]


def _spread(values: np.ndarray) -> tuple[float, float, float]:
    return (float(np.median(values)), float(np.percentile(values, 10)),
            float(np.percentile(values, 90)))


def summarise(curves: list, epsilon: float = EPSILON_TO) -> dict[str, Any]:
    """The table row of one learner and schedule: final values and episodes to ε over seeds."""
    finals = np.array([curve.value[-1] for curve in curves])
    reached = [curve.episodes_to(epsilon) for curve in curves]
    settled = [e for e in reached if e is not None]
    median, low, high = _spread(finals)
    row = {"seeds": len(curves), "pmax": float(curves[0].pmax), "final_median": median,
           "final_p10": low, "final_p90": high, "reached": len(settled)}
    # episodes to ε over all seeds, a seed never within ε counted as infinitely many
    # (nearest ranks: no interpolation with infinity)
    every = np.array([np.inf if e is None else e for e in reached], float)
    for name, q in (("median", 50), ("p10", 10), ("p90", 90)):
        value = float(np.percentile(every, q, method="nearest"))
        row[f"episodes_to_{name}"] = int(value) if np.isfinite(value) else None  # None: never
    row["episodes_to"] = reached  # per seed, None for never
    return row


def comparison(
    hs: Sequence[int] = (2, 4, 5),
    learners: Sequence[str] = ("fmdp", "tau"),
    schedules: Sequence[str] = tuple(SCHEDULES),
    seeds: int = 20,
    episodes: int = 10_000,
    checkpoints: int = 25,
    keep_curves: bool = False,
    first_seed: int = 0,
    memory_budget: int | None = None,
) -> list[dict[str, Any]]:
    """The comparison table: one row per (h, learner, schedule), over `seeds` seeds.

    The seeds are ``first_seed … first_seed + seeds − 1``, the same for every row;
    `memory_budget` bounds each product and learning run (4 GiB by default).

    Returns
    -------
    list of dict
        ``h``, ``learner``, ``schedule``, ``seeds``, ``pmax``, the final value's median,
        10th and 90th percentiles, ``reached`` (seeds within 0.05 of Pmax at the end), the
        episodes-to-0.05's median and percentiles (None for never: a seed never within 0.05
        counts as infinitely many episodes), ``episodes_to`` (each seed's, None for never),
        ``seconds``; with
        `keep_curves` the curves too (key ``"_curves"``).
    """
    rows = []
    for h in hs:
        problem = _problem(h, memory_budget)
        for learner in learners:
            for schedule in schedules:
                start = time.perf_counter()
                curves = comparison_curves(problem, learner, schedule,
                                           range(first_seed, first_seed + seeds), episodes,
                                           checkpoints)
                row = {"h": h, "learner": learner, "schedule": schedule, **summarise(curves),
                       "episodes": episodes, "checkpoints": checkpoints,
                       "seconds": time.perf_counter() - start}
                if keep_curves:
                    row["_curves"] = curves
                rows.append(row)
    return rows


def _episodes(value: int | None) -> str:
    return "never" if value is None else f"{value:,}"


def comparison_markdown(rows: list[dict[str, Any]]) -> str:
    """The comparison as a Markdown table."""
    paper = {study.h: study.paper_value for study in CASE_STUDIES if study.h is not None}
    lines = [
        "| h | Pmax | paper | learner | schedule | final exact value: median [10 %, 90 %] "
        "| seeds within 0.05 at the end | episodes to 0.05 of Pmax: median [10 %, 90 %] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['h']} | {row['pmax']:.4f} | {paper.get(row['h'], '')} | "
            f"{LEARNER_LABELS[row['learner']]} | {SCHEDULE_LABELS[row['schedule']]} | "
            f"{row['final_median']:.4f} [{row['final_p10']:.4f}, {row['final_p90']:.4f}] | "
            f"{row['reached']} / {row['seeds']} | {_episodes(row['episodes_to_median'])} "
            f"[{_episodes(row['episodes_to_p10'])}, {_episodes(row['episodes_to_p90'])}] |"
        )
    return "\n".join(lines) + "\n"


def comparison_figure(rows: list[dict[str, Any]], schedules: Sequence[str] = ("paper",
                                                                               "constant")):
    """One panel per h: the median and 10–90 % band of each learner under `schedules`."""
    from matplotlib.figure import Figure

    from stlverify.plot import learning_curve_figure

    paper = {study.h: study.paper_value for study in CASE_STUDIES if study.h is not None}
    hs = sorted({row["h"] for row in rows})
    fig = Figure(figsize=(4.2 * len(hs), 4.4), layout="constrained")
    axes = fig.subplots(1, len(hs), squeeze=False)[0]
    for ax, h in zip(axes, hs, strict=True):
        for row in rows:
            if row["h"] != h or row["schedule"] not in schedules or "_curves" not in row:
                continue
            learning_curve_figure(
                row["_curves"], paper_value=paper.get(h), ax=ax,
                label=f"{LEARNER_LABELS[row['learner']]}, {row['schedule']}")
        ax.set_title(f"case study 2, h = {h}")
    # the learners are the same in every panel: one legend for the figure, below the panels;
    # Pmax and the paper's value differ by panel, so their entries are named without numbers
    handles, labels = axes[0].get_legend_handles_labels()
    generic = {"pmax": "exact Pmax", "paper": "paper's learned value"}
    labels = [generic.get(handle.get_gid(), label) for handle, label in zip(handles, labels,
                                                                           strict=True)]
    for ax in axes:
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize="small")
    return fig


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m stlverify.experiments.curves --out DIR``: the table and figure of
    docs/learning.md."""
    parser = argparse.ArgumentParser(description="The exact learning comparison of case study 2")
    parser.add_argument("--out", required=True, help="folder for the .md, .json and .png")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--episodes", type=int, default=10_000)
    parser.add_argument("--checkpoints", type=int, default=25)
    parser.add_argument("--h", type=int, nargs="+", default=[2, 4, 5])
    args = parser.parse_args(argv)
    from stlverify.files import output_folder, write_atomically
    from stlverify.plot import save

    folder = output_folder(args.out, "--out")
    folder.mkdir(exist_ok=True)
    start = time.perf_counter()
    rows = comparison(args.h, seeds=args.seeds, episodes=args.episodes,
                      checkpoints=args.checkpoints, keep_curves=True)
    seconds = time.perf_counter() - start
    write_atomically(Path(folder) / "learning_comparison.md", comparison_markdown(rows))
    plain = [{key: value for key, value in row.items() if not key.startswith("_")}
             for row in rows]
    write_atomically(Path(folder) / "learning_comparison.json",
                     json.dumps({"rows": plain, "seconds": seconds}, indent=2))
    save(comparison_figure(rows), Path(folder) / "learning_comparison", dpi=80)
    print(comparison_markdown(rows))
    print(f"{seconds:.0f} s")


if __name__ == "__main__":
    main()
