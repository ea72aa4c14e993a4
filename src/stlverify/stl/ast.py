"""Formulas of discrete-time STL as frozen dataclasses, their horizon, and printing back to text.

A formula is a tree of atoms — :class:`Predicate` (``e < c``, ``e == c``, …), its Boolean
special cases :class:`Proposition` (a label or Boolean variable read as a 0/1 signal) and
:class:`Constant` (``true``, ``false``) — and :class:`Not`, :class:`And`, :class:`Or`,
:class:`Implies`, :class:`Eventually` (``F[a,b]``), :class:`Always` (``G[a,b]``) and
:class:`Until` (``U[a,b]``) nodes. Time bounds are integer numbers of steps (Δt = 1).
``str(formula)`` prints text that :func:`stlverify.stl.parse.parse` reads back to an equal
formula (a negative :class:`Proposition`, which only the negation normal form makes, reads back
as ``Not`` of the positive one: the same formula in both semantics).

Examples
--------
>>> from stlverify.stl.ast import Predicate, Eventually, Always
>>> region = Predicate.of({"x": 1}, ">", 4) & Predicate.of({"y": 1}, ">", 4)
>>> spec = Eventually(0, 6, Always(0, 1, region))
>>> print(spec)
F[0,6] G[0,1] (x > 4 & y > 4)
>>> spec.horizon
7
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass


from stlverify.errors import FormulaError

__all__ = [
    "Formula",
    "Predicate",
    "Proposition",
    "Constant",
    "Not",
    "And",
    "Or",
    "Implies",
    "Eventually",
    "Always",
    "Until",
    "horizon",
    "COMPARISONS",
    "ORDER_COMPARISONS",
    "EQUALITIES",
]

#: The order comparisons: the predicates of the paper's fragment, eq. (1).
ORDER_COMPARISONS = ("<", "<=", ">", ">=")
#: Equality and inequality of an expression with a constant (RTAMT's ``==`` and ``!==``).
EQUALITIES = ("==", "!=")
#: The comparison operators a predicate may use.
COMPARISONS = ORDER_COMPARISONS + EQUALITIES
#: Names a formula's text reserves: they cannot name a signal outside quotes.
KEYWORDS = frozenset({"F", "G", "U", "eventually", "always", "until", "not", "and", "or",
                      "implies", "true", "false"})
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class Formula:
    """Base class of every formula node; composable with ``&``, ``|`` and ``~``."""

    __slots__ = ()

    def __and__(self, other: Formula) -> And:
        return And(self, _check_formula(other, "&"))

    def __or__(self, other: Formula) -> Or:
        return Or(self, _check_formula(other, "|"))

    def __invert__(self) -> Not:
        return Not(self)

    def implies(self, other: Formula) -> Implies:
        """The formula ``self -> other``."""
        return Implies(self, _check_formula(other, "->"))

    @property
    def horizon(self) -> int:
        """Steps after time t the formula reads (docs/semantics.md, "Horizon")."""
        return horizon(self)

    def children(self) -> tuple[Formula, ...]:
        """The direct sub-formulae, left to right."""
        return ()

    def walk(self) -> Iterator[Formula]:
        """Every node of the tree, parents before children."""
        yield self
        for child in self.children():
            yield from child.walk()

    def variables(self) -> frozenset[str]:
        """The names of the signal variables the formula reads."""
        return frozenset(
            name for node in self.walk() if isinstance(node, Predicate) for name, _ in node.terms
        )


def _check_formula(value: object, operator: str) -> Formula:
    if not isinstance(value, Formula):
        raise FormulaError(f"operand of {operator!r}: expected a Formula, got {value!r}")
    return value


def _check_interval(a: object, b: object, operator: str) -> None:
    for bound in (a, b):
        if isinstance(bound, bool) or not isinstance(bound, int):
            raise FormulaError(
                f"{operator}[{a},{b}]: expected integer time bounds (steps), got {bound!r}"
            )
    if not 0 <= a <= b:  # type: ignore[operator]
        raise FormulaError(f"{operator}[{a},{b}]: expected 0 <= a <= b")


def _real(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):  # NumPy's register
        raise FormulaError(f"predicate: {what}: expected a real number, got {value!r}")
    return float(value)


def format_number(value: float) -> str:
    """Shortest text that reads back to exactly `value` (``2.0`` prints as ``2``).

    Examples
    --------
    >>> format_number(2.0), format_number(0.1), format_number(-1e-300)
    ('2', '0.1', '-1e-300')
    """
    text = repr(float(value))
    return text[:-2] if text.endswith(".0") else text


@dataclass(frozen=True, slots=True)
class Predicate(Formula):
    """The atomic proposition ``sum_i c_i * x_i  op  bound`` on the signal at one time.

    The expression is affine in named variables. It is stored canonically: terms sorted by
    variable name, like terms merged, zero coefficients dropped, constants moved into `bound`;
    so two predicates that read the same are equal.

    Parameters
    ----------
    terms : tuple of (str, float)
        Variable names and their coefficients.
    op : {"<", "<=", ">", ">=", "==", "!="}
        The comparison. ``==`` and ``!=`` are exact in the Boolean semantics (the expression,
        accumulated in float64, equals the bound or not); their robustness is RTAMT's,
        ``−|e − c|`` and ``|e − c|`` (docs/stl.md, "Semantics").
    bound : float
        The constant on the right-hand side.

    Raises
    ------
    FormulaError
        For an unknown comparison or a non-finite number.
    """

    terms: tuple[tuple[str, float], ...]
    op: str
    bound: float

    def __post_init__(self) -> None:
        if self.op not in COMPARISONS:
            raise FormulaError(f"predicate: expected one of {COMPARISONS}, got {self.op!r}")
        merged: dict[str, float] = {}
        try:
            terms = [(name, coefficient) for name, coefficient in self.terms]
        except (TypeError, ValueError):
            raise FormulaError(
                f"predicate: expected (variable, coefficient) pairs, got {self.terms!r}"
            ) from None
        for name, coefficient in terms:
            if not isinstance(name, str) or not name:
                raise FormulaError(f"predicate: expected a variable name, got {name!r}")
            merged[name] = merged.get(name, 0.0) + _real(coefficient, f"coefficient of {name}")
        for name, coefficient in merged.items():
            if not math.isfinite(coefficient):
                raise FormulaError(f"predicate: coefficient of {name} is {coefficient}")
        bound = _real(self.bound, "bound")
        if not math.isfinite(bound):
            raise FormulaError(f"predicate: bound is {self.bound}")
        canonical = tuple((n, c + 0.0) for n, c in sorted(merged.items()) if c != 0.0)
        if self.op in EQUALITIES and canonical and canonical[0][1] < 0:
            # e == c and -e == -c are one predicate: the first coefficient is made positive
            canonical = tuple((n, -c) for n, c in canonical)
            bound = -bound
        object.__setattr__(self, "terms", canonical)
        object.__setattr__(self, "bound", bound + 0.0)  # -0.0 -> 0.0

    @classmethod
    def of(cls, coefficients: Mapping[str, float], op: str, bound: float) -> Predicate:
        """Build from a mapping variable -> coefficient, e.g. ``Predicate.of({"x": 1}, ">", 4)``."""
        return cls(tuple(coefficients.items()), op, bound)

    def __str__(self) -> str:
        parts: list[str] = []
        for name, coefficient in self.terms:
            magnitude = abs(coefficient)
            text = name if magnitude == 1.0 else f"{format_number(magnitude)}*{name}"
            if not parts:
                parts.append(f"-{text}" if coefficient < 0 else text)
            else:
                parts.append(f"- {text}" if coefficient < 0 else f"+ {text}")
        expression = " ".join(parts) if parts else "0"
        return f"{expression} {self.op} {format_number(self.bound)}"


def _check_name(name: object) -> str:
    if not isinstance(name, str) or not _IDENTIFIER.fullmatch(name):
        raise FormulaError(
            f"proposition: expected a name (letters, digits, '_', not starting with a digit), "
            f"got {name!r}"
        )
    return name


@dataclass(frozen=True, slots=True, init=False, repr=False)
class Proposition(Predicate):
    """A Boolean atom: a label or Boolean variable ``name``, read as a signal that is 0 or 1.

    It holds where the signal is 1 (``positive=False``: where it is 0). As a predicate it is
    ``name > 0.5`` (``name < 0.5``), so its robustness is ``name − 0.5`` (``0.5 − name``),
    ±1/2 — never 0, so the strict ``ρ > 0`` and the Boolean verdict always agree, and ``!b``
    has the robustness ``−ρ(b)`` (docs/stl.md, "Boolean atoms"). Every evaluation checks that
    the signal is 0 or 1 and raises :class:`~stlverify.errors.SignalError` otherwise: a bare
    name on a signal such as an integer variable is refused, not guessed at.

    Parameters
    ----------
    name : str
        The signal's name: a PRISM label (``goal`` for ``label "goal"``) or Boolean variable.
    positive : bool, default True
        False for the negated atom ``!name``, the form negation normal form puts it in.

    Examples
    --------
    >>> elected = Proposition("elected")
    >>> print(elected, ~elected, Proposition("elected", positive=False))
    elected !elected !elected
    >>> elected.terms, elected.op, elected.bound
    ((('elected', 1.0),), '>', 0.5)
    """

    def __init__(self, name: str, positive: bool = True) -> None:
        if not isinstance(positive, bool):
            raise FormulaError(f"proposition: positive: expected a bool, got {positive!r}")
        object.__setattr__(self, "terms", ((_check_name(name), 1.0),))
        object.__setattr__(self, "op", ">" if positive else "<")
        object.__setattr__(self, "bound", 0.5)

    @property
    def name(self) -> str:
        """The signal's name."""
        return self.terms[0][0]

    @property
    def positive(self) -> bool:
        """True for ``name``, False for ``!name``."""
        return self.op == ">"

    def __repr__(self) -> str:
        sign = "" if self.positive else ", positive=False"
        return f"Proposition({self.name!r}{sign})"

    def __str__(self) -> str:
        text = self.name if self.name not in KEYWORDS else f'"{self.name}"'
        return text if self.positive else f"!{text}"


@dataclass(frozen=True, slots=True, init=False, repr=False)
class Constant(Predicate):
    """``true`` or ``false``: the atom that holds at every time, or at none.

    Its robustness is ``+∞`` (``true``) or ``−∞`` (``false``), the neutral elements of min and
    max, so that ``true & φ``, ``false | φ`` and ``true U[a,b] φ`` have the robustness of
    ``φ`` and ``F[a,b] φ``. As a predicate it reads no variable: ``0 >= 0`` or ``0 < 0``.

    Parameters
    ----------
    value : bool

    Examples
    --------
    >>> print(Constant(True), Constant(False) | Predicate.of({"x": 1}, ">", 1))
    true false | x > 1
    """

    def __init__(self, value: bool) -> None:
        if not isinstance(value, bool):
            raise FormulaError(f"constant: expected True or False, got {value!r}")
        object.__setattr__(self, "terms", ())
        object.__setattr__(self, "op", ">=" if value else "<")
        object.__setattr__(self, "bound", 0.0)

    @property
    def value(self) -> bool:
        """True for ``true``."""
        return self.op == ">="

    def __repr__(self) -> str:
        return f"Constant({self.value})"

    def __str__(self) -> str:
        return "true" if self.value else "false"


@dataclass(frozen=True, slots=True)
class Not(Formula):
    """Negation ``!operand``."""

    operand: Formula

    def __post_init__(self) -> None:
        _check_formula(self.operand, '!')

    def children(self) -> tuple[Formula, ...]:
        return (self.operand,)

    def __str__(self) -> str:
        return f"!{_unary_operand(self.operand)}"


@dataclass(frozen=True, slots=True)
class And(Formula):
    """Conjunction ``left & right``."""

    left: Formula
    right: Formula

    def __post_init__(self) -> None:
        _check_formula(self.left, '&')
        _check_formula(self.right, '&')

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def __str__(self) -> str:
        return _binary(self, "&")


@dataclass(frozen=True, slots=True)
class Or(Formula):
    """Disjunction ``left | right``."""

    left: Formula
    right: Formula

    def __post_init__(self) -> None:
        _check_formula(self.left, '|')
        _check_formula(self.right, '|')

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def __str__(self) -> str:
        return _binary(self, "|")


@dataclass(frozen=True, slots=True)
class Implies(Formula):
    """Implication ``left -> right`` (same as ``!left | right``)."""

    left: Formula
    right: Formula

    def __post_init__(self) -> None:
        _check_formula(self.left, '->')
        _check_formula(self.right, '->')

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def __str__(self) -> str:
        return _binary(self, "->")


@dataclass(frozen=True, slots=True)
class Eventually(Formula):
    """``F[a,b] operand``: operand holds at some step of ``[t+a, t+b]``."""

    a: int
    b: int
    operand: Formula

    def __post_init__(self) -> None:
        _check_interval(self.a, self.b, "F")
        _check_formula(self.operand, "F")

    def children(self) -> tuple[Formula, ...]:
        return (self.operand,)

    def __str__(self) -> str:
        return f"F[{self.a},{self.b}] {_unary_operand(self.operand)}"


@dataclass(frozen=True, slots=True)
class Always(Formula):
    """``G[a,b] operand``: operand holds at every step of ``[t+a, t+b]``."""

    a: int
    b: int
    operand: Formula

    def __post_init__(self) -> None:
        _check_interval(self.a, self.b, "G")
        _check_formula(self.operand, "G")

    def children(self) -> tuple[Formula, ...]:
        return (self.operand,)

    def __str__(self) -> str:
        return f"G[{self.a},{self.b}] {_unary_operand(self.operand)}"


@dataclass(frozen=True, slots=True)
class Until(Formula):
    """``left U[a,b] right``: right holds at some t' in ``[t+a, t+b]``, left on ``[t, t')``.

    This is RTAMT's discrete-time bounded until: `left` is required strictly before `t'`.
    """

    a: int
    b: int
    left: Formula
    right: Formula

    def __post_init__(self) -> None:
        _check_interval(self.a, self.b, "U")
        _check_formula(self.left, "U")
        _check_formula(self.right, "U")

    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def __str__(self) -> str:
        return f"{_unary_operand(self.left)} U[{self.a},{self.b}] {_unary_operand(self.right)}"


# Binding strength, loosest first; the parser in parse.py uses the same order.
_PRECEDENCE = {Implies: 1, Or: 2, And: 3, Until: 4}
_UNARY_OR_ATOM = 5


def _precedence(formula: Formula) -> int:
    return _PRECEDENCE.get(type(formula), _UNARY_OR_ATOM)


def _unary_operand(operand: Formula) -> str:
    # Predicates are parenthesised under unary operators for readability only.
    if isinstance(operand, Not | Eventually | Always | Proposition | Constant):
        return str(operand)
    return f"({operand})"


def _binary(node: And | Or | Implies, symbol: str) -> str:
    own = _precedence(node)
    left_assoc = not isinstance(node, Implies)  # & and | group left, -> groups right
    left, right = _precedence(node.left), _precedence(node.right)
    left_text = str(node.left)
    right_text = str(node.right)
    if left < own or (left == own and not left_assoc):
        left_text = f"({left_text})"
    if right < own or (right == own and left_assoc):
        right_text = f"({right_text})"
    return f"{left_text} {symbol} {right_text}"


def horizon(formula: Formula) -> int:
    """Steps after t that `formula` reads: ``hrz(F[a,b] φ) = b + hrz(φ)``, 0 for predicates.

    Boolean connectives take the maximum of their operands; ``U[a,b]`` counts as ``b`` plus
    the larger operand horizon (docs/semantics.md, "Horizon", after Dokhanchi et al. 2014).

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> horizon(parse("G[0,12] (F[0,4] x > 1 & F[0,4] y > 1)"))
    16
    """
    match formula:
        case Predicate():
            return 0
        case Not(operand):
            return horizon(operand)
        case And(left, right) | Or(left, right) | Implies(left, right):
            return max(horizon(left), horizon(right))
        case Eventually(_, b, operand) | Always(_, b, operand):
            return b + horizon(operand)
        case Until(_, b, left, right):
            return b + max(horizon(left), horizon(right))
    raise FormulaError(f"expected a Formula, got {formula!r}")

