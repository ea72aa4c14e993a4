"""Tests of stlverify.product: the implicit products against explicit matrices built in the test.

Random MDPs here have probabilities that are multiples of 1/8 and values that are small
integers, so every sum is exact and results can be compared with ``==`` (ties included, which
is where "the first maximiser" matters). Labels are evaluated by a plain loop over states with
the predicate arithmetic written out here; histories and counts by brute force and numpy.
"""

import math
import operator

import numpy as np
import pytest
from conftest import Tally, steered_formulas
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlverify.errors import ModelError, SizeError
from stlverify.mdp import MDP, GridWorld
from stlverify.monitors import JointMonitor
from stlverify.product import FlagMDP, TauMDP, exact_product, label_states
from stlverify.stl.ast import Always, And, Eventually, Implies, Not, Or, Predicate
from stlverify.stl.fragment import decompose
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.strategies import fragment_formulas

COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}
GRID = [k / 2 for k in range(-6, 7)]

CASE_1 = "F[0,6] G[0,1] (x>4 & y>4)"
A_REGION = "(x>1 & x<2 & y>3 & y<4)"
B_REGION = "(x>2 & x<3 & y>2 & y<3)"


def case_2(h):
    return f"G[0,12] (F[0,{h}] {A_REGION} & F[0,{h}] {B_REGION})"


# ---------------------------------------------------------------------------------------------
# References


def holds(formula, signal, t):
    """Whether `signal` satisfies `formula` at time `t` (discrete-time STL, by the definition)."""
    if isinstance(formula, Predicate):
        value = 0.0
        for name, coefficient in formula.terms:
            value = value + coefficient * float(signal[name][t])
        return COMPARE[formula.op](value, formula.bound)
    if isinstance(formula, Not):
        return not holds(formula.operand, signal, t)
    if isinstance(formula, And):
        return holds(formula.left, signal, t) and holds(formula.right, signal, t)
    if isinstance(formula, Or):
        return holds(formula.left, signal, t) or holds(formula.right, signal, t)
    if isinstance(formula, Implies):
        return (not holds(formula.left, signal, t)) or holds(formula.right, signal, t)
    if isinstance(formula, Eventually):
        return any(holds(formula.operand, signal, t + k) for k in range(formula.a, formula.b + 1))
    if isinstance(formula, Always):
        return all(holds(formula.operand, signal, t + k) for k in range(formula.a, formula.b + 1))
    raise AssertionError(f"unexpected node {formula!r}")


def leaves(inner):
    """The sub-formulae of φ, left to right, as (operator, c, d, state formula)."""
    if isinstance(inner, And | Or):
        return leaves(inner.left) + leaves(inner.right)
    return [("F" if isinstance(inner, Eventually) else "G", inner.a, inner.b, inner.operand)]


def horizon_of(formula):
    return max(d for _, _, d, _ in leaves(formula.operand))


def truth_table(formula, valuations, n_states):
    """truth[s, i]: state s satisfies ϕ_i — one state and one sub-formula at a time."""
    subs = leaves(formula.operand)
    truth = np.zeros((n_states, len(subs)), dtype=bool)
    for s in range(n_states):
        for i, (_, _, _, state_formula) in enumerate(subs):
            truth[s, i] = holds(state_formula, valuations, s)
    return truth


def monitor_sizes(formula):
    """(flag states, exact states): Π (d_i + 1) and Π (d_i − c_i + 1)·2^(H − d_i)."""
    subs, H = leaves(formula.operand), horizon_of(formula)
    flags = math.prod(d + 1 for _, _, d, _ in subs)
    exact = math.prod((d - c + 1) * 2 ** (H - d) for _, c, d, _ in subs)
    return flags, exact


def explicit_reference(product, P, truth):
    """The (A, S·M, S·M) product matrices, state by state from the monitor's own tables."""
    A, S, _ = P.shape
    M = product.monitor.n_states
    T = np.zeros((A, S * M, S * M))
    for s in range(S):
        next_monitor = product.monitor.update(truth[s : s + 1])[0]
        for a in range(A):
            for v in np.flatnonzero(P[a, s]):
                for m in range(M):
                    T[a, s * M + m, v * M + next_monitor[m]] += P[a, s, v]
    return T


def king_adjacency(nx, ny):
    """The grid's cells joined to their 8 neighbours and themselves."""
    S = nx * ny
    adjacency = np.zeros((S, S), dtype=np.int64)
    for s in range(S):
        col, row = s % nx, s // nx
        for dc in (-1, 0, 1):
            for dr in (-1, 0, 1):
                if 0 <= col + dc < nx and 0 <= row + dr < ny:
                    adjacency[s, (row + dr) * nx + col + dc] = 1
    return adjacency


def walks(adjacency, n):
    """1ᵀ · Adj^(n−1) · 1 with numpy."""
    A = np.asarray(adjacency, dtype=np.int64)
    return int(np.ones(len(A), np.int64) @ np.linalg.matrix_power(A, n - 1) @ np.ones(len(A)))


def frequencies_match(samples, probabilities):
    """Sampled frequencies within 5 standard errors (plus a hair) of the probabilities."""
    n = len(samples)
    counts = np.bincount(samples, minlength=len(probabilities)) / n
    tolerance = 5 * np.sqrt(probabilities * (1 - probabilities) / n) + 1e-3
    return bool(np.all(np.abs(counts - probabilities) <= tolerance))


# ---------------------------------------------------------------------------------------------
# Random models and products


@st.composite
def random_mdps(draw, max_states=5, max_actions=3):
    """(mdp, P, valuations): probabilities multiples of 1/8, sometimes a duplicated action."""
    S = draw(st.integers(2, max_states))
    A = draw(st.integers(1, max_actions))
    P = np.zeros((A, S, S))
    for a in range(A):
        for s in range(S):
            for v in draw(st.lists(st.integers(0, S - 1), min_size=8, max_size=8)):
                P[a, s, v] += 1 / 8
    if A >= 2 and draw(st.booleans()):
        P[A - 1] = P[0]  # two actions tie everywhere
    valuations = {
        name: np.array(draw(st.lists(st.sampled_from(GRID), min_size=S, max_size=S)))
        for name in ("x", "y")
    }
    initial = draw(st.integers(0, S - 1))
    return MDP.from_dense(P, valuations, initial=initial), P, valuations


def build(kind, mdp, formula):
    if kind == "flags":
        return FlagMDP(mdp, formula)
    if kind == "exact":
        return exact_product(mdp, formula)
    return FlagMDP(mdp, formula).judged()


# Steering: a draw is trivial when every sub-formula label is the same in every state (then the
# monitor moves alike everywhere); formulas are mostly ones whose thresholds split the values
# (tests/conftest.py), half the trivial draws are redrawn, and the share of the others is
# asserted at the end of this file.
TALLY = Tally()


def labels_vary(truth):
    """Some sub-formula holds in some states and not in others."""
    truth = np.asarray(truth, bool)
    return bool((truth.any(axis=0) & ~truth.all(axis=0)).any())


def steered_fragment_formulas(max_subformulas, max_bound):
    return steered_formulas(values=(-1, 0, 1), max_subformulas=max_subformulas,
                            max_bound=max_bound)


@st.composite
def products(draw):
    mdp, P, valuations = draw(random_mdps())
    formula = draw(steered_fragment_formulas(max_subformulas=2, max_bound=2))
    kind = draw(st.sampled_from(["flags", "exact", "judged"]))
    product = build(kind, mdp, formula)
    truth = truth_table(formula, valuations, mdp.n_states)
    if not labels_vary(truth):
        assume(draw(st.booleans()))
    seed = draw(st.integers(0, 2**32 - 1))
    return product, P, truth, np.random.default_rng(seed)


@settings(max_examples=60, suppress_health_check=[HealthCheck.filter_too_much])
@given(products())
def test_explicit_matrix_is_the_product_of_mdp_and_monitor(case):
    product, P, truth = case[:3]
    A, S, _ = P.shape
    M = product.monitor.n_states
    assert product.shape == (S, M) and product.n_states == S * M
    assert product.n_q_entries == S * M * A
    reference = explicit_reference(product, P, truth)
    for a in range(A):
        matrix = product.transition_matrix(a)
        assert matrix.shape == (S * M, S * M)
        assert np.array_equal(matrix.toarray(), reference[a])
        assert np.array_equal(np.asarray(matrix.sum(axis=1)).ravel(), np.ones(S * M))
    for s in range(S):
        assert np.array_equal(product.sat[s], product.monitor.sat(truth[s : s + 1])[0])
    TALLY.record("explicit matrix", labels_vary(truth))


@settings(max_examples=60, suppress_health_check=[HealthCheck.filter_too_much])
@given(products())
def test_implicit_operators_agree_with_the_explicit_matrix(case):
    product, P, truth, rng = case
    TALLY.record("implicit operators", labels_vary(truth))
    A, S, _ = P.shape
    M = product.monitor.n_states
    V = rng.integers(0, 3, size=(S, M)).astype(float)
    explicit = np.stack([product.transition_matrix(a) @ V.ravel() for a in range(A)])
    for a in range(A):
        assert np.array_equal(product.expected(V, a).ravel(), explicit[a])
    assert np.array_equal(product.q_values(V).reshape(A, -1), explicit)
    for compiled in (False, True):  # the SciPy twin and the compiled kernel
        best, choice = product.backup(V, compiled=compiled)
        assert np.array_equal(best.ravel(), explicit.max(axis=0))
        assert np.array_equal(choice.ravel(), explicit.argmax(axis=0))  # the first maximiser
        worst, choice = product.backup(V, maximise=False, compiled=compiled)
        assert np.array_equal(worst.ravel(), explicit.min(axis=0))
        assert np.array_equal(choice.ravel(), explicit.argmin(axis=0))  # the first minimiser
    policy = rng.integers(0, A, size=(S, M))
    chosen = explicit[policy.ravel(), np.arange(S * M)]
    assert np.array_equal(product.evaluate_step(V, policy).ravel(), chosen)


def test_ties_go_to_the_first_action():
    # Two identical actions and one worse: every state must pick action 0 when maximising.
    P = np.array([[[0.5, 0.5], [0.0, 1.0]], [[0.5, 0.5], [0.0, 1.0]], [[1.0, 0.0], [1.0, 0.0]]])
    mdp = MDP.from_dense(P, {"x": [0.0, 1.0]}, initial=0)
    product = exact_product(mdp, "F[0,2] F[0,1] x > 0")
    V = np.zeros(product.shape)
    V[1] = 1.0
    for compiled in (False, True):
        best, choice = product.backup(V, compiled=compiled)
        assert np.all(choice == 0)
        assert np.array_equal(best[0], np.full(product.shape[1], 0.5))
        worst, choice = product.backup(V, maximise=False, compiled=compiled)
        assert np.all(choice == 2) and np.all(worst == 0.0)


def test_step_samples_the_transition_matrix():
    world = GridWorld(6, 6)
    rng = np.random.default_rng(2020)
    cases = [
        (FlagMDP(world, case_2(2)), world.state_of(1, 3), 4, "NE"),
        (
            exact_product(world, "F[0,5] (F[1,3] x > 3 & G[0,2] y > 2)"),
            world.state_of(3, 3),
            5,
            "W",
        ),
        (
            FlagMDP(world, "F[0,5] (F[1,3] x > 3 & G[0,2] y > 2)").judged(),
            world.state_of(0, 0),
            7,
            "SW",
        ),
    ]
    for product, s, m, action in cases:
        a = world.action_index(action)
        state = int(product.encode(s, m))
        row = product.transition_matrix(a)[state].toarray().ravel()
        samples = np.array([product.step(state, a, rng) for _ in range(4000)])
        assert np.all(row[samples] > 0)
        assert frequencies_match(samples, row)


# ---------------------------------------------------------------------------------------------
# The judged F-MDP: flags × exact monitor when misaligned


@settings(max_examples=40, deadline=None)
@given(
    random_mdps(),
    fragment_formulas(("x", "y"), max_subformulas=2, max_bound=3),
    st.integers(0, 2**32 - 1),
)
def test_judged_is_itself_when_aligned_and_flags_times_exact_otherwise(model, formula, seed):
    mdp = model[0]
    fmdp = FlagMDP(mdp, formula)
    subs, H = leaves(formula.operand), horizon_of(formula)
    aligned = all(c == 0 and d == H for _, c, d, _ in subs)
    assert fmdp.is_exact is aligned
    judged = fmdp.judged()
    if aligned:
        assert judged is fmdp
        return
    flag_states, exact_states = monitor_sizes(formula)
    assert isinstance(judged.monitor, JointMonitor)
    assert judged.n_states == mdp.n_states * flag_states * exact_states
    # along one path the joint state is (the flags' state, the exact monitor's state), and
    # the verdict is the exact product's
    exact = exact_product(mdp, formula)
    paths = []
    for product in (judged, fmdp, exact):
        rng = np.random.default_rng(seed)
        state = product.initial_state()
        path = [state]
        for action in np.random.default_rng(seed + 1).integers(0, mdp.n_actions, 12):
            state = product.step(state, int(action), rng)
            path.append(state)
        paths.append(np.array([product.decode(i) for i in path]))
    joint, flags, judge = paths
    assert np.array_equal(joint[:, 0], flags[:, 0]) and np.array_equal(joint[:, 0], judge[:, 0])
    assert np.array_equal(judged.monitor.reader_state(joint[:, 1]), flags[:, 1])
    assert np.array_equal(joint[:, 1] % exact_states, judge[:, 1])
    assert np.array_equal(judged.sat[joint[:, 0], joint[:, 1]], exact.sat[judge[:, 0], judge[:, 1]])


# ---------------------------------------------------------------------------------------------
# Labels


@settings(max_examples=60, deadline=None)
@given(random_mdps(), fragment_formulas(("x", "y"), max_subformulas=3, max_bound=2, state_depth=2))
def test_label_states_is_the_truth_table(model, formula):
    mdp, _, valuations = model
    truth = truth_table(formula, valuations, mdp.n_states)
    labelling = label_states(mdp, FlagMDP(mdp, formula).decomposition)
    assert np.array_equal(labelling.truth, truth)
    assert {tuple(row) for row in labelling.classes} == {tuple(row) for row in truth}
    assert len(labelling.classes) == len({tuple(row) for row in truth})
    for s in range(mdp.n_states):
        assert np.array_equal(labelling.classes[labelling.class_of[s]], truth[s])
    for label, rows in enumerate(labelling.rows):
        assert rows.tolist() == [s for s in range(mdp.n_states) if labelling.class_of[s] == label]


def test_label_states_on_the_grid_by_hand():
    # case study 2: A is the cell (1, 3) alone, B the cell (2, 2) alone
    world = GridWorld(6, 6)
    labelling = FlagMDP(world, case_2(2)).labelling
    expected = np.zeros((36, 2), dtype=bool)
    expected[3 * 6 + 1, 0] = True
    expected[2 * 6 + 2, 1] = True
    assert np.array_equal(labelling.truth, expected)


# ---------------------------------------------------------------------------------------------
# The τ-MDP


@st.composite
def tau_cases(draw):
    mdp, P, valuations = draw(random_mdps(max_states=4))
    formula = draw(steered_fragment_formulas(max_subformulas=2, max_bound=3))
    if not labels_vary(truth_table(formula, valuations, mdp.n_states)):
        assume(draw(st.booleans()))
    seed = draw(st.integers(0, 2**32 - 1))
    return TauMDP(mdp, formula), mdp, P, formula, valuations, seed


def shifted(history, state, tau):
    kept = history if len(history) < tau else history[1:]
    return kept + (state,)


@settings(max_examples=50, suppress_health_check=[HealthCheck.filter_too_much])
@given(tau_cases())
def test_tau_mdp_matrix_and_expectation_by_brute_force(case):
    tau_mdp, mdp, P, formula, valuations, seed = case
    TALLY.record("tau matrix", labels_vary(truth_table(formula, valuations, mdp.n_states)))
    A = len(P)
    tau = horizon_of(formula) + 1
    assert tau_mdp.tau == tau
    histories = [tau_mdp.histories.history(i) for i in range(tau_mdp.n_states)]
    where = {history: i for i, history in enumerate(histories)}
    assert tau_mdp.n_full_histories == walks((P > 0).any(axis=0), tau)
    assert tau_mdp.n_q_entries == tau_mdp.n_states * A
    rng = np.random.default_rng(seed)
    V = rng.integers(0, 4, size=tau_mdp.n_states).astype(float)
    for a in range(A):
        reference = np.zeros((tau_mdp.n_states, tau_mdp.n_states))
        for i, history in enumerate(histories):
            for v in np.flatnonzero(P[a, history[-1]]):
                reference[i, where[shifted(history, int(v), tau)]] += P[a, history[-1], v]
        matrix = tau_mdp.transition_matrix(a)
        assert np.array_equal(matrix.toarray(), reference)
        assert np.array_equal(np.asarray(matrix.sum(axis=1)).ravel(), np.ones(tau_mdp.n_states))
        assert np.array_equal(tau_mdp.expected(V, a), reference @ V)
        assert np.array_equal(tau_mdp.q_values(V)[a], reference @ V)
    # sat: STL semantics of φ on each full history's valuations
    for i, history in enumerate(histories):
        window = {name: values[list(history)] for name, values in valuations.items()}
        full = len(history) == tau
        assert bool(tau_mdp.sat[i]) == (full and holds(formula.operand, window, 0))


@settings(max_examples=40, suppress_health_check=[HealthCheck.filter_too_much])
@given(tau_cases())
def test_tau_mdp_step_moves_to_the_shifted_history(case):
    tau_mdp, mdp, seed = case[0], case[1], case[-1]
    tau = tau_mdp.tau
    histories = tau_mdp.histories
    actions = np.random.default_rng(seed + 1).integers(0, mdp.n_actions, 3 * tau)
    rng, twin = np.random.default_rng(seed), np.random.default_rng(seed)
    state = tau_mdp.initial_state()
    assert histories.history(state) == (mdp.initial,)
    for action in actions:
        history = histories.history(state)
        state = tau_mdp.step(state, int(action), rng)
        s_next = mdp.step(history[-1], int(action), twin)  # the same uniform draw
        assert histories.history(state) == shifted(history, s_next, tau)


def test_tau_mdp_step_samples_its_transition_matrix():
    world = GridWorld(6, 6)
    tau_mdp = TauMDP(world, case_2(2))
    rng = np.random.default_rng(16)
    histories = tau_mdp.histories
    cases = [
        (histories.index([[7]])[0], "N"),
        (histories.index([[7, 14]])[0], "NE"),
        (histories.index([[0, 1, 7]])[0], "SW"),
    ]
    for state, action in cases:
        a = world.action_index(action)
        row = tau_mdp.transition_matrix(a)[state].toarray().ravel()
        samples = np.array([tau_mdp.step(state, a, rng) for _ in range(4000)])
        assert np.all(row[samples] > 0)
        assert frequencies_match(samples, row)


# ---------------------------------------------------------------------------------------------
# The paper's grid world: sizes


@pytest.fixture(scope="module")
def world():
    return GridWorld(6, 6)


@pytest.fixture(scope="module")
def king():
    return king_adjacency(6, 6)


def test_grid_adjacency_is_the_eight_neighbours_and_staying(world, king):
    assert np.array_equal(world.adjacency().toarray().astype(np.int64), king)


def test_case_study_1_sizes(world, king):
    # F-MDP: 36 cells × (1 + 1) flag values (paper §5); τ = H + 1 = 2
    fmdp = FlagMDP(world, CASE_1)
    assert fmdp.n_states == 72 and fmdp.is_exact
    tau_mdp = TauMDP(world, CASE_1)
    assert tau_mdp.tau == 2
    assert tau_mdp.n_full_histories == walks(king, 2)
    # corners have 4 successors, edge cells 6, the 16 interior cells 9
    assert walks(king, 2) == 4 * 4 + 16 * 6 + 16 * 9


@pytest.mark.parametrize("h, paper", [(2, 324), (4, 900), (5, 1296)])
def test_case_study_2_sizes(world, king, h, paper):
    # The paper's F-MDP sizes, 36 × (h + 1)^2 (two flags of h + 1 values each)
    fmdp = FlagMDP(world, case_2(h))
    assert fmdp.n_states == paper == 36 * (h + 1) ** 2
    assert fmdp.is_exact and fmdp.flag_sizes == (h + 1, h + 1)
    assert exact_product(world, case_2(h)).n_states == paper


@pytest.fixture(scope="module")
def tau_mdps(world):
    return {h: TauMDP(world, case_2(h)) for h in (2, 4, 5)}


@pytest.mark.parametrize("h", [2, 4, 5])
def test_case_study_2_tau_mdp_sizes(tau_mdps, king, h):
    tau_mdp = tau_mdps[h]
    assert tau_mdp.tau == h + 1
    assert tau_mdp.n_full_histories == walks(king, h + 1)
    assert tau_mdp.n_states == sum(walks(king, n) for n in range(1, h + 2))


def test_tau_6_builds_and_is_stochastic(tau_mdps, world):
    tau_mdp = tau_mdps[5]
    assert tau_mdp.tau == 6
    for a in (world.action_index("N"), world.action_index("stay")):
        matrix = tau_mdp.transition_matrix(a)
        assert matrix.shape == (tau_mdp.n_states, tau_mdp.n_states)
        assert np.allclose(np.asarray(matrix.sum(axis=1)).ravel(), 1.0, rtol=0, atol=1e-12)
    # five steps in A's cell (1, 3), then B's cell (2, 2): the window has both A and B, so
    # φ = F[0,5] A & F[0,5] B holds on it; six steps in A's cell never see B
    a_cell, b_cell = world.state_of(1, 3), world.state_of(2, 2)
    index = tau_mdp.histories.index([[a_cell] * 5 + [b_cell]])[0]
    assert tau_mdp.sat[index]
    assert not tau_mdp.sat[tau_mdp.histories.index([[a_cell] * 6])[0]]


# ---------------------------------------------------------------------------------------------
# Monitors along sampled grid trajectories against STL on the path


def check_path(world, formula, product, seed, initial, extra):
    """Sample s_0..s_T with mdp.step; the product's sat along it is window satisfaction."""
    H = horizon_of(formula)
    length = formula.b + H + 1 + extra
    actions = np.random.default_rng(seed + 1).integers(0, world.n_actions, length)
    rng = np.random.default_rng(seed)
    path = [initial]
    for action in actions[: length - 1]:
        path.append(world.step(path[-1], int(action), rng))
    signal = {name: values[path] for name, values in world.signal.items()}
    # the product, driven by the same uniforms, follows the same cells
    rng = np.random.default_rng(seed)
    state = product.initial_state(initial)
    verdicts = []
    for t in range(length):
        s, m = product.decode(state)
        assert s == path[t]
        if t >= H:
            expected = holds(formula.operand, signal, t - H)
            assert bool(product.sat[s, m]) == expected, (str(formula), path, t)
            verdicts.append(expected)
        if t + 1 < length:
            state = product.step(state, int(actions[t]), rng)
    # and Φ itself, STL at time 0, from the windows it tests
    windows = verdicts[formula.a : formula.b + 1]
    outer = isinstance(formula, Eventually)
    assert (any(windows) if outer else all(windows)) == satisfies(formula, signal)
    return verdicts


@settings(max_examples=40, deadline=None)
@given(
    fragment_formulas(("x", "y"), max_subformulas=3, max_bound=3),
    st.integers(0, 2**32 - 1),
    st.integers(0, 35),
    st.integers(0, 6),
)
def test_exact_product_along_grid_trajectories(world, formula, seed, initial, extra):
    check_path(world, formula, exact_product(world, formula), seed, initial, extra)


@pytest.mark.parametrize("text", [CASE_1, case_2(2), case_2(4), case_2(5)])
def test_case_study_products_along_grid_trajectories(world, text):
    formula = parse(text)
    verdicts = []
    for product in (FlagMDP(world, formula), exact_product(world, formula)):
        for seed in range(40):
            # start near the regions so that windows are satisfied now and then
            initial = world.state_of(4, 4) if text == CASE_1 else world.state_of(1, 3)
            verdicts += check_path(world, formula, product, seed, initial, extra=10)
    assert any(verdicts) and not all(verdicts)  # the check saw both verdicts


# ---------------------------------------------------------------------------------------------
# Errors


def test_a_variable_the_model_lacks_is_a_model_error(world):
    text = "F[0,3] (F[0,1] x > 1 & G[0,1] z > 0)"
    for build_product in (FlagMDP, TauMDP, exact_product):
        with pytest.raises(ModelError, match="'z'"):
            build_product(world, text)
    with pytest.raises(ModelError, match="'z'"):
        label_states(world, decompose(parse(text)))


def test_products_over_the_budget_are_refused(world):
    # 1296 product states cannot hold even one float64 value layer in 1000 bytes
    with pytest.raises(SizeError, match="memory budget"):
        FlagMDP(world, case_2(5), memory_budget=1000)
    with pytest.raises(SizeError, match="memory budget"):
        exact_product(world, case_2(5), memory_budget=1000)
    # 902,500 full histories cannot be told apart in 1 MB (8 bytes each for their codes alone)
    with pytest.raises(SizeError, match="memory budget"):
        TauMDP(world, case_2(5), memory_budget=10**6)


def test_an_explicit_matrix_over_the_budget_is_refused(world):
    # Case study 2, h = 5: M = 36. "N" has P.nnz entries, so the explicit matrix has P.nnz·36;
    # as CSR it needs at least 8 (value) + 4 (column) bytes per entry. A budget just under
    # that still holds the implicit product but not the explicit matrix.
    north = world.action_index("N")
    entries = int((world.to_dense()[north] > 0).sum()) * 36
    product = FlagMDP(world, case_2(5), memory_budget=entries * 12 - 1)
    with pytest.raises(SizeError, match="memory budget"):
        product.transition_matrix(north)
    assert FlagMDP(world, case_2(5)).transition_matrix(north).nnz == entries


def test_initial_state_is_validated():
    world = GridWorld(6, 6)  # no initial state
    fmdp, tau_mdp = FlagMDP(world, CASE_1), TauMDP(world, CASE_1)
    for product in (fmdp, tau_mdp):
        with pytest.raises(ModelError, match="no initial state"):
            product.initial_state()
        for bad in (-1, 36, 1.5, True, "7", [7]):
            with pytest.raises(ModelError, match="initial state"):
                product.initial_state(bad)
    assert fmdp.initial_state(7) == 7 * 2
    assert tuple(map(int, fmdp.decode(fmdp.initial_state(np.int64(7))))) == (7, 0)
    assert tau_mdp.histories.history(tau_mdp.initial_state(7)) == (7,)
    placed = GridWorld(6, 6, initial=7)
    assert FlagMDP(placed, CASE_1).initial_state() == 14
    assert TauMDP(placed, CASE_1).histories.history(TauMDP(placed, CASE_1).initial_state()) == (7,)


def test_tau_mdp_with_one_state_histories_is_the_mdp():
    # τ = 1: a history is the current state, so the τ-MDP is the MDP itself.
    rng = np.random.default_rng(3)
    for _ in range(10):
        S = int(rng.integers(2, 6))
        P = rng.integers(0, 3, size=(2, S, S)).astype(float)
        P[:, np.arange(S), np.arange(S)] += 1
        P /= P.sum(axis=2, keepdims=True)
        mdp = MDP.from_dense(P, {"x": rng.integers(-1, 2, S).astype(float)})
        tau_mdp = TauMDP(mdp, "F[0,3] G[0,0] x > 0")
        assert tau_mdp.tau == 1 and tau_mdp.n_states == S
        for a in range(2):
            assert np.allclose(tau_mdp.transition_matrix(a).toarray(), P[a])


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")
