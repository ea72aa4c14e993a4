"""Rewrites of formula trees: rebuild a node, substitute a sub-formula, rename a variable.

Formulas are immutable, so every rewrite returns a new tree and shares the untouched
sub-trees with the old one. The generators (:func:`replacements_by_child`,
:func:`and_or_prunings`) yield smaller formulas one rewrite away, for shrinking.

Examples
--------
>>> from stlverify.stl.parse import parse
>>> spec = parse("G[0,4] (F[0,2] x > 1 & F[0,1] y < 0)")
>>> print(rename_variable(spec, "y", "z"))
G[0,4] (F[0,2] (x > 1) & F[0,1] (z < 0))
>>> [str(smaller) for smaller in and_or_prunings(spec.operand)]
['F[0,2] (x > 1)', 'F[0,1] (y < 0)']
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

from stlverify.errors import FormulaError
from stlverify.stl.ast import (
    Always,
    And,
    Constant,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    Predicate,
    Proposition,
    Until,
)

__all__ = [
    "rebuild",
    "substitute",
    "rename_variable",
    "negate_predicate",
    "simplify_constants",
    "replacements_by_child",
    "and_or_prunings",
]

#: The comparison that holds exactly when the given one fails.
_COMPLEMENT = {"<": ">=", "<=": ">", ">": "<=", ">=": "<", "==": "!=", "!=": "=="}
#: The opposite strict comparison: the complement where no value equals the bound.
_OPPOSITE = {">": "<", "<": ">"}


def rebuild(node: Formula, children: Sequence[Formula]) -> Formula:
    """A node of `node`'s type and time bounds, with `children` in place of its own.

    Parameters
    ----------
    node : Formula
        The node to copy; a :class:`~stlverify.stl.ast.Predicate` has no children and is
        returned as it is.
    children : sequence of Formula
        As many as ``node.children()``, left to right.

    Returns
    -------
    Formula

    Raises
    ------
    FormulaError
        If the number of children does not match the node's.

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> spec = parse("F[1,3] (x > 0 U[0,2] y > 0)")
    >>> print(rebuild(spec, [parse("y > 0")]))
    F[1,3] (y > 0)
    >>> print(rebuild(spec.operand, [parse("z > 1"), parse("y > 0")]))
    (z > 1) U[0,2] (y > 0)
    """
    children = tuple(children)
    if len(children) != len(node.children()):
        raise FormulaError(
            f"rebuild: {type(node).__name__} takes {len(node.children())} children, "
            f"got {len(children)}"
        )
    match node:
        case Predicate():
            return node
        case Not():
            return Not(*children)
        case And():
            return And(*children)
        case Or():
            return Or(*children)
        case Implies():
            return Implies(*children)
        case Eventually(a, b):
            return Eventually(a, b, *children)
        case Always(a, b):
            return Always(a, b, *children)
        case Until(a, b):
            return Until(a, b, *children)
    raise FormulaError(f"rebuild: expected a Formula node, got {node!r}")


def substitute(formula: Formula, old: Formula, new: Formula) -> Formula:
    """`formula` with the sub-tree `old` replaced by `new`.

    `old` is found by identity (``is``), not equality, so that one of two equal sub-formulae
    can be replaced alone: pass a node taken from ``formula.walk()``.

    Parameters
    ----------
    formula : Formula
    old : Formula
        A node of `formula` (the object itself).
    new : Formula

    Returns
    -------
    Formula
        `formula` itself if `old` is not one of its nodes.

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> spec = parse("F[0,2] x > 1 | F[0,2] x > 1")
    >>> print(substitute(spec, spec.right, parse("G[0,1] y < 0")))
    F[0,2] (x > 1) | G[0,1] (y < 0)
    """
    if formula is old:
        return new
    children = formula.children()
    if not children:
        return formula
    rewritten = [substitute(child, old, new) for child in children]
    if all(after is before for after, before in zip(rewritten, children, strict=True)):
        return formula
    return rebuild(formula, rewritten)


def rename_variable(formula: Formula, old: str, new: str) -> Formula:
    """`formula` reading the signal variable `new` wherever it reads `old`.

    A predicate that reads both has their terms merged (``x + y > 1`` with ``x`` renamed to
    ``y`` is ``2*y > 1``), which is what substituting the variable means.

    Parameters
    ----------
    formula : Formula
    old, new : str
        Variable names.

    Returns
    -------
    Formula

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> print(rename_variable(parse("F[0,3] (x + y > 1 & x < 4)"), "x", "y"))
    F[0,3] (2*y > 1 & y < 4)
    """
    if not isinstance(new, str) or not new:
        raise FormulaError(f"rename_variable: expected a variable name, got {new!r}")
    if isinstance(formula, Proposition):
        return Proposition(new, formula.positive) if formula.name == old else formula
    if isinstance(formula, Constant):
        return formula
    if isinstance(formula, Predicate):
        return Predicate(
            tuple((new if name == old else name, c) for name, c in formula.terms),
            formula.op, formula.bound,
        )
    return rebuild(formula, [rename_variable(child, old, new) for child in formula.children()])


def negate_predicate(predicate: Predicate, strict: bool = False) -> Predicate:
    """The predicate that holds where `predicate` fails: ``!(e > c)`` is ``e <= c``.

    Its robustness is the negated robustness of `predicate` too, so negation normal form can
    absorb ``¬`` into the atoms: ``!(e == c)`` is ``e != c`` (``|e − c| = −(−|e − c|)``), a
    Boolean atom ``b`` becomes ``!b`` (``Proposition(b, positive=False)``, robustness
    ``0.5 − b``), ``true`` becomes ``false``.

    Parameters
    ----------
    predicate : Predicate
    strict : bool
        Give the opposite *strict* comparison instead (``e > c`` becomes ``e < c``): the
        negation on signals whose expression never equals the bound. Only for ``<`` and ``>``
        (a Boolean atom, whose signal is never 0.5, is negated exactly either way).

    Returns
    -------
    Predicate

    Raises
    ------
    FormulaError
        With ``strict=True``, for a comparison ``<=``, ``>=``, ``==`` or ``!=``, or for a
        constant.

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> print(negate_predicate(parse("x - y > 1")))
    x - y <= 1
    >>> print(negate_predicate(parse("x < 0.5"), strict=True))
    x > 0.5
    """
    if not isinstance(predicate, Predicate):
        raise FormulaError(f"negate_predicate: expected a Predicate, got {predicate!r}")
    if isinstance(predicate, Proposition):
        return Proposition(predicate.name, not predicate.positive)
    if isinstance(predicate, Constant):
        if strict:
            raise FormulaError(f"negate_predicate: strict=True needs '<' or '>', got {predicate}")
        return Constant(not predicate.value)
    if strict and predicate.op not in _OPPOSITE:
        raise FormulaError(
            f"negate_predicate: strict=True needs '<' or '>', got {predicate.op!r}"
        )
    op = _OPPOSITE[predicate.op] if strict else _COMPLEMENT[predicate.op]
    return Predicate(predicate.terms, op, predicate.bound)


def simplify_constants(formula: Formula) -> Formula:
    """`formula` with ``true`` and ``false`` folded away, equal in both semantics.

    ``true & φ = φ``, ``true | φ = true``, ``F[a,b] true = true``, ``G[a,b] false = false``,
    ``true U[a,b] ψ = F[a,b] ψ``, ``φ U[a,b] false = false``, ``φ U[0,b] true = true``,
    ``φ U[a,b] true = G[0,a−1] φ`` for ``a > 0``, ``false U[a,b] ψ`` is ψ for ``a = 0`` and
    false otherwise, and ¬ and → likewise. Each rewrite holds in the Boolean semantics and in
    robustness (``+∞`` and ``−∞`` are the neutral elements of min and max), so a constant is
    left only where the whole formula is one; the horizon may shrink.

    Parameters
    ----------
    formula : Formula

    Returns
    -------
    Formula

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> print(simplify_constants(parse("true U[0,4] goal & (false | G[0,2] true)")))
    F[0,4] goal
    >>> print(simplify_constants(parse("x > 1 U[2,3] true")))
    G[0,1] (x > 1)
    """
    match formula:
        case Predicate():
            return formula
        case Not(operand):
            inner = simplify_constants(operand)
            return Constant(not inner.value) if isinstance(inner, Constant) else Not(inner)
        case And(left, right) | Or(left, right) | Implies(left, right):
            lhs, rhs = simplify_constants(left), simplify_constants(right)
            if isinstance(formula, Implies):
                if isinstance(lhs, Constant):
                    return rhs if lhs.value else Constant(True)
                if isinstance(rhs, Constant):
                    return Constant(True) if rhs.value else simplify_constants(Not(lhs))
                return Implies(lhs, rhs)
            unit = isinstance(formula, And)  # true for &, false for |
            for constant, other in ((lhs, rhs), (rhs, lhs)):
                if isinstance(constant, Constant):
                    return other if constant.value == unit else constant
            return rebuild(formula, [lhs, rhs])
        case Eventually(a, b, operand) | Always(a, b, operand):
            inner = simplify_constants(operand)
            return inner if isinstance(inner, Constant) else rebuild(formula, [inner])
        case Until(a, b, left, right):
            lhs, rhs = simplify_constants(left), simplify_constants(right)
            if isinstance(rhs, Constant):
                if not rhs.value:
                    return rhs
                if a == 0:
                    return Constant(True)
                if isinstance(lhs, Constant):
                    return lhs
                return Always(0, a - 1, lhs)
            if isinstance(lhs, Constant):
                if lhs.value:
                    return Eventually(a, b, rhs)
                return rhs if a == 0 else Constant(False)
            return Until(a, b, lhs, rhs)
    raise FormulaError(f"simplify_constants: expected a Formula node, got {formula!r}")


def replacements_by_child(formula: Formula) -> Iterator[Formula]:
    """Every formula obtained by replacing one node of `formula` by one of its children.

    The root's children come first, then, depth first and left to right, the rewrites inside
    each child; a node with k children gives k formulas.

    Parameters
    ----------
    formula : Formula

    Yields
    ------
    Formula

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> [str(smaller) for smaller in replacements_by_child(parse("G[0,2] !(x > 1)"))]
    ['!(x > 1)', 'G[0,2] (x > 1)']
    """
    children = formula.children()
    yield from children
    for position, child in enumerate(children):
        for smaller in replacements_by_child(child):
            rebuilt = list(children)
            rebuilt[position] = smaller
            yield rebuild(formula, rebuilt)


def and_or_prunings(formula: Formula) -> Iterator[Formula]:
    """`formula`'s top ``&``/``|`` tree with one of its nodes replaced by one of its operands.

    Only the tree of conjunctions and disjunctions at the root is walked (the fragment's
    layer φ over the sub-formulae); anything below another operator is left as it is.

    Parameters
    ----------
    formula : Formula

    Yields
    ------
    Formula
        Two per ``&``/``|`` node of the tree, the left operand's first; none if the root is
        neither.

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> spec = parse("F[0,1] x > 0 & (G[0,1] y > 0 | F[0,2] z > 0)")
    >>> for smaller in and_or_prunings(spec):
    ...     print(smaller)
    F[0,1] (x > 0)
    G[0,1] (y > 0) | F[0,2] (z > 0)
    F[0,1] (x > 0) & G[0,1] (y > 0)
    F[0,1] (x > 0) & F[0,2] (z > 0)
    """
    if not isinstance(formula, And | Or):
        return
    yield formula.left
    yield formula.right
    for smaller in and_or_prunings(formula.left):
        yield rebuild(formula, [smaller, formula.right])
    for smaller in and_or_prunings(formula.right):
        yield rebuild(formula, [formula.left, smaller])
