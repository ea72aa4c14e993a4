"""Tests of stlverify.solve.unrolled and of the DRN/PRISM exporters in stlverify.mdp.io.

Every number checked here is computed independently: Problem 1's value by brute force over
history-dependent policies straight from STL's semantics, or by backward induction on the
implicit product written out in this file; the files are parsed back by readers written here
(PRISM) or checked against Storm itself.
"""

import tempfile
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import (
    Tally,
    brute_force_optimum,
    extra,
    is_strict,
    masked_instances,
    masked_models,
    mixing_models,
    needs,
    steered_formulas,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import breadth_first_order

from stlverify.errors import ModelError, SizeError
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.io import export_drn, export_prism, read_drn
from stlverify.mdp.model import MDP
from stlverify.product import exact_product
from stlverify.stl.fragment import decompose
from stlverify.stl.parse import parse
from stlverify.strategies import fragment_formulas
from stlverify.solve.unrolled import ACCEPT, REJECT, reachability_probability, unrolled_product

# Multiples of 0.5 in [-5, 5], like the predicates' bounds in stlverify.strategies: ties happen.
VALUES = tuple(k / 2 for k in range(-10, 11))
CASE_STUDY_2 = "G[0,12] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"


@st.composite
def small_mdps(draw, max_states=3, max_actions=2):
    """Random MDPs with valuations x, y; probabilities like 1/3 that have no short decimal."""
    n_states = draw(st.integers(1, max_states))
    n_actions = draw(st.integers(1, max_actions))
    weights = np.array(
        draw(
            st.lists(
                st.integers(0, 3),
                min_size=n_actions * n_states * n_states,
                max_size=n_actions * n_states * n_states,
            )
        ),
        dtype=float,
    ).reshape(n_actions, n_states, n_states)
    for a in range(n_actions):
        for s in range(n_states):
            weights[a, s, draw(st.integers(0, n_states - 1))] += 1
    P = weights / weights.sum(axis=2, keepdims=True)
    valuations = {
        name: draw(st.lists(st.sampled_from(VALUES), min_size=n_states, max_size=n_states))
        for name in ("x", "y")
    }
    initial = draw(st.integers(0, n_states - 1))
    return MDP.from_dense(P, valuations, initial=initial)


def instances(max_states=3, max_actions=2, max_bound=2):
    return st.tuples(
        small_mdps(max_states, max_actions),
        fragment_formulas(("x", "y"), max_subformulas=2, max_bound=max_bound),
    )


def brute_force(mdp, formula, maximise=True):
    """Problem 1 over history-dependent policies: the shared expectimax of tests/conftest.py.

    The value of a full trajectory ``s_0 … s_T`` is whether STL's semantics says it satisfies
    Φ at time 0; a shorter history is worth the best (or worst) action's expected value.
    """
    return brute_force_optimum(mdp, formula, mdp.initial, max if maximise else min)


def backward_induction(mdp, formula, initial):
    """Problem 1 on the implicit product MDP × exact monitor × {undecided} × time.

    As docs/semantics.md, "Problems 1 and 3" defines it.

    ``W_t(s, m)``: the best probability of Φ from (s, m) at time t when nothing was decided
    before t. At t = T it is sat; before, a decided window gives 1 (F, sat) or 0 (G, not
    sat), anything else the best action's expectation of ``W_{t+1}``.
    """
    parts = decompose(parse(formula) if isinstance(formula, str) else formula)
    product = exact_product(mdp, parts)
    sat = product.sat
    values = sat.astype(float)
    for t in range(parts.T - 1, -1, -1):
        best, _ = product.backup(values)
        if t >= parts.a + parts.H:
            if parts.outer == "F":
                best = np.where(sat, 1.0, best)
            else:
                best = np.where(sat, best, 0.0)
        values = best
    s, m = product.decode(product.initial_state(initial))
    return float(values[s, m])


def same_matrix(a, b):
    """Exactly equal in canonical CSR form: same pattern, same doubles."""
    a, b = sp.csr_matrix(a), sp.csr_matrix(b)
    a.sort_indices()
    b.sort_indices()
    return (
        a.shape == b.shape
        and np.array_equal(a.indptr, b.indptr)
        and np.array_equal(a.indices, b.indices)
        and np.array_equal(a.data, b.data)
    )


def read_prism(prefix):
    """PRISM's explicit files, parsed as PRISM's importer does (fields split on one space)."""
    tra = Path(f"{prefix}.tra").read_text().splitlines()
    n_states, n_choices, n_transitions = map(int, tra[0].split(" "))
    entries = [line.split(" ")[:4] for line in tra[1:]]  # an action name may follow
    assert len(entries) == n_transitions
    n_actions = n_choices // n_states
    matrices = [sp.lil_matrix((n_states, n_states)) for _ in range(n_actions)]
    for s, a, t, p in entries:
        assert matrices[int(a)][int(s), int(t)] == 0, "a transition listed twice"
        matrices[int(a)][int(s), int(t)] = float(p)
    order = [(int(s), int(a), int(t)) for s, a, t, _ in entries]
    assert order == sorted(order)

    sta = Path(f"{prefix}.sta").read_text().splitlines()
    assert sta[0].startswith("(") and sta[0].endswith(")")
    names = sta[0][1:-1].split(",")
    rows = []
    for i, line in enumerate(sta[1:]):
        index, values = line.split(":")
        assert int(index) == i
        assert values.startswith("(") and values.endswith(")")
        rows.append([int(v) for v in values[1:-1].split(",")])
    valuations = {name: np.array(column, float) for name, column in zip(names, zip(*rows))}

    lab = Path(f"{prefix}.lab").read_text().splitlines()
    declared = {}
    for token in lab[0].split(" "):
        number, name = token.split("=")
        assert name.startswith('"') and name.endswith('"')
        declared[int(number)] = name[1:-1]
    assert declared[0] == "init" and declared[1] == "deadlock"
    labels = {name: np.zeros(n_states, bool) for name in declared.values()}
    for line in lab[1:]:
        state, ids = line.split(":")
        for i in ids.split():
            labels[declared[int(i)]][int(state)] = True
    return n_choices, [m.tocsr() for m in matrices], valuations, labels


# ----------------------------------------------------------------------------------------
# The unrolled product


def steered_instances(max_states=3, max_actions=2, max_bound=2):
    """(mdp, formula), steered towards probabilities strictly inside (0, 1): rows that mix
    and thresholds between the states' values (tests/conftest.py); one draw in three from
    :func:`instances` as it is."""

    def build(model, formula):
        P, valuations, s0 = model
        return MDP.from_dense(P, valuations, initial=s0), formula

    steered = st.builds(
        build, mixing_models(n_states=(1, max_states), n_actions=(1, max_actions)),
        steered_formulas(max_subformulas=2, max_bound=max_bound),
    )
    return st.one_of(steered, steered, instances(max_states, max_actions, max_bound))


# A draw with Pmax and Pmin in {0, 1} is kept one time in three; the share of the others is
# asserted at the end of this file.
TALLY = Tally()


@settings(max_examples=100, suppress_health_check=[HealthCheck.too_slow,
                                                   HealthCheck.filter_too_much])
@given(steered_instances(), st.integers(0, 2))
def test_unrolled_value_is_problem_1_by_brute_force(instance, keep):
    mdp, formula = instance
    unrolled = unrolled_product(mdp, formula)
    values = []
    for maximise in (True, False):
        value = reachability_probability(unrolled, maximise)[unrolled.initial]
        assert value == pytest.approx(brute_force(mdp, formula, maximise), abs=1e-12)
        values.append(value)
    TALLY.steer("unrolled", any(is_strict(value) for value in values), keep == 0)


@settings(max_examples=60, deadline=None)
@given(instances(max_states=4, max_actions=3, max_bound=3))
def test_unrolled_structure(instance):
    mdp, formula = instance
    unrolled = unrolled_product(mdp, formula)
    parts = decompose(formula)
    T, n = parts.T, unrolled.n_states
    assert unrolled.horizon == T and len(unrolled.layer_bounds) == T + 1
    assert unrolled.layer_bounds[0] == 2 and unrolled.layer_bounds[-1] == n
    # absorbing reject and accept, labelled as such
    for matrix in unrolled.mdp.transitions:
        assert matrix[REJECT].toarray().ravel().tolist() == [1.0] + [0.0] * (n - 1)
        assert matrix[ACCEPT].toarray().ravel().tolist() == [0.0, 1.0] + [0.0] * (n - 2)
    assert np.flatnonzero(unrolled.labels["reject"]).tolist() == [REJECT]
    assert np.flatnonzero(unrolled.labels["accept"]).tolist() == [ACCEPT]
    assert np.flatnonzero(unrolled.labels["init"]).tolist() == [unrolled.initial]
    # layer t holds time t, and moves only to layer t + 1 or to reject/accept
    bounds = unrolled.layer_bounds
    for t in range(T):
        assert (unrolled.time[bounds[t] : bounds[t + 1]] == t).all()
        next_layer = (bounds[t + 1], bounds[t + 2]) if t + 2 <= T else (n, n)
        for matrix in unrolled.mdp.transitions:
            targets = matrix[bounds[t] : bounds[t + 1]].indices
            assert ((targets < 2) | ((targets >= next_layer[0]) & (targets < next_layer[1]))).all()
    # (t, s, m) distinct, in lexicographic order, and the valuations say the same
    keys = list(zip(unrolled.time[2:], unrolled.state[2:], unrolled.monitor_state[2:]))
    assert keys == sorted(set(keys))
    assert np.array_equal(unrolled.mdp.signal["time"], unrolled.time)
    assert np.array_equal(unrolled.mdp.signal["state"], unrolled.state)
    # decided on entering: no layer state is decided at its own time
    sat = exact_product(mdp, parts).sat[unrolled.state[2:], unrolled.monitor_state[2:]]
    window = unrolled.time[2:] >= parts.a + parts.H
    assert not (window & (sat if parts.outer == "F" else ~sat)).any()
    # every layer state is reachable from the initial one
    reached = np.zeros(n, bool)
    reached[breadth_first_order(unrolled.mdp.adjacency(), unrolled.initial)[0]] = True
    assert reached[2:].all()
    # every action of the original model, with the same row sums
    assert unrolled.mdp.actions == mdp.actions
    assert unrolled.n_transitions == sum(m.nnz for m in unrolled.mdp.transitions)
    assert unrolled.n_choices == n * mdp.n_actions


def test_decided_initial_state_carries_init():
    # a + H = 0: Φ = F[0,1] G[0,0] x > 0 is decided in the initial state when x > 0 there
    mdp = MDP([[[0.5, 0.5], [0.5, 0.5]]], {"x": [1.0, 0.0]}, initial=0)
    unrolled = unrolled_product(mdp, "F[0,1] G[0,0] x > 0")
    assert unrolled.initial == ACCEPT and unrolled.n_states == 2
    assert unrolled.labels["init"].tolist() == [False, True]
    # G[0,1] G[0,0] x > 0 from state 1 is violated at once
    unrolled = unrolled_product(mdp, "G[0,1] G[0,0] x > 0", initial=1)
    assert unrolled.initial == REJECT
    assert reachability_probability(unrolled)[unrolled.initial] == 0.0


def test_size_error_before_allocating():
    world = GridWorld(6, 6)
    with pytest.raises(SizeError, match="unrolled product"):
        unrolled_product(world, CASE_STUDY_2.format(h=5), world.cell_of(1.5, 1.5), 2**16)


def test_case_study_2_matches_backward_induction_on_the_product():
    world = GridWorld(6, 6)
    for h in (2, 4, 5):
        spec = CASE_STUDY_2.format(h=h)
        for point in ((1.5, 1.5), (0.5, 0.5), (2.5, 2.5)):
            s0 = world.cell_of(*point)
            unrolled = unrolled_product(world, spec, s0)
            value = reachability_probability(unrolled)[unrolled.initial]
            assert value == pytest.approx(backward_induction(world, spec, s0), abs=1e-12)


# ----------------------------------------------------------------------------------------
# Export and read-back


@settings(max_examples=60, deadline=None)
@given(instances(max_states=4, max_actions=3, max_bound=3))
def test_drn_round_trip(instance):
    mdp, formula = instance
    unrolled = unrolled_product(mdp, formula)
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "model.drn"
        counts = export_drn(unrolled.mdp, path, unrolled.labels)
        matrices, labels = read_drn(path)
        text = path.read_text()
    assert (counts.states, counts.choices, counts.transitions) == (
        unrolled.n_states,
        unrolled.n_choices,
        unrolled.n_transitions,
    )
    assert len(matrices) == unrolled.n_actions
    assert all(same_matrix(a, b) for a, b in zip(matrices, unrolled.mdp.transitions))
    assert set(labels) == {"init", "accept", "reject"}
    for name, marked in unrolled.labels.items():
        assert np.array_equal(labels[name], marked)
    lines = [line for line in text.splitlines() if not line.startswith("//")]
    assert lines[:10] == [
        "@type: MDP",
        "@parameters",
        "",
        "@reward_models",
        "",
        "@nr_states",
        str(unrolled.n_states),
        "@nr_choices",
        str(unrolled.n_choices),
        "@model",
    ]


@settings(max_examples=40, deadline=None)
@given(instances(max_states=4, max_actions=3, max_bound=3))
def test_prism_round_trip(instance):
    mdp, formula = instance
    unrolled = unrolled_product(mdp, formula)
    with tempfile.TemporaryDirectory() as directory:
        prefix = Path(directory) / "model"
        counts = export_prism(unrolled.mdp, prefix, unrolled.labels)
        assert [path.name for path in counts.paths] == ["model.tra", "model.sta", "model.lab"]
        n_choices, matrices, valuations, labels = read_prism(prefix)
    assert n_choices == counts.choices == unrolled.n_choices
    assert counts.transitions == unrolled.n_transitions
    assert all(same_matrix(a, b) for a, b in zip(matrices, unrolled.mdp.transitions))
    assert list(valuations) == ["time", "state", "monitor", "verdict"]
    for name, values in valuations.items():
        assert np.array_equal(values, unrolled.mdp.signal[name])
    # PRISM lists states in lexicographic order of their values, as the unrolling numbers them
    rows = list(zip(*valuations.values()))
    assert rows == sorted(set(rows))
    assert not labels["deadlock"].any()
    for name, marked in unrolled.labels.items():
        assert np.array_equal(labels[name], marked)


@settings(max_examples=30, deadline=None)
@given(small_mdps(max_states=4, max_actions=3))
def test_export_of_any_mdp_with_its_valuations(mdp):
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "model.drn"
        export_drn(mdp, path, {"high": mdp.signal["x"] > 1})
        matrices, labels = read_drn(path)
        text = path.read_text()
    assert all(same_matrix(a, b) for a, b in zip(matrices, mdp.transitions))
    assert labels["init"].tolist() == [s == mdp.initial for s in range(mdp.n_states)]
    assert np.array_equal(labels.get("high", np.zeros(mdp.n_states, bool)), mdp.signal["x"] > 1)
    comments = [line for line in text.splitlines() if line.startswith("//[")]

    def text_of(value):
        return str(int(value)) if float(value).is_integer() else repr(float(value))

    assert comments == [
        f"//[x={text_of(x)}, y={text_of(y)}]" for x, y in zip(mdp.signal["x"], mdp.signal["y"])
    ]


def test_export_refusals(tmp_path):
    mdp = MDP([[[1.0, 0.0], [0.0, 1.0]]], {"x": [0.5, 1.0]})
    with pytest.raises(ModelError, match="no initial state"):
        export_drn(mdp, tmp_path / "a.drn")
    with pytest.raises(ModelError, match="label 'two words': expected an identifier"):
        export_drn(mdp, tmp_path / "a.drn", {"init": [True, False], "two words": [0, 1]})
    with pytest.raises(ModelError, match=r"label 'goal': expected 2 Booleans"):
        export_drn(mdp, tmp_path / "a.drn", {"init": [True, False], "goal": [True]})
    with pytest.raises(ModelError, match="marks no state"):
        export_drn(mdp, tmp_path / "a.drn", {"init": [False, False]})
    with pytest.raises(ModelError, match=r"variable 'x' has the value 0.5 in state 0"):
        export_prism(mdp.with_initial(0), tmp_path / "a")
    assert not list(tmp_path.iterdir())  # nothing half-written
    counts = export_prism(mdp.with_initial(0), tmp_path / "a", variables=[])
    assert counts.paths[1].read_text() == "(s)\n0:(0)\n1:(1)\n"


def test_read_drn_refusals(tmp_path):
    path = tmp_path / "bad.drn"
    path.write_text("@type: DTMC\n@nr_states\n1\n@model\nstate 0 init\n\taction 0\n\t\t0 : 1\n")
    with pytest.raises(ModelError, match="expected @type: MDP"):
        read_drn(path)
    path.write_text("@type: MDP\n@nr_states\n2\n@model\nstate 0 init\n\taction 0\n\t\t0 : 1\n")
    with pytest.raises(ModelError, match="@nr_states is 2, but the model has 1 states"):
        read_drn(path)
    # choices named by text go by position: every state needs as many
    path.write_text(
        "@type: MDP\n@nr_states\n2\n@model\nstate 0 init\n\taction go\n\t\t0 : 1\n"
        "\taction stay\n\t\t1 : 1\nstate 1\n\taction go\n\t\t1 : 1\n"
    )
    with pytest.raises(ModelError, match="state 1 has 1 choices, state 0 has 2"):
        read_drn(path)
    path.write_text(
        "@type: MDP\n@nr_states\n1\n@model\nstate 0 init\n\taction 0\n\t\t0 : 1\n"
        "\taction 0\n\t\t0 : 1\n"
    )
    with pytest.raises(ModelError, match=r"bad.drn:8: action 0 twice in state 0"):
        read_drn(path)


# ----------------------------------------------------------------------------------------
# Storm


def storm_environment(stormpy):
    """Solver settings under which Storm's answer is within 1e-12 of the true value.

    Storm's default for double models is value iteration-style solving to a *relative*
    precision of 1e-6. We select sound value iteration (it brackets the value from both
    sides and stops when the bracket is narrower than the precision) with an *absolute*
    precision of 1e-12, so agreement to 1e-9 is guaranteed, not lucky.
    """
    env = stormpy.Environment()
    precision = stormpy.Rational(Fraction(1, 10**12))
    if hasattr(env, "solver_environment"):  # stormpy 1.x
        solver = env.solver_environment
        solver.set_force_sound()
        minmax = solver.minmax_solver_environment
        minmax.method = stormpy.MinMaxMethod.sound_value_iteration
    else:  # stormpy 2.x
        solver = env.solver()
        solver.force_soundness = True
        minmax = solver.min_max()
        minmax.method = stormpy.environments.MinMaxMethod.SOUND_VALUE_ITERATION
    minmax.precision = precision
    minmax.relative_termination_criterion = False
    return env


def storm_values(stormpy, path, properties):
    model = stormpy.build_model_from_drn(str(path))
    env = storm_environment(stormpy)
    (initial,) = list(model.initial_states)
    values = []
    for text in properties:
        result = stormpy.model_checking(model, stormpy.parse_properties(text)[0], environment=env)
        values.append(
            result.get_value(initial) if hasattr(result, "get_value") else result.at(initial)
        )
    return model, values


@settings(max_examples=30, suppress_health_check=[HealthCheck.filter_too_much])
@given(steered_instances(max_states=3, max_actions=2, max_bound=2), st.integers(0, 2))
def test_storm_agrees_on_random_instances(instance, keep):
    stormpy = extra("stormpy")
    mdp, formula = instance
    unrolled = unrolled_product(mdp, formula)
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "model.drn"
        export_drn(unrolled.mdp, path, unrolled.labels)
        model, (pmax, pmin) = storm_values(
            stormpy, path, ['Pmax=? [F "accept"]', 'Pmin=? [F "accept"]']
        )
    assert (model.nr_states, model.nr_choices, model.nr_transitions) == (
        unrolled.n_states,
        unrolled.n_choices,
        unrolled.n_transitions,
    )
    assert list(model.initial_states) == [unrolled.initial]
    assert pmax == pytest.approx(brute_force(mdp, formula, True), abs=1e-9)
    assert pmin == pytest.approx(brute_force(mdp, formula, False), abs=1e-9)
    TALLY.steer("storm", is_strict(pmax) or is_strict(pmin), keep == 0)


@pytest.mark.parametrize("h", [2, 4, 5])
@pytest.mark.parametrize("point", [(1.5, 1.5), (0.5, 0.5), (4.5, 4.5), (2.5, 2.5)])
def test_storm_agrees_on_case_study_2(tmp_path, h, point):
    stormpy = extra("stormpy")
    world = GridWorld(6, 6)
    spec = CASE_STUDY_2.format(h=h)
    s0 = world.cell_of(*point)
    unrolled = unrolled_product(world, spec, s0)
    reference = reachability_probability(unrolled)[unrolled.initial]
    # the implicit product's induction, independent of the unrolling
    assert reference == pytest.approx(backward_induction(world, spec, s0), abs=1e-12)
    path = tmp_path / "case_study_2.drn"
    export_drn(unrolled.mdp, path, unrolled.labels)
    model, (pmax,) = storm_values(stormpy, path, ['Pmax=? [F "accept"]'])
    assert model.nr_states == unrolled.n_states
    assert model.nr_transitions == unrolled.n_transitions
    assert pmax == pytest.approx(reference, abs=1e-9)


def test_storm_reads_the_probabilities_exactly(tmp_path):
    # Storm's own export at 17 significant digits reads back to the very same doubles.
    stormpy = extra("stormpy")
    needs(hasattr(stormpy, "io") and hasattr(stormpy.io, "DirectEncodingExporterOptions"),
          "this stormpy cannot set the DRN export precision")
    world = GridWorld(6, 6)
    unrolled = unrolled_product(world, CASE_STUDY_2.format(h=2), world.cell_of(1.5, 1.5))
    ours, theirs = tmp_path / "ours.drn", tmp_path / "theirs.drn"
    export_drn(unrolled.mdp, ours, unrolled.labels)
    options = stormpy.io.DirectEncodingExporterOptions()
    options.output_precision = 17
    stormpy.io.export_to_drn(stormpy.build_model_from_drn(str(ours)), str(theirs), options=options)
    matrices, labels = read_drn(theirs)
    assert all(same_matrix(a, b) for a, b in zip(matrices, unrolled.mdp.transitions))
    for name, marked in unrolled.labels.items():
        assert np.array_equal(labels[name], marked)


# ---------------------------------------------------------------------------------------------
# Disabled actions make no choice (docs/semantics.md, "Enabled actions")


@settings(max_examples=30, deadline=None)
@given(masked_instances(n_states=(2, 3), n_actions=(2, 3), max_bound=2, max_subformulas=1),
       st.integers(0, 2))
def test_storm_agrees_on_models_with_disabled_actions(instance, keep):
    stormpy = extra("stormpy")
    mdp, formula, _ = instance
    unrolled = unrolled_product(mdp, formula)
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "model.drn"
        counts = export_drn(unrolled.mdp, path, unrolled.labels)
        model, (pmax, pmin) = storm_values(
            stormpy, path, ['Pmax=? [F "accept"]', 'Pmin=? [F "accept"]']
        )
        # read back: the same matrices, disabled rows empty
        matrices, _ = read_drn(path)
    assert counts.choices == int(unrolled.mdp.enabled.sum()) == model.nr_choices
    assert all((m != u).nnz == 0 for m, u in zip(matrices, unrolled.mdp.transitions))
    assert pmax == pytest.approx(brute_force_optimum(mdp, formula, best=max), abs=1e-9)
    assert pmin == pytest.approx(brute_force_optimum(mdp, formula, best=min), abs=1e-9)
    TALLY.steer("storm with masks", is_strict(pmax) or is_strict(pmin), keep == 0)


def test_a_disabled_action_writes_no_choice(tmp_path):
    # "stay" is disabled in state 1
    mdp = MDP([[[0.5, 0.5], [0.0, 1.0]], [[1.0, 0.0], [0.0, 0.0]]], {"x": [0.0, 1.0]},
              actions=["go", "stay"], initial=0)
    counts = export_drn(mdp, tmp_path / "m.drn", valuations=False)
    text = (tmp_path / "m.drn").read_text()
    body = text[text.index("@model"):].splitlines()
    assert body == ["@model", "state 0 init", "\taction 0", "\t\t0 : 0.5", "\t\t1 : 0.5",
                    "\taction 1", "\t\t0 : 1.0", "state 1", "\taction 0", "\t\t1 : 1.0"]
    assert "@nr_choices\n3\n" in text and counts.choices == 3
    matrices, _ = read_drn(tmp_path / "m.drn")
    assert MDP(list(matrices), mdp.valuations, actions=mdp.actions, initial=0) == mdp
    # PRISM numbers the choices of each state from 0: state 1's one choice is 0
    # (each line names its action, so that the rank does not hide it)
    counts = export_prism(mdp, tmp_path / "m")
    assert counts.choices == 3
    assert counts.paths[0].read_text() == (
        "2 3 4\n0 0 0 0.5 go\n0 0 1 0.5 go\n0 1 0 1.0 stay\n1 0 1 1.0 go\n"
    )


def read_prism_by_action(path, actions):
    """A ``.tra`` file's per-action matrices, each line's action read from its fifth field
    (PRISM's action name; none for ``[]``) and never from its choice number; also checks
    that each state numbers its choices 0, 1, ... in order, as PRISM does."""
    tra = Path(path).read_text().splitlines()
    n_states, n_choices, n_transitions = map(int, tra[0].split(" "))
    assert len(tra) - 1 == n_transitions
    matrices = [sp.lil_matrix((n_states, n_states)) for _ in actions]
    choices: dict[int, dict[int, str]] = {}
    for line in tra[1:]:
        fields = line.split(" ")
        assert len(fields) in (4, 5)
        s, c, t, p = int(fields[0]), int(fields[1]), int(fields[2]), float(fields[3])
        name = fields[4] if len(fields) == 5 else "[]"
        assert choices.setdefault(s, {}).setdefault(c, name) == name, "one choice, two names"
        matrices[actions.index(name)][s, t] = p
    assert sum(len(numbers) for numbers in choices.values()) == n_choices
    for numbers in choices.values():
        assert sorted(numbers) == list(range(len(numbers)))
    return [m.tocsr() for m in matrices]


@settings(max_examples=40, deadline=None)
@given(masked_models(n_states=(2, 4), n_actions=(2, 3)), st.booleans(), st.booleans())
def test_prism_tra_keeps_each_choice_action_on_masked_models(model, unlabelled, keep):
    # the choice numbers are ranks, so a reader that took them for actions would move a
    # masked state's transitions to the wrong action; the names keep them where they are
    P, valuations, s0, mask = model
    actions = [f"act{a}" for a in range(P.shape[0])]
    if unlabelled:
        actions[-1] = "[]"  # PRISM's unlabelled commands: lines without a name
    mdp = MDP.from_dense(P, valuations, actions=actions, initial=s0)
    with tempfile.TemporaryDirectory() as directory:
        counts = export_prism(mdp, Path(directory) / "m")
        matrices = read_prism_by_action(counts.paths[0], actions)
    assert counts.choices == int(mask.sum())
    assert all(same_matrix(a, sp.csr_matrix(P[k])) for k, a in enumerate(matrices))
    # a rank differs from the action's index somewhere whenever the mask disables an
    # action before an enabled one: the case this test is about
    TALLY.steer("tra ranks differ", bool((np.cumsum(mask, axis=1) - 1 != np.arange(
        mask.shape[1]))[mask].any()), keep)


def test_prism_tra_refuses_an_action_name_with_white_space(tmp_path):
    mdp = MDP([[[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [0.0, 0.0]]], {"x": [0.0, 1.0]},
              actions=["go", "two words"], initial=0)
    with pytest.raises(ModelError, match="two words"):
        export_prism(mdp, tmp_path / "m")
    assert not (tmp_path / "m.tra").exists()


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")
