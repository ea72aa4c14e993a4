"""Tests of stlverify.stl.transform: each rewrite against the semantics or a second construction.

The expectations are computed independently of the module: by evaluating the original formula
on a signal changed to match the rewrite (``stlverify.stl.semantics``), by the affine
expression summed here, or by rewriting at explicit tree positions written here.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.errors import FormulaError
from stlverify.stl.ast import (
    Always,
    And,
    Eventually,
    Implies,
    Not,
    Or,
    Predicate,
    Until,
)
from stlverify.stl.parse import parse
from stlverify.stl.semantics import evaluate_state_formula, robustness_trace, satisfaction_trace
from stlverify.stl.transform import (
    and_or_prunings,
    negate_predicate,
    rebuild,
    rename_variable,
    replacements_by_child,
    substitute,
)
from stlverify.strategies import formulas, predicates, signals, signals_for

# derandomized: the same draws every run, so that the non-trivial shares asserted are stable
SETTINGS = settings(deadline=None, max_examples=60, derandomize=True)


def assert_share(cases, least):
    """At least a share `least` of the drawn cases were the non-trivial kind."""
    assert cases and sum(cases) >= least * len(cases), f"{sum(cases)} of {len(cases)}"


# ---------------------------------------------------------------------------------------------
# Tree positions, written here: a path is the tuple of child indices from the root


def positions(formula, path=()):
    yield path, formula
    for index, child in enumerate(_children(formula)):
        yield from positions(child, (*path, index))


def _children(node):
    match node:
        case Not(operand) | Eventually(_, _, operand) | Always(_, _, operand):
            return [operand]
        case And(left, right) | Or(left, right) | Implies(left, right):
            return [left, right]
        case Until(_, _, left, right):
            return [left, right]
    return []


def _with_children(node, children):
    match node:
        case Not():
            return Not(*children)
        case And():
            return And(*children)
        case Or():
            return Or(*children)
        case Implies():
            return Implies(*children)
        case Eventually(a, b, _):
            return Eventually(a, b, *children)
        case Always(a, b, _):
            return Always(a, b, *children)
        case Until(a, b, _, _):
            return Until(a, b, *children)
    return node


def replace_at(formula, path, new):
    if not path:
        return new
    children = _children(formula)
    children[path[0]] = replace_at(children[path[0]], path[1:], new)
    return _with_children(formula, children)


def node_at(formula, path):
    for index in path:
        formula = _children(formula)[index]
    return formula


# ---------------------------------------------------------------------------------------------
# rebuild


@SETTINGS
@given(formulas(("x", "y"), max_depth=3, max_bound=3))
def test_rebuild_with_own_children_is_the_node(formula):
    for node in formula.walk():
        copy = rebuild(node, node.children())
        assert copy == node and type(copy) is type(node)


def test_rebuild_keeps_time_bounds_and_takes_new_children():
    x, y = parse("x > 1"), parse("y < 2")
    assert rebuild(parse("F[2,5] z > 0"), [x]) == Eventually(2, 5, x)
    assert rebuild(parse("G[1,4] z > 0"), [x]) == Always(1, 4, x)
    assert rebuild(parse("z > 0 U[0,3] z < 1"), [x, y]) == Until(0, 3, x, y)
    assert rebuild(parse("z > 0 -> z < 1"), [x, y]) == Implies(x, y)
    assert rebuild(parse("!(z > 0)"), [y]) == Not(y)


@pytest.mark.parametrize(("text", "count"), [("x > 1 & y > 1", 1), ("!(x > 1)", 2),
                                              ("x > 1", 1)])
def test_rebuild_wrong_number_of_children(text, count):
    with pytest.raises(FormulaError, match="children"):
        rebuild(parse(text), [parse("z > 0")] * count)


# ---------------------------------------------------------------------------------------------
# rename_variable: the renamed formula on a signal equals the original with the column moved


def test_rename_to_a_fresh_variable_is_evaluating_the_moved_column():
    mixed = []

    @SETTINGS
    @given(st.data())
    def check(data):
        formula = data.draw(formulas(("x", "y"), max_depth=3, max_bound=2))
        signal = data.draw(signals_for(formula, extra=2))
        signal.setdefault("x", np.zeros(len(next(iter(signal.values())))))
        renamed = rename_variable(formula, "x", "fresh")
        assert "x" not in renamed.variables()
        moved = {("fresh" if name == "x" else name): values for name, values in signal.items()}
        expected = satisfaction_trace(formula, signal)
        assert (satisfaction_trace(renamed, moved) == expected).all()
        assert np.array_equal(robustness_trace(renamed, moved), robustness_trace(formula, signal))
        mixed.append("x" in formula.variables() and 0 < expected.sum() < len(expected))

    check()
    assert_share(mixed, 0.15)  # x read, and the verdict changes over time


@SETTINGS
@given(st.data())
def test_rename_onto_an_existing_variable_merges_terms(data):
    # renaming x to y reads y where x was read: the original on a signal whose x is y's copy
    formula = data.draw(formulas(("x", "y"), max_depth=2, max_bound=2))
    signal = data.draw(signals(("x", "y"), min_length=formula.horizon + 1,
                               max_length=formula.horizon + 4))
    renamed = rename_variable(formula, "x", "y")
    assert "x" not in renamed.variables()
    copied = {"x": signal["y"], "y": signal["y"]}
    assert (satisfaction_trace(renamed, {"y": signal["y"]})
            == satisfaction_trace(formula, copied)).all()


def test_rename_merges_like_terms_and_leaves_others():
    assert rename_variable(parse("x + y > 1"), "x", "y") == parse("2*y > 1")
    assert rename_variable(parse("F[0,2] z > 1"), "x", "y") == parse("F[0,2] z > 1")
    with pytest.raises(FormulaError, match="variable name"):
        rename_variable(parse("x > 1"), "x", "")


# ---------------------------------------------------------------------------------------------
# substitute: a sub-formula replaced by one with the same truth on the signal changes nothing


def test_substituting_an_equivalent_predicate_keeps_the_verdicts():
    deep = []

    @SETTINGS
    @given(st.data())
    def check(data):
        formula = data.draw(formulas(("x", "y"), max_depth=3, max_bound=2))
        signal = data.draw(signals_for(formula, extra=2))
        leaves = [node for node in formula.walk() if isinstance(node, Predicate)]
        old = leaves[data.draw(st.integers(0, len(leaves) - 1))]
        for name in old.variables() - set(signal):
            signal[name] = np.zeros(len(next(iter(signal.values()))))
        # z is 1 exactly where `old` holds: z > 0.5 has the same truth at every time
        signal["z"] = evaluate_state_formula(old, signal).astype(np.float64)
        replaced = substitute(formula, old, Predicate.of({"z": 1.0}, ">", 0.5))
        expected = satisfaction_trace(formula, signal)
        assert (satisfaction_trace(replaced, signal) == expected).all()
        # the substitution happens where `old` sits, and only there
        where = [path for path, node in positions(formula) if node is old]
        assert replaced == replace_at(formula, where[0], Predicate.of({"z": 1.0}, ">", 0.5))
        deep.append(len(where[0]) >= 2 and 0 < expected.sum() < len(expected))

    check()
    assert_share(deep, 0.15)  # the predicate two or more levels down, the verdict mixed


def test_substitute_finds_the_node_by_identity():
    left, right = parse("F[0,2] x > 1"), parse("F[0,2] x > 1")
    spec = Or(left, right)
    new = parse("G[0,1] y < 0")
    assert substitute(spec, right, new) == Or(left, new)
    assert substitute(spec, left, new) == Or(new, right)
    assert substitute(spec, parse("F[0,2] x > 1"), new) is spec  # equal, but not a node of it


# ---------------------------------------------------------------------------------------------
# negate_predicate, against the affine expression summed here


def on_the_bound(data, predicate, signal):
    """The signal, with its first sample moved onto the bound of a one-term predicate."""
    if len(predicate.terms) == 1:
        (name, coefficient), = predicate.terms
        signal = {key: values.copy() for key, values in signal.items()}
        signal[name][0] = predicate.bound / coefficient
    return signal


def expression(predicate, signal):
    total = np.zeros(len(next(iter(signal.values()))))
    for name, coefficient in predicate.terms:
        total = total + coefficient * signal[name]
    return total - predicate.bound


def test_negation_holds_exactly_where_the_predicate_fails():
    ties = []

    @SETTINGS
    @given(st.data())
    def check(data):
        terms = data.draw(st.sampled_from((1, 2)))
        predicate = data.draw(predicates(("x", "y"), terms))
        signal = on_the_bound(data, predicate, data.draw(signals(("x", "y"), max_length=8)))
        holds = evaluate_state_formula(predicate, signal)
        assert (evaluate_state_formula(negate_predicate(predicate), signal) == ~holds).all()
        # a second way: the sign of the expression, computed here
        value = expression(predicate, signal)
        expected = {"<": value < 0, "<=": value <= 0, ">": value > 0, ">=": value >= 0}
        assert (holds == expected[predicate.op]).all()
        ties.append(bool((value == 0).any()))

    check()
    assert_share(ties, 0.3)  # the expression on the bound, where < and <= differ


def test_strict_negation_away_from_the_bound():
    ties = []

    @SETTINGS
    @given(st.data())
    def check(data):
        terms = data.draw(st.sampled_from((1, 2)))
        predicate = data.draw(predicates(("x", "y"), terms).filter(lambda p: p.op in "<>"))
        signal = on_the_bound(data, predicate, data.draw(signals(("x", "y"), max_length=8)))
        off = expression(predicate, signal) != 0
        strict = evaluate_state_formula(negate_predicate(predicate, strict=True), signal)
        assert (strict[off] == ~evaluate_state_formula(predicate, signal)[off]).all()
        assert not strict[~off].any()  # on the bound both strict comparisons fail
        ties.append(bool(off.any() and not off.all()))

    check()
    assert_share(ties, 0.15)  # samples on the bound and off it


def test_negate_predicate_bad_arguments():
    with pytest.raises(FormulaError, match="strict=True"):
        negate_predicate(parse("x >= 1"), strict=True)
    with pytest.raises(FormulaError, match="Predicate"):
        negate_predicate(parse("!(x > 1)"))


# ---------------------------------------------------------------------------------------------
# replacements_by_child and and_or_prunings, against rewrites at explicit positions


@SETTINGS
@given(formulas(("x", "y"), max_depth=3, max_bound=2))
def test_replacements_by_child_are_every_node_replaced_by_a_child(formula):
    expected = [
        replace_at(formula, path, child)
        for path, node in positions(formula)
        for child in _children(node)
    ]
    got = list(replacements_by_child(formula))
    assert sorted(map(str, got)) == sorted(map(str, expected))
    assert len(got) == len(expected)
    assert all(sum(1 for _ in f.walk()) < sum(1 for _ in formula.walk()) for f in got)


def tree_positions(formula, path=()):
    # the positions of the top &/| tree's nodes
    if isinstance(formula, And | Or):
        yield path, formula
        yield from tree_positions(formula.left, (*path, 0))
        yield from tree_positions(formula.right, (*path, 1))


def and_or_trees(max_leaves=4):
    leaves = formulas(("x", "y"), max_depth=1, max_bound=2)
    return st.recursive(
        leaves, lambda sub: st.builds(And, sub, sub) | st.builds(Or, sub, sub),
        max_leaves=max_leaves,
    )


@SETTINGS
@given(and_or_trees())
def test_and_or_prunings_are_the_tree_nodes_replaced_by_an_operand(formula):
    expected = [
        replace_at(formula, path, operand)
        for path, node in tree_positions(formula)
        for operand in (node.left, node.right)
    ]
    got = list(and_or_prunings(formula))
    assert sorted(map(str, got)) == sorted(map(str, expected))
    assert len(got) == 2 * sum(1 for _ in tree_positions(formula))


def test_pruning_weakens_a_conjunction_and_strengthens_a_disjunction():
    strict = []

    @SETTINGS
    @given(st.data())
    def check(data):
        node = data.draw(st.sampled_from((And, Or)))
        leaves = formulas(("x", "y"), max_depth=2, max_bound=2).filter(
            lambda f: not isinstance(f, And | Or)  # a tree of `node` alone, down to its leaves
        )
        formula = data.draw(st.recursive(leaves, lambda sub: st.builds(node, sub, sub),
                                         max_leaves=4).filter(lambda f: isinstance(f, node)))
        signal = data.draw(signals_for(formula, extra=3))
        for name in formula.variables() - set(signal):
            signal[name] = np.zeros(len(next(iter(signal.values()))))
        original = satisfaction_trace(formula, signal)
        changed = False
        for pruned in and_or_prunings(formula):
            trace = satisfaction_trace(pruned, signal)[: len(original)]
            if node is And:  # Φ ⇒ pruned Φ at every time
                assert not (original & ~trace).any()
            else:  # pruned Φ ⇒ Φ
                assert not (trace & ~original).any()
            changed = changed or bool((trace != original).any())
        strict.append(changed)

    check()
    assert_share(strict, 0.2)  # a pruning that really weakens (or strengthens) somewhere


def test_and_or_prunings_leave_other_roots_alone():
    assert list(and_or_prunings(parse("F[0,2] (x > 1 & y > 1)"))) == []
    assert list(replacements_by_child(parse("x > 1"))) == []
