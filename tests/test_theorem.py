"""Tests of stlverify.theorem: check_bound against brute force, and the counterexample search.

Nothing here assumes that Theorem 1 holds (docs/semantics.md, "Theorem 1"). Every number
check_bound reports is compared with one computed here without the package's monitors,
products or solvers:

- Problem 3's optimal policies by enumerating every deterministic time-indexed policy on the
  F-MDP, (t, s, k) -> action, with the flags of docs/semantics.md, "Flags (F-MDP)" (shared in
  tests/conftest.py), and each policy's Pr[Φ] by summing over trajectories judged by STL
  semantics (``satisfies``);
- Problem 1 by expectimax over histories (all history-dependent policies; tests/conftest.py);
- on the grid world, by a dense backward induction written here.
"""

import doctest
import itertools
import json
import math
import shlex
from pathlib import Path

import numpy as np
import pytest
from conftest import (
    Spec,
    Tally,
    Verdicts,
    brute_force_optimum,
    dense_numbers,
    flags_along,
    is_strict,
    mixing_instances,
)
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from stlverify.cli import main
from stlverify.errors import FragmentError, ModelError, StlVerifyError
from stlverify.experiments.case_studies import CASE_STUDIES
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.io import load_model
from stlverify.mdp.model import MDP
from stlverify.stl.ast import Predicate
from stlverify.stl.parse import parse
from stlverify.strategies import instances, mdps
from stlverify.theorem import TOLERANCE, Counterexample, check_bound, search_counterexamples

ROOT = Path(__file__).resolve().parents[1]
FAST = settings(deadline=None, max_examples=40, suppress_health_check=[HealthCheck.too_slow,
                                                                        HealthCheck.filter_too_much])
MORE = settings(FAST, max_examples=120)

# ---------------------------------------------------------------------------------------------
# Brute force, independent of the package


def valuations_of(mdp):
    return {name: np.asarray(column, float) for name, column in mdp.valuations.items()}


def enumerate_policies(mdp, formula, initial, most=4096):
    """Every F-MDP policy (t, s, k) -> action: expected window count and exact Pr[Φ] each.

    Returns (counts, probabilities), one entry per policy, or None if there are more than
    `most` policies.
    """
    P = mdp.to_dense()
    A = P.shape[0]
    spec = Spec(formula)
    valuations = valuations_of(mdp)
    labels = spec.truth(valuations)
    verdict = Verdicts(spec, valuations)
    possible = P.max(axis=0) > 0
    sequences = []

    def extend(states):
        if len(states) == spec.T + 1:
            sequences.append(tuple(states))
            return
        for following in np.flatnonzero(possible[states[-1]]):
            extend([*states, int(following)])

    extend([initial])
    points, rows = {}, []
    for states in sequences:
        history = flags_along(spec, labels, states)
        count = sum(spec.flag_sat(history[t], labels[states[t]]) for t in spec.windows)
        decisions = [points.setdefault((t, states[t], history[t]), len(points))
                     for t in range(spec.T)]
        rows.append((states, decisions, count, verdict(states)))
    if A ** len(points) > most:
        return None
    policies = np.array(list(itertools.product(range(A), repeat=len(points))), dtype=np.int64)
    policies = policies.reshape(A ** len(points), len(points))
    counts = np.zeros(len(policies))
    probabilities = np.zeros(len(policies))
    for states, decisions, count, truth in rows:
        weight = np.ones(len(policies))
        for t in range(spec.T):
            weight *= P[policies[:, decisions[t]], states[t], states[t + 1]]
        counts += weight * count
        probabilities += weight * truth
    return counts, probabilities


def brute_force(mdp, formula, initial, most=4096):
    """(Pr1, best count, min Pr, max Pr over count-optimal F-MDP policies) or None."""
    enumerated = enumerate_policies(mdp, formula, initial, most)
    if enumerated is None:
        return None
    counts, probabilities = enumerated
    optimal = counts >= counts.max() - 1e-12
    return (brute_force_optimum(mdp, formula, initial), counts.max(),
            probabilities[optimal].min(), probabilities[optimal].max())


def claimed_gap(formula, beta):
    """log(T − τ + 2)/β with T = b + H and τ = H + 1, from the formula's own intervals."""
    spec = Spec(formula)
    return math.log(spec.T - (spec.H + 1) + 2) / beta


# ---------------------------------------------------------------------------------------------
# Hand-worked instances (docs/theorem.md works them out)


def risky_or_detour():
    """G[0,2] ϕ from a ϕ-state: a 1/2 gamble twice (Pr 1/4) or a sure detour (2 windows of 3)."""
    P = np.zeros((2, 3, 3))
    P[0, 0, 0] = P[0, 0, 1] = 0.5      # risky: stay good, or fall into the trap s1
    P[1, 0, 2] = 1.0                   # detour: through the bad state s2 ...
    P[:, 1, 1] = 1.0                   # the trap
    P[0, 2, 0] = 1.0                   # ... and back
    P[1, 2, 2] = 1.0
    return MDP.from_dense(P, {"x": [1, 0, 0]}, initial=0), parse("G[0,2] G[0,0] (x > 0.5)")


def gamble_or_sure():
    """F[0,2] ϕ from a ¬ϕ-state: a 1/2 gamble on ϕ now (count 1.25, Pr 3/4) or ϕ surely at t = 2."""
    P = np.zeros((2, 3, 3))
    P[0, 0, 0] = P[0, 0, 1] = 0.5      # gamble: reach the absorbing goal s1 now, or stay
    P[1, 0, 2] = 1.0                   # sure: through s2, which leads to the goal
    P[:, 1, 1] = 1.0
    P[:, 2, 1] = 1.0
    return MDP.from_dense(P, {"x": [1, 0, 1]}, initial=0), parse("F[0,2] F[0,0] (x < 0.5)")


def tied_example():
    """G[0,1] G[0,1] ϕ: two plans with 1.5 expected windows each, Pr 3/4 and 1/2: ties matter."""
    P = np.zeros((2, 3, 3))
    P[0, 0, 0], P[0, 0, 1] = 0.75, 0.25    # stay good (3/4) or fall into the trap s1
    P[1, 0, 2] = 1.0                       # to s2, good
    P[:, 1, 1] = 1.0
    P[0, 2, 1] = P[0, 2, 2] = 0.5          # s2: stay (1/2) or fall
    P[1, 2, 1] = 1.0
    return MDP.from_dense(P, {"x": [1, 0, 1]}, initial=0), parse("G[0,1] G[0,1] (x > 0.5)")


def docstring_example():
    P = np.zeros((2, 4, 4))
    P[0, 0, 1] = 1.0
    P[1, 0, 2], P[1, 0, 3] = 0.4, 0.6
    P[:, 1, 3] = P[:, 2, 2] = P[:, 3, 3] = 1.0
    return MDP.from_dense(P, {"x": [1, 1, 1, 0]}, initial=0), parse("G[1,2] G[0,0] x > 0")


@pytest.mark.parametrize(
    ("instance", "pr1", "count", "low", "high"),
    [
        # risky twice: 1 + 1/2 + 1/4 = 1.75 windows, Pr 1/4; detour: 1 + 0 + 1 = 2 windows, Pr 0
        (risky_or_detour, 0.25, 2.0, 0.0, 0.0),
        # gamble then gamble: 1/2·2 + 1/2·1/2 = 1.25 windows, Pr 3/4; sure: 1 window, Pr 1
        (gamble_or_sure, 1.0, 1.25, 0.75, 0.75),
        # stay, then to s2: 3/4 + 3/4 windows, Pr 3/4; to s2, then stay: 1 + 1/2, Pr 1/2
        (tied_example, 0.75, 1.5, 0.5, 0.75),
        # sure: 1 window of 2; gamble: 0.4·2 = 0.8 windows, Pr 0.4 (a = 1: outside Theorem 1)
        (docstring_example, 0.4, 1.0, 0.0, 0.0),
    ],
)
def test_hand_examples(instance, pr1, count, low, high):
    mdp, formula = instance()
    assert brute_force(mdp, formula, 0) == pytest.approx((pr1, count, low, high), abs=1e-12)
    for beta in (1.0, 10.0, 50.0, 1e6):
        check = check_bound(mdp, formula, beta)
        assert check.pr_optimal == pytest.approx(pr1, abs=1e-12)
        assert check.expected_count == pytest.approx(count, abs=1e-12)
        assert (check.pr_lse_min, check.pr_lse_max) == pytest.approx((low, high), abs=1e-12)
        assert check.range_exact
        gap = claimed_gap(formula, beta)
        assert check.gap == pytest.approx(gap, rel=1e-15)
        assert check.lower_holds is (pr1 - gap <= low + TOLERANCE)
        assert check.lower_holds_for_some is (pr1 - gap <= high + TOLERANCE)
        assert check.holds is check.lower_holds and check.upper_holds


def test_hand_example_threshold_in_beta():
    # loss 1/4 against log(3)/β: holds up to β = 4·log 3 = 4.394..., fails beyond
    mdp, formula = risky_or_detour()
    assert check_bound(mdp, formula, 4.39).holds
    assert not check_bound(mdp, formula, 4.40).holds
    assert check_bound(mdp, formula, 4.39).pr_lse_min == check_bound(mdp, formula, 4.40).pr_lse_min


# ---------------------------------------------------------------------------------------------
# check_bound against enumeration of policies


def compare(mdp, formula, beta, exact, brute=None):
    initial = mdp.initial
    if brute is None:
        brute = brute_force(mdp, formula, initial)
        assume(brute is not None)  # too many policies to enumerate
    pr1, best, low, high = brute
    check = check_bound(mdp, formula, beta, initial)
    assert check.pr_optimal == pytest.approx(pr1, abs=1e-9)
    assert check.expected_count == pytest.approx(best, abs=1e-9)
    if exact:
        assert check.range_exact
    if check.range_exact:
        assert check.pr_lse_min == pytest.approx(low, abs=1e-9)
        assert check.pr_lse_max == pytest.approx(high, abs=1e-9)
    else:  # an outer bound of the F-MDP policies' range
        assert check.pr_lse_min <= low + 1e-9 and high <= check.pr_lse_max + 1e-9
    # the extracted flag policies are Problem-3-optimal F-MDP policies: inside the true range
    assert low - 1e-9 <= check.pr_lse_min_attained <= high + 1e-9
    assert low - 1e-9 <= check.pr_lse_max_attained <= high + 1e-9
    if not check.lower_holds and check.certain:  # a certain failure is a real one
        assert check.pr_optimal - check.gap > low + TOLERANCE
    # the inequalities, from the brute-force numbers for the aligned case
    gap = claimed_gap(formula, beta)
    assert check.gap == pytest.approx(gap, rel=1e-15)
    assert check.lower_bound == pytest.approx(check.pr_optimal - gap, rel=1e-15, abs=1e-15)
    assert check.holds == (check.lower_holds and check.upper_holds)
    assert check.lower_holds == (check.pr_optimal - check.gap <= check.pr_lse_min + TOLERANCE)
    assert check.lower_holds_for_some == (
        check.pr_optimal - check.gap <= check.pr_lse_max + TOLERANCE
    )
    if exact:
        assert check.lower_holds == (pr1 - gap <= low + TOLERANCE)
        assert check.lower_holds_for_some == (pr1 - gap <= high + TOLERANCE)
    assert check.upper_holds  # Pr of any policy is at most the optimum: true, not assumed
    return check


# Steering: models whose rows mix and whose states the thresholds split (tests/conftest.py),
# beside the package's own `instances`; a draw with Pr1 in {0, 1} is kept one time in four,
# and the share of the others is asserted at the end of this file.
TALLY = Tally()


def steer(name, check, keep):
    return TALLY.steer(name, is_strict(check.pr_optimal), keep == 0)


@FAST
@given(mixing_instances(n_states=(2, 3), n_actions=(1, 2), max_bound=1, aligned=True),
       st.integers(0, 3))
def test_check_bound_equals_enumeration_aligned(instance, keep):
    steer("aligned", compare(*instance, exact=True), keep)


@MORE
@given(st.one_of(
    mixing_instances(n_states=(2, 3), n_actions=(2, 2), variables=("x", "y"), max_bound=2,
                     aligned=True),
    mixing_instances(n_states=(2, 3), n_actions=(2, 2), variables=("x", "y"), max_bound=2,
                     aligned=True),
    instances(n_states=(2, 3), n_actions=2, variables=("x", "y"), max_bound=2, aligned=True,
              denominator=4),
), st.integers(0, 3))
def test_check_bound_equals_enumeration_aligned_longer(instance, keep):
    steer("aligned, longer", compare(*instance, exact=True), keep)


@MORE
@given(st.one_of(
    mixing_instances(n_states=(2, 3), n_actions=(1, 2), max_bound=2, aligned=False),
    mixing_instances(n_states=(2, 3), n_actions=(1, 2), max_bound=2, aligned=False),
    instances(n_states=(2, 3), n_actions=(1, 2), max_bound=2, aligned=False),
), st.integers(0, 3))
def test_check_bound_contains_enumeration_misaligned(instance, keep):
    steer("misaligned", compare(*instance, exact=False), keep)


def outer_bound_instance():
    """A misaligned instance whose outer range's minimum no extracted flag policy attains.

    Found by a search over random 3-state, 2-action models and misaligned formulas (inputs
    only are kept here; every number the test checks is computed from them).
    """
    P = np.array([
        [[1 / 2, 1 / 2, 0], [2 / 3, 0, 1 / 3], [0, 0, 1]],
        [[1 / 5, 2 / 5, 2 / 5], [1, 0, 0], [1 / 4, 3 / 8, 3 / 8]],
    ])
    mdp = MDP.from_dense(P, {"x": [1.0, 2.0, 0.0]}, initial=1)
    return mdp, parse("G[0,1] (G[0,0] (x > 0.5) | F[2,2] (x < 1.5))")


@pytest.mark.parametrize("beta", [10.0, 1e4])
def test_outer_bound_branch_reports_an_uncertain_failure(beta):
    # For a misaligned formula check_bound's range is an outer bound of the F-MDP policies'
    # range. Here the bound fails on it while the flag policy extracted from its minimum
    # satisfies it: check_bound must say the bound fails, and that this is not certain.
    mdp, formula = outer_bound_instance()
    # by enumeration of every time-indexed flag policy: Theorem 1's lower inequality fails for
    # some count-optimal flag policy and holds for another
    brute = brute_force(mdp, formula, 1)
    pr1, _, true_low, true_high = brute
    lower_bound = pr1 - claimed_gap(formula, beta)
    assert true_low + TOLERANCE < lower_bound <= true_high
    check = compare(mdp, formula, beta, exact=False, brute=brute)
    assert not check.aligned and not check.range_exact
    assert check.pr_lse_min <= true_low + 1e-9 and true_high <= check.pr_lse_max + 1e-9
    assert not check.lower_holds and not check.holds and check.lower_holds_for_some
    assert check.pr_lse_min_attained >= lower_bound - TOLERANCE  # no certificate of failure
    assert check.certain is False


def test_outer_bound_instance_with_a_certain_verdict():
    # the same instance at β = 5: the gap log(2)/5 is more than Pr1 − min, so by enumeration
    # the bound holds for every count-optimal flag policy; check_bound says so, certainly
    mdp, formula = outer_bound_instance()
    brute = brute_force(mdp, formula, 1)
    pr1, _, true_low, _ = brute
    assert pr1 - claimed_gap(formula, 5.0) <= true_low
    check = compare(mdp, formula, 5.0, exact=False, brute=brute)
    assert check.holds and check.certain and not check.range_exact


@pytest.fixture(scope="module")
def drawn_violations():
    # the search's own draws, as drawn: bigger and less regular than the hand examples
    return search_counterexamples(n=500, seed=1, aligned=True, max_states=3, shrink=False)


def test_check_bound_equals_enumeration_on_drawn_violations(drawn_violations):
    compared = 0
    for case in drawn_violations:
        brute = brute_force(case.mdp, case.formula, 0, most=1 << 16)
        if brute is not None:
            compare(case.mdp, case.formula, case.beta, exact=True, brute=brute)
            compared += 1
    assert compared >= 2


@settings(max_examples=10)
@given(mixing_instances(n_states=(2, 3), n_actions=(2, 2), max_bound=1),
       st.sampled_from((0.5, 3.0, 1e3)), st.integers(0, 3))
def test_numbers_do_not_depend_on_beta(instance, other, keep):
    mdp, formula, beta = instance
    first, second = check_bound(mdp, formula, beta), check_bound(mdp, formula, other)
    for field in ("pr_optimal", "pr_lse_min", "pr_lse_max", "expected_count"):
        assert getattr(first, field) == getattr(second, field)
    assert first.gap * first.beta == pytest.approx(second.gap * second.beta, rel=1e-15)
    steer("beta", first, keep)


def test_learned_policy_is_evaluated():
    from stlverify.policy import Policy

    mdp, formula = gamble_or_sure()
    # the stationary policy "sure" everywhere (action 1), on the flags (none: H = 0)
    sure = Policy("flags", np.ones((3, 1), np.int16))
    check = check_bound(mdp, formula, 10, learned=sure)
    assert check.pr_learned == pytest.approx(1.0) and check.learned_lower_holds


# ---------------------------------------------------------------------------------------------
# The case studies, against an independent dense computation (dense_numbers, tests/conftest.py)


def grid_labels(world, spec):
    x, y = world.valuations["x"], world.valuations["y"]
    regions = {  # paper §5, from the centroids by hand
        "x>4 & y>4": (x > 4) & (y > 4),
        "A": (x > 1) & (x < 2) & (y > 3) & (y < 4),
        "B": (x > 2) & (x < 3) & (y > 2) & (y < 3),
    }
    if spec.startswith("F[0,6]"):
        return [(bool(v),) for v in regions["x>4 & y>4"]]
    return [(bool(u), bool(v)) for u, v in zip(regions["A"], regions["B"])]


@pytest.mark.parametrize("study", CASE_STUDIES, ids=lambda study: study.name)
@pytest.mark.parametrize("p_intended", [0.93, 0.65])
def test_case_studies_against_dense_computation(study, p_intended):
    world = GridWorld(6, 6, p_intended=p_intended)
    initial = int(world.cell_of(*study.initial_point))
    formula = parse(study.spec)
    numbers = dense_numbers(world.to_dense(), grid_labels(world, study.spec), Spec(formula),
                            initial)
    pr1, _, low, high = numbers
    for beta in (1.0, 50.0, 1e3, 1e5):
        check = check_bound(world, formula, beta, initial)
        assert (check.pr_optimal, check.expected_count, check.pr_lse_min, check.pr_lse_max) == (
            pytest.approx(numbers, abs=1e-9)
        )
        gap = claimed_gap(formula, beta)
        assert check.holds == (pr1 - gap <= low + TOLERANCE and high <= pr1 + TOLERANCE)
        assert check.lower_holds_for_some == (pr1 - gap <= high + TOLERANCE)


def test_slippery_grid_loses_probability():
    # A finding, computed independently: with p = 0.65, case study 2 (h = 4) loses about 3e-3,
    # so Theorem 1 fails there for β beyond about 840 (docs/theorem.md)
    study = CASE_STUDIES[2]
    world = GridWorld(6, 6, p_intended=0.65)
    initial = int(world.cell_of(*study.initial_point))
    pr1, _, low, _ = dense_numbers(world.to_dense(), grid_labels(world, study.spec),
                                   Spec(study.spec), initial)
    assert 1e-3 < pr1 - low < 1e-2
    threshold = math.log(13) / (pr1 - low)
    assert check_bound(world, study.spec, 0.9 * threshold, initial).holds
    assert not check_bound(world, study.spec, 1.1 * threshold, initial).holds


# ---------------------------------------------------------------------------------------------
# The counterexample search

HAND_SPACE = {"specs": ["G[0,2] G[0,0] (x > 0.5)"], "max_states": 4, "max_actions": 2,
              "values": (0, 1), "denominator": 4, "betas": (10.0,)}


@pytest.fixture(scope="module")
def hand_search():
    return search_counterexamples(n=400, seed=0, **HAND_SPACE)


def isomorphic(first, second):
    """Equal up to renaming the states other than 0, and the actions state by state."""
    if (first.n_states, first.n_actions) != (second.n_states, second.n_actions):
        return False
    P, Q = first.to_dense(), second.to_dense()
    for rest in itertools.permutations(range(1, first.n_states)):
        order = [0, *rest]
        R = P[:, order][:, :, order]
        if all(np.array_equal(first.valuations[name][order], second.valuations[name])
               for name in second.variables) and all(
            sorted(map(tuple, R[:, s])) == sorted(map(tuple, Q[:, s]))
            for s in range(first.n_states)
        ):
            return True
    return False


def test_search_finds_the_hand_example_shrunk(hand_search):
    assert hand_search, "the space holds the 3-state instance of test_hand_examples"
    case = hand_search[0]
    mdp, formula = risky_or_detour()
    assert case.spec == str(formula) and case.initial == 0 and case.beta == 10.0
    # shrunk to the hand example itself, up to renaming: 3 states, 2 actions, halves
    assert isomorphic(case.mdp, mdp)
    # and its numbers, independently
    pr1, _, low, high = brute_force(case.mdp, case.formula, 0)
    assert pr1 - claimed_gap(case.formula, case.beta) > high
    assert (case.check.pr_optimal, case.check.pr_lse_min, case.check.pr_lse_max) == (
        pytest.approx((pr1, low, high), abs=1e-12)
    )
    assert not case.check.holds and case.fails_for_all
    assert case.beta_threshold == pytest.approx(math.log(3) / (pr1 - low))
    assert all(not c.check.holds for c in hand_search)


def test_no_two_state_counterexample_in_the_hand_space():
    # So three states, as the search found, is the fewest: every 2-state, 2-action model with
    # probabilities in quarters and x in {0, 1}, by brute force.
    formula = parse("G[0,2] G[0,0] (x > 0.5)")
    rows = [(k / 4, 1 - k / 4) for k in range(5)]
    for chosen in itertools.product(rows, repeat=4):
        P = np.array(chosen).reshape(2, 2, 2)
        for x in ((1, 0), (1, 1)):  # from x = 0 every policy has Pr 0
            pr1, _, low, _ = brute_force(MDP.from_dense(P, {"x": x}, initial=0), formula, 0)
            assert pr1 - math.log(3) / 10 <= low + TOLERANCE


@pytest.mark.parametrize(
    "space",
    [
        # one action: one policy
        {"max_actions": 1},
        # one window, aligned: the expected count is Pr[Φ], so Problem 3 is Problem 1
        {"max_windows": 1, "aligned": True, "max_actions": 3},
        # deterministic and aligned: the count-optimal run satisfies every window any run can,
        # so it satisfies Φ whenever some run does
        {"deterministic": True, "aligned": True},
    ],
    ids=["one action", "one window", "deterministic"],
)
def test_search_finds_nothing_where_the_bound_provably_holds(space):
    assert search_counterexamples(n=150, seed=3, **space) == []


def test_single_window_spaces_do_contain_misaligned_counterexamples():
    # ... which is why the spaces above are aligned: the flags are not exact otherwise
    cases = search_counterexamples(n=200, seed=0, max_windows=1, aligned=False)
    # flag policies extracted from the outer range certify each failure as a real one
    assert cases and all(c.check.certain and not c.check.lower_holds for c in cases)
    for case in cases:
        assert case.check.n_windows == 1 and case.check.gap == 0.0


def test_search_is_deterministic_by_seed(hand_search):
    again = search_counterexamples(n=400, seed=0, **HAND_SPACE)
    assert [(c.spec, c.draws, c.mdp.to_dense().tolist()) for c in again] == [
        (c.spec, c.draws, c.mdp.to_dense().tolist()) for c in hand_search
    ]


def test_search_reports_the_smallest_failing_beta():
    cases = search_counterexamples(n=400, seed=0, betas=(1.0, 5.0, 1e3), **{
        k: v for k, v in HAND_SPACE.items() if k != "betas"
    })
    case = cases[0]
    # loss 1/4: log(3)/1 and log(3)/... — fails at 5 (gap 0.22 < 0.25), holds at 1 (gap 1.1)
    assert case.beta == 5.0
    assert check_bound(case.mdp, case.spec, 1.0).holds


def test_unshrunk_search_reports_draws_as_drawn(hand_search):
    raw = search_counterexamples(n=400, seed=0, shrink=False, **HAND_SPACE)
    assert sorted(d for c in raw for d in c.draws) == sorted(d for c in hand_search
                                                             for d in c.draws)
    for case in raw:
        pr1, _, low, _ = brute_force(case.mdp, case.formula, 0, most=1 << 16)
        assert pr1 - claimed_gap(case.formula, case.beta) > low + TOLERANCE


def test_shrunk_counterexamples_fail_by_brute_force():
    cases = search_counterexamples(n=300, seed=0, max_states=3, max_bound=1)
    assert cases
    for case in cases:
        numbers = brute_force(case.mdp, case.formula, 0, most=1 << 14)
        if numbers is None:
            continue
        pr1, _, low, high = numbers
        gap = claimed_gap(case.formula, case.beta)
        if case.check.range_exact:  # the worst count-optimal F-MDP policy is below the bound
            assert pr1 - gap > low + TOLERANCE
        else:  # certified from the outer bound: every count-optimal F-MDP policy is below
            assert pr1 - gap > high + TOLERANCE


def test_written_counterexample_replays_through_the_cli(hand_search, tmp_path, capsys):
    case = hand_search[0]
    folder = case.write(tmp_path / "case")
    assert load_model(folder / "model.json") == case.mdp.with_initial(0)
    stored = json.loads((folder / "case.json").read_text())
    assert stored["spec"] == case.spec and stored["beta"] == case.beta
    assert stored["expected"]["holds"] is False
    words = shlex.split(stored["command"])
    assert words[0] == "stlverify" and words[1:] == case.arguments(folder / "model.json")
    assert main(words[1:]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["holds"] is False and printed["lower_holds_for_some"] is False
    for key in ("pr_optimal", "pr_lse_min", "pr_lse_max", "gap", "expected_count"):
        assert printed[key] == stored["expected"][key] == getattr(case.check, key)
    # the hand numbers: Pr1 = 1/4, Pr3 = 0, gap log(3)/10
    assert (printed["pr_optimal"], printed["pr_lse_max"]) == (0.25, 0.0)
    assert printed["gap"] == pytest.approx(math.log(3) / 10)


def test_counterexample_command_quotes_the_spec():
    mdp, formula = risky_or_detour()
    case = Counterexample(mdp, str(formula), 10.0, 0, check_bound(mdp, formula, 10.0))
    assert case.command("a b/model.json") == (
        "stlverify bound --model 'a b/model.json' --spec 'G[0,2] G[0,0] (x > 0.5)' "
        "--beta 10.0 --init 0 --json"
    )
    assert case.formula == formula and case.loss == 0.25 and case.fails_for_all


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": -1}, "n: expected an integer >= 0"),
        ({"seed": -1}, "seed"),
        ({"betas": ()}, "betas"),
        ({"betas": (0.0,)}, "betas"),
        ({"betas": ("x",)}, "betas"),
        ({"denominator": 6}, "power of two"),
        ({"outer": "X"}, "outer"),
        ({"aligned": "yes"}, "aligned"),
        ({"values": (1, 1)}, "two distinct"),
        ({"variables": "xy"}, "variables"),
        ({"max_states": 0}, "max_states"),
        ({"aligned": False, "max_subformulas": 1}, "max_subformulas >= 2"),
        ({"specs": ["G[0,2] z > 0"]}, "layer phi"),
        ({"specs": ["G[0,2] G[0,0] z > 0"]}, "reads z"),
    ],
)
def test_search_bad_arguments(kwargs, match):
    with pytest.raises(StlVerifyError, match=match):
        search_counterexamples(**kwargs)


@pytest.mark.parametrize("beta", [0, -1.0, math.inf, math.nan, True, "50"])
def test_check_bound_rejects_bad_beta(beta):
    mdp, formula = risky_or_detour()
    with pytest.raises(StlVerifyError, match="beta: expected a positive finite number"):
        check_bound(mdp, formula, beta)


def test_check_bound_input_errors():
    mdp, _ = risky_or_detour()
    with pytest.raises(FragmentError):
        check_bound(mdp, "G[0,2] x > 0.5", 10)
    with pytest.raises(ModelError):
        check_bound(mdp, "G[0,2] G[0,0] (y > 0.5)", 10)
    with pytest.raises(ModelError):
        check_bound(mdp, "G[0,2] G[0,0] (x > 0.5)", 10, initial=3)


# ---------------------------------------------------------------------------------------------
# The strategies


@settings(deadline=None, max_examples=60)
@given(mdps(n_states=(1, 4), n_actions=(1, 3), denominator=16))
def test_mdps_rows_are_exact(mdp):
    P = mdp.to_dense()
    assert 1 <= mdp.n_states <= 4 and 1 <= mdp.n_actions <= 3
    assert (P.sum(axis=2) == 1.0).all()
    assert ((P * 16) == np.round(P * 16)).all()
    assert 0 <= mdp.initial < mdp.n_states
    assert set(mdp.variables) == {"x", "y"}
    assert all(set(column) <= {0.0, 1.0, 2.0} for column in mdp.valuations.values())


@settings(deadline=None, max_examples=20)
@given(mdps(n_states=3, n_actions=2, sparsity=1.0), mdps(n_states=2, sparsity=0.0,
                                                        denominator=1 << 10))
def test_mdps_sparsity_extremes(empty, dense):
    assert (empty.to_dense() == np.eye(3)).all()  # every row all zero: self-loops
    # no entry forced to zero; weights of at least 1 in 1024 of at most 2 * 1024 round to > 0
    assert (dense.to_dense() > 0).all()


def test_mdps_draw_zeros_and_full_rows():
    from hypothesis import Phase, find

    quick = settings(phases=[Phase.generate], max_examples=500, database=None, derandomize=True)
    find(mdps(), lambda m: m.n_states > 1 and (m.to_dense() == 0).any(), settings=quick)
    find(mdps(), lambda m: m.n_states > 2 and (m.to_dense() > 0).all(axis=2).any(),
         settings=quick)


@settings(deadline=None, max_examples=10)
@given(mdps(n_states=2, variables=("u",), values=st.just(7.5)))
def test_mdps_values_strategy(mdp):
    assert mdp.variables == ("u",) and (mdp.valuations["u"] == 7.5).all()


@settings(deadline=None, max_examples=60)
@given(instances(variables=("x", "y"), values=(0, 1, 2), betas=(2.0, 3.0)))
def test_instances(instance):
    mdp, formula, beta = instance
    assert isinstance(mdp, MDP) and beta in (2.0, 3.0)
    assert formula.variables() <= set(mdp.variables)
    Spec(formula)  # in the fragment
    for node in formula.walk():
        if isinstance(node, Predicate):  # splits {0, 1, 2}, ties with none
            assert node.bound in (0.5, 1.5) and node.op in ("<", ">")


@pytest.mark.parametrize(
    "call",
    [
        lambda: mdps(n_states=0),
        lambda: mdps(n_states=(3, 2)),
        lambda: mdps(n_actions="2"),
        lambda: mdps(sparsity=1.5),
        lambda: mdps(denominator=6),
        lambda: mdps(values="01"),
        lambda: mdps(values=()),
        lambda: instances(values=(1, 1)),
        lambda: instances(betas=()),
        lambda: instances(betas=(0,)),
        lambda: instances(aligned=False, max_bound=0),
        lambda: instances(outer="X"),
        lambda: instances(formulas="F[0,1] G[0,0] x > 0"),
    ],
)
def test_strategy_bad_arguments(call):
    with pytest.raises(InvalidArgument):
        call().example()


# ---------------------------------------------------------------------------------------------
# The documentation


def test_theorem_document_examples():
    result = doctest.testfile(
        str(ROOT / "docs" / "theorem.md"), module_relative=False,
        optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS,
    )
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed"


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")
