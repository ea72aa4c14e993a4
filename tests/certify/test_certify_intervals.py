"""Interval MDPs from counts: the bounds against scipy's intervals, the joint coverage, errors."""

import itertools
import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.stats import binomtest

from stlverify.certify.intervals import (
    IntervalMDP,
    interval_mdp_from_counts,
    mdp_sampler,
    sample_counts,
    sample_interval_mdp,
)
from stlverify.errors import ArgumentError, ModelError
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP

CHAIN = MDP([[[0.7, 0.2, 0.1], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]],
             [[0.1, 0.0, 0.9], [0.3, 0.3, 0.4], [1.0, 0.0, 0.0]]],
            {"x": [0.0, 1.0, 2.0]}, actions=["l", "r"], initial=0)


def _raw_bounds(counts, n, m, delta):
    """Clopper–Pearson per entry at 1 − δ/m, from scipy's binomtest, before tightening."""
    ci = binomtest(int(counts), int(n)).proportion_ci(1 - delta / m, method="exact")
    return ci.low, ci.high


@pytest.mark.parametrize("mode", ["all", "observed"])
def test_clopper_pearson_bounds_are_scipys_then_tightened(mode):
    counts = [np.array([[70, 20, 10], [0, 5, 5], [0, 0, 3]]),
              np.array([[10, 0, 90], [3, 3, 4], [8, 0, 0]])]
    model = interval_mdp_from_counts(counts, like=CHAIN, delta=0.1, support=mode)
    m = model.n_entries
    assert m == (18 if mode == "all" else sum(int((c > 0).sum()) for c in counts))
    for a, c in enumerate(counts):
        for s in range(3):
            n = c[s].sum()
            support = np.arange(3) if mode == "all" else np.flatnonzero(c[s])
            raw = np.array([_raw_bounds(c[s, j], n, m, 0.1) for j in support])
            # tightening: l_j ← max(l_j, 1 − Σ_{i≠j} u_i), u_j ← min(u_j, 1 − Σ_{i≠j} l_i)
            low = np.maximum(raw[:, 0], 1 - (raw[:, 1].sum() - raw[:, 1]))
            high = np.minimum(raw[:, 1], 1 - (raw[:, 0].sum() - raw[:, 0]))
            got_low = model.lower[a].toarray()[s, support]
            got_high = model.upper[a].toarray()[s, support]
            assert np.allclose(got_low, low, atol=1e-12) and np.allclose(got_high, high, atol=1e-12)


def test_hoeffding_and_l1_half_widths():
    counts = [np.array([[50, 50, 0], [0, 100, 0], [0, 30, 70]])]
    like = MDP([sp.eye(3)], {"x": [0.0, 1.0, 2.0]})
    model = interval_mdp_from_counts(counts, like=like, delta=0.05, method="hoeffding",
                                     support="observed")
    half = math.sqrt(math.log(2 * 5 / 0.05) / (2 * 100))
    assert math.isclose(model.upper[0][0, 0], 0.5 + half)
    assert math.isclose(model.lower[0][0, 1], 0.5 - half)
    assert model.lower[0][1, 1] == model.upper[0][1, 1] == 1.0   # one successor: certain
    l1 = interval_mdp_from_counts(counts, like=like, delta=0.05, method="l1", support="observed")
    radius = math.sqrt(2 / 100 * math.log((2**2 - 2) * 3 / 0.05))
    assert math.isclose(l1.upper[0][2, 2], 0.7 + radius / 2)


def test_declared_and_full_support_bound_the_unseen_successors():
    counts = [np.array([[100, 0, 0], [0, 100, 0], [0, 0, 100]])]
    like = MDP([sp.eye(3)], {"x": [0.0, 1.0, 2.0]})
    full = interval_mdp_from_counts(counts, like=like, delta=0.05, support="all")
    # 9 entries; an unseen one: the Clopper–Pearson upper end for 0 of 100 at 1 − δ/9
    expected = 1 - (0.05 / 9 / 2) ** (1 / 100)
    assert math.isclose(full.upper[0][0, 1], expected, rel_tol=1e-9) and full.lower[0][0, 1] == 0
    mask = [np.array([[1, 1, 0], [0, 1, 0], [0, 0, 1]], bool)]
    declared = interval_mdp_from_counts(counts, like=like, support=mask)
    assert declared.n_entries == 4
    with pytest.raises(ArgumentError, match=r"expected every observed successor in the declared"):
        interval_mdp_from_counts([np.array([[1, 1, 0], [0, 1, 0], [0, 0, 1]])], like=like,
                                 support=[np.eye(3, dtype=bool)])


def test_every_row_is_feasible_and_every_bound_reachable():
    model = sample_interval_mdp(mdp_sampler(GridWorld(3, 3)), 200, like=GridWorld(3, 3), seed=4)
    for low, high in zip(model.lower, model.upper):
        rows = np.repeat(np.arange(9), np.diff(high.indptr))
        low_sum = np.bincount(rows, low.data, minlength=9)
        high_sum = np.bincount(rows, high.data, minlength=9)
        assert (low_sum <= 1 + 1e-12).all() and (high_sum >= 1 - 1e-12).all()
        # a distribution in the row puts l_j on j: the others can take the rest
        assert (low.data + (high_sum[rows] - high.data) >= 1 - 1e-12).all()
        assert (high.data + (low_sum[rows] - low.data) <= 1 + 1e-12).all()


def test_joint_coverage_is_at_least_one_minus_delta():
    # the intervals hold jointly in at least 1 − δ of the repetitions (99 % CP criterion)
    rng = np.random.default_rng(8)
    misses = 0
    reps = 400
    for _ in range(reps):
        model = sample_interval_mdp(mdp_sampler(CHAIN), 30, like=CHAIN, delta=0.2, seed=rng,
                                    support="all")
        misses += not model.contains(CHAIN)
    low = binomtest(misses, reps).proportion_ci(0.99, method="exact").low
    assert low <= 0.2
    narrow = interval_mdp_from_counts([np.array([[3, 0, 0], [0, 3, 0], [0, 0, 3]])] * 2,
                                      like=CHAIN, support="all", delta=0.2)
    assert not narrow.contains(CHAIN)  # a wrong model is caught: the test can fail


def test_sample_counts_are_multinomial_from_the_model():
    counts = sample_counts(mdp_sampler(CHAIN), 3, 2, 20_000, seed=1)
    for a in range(2):
        frequencies = counts[a].toarray() / 20_000
        assert np.abs(frequencies - CHAIN.transitions[a].toarray()).max() < 0.02
        assert (counts[a].toarray()[CHAIN.transitions[a].toarray() == 0] == 0).all()


def test_draw_model_lies_inside_and_vertices_are_vertices():
    model = sample_interval_mdp(mdp_sampler(CHAIN), 100, like=CHAIN, seed=2, support="observed")
    for seed in range(20):
        for vertex in (False, True):
            member = model.draw_model(seed, vertex=vertex)
            assert model.contains(member)
            if vertex:  # at most one entry per row strictly between its bounds
                for low, high, p in zip(model.lower, model.upper, member.transitions):
                    rows = np.repeat(np.arange(3), np.diff(high.indptr))
                    data = np.asarray(p[rows, high.indices]).ravel()
                    strict = (data > low.data + 1e-12) & (data < high.data - 1e-12)
                    rows = np.repeat(np.arange(3), np.diff(high.indptr))
                    assert (np.bincount(rows, strict, minlength=3) <= 1).all()


def test_exact_and_from_bounds():
    exact = IntervalMDP.exact(CHAIN)
    assert exact.contains(CHAIN) and float(exact.width().max()) == 0.0
    assert exact.actions == CHAIN.actions and exact.initial == 0
    with pytest.raises(ModelError, match=r"expected sum\(lower\) <= 1 <= sum\(upper\)"):
        IntervalMDP.from_bounds([np.full((3, 3), 0.1)] * 2, [np.full((3, 3), 0.2)] * 2, CHAIN)
    with pytest.raises(ModelError, match=r"expected lower <= upper"):
        IntervalMDP.from_bounds([np.full((3, 3), 0.5)] * 2, [np.full((3, 3), 0.4)] * 2, CHAIN)


@pytest.mark.parametrize("counts, kwargs, error, message", [
    ([np.array([[1, 1], [0, 2]])], {"delta": 0.0}, ArgumentError,
     r"delta: expected a number in \(0, 1\), got 0.0"),
    ([np.array([[1, 1], [0, 2]])], {"delta": 1}, ArgumentError,
     r"delta: expected a number in \(0, 1\), got 1"),
    ([np.array([[1, 1], [0, 0]])], {}, ArgumentError,
     r"expected at least one sample from every \(state, action\), got 0 samples from \(state 1"),
    ([np.array([[1.5, 1], [0, 2]])], {}, ArgumentError,
     r"expected a non-negative integer, got 1.5"),
    ([np.array([[-1, 1], [0, 2]])], {}, ArgumentError,
     r"expected a non-negative integer, got -1"),
    ([np.array([[1, 1], [0, 2]])], {"method": "wilson"}, ArgumentError,
     r"method: expected one of"),
    ([np.array([[1, 1, 0], [0, 2, 0]])], {}, ModelError, r"expected shape \(2, 2\)"),
    ([np.array([[True, True], [False, True]])], {}, ArgumentError, r"got Booleans"),
])
def test_bad_counts_and_arguments(counts, kwargs, error, message):
    with pytest.raises(error, match=message):
        interval_mdp_from_counts(counts, valuations={"x": [0.0, 1.0]}, **kwargs)


def test_zero_samples_per_pair_refused():
    with pytest.raises(ArgumentError, match=r"expected a positive integer, got 0"):
        sample_interval_mdp(mdp_sampler(CHAIN), 0, like=CHAIN)


# ---------------------------------------------------------------------------------------------
# Disabled actions (docs/semantics.md, "Enabled actions"): not sampled, no row, never chosen

# "jump" is disabled in state 1: from 0 it reaches x > 0 at once with 0.9, "wait" never does
MASKED = MDP([[[0.1, 0.9], [0.0, 0.0]], [[1.0, 0.0], [0.0, 1.0]]], {"x": [0.0, 1.0]},
             actions=["jump", "wait"], initial=0)


def test_a_disabled_pair_is_not_sampled_and_has_no_row():
    calls = []

    def sampler(state, action, n, rng):
        calls.append((state, action))
        return mdp_sampler(MASKED)(state, action, n, rng)

    model = sample_interval_mdp(sampler, 200, like=MASKED, seed=0)
    assert (1, 0) not in calls and len(calls) == 3
    assert model.samples.tolist() == [[200, 0], [200, 200]]
    assert model.upper[0][1].nnz == 0 and model.lower[0][1].nnz == 0
    np.testing.assert_array_equal(model.nominal.enabled, MASKED.enabled)
    assert model.contains(MASKED)


def test_counts_from_a_disabled_pair_are_refused():
    counts = np.array([[[10, 90], [0, 5]], [[100, 0], [0, 100]]])
    with pytest.raises(ArgumentError, match=r"expected no samples from \(state 1, action 'jump'\)"):
        interval_mdp_from_counts(counts, like=MASKED)


def test_robust_values_range_over_the_enabled_actions_only():
    from stlverify.certify.export import robust_reachability, unrolled_interval_product
    from stlverify.certify.robust import robust_satisfaction
    from stlverify.product import exact_product
    from stlverify.solve.backward import solve_satisfaction

    # judged at t = 1 only: from state 1 "wait" (its one action) always satisfies; a minimum
    # that took the empty row of "jump" there would give 0
    spec = "F[1,1] G[0,0] x > 0"
    exact = IntervalMDP.exact(MASKED)
    for maximise, initial in itertools.product((True, False), (0, 1)):
        expected = solve_satisfaction(exact_product(MASKED, spec), initial, maximise=maximise,
                                      every_state=True).probability
        assert expected == pytest.approx((0.9 if maximise else 0.0) if initial == 0 else 1.0)
        result = robust_satisfaction(exact, spec, initial, maximise=maximise)
        assert result.probability == pytest.approx(expected, abs=1e-12)
        assert MASKED.enabled[np.arange(2)[None, :, None], result.policy.actions].all()
        unrolled = unrolled_interval_product(exact, spec, initial)
        by_layers = robust_reachability(unrolled, maximise)[unrolled.initial]
        assert by_layers == pytest.approx(expected, abs=1e-12)


def test_robust_evaluation_refuses_a_disabled_action_where_it_acts():
    from stlverify.certify.robust import robust_evaluate, robust_satisfaction
    from stlverify.errors import PolicyError
    from stlverify.policy import Policy

    spec = "F[1,1] G[0,0] x > 0"
    exact = IntervalMDP.exact(MASKED)
    best = robust_satisfaction(exact, spec, 1)
    assert robust_evaluate(exact, spec, best.policy, 1) == pytest.approx(1.0)
    jump = Policy("exact", np.zeros_like(best.policy.actions))  # "jump" from state 1 too
    with pytest.raises(PolicyError, match=r"at t = 0 in state 1 it takes action 'jump'"):
        robust_evaluate(exact, spec, jump, 1)
    # from state 0 "jump" is enabled, and state 1 is then decided at once: allowed
    assert robust_evaluate(exact, spec, jump, 0) == pytest.approx(0.9)
