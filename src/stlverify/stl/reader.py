r"""What the STL reader and the Storm-property reader share: tokens, affine expressions, a cursor.

:mod:`stlverify.stl.parse` reads STL formulas and :mod:`stlverify.stl.storm_property` reads
Storm's and PRISM's properties; both tokenise by a regular expression of named groups, walk the
tokens with :class:`Reader`, and read the affine expressions of their predicates by the same
grammar (:meth:`Reader.affine`)::

    affine := term { ("+" | "-") term }
    term   := ("+" | "-") term | factor { ("*" | "/") factor }
    factor := number | name | "(" affine ")"

in which at most one side of a product is a variable and a divisor is a non-zero constant.

Examples
--------
>>> pattern = re.compile(rf"(?P<space>\s+)|(?P<number>{NUMBER})|(?P<name>{NAME})|"
...                      r"(?P<symbol>[-+*/()])")
>>> reader = Reader("2*(x - 1) + y/4", tokenize("2*(x - 1) + y/4", pattern))
>>> expression = reader.affine()
>>> expression.coefficients, expression.constant
((('x', 2.0), ('y', 0.25)), -2.0)
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass

from stlverify.errors import FormulaError, ParseError
from stlverify.inputs import MAX_NUMBER_LENGTH
from stlverify.stl.ast import Constant, Formula, Not, Predicate, Proposition

__all__ = ["Token", "Affine", "Reader", "tokenize", "MAX_NESTING", "MAX_TIME_BOUND", "NUMBER",
           "NAME", "LABEL"]

# Deep enough for any hand-written formula, shallow enough that Python's own recursion limit is
# never reached by the readers or by the recursive functions on the tree (printing, horizon,
# semantics): past it the text is refused with a ParseError instead of a RecursionError. A
# chain a & b & c counts one level per operator, since it nests to the left.
MAX_NESTING = 200
#: Time bounds beyond this many steps are refused: no product over such a horizon fits memory.
MAX_TIME_BOUND = 10**9
#: A decimal or scientific number, as both readers spell it.
NUMBER = r"(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"
#: A name: a variable, a label or a keyword.
NAME = r"[A-Za-z_][A-Za-z0-9_]*"
#: A quoted label, ``"goal"``.
LABEL = r'"[^"\n]*"'
#: Functions of PRISM's expressions, refused in an affine expression.
_FUNCTIONS = frozenset({"min", "max", "floor", "ceil", "pow", "mod", "log", "abs", "round"})


@dataclass(frozen=True, slots=True)
class Token:
    """One token: its kind (a group name of the pattern, or ``"end"``), text and position."""

    kind: str
    text: str
    position: int

    def describe(self) -> str:
        """The token as an error message names it."""
        return "end of input" if self.kind == "end" else repr(self.text)


def tokenize(text: str, pattern: re.Pattern[str]) -> list[Token]:
    """The tokens of `text` by `pattern`'s named groups, ``space`` dropped, an ``end`` last.

    Raises
    ------
    ParseError
        At a character no group matches, or a number longer than
        :data:`~stlverify.inputs.MAX_NUMBER_LENGTH` characters.
    """
    tokens: list[Token] = []
    position = 0
    while position < len(text):
        match = pattern.match(text, position)
        if match is None:
            raise ParseError(f"unexpected character {text[position]!r}", text, position)
        kind = match.lastgroup
        assert kind is not None
        if kind == "number" and match.end() - position > MAX_NUMBER_LENGTH:
            raise ParseError(
                f"a number of {match.end() - position} characters; expected at most "
                f"{MAX_NUMBER_LENGTH}", text, position,
            )
        if kind != "space":
            tokens.append(Token(kind, match.group(), position))
        position = match.end()
    tokens.append(Token("end", "", len(text)))
    return tokens


@dataclass(frozen=True, slots=True)
class Affine:
    """An affine expression: coefficients of variables plus a constant."""

    coefficients: tuple[tuple[str, float], ...]
    constant: float

    def scaled(self, factor: float) -> Affine:
        """The expression times `factor`."""
        return Affine(tuple((n, c * factor) for n, c in self.coefficients), self.constant * factor)

    def plus(self, other: Affine, sign: float = 1.0) -> Affine:
        """The expression plus `sign` times `other`, like terms merged."""
        merged = dict(self.coefficients)
        for name, coefficient in other.coefficients:
            merged[name] = merged.get(name, 0.0) + sign * coefficient
        return Affine(tuple(merged.items()), self.constant + sign * other.constant)


class Reader:
    """A cursor over the tokens of `text`, and the affine expressions both readers accept.

    Parameters
    ----------
    text : str
        The text, for error messages.
    tokens : list of Token
        Its tokens, from :func:`tokenize`.
    keywords : collection of str, optional
        Names that are not variables (an error where an expression expects one).
    constants : mapping of str to float, optional
        Names that stand for numbers in expressions.
    what : str, default "formula"
        What the text is, in the nesting error ("formula nested more than 200 levels deep").
    """

    def __init__(self, text: str, tokens: list[Token], keywords: Collection[str] = (),
                 constants: Mapping[str, float] | None = None, what: str = "formula") -> None:
        self.text = text
        self.tokens = tokens
        self.keywords = frozenset(keywords)
        self.constants = dict(constants or {})
        self.what = what
        self.index = 0
        self.depth = 0

    # -- the cursor ------------------------------------------------------------------------
    @property
    def current(self) -> Token:
        """The token at the cursor."""
        return self.tokens[self.index]

    def peek(self, offset: int = 1) -> Token:
        """The token `offset` places after the cursor (the end token past the end)."""
        return self.tokens[min(self.index + offset, len(self.tokens) - 1)]

    def at(self, *texts: str) -> bool:
        """Whether the current token is a symbol or name among `texts`."""
        token = self.current
        return token.kind in ("symbol", "name") and token.text in texts

    def advance(self) -> Token:
        """The current token, the cursor moved past it (never past the end)."""
        token = self.current
        if token.kind != "end":
            self.index += 1
        return token

    def error(self, message: str, token: Token | None = None) -> ParseError:
        """A ParseError with `message` at `token` (default: the current one)."""
        token = token or self.current
        return ParseError(message, self.text, token.position)

    def fail(self, expected: str, token: Token | None = None) -> ParseError:
        """The ParseError "expected `expected`, got ..." at `token` (default: the current)."""
        token = token or self.current
        return self.error(f"expected {expected}, got {token.describe()}", token)

    def expect(self, symbol: str, expected: str | None = None) -> Token:
        """Consume the symbol `symbol`, or fail naming `expected`."""
        if self.current.kind == "symbol" and self.current.text == symbol:
            return self.advance()
        raise self.fail(expected or repr(symbol))

    def nest(self) -> None:
        """One level deeper; past :data:`MAX_NESTING` levels a ParseError."""
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise self.error(f"{self.what} nested more than {MAX_NESTING} levels deep")

    # -- what both grammars read alike -----------------------------------------------------
    def chain(self, operators: Collection[str], operand: Callable[[], Formula],
              node: Callable[[Formula, Formula], Formula]) -> Formula:
        """``operand {operator operand}``, grouped to the left, one nesting level per operator."""
        depth = self.depth
        left = operand()
        while self.at(*operators):
            self.advance()
            self.nest()  # a chain a | b | c nests to the left, one level per operator
            left = node(left, operand())
        self.depth = depth
        return left

    def group(self, comparison: Callable[[], Formula], formula: Callable[[], Formula],
              expected: str) -> Formula:
        """At ``(``: a comparison that starts with an arithmetic group, or ``( formula )``.

        ``(x + 1) > 2`` and ``(x > 1 & y > 2)`` both start with ``(``: the comparison is tried
        first, then the formula, and the error is that of the attempt that got further into
        the text (or the nesting error, which is the cause wherever it occurs).
        """
        start, depth = self.index, self.depth
        try:
            return comparison()
        except ParseError as as_comparison:
            self.index, self.depth = start, depth
            try:
                self.advance()
                inner = formula()
                self.expect(")", expected)
                return inner
            except ParseError as as_formula:
                too_deep = f"{self.what} nested more than"
                for attempt in (as_formula, as_comparison):
                    if attempt.message.startswith(too_deep):
                        raise attempt from None
                if as_formula.position >= as_comparison.position:
                    raise as_formula from None
                raise as_comparison from None

    def constant(self) -> Constant:
        """``true`` or ``false`` at the cursor."""
        return Constant(self.advance().text == "true")

    def label(self, relations: Collection[str]) -> Proposition:
        """A quoted label at the cursor, ``"goal"``: the Boolean atom of that name.

        A label compared by one of `relations` (``"goal" > 0.5``) is refused, naming the
        spellings that mean something.
        """
        token = self.advance()
        name = token.text[1:-1]
        try:
            atom = Proposition(name)
        except FormulaError:
            raise self.error(
                f"expected a label name inside the quotes (letters, digits, '_', not starting "
                f"with a digit), got {token.text}", token,
            ) from None
        following = self.current
        if following.kind == "symbol" and following.text in relations:
            raise self.error(
                f"a quoted label is a Boolean atom and compares with nothing: write {token.text} "
                f"alone (or, on its 0/1 signal, {name} {following.text} ...)", following,
            )
        return atom

    def comparison_rest(self, start: Token, left: Affine, relations: Mapping[str, str]) -> Formula:
        """The rest of ``left relation right`` once `left` (from `start` on) is read.

        The relation symbol is at the cursor. PRISM's ``b = true`` and ``b != false`` are the
        Boolean atom ``b`` (``b = false``: ``!b``); comparisons do not chain.
        """
        bare_name = start.kind == "name" and self.tokens[self.index - 1] is start
        op = relations[self.advance().text]
        if self.at("true", "false"):
            literal = self.advance()
            if op not in ("==", "!=") or not bare_name:
                raise self.error(
                    f"{literal.text!r} compares only with a Boolean atom, by = or != (as in "
                    f"crashed = {literal.text}); a Boolean atom is also a formula on its own",
                    literal,
                )
            atom = Proposition(start.text)
            return atom if (literal.text == "true") == (op == "==") else Not(atom)
        right = self.affine()
        if self.current.kind == "symbol" and self.current.text in relations:
            raise self.error("comparisons do not chain: write 1 < x & x < 3 for 1 < x < 3")
        difference = left.plus(right, sign=-1.0)
        try:
            return Predicate(difference.coefficients, op, -difference.constant)
        except FormulaError as error:
            raise self.error(str(error), start) from None

    # -- affine expressions ----------------------------------------------------------------
    def affine(self) -> Affine:
        """Sums and differences of terms."""
        result = self.term()
        while self.at("+", "-"):
            sign = 1.0 if self.advance().text == "+" else -1.0
            result = result.plus(self.term(), sign)
        return result

    def term(self) -> Affine:
        """A signed term, or products and quotients of factors (at most one a variable)."""
        if self.at("+", "-"):
            sign = 1.0 if self.advance().text == "+" else -1.0
            self.nest()
            result = self.term().scaled(sign)
            self.depth -= 1
            return result
        result = self.factor()
        while self.at("*", "/", "^", "%"):
            operator = self.advance()
            if operator.text in ("^", "%"):
                raise self.error(f"expected an affine expression, got {operator.text!r} (sums of "
                                 "numbers times variables only)", operator)
            factor_token = self.current
            right = self.factor()
            if operator.text == "*":
                if result.coefficients and right.coefficients:
                    raise self.error(
                        "expected an affine expression, got a product of two variables", operator
                    )
                result = (right.scaled(result.constant) if not result.coefficients
                          else result.scaled(right.constant))
            else:
                if right.coefficients:
                    raise self.error("expected a constant divisor, got a variable", factor_token)
                if right.constant == 0:
                    raise self.error("division by zero", factor_token)
                result = result.scaled(1.0 / right.constant)
        return result

    def factor(self) -> Affine:
        """A number, a variable (or a constant's value) or a parenthesised expression."""
        token = self.current
        if token.kind == "number":
            self.advance()
            value = float(token.text)
            if not math.isfinite(value):
                raise self.error(f"number {token.text} is out of range", token)
            return Affine((), value)
        if token.kind == "label":
            raise self.error(
                f"a quoted label is a Boolean atom, not a number: write {token.text} alone "
                f"(or {token.text[1:-1]} for its 0/1 signal in arithmetic)", token,
            )
        if token.kind == "name":
            if token.text in _FUNCTIONS and self.peek().text == "(":
                raise self.error(f"{token.text}(...): functions are not supported; predicates "
                                 "here are affine", token)
            if token.text in self.keywords:
                raise self.fail("a variable, a number or '('")
            self.advance()
            if token.text in self.constants:
                return Affine((), self.constants[token.text])
            return Affine(((token.text, 1.0),), 0.0)
        if self.at("("):
            self.advance()
            self.nest()
            inner = self.affine()
            self.depth -= 1
            self.expect(")", "')' or an arithmetic operator")
            return inner
        raise self.fail("a variable, a number or '('")
