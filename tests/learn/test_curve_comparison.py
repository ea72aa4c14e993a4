"""The paper's comparison (stlverify.experiments.curves): its rows against learning again.

Each row's final values are the exact values of policies learned again without checkpoints
and judged by backward induction; the spread by numpy's percentiles; episodes to 0.05 by the
definition (tests/conftest.py); the table and the figure hold one entry per row.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import first_settled

from stlverify.experiments.case_studies import patrol_spec
from stlverify.experiments.curves import (
    SCHEDULES,
    comparison,
    comparison_figure,
    comparison_markdown,
)
from stlverify.learn.qlearning import q_learning
from stlverify.learn.schedules import schedule_from_spec
from stlverify.mdp.gridworld import GridWorld
from stlverify.product import FlagMDP
from stlverify.solve import satisfaction_probability

EPISODES, SEEDS = 3000, 4


@pytest.fixture(scope="module")
def rows():
    return comparison(hs=(2,), learners=("fmdp",), schedules=("paper", "constant"),
                      seeds=SEEDS, episodes=EPISODES, checkpoints=6, keep_curves=True,
                      first_seed=5)


def test_final_values_are_those_of_learning_again(rows):
    world, start = GridWorld(6, 6), 7
    spec = patrol_spec(2)
    for row in rows:
        rate, epsilon = (schedule_from_spec(s) for s in SCHEDULES[row["schedule"]])
        finals = []
        for seed in range(5, 5 + SEEDS):
            learned = q_learning(FlagMDP(world, spec), EPISODES, 50, 0.9999, rate, epsilon,
                                 seed=seed, initial=start, progress=False)
            finals.append(satisfaction_probability(world, spec, learned.policy, start))
        assert [curve.value[-1] for curve in row["_curves"]] == pytest.approx(finals, abs=1e-12)
        assert row["final_median"] == pytest.approx(np.median(finals), abs=1e-12)
        assert row["final_p10"] == pytest.approx(np.percentile(finals, 10), abs=1e-12)
        assert row["final_p90"] == pytest.approx(np.percentile(finals, 90), abs=1e-12)
    constant = next(row for row in rows if row["schedule"] == "constant")
    assert constant["final_p90"] > 0.5  # the tuned schedule learns: the check has teeth


def test_episodes_to_by_definition(rows):
    for row in rows:
        reached = [first_settled(curve.value, row["pmax"], curve.episodes, 0.05)
                   for curve in row["_curves"]]
        assert row["episodes_to"] == reached
        assert row["reached"] == sum(value is not None for value in reached)
        # nearest-rank percentiles with "never" as infinity
        every = sorted(np.inf if value is None else value for value in reached)
        for name, q in (("median", 50), ("p10", 10), ("p90", 90)):
            expected = every[int(round(q / 100 * (len(every) - 1)))]
            got = row[f"episodes_to_{name}"]
            assert (got is None and expected == np.inf) or got == expected


def test_the_table_and_figure_have_a_row_and_a_curve_each(rows):
    table = comparison_markdown(rows)
    lines = [line for line in table.splitlines() if line.startswith("| 2 |")]
    assert len(lines) == len(rows)
    paper = next(line for line in lines if "(paper)" in line)
    assert f"0 / {SEEDS}" in paper and "never [never, never]" in paper
    figure = comparison_figure(rows)
    (ax,) = figure.axes
    medians = [line for line in ax.lines if line.get_gid() == "median"]
    assert len(medians) == len(rows)
