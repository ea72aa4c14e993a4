"""Tests that stlverify.strategies generates what its docstrings promise."""

import numpy as np
import pytest
from hypothesis import Phase, find, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from stlverify.stl.ast import (
    COMPARISONS,
    ORDER_COMPARISONS,
    Constant,
    Proposition,
    Always,
    And,
    Eventually,
    Implies,
    Not,
    Or,
    Predicate,
    Until,
)
from stlverify.strategies import (
    bounded_formulas,
    formulas,
    fragment_formulas,
    predicates,
    signals,
    signals_for,
    state_formulas,
)

TEMPORAL = Eventually | Always | Until

# Existence checks: generate (no shrinking, fixed seed) until an example meets the condition;
# hypothesis.find raises NoSuchExample, failing the test, if none of them does.
EXISTS = settings(phases=[Phase.generate], max_examples=2000, database=None, derandomize=True)


def exists(strategy, condition):
    return find(strategy, condition, settings=EXISTS)
GRID = {k / 2 for k in range(-10, 11)}


def depth(formula):
    """Operators on the longest root-to-predicate path."""
    children = formula.children()
    return 0 if not children else 1 + max(depth(child) for child in children)


def split_fragment(formula):
    """(outer node, [sub-formulae]) of Φ = F|G [a,b] (and/or tree of F|G [c,d] ϕ); fail if not."""
    assert isinstance(formula, Eventually | Always), formula
    parts = []

    def tree(node):
        match node:
            case And(left, right) | Or(left, right):
                tree(left)
                tree(right)
            case Eventually(_, _, body) | Always(_, _, body):
                assert not any(isinstance(n, TEMPORAL | Implies) for n in body.walk()), node
                parts.append(node)
            case _:
                raise AssertionError(f"not a sub-formula or and/or node: {node}")

    tree(formula.operand)
    return formula, parts


def is_aligned(parts):
    inner = max(part.b for part in parts)
    return all(part.a == 0 and part.b == inner for part in parts)


# ---------------------------------------------------------------------------------------------
# predicates, state formulas, formulas


@settings(max_examples=100)
@given(predicates(("u", "v", "w"), max_terms=2))
def test_predicates(predicate):
    assert isinstance(predicate, Predicate)
    assert 1 <= len(predicate.terms) <= 2
    assert predicate.variables() <= {"u", "v", "w"}
    assert predicate.op in COMPARISONS
    assert all(0.5 <= abs(c) <= 3 for _, c in predicate.terms)
    assert -5 <= predicate.bound <= 5


def test_predicates_produce_every_comparison_and_exact_ties():
    for op in ORDER_COMPARISONS:
        exists(predicates(), lambda pr, op=op: pr.op == op)
    for op in COMPARISONS:  # == and != on request
        exists(predicates(comparisons=COMPARISONS), lambda pr, op=op: pr.op == op)
    # A tie e == c on a signal from signals(): where < and <= differ. Computed here directly.
    pairs = st.tuples(predicates(("x",)), signals(("x",), max_length=3))

    def tie(pair):
        predicate, signal = pair
        (_, coefficient), = predicate.terms
        return any(coefficient * v == predicate.bound for v in signal["x"])

    exists(pairs, tie)


@settings(max_examples=100)
@given(state_formulas(("x", "y"), max_depth=3))
def test_state_formulas(formula):
    assert not any(isinstance(node, TEMPORAL) for node in formula.walk())
    assert depth(formula) <= 3
    assert formula.variables() <= {"x", "y"}


@settings(max_examples=50)
@given(state_formulas(max_depth=3, implies=False))
def test_state_formulas_without_implies(formula):
    assert not any(isinstance(node, Implies) for node in formula.walk())


@pytest.mark.parametrize("kind", [Not, And, Or, Implies])
def test_state_formulas_use_every_connective(kind):
    exists(state_formulas(max_depth=2), lambda f: isinstance(f, kind))


@settings(max_examples=100)
@given(formulas(("x", "y"), max_depth=3, max_bound=4))
def test_formulas(formula):
    assert depth(formula) <= 3
    for node in formula.walk():
        if isinstance(node, TEMPORAL):
            assert 0 <= node.a <= node.b <= 4
    assert formula.horizon <= 3 * 4


@pytest.mark.parametrize("kind", [Predicate, Not, And, Or, Implies, Eventually, Always, Until])
def test_formulas_use_every_node_type(kind):
    exists(formulas(max_depth=2), lambda f: any(isinstance(n, kind) for n in f.walk()))


def test_formulas_reach_the_interval_extremes():
    exists(formulas(max_depth=1, max_bound=3), lambda f: isinstance(f, TEMPORAL) and f.b == 3)
    exists(formulas(max_depth=1, max_bound=3), lambda f: isinstance(f, TEMPORAL) and f.a == f.b)


# ---------------------------------------------------------------------------------------------
# fragment formulas


@settings(max_examples=100)
@given(fragment_formulas(("x", "y"), aligned=True, max_subformulas=4, max_bound=3))
def test_fragment_aligned(formula):
    outer, parts = split_fragment(formula)
    assert 1 <= len(parts) <= 4
    assert is_aligned(parts)
    assert 0 <= outer.a <= outer.b <= 3


@settings(max_examples=100)
@given(fragment_formulas(("x", "y"), aligned=False, max_subformulas=4, max_bound=3))
def test_fragment_misaligned(formula):
    outer, parts = split_fragment(formula)
    assert 1 <= len(parts) <= 4
    assert not is_aligned(parts)
    assert all(0 <= part.a <= part.b <= 3 for part in parts)


@pytest.mark.parametrize(("outer", "kind"), [("F", Eventually), ("G", Always)])
@settings(max_examples=30)
@given(data=st.data())
def test_fragment_outer(outer, kind, data):
    formula = data.draw(fragment_formulas(outer=outer))
    assert isinstance(formula, kind)
    split_fragment(formula)


def test_fragment_either_when_unspecified():
    strategy = fragment_formulas(max_subformulas=3)
    exists(strategy, lambda f: is_aligned(split_fragment(f)[1]) and len(split_fragment(f)[1]) > 1)
    exists(strategy, lambda f: not is_aligned(split_fragment(f)[1]))
    exists(strategy, lambda f: isinstance(f, Eventually))
    exists(strategy, lambda f: isinstance(f, Always))
    # Both sub-formula operators, and both connectives, and a single sub-formula.
    exists(strategy, lambda f: {type(p) for p in split_fragment(f)[1]} == {Eventually, Always})
    exists(strategy, lambda f: isinstance(f.operand, Or) and len(split_fragment(f)[1]) == 2)
    exists(strategy, lambda f: isinstance(f.operand, And) and len(split_fragment(f)[1]) == 2)
    exists(strategy, lambda f: len(split_fragment(f)[1]) == 1)


def test_misaligned_cases_include_late_start_and_early_end():
    strategy = fragment_formulas(aligned=False, max_subformulas=2)
    exists(strategy, lambda f: any(p.a > 0 for p in split_fragment(f)[1]))
    exists(strategy, lambda f: all(p.a == 0 for p in split_fragment(f)[1]))  # so some d < H


@pytest.mark.parametrize(
    "kwargs",
    [
        {"aligned": "yes"},
        {"outer": "X"},
        {"max_subformulas": 0},
        {"aligned": False, "max_bound": 0},
        {"variables": "xy"},
        {"variables": ()},
    ],
)
def test_fragment_formulas_bad_arguments(kwargs):
    with pytest.raises(InvalidArgument):
        fragment_formulas(**kwargs)


# ---------------------------------------------------------------------------------------------
# signals


@settings(max_examples=100)
@given(signals(("a", "b"), min_length=2, max_length=7))
def test_signals(signal):
    assert set(signal) == {"a", "b"}
    lengths = {len(values) for values in signal.values()}
    assert len(lengths) == 1 and 2 <= lengths.pop() <= 7
    for values in signal.values():
        assert isinstance(values, np.ndarray) and values.dtype == np.float64 and values.ndim == 1
        assert np.all(np.isfinite(values)) and np.all(np.abs(values) <= 5)


def test_signals_mix_grid_values_and_arbitrary_floats():
    exists(signals(("x",), min_length=5, max_length=5), lambda s: len(set(s["x"])) < 5)  # ties
    exists(signals(("x",)), lambda s: any(v not in GRID for v in s["x"]))
    exists(signals(("x",)), lambda s: all(v in GRID for v in s["x"]) and len(s["x"]) > 5)


def test_signals_bad_arguments():
    with pytest.raises(InvalidArgument):
        signals(min_length=0)
    with pytest.raises(InvalidArgument):
        signals(min_length=5, max_length=4)


@settings(max_examples=50)
@given(st.data())
def test_signals_for(data):
    formula = data.draw(formulas(("x", "z"), max_depth=2, max_bound=3))
    extra = data.draw(st.integers(0, 3))
    signal = data.draw(signals_for(formula, extra=extra, slack=2))
    needed = formula.horizon + extra + 1
    assert set(signal) == set(formula.variables())
    assert all(needed <= len(values) <= needed + 2 for values in signal.values())


def test_signals_for_formula_without_variables():
    constant = Eventually(0, 2, Predicate((), "<", 1))
    signal = exists(signals_for(constant), lambda s: True)
    assert set(signal) == {"x"} and len(signal["x"]) >= 3


# -- the atoms of the model's language -----------------------------------------------------------

POOL = (Predicate.of({"x": 1}, ">", 1), Predicate.of({"x": 1}, ">=", 3), Proposition("b"))


def test_bounded_formulas_draw_equality_variants_of_the_pool():
    def atoms(formula):
        return {node for node in formula.walk() if isinstance(node, Predicate)}

    allowed = set(POOL) | {Predicate.of({"x": 1}, op, c) for op in ("==", "!=") for c in (1, 3)}
    for op in ("==", "!="):
        found = exists(bounded_formulas(POOL), lambda f, op=op: any(
            a.op == op and type(a) is Predicate for a in atoms(f)))
        assert atoms(found) <= allowed
    exists(bounded_formulas(POOL), lambda f: Proposition("b") in atoms(f))
    exists(bounded_formulas(POOL, constants=True), lambda f: any(
        isinstance(a, Constant) for a in atoms(f)))


@settings(max_examples=60)
@given(bounded_formulas(POOL, equalities=False))
def test_bounded_formulas_without_equalities_keep_to_the_pool(formula):
    assert {node for node in formula.walk() if isinstance(node, Predicate)} <= set(POOL)


@settings(max_examples=40)
@given(st.data())
def test_boolean_atoms_get_zero_one_signals(data):
    formula = data.draw(formulas(("x",), booleans=("b", "c"), constants=True, max_depth=2))
    signal = data.draw(signals_for(formula))
    for node in formula.walk():
        if isinstance(node, Proposition):
            assert set(signal[node.name].tolist()) <= {0.0, 1.0}
    assert set(signal) == (formula.variables() or {"x"})


def test_formulas_draw_boolean_atoms_and_constants_on_request():
    exists(formulas(("x",), booleans=("b",)), lambda f: Proposition("b") in set(f.walk()))
    exists(formulas(("x",), constants=True), lambda f: Constant(False) in set(f.walk()))
    with pytest.raises(InvalidArgument, match="comparisons"):
        predicates(comparisons=("=",)).example()
