"""Tests of Q-learning on MDP × compiled monitor (stlverify.learn.qlearning.q_learning_automaton).

Every number is checked a second way: optima by expectimax over whole state histories whose
leaves are judged by ``satisfies`` (tests/solve/histories.py), a fixed policy's value by the sum
over its trajectories, the return under uniformly random actions by an expectimax that averages
over actions; the kernel is held to its plain-Python twin bit for bit.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import Tally
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest
from solve.histories import (  # tests/solve/histories.py, the brute-force reference
    open_formulas,
    optimum_over_histories,
    policy_value_over_trajectories,
    satisfied,
    small_mdps,
)

from stlverify.cli import main
from stlverify.errors import FragmentError, LearningError, ScheduleError
from stlverify.learn import Constant, Power
from stlverify.learn.kernels import build_automaton_tables, q_learning_kernel, q_learning_twin
from stlverify.learn.qlearning import greedy_automaton_policy, q_learning_automaton
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.problem import Problem
from stlverify.product import FlagMDP
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import evaluate_probability, solve_probability
from stlverify.stl.ast import Predicate, horizon
from stlverify.stl.parse import parse
from stlverify.strategies import bounded_formulas

PROPERTY = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TALLY = Tally()

#: Atoms that split the states of tests/solve/histories.py's small MDPs.
POOL = (
    Predicate.of({"x": 1}, ">", 1),
    Predicate.of({"x": 1}, ">=", 3),
    Predicate.of({"y": 1}, ">", 0.5),
)

#: Avoid the trap (y > 0.5) and reach the goal (x > 1) within two steps: outside the fragment.
AVOID_AND_REACH = "!F[0,2] y > 0.5 & F[0,2] x > 1"


def gap_model():
    """Start 0, goal 1, trap 2, side 3; goal and trap absorbing.

    From the start, "risky" (0) reaches the goal at once w.p. 0.6 and the trap w.p. 0.4; "safe"
    (1) goes to the side. From the side, 0 reaches the goal w.p. 0.9 (else stays), 1 falls in
    the trap. So Pmax of AVOID_AND_REACH from 0 is 0.9 (safe, then 0): the wrong choice at the
    start loses 0.3, at the side 0.9 — a gap no estimate within 0.15 of the true Q-values can
    miss (the expectimax below recomputes 0.9).
    """
    P = np.zeros((2, 4, 4))
    P[0, 0, [1, 2]] = 0.6, 0.4
    P[1, 0, 3] = 1.0
    P[0, 3, [1, 3]] = 0.9, 0.1
    P[1, 3, 2] = 1.0
    for a in range(2):
        P[a, 1, 1] = P[a, 2, 2] = 1.0
    return MDP.from_dense(P, {"x": [0.0, 2.0, 0.0, 0.0], "y": [0.0, 0.0, 1.0, 0.0]},
                          actions=["risky", "safe"], initial=0)


def uniforms_for(seed, episodes, steps):
    return np.random.default_rng(seed).random((episodes, steps, 3))


# ---------------------------------------------------------------------------------------------
# 1. the tables and the kernel


@PROPERTY
@given(mdp=small_mdps(), formula=bounded_formulas(POOL, max_depth=3, max_horizon=5),
       seed=st.integers(0, 2**16), gamma=st.sampled_from([1.0, 0.9]),
       epsilon=st.sampled_from([0.0, 0.3, 1.0]), keep_trivial=st.booleans())
def test_the_kernel_equals_its_twin_bit_for_bit_on_automaton_tables(
    mdp, formula, seed, gamma, epsilon, keep_trivial
):
    product = AutomatonProduct(mdp, formula)
    tables = build_automaton_tables(product)
    episodes, steps = 25, product.horizon + 1
    uniforms = uniforms_for(seed, episodes, steps)
    alphas = np.linspace(0.9, 0.05, episodes)
    epsilons = np.full(episodes, epsilon)
    q_kernel = np.zeros(product.n_states * product.n_actions)
    q_twin = q_kernel.copy()
    returns_kernel, returns_twin = np.empty(episodes), np.empty(episodes)
    start = product.initial_state()
    q_learning_kernel(q_kernel, tables, start, gamma, alphas, epsilons, uniforms, returns_kernel)
    q_learning_twin(q_twin, tables, start, gamma, alphas, epsilons, uniforms, returns_twin)
    assert np.array_equal(q_kernel, q_twin)
    assert np.array_equal(returns_kernel, returns_twin)
    assert set(np.unique(returns_kernel)) <= {0.0, 1.0}
    # non-trivial: some episodes satisfied Φ and some did not, so the updates carried values
    TALLY.steer("kernel and twin", 0 < returns_kernel.sum() < episodes, keep_trivial)


def test_the_reward_is_one_exactly_where_the_monitor_accepts_on_reading_the_state():
    # F[0,1] x > 1 on two states: reading x = 2 accepts from the open monitor states only
    chain = MDP.from_dense([[[0, 1], [0, 1]]], {"x": [0.0, 2.0]}, initial=0)
    product = AutomatonProduct(chain, "F[0,1] x > 1")
    tables = build_automaton_tables(product)
    monitor = product.monitor
    S, M = product.shape
    for s in range(S):
        for m in range(M):
            # by the formula: monitor state m still asks for x > 1 now (or at the next step)
            asks = monitor.residual(m) not in ("true", "false")
            expected = asks and chain.signal["x"][s] > 1
            assert tables.reward[s * M + m] == float(expected)
    assert tables.reward_on.tolist() == [1, 1]


# ---------------------------------------------------------------------------------------------
# 2. a stationary policy over (s, m) attains Pmax: no clock is needed


@PROPERTY
@given(mdp=small_mdps(),
       formula=open_formulas(bounded_formulas(POOL, max_depth=3, max_horizon=5)))
def test_the_optimum_read_at_first_occurrence_is_stationary_and_attains_pmax(mdp, formula):
    product = AutomatonProduct(mdp, formula)
    s0 = mdp.initial
    # every state's optimum: a monitor state first met at t by some MDP states may be met
    # later in others the start does not reach at t, where a reached-only table holds only
    # each state's first enabled action (the engine's default off its reached states)
    best = solve_probability(product, s0, every_state=True)
    # the solver's time-indexed table, read at the first time each monitor state occurs
    T = product.horizon
    S, M = product.shape
    stationary = np.zeros((S, M), np.int16)
    seen = np.zeros(M, bool)
    for t in range(T):
        fresh = product.layer(t)[~seen[product.layer(t)]]
        stationary[:, fresh] = best.policy.actions[t][:, fresh]
        seen[fresh] = True
    policy = Policy("automaton", stationary)
    leaf = satisfied(mdp, formula)
    pmax = optimum_over_histories(mdp, T, leaf, s0, max)
    assert policy_value_over_trajectories(mdp, product, policy, leaf, s0) == pytest.approx(
        pmax, abs=1e-9)
    assert evaluate_probability(product, policy, s0) == pytest.approx(pmax, abs=1e-9)


# ---------------------------------------------------------------------------------------------
# 3. what is learned


def test_with_uniformly_random_actions_the_mean_return_is_the_random_policys_probability():
    # ε = 1: every action uniformly random whatever Q holds, so the returns are i.i.d. 0/1
    # with mean the satisfaction probability of the uniform random policy — an expectimax that
    # averages over actions instead of maximising
    world = GridWorld(3, 3)
    spec = "F[0,3] (x > 1 U[0,1] y > 1)"
    formula = parse(spec)
    start = world.cell_of(0.5, 0.5)
    product = AutomatonProduct(world, formula)
    result = q_learning_automaton(product, 20_000, epsilon=1.0, seed=5, initial=start)
    uniform = optimum_over_histories(world, formula.horizon, satisfied(world, formula), start,
                                     lambda values: float(np.mean(list(values))))
    assert 0.05 < uniform < 0.95  # a non-trivial probability
    successes = int(result.returns.sum())
    assert set(np.unique(result.returns)) <= {0.0, 1.0}
    interval = binomtest(successes, len(result.returns)).proportion_ci(0.999)
    assert interval.low <= uniform <= interval.high


@pytest.mark.parametrize("seed", range(5))
def test_the_learned_policy_attains_pmax_where_suboptimal_choices_lose_much(seed):
    mdp = gap_model()
    product = AutomatonProduct(mdp, AVOID_AND_REACH)
    formula = parse(AVOID_AND_REACH)
    pmax = optimum_over_histories(mdp, horizon(formula), satisfied(mdp, formula), 0, max)
    assert pmax == pytest.approx(0.9, abs=1e-12)
    assert solve_probability(product, 0).probability == pytest.approx(pmax, abs=1e-12)
    # α_k = 1/k^0.6 (Robbins–Monro): each visited (s, m, a) is averaged ever more tightly; both
    # decision points are visited in most episodes, and ε = 0.2 tries every action
    result = q_learning_automaton(product, 3000, learning_rate=Power(0.6), epsilon=0.2,
                                  seed=seed, initial=0)
    # the gap is 0.3: a learned policy is either optimal, exactly, or at least 0.3 below
    assert evaluate_probability(product, result.policy, 0) == pytest.approx(pmax, abs=1e-12)
    assert policy_value_over_trajectories(
        mdp, product, result.policy, satisfied(mdp, formula), 0) == pytest.approx(pmax, abs=1e-12)


@pytest.mark.parametrize("spec, start", [("G[0,10] (x > 1 -> F[0,3] y > 2)", (5.5, 0.5)),
                                         ("F[0,5] (x>1 U[0,2] y>2)", (0.5, 0.5))])
def test_on_the_paper_grid_the_learned_policy_nears_pmax(spec, start):
    world = GridWorld(6, 6)
    s0 = world.cell_of(*start)
    product = AutomatonProduct(world, spec)
    result = q_learning_automaton(product, 5000, seed=2, initial=s0, evaluate_every=2500)
    pmax = solve_probability(product, s0).probability
    learned = evaluate_probability(product, result.policy, s0)
    # the optimum over all policies bounds the learned one; within 0.01 of it after 5000
    # episodes (a measured margin: 0.0031 and 0.00002 with this seed)
    assert learned <= pmax + 1e-12
    assert learned >= pmax - 0.01
    assert [episode for episode, _ in result.evaluations] == [2500, 5000]
    assert result.evaluations[-1][1] == learned


@PROPERTY
@given(mdp=small_mdps(),
       formula=open_formulas(bounded_formulas(POOL, max_depth=3, max_horizon=5)),
       seed=st.integers(0, 2**16), keep_trivial=st.booleans())
def test_a_learned_policy_lies_between_pmin_and_pmax_and_its_value_is_its_trajectories(
    mdp, formula, seed, keep_trivial
):
    product = AutomatonProduct(mdp, formula)
    s0 = mdp.initial
    result = q_learning_automaton(product, 200, seed=seed)
    leaf = satisfied(mdp, formula)
    T = horizon(formula)
    value = evaluate_probability(product, result.policy, s0)
    assert value == pytest.approx(
        policy_value_over_trajectories(mdp, product, result.policy, leaf, s0), abs=1e-9)
    pmin = optimum_over_histories(mdp, T, leaf, s0, min)
    pmax = optimum_over_histories(mdp, T, leaf, s0, max)
    assert pmin - 1e-9 <= value <= pmax + 1e-9
    # the range says something only where the policy matters: steered to Pmin < Pmax
    TALLY.steer("learned value", pmax - pmin > 1e-9, keep_trivial)


def test_the_same_seed_gives_the_same_q_table_whatever_the_chunking_and_the_twin():
    world = GridWorld(3, 3)
    product = AutomatonProduct(world, "F[0,3] (x > 1 U[0,1] y > 1)")
    once = q_learning_automaton(product, 300, seed=11, initial=0)
    evaluated = q_learning_automaton(product, 300, seed=11, initial=0, evaluate_every=7)
    twin = q_learning_automaton(product, 300, seed=11, initial=0, compiled=False)
    other = q_learning_automaton(product, 300, seed=12, initial=0)
    assert np.array_equal(once.q, evaluated.q) and np.array_equal(once.q, twin.q)
    assert np.array_equal(once.returns, twin.returns)
    assert not np.array_equal(once.q, other.q)
    assert once.updates == 300 * (product.horizon + 1)
    assert once.q.shape == (product.n_states, product.n_actions)
    assert once.reward == "accept" and np.isnan(once.beta) and once.gamma == 1.0


def test_the_greedy_policy_is_the_argmax_per_product_state():
    world = GridWorld(3, 3)
    product = AutomatonProduct(world, "F[0,3] (x > 1 U[0,1] y > 1)")
    q = np.random.default_rng(0).random((product.n_states, product.n_actions))
    policy = greedy_automaton_policy(product, q)
    S, M = product.shape
    for s, m in [(0, 0), (S - 1, M - 1), (4, 1)]:
        assert policy.action(0, s, memory=m) == int(np.argmax(q[s * M + m]))
    assert policy.stationary and policy.memory == "automaton"


@pytest.mark.parametrize("kwargs, error, message", [
    ({"episodes": 0}, LearningError, "episodes"),
    ({"gamma": 0.0}, LearningError, r"gamma: expected a number in \(0.0, 1.0\]"),
    ({"gamma": 1.5}, LearningError, "gamma"),
    ({"evaluate_every": 0}, LearningError, "evaluate_every"),
    ({"learning_rate": 0.0}, ScheduleError, r"learning_rate: expected values in \(0, 1\]"),
    ({"epsilon": 2.0}, ScheduleError, "epsilon"),
])
def test_bad_arguments_are_refused(kwargs, error, message):
    product = AutomatonProduct(GridWorld(3, 3), "F[0,2] x > 1")
    arguments = {"episodes": 10, **kwargs}
    with pytest.raises(error, match=message):
        q_learning_automaton(product, **arguments)


def test_a_product_of_the_paper_is_refused_by_the_automaton_learner():
    with pytest.raises(LearningError, match="expected an AutomatonProduct.*got FlagMDP"):
        q_learning_automaton(FlagMDP(GridWorld(3, 3), "F[0,2] G[0,0] x > 1"), 10)


# ---------------------------------------------------------------------------------------------
# 4. through Problem and the command line


def test_problem_learns_a_general_formula_on_the_automaton_by_default():
    mdp = gap_model()
    problem = Problem(mdp, AVOID_AND_REACH, 0)
    assert not problem.in_fragment
    ours = problem.q_learning(500, seed=3, evaluate_every=250)
    theirs = q_learning_automaton(AutomatonProduct(mdp, AVOID_AND_REACH), 500, seed=3,
                                  initial=0, evaluate_every=250)
    assert np.array_equal(ours.q, theirs.q) and ours.evaluations == theirs.evaluations
    assert problem.probability(ours.policy) == evaluate_probability(
        problem.automaton_product, ours.policy, 0)
    explicit = problem.q_learning(500, seed=3, on="automaton")
    assert np.array_equal(explicit.q, ours.q)


def test_problem_refuses_the_papers_products_outside_the_fragment_naming_the_automaton():
    problem = Problem(gap_model(), AVOID_AND_REACH, 0)
    for on in ("fmdp", "tau"):
        with pytest.raises(LearningError, match=r"on='automaton'"):
            problem.q_learning(10, 50.0, on=on)
    with pytest.raises(LearningError, match=r"takes no β; expected None, got 50.0"):
        problem.q_learning(10, 50.0, on="automaton")
    with pytest.raises(LearningError, match="reward"):
        problem.q_learning(10, on="automaton", reward="count")
    with pytest.raises(LearningError, match="on: expected one of"):
        problem.q_learning(10, on="history")


def test_a_fragment_formula_learns_on_either_and_needs_beta_on_the_fmdp():
    world = GridWorld(6, 6)
    problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    with pytest.raises(LearningError, match="beta: expected a positive number"):
        problem.q_learning(10)
    learned = problem.q_learning(20_000, seed=1, on="automaton")
    value = problem.probability(learned.policy)
    assert learned.policy.memory == "automaton"
    # bounded by the exact counter monitor's Pmax (another monitor, another solver), and
    # near it: 0.977 against 0.99989 measured (the goal is six steps away, the reward sparse)
    pmax = problem.max_probability().probability
    assert pmax - 0.05 <= value <= pmax + 1e-12


def learn(argv, capsys):
    status = main(["learn", *argv, "--json"])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    return json.loads(captured.out)


def test_the_cli_learns_a_general_formula_and_judges_it_exactly(capsys):
    spec = "F[0,5] (x>1 U[0,2] y>2)"
    argv = ["--spec", spec, "--grid", "6x6", "--init", "0.5,0.5", "--episodes", "2000",
            "--seed", "4", "--rollouts", "300"]
    default = learn(argv, capsys)
    explicit = learn([*argv, "--on", "automaton"], capsys)
    assert default == {**explicit, "train_seconds": default["train_seconds"]}
    world = GridWorld(6, 6)
    s0 = world.cell_of(0.5, 0.5)
    product = AutomatonProduct(world, spec)
    learned = q_learning_automaton(product, 2000, seed=4, initial=s0)
    assert default["on"] == "automaton"
    assert default["pr_exact"] == evaluate_probability(product, learned.policy, s0)
    assert default["pmax"] == solve_probability(product, s0).probability
    assert default["updates"] == learned.updates
    assert default["product_states"] == product.n_states
    low, high = default["rollout_interval"]
    assert default["rollouts"] == 300 and low <= default["pr_rollout"] <= high


def test_the_cli_refuses_the_papers_products_and_beta_outside_the_fragment(capsys):
    base = ["learn", "--spec", "!F[0,3] x>4", "--grid", "6x6", "--init", "1", "--episodes",
            "5", "--seed", "0"]
    for extra, pattern in (
        (["--on", "fmdp", "--beta", "1"], r"--on automaton"),
        (["--on", "tau", "--beta", "1"], r"--on automaton"),
        (["--beta", "1"], r"--beta: .*no --beta"),
        (["--reward", "count"], r"--reward"),
    ):
        status = main([*base, *extra])
        err = capsys.readouterr().err
        assert status == 2, err
        assert err.count("\n") == 1 and "Traceback" not in err
        assert re.search(pattern, err), err


def test_fragmenterror_is_what_the_papers_products_raise_outside_the_fragment():
    # the Problem's refusal is a LearningError; the constructions themselves still refuse
    with pytest.raises(FragmentError):
        FlagMDP(gap_model(), AVOID_AND_REACH)


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial(request):
    TALLY.assert_ran(request, {
        "kernel and twin": test_the_kernel_equals_its_twin_bit_for_bit_on_automaton_tables,
        "learned value":
            test_a_learned_policy_lies_between_pmin_and_pmax_and_its_value_is_its_trajectories,
    }, share=0.3)
