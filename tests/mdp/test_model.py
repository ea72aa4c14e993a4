"""Tests of stlverify.mdp.model against dense arrays, plain loops and hand-worked cases."""

import pickle

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chisquare

from stlverify.errors import ModelError
from stlverify.mdp import MDP, ROW_SUM_TOLERANCE
from stlverify.mdp.model import _row_cumulative_sums

# A small model worked by hand: three states on a line, actions "left" and "right".
LEFT = [[1.0, 0.0, 0.0], [0.8, 0.2, 0.0], [0.0, 0.8, 0.2]]
RIGHT = [[0.2, 0.8, 0.0], [0.0, 0.2, 0.8], [0.0, 0.0, 1.0]]
X = [0.0, 1.0, 2.0]


def line(**kwargs):
    return MDP([LEFT, RIGHT], {"x": X}, actions=["left", "right"], **kwargs)


@st.composite
def dense_models(draw, max_states=6, max_actions=3):
    """A random (A, S, S) stochastic array with some exact zeros, and valuations."""
    n_states = draw(st.integers(1, max_states))
    n_actions = draw(st.integers(1, max_actions))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    P = rng.random((n_actions, n_states, n_states))
    P[rng.random(P.shape) < 0.5] = 0.0
    # Make sure every row has some mass, then normalise.
    P[:, np.arange(n_states), rng.integers(0, n_states, n_states)] += 0.1
    P /= P.sum(axis=2, keepdims=True)
    valuations = {f"v{i}": rng.normal(size=n_states) for i in range(draw(st.integers(0, 3)))}
    return P, valuations


# ---------------------------------------------------------------------------------------------
# Construction and read-only views


def test_properties_of_the_hand_worked_model():
    mdp = line(initial=1, state_names=["a", "b", "c"])
    assert mdp.n_states == 3
    assert mdp.n_actions == 2
    assert mdp.actions == ("left", "right")
    assert mdp.initial == 1
    assert mdp.state_names == ("a", "b", "c")
    assert mdp.variables == ("x",)
    # Non-zeros counted by hand: LEFT has 5, RIGHT has 5.
    assert mdp.n_transitions == 10
    assert all(isinstance(m, sp.csr_matrix) and m.dtype == np.float64 for m in mdp.transitions)
    np.testing.assert_array_equal(mdp.transitions[0].toarray(), LEFT)
    np.testing.assert_array_equal(mdp.transitions[1].toarray(), RIGHT)
    np.testing.assert_array_equal(mdp.to_dense(), np.array([LEFT, RIGHT]))
    np.testing.assert_array_equal(mdp.valuations["x"], X)
    np.testing.assert_array_equal(mdp.signal["x"], X)
    assert mdp.action_index("right") == 1
    assert mdp.action_index(0) == 0
    assert mdp.transition_matrix("right") is mdp.transitions[1]


def test_default_action_names_and_no_initial_state():
    mdp = MDP([LEFT, RIGHT], {"x": X})
    assert mdp.actions == ("a0", "a1")
    assert mdp.initial is None
    assert mdp.state_names is None


def test_arrays_are_read_only_and_inputs_are_copied():
    values = np.array(X)
    left = np.array(LEFT)
    mdp = MDP([left, sp.csr_matrix(RIGHT)], {"x": values})
    values[0] = 99.0
    left[0, 0] = 99.0
    assert mdp.signal["x"][0] == 0.0
    assert mdp.transitions[0][0, 0] == 1.0
    for matrix in mdp.transitions:
        for array in (matrix.data, matrix.indices, matrix.indptr):
            with pytest.raises(ValueError):
                array[0] = 0
    with pytest.raises(ValueError):
        mdp.valuations["x"][0] = 5.0
    with pytest.raises(TypeError):
        mdp.signal["y"] = np.zeros(3)
    with pytest.raises(AttributeError):
        mdp.initial = 2
    # valuations hands out a new dict: changing it leaves the model alone.
    mdp.valuations["y"] = np.zeros(3)
    assert mdp.variables == ("x",)


def test_explicit_zeros_are_not_stored():
    matrix = sp.csr_matrix(
        (np.array([1.0, 0.0, 1.0]), np.array([0, 1, 1]), np.array([0, 2, 3])), shape=(2, 2)
    )
    mdp = MDP([matrix], {})
    assert mdp.n_transitions == 2
    np.testing.assert_array_equal(mdp.distribution(0, 0)[0], [0])


def test_any_sparse_format_and_a_dense_three_dimensional_array_are_accepted():
    P = np.array([LEFT, RIGHT])
    reference = MDP.from_dense(P, {"x": X})
    assert MDP(P, {"x": X}) == reference
    assert MDP([sp.coo_matrix(LEFT), sp.csc_matrix(RIGHT)], {"x": X}) == reference
    assert MDP([sp.lil_matrix(LEFT), sp.csr_array(RIGHT)], {"x": X}) == reference


def test_integer_matrices_and_valuations_are_converted_to_float():
    mdp = MDP([np.eye(2, dtype=int)], {"x": [1, 2]})
    assert mdp.transitions[0].dtype == np.float64
    assert mdp.signal["x"].dtype == np.float64


def test_distribution_successors_and_adjacency():
    mdp = line()
    next_states, probabilities = mdp.distribution(1, "left")
    np.testing.assert_array_equal(next_states, [0, 1])
    np.testing.assert_array_equal(probabilities, [0.8, 0.2])
    # State 1 reaches 0 (left), 1 (both) and 2 (right).
    np.testing.assert_array_equal(mdp.successors(1), [0, 1, 2])
    np.testing.assert_array_equal(mdp.successors(2), [1, 2])
    expected = (np.array(LEFT) > 0) | (np.array(RIGHT) > 0)
    adjacency = mdp.adjacency()
    assert adjacency.dtype == bool
    np.testing.assert_array_equal(adjacency.toarray(), expected)
    with pytest.raises(ValueError):
        adjacency.data[0] = False


@settings(max_examples=60, deadline=None)
@given(dense_models())
def test_adjacency_and_counts_match_the_dense_array(model):
    P, valuations = model
    mdp = MDP.from_dense(P, valuations)
    assert mdp.n_transitions == np.count_nonzero(P)
    np.testing.assert_array_equal(mdp.adjacency().toarray(), (P > 0).any(axis=0))
    np.testing.assert_array_equal(mdp.to_dense(), P)
    for s in range(P.shape[1]):
        np.testing.assert_array_equal(
            mdp.successors(s), np.flatnonzero((P[:, s, :] > 0).any(axis=0))
        )


def test_with_initial_changes_only_the_initial_state():
    mdp = line(initial=0)
    other = mdp.with_initial(2)
    assert other.initial == 2
    assert mdp.initial == 0
    assert other.transitions[0] is mdp.transitions[0]
    assert other.with_initial(None).initial is None
    with pytest.raises(ModelError, match=r"initial state 3 out of range 0\.\.2"):
        mdp.with_initial(3)


def test_equality_and_hash():
    assert line() == line()
    assert hash(line()) == hash(line())
    assert line() != line(initial=0)
    assert line() != MDP([LEFT, RIGHT], {"x": X})  # other action names
    assert line() != MDP([LEFT, RIGHT], {"x": [0.0, 1.0, 3.0]}, actions=["left", "right"])
    assert line() != MDP([RIGHT, LEFT], {"x": X}, actions=["left", "right"])
    assert line() != "line"


def test_pickle_round_trip_keeps_the_model_read_only():
    mdp = line(initial=1)
    mdp.adjacency()
    copy = pickle.loads(pickle.dumps(mdp))
    assert copy == mdp
    with pytest.raises(ValueError):
        copy.transitions[0].data[0] = 0.5
    with pytest.raises(ValueError):
        copy.signal["x"][0] = 0.5
    np.testing.assert_array_equal(copy.adjacency().toarray(), mdp.adjacency().toarray())


def test_repr_is_a_short_summary():
    assert repr(line(initial=0)) == (
        "MDP(n_states=3, actions=('left', 'right'), n_transitions=10, variables=('x',), initial=0)"
    )


# ---------------------------------------------------------------------------------------------
# from_dense and from_transitions


@settings(max_examples=60, deadline=None)
@given(dense_models(), st.booleans(), st.randoms(use_true_random=False))
def test_from_transitions_equals_from_dense(model, by_name, random):
    P, valuations = model
    names = [f"act{a}" for a in range(P.shape[0])]
    entries = [(s, names[a] if by_name else a, t, P[a, s, t]) for a, s, t in zip(*np.nonzero(P))]
    random.shuffle(entries)
    built = MDP.from_transitions(P.shape[1], names, entries, valuations, initial=0)
    assert built == MDP.from_dense(P, valuations, actions=names, initial=0)


def test_from_transitions_with_a_number_of_actions():
    entries = [(0, 0, 1, 1.0), (1, 0, 0, 1.0)]
    mdp = MDP.from_transitions(2, 1, entries, {})
    assert mdp.actions == ("a0",)
    np.testing.assert_array_equal(mdp.to_dense()[0], [[0, 1], [1, 0]])


def test_from_transitions_accepts_numpy_scalars_and_a_generator():
    entries = ((np.int64(s), np.int32(0), np.int64(s), np.float32(1.0)) for s in range(3))
    assert MDP.from_transitions(3, 1, entries, {}).n_transitions == 3


def test_from_dense_rejects_a_wrong_shape():
    with pytest.raises(
        ModelError, match=r"P: expected an array of shape \(A, S, S\), got shape \(2, 2\)"
    ):
        MDP.from_dense(np.eye(2), {})
    with pytest.raises(ModelError, match=r"got shape \(1, 2, 3\)"):
        MDP.from_dense(np.zeros((1, 2, 3)), {})


# ---------------------------------------------------------------------------------------------
# Validation: every ModelError, naming the first bad entry


def with_entry(matrix, row, col, value):
    changed = np.array(matrix, dtype=float)
    changed[row, col] = value
    return changed


@pytest.mark.parametrize(
    ("transitions", "message"),
    [
        (
            [LEFT, with_entry(RIGHT, 1, 2, 0.7)],
            r"^row \(state 1, action 'right'\) sums to 0\.9, expected 1 \(tolerance 1e-9\)$",
        ),
        (
            # a row of zeros disables the action there; a state without an action is refused
            [with_entry(with_entry(LEFT, 2, 1, 0.0), 2, 2, 0.0),
             with_entry(with_entry(RIGHT, 2, 2, 0.0), 2, 1, 0.0)],
            (
                r"^state 2 has no enabled action \(every action's row is empty\), expected at "
                r"least one; deadlocks='self-loop' gives such states a self-loop under action "
                r"'left'$"
            ),
        ),
        (
            [with_entry(with_entry(LEFT, 1, 2, -0.1), 1, 1, 0.3), RIGHT],
            r"^probability -0\.1 of \(state 1, action 'left', next state 2\) is negative$",
        ),
        (
            [LEFT, with_entry(with_entry(RIGHT, 0, 0, 1.5), 0, 1, -0.5)],
            r"^probability 1\.5 of \(state 0, action 'right', next state 0\) exceeds 1$",
        ),
        (
            [with_entry(LEFT, 2, 0, np.nan), RIGHT],
            r"^probability nan of \(state 2, action 'left', next state 0\) is not finite$",
        ),
        (
            [LEFT, with_entry(RIGHT, 0, 2, np.inf)],
            r"^probability inf of \(state 0, action 'right', next state 2\) is not finite$",
        ),
    ],
)
def test_bad_probabilities_are_named(transitions, message):
    with pytest.raises(ModelError, match=message):
        MDP(transitions, {"x": X}, actions=["left", "right"])


def test_row_sums_within_the_tolerance_are_accepted_and_beyond_it_refused():
    near = with_entry(with_entry(LEFT, 1, 0, 0.8 + 0.5 * ROW_SUM_TOLERANCE), 1, 1, 0.2)
    MDP([near], {})
    far = with_entry(LEFT, 1, 0, 0.8 + 3 * ROW_SUM_TOLERANCE)
    with pytest.raises(ModelError, match=r"row \(state 1, action 'a0'\) sums to 1\.000000003,"):
        MDP([far], {})
    # Probabilities themselves must lie in [0, 1] exactly, even in a row summing to 1.
    with pytest.raises(ModelError, match=r"probability 1\.0000000005 .* exceeds 1"):
        MDP([with_entry(LEFT, 0, 0, 1.0 + 0.5 * ROW_SUM_TOLERANCE)], {})


def test_the_first_bad_entry_is_by_action_then_row_then_column():
    # Action 0 has a bad row sum at state 2; action 1 a negative entry at state 0: action first.
    bad_sum = with_entry(LEFT, 2, 2, 0.1)
    negative = with_entry(with_entry(RIGHT, 0, 0, -0.2), 0, 1, 1.2)
    with pytest.raises(ModelError, match=r"^row \(state 2, action 'a0'\)"):
        MDP([bad_sum, negative], {})
    # Within one action: a bad sum in row 0 comes before a negative entry in row 1.
    both = with_entry(with_entry(with_entry(LEFT, 0, 0, 0.5), 1, 0, -0.2), 1, 1, 1.2)
    with pytest.raises(ModelError, match=r"^row \(state 0, action 'a0'\) sums to 0\.5"):
        MDP([both], {})
    # Within one row: its entries before its sum, and by column.
    row = with_entry(with_entry(LEFT, 1, 2, 2.0), 1, 1, -0.5)
    with pytest.raises(
        ModelError, match=r"^probability -0\.5 of \(state 1, action 'a0', next state 1\)"
    ):
        MDP([row], {})


@settings(max_examples=150, deadline=None)
@given(dense_models(), st.data())
def test_random_corruptions_are_refused_naming_the_first_bad_entry(model, data):
    P, valuations = model
    P = P.copy()
    n_actions, n_states, _ = P.shape
    for _ in range(data.draw(st.integers(1, 3))):
        a = data.draw(st.integers(0, n_actions - 1))
        s = data.draw(st.integers(0, n_states - 1))
        t = data.draw(st.integers(0, n_states - 1))
        P[a, s, t] = data.draw(
            st.sampled_from([-0.25, 1.5, np.nan, np.inf, P[a, s, t] + 0.01, P[a, s, t] / 2 + 1e-3])
        )
    # The first problem by a plain scan in the documented order.
    expected = None
    for a in range(n_actions):
        for s in range(n_states):
            for t in range(n_states):
                p = P[a, s, t]
                if not np.isfinite(p):
                    expected = rf"^probability {p} of \(state {s}, action 'a{a}', next state {t}\) is not finite"
                elif p < 0 or p > 1:
                    expected = rf"^probability .* of \(state {s}, action 'a{a}', next state {t}\)"
                if expected:
                    break
            else:
                if abs(sum(P[a, s]) - 1) > ROW_SUM_TOLERANCE:
                    expected = rf"^row \(state {s}, action 'a{a}'\) sums to "
            if expected:
                break
        if expected:
            break
    if expected is None:  # the corruption happened to leave a valid model
        MDP.from_dense(P, valuations)
        return
    with pytest.raises(ModelError, match=expected):
        MDP.from_dense(P, valuations)


@pytest.mark.parametrize(
    ("transitions", "message"),
    [
        ([], r"^transitions: expected at least one action, got none$"),
        ("abc", r"^transitions: expected a sequence of \(S, S\) matrices"),
        (sp.eye(2), r"^transitions: expected a sequence of \(S, S\) matrices"),
        (
            np.eye(2),
            r"^transitions: expected A matrices \(S, S\) or an \(A, S, S\) array, got an array of shape \(2, 2\)$",
        ),
        ([[1.0, 0.0]], r"^transitions\[0\]: expected a matrix \(S, S\), got shape \(2,\)$"),
        (
            [np.ones((2, 3)) / 3],
            r"^transitions\[0\]: expected a non-empty square matrix \(S, S\), got shape \(2, 3\)$",
        ),
        ([np.zeros((0, 0))], r"^transitions\[0\]: expected a non-empty square matrix"),
        (
            [np.eye(2), np.eye(3)],
            r"^transitions\[1\]: expected shape \(2, 2\) like transitions\[0\], got \(3, 3\)$",
        ),
        ([np.eye(2), [[1, 0], [0]]], r"^transitions\[1\]: expected an array of numbers"),
        ([np.eye(2), [["a", "b"], ["c", "d"]]], r"^transitions\[1\]: expected real numbers"),
        ([np.eye(2, dtype=complex)], r"^transitions\[0\]: expected real numbers"),
        (
            [sp.eye(2, dtype=complex)],
            r"^transitions\[0\]: expected real numbers, got a matrix of complex128$",
        ),
    ],
)
def test_bad_matrices_are_named(transitions, message):
    with pytest.raises(ModelError, match=message):
        MDP(transitions, {})


@pytest.mark.parametrize(
    ("valuations", "message"),
    [
        ({"x": [0.0, 1.0]}, r"^valuation 'x': expected 3 values \(one per state\), got 2$"),
        (
            {"x": X, "y": np.zeros((3, 1))},
            r"^valuation 'y': expected 3 values \(one per state\), got an array of shape \(3, 1\)$",
        ),
        (
            {"x": X, "y": [0.0, np.nan, 1.0]},
            r"^valuation 'y' of state 1 is nan, expected a finite number$",
        ),
        (
            {"x": [0.0, 1.0, -np.inf]},
            r"^valuation 'x' of state 2 is -inf, expected a finite number$",
        ),
        ({"x": ["a", "b", "c"]}, r"^valuation 'x': expected real numbers"),
        ({"": X}, r"^valuations: expected non-empty variable names, got ''$"),
        ({3: X}, r"^valuations: expected non-empty variable names, got 3$"),
        ([X], r"^valuations: expected a mapping variable -> values"),
    ],
)
def test_bad_valuations_are_named(valuations, message):
    with pytest.raises(ModelError, match=message):
        MDP([LEFT, RIGHT], valuations)


@pytest.mark.parametrize(
    ("actions", "message"),
    [
        (["left"], r"^actions: expected 2 action names \(one per transition matrix\), got 1$"),
        (["left", "left"], r"^actions\[1\]: duplicate action name 'left' \(also actions\[0\]\)$"),
        (["left", 3], r"^actions\[1\]: expected a non-empty string, got 3$"),
        (["", "right"], r"^actions\[0\]: expected a non-empty string, got ''$"),
        ("lr", r"^actions: expected a list of names, got 'lr'$"),
    ],
)
def test_bad_action_names_are_named(actions, message):
    with pytest.raises(ModelError, match=message):
        MDP([LEFT, RIGHT], {"x": X}, actions=actions)


@pytest.mark.parametrize(
    ("initial", "message"),
    [
        (3, r"^initial state 3 out of range 0\.\.2$"),
        (-1, r"^initial state -1 out of range 0\.\.2$"),
        (1.0, r"^initial state: expected an integer index, got 1\.0$"),
        (True, r"^initial state: expected an integer index, got True$"),
    ],
)
def test_bad_initial_states_are_named(initial, message):
    with pytest.raises(ModelError, match=message):
        line(initial=initial)


def test_numpy_integer_initial_state_is_accepted():
    assert line(initial=np.int64(2)).initial == 2


@pytest.mark.parametrize(
    ("state_names", "message"),
    [
        (["a", "b"], r"^state_names: expected 3 names, got 2$"),
        (["a", "b", "a"], r"^state_names\[2\]: duplicate state name 'a' \(also state 0\)$"),
        (["a", None, "c"], r"^state_names\[1\]: expected a non-empty string, got None$"),
        ("abc", r"^state_names: expected a list of names, got 'abc'$"),
    ],
)
def test_bad_state_names_are_named(state_names, message):
    with pytest.raises(ModelError, match=message):
        line(state_names=state_names)


GOOD = [(0, 0, 0, 1.0), (1, 0, 1, 1.0)]


@pytest.mark.parametrize(
    ("entries", "message"),
    [
        (
            GOOD + [(0, 0, 1)],
            r"^entries\[2\]: expected \[state, action, next_state, probability\], got \(0, 0, 1\)$",
        ),
        (GOOD + ["0011"], r"^entries\[2\]: expected \[state, action, next_state, probability\]"),
        (GOOD + [(2, 0, 1, 0.5)], r"^entries\[2\]: state 2 out of range 0\.\.1$"),
        (GOOD + [(-1, 0, 1, 0.5)], r"^entries\[2\]: state -1 out of range 0\.\.1$"),
        (GOOD + [(0.0, 0, 1, 0.5)], r"^entries\[2\]: state 0\.0 is not an integer$"),
        (GOOD + [(True, 0, 1, 0.5)], r"^entries\[2\]: state True is not an integer$"),
        (GOOD + [(0, 2, 1, 0.5)], r"^entries\[2\]: action 2 out of range 0\.\.1$"),
        (
            GOOD + [(0, "jump", 1, 0.5)],
            r"^entries\[2\]: unknown action 'jump', expected one of go, wait$",
        ),
        (GOOD + [(0, 1.0, 1, 0.5)], r"^entries\[2\]: action 1\.0 is neither an index nor a name$"),
        (GOOD + [(0, 0, 5, 0.5)], r"^entries\[2\]: next state 5 out of range 0\.\.1$"),
        (GOOD + [(0, 0, "1", 0.5)], r"^entries\[2\]: next state '1' is not an integer$"),
        (GOOD + [(0, 1, 1, -0.1)], r"^entries\[2\]: probability -0\.1 is negative$"),
        (GOOD + [(0, 1, 1, 1.25)], r"^entries\[2\]: probability 1\.25 exceeds 1$"),
        (GOOD + [(0, 1, 1, float("nan"))], r"^entries\[2\]: probability nan is not finite$"),
        (GOOD + [(0, 1, 1, "0.5")], r"^entries\[2\]: probability '0\.5' is not a number$"),
        (GOOD + [(0, 1, 1, None)], r"^entries\[2\]: probability None is not a number$"),
        # Duplicates name both entries; the later copy with the smallest index is reported.
        (
            GOOD + [(0, 1, 0, 1.0), (1, "go", 1, 0.0)],
            r"^entries\[3\]: duplicate of entries\[1\] \(state 1, action 'go', next state 1\)$",
        ),
        (
            [(1, 1, 1, 1.0), (0, 0, 0, 1.0), (1, 1, 1, 1.0), (0, 0, 0, 1.0)],
            r"^entries\[2\]: duplicate of entries\[0\] \(state 1, action 'wait', next state 1\)$",
        ),
        # An entry problem comes before a duplicate, whatever the positions.
        (GOOD + GOOD + [(0, 0, 9, 1.0)], r"^entries\[4\]: next state 9 out of range"),
        # ... and before any row sum; a deadlock comes last: state 1 has no entries.
        (GOOD[:1] + [(0, 1, 0, 0.5)], r"^row \(state 0, action 'wait'\) sums to 0\.5"),
        (GOOD[:1], r"^state 1 has no enabled action"),
        (
            GOOD + [(0, 1, 1, 1.0), (1, 1, 0, 0.5)],
            r"^row \(state 1, action 'wait'\) sums to 0\.5, expected 1",
        ),
    ],
)
def test_bad_entries_are_named(entries, message):
    with pytest.raises(ModelError, match=message):
        MDP.from_transitions(2, ["go", "wait"], entries, {})


@pytest.mark.parametrize(
    ("n_states", "actions", "message"),
    [
        (0, 1, r"^n_states: expected a positive integer, got 0$"),
        (2.0, 1, r"^n_states: expected a positive integer, got 2\.0$"),
        (2, 0, r"^actions: expected a positive integer, got 0$"),
        (2, "go", r"^actions: expected a number of actions or a list of names, got 'go'$"),
        (2, ["go", "go"], r"^actions\[1\]: duplicate action name 'go'"),
    ],
)
def test_bad_sizes_in_from_transitions(n_states, actions, message):
    with pytest.raises(ModelError, match=message):
        MDP.from_transitions(n_states, actions, [], {})


def test_entries_must_be_a_list():
    with pytest.raises(ModelError, match=r"^entries: expected a list of \[state, action"):
        MDP.from_transitions(2, 1, 5, {})


def test_model_error_is_a_value_error():
    with pytest.raises(ValueError):
        line(initial=7)


# ---------------------------------------------------------------------------------------------
# Sampling


def test_step_on_deterministic_rows():
    swap = MDP([[[0.0, 1.0], [1.0, 0.0]]], {})
    rng = np.random.default_rng(1)
    assert [swap.step(s, 0, rng) for s in (0, 1, 0)] == [1, 0, 1]
    assert isinstance(swap.step(0, "a0", rng), int)


def test_step_frequencies_match_the_matrix():
    mdp = line()
    n = 40_000
    for state in range(3):
        for action in ("left", "right"):
            rng = np.random.default_rng(12345 + state)
            counts = np.bincount([mdp.step(state, action, rng) for _ in range(n)], minlength=3)
            expected = np.array((LEFT if action == "left" else RIGHT)[state]) * n
            assert np.all(counts[expected == 0] == 0)
            positive = expected > 0
            if positive.sum() > 1:
                assert chisquare(counts[positive], expected[positive]).pvalue > 1e-4


@settings(max_examples=25, deadline=None)
@given(dense_models(max_states=5, max_actions=2))
def test_vectorised_step_frequencies_match_the_matrix(model):
    P, valuations = model
    mdp = MDP.from_dense(P, valuations)
    n_actions, n_states, _ = P.shape
    n = 20_000
    rng = np.random.default_rng(7)
    states = np.repeat(np.arange(n_states), n)
    for a in range(n_actions):
        samples = mdp.step(states, a, rng)
        assert samples.shape == states.shape
        for s in range(n_states):
            counts = np.bincount(samples[s * n : (s + 1) * n], minlength=n_states)
            expected = P[a, s] * n
            assert np.all(counts[expected == 0] == 0)
            positive = expected > 0
            if positive.sum() > 1:
                assert (
                    chisquare(
                        counts[positive], expected[positive] * counts.sum() / expected.sum()
                    ).pvalue
                    > 1e-5
                )


def test_vectorised_step_with_mixed_actions_and_names():
    mdp = line()
    rng = np.random.default_rng(0)
    # From state 0, "left" always stays; "right" never reaches state 2.
    samples = mdp.step(np.zeros(1000, dtype=int), np.tile([0, 1], 500), rng)
    assert np.all(samples[0::2] == 0)
    assert set(samples[1::2]) == {0, 1}
    assert np.all(mdp.step(np.full(10, 2), "right", rng) == 2)


def test_step_is_reproducible_with_a_seed():
    mdp = line()
    first = [mdp.step(1, "right", np.random.default_rng(3)) for _ in range(5)]
    second = [mdp.step(1, "right", np.random.default_rng(3)) for _ in range(5)]
    assert first == second
    many = mdp.step(np.ones(50, dtype=int), 1, np.random.default_rng(3))
    assert np.array_equal(many, mdp.step(np.ones(50, dtype=int), 1, np.random.default_rng(3)))


@pytest.mark.parametrize(
    ("state", "action", "message"),
    [
        (3, 0, r"^state 3 out of range 0\.\.2$"),
        (0, 2, r"^action 2 out of range 0\.\.1$"),
        (0, "up", r"^unknown action 'up', expected one of left, right$"),
        (np.array([0, 3]), 0, r"^step: state out of range 0\.\.2$"),
        (np.array([0, 1]), np.array([0, 2]), r"^step: action out of range 0\.\.1$"),
        (np.array([0.5]), 0, r"^step: expected integer states"),
    ],
)
def test_step_refuses_bad_states_and_actions(state, action, message):
    with pytest.raises(ModelError, match=message):
        line().step(state, action, np.random.default_rng(0))


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 30), st.integers(0, 2**32 - 1))
def test_row_cumulative_sums_equal_a_plain_loop(n_rows, seed):
    rng = np.random.default_rng(seed)
    dense = rng.random((n_rows, 20)) * (rng.random((n_rows, 20)) < rng.random())
    matrix = sp.csr_matrix(dense)
    expected = []
    for row in dense:
        total = 0.0
        for value in row[row != 0]:
            total += value
            expected.append(total)
    np.testing.assert_allclose(_row_cumulative_sums(matrix), expected, rtol=1e-14, atol=0)


def test_step_keeps_tiny_probabilities_in_late_rows():
    # A single long chain with a 1e-12 probability in its last row: a global cumulative sum
    # would round it away.
    n = 200_000
    rows = np.arange(n)
    P = sp.csr_matrix((np.ones(n), (rows, rows)), shape=(n, n)).tolil()
    P[n - 1, n - 1] = 1 - 1e-12
    P[n - 1, 0] = 1e-12
    mdp = MDP([P.tocsr()], {})
    cumulative = mdp._cumulative_of(0)
    start = mdp.transitions[0].indptr[n - 1]
    assert cumulative[start] == 1e-12


# ---------------------------------------------------------------------------------------------
# Enabled actions and deadlocks (docs/semantics.md, "Model files")

# "right" is disabled in state 2, "left" in state 0
MASKED = [[[0.0, 0.0, 0.0], [0.8, 0.2, 0.0], [0.0, 0.8, 0.2]],
          [[0.2, 0.8, 0.0], [0.0, 0.2, 0.8], [0.0, 0.0, 0.0]]]


def masked_line(transitions, **kwargs):
    return MDP(transitions, {"x": X}, actions=["left", "right"], **kwargs)


def test_enabled_is_where_rows_are_not_empty():
    mdp = masked_line(MASKED)
    expected = (np.asarray(MASKED) > 0).any(axis=2).T
    np.testing.assert_array_equal(mdp.enabled, expected)
    assert mdp.enabled.dtype == bool and not mdp.enabled.flags.writeable
    assert not mdp.all_enabled and line().all_enabled
    assert mdp.first_enabled.tolist() == [1, 0, 0]
    assert [mdp.enabled_actions(s).tolist() for s in range(3)] == [[1], [0, 1], [0]]


def test_a_deadlock_is_refused_naming_the_state():
    dead = [with_entry(MASKED[0], 2, 1, 0.0), MASKED[1]]
    dead[0][2, 2] = 0.0
    with pytest.raises(ModelError, match=r"^state 2 has no enabled action"):
        masked_line(dead)
    with pytest.raises(ModelError, match=r"^state 2 \('c'\) has no enabled action"):
        masked_line(dead, state_names=["a", "b", "c"])
    both = [np.zeros((3, 3)), np.asarray(MASKED[1])]
    both[1][1] = 0.0
    with pytest.raises(ModelError, match=r"^state 1 \(and 1 more\) has no enabled action"):
        masked_line(both)


def test_storms_convention_gives_action_0_a_self_loop():
    dead = [np.asarray(MASKED[0]), np.asarray(MASKED[1])]
    dead[0][2] = 0.0  # state 2 offers nothing
    mdp = masked_line(dead, deadlocks="self-loop")
    np.testing.assert_array_equal(mdp.to_dense()[:, 2], [[0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(mdp.enabled[2], [True, False])
    assert MDP.from_dense(np.stack(dead), {"x": X}, ["left", "right"], deadlocks="self-loop") == mdp
    with pytest.raises(ModelError, match=r"^deadlocks: expected one of 'error', 'self-loop'"):
        masked_line(MASKED, deadlocks="loop")


def test_stepping_with_a_disabled_action_is_refused():
    mdp = masked_line(MASKED)
    rng = np.random.default_rng(0)
    with pytest.raises(ModelError, match=r"^action 'right' is not enabled in state 2, "
                                         r"expected one of 'left'$"):
        mdp.step(2, "right", rng)
    with pytest.raises(ModelError, match=r"^step: action 'left' is not enabled in state 0"):
        mdp.step(np.array([1, 0]), np.array([0, 0]), rng)
    assert mdp.step(np.array([1, 0]), np.array([0, 1]), rng).shape == (2,)


def test_masks_survive_pickling_networkx_and_copies():
    mdp = masked_line(MASKED)
    again = pickle.loads(pickle.dumps(mdp))
    assert again == mdp and not again.enabled.flags.writeable
    np.testing.assert_array_equal(again.enabled, mdp.enabled)
    assert MDP.from_networkx(mdp.to_networkx()) == mdp
    np.testing.assert_array_equal(mdp.with_initial(1).enabled, mdp.enabled)
