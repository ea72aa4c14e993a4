"""Tests of stlverify.mdp.io: JSON model files, round trips and every refusal."""

import json
import os
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlverify.errors import ModelError
from stlverify.mdp import (
    MDP,
    ROW_SUM_TOLERANCE,
    GridWorld,
    load_model,
    model_from_dict,
    model_to_dict,
    save_model,
)
from stlverify.mdp import io as mdp_io


def coin():
    """Three states, three actions, by hand: every probability is written out below."""
    return {
        "variables": ["x", "y"],
        "states": [[0.0, 0.0], [1.0, 0.5], [2.0, -1.0]],
        "actions": ["a", "b", "c"],
        "transitions": [
            [0, 0, 1, 0.5],
            [0, 0, 2, 0.5],
            [0, 1, 0, 1.0],
            [0, 2, 2, 1.0],
            [1, 0, 1, 1.0],
            [1, 1, 0, 0.25],
            [1, 1, 2, 0.75],
            [1, 2, 1, 1.0],
            [2, 0, 2, 1.0],
            [2, 1, 2, 1.0],
            [2, 2, 0, 1.0],
        ],
        "initial": 0,
    }


@st.composite
def models(draw):
    """A random valid MDP with awkward floats, maybe no variables, names or initial state."""
    n_states = draw(st.integers(1, 6))
    n_actions = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    P = rng.random((n_actions, n_states, n_states)) ** 3
    P[rng.random(P.shape) < 0.4] = 0.0
    P[:, np.arange(n_states), rng.integers(0, n_states, n_states)] += 1 / 3
    P /= P.sum(axis=2, keepdims=True)
    variables = draw(
        st.lists(st.sampled_from(["x", "y", "speed", "é", 'q"uote']), unique=True, max_size=3)
    )
    values = st.floats(allow_nan=False, allow_infinity=False, width=64)
    valuations = {
        v: draw(st.lists(values, min_size=n_states, max_size=n_states)) for v in variables
    }
    actions = draw(
        st.lists(
            st.text(min_size=1, max_size=4), min_size=n_actions, max_size=n_actions, unique=True
        )
    )
    initial = draw(st.none() | st.integers(0, n_states - 1))
    names = draw(st.none() | st.just([f"s{i}" for i in range(n_states)]))
    return MDP.from_dense(P, valuations, actions=actions, initial=initial, state_names=names)


# ---------------------------------------------------------------------------------------------
# Reading


def test_the_hand_written_model_reads_as_written():
    mdp = model_from_dict(coin())
    assert mdp.actions == ("a", "b", "c")
    assert mdp.initial == 0
    expected = np.zeros((3, 3, 3))
    for s, a, t, p in coin()["transitions"]:
        expected[a, s, t] = p
    np.testing.assert_array_equal(mdp.to_dense(), expected)
    np.testing.assert_array_equal(mdp.signal["x"], [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(mdp.signal["y"], [0.0, 0.5, -1.0])


def test_actions_may_be_names_or_indices():
    by_name = coin()
    actions = by_name["actions"]
    by_name["transitions"] = [[s, actions[a], t, p] for s, a, t, p in by_name["transitions"]]
    mixed = coin()
    mixed["transitions"][3][1] = "c"
    assert model_from_dict(by_name) == model_from_dict(coin()) == model_from_dict(mixed)


def test_initial_and_state_names_are_optional():
    obj = coin()
    del obj["initial"]
    assert model_from_dict(obj).initial is None
    obj["initial"] = None
    assert model_from_dict(obj).initial is None
    obj["state_names"] = ["start", "middle", "end"]
    assert model_from_dict(obj).state_names == ("start", "middle", "end")


def test_integers_are_read_as_probabilities_and_values():
    obj = coin()
    obj["states"] = [[0, 0], [1, 2], [3, 4]]
    assert model_from_dict(obj).signal["y"].tolist() == [0.0, 2.0, 4.0]


def test_load_model_reads_a_file(tmp_path):
    path = tmp_path / "coin.json"
    path.write_text(json.dumps(coin()), encoding="utf-8")
    assert load_model(path) == model_from_dict(coin())
    assert load_model(str(path)) == model_from_dict(coin())


# ---------------------------------------------------------------------------------------------
# Writing and round trips


def test_save_then_load_a_grid_world(tmp_path):
    world = GridWorld(6, 6, initial=7)
    path = tmp_path / "grid.json"
    save_model(world, path)
    loaded = load_model(path)
    assert type(loaded) is MDP
    assert loaded == world
    assert loaded.initial == 7


def test_saved_text_is_the_dict_and_one_entry_per_line(tmp_path):
    mdp = model_from_dict(coin())
    path = tmp_path / "coin.json"
    save_model(mdp, path)
    text = path.read_text(encoding="utf-8")
    assert json.loads(text) == model_to_dict(mdp)
    lines = text.splitlines()
    assert "    [1, 1, 0, 0.25]," in lines
    assert "    [2.0, -1.0]" in lines
    assert lines[0] == "{" and lines[-1] == "}"


def test_model_to_dict_of_the_hand_written_model():
    obj = model_to_dict(model_from_dict(coin()))
    # The hand-written transitions are already ordered by state, action and next state.
    assert obj == {
        **coin(),
        "transitions": [[s, a, t, float(p)] for s, a, t, p in coin()["transitions"]],
    }


def test_model_to_dict_orders_transitions_by_state_action_next_state():
    obj = coin()
    obj["transitions"].reverse()
    transitions = model_to_dict(model_from_dict(obj))["transitions"]
    assert transitions == sorted(transitions)


@settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(models())
def test_random_models_round_trip_exactly(tmp_path, mdp):
    path = tmp_path / "model.json"
    save_model(mdp, path)
    loaded = load_model(path)
    assert loaded == mdp
    assert model_from_dict(model_to_dict(mdp)) == mdp
    assert json.loads(path.read_text(encoding="utf-8")) == model_to_dict(mdp)


def test_save_model_replaces_atomically_and_leaves_nothing_behind(tmp_path, monkeypatch):
    path = tmp_path / "model.json"
    save_model(GridWorld(2, 2), path)
    before = path.read_text(encoding="utf-8")

    def fail(source, target):
        raise OSError("disk full")

    monkeypatch.setattr(mdp_io.os, "replace", fail)
    with pytest.raises(OSError, match="disk full"):
        save_model(GridWorld(3, 3), path)
    assert path.read_text(encoding="utf-8") == before
    assert sorted(os.listdir(tmp_path)) == ["model.json"]
    monkeypatch.undo()
    save_model(GridWorld(3, 3), path)
    assert load_model(path) == GridWorld(3, 3)
    assert sorted(os.listdir(tmp_path)) == ["model.json"]


def test_save_model_into_a_missing_directory_raises_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        save_model(GridWorld(2, 2), tmp_path / "missing" / "model.json")


def test_save_model_needs_an_mdp(tmp_path):
    with pytest.raises(TypeError, match="expected an MDP, got dict"):
        save_model(coin(), tmp_path / "x.json")


# ---------------------------------------------------------------------------------------------
# Refusals, each naming the first bad entry


def changed(**changes):
    obj = coin()
    obj.update(changes)
    return obj


def with_transition(i, entry):
    obj = coin()
    obj["transitions"][i] = entry
    return obj


@pytest.mark.parametrize(
    ("obj", "message"),
    [
        ([], r"^expected a JSON object at the top level, got a list$"),
        ("model", r"^expected a JSON object at the top level, got a string 'model'$"),
        (
            {**coin(), "initail": 0},
            r"^unknown key 'initail'; expected variables, states, actions, transitions, initial, state_names$",
        ),
        ({k: v for k, v in coin().items() if k != "transitions"}, r"^missing key 'transitions'$"),
        ({k: v for k, v in coin().items() if k != "variables"}, r"^missing key 'variables'$"),
        # variables
        (changed(variables="x"), r"^variables: expected a list of names, got a string 'x'$"),
        (changed(variables=["x", 1]), r"^variables\[1\]: expected a non-empty string, got 1$"),
        (
            changed(variables=["x", "x"]),
            r"^variables\[1\]: duplicate variable 'x' \(also variables\[0\]\)$",
        ),
        # states
        (changed(states={"0": [0, 0]}), r"^states: expected a list of value lists, got an object$"),
        (changed(states=[]), r"^states: expected at least one state, got none$"),
        (
            changed(states=[[0, 0], [1, 0.5], [2]]),
            r"^states\[2\]: expected 2 values \(x, y\), got 1$",
        ),
        (
            changed(states=[[0, 0], 5, [2, 1]]),
            r"^states\[1\]: expected a list of 2 values \(x, y\), got 5$",
        ),
        (
            changed(states=[[0, 0], [1, "a"], [2, 1]]),
            r"^states\[1\]\[1\]: value 'a' of variable 'y' is not a number$",
        ),
        (
            changed(states=[[0, 0], [1, True], [2, 1]]),
            r"^states\[1\]\[1\]: value True of variable 'y' is not a number$",
        ),
        (
            changed(states=[[0, 0], [1, 1], [float("nan"), 1]]),
            r"^states\[2\]\[0\]: value nan of variable 'x' is not finite$",
        ),
        (
            changed(variables=[], states=[[], [], [0]]),
            r"^states\[2\]: expected 0 values \(no variables\), got 1$",
        ),
        # actions
        (changed(actions="abc"), r"^actions: expected a list of names, got a string 'abc'$"),
        (changed(actions=[]), r"^actions: expected at least one action, got none$"),
        (
            changed(actions=["a", "b", "a"]),
            r"^actions\[2\]: duplicate action name 'a' \(also actions\[0\]\)$",
        ),
        (
            changed(actions=["a", None, "c"]),
            r"^actions\[1\]: expected a non-empty string, got None$",
        ),
        # transitions, entry by entry
        (
            changed(transitions={"0": 1}),
            r"^transitions: expected a list of \[state, action, next_state, probability\], got an object$",
        ),
        (with_transition(4, [1, 9, 1, 1.0]), r"^transitions\[4\]: action 9 out of range 0\.\.2$"),
        (
            with_transition(4, [1, "z", 1, 1.0]),
            r"^transitions\[4\]: unknown action 'z', expected one of a, b, c$",
        ),
        (
            with_transition(4, [1, 0, 1]),
            r"^transitions\[4\]: expected \[state, action, next_state, probability\], got \[1, 0, 1\]$",
        ),
        (
            with_transition(4, {"s": 1}),
            r"^transitions\[4\]: expected \[state, action, next_state, probability\]",
        ),
        (with_transition(4, [3, 0, 1, 1.0]), r"^transitions\[4\]: state 3 out of range 0\.\.2$"),
        (
            with_transition(4, [1, 0, -1, 1.0]),
            r"^transitions\[4\]: next state -1 out of range 0\.\.2$",
        ),
        (with_transition(4, [1.5, 0, 1, 1.0]), r"^transitions\[4\]: state 1\.5 is not an integer$"),
        (
            with_transition(4, [1, 0, 1, "1"]),
            r"^transitions\[4\]: probability '1' is not a number$",
        ),
        (
            with_transition(4, [1, 0, 1, float("inf")]),
            r"^transitions\[4\]: probability inf is not finite$",
        ),
        (with_transition(5, [1, 1, 0, -0.1]), r"^transitions\[5\]: probability -0\.1 is negative$"),
        (with_transition(5, [1, 1, 0, 1.1]), r"^transitions\[5\]: probability 1\.1 exceeds 1$"),
        (
            with_transition(10, [1, 1, 2, 0.75]),
            r"^transitions\[10\]: duplicate of transitions\[6\] \(state 1, action 'b', next state 2\)$",
        ),
        # row sums, by action then state
        (
            with_transition(5, [1, 1, 0, 0.15]),
            r"^row \(state 1, action 'b'\) sums to 0\.9, expected 1 \(tolerance 1e-9\)$",
        ),
        (
            with_transition(10, [2, 2, 1, 0.5]),
            r"^row \(state 2, action 'c'\) sums to 0\.5, expected 1 \(tolerance 1e-9\)$",
        ),
        (
            {**coin(), "transitions": coin()["transitions"][1:]},
            r"^row \(state 0, action 'a'\) sums to 0\.5, expected 1",
        ),
        # initial and state names
        (changed(initial=3), r"^initial state 3 out of range 0\.\.2$"),
        (changed(initial="0"), r"^initial: expected a state index, got '0'$"),
        (changed(initial=1.0), r"^initial: expected a state index, got 1\.0$"),
        (
            changed(state_names="abc"),
            r"^state_names: expected a list of names, got a string 'abc'$",
        ),
        (changed(state_names=["p", "q"]), r"^state_names: expected 3 names, got 2$"),
    ],
)
def test_malformed_models_are_refused_naming_the_first_bad_entry(obj, message):
    with pytest.raises(ModelError, match=message):
        model_from_dict(obj)


def test_entry_problems_come_before_row_sums_and_in_file_order():
    obj = coin()
    obj["transitions"][1][3] = 0.4  # row (0, a) now sums to 0.9 ...
    obj["transitions"][7] = [1, 2, 1, -1.0]  # ... but an entry is bad
    obj["transitions"][9] = [2, 1, 7, 1.0]
    with pytest.raises(ModelError, match=r"^transitions\[7\]: probability -1 is negative$"):
        model_from_dict(obj)


# ---------------------------------------------------------------------------------------------
# Files: unreadable, not JSON


def test_a_missing_file(tmp_path):
    path = tmp_path / "nothing.json"
    with pytest.raises(
        ModelError,
        match=rf"^cannot read model file {re.escape(str(path))}: No such file or directory$",
    ):
        load_model(path)


def test_a_directory(tmp_path):
    with pytest.raises(ModelError, match=r"^cannot read model file .*: Is a directory$"):
        load_model(tmp_path)


def test_a_file_that_is_not_utf8(tmp_path):
    path = tmp_path / "latin1.json"
    path.write_bytes(b'{"variables": ["\xe9"]}')
    with pytest.raises(ModelError, match=r"not UTF-8 text \(byte 16\)$"):
        load_model(path)


def test_invalid_json_carries_line_and_column(tmp_path):
    text = '{\n  "variables": ["x"],\n  "states": [[0.5]],,\n  "actions": ["a"]\n}\n'
    path = tmp_path / "broken.json"
    path.write_text(text, encoding="utf-8")
    # The second comma of ",," is on line 3; count its column by hand from the line's start.
    bad = text.index(",,") + 1
    line = text[:bad].count("\n") + 1
    column = bad - text.rfind("\n", 0, bad)
    assert (line, column) == (3, 21)
    with pytest.raises(
        ModelError, match=rf"^{re.escape(str(path))}:3:21: invalid JSON: Expecting property name"
    ):
        load_model(path)


def test_an_empty_file(tmp_path):
    path = tmp_path / "empty.json"
    path.write_text("", encoding="utf-8")
    with pytest.raises(
        ModelError, match=rf"^{re.escape(str(path))}:1:1: invalid JSON: Expecting value$"
    ):
        load_model(path)


def test_duplicate_keys_are_refused(tmp_path):
    path = tmp_path / "twice.json"
    text = json.dumps(coin())[:-1] + ', "initial": 1}'
    path.write_text(text, encoding="utf-8")
    with pytest.raises(
        ModelError, match=rf"^{re.escape(str(path))}: duplicate key 'initial' in a JSON object$"
    ):
        load_model(path)


def test_deeply_nested_json_is_refused(tmp_path):
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")
    with pytest.raises(ModelError, match=r"nested too deeply"):
        load_model(path)


def test_errors_inside_a_file_name_the_file_and_the_entry(tmp_path):
    obj = coin()
    obj["transitions"][5][3] = -0.1
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(obj), encoding="utf-8")
    with pytest.raises(
        ModelError,
        match=rf"^{re.escape(str(path))}: transitions\[5\]: probability -0\.1 is negative$",
    ):
        load_model(path)


def test_nan_literals_in_a_file_are_refused(tmp_path):
    path = tmp_path / "nan.json"
    text = json.dumps(coin()).replace("[1.0, 0.5]", "[1.0, NaN]")
    assert "NaN" in text
    path.write_text(text, encoding="utf-8")
    with pytest.raises(
        ModelError, match=r"states\[1\]\[1\]: value nan of variable 'y' is not finite$"
    ):
        load_model(path)


# ---------------------------------------------------------------------------------------------
# Random corruptions


CORRUPTIONS = {
    "negative": lambda e, n_states, n_actions: [e[0], e[1], e[2], -0.5],
    "too large": lambda e, n_states, n_actions: [e[0], e[1], e[2], 1.5],
    "state range": lambda e, n_states, n_actions: [n_states, e[1], e[2], e[3]],
    "next range": lambda e, n_states, n_actions: [e[0], e[1], n_states + 2, e[3]],
    "action range": lambda e, n_states, n_actions: [e[0], n_actions, e[2], e[3]],
    "action name": lambda e, n_states, n_actions: [e[0], "no such action", e[2], e[3]],
    "short": lambda e, n_states, n_actions: e[:3],
    "string": lambda e, n_states, n_actions: [str(e[0]), e[1], e[2], e[3]],
}


@settings(max_examples=120, deadline=None)
@given(models(), st.sampled_from(sorted(CORRUPTIONS)), st.data())
def test_random_corruptions_are_refused_naming_the_entry(mdp, kind, data):
    obj = model_to_dict(mdp)
    transitions = obj["transitions"]
    i = data.draw(st.integers(0, len(transitions) - 1))
    transitions[i] = CORRUPTIONS[kind](transitions[i], mdp.n_states, mdp.n_actions)
    with pytest.raises(ModelError, match=rf"^transitions\[{i}\]: "):
        model_from_dict(obj)


@settings(max_examples=80, deadline=None)
@given(models(), st.data())
def test_dropping_a_transition_is_refused_naming_its_row(mdp, data):
    obj = model_to_dict(mdp)
    transitions = obj["transitions"]
    i = data.draw(st.integers(0, len(transitions) - 1))
    s, a, _, p = transitions.pop(i)
    assume(p > ROW_SUM_TOLERANCE)
    # the row's last entry gone disables the action there (docs/semantics.md, "Model files")
    assume(any(u == s and b == a for u, b, _, _ in transitions))
    # Rows before (s, a) in the order action, then state, still sum to 1; (s, a) now lacks p.
    with pytest.raises(
        ModelError, match=rf"^row \(state {s}, action {re.escape(repr(mdp.actions[a]))}\) sums to"
    ):
        model_from_dict(obj)


@settings(max_examples=60, deadline=None)
@given(models(), st.data())
def test_a_short_state_is_refused_naming_it(mdp, data):
    obj = model_to_dict(mdp)
    s = data.draw(st.integers(0, mdp.n_states - 1))
    obj["states"][s] = obj["states"][s] + [0.0]
    n = len(mdp.variables)
    with pytest.raises(
        ModelError, match=rf"^states\[{s}\]: expected {n} values? \(.*\), got {n + 1}$"
    ):
        model_from_dict(obj)


# ---------------------------------------------------------------------------------------------
# Disabled actions (docs/semantics.md, "Model files")

MASKED_MODEL = {"variables": ["x"], "states": [[0], [1], [2]], "actions": ["go", "wait"],
                "transitions": [[0, "go", 1, 1.0], [1, "go", 2, 1.0], [1, "wait", 1, 1.0],
                                [2, "wait", 2, 1.0]],
                "initial": 0}


def test_an_action_without_transitions_is_disabled_and_round_trips(tmp_path):
    path = tmp_path / "masked.json"
    path.write_text(json.dumps(MASKED_MODEL))
    mdp = load_model(path)
    assert mdp.enabled.tolist() == [[True, False], [True, True], [False, True]]
    save_model(mdp, tmp_path / "again.json")
    assert load_model(tmp_path / "again.json") == mdp
    assert model_from_dict(model_to_dict(mdp)) == mdp


def test_a_state_without_transitions_is_refused_unless_it_gets_a_self_loop(tmp_path):
    dead = dict(MASKED_MODEL, transitions=MASKED_MODEL["transitions"][:3])  # state 2: none
    path = tmp_path / "dead.json"
    path.write_text(json.dumps(dead))
    with pytest.raises(ModelError, match=r"dead\.json: state 2 has no enabled action"):
        load_model(path)
    mdp = load_model(path, deadlocks="self-loop")
    assert mdp.enabled.tolist() == [[True, False], [True, True], [True, False]]
    assert mdp.distribution(2, "go")[0].tolist() == [2]
