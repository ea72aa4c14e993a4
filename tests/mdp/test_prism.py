"""PRISM and JANI models through Storm (stlverify.mdp.prism): each value checked against Storm's
own model checking of the same file, or against GridWorld."""

from pathlib import Path

import numpy as np
import pytest
from conftest import extra

stormpy = extra("stormpy")

from stlverify import GridWorld, Problem
from stlverify.errors import ModelError
from stlverify.experiments.case_studies import CASE_STUDIES
from stlverify.mdp.prism import UNLABELLED, load_jani, load_prism, parse_constants
from stlverify.storm import storm_environment

MODELS = Path(__file__).resolve().parents[1] / "models"
GRID = MODELS / "grid6x6.prism"


def on_cells(spec: str) -> str:
    """A grid formula over x, y rewritten over the PRISM grid's integer col, row."""
    return spec.replace("x", "(col+0.5)").replace("y", "(row+0.5)")


def test_the_grid_program_has_gridworlds_matrices():
    # state by state and action by action, against GridWorld's own construction
    prism, world = load_prism(GRID), GridWorld(6, 6)
    assert sorted(prism.actions) == sorted(world.actions)
    cell = (prism.signal["row"] * 6 + prism.signal["col"]).astype(int)
    assert sorted(cell) == list(range(36))
    for name in world.actions:
        ours = prism.transition_matrix(name).toarray()
        theirs = world.transition_matrix(name).toarray()[np.ix_(cell, cell)]
        np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-15)
    assert cell[prism.initial] == world.cell_of(1.5, 1.5)


@pytest.mark.parametrize("study", CASE_STUDIES, ids=lambda study: study.name)
def test_the_grid_program_reproduces_the_case_studies(study):
    prism, world = load_prism(GRID), GridWorld(6, 6)
    expected = Problem(world, study.spec, world.cell_of(*study.initial_point)).max_probability()
    got = Problem(prism, on_cells(study.spec)).max_probability()
    assert 0.5 < expected.probability < 1
    assert abs(got.probability - expected.probability) <= 1e-12


def test_labels_are_zero_one_signals():
    prism = load_prism(GRID)
    goal = (prism.signal["col"] >= 4) & (prism.signal["row"] >= 4)
    np.testing.assert_array_equal(prism.signal["goal"], goal.astype(float))
    assert int(prism.signal["goal"].sum()) == 4
    np.testing.assert_array_equal(prism.signal["init"], np.arange(36) == prism.initial)


def test_a_label_reads_like_the_region_it_names():
    prism = load_prism(GRID)
    by_label = Problem(prism, "F[0,6] G[0,1] goal > 0.5").max_probability().probability
    by_region = Problem(prism, on_cells("F[0,6] G[0,1] (x>4 & y>4)")).max_probability().probability
    assert by_label == by_region and by_label > 0.99


def test_constants_text_and_mapping():
    assert parse_constants("N=3, p=0.5,b=false") == {"N": 3, "p": 0.5, "b": False}
    assert parse_constants({"N": 3}) == {"N": 3}
    assert parse_constants(None) == {}
    for bad, message in (("N", "NAME=VALUE"), ("=1", "NAME=VALUE"), ("N=1,N=2", "twice"),
                         ("N=abc", "a number or true/false")):
        with pytest.raises(ModelError, match=message):
            parse_constants(bad)


def write(tmp_path, text, name="model.prism"):
    path = tmp_path / name
    path.write_text(text)
    return path


WALK = """
mdp
const int N;
const double p;
module walk
  x : [0..N] init 0;
  [go] true -> p : (x'=min(x+1, N)) + 1-p : true;
endmodule
label "goal" = x=N;
"""


def test_missing_and_unknown_constants_are_named(tmp_path):
    path = write(tmp_path, WALK)
    with pytest.raises(ModelError, match=r"undefined constants N \(int\), p \(double\)"):
        load_prism(path)
    with pytest.raises(ModelError, match=r"undefined constant p \(double\)"):
        load_prism(path, {"N": 2})
    with pytest.raises(ModelError, match="unknown constant 'M'"):
        load_prism(path, "N=2,p=0.5,M=1")
    with pytest.raises(ModelError, match="constant N is an int, got"):
        load_prism(path, "N=2.5,p=0.5")
    mdp = load_prism(path, "N=2,p=0.25")
    assert mdp.n_states == 3 and mdp.actions == ("go",)
    assert mdp.transition_matrix("go")[0, 1] == 0.25


def test_a_defined_constant_cannot_be_redefined(tmp_path):
    path = write(tmp_path, WALK.replace("const int N;", "const int N = 2;"))
    with pytest.raises(ModelError, match="constant 'N' is defined in the file already"):
        load_prism(path, "N=3,p=0.5")


def test_syntax_error_names_line_and_column(tmp_path):
    path = write(tmp_path, WALK.replace("1-p : true;", "1-p : true"))
    with pytest.raises(ModelError, match=r"model\.prism: Parsing error at 8:1"):
        load_prism(path, "N=2,p=0.5")


def test_continuous_time_models_are_refused(tmp_path):
    path = write(tmp_path, "ctmc\nmodule m\n  x : [0..1] init 0;\n  [] x=0 -> 3.0 : (x'=1);\n"
                 "endmodule\n")
    with pytest.raises(ModelError, match="unsupported model type: a CTMC"):
        load_prism(path)


def test_a_label_with_a_variables_name_is_refused(tmp_path):
    path = write(tmp_path, WALK + 'label "x" = x=0;\n')
    with pytest.raises(ModelError, match="label 'x' has the name of a variable"):
        load_prism(path, "N=2,p=0.5")


def test_storms_own_labels_yield_to_a_variable(tmp_path):
    path = write(tmp_path, WALK.replace("x : [0..N] init 0;", "x : [0..N] init 0;\n"
                                        "  deadlock : bool init true;"))
    mdp = load_prism(path, "N=2,p=0.5")
    assert set(mdp.signal["deadlock"]) == {1.0}  # the variable, not Storm's (empty) label


def test_a_dtmc_is_an_mdp_with_one_action(tmp_path):
    path = write(tmp_path, "dtmc\nmodule coin\n  x : [0..2] init 0;\n"
                 "  [flip] x=0 -> 0.5 : (x'=1) + 0.5 : (x'=2);\n  [] x>0 -> true;\n"
                 "endmodule\n")
    mdp = load_prism(path)
    assert mdp.actions == ("step",) and mdp.n_states == 3
    at = {int(x): s for s, x in enumerate(mdp.signal["x"])}
    assert mdp.transition_matrix(0)[at[0], at[1]] == 0.5
    assert Problem(mdp, "F[0,1] x > 1.5").max_probability().probability == 0.5


def test_unreadable_file_is_a_model_error(tmp_path):
    with pytest.raises(ModelError, match="cannot read PRISM file"):
        load_prism(tmp_path / "missing.prism")
    with pytest.raises(ModelError, match="JANI file"):
        load_jani(tmp_path / "missing.jani")


def test_the_unlabelled_action_is_named():
    assert UNLABELLED == "[]"


# ---------------------------------------------------------------------------------------------
# Step-bounded reachability against Storm's own model checking of the same file

DELIVERY = MODELS / "delivery.prism"
COUNTER = MODELS / "counter.jani"


def storm_bounded(model_file, constants, label, k):
    """Storm's Pmax and Pmin of F<=k "label" in every state, and its state valuations."""
    from fractions import Fraction

    if model_file.suffix == ".jani":
        description, _ = stormpy.parse_jani_model(str(model_file))
    else:
        description = stormpy.parse_prism_program(str(model_file), prism_compatibility=True,
                                                  simplify=False)
    manager = description.expression_manager
    definitions = {}
    for name, value in constants.items():
        variable = description.get_constant(name).expression_variable
        definitions[variable] = (manager.integer(value) if isinstance(value, int)
                                 else manager.rational(stormpy.Rational(Fraction(value))))
    description = description.define_undefined_constants(definitions)
    options = stormpy.BuilderOptions()
    options.set_build_state_valuations()
    options.set_build_all_labels()
    model = stormpy.build_model(description, options=options)
    values = {}
    for optimum in ("max", "min"):
        formula = stormpy.parse_properties(f'P{optimum}=? [F<={k} "{label}"]')[0]
        result = stormpy.model_checking(model, formula, environment=storm_environment())
        values[optimum] = np.array([result.get_value(s) for s in range(model.nr_states)])
    valuations = model.state_valuations
    by_name = {v.name: np.array(valuations.get_values_states(v), float)
               for v in valuations.get_all_variables()}
    return values, model.nr_choices, by_name


def assert_equals_storm(mdp, model_file, constants, label, k, states):
    storm, choices, valuations = storm_bounded(model_file, constants, label, k)
    for name, values in valuations.items():  # the same states, in the same order
        if name in mdp.signal and name != label:
            np.testing.assert_array_equal(mdp.signal[name], values)
    assert int(mdp.enabled.sum()) == choices  # one enabled action per choice of Storm's
    nontrivial = 0
    for s in states:
        problem = Problem(mdp, f"F[0,{k}] {label} > 0.5", s)
        high = problem.max_probability().probability
        low = problem.min_probability().probability
        assert abs(high - storm["max"][s]) <= 1e-9, (s, high, storm["max"][s])
        assert abs(low - storm["min"][s]) <= 1e-9, (s, low, storm["min"][s])
        nontrivial += 0 < low < high < 1
    return nontrivial


def test_the_delivery_model_has_state_dependent_choices():
    mdp = load_prism(DELIVERY, "N=3,p=0.7")
    assert not mdp.all_enabled
    assert set(mdp.actions) == {"move", "pick", "drop", "knock", UNLABELLED}
    at = lambda **values: next(
        s for s in range(mdp.n_states)
        if all(mdp.signal[name][s] == v for name, v in values.items()))
    start = at(pos=0, carrying=0, delivered=0, open=0, tries=0)
    assert start == mdp.initial
    offered = {mdp.actions[a] for a in mdp.enabled_actions(start)}
    assert offered == {"move", "pick", "knock"}
    # the synchronised move: the robot's p = 0.7 times the door's 0.5 (pushed open or not)
    moved = at(pos=1, carrying=0, delivered=0, open=1, tries=1)
    assert mdp.transition_matrix("move")[start, moved] == pytest.approx(0.35, abs=1e-15)
    # a deadlock (at N, empty-handed, door open) has Storm's self-loop as the action "[]"
    stuck = np.flatnonzero(mdp.signal["deadlock"])
    assert len(stuck) > 0
    for s in stuck:
        assert mdp.enabled_actions(s).tolist() == [mdp.action_index(UNLABELLED)]


@pytest.mark.parametrize("k", [4, 8])
def test_prism_step_bounded_reachability_equals_storms(k):
    constants = {"N": 3, "p": "0.7"}
    mdp = load_prism(DELIVERY, "N=3,p=0.7")
    nontrivial = assert_equals_storm(mdp, DELIVERY, constants, "goal", k, range(mdp.n_states))
    assert nontrivial >= 3


def test_prism_delivery_within_a_horizon_equals_storms():
    mdp = load_prism(DELIVERY, "N=2,p=0.5")
    assert_equals_storm(mdp, DELIVERY, {"N": 2, "p": "0.5"}, "done", 10, range(mdp.n_states))


def test_jani_step_bounded_reachability_equals_storms():
    mdp = load_jani(COUNTER, "K=3")
    # x = 4 counting up is a deadlock: Storm's self-loop, the unlabelled action
    assert set(mdp.actions) == {"inc", "flip", "reset", UNLABELLED} and not mdp.all_enabled
    nontrivial = assert_equals_storm(mdp, COUNTER, {"K": 3}, "goal", 6, range(mdp.n_states))
    assert nontrivial >= 1


def test_the_fragment_form_gives_the_same_maximum():
    # F[0,k] G[0,0] goal is in the paper's fragment: the exact monitor, not the compiled one
    mdp = load_prism(DELIVERY, "N=3,p=0.7")
    storm, _, _ = storm_bounded(DELIVERY, {"N": 3, "p": "0.7"}, "goal", 8)
    problem = Problem(mdp, "F[0,8] G[0,0] goal > 0.5")
    assert problem.in_fragment
    assert abs(problem.max_probability().probability - storm["max"][mdp.initial]) <= 1e-9
    # every_state and the LP take the enabled actions into account
    assert abs(problem.min_probability(every_state=True).probability
               - storm["min"][mdp.initial]) <= 1e-9
    assert abs(problem.min_probability(method="lp").probability
               - storm["min"][mdp.initial]) <= 1e-9


def test_the_fragment_form_gives_the_same_minimum_from_the_reachable_solver():
    mdp = load_prism(DELIVERY, "N=3,p=0.7")
    storm, _, _ = storm_bounded(DELIVERY, {"N": 3, "p": "0.7"}, "goal", 8)
    problem = Problem(mdp, "F[0,8] G[0,0] goal > 0.5")
    assert abs(problem.min_probability().probability - storm["min"][mdp.initial]) <= 1e-9


# Without stormpy: tests/test_without_extras.py, in a process where it is hidden.


# ---------------------------------------------------------------------------------------------
# The bulk read (Storm's UMB archive) against a reference read through stormpy's row accessors

MULTI = """
mdp
module a
  x : [-2..3] init -1;
  [go] x<3 -> 0.5:(x'=x+1) + 0.5:true;
  [go] x>-2 -> (x'=x-1);
  [] x=0 -> true;
endmodule
module b
  y : [0..1] init 0;
  z : bool init true;
  [go] true -> (y'=1-y);
  [stop] y=1 -> (z'=!z);
endmodule
label "zero" = x=0;
label "neg" = x<0;
"""
COIN = ("dtmc\nmodule coin\n  x : [0..2] init 0;\n  [flip] x=0 -> 0.5 : (x'=1) + 0.5 : (x'=2);"
        "\n  [] x>0 -> true;\nendmodule\nlabel \"heads\" = x=1;\n")
WIDE = ("mdp\nmodule w\n  big : [-70000..70000] init -70000;\n  b : bool init false;\n"
        "  [up] big < 70000 -> 0.5 : (big'=min(big+40000, 70000)) + 0.5 : (b'=!b);\n"
        "  [down] big > 0 -> (big'=-big);\nendmodule\n")


def reference(description, dtmc=False):
    """Storm's model read row by row (stormpy's own accessors): per (state, action name) the
    sorted (column, value) entries, the valuations and the labels."""
    options = stormpy.BuilderOptions()
    options.set_build_state_valuations()
    options.set_build_choice_labels()
    options.set_build_all_labels()
    model = stormpy.build_model(description, options=options)
    matrix = model.transition_matrix
    rows = {}
    for s in range(model.nr_states):
        seen = {}
        for c in range(matrix.get_row_group_start(s), matrix.get_row_group_end(s)):
            if dtmc:
                name = "step"
            else:
                labels = sorted(model.choice_labeling.get_labels_of_choice(c))
                name = "+".join(labels) if labels else "[]"
                seen[name] = seen.get(name, 0) + 1
                name = name if seen[name] == 1 else f"{name}#{seen[name]}"
            rows[s, name] = sorted((e.column, e.value) for e in matrix.get_row(c))
    valuations = model.state_valuations
    values = {v.name: np.array(valuations.get_values_states(v), float)
              for v in valuations.get_all_variables()}
    labels = {name: np.isin(np.arange(model.nr_states), list(model.labeling.get_states(name)))
              for name in model.labeling.get_labels()}
    return rows, values, labels


def assert_read_like_the_reference(mdp, description, dtmc=False, transient=()):
    rows, values, labels = reference(description, dtmc)
    assert {name for _, name in rows} == set(mdp.actions)
    for a, name in enumerate(mdp.actions):
        matrix = mdp.transition_matrix(name)
        for s in range(mdp.n_states):
            entries = rows.get((s, name))
            assert bool(mdp.enabled[s, a]) == (entries is not None)
            start, end = matrix.indptr[s], matrix.indptr[s + 1]
            got = list(zip(matrix.indices[start:end].tolist(), matrix.data[start:end].tolist()))
            assert got == (entries or [])
    # rows() without the matrices: the same probabilities
    states = np.arange(mdp.n_states)
    batch = mdp.rows(states)
    for i, s in enumerate(states):
        for a, name in enumerate(mdp.actions):
            dense = np.zeros(mdp.n_states)
            for column, value in rows.get((s, name), []):
                dense[column] = value
            ours = np.zeros(mdp.n_states)
            present = batch.successors[i] >= 0
            ours[batch.successors[i][present]] = batch.probabilities[i, a][present]
            np.testing.assert_array_equal(ours, dense)
    for name, truth in values.items():
        if name not in transient:
            np.testing.assert_array_equal(mdp.signal[name], truth)
    for name, truth in labels.items():
        if name in mdp.signal and name not in values:
            np.testing.assert_array_equal(mdp.signal[name], truth.astype(float))


def parsed(path, constants=None):
    program = stormpy.parse_prism_program(str(path), prism_compatibility=True, simplify=False)
    if constants:
        manager = program.expression_manager
        program = program.define_undefined_constants({
            program.get_constant(name).expression_variable: manager.integer(value)
            for name, value in constants.items()})
    return program


@pytest.mark.parametrize("text, dtmc", [(MULTI, False), (COIN, True), (WIDE, False)],
                         ids=["duplicate-labels", "dtmc", "wide-integers"])
def test_the_bulk_read_equals_the_row_by_row_read(tmp_path, text, dtmc):
    path = write(tmp_path, text)
    mdp = load_prism(path)
    assert not mdp.transitions_built  # the matrices are built on the first read only
    assert_read_like_the_reference(mdp, parsed(path), dtmc)


def test_the_bulk_read_of_the_delivery_and_jani_models():
    from fractions import Fraction

    description = parsed(DELIVERY)
    manager = description.expression_manager
    description = description.define_undefined_constants({
        description.get_constant("N").expression_variable: manager.integer(4),
        description.get_constant("p").expression_variable:
            manager.rational(stormpy.Rational(Fraction(7, 10)))})
    assert_read_like_the_reference(load_prism(DELIVERY, "N=4,p=0.7"), description)
    jani, _ = stormpy.parse_jani_model(str(COUNTER))
    jani = jani.define_undefined_constants(
        {jani.get_constant("K").expression_variable: jani.expression_manager.integer(3)})
    assert_read_like_the_reference(load_jani(COUNTER, "K=3"), jani, transient=("goal",))


def test_only_the_signals_asked_for_are_built(tmp_path):
    path = write(tmp_path, MULTI)
    full = load_prism(path)
    only = load_prism(path, signals={"zero"})
    assert set(only.signal) == {"zero"} and only.state_names is None
    np.testing.assert_array_equal(only.signal["zero"], full.signal["zero"])
    both = load_prism(path, signals={"neg", "x"})
    assert set(both.signal) == {"neg", "x"}
    np.testing.assert_array_equal(both.signal["x"], full.signal["x"])
    # a name the model lacks builds everything, so that the formula's error lists it all
    assert set(load_prism(path, signals={"nope"}).signal) == set(full.signal)
    for name in ("x", "zero"):
        spec = f"F[0,3] {name} > 0.5" if name == "zero" else "F[0,3] x > 0.5"
        assert (Problem(only if name == "zero" else both, spec).max_probability().probability
                == Problem(full, spec).max_probability().probability)


HUGE = MODELS.parents[1] / "benchmarks" / "models" / "gather.prism"


def test_a_build_past_the_memory_budget_is_stopped(tmp_path):
    import resource

    from stlverify.errors import BuildLimitError

    budget = 64 * 2**20
    with pytest.raises(BuildLimitError, match=r"memory budget of 64\.0 MiB.*--memory-budget"):
        load_prism(HUGE, "N=10,B=100000", signals={"success"}, memory_budget=budget)
    # the child held its allocations under the budget (what it had at the fork, plus 64 MiB)
    assert resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024 < (
        resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 + budget)


def test_a_build_past_the_timeout_is_stopped():
    from stlverify.errors import BuildLimitError

    with pytest.raises(BuildLimitError, match=r"after 0\.\d s \(the timeout.*--timeout"):
        load_prism(HUGE, "N=10,B=100000", signals={"success"}, timeout=0.3)


def test_hostile_constants_are_refused_before_storm():
    for bad, message in (
        ("N=99999999999999999999999,p=0.5", "64-bit integer"),
        ("N=2,p=1e999", "finite number"), ("N=2,p=nan", "a number"), ("N=2,p=inf", "a number"),
        ("N=1;x,p=0.5", "a number"), ("N=2,p=0.5,1x=3", "not a constant name"),
        ("N=2,p=1_0", "a number"), ("N=\u0663,p=0.5", "a number"), (",,", "empty"),
        ("N=2,p=" + "1" * 200, "a number"),
    ):
        with pytest.raises(ModelError, match=message):
            load_prism(DELIVERY, bad)
    with pytest.raises(ModelError, match="is a double"):
        load_prism(DELIVERY, {"N": 2, "p": float("inf")})
    with pytest.raises(ModelError, match="not a constant name"):
        load_prism(DELIVERY, {"N x": 2})
    # a whole number written as a decimal is an int; a trailing comma is harmless
    assert load_prism(DELIVERY, "N=2.0,p=0.5,") == load_prism(DELIVERY, "N=2,p=0.5")


def children() -> set[int]:
    """This process's children, living or zombie, from /proc (other tests may leave some)."""
    found = set()
    for path in Path("/proc/self/task").glob("*/children"):
        found.update(int(pid) for pid in path.read_text().split())
    if not Path("/proc/self/task").exists():
        pytest.skip("no /proc to list the children")
    return found


def test_work_meanwhile_overlaps_the_build():
    # `meanwhile` runs in this process while the child builds: once, and the model is the same
    import time

    calls = []
    mdp = load_prism(GRID, meanwhile=lambda: calls.append(time.monotonic()))
    assert len(calls) == 1
    assert mdp == load_prism(GRID)


def test_a_failure_meanwhile_ends_the_build_and_propagates():
    class Stop(Exception):
        pass

    def fail():
        raise Stop("meanwhile")

    before = children()
    with pytest.raises(Stop):
        load_prism(HUGE, "N=10,B=100000", signals={"success"}, meanwhile=fail)
    # the child was killed and reaped: none is left behind
    assert children() <= before


def test_the_timeout_counts_from_the_fork_through_the_work_meanwhile():
    import time

    from stlverify.errors import BuildLimitError

    started = time.monotonic()
    with pytest.raises(BuildLimitError, match="the timeout"):
        load_prism(HUGE, "N=10,B=100000", signals={"success"}, timeout=1.2,
                   meanwhile=lambda: time.sleep(1.0))
    # about 1.2 s: the timeout runs through the sleep; not 1.0 + 1.2 s
    assert time.monotonic() - started < 1.9


@pytest.mark.parametrize("content", [b"", b"not a tar archive" * 100, b"\0" * 1024])
def test_a_file_that_is_not_a_umb_archive_is_a_model_error(tmp_path, content):
    from stlverify.mdp.umb import read_umb

    path = tmp_path / "bad.umb"
    path.write_bytes(content)
    with pytest.raises(ModelError, match="not a UMB archive"):
        read_umb(path)


def test_signals_asked_for_while_storm_parses():
    # a callable is called here, once, while the child parses: the model is the same
    calls = []

    def signals():
        calls.append(1)
        return {"goal"}

    assert load_prism(GRID, signals=signals) == load_prism(GRID, signals={"goal"})
    assert calls == [1]


def test_a_failure_reading_the_signals_abandons_the_build():
    def signals():
        raise ValueError("the formula")

    before = children()
    with pytest.raises(ValueError, match="the formula"):
        load_prism(HUGE, "N=10,B=100000", signals=signals)
    assert children() <= before


def test_a_file_storm_cannot_parse_is_named_although_the_signals_came_later(tmp_path):
    import time

    path = tmp_path / "bad.prism"
    path.write_text("garbage\n")

    def signals():
        time.sleep(0.5)  # the child has failed and exited by now: the pipe is broken
        return {"goal"}

    with pytest.raises(ModelError, match=r"bad\.prism: .*1:1"):
        load_prism(path, signals=signals)
