"""The certified learner (stlverify.learn.certified): trying to break its certificate.

The learner claims, with probability at least 1 − δ under the assumptions it names, that the
returned policy's true value is at least ``lower``, that Pmax is at most ``upper``, and (when
certified) that the policy is within ``gap`` of Pmax. Every claim is checked against the exact
engine on the true model (the policy's value by ``satisfaction_probability``, Pmax by backward
induction and by the brute-force expectimax over histories of conftest), which the learner
never reads: it sees only the sampler.
"""

import math

import numpy as np
import pytest
from conftest import (
    RARE_FORMULAS,
    TRAP,
    TRAP_SPEC,
    Tally,
    brute_force_optimum,
    rare_successor_mdps,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binom

from stlverify.certify import mdp_sampler
from stlverify.errors import ArgumentError, SizeError
from stlverify.learn.certified import certified_learning, min_probability_samples
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.solve import max_satisfaction, satisfaction_probability

TALLY = Tally()
DELTA = 0.25  # large, so that the intervals are narrow and a wrong certificate is likelier
SEEDS = 3  # learner seeds per drawn model and mode
TOLERANCE = 1e-9
FORMULAS = RARE_FORMULAS

#: a coin: state 0 stays or moves to the absorbing 1
TRAP_COIN = MDP([[[0.7, 0.3], [0, 1]]], {"x": [0, 1]}, initial=0)


@st.composite
def rare_models(draw):
    """A model of :func:`conftest.rare_successor_mdps`, a formula and the samples per pair."""
    mdp = draw(rare_successor_mdps(st.just(2)))
    return mdp, draw(st.sampled_from(FORMULAS)), draw(st.sampled_from((300, 3000, 10_000)))


def _violations(result, mdp, formula, pmax, gap):
    """(policy_exact < lower, upper < Pmax, certified but not gap-optimal), exactly."""
    value = satisfaction_probability(mdp, formula, result.policy)
    return (value < result.lower - TOLERANCE, result.upper < pmax - TOLERANCE,
            result.certified and value < pmax - gap - TOLERANCE)


RUNS = {"all": [0, 0], "declared": [0, 0], "min-probability": [0, 0]}


def test_no_support_mode_is_wrong_more_often_than_delta():
    @settings(max_examples=6, deadline=None)
    @given(rare_models(), st.booleans())
    def check(drawn, keep_trivial):
        mdp, formula, budget = drawn
        pmax = max_satisfaction(mdp, formula).probability
        assert pmax == pytest.approx(brute_force_optimum(mdp, formula), abs=1e-12)
        smallest = min(float(m.data[m.data > 0].min()) for m in mdp.transitions)
        informative = False
        for mode in RUNS:
            support = {"min-probability": "declared"}.get(mode, mode)
            P = smallest if mode == "min-probability" else None
            for seed in range(SEEDS):
                result = certified_learning(mdp_sampler(mdp), formula, mdp, gap=0.05,
                                            delta=DELTA, max_samples=budget, support=support,
                                            min_probability=P, seed=seed, first_episodes=16)
                assert result.samples <= budget
                assert sum(int(c.sum()) for c in result.counts) == result.samples
                RUNS[mode][0] += 1
                RUNS[mode][1] += any(_violations(result, mdp, formula, pmax, 0.05))
                # informative: a bound that says something, on a problem that is not decided
                informative |= 0 < pmax < 1 and result.lower > 0 and result.upper < 1
        TALLY.steer("informative bounds", informative, keep_trivial)

    check()
    for mode, (runs, wrong) in RUNS.items():
        # each run is wrong with probability <= δ: Bin(runs, δ) dominates the count
        assert wrong <= binom.ppf(1 - 1e-6, runs, DELTA), (mode, wrong, runs)
    assert RUNS["all"][0] >= 6 * SEEDS


def test_observed_without_its_assumption_breaks_and_the_default_does_not():
    # the trap (0.001) is unseen in the first samples: the observed support takes it as
    # impossible and certifies lower = upper = 1 > 0.999; the default never does
    pmax = brute_force_optimum(TRAP, TRAP_SPEC)
    assert pmax == pytest.approx(0.999, abs=1e-12)
    wrong = {"observed": 0, "all": 0, "declared": 0}
    for seed in range(30):
        for mode in wrong:
            result = certified_learning(mdp_sampler(TRAP), TRAP_SPEC, TRAP, gap=0.01,
                                        delta=0.05, max_samples=300, support=mode, seed=seed,
                                        first_episodes=8)
            wrong[mode] += any(_violations(result, TRAP, TRAP_SPEC, pmax, 0.01))
    # the trap is unseen in all 300 samples with probability 0.999^300 = 0.74
    assert wrong["observed"] >= binom.ppf(1e-6, 30, 0.999**300) > 0.05 * 30
    assert wrong["all"] == wrong["declared"] == 0


def test_a_fixed_n_interval_breaks_when_the_data_choose_n_and_the_learners_does_not():
    # why the learner's intervals are time-uniform: look after every sample, stop once the
    # interval misses p. Clopper–Pearson's (valid at a fixed n) then misses p in far more
    # than α of the streams; the confidence sequence the learner uses, in at most α.
    from scipy.stats import beta

    from stlverify.certify.sequential import ConfidenceSequence

    rng = np.random.default_rng(0)
    p, alpha, streams, looks = 0.3, 0.05, 1000, 500
    successes = np.cumsum(rng.random((streams, looks)) < p, axis=1)
    n = np.arange(1, looks + 1)[None, :]
    low = np.where(successes > 0, beta.ppf(alpha / 2, successes, n - successes + 1), 0.0)
    high = np.where(successes < n, beta.isf(alpha / 2, successes + 1, n - successes), 1.0)
    fixed_n = int(((low > p) | (high < p)).any(axis=1).sum())
    uniform = int((~ConfidenceSequence(alpha).contains(p, successes, n)).any(axis=1).sum())
    assert fixed_n > 4 * alpha * streams  # about 0.3 of the streams
    assert uniform <= binom.ppf(1 - 1e-6, streams, alpha)
    # and the interval MDP's "confidence-sequence" entries are that sequence's, outward
    from stlverify.certify import interval_mdp_from_counts

    counts = [np.array([[70, 30], [0, 100]])]
    model = interval_mdp_from_counts(counts, like=TRAP_COIN, method="confidence-sequence",
                                     delta=0.05, support="declared")
    ends = ConfidenceSequence(0.05 / 3).interval(np.array([70, 30, 100]), 100)
    assert model.upper[0][0, 1] >= ends[1][1] and model.lower[0][0, 1] <= ends[0][1]
    assert model.upper[0][0, 1] - ends[1][1] <= 1e-11


def test_the_learner_reads_samples_only_never_the_probabilities():
    world = GridWorld(3, 3)
    spec = "F[0,3] G[0,0] (x > 2 & y > 2)"
    # a model with the same successor sets and enabled actions, probabilities all wrong
    scrambled = MDP([(m > 0).astype(float).multiply(1.0 / (m > 0).sum(axis=1)).tocsr()
                     for m in world.transitions], world.valuations, actions=world.actions,
                    initial=world.cell_of(0.5, 0.5))
    runs = [certified_learning(mdp_sampler(world), spec, like, gap=0.1, delta=0.05,
                               max_samples=200_000, support="declared",
                               initial=world.cell_of(0.5, 0.5), seed=3)
            for like in (world, scrambled)]
    assert [r.lower for r in runs[:1]] == [r.lower for r in runs[1:]]
    assert runs[0].samples == runs[1].samples and runs[0].history == runs[1].history


def test_case_study_grid_certifies_and_the_exact_engine_agrees():
    world = GridWorld(6, 6)
    spec = "F[0,6] G[0,1] (x>4 & y>4)"  # case study 1, Pmax = 0.999887
    start = world.cell_of(1.5, 1.5)
    result = certified_learning(mdp_sampler(world), spec, world, gap=0.02, delta=0.05,
                                max_samples=2_000_000, support="declared", initial=start,
                                seed=0)
    pmax = max_satisfaction(world, spec, start).probability
    value = satisfaction_probability(world, spec, result.policy, start)
    assert result.certified and result.upper - result.lower <= 0.02
    assert result.lower <= value <= pmax <= result.upper
    assert value >= pmax - 0.02
    # the bounds kept are the best of the rounds, each round's own bounds hold too
    lows = [low for _, low, _ in result.history]
    highs = [high for _, _, high in result.history]
    assert result.lower == max(lows) and result.upper == min(highs)
    assert all(low <= pmax + TOLERANCE and high >= pmax - TOLERANCE
               for low, high in zip(lows, highs))
    # samples grow along the rounds, within the budget
    sizes = [n for n, _, _ in result.history]
    assert sizes == sorted(sizes) and sizes[-1] == result.samples <= 2_000_000
    assert result.episodes > 0 and result.rounds == len(result.history)


def test_an_exhausted_budget_says_what_it_certified():
    world = GridWorld(6, 6)
    spec = "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))"
    start = world.cell_of(1.5, 1.5)
    pairs = int(world.enabled.sum())
    result = certified_learning(mdp_sampler(world), spec, world, gap=0.05, delta=0.05,
                                max_samples=pairs + 2000, initial=start, seed=0)
    pmax = max_satisfaction(world, spec, start).probability
    assert not result.certified and result.samples <= pairs + 2000
    assert result.upper - result.lower > 0.05
    assert result.lower <= satisfaction_probability(world, spec, result.policy, start) + 1e-12
    assert result.upper >= pmax
    assert any("support all: no assumption" in line for line in result.assumptions)


def test_assumptions_name_support_p_intervals_and_delta():
    result = certified_learning(mdp_sampler(TRAP), TRAP_SPEC, TRAP, gap=0.05, delta=0.05,
                                max_samples=50_000, support="declared", min_probability=1e-3,
                                seed=0)
    text = "\n".join(result.assumptions)
    n_P = result.min_probability_samples
    # the declared successors: 2 after state 0, 1 after each of 1 and 2
    assert n_P == min_probability_samples([2, 1, 1], 1e-3, 0.025)
    assert 4 * (1 - 1e-3) ** n_P <= 0.025 < 4 * (1 - 1e-3) ** (n_P - 1)
    assert "support declared: ASSUMED" in text and "probability >= 0.001" in text
    assert f"excluded once it has {n_P} samples" in text
    assert "confidence sequence" in text and "union bound over 4 entries" in text
    assert "delta 0.05: 0.025 to a successor unseen" in text
    default = certified_learning(mdp_sampler(TRAP), TRAP_SPEC, TRAP, gap=0.05, delta=0.05,
                                 max_samples=50_000, seed=0)
    assert "ASSUMED" not in "\n".join(default.assumptions)
    assert "union bound over 9 entries" in "\n".join(default.assumptions)


def test_min_probability_samples_against_a_direct_search():
    for candidates, P, share in (([3, 3], 0.1, 0.025), ([5] * 7, 0.02, 0.01),
                                 ([1, 2, 40], 0.3, 0.001)):
        c = np.minimum(candidates, math.floor(1 / P))
        n = 1
        while c.sum() * (1 - P) ** n > share:
            n += 1
        assert min_probability_samples(candidates, P, share) == n
    assert min_probability_samples([4], 1.0, 0.01) == 1


def test_bad_arguments_and_budgets_are_refused_before_sampling():
    calls = []

    def sampler(s, a, n, rng):
        calls.append((s, a))
        return mdp_sampler(TRAP)(s, a, n, rng)

    common = {"gap": 0.05, "delta": 0.05, "max_samples": 1000}
    for changes, pattern in (({"gap": 0.0}, "gap"), ({"delta": 1.0}, "delta"),
                             ({"max_samples": 2}, "at least one sample per enabled"),
                             ({"support": "some"}, "support"),
                             ({"support": "observed", "min_probability": 0.1},
                              "min_probability"),
                             ({"growth": 1.0}, "growth")):
        with pytest.raises(ArgumentError, match=pattern):
            certified_learning(sampler, TRAP_SPEC, TRAP, **{**common, **changes})
    big = GridWorld(200, 200)  # 40 000 states: (S, S) counts per action, far past 64 MiB
    with pytest.raises(SizeError, match="certified learner"):
        certified_learning(sampler, "F[0,2] G[0,0] (x > 100)", big, memory_budget=2**26,
                           initial=0, **{**common, "max_samples": 10**7})
    assert calls == []


def test_non_trivial_share(request):
    tests = {"informative bounds": test_no_support_mode_is_wrong_more_often_than_delta}
    TALLY.assert_ran(request, tests, least=6)
