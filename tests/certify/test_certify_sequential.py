"""Sequential certification from roll-outs: SPRT error rates, confidence-sequence coverage, n.

Error rates and coverage are measured on planted instances over thousands of vectorised
repetitions. The criterion for "within α": the two-sided 99 % Clopper–Pearson interval of the
observed error rate must not lie entirely above the nominal rate (its lower end ≤ α).
"""

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.stats import binom, binomtest

from stlverify.certify.sequential import (
    ConfidenceSequence,
    SequentialTest,
    batched,
    draw,
    env_sampler,
    hoeffding_sample_size,
    policy_sampler,
    simulator_sampler,
    sprt,
)
from stlverify.errors import ArgumentError


def _not_above(errors, trials, nominal):
    """The 99 % Clopper–Pearson interval of errors/trials does not lie entirely above nominal."""
    low = binomtest(int(errors), int(trials)).proportion_ci(0.99, method="exact").low
    return low <= nominal


def _brute_force_sprt(outcomes, p0, p1, upper, lower):
    llr = 0.0
    for k, x in enumerate(outcomes):
        llr += math.log(p1 / p0) if x else math.log((1 - p1) / (1 - p0))
        if llr >= upper:
            return -1, k + 1
        if llr <= lower:
            return 1, k + 1
    return 0, len(outcomes)


REPS, LENGTH = 2000, 4000


@pytest.mark.parametrize("bounds", ["ville", "wald"])
@pytest.mark.parametrize("theta, epsilon, alpha, beta",
                         [(0.5, 0.1, 0.05, 0.1), (0.9, 0.05, 0.1, 0.05)])
def test_sprt_error_rates_are_within_alpha_and_beta(bounds, theta, epsilon, alpha, beta):
    test = SequentialTest(theta, epsilon, alpha, beta, bounds)
    rng = np.random.default_rng(12)
    # Wald's thresholds guarantee only α/(1 − β) and β/(1 − α); Ville's α and β exactly
    nominal_alpha = alpha if bounds == "ville" else alpha / (1 - beta)
    nominal_beta = beta if bounds == "ville" else beta / (1 - alpha)
    for p, nominal, wrong in ((theta, nominal_alpha, -1), (theta - epsilon, nominal_beta, 1)):
        accepted, used = test.decide(rng.random((REPS, LENGTH)) < p)
        assert (accepted == 0).mean() < 0.005          # nearly every run decides
        errors = int((accepted == wrong).sum())
        assert _not_above(errors, REPS, nominal), (p, errors)
        assert (accepted == -wrong).mean() > 0.5       # and mostly decides right
        assert used.max() <= LENGTH


def test_sprt_decide_and_run_agree_with_a_loop():
    rng = np.random.default_rng(3)
    test = SequentialTest(0.7, 0.2, 0.05, 0.05)
    runs = rng.random((30, 200)) < 0.6
    accepted, used = test.decide(runs)
    for row, verdict, count in zip(runs, accepted, used):
        assert (verdict, count) == _brute_force_sprt(row, 0.7, 0.5, test.upper, test.lower)
    # run() on a sampler reads the same stream as one long draw
    coin = lambda n, g: g.random(n) < 0.6
    result = test.run(coin, seed=5, batch=7)
    verdict, count = _brute_force_sprt(np.random.default_rng(5).random(5000) < 0.6,
                                       0.7, 0.5, test.upper, test.lower)
    assert result.samples == count and result.accepted == (verdict == 1)


def test_sprt_edge_thresholds_decide_at_once():
    certain = lambda n, g: np.ones(n, bool)
    assert sprt(lambda n, g: np.zeros(n, bool), 1.0, 0.1, seed=0).samples == 1  # a failure
    result = sprt(certain, 0.1, 0.1, seed=0)  # θ − ε = 0: one success rules H1 out
    assert result.accepted is True and result.samples == 1


def test_sprt_undecided_after_max_samples():
    result = sprt(lambda n, g: g.random(n) < 0.45, 0.5, 0.1, seed=1, max_samples=3)
    assert result.accepted is None and result.samples == 3


@pytest.mark.parametrize("kwargs, message", [
    ({"threshold": 1.5, "epsilon": 0.1}, r"threshold: expected a number in \[0, 1\], got 1.5"),
    ({"threshold": 0.5, "epsilon": 0.6}, r"epsilon: expected a number in \(0, threshold\]"),
    ({"threshold": 0.5, "epsilon": 0.1, "alpha": 0.0}, r"alpha: expected a number in \(0, 1\)"),
    ({"threshold": 0.5, "epsilon": 0.1, "beta": 1}, r"beta: expected a number in \(0, 1\)"),
    ({"threshold": 0.5, "epsilon": 0.1, "bounds": "x"}, r"bounds: expected one of"),
])
def test_sprt_bad_arguments(kwargs, message):
    with pytest.raises(ArgumentError, match=message):
        SequentialTest(**kwargs)


def test_a_sampler_must_return_booleans():
    with pytest.raises(ArgumentError, match=r"expected 4 outcomes"):
        draw(lambda n, g: np.ones(3, bool), 4, np.random.default_rng(0))
    with pytest.raises(ArgumentError, match=r"expected Boolean outcomes"):
        draw(lambda n, g: np.full(n, 0.5), 4, np.random.default_rng(0))
    with pytest.raises(ArgumentError, match=r"seed: expected"):
        sprt(lambda n, g: np.ones(n, bool), 0.5, 0.1, seed=-1)


# -- the confidence sequence --------------------------------------------------------------------


@pytest.mark.parametrize("p, alpha", [(0.3, 0.05), (0.95, 0.1)])
def test_confidence_sequence_covers_at_every_time_at_once(p, alpha):
    sequence = ConfidenceSequence(alpha)
    rng = np.random.default_rng(7)
    n = np.arange(1, 2001)
    successes = np.cumsum(rng.random((2000, 2000)) < p, axis=1)
    missed = ~sequence.contains(p, successes, n).all(axis=1)
    assert _not_above(missed.sum(), len(missed), alpha), missed.sum()
    # not vacuous: a value 0.05 off is excluded by n = 2000 in most runs
    assert (~sequence.contains(p - 0.05, successes[:, -1], 2000)).mean() > 0.9


def test_confidence_sequence_martingale_is_the_beta_mixture():
    sequence = ConfidenceSequence(0.05, prior=(0.5, 0.5))
    for s, n, p in ((3, 10, 0.2), (40, 50, 0.9), (0, 7, 0.01)):
        # ∫ q^s (1−q)^(n−s) dBeta(1/2, 1/2), the weight q^(−1/2) (1−q)^(−1/2) handled by QUADPACK
        mixture = integrate.quad(lambda q, s=s, n=n: q**s * (1 - q) ** (n - s) / math.pi, 0, 1,
                                 weight="alg", wvar=(-0.5, -0.5), epsabs=0, epsrel=1e-12)[0]
        expected = math.log(mixture) - (s * math.log(p) + (n - s) * math.log(1 - p))
        assert abs(float(sequence.log_martingale(p, s, n)) - expected) < 1e-7


def test_confidence_interval_end_points_match_a_scan():
    sequence = ConfidenceSequence(0.05)
    grid = np.linspace(0, 1, 20001)
    for s, n in ((0, 5), (5, 5), (37, 120), (999, 1000)):
        low, high = (float(x) for x in sequence.interval(s, n))
        inside = grid[sequence.contains(grid, s, n)]
        assert abs(inside.min() - low) <= 1e-4 and abs(inside.max() - high) <= 1e-4
        assert low <= s / n <= high


def test_confidence_sequence_run_stops_on_width():
    result = ConfidenceSequence(0.05).run(lambda n, g: g.random(n) < 0.5, 100_000, seed=2,
                                          width=0.1)
    assert result.width <= 0.1 and result.samples < 100_000
    low, high = ConfidenceSequence(0.05).interval(result.successes, result.samples - 1)
    assert high - low > 0.1 or result.samples == 1  # it stopped at the first narrow enough


# -- sample size -------------------------------------------------------------------------------


@pytest.mark.parametrize("epsilon, delta", [(0.05, 0.05), (0.1, 0.01), (0.02, 0.1)])
def test_hoeffding_sample_size_is_the_smallest_satisfying_the_bound(epsilon, delta):
    n = hoeffding_sample_size(epsilon, delta)
    assert 2 * math.exp(-2 * n * epsilon**2) <= delta < 2 * math.exp(-2 * (n - 1) * epsilon**2)
    # direct computation: the exact binomial deviation probability is below δ for every p
    for p in np.linspace(0.0, 1.0, 101):
        k = np.arange(n + 1)
        far = np.abs(k / n - p) >= epsilon
        assert binom.pmf(k[far], n, p).sum() <= delta


def test_hoeffding_sample_size_bad_arguments():
    with pytest.raises(ArgumentError, match=r"delta: expected a number in \(0, 1\), got 1"):
        hoeffding_sample_size(0.1, 1)
    with pytest.raises(ArgumentError, match=r"epsilon: expected a number in \(0, 1\), got 0"):
        hoeffding_sample_size(0, 0.1)


# -- adapters ----------------------------------------------------------------------------------


def test_policy_and_env_samplers_estimate_the_exact_probability():
    from stlverify.envs import FlagMDPEnv
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.solve import max_expected_reward, satisfaction_probability

    world = GridWorld(4, 4)
    spec = "F[0,2] G[0,1] (x>2 & y>2)"
    policy = max_expected_reward(world, spec, beta=5, initial=0).policy  # a flag policy
    exact = satisfaction_probability(world, spec, policy, 0)
    assert 0.05 < exact < 0.95  # not trivially 0 or 1
    for sampler, n in ((policy_sampler(world, spec, policy, 0), 4000),
                       (env_sampler(FlagMDPEnv(world, spec, initial=0), policy), 1500)):
        outcomes = draw(sampler, n, np.random.default_rng(4))
        interval = binomtest(int(outcomes.sum()), n).proportion_ci(0.999, method="exact")
        assert interval.low <= exact <= interval.high


def test_simulator_sampler_matches_an_enumeration():
    # ±1 steps, right with probability 0.6; F[0,4] x >= 2: some prefix reaches 2 within 4 steps
    sampler = simulator_sampler("F[0,4] x >= 2", lambda g: 0,
                                lambda x, t, g: x + (1 if g.random() < 0.6 else -1),
                                lambda x: {"x": x})
    exact = 0.0
    for bits in range(16):
        steps = [1 if bits >> i & 1 else -1 for i in range(4)]
        if max(np.cumsum(steps)) >= 2:
            exact += 0.6 ** steps.count(1) * 0.4 ** steps.count(-1)
    outcomes = sampler(3000, np.random.default_rng(0))
    interval = binomtest(int(outcomes.sum()), 3000).proportion_ci(0.999, method="exact")
    assert interval.low <= exact <= interval.high


def test_batched_sampler_uses_the_generator_only():
    one = batched(lambda g: g.random() < 0.5)
    assert (one(50, np.random.default_rng(1)) == one(50, np.random.default_rng(1))).all()
