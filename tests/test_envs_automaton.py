"""Tests of stlverify.envs.AutomatonEnv: any bounded formula, reward 1 when Φ is accepted.

Verdicts are recomputed here from the trajectory by STL semantics (``satisfies``) over every
continuation of the prefix seen so far, so "terminated exactly at the decision" is checked
without the monitor; the mean return of the exact optimal policy is compared with Pmax, computed
by the exact solver and by expectimax over whole histories (tests/solve/histories.py), within a
99.9% binomial interval.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from conftest import extra

gymnasium = extra("gymnasium")

from gymnasium.utils.env_checker import check_env
from scipy.stats import binomtest
from solve.histories import optimum_over_histories, satisfied, signal_of

from stlverify.envs import PAPER_GRID_AUTOMATON_ID, AutomatonEnv, EnvError, register_envs
from stlverify.errors import ModelError
from stlverify.learn.qlearning import q_learning_automaton
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import evaluate_probability, solve_probability
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies

AVOID_AND_REACH = "!F[0,2] y > 0.5 & F[0,2] x > 1"


def gap_model():
    """Start 0, goal 1, trap 2, side 3 (tests/learn/test_qlearning_automaton.py's): Pmax 0.9."""
    P = np.zeros((2, 4, 4))
    P[0, 0, [1, 2]] = 0.6, 0.4
    P[1, 0, 3] = 1.0
    P[0, 3, [1, 3]] = 0.9, 0.1
    P[1, 3, 2] = 1.0
    for a in range(2):
        P[a, 1, 1] = P[a, 2, 2] = 1.0
    return MDP.from_dense(P, {"x": [0.0, 2.0, 0.0, 0.0], "y": [0.0, 0.0, 1.0, 0.0]},
                          actions=["risky", "safe"], initial=0)


#: (model, formula, initial state): small enough for expectimax and for every continuation.
CASES = [
    (gap_model, AVOID_AND_REACH, 0),
    (lambda: GridWorld(3, 3), "F[0,2] (x>2 & y>2)", 0),
    (lambda: GridWorld(3, 3), "G[0,2] (x > 1 -> F[0,1] y > 2)", 5),
]


def run_episode(env, choose, seed=None):
    """One episode; `choose(observation, info)` gives the action. States, rewards, infos."""
    observation, info = env.reset(seed=seed)
    states, rewards, infos = [info["mdp_state"]], [], [info]
    while True:
        observation, reward, terminated, truncated, info = env.step(choose(observation, info))
        assert truncated is False
        rewards.append(reward)
        infos.append(info)
        if terminated:
            return states, rewards, infos
        states.append(info["mdp_state"])


def verdicts_of_continuations(mdp, formula, prefix, T):
    """The set of ``satisfies`` over every continuation of `prefix` to T + 1 states."""
    found = set()
    for rest in itertools.product(range(mdp.n_states), repeat=T + 1 - len(prefix)):
        found.add(bool(satisfies(formula, signal_of(mdp, (*prefix, *rest)))))
        if len(found) == 2:
            break
    return found


# ---------------------------------------------------------------------------------------------
# Gymnasium's checker and the registration


def caught(function, *args):
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        function(*args)
    return [str(w.message) for w in record]


@pytest.mark.parametrize("time_in_observation", [False, True])
def test_check_env_passes_on_the_raw_environment(time_in_observation):
    env = AutomatonEnv(GridWorld(6, 6), "F[0,5] (x>1 U[0,2] y>2)", 0,
                       time_in_observation=time_in_observation)
    messages = caught(check_env, env)
    assert all("not having a spec" in m for m in messages), messages


@pytest.mark.parametrize("time_in_observation", [False, True])
def test_check_env_passes_on_the_registered_environment(time_in_observation):
    env = gymnasium.make(PAPER_GRID_AUTOMATON_ID, time_in_observation=time_in_observation)
    assert caught(check_env, env.unwrapped) == []


def test_registration_is_idempotent_and_sets_no_time_limit():
    register_envs()
    register_envs()
    spec = gymnasium.spec(PAPER_GRID_AUTOMATON_ID)
    assert spec.max_episode_steps is None
    env = gymnasium.make(PAPER_GRID_AUTOMATON_ID).unwrapped
    world = GridWorld(6, 6)
    assert str(env.formula) == str(parse("F[0,6] (x>4 & y>4)"))
    assert env.initial == world.cell_of(1.5, 1.5)
    assert env.observation_space == gymnasium.spaces.Discrete(36 * env.product.shape[1])


# ---------------------------------------------------------------------------------------------
# The episode: reward 1 at acceptance, terminated exactly at the decision


@pytest.mark.parametrize("make, spec, start", CASES)
def test_episodes_end_exactly_when_every_continuation_agrees_and_pay_the_verdict(
    make, spec, start
):
    mdp = make()
    formula = parse(spec)
    T = formula.horizon
    env = AutomatonEnv(mdp, formula, start)
    best = solve_probability(env.product, start).policy
    rng = np.random.default_rng(0)

    def act(observation, info):
        # half the time the optimum's action (so that both verdicts occur), else a random one
        if info["t"] < T and rng.random() < 0.5:
            return best.action(info["t"], info["mdp_state"], memory=info["monitor_state"])
        return int(rng.integers(mdp.n_actions))

    lengths, returns = [], []
    for k in range(60):
        states, rewards, infos = run_episode(env, act, seed=k)
        # the last step read the last state of `states` and decided
        for t in range(len(states) - 1):
            assert len(verdicts_of_continuations(mdp, formula, states[: t + 1], T)) == 2
        decided = verdicts_of_continuations(mdp, formula, states, T)
        assert len(decided) == 1
        assert sum(rewards) == float(decided.pop()) == float(infos[-1]["satisfied"])
        assert rewards[:-1] == [0.0] * (len(rewards) - 1)
        assert [info["t"] for info in infos[:-1]] == list(range(len(states)))
        assert len(states) <= T + 1
        lengths.append(len(states))
        returns.append(sum(rewards))
    assert 0 < np.mean(returns) < 1  # both verdicts occurred


def test_the_observation_is_the_product_state_and_time_is_optional():
    mdp = gap_model()
    env = AutomatonEnv(mdp, AVOID_AND_REACH, 0, time_in_observation=True)
    observation, info = env.reset(seed=0)
    M = env.product.shape[1]
    assert observation == {"state": 0 * M + env.product.monitor.initial, "t": 0}
    observation, _, _, _, info = env.step(1)  # safe: to the side
    assert info["mdp_state"] == 3 and observation["t"] == 1
    assert observation["state"] == 3 * M + info["monitor_state"]


# ---------------------------------------------------------------------------------------------
# The mean return of the optimal policy is Pmax


@pytest.mark.parametrize("make, spec, start", CASES)
def test_the_optimal_policys_mean_return_is_pmax_within_a_999_interval(make, spec, start):
    mdp = make()
    formula = parse(spec)
    product = AutomatonProduct(mdp, formula)
    best = solve_probability(product, start)
    pmax = optimum_over_histories(mdp, formula.horizon, satisfied(mdp, formula), start, max)
    assert best.probability == pytest.approx(pmax, abs=1e-12)
    assert 0.05 < pmax < 0.97  # a non-trivial probability: the interval can miss
    env = AutomatonEnv(product, initial=start)
    M = product.shape[1]

    def act(observation, info):
        assert observation == info["mdp_state"] * M + info["monitor_state"]
        if info["t"] == formula.horizon:  # the last step only reads s_T: any action
            return 0
        return best.policy.action(info["t"], info["mdp_state"], memory=info["monitor_state"])

    n = 3000
    successes = sum(sum(run_episode(env, act, seed=k)[1]) for k in range(n))
    interval = binomtest(int(successes), n).proportion_ci(0.999)
    assert interval.low <= pmax <= interval.high


def test_a_learned_stationary_policy_acts_on_the_observation_alone():
    mdp = gap_model()
    product = AutomatonProduct(mdp, AVOID_AND_REACH)
    learned = q_learning_automaton(product, 2000, seed=0, initial=0)
    value = evaluate_probability(product, learned.policy, 0)
    env = AutomatonEnv(product, initial=0)
    table = learned.policy.actions.ravel()  # indexed by s · M + m, the observation
    n = 3000
    successes = sum(sum(run_episode(env, lambda obs, _: int(table[obs]), seed=k)[1])
                    for k in range(n))
    interval = binomtest(int(successes), n).proportion_ci(0.999)
    assert value == pytest.approx(0.9, abs=1e-12)  # Pmax (the optimum is unique, the gap 0.3)
    assert interval.low <= value <= interval.high


# ---------------------------------------------------------------------------------------------
# Randomness, arguments, order of calls, rendering


def test_the_same_seed_gives_the_same_trajectory():
    world = GridWorld(6, 6)
    env = AutomatonEnv(world, "G[0,10] (x > 1 -> F[0,3] y > 2)", 0)
    first = run_episode(env, lambda *_: 7, seed=3)[0]
    again = run_episode(env, lambda *_: 7, seed=3)[0]
    other = [run_episode(env, lambda *_: 7, seed=s)[0] for s in range(4, 12)]
    assert first == again
    assert any(path != first for path in other)


def test_a_prebuilt_product_is_used_as_it_is_and_options_choose_the_start():
    product = AutomatonProduct(gap_model(), AVOID_AND_REACH)
    env = AutomatonEnv(product)
    assert env.product is product
    _, info = env.reset(seed=0, options={"initial": 3})
    assert info["mdp_state"] == 3
    _, info = env.reset(seed=0)
    assert info["mdp_state"] == product.mdp.initial == 0


@pytest.mark.parametrize("arguments, error, message", [
    ((GridWorld(3, 3),), EnvError, "formula: expected a bounded formula with an MDP"),
    (("grid", "x > 1"), EnvError, "mdp: expected an MDP or an AutomatonProduct, got str"),
    ((AutomatonProduct(GridWorld(3, 3), "F[0,1] x > 1"), "x > 1"), EnvError,
     "formula: expected None with a prebuilt AutomatonProduct"),
    ((GridWorld(3, 3), "F[0,1] z > 1"), ModelError, "variable 'z'"),
    ((GridWorld(3, 3), "F[0,1] x > 1", 99), ModelError, "out of range"),
])
def test_bad_arguments_are_refused(arguments, error, message):
    with pytest.raises(error, match=message):
        AutomatonEnv(*arguments)


def test_bad_flags_and_render_modes_are_refused():
    with pytest.raises(EnvError, match="render_mode: expected None or one of"):
        AutomatonEnv(GridWorld(3, 3), "F[0,1] x > 1", render_mode="human")
    with pytest.raises(EnvError, match="time_in_observation: expected True or False, got 1"):
        AutomatonEnv(GridWorld(3, 3), "F[0,1] x > 1", time_in_observation=1)


def test_calls_out_of_order_and_bad_actions_are_refused():
    env = AutomatonEnv(gap_model(), AVOID_AND_REACH)
    with pytest.raises(EnvError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    for bad in (2, -1, 0.5, True, "0"):
        with pytest.raises(EnvError, match=r"action: expected an integer in 0..1"):
            env.step(bad)
    env.step(np.int64(1))
    env.step(np.array(0))
    while not env.step(0)[2]:
        pass
    with pytest.raises(EnvError, match="the episode has ended"):
        env.step(0)
    with pytest.raises(EnvError, match="reset options: expected only 'initial'"):
        env.reset(options={"start": 1})


def test_ansi_rendering_draws_the_grid_and_the_residual():
    env = AutomatonEnv(GridWorld(3, 3), "F[0,2] (x>2 & y>2)", 0, render_mode="ansi")
    assert env.render() == "(not started: call reset())\n"
    env.reset(seed=0)
    text = env.render()
    lines = text.splitlines()
    assert lines[0].startswith("t 0/2  cell (0, 0)  monitor 0: ") and "undecided" in lines[0]
    # A: x > 2 holds on the right column, B: y > 2 on the top row, both in the goal corner
    assert lines[1:4] == ["B B *", ". . A", "@ . A"]
    assert "A: x > 2" in lines[4] and "B: y > 2" in lines[4]
    plain = AutomatonEnv(gap_model(), AVOID_AND_REACH, render_mode="ansi")
    plain.reset(seed=0)
    assert plain.render().count("\n") == 1
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        assert AutomatonEnv(gap_model(), AVOID_AND_REACH).render() is None
