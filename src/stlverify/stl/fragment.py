"""The paper's STL fragment (eq. 1): check the Φ/φ/ϕ layers and split Φ into its pieces.

The fragment of Venkataraman, Aksaray and Seiler (L4DC 2020, eq. 1; docs/semantics.md, "The
fragment") has three layers::

    Φ := F[a,b] φ | G[a,b] φ                      (outer layer, "Phi")
    φ := φ ∧ φ | φ ∨ φ | F[c,d] ϕ | G[c,d] ϕ       (sub-formula layer, "phi")
    ϕ := ψ | ¬ϕ | ϕ ∧ ϕ | ϕ ∨ ϕ                    (state-formula layer, "varphi")

with ψ a predicate. Implication ``ϕ1 -> ϕ2`` is accepted inside a state formula ϕ, where it
is Boolean sugar for ``¬ϕ1 ∨ ϕ2`` and reads only the current state; it is rejected at the φ
layer, where it would negate a temporal sub-formula. Until is outside the fragment
everywhere. :func:`decompose` splits Φ into the outer operator and interval, the ∧/∨ tree
of φ, and the sub-formulae ``φ_i = F[c_i,d_i] ϕ_i | G[c_i,d_i] ϕ_i``; anything outside the
fragment raises :class:`~stlverify.errors.FragmentError` naming the layer and the node.

Examples
--------
>>> from stlverify.stl.ast import Always, Eventually, Predicate
>>> region = Predicate.of({"x": 1}, ">", 4) & Predicate.of({"y": 1}, ">", 4)
>>> parts = decompose(Eventually(0, 6, Always(0, 1, region)))  # paper eq. (12)
>>> parts.outer, parts.a, parts.b, parts.H, parts.T
('F', 0, 6, 1, 7)
>>> print(parts.subformulas[0].formula)
G[0,1] (x > 4 & y > 4)
>>> parts.is_aligned
True
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlverify.errors import FormulaError, FragmentError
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

__all__ = [
    "SubFormula",
    "Combination",
    "Decomposition",
    "decompose",
    "as_decomposition",
    "is_aligned",
    "is_state_formula",
]

_EXPECTED_PHI = "expected F[a,b] phi or G[a,b] phi as the outermost operator"
_EXPECTED_SUB = "expected F[c,d] or G[c,d] over a state formula"
_EXPECTED_STATE = "expected a state formula (predicates combined with !, &, |, ->)"
_NO_UNTIL = "Until is outside the fragment (paper eq. 1 has only F and G)"
_PUSH_NEGATION = (
    "push the negation into the state formula: !F[c,d] varphi = G[c,d] !varphi, "
    "!G[c,d] varphi = F[c,d] !varphi"
)


@dataclass(frozen=True)
class SubFormula:
    """One sub-formula ``φ_i = F[c,d] ϕ_i`` or ``G[c,d] ϕ_i`` of the φ layer.

    Parameters
    ----------
    index : int
        Position among the sub-formulae of φ, left to right, 0-based.
    operator : {"F", "G"}
        The sub-formula's temporal operator.
    c, d : int
        Its interval ``[c, d]``.
    state_formula : Formula
        ϕ_i, the formula under the operator; it has no temporal operators.
    formula : Formula
        The node φ_i itself, ``Eventually(c, d, ϕ_i)`` or ``Always(c, d, ϕ_i)``.
    """

    index: int
    operator: str
    c: int
    d: int
    state_formula: Formula
    formula: Formula

    @property
    def horizon(self) -> int:
        """``hrz(φ_i) = d``, since ϕ_i reads only the current state."""
        return self.d

    @property
    def length(self) -> int:
        """Number of states the interval covers, ``d − c + 1`` (``h_i + 1`` when ``c = 0``)."""
        return self.d - self.c + 1


@dataclass(frozen=True)
class Combination:
    """One ∧ or ∨ node of φ's tree; a leaf is the index of a sub-formula.

    Parameters
    ----------
    op : {"and", "or"}
        The connective.
    left, right : Combination or int
        The operands: sub-trees, or indices into :attr:`Decomposition.subformulas`.

    Raises
    ------
    ValueError
        For an unknown connective.
    """

    op: str
    left: Combination | int
    right: Combination | int

    def __post_init__(self) -> None:
        if self.op not in ("and", "or"):
            raise ValueError(f"Combination: expected op 'and' or 'or', got {self.op!r}")


@dataclass(frozen=True)
class Decomposition:
    """A formula Φ of the fragment, split into its layers.

    Parameters
    ----------
    formula : Formula
        Φ itself.
    outer : {"F", "G"}
        Φ's temporal operator.
    a, b : int
        Φ's interval ``[a, b]``.
    inner : Formula
        φ, the formula under the outer operator.
    tree : Combination or int
        φ's ∧/∨ structure over sub-formula indices; a bare index when φ is one sub-formula.
    subformulas : tuple of SubFormula
        φ_0, φ_1, … in left-to-right order; ``subformulas[i].index == i``.
    """

    formula: Formula
    outer: str
    a: int
    b: int
    inner: Formula
    tree: Combination | int
    subformulas: tuple[SubFormula, ...]

    @property
    def H(self) -> int:
        """``H = hrz(φ) = max_i d_i``, so a window is the ``H + 1`` states ``s_{t−H..t}``."""
        return max(sub.d for sub in self.subformulas)

    @property
    def T(self) -> int:
        """``T = b + H = hrz(Φ)``: the trajectory ``s_0 … s_T`` decides Φ."""
        return self.b + self.H

    @property
    def window_times(self) -> range:
        """The times t whose window ``s_{t−H..t}`` Φ tests: ``a + H, …, b + H``.

        docs/semantics.md, "Windows".
        """
        return range(self.a + self.H, self.b + self.H + 1)

    @property
    def is_aligned(self) -> bool:
        """Whether every sub-formula is ``[0, H]``-aligned (``c_i = 0``, ``d_i = H``).

        Exactly then the paper's flags (Def. 1) decide each window (docs/semantics.md, "Flags
        (F-MDP)").
        """
        H = self.H
        return all(sub.c == 0 and sub.d == H for sub in self.subformulas)

    def combine(self, bits: np.ndarray) -> np.ndarray:
        """Combine per-sub-formula values along φ's ∧/∨ tree.

        ∧ is an elementwise minimum and ∨ a maximum, so Boolean bits give φ's truth value and
        real-valued robustness degrees give φ's robustness.

        Parameters
        ----------
        bits : array_like, shape ``(n_sub, ...)``
            ``bits[i]`` is the value of sub-formula φ_i (Boolean, 0/1 or real).

        Returns
        -------
        numpy.ndarray, shape ``(...)``
            The value of φ, same dtype as `bits`.

        Raises
        ------
        ValueError
            If the first axis of `bits` is not one entry per sub-formula.

        Examples
        --------
        >>> from stlverify.stl.ast import Eventually, Predicate
        >>> A, B, C = (Predicate.of({v: 1}, ">", 0) for v in "xyz")
        >>> parts = decompose(Eventually(0, 3, (Eventually(0, 1, A) & Eventually(0, 1, B))
        ...                              | Eventually(0, 1, C)))
        >>> parts.tree
        Combination(op='or', left=Combination(op='and', left=0, right=1), right=2)
        >>> parts.combine(np.array([[True, True, False], [True, False, False],
        ...                         [False, False, True]]))
        array([ True, False,  True])
        """
        values = np.asarray(bits)
        n = len(self.subformulas)
        if values.ndim == 0 or values.shape[0] != n:
            raise ValueError(
                f"combine: expected an array of shape ({n}, ...) with one entry per "
                f"sub-formula, got shape {values.shape}"
            )
        return np.asarray(_combine(self.tree, values))


def _combine(tree: Combination | int, values: np.ndarray) -> np.ndarray:
    match tree:
        case Combination(op="and", left=left, right=right):
            return np.minimum(_combine(left, values), _combine(right, values))
        case Combination(op="or", left=left, right=right):
            return np.maximum(_combine(left, values), _combine(right, values))
        case int(index):
            return values[index]
    raise AssertionError(f"malformed combination tree: {tree!r}")


def is_state_formula(formula: Formula) -> bool:
    """Whether `formula` has no temporal operator, so it reads only the current state.

    Parameters
    ----------
    formula : Formula

    Returns
    -------
    bool

    Raises
    ------
    FormulaError
        If `formula` is not a formula.

    Examples
    --------
    >>> from stlverify.stl.ast import Eventually, Predicate
    >>> x = Predicate.of({"x": 1}, ">", 1)
    >>> is_state_formula(~x | x.implies(x)), is_state_formula(x & Eventually(0, 2, x))
    (True, False)
    """
    match formula:
        case Predicate():
            return True
        case Not(operand):
            return is_state_formula(operand)
        case And(left, right) | Or(left, right) | Implies(left, right):
            return is_state_formula(left) and is_state_formula(right)
        case Eventually() | Always() | Until():
            return False
    raise FormulaError(f"expected a Formula, got {formula!r}")


def decompose(formula: Formula) -> Decomposition:
    """Check that `formula` is in the paper's fragment (eq. 1) and split it into its layers.

    Parameters
    ----------
    formula : Formula
        Φ, of the form ``F[a,b] φ`` or ``G[a,b] φ`` with φ an ∧/∨ combination of
        sub-formulae ``F[c,d] ϕ`` / ``G[c,d] ϕ`` over state formulae ϕ.

    Returns
    -------
    Decomposition
        The outer operator and interval, φ's ∧/∨ tree and the sub-formulae, left to right.

    Raises
    ------
    FragmentError
        If `formula` is outside the fragment. ``err.layer`` is ``"Phi"`` (the outer operator
        is not F or G), ``"phi"`` (something other than ∧/∨ of F/G sub-formulae under it,
        e.g. a negated sub-formula or a bare state formula) or ``"varphi"`` (a temporal
        operator inside a sub-formula's state formula); ``err.node`` is the offending node.
        Until is reported at the layer where it occurs.
    FormulaError
        If `formula` is not a formula.

    Examples
    --------
    >>> from stlverify.stl.ast import Always, Eventually, Predicate
    >>> s = Predicate.of({"s": 1}, ">", 5) & Predicate.of({"s": 1}, "<", 6)
    >>> r = Predicate.of({"s": 1}, ">", 1) & Predicate.of({"s": 1}, "<", 2)
    >>> parts = decompose(Always(0, 7, Eventually(0, 3, s) & Eventually(0, 3, r)))  # eq. (2)
    >>> parts.outer, parts.H, parts.T, parts.window_times
    ('G', 3, 10, range(3, 11))
    >>> [(sub.operator, sub.c, sub.d) for sub in parts.subformulas]
    [('F', 0, 3), ('F', 0, 3)]
    >>> decompose(Eventually(0, 5, s))
    Traceback (most recent call last):
    ...
    stlverify.errors.FragmentError: layer phi: expected F[c,d] or G[c,d] over a state formula, \
got a bare state formula under F[0,5] (write G[0,0] (s > 5 & s < 6) for a condition on the \
current state): s > 5 & s < 6
    """
    match formula:
        case Eventually(a, b, inner) | Always(a, b, inner):
            outer = _operator_name(formula)
            subformulas: list[SubFormula] = []
            tree = _split_phi(inner, _interval(formula), subformulas)
            return Decomposition(formula, outer, a, b, inner, tree, tuple(subformulas))
        case Until(a, b):
            raise FragmentError("Phi", formula, f"{_NO_UNTIL}; {_EXPECTED_PHI}, got U[{a},{b}]")
        case Not(operand) if not is_state_formula(operand):
            raise FragmentError(
                "Phi",
                formula,
                f"{_EXPECTED_PHI}, got a negation; push it inward (!F[a,b] phi = G[a,b] !phi, "
                "!G[a,b] phi = F[a,b] !phi) down to the state formulae",
            )
        case And() | Or() | Implies() if not is_state_formula(formula):
            raise FragmentError(
                "Phi",
                formula,
                f"{_EXPECTED_PHI}, got {_describe(formula)} of temporal formulae "
                f"(write {Always(0, 0, formula)} to require the combination at time 0)",
            )
        case Predicate() | Not() | And() | Or() | Implies():
            raise FragmentError(
                "Phi",
                formula,
                f"{_EXPECTED_PHI}, got {_describe(formula)} with no temporal operator "
                f"(write {Always(0, 0, Always(0, 0, formula))} for a condition on the "
                "initial state)",
            )
    raise FormulaError(f"decompose: expected a Formula, got {formula!r}")


def as_decomposition(formula: Formula | Decomposition | str) -> Decomposition:
    """Decompose `formula` (text, formula or decomposition) into the fragment's layers.

    Examples
    --------
    >>> parts = as_decomposition("F[0,6] G[0,1] (x>4 & y>4)")
    >>> parts.outer, parts.T, as_decomposition(parts) is parts
    ('F', 7, True)
    """
    if isinstance(formula, Decomposition):
        return formula
    if isinstance(formula, str):
        from stlverify.stl.parse import parse  # parse does not import the fragment

        formula = parse(formula)
    return decompose(formula)


def is_aligned(formula: Formula) -> bool:
    """Whether every sub-formula of Φ is ``[0, H]``-aligned, ``H = hrz(φ)``.

    docs/semantics.md, "Flags (F-MDP)".

    Parameters
    ----------
    formula : Formula
        A formula of the fragment.

    Returns
    -------
    bool
        ``decompose(formula).is_aligned``.

    Raises
    ------
    FragmentError
        If `formula` is outside the fragment.

    Examples
    --------
    >>> from stlverify.stl.ast import Always, Eventually, Predicate
    >>> x, y = Predicate.of({"x": 1}, ">", 1), Predicate.of({"y": 1}, ">", 1)
    >>> is_aligned(Always(0, 12, Eventually(0, 4, x) & Eventually(0, 4, y)))
    True
    >>> is_aligned(Eventually(0, 5, Eventually(1, 3, x) & Always(0, 2, y)))
    False
    """
    return decompose(formula).is_aligned


def _split_phi(node: Formula, outer: str, found: list[SubFormula]) -> Combination | int:
    """Walk the φ layer left to right, appending sub-formulae to `found`; return the tree."""
    match node:
        # Checked first so that the whole state sub-tree is named, not one of its predicates.
        case _ if is_state_formula(node):
            raise FragmentError(
                "phi",
                node,
                f"{_EXPECTED_SUB}, got a bare state formula under {outer} "
                f"(write {Always(0, 0, node)} for a condition on the current state)",
            )
        case And(left, right):
            left_tree = _split_phi(left, outer, found)  # left first: indices run left to right
            return Combination("and", left_tree, _split_phi(right, outer, found))
        case Or(left, right):
            left_tree = _split_phi(left, outer, found)
            return Combination("or", left_tree, _split_phi(right, outer, found))
        case Eventually(c, d, state) | Always(c, d, state):
            _check_varphi(state, node, under_negation=False)
            index = len(found)
            found.append(SubFormula(index, _operator_name(node), c, d, state, node))
            return index
        case Until(a, b):
            raise FragmentError("phi", node, f"{_NO_UNTIL}; {_EXPECTED_SUB}, got U[{a},{b}]")
        case Not(operand):
            raise FragmentError(
                "phi",
                node,
                "negation of a temporal sub-formula is outside the fragment (eq. 1 has no "
                f"negation at the phi layer); {_EXPECTED_SUB}, got a negation; "
                + _negation_hint(operand),
            )
        case Implies():
            raise FragmentError(
                "phi",
                node,
                "implication between temporal sub-formulae is outside the fragment (p -> q "
                f"negates p); {_EXPECTED_SUB}, got an implication; rewrite it as !p | q and "
                f"{_PUSH_NEGATION}",
            )
    raise FormulaError(f"expected a Formula, got {node!r}")


def _check_varphi(node: Formula, sub: Eventually | Always, under_negation: bool) -> None:
    """Raise if the state formula ϕ under sub-formula `sub` contains a temporal operator."""
    match node:
        case Predicate():
            return
        case Not(operand):
            _check_varphi(operand, sub, under_negation=True)
        case And(left, right) | Or(left, right) | Implies(left, right):
            _check_varphi(left, sub, under_negation)
            _check_varphi(right, sub, under_negation)
        case Until(a, b):
            raise FragmentError(
                "varphi",
                node,
                f"{_NO_UNTIL}; {_EXPECTED_STATE} under {_interval(sub)}, got U[{a},{b}]"
                + (" under a negation" if under_negation else ""),
            )
        case Eventually() | Always():
            raise FragmentError(
                "varphi",
                node,
                f"{_EXPECTED_STATE} under {_interval(sub)}, got the temporal operator "
                f"{_interval(node)}{' under a negation' if under_negation else ''}; the fragment "
                "nests at most three layers (Phi = F/G[a,b] phi, phi_i = F/G[c,d] varphi_i, "
                "state formula varphi_i)",
            )
        case _:
            raise FormulaError(f"expected a Formula, got {node!r}")


def _negation_hint(operand: Formula) -> str:
    """How to push a negation into the state formula, concretely where that is one step."""
    match operand:
        case Eventually(c, d, state) if is_state_formula(state):
            return f"write {Always(c, d, Not(state))} instead"
        case Always(c, d, state) if is_state_formula(state):
            return f"write {Eventually(c, d, Not(state))} instead"
    return _PUSH_NEGATION


def _interval(node: Eventually | Always | Until) -> str:
    """The operator with its interval, e.g. ``"G[0,2]"``."""
    return f"{_operator_name(node)}[{node.a},{node.b}]"


def _operator_name(node: Eventually | Always | Until) -> str:
    match node:
        case Eventually():
            return "F"
        case Always():
            return "G"
        case Until():
            return "U"
    raise AssertionError(f"not a temporal operator: {node!r}")


def _describe(node: Formula) -> str:
    match node:
        case Predicate():
            return "a predicate"
        case Not():
            return "a negation"
        case And():
            return "a conjunction"
        case Or():
            return "a disjunction"
        case Implies():
            return "an implication"
    return "a formula"
