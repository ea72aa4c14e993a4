"""The letters that decide a formula: where a model's build may stop (docs/semantics.md).

A state's *letter* is the truth vector of the formula's atoms in it. A letter ℓ is
**terminal** for Φ when entering a state of letter ℓ decides Φ (accepted or rejected) from
every monitor state that can still be undecided before the trajectory ends: every ``OPEN``
state of the compiled monitor's layers ``0 … T`` (:class:`~stlverify.monitors.compiled.
CompiledMonitor` over all ``2**n`` letters; layer 0 is the initial state, before ``s_0`` is
read). The product of a model and the monitor never continues past a decided state, so the
successors of a state whose letter is terminal are never read from the initial state, at any
time, whatever the policy: a model built without them (Storm's builder told to stop there)
has the same values and optimal choices, and the same reached product states or fewer
(docs/semantics.md, "Beyond the fragment").

:func:`terminal_condition` computes the terminal letters and expresses them over the atoms,
each atom over one signal, as the builder needs them (:func:`stlverify.mdp.prism.load_prism`,
``terminal=``).

Examples
--------
>>> from stlverify.stl.parse import parse
>>> condition = terminal_condition(parse("x < 4.5 U[0,200] goal > 0.5"))
>>> condition.tree                      # x < 4.5 is atom 0, goal > 0.5 atom 1
[0, [1, True, False], True]
>>> condition.atoms[0]["int"], condition.atoms[1]["bool"]
('(x <= 4)', [False, True])
>>> condition.mask                      # letters (x<4.5, goal): FF, FT, TF, TT
(True, True, False, True)
"""

from __future__ import annotations

import itertools
import operator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from stlverify.errors import SizeError
from stlverify.lazy import lazy_module
from stlverify.stl.ast import Always, Eventually, Formula, Predicate, Proposition, Until

if TYPE_CHECKING:
    from stlverify.monitors.compiled import CompiledMonitor

# NumPy and the compiled monitor only where a formula is not one of the closed forms: the
# condition of F[0,k] p, G[0,k] p and a U[0,k] b is ready before NumPy is imported, so that
# Storm's builder, waiting for it, can start
np = lazy_module("numpy")

__all__ = [
    "MAX_TERMINAL_ATOMS", "MAX_TERMINAL_STATES", "TerminalCondition", "terminal_condition",
    "terminal_letters",
]

#: Most atoms a terminal condition is built for (its monitor reads ``2**n`` letters).
MAX_TERMINAL_ATOMS = 10
#: Most states of the monitor over all letters built to find the terminal letters.
MAX_TERMINAL_STATES = 20_000
_INT64 = (-(2**63), 2**63 - 1)
_COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge,
            "==": operator.eq, "!=": operator.ne}


def terminal_letters(monitor: CompiledMonitor) -> np.ndarray:
    """Whether each letter of `monitor` decides its formula from every state open at ``0 … T``.

    Parameters
    ----------
    monitor : CompiledMonitor

    Returns
    -------
    ndarray of bool, shape ``(L,)``
        Entry ℓ: ``next_state[m, ℓ]`` is decided for every ``OPEN`` ``m`` in
        ``layers[0] … layers[T]`` (True for every letter if none is open).

    Examples
    --------
    >>> from stlverify.monitors.compiled import CompiledMonitor
    >>> monitor = CompiledMonitor("F[0,3] g > 0.5")          # letters: g false, g true
    >>> terminal_letters(monitor).tolist()
    [False, True]
    >>> terminal_letters(CompiledMonitor("G[0,3] F[0,1] g > 0.5")).tolist()   # none decides
    [False, False]
    """
    from stlverify.monitors.compiled import Verdict

    layers = monitor.layers[: monitor.horizon + 1]
    states = np.unique(np.concatenate(layers)) if layers else np.zeros(0, np.int64)
    open_states = states[monitor.verdict[states] == Verdict.OPEN]
    if open_states.size == 0:
        return np.ones(monitor.n_classes, dtype=bool)
    after = monitor.verdict[monitor.next_state[open_states]]  # (open, L)
    return (after != Verdict.OPEN).all(axis=0)


@dataclass(frozen=True)
class TerminalCondition:
    """The terminal letters of a formula and their expression over its atoms.

    Attributes
    ----------
    formula : Formula
    atoms : list of dict
        Per atom, in the monitor's order: ``signal`` (the one signal it reads), ``bool``
        (its truth where the signal is 0 and where it is 1: for a Boolean variable or a
        label) and ``int`` (a PRISM expression over the signal equal to the atom on every
        64-bit integer value, or ``"true"`` / ``"false"``; None for a
        :class:`~stlverify.stl.ast.Proposition`, which holds on 0/1 signals only).
    mask : tuple of bool, length ``2**n``
        Whether each letter is terminal; letter index ``sum(truth[i] << (n - 1 - i))``
        (atom 0 the most significant bit, as
        :func:`~stlverify.monitors.compiled.all_label_classes`).
    tree : bool or list
        The mask as a decision tree: ``True``, ``False``, or ``[i, when_true, when_false]``
        on atom ``i``; equal branches merged.
    """

    formula: Formula
    atoms: list[dict[str, Any]]
    mask: tuple[bool, ...]
    tree: Any

    def as_json(self) -> dict[str, Any]:
        """What the builder's process receives (atoms and tree)."""
        return {"atoms": self.atoms, "tree": self.tree}

    def letters_of(self, signals) -> np.ndarray:
        """Whether each state of a model is terminal, from its signals (``mdp.signal``)."""
        from stlverify.stl.semantics import evaluate_state_formula

        index = np.zeros(len(next(iter(signals.values()))), dtype=np.int64)
        for atom in _atoms(self.formula):
            index = 2 * index + evaluate_state_formula(atom, signals).astype(np.int64)
        return np.array(self.mask, dtype=bool)[index]


def _atoms(formula: Formula) -> tuple[Predicate, ...]:
    """The distinct predicates in order of first appearance, as the compiled monitor's
    :attr:`~stlverify.monitors.compiled.CompiledMonitor.atoms`."""
    return tuple(dict.fromkeys(node for node in formula.walk() if isinstance(node, Predicate)))


def terminal_condition(
    formula: Formula, max_atoms: int = MAX_TERMINAL_ATOMS,
    max_states: int = MAX_TERMINAL_STATES,
) -> TerminalCondition | None:
    """The terminal letters of `formula` (see the module docstring), or None.

    ``F[0,k] p``, ``G[0,k] p`` and ``a U[0,k] b`` over atoms have theirs in closed form
    (``p``; ``¬p``; ``b ∨ ¬a``; every letter when ``k = 0``), the same as the monitor's, and
    need no NumPy; any other formula is read off the compiled monitor over all ``2**n``
    letters. None when no letter is terminal (a build would stop nowhere), when the formula
    has more than `max_atoms` atoms, when an atom reads more than one signal (no exact
    integer form is derived for those), when no letter's progression of the formula at
    t = 0 is the constant ``true`` or ``false`` (a deciding letter is then rare, and it is
    not looked for), or when the monitor over all letters passes `max_states`. None costs
    nothing but speed: the model is built whole.

    Parameters
    ----------
    formula : Formula
    max_atoms : int
    max_states : int

    Returns
    -------
    TerminalCondition or None
    """
    atoms = _atoms(formula)
    if len(atoms) > max_atoms or any(len(atom.terms) != 1 for atom in atoms):
        return None
    mask = _closed_form(formula, atoms)
    if mask is None:
        mask = _from_monitor(formula, atoms, max_states)
    if mask is None or not any(mask):
        return None
    described = [_describe(atom) for atom in atoms]
    return TerminalCondition(formula, described, tuple(mask), _tree(list(mask), 0, len(atoms)))


def _letters(n_atoms: int) -> list[tuple[bool, ...]]:
    """Every truth vector of `n_atoms` atoms, atom 0 slowest."""
    return list(itertools.product((False, True), repeat=n_atoms))


def _closed_form(formula: Formula, atoms: tuple[Predicate, ...]) -> list[bool] | None:
    """The terminal letters of ``F[0,k] p``, ``G[0,k] p``, ``a U[0,k] b`` over atoms; None for
    any other formula. Their open monitor states are ``F[0,j] p`` (``G[0,j] p``,
    ``a U[0,j] b``), j = k … 0: ``p`` accepts from each (``¬p`` rejects; ``b`` accepts and
    ``¬a ∧ ¬b`` rejects), the other letters leave ``j > 0`` open; ``k = 0`` decides at once."""
    position = {atom: i for i, atom in enumerate(atoms)}
    match formula:
        case Eventually(0, k, Predicate() as p):
            decides = lambda v: k == 0 or v[position[p]]  # noqa: E731
        case Always(0, k, Predicate() as p):
            decides = lambda v: k == 0 or not v[position[p]]  # noqa: E731
        case Until(0, k, Predicate() as a, Predicate() as b):
            decides = lambda v: k == 0 or v[position[b]] or not v[position[a]]  # noqa: E731
        case _:
            return None
    return [bool(decides(letter)) for letter in _letters(len(atoms))]


def _from_monitor(formula: Formula, atoms: tuple[Predicate, ...],
                  max_states: int) -> list[bool] | None:
    """The terminal letters off the compiled monitor over all letters (None: not looked for)."""
    from stlverify.monitors.compiled import CompiledMonitor, all_label_classes
    from stlverify.monitors.progression import ResidualStore

    letters = all_label_classes(len(atoms))
    # a terminal letter decides Φ at t = 0 already; where no letter's first progression is
    # the constant true or false, none is looked for (a whole build, never a wrong one): the
    # monitor of a long G[0,1000](r -> F[0,20] g) is not built twice
    store = ResidualStore(atoms, letters)
    if not any(store.is_constant(node) for node in store.successors(store.add_formula(formula))):
        return None
    try:
        monitor = CompiledMonitor.shared(formula, letters, max_states=max_states)
    except SizeError:
        return None
    return terminal_letters(monitor).tolist()


def _tree(mask: list[bool], atom: int, n_atoms: int) -> Any:
    """The decision tree of `mask` (letters of atoms ``atom … n − 1``, first most significant)."""
    if all(mask):
        return True
    if not any(mask):
        return False
    half = len(mask) // 2
    when_false, when_true = (_tree(mask[:half], atom + 1, n_atoms),
                             _tree(mask[half:], atom + 1, n_atoms))
    if when_false == when_true:
        return when_true
    return [atom, when_true, when_false]


def _holds(atom: Predicate, value: float) -> bool:
    """The atom at a signal value, as :func:`~stlverify.stl.semantics.evaluate_state_formula`
    computes it: ``0.0 + c·value`` in doubles, compared with the bound."""
    (_, coefficient), = atom.terms
    return _COMPARE[atom.op](0.0 + coefficient * value, atom.bound)


def _describe(atom: Predicate) -> dict[str, Any]:
    (name, _), = atom.terms
    # a Boolean atom is refused on a signal other than 0 or 1: no integer form
    integer = None if isinstance(atom, Proposition) else _integer_form(atom)
    return {"signal": name, "bool": [_holds(atom, 0.0), _holds(atom, 1.0)], "int": integer}


def _integer_form(atom: Predicate) -> str:
    """A PRISM expression over the atom's signal equal to the atom on every 64-bit integer.

    The atom is evaluated as the engine evaluates it (:func:`_holds`, on the integer as a
    double); ``c·x`` rounded is monotone in ``x``, so ``>``, ``>=``, ``<``, ``<=`` hold on a
    ray of integers, found by bisection, and ``==`` on the meet of two."""
    (name, coefficient), = atom.terms
    if atom.op in ("==", "!="):
        low = _integer_form(Predicate(atom.terms, ">=", atom.bound))
        high = _integer_form(Predicate(atom.terms, "<=", atom.bound))
        both = _conjunction(low, high)
        return both if atom.op == "==" else _negation(both)

    def holds(value: int) -> bool:
        return _holds(atom, float(value))

    upward = (atom.op in (">", ">=")) == (coefficient > 0)
    low, high = _INT64
    if upward:  # holds on [k, high]
        if holds(low):
            return "true"
        if not holds(high):
            return "false"
        while high - low > 1:  # holds(high), not holds(low)
            middle = (low + high) // 2
            low, high = (low, middle) if holds(middle) else (middle, high)
        return f"({name} >= {high})"
    if holds(high):
        return "true"
    if not holds(low):
        return "false"
    while high - low > 1:  # holds(low), not holds(high)
        middle = (low + high) // 2
        low, high = (middle, high) if holds(middle) else (low, middle)
    return f"({name} <= {low})"


def _conjunction(left: str, right: str) -> str:
    if "false" in (left, right):
        return "false"
    if left == "true":
        return right
    return left if right == "true" else f"({left} & {right})"


def _negation(text: str) -> str:
    return {"true": "false", "false": "true"}.get(text, f"!{text}")
