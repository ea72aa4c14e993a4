"""PRISM and JANI models through Storm (stlverify.mdp.prism): each value checked against Storm's
own model checking of the same file, or against GridWorld."""

from pathlib import Path

import numpy as np
import pytest

stormpy = pytest.importorskip("stormpy")

from stlverify import GridWorld, Problem  # noqa: E402
from stlverify.errors import ModelError  # noqa: E402
from stlverify.experiments.case_studies import CASE_STUDIES  # noqa: E402
from stlverify.mdp.prism import UNLABELLED, load_jani, load_prism, parse_constants  # noqa: E402
from stlverify.storm import storm_environment  # noqa: E402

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
