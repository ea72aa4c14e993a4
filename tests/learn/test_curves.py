"""Tests of the exact learning curves (stlverify.learn.curves, Problem.learning_curve).

Checkpoints must not change training: the Q-table, the returns, the step counts and the random
generator's state after the run are compared with a run without checkpoints, for every
learner. Each value is checked a second way: the greedy policy of a separate, shorter run
(the same seed; schedules that do not depend on the number of episodes) evaluated by the sum
over its trajectories, judged by STL semantics. Steps are checked on a chain whose decision
time is known; episodes-to-ε against its definition.
"""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
from conftest import first_settled, value_over_trajectories
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.errors import LearningError
from stlverify.learn import Constant, Exponential, Linear, Power
from stlverify.learn.curves import (
    CURVE_COLUMNS,
    checkpoint_episodes,
    curve_csv,
    episodes_to,
)
from stlverify.learn.qlearning import greedy_automaton_policy, greedy_policy
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.problem import Problem

CASE_2_H2 = "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))"
CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
#: Outside the fragment: learned on the compiled monitor.
RESPONSE = "G[0,6] (x > 3 -> F[0,2] y > 3)"


@pytest.fixture(scope="module")
def world():
    return GridWorld(6, 6)


def three_state_model():
    """A start 0, a goal 1 reached by action 0 w.p. 0.7, a trap 2; action 1 reaches 1 w.p. 0.4
    and stays otherwise."""
    P = np.zeros((2, 3, 3))
    P[0, 0] = [0.0, 0.7, 0.3]
    P[1, 0] = [0.6, 0.4, 0.0]
    P[:, 1, 1] = P[:, 2, 2] = 1.0
    return MDP.from_dense(P, {"x": [0.0, 2.0, -1.0]}, initial=0)


def same_training(first, second):
    return (np.array_equal(first.q, second.q) and np.array_equal(first.returns, second.returns)
            and np.array_equal(first.episode_steps, second.episode_steps))


LEARNERS = [
    ("fmdp", "paper", CASE_1, {"beta": 50, "learning_rate": Exponential(0.95)}),
    ("fmdp", "count", CASE_2_H2, {"beta": 50, "learning_rate": 0.1,
                                  "epsilon": Linear(1.0, 0.05)}),
    ("tau", "paper", CASE_1, {"beta": 5, "learning_rate": Power(0.6), "epsilon": 0.3}),
    ("automaton", "paper", RESPONSE, {"learning_rate": 0.2, "epsilon": Linear(1.0, 0.1)}),
]


@pytest.mark.parametrize(("on", "reward", "spec", "options"), LEARNERS)
def test_checkpoints_change_nothing_in_training(world, on, reward, spec, options):
    problem = Problem(world, spec, world.cell_of(1.5, 1.5))
    episodes = 600
    plain_rng, curve_rng = np.random.default_rng(17), np.random.default_rng(17)
    plain = problem.q_learning(episodes, seed=plain_rng, on=on, reward=reward, **options)
    marks = [1, 2, *range(10, 600, 10), 599, 600]
    curve = problem.learning_curve(episodes, checkpoints=marks, seed=curve_rng, on=on,
                                   reward=reward, keep_policies=True, **options)
    assert same_training(plain, curve.result)
    # the generator was drawn from exactly as much, and in the same order
    assert plain_rng.bit_generator.state == curve_rng.bit_generator.state
    assert np.array_equal(plain.policy.actions, curve.result.policy.actions)
    assert curve.episodes.tolist() == marks
    # each value is the engine's on that checkpoint's policy (the curve skips the engine for
    # a policy unchanged where it reaches: that must never change a value)
    assert curve.value.tolist() == [problem.probability(p) for p in curve.policies]
    # the last checkpoint is the end: its value is the final policy's
    assert curve.value[-1] == problem.probability(plain.policy)
    assert len(np.unique(plain.q[np.isfinite(plain.q)])) > 2  # something was learned


def test_checkpoints_change_nothing_on_the_twin(world):
    problem = Problem(world, CASE_1, world.cell_of(1.5, 1.5))
    options = {"beta": 10, "learning_rate": 0.3, "epsilon": 0.5, "seed": 4}
    plain = problem.q_learning(40, compiled=False, **options)
    curve = problem.learning_curve(40, checkpoints=7, compiled=False, **options)
    kernel = problem.learning_curve(40, checkpoints=3, **options)
    assert same_training(plain, curve.result) and same_training(plain, kernel.result)


@pytest.mark.parametrize("on", ["fmdp", "automaton"])
def test_each_value_is_the_trajectory_sum_of_the_greedy_policy_of_a_shorter_run(on):
    mdp = three_state_model()
    spec = "F[0,3] G[0,0] x > 1" if on == "fmdp" else "!F[0,2] x < -0.5 & F[0,3] x > 1"
    problem = Problem(mdp, spec, 0)
    options = {"learning_rate": 0.3, "epsilon": 0.5, "seed": 9, "on": on}
    if on == "fmdp":
        options["beta"] = 2.0
    curve = problem.learning_curve(60, checkpoints=[1, 3, 10, 30, 60], **options)
    greedy = greedy_policy if on == "fmdp" else greedy_automaton_policy
    product = problem.flag_mdp if on == "fmdp" else problem.automaton_product
    values = []
    for episodes, value in zip(curve.episodes, curve.value, strict=True):
        shorter = problem.q_learning(int(episodes), **options)  # constant schedules: a prefix
        policy = greedy(product, shorter.q)
        expected = value_over_trajectories(problem, policy, on)
        assert value == pytest.approx(expected, abs=1e-12)
        values.append(expected)
    pmax = problem.max_probability().probability
    assert curve.pmax == pmax
    assert np.array_equal(curve.regret, pmax - curve.value)
    assert np.array_equal(curve.cumulative_regret, np.cumsum(pmax - curve.value))
    assert len(set(np.round(values, 9))) > 1  # the curve moves: the check has teeth


def test_steps_count_environment_steps():
    # a chain walked to the right: F[0,3] x > 1.5 is accepted when state 2 is read, at t = 2,
    # so an automaton episode makes 3 environment steps; the F-MDP's (with G[0,0]) make T + 1
    chain = MDP.from_dense([[[0, 1, 0], [0, 0, 1], [0, 0, 1]]], {"x": [0.0, 1.0, 2.0]},
                           initial=0)
    automaton = Problem(chain, "F[0,3] x > 1.5", 0).learning_curve(
        10, checkpoints=[1, 4, 10], on="automaton", seed=0)
    assert automaton.steps.tolist() == [3, 12, 30]
    assert automaton.value.tolist() == [1.0, 1.0, 1.0] and automaton.pmax == 1.0
    flags = Problem(chain, "F[0,3] G[0,0] x > 1.5", 0).learning_curve(
        10, checkpoints=[1, 4, 10], beta=1.0, seed=0)
    assert flags.steps.tolist() == [4, 16, 40]  # T = 3: four steps an episode


def test_a_curve_keeps_its_policies_on_request(world):
    problem = Problem(world, CASE_1, world.cell_of(1.5, 1.5))
    curve = problem.learning_curve(300, checkpoints=3, beta=50, learning_rate=0.2, seed=2,
                                   keep_policies=True)
    assert len(curve.policies) == 3
    assert [problem.probability(policy) for policy in curve.policies] == curve.value.tolist()
    assert problem.learning_curve(300, checkpoints=3, beta=50, seed=2).policies is None


# ---------------------------------------------------------------------------------------------
# Checkpoint schedules and episodes-to-ε


def test_checkpoint_episodes_run_from_n_over_k_to_n_in_equal_steps():
    assert checkpoint_episodes(10_000, 50).tolist() == list(range(200, 10_001, 200))
    uneven = checkpoint_episodes(10, 3)
    assert uneven.tolist() == [3, 6, 10]  # floor(i * 10 / 3)
    log = checkpoint_episodes(10_000, 50, spacing="log")
    assert log[0] == 1 and log[-1] == 10_000 and np.all(np.diff(log) > 0)
    steps = np.diff(np.log(log[10:]))  # past the rounding of the first few
    assert steps.max() < 1.2 * np.log(10_000) / 49 and len(log) > 40
    assert checkpoint_episodes(7, every=2).tolist() == [2, 4, 6]


@pytest.mark.parametrize(("arguments", "message"), [
    ((10, 11), "at most one per episode"),
    ((10, 0), "positive integer"),
    ((0, 1), "episodes"),
    ((10, None), "one of them"),
])
def test_checkpoint_episodes_refuse_bad_counts(arguments, message):
    with pytest.raises(LearningError, match=message):
        checkpoint_episodes(*arguments)


def test_learners_refuse_bad_checkpoints(world):
    problem = Problem(world, CASE_1, 7)
    for bad, message in (([5, 3], "strictly increasing"), ([0], "strictly increasing"),
                         ([101], "1..100"), ([1.5], "integers")):
        with pytest.raises(LearningError, match=message):
            problem.q_learning(100, beta=50, seed=0, checkpoints=bad)
    with pytest.raises(LearningError, match="not both"):
        problem.q_learning(100, beta=50, seed=0, checkpoints=[1], evaluate_every=10)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, 0.5, 0.9, 0.95, 0.96, 1.0]), min_size=0, max_size=8),
       st.sampled_from([0.0, 0.05, 0.1]))
def test_episodes_to_is_the_first_checkpoint_after_which_the_value_stays_close(values, eps):
    episodes = np.arange(1, len(values) + 1) * 10
    assert episodes_to(np.array(values), 1.0, episodes, eps) == first_settled(
        values, 1.0, episodes, eps)


def test_the_curve_csv_has_the_columns_and_the_numbers_to_the_bit(world):
    problem = Problem(world, CASE_2_H2, world.cell_of(1.5, 1.5))
    curve = problem.learning_curve(400, checkpoints=4, beta=50, learning_rate=0.1, seed=3)
    rows = list(csv.DictReader(io.StringIO(curve_csv([curve]))))
    assert tuple(rows[0]) == CURVE_COLUMNS == ("seed", "episode", "steps", "value", "pmax",
                                                "regret")
    assert [int(row["episode"]) for row in rows] == [100, 200, 300, 400]
    assert [float(row["value"]) for row in rows] == curve.value.tolist()
    assert {row["seed"] for row in rows} == {"3"}
    assert curve.episodes_to(0.05) == first_settled(curve.value, curve.pmax, curve.episodes,
                                                    0.05)


def test_constant_schedule_curves_on_case_study_2_reach_pmax(world):
    # the measurement: a constant rate learns case study 2 (h = 2) to Pmax
    problem = Problem(world, CASE_2_H2, world.cell_of(1.5, 1.5))
    curve = problem.learning_curve(3000, checkpoints=10, beta=50, learning_rate=Constant(0.1),
                                   epsilon=Linear(1.0, 0.05), seed=0)
    assert curve.value.max() == pytest.approx(curve.pmax, abs=1e-9)
    assert curve.value[0] < curve.pmax - 0.05  # it had to learn


@pytest.mark.parametrize("spec", [CASE_1, CASE_2_H2])
def test_the_tau_curve_evaluator_equals_the_engine(world, spec):
    from stlverify.learn.curves import tau_value_on_reached
    from stlverify.learn.kernels import build_tables

    problem = Problem(world, spec, world.cell_of(1.5, 1.5))
    tau = problem.tau_mdp
    tables = build_tables(tau, "count", 1.0)
    start = tau.initial_state(problem.initial)
    values = []
    for seed in range(4):
        learned = problem.q_learning(3000, beta=50, on="tau", learning_rate=0.1,
                                     epsilon=Linear(1.0, 0.05), seed=seed)
        actions = np.asarray(learned.policy.actions, np.int64)
        fast = tau_value_on_reached(tau, tables, start, actions)
        assert fast == pytest.approx(problem.probability(learned.policy), abs=1e-12)
        values.append(fast)
    assert any(0.01 < value < 0.999 for value in values)  # not only trivial policies
