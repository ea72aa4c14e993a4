"""The comparison table's row (experiments/curves.summarise) on curves whose answer is known.

Five seeds with hand-written values: two never settle within ε = 0.05 of Pmax, so `reached`
is 3 and the episodes-to-ε percentiles count them as infinitely many; with five seeds the
10th, 50th and 90th nearest-rank percentiles are the 1st, 3rd and 5th of the sorted values.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlverify.experiments.curves import comparison_markdown, summarise
from stlverify.learn.curves import LearningCurve

PMAX = 0.8
EPISODES = np.array([100, 200, 300, 400, 500])
VALUES = [  # per seed, and (by hand) the first checkpoint after which it stays within 0.05
    ([0.1, 0.76, 0.7, 0.78, 0.8], 400),
    ([0.76, 0.77, 0.78, 0.79, 0.8], 100),
    ([0.2, 0.3, 0.5, 0.6, 0.74], None),  # 0.06 below at the end
    ([0.8, 0.8, 0.8, 0.7, 0.76], 500),
    ([0.8, 0.8, 0.8, 0.8, 0.6], None),
]


def curve(values, seed):
    value = np.array(values)
    regret = PMAX - value
    return LearningCurve(episodes=EPISODES, steps=EPISODES * 8, value=value, pmax=PMAX,
                         regret=regret, cumulative_regret=np.cumsum(regret), seed=seed,
                         on="fmdp", result=None)


def test_the_row_of_known_curves():
    curves = [curve(values, seed) for seed, (values, _) in enumerate(VALUES)]
    assert [c.episodes_to(0.05) for c in curves] == [e for _, e in VALUES]
    row = summarise(curves)
    finals = sorted(values[-1] for values, _ in VALUES)  # 0.6, 0.74, 0.76, 0.8, 0.8
    assert row["seeds"] == 5 and row["pmax"] == PMAX
    assert row["reached"] == 3
    assert row["final_median"] == finals[2] == 0.76
    # the final value's 10th and 90th percentiles, linear interpolation between ranks
    assert row["final_p10"] == pytest.approx(finals[0] + 0.4 * (finals[1] - finals[0]))
    assert row["final_p90"] == pytest.approx(finals[3] + 0.6 * (finals[4] - finals[3]))
    to = sorted(math.inf if e is None else e for _, e in VALUES)  # 100, 400, 500, inf, inf
    assert (row["episodes_to_p10"], row["episodes_to_median"], row["episodes_to_p90"]) == \
        (to[0], to[2], to[4]) == (100, 500, math.inf)
    table = comparison_markdown([{"h": 2, "learner": "fmdp", "schedule": "paper",
                                  "episodes": 500, "checkpoints": 5, "seconds": 1.0, **row}])
    assert "3 / 5" in table and "0.7600" in table and "never" in table


def test_all_seeds_settled():
    curves = [curve([0.5, 0.79, 0.8, 0.8, 0.8], seed) for seed in range(5)]
    row = summarise(curves)
    assert row["reached"] == 5
    assert row["episodes_to_median"] == row["episodes_to_p90"] == 200
