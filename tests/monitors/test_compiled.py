"""Tests of the compiled monitor against STL's semantics, by enumeration of whole trajectories.

The reference is :func:`stlverify.stl.semantics.satisfaction_trace` / ``satisfies`` — the
package's definition of the Boolean semantics, which knows nothing of automata. Every count
asserted here is the number of distinct sets of accepting continuations, found by evaluating
the formula on every trajectory over a small alphabet of valuations, never taken from the
monitor.
"""

import itertools

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from stlverify.errors import FormulaError, ModelError, SizeError
from stlverify.experiments.case_studies import CASE_STUDIES
from stlverify.mdp.gridworld import GridWorld
from stlverify.monitors import ExactMonitor
from stlverify.monitors.compiled import (
    CompiledMonitor,
    Verdict,
    all_label_classes,
    atom_truth,
    label_classes,
)
from stlverify.stl.ast import (
    Predicate,
    horizon,
)
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfaction_trace, satisfies
from stlverify.strategies import bounded_formulas as public_bounded_formulas
from stlverify.strategies import predicates

# ---------------------------------------------------------------------------------------------
# Formulas and alphabets

#: Atoms of the random formulas: two of them read the same variable, so not every truth
#: vector occurs (x >= 3 implies x > 1).
POOL = (
    Predicate.of({"x": 1}, ">", 1),
    Predicate.of({"x": 1}, ">=", 3),
    Predicate.of({"y": 1}, ">", 2),
)
#: Valuations with pairwise different truth vectors of POOL.
POINTS = tuple({"x": x, "y": y} for x in (0.0, 2.0, 3.0) for y in (0.0, 3.0))


def bounded_formulas(predicates=POOL, max_depth=3, max_horizon=6):
    """:func:`stlverify.strategies.bounded_formulas` over this module's pool by default."""
    return public_bounded_formulas(predicates, max_depth, max_horizon)


def points_signal(points, order):
    """The signal visiting ``points[order[0]], points[order[1]], …``."""
    order = np.asarray(order, dtype=np.int64)
    return {name: np.array([p[name] for p in points])[order] for name in points[0]}


def letters_of(monitor, points):
    """Letter index of each point, and the monitor's classes being exactly those letters."""
    truth = atom_truth(monitor.formula, points_signal(points, range(len(points))))
    return monitor.classify(truth)


def distinct_points(formula, points):
    """`points` with one representative per truth vector of `formula`'s atoms."""
    truth = atom_truth(formula, points_signal(points, range(len(points))))
    _, first = np.unique(truth, axis=0, return_index=True)
    return [points[i] for i in sorted(first)]


def compiled_over(formula, points, **options):
    truth = atom_truth(formula, points_signal(points, range(len(points))))
    return CompiledMonitor(formula, label_classes(truth)[0], **options)


def all_verdicts(formula, points):
    """Verdict of `formula` on every trajectory of T + 1 points, shape ``(P,) * (T + 1)``.

    All P^(T+1) trajectories are laid end to end in one signal; the formula evaluated at the
    first sample of each reads exactly its own T + 1 samples.
    """
    length = horizon(formula) + 1
    P = len(points)
    order = np.array(list(itertools.product(range(P), repeat=length)), dtype=np.int64)
    verdicts = satisfaction_trace(formula, points_signal(points, order.ravel()))
    return verdicts[::length][: P**length].reshape((P,) * length), order


def run_all(monitor, points, order):
    """Monitor state after each prefix of every trajectory, shape ``(T + 2, P^(T+1))``."""
    letter = letters_of(monitor, points)[order]
    states = np.zeros((order.shape[1] + 1, order.shape[0]), dtype=np.int64)
    states[0] = monitor.initial
    for t in range(order.shape[1]):
        states[t + 1] = monitor.next_state[states[t], letter[:, t]]
    return states


def cylinder(row, P):
    """A set of continuations with the trailing letters it does not depend on removed."""
    row = np.asarray(row, dtype=bool)
    length = round(np.log(len(row)) / np.log(P)) if len(row) > 1 else 0
    while length > 0:
        table = row.reshape(-1, P)
        if not (table == table[:, :1]).all():
            break
        row, length = table[:, 0], length - 1
    return length, row.tobytes()


def independent_counts(formula, points):
    """Per layer t, the number of distinct sets of accepting continuations of t-state prefixes,
    and the number of distinct ones over all layers (sets compared as cylinders)."""
    verdicts, _ = all_verdicts(formula, points)
    P, length = len(points), verdicts.ndim
    per_layer, everything = [], set()
    for t in range(length + 1):
        rows = np.unique(verdicts.reshape(P**t, P ** (length - t)), axis=0)
        per_layer.append(len(rows))
        everything.update(cylinder(row, P) for row in rows)
    return tuple(per_layer), len(everything)


def check_against_enumeration(monitor, points):
    """Every prefix: decided verdicts agree with every continuation; states ⇔ continuation sets."""
    verdicts, order = all_verdicts(monitor.formula, points)
    P, length = len(points), verdicts.ndim
    states = run_all(monitor, points, order)
    for t in range(length + 1):
        rows = verdicts.reshape(P**t, P ** (length - t))
        state = states[t][:: P ** (length - t)]
        verdict = monitor.verdict[state]
        everywhere, nowhere = rows.all(axis=1), ~rows.any(axis=1)
        assert everywhere[verdict == Verdict.ACCEPTED].all()
        assert nowhere[verdict == Verdict.REJECTED].all()
        # same monitor state => same set of accepting continuations
        _, first, inverse = np.unique(state, return_index=True, return_inverse=True)
        assert (rows == rows[first[inverse.ravel()]]).all()
        if monitor.minimised:
            assert (verdict[everywhere] == Verdict.ACCEPTED).all()
            assert (verdict[nowhere] == Verdict.REJECTED).all()
            # different states => different sets, so the layer is as small as it can be
            assert len(np.unique(rows, axis=0)) == len(first) == monitor.layer_sizes[t]
    if monitor.minimised:
        assert independent_counts(monitor.formula, points) == (
            monitor.layer_sizes, monitor.n_states
        )
    # at T + 1 the verdict is total and equals the semantics
    final = monitor.verdict[states[length]]
    assert (final != Verdict.OPEN).all()
    assert ((final == Verdict.ACCEPTED) == verdicts.ravel()).all()


# ---------------------------------------------------------------------------------------------
# 1. the reference itself


def test_enumeration_reference_agrees_with_satisfies_trace_by_trace():
    formula = parse("(x > 1) U[1,2] (y > 2)")
    points = [POINTS[0], POINTS[3], POINTS[1]]
    verdicts, order = all_verdicts(formula, points)
    for k, trajectory in enumerate(order):
        assert verdicts.ravel()[k] == satisfies(formula, points_signal(points, trajectory))
    assert 0 < verdicts.sum() < verdicts.size


def test_cylinder_drops_exactly_the_letters_a_set_ignores():
    P = 2
    assert cylinder([True, True, True, True], P) == (0, np.array([True]).tobytes())
    assert cylinder([True, True, False, False], P)[0] == 1  # depends on the first letter only
    assert cylinder([True, False, True, False], P)[0] == 2


# ---------------------------------------------------------------------------------------------
# 2. random formulas: the verdict at T, early verdicts, states and their continuations


@settings(max_examples=150, deadline=None)
@given(formula=bounded_formulas(), data=st.data(), minimise=st.booleans())
def test_verdict_after_T_plus_1_states_is_satisfies(formula, data, minimise):
    T = horizon(formula)
    trajectory = data.draw(st.lists(st.integers(0, len(POINTS) - 1), min_size=T + 1,
                                    max_size=T + 1))
    signal = points_signal(POINTS, trajectory)
    expected = satisfies(formula, signal)
    for classes in (None, label_classes(atom_truth(formula, points_signal(POINTS, range(6))))[0]):
        monitor = CompiledMonitor(formula, classes, minimise=minimise)
        _, verdicts = monitor.run(atom_truth(formula, signal))
        assert verdicts[-1] == (Verdict.ACCEPTED if expected else Verdict.REJECTED)
        decided = verdicts != Verdict.OPEN
        if decided.any():  # absorbing: the first verdict is the last
            assert (verdicts[np.argmax(decided):] == verdicts[-1]).all()


@settings(max_examples=120, deadline=None)
@given(formula=bounded_formulas(), chosen=st.sets(st.integers(0, 5), min_size=2, max_size=3),
       minimise=st.booleans())
def test_every_prefix_against_every_continuation(formula, chosen, minimise):
    points = distinct_points(formula, [POINTS[i] for i in sorted(chosen)])
    monitor = compiled_over(formula, points, minimise=minimise)
    check_against_enumeration(monitor, points)


@settings(max_examples=80, deadline=None)
@given(data=st.data(), minimise=st.booleans())
def test_random_affine_predicates_and_random_valuations(data, minimise):
    # predicates of both variables with every comparison, valuations on a grid that hits
    # their bounds, so <, <=, >, >= differ
    pool = data.draw(st.lists(predicates(("x", "y")), min_size=1, max_size=3, unique=True))
    formula = data.draw(bounded_formulas(tuple(pool), max_horizon=5))
    grid = st.integers(-6, 6).map(lambda k: k / 2)
    points = data.draw(st.lists(st.fixed_dictionaries({"x": grid, "y": grid}), min_size=2,
                                max_size=3))
    points = distinct_points(formula, points)
    if len(points) < 2:
        points = distinct_points(formula, [*points, *POINTS])[:3]
    monitor = compiled_over(formula, points, minimise=minimise)
    check_against_enumeration(monitor, points)


@settings(max_examples=100, deadline=None)
@given(formula=bounded_formulas(), data=st.data(), minimise=st.booleans())
def test_residual_of_each_state_is_what_the_rest_must_satisfy(formula, data, minimise):
    T = horizon(formula)
    trajectory = data.draw(st.lists(st.integers(0, 5), min_size=T + 1, max_size=T + 1))
    signal = points_signal(POINTS, trajectory)
    whole = satisfies(formula, signal)
    monitor = CompiledMonitor(formula, minimise=minimise)
    states, _ = monitor.run(atom_truth(formula, signal))
    for t, state in enumerate(states):
        text = monitor.residual(int(state))
        if text in ("true", "false"):
            assert (text == "true") == whole
            continue
        residual = parse(text)
        assert horizon(residual) <= T - t  # read back, it still fits in the states to come
        rest = {name: values[t:] for name, values in signal.items()}
        assert satisfies(residual, rest) == whole


def test_most_random_formulas_are_not_decided_by_their_first_state():
    # Guard for the property tests above: the strategy is steered to formulas that stay open
    # after s_0 over the six points, so early verdicts and layers are really exercised.
    open_after_first, depths = [], []

    rng = np.random.default_rng(1)

    @settings(max_examples=200, deadline=None, derandomize=True, database=None,
              phases=[Phase.generate])
    @given(bounded_formulas())
    def collect(formula):
        # open after s_0 = for some first state both outcomes occur, among 40 random
        # continuations of each of the six first states (a lower bound on openness)
        T = horizon(formula)
        order = rng.integers(0, len(POINTS), (len(POINTS), 40, T + 1))
        order[:, :, 0] = np.arange(len(POINTS))[:, None]
        signal = points_signal(POINTS, order.ravel())
        verdicts = satisfaction_trace(formula, signal)[:: T + 1][: order[..., 0].size]
        verdicts = verdicts.reshape(len(POINTS), 40)
        open_after_first.append(bool((verdicts.any(axis=1) & ~verdicts.all(axis=1)).any()))
        depths.append(T)

    collect()
    assert np.mean(open_after_first) >= 0.3
    assert np.mean(np.array(depths) >= 3) >= 0.3


# ---------------------------------------------------------------------------------------------
# 3. six hand-written formulas: state counts against enumeration

SIX = [
    "F[0,6] (x>4 & y>4)",
    "G[0,10] (x > 1 -> F[0,3] y > 2)",
    "F[0,5] (x>1 U[0,2] y>2)",
    "!F[0,3] x>4",
    "G[0,5] F[0,2] G[0,1] x > 1",
    "G[0,4] (F[0,2] x>1 | !G[0,1] y>1)",
]


def realising(formula, truth_vectors):
    """A valuation per truth vector; each atom of these formulas reads its own variable."""
    points = []
    for vector in truth_vectors:
        point = {}
        for atom, holds in zip(formula_atoms(formula), vector, strict=True):
            ((name, coefficient),) = atom.terms
            assert coefficient == 1 and atom.op == ">"
            point[name] = atom.bound + (1.0 if holds else -1.0)
        points.append(point)
    return points


def formula_atoms(formula):
    return CompiledMonitor(formula, minimise=False).atoms


@pytest.mark.parametrize("text", SIX)
def test_six_formulas_have_as_many_states_as_continuation_sets(text):
    formula = parse(text)
    n_atoms = len(formula_atoms(formula))
    vectors = all_label_classes(n_atoms)
    if len(vectors) ** (horizon(formula) + 1) > 70_000:
        # G[0,10] (x > 1 -> F[0,3] y > 2): 4^14 trajectories are too many; two letters, a
        # trigger without response and a response without trigger
        vectors = np.array([[True, False], [False, True]])
    points = realising(formula, vectors)
    monitor = CompiledMonitor(formula, vectors)
    check_against_enumeration(monitor, points)
    unminimised = CompiledMonitor(formula, vectors, minimise=False)
    check_against_enumeration(unminimised, points)
    assert unminimised.n_states >= monitor.n_states


def test_counts_of_three_of_the_six_over_all_letters_derived_by_hand():
    # F[0,6] g: "not yet" after 0..6 states, then the two verdicts.
    assert CompiledMonitor(SIX[0]).n_states == 7 + 2
    # !F[0,3] p = G[0,3] !p: "never so far" after 0..3 states, then the two verdicts.
    assert CompiledMonitor(SIX[3]).n_states == 4 + 2
    # G[0,10] (p -> F[0,3] q), four letters. After t = 1..9 states: the rest of the G and the
    # earliest open deadline F[0,d] q, d in {2, 1, 0} as far as t allows (a trigger p & !q at
    # t-1 leaves d = 2): 1 + min(t, 3) residuals. After 10: only (p -> F[0,3] q) & F[0,d] q
    # is left, which for each open d is just F[0,d] q; after 11..13 the G is over and the same
    # F[0,d] q, d = 2, 1, 0, remain (shared by those layers). So: the initial state, the t =
    # 1..9 ones, the deadline-free one after 10, three F[0,d] q, and the two verdicts.
    count = 1 + sum(1 + min(t, 3) for t in range(1, 10)) + 1 + 3 + 2
    assert CompiledMonitor(SIX[1]).n_states == count


# ---------------------------------------------------------------------------------------------
# 4. the paper's fragment: compared with the exact counter monitor

@pytest.mark.parametrize("study", CASE_STUDIES, ids=lambda s: s.name)
def test_fragment_case_studies_per_layer_no_larger_than_the_exact_monitor(study):
    formula = parse(study.spec)
    world = GridWorld(6, 6)
    classes, _ = label_classes(atom_truth(formula, world.signal))
    monitor = CompiledMonitor(formula, classes)
    exact = ExactMonitor(formula)
    # At time t the residual is fixed by the exact monitor's state, unless the outer operator
    # is already decided (one absorbing verdict more).
    assert max(monitor.layer_sizes) <= exact.n_states + 1
    assert len(monitor.layer_sizes) == horizon(formula) + 2
    # the exact monitor is exact too: along random grid trajectories both agree on Φ
    rng = np.random.default_rng(7)
    truth = atom_truth(formula, world.signal)
    for _ in range(30):
        path = rng.integers(0, world.n_states, horizon(formula) + 1)
        signal = {name: np.asarray(values)[path] for name, values in world.signal.items()}
        _, verdicts = monitor.run(truth[path])
        assert (verdicts[-1] == Verdict.ACCEPTED) == satisfies(formula, signal)


# ---------------------------------------------------------------------------------------------
# 5. the product recipe: Pr[Φ] of a Markov chain by backward induction on (state, monitor)


@settings(max_examples=40, deadline=None)
@given(formula=bounded_formulas(max_horizon=4), data=st.data())
def test_backward_induction_on_the_product_is_the_sum_over_trajectories(formula, data):
    n = 3
    weights = np.array(data.draw(st.lists(st.integers(0, 3), min_size=n * n, max_size=n * n)),
                       dtype=float).reshape(n, n) + np.eye(n)
    P = weights / weights.sum(axis=1, keepdims=True)
    states_of = data.draw(st.lists(st.integers(0, 5), min_size=n, max_size=n))
    check_product_recipe(formula, P, states_of)


def test_product_recipe_on_a_chain_where_the_probability_is_strictly_inside():
    P = np.array([[0.5, 0.5, 0.0], [0.2, 0.3, 0.5], [0.0, 0.6, 0.4]])
    formula = parse("G[0,3] (x > 1 -> F[0,2] y > 2) & F[1,4] (x >= 3 U[0,1] y > 2)")
    probability = check_product_recipe(formula, P, [0, 2, 5])
    assert 0.05 < probability < 0.95


def check_product_recipe(formula, P, states_of):
    """Pr[Φ] from state 0 by backward induction on (state, monitor state), checked against
    the sum over all trajectories; returns it."""
    n = len(P)
    valuations = points_signal(POINTS, states_of)
    s0 = 0
    T = horizon(formula)
    # the recipe documented in docs/stl.md, "Any bounded formula on an MDP"
    truth = atom_truth(formula, valuations)
    classes, class_of = label_classes(truth)
    monitor = CompiledMonitor(formula, classes)
    nxt = monitor.next_state  # (M, L)
    accepted = monitor.verdict == Verdict.ACCEPTED
    value = accepted[nxt[:, class_of]].T.astype(float)  # V_T(s, m), shape (S, M)
    for _ in range(T):
        previous = np.empty_like(value)
        for label in range(len(classes)):
            rows = np.flatnonzero(class_of == label)
            previous[rows] = P[rows] @ value[:, nxt[:, label]]
        value = previous
    # brute force: every trajectory s_0 … s_T, its probability and its verdict
    expected = 0.0
    for tail in itertools.product(range(n), repeat=T):
        path = (s0, *tail)
        probability = np.prod([P[a, b] for a, b in itertools.pairwise(path)])
        signal = {name: np.asarray(values)[list(path)] for name, values in valuations.items()}
        expected += probability * satisfies(formula, signal)
    assert value[s0, monitor.initial] == pytest.approx(expected, abs=1e-12)
    # the same, keeping only each time's layer of monitor states
    layers = monitor.layers
    value = accepted[nxt[layers[T]][:, class_of]].T.astype(float)  # (S, len(layers[T]))
    for t in range(T - 1, -1, -1):
        local = monitor.layer_next(t)
        assert (layers[t + 1][local] == nxt[layers[t]]).all()
        previous = np.empty((n, len(layers[t])))
        for label in range(len(classes)):
            rows = np.flatnonzero(class_of == label)
            previous[rows] = P[rows] @ value[:, local[:, label]]
        value = previous
    assert layers[0].tolist() == [monitor.initial]
    assert value[s0, 0] == pytest.approx(expected, abs=1e-12)
    return expected


# ---------------------------------------------------------------------------------------------
# 6. sizes, inputs, helpers


def test_memory_budget_and_state_cap_refuse_before_building():
    spec = "G[0,12] (F[0,5] x > 1 & F[0,5] y > 1)"
    full = CompiledMonitor(spec)
    with pytest.raises(SizeError, match="max_states=10"):
        CompiledMonitor(spec, max_states=10)
    CompiledMonitor(spec, max_states=full.n_residuals)
    with pytest.raises(SizeError, match="max_states"):
        CompiledMonitor(spec, max_states=full.n_residuals - 1)
    with pytest.raises(SizeError, match="compiled monitor"):
        CompiledMonitor(spec, memory_budget=50_000)
    with pytest.raises(SizeError, match="label classes of 40 atoms"):
        all_label_classes(40)


def test_bad_inputs_name_what_was_expected():
    with pytest.raises(FormulaError, match="expected a Formula"):
        CompiledMonitor(42)
    with pytest.raises(ModelError, match=r"expected shape \(L, 2\)"):
        CompiledMonitor("F[0,2] (x > 1 & y > 1)", [[True, False, True]])
    with pytest.raises(ModelError, match="distinct rows"):
        CompiledMonitor("F[0,2] (x > 1 & y > 1)", [[True, False], [True, False]])
    monitor = CompiledMonitor("F[0,2] (x > 1 & y > 1)", [[False, False], [True, True]])
    with pytest.raises(ModelError, match=r"state 1: truth vector \[1, 0\]"):
        monitor.classify([[True, True], [True, False]])
    with pytest.raises(ModelError, match="variable 'y'"):
        atom_truth("F[0,2] (x > 1 & y > 1)", {"x": [0, 1]})


def test_atom_truth_and_classes_against_the_comparisons_written_out():
    valuations = {"x": np.array([0.0, 1.0, 2.0, 3.0]), "y": np.array([3.0, 0.0, 3.0, 3.0])}
    truth = atom_truth("G[0,3] (x > 1 -> F[0,2] (x >= 3 | y > 2))", valuations)
    x, y = valuations["x"], valuations["y"]
    assert (truth == np.stack([x > 1, x >= 3, y > 2], axis=1)).all()
    classes, class_of = label_classes(truth)
    assert len(classes) == len({tuple(row) for row in truth.tolist()})
    assert (classes[class_of] == truth).all()
    monitor = CompiledMonitor("G[0,3] (x > 1 -> F[0,2] (x >= 3 | y > 2))", classes)
    assert (monitor.classify(truth) == class_of).all()
    # update() has the counter monitors' (labels, states) layout
    assert (monitor.update(classes) == monitor.next_state.T).all()

