"""Tests of stlverify.learn.qlearning and its kernel.

Hand-worked numbers come from eq. (5) worked through on paper (in the comments); frequencies are
compared with the transition matrices and the uniform distribution; learned policies are judged
by the exact solvers of stlverify.solve (tested in tests/solve) on planted problems, whose
optimum is known by construction and by expectimax over histories (tests/conftest.py), so the
learner must reach it; the kernel is held to its plain-Python twin bit for bit.
"""

import itertools
import math

import numpy as np
import pytest
from conftest import Tally, brute_force_optimum, masked_models
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.errors import ModelError
from stlverify.learn import (
    Constant,
    Exponential,
    LearningError,
    Linear,
    QLearningResult,
    ScheduleError,
    q_learning,
)
from stlverify.learn import qlearning as qlearning_module
from stlverify.learn.kernels import build_tables, q_learning_kernel, q_learning_twin
from stlverify.learn.schedules import learning_rates
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.product import FlagMDP, TauMDP, exact_product
from stlverify.solve.backward import max_satisfaction, satisfaction_probability
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.strategies import fragment_formulas

PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

CASE_2 = "G[0,12] (F[0,5] (x>1 & x<2 & y>3 & y<4) & F[0,5] (x>2 & x<3 & y>2 & y<3))"
CASE_2_STEPS = 12 + 5 + 1  # T = b + h = 17: steps t = 0 … 17


@pytest.fixture(scope="module")
def world():
    return GridWorld(6, 6)


@pytest.fixture(scope="module")
def start(world):
    return world.cell_of(1.5, 1.5)


@pytest.fixture(scope="module")
def case_2_flags(world):
    return FlagMDP(world, CASE_2)


@pytest.fixture(scope="module")
def case_2_tau(world):
    return TauMDP(world, CASE_2)


def learn(product, episodes, **options):
    options.setdefault("beta", 50)
    options.setdefault("progress", False)
    return q_learning(product, episodes, **options)


def same_run(first: QLearningResult, second: QLearningResult) -> bool:
    return np.array_equal(first.q, second.q) and np.array_equal(first.returns, second.returns)


# ---------------------------------------------------------------------------------------------
# Random small models


@st.composite
def small_models(draw):
    """1-4 states, 1-3 actions, a random stochastic array with zeros, small integer x, y."""
    S = draw(st.integers(1, 4))
    A = draw(st.integers(1, 3))
    weights = np.array(
        draw(st.lists(st.integers(0, 3), min_size=A * S * S, max_size=A * S * S)), float
    ).reshape(A, S, S)
    for a in range(A):
        for s in range(S):
            if weights[a, s].sum() == 0:
                weights[a, s, draw(st.integers(0, S - 1))] = 1.0
    valuations = {
        name: np.array(draw(st.lists(st.integers(-4, 4), min_size=S, max_size=S)), float)
        for name in ("x", "y")
    }
    s0 = draw(st.integers(0, S - 1))
    return MDP.from_dense(weights / weights.sum(axis=2, keepdims=True), valuations), s0


# The share of property draws where learning told actions apart, asserted at the end.
TALLY = Tally()


@st.composite
def learning_problems(draw, max_episodes):
    mdp, s0 = draw(small_models())
    formula = draw(fragment_formulas(("x", "y"), max_subformulas=2, max_bound=2))
    product = (TauMDP if draw(st.booleans()) else FlagMDP)(mdp, formula)
    options = {
        "beta": draw(st.floats(0.1, 5.0)),
        "gamma": draw(st.floats(0.1, 1.0)),
        "learning_rate": draw(st.one_of(st.floats(0.01, 1.0), st.builds(Exponential,
                                                                      st.floats(0.5, 0.99)))),
        "epsilon": draw(st.one_of(st.floats(0.0, 1.0), st.just(Linear(1.0, 0.0)))),
        "seed": draw(st.integers(0, 2**32)),
        "reward": draw(st.sampled_from(["paper", "count"])),
        "initial": s0,
    }
    return mdp, formula, product, draw(st.integers(1, max_episodes)), options


# ---------------------------------------------------------------------------------------------
# The kernel and its twin


@PROPERTY
@given(learning_problems(max_episodes=25), st.booleans())
def test_kernel_and_twin_learn_the_same_q_table_bit_for_bit(problem, keep_trivial):
    _, _, product, episodes, options = problem
    kernel = learn(product, episodes, **options)
    twin = learn(product, episodes, compiled=False, **options)
    assert same_run(kernel, twin)
    assert np.array_equal(kernel.policy.actions, twin.policy.actions)
    # trivial: nothing told the actions apart (at most one distinct nonzero Q-value); about
    # half the trivial draws are replaced (hypothesis starts from the smallest models)
    TALLY.steer("kernel and twin", len(np.unique(kernel.q[kernel.q != 0])) > 1, keep_trivial)


@pytest.mark.parametrize("learning_rate", [Exponential(0.95), Constant(0.3)])
def test_kernel_and_twin_agree_on_case_study_2(case_2_flags, start, learning_rate):
    options = {"initial": start, "learning_rate": learning_rate, "seed": 11}
    kernel = learn(case_2_flags, 300, **options)
    twin = learn(case_2_flags, 300, compiled=False, **options)
    assert same_run(kernel, twin)
    assert np.count_nonzero(kernel.q) > 50  # something was learned, so the check has teeth


def test_kernel_and_twin_agree_on_the_tau_mdp_of_case_study_2(case_2_tau, start):
    options = {"initial": start, "learning_rate": 0.5, "epsilon": 0.3, "seed": 5}
    assert same_run(learn(case_2_tau, 40, **options),
                    learn(case_2_tau, 40, compiled=False, **options))


def run_both(tables, initial, gamma, alphas, epsilons, uniforms):
    results = []
    for run in (q_learning_kernel, q_learning_twin):
        q, returns = np.zeros(tables.n_states * tables.n_actions), np.zeros(len(alphas))
        run(q, tables, initial, gamma, alphas, epsilons, uniforms, returns)
        results.append((q, returns))
    return results


@PROPERTY
@given(learning_problems(max_episodes=6), st.data())
def test_kernel_and_twin_agree_on_uniforms_at_the_edges(problem, data):
    # uniforms equal to 0, to ε, to the cumulative probabilities themselves, and just below 1:
    # where a comparison written < instead of <= (or a missing clamp) would show
    _, _, product, episodes, options = problem
    tables = build_tables(product, options["reward"], options["beta"])
    edges = {0.0, 0.5, 1.0, float(np.nextafter(1.0, 0.0))}
    edges |= {float(c) for c in tables.cumulative if c < 1}
    epsilons = np.array(data.draw(st.lists(st.sampled_from([0.0, 0.5, 1.0]), min_size=episodes,
                                           max_size=episodes)))
    shape = (episodes, tables.steps, 3)
    size = int(np.prod(shape))
    uniforms = np.array(data.draw(st.lists(st.sampled_from(sorted(edges - {1.0})),
                                           min_size=size, max_size=size))).reshape(shape)
    alphas = learning_rates(options["learning_rate"], episodes)
    x0 = product.initial_state(options["initial"])
    (q, returns), (q_twin, returns_twin) = run_both(tables, x0, options["gamma"], alphas,
                                                    epsilons, uniforms)
    assert np.array_equal(q, q_twin) and np.array_equal(returns, returns_twin)


def test_a_uniform_of_zero_never_takes_a_move_of_probability_zero():
    # state 0's adjacency row is {0, 1}; action 0 goes to 1 surely, so its move to 0 has
    # probability 0 and must not be taken even for u = 0; rewards count visits to state 1
    P = np.array([[[0.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 0.0]]])
    mdp = MDP.from_dense(P, {"x": [0.0, 1.0]}, initial=0)
    tables = build_tables(FlagMDP(mdp, "G[0,3] G[0,0] x > 0.5"), "count", 1.0)
    uniforms = np.zeros((1, 4, 3))  # ε-test 0 is not < ε = 0: greedy, action 0 (all ties)
    for q, returns in run_both(tables, 0, 0.5, np.ones(1), np.zeros(1), uniforms):
        assert returns.tolist() == [3.0]  # x_1 = x_2 = x_3 = 1


# ---------------------------------------------------------------------------------------------
# Randomness: the seed alone decides


def test_the_same_seed_gives_the_same_q_table_and_different_seeds_differ(case_2_flags, start):
    first = learn(case_2_flags, 500, seed=3, initial=start)
    again = learn(case_2_flags, 500, seed=3, initial=start)
    other = learn(case_2_flags, 500, seed=4, initial=start)
    assert same_run(first, again)
    assert not np.array_equal(first.q, other.q)


def test_a_generator_is_a_seed(case_2_flags, start):
    by_number = learn(case_2_flags, 50, seed=8, initial=start)
    by_generator = learn(case_2_flags, 50, seed=np.random.default_rng(8), initial=start)
    assert same_run(by_number, by_generator)


def test_the_chunking_does_not_change_the_result(case_2_flags, start, monkeypatch):
    reference = learn(case_2_flags, 400, seed=21, initial=start, learning_rate=0.2)
    for every in (1, 7, 250):
        chunked = learn(case_2_flags, 400, seed=21, initial=start, learning_rate=0.2,
                        evaluate_every=every)
        assert same_run(reference, chunked)
    monkeypatch.setattr(qlearning_module, "CHUNK_UPDATES", 3 * CASE_2_STEPS)  # 3 per chunk
    assert same_run(reference, learn(case_2_flags, 400, seed=21, initial=start,
                                     learning_rate=0.2))


# ---------------------------------------------------------------------------------------------
# Eq. (5) worked by hand


def test_a_hand_worked_two_state_sequence_of_updates():
    # states 0 (x = 0) and 1 (x = 1); action 0 stays, action 1 switches; G[0,1] G[0,0] x > 0.5
    # has H = 0, T = 1 and windows t = 0, 1; with the paper's G reward r = −e^{−β·sat}, β = 1:
    # r(0) = −1, r(1) = −1/e. α = 1, γ = 0.5, ε = 0 (greedy, ties to action 0), from state 0:
    #   ep 1: t=0 Q=(0,0) -> stay, Q(0,0) = −1 + .5·max(Q(0,·)=0)          = −1
    #         t=1 (−1,0) -> switch, terminal: Q(0,1) = −1;                return −2
    #   ep 2: t=0 (−1,−1) -> stay, Q(0,0) = −1 + .5·(−1)                   = −1.5
    #         t=1 (−1.5,−1) -> switch, Q(0,1) = −1;                       return −2
    #   ep 3: t=0 (−1.5,−1) -> switch to 1, Q(0,1) = −1 + .5·max(Q(1,·)=0) = −1
    #         t=1 at 1, (0,0) -> stay, terminal: Q(1,0) = −1/e;           return −1 − 1/e
    #   ep 4: t=0 switch, Q(0,1) = −1 + .5·max(−1/e, 0) = −1; t=1 (−1/e,0) -> switch,
    #         Q(1,1) = −1/e;                                              return −1 − 1/e
    #   ep 5: t=0 switch, Q(0,1) = −1 + .5·(−1/e); t=1 tie -> stay, Q(1,0) = −1/e
    P = np.array([np.eye(2), [[0.0, 1.0], [1.0, 0.0]]])
    mdp = MDP.from_dense(P, {"x": [0.0, 1.0]}, actions=["stay", "switch"], initial=0)
    result = learn(FlagMDP(mdp, "G[0,1] G[0,0] x > 0.5"), 5, beta=1.0, gamma=0.5,
                   learning_rate=1.0, epsilon=0.0, seed=0)
    e = math.exp(-1.0)
    assert result.q.tolist() == [[-1.5, -1.0 + 0.5 * -e], [-e, -e]]
    assert result.returns.tolist() == [-2.0, -2.0, -1.0 - e, -1.0 - e, -1.0 - e]
    assert result.policy.actions.tolist() == [[1], [0]]
    assert result.updates == 5 * 2


def test_an_episode_makes_t_plus_one_updates_and_ends_without_bootstrap():
    # a cycle 0 -> 1 -> 2 -> 3 -> 4 -> 0, one action; G[2,4] G[0,0] x > -1: T = 4, every state
    # satisfies, windows t = 2, 3, 4 (r = −e^{−2}), r = 0 at t = 0, 1. α = 1, γ = 0.5:
    #   ep 1: Q(0) = 0, Q(1) = 0, Q(2) = r, Q(3) = r, Q(4) = r (terminal)
    #   ep 2: Q(0) = 0 + .5·Q(1) = 0, Q(1) = .5·Q(2) = .5r, Q(2) = Q(3) = r + .5r, Q(4) = r
    # (a bootstrap at t = T would make Q(4) = r + .5·Q(0); a 6th update would touch Q(0) again)
    P = np.roll(np.eye(5), 1, axis=1)[None]
    mdp = MDP.from_dense(P, {"x": np.arange(5.0)}, initial=0)
    result = learn(FlagMDP(mdp, "G[2,4] G[0,0] x > -1"), 2, beta=2.0, gamma=0.5,
                   learning_rate=1.0, epsilon=0.0, seed=0)
    r = -math.exp(-2.0)
    assert result.q.ravel().tolist() == [0.0, 0.5 * r, r + 0.5 * r, r + 0.5 * r, r]
    assert result.returns.tolist() == [r + r + r] * 2
    assert result.updates == 2 * 5


# ---------------------------------------------------------------------------------------------
# Sampling: actions and next states


def count_visits(mdp, state, horizon, episodes, **options):
    """Total visits to `state` over all episodes: the return under R = [x = state]."""
    spec = f"G[0,{horizon}] G[0,0] (x > {state - 0.5} & x < {state + 0.5})"
    result = learn(FlagMDP(mdp, spec), episodes, reward="count", **options)
    return result.returns.sum()


def test_with_epsilon_one_actions_are_uniform():
    # action a moves to state a from anywhere, so x_{t+1} = a_t for t = 0 … T − 1
    A, T, N = 3, 8, 4000
    P = np.zeros((A, A, A))
    for a in range(A):
        P[a, :, a] = 1.0
    mdp = MDP.from_dense(P, {"x": np.arange(float(A))}, initial=0)
    n = N * T
    for a in range(A):
        visits = count_visits(mdp, a, T, N, epsilon=1.0, learning_rate=0.5, seed=a)
        chosen = visits - (N if a == 0 else 0)  # x_0 = 0 is no action's doing
        assert abs(chosen / n - 1 / A) < 5 * math.sqrt((1 / A) * (1 - 1 / A) / n)


def test_next_states_are_sampled_with_the_transition_probabilities():
    # from state 0, action 0 goes to 0, 1, 3 with 0.1, 0.6, 0.3 (never to 2 or 4, which
    # action 1 reaches, so they sit in state 0's adjacency row with probability 0 for action
    # 0); states 1-4 return to 0. ε = 0 and rewards >= 0: Q(0,1) stays 0 <= Q(0,0), so the
    # greedy action is always 0. With T = 9, x_1, x_3, …, x_9 are 5 samples an episode.
    S, N, samples = 5, 4000, 5
    P = np.zeros((2, S, S))
    P[0, 0] = [0.1, 0.6, 0.0, 0.3, 0.0]
    P[1, 0] = [0.0, 0.0, 0.5, 0.0, 0.5]
    P[:, 1:, 0] = 1.0
    mdp = MDP.from_dense(P, {"x": np.arange(float(S))}, initial=0)
    n = N * samples
    for state in range(S):
        visits = count_visits(mdp, state, 9, N, epsilon=0.0, learning_rate=0.5, seed=state)
        sampled = visits - (N * samples if state == 0 else 0)  # x_0, x_2, …, x_8 are 0
        p = P[0, 0, state]
        if p == 0:
            assert sampled == 0
        else:
            assert abs(sampled / n - p) < 5 * math.sqrt(p * (1 - p) / n)


# ---------------------------------------------------------------------------------------------
# What is learned, judged exactly


@st.composite
def planted_problems(draw):
    """A chain with one sure way to the goal, planted at a drawn action in every state.

    States ``0 … n−1`` form a chain, ``n`` is the goal (x = 1) and ``n + 1`` a trap (x = 0),
    both absorbing. In chain state i the planted action moves to ``i + 1`` surely; every other
    action falls into the trap with a drawn probability ``p > 0`` and stays at i otherwise.
    Φ = ``F[0,b] G[0,h] x > 0.5`` with ``b > n``: the planted actions reach the goal surely
    (Pmax = 1), any other choice in a chain state risks the trap (Pr < 1). A step to spare and
    a small constant α: with ``b = n`` and α = 0.3 a stationary learner, which cannot tell an
    on-time visit from a late one, does miss the goal now and then (3 runs in 200).
    """
    n = draw(st.integers(1, 3))
    A = draw(st.integers(2, 3))
    S = n + 2
    goal, trap = n, n + 1
    P = np.zeros((A, S, S))
    planted = [draw(st.integers(0, A - 1)) for _ in range(n)]
    for i in range(n):
        for a in range(A):
            if a == planted[i]:
                P[a, i, i + 1] = 1.0
            else:
                p = draw(st.sampled_from([0.25, 0.5, 0.75, 1.0]))
                P[a, i, trap], P[a, i, i] = p, 1.0 - p
    P[:, goal, goal] = P[:, trap, trap] = 1.0
    x = np.zeros(S)
    x[goal] = 1.0
    mdp = MDP.from_dense(P, {"x": x}, initial=0)
    formula = f"F[0,{draw(st.integers(n + 1, n + 2))}] G[0,{draw(st.integers(0, 1))}] x > 0.5"
    kind = draw(st.sampled_from([FlagMDP, TauMDP]))
    options = {
        "beta": draw(st.sampled_from([5.0, 50.0])),
        "gamma": draw(st.sampled_from([0.99, 0.9999, 1.0])),
        "learning_rate": draw(st.sampled_from([0.05, 0.1])),
        "epsilon": Linear(1.0, 0.05),
        "seed": draw(st.integers(0, 2**32)),
        "reward": draw(st.sampled_from(["paper", "count"])),
        "initial": 0,
    }
    return mdp, formula, kind(mdp, formula), options


@settings(max_examples=30, suppress_health_check=[HealthCheck.too_slow])
@given(planted_problems())
def test_learning_finds_the_planted_optimum(problem):
    mdp, formula, product, options = problem
    # Pmax and Pmin by expectimax over every history (tests/conftest.py): the choice matters
    pmax = brute_force_optimum(mdp, formula, 0, max)
    assert pmax == 1.0 and brute_force_optimum(mdp, formula, 0, min) < 1.0
    result = learn(product, 1500, evaluate_every=500, **options)
    assert satisfaction_probability(mdp, formula, result.policy, 0) == pytest.approx(pmax,
                                                                                    abs=1e-12)
    # the curve ends at the optimum too: the last evaluation is the final greedy policy
    assert result.evaluations[-1][1] == pytest.approx(pmax, abs=1e-12)


@pytest.mark.parametrize("kind", [FlagMDP, TauMDP])
def test_a_long_run_on_a_deterministic_world_learns_an_optimal_policy(kind):
    # reach the top-right cell of a 3 x 3 grid in 2 diagonal moves and stay 2 steps: Pmax = 1
    world = GridWorld(3, 3, p_intended=1.0)
    spec, s0 = "F[0,4] G[0,1] (x>2 & y>2)", world.cell_of(0.5, 0.5)
    pmax = max_satisfaction(world, spec, s0).probability
    result = learn(kind(world, spec), 20_000, learning_rate=0.1, epsilon=Linear(1.0, 0.05),
                   seed=2, initial=s0)
    assert pmax == pytest.approx(1.0, abs=1e-12)
    assert satisfaction_probability(world, spec, result.policy, s0) == pytest.approx(pmax,
                                                                                    abs=1e-12)


def test_the_policy_is_greedy_with_ties_to_the_lowest_action(world, start):
    result = learn(FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)"), 300, seed=1, initial=start)
    actions = result.policy.actions.ravel()
    for row, action in zip(result.q, actions, strict=True):
        values = row.tolist()
        assert action == values.index(max(values))
    assert (actions == 0).any() and (actions != 0).any()


def test_evaluations_come_every_so_many_episodes(world, start):
    spec = "F[0,6] G[0,1] (x>4 & y>4)"
    result = learn(FlagMDP(world, spec), 500, seed=2, initial=start, evaluate_every=200)
    assert [episode for episode, _ in result.evaluations] == [200, 400]
    final = learn(FlagMDP(world, spec), 400, seed=2, initial=start)
    assert result.evaluations[-1][1] == satisfaction_probability(world, spec, final.policy,
                                                                 start)


def test_the_results_sizes_and_counts(world, start):
    fmdp = FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)")  # T = 6 + 1: 8 steps an episode
    result = learn(fmdp, 123, seed=0, initial=start)
    assert result.updates == 123 * 8
    assert result.q.shape == (36 * 2, 9) and result.q_entries == 36 * 2 * 9
    assert result.returns.shape == (123,) and result.episodes == 123
    assert result.policy.memory == "flags" and result.policy.actions.shape == (36, 2)
    assert (result.beta, result.gamma, result.seed, result.initial) == (50.0, 0.9999, 0, start)
    assert result.evaluations == []
    assert not result.q.flags.writeable


# ---------------------------------------------------------------------------------------------
# The τ-MDP at τ = 6


def king_moves_histories(side, tau):
    """Histories of 1 … τ cells of a side × side grid where each step moves at most one cell."""
    cells = np.array([(c, r) for r in range(side) for c in range(side)])
    adjacency = (np.abs(cells[:, None, :] - cells[None, :, :]).max(axis=2) <= 1).astype(object)
    ends = np.ones(side * side, dtype=object)
    total = 0
    for _ in range(tau):
        total += int(ends.sum())
        ends = adjacency.T.dot(ends)
    return total


def test_tau_mdp_learning_at_tau_6(case_2_tau, world, start):
    result = learn(case_2_tau, 300, seed=9, initial=start)
    histories = king_moves_histories(6, 6)
    assert result.q.shape == (histories, 9) and result.q_entries == histories * 9
    assert result.policy.memory == "tau" and result.policy.actions.shape == (histories,)
    assert result.updates == 300 * CASE_2_STEPS
    visited_rows = np.count_nonzero(np.abs(result.q).sum(axis=1))
    assert 0 < visited_rows <= result.updates


def zigzag_line():
    """Four cells in a line, moves left, stay and right, all sure; x is the cell's index."""
    P = np.zeros((3, 4, 4))
    for s in range(4):
        P[0, s, max(s - 1, 0)] = P[1, s, s] = P[2, s, min(s + 1, 3)] = 1.0
    return MDP.from_dense(P, {"x": np.arange(4.0)}, initial=0)


def test_tau_mdp_at_tau_6_learns_a_policy_that_needs_its_memory():
    # Φ: both ends of the line in every 6 consecutive cells, 5 windows long, from cell 0. Only
    # the zigzag 0 1 2 3 2 1 0 1 2 3 does it, and no policy of the cell alone can: cells 1 and
    # 2 are passed going right and going left. The τ-MDP (τ = H + 1 = 6) remembers the way.
    mdp = zigzag_line()
    spec = "G[0,4] (F[0,5] x < 0.5 & F[0,5] x > 2.5)"
    zigzag = [0, 1, 2, 3, 2, 1, 0, 1, 2, 3]
    assert satisfies(parse(spec), {"x": np.array(zigzag, float)})  # so Pmax = 1 (all sure)
    for table in itertools.product(range(3), repeat=4):  # every policy of the cell alone
        cells = [0]
        for _ in range(9):
            cells.append(int(np.flatnonzero(mdp.to_dense()[table[cells[-1]], cells[-1]])[0]))
        assert not satisfies(parse(spec), {"x": np.array(cells, float)})
    product = TauMDP(mdp, spec)
    assert product.tau == 6
    result = learn(product, 20_000, learning_rate=0.1, epsilon=Linear(1.0, 0.05), seed=4,
                   initial=0)
    assert satisfaction_probability(mdp, spec, result.policy, 0) == 1.0


# ---------------------------------------------------------------------------------------------
# Progress and errors


def test_progress_goes_to_stderr_and_can_be_silenced(world, start, capsys, monkeypatch):
    monkeypatch.setattr(qlearning_module, "PROGRESS_FROM", 1)
    fmdp = FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)")
    learn(fmdp, 20, seed=0, initial=start, progress=False)
    assert capsys.readouterr().err == ""
    learn(fmdp, 20, seed=0, initial=start, progress=True)
    captured = capsys.readouterr()
    assert "Q-learning" in captured.err and captured.out == ""


@pytest.fixture(scope="module")
def reach(world):
    return FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)")


@pytest.mark.parametrize("beta", [0, -1.0, math.nan, math.inf, "50", True])
def test_bad_beta_is_refused(reach, start, beta):
    with pytest.raises(LearningError, match="beta: expected a positive finite number"):
        learn(reach, 10, beta=beta, initial=start)


def test_a_beta_whose_reward_overflows_is_refused_with_advice(reach, start):
    # 7 windows of e^β: overflow from β = log(1.8e308 / 7) ≈ 707.8
    with pytest.raises(LearningError, match=r"beta = 708\.0.*overflows.*reward='count'"):
        learn(reach, 10, beta=708.0, initial=start)
    assert np.isfinite(learn(reach, 10, beta=707.0, initial=start).q).all()
    assert np.isfinite(learn(reach, 10, beta=800.0, reward="count", initial=start).q).all()


def test_outer_always_rewards_do_not_overflow_for_large_beta(world, start):
    # −e^{−β·sat} is in [−1, 0) for every β
    fmdp = FlagMDP(world, "G[0,3] F[0,1] x > 2")
    result = learn(fmdp, 10, beta=800.0, initial=start)
    assert np.isfinite(result.q).all() and (result.q <= 0).all()


@pytest.mark.parametrize(
    "options, error, match",
    [
        ({"learning_rate": 0.0}, ScheduleError, r"learning_rate.*got 0\.0"),
        ({"learning_rate": 1.5}, ScheduleError, r"learning_rate.*got 1\.5"),
        ({"learning_rate": Exponential(0.95, scale=2.0)}, ScheduleError, r"got 1\.9"),
        ({"learning_rate": "fast"}, ScheduleError, "expected a number or a schedule"),
        ({"epsilon": -0.1}, ScheduleError, r"epsilon.*got -0\.1"),
        ({"gamma": 0.0}, LearningError, r"gamma: expected a number in \(0\.0, 1\.0\], got 0"),
        ({"gamma": 1.5}, LearningError, r"gamma.*got 1\.5"),
        ({"reward": "exp"}, LearningError, "reward: expected one of .*'exp'"),
        ({"evaluate_every": 0}, LearningError, "evaluate_every: expected a positive integer"),
    ],
)
def test_bad_options_are_refused_by_name(reach, start, options, error, match):
    with pytest.raises(error, match=match):
        learn(reach, 10, initial=start, **options)


@pytest.mark.parametrize("episodes", [0, -5, 2.5, "10"])
def test_bad_episode_counts_are_refused(reach, start, episodes):
    with pytest.raises(LearningError, match="episodes: expected a positive integer"):
        learn(reach, episodes, initial=start)


def test_a_bad_initial_state_is_refused(reach):
    with pytest.raises(ModelError, match="initial state 99 out of range"):
        learn(reach, 10, initial=99)


@pytest.mark.parametrize("kind", ["exact product", "mdp", "text"])
def test_products_other_than_f_mdp_and_tau_mdp_are_refused(world, kind):
    spec = "F[0,6] G[0,1] (x>4 & y>4)"
    product = {"exact product": exact_product(world, spec), "mdp": world, "text": spec}[kind]
    name = type(product).__name__
    with pytest.raises(LearningError, match=f"expected a FlagMDP or a TauMDP, got {name}"):
        learn(product, 10)


# ---------------------------------------------------------------------------------------------
# Disabled actions (docs/semantics.md, "Enabled actions")


@st.composite
def masked_learning_problems(draw):
    P, valuations, s0, mask = draw(masked_models(n_states=(2, 4), n_actions=(2, 3)))
    mdp = MDP.from_dense(P, valuations, initial=s0)
    formula = draw(fragment_formulas(("x", "y"), max_subformulas=1, max_bound=2))
    product = (TauMDP if draw(st.booleans()) else FlagMDP)(mdp, formula)
    options = {
        "epsilon": draw(st.sampled_from([0.3, 1.0, Linear(1.0, 0.0)])),
        "seed": draw(st.integers(0, 2**32)),
        "reward": draw(st.sampled_from(["paper", "count"])),
        "beta": 2.0,
    }
    return mdp, mask, product, options


@PROPERTY
@given(masked_learning_problems())
def test_learning_never_takes_a_disabled_action(problem):
    _, mask, product, options = problem
    kernel = learn(product, 40, **options)
    twin = learn(product, 40, compiled=False, **options)
    assert same_run(kernel, twin)
    states = product.mdp_states(np.arange(product.n_states))
    q = kernel.q
    # a disabled action's Q-value is never touched: −∞ from the start, and only there
    assert (np.isneginf(q) == ~mask[states]).all()
    # the greedy policy picks an enabled action in every product state
    actions = kernel.policy.actions.reshape(-1)
    assert mask[states, actions].all()
    TALLY.record("masked learning", (~mask).any() and (mask.sum(axis=1) > 1).any())


def test_with_epsilon_one_actions_are_uniform_among_the_enabled_ones():
    # action a moves to state a; state 0 offers actions 0 and 2 only, the others all three.
    # One step from x_0 = 0: x_1 = 0 half the time (action 0), x_1 = 1 never (action 1)
    A, N = 3, 4000
    P = np.zeros((A, A, A))
    for a in range(A):
        P[a, :, a] = 1.0
    P[1, 0] = 0.0
    mdp = MDP.from_dense(P, {"x": np.arange(float(A))}, initial=0)
    assert count_visits(mdp, 1, 1, N, epsilon=1.0, learning_rate=0.5, seed=3) == 0
    stayed = count_visits(mdp, 0, 1, N, epsilon=1.0, learning_rate=0.5, seed=4) - N
    assert abs(stayed / N - 1 / 2) < 5 * math.sqrt(0.25 / N)


def test_a_disabled_action_has_no_q_value_and_the_greedy_policy_skips_it():
    mdp = MDP([[[0.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 1.0]]], {"x": [0.0, 1.0]},
              initial=0)
    product = FlagMDP(mdp, "F[0,1] G[0,0] x > 0.5")
    result = learn(product, 50, epsilon=0.5, seed=0)
    assert np.isneginf(result.q[product.mdp_states(np.arange(product.n_states)) == 0, 0]).all()
    q = np.zeros((product.n_states, product.n_actions))  # ties: the lowest enabled action
    assert (qlearning_module.greedy_policy(product, q).actions[0] == 1).all()


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")
