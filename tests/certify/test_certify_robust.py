"""Robust backward induction: exact on degenerate intervals, bracketing every model inside.

Every number is checked against the package's exact solvers (max_satisfaction,
min_satisfaction, satisfaction_probability) on models drawn inside the intervals, vertices
included; the greedy inner optimum against a linear program; the kernel against its twin.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from stlverify.certify.intervals import IntervalMDP
from stlverify.certify.kernels import (
    robust_q_values,
    robust_q_values_plain,
    robust_row,
    stack_bounds,
)
from stlverify.certify.robust import (
    certify,
    certify_known,
    robust_evaluate,
    robust_satisfaction,
)
from stlverify.errors import ArgumentError, PolicyError
from stlverify.mdp.gridworld import GridWorld
from stlverify.monitors import ExactMonitor
from stlverify.policy import Policy
from stlverify.product import FlagMDP, Product, as_decomposition
from stlverify.solve import max_satisfaction, min_satisfaction, satisfaction_probability
from stlverify.strategies import instances

TOLERANCE = 1e-9
_DRAWN = instances(n_states=(2, 4), n_actions=(1, 3), max_bound=2, sparsity=0.3)


@st.composite
def _steered(draw):
    # steer towards instances whose Pmax is strictly between 0 and 1: of up to 8 draws, the
    # first such one (the tests assert the share they see)
    for _ in range(8):
        mdp, formula, beta = draw(_DRAWN)
        if 0 < max_satisfaction(mdp, formula).probability < 1:
            break
    return mdp, formula, beta


SMALL = _steered()


def _widened(mdp, widths, rng):
    """Intervals around each support entry: p·(1 − w) … p + w·(1 − p), w per entry."""
    lowers, uppers = [], []
    for matrix in mdp.transitions:
        dense = matrix.toarray()
        w = rng.choice(widths, size=dense.shape)
        lowers.append(np.where(dense > 0, dense * (1 - w), 0.0))
        uppers.append(np.where(dense > 0, np.minimum(1.0, dense + w * (1 - dense)), 0.0))
    return IntervalMDP.from_bounds(lowers, uppers, mdp)


def _random_policy(mdp, formula, memory, rng):
    decomposition = as_decomposition(formula)
    if memory == "exact":
        shape = Product(mdp, ExactMonitor(decomposition)).shape
    else:
        shape = FlagMDP(mdp, decomposition).shape
    return Policy(memory, rng.integers(0, mdp.n_actions, size=(decomposition.T, *shape)))


def test_degenerate_intervals_give_exact_backward_induction():
    nontrivial = []

    @settings(max_examples=60, deadline=None)
    @given(SMALL)
    def check(instance):
        mdp, formula, _ = instance
        exact = IntervalMDP.exact(mdp)
        pmax = max_satisfaction(mdp, formula).probability
        pmin = min_satisfaction(mdp, formula).probability
        for pessimistic in (True, False):
            high = robust_satisfaction(exact, formula, maximise=True, pessimistic=pessimistic)
            low = robust_satisfaction(exact, formula, maximise=False, pessimistic=pessimistic)
            assert abs(high.probability - pmax) <= TOLERANCE
            assert abs(low.probability - pmin) <= TOLERANCE
            # the robust policy attains it on the model
            assert abs(satisfaction_probability(mdp, formula, high.policy) - pmax) <= TOLERANCE
        nontrivial.append(0 < pmax < 1 or pmin < pmax)

    check()
    assert np.mean(nontrivial) >= 0.3, np.mean(nontrivial)


def test_bounds_bracket_every_model_inside_the_intervals():
    nontrivial = []

    @settings(max_examples=50, deadline=None)
    @given(SMALL, st.integers(0, 2**32 - 1), st.sampled_from(["exact", "flags"]))
    def check(instance, seed, memory):
        mdp, formula, _ = instance
        rng = np.random.default_rng(seed)
        model = _widened(mdp, np.array([0.0, 0.1, 0.3, 0.6]), rng)
        policy = _random_policy(mdp, formula, memory, rng)
        result = certify(model, formula, policy)
        assert result.lower <= result.upper + TOLERANCE
        assert result.policy_lower <= result.lower + TOLERANCE  # no policy beats max-min
        assert abs(result.gap - (result.upper - result.policy_lower)) <= 1e-15
        for k in range(4):
            member = model.draw_model(rng, vertex=k % 2 == 0)
            assert model.contains(member)
            pmax = max_satisfaction(member, formula).probability
            assert result.lower - TOLERANCE <= pmax <= result.upper + TOLERANCE
            on_member = satisfaction_probability(member, formula, policy)
            assert result.policy_lower - TOLERANCE <= on_member
            assert (satisfaction_probability(member, formula, result.robust_policy)
                    >= result.lower - TOLERANCE)
        assert model.contains(mdp)
        nontrivial.append(result.upper - result.lower > 1e-6 and 0 < result.upper
                          and result.lower < 1)

    check()
    assert np.mean(nontrivial) >= 0.3, np.mean(nontrivial)


def test_kernel_and_twin_are_bit_identical():
    @settings(max_examples=30, deadline=None)
    @given(SMALL, st.integers(0, 2**32 - 1), st.booleans())
    def check(instance, seed, pessimistic):
        mdp, formula, _ = instance
        rng = np.random.default_rng(seed)
        model = _widened(mdp, np.array([0.0, 0.2, 0.5]), rng)
        product = Product(model.nominal, ExactMonitor(as_decomposition(formula)))
        values = rng.choice([0.0, 0.25, 0.5, 1.0, rng.random()], size=product.shape)
        args = (*stack_bounds(model.lower, model.upper), model.n_actions,
                product.labelling.class_of.astype(np.int64),
                product.next_monitor.astype(np.int64), values, pessimistic,
                np.arange(mdp.n_states, dtype=np.int64))
        assert np.array_equal(robust_q_values(*args), robust_q_values_plain(*args))

    check()


def test_greedy_row_is_the_linear_programs_optimum():
    rng = np.random.default_rng(0)
    for _ in range(200):
        k = int(rng.integers(1, 7))
        centre = rng.dirichlet(np.ones(k))
        low = np.clip(centre - rng.random(k) * 0.3, 0, 1)
        high = np.clip(centre + rng.random(k) * 0.3, 0, 1)
        values = rng.choice([0.0, 1.0, rng.random(), rng.random()], size=k)
        for pessimistic in (True, False):
            sign = 1.0 if pessimistic else -1.0
            lp = linprog(sign * values, A_eq=np.ones((1, k)), b_eq=[1.0],
                         bounds=list(zip(low, high)), method="highs")
            assert lp.status == 0
            assert abs(robust_row(values, low, high, pessimistic) - sign * lp.fun) <= 1e-12


def test_certify_known_on_case_study_1():
    world = GridWorld(6, 6)
    spec = "F[0,6] G[0,1] (x>4 & y>4)"
    start = world.cell_of(1.5, 1.5)
    learned = max_satisfaction(world, spec, start).policy
    check = certify_known(world, spec, 5000, learned, start, seed=3)
    # the optimum a second way, by the linear program (the README's 0.999887)
    from stlverify.solve.lp import max_satisfaction_lp

    exact = max_satisfaction_lp(world, spec, start).probability
    assert round(exact, 6) == 0.999887
    assert check.pmax_exact == pytest.approx(exact, abs=1e-9)
    assert check.contains_pmax and check.policy_bound_holds
    c = check.certificate
    assert c.policy_lower <= c.lower <= exact <= c.upper
    assert c.samples.shape == (9, 36) and (c.samples == 5000).all() and c.delta == 0.05
    assert c.width < 0.2  # 5000 samples per pair already say something


def test_bad_arguments():
    world = GridWorld(3, 3)
    spec = "F[0,2] G[0,0] x > 2"
    with pytest.raises(ArgumentError,
                       match=r"expected a stlverify.certify.IntervalMDP, got GridWorld"):
        robust_satisfaction(world, spec, 0)
    with pytest.raises(PolicyError, match=r"expected 'exact' or 'flags'"):
        robust_evaluate(IntervalMDP.exact(world), spec, Policy("tau", np.zeros(3, int)), 0)
    with pytest.raises(PolicyError, match=r"expected an action table of shape"):
        robust_evaluate(IntervalMDP.exact(world), spec,
                        Policy("exact", np.zeros((2, 9, 5), int)), 0)


def test_ball_row_is_the_linear_programs_optimum():
    # min/max v·p over Σp = 1, p ≥ 0, ‖p − c‖₁ ≤ r, as an LP in (p, t) with t ≥ |p − c|
    rng = np.random.default_rng(1)
    for _ in range(200):
        k = int(rng.integers(1, 7))
        centre = rng.dirichlet(np.ones(k))
        radius = float(rng.choice([0.0, 0.05, 0.3, 1.0, 2.5]))
        values = rng.choice([0.0, 1.0, rng.random(), rng.random()], size=k)
        eye = np.eye(k)
        a_ub = np.block([[eye, -eye], [-eye, -eye], [np.zeros((1, k)), np.ones((1, k))]])
        b_ub = np.concatenate([centre, -centre, [radius]])
        a_eq = np.concatenate([np.ones(k), np.zeros(k)])[None, :]
        for pessimistic in (True, False):
            sign = 1.0 if pessimistic else -1.0
            lp = linprog(np.concatenate([sign * values, np.zeros(k)]), A_ub=a_ub, b_ub=b_ub,
                         A_eq=a_eq, b_eq=[1.0], bounds=[(0, None)] * (2 * k), method="highs")
            assert lp.status == 0
            got = robust_row(values, np.zeros(k), np.ones(k), pessimistic, centre, radius)
            assert abs(got - sign * lp.fun) <= 1e-9


def test_l1_balls_bracket_every_model_inside_them():
    nontrivial = []

    @settings(max_examples=30, deadline=None)
    @given(SMALL, st.integers(0, 2**32 - 1), st.integers(20, 400))
    def check(instance, seed, n):
        from stlverify.certify.intervals import mdp_sampler, sample_interval_mdp

        mdp, formula, _ = instance
        rng = np.random.default_rng(seed)
        model = sample_interval_mdp(mdp_sampler(mdp), n, like=mdp, method="l1", seed=rng)
        assert model.radius is not None
        hull = IntervalMDP.from_bounds(model.lower, model.upper, model.nominal)
        result = certify(model, formula)
        relaxed = certify(hull, formula)  # the ball lies inside its hull
        assert relaxed.lower - TOLERANCE <= result.lower
        assert result.upper <= relaxed.upper + TOLERANCE
        for k in range(4):
            member = model.draw_model(rng, vertex=k % 2 == 0)
            assert model.contains(member)
            pmax = max_satisfaction(member, formula).probability
            assert result.lower - TOLERANCE <= pmax <= result.upper + TOLERANCE
        nontrivial.append(result.upper - result.lower > 1e-6)

    check()
    assert np.mean(nontrivial) >= 0.3, np.mean(nontrivial)


def test_the_layers_equal_every_state_robust_induction():
    # the robust induction over reached layers (kernel and twin) against the dense
    # every-state one of conftest, to the bit: the optimum from the start, V_0 everywhere
    # with every_state, a drawn policy's value; widened intervals, both adversaries
    from conftest import robust_every_state

    nontrivial = []

    @settings(max_examples=40, deadline=None)
    @given(SMALL, st.integers(0, 2**32 - 1), st.booleans(), st.booleans())
    def check(instance, seed, pessimistic, maximise):
        mdp, formula, _ = instance
        rng = np.random.default_rng(seed)
        model = _widened(mdp, np.array([0.0, 0.1, 0.3]), rng)
        expected, everywhere = robust_every_state(model, formula, 0, maximise, pessimistic)
        for compiled in (True, False):
            result = robust_satisfaction(model, formula, 0, maximise=maximise,
                                         pessimistic=pessimistic, compiled=compiled)
            assert result.probability == np.clip(expected, 0.0, 1.0)
            assert result.values is None
        full = robust_satisfaction(model, formula, 0, maximise=maximise,
                                   pessimistic=pessimistic, every_state=True)
        assert np.array_equal(full.values, np.clip(everywhere, 0.0, 1.0))
        # the policy kept on reached states attains the optimum from the start
        assert robust_evaluate(model, formula, result.policy, 0,
                               pessimistic=pessimistic) == result.probability
        policy = _random_policy(mdp, formula, "exact", rng)
        if mdp.all_enabled:
            value, _ = robust_every_state(model, formula, 0, pessimistic=pessimistic,
                                          policy=policy)
            for compiled in (True, False):
                assert robust_evaluate(model, formula, policy, 0, pessimistic=pessimistic,
                                       compiled=compiled) == np.clip(value, 0.0, 1.0)
        nontrivial.append(0 < expected < 1)

    check()
    assert np.mean(nontrivial) >= 0.3, np.mean(nontrivial)
