"""stlverify.Problem: every answer equals the free function's, and each product is built once.

Each method's result is compared, field by field and with ``==``, with the free function that
builds its own products; the products a Problem builds are counted by wrapping their
constructors; and the minimum (backward induction and the linear program, two solvers) is held
to a brute-force optimum over history-dependent policies that reads STL's semantics only.
"""

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import is_strict, mixing_instances
from hypothesis import HealthCheck, given, settings

import stlverify
import stlverify.problem
import stlverify.solve.lp
from stlverify import Problem
from stlverify.errors import (
    FragmentError,
    LearningError,
    ModelError,
    ParseError,
    StlVerifyError,
)
from stlverify.experiments.case_studies import CASE_STUDIES
from stlverify.learn import q_learning
from stlverify.learn.rollout import rollout
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import FlagMDP, Product, TauMDP, as_decomposition
from stlverify.solve import (
    max_expected_reward,
    max_satisfaction,
    min_satisfaction,
    satisfaction_probability,
)
from stlverify.solve.lp import max_expected_reward_lp, max_satisfaction_lp
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.theorem import check_bound

CASE_1 = CASE_STUDIES[0].spec
CASE_2 = CASE_STUDIES[1].spec  # h = 2
MISALIGNED = "G[0,6] (F[0,2] (x>1 & x<2) | F[1,3] (y>2 & y<3))"
FAST = settings(deadline=None, max_examples=25, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow])


def assert_same(ours, theirs):
    """Two result dataclasses equal in every field but the wall-clock time."""
    assert type(ours) is type(theirs)
    for field in dataclasses.fields(ours):
        if "seconds" in field.name:
            continue
        a, b = getattr(ours, field.name), getattr(theirs, field.name)
        if isinstance(a, Policy):
            assert a.memory == b.memory and np.array_equal(a.actions, b.actions), field.name
        elif isinstance(a, np.ndarray):
            assert a.shape == b.shape and a.dtype == b.dtype, field.name
            kind_nan = a.dtype.kind == "f"
            assert np.array_equal(a, b, equal_nan=kind_nan), field.name
        else:
            assert a == b, field.name


def grid_problem(spec):
    world = GridWorld(6, 6)
    start = world.cell_of(1.5, 1.5)
    return world, start, Problem(world, spec, start)


def random_flag_policy(product, seed):
    rng = np.random.default_rng(seed)
    table = rng.integers(0, product.n_actions, (product.decomposition.T, *product.shape))
    return Policy("flags", table)


# ---------------------------------------------------------------------------------------------
# Each answer equals the free function's


@pytest.mark.parametrize("spec", [CASE_1, CASE_2, MISALIGNED])
def test_exact_answers_equal_the_free_functions_on_the_grid(spec):
    world, start, problem = grid_problem(spec)
    assert_same(problem.max_probability(), max_satisfaction(world, spec, start))
    assert_same(problem.min_probability(), min_satisfaction(world, spec, start))
    assert_same(problem.max_probability(every_state=True),
                max_satisfaction(world, spec, start, every_state=True))
    assert_same(problem.min_probability(every_state=True),
                min_satisfaction(world, spec, start, every_state=True))
    for action_sets in (False, True):
        assert_same(problem.max_expected_reward(50.0, action_sets=action_sets),
                    max_expected_reward(world, spec, 50.0, start, action_sets=action_sets))
    assert problem.check_bound(50.0) == check_bound(world, spec, 50.0, start)
    best = problem.max_probability().policy
    surrogate = problem.max_expected_reward(50.0).policy
    for policy in (best, surrogate, random_flag_policy(problem.flag_mdp, 0)):
        assert problem.probability(policy) == satisfaction_probability(world, spec, policy, start)
    # the policies have a real choice: the minimum lies strictly below the maximum
    assert problem.min_probability().probability < problem.max_probability().probability


@pytest.mark.parametrize("spec", [CASE_1, MISALIGNED])
def test_linear_programs_equal_the_free_functions(spec):
    world, start, problem = grid_problem(spec)
    assert_same(problem.max_probability(method="lp"),
                max_satisfaction(world, spec, start, method="lp"))
    assert_same(problem.min_probability(method="lp"),
                max_satisfaction_lp(world, spec, start, maximise=False))
    assert_same(problem.max_expected_reward(50.0, method="lp"),
                max_expected_reward_lp(world, spec, 50.0, start))


@pytest.mark.parametrize("spec", [CASE_1, CASE_2, MISALIGNED])
def test_learning_and_rollouts_equal_the_free_functions(spec):
    world, start, problem = grid_problem(spec)
    for on, product in (("fmdp", FlagMDP(world, spec)), ("tau", TauMDP(world, spec))):
        ours = problem.q_learning(300, 50.0, seed=3, on=on, evaluate_every=150)
        theirs = q_learning(product, 300, 50.0, seed=3, initial=start, evaluate_every=150)
        assert_same(ours, theirs)
        assert problem.probability(ours.policy) == satisfaction_probability(
            world, spec, theirs.policy, start
        )
        assert ours.evaluations[-1][1] == problem.probability(ours.policy)
        assert_same(problem.rollout(ours.policy, 200, seed=5),
                    rollout(world, spec, theirs.policy, 200, seed=5, initial=start))
    # the other parameters go through as well
    ours = problem.q_learning(200, 2.0, 0.9, 0.5, 0.3, seed=4, reward="count")
    theirs = q_learning(FlagMDP(world, spec), 200, 2.0, 0.9, 0.5, 0.3, seed=4, initial=start,
                        reward="count")
    assert_same(ours, theirs)
    best = problem.max_probability().policy
    assert_same(problem.rollout(best, 100, seed=np.random.default_rng(1), interval="exact",
                                confidence=0.9),
                rollout(world, spec, best, 100, np.random.default_rng(1), start, 0.9, "exact"))


def test_theorem_with_learned_policies_equals_the_free_function():
    world, start, problem = grid_problem(MISALIGNED)
    for on in ("fmdp", "tau"):
        learned = problem.q_learning(200, 50.0, seed=7, on=on).policy
        ours = problem.check_bound(50.0, learned)
        assert ours == check_bound(world, MISALIGNED, 50.0, start, learned)
        assert ours.pr_learned == satisfaction_probability(world, MISALIGNED, learned, start)
    exact = problem.max_probability().policy
    assert problem.check_bound(10.0, exact) == check_bound(world, MISALIGNED, 10.0, start, exact)


def test_random_instances_give_the_free_functions_answers():
    nontrivial = []

    @FAST
    @given(mixing_instances(n_states=(2, 4), n_actions=(2, 3), variables=("x", "y"),
                            max_bound=2))
    def check(instance):
        mdp, formula, beta = instance
        problem = Problem(mdp, formula)
        assert_same(problem.max_probability(), max_satisfaction(mdp, formula))
        assert_same(problem.min_probability(), min_satisfaction(mdp, formula))
        assert_same(problem.max_probability(method="lp"),
                    max_satisfaction(mdp, formula, method="lp"))
        assert_same(problem.min_probability(method="lp"),
                    max_satisfaction_lp(mdp, formula, maximise=False))
        assert_same(problem.max_expected_reward(beta, action_sets=True),
                    max_expected_reward(mdp, formula, beta, action_sets=True))
        assert problem.check_bound(beta) == check_bound(mdp, formula, beta)
        policy = random_flag_policy(problem.flag_mdp, 1)
        assert problem.probability(policy) == satisfaction_probability(mdp, formula, policy)
        nontrivial.append(is_strict(problem.max_probability().probability))

    check()
    # the shared steered draws (mixing rows, thresholds between the values): the project's
    # bar is a non-trivial share of at least 30 %
    assert sum(nontrivial) >= 0.3 * len(nontrivial), f"{sum(nontrivial)} of {len(nontrivial)}"


# ---------------------------------------------------------------------------------------------
# Each product built at most once


@pytest.fixture
def constructions(monkeypatch):
    """How many times each product was built while the test runs."""
    counts = {"FlagMonitor": 0, "ExactMonitor": 0, "JointMonitor": 0, "TauMDP": 0, "unroll": 0}
    product_init, tau_init = Product.__init__, TauMDP.__init__
    unroll = stlverify.problem.unroll

    def counting_product(self, mdp, monitor, *args, **kwargs):
        counts[type(monitor).__name__] += 1
        product_init(self, mdp, monitor, *args, **kwargs)

    def counting_tau(self, *args, **kwargs):
        counts["TauMDP"] += 1
        tau_init(self, *args, **kwargs)

    def counting_unroll(*args, **kwargs):
        counts["unroll"] += 1
        return unroll(*args, **kwargs)

    monkeypatch.setattr(Product, "__init__", counting_product)
    monkeypatch.setattr(TauMDP, "__init__", counting_tau)
    monkeypatch.setattr(stlverify.problem, "unroll", counting_unroll)
    monkeypatch.setattr(stlverify.solve.lp, "unroll", counting_unroll)
    return counts


def ask_everything(problem):
    best = problem.max_probability()
    problem.max_probability(method="lp")
    problem.min_probability()
    problem.min_probability(method="lp")
    problem.max_probability(every_state=True)
    surrogate = problem.max_expected_reward(50.0, action_sets=True)
    problem.max_expected_reward(50.0, method="lp")
    flags = problem.q_learning(100, 50.0, seed=0, evaluate_every=50)
    tau = problem.q_learning(100, 50.0, seed=0, on="tau", evaluate_every=50)
    for policy in (best.policy, surrogate.policy, flags.policy, tau.policy):
        problem.probability(policy)
        problem.rollout(policy, 50, seed=0)
        problem.check_bound(50.0, policy)
    problem.check_bound(1.0)


@pytest.mark.parametrize(
    ("spec", "joint"), [(MISALIGNED, 1), (CASE_1, 0)]  # aligned: the F-MDP judges itself
)
def test_each_product_is_built_at_most_once(constructions, spec, joint):
    world = GridWorld(4, 4)
    problem = Problem(world, spec, 0)
    assert problem.built == ()
    ask_everything(problem)
    expected = {"FlagMonitor": 1, "ExactMonitor": 1, "JointMonitor": joint, "TauMDP": 1,
                "unroll": 1}
    assert constructions == expected
    assert problem.built == ("exact_product", "flag_mdp", "judged", "tau_mdp", "unrolled")
    ask_everything(problem)  # asked again: nothing new is built
    assert constructions == expected


def test_the_free_functions_build_more(constructions):
    # the counting sees constructions: the same questions through the free functions build
    # the products again and again
    world = GridWorld(4, 4)
    best = max_satisfaction(world, MISALIGNED, 0)
    min_satisfaction(world, MISALIGNED, 0)
    satisfaction_probability(world, MISALIGNED, best.policy, 0)
    check_bound(world, MISALIGNED, 50.0, 0)
    assert constructions["ExactMonitor"] == 4 and constructions["FlagMonitor"] == 1


def test_products_are_built_only_when_asked_for(constructions):
    problem = Problem(GridWorld(4, 4), MISALIGNED, 0)
    problem.max_probability()
    assert problem.built == ("exact_product",)
    problem.max_expected_reward(10.0)
    assert problem.built == ("exact_product", "flag_mdp")
    assert constructions == {"FlagMonitor": 1, "ExactMonitor": 1, "JointMonitor": 0,
                             "TauMDP": 0, "unroll": 0}


# ---------------------------------------------------------------------------------------------
# The minimum, by two solvers, against brute force over history-dependent policies


def brute_force(P, valuations, formula, s0, T, best):
    """``best_π Pr^π[Φ]`` over deterministic history-dependent π, each trajectory judged by STL."""
    A, S, _ = P.shape

    def verdict(history):
        signal = {name: np.asarray(values, float)[list(history)]
                  for name, values in valuations.items()}
        return float(satisfies(formula, signal))

    def value(history):
        if len(history) == T + 1:
            return verdict(history)
        last = history[-1]
        return best(
            sum(P[a, last, s] * value((*history, s)) for s in range(S) if P[a, last, s] > 0)
            for a in range(A)
        )

    return value((s0,))


# (formula, its horizon T = b + max d, worked out by hand)
TINY_FORMULAS = [
    ("F[0,2] G[0,1] x > 0", 3),
    ("G[0,2] (F[0,1] x > 0 | G[0,1] y > 0)", 3),
    ("F[1,2] (F[1,2] x > 0 & G[0,1] y < 1)", 4),  # misaligned
    ("G[1,2] G[0,0] x > 0", 2),
]


@pytest.mark.parametrize(("text", "T"), TINY_FORMULAS)
def test_min_and_max_by_both_solvers_equal_brute_force(text, T):
    formula = parse(text)
    inside = 0
    for seed in range(6):
        rng = np.random.default_rng(seed)
        # every other model has every move possible: then the minimum is rarely 0 or 1
        weights = rng.integers(seed % 2, 3, (2, 3, 3)).astype(float)
        weights[weights.sum(axis=2) == 0, 0] = 1.0
        P = weights / weights.sum(axis=2, keepdims=True)
        valuations = {"x": rng.permutation([-1, 0, 1]).tolist(),  # x > 0 in one state
                      "y": rng.permutation([0, 1, 1]).tolist()}
        mdp = MDP.from_dense(P, {k: np.asarray(v, float) for k, v in valuations.items()})
        for s0 in range(3):
            problem = Problem(mdp, formula, s0)
            assert problem.horizon == T
            low = brute_force(P, valuations, formula, s0, T, min)
            high = brute_force(P, valuations, formula, s0, T, max)
            assert problem.min_probability().probability == pytest.approx(low, abs=1e-12)
            assert problem.min_probability(method="lp").probability == pytest.approx(
                low, abs=1e-7
            )
            assert problem.max_probability().probability == pytest.approx(high, abs=1e-12)
            assert problem.max_probability(method="lp").probability == pytest.approx(
                high, abs=1e-7
            )
            inside += 0.0 < low < 1.0
    # the minimum is a real number in a fair share of the draws, not just 0 or 1
    assert inside >= 3, inside


def test_lp_minimum_equals_backward_minimum_on_random_instances():
    strict = []

    @FAST
    @given(mixing_instances(n_states=(2, 4), n_actions=(2, 3), variables=("x", "y"),
                            max_bound=2))
    def check(instance):
        mdp, formula, _ = instance
        problem = Problem(mdp, formula)
        low = problem.min_probability().probability
        assert problem.min_probability(method="lp").probability == pytest.approx(low, abs=1e-7)
        strict.append(0.0 < low < 1.0)

    check()
    assert sum(strict) >= 2, f"{sum(strict)} of {len(strict)}"


# ---------------------------------------------------------------------------------------------
# Input checking: the free functions' errors


def test_bad_inputs_raise_what_the_free_functions_raise():
    world = GridWorld(4, 4)
    with pytest.raises(ModelError, match="model: expected a stlverify MDP, got dict"):
        Problem({}, CASE_1, 0)
    with pytest.raises(ParseError):
        Problem(world, "F[0,2", 0)
    outside = Problem(world, "x > 1", 0)  # any bounded formula is solved exactly ...
    assert not outside.in_fragment
    assert outside.max_probability().probability == 0.0  # x = 0.5 in state 0
    with pytest.raises(FragmentError):  # ... but the paper's constructions need the fragment
        outside.flag_mdp
    with pytest.raises(FragmentError):
        outside.check_bound(5.0)
    for bad in (16, -1, 1.5):
        with pytest.raises(ModelError) as free:
            max_satisfaction(world, CASE_1, bad)
        with pytest.raises(ModelError, match=re.escape(str(free.value))):
            Problem(world, CASE_1, bad)
    with pytest.raises(ModelError, match="no initial state"):
        Problem(world, CASE_1)
    with pytest.raises(ModelError) as free:
        max_satisfaction(world, "F[0,2] G[0,0] z > 1", 0)
    with pytest.raises(ModelError, match=re.escape(str(free.value))):
        Problem(world, "F[0,2] G[0,0] z > 1", 0)
    with pytest.raises(StlVerifyError, match="memory_budget: expected a positive number"):
        Problem(world, CASE_1, 0, memory_budget=0)


def test_bad_arguments_of_the_methods_are_refused_before_building(constructions):
    problem = Problem(GridWorld(4, 4), CASE_1, 0)
    with pytest.raises(StlVerifyError, match="method: expected 'backward' or 'lp', got 'dp'"):
        problem.max_probability(method="dp")
    with pytest.raises(StlVerifyError, match="every_state=True needs method='backward'"):
        problem.min_probability(method="lp", every_state=True)
    for beta in (0, -1.0, math.inf, True):
        with pytest.raises(StlVerifyError, match="beta: expected a positive finite number"):
            problem.max_expected_reward(beta)
        with pytest.raises(StlVerifyError, match="beta: expected a positive finite number"):
            problem.check_bound(beta)
    with pytest.raises(StlVerifyError, match="policy: expected a stlverify.policy.Policy"):
        problem.probability(np.zeros((16, 2)))
    with pytest.raises(LearningError, match="on: expected one of"):
        problem.q_learning(10, 1.0, on="history")
    assert problem.built == ()
    assert sum(constructions.values()) == 0


def test_memory_budget_applies_to_each_product_as_in_the_free_functions():
    world = GridWorld(6, 6)
    # the two case studies need different peaks over their reachable product states: a
    # budget between them admits the smaller and refuses the larger, in both APIs alike
    peaks = {spec: max_satisfaction(world, spec, 7).memory_bytes for spec in (CASE_1, CASE_2)}
    small, large = sorted(peaks, key=peaks.get)
    assert peaks[small] < peaks[large]
    budget = (peaks[small] + peaks[large]) // 2
    problem = Problem(world, small, 7, memory_budget=budget)
    assert_same(problem.max_probability(), max_satisfaction(world, small, 7,
                                                            memory_budget=budget))
    with pytest.raises(stlverify.SizeError) as free:
        max_satisfaction(world, large, 7, memory_budget=budget)
    with pytest.raises(stlverify.SizeError, match=re.escape(str(free.value))):
        Problem(world, large, 7, memory_budget=budget).max_probability()


def test_repr_names_the_problem_and_what_is_built():
    problem = Problem(GridWorld(6, 6), CASE_1, 7)
    assert repr(problem) == (
        "Problem(F[0,6] G[0,1] (x > 4 & y > 4) on GridWorld(6 x 6), initial=7, horizon=7, "
        "built=nothing)"
    )
    problem.max_expected_reward(1.0)
    assert repr(problem).endswith("built=flag_mdp)")
    chain = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, initial=0)
    assert "on MDP(2 states, 1 actions)" in repr(Problem(chain, "F[0,1] G[0,0] x > 0"))


def test_formula_may_be_text_a_formula_or_a_decomposition():
    world = GridWorld(6, 6)
    expected = max_satisfaction(world, CASE_1, 7)
    for formula in (CASE_1, parse(CASE_1), as_decomposition(CASE_1)):
        problem = Problem(world, formula, 7)
        assert problem.formula == parse(CASE_1) and problem.horizon == 7  # 6 + 1 by hand
        assert_same(problem.max_probability(), expected)


def test_problem_is_exported_at_the_top_level():
    assert "Problem" in stlverify.__all__
    assert stlverify.Problem is stlverify.problem.Problem


def test_brute_force_reference_is_not_trivial():
    # the reference itself separates max from min on a hand-checked case: from x = 0, action 0
    # tosses a fair coin, action 1 stays; F[0,1] G[0,0] x > 0 holds with 1/2 at best, 0 at worst
    P = np.array([[[0.5, 0.5], [0.5, 0.5]], [[1.0, 0.0], [0.0, 1.0]]])
    formula = parse("F[0,1] G[0,0] x > 0")
    assert brute_force(P, {"x": [0, 1]}, formula, 0, 1, max) == 0.5
    assert brute_force(P, {"x": [0, 1]}, formula, 0, 1, min) == 0.0
