"""The SPRT's error rates, measured with power (stlverify.certify.sequential.SequentialTest).

The log-likelihood ratio after n outcomes with k successes is ``k·log(p1/p0) +
(n − k)·log((1 − p1)/(1 − p0))``, so the test's exact error probabilities are a walk over
``(n, k)``: :func:`exact_rates` moves the probability mass of the runs still open one outcome at
a time and absorbs what crosses a threshold. The thresholds are written here from the
definitions (docs: ``log(1/α)``, ``log β`` for ``bounds="ville"``; Wald's ``log((1 − β)/α)``,
``log(β/(1 − α))``), not read from the test object.

Each case draws 20,000 Bernoulli streams with known p (θ, then θ − ε) and runs
:meth:`SequentialTest.decide` on them, vectorised. The observed error counts must

- equal the exact rates within a two-sided binomial test at level 10⁻⁶ (at these sizes a
  standard error is about 0.0015-0.003, and thresholds loosened by a quarter move the rates
  by 0.03-0.07, ten standard errors or more), and
- respect Wald's bounds: at most α and β with Ville's thresholds, ``α/(1 − β)`` and
  ``β/(1 − α)`` with Wald's, beyond four standard errors.
"""

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from stlverify.certify.sequential import SequentialTest

REPS, CHUNK = 20_000, 5_000


def thresholds(bounds, alpha, beta):
    """``(upper, lower)`` by the documented formulas."""
    if bounds == "ville":
        return math.log(1 / alpha), math.log(beta)
    return math.log((1 - beta) / alpha), math.log(beta / (1 - alpha))


def exact_rates(p, p0, p1, upper, lower, n_max):
    """``(Pr[accept H1], Pr[accept H0], Pr[undecided after n_max])`` under ``Pr = p``."""
    success, failure = math.log(p1 / p0), math.log((1 - p1) / (1 - p0))
    open_mass = np.array([1.0])  # over k = 0 … n successes, among runs not yet decided
    up = down = 0.0
    for n in range(1, n_max + 1):
        mass = np.zeros(n + 1)
        mass[1:] += open_mass * p
        mass[:-1] += open_mass * (1 - p)
        k = np.arange(n + 1)
        llr = k * success + (n - k) * failure
        high, low = llr >= upper, llr <= lower
        up, down = up + mass[high].sum(), down + mass[low].sum()
        mass[high | low] = 0.0
        open_mass = mass
    return up, down, open_mass.sum()


def observed(test, p, length, rng):
    """``(H1 accepted, H0 accepted, undecided)`` counts over REPS streams of outcomes."""
    counts = np.zeros(3, np.int64)
    for _ in range(REPS // CHUNK):
        accepted, used = test.decide(rng.random((CHUNK, length)) < p)
        assert used.max() <= length
        counts += [(accepted == -1).sum(), (accepted == 1).sum(), (accepted == 0).sum()]
    return counts


CASES = [  # θ, ε, α, β, stream length (the exact walk leaves < 1e-6 open at it)
    (0.5, 0.2, 0.05, 0.05, 400),
    (0.9, 0.1, 0.10, 0.05, 800),
    (0.3, 0.1, 0.01, 0.10, 1500),
    (0.7, 0.2, 0.20, 0.20, 300),
]


@pytest.mark.parametrize("bounds", ["ville", "wald"])
@pytest.mark.parametrize("theta, epsilon, alpha, beta, length", CASES)
def test_error_rates_are_the_exact_walks_and_within_walds_bounds(
    bounds, theta, epsilon, alpha, beta, length
):
    test = SequentialTest(theta, epsilon, alpha, beta, bounds)
    upper, lower = thresholds(bounds, alpha, beta)
    p0, p1 = theta, theta - epsilon
    nominal = (alpha, beta) if bounds == "ville" else (alpha / (1 - beta), beta / (1 - alpha))
    rng = np.random.default_rng(2024)
    for p, wrong, bound in ((p0, 0, nominal[0]), (p1, 1, nominal[1])):
        exact = exact_rates(p, p0, p1, upper, lower, length)
        assert exact[2] < 1e-6, "the stream is too short for the walk to decide"
        counts = observed(test, p, length, rng)
        assert counts.sum() == REPS
        assert binomtest(int(counts[2]), REPS, exact[2]).pvalue > 1e-6  # nearly all decide
        errors, rate = int(counts[wrong]), exact[wrong]
        # the observed error count is a Binomial(REPS, exact rate) draw
        assert binomtest(errors, REPS, rate).pvalue > 1e-6, (p, errors / REPS, rate)
        # and below Wald's bound, beyond sampling noise
        spread = 4 * math.sqrt(bound * (1 - bound) / REPS)
        assert errors / REPS <= bound + spread, (p, errors / REPS, bound)
        # the exact rate is itself within the bound (Ville's inequality, Wald's)
        assert rate <= bound


def test_the_exact_walk_is_the_sum_over_sequences():
    # the reference itself, against a recursion over every sequence of a short stream
    p, p0, p1, upper, lower, n = 0.6, 0.7, 0.4, 1.2, -0.9, 12
    success, failure = math.log(p1 / p0), math.log((1 - p1) / (1 - p0))
    totals = [0.0, 0.0, 0.0]

    def walk(llr, weight, depth):
        if llr >= upper:
            totals[0] += weight
        elif llr <= lower:
            totals[1] += weight
        elif depth == n:
            totals[2] += weight
        else:
            walk(llr + success, weight * p, depth + 1)
            walk(llr + failure, weight * (1 - p), depth + 1)

    walk(0.0, 1.0, 0)
    assert min(totals) > 0.01  # all three outcomes occur
    assert exact_rates(p, p0, p1, upper, lower, n) == pytest.approx(totals, abs=1e-12)
