"""Read STL formulas from text: the paper's notation, RTAMT-style keywords and Unicode symbols.

Grammar, loosest binding first (every binary operator but ``->`` and ``U`` groups to the left)::

    formula   := or_expr [ ("->" | "=>" | "implies" | "→" | "⇒") formula ]
    or_expr   := and_expr { ("|" | "||" | "or" | "∨") and_expr }
    and_expr  := until { ("&" | "&&" | "and" | "∧") until }
    until     := unary [ ("U" | "until") interval until ]
    unary     := ("!" | "~" | "not" | "¬") unary
               | ("F" | "eventually") interval unary
               | ("G" | "always") interval unary
               | "(" formula ")" | atom
    interval  := "[" number ("," | ":") number "]"
    atom      := "true" | "false" | name | '"' name '"' | predicate
    predicate := affine comparison affine
    comparison:= "<" | "<=" | ">" | ">=" | "≤" | "≥"
               | "=" | "==" | "!=" | "!==" | "≠"
    affine    := sums and differences of number, variable, number*variable, variable/number, (affine)

A bare name (``elected``) or a quoted one (``"elected"``, PRISM's and Storm's spelling of a
label) is a Boolean atom (:class:`~stlverify.stl.ast.Proposition`): it reads a 0/1 signal;
PRISM's ``crashed = true`` and ``crashed = false`` are ``crashed`` and ``!crashed``.
``=`` and ``==`` are equality, ``!=``, ``!==`` and ``≠`` inequality (PRISM's, Python's and
RTAMT's spellings).

No ``eval`` is involved: the text is tokenised and parsed by hand, and every error is a
:class:`~stlverify.errors.ParseError` with line, column, a caret under the offending character,
and what was expected there.
"""

from __future__ import annotations

import math
import re
from fractions import Fraction

from stlverify.errors import ParseError
from stlverify.stl.ast import (
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    Proposition,
    Until,
)
from stlverify.stl.reader import (
    LABEL,
    MAX_NESTING,
    MAX_TIME_BOUND,
    NAME,
    NUMBER,
    Reader,
    Token,
    tokenize,
)

__all__ = ["parse", "MAX_NESTING", "MAX_TIME_BOUND"]

_TOKEN = re.compile(
    rf"""
    (?P<space>\s+)
  | (?P<number>{NUMBER})
  | (?P<name>{NAME})
  | (?P<label>{LABEL})
  | (?P<symbol><=>|<->|!==|->|=>|<=|>=|==|!=|<>|&&|\|\||[-+*/()\[\],:<>!~&|=]|[∧∨¬→⇒≤≥≠])
    """,
    re.VERBOSE,
)

_NOT = {"!", "~", "not", "¬"}
_AND = {"&", "&&", "and", "∧"}
_OR = {"|", "||", "or", "∨"}
_IMPLIES = {"->", "=>", "implies", "→", "⇒"}
_UNTIL = {"U", "until"}
_EVENTUALLY = {"F", "eventually"}
_ALWAYS = {"G", "always"}
_COMPARISON = {"<": "<", "<=": "<=", ">": ">", ">=": ">=", "≤": "<=", "≥": ">=",
               "=": "==", "==": "==", "!=": "!=", "!==": "!=", "≠": "!="}
_CONSTANTS = {"true": True, "false": False}
_KEYWORDS = _NOT | _AND | _OR | _IMPLIES | _UNTIL | _EVENTUALLY | _ALWAYS | set(_CONSTANTS)
_ACCEPTED_COMPARISONS = "<, <=, >, >=, =, !="
# A Storm or PRISM property, "Pmax=? [F<=5 \"goal\"]", possibly named: not a formula here.
_PROPERTY = re.compile(r'\s*("[^"]*"\s*:\s*)?(P|R|S|LRA|T|E)(max|min)?\s*(\{[^}]*\})?'
                       r'\s*(=\s*\?|[<>]=?\s*[\d.eE+-]+\s*\[)')


class _Parser(Reader):
    def __init__(self, text: str, dt: Fraction | None) -> None:
        super().__init__(text, tokenize(text, _TOKEN), keywords=_KEYWORDS)
        self.dt = dt

    # -- formulas ------------------------------------------------------------------------------
    def formula(self) -> Formula:
        self.nest()
        left = self.or_expr()
        if self.at(*_IMPLIES):
            self.advance()
            left = Implies(left, self.formula())
        self.depth -= 1
        return left

    def or_expr(self) -> Formula:
        return self.chain(_OR, self.and_expr, Or)

    def and_expr(self) -> Formula:
        return self.chain(_AND, self.until, And)

    def until(self) -> Formula:
        self.nest()
        left = self.unary()
        if self.at(*_UNTIL):
            keyword = self.advance()
            a, b = self.interval(keyword)
            left = Until(a, b, left, self.until())
        self.depth -= 1
        return left

    def unary(self) -> Formula:
        self.nest()
        if self.at(*_NOT):
            self.advance()
            result: Formula = Not(self.unary())
        elif self.at(*_EVENTUALLY):
            keyword = self.advance()
            a, b = self.interval(keyword)
            result = Eventually(a, b, self.unary())
        elif self.at(*_ALWAYS):
            keyword = self.advance()
            a, b = self.interval(keyword)
            result = Always(a, b, self.unary())
        else:
            result = self.atom()
        self.depth -= 1
        return result

    def atom(self) -> Formula:
        token = self.current
        if token.kind == "label":
            return self.label(_COMPARISON)
        if token.kind == "name" and token.text in _CONSTANTS:
            return self.constant()
        if self.at("("):
            return self.group(self.predicate, self.formula, "')' or a logical operator")
        return self.predicate()

    def interval(self, keyword: Token) -> tuple[int, int]:
        if not (self.current.kind == "symbol" and self.current.text == "["):
            bound = self.storm_bound()
            if bound is not None:
                raise ParseError(
                    f"expected '[' after {keyword.text!r}, got {self.current.text!r}: Storm's "
                    f"and PRISM's {keyword.text}{bound[0]} is written {keyword.text}{bound[1]} "
                    "in STL", self.text, self.current.position,
                )
            raise self.fail(f"'[' after {keyword.text!r} (time bounds are required, as in "
                            f"{keyword.text}[0,5]; unbounded operators are not part of STL here)")
        self.advance()
        a_token = self.current
        a = self.time_bound()
        if not (self.current.kind == "symbol" and self.current.text in (",", ":")):
            raise self.fail("',' or ':' between the time bounds")
        self.advance()
        b_token = self.current
        b = self.time_bound()
        self.expect("]", "']' after the time bounds")
        if b < a:
            raise ParseError(
                f"expected a lower time bound <= the upper one, got [{a_token.text},{b_token.text}]",
                self.text,
                a_token.position,
            )
        return a, b

    def storm_bound(self) -> tuple[str, str] | None:
        """A Storm-style bound ``<=k`` or ``<k`` at the current token, and its interval."""
        token = self.current
        if token.kind != "symbol" or token.text not in ("<=", "<", "≤"):
            return None
        following = self.peek()
        if following.kind != "number" or not following.text.isdigit():
            return None
        k = int(following.text) - (token.text == "<")
        return f"{token.text}{following.text}", f"[0,{k}]" if k >= 0 else "false"

    def time_bound(self) -> int:
        token = self.current
        if token.kind != "number":
            if token.kind == "name" and token.text.lower() in ("inf", "infinity"):
                raise self.fail("a finite time bound (unbounded operators are not supported)")
            raise self.fail("a non-negative time bound")
        self.advance()
        value = Fraction(token.text)
        if value > MAX_TIME_BOUND * (self.dt or 1):
            raise ParseError(
                f"time bound {token.text} is beyond {MAX_TIME_BOUND} steps", self.text,
                token.position,
            )
        if self.dt is not None:
            # paper: tau = ceil(hrz / dt) + 1 -- real times become whole steps by ceiling
            return math.ceil(value / self.dt)
        if value.denominator != 1:
            raise ParseError(
                f"expected an integer time bound (steps), got {token.text}; "
                "pass dt= to convert real times to steps",
                self.text,
                token.position,
            )
        return int(value)

    # -- predicates ----------------------------------------------------------------------------
    def predicate(self) -> Formula:
        start = self.current
        first = self.index
        left = self.affine()
        token = self.current
        if not (token.kind == "symbol" and token.text in _COMPARISON):
            if token.kind == "symbol" and token.text == "<>":
                raise ParseError(
                    "expected a comparison, got '<>'; inequality is written != (or !==)",
                    self.text, token.position,
                )
            if token.kind == "symbol" and token.text in ("<=>", "<->"):
                raise ParseError(
                    f"there is no iff operator {token.text!r} here: write (a -> b) & (b -> a)",
                    self.text, token.position,
                )
            if self.index == first + 1 and start.kind == "name":
                operand = (token.kind in ("label", "number") or token.text in ("(", "!", "~", "¬")
                           or (token.kind == "name" and token.text not in self.keywords))
                if start.text == "X" and operand:  # "X U[0,2] a" and "X & a" read a label X
                    raise ParseError(
                        "X (next) is not an operator here: Storm's and PRISM's X φ is written "
                        "F[1,1] φ in STL", self.text, start.position,
                    )
                # a bare name: a Boolean atom, a label or Boolean variable read as 0/1
                return Proposition(start.text)
            raise self.fail(
                f"a comparison {_ACCEPTED_COMPARISONS} after an expression (only a bare name "
                "is a formula on its own: a Boolean atom)"
            )
        return self.comparison_rest(start, left, _COMPARISON)


def parse(text: str, dt: float | str | None = None) -> Formula:
    """Parse an STL formula.

    Parameters
    ----------
    text : str
        The formula, e.g. ``"G[0,12] (F[0,2] (x>1 & x<2) & F[0,2] (y>2 & y<3))"``.
        Paper notation (``F``, ``G``, ``U``, ``&``, ``|``, ``!``/``~``, ``->``), RTAMT-style
        keywords (``eventually[0:3]``, ``always``, ``until``, ``and``, ``or``, ``not``,
        ``implies``) and Unicode ``∧ ∨ ¬ → ≤ ≥`` may be mixed.
    dt : float or str, optional
        Sampling period. Without it time bounds must be whole numbers of steps; with it each
        bound ``t`` becomes ``ceil(t / dt)`` steps (computed exactly, so ``0.3`` with
        ``dt=0.1`` is 3 steps).

    Returns
    -------
    Formula

    Raises
    ------
    ParseError
        With line, column, a caret under the offending character and what was expected.

    Examples
    --------
    >>> print(parse("eventually[0:6] always[0:1] (x > 4 and y > 4)"))
    F[0,6] G[0,1] (x > 4 & y > 4)
    >>> print(parse("F[0,0.35] x >= 2*y - 1", dt=0.1))
    F[0,4] (x - 2*y >= -1)
    >>> parse("F[0,3] (x > )")
    Traceback (most recent call last):
    ...
    stlverify.errors.ParseError: 1:13: expected a variable, a number or '(', got ')'
      F[0,3] (x > )
                  ^
    """
    if not isinstance(text, str):
        raise TypeError(f"parse: expected a str, got {type(text).__name__}")
    storm = _PROPERTY.match(text)
    if storm is not None:
        raise ParseError(
            "this is a Storm/PRISM property, not an STL formula: pass it as a property "
            "(--property on the command line, stlverify.stl.storm_property.parse_property in "
            "Python), which translates its bounded path formula to STL",
            text, storm.start(2),
        )
    step = None
    if dt is not None:
        try:
            step = Fraction(str(dt))
        except ValueError:
            raise ParseError(f"expected a positive number for dt, got {dt!r}", "", 0) from None
        if step <= 0:
            raise ParseError(f"expected a positive number for dt, got {dt!r}", "", 0)
    parser = _Parser(text, step)
    if parser.current.kind == "end":
        raise parser.fail("a formula")
    formula = parser.formula()
    if parser.current.kind != "end":
        raise parser.fail("a logical operator or end of input")
    return formula
