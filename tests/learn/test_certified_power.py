"""The certified learner's bounds, recomputed from its counts, and checked against the truth.

- The last round's bounds are those of the interval MDP of the final counts at that round's
  confidence ``δ_k = 6δ / (π² k²)``, rebuilt here with ``interval_mdp_from_counts`` (so a
  learner that spent all of δ on every round, without the union bound, fails).
- ``lower`` is the best round's lower bound and ``upper`` the least upper bound of the
  history; the counts add up to the samples reported.
- Over seeds, the returned policy's exact value is at least ``lower`` and the exact Pmax at
  most ``upper`` (each fails with probability at most δ; none may fail here), and the bounds
  are informative (certified within the gap).
"""

from __future__ import annotations

import numpy as np
import pytest

from stlverify.certify.intervals import interval_mdp_from_counts, mdp_sampler
from stlverify.certify.robust import robust_satisfaction
from stlverify.learn.certified import certified_learning, round_delta
from stlverify.mdp.model import MDP
from stlverify.solve import max_satisfaction, satisfaction_probability

COIN = MDP([[[0.2, 0.8], [0.0, 1.0]], [[0.6, 0.4], [0.0, 1.0]]], {"x": [0.0, 1.0]},
           actions=["good", "bad"], initial=0)
COIN_SPEC = "F[0,1] G[0,0] x > 0.5"

# three states in a line, a risky fast action and a slow safe one, state 1 offering one action
LINE = MDP([[[0.5, 0.5, 0.0], [0.0, 0.3, 0.7], [0.0, 0.0, 1.0]],
            [[0.1, 0.0, 0.9], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]],  # an empty row: disabled
           {"x": [0.0, 1.0, 2.0]}, actions=["slow", "fast"], initial=0)
LINE_SPEC = "F[0,3] G[0,0] x > 1.5"


def rebuilt_last_round(result, like, formula, support):
    counts = np.stack([c.toarray() for c in result.counts])
    model = interval_mdp_from_counts(counts, like=like, delta=round_delta(result.delta,
                                                                            result.rounds),
                                     support=support)
    lower = robust_satisfaction(model, formula, result.initial, pessimistic=True).probability
    upper = robust_satisfaction(model, formula, result.initial, pessimistic=False).probability
    return lower, upper


@pytest.mark.parametrize("like, spec, support, gap", [
    (COIN, COIN_SPEC, "declared", 0.1), (COIN, COIN_SPEC, "all", 0.2),
    (LINE, LINE_SPEC, "declared", 0.15)])
def test_the_bounds_are_those_of_the_counts(like, spec, support, gap):
    result = certified_learning(mdp_sampler(like), spec, like, gap=gap, delta=0.05,
                                max_samples=200_000, support=support, seed=1)
    samples, last_lower, last_upper = result.history[-1]
    assert (last_lower, last_upper) == rebuilt_last_round(result, like, spec, support)
    assert samples == result.samples == sum(int(c.sum()) for c in result.counts)
    assert result.lower == max(low for _, low, _ in result.history)
    assert result.upper == min(high for _, _, high in result.history)
    assert result.rounds == len(result.history) >= 2
    assert result.certified and result.lower >= result.upper - gap


@pytest.mark.parametrize("like, spec", [(COIN, COIN_SPEC), (LINE, LINE_SPEC)])
def test_the_bounds_hold_for_the_true_model(like, spec):
    pmax = max_satisfaction(like, spec).probability
    informative = 0
    for seed in range(6):
        result = certified_learning(mdp_sampler(like), spec, like, gap=0.15, delta=0.05,
                                    max_samples=200_000, support="declared", seed=seed)
        value = satisfaction_probability(like, spec, result.policy)
        assert result.lower <= value <= pmax <= result.upper, (seed, result.lower, value, pmax)
        informative += result.certified and result.upper - result.lower <= 0.15
    assert informative == 6
