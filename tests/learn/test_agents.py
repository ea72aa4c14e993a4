"""Tests of black-box agents evaluated exactly (stlverify.learn.agents, Problem.probability(agent),
``stlverify evaluate --agent``).

An agent's value is checked by the sum over its trajectories, the agent asked along each
trajectory, one observation at a time, what the Gymnasium environment of stlverify.envs shows
it there (its reset, then its product's move to the trajectory's next state), each trajectory
judged by STL semantics.
A counting wrapper checks the once-per-layer calls; an agent that implements a policy is
checked to get that policy's value to the bit, also through a policy file on the command line.
"""

from __future__ import annotations

import json
import textwrap

import numpy as np
import pytest
from conftest import Tally, Verdicts
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from solve.histories import small_mdps

from stlverify.cli import main
from stlverify.errors import AgentError
from stlverify.learn import Linear
from stlverify.learn.agents import agent_policy, load_agent
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.problem import Problem

CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
CASE_2_H2 = "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3 & y>2 & y<3))"
TALLY = Tally()


class Counting:
    """An agent wrapper that counts its calls and keeps each batch."""

    def __init__(self, agent):
        self.agent, self.batches = agent, []

    def __call__(self, batch):
        self.batches.append(batch)
        return self.agent(batch)


def hashed_agent(seed, n_actions, time_in_observation=False):
    """A deterministic agent: the action a hash of the observation (and of t)."""

    def agent(batch):
        if time_in_observation:
            state, t = batch["state"], batch["t"]
        else:
            state, t = batch, np.zeros_like(batch)
        return (state * 7919 + t * 104729 + seed) % 1000003 % n_actions

    return agent


def environment_of(problem, observation):
    import stlverify.envs as envs

    if observation == "automaton":
        return envs.AutomatonEnv(problem.automaton_product, initial=problem.initial)
    if observation == "fmdp":
        return envs.FlagMDPEnv(problem.flag_mdp, initial=problem.initial, reward="count",
                               terminate_on_decision=False)
    return envs.TauMDPEnv(problem.tau_mdp, initial=problem.initial, reward="count",
                          terminate_on_decision=False)


def value_by_trajectories(problem, agent, observation, time_in_observation=False):
    """Σ over trajectories of P × [trajectory ⊨ Φ], the agent asked one observation at a time:
    the environment's first observation (its reset), then the observation its product moves to
    on the trajectory's next state (what its step shows after that move)."""
    mdp, T = problem.model, problem.horizon
    P = mdp.to_dense()
    verdict = Verdicts(problem.formula, {k: np.asarray(v, float) for k, v in mdp.signal.items()})
    env = environment_of(problem, observation)
    total = 0.0

    def ask(state_obs, t):
        batch = np.array([state_obs], np.int64)
        if time_in_observation:
            batch = {"state": batch, "t": np.array([t], np.int64)}
        return int(np.asarray(agent(batch)).ravel()[0])

    def walk(history, obs, probability):
        nonlocal total
        t = len(history) - 1
        if t == T:
            total += probability * float(verdict(history))
            return
        s = history[-1]
        action = ask(obs, t)
        for s2 in np.flatnonzero(P[action, s]):
            walk((*history, int(s2)), next_observation(env, observation, history, obs, int(s2)),
                 probability * P[action, s, s2])

    obs, _ = env.reset(seed=0)
    walk((problem.initial,), int(obs), 1.0)
    return total


def next_observation(env, observation, history, obs, s2):
    """The observation after moving from the history's last state to s2, as the product
    the environment steps on computes it (its successor of obs that lies on MDP state s2)."""
    product = env.unwrapped.product
    if observation == "tau":
        indptr, targets = product.successors(np.array([obs]))
        return int(targets[np.flatnonzero(product.last[targets] == s2)[0]])
    M = product.shape[1]
    s, m = divmod(obs, M)
    if observation == "automaton":
        return s2 * M + int(product.after_reading(s, m))
    return s2 * M + int(product.next_monitor[product.labelling.class_of[s], m])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_mdps(), st.sampled_from(["x > 1 U[0,2] y > 0.5", "G[0,2] F[0,1] x >= 3",
                                      "!F[0,2] y > 0.5 & F[0,3] x > 1"]),
       st.integers(0, 1000), st.booleans(), st.booleans())
def test_an_agent_on_the_compiled_monitor_is_its_trajectory_sum(mdp, spec, seed, timed,
                                                                 keep_trivial):
    problem = Problem(mdp, spec)
    agent = hashed_agent(seed, mdp.n_actions, timed)
    exact = problem.probability(agent, observation="automaton", time_in_observation=timed)
    assert exact == pytest.approx(
        value_by_trajectories(problem, agent, "automaton", timed), abs=1e-12)
    TALLY.steer("automaton agent", 1e-9 < exact < 1 - 1e-9, keep_trivial)


@st.composite
def _fragment_agent_cases(draw, kind):
    # steered: of up to 6 draws, the first whose agent's value is strictly between 0 and 1
    # (τ agents on these small models are mostly trivial; the tally asserts the share seen)
    for _ in range(6):
        mdp = draw(small_mdps())
        spec = draw(st.sampled_from(["F[0,2] G[0,1] x > 1", "G[0,2] F[0,1] y > 0.5",
                                     "F[0,3] (G[0,1] x >= 3 | F[0,1] y > 0.5)"]))
        seed = draw(st.integers(0, 1000))
        value = Problem(mdp, spec).probability(hashed_agent(seed, mdp.n_actions),
                                               observation=kind)
        if 1e-9 < value < 1 - 1e-9:
            break
    return mdp, spec, seed


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["fmdp", "tau"]).flatmap(
    lambda kind: st.tuples(_fragment_agent_cases(kind), st.just(kind))), st.booleans())
def test_an_agent_on_the_fmdp_or_the_tau_mdp_is_its_trajectory_sum(case, keep_trivial):
    (mdp, spec, seed), kind = case
    problem = Problem(mdp, spec)
    agent = hashed_agent(seed, mdp.n_actions)
    exact = problem.probability(agent, observation=kind)
    assert exact == pytest.approx(value_by_trajectories(problem, agent, kind), abs=1e-12)
    TALLY.steer(f"{kind} agent", 1e-9 < exact < 1 - 1e-9, keep_trivial)


def test_the_agents_were_not_trivial():
    TALLY.assert_share(0.3)


@pytest.mark.parametrize("timed", [False, True])
def test_the_agent_is_called_once_per_layer_on_distinct_observations(timed):
    world = GridWorld(6, 6)
    problem = Problem(world, CASE_2_H2, world.cell_of(1.5, 1.5))
    table = problem.q_learning(2000, beta=50, learning_rate=0.1, seed=1).policy.actions.ravel()
    counting = Counting(lambda batch: table[batch["state"] if timed else batch])
    followed = agent_policy(problem, counting, time_in_observation=timed)
    assert followed.calls == len(counting.batches) <= problem.horizon
    assert followed.calls == sum(size > 0 for size in followed.layer_sizes)
    for t, batch in enumerate(counting.batches):
        states = batch["state"] if timed else batch
        assert states.dtype == np.int64 and states.ndim == 1
        assert len(np.unique(states)) == len(states)
        if timed:
            assert batch["t"].tolist() == [t] * len(states)
    sizes = [len(batch["state"] if timed else batch) for batch in counting.batches]
    assert sizes[0] == 1 and max(sizes) > 10  # the initial state alone, then more
    assert followed.observations == sum(sizes)


@pytest.mark.parametrize(("on", "spec", "seed"), [
    ("fmdp", CASE_2_H2, 1), ("tau", CASE_1, 2),
    ("automaton", "G[0,8] (x > 3 -> F[0,2] y > 3)", 1),
    ("fmdp", "F[0,8] (G[0,2] x > 3 & F[0,1] y > 2)", 1),  # misaligned: judged jointly
])
def test_an_agent_gets_exactly_the_value_of_the_policy_it_implements(on, spec, seed):
    world = GridWorld(6, 6)
    problem = Problem(world, spec, world.cell_of(1.5, 1.5))
    learned = problem.q_learning(2000, beta=None if on == "automaton" else 50, on=on,
                                 learning_rate=0.1, epsilon=Linear(1.0, 0.05), seed=seed)
    table = learned.policy.actions.ravel()
    value = problem.probability(lambda batch: table[batch], observation=on)
    assert value == problem.probability(learned.policy)  # to the bit
    assert 0.05 < value  # something was learned


def test_a_disabled_or_out_of_range_action_and_a_bad_shape_are_refused():
    # state 0 offers only action 1
    P = np.zeros((2, 2, 2))
    P[1, 0, 1] = 1.0
    P[:, 1, 1] = 1.0
    mdp = MDP.from_dense(P, {"x": [0.0, 2.0]}, initial=0)
    problem = Problem(mdp, "F[0,2] x > 1")
    assert problem.probability(lambda batch: np.ones(len(batch), np.int64)) == 1.0
    cases = [
        (lambda batch: np.zeros(len(batch), np.int64), "not enabled"),
        (lambda batch: np.full(len(batch), 2), "out of range 0..1"),
        (lambda batch: np.ones((len(batch), 3), int), "shape"),
        (lambda batch: np.ones(len(batch)), "integer actions"),
        (lambda batch: (np.ones(len(batch), int), None), "predict"),
        (lambda batch: 1 / 0, "ZeroDivisionError"),
    ]
    for agent, message in cases:
        with pytest.raises(AgentError, match=message):
            problem.probability(agent)
    with pytest.raises(AgentError, match="observation"):
        problem.probability(lambda batch: batch, observation="fmdp")  # outside the fragment


def test_load_agent_refuses_bad_specs(tmp_path, monkeypatch):
    (tmp_path / "broken_agent.py").write_text("raise RuntimeError('no weights')\n")
    (tmp_path / "plain.py").write_text("number = 3\ndef act(batch):\n    return batch\n")
    monkeypatch.chdir(tmp_path)
    assert load_agent("plain:act")(np.arange(2)).tolist() == [0, 1]
    assert load_agent(str(tmp_path / "plain.py") + ":act")(np.arange(1)).tolist() == [0]
    for spec, message in [("plain", "module:callable"), ("plain:", "module:callable"),
                          (":act", "module:callable"), ("plain:1x", "module:callable"),
                          ("not a module:act", "neither a module"),
                          ("missing_module_xyz:act", "no module named"),
                          ("broken_agent:act", "RuntimeError: no weights"),
                          ("plain:nothing", "no attribute 'nothing'"),
                          ("plain:number", "not a callable"),
                          (str(tmp_path / "none.py") + ":act", "not a file")]:
        with pytest.raises(AgentError, match=message):
            load_agent(spec)


# ---------------------------------------------------------------------------------------------
# The command line


def run(argv, capsys):
    status = main(argv)
    out, err = capsys.readouterr()
    return status, out, err


GRID = ["--grid", "6x6", "--init", "1.5,1.5"]


def test_evaluate_agent_equals_evaluate_policy_to_the_bit(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    status, out, _ = run(["learn", "--spec", CASE_2_H2, *GRID, "--episodes", "600", "--beta",
                          "50", "--seed", "2", "--learning-rate", "0.1", "--policy",
                          "learned.json", "--json"], capsys)
    assert status == 0
    learned = json.loads(out)
    # the agent: the same Q-learning rerun in the agent's module, its greedy table looked up
    (tmp_path / "greedy_agent.py").write_text(textwrap.dedent(f"""
        from stlverify import GridWorld, Problem
        world = GridWorld(6, 6)
        problem = Problem(world, {CASE_2_H2!r}, world.cell_of(1.5, 1.5))
        table = problem.q_learning(600, beta=50, learning_rate=0.1, epsilon=0.1,
                                   seed=2).policy.actions.ravel()
        def act(batch):
            return table[batch]
    """))
    status, out, _ = run(["evaluate", "--spec", CASE_2_H2, *GRID, "--agent",
                          "greedy_agent:act", "--json"], capsys)
    assert status == 0
    by_agent = json.loads(out)
    status, out, _ = run(["evaluate", "--spec", CASE_2_H2, *GRID, "--policy", "learned.json",
                          "--json"], capsys)
    by_file = json.loads(out)
    assert by_agent["probability"] == by_file["probability"] == learned["pr_exact"]
    assert 0 < by_agent["probability"] and by_agent["agent_calls"] <= 14


@pytest.mark.parametrize(("source", "message"), [
    ("def act(batch):\n    return batch * 0 + 99\n", "out of range"),
    ("def act(batch):\n    return batch[:, None].repeat(2, 1)\n", "shape"),
    ("import not_installed_package_xyz\n", "failed: ModuleNotFoundError"),
    ("act = 3\n", "not a callable"),
])
def test_evaluate_agent_errors_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch, source,
                                                       message):
    monkeypatch.chdir(tmp_path)
    name = f"user_agent_{abs(hash(source))}"  # a module imported once stays in sys.modules
    (tmp_path / f"{name}.py").write_text(source)
    status, out, err = run(["evaluate", "--spec", CASE_1, *GRID, "--agent", f"{name}:act"],
                           capsys)
    assert status == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and message in err


def test_evaluate_needs_a_policy_or_an_agent(capsys):
    status, _, err = run(["evaluate", "--spec", CASE_1, *GRID], capsys)
    assert status == 2 and "--policy" in err
    status, _, err = run(["evaluate", "--spec", CASE_1, *GRID, "--policy", "p.json",
                          "--observation", "tau"], capsys)
    assert status == 2 and "--agent" in err
