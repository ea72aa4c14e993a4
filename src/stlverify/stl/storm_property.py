"""Storm's and PRISM's step-bounded probability properties, translated to STL.

:func:`parse_property` reads one property such as ``Pmax=? [F<=25 "elected"]`` or
``Pmin=? [!"crash" U<=10 "goal"]`` and returns the equivalent STL formula with the direction of
the optimum. The correspondence, on a discrete-time model (docs/stl.md, "Storm's properties"):

==============================  ==========================  =====================================
Storm / PRISM                   STL                         holds on ``s_0 s_1 …`` when
==============================  ==========================  =====================================
``F<=k φ``                      ``F[0,k] φ``                φ at some step ``i <= k``
``F<k φ``                       ``F[0,k-1] φ``              φ at some step ``i < k``
``F[a,b] φ``                    ``F[a,b] φ``                φ at some ``i ∈ [a, b]``
``G<=k φ`` (PRISM; not Storm)   ``G[0,k] φ``                φ at every ``i <= k``
``G[a,b] φ``                    ``G[a,b] φ``                φ at every ``i ∈ [a, b]``
``X φ``                         ``F[1,1] φ``                φ at step 1
``φ U<=k ψ``                    ``φ U[0,k] ψ``              ψ at some ``i <= k``, φ at every ``j < i``
``φ U[a,b] ψ``                  ``φ U[a,b] ψ``              ψ at some ``i ∈ [a,b]``, φ at every ``j < i``
``"label"``, Boolean ``b``      ``label``, ``b``            the 0/1 signal is 1
``x=3``, ``x!=3``, ``x>=2``     ``x == 3``, …               the comparison, exactly
``true``, ``false``, ``!``,     the same
``&``, ``|``, ``=>``
==============================  ==========================  =====================================

Steps are counted as Storm counts them: ``F<=k`` looks at the ``k + 1`` states
``s_0 … s_k``, which is STL's ``F[0,k]`` judged at time 0; the until's ψ-step ``i`` is the STL
until's ``t'``, and φ is required on ``[0, i)``, strictly before it, in both. Operators read as
Storm reads them: ``F``, ``G`` and ``X`` take everything to their right up to a ``U`` or the
closing bracket as their operand (``F<=2 "a" | "b"`` is ``F[0,2] (a | b)``), ``U`` binds more
loosely than ``&`` and ``|`` and does not chain.

Refused, with one line naming the reason: unbounded operators (``F "goal"``, ``U``, ``G`` with
no bound or only a lower one), rewards (``R``), steady state (``S``, ``LRA``), expected time
(``T``), nested ``P`` operators, thresholds (``P>=0.5 [...]``), ``P=?`` without ``max`` or
``min``, reward bounds (``F{"steps"}<=2``), non-integer step bounds and non-affine arithmetic.

Examples
--------
>>> formula, direction = parse_property('Pmax=? [F<=25 "elected"]')
>>> print(formula, direction)
F[0,25] elected max
>>> formula, direction = parse_property('Pmin=? [!"crash" U<=10 (x=3 & !crashed)]')
>>> print(formula, direction)
!crash U[0,10] (x == 3 & !crashed) min
>>> parse_property('Pmax=? [F "goal"]')
Traceback (most recent call last):
...
stlverify.errors.ParseError: 1:9: unbounded 'F': STL here has bounded operators only; give a step bound, e.g. F<=10 or F[2,10]
  Pmax=? [F "goal"]
          ^
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from fractions import Fraction

from stlverify.errors import ParseError
from stlverify.stl.ast import (
    Always,
    And,
    Constant,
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
    MAX_TIME_BOUND,
    NAME,
    NUMBER,
    Reader,
    Token,
    tokenize,
)

__all__ = ["parse_property", "DIRECTIONS"]

#: The directions :func:`parse_property` returns: ``Pmax=?`` and ``Pmin=?``.
DIRECTIONS = ("max", "min")

_TOKEN = re.compile(
    rf"""
    (?P<space>\s+|//[^\n]*)
  | (?P<number>{NUMBER})
  | (?P<name>{NAME})
  | (?P<label>{LABEL})
  | (?P<query>=\s*\?)
  | (?P<symbol><=>|=>|<=|>=|!=|==|[-+*/()\[\]{{}},:;<>!&|=?^%])
    """,
    re.VERBOSE,
)
_RELATIONS = {"=": "==", "==": "==", "!=": "!=", "<": "<", "<=": "<=", ">": ">", ">=": ">="}
_TEMPORAL = {"F", "G", "X", "U", "W", "R"}
#: Why each other kind of query is refused, by its operator without ``max``/``min``
#: (:func:`_query_kind`: ``Rmax`` and ``LRAmin`` are ``R`` and ``LRA``).
_OTHER_QUERIES = {
    "R": "reward properties (R) compute expected rewards, not the probability of an STL "
         "formula",
    "S": "steady-state properties (S) are long-run averages, unbounded in time",
    "LRA": "long-run average properties (LRA) are unbounded in time",
    "T": "expected-time properties (T) are unbounded in time",
    "E": "expected-value properties are not probabilities of STL formulas",
    "multi": "multi-objective queries are not supported: give one Pmax=? or Pmin=? property",
    "filter": "filter(...) is not supported: give the Pmax=? or Pmin=? property itself",
}
_OPTIMUM = re.compile(r"(max|min)$")


class _Parser(Reader):
    def __init__(self, text: str, constants: Mapping[str, float]) -> None:
        # "=?" is one symbol, which Storm also reads with spaces: "Pmax = ?"
        tokens = [Token("symbol", "=?", t.position) if t.kind == "query" else t
                  for t in tokenize(text, _TOKEN)]
        super().__init__(text, tokens, keywords=_TEMPORAL | {"true", "false"},
                         constants=constants, what="property")

    # -- the query -------------------------------------------------------------------------
    def query(self) -> tuple[Formula, str]:
        if self.current.kind == "label" and self.peek().text == ":":
            self.advance()  # a property's name, "name": P...
            self.advance()
        token = self.current
        if token.kind != "name":
            raise self.fail("a query such as Pmax=? [F<=10 \"goal\"]")
        kind = _query_kind(token.text)
        if kind in _OTHER_QUERIES:
            raise self.error(f"{token.text}: {_OTHER_QUERIES[kind]}; stlverify takes "
                             "Pmax=? or Pmin=? of a step-bounded path formula")
        if token.text not in ("P", "Pmax", "Pmin"):
            raise self.fail("Pmax=? or Pmin=?")
        self.advance()
        direction = {"Pmax": "max", "Pmin": "min"}.get(token.text)
        if not self.at("=?"):
            if self.at("<", "<=", ">", ">="):
                raise self.error(
                    f"{token.text}{self.current.text}...: a threshold query, whose answer is "
                    "true or false; ask for the value with Pmax=? or Pmin=? and compare it",
                )
            if self.at("{"):
                raise self.error("conditions and reward names in braces are not supported")
            raise self.fail("'=?' after " + repr(token.text))
        self.advance()
        if direction is None:
            raise self.error(
                "P=?: on an MDP the probability depends on the policy; write Pmax=? or Pmin=? "
                "(on a DTMC the two are equal)", token,
            )
        self.expect("[", "'[' before the path formula")
        formula = self.path()
        self.expect("]", "']' after the path formula (or an operator)")
        if self.current.kind != "end":
            if self.at(";"):
                raise self.error("more than one property: give one at a time")
            raise self.fail("end of the property")
        return formula, direction

    # -- path formulas ---------------------------------------------------------------------
    def path(self) -> Formula:
        """Storm's until level: ``φ U ψ`` over or-formulas, not chained."""
        self.nest()
        left = self.iff()
        if self.at("U", "W", "R"):
            operator = self.advance()
            if operator.text in ("W", "R"):
                raise self.error(
                    f"{operator.text!r} (weak until, release) is not Storm's; write it with U "
                    "and G: a W<=k b is (a U<=k b) | G<=k a", operator,
                )
            a, b = self.bound(operator)
            right = self.iff()
            if self.at("U"):
                raise self.error("U does not chain (Storm refuses a U b U c): add parentheses")
            left = _until(a, b, left, right)
        self.depth -= 1
        return left

    def iff(self) -> Formula:
        left = self.implies()
        if self.at("<=>"):
            self.advance()
            right = self.implies()
            left = And(Implies(left, right), Implies(right, left))
            if self.at("<=>"):
                raise self.error("<=> does not chain here: add parentheses")
        return left

    def implies(self) -> Formula:
        first = self.index
        left = self.or_formula()
        if self.at("=>"):
            arrow = self.advance()
            if self.tokens[first].text == "!" and self.tokens[first + 1].text != "(":
                raise self.error(
                    "ambiguous: PRISM reads !a => b as (!a) => b and Storm as !(a => b); add "
                    "parentheses", arrow,
                )
            right = self.or_formula()
            if self.at("=>"):
                raise self.error(
                    "=> does not chain unambiguously (Storm reads a => b => c as (a => b) => c): "
                    "add parentheses, "
                    "(a => b) => c or a => (b => c)"
                )
            left = Implies(left, right)
        return left

    def or_formula(self) -> Formula:
        return self.chain(("|",), self.and_formula, Or)

    def and_formula(self) -> Formula:
        return self.chain(("&",), self.unary, And)

    def unary(self) -> Formula:
        self.nest()
        token = self.current
        if self.at("!"):
            self.advance()
            result: Formula = Not(self.unary())
        elif token.kind == "name" and token.text in ("F", "G", "X"):
            self.advance()
            if token.text == "X":
                result = Eventually(1, 1, self.iff())
            else:
                a, b = self.bound(token)
                # Storm: the operand reaches as far right as it can, up to a U or the bracket
                operand = self.iff()
                result = (Eventually if token.text == "F" else Always)(a, b, operand)
        elif self.nested_query():
            raise self.error(
                f"nested {token.text} operator: the path formula of a property must be an STL "
                "formula over the states, and a probability (or an expectation) inside it is "
                "not one"
            )
        else:
            result = self.atom()
        self.depth -= 1
        return result

    def nested_query(self) -> bool:
        """Whether a query starts here: ``P>0.5 [``, ``Pmax=? [``, ``R{"r"}...``, ``S=? [``.

        A name alone is a Boolean variable (a variable may be called ``T``); it is a query
        operator only when what follows is a query's ``=?``, braces or threshold.
        """
        token = self.current
        if token.kind != "name" or not (token.text in ("P", "Pmax", "Pmin")
                                        or _query_kind(token.text) in _OTHER_QUERIES):
            return False
        following = self.peek()
        if following.text in ("=?", "{") or (following.text == "(" and token.text in
                                             ("multi", "filter")):
            return True
        return (following.text in ("<", "<=", ">", ">=") and self.peek(2).kind == "number"
                and self.peek(3).text == "[")

    def bound(self, operator: Token) -> tuple[int, int]:
        """The step bound after F, G or U: ``<=k``, ``<k`` or ``[a,b]``."""
        name = operator.text
        token = self.current
        if self.at("{"):
            raise self.error(f"reward-bounded {name}{{...}}: only step bounds are supported "
                             f"(e.g. {name}<=10)")
        if self.at("<=", "<"):
            self.advance()
            k = self.steps()
            if token.text == "<":
                if k == 0:
                    raise self.error(f"{name}<0 has no step in it", token)
                k -= 1
            return 0, k
        if self.at("["):
            self.advance()
            a = self.steps()
            self.expect(",", "',' between the step bounds")
            b = self.steps()
            self.expect("]", "']' after the step bounds")
            if b < a:
                raise self.error(f"{name}[{a},{b}]: the lower step bound is above the upper one",
                                 token)
            return a, b
        if self.at(">=", ">"):
            raise self.error(
                f"{name}{token.text}...: a lower bound alone leaves {name!r} unbounded; give an "
                f"interval, e.g. {name}[2,10]"
            )
        raise self.error(
            f"unbounded {name!r}: STL here has bounded operators only; give a step bound, e.g. "
            f"{name}<=10 or {name}[2,10]", operator,
        )

    def steps(self) -> int:
        token = self.advance()
        if token.kind == "name" and token.text in self.constants:
            value = Fraction(str(self.constants[token.text]))
        elif token.kind == "number":
            value = Fraction(token.text)
        elif token.kind == "name":
            raise self.error(
                f"step bound {token.text!r}: expected a whole number of steps (constants of the "
                "model are not known here; give the number, or its value with --constants)",
                token,
            )
        else:
            raise self.fail("a whole number of steps", token)
        if value.denominator != 1 or value < 0:
            raise self.error(f"step bound {token.text}: expected a whole number of steps "
                             "(on a discrete-time model bounds count steps)", token)
        if value > MAX_TIME_BOUND:
            raise self.error(f"step bound {token.text} is beyond {MAX_TIME_BOUND} steps", token)
        return int(value)

    # -- state formulas --------------------------------------------------------------------
    def atom(self) -> Formula:
        token = self.current
        if token.kind == "label":
            return self.label(_RELATIONS)
        if token.kind == "name" and token.text in ("true", "false"):
            return self.constant()
        if self.at("("):
            return self.group(self.comparison, self.path, "')' or an operator")
        return self.comparison()

    def comparison(self) -> Formula:
        start = self.current
        first = self.index
        left = self.affine()
        token = self.current
        if not (token.kind == "symbol" and token.text in _RELATIONS):
            if self.index == first + 1 and start.kind == "name":
                if start.text in _TEMPORAL:
                    raise self.fail("a state formula", start)
                return Proposition(start.text)  # a Boolean variable
            raise self.fail("a comparison =, !=, <, <=, >, >= after an expression")
        return self.comparison_rest(start, left, _RELATIONS)


def _query_kind(name: str) -> str:
    """The operator of a query's name without its direction: ``Rmax`` is ``R``."""
    base = _OPTIMUM.sub("", name)
    return base if base in _OTHER_QUERIES else name


def _until(a: int, b: int, left: Formula, right: Formula) -> Formula:
    """``left U[a,b] right``; ``true U`` is ``F``, the form Storm prints ``F`` in."""
    if isinstance(left, Constant) and left.value:
        return Eventually(a, b, right)
    return Until(a, b, left, right)


def parse_property(
    text: str, constants: Mapping[str, float] | None = None
) -> tuple[Formula, str]:
    """Translate a step-bounded Storm/PRISM property to STL (see the module docstring).

    Parameters
    ----------
    text : str
        One property: ``Pmax=? [path]`` or ``Pmin=? [path]``, optionally named
        (``"name": Pmax=? [...]``), with a path formula of ``F``, ``G``, ``X`` and ``U``
        with step bounds (``<=k``, ``<k``, ``[a,b]``) over state formulas: labels
        (``"goal"``), Boolean variables, comparisons of affine expressions (``x=3``,
        ``x+y>=2``), ``true``, ``false``, ``!``, ``&``, ``|``, ``=>``, ``<=>``.
    constants : mapping of str to number, optional
        Values for names that are constants of the model (as ``--constants N=4`` gives them);
        they may stand in step bounds and expressions.

    Returns
    -------
    formula : Formula
        The STL formula whose Pmax (Pmin) on the model is the property's value.
    direction : {"max", "min"}

    Raises
    ------
    ParseError
        With a caret under the offending token: a syntax error, or a property outside the
        step-bounded fragment (unbounded operators, rewards, steady state, nested ``P``,
        thresholds, ``P=?``), in one line naming the reason.

    Examples
    --------
    >>> print(*parse_property('Pmax=? [G<=4 !"crash"]'))
    G[0,4] !crash max
    >>> print(*parse_property('Pmin=? [F[2,5] x>=2 & y<1]'))
    F[2,5] (x >= 2 & y < 1) min
    >>> print(*parse_property('Pmax=? [F<=2 "a" | X "b"]'))
    F[0,2] (a | F[1,1] b) max
    >>> parse_property('R=? [F "goal"]')  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    stlverify.errors.ParseError: 1:1: R: reward properties (R) compute expected rewards, ...
    """
    if not isinstance(text, str):
        raise TypeError(f"parse_property: expected a str, got {type(text).__name__}")
    values: dict[str, float] = {}
    for name, value in (constants or {}).items():
        if isinstance(value, bool):
            continue
        try:
            values[str(name)] = float(value)
        except (TypeError, ValueError):
            continue
    parser = _Parser(text, values)
    if parser.current.kind == "end":
        raise parser.fail("a property such as Pmax=? [F<=10 \"goal\"]")
    return parser.query()
