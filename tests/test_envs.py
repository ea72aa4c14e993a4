"""Tests of stlverify.envs: the Gymnasium environments over the F-MDP and the τ-MDP.

Window verdicts and rewards are recomputed here from the trajectory's cells by hand
(docs/semantics.md, "Windows" and "Rewards and the count form"); the learned policy is judged by the exact solvers of stlverify.solve, and the
environment's returns are compared in distribution with the Q-learning kernel's.
"""

import math
import warnings

import numpy as np
import pytest
from conftest import extra

gymnasium = extra("gymnasium")

from gymnasium.utils.env_checker import check_env

from stlverify.envs import (
    PAPER_GRID_ID,
    EnvError,
    FlagMDPEnv,
    TauMDPEnv,
    register_envs,
)
from stlverify.errors import ModelError
from stlverify.learn import q_learning
from stlverify.learn.kernels import build_tables
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import FlagMDP, TauMDP
from stlverify.solve.backward import max_satisfaction, satisfaction_probability

CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
CASE_2_H2 = "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))"
ENVS = [FlagMDPEnv, TauMDPEnv]


@pytest.fixture(scope="module")
def world():
    return GridWorld(6, 6)


def chain(n=4):
    """States 0 … n−1 with x = index; action 0 moves right (stays at the end), 1 stays."""
    right = np.zeros((n, n))
    right[np.arange(n), np.minimum(np.arange(n) + 1, n - 1)] = 1.0
    return MDP.from_dense(np.stack([right, np.eye(n)]), {"x": np.arange(n, dtype=float)},
                          actions=["right", "stay"], initial=0)


def episode(env, actions, seed=0, **reset):
    """Run `actions` (cycled) until the episode ends: observations, rewards, terminations, infos."""
    observation, info = env.reset(seed=seed, **reset)
    observations, rewards, terminations, infos = [observation], [], [], [info]
    for k in range(1000):
        observation, reward, terminated, truncated, info = env.step(actions[k % len(actions)])
        assert truncated is False
        observations.append(observation)
        rewards.append(reward)
        terminations.append(terminated)
        infos.append(info)
        if terminated:
            return observations, rewards, terminations, infos
    raise AssertionError("the episode did not end")


# ---------------------------------------------------------------------------------------------
# Gymnasium's checker


def caught(function, *args):
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        function(*args)
    return [str(w.message) for w in record]


@pytest.mark.parametrize("make", ENVS)
@pytest.mark.parametrize("time_in_observation", [False, True])
def test_check_env_passes_on_the_raw_environments(world, make, time_in_observation):
    env = make(world, CASE_1, initial=7, render_mode="ansi",
               time_in_observation=time_in_observation)
    messages = caught(check_env, env)
    # only: a raw environment has no spec, so the checker cannot remake it per render mode
    assert all("not having a spec" in message for message in messages), messages


@pytest.mark.parametrize("memory", ["fmdp", "tau"])
@pytest.mark.parametrize("time_in_observation", [False, True])
def test_check_env_passes_on_the_registered_environment(memory, time_in_observation):
    env = gymnasium.make(PAPER_GRID_ID, spec=CASE_2_H2, init="1.5,3.5", memory=memory,
                         time_in_observation=time_in_observation)
    assert caught(check_env, env.unwrapped) == []
    # and through make's own wrappers (the passive checker, order enforcing)
    messages = caught(check_env, env)
    assert all("different from the unwrapped" in message for message in messages), messages


# ---------------------------------------------------------------------------------------------
# Spaces


def test_spaces_of_case_study_1(world):
    # F-MDP: 36 cells x one flag of h + 1 = 2 values (G[0,1])
    flags = FlagMDPEnv(world, CASE_1, initial=7)
    assert flags.observation_space == gymnasium.spaces.Discrete(36 * 2)
    assert flags.action_space == gymnasium.spaces.Discrete(9)
    # τ-MDP, τ = 2: 36 one-state histories and every feasible pair of cells — a cell reaches
    # itself and its grid neighbours: 9 from the 16 inner cells, 6 from the 16 edge cells,
    # 4 from the 4 corners
    tau = TauMDPEnv(world, CASE_1, initial=7)
    assert tau.observation_space == gymnasium.spaces.Discrete(36 + 16 * 9 + 16 * 6 + 4 * 4)
    assert tau.action_space == gymnasium.spaces.Discrete(9)


def test_spaces_of_case_study_2_with_time(world):
    env = FlagMDPEnv(world, CASE_2_H2, initial=world.cell_of(1.5, 3.5),
                     time_in_observation=True)
    # two flags of h + 1 = 3 values; T = 12 + 2 = 14, so t takes 15 values
    assert env.observation_space == gymnasium.spaces.Dict(
        {"state": gymnasium.spaces.Discrete(36 * 3 * 3), "t": gymnasium.spaces.Discrete(15)}
    )
    observation, info = env.reset(seed=0)
    assert observation == {"state": world.cell_of(1.5, 3.5) * 9, "t": 0}
    observation, *_ = env.step(8)  # stay
    assert observation["t"] == 1 and info["t"] == 0


def test_a_prebuilt_product_is_used_as_it_is(world):
    fmdp = FlagMDP(world, CASE_1)
    assert FlagMDPEnv(fmdp, initial=7).product is fmdp
    tau = TauMDP(world, CASE_1)
    assert TauMDPEnv(tau, initial=7).product is tau
    with pytest.raises(EnvError, match="expected None with a prebuilt FlagMDP"):
        FlagMDPEnv(fmdp, CASE_1)
    with pytest.raises(EnvError, match="expected an MDP or a TauMDP, got FlagMDP"):
        TauMDPEnv(fmdp)
    with pytest.raises(EnvError, match="expected a formula"):
        FlagMDPEnv(world, initial=7)


# ---------------------------------------------------------------------------------------------
# Termination and rewards on a chain walked to the right: x_t = t


@pytest.mark.parametrize("make", ENVS)
def test_outer_f_accepts_at_the_first_satisfied_window(make):
    beta = 2.0
    env = make(chain(), "F[0,3] G[0,0] x > 1.5", beta=beta)
    observations, rewards, terminations, infos = episode(env, [0])
    # windows t = 0 … 3 test x_t > 1.5: first satisfied at t = 2, so three steps
    assert terminations == [False, False, True]
    assert rewards == [1.0, 1.0, math.exp(beta)]  # e^(β·0), e^(β·0), e^(β·1)
    assert [info["t"] for info in infos] == [0, 1, 2, 2]
    assert infos[-1]["decided"] and infos[-1]["satisfied"]
    assert [info["decided"] for info in infos[:-1]] == [False] * 3
    assert all("satisfied" not in info for info in infos[:-1])
    # the ending step does not move: its observation is the state that decided
    assert observations[-1] == observations[-2] and infos[-1]["mdp_state"] == 2


@pytest.mark.parametrize("make", ENVS)
def test_outer_g_rejects_at_the_first_unsatisfied_window(make):
    beta = 2.0
    env = make(chain(), "G[0,3] F[0,0] x < 1.5", beta=beta)
    _, rewards, terminations, infos = episode(env, [0])
    assert terminations == [False, False, True]
    assert rewards == [-math.exp(-beta), -math.exp(-beta), -1.0]
    assert infos[-1]["decided"] and not infos[-1]["satisfied"]


@pytest.mark.parametrize("make", ENVS)
@pytest.mark.parametrize(
    "spec, satisfied",
    [("F[0,3] G[0,0] x > 10", False), ("G[0,3] G[0,0] x > -1", True),
     ("F[0,3] G[0,0] x > 2.5", True), ("G[0,3] G[0,0] x < 2.5", False)],
)
def test_t_equal_to_T_ends_the_episode(make, spec, satisfied):
    # T = 3: the episode makes the steps t = 0 … 3; the last window decides what is left
    _, rewards, terminations, infos = episode(make(chain(), spec, reward="count"), [0])
    assert terminations == [False, False, False, True]
    assert infos[-1]["t"] == 3 and infos[-1]["decided"]
    assert infos[-1]["satisfied"] is satisfied
    # count reward: sat at every window time
    threshold = float(spec.split()[-1])
    expected = [float(x > threshold if ">" in spec else x < threshold) for x in range(4)]
    assert rewards == expected


@pytest.mark.parametrize("make", ENVS)
def test_no_reward_before_the_first_window(make):
    beta = 3.0
    # H = 1, T = 3, windows t = 2, 3; window 2 is (x_1, x_2) = (1, 2), both > 0.5
    _, rewards, terminations, infos = episode(make(chain(), "F[1,2] G[0,1] x > 0.5", beta=beta),
                                              [0])
    assert rewards == [0.0, 0.0, math.exp(beta)]
    assert terminations == [False, False, True]
    assert [info["window"] for info in infos] == [False, False, True, True]


@pytest.mark.parametrize("make", ENVS)
def test_without_terminate_on_decision_every_episode_runs_to_T(make):
    env = make(chain(), "F[0,3] G[0,0] x > 0.5", beta=1.0, terminate_on_decision=False)
    _, rewards, terminations, infos = episode(env, [0])
    assert terminations == [False, False, False, True]
    # decided at t = 1 (x_1 = 1), and every window still pays, as in the kernel
    assert rewards == [1.0, math.e, math.e, math.e]
    assert [info["decided"] for info in infos] == [False, False, True, True, True]
    assert all(info["satisfied"] for info in infos[2:])


def test_a_misaligned_formula_is_decided_by_the_true_windows():
    # H = 1; window t (t = 1, 2) holds iff x_{t−1} < 0.5 (F[0,0] at time t − 1), so Φ holds
    # at window 1 (x_0 = 0). The paper's flags test x_t instead: never satisfied here.
    spec, beta = "F[0,1] (F[0,0] x < 0.5 & G[0,1] x > -1)", 2.0
    flags = FlagMDPEnv(chain(3), spec, beta=beta)
    assert not flags.product.is_exact
    _, rewards, terminations, infos = episode(flags, [0])
    assert terminations == [False, True]
    assert infos[-1]["satisfied"] is True
    assert rewards == [0.0, 1.0]  # e^(β · flag sat), the kernel's reward, and flag sat = 0
    # the τ-MDP sees the window itself
    _, rewards, terminations, infos = episode(TauMDPEnv(chain(3), spec, beta=beta), [0])
    assert terminations == [False, True] and infos[-1]["satisfied"] is True
    assert rewards == [0.0, math.exp(beta)]


# ---------------------------------------------------------------------------------------------
# Rewards and verdicts on the grid, recomputed from the cells


def cell(world, s):
    return s % world.nx, s // world.nx


def case_1_windows(world, states):
    """Window t ∈ [1, 7]: G[0,1] (x>4 & y>4) at t − 1: s_{t−1}, s_t in the top-right 2 x 2."""
    inside = [cell(world, s)[0] >= 4 and cell(world, s)[1] >= 4 for s in states]
    return {t: inside[t - 1] and inside[t] for t in range(1, 8) if t < len(states)}


def case_2_windows(world, states):
    """Window t ∈ [2, 14]: cell (1, 3) and cell (2, 2) both among s_{t−2}, s_{t−1}, s_t."""
    cells = [cell(world, s) for s in states]
    return {
        t: (1, 3) in cells[t - 2 : t + 1] and (2, 2) in cells[t - 2 : t + 1]
        for t in range(2, 15)
        if t < len(cells)
    }


@pytest.mark.parametrize("make", ENVS)
@pytest.mark.parametrize(
    "spec, start, plan, windows, outer",
    [(CASE_1, (3.5, 3.5), [7, 8], case_1_windows, "F"),
     (CASE_2_H2, (1.5, 3.5), [5, 1], case_2_windows, "G")],
)
@pytest.mark.parametrize("reward", ["paper", "count"])
def test_rewards_and_verdicts_follow_design_section_1(world, make, spec, start, plan, windows,
                                                      outer, reward):
    beta = 0.7
    T = 7 if outer == "F" else 14
    rng = np.random.default_rng(3)
    full = make(world, spec, beta=beta, initial=world.cell_of(*start), reward=reward,
                terminate_on_decision=False)
    early = make(world, spec, beta=beta, initial=world.cell_of(*start), reward=reward)
    outcomes = set()
    for seed in range(60):
        # the plan (NE then stay / SE, NW, … between A and B), each step replaced by a
        # random action with probability 0.15
        actions = [plan[min(t, len(plan) - 1)] if outer == "F" else plan[t % 2]
                   for t in range(T + 1)]
        actions = [int(rng.integers(9)) if rng.random() < 0.15 else a for a in actions]
        _, rewards, _, infos = episode(full, actions, seed=seed)
        states = [info["mdp_state"] for info in infos[: T + 1]]
        assert len(rewards) == T + 1
        assert [info["t"] for info in infos[: T + 1]] == list(range(T + 1))
        sat = windows(world, states)
        assert len(sat) == (7 if outer == "F" else 13)
        for t in range(T + 1):
            if t not in sat:
                expected = 0.0
            elif reward == "count":
                expected = float(sat[t])
            elif outer == "F":
                expected = math.exp(beta * sat[t])
            else:
                expected = -math.exp(-beta * sat[t])
            assert rewards[t] == pytest.approx(expected, rel=1e-15)
        holds = any(sat.values()) if outer == "F" else all(sat.values())
        assert infos[-1]["satisfied"] is holds
        outcomes.add(holds)
        # the same draws, stopped at the decision: the first deciding window
        deciding = [t for t in sorted(sat) if sat[t] == (outer == "F")]
        decided_at = deciding[0] if deciding else T
        _, early_rewards, _, early_infos = episode(early, actions, seed=seed)
        assert len(early_rewards) == decided_at + 1
        assert early_rewards == rewards[: decided_at + 1]
        assert early_infos[-1]["satisfied"] is holds and early_infos[-1]["t"] == decided_at
    assert outcomes == {True, False}  # both verdicts were exercised


@pytest.mark.parametrize("product_type", [FlagMDP, TauMDP])
@pytest.mark.parametrize("spec", [CASE_1, CASE_2_H2])
@pytest.mark.parametrize("reward", ["paper", "count"])
def test_the_reward_table_is_the_kernels(world, product_type, spec, reward):
    product = product_type(world, spec)
    env = (FlagMDPEnv if product_type is FlagMDP else TauMDPEnv)(product, beta=1.5, initial=7,
                                                                reward=reward)
    tables = build_tables(product, reward, 1.5)
    assert np.array_equal(env._reward, tables.reward)
    assert np.array_equal(env._window, tables.reward_on.astype(bool))


@pytest.mark.parametrize("make, product_type", [(FlagMDPEnv, FlagMDP), (TauMDPEnv, TauMDP)])
def test_returns_are_the_kernels_in_distribution(world, make, product_type):
    # uniformly random actions (ε = 1) from inside case study 1's target: the kernel's
    # per-episode returns and the environment's (run to T) have the same distribution
    start, episodes = world.cell_of(4.5, 4.5), 3000
    kernel = q_learning(product_type(world, CASE_1), episodes, beta=1.0, epsilon=1.0,
                        seed=2, initial=start, reward="count", progress=False, compiled=False)
    env = make(world, CASE_1, beta=1.0, initial=start, reward="count",
               terminate_on_decision=False)
    env.reset(seed=2)
    env.action_space.seed(2)
    returns = []
    for _ in range(episodes):
        env.reset()
        total, terminated = 0.0, False
        while not terminated:
            _, reward, terminated, _, _ = env.step(env.action_space.sample())
            total += reward
        returns.append(total)
    ours, theirs = np.array(returns), np.asarray(kernel.returns)
    assert set(np.unique(ours)) <= set(range(8)) and set(np.unique(theirs)) <= set(range(8))
    for value in range(8):  # each count's frequency, within 5 standard errors
        p, q = np.mean(ours == value), np.mean(theirs == value)
        pooled = (p + q) / 2
        assert abs(p - q) <= 5 * math.sqrt(2 * pooled * (1 - pooled) / episodes) + 1e-12
    assert abs(ours.mean() - theirs.mean()) <= 5 * math.sqrt(
        (ours.var() + theirs.var()) / episodes
    )


# ---------------------------------------------------------------------------------------------
# Seeds, options, errors


def trajectory(env, seed, actions):
    observations, rewards, _, infos = episode(env, actions, seed=seed)
    return observations, rewards, [info["mdp_state"] for info in infos]


@pytest.mark.parametrize("memory", ["fmdp", "tau"])
def test_the_same_seed_gives_the_same_trajectory(memory):
    actions = [7, 7, 6, 0, 5, 1, 8, 3]
    make = lambda: gymnasium.make(PAPER_GRID_ID, spec=CASE_2_H2, init="1.5,3.5",
                                  memory=memory, terminate_on_decision=False)
    first, second = make(), make()
    assert trajectory(first, 11, actions) == trajectory(second, 11, actions)
    assert trajectory(first, 11, actions) == trajectory(first, 11, actions)
    # with 15 slipping moves, other seeds give other paths
    others = {tuple(trajectory(first, seed, actions)[2]) for seed in range(20)}
    assert len(others) > 1


def test_reset_options_choose_the_initial_state(world):
    env = FlagMDPEnv(world, CASE_1, initial=7)
    observation, info = env.reset(seed=0, options={"initial": 20})
    assert info["mdp_state"] == 20 and observation == 20 * 2
    observation, info = env.reset()  # the option was for that episode only
    assert info["mdp_state"] == 7
    with pytest.raises(ModelError, match="out of range"):
        env.reset(options={"initial": 36})
    with pytest.raises(EnvError, match="expected only 'initial'"):
        env.reset(options={"start": 3})


def test_calls_out_of_order_and_bad_actions_are_refused(world):
    env = TauMDPEnv(chain(), "F[0,1] G[0,0] x > 0.5")
    with pytest.raises(EnvError, match="call reset"):
        env.step(0)
    env.reset(seed=0)
    for action in (2, -1, 0.0, True, "right"):
        with pytest.raises(EnvError, match=r"expected an integer in 0\.\.1"):
            env.step(action)
    env.step(np.int64(0))
    env.step(np.array(0))
    with pytest.raises(EnvError, match="has ended"):
        env.step(0)


@pytest.mark.parametrize(
    "options, message",
    [({"beta": 0.0}, "positive finite"), ({"beta": math.inf}, "positive finite"),
     ({"beta": 800.0}, "overflows"), ({"reward": "log"}, "expected one of"),
     ({"render_mode": "human"}, "render_mode"), ({"time_in_observation": 1}, "True or False")],
)
def test_bad_arguments_are_refused(world, options, message):
    with pytest.raises(EnvError, match=message):
        FlagMDPEnv(world, CASE_1, initial=7, **options)


def test_count_reward_takes_any_beta(world):
    env = FlagMDPEnv(world, CASE_1, initial=7, beta=800.0, reward="count")
    assert env.reset(seed=0)[1]["t"] == 0


# ---------------------------------------------------------------------------------------------
# Registration


def test_registration_is_idempotent_and_sets_no_time_limit():
    before = gymnasium.spec(PAPER_GRID_ID)
    assert caught(register_envs) == []
    assert gymnasium.spec(PAPER_GRID_ID) is before
    assert before.max_episode_steps is None
    env = gymnasium.make(PAPER_GRID_ID)
    wrapper = env
    while wrapper is not env.unwrapped:
        assert not isinstance(wrapper, gymnasium.wrappers.TimeLimit)
        wrapper = wrapper.env
    # the defaults: case study 1 from (1.5, 1.5) on the F-MDP
    assert isinstance(env.unwrapped, FlagMDPEnv)
    assert env.unwrapped.initial == 1 * 6 + 1 and env.unwrapped.horizon == 7


@pytest.mark.parametrize(
    "init, state", [("4.5,0.5", 4), ("10", 10), (10, 10), ((1.5, 2.5), 2 * 5 + 1)]
)
def test_the_initial_cell_is_an_index_or_a_point(init, state):
    env = gymnasium.make(PAPER_GRID_ID, init=init, nx=5, ny=4)
    assert env.unwrapped.initial == state
    assert env.unwrapped.observation_space.n == 5 * 4 * 2


def test_bad_registered_arguments_are_refused():
    with pytest.raises(EnvError, match="memory"):
        gymnasium.make(PAPER_GRID_ID, memory="exact")
    with pytest.raises(EnvError, match="init"):
        gymnasium.make(PAPER_GRID_ID, init="a,b")
    with pytest.raises(ModelError, match="edge between cells"):
        gymnasium.make(PAPER_GRID_ID, init="2,1.5")


# ---------------------------------------------------------------------------------------------
# Rendering


def test_ansi_rendering_draws_the_grid(world):
    env = FlagMDPEnv(world, CASE_2_H2, initial=world.cell_of(0.5, 0.5), render_mode="ansi")
    env.reset(seed=0)
    lines = env.render().splitlines()
    assert lines[0].startswith("t 0/14  cell (0, 0)")
    grid = [line.split(" ") for line in lines[1:7]]
    assert all(len(row) == 6 for row in grid)
    # top line is row 5; the agent at (0, 0) bottom left; A at (1, 3), B at (2, 2)
    assert grid[5][0] == "@" and grid[5 - 3][1] == "A" and grid[5 - 2][2] == "B"
    assert sum(row.count(".") for row in grid) == 36 - 3


def test_ansi_rendering_of_a_plain_model_is_one_line():
    env = TauMDPEnv(chain(), "F[1,2] G[0,1] x > 0.5", render_mode="ansi")  # τ = 2
    env.reset(seed=0)
    env.step(0)
    text = env.render()
    assert text.count("\n") == 1
    assert text.startswith("t 1/3  state 1  history (0, 1)") and "undecided" in text
    with pytest.warns(UserWarning, match="no render_mode"):
        assert FlagMDPEnv(chain(), "F[0,1] G[0,0] x > 0.5").render() is None


# ---------------------------------------------------------------------------------------------
# Learning through the environment, judged exactly


def test_q_learning_through_the_env_approaches_the_exact_optimum(world):
    """Tabular Q-learning by env.reset/step alone, on case study 2 with h = 2 from cell A."""
    start = world.cell_of(1.5, 3.5)
    env = FlagMDPEnv(world, CASE_2_H2, beta=50.0, initial=start)
    S, M = env.product.shape
    A = env.action_space.n
    rng = np.random.default_rng(0)
    Q = np.zeros((env.observation_space.n, A))
    visits = np.zeros_like(Q)
    budget, steps = 20_000, 0
    env.reset(seed=0)
    while steps < budget:
        x, _ = env.reset()
        epsilon = max(0.1, 1.0 - steps / (0.5 * budget))
        terminated = False
        while not terminated:
            a = int(rng.integers(A)) if rng.random() < epsilon else int(np.argmax(Q[x]))
            y, r, terminated, truncated, _ = env.step(a)
            assert not truncated
            target = r if terminated else r + Q[y].max()
            visits[x, a] += 1
            Q[x, a] += (target - Q[x, a]) / visits[x, a] ** 0.6
            x, steps = y, steps + 1
    policy = Policy("flags", Q.argmax(1).reshape(S, M))
    learned = satisfaction_probability(world, CASE_2_H2, policy, start)
    best = max_satisfaction(world, CASE_2_H2, start).probability
    assert learned <= best + 1e-12
    assert learned >= best - 0.05

    # the environment's verdicts under that policy: a binomial sample of Pr = learned
    episodes, satisfied = 3000, 0
    env.reset(seed=1)
    for _ in range(episodes):
        x, info = env.reset()
        terminated = False
        while not terminated:
            s, m = divmod(x, M)
            assert s == info["mdp_state"]
            x, _, terminated, _, info = env.step(policy.action(info["t"], s, m))
        satisfied += info["satisfied"]
    spread = 4.5 * math.sqrt(learned * (1 - learned) / episodes)
    assert abs(satisfied / episodes - learned) <= spread


# ---------------------------------------------------------------------------------------------
# Disabled actions: the action mask (docs/semantics.md, "Enabled actions")

# a chain walked right by "go", "stay" stays; the last state offers only "stay"
LINE = MDP([[[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]],
            [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]],
           {"x": [0.0, 1.0, 2.0, 3.0]}, actions=["go", "stay"], initial=0)
LINE_SPEC = "F[0,5] G[0,1] x > 2.5"


@pytest.mark.parametrize("make", ENVS)
def test_check_env_passes_with_action_masks(make):
    env = make(LINE, LINE_SPEC, render_mode="ansi")
    messages = caught(check_env, env)
    assert all("not having a spec" in message for message in messages), messages


@pytest.mark.parametrize("make", ENVS)
def test_the_mask_follows_gymnasiums_convention_and_an_agent_can_sample_by_it(make):
    env = make(LINE, LINE_SPEC, reward="count", terminate_on_decision=False)
    env.action_space.seed(0)
    masks_seen = set()
    for episode in range(20):
        _, info = env.reset(seed=episode)
        terminated = False
        while not terminated:
            mask = info["action_mask"]
            assert mask.dtype == np.int8 and mask.shape == (2,)
            np.testing.assert_array_equal(mask, LINE.enabled[info["mdp_state"]])
            masks_seen.add((info["mdp_state"], tuple(mask.tolist())))
            _, _, terminated, _, info = env.step(env.action_space.sample(mask=mask))
    # the last state was reached, and its mask offered "stay" alone
    assert (3, (0, 1)) in masks_seen and (0, (1, 1)) in masks_seen


@pytest.mark.parametrize("make", ENVS)
def test_a_disabled_action_is_refused_by_step(make):
    env = make(LINE, LINE_SPEC, terminate_on_decision=False)
    env.reset(seed=0)
    for _ in range(3):
        env.step(0)  # go, go, go: now in state 3
    with pytest.raises(
        EnvError,
        match=r"^step at t = 3: action 'go' is not enabled in state 3, expected one of 'stay' "
              r"\(info\['action_mask'\]\)$",
    ):
        env.step(0)
    env.step(1)  # the enabled one is taken
