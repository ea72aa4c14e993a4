"""Disabled actions on MDP × compiled monitor: the automaton learner and ``AutomatonEnv``.

The F-MDP/τ-MDP tests of tests/learn/test_qlearning.py ("Disabled actions") and tests/test_envs.py
("the action mask"), ported to :func:`~stlverify.learn.qlearning.q_learning_automaton`,
:func:`~stlverify.learn.qlearning.greedy_automaton_policy` and
:class:`~stlverify.envs.AutomatonEnv` (docs/semantics.md, "Enabled actions"):

- a disabled action's Q-value is −∞ from the start and only there;
- neither the greedy choice nor the ε-greedy one ever takes a disabled action (judged by the
  episodes' returns on a model where each action leads to its own state);
- ``step`` with a disabled action raises ``EnvError``, also when the monitor decides on that
  step and nothing moves;
- ``info["action_mask"]`` is the model's row of enabled actions, Gymnasium's int8.

The mask every check compares with is the one the model was built from (conftest's
:func:`masked_models`), not ``mdp.enabled``; the greedy choice is recomputed by a loop over the
enabled actions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import Tally, extra, masked_models
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.errors import EnvError
from stlverify.learn import Constant
from stlverify.learn.qlearning import greedy_automaton_policy, q_learning_automaton
from stlverify.mdp.model import MDP
from stlverify.product.automaton import AutomatonProduct
from stlverify.stl.ast import Predicate
from stlverify.strategies import bounded_formulas

PROPERTY = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TALLY = Tally()

#: Atoms that split conftest's valuations (x, y in {0, 1, 2}).
POOL = (
    Predicate.of({"x": 1}, ">", 0.5),
    Predicate.of({"x": 1}, ">", 1.5),
    Predicate.of({"y": 1}, "<", 0.5),
)


@st.composite
def masked_problems(draw):
    """``(mdp, mask, product)``: a masked model and any bounded formula over POOL."""
    P, valuations, s0, mask = draw(masked_models(n_states=(2, 4), n_actions=(2, 3)))
    mdp = MDP.from_dense(P, valuations, initial=s0)
    formula = draw(bounded_formulas(POOL, max_depth=3, max_horizon=4))
    return mdp, mask, AutomatonProduct(mdp, formula)


def product_mask(product, mask):
    """The mask per product state ``s · M + m``: the row of its MDP state."""
    return np.repeat(mask, product.shape[1], axis=0)


def restricted(mask, s):
    """State s offers some actions and not others."""
    return bool(mask[s].any() and not mask[s].all())


# ---------------------------------------------------------------------------------------------
# The learner


@PROPERTY
@given(masked_problems(), st.sampled_from([0.0, 0.3, 1.0]), st.integers(0, 2**32 - 1),
       st.booleans())
def test_the_learner_never_takes_a_disabled_action_and_its_q_value_stays_minus_infinity(
    problem, epsilon, seed, keep_trivial
):
    mdp, mask, product = problem
    options = {"epsilon": epsilon, "seed": seed, "learning_rate": Constant(0.5)}
    kernel = q_learning_automaton(product, 40, **options)
    twin = q_learning_automaton(product, 40, compiled=False, **options)
    assert np.array_equal(kernel.q, twin.q) and np.array_equal(kernel.returns, twin.returns)
    enabled = product_mask(product, mask)
    q = kernel.q
    # −∞ exactly where the action is disabled: never touched there, finite elsewhere (an
    # update from a disabled action would have turned −∞ into NaN or +∞)
    assert (np.isneginf(q) == ~enabled).all()
    assert np.isfinite(q[enabled]).all()
    # the greedy policy: the first best enabled action of each product state, by a loop
    S, M = product.shape
    for x in range(S * M):
        offered = np.flatnonzero(enabled[x])
        best = offered[np.argmax(q[x, offered])]
        assert kernel.policy.action(0, x // M, memory=x % M) == best
    # non-trivial: some choice is restricted and the learner told enabled actions apart
    TALLY.steer("learner", (~mask).any() and (mask.sum(axis=1) > 1).any()
                and np.ptp(q[enabled]) > 0, keep_trivial)


@PROPERTY
@given(masked_problems(), st.integers(0, 2**32 - 1), st.booleans())
def test_the_greedy_policy_picks_the_best_enabled_action_whatever_the_table(problem, seed,
                                                                            flat):
    _, mask, product = problem
    rng = np.random.default_rng(seed)
    enabled = product_mask(product, mask)
    q = rng.random((product.n_states, product.n_actions))
    q[~enabled] += 1.0  # a disabled action holds the largest value of its state
    q[rng.random(q.shape) < 0.2] = 0.0  # ties, among them with a disabled action
    policy = greedy_automaton_policy(product, q.ravel() if flat else q)
    S, M = product.shape
    for s in range(S):
        for m in range(M):
            row = q[s * M + m]
            offered = [a for a in range(product.n_actions) if mask[s, a]]
            best = max(row[a] for a in offered)
            first = next(a for a in offered if row[a] == best)  # ties: the lowest
            assert policy.action(0, s, memory=m) == first
    TALLY.record("greedy", any(restricted(mask, s) for s in range(S)))


def one_step_model(disabled):
    """Action a moves state 0 to state a (x = a); state 0 offers all but `disabled`; the other
    states are absorbing under every action."""
    A = 3
    P = np.zeros((A, A, A))
    for a in range(A):
        P[a, 0, a] = 1.0
        P[a, 1:, 1:] = np.eye(A - 1)
    P[disabled, 0] = 0.0
    return MDP.from_dense(P, {"x": np.arange(float(A))}, initial=0)


def test_the_greedy_choice_takes_the_enabled_action_a_table_of_zeros_ties_to():
    # action 0 is disabled in the start; ties go to the lowest action, so greedy (ε = 0) must
    # take action 1, which reaches x = 1: every episode satisfies F[0,1] (x > 0.5 & x < 1.5).
    # Were action 0 a candidate (its Q-value 0 like the others), the lowest would be it.
    product = AutomatonProduct(one_step_model(disabled=0), "F[0,1] (x > 0.5 & x < 1.5)")
    x0 = product.initial_state()
    m0 = int(product.decode(x0)[1])
    for compiled in (True, False):
        result = q_learning_automaton(product, 50, epsilon=0.0, seed=0, compiled=compiled)
        assert result.returns.tolist() == [1.0] * 50
        assert np.isneginf(result.q[x0, 0])
        assert result.policy.action(0, 0, memory=m0) == 1
    # and the greedy policy of an untrained table of zeros
    policy = greedy_automaton_policy(product, np.zeros((product.n_states, product.n_actions)))
    assert policy.action(0, 0, memory=m0) == 1


def test_with_epsilon_one_actions_are_uniform_among_the_enabled_ones():
    # state 0 offers actions 0 and 2 (action 1, to x = 1, is disabled): under ε = 1 an episode
    # reaches x = 2 half the time and x = 1 never
    N = 4000
    model = one_step_model(disabled=1)
    ones = q_learning_automaton(AutomatonProduct(model, "F[0,1] (x > 0.5 & x < 1.5)"), N,
                                epsilon=1.0, seed=3)
    assert ones.returns.sum() == 0
    twos = q_learning_automaton(AutomatonProduct(model, "F[0,1] x > 1.5"), N, epsilon=1.0,
                                seed=4)
    share = twos.returns.mean()
    assert abs(share - 1 / 2) < 5 * math.sqrt(0.25 / N)  # uniform over all three: 1/3


# ---------------------------------------------------------------------------------------------
# The environment

# a chain walked right by "go", "stay" stays; the last state offers only "stay"
LINE = MDP([[[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0]],
            [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]],
           {"x": [0.0, 1.0, 2.0, 3.0]}, actions=["go", "stay"], initial=0)
LINE_MASK = np.array([[True, True], [True, True], [True, True], [False, True]])
LINE_SPEC = "F[0,5] G[0,1] x > 2.5"  # accepted on the second read of state 3 in a row


@pytest.fixture(scope="module")
def gym():
    return extra("gymnasium")


def caught(function, *args):
    import warnings

    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        function(*args)
    return [str(record.message) for record in records]


def test_check_env_passes_with_action_masks(gym):
    from gymnasium.utils.env_checker import check_env

    from stlverify.envs import AutomatonEnv

    messages = caught(check_env, AutomatonEnv(LINE, LINE_SPEC, render_mode="ansi"))
    assert all("not having a spec" in message for message in messages), messages


def test_the_mask_follows_gymnasiums_convention_and_an_agent_can_sample_by_it(gym):
    from stlverify.envs import AutomatonEnv

    env = AutomatonEnv(LINE, LINE_SPEC)
    env.action_space.seed(0)
    masks_seen = set()
    for episode in range(50):
        _, info = env.reset(seed=episode)
        terminated = False
        while not terminated:
            mask = info["action_mask"]
            assert mask.dtype == np.int8 and mask.shape == (2,)
            np.testing.assert_array_equal(mask, LINE_MASK[info["mdp_state"]])
            masks_seen.add((info["mdp_state"], tuple(mask.tolist())))
            _, _, terminated, _, info = env.step(env.action_space.sample(mask=mask))
        np.testing.assert_array_equal(info["action_mask"], LINE_MASK[info["mdp_state"]])
    assert (3, (0, 1)) in masks_seen and (0, (1, 1)) in masks_seen


def test_a_disabled_action_is_refused_by_step(gym):
    from stlverify.envs import AutomatonEnv

    env = AutomatonEnv(LINE, LINE_SPEC)
    env.reset(seed=0)
    for _ in range(3):
        env.step(0)  # go, go, go: now in state 3
    with pytest.raises(
        EnvError,
        match=r"^step at t = 3: action 'go' is not enabled in state 3, expected one of 'stay' "
              r"\(info\['action_mask'\]\)$",
    ):
        env.step(0)
    _, _, _, _, info = env.step(1)  # the enabled one is taken
    assert info["t"] == 4 and info["mdp_state"] == 3


def test_a_disabled_action_is_refused_also_on_the_step_that_decides(gym):
    # from state 3 the monitor accepts F[0,2] x > 2.5 on reading s_0: that step moves
    # nothing, and still "go" is not state 3's to take
    from stlverify.envs import AutomatonEnv

    env = AutomatonEnv(LINE, "F[0,2] x > 2.5", initial=3)
    _, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [0, 1]
    with pytest.raises(EnvError, match=r"action 'go' is not enabled in state 3"):
        env.step(0)
    _, reward, terminated, _, info = env.step(1)
    assert (reward, terminated, info["satisfied"]) == (1.0, True, True)


@PROPERTY
@given(masked_problems(), st.integers(0, 2**32 - 1), st.integers(0, 3))
def test_every_disabled_action_is_refused_and_the_mask_is_the_models(gym, problem, seed,
                                                                    keep):
    from stlverify.envs import AutomatonEnv

    mdp, mask, product = problem
    env = AutomatonEnv(product)
    rng = np.random.default_rng(seed)
    _, info = env.reset(seed=seed)
    terminated, refused = False, 0
    while not terminated:
        s = info["mdp_state"]
        assert info["action_mask"].dtype == np.int8
        np.testing.assert_array_equal(info["action_mask"], mask[s].astype(np.int8))
        for a in np.flatnonzero(~mask[s]):
            with pytest.raises(EnvError, match=f"is not enabled in state {s}"):
                env.step(int(a))
            refused += 1
        _, _, terminated, _, after = env.step(int(rng.choice(np.flatnonzero(mask[s]))))
        assert after["t"] in (info["t"], info["t"] + 1)
        info = after
    # steered: an episode that never meets a disabled action is kept one draw in four (CI at
    # random hypothesis seeds drew 9/25 non-trivial ones against the 50 % asserted)
    TALLY.steer("environment", refused > 0, keep_trivial=keep == 0)


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial(request):
    TALLY.assert_ran(request, {
        "learner": test_the_learner_never_takes_a_disabled_action_and_its_q_value_stays_minus_infinity,
        "greedy": test_the_greedy_policy_picks_the_best_enabled_action_whatever_the_table,
        "environment": test_every_disabled_action_is_refused_and_the_mask_is_the_models,
    }, share=0.5)
