"""Tests of stlverify.stl.parse: notation, precedence, numbers, errors, round trip, fuzz."""

from fractions import Fraction
import math

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlverify.errors import ParseError
from stlverify.stl.ast import (
    COMPARISONS,
    Always,
    And,
    Constant,
    Eventually,
    Implies,
    Not,
    Or,
    Predicate,
    Proposition,
    Until,
)
from stlverify.stl.parse import MAX_NESTING, parse
from stlverify.strategies import formulas


def gt(name, bound):
    return Predicate(((name, 1.0),), ">", bound)


def lt(name, bound):
    return Predicate(((name, 1.0),), "<", bound)


A = lt("x", 2) & gt("x", 1) & lt("y", 4) & gt("y", 3)


# -- the paper's formulas ----------------------------------------------------------------------


def test_case_study_1():
    expected = Eventually(0, 6, Always(0, 1, And(gt("x", 4), gt("y", 4))))
    assert parse("F[0,6] G[0,1] (x>4 & y>4)") == expected
    assert parse("eventually[0:6] always[0:1] (x > 4 and y > 4)") == expected
    assert parse("F[0,6]G[0,1](x>4∧y>4)") == expected


@pytest.mark.parametrize("h", [2, 4, 5])
def test_case_study_2(h):
    region_a = And(And(And(gt("x", 1), lt("x", 2)), gt("y", 3)), lt("y", 4))
    region_b = And(And(And(gt("x", 2), lt("x", 3)), gt("y", 2)), lt("y", 3))
    expected = Always(0, 12, And(Eventually(0, h, region_a), Eventually(0, h, region_b)))
    text = f"G[0,12] (F[0,{h}] (x>1 & x<2 & y>3 & y<4) & F[0,{h}] (x>2 & x<3 & y>2 & y<3))"
    assert parse(text) == expected


def test_example_eq_2():
    text = "G[0,7] (F[0,3] (s>5 & s<6) & F[0,3] (s>1 & s<2))"
    expected = Always(
        0, 7,
        And(Eventually(0, 3, And(gt("s", 5), lt("s", 6))),
            Eventually(0, 3, And(gt("s", 1), lt("s", 2)))),
    )
    assert parse(text) == expected


# -- notation and precedence -------------------------------------------------------------------


@pytest.mark.parametrize(
    "variant",
    ["!(x > 1) | y > 2 & z > 3", "~(x > 1) || y > 2 && z > 3", "not x > 1 or y > 2 and z > 3",
     "¬ x > 1 ∨ y > 2 ∧ z > 3"],
)
def test_operator_spellings_and_precedence(variant):
    assert parse(variant) == Or(Not(gt("x", 1)), And(gt("y", 2), gt("z", 3)))


def test_implication_groups_right_and_binds_loosest():
    a, b, c = gt("a", 0), gt("b", 0), gt("c", 0)
    assert parse("a > 0 -> b > 0 -> c > 0") == Implies(a, Implies(b, c))
    assert parse("a > 0 | b > 0 => c > 0") == Implies(Or(a, b), c)
    assert parse("a > 0 implies b > 0 → c > 0") == Implies(a, Implies(b, c))


def test_and_or_group_left():
    a, b, c = gt("a", 0), gt("b", 0), gt("c", 0)
    assert parse("a > 0 & b > 0 & c > 0") == And(And(a, b), c)
    assert parse("a > 0 | b > 0 | c > 0") == Or(Or(a, b), c)


def test_temporal_operators_bind_like_negation():
    a, b = gt("a", 0), gt("b", 0)
    assert parse("F[0,3] a > 0 & b > 0") == And(Eventually(0, 3, a), b)
    assert parse("G[1,2] !a > 0") == Always(1, 2, Not(a))


def test_until_binds_between_unary_and_and():
    a, b, c = gt("a", 0), gt("b", 0), gt("c", 0)
    assert parse("a > 0 U[0,3] b > 0 & c > 0") == And(Until(0, 3, a, b), c)
    assert parse("a > 0 until[1:2] b > 0 U[0,1] c > 0") == Until(1, 2, a, Until(0, 1, b, c))
    assert parse("F[0,2] a > 0 U[0,1] b > 0") == Until(0, 1, Eventually(0, 2, a), b)


def test_parentheses_open_arithmetic_or_formulas():
    assert parse("(x + 1) > 2") == gt("x", 1)
    assert parse("((x > 1))") == gt("x", 1)
    assert parse("(x > 1 & (y + 1) * 2 < 4)") == And(gt("x", 1), Predicate((("y", 2.0),), "<", 2.0))


# -- predicates --------------------------------------------------------------------------------


def test_affine_expressions_are_normalised():
    assert parse("2*x - y + 1 < 3") == Predicate((("x", 2.0), ("y", -1.0)), "<", 2.0)
    assert parse("x < y") == Predicate((("x", 1.0), ("y", -1.0)), "<", 0.0)
    assert parse("3 > x") == Predicate((("x", -1.0),), ">", -3.0)
    assert parse("x + x + y - y >= 1") == Predicate((("x", 2.0),), ">=", 1.0)
    assert parse("-(x - 2) <= 0") == Predicate((("x", -1.0),), "<=", -2.0)
    assert parse("x / 4 ≥ 0.5") == Predicate((("x", 0.25),), ">=", 0.5)
    assert parse("y*3 ≤ x") == parse("3*y - x <= 0")


@pytest.mark.parametrize(
    "text, value",
    [("1", 1.0), ("1.5", 1.5), (".5", 0.5), ("2.", 2.0), ("1e3", 1000.0), ("2.5E-2", 0.025),
     ("1e+2", 100.0)],
)
def test_decimal_and_scientific_numbers(text, value):
    assert parse(f"x > {text}") == Predicate((("x", 1.0),), ">", value)


def test_comparisons():
    for symbol, op in [("<", "<"), ("<=", "<="), (">", ">"), (">=", ">="), ("≤", "<="),
                       ("≥", ">="), ("=", "=="), ("==", "=="), ("!=", "!="), ("!==", "!="),
                       ("≠", "!=")]:
        assert parse(f"x {symbol} 1").op == op


def test_equality_is_normalised_like_the_other_predicates():
    assert parse("-x = -3") == parse("x == 3") == Predicate((("x", 1.0),), "==", 3.0)
    assert parse("s1 + 1 != 5") == Predicate((("s1", 1.0),), "!=", 4.0)
    assert parse("y - 2*x == 1") == parse("2*x - y = -1")
    assert str(parse("F[0,25] (s1 = 4)")) == "F[0,25] (s1 == 4)"


def test_the_names_printed_quoted_are_the_reserved_ones():
    # ast prints a Proposition quoted exactly when its name is a keyword of the grammar
    from stlverify.stl.ast import KEYWORDS
    from stlverify.stl.parse import _KEYWORDS

    assert {word for word in _KEYWORDS if word.isidentifier()} == KEYWORDS
    for word in KEYWORDS:
        assert str(Proposition(word)) == f'"{word}"'
        assert parse(str(Proposition(word))) == Proposition(word)


def test_bare_and_quoted_names_are_boolean_atoms():
    assert parse("elected") == parse('"elected"') == parse("(elected)") == Proposition("elected")
    assert parse("F[0,25] elected") == Eventually(0, 25, Proposition("elected"))
    assert parse('F[0,25] "elected"') == Eventually(0, 25, Proposition("elected"))
    assert parse("!crashed & x > 1") == And(Not(Proposition("crashed")), gt("x", 1))
    assert parse("a U[0,3] b") == Until(0, 3, Proposition("a"), Proposition("b"))
    # a quoted name may be a keyword of the formula language; it prints quoted
    assert parse('"F" | "until"') == Or(Proposition("F"), Proposition("until"))
    assert str(parse('"F" | "until"')) == '"F" | "until"'


def test_a_boolean_atom_compared_with_true_or_false_is_itself_or_its_negation():
    # PRISM's spelling of a Boolean variable's value
    assert parse("crashed = true") == parse("crashed != false") == Proposition("crashed")
    assert parse("crashed == false") == parse("crashed !== true") == Not(Proposition("crashed"))
    assert parse("F[0,2] (crashed = false)") == Eventually(0, 2, Not(Proposition("crashed")))
    assert parse("X") == Proposition("X")  # a label named X, not PRISM's next


def test_true_and_false_are_atoms():
    assert parse("true") == Constant(True)
    assert parse("!false & (true)") == And(Not(Constant(False)), Constant(True))
    assert parse("true U[0,4] goal") == Until(0, 4, Constant(True), Proposition("goal"))


# -- time bounds -------------------------------------------------------------------------------


def test_time_bounds_are_steps():
    assert parse("F[2,5] x > 0") == Eventually(2, 5, gt("x", 0))
    assert parse("G[0:0] x > 0") == Always(0, 0, gt("x", 0))
    assert parse("F[0,3.0] x > 0") == Eventually(0, 3, gt("x", 0))


@given(
    st.integers(0, 400), st.integers(0, 400),
    st.sampled_from(["0.1", "0.25", "0.5", "0.05", "1", "2", "0.3"]),
)
def test_dt_converts_real_bounds_by_exact_ceiling(n_lo, n_extra, dt):
    # bounds written in hundredths of a time unit; the expected steps by integer arithmetic
    lo, hi = Fraction(n_lo, 100), Fraction(n_lo + n_extra, 100)
    step = Fraction(dt)
    expect_lo = -((-lo) // step)
    expect_hi = -((-hi) // step)
    formula = parse(f"F[{float(lo)!r},{float(hi)!r}] x > 0", dt=dt)
    assert (formula.a, formula.b) == (expect_lo, expect_hi)


def test_dt_examples_from_the_paper():
    # tau = ceil(hrz / dt) + 1: one time unit at dt = 0.5 is two steps
    assert parse("G[0,1] x > 0", dt=0.5) == Always(0, 2, gt("x", 0))
    assert parse("F[0,0.3] x > 0", dt=0.1) == Eventually(0, 3, gt("x", 0))


def test_bad_dt():
    with pytest.raises(ParseError, match="positive number for dt"):
        parse("F[0,1] x > 0", dt=0)
    with pytest.raises(ParseError, match="positive number for dt"):
        parse("F[0,1] x > 0", dt="abc")


# -- errors ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, column, message",
    [
        ("F[0,3] (x > )", 13, "expected a variable, a number or '\\(', got '\\)'"),
        ("F(x > 1)", 2, "expected '\\[' after 'F'"),
        ("F[3,1] x > 1", 3, "lower time bound <= the upper"),
        ("F[0,2.5] x > 1", 5, "integer time bound"),
        ("F[0,inf] x > 1", 5, "unbounded operators are not supported"),
        ("F[-1,2] x > 1", 3, "non-negative time bound"),
        ("F[0 2] x > 1", 5, "',' or ':'"),
        ("x * y > 1", 3, "product of two variables"),
        ("x / y > 1", 5, "constant divisor"),
        ("x / 0 > 1", 5, "division by zero"),
        ("x <> 1", 3, "inequality is written !="),
        ("a <=> b", 3, "no iff operator"),
        ("F<=25 elected", 2, r"Storm's and PRISM's F<=25 is written F\[0,25\] in STL"),
        ("G<3 x", 2, r"G<3 is written G\[0,2\]"),
        ("F elected", 3, r"time bounds are required, as in F\[0,5\]"),
        ('Pmax=? [F<=25 "elected"]', 1, "a Storm/PRISM property.*--property"),
        ('"goal" > 0.5', 8, 'a quoted label is a Boolean atom.*write "goal" alone'),
        ('x + "goal" > 1', 5, "a quoted label is a Boolean atom, not a number"),
        ('"2x"', 1, "expected a label name inside the quotes"),
        ("x + y", 6, "comparison <, <=, >, >=, =, != after an expression"),
        ("X elected", 1, r"X \(next\) is not an operator here.*written F\[1,1\] φ"),
        ("x + 1 = true", 9, "'true' compares only with a Boolean atom"),
        ("x < false", 5, "'false' compares only with a Boolean atom"),
        ("1 < x < 3", 7, "comparisons do not chain"),
        ("x > 1 &", 8, "got end of input"),
        ("x > 1 y > 2", 7, "logical operator or end of input"),
        ("(x > 1", 7, "'\\)' or a logical operator"),
        ("x @ 1", 3, "unexpected character '@'"),
        ("2*x", 4, "comparison"),
        ("", 1, "expected a formula"),
        ("F > 1", 3, "'\\[' after 'F'"),
        ("x > 1e999", 5, "out of range"),
    ],
)
def test_errors_name_the_position_and_what_was_expected(text, column, message):
    with pytest.raises(ParseError, match=message) as caught:
        parse(text)
    assert (caught.value.line, caught.value.column) == (1, column)


def test_error_caret_on_a_later_line():
    text = "G[0,12] (\n  F[0,2] (x > 1) &\n  F[0,2] (y >> 2))"
    with pytest.raises(ParseError) as caught:
        parse(text)
    error = caught.value
    assert (error.line, error.column) == (3, 14)
    lines = str(error).splitlines()
    assert lines[0].startswith("3:14: expected")
    assert lines[1] == "    F[0,2] (y >> 2))"
    assert lines[2].index("^") == lines[1].index(">>") + 1
    assert "\n" not in error.one_line()


def test_deep_nesting_is_a_parse_error_not_a_crash():
    with pytest.raises(ParseError, match="nested more than"):
        parse("(" * (MAX_NESTING + 5) + "x > 1" + ")" * (MAX_NESTING + 5))
    with pytest.raises(ParseError, match="nested more than"):
        parse("!" * 5000 + "x > 1")
    with pytest.raises(ParseError, match="nested more than"):
        parse("-" * 5000 + "x > 1")
    depth = MAX_NESTING // 4
    assert parse("(" * depth + "x > 1" + ")" * depth) == gt("x", 1)


def test_non_string_input_is_a_type_error():
    with pytest.raises(TypeError, match="expected a str"):
        parse(3)


# -- properties --------------------------------------------------------------------------------


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_depth=4, comparisons=COMPARISONS, booleans=("b", "F", "X"), constants=True))
def test_printing_reads_back_to_the_same_formula(formula):
    assert parse(str(formula)) == formula


def test_a_negative_proposition_reads_back_as_its_negation():
    # the one exception to the round trip: the form negation normal form puts !b in
    negative = Proposition("b", positive=False)
    assert str(negative) == "!b" and parse("!b") == Not(Proposition("b"))


_GRAMMAR_PIECES = [
    "F", "G", "U", "[", "]", "0", "1", "2", ",", ":", "(", ")", "x", "y", ">", "<", "<=", ">=",
    "&", "|", "!", "~", "->", "-", "+", "*", "/", ".", "e", "1.5", "and", "or", "not",
    "eventually", "always", "until", "implies", " ", "∧", "∨", "¬", "=", "\n", "inf", "3e400",
    "==", "!=", "!==", "≠", '"', '"goal"', "true", "false", "<=>", "<>", "Pmax=?",
]


@settings(max_examples=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(max_size=60),
                 st.lists(st.sampled_from(_GRAMMAR_PIECES), max_size=40).map("".join)))
def test_any_text_parses_or_raises_parse_error(text):
    try:
        formula = parse(text)
    except ParseError as error:
        assert 1 <= error.line and 1 <= error.column
        assert "\n" not in error.one_line()
    else:
        assert parse(str(formula)) == formula


@settings(max_examples=500, suppress_health_check=[HealthCheck.too_slow])
@given(formulas(max_depth=3), st.data())
def test_mutated_formula_text_parses_or_raises_parse_error(formula, data):
    text = str(formula)
    position = data.draw(st.integers(0, len(text)))
    kind = data.draw(st.sampled_from(["delete", "insert", "replace"]))
    piece = data.draw(st.sampled_from(_GRAMMAR_PIECES))
    if kind == "delete":
        mutated = text[:position] + text[position + 1:]
    elif kind == "insert":
        mutated = text[:position] + piece + text[position:]
    else:
        mutated = text[:position] + piece + text[position + len(piece):]
    assume(mutated != text)
    try:
        parse(mutated)
    except ParseError as error:
        assert 0 <= error.position <= len(mutated)


def test_printed_numbers_are_exact():
    for value in [0.1, 1 / 3, -2.5e-17, 123456789.123, 1e22, 5e-324]:
        formula = Predicate((("x", value),), ">", value)
        again = parse(str(formula))
        assert again.terms[0][1] == value and again.bound == value
        assert not math.isnan(again.bound)


def test_reading_a_formula_imports_no_numpy():
    # the formula is read while Storm's builder starts in its child, which waits for the
    # signals it names: reading it must not wait for NumPy's import
    import subprocess
    import sys

    code = ("import sys; from stlverify.stl.parse import parse; "
            "from stlverify.cli.common import formula_of; "
            "print(sorted(parse('F[0,3] (x > 1 & goal)').variables()), 'numpy' in sys.modules)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.split() == ["['goal',", "'x']", "False"]
