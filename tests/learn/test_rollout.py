"""Tests of stlverify.learn.rollout against exact probabilities, plain replays and STL semantics.

The references are independent of the code under test: exact probabilities come from
backward induction (:func:`stlverify.solve.satisfaction_probability`) and, on a four-state
chain, from enumerating every trajectory by hand; the memory a policy reads along a trajectory
is recomputed with the paper's flag rules written out here (docs/semantics.md, "Flags
(F-MDP)"), ``ExactMonitor.run`` (tested in tests/monitors) or a τ-history looked up by its
states; trajectories are replayed with a plain per-trajectory loop; verdicts come from
``satisfies`` one trajectory at a time; interval end points from their textbook formulas.
"""

import math

import numpy as np
import pytest
from scipy.stats import beta as beta_distribution
from scipy.stats import binom, binomtest, norm

from stlverify.errors import StlVerifyError
from stlverify.learn.rollout import RolloutError, RolloutResult, rollout, sample_trajectory
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor
from stlverify.policy import Policy, PolicyError
from stlverify.product import FlagMDP, TauMDP, as_decomposition, exact_product
from stlverify.solve import max_satisfaction, min_satisfaction, satisfaction_probability
from stlverify.stl.semantics import satisfies

CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
A = "(x>1 & x<2 & y>3 & y<4)"
B = "(x>2 & x<3 & y>2 & y<3)"


def case_2(h):
    return f"G[0,12] (F[0,{h}] {A} & F[0,{h}] {B})"


# a small instance for the coverage study: a 4-state chain, x = state index; action "a" moves
# up with 0.5, "b" moves up with 0.3 and falls back to 0 with 0.2
CHAIN_SPEC = "F[0,2] (F[0,2] x > 2.5 & G[0,2] x > 0.5)"


def make_chain():
    P = np.zeros((2, 4, 4))
    for s in range(4):
        up = min(s + 1, 3)
        P[0, s, up] += 0.5
        P[0, s, s] += 0.5
        P[1, s, up] += 0.3
        P[1, s, 0] += 0.2
        P[1, s, s] += 0.5
    return MDP.from_dense(P, {"x": np.arange(4.0)}, actions=["a", "b"], initial=0)


@pytest.fixture(scope="module")
def world():
    return GridWorld(6, 6)


@pytest.fixture(scope="module")
def chain():
    return make_chain()


# ---------------------------------------------------------------------------------------------
# References written out from the definitions


def signal_of(mdp, path):
    return {name: np.asarray(values)[np.asarray(path)] for name, values in mdp.signal.items()}


def labels_of(mdp, decomposition, path):
    """``labels[t, i]``: whether state ``path[t]`` satisfies ϕ_i, by ``satisfies``."""
    return np.array(
        [
            [satisfies(sub.state_formula, signal_of(mdp, [s])) for sub in decomposition.subformulas]
            for s in path
        ],
        dtype=bool,
    ).reshape(len(path), len(decomposition.subformulas))


def flag_index(decomposition, labels):
    """The paper's flags after the states ``labels[:-1]``, encoded as FlagMonitor encodes them."""
    sizes = [sub.d + 1 for sub in decomposition.subformulas]
    flags = [0] * len(sizes)
    for label in labels[:-1]:
        for i, sub in enumerate(decomposition.subformulas):
            h = sub.d
            if sub.operator == "F":
                flags[i] = h if label[i] else max(flags[i] - 1, 0)
            else:
                flags[i] = min(flags[i] + 1, h) if label[i] else 0
    return int(np.ravel_multi_index(flags, sizes)) if sizes else 0


def memory_of(mdp, decomposition, policy, path, tau=None):
    """What `policy` reads at the last state of `path` (flags, exact monitor, or history)."""
    labels = labels_of(mdp, decomposition, path)
    if policy.memory == "flags":
        return flag_index(decomposition, labels)
    if policy.memory == "exact":
        return int(ExactMonitor(decomposition).run(labels)[0][-1])
    window = path[-tau.tau:]
    return int(tau.histories.index([window])[0])


def action_of(mdp, decomposition, policy, path, tau=None):
    t = len(path) - 1
    memory = memory_of(mdp, decomposition, policy, path, tau)
    if policy.memory == "tau":
        return policy.action(t, memory)
    return policy.action(t, path[-1], memory)


def enumerated_probability(mdp, formula, policy, s0, tau=None):
    """Pr[Φ] summed over every trajectory the policy can produce (plain recursion)."""
    decomposition = as_decomposition(formula)
    T = decomposition.T

    def extend(path, probability):
        if len(path) == T + 1:
            return probability if satisfies(decomposition.formula, signal_of(mdp, path)) else 0.0
        a = action_of(mdp, decomposition, policy, path, tau)
        nexts, probabilities = mdp.distribution(path[-1], a)
        return sum(
            extend(path + [int(s)], probability * p) for s, p in zip(nexts, probabilities)
        )

    return extend([s0], 1.0)


def replayed(mdp, formula, policy, n, seed, s0, tau=None):
    """The roll-out's trajectories by a plain loop: one uniform per trajectory per step."""
    decomposition = as_decomposition(formula)
    T = decomposition.T
    rng = np.random.default_rng(seed)
    uniforms = np.array([rng.random(n) for _ in range(T)]).reshape(T, n)
    out = np.empty((n, T + 1), dtype=np.int64)
    for i in range(n):
        path = [s0]
        for t in range(T):
            a = action_of(mdp, decomposition, policy, path, tau)
            nexts, probabilities = mdp.distribution(path[-1], a)
            cumulative = np.cumsum(probabilities)
            k = int(np.argmax(cumulative > uniforms[t, i] * cumulative[-1]))
            path.append(int(nexts[k]))
        out[i] = path
    return out


def wilson(k, n, confidence):
    z = norm.ppf(1 - (1 - confidence) / 2)
    centre = (k + z * z / 2) / (n + z * z)
    half = z / (n + z * z) * math.sqrt(k * (n - k) / n + z * z / 4)
    return max(centre - half, 0.0), min(centre + half, 1.0)


def clopper_pearson(k, n, confidence):
    alpha = 1 - confidence
    low = 0.0 if k == 0 else beta_distribution.ppf(alpha / 2, k, n - k + 1)
    high = 1.0 if k == n else beta_distribution.ppf(1 - alpha / 2, k + 1, n - k)
    return low, high


def true_coverage(interval, n, p, confidence):
    """Exact probability that the interval from Binomial(n, p) successes contains p."""
    return sum(
        binom.pmf(k, n, p)
        for k in range(n + 1)
        if interval(k, n, confidence)[0] <= p <= interval(k, n, confidence)[1]
    )


def random_policy(memory, shape, seed, actions):
    table = np.random.default_rng(seed).choice(actions, size=shape)
    return Policy(memory, table)


# ---------------------------------------------------------------------------------------------
# The interval contains the exact probability


@pytest.mark.parametrize(
    "spec, point",
    [(CASE_1, (1.5, 1.5)), (case_2(2), (0.5, 0.5)), (case_2(4), (0.5, 0.5))],
)
def test_optimal_time_indexed_policy(world, spec, point):
    s0 = world.cell_of(*point)
    best = max_satisfaction(world, spec, s0)
    assert not best.policy.stationary
    # a 99.9% interval: one fixed seed then fails once in a thousand implementations, not in
    # twenty (the 95% level is checked by the coverage study below)
    result = rollout(world, spec, best.policy, n=2000, seed=11, initial=s0, confidence=0.999)
    assert result.contains(best.probability)
    # and within 4 standard deviations, a tighter check where Pr is far from 0 and 1
    sigma = math.sqrt(best.probability * (1 - best.probability) / result.n)
    assert abs(result.estimate - best.probability) <= 4 * sigma + 1 / result.n


MOVES = ("N", "NE", "E", "stay", "S", "W")
MISALIGNED = "F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)"


def perturbed_case_2_flags(world, s0, share=0.15, seed=3):
    """A stationary flag policy: one layer of the optimum, a share of its entries random.

    Layer 1, before any window ends: every product state is undecided there, so every entry
    is an optimal action (in a later layer, the states decided on entering keep their first
    enabled action, which a stationary policy would use at other times).
    """
    layer = max_satisfaction(world, case_2(2), s0, every_state=True).policy.actions[1]
    rng = np.random.default_rng(seed)
    table = np.array(layer)
    changed = rng.random(table.shape) < share
    table[changed] = rng.integers(0, world.n_actions, changed.sum())
    return Policy("flags", table)


def as_tau_policy(world, spec, flags, tau):
    """The τ policy doing what `flags` does: each history read as the flags it implies.

    A flag counts at most h_i states back, so the flags over a history's states before its
    last one are the true flags for full histories (H >= h_i) and for short ones alike.
    """
    decomposition = as_decomposition(spec)
    truth = labels_of(world, decomposition, list(range(world.n_states)))
    table = np.empty(tau.n_states, dtype=int)
    for h in range(tau.n_states):
        history = tau.histories.history(h)
        table[h] = flags.action(0, history[-1], flag_index(decomposition, truth[list(history)]))
    return Policy("tau", table)


@pytest.mark.parametrize(
    "case",
    ["case 1 flags", "case 1 tau", "case 2 flags", "case 2 tau", "misaligned flags",
     "misaligned exact"],
)
def test_random_stationary_policies(world, case):
    # seeds and starts picked so that Pr is neither near 0 nor near 1 (checked below)
    moves = [world.action_index(a) for a in MOVES]
    if case.startswith("case 1"):
        spec, s0 = CASE_1, world.cell_of(2.5, 3.5)
        if case.endswith("flags"):
            product = FlagMDP(world, spec)
            policy = random_policy("flags", product.shape, 0, moves)
        else:
            product = TauMDP(world, spec)
            policy = random_policy("tau", (product.n_states,), 3, moves)
    elif case.startswith("case 2"):
        spec, s0 = case_2(2), world.cell_of(1.5, 2.5)
        policy = perturbed_case_2_flags(world, s0)
        product = FlagMDP(world, spec)
        if case.endswith("tau"):
            product = TauMDP(world, spec)
            flags_pr = satisfaction_probability(world, spec, policy, s0)
            policy = as_tau_policy(world, spec, policy, product)
            assert satisfaction_probability(world, spec, policy, s0) == pytest.approx(flags_pr)
    else:
        spec, s0 = MISALIGNED, world.cell_of(0.5, 0.5)
        if case.endswith("flags"):
            product = FlagMDP(world, spec)
            assert not product.is_exact  # flags read a shifted window; Φ is judged as it is
            policy = random_policy("flags", product.shape, 6, moves)
        else:
            product = exact_product(world, spec)
            policy = random_policy("exact", product.shape, 1, moves)
    assert policy.stationary
    exact = satisfaction_probability(world, spec, policy, s0)
    assert 0.05 < exact < 0.95, exact  # a useful instance
    result = rollout(
        world, spec, policy, n=1500, seed=17, initial=s0, product=product, confidence=0.999
    )
    assert result.contains(exact)
    sigma = math.sqrt(exact * (1 - exact) / result.n)
    assert abs(result.estimate - exact) <= 4 * sigma


def test_chain_probabilities_by_enumeration(chain):
    # the exact numbers the coverage study relies on, by two independent routes
    tau = TauMDP(chain, CHAIN_SPEC)
    flags = random_policy("flags", FlagMDP(chain, CHAIN_SPEC).shape, 1, [0, 1])
    history = random_policy("tau", (tau.n_states,), 2, [0, 1])
    best = max_satisfaction(chain, CHAIN_SPEC, 0).policy
    for policy in (flags, history, best):
        by_hand = enumerated_probability(chain, CHAIN_SPEC, policy, 0, tau)
        assert by_hand == pytest.approx(satisfaction_probability(chain, CHAIN_SPEC, policy, 0))
        assert 0.05 < by_hand < 0.95


@pytest.mark.parametrize("memory", ["flags", "tau", "exact"])
@pytest.mark.parametrize("method, interval", [("wilson", wilson), ("exact", clopper_pearson)])
def test_coverage_matches_nominal(chain, memory, method, interval):
    # 200 independent batches of 100 roll-outs: how often does the 95% interval hold Pr?
    confidence, batches, n = 0.95, 200, 100
    tau = TauMDP(chain, CHAIN_SPEC)
    if memory == "flags":
        policy, product = random_policy("flags", FlagMDP(chain, CHAIN_SPEC).shape, 1, [0, 1]), None
    elif memory == "tau":
        policy, product = random_policy("tau", (tau.n_states,), 2, [0, 1]), tau
    else:
        policy, product = max_satisfaction(chain, CHAIN_SPEC, 0).policy, None
    p = enumerated_probability(chain, CHAIN_SPEC, policy, 0, tau)
    seeds = np.random.SeedSequence(20200601).spawn(batches)
    results = [
        rollout(chain, CHAIN_SPEC, policy, n=n, seed=seed, interval=method, product=product)
        for seed in seeds
    ]
    for result in results[:20]:  # the end points are the textbook formulas
        assert result.interval == pytest.approx(interval(result.successes, n, confidence))
    covered = sum(result.contains(p) for result in results)
    expected = true_coverage(interval, n, p, confidence)
    # the interval's real coverage at this (n, p) is near nominal (Clopper-Pearson: at least)
    assert expected >= (0.95 if method == "exact" else 0.93), expected
    # and the observed count is a plausible Binomial(200, expected) draw
    assert binomtest(covered, batches, expected).pvalue > 1e-3, (covered, expected)
    # the pooled successes are a plausible Binomial(200·100, p) draw
    pooled = sum(result.successes for result in results)
    assert binomtest(pooled, batches * n, p).pvalue > 1e-3, (pooled / (batches * n), p)


# ---------------------------------------------------------------------------------------------
# Trajectories follow the model and the policy; verdicts are STL's


@pytest.mark.parametrize("memory", ["flags", "tau", "exact"])
def test_trajectories_replay_with_a_plain_loop(world, memory):
    spec = case_2(2)
    s0 = world.cell_of(1.5, 2.5)
    tau = TauMDP(world, spec)
    if memory == "exact":
        policy = max_satisfaction(world, spec, s0).policy
    elif memory == "flags":
        policy = random_policy("flags", FlagMDP(world, spec).shape, 7, list(range(9)))
    else:
        policy = random_policy("tau", (tau.n_states,), 8, list(range(9)))
    result = rollout(world, spec, policy, n=40, seed=5, initial=s0, product=tau if memory == "tau"
                     else None)
    decomposition = as_decomposition(spec)
    T = decomposition.T
    assert result.trajectories.shape == (40, T + 1)
    assert result.trajectories.dtype == np.int64
    assert (result.trajectories[:, 0] == s0).all()
    # every move has positive probability under the action the policy takes there
    dense = world.to_dense()
    for path in result.trajectories.tolist():
        for t in range(T):
            a = action_of(world, decomposition, policy, path[: t + 1], tau)
            assert dense[a, path[t], path[t + 1]] > 0
    # and the very same trajectories come out of a plain loop fed the same uniforms
    assert np.array_equal(result.trajectories, replayed(world, spec, policy, 40, 5, s0, tau))


def test_satisfied_flags_are_stl_semantics(world):
    spec = case_2(2)
    s0 = world.cell_of(1.5, 2.5)
    policy = max_satisfaction(world, spec, s0).policy
    result = rollout(world, spec, policy, n=300, seed=3, initial=s0)
    formula = as_decomposition(spec).formula
    verdicts = [satisfies(formula, signal_of(world, path)) for path in result.trajectories]
    assert result.satisfied.tolist() == verdicts
    assert result.successes == sum(verdicts)
    assert result.estimate == sum(verdicts) / 300
    assert 0 < result.successes < 300  # both verdicts occur, so the check has teeth


def test_same_seed_same_result(world):
    spec = CASE_1
    policy = max_satisfaction(world, spec, 7).policy
    one = rollout(world, spec, policy, n=200, seed=42, initial=7)
    two = rollout(world, spec, policy, n=200, seed=42, initial=7)
    assert np.array_equal(one.trajectories, two.trajectories)
    assert np.array_equal(one.satisfied, two.satisfied)
    assert (one.successes, one.interval) == (two.successes, two.interval)
    other = rollout(world, spec, policy, n=200, seed=43, initial=7)
    assert not np.array_equal(one.trajectories, other.trajectories)
    # a Generator passed in is advanced, so two calls with it differ
    rng = np.random.default_rng(42)
    first = rollout(world, spec, policy, n=200, seed=rng, initial=7)
    second = rollout(world, spec, policy, n=200, seed=rng, initial=7)
    assert np.array_equal(first.trajectories, one.trajectories)
    assert not np.array_equal(first.trajectories, second.trajectories)


def test_result_is_read_only(world):
    result = rollout(world, CASE_1, max_satisfaction(world, CASE_1, 7).policy, n=10, seed=0,
                     initial=7)
    assert isinstance(result, RolloutResult)
    with pytest.raises(ValueError):
        result.trajectories[0, 0] = 1
    with pytest.raises(AttributeError):
        result.n = 3
    assert result.horizon == 7 and result.initial == 7
    assert "trajectories" not in repr(result)


def test_initial_defaults_to_the_models(world):
    spec = CASE_1
    start = world.with_initial(world.cell_of(1.5, 1.5))
    policy = max_satisfaction(start, spec).policy
    assert (rollout(start, spec, policy, n=5, seed=0).trajectories[:, 0] == 7).all()


# ---------------------------------------------------------------------------------------------
# Intervals at the edges


def test_interval_methods_at_k_zero_and_k_n(world, chain):
    n, confidence = 300, 0.95
    z2 = norm.ppf(0.975) ** 2
    # k = 0: staying put never reaches the top-right corner (Pr = 0 exactly)
    never = min_satisfaction(world, CASE_1, 0).policy
    low_w = rollout(world, CASE_1, never, n=n, seed=0, initial=0)
    low_e = rollout(world, CASE_1, never, n=n, seed=0, initial=0, interval="exact")
    assert low_w.successes == low_e.successes == 0
    assert low_w.interval[0] == low_e.interval[0] == 0.0
    assert low_w.interval[1] == pytest.approx(z2 / (n + z2))            # Wilson
    assert low_e.interval[1] == pytest.approx(1 - 0.025 ** (1 / n))      # Clopper-Pearson
    assert low_w.interval[1] != pytest.approx(low_e.interval[1], rel=1e-3)
    # k = n: x > -1 holds everywhere, so every trajectory satisfies
    always = "F[0,2] G[0,1] x > -1"
    policy = Policy("flags", np.zeros(FlagMDP(chain, always).shape, dtype=int))
    high_w = rollout(chain, always, policy, n=n, seed=0, confidence=confidence)
    high_e = rollout(chain, always, policy, n=n, seed=0, interval="clopper-pearson")
    assert high_w.successes == high_e.successes == n
    assert high_w.interval[1] == high_e.interval[1] == 1.0
    assert high_w.interval[0] == pytest.approx(n / (n + z2))
    assert high_e.interval[0] == pytest.approx(0.025 ** (1 / n))
    assert high_e.method == "exact" and high_w.method == "wilson"
    # a higher confidence gives a wider interval
    wider = rollout(chain, always, policy, n=n, seed=0, confidence=0.99)
    assert wider.interval[0] < high_w.interval[0]


def test_one_trajectory(world):
    policy = max_satisfaction(world, CASE_1, 7).policy
    result = rollout(world, CASE_1, policy, n=1, seed=0, initial=7)
    assert result.n == 1 and result.trajectories.shape == (1, 8)
    assert result.interval[0] <= result.estimate <= result.interval[1]


# ---------------------------------------------------------------------------------------------
# sample_trajectory


def test_sample_trajectory(world):
    spec = case_2(2)
    s0 = world.cell_of(1.5, 2.5)
    policy = max_satisfaction(world, spec, s0).policy
    formula = as_decomposition(spec).formula
    path = sample_trajectory(world, spec, policy, seed=0, initial=s0)
    assert path.shape == (15,) and path[0] == s0  # T = 12 + 2
    good = sample_trajectory(world, spec, policy, seed=1, initial=s0, satisfied=True)
    bad = sample_trajectory(world, spec, policy, seed=1, initial=s0, satisfied=False)
    assert satisfies(formula, signal_of(world, good))
    assert not satisfies(formula, signal_of(world, bad))
    # same seed, same trajectory
    assert np.array_equal(path, sample_trajectory(world, spec, policy, seed=0, initial=s0))


def test_sample_trajectory_with_a_verdict_that_never_occurs(world):
    never = min_satisfaction(world, CASE_1, 0).policy
    with pytest.raises(RolloutError, match="no trajectory that satisfies .* in 50 samples"):
        sample_trajectory(world, CASE_1, never, seed=0, initial=0, satisfied=True, max_tries=50)


# ---------------------------------------------------------------------------------------------
# Errors


@pytest.fixture(scope="module")
def flag_policy(world):
    return Policy("flags", np.zeros(FlagMDP(world, CASE_1).shape, dtype=int))


@pytest.mark.parametrize("n", [0, -3, 2.5, True, "10"])
def test_bad_n(world, flag_policy, n):
    with pytest.raises(RolloutError, match="n: expected a positive number"):
        rollout(world, CASE_1, flag_policy, n=n, initial=7)


@pytest.mark.parametrize("confidence", [0, 1, 1.5, -0.1, float("nan"), "0.9"])
def test_bad_confidence(world, flag_policy, confidence):
    with pytest.raises(RolloutError, match="confidence: expected a level strictly between"):
        rollout(world, CASE_1, flag_policy, confidence=confidence, initial=7)


def test_bad_interval_and_seed(world, flag_policy):
    with pytest.raises(RolloutError, match="interval: expected 'wilson' or 'exact'"):
        rollout(world, CASE_1, flag_policy, interval="agresti", initial=7)
    with pytest.raises(RolloutError, match="seed: expected"):
        rollout(world, CASE_1, flag_policy, seed="abc", initial=7)
    with pytest.raises(RolloutError, match="seed: expected"):
        rollout(world, CASE_1, flag_policy, seed=-1, initial=7)


def test_wrong_policy(world):
    shape = FlagMDP(world, CASE_1).shape
    cases = [
        # flags table (36, 2) read as a tau policy over 256 + 36 histories
        (Policy("tau", np.zeros(shape[0], dtype=int)), "tau policy: expected an action table"),
        # exact monitor of a misaligned formula is larger than its flags
        (Policy("exact", np.zeros((36, 16), dtype=int)), "exact policy: expected"),
        (Policy("flags", np.zeros((36, 3), dtype=int)), r"flags policy: expected .*\(36, 2\)"),
        (Policy("flags", np.zeros((3, 36, 2), dtype=int)), r"\(T = 7 time layers\)"),
        (Policy("flags", np.full(shape, 9)), "action 9 out of range 0..8"),
    ]
    for policy, message in cases:
        with pytest.raises(PolicyError, match=message):
            rollout(world, CASE_1, policy, initial=7)
    with pytest.raises(PolicyError, match="expected a stlverify.policy.Policy, got ndarray"):
        rollout(world, CASE_1, np.zeros(shape, dtype=int), initial=7)
    with pytest.raises(StlVerifyError, match="policy memory"):
        Policy("history", np.zeros(shape, dtype=int))


def test_wrong_product(world, flag_policy):
    tau_policy = Policy("tau", np.zeros(TauMDP(world, CASE_1).n_states, dtype=int))
    with pytest.raises(RolloutError, match="a tau policy reads a TauMDP"):
        rollout(world, CASE_1, tau_policy, initial=7, product=FlagMDP(world, CASE_1))
    with pytest.raises(RolloutError, match="reads exact_product"):
        rollout(world, CASE_1, Policy("exact", flag_policy.actions), initial=7,
                product=FlagMDP(world, CASE_1))
    with pytest.raises(RolloutError, match="built for"):
        rollout(world, CASE_1, flag_policy, initial=7,
                product=FlagMDP(world, "F[0,6] G[0,1] (x>3 & y>4)"))
    with pytest.raises(RolloutError, match="another MDP"):
        rollout(world, CASE_1, flag_policy, initial=7, product=FlagMDP(GridWorld(6, 6, 0.9),
                                                                       CASE_1))


def test_bad_initial_state(world, flag_policy):
    with pytest.raises(StlVerifyError, match="initial state 36 out of range"):
        rollout(world, CASE_1, flag_policy, initial=36)
    with pytest.raises(StlVerifyError, match="no initial state"):
        rollout(world, CASE_1, flag_policy)


# ---------------------------------------------------------------------------------------------
# Disabled actions (docs/semantics.md, "Enabled actions")

# "go" moves right with 1/2, "stay" stays; state 0 offers only "go", state 2 only "stay"
MASKED_LINE = MDP([[[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.0, 0.0, 0.0]],
                   [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]],
                  {"x": [0.0, 1.0, 2.0]}, actions=["go", "stay"], initial=0)


def test_rollouts_of_a_solved_policy_keep_to_the_enabled_actions():
    spec = "F[0,3] G[0,0] x > 1.5"
    for solve in (max_satisfaction, min_satisfaction):
        best = solve(MASKED_LINE, spec, every_state=True)
        estimate = rollout(MASKED_LINE, spec, best.policy, 4000, seed=1, confidence=0.999)
        assert estimate.contains(best.probability)
    # by hand: the minimum goes from state 0 (its one action), then stays in state 1
    worst = min_satisfaction(MASKED_LINE, spec, every_state=True).probability
    assert worst == pytest.approx(0.0)
    best = max_satisfaction(MASKED_LINE, spec, every_state=True).probability
    assert best == pytest.approx(3 * 0.5 ** 3 + 0.5 ** 3)  # 2 moves in 3 tries, by hand


def test_a_rollout_taking_a_disabled_action_is_refused_naming_it():
    product = exact_product(MASKED_LINE, "F[0,3] G[0,0] x > 1.5")
    table = np.ones((3, *product.shape), np.int16)  # "stay" everywhere: not in state 0
    with pytest.raises(PolicyError, match=r"^exact policy: at t = 0 in state 0 it takes "
                                          r"action 'stay', which is not enabled there"):
        rollout(MASKED_LINE, "F[0,3] G[0,0] x > 1.5", Policy("exact", table), 10, seed=0)
