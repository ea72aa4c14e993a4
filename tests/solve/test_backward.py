"""Tests of stlverify.solve.backward against brute force over histories and trajectories.

Every reference here is written from the definitions (docs/semantics.md, "Windows"):
satisfaction of the whole Φ on ``s_0 … s_T`` by :func:`stlverify.stl.semantics.satisfies`, the
paper's flag updates written out once more, and backward induction over explicit histories
(the shared ones in tests/conftest.py). From the code under test come
only the policy tables it returns (which are what is judged) and, to read an exact-monitor
policy along a history, :meth:`ExactMonitor.run` (tested in tests/monitors).
"""

import itertools
import math

import numpy as np
import pytest
from conftest import (
    Spec,
    Tally,
    Verdicts,
    combine,
    flags_along,
    is_strict,
    mixing_models,
    optimum_over_histories,
    steered_formulas,
)
from hypothesis import HealthCheck, Phase, find, given, settings
from hypothesis import strategies as st

from stlverify.errors import ModelError, StlVerifyError
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor
from stlverify.policy import Policy, PolicyError
from stlverify.product import FlagMDP, TauMDP, exact_product
from stlverify.solve.backward import (
    max_expected_reward,
    max_satisfaction,
    min_satisfaction,
    satisfaction_probability,
)
from stlverify.stl.fragment import decompose
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies

TOLERANCE = 1e-9
PROPERTY = settings(max_examples=40, suppress_health_check=[HealthCheck.too_slow,
                                                      HealthCheck.filter_too_much])

# ---------------------------------------------------------------------------------------------
# The reference: the fragment read straight off the formula tree, the paper's flags
# (docs/semantics.md, "Flags (F-MDP)") and brute force over histories, shared in
# tests/conftest.py. Nothing from stlverify's monitors or products is used there.


def expectation_over_trajectories(P, spec, s0, choose, payoff):
    """``Σ_{s_1..s_T} Pr · payoff(s_{0:T})`` with ``a_t = choose(t, s_{0:t})``, every trajectory."""
    S = P.shape[1]
    total = 0.0
    for rest in itertools.product(range(S), repeat=spec.T):
        trajectory = (s0, *rest)
        probability = 1.0
        for t in range(spec.T):
            probability *= P[choose(t, trajectory[: t + 1]), trajectory[t], trajectory[t + 1]]
            if probability == 0.0:
                break
        if probability:
            total += probability * payoff(trajectory)
    return total


def feasible_histories(P, length):
    """Every feasible history of `length` states, lexicographically sorted."""
    S = P.shape[1]
    step = P.sum(axis=0) > 0
    found = [(s,) for s in range(S)]
    for _ in range(length - 1):
        found = [h + (s,) for h in found for s in range(S) if step[h[-1], s]]
    return sorted(found)


# ---------------------------------------------------------------------------------------------
# Tiny random models


def tiny_models():
    """2-3 states, 2 actions, rows that mix (tests/conftest.py), x and y in {0, 1, 2}."""
    return mixing_models(n_states=(2, 3), n_actions=(2, 2))


def build(P, valuations):
    return MDP.from_dense(P, {k: np.asarray(v, float) for k, v in valuations.items()})


def formulas_for(outer, aligned):
    """Mostly formulas whose thresholds split {0, 1, 2}; one in four any fragment formula."""
    return steered_formulas(aligned=aligned, outer=outer, max_subformulas=2, max_bound=2)


# Steering: a trivial draw (every probability 0 or 1) is kept one time in three (or in
# `one_in`), and the share of non-trivial draws each property test saw is asserted at the end
# of this file.
TALLY = Tally()


def steer(data, name, nontrivial, one_in=3):
    return TALLY.steer(name, nontrivial, data.draw(st.integers(0, one_in - 1)) == 0)


OUTER_AND_ALIGNMENT = pytest.mark.parametrize(
    "outer, aligned", [("F", True), ("F", False), ("G", True), ("G", False)]
)

# Hand-written misaligned formulas: nonzero lower bounds and mixed horizons, both outer F and G.
MISALIGNED = [
    "F[1,2] (F[1,2] x > 0 & G[0,1] y < 1)",
    "G[0,2] (G[2,2] x > 0 | F[0,1] y > 0)",
    "F[0,1] (F[0,2] x > 0 & G[1,2] y >= 1)",
    "G[1,1] (F[1,1] x > 0 & G[0,2] x < 2)",
]
FIXED_P = np.array(
    [
        [[0.5, 0.5, 0.0], [0.0, 0.25, 0.75], [0.2, 0.0, 0.8]],
        [[0.0, 1.0, 0.0], [0.6, 0.0, 0.4], [0.0, 0.5, 0.5]],
    ]
)
FIXED_VALUATIONS = {"x": [0, 1, 2], "y": [1, 0, 1]}


# ---------------------------------------------------------------------------------------------
# 1. max and min over all deterministic history-dependent policies


def check_optimum(P, valuations, s0, formula):
    """max/min from s0 (reachable part only) and from every state (``every_state=True``)."""
    spec = Spec(formula)
    mdp = build(P, valuations)
    verdict = Verdicts(spec, valuations)
    S = P.shape[1]
    best = [optimum_over_histories(P, spec, verdict, s, max) for s in range(S)]
    worst = [optimum_over_histories(P, spec, verdict, s, min) for s in range(S)]
    high = max_satisfaction(mdp, formula, s0)
    low = min_satisfaction(mdp, formula, s0)
    assert high.probability == pytest.approx(best[s0], abs=TOLERANCE)
    assert low.probability == pytest.approx(worst[s0], abs=TOLERANCE)
    assert high.horizon == spec.T and high.initial == s0
    M = high.monitor_states
    m0 = high.initial_product_state - s0 * M
    for everywhere, reference in (
        (max_satisfaction(mdp, formula, s0, every_state=True), best),
        (min_satisfaction(mdp, formula, s0, every_state=True), worst),
    ):
        np.testing.assert_allclose(everywhere.values[:, m0], reference, atol=TOLERANCE, rtol=0)
    # without every_state only what s0 reaches is computed (see
    # test_values_without_every_state_are_not_kept)
    assert high.values is None and low.values is None
    return spec, mdp, high, low


def test_values_without_every_state_are_not_kept():
    # State 0 --a0--> 0, --a1--> 1; state 1 likewise. x = (0, 1); Φ = F[0,0] F[1,1] x < 0.5
    # holds iff s_1 = 0. From either state, a0 gives Pr = 1: V_0 = (1, 1).
    P = np.array([[[1.0, 0.0], [1.0, 0.0]], [[0.0, 1.0], [0.0, 1.0]]])
    mdp = build(P, {"x": [0, 1]})
    spec = "F[0,0] F[1,1] x < 0.5"
    everywhere = max_satisfaction(mdp, spec, 0, every_state=True)
    np.testing.assert_array_equal(everywhere.values, [[1.0], [1.0]])
    partial = max_satisfaction(mdp, spec, 0)
    assert partial.probability == 1.0 and partial.values is None
    # the policy is given where the start goes: a0 at t = 0 in state 0
    assert partial.policy.action(0, 0, 0) == 0 and partial.reachable_states >= 1


@OUTER_AND_ALIGNMENT
@PROPERTY
@given(data=st.data())
def test_max_and_min_equal_brute_force_over_history_dependent_policies(outer, aligned, data):
    P, valuations, s0 = data.draw(tiny_models())
    formula = data.draw(formulas_for(outer, aligned))
    # trivial: Pmin and Pmax both in {0, 1}
    _, _, high, low = check_optimum(P, valuations, s0, formula)
    steer(data, "max and min", is_strict(high.probability) or is_strict(low.probability))


@pytest.mark.parametrize("text", MISALIGNED)
@pytest.mark.parametrize("s0", [0, 1, 2])
def test_max_and_min_on_hand_written_misaligned_formulas(text, s0):
    spec, *_ = check_optimum(FIXED_P, FIXED_VALUATIONS, s0, parse(text))
    assert not decompose(spec.formula).is_aligned


def test_random_examples_include_misaligned_ones_with_a_real_choice():
    # Guard for the property tests: the strategies do produce misaligned formulas on models
    # where the policy matters (0 < min < max < 1), so the comparisons can fail.
    def interesting(drawn):
        (P, valuations, s0), formula = drawn
        spec = Spec(formula)
        verdict = Verdicts(spec, valuations)
        low = optimum_over_histories(P, spec, verdict, s0, min)
        high = optimum_over_histories(P, spec, verdict, s0, max)
        return not decompose(formula).is_aligned and 0 < low < high < 1

    strategy = st.tuples(tiny_models(), formulas_for(None, False))
    find(
        strategy,
        interesting,
        settings=settings(
            max_examples=2000, database=None, derandomize=True, phases=[Phase.generate]
        ),
    )


def test_brute_force_reference_is_not_trivial():
    # The fixed model and formulas give values strictly inside (0, 1) and max > min somewhere,
    # so the comparisons above can fail.
    spreads = []
    for text in MISALIGNED:
        spec = Spec(text)
        verdict = Verdicts(spec, FIXED_VALUATIONS)
        for s0 in range(3):
            hi = optimum_over_histories(FIXED_P, spec, verdict, s0, max)
            lo = optimum_over_histories(FIXED_P, spec, verdict, s0, min)
            spreads.append((lo, hi))
    assert any(0 < lo < hi < 1 for lo, hi in spreads)


# ---------------------------------------------------------------------------------------------
# 2. the returned policy achieves the value


def follow_exact_policy(P, spec, valuations, formula, policy, s0):
    """Pr[Φ] following a time-indexed exact-monitor policy, summed over every trajectory."""
    monitor = ExactMonitor(decompose(formula))
    truth = np.array(spec.truth(valuations), bool).reshape(len(valuations["x"]), -1)
    verdict = Verdicts(spec, valuations)

    def choose(t, prefix):
        m = monitor.run(truth[list(prefix)])[0][-1]
        return policy.action(t, prefix[-1], int(m))

    return expectation_over_trajectories(P, spec, s0, choose, lambda tr: float(verdict(tr)))


@OUTER_AND_ALIGNMENT
@PROPERTY
@given(data=st.data())
def test_optimal_policies_achieve_their_value(outer, aligned, data):
    P, valuations, s0 = data.draw(tiny_models())
    formula = data.draw(formulas_for(outer, aligned))
    spec = Spec(formula)
    mdp = build(P, valuations)
    results = [
        solve(mdp, formula, s0, every_state=everywhere)
        for solve in (max_satisfaction, min_satisfaction)
        for everywhere in (False, True)
    ]
    for result in results:
        assert result.policy.memory == "exact"
        assert result.policy.actions.shape[0] == spec.T
        evaluated = satisfaction_probability(mdp, formula, result.policy, s0)
        assert evaluated == pytest.approx(result.probability, abs=TOLERANCE)
        followed = follow_exact_policy(P, spec, valuations, formula, result.policy, s0)
        assert followed == pytest.approx(result.probability, abs=TOLERANCE)
    steer(data, "optimal policies", any(is_strict(result.probability) for result in results))


# ---------------------------------------------------------------------------------------------
# 3. exact evaluation of flag and τ policies against the sum over all trajectories


def flag_policy_probability(P, spec, valuations, table, s0):
    truth = spec.truth(valuations)
    verdict = Verdicts(spec, valuations)
    stationary = table.ndim == 2

    def choose(t, prefix):
        flags = flags_along(spec, truth, prefix)[-1]
        layer = table if stationary else table[t]
        return int(layer[prefix[-1], spec.flag_index(flags)])

    return expectation_over_trajectories(P, spec, s0, choose, lambda tr: float(verdict(tr)))


def tau_policy_probability(P, spec, valuations, table, s0):
    tau = spec.H + 1
    histories = [h for n in range(1, tau + 1) for h in feasible_histories(P, n)]
    index = {h: i for i, h in enumerate(histories)}
    verdict = Verdicts(spec, valuations)
    stationary = table.ndim == 1

    def choose(t, prefix):
        layer = table if stationary else table[t]
        return int(layer[index[prefix[-tau:]]])

    return histories, expectation_over_trajectories(
        P, spec, s0, choose, lambda tr: float(verdict(tr))
    )


@pytest.mark.parametrize("aligned", [True, False])
@pytest.mark.parametrize("stationary", [True, False])
@PROPERTY
@given(data=st.data())
def test_flag_policy_probability_equals_sum_over_trajectories(aligned, stationary, data):
    P, valuations, s0 = data.draw(tiny_models())
    formula = data.draw(formulas_for(None, aligned))
    spec = Spec(formula)
    mdp = build(P, valuations)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    S, M = P.shape[1], int(np.prod(spec.flag_sizes))
    assert FlagMDP(mdp, formula).shape == (S, M)
    shape = (S, M) if stationary else (spec.T, S, M)
    table = rng.integers(0, P.shape[0], size=shape)
    expected = flag_policy_probability(P, spec, valuations, table, s0)
    got = satisfaction_probability(mdp, formula, Policy("flags", table), s0)
    assert got == pytest.approx(expected, abs=TOLERANCE)
    steer(data, "flag policies", is_strict(expected))


@pytest.mark.parametrize("aligned", [True, False])
@pytest.mark.parametrize("stationary", [True, False])
@PROPERTY
@given(data=st.data())
def test_tau_policy_probability_equals_sum_over_trajectories(aligned, stationary, data):
    P, valuations, s0 = data.draw(tiny_models())
    formula = data.draw(formulas_for(None, aligned))
    spec = Spec(formula)
    mdp = build(P, valuations)
    tau_mdp = TauMDP(mdp, formula)
    n = tau_mdp.n_states
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    table = rng.integers(0, P.shape[0], size=n if stationary else (spec.T, n))
    histories, expected = tau_policy_probability(P, spec, valuations, table, s0)
    # the τ-MDP's documented indexing (level by level, sorted codes) is what the table reads
    assert [tau_mdp.histories.history(i) for i in range(n)] == histories
    got = satisfaction_probability(mdp, formula, Policy("tau", table), s0)
    assert got == pytest.approx(expected, abs=TOLERANCE)
    steer(data, "tau policies", is_strict(expected))


def test_tau_policy_with_one_state_histories():
    # Regression: HistoryMonitor.successors once left next_history uninitialised when τ = 1,
    # so the τ-MDP's matrices pointed at garbage histories (fixed in e42f9f3).
    # H = 0: the τ-MDP's histories are single states; state 0 moves to 1, 1 stays, x > -5
    # holds everywhere, so Φ = G[0,1] F[0,0] x > -5 holds on every trajectory: Pr = 1.
    P = np.array([[[0.0, 1.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]])
    mdp = build(P, {"x": [0, 0]})
    spec = "G[0,1] F[0,0] x > -5"
    tau_mdp = TauMDP(mdp, spec)
    assert [tau_mdp.histories.history(i) for i in range(tau_mdp.n_states)] == [(0,), (1,)]
    for a in range(2):  # from either history, every action leads to history (1,)
        np.testing.assert_array_equal(tau_mdp.transition_matrix(a).toarray(), [[0, 1], [0, 1]])
    assert satisfaction_probability(mdp, spec, Policy("tau", np.zeros(2, int)), 0) == 1.0


@pytest.mark.parametrize("text", MISALIGNED)
def test_flag_policy_on_misaligned_formula_is_judged_by_the_true_formula(text):
    # For a misaligned Φ the flags' own verdict differs from Φ's on some trajectory, so judging
    # by the flags alone would give a different number: the reference above judges by Φ.
    spec = Spec(text)
    rng = np.random.default_rng(7)
    S, M = 3, int(np.prod(spec.flag_sizes))
    mdp = build(FIXED_P, FIXED_VALUATIONS)
    for s0 in range(S):
        table = rng.integers(0, 2, size=(S, M))
        expected = flag_policy_probability(FIXED_P, spec, FIXED_VALUATIONS, table, s0)
        got = satisfaction_probability(mdp, text, Policy("flags", table), s0)
        assert got == pytest.approx(expected, abs=TOLERANCE)


def test_misaligned_flags_really_differ_from_the_formula():
    # Guard for the test above: with these formulas the flag verdict is not Φ's verdict.
    differs = False
    for text in MISALIGNED:
        spec = Spec(text)
        truth = spec.truth(FIXED_VALUATIONS)
        verdict = Verdicts(spec, FIXED_VALUATIONS)
        for trajectory in itertools.product(range(3), repeat=spec.T + 1):
            flags = flags_along(spec, truth, trajectory)
            sats = [spec.flag_sat(flags[t], truth[trajectory[t]]) for t in spec.windows]
            flag_verdict = any(sats) if spec.outer == "F" else all(sats)
            differs |= flag_verdict != verdict(trajectory)
    assert differs


# ---------------------------------------------------------------------------------------------
# 4. Problem 3 on the F-MDP


def reward_optimum_over_histories(P, spec, truth, s0, reward):
    """``max_π E^π[Σ_{t ∈ windows} reward(sat_t)]`` over history-dependent π, and Q per history.

    ``sat_t`` is the paper's flags' sat, tracked along each history.
    """
    A, S, _ = P.shape
    memo, q_of = {}, {}

    def value(history, flags):
        t = len(history) - 1
        s = history[-1]
        now = reward(spec.flag_sat(flags, truth[s])) if t in spec.windows else 0.0
        if t == spec.T:
            return now
        if history not in memo:
            after = spec.flags_after(flags, truth[s])
            q = [
                sum(P[a, s, n] * value(history + (n,), after) for n in range(S) if P[a, s, n] > 0)
                for a in range(A)
            ]
            q_of[history] = (t, s, flags, q)
            memo[history] = max(q)
        return now + memo[history]

    return value((s0,), tuple(0 for _ in spec.leaves)), q_of


BETAS = (0.5, 2.0, 50.0, 1000.0)


@pytest.mark.parametrize("outer", ["F", "G"])
@pytest.mark.parametrize("aligned", [True, False])
@PROPERTY
@given(data=st.data())
def test_problem_3_equals_brute_force_and_is_beta_invariant(outer, aligned, data):
    P, valuations, s0 = data.draw(tiny_models())
    formula = data.draw(formulas_for(outer, aligned))
    spec = Spec(formula)
    mdp = build(P, valuations)
    truth = spec.truth(valuations)
    count, q_of = reward_optimum_over_histories(P, spec, truth, s0, float)
    n = len(spec.windows)
    results = {
        beta: max_expected_reward(mdp, formula, beta, s0, action_sets=True) for beta in BETAS
    }
    first = results[BETAS[0]]
    assert first.n_windows == n
    assert first.expected_count == pytest.approx(count, abs=TOLERANCE)

    # the expected reward, E[Σ r_t] with the exponential rewards themselves
    for beta in (0.5, 2.0, 50.0):
        if outer == "F":
            reward = lambda sat, beta=beta: math.exp(beta * sat)
        else:
            reward = lambda sat, beta=beta: -math.exp(-beta * sat)
        direct, _ = reward_optimum_over_histories(P, spec, truth, s0, reward)
        assert results[beta].expected_reward == pytest.approx(direct, rel=TOLERANCE, abs=TOLERANCE)

    # β-invariance: the same count, policy and optimal action sets for every β, no overflow
    for beta, result in results.items():
        assert math.isfinite(result.expected_count)
        assert result.expected_count == first.expected_count
        np.testing.assert_array_equal(result.optimal_actions, first.optimal_actions)
        np.testing.assert_array_equal(result.policy.actions, first.policy.actions)
        assert not math.isnan(result.expected_reward)
        if outer == "G":
            expected = -n + (1 - math.exp(-beta)) * count
            assert result.expected_reward == pytest.approx(expected, abs=1e-8)
        elif math.isinf(result.expected_reward):
            with pytest.raises(OverflowError):  # inf only where e^β itself overflows
                math.exp(beta)
        else:
            expected = n + math.expm1(beta) * count if count else float(n)
            assert result.expected_reward == pytest.approx(expected, rel=TOLERANCE)

    # the optimal action sets agree with the brute-force Q-values on every reachable history,
    # and the returned policy picks an optimal action there
    optimal = first.optimal_actions
    for history, (t, s, flags, q) in q_of.items():
        m = spec.flag_index(flags)
        best = max(q)
        mine = [a for a, value in enumerate(q) if value >= best - TOLERANCE]
        assert np.flatnonzero(optimal[t, s, m]).tolist() == mine, (history, q)
        assert int(first.policy.actions[t, s, m]) in mine
    # trivial: a whole number of windows, surely
    steer(data, "problem 3", abs(count - round(count)) > 1e-9)


@PROPERTY
@given(data=st.data())
def test_problem_3_policy_achieves_the_expected_count(data):
    P, valuations, s0 = data.draw(tiny_models())
    formula = data.draw(formulas_for(None, None))
    spec = Spec(formula)
    mdp = build(P, valuations)
    truth = spec.truth(valuations)
    result = max_expected_reward(mdp, formula, 2.0, s0)
    assert result.policy.memory == "flags"

    def choose(t, prefix):
        flags = flags_along(spec, truth, prefix)[-1]
        return result.policy.action(t, prefix[-1], spec.flag_index(flags))

    def satisfied_windows(trajectory):
        flags = flags_along(spec, truth, trajectory)
        return sum(spec.flag_sat(flags[t], truth[trajectory[t]]) for t in spec.windows)

    followed = expectation_over_trajectories(P, spec, s0, choose, satisfied_windows)
    assert followed == pytest.approx(result.expected_count, abs=TOLERANCE)
    steer(data, "problem 3 policy", abs(followed - round(followed)) > 1e-9, one_in=5)


@pytest.mark.parametrize("beta", [708.0, 709.0, 709.5])
def test_problem_3_reward_is_finite_where_exp_beta_is(beta):
    # e^709.5 ≈ 1.5e308 is a finite double; with one window satisfied with probability 1 the
    # reward n + (e^β − 1)·1 is finite too (docs/semantics.md, "Rewards and the count form":
    # no overflow for any β).
    mdp = build(np.array([[[1.0, 0.0], [0.0, 1.0]]]), {"x": [1, 0]})
    spec = Spec("F[0,0] G[0,0] x > 0")
    expected = 1 + math.expm1(beta) * 1.0
    assert math.isfinite(expected)
    result = max_expected_reward(mdp, spec.formula, beta, 0)
    assert result.expected_count == 1.0
    assert result.expected_reward == pytest.approx(expected, rel=1e-12)


# ---------------------------------------------------------------------------------------------
# 5. bounds: every policy's Pr lies in [min, max] ⊆ [0, 1]


@OUTER_AND_ALIGNMENT
@PROPERTY
@given(data=st.data())
def test_random_policies_lie_between_min_and_max(outer, aligned, data):
    P, valuations, s0 = data.draw(tiny_models())
    formula = data.draw(formulas_for(outer, aligned))
    spec = Spec(formula)
    mdp = build(P, valuations)
    high = max_satisfaction(mdp, formula, s0, every_state=True)
    low = min_satisfaction(mdp, formula, s0, every_state=True)
    assert 0.0 <= low.probability <= high.probability <= 1.0
    assert np.all((high.values >= 0) & (high.values <= 1) & (low.values <= high.values))
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    A = P.shape[0]
    policies = [
        Policy("exact", rng.integers(0, A, size=(spec.T, *exact_product(mdp, formula).shape))),
        Policy("flags", rng.integers(0, A, size=FlagMDP(mdp, formula).shape)),
        Policy("tau", rng.integers(0, A, size=TauMDP(mdp, formula).n_states)),
    ]
    for policy in policies:
        value = satisfaction_probability(mdp, formula, policy, s0)
        assert low.probability - 1e-12 <= value <= high.probability + 1e-12
    # trivial: nothing between min and max, or both in {0, 1}
    steer(data, "random policies", low.probability < high.probability - 1e-9
          and (is_strict(low.probability) or is_strict(high.probability)))


# ---------------------------------------------------------------------------------------------
# 6. the paper's case studies against backward induction over the full-history τ-MDP


class HistoryDP:
    """Problem 1 by backward induction over explicit histories, written from scratch.

    Histories of ``t + 1 ≤ τ`` states at times ``t < H`` (the prefix ``s_0..s_t``), the last τ
    states afterwards; values are arrays over each level's feasible histories, sorted by their
    base-S code. One step is, per last state l, ``Q[u] = W[u] @ P[:, l, :]ᵀ`` with
    ``W[u, s'] = V(u + s')``.
    """

    def __init__(self, world, text):
        self.spec = spec = Spec(text)
        self.P = np.stack([m.toarray() for m in world.transitions])  # (A, S, S)
        S = self.S = self.P.shape[1]
        tau = self.tau = spec.H + 1
        step = self.P.sum(axis=0) > 0
        # level n: sorted feasible histories of n states, as an (N_n, n) array
        levels = [np.arange(S)[:, None]]
        for _ in range(tau - 1):
            previous = levels[-1]
            grown = np.concatenate(
                [
                    np.column_stack([previous, np.full(len(previous), s)])[step[previous[:, -1], s]]
                    for s in range(S)
                ]
            )
            levels.append(grown[np.lexsort(grown.T[::-1])])
        self.levels = levels
        self.codes = [self.code(level) for level in levels]

        # window verdicts of the full histories, vectorised from the window semantics
        valuations = {k: np.asarray(v) for k, v in world.signal.items()}
        truth = np.array(spec.truth(valuations), bool)  # (S, n_leaves)
        full = levels[-1]
        bits = []
        for i, (op, c, d, _) in enumerate(spec.leaves):
            held = truth[full[:, c : d + 1], i]
            bits.append(held.any(axis=1) if op == "F" else held.all(axis=1))
        self.sat = np.asarray(combine(spec.inner, bits), bool)
        # and a sample of them straight from STL semantics on the window
        rng = np.random.default_rng(0)
        for row in rng.choice(len(full), size=min(200, len(full)), replace=False):
            window = {k: v[full[row]] for k, v in valuations.items()}
            assert satisfies(spec.inner, window) == self.sat[row]

        # children of level n+1 by their first n states, full histories by their last τ − 1
        self.prefix = [None] + [self.find(n - 1, levels[n][:, :-1]) for n in range(1, tau)]
        self.suffix = self.find(tau - 2, full[:, 1:]) if tau > 1 else np.zeros(len(full), int)
        self.values = self.solve()

    def code(self, histories):
        return (histories * (self.S ** np.arange(histories.shape[1])[::-1])).sum(axis=1)

    def find(self, level, histories):
        codes = self.codes[level]
        position = np.searchsorted(codes, self.code(histories))
        assert np.all(codes[position] == self.code(histories))
        return position

    def expected(self, parents, child_parent, child_last, child_values):
        """``max_a E[V(child)]`` for every parent history, shape ``(N_parents,)``."""
        W = np.zeros((len(parents), self.S))
        W[child_parent, child_last] = child_values
        last = parents[:, -1]
        Q = np.empty((len(parents), self.P.shape[0]))
        for l in range(self.S):
            rows = last == l
            Q[rows] = W[rows] @ self.P[:, l, :].T
        return Q.max(axis=1)

    def decide(self, t, continuation):
        spec = self.spec
        if t not in spec.windows:
            return continuation
        if t == spec.T:
            return self.sat.astype(float)
        if spec.outer == "F":
            return np.where(self.sat, 1.0, continuation)
        return np.where(self.sat, continuation, 0.0)

    def solve(self):
        spec, tau = self.spec, self.tau
        full = self.levels[-1]
        values = self.decide(spec.T, None)
        for t in range(spec.T - 1, spec.H - 1, -1):
            # from a full history h the next one is h[1:] + s': group by u = h[1:]
            suffixes = self.levels[tau - 2] if tau > 1 else None
            if tau > 1:
                best = self.expected(suffixes, self.prefix[tau - 1], full[:, -1], values)
                values = self.decide(t, best[self.suffix])
            else:
                best = self.expected(full, np.arange(len(full)), full[:, -1], values)
                values = self.decide(t, best)
        for t in range(spec.H - 1, -1, -1):  # histories s_0..s_t, no window decides yet
            children = self.levels[t + 1]
            values = self.expected(self.levels[t], self.prefix[t + 1], children[:, -1], values)
        return values  # indexed by s_0


def dict_reference(world, text, cells):
    """A second, simpler reference: a memoised dict over (t, last τ states), plain Python."""
    spec = Spec(text)
    tau = spec.H + 1
    moves = [
        [
            list(
                zip(m.indices[m.indptr[s] : m.indptr[s + 1]], m.data[m.indptr[s] : m.indptr[s + 1]])
            )
            for s in range(world.n_states)
        ]
        for m in world.transitions
    ]
    valuations = {k: np.asarray(v) for k, v in world.signal.items()}
    window_cache, memo = {}, {}

    def window_sat(window):
        if window not in window_cache:
            signal = {k: v[list(window)] for k, v in valuations.items()}
            window_cache[window] = satisfies(spec.inner, signal)
        return window_cache[window]

    def value(t, history):
        key = (t, history)
        if key in memo:
            return memo[key]
        if t in spec.windows and t == spec.T:
            result = float(window_sat(history))
        else:
            last = history[-1]
            result = None
            if t in spec.windows:
                sat = window_sat(history)
                if spec.outer == "F" and sat:
                    result = 1.0
                if spec.outer == "G" and not sat:
                    result = 0.0
            if result is None:
                result = max(
                    sum(p * value(t + 1, (history + (s,))[-tau:]) for s, p in row[last])
                    for row in moves
                )
        memo[key] = result
        return result

    return {cell: value(0, (cell,)) for cell in cells}


WORLD = GridWorld(6, 6)
CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
CASE_2 = "G[0,12] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"
CELLS_1 = [(1.5, 1.5), (0.5, 5.5), (3.5, 2.5)]
CELLS_2 = [(1.5, 1.5), (1.5, 3.5), (4.5, 0.5)]


@pytest.fixture(scope="module")
def world():
    return WORLD


def check_every_cell(world, text, reference):
    result = max_satisfaction(world, text, 0, every_state=True)
    m0 = result.initial_product_state  # s0 = 0
    np.testing.assert_allclose(result.values[:, m0], reference.values, atol=TOLERANCE, rtol=0)


def test_case_study_1_matches_history_dp_and_dict_reference(world):
    reference = HistoryDP(world, CASE_1)
    check_every_cell(world, CASE_1, reference)
    cells = [world.cell_of(x, y) for x, y in CELLS_1]
    second = dict_reference(world, CASE_1, cells)
    for cell in cells:
        expected = float(reference.values[cell])
        assert second[cell] == pytest.approx(expected, abs=1e-12)
        result = max_satisfaction(world, CASE_1, cell)
        assert result.probability == pytest.approx(expected, abs=TOLERANCE)
        followed = satisfaction_probability(world, CASE_1, result.policy, cell)
        assert followed == pytest.approx(expected, abs=TOLERANCE)
    assert 0 < reference.values[cells[0]] < 1


@pytest.mark.parametrize("h", [2, 4, 5])
def test_case_study_2_matches_history_dp(world, h):
    text = CASE_2.format(h=h)
    reference = HistoryDP(world, text)
    check_every_cell(world, text, reference)
    cells = [world.cell_of(x, y) for x, y in CELLS_2]
    if h == 2:
        second = dict_reference(world, text, cells)
    for cell in cells:
        expected = float(reference.values[cell])
        if h == 2:
            assert second[cell] == pytest.approx(expected, abs=1e-12)
        result = max_satisfaction(world, text, cell)
        assert result.probability == pytest.approx(expected, abs=TOLERANCE)
        followed = satisfaction_probability(world, text, result.policy, cell)
        assert followed == pytest.approx(expected, abs=TOLERANCE)
    assert any(0 < reference.values[cell] < 1 for cell in cells)


def flag_count_reference(world, text):
    """Problem 3's optimal expected count over F-MDP states × time, flags per docs/semantics.md, "Flags (F-MDP)"."""
    spec = Spec(text)
    P = np.stack([m.toarray() for m in world.transitions])
    truth = spec.truth({k: np.asarray(v) for k, v in world.signal.items()})
    all_flags = list(itertools.product(*(range(size) for size in spec.flag_sizes)))
    S = world.n_states
    following = np.array(
        [[spec.flag_index(spec.flags_after(k, truth[s])) for k in all_flags] for s in range(S)]
    )
    sat = np.array([[spec.flag_sat(k, truth[s]) for k in all_flags] for s in range(S)], float)
    values = sat.copy()  # t = T is always a window
    for t in range(spec.T - 1, -1, -1):
        q = np.einsum("asn,nsm->asm", P, values[:, following])
        values = q.max(axis=0) + (sat if t in spec.windows else 0.0)
    return values[:, 0]  # all flags 0 at t = 0


@pytest.mark.parametrize("text", [CASE_1, CASE_2.format(h=2), CASE_2.format(h=4)])
def test_problem_3_on_case_studies_matches_flag_dp(world, text):
    reference = flag_count_reference(world, text)
    for x, y in CELLS_1 + CELLS_2:
        cell = world.cell_of(x, y)
        result = max_expected_reward(world, text, 50, cell)
        assert result.expected_count == pytest.approx(reference[cell], abs=TOLERANCE)


# ---------------------------------------------------------------------------------------------
# 7. errors


@pytest.fixture
def small():
    return build(FIXED_P, FIXED_VALUATIONS)


SPEC = "F[0,2] (F[0,1] x > 0 & G[1,2] y > 0)"  # misaligned: flags and exact monitor differ


def test_unknown_method_is_refused(small):
    with pytest.raises(StlVerifyError, match="method"):
        max_satisfaction(small, SPEC, 0, method="value-iteration")


@pytest.mark.parametrize("beta", [0, 0.0, -1, -1.0, math.nan, math.inf, -math.inf])
def test_bad_beta_is_refused(small, beta):
    with pytest.raises(StlVerifyError, match="beta"):
        max_expected_reward(small, SPEC, beta, 0)


def test_policy_of_wrong_shape_is_refused(small):
    T = Spec(SPEC).T
    S, M_exact = exact_product(small, SPEC).shape
    M_flags = FlagMDP(small, SPEC).shape[1]
    n_tau = TauMDP(small, SPEC).n_states
    assert M_exact != M_flags
    bad = [
        Policy("exact", np.zeros((S, M_exact + 1), int)),
        Policy("exact", np.zeros((T - 1, S, M_exact), int)),  # too few time layers
        Policy("exact", np.zeros((S + 1, M_exact), int)),
        Policy("flags", np.zeros((S, M_exact), int)),  # exact-monitor table read as flags
        Policy("exact", np.zeros((S, M_flags), int)),  # flag table read as exact monitor
        Policy("tau", np.zeros(n_tau + 1, int)),
        Policy("tau", np.zeros((S, M_flags), int)),  # flags table read as τ histories
    ]
    for policy in bad:
        with pytest.raises(PolicyError, match="shape"):
            satisfaction_probability(small, SPEC, policy, 0)
    assert issubclass(PolicyError, StlVerifyError)


@pytest.mark.parametrize("memory", ["history", "", "Flags"])
def test_unknown_policy_memory_is_refused(memory):
    with pytest.raises(PolicyError, match="memory"):
        Policy(memory, np.zeros((3, 2), int))


def test_non_integer_policy_is_refused():
    with pytest.raises(PolicyError, match="integers"):
        Policy("flags", np.zeros((3, 2)))


def test_non_policy_is_refused(small):
    with pytest.raises(StlVerifyError, match="Policy"):
        satisfaction_probability(small, SPEC, np.zeros((3, 2), int), 0)


@pytest.mark.parametrize("bad_action", [-1, 2, 9])
@pytest.mark.parametrize("memory", ["exact", "flags", "tau"])
def test_out_of_range_action_is_refused(small, memory, bad_action):
    if memory == "exact":
        table = np.zeros(exact_product(small, SPEC).shape, int)
    elif memory == "flags":
        table = np.zeros(FlagMDP(small, SPEC).shape, int)
    else:
        table = np.zeros(TauMDP(small, SPEC).n_states, int)
    table.flat[-1] = bad_action
    with pytest.raises(PolicyError, match="out of range"):
        satisfaction_probability(small, SPEC, Policy(memory, table), 0)


@pytest.mark.parametrize("initial", [-1, 3, 100, True, 1.0])
def test_initial_state_out_of_range_is_refused(small, initial):
    table = np.zeros(FlagMDP(small, SPEC).shape, int)
    calls = [
        lambda: max_satisfaction(small, SPEC, initial),
        lambda: min_satisfaction(small, SPEC, initial),
        lambda: max_expected_reward(small, SPEC, 1.0, initial),
        lambda: satisfaction_probability(small, SPEC, Policy("flags", table), initial),
        lambda: satisfaction_probability(
            small, SPEC, Policy("tau", np.zeros(TauMDP(small, SPEC).n_states, int)), initial
        ),
    ]
    for call in calls:
        with pytest.raises(ModelError, match="initial state"):
            call()


def test_missing_initial_state_is_refused(small):
    assert small.initial is None
    with pytest.raises(ModelError, match="initial"):
        max_satisfaction(small, SPEC)


def test_initial_state_defaults_to_the_models():
    spec = Spec(MISALIGNED[0])
    expected = optimum_over_histories(FIXED_P, spec, Verdicts(spec, FIXED_VALUATIONS), 1, max)
    mdp = build(FIXED_P, FIXED_VALUATIONS).with_initial(1)
    result = max_satisfaction(mdp, MISALIGNED[0])
    assert result.initial == 1
    assert result.probability == pytest.approx(expected, abs=TOLERANCE)


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    checked = TALLY.assert_share(0.3)
    if not checked:
        pytest.skip("no property test of this file ran")
