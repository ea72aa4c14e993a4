"""Formula progression for bounded discrete-time STL: residuals in a hash-consed canonical form.

After reading the state σ at time 0, the *residual* of a formula φ is the formula that the rest
of the trajectory must satisfy (at its own time 0) for the whole trajectory to satisfy φ:

- a predicate becomes true or false;  ¬, ∧, ∨ act on the residuals of their operands;
- ``F[a,b] φ`` becomes ``F[a-1,b-1] φ`` if ``a > 0``, else ``res(φ) ∨ F[0,b-1] φ``;
- ``G[a,b] φ`` becomes ``G[a-1,b-1] φ`` if ``a > 0``, else ``res(φ) ∧ G[0,b-1] φ``;
- ``φ U[a,b] ψ`` (left operand required strictly before the time ψ holds, as in
  :mod:`stlverify.stl.semantics`) becomes ``res(φ) ∧ φ U[a-1,b-1] ψ`` if ``a > 0``, else
  ``res(ψ) ∨ (res(φ) ∧ φ U[0,b-1] ψ)``  (``[0,-1]`` meaning "no later time": just ``res(ψ)``).

A residual of horizon ``h`` progresses to one of horizon at most ``h − 1`` (a constant once
``h = 0``), so a formula of horizon ``T`` is decided after ``T + 1`` states.

Residuals are nodes of a :class:`ResidualStore`: integers into a table of hash-consed nodes kept
in a canonical form, so that residuals that simplify to the same formula are the same integer.
The canonical form is: negation normal form (``¬`` only on predicates and on ``U``); ``∧``/``∨``
flattened, as sets, without ``true``/``false`` children, with complementary children and
absorbed disjuncts (``x ∧ (x ∨ y) = x``) removed; ``F`` distributed over ``∨``, ``G`` over
``∧``, a one-step window ``F[a,a] = G[a,a]`` over both; nested windows merged
(``F[a,b] F[c,d] φ = F[a+c,b+d] φ``); ``F[0,0] φ = φ``; windows on the same operand merged or
dropped when one implies the other (``G[0,2] φ ∧ G[3,4] φ = G[0,4] φ``,
``F[0,2] φ ∧ F[0,4] φ = F[0,2] φ``, ``G[1,3] φ ∨ F[2,5] φ = F[2,5] φ``); ``U`` with a constant
operand rewritten to ``F``/``G``. Every rewrite is an equivalence of discrete-time STL; the
canonical form does not have to be complete (equivalent residuals may still differ), because
:class:`~stlverify.monitors.compiled.CompiledMonitor` minimises afterwards.

Examples
--------
>>> import numpy as np
>>> from stlverify.stl.parse import parse
>>> formula = parse("F[0,2] x > 1")
>>> store = ResidualStore(atoms_of(formula), np.array([[False], [True]]))
>>> root = store.add_formula(formula)
>>> [store.describe(node) for node in store.successors(root)]   # read x <= 1, then x > 1
['F[0,1] (x > 1)', 'true']
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from stlverify.errors import FormulaError
from stlverify.stl.ast import (
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    Not,
    Or,
    Predicate,
    Until,
)

__all__ = ["ResidualStore", "atoms_of", "TRUE", "FALSE"]

#: Node ids of the two constants in every :class:`ResidualStore`.
TRUE = 0
FALSE = 1

# node kinds
_CONST, _LIT, _AND, _OR, _EV, _AL, _UN, _NOT = range(8)


def atoms_of(formula: Formula) -> tuple[Predicate, ...]:
    """The distinct predicates of `formula`, in order of first appearance (parents first).

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> [str(p) for p in atoms_of(parse("G[0,4] (x > 1 -> F[0,2] (y > 2 | x > 1))"))]
    ['x > 1', 'y > 2']
    """
    if not isinstance(formula, Formula):
        raise FormulaError(f"expected a Formula, got {formula!r}")
    seen: dict[Predicate, None] = {}
    for node in formula.walk():
        if isinstance(node, Predicate):
            seen.setdefault(node, None)
    return tuple(seen)


class ResidualStore:
    """Hash-consed residual formulas over a fixed alphabet of label classes, and their progression.

    Parameters
    ----------
    atoms : sequence of Predicate
        The atomic predicates; literal ``i`` is ``atoms[i]``.
    letters : ndarray of bool, shape ``(L, n_atoms)``
        The alphabet: ``letters[l, i]`` is whether ``atoms[i]`` holds in a state of class ``l``.

    Attributes
    ----------
    n_nodes : int
        Number of nodes created so far.
    n_progressed : int
        Number of nodes whose successors have been computed.
    n_junctions : int
        Number of memoised ∧/∨ constructions (the same operands are simplified once).
    """

    def __init__(self, atoms: Sequence[Predicate], letters: np.ndarray) -> None:
        self.atoms = tuple(atoms)
        self.letters = np.asarray(letters, dtype=bool)
        self.n_letters = self.letters.shape[0]
        self._atom_index = {atom: i for i, atom in enumerate(self.atoms)}
        self._kind: list[int] = []
        self._args: list[tuple] = []
        self._index: dict[tuple, int] = {}
        self._negation: dict[int, int] = {}
        self._horizon: list[int] = []
        self._successors: dict[int, list[int]] = {}
        self._junctions: dict[tuple[int, frozenset[int]], int] = {}
        self._node((_CONST, True), 0)
        self._node((_CONST, False), 0)
        self._negation[TRUE], self._negation[FALSE] = FALSE, TRUE

    # -- nodes ---------------------------------------------------------------------------------

    @property
    def n_nodes(self) -> int:
        return len(self._kind)

    @property
    def n_progressed(self) -> int:
        return len(self._successors)

    @property
    def n_junctions(self) -> int:
        """Number of memoised ∧/∨ constructions."""
        return len(self._junctions)

    def _node(self, key: tuple, hrz: int) -> int:
        node = self._index.get(key)
        if node is None:
            node = len(self._kind)
            self._index[key] = node
            self._kind.append(key[0])
            self._args.append(key[1:])
            self._horizon.append(hrz)
        return node

    def horizon(self, node: int) -> int:
        """Steps after the current one the residual reads (0 for constants and literals)."""
        return self._horizon[node]

    def is_constant(self, node: int) -> bool:
        """Whether `node` is ``true`` or ``false``."""
        return node <= FALSE

    def literal(self, atom: int, positive: bool = True) -> int:
        """``atoms[atom]`` or its negation."""
        node = self._node((_LIT, atom, positive), 0)
        other = self._node((_LIT, atom, not positive), 0)
        self._negation[node], self._negation[other] = other, node
        return node

    def conjunction(self, children: Iterable[int]) -> int:
        """Canonical ``∧`` of `children` (``true`` if there are none)."""
        return self._junction(children, _AND)

    def disjunction(self, children: Iterable[int]) -> int:
        """Canonical ``∨`` of `children` (``false`` if there are none)."""
        return self._junction(children, _OR)

    def _junction(self, children: Iterable[int], kind: int) -> int:
        children = frozenset(children)
        key = (kind, children)
        known = self._junctions.get(key)
        if known is None:
            known = self._junctions[key] = self._simplified_junction(children, kind)
        return known

    def _simplified_junction(self, children: frozenset[int], kind: int) -> int:
        unit, zero = (TRUE, FALSE) if kind == _AND else (FALSE, TRUE)
        flat: set[int] = set()
        for child in children:
            if child == zero:
                return zero
            if child == unit:
                continue
            if self._kind[child] == kind:
                flat.update(self._args[child])
            else:
                flat.add(child)
        while True:
            for child in flat:
                if self._negation.get(child, -1) in flat:
                    return zero
            simplified = self._absorb(self._merge_windows(flat, kind), kind)
            if simplified == flat:
                break
            # merged windows may be junctions of the same kind again (never in practice, but
            # flatten to keep the invariant "no child of the same kind")
            flat = set()
            for child in simplified:
                if child == zero:
                    return zero
                if child == unit:
                    continue
                if self._kind[child] == kind:
                    flat.update(self._args[child])
                else:
                    flat.add(child)
        if not flat:
            return unit
        if len(flat) == 1:
            return next(iter(flat))
        members = tuple(sorted(flat))
        return self._node((kind, *members), max(self._horizon[c] for c in members))

    def _absorb(self, flat: set[int], kind: int) -> set[int]:
        # x ∧ (x ∨ y) = x and x ∨ (x ∧ y) = x
        dual = _OR if kind == _AND else _AND
        drop = {
            child
            for child in flat
            if self._kind[child] == dual and any(c in flat for c in self._args[child])
        }
        return flat - drop if drop else flat

    def _merge_windows(self, flat: set[int], kind: int) -> set[int]:
        """Merge or drop F/G windows on the same operand inside one ∧ or ∨."""
        groups: dict[int, list[tuple[int, int, int, int]]] = {}
        for child in flat:
            k = self._kind[child]
            if k == _EV or k == _AL:
                a, b, operand = self._args[child]
                groups.setdefault(operand, []).append((k, a, b, child))
        if not any(len(group) > 1 for group in groups.values()):
            return flat
        result = set(flat)
        for operand, group in groups.items():
            if len(group) < 2:
                continue
            result.difference_update(child for *_, child in group)
            # In ∧ a one-step window counts as G (G windows merge), in ∨ as F (F windows merge).
            merging = _AL if kind == _AND else _EV
            merged = [(a, b) for k, a, b, _ in group if k == merging or a == b]
            others = [(a, b) for k, a, b, _ in group if not (k == merging or a == b)]
            merged = _union_of_intervals(merged)
            # ∧: G[I] φ implies F[J] φ when I and J meet, and F[J'] φ implies F[J] φ for J' ⊆ J;
            # ∨: dually, G[I] φ is dropped next to F[J] φ meeting I or G[I'] φ with I' ⊆ I.
            kept = [
                (a, b)
                for a, b in others
                if not any(c <= b and a <= d for c, d in merged)
                and not any(a <= c and d <= b and (c, d) != (a, b) for c, d in others)
            ]
            kept = sorted(set(kept))
            for a, b in merged:
                result.add(self._window(merging, a, b, operand))
            other_kind = _EV if merging == _AL else _AL
            for a, b in kept:
                result.add(self._window(other_kind, a, b, operand))
        return result

    def _window(self, kind: int, a: int, b: int, operand: int) -> int:
        return self.eventually(a, b, operand) if kind == _EV else self.always(a, b, operand)

    def eventually(self, a: int, b: int, operand: int) -> int:
        """Canonical ``F[a,b] operand``."""
        if operand <= FALSE or b == 0:
            return operand
        if a == b:
            return self._shift(a, operand)
        kind, args = self._kind[operand], self._args[operand]
        if kind == _OR:
            return self.disjunction(self.eventually(a, b, child) for child in args)
        if kind == _EV or (kind == _AL and args[0] == args[1]):
            c, d, inner = args
            return self.eventually(a + c, b + d, inner)
        return self._node((_EV, a, b, operand), b + self._horizon[operand])

    def always(self, a: int, b: int, operand: int) -> int:
        """Canonical ``G[a,b] operand``."""
        if operand <= FALSE or b == 0:
            return operand
        if a == b:
            return self._shift(a, operand)
        kind, args = self._kind[operand], self._args[operand]
        if kind == _AND:
            return self.conjunction(self.always(a, b, child) for child in args)
        if kind == _AL:
            c, d, inner = args
            return self.always(a + c, b + d, inner)
        return self._node((_AL, a, b, operand), b + self._horizon[operand])

    def _shift(self, a: int, operand: int) -> int:
        """``F[a,a] operand`` = ``G[a,a] operand``: operand at exactly `a` steps later."""
        if operand <= FALSE or a == 0:
            return operand
        kind, args = self._kind[operand], self._args[operand]
        if kind == _AND:
            return self.conjunction(self._shift(a, child) for child in args)
        if kind == _OR:
            return self.disjunction(self._shift(a, child) for child in args)
        if kind == _EV:
            c, d, inner = args
            return self.eventually(a + c, a + d, inner)
        if kind == _AL:
            c, d, inner = args
            return self.always(a + c, a + d, inner)
        return self._node((_AL, a, a, operand), a + self._horizon[operand])

    def until(self, a: int, b: int, left: int, right: int) -> int:
        """Canonical ``left U[a,b] right`` (left on every step before the one right holds on)."""
        if right == FALSE:
            return FALSE
        if right == TRUE:
            return TRUE if a == 0 else self.always(0, a - 1, left)
        if left == TRUE:
            return self.eventually(a, b, right)
        if left == FALSE or b == 0:
            return right if a == 0 else FALSE
        hrz = b + max(self._horizon[left], self._horizon[right])
        return self._node((_UN, a, b, left, right), hrz)

    def negation(self, node: int) -> int:
        """Canonical ``¬ node``, in negation normal form."""
        known = self._negation.get(node)
        if known is not None:
            return known
        kind, args = self._kind[node], self._args[node]
        if kind == _AND:
            result = self.disjunction(self.negation(c) for c in args)
        elif kind == _OR:
            result = self.conjunction(self.negation(c) for c in args)
        elif kind == _EV:
            a, b, operand = args
            result = self.always(a, b, self.negation(operand))
        elif kind == _AL:
            a, b, operand = args
            result = self.eventually(a, b, self.negation(operand))
        elif kind == _UN:
            result = self._node((_NOT, node), self._horizon[node])
        elif kind == _NOT:
            result = args[0]
        else:  # literals are registered in pairs when created
            raise AssertionError(f"node {node} of kind {kind} has no negation")
        self._negation[node], self._negation[result] = result, node
        return result

    def add_formula(self, formula: Formula) -> int:
        """The canonical node of an AST formula (its predicates must be among the atoms)."""
        match formula:
            case Predicate():
                if formula not in self._atom_index:
                    raise FormulaError(f"predicate {formula} is not among the store's atoms")
                return self.literal(self._atom_index[formula])
            case Not(operand):
                return self.negation(self.add_formula(operand))
            case And(left, right):
                return self.conjunction((self.add_formula(left), self.add_formula(right)))
            case Or(left, right):
                return self.disjunction((self.add_formula(left), self.add_formula(right)))
            case Implies(left, right):
                return self.disjunction(
                    (self.negation(self.add_formula(left)), self.add_formula(right))
                )
            case Eventually(a, b, operand):
                return self.eventually(a, b, self.add_formula(operand))
            case Always(a, b, operand):
                return self.always(a, b, self.add_formula(operand))
            case Until(a, b, left, right):
                return self.until(a, b, self.add_formula(left), self.add_formula(right))
        raise FormulaError(f"expected a Formula node, got {formula!r}")

    # -- progression ---------------------------------------------------------------------------

    def successors(self, node: int) -> list[int]:
        """The residual of `node` after reading one state of each class: a list of ``L`` nodes."""
        known = self._successors.get(node)
        if known is not None:
            return known
        n = self.n_letters
        kind, args = self._kind[node], self._args[node]
        if kind == _CONST:
            result = [node] * n
        elif kind == _LIT:
            atom, positive = args
            column = self.letters[:, atom] == positive
            result = [TRUE if holds else FALSE for holds in column.tolist()]
        elif kind == _AND or kind == _OR:
            build = self.conjunction if kind == _AND else self.disjunction
            rows = [self.successors(child) for child in args]
            result = _combine(zip(*rows), build)
        elif kind == _NOT:
            result = _combine(((s,) for s in self.successors(args[0])),
                              lambda s: self.negation(s[0]))
        elif kind == _EV or kind == _AL:
            a, b, operand = args
            window = self.eventually if kind == _EV else self.always
            if a > 0:
                result = [window(a - 1, b - 1, operand)] * n
            else:
                rest = window(0, b - 1, operand)
                build = self.disjunction if kind == _EV else self.conjunction
                result = _combine(((s, rest) for s in self.successors(operand)), build)
        elif kind == _UN:
            a, b, left, right = args
            if a > 0:
                rest = self.until(a - 1, b - 1, left, right)
                result = _combine(
                    ((s, rest) for s in self.successors(left)), self.conjunction
                )
            else:
                rest = self.until(0, b - 1, left, right)

                def build(pair: tuple[int, int]) -> int:
                    return self.disjunction((pair[1], self.conjunction((pair[0], rest))))

                result = _combine(
                    zip(self.successors(left), self.successors(right)), build
                )
        else:
            raise AssertionError(f"unknown node kind {kind}")
        self._successors[node] = result
        return result

    # -- reading back --------------------------------------------------------------------------

    def to_formula(self, node: int) -> Formula | bool:
        """The residual as an AST formula, or a bool for ``true``/``false``."""
        if node <= FALSE:
            return node == TRUE
        kind, args = self._kind[node], self._args[node]
        if kind == _LIT:
            atom = self.atoms[args[0]]
            return atom if args[1] else Not(atom)
        if kind == _AND or kind == _OR:
            parts = [self.to_formula(c) for c in args]
            combine = And if kind == _AND else Or
            result = parts[0]
            for part in parts[1:]:
                result = combine(result, part)  # type: ignore[arg-type]
            return result
        if kind == _EV:
            return Eventually(args[0], args[1], self.to_formula(args[2]))  # type: ignore[arg-type]
        if kind == _AL:
            return Always(args[0], args[1], self.to_formula(args[2]))  # type: ignore[arg-type]
        if kind == _UN:
            a, b, left, right = args
            return Until(a, b, self.to_formula(left), self.to_formula(right))  # type: ignore[arg-type]
        return Not(self.to_formula(args[0]))  # type: ignore[arg-type]

    def describe(self, node: int) -> str:
        """The residual as text: ``'true'``, ``'false'`` or a formula :func:`parse` reads."""
        formula = self.to_formula(node)
        if isinstance(formula, bool):
            return "true" if formula else "false"
        return str(formula)


def _union_of_intervals(intervals: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """Merge integer intervals that overlap or touch (``[0,2]`` and ``[3,4]`` give ``[0,4]``)."""
    merged: list[tuple[int, int]] = []
    for a, b in sorted(intervals):
        if merged and a <= merged[-1][1] + 1:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def _combine(columns: Iterable[tuple[int, ...]], build) -> list[int]:  # type: ignore[no-untyped-def]
    # One canonical construction per distinct combination of operand residuals, not per letter.
    cache: dict[tuple[int, ...], int] = {}
    result = []
    for column in columns:
        node = cache.get(column)
        if node is None:
            node = cache[column] = build(column)
        result.append(node)
    return result
