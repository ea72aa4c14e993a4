"""Tests of stlverify.stl.storm_property: Storm's step-bounded properties as STL.

Every probability is checked against Storm itself (stormpy) on a PRISM model, where Storm
model-checks the property as written and stlverify solves the STL translation on the model as
stlverify reads it: the two agree to 1e-9 exactly when the translation keeps Storm's step
counts (docs/stl.md, "Storm's properties").
"""

from pathlib import Path

import pytest
from conftest import extra
from conftest import storm_value as storm

from stlverify.errors import ParseError
from stlverify.stl.ast import Always, Eventually, Not, Predicate, Proposition, Until
from stlverify.stl.parse import parse
from stlverify.stl.storm_property import parse_property

MODELS = Path(__file__).resolve().parents[1] / "models"
ELECTION = MODELS / "election.prism"


# -- the translation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "stl", "direction"),
    [
        ('Pmax=? [F<=25 "elected"]', "F[0,25] elected", "max"),
        ('Pmin=? [F<5 "elected"]', "F[0,4] elected", "min"),
        ('Pmax=? [F[2,6] votes=1]', "F[2,6] (votes == 1)", "max"),
        ('Pmax=? [G<=4 !crashed]', "G[0,4] !crashed", "max"),
        ('Pmin=? [!"crash" U<=10 "goal"]', "!crash U[0,10] goal", "min"),
        ('Pmax=? [x=3 & !crashed U[1,4] x>=2]', "(x == 3 & !crashed) U[1,4] (x >= 2)", "max"),
        ('Pmax=? [true U<=3 "a"]', "F[0,3] a", "max"),
        ('Pmax=? [X "a"]', "F[1,1] a", "max"),
        # Storm's reading: F's operand reaches up to U or the bracket
        ('Pmax=? [F<=2 "a" | "b"]', "F[0,2] (a | b)", "max"),
        ('Pmax=? [F<=2 "a" | F<=3 "b"]', "F[0,2] (a | F[0,3] b)", "max"),
        ('Pmax=? [F<=3 "a" U<=2 "b"]', "F[0,3] a U[0,2] b", "max"),
        ('Pmax=? [F<=2 x+y*2-1>=3]', "F[0,2] (x + 2*y >= 4)", "max"),
        ('Pmax=? [F<=2 x!=1 => y=2]', "F[0,2] (x != 1 -> y == 2)", "max"),
        ('"best": Pmax=? [F<=3 "a"] // a comment', "F[0,3] a", "max"),
        ('Pmax=? [F<=K x=N]', "F[0,4] (x == 2)", "max"),
        ('Pmax = ? [F<=2 crashed=true | b!=true]', "F[0,2] (crashed | !b)", "max"),
        ('Pmin=?[F<=2 T>=1 & S]', "F[0,2] (T >= 1 & S)", "min"),
    ],
)
def test_translation(text, stl, direction):
    formula, got = parse_property(text, constants={"K": 4, "N": 2})
    assert (str(formula), got) == (stl, direction)
    assert parse(stl) == formula  # the printed STL is the formula solved


def test_until_keeps_storms_time_index():
    # psi at step i in [a, b], phi at every step j < i: the STL until, left strictly before
    formula, _ = parse_property('Pmax=? ["a" U[2,5] "b"]')
    assert formula == Until(2, 5, Proposition("a"), Proposition("b"))
    formula, _ = parse_property('Pmax=? [G[1,3] !"a"]')
    assert formula == Always(1, 3, Not(Proposition("a")))
    assert parse_property('Pmax=? [F<=0 v=1]')[0] == Eventually(0, 0, Predicate.of({"v": 1}, "==", 1))


# -- refusals: one line, naming the reason ------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('Pmax=? [F "goal"]', "unbounded 'F'"),
        ('Pmax=? [G "goal"]', "unbounded 'G'"),
        ('Pmax=? ["a" U "b"]', "unbounded 'U'"),
        ('Pmax=? [F>=2 "goal"]', "a lower bound alone leaves 'F' unbounded"),
        ('Pmax=? [F<=3 G "a"]', "unbounded 'G'"),
        ('R=? [F "goal"]', "reward properties"),
        ('Rmax=? [F "goal"]', "reward properties"),
        ('S=? ["a"]', "steady-state"),
        ('Smax=? ["a"]', "steady-state"),
        ('LRAmin=? ["a"]', "long-run average"),
        ('Tmax=? [F "a"]', "expected-time"),
        ('Pmax=? [F<=3 R{"r"}>=2 [F "a"]]', "nested R operator"),
        ('Pmax=? [F<=2 x+1=true]', "compares only with a Boolean atom"),
        ('LRA=? ["a"]', "long-run average"),
        ('T=? [F "a"]', "expected-time"),
        ('Pmax=? [F<=3 P>0.5 [F<=2 "a"]]', "nested P operator"),
        ('Pmax=? [F<=3 Pmin=? [F<=2 "a"]]', "nested Pmin operator"),
        ('P>=0.5 [F<=2 "a"]', "threshold query"),
        ('P=? [F<=2 "a"]', "write Pmax=\\? or Pmin=\\?"),
        ('Pmax=? [F{"steps"}<=2 "a"]', "reward-bounded"),
        ('Pmax=? [F<=2.5 "a"]', "whole number of steps"),
        ('Pmax=? [F<=k "a"]', "step bound 'k'"),
        ('Pmax=? [F[3,1] "a"]', "lower step bound is above"),
        ('Pmax=? [F<0 "a"]', "no step in it"),
        ('Pmax=? [F<=2 x*y>=1]', "affine"),
        ('Pmax=? [F<=2 min(x,y)=1]', "functions are not supported"),
        ('Pmax=? [F<=2 x^2=4]', "affine"),
        ('Pmax=? ["a" W<=3 "b"]', "weak until"),
        ('Pmax=? ["a" U<=1 "b" U<=2 "c"]', "U does not chain"),
        ('Pmax=? [F<=2 1<x<3]', "comparisons do not chain"),
        ('Pmax=? [F<=2 !x>=1 => y>=1]', "ambiguous"),
        ('Pmax=? [F<=2 "a"]; Pmin=? [F<=2 "a"]', "one at a time"),
        ('Pmax=? [F<=2 "a"] & true', "end of the property"),
        ("multi(Pmax=? [F<=2 \"a\"])", "multi-objective"),
        ("", "a property such as"),
    ],
)
def test_refusals_name_the_reason_in_one_line(text, reason):
    with pytest.raises(ParseError, match=reason) as caught:
        parse_property(text)
    assert "\n" not in caught.value.one_line()


# -- against Storm -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def election():
    """The model as stlverify reads it (stormpy, which the reference needs too, required)."""
    extra("stormpy")
    from stlverify.mdp.prism import load_prism

    return load_prism(ELECTION)


def storm_value(election, text):
    """Storm's value of the property `text` at the initial state of election.prism."""
    return storm(ELECTION, text)


def ours(election, formula, direction):
    from stlverify.solve.backward import satisfaction

    mdp = election
    formula = parse(formula) if isinstance(formula, str) else formula
    return satisfaction(mdp, formula, mdp.initial, maximise=direction == "max").probability


@pytest.mark.parametrize("k", [2, 4, 7])
def test_stl_atoms_equal_storm(election, k):
    label = storm_value(election, f'Pmax=? [F<={k} "elected"]')
    for spec in (f"F[0,{k}] elected", f'F[0,{k}] "elected"'):
        assert ours(election, spec, "max") == pytest.approx(label, abs=1e-9)
    equal = storm_value(election, f"Pmax=? [F<={k} votes=2]")
    assert ours(election, f"F[0,{k}] (votes = 2)", "max") == pytest.approx(equal, abs=1e-9)
    assert 0.05 < label < 0.99 and (k < 2 or 0.05 < equal < 0.99)  # not a trivial value


PROPERTIES = [
    'F<=4 "elected"',
    "F<=3 votes=2 & !crashed",
    "F<6 crashed",
    "F[2,3] votes=1 & !crashed",  # a lower bound that matters: votes = 1 is passed by then
    'F[1,4] crashed & !"elected"',
    '!crashed U<=4 "elected"',
    "votes<2 U<=3 crashed",
    "votes<2 U[1,3] crashed",
    '!"stalled" U[2,5] "elected"',
    "X crashed",
]


@pytest.mark.parametrize("path", PROPERTIES)
@pytest.mark.parametrize("direction", ["max", "min"])
def test_properties_equal_storm(election, path, direction):
    text = f"P{direction}=? [{path}]"
    formula, got = parse_property(text)
    assert got == direction
    assert ours(election, formula, direction) == pytest.approx(storm_value(election, text),
                                                               abs=1e-9)


def test_the_properties_are_not_trivial(election):
    values = [storm_value(election, f"P{d}=? [{path}]") for path in PROPERTIES
              for d in ("max", "min")]
    assert sum(0.01 < v < 0.99 for v in values) >= 0.7 * len(values)
    # the lower bound changes the value, so the interval's time index is really checked
    assert storm_value(election, "Pmax=? [F[2,3] votes=1 & !crashed]") != pytest.approx(
        storm_value(election, "Pmax=? [F<=3 votes=1 & !crashed]"), abs=1e-3)


@pytest.mark.parametrize(("k", "phi", "negation"), [
    (4, "!crashed", "crashed"),
    (3, 'votes<2 | "elected"', 'votes>=2 & !"elected"'),
])
def test_bounded_always_is_one_minus_storms_eventually(election, k, phi, negation):
    # Storm has no G<=k; PRISM's G<=k phi is !(F<=k !phi), so Pmax [G] = 1 - Pmin [F !phi]
    for direction, dual in (("max", "min"), ("min", "max")):
        formula, _ = parse_property(f"P{direction}=? [G<={k} {phi}]")
        expected = 1 - storm_value(election, f"P{dual}=? [F<={k} {negation}]")
        assert ours(election, formula, direction) == pytest.approx(expected, abs=1e-9)
    assert 0.01 < 1 - storm_value(election, f"Pmin=? [F<={k} {negation}]") <= 1


def test_a_bare_integer_variable_is_refused_on_the_model(election):
    from stlverify.errors import SignalError

    with pytest.raises(SignalError, match=r"'votes' is read as a Boolean atom.*votes = "):
        ours(election, "F[0,3] votes", "max")
