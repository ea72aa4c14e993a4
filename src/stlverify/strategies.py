"""Hypothesis strategies for STL formulas, signals and MDPs, for property tests of your own code.

This module imports :mod:`hypothesis` at the top, so it needs the ``test`` extra
(``pip install 'stlverify[test]'``); nothing else in stlverify imports it.

Numbers are kept small and on a coarse grid (coefficients such as 1, -2 or 0.5; bounds and
signal values mostly multiples of 0.5 in [-5, 5]) so that robustness arithmetic is well
conditioned and equalities ``e == c`` happen often, which is where ``<`` and ``<=`` differ.

Examples
--------
A property test of your own, with a formula and a signal long enough for it:

>>> from hypothesis import given, settings, strategies as st
>>> from stlverify.stl.semantics import robustness, satisfies
>>> from stlverify.strategies import formulas, signals_for
>>> @settings(max_examples=20, deadline=None)
... @given(st.data())
... def test_positive_robustness_means_satisfied(data):
...     formula = data.draw(formulas(("x", "y"), max_depth=2, max_bound=2))
...     signal = data.draw(signals_for(formula))
...     if robustness(formula, signal) > 0:
...         assert satisfies(formula, signal)
>>> test_positive_robustness_means_satisfied()
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence

import numpy as np
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from stlverify.mdp.model import MDP
from stlverify.stl.ast import (
    COMPARISONS,
    EQUALITIES,
    ORDER_COMPARISONS,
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
    horizon,
)
from stlverify.theorem.draw import draw_fragment_formula, draw_state_formula

__all__ = [
    "predicates",
    "state_formulas",
    "formulas",
    "fragment_formulas",
    "bounded_formulas",
    "signals",
    "signals_for",
    "mdps",
    "instances",
]

_COEFFICIENTS = (1.0, -1.0, 2.0, -2.0, 0.5, -0.5, 3.0, 1.5)
#: Multiples of 0.5 in [-5, 5]: bounds and signal values meet each other exactly.
_GRID = tuple(k / 2 for k in range(-10, 11))


def _grid_or_float() -> st.SearchStrategy[float]:
    # Mostly grid values (ties), sometimes an arbitrary float of the same size.
    return st.one_of(
        st.sampled_from(_GRID),
        st.sampled_from(_GRID),
        st.sampled_from(_GRID),
        st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False),
    )


def _check_variables(variables: Sequence[str]) -> tuple[str, ...]:
    if isinstance(variables, str):
        raise InvalidArgument(
            f"variables: expected a sequence of names, got the string {variables!r}"
        )
    names = tuple(dict.fromkeys(variables))
    if not names or not all(isinstance(name, str) and name for name in names):
        raise InvalidArgument(
            f"variables: expected a non-empty sequence of names, got {variables!r}"
        )
    return names


def _check_count(value: int, name: str, least: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise InvalidArgument(f"{name}: expected an integer >= {least}, got {value!r}")


def _check_comparisons(comparisons: Sequence[str]) -> tuple[str, ...]:
    chosen = tuple(dict.fromkeys(comparisons)) if not isinstance(comparisons, str) else ()
    if not chosen or not set(chosen) <= set(COMPARISONS):
        raise InvalidArgument(
            f"comparisons: expected a non-empty sequence of {COMPARISONS}, got {comparisons!r}"
        )
    return chosen


def predicates(
    variables: Sequence[str] = ("x", "y"),
    max_terms: int | None = None,
    comparisons: Sequence[str] = ORDER_COMPARISONS,
) -> st.SearchStrategy[Predicate]:
    """Affine predicates ``sum_i c_i * x_i  op  bound`` over some of `variables`.

    Coefficients are drawn from {±0.5, ±1, 1.5, ±2, 3}; bounds are mostly multiples of 0.5 in
    [-5, 5] (so that :func:`signals` hits them exactly), sometimes any float in [-5, 5]. Every
    one of `comparisons` occurs.

    Parameters
    ----------
    variables : sequence of str, default ("x", "y")
        The names a predicate may read; each predicate reads 1 to `max_terms` of them.
    max_terms : int, optional
        At most this many terms (default: all variables).
    comparisons : sequence of str, default ``ORDER_COMPARISONS``
        The comparisons drawn: by default ``<``, ``<=``, ``>``, ``>=``, the paper's; pass
        ``stlverify.stl.ast.COMPARISONS`` for ``==`` and ``!=`` too.

    Returns
    -------
    SearchStrategy of Predicate

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> @settings(max_examples=10)
    ... @given(predicates(("x",)))
    ... def test_reads_only_x(predicate):
    ...     assert predicate.variables() == {"x"}
    >>> test_reads_only_x()
    """
    names = _check_variables(variables)
    ops = _check_comparisons(comparisons)
    most = len(names) if max_terms is None else max_terms
    _check_count(most, "max_terms", 1)
    most = min(most, len(names))
    chosen = st.lists(st.sampled_from(names), min_size=1, max_size=most, unique=True)
    terms = chosen.flatmap(
        lambda picked: st.tuples(
            *(st.tuples(st.just(name), st.sampled_from(_COEFFICIENTS)) for name in picked)
        )
    )
    return st.builds(Predicate, terms, st.sampled_from(ops), _grid_or_float())


def _layers(
    leaves: st.SearchStrategy[Formula],
    max_depth: int,
    step: Callable[[st.SearchStrategy[Formula]], list[st.SearchStrategy[Formula]]],
) -> st.SearchStrategy[Formula]:
    # Depth d: a leaf, or one node whose children are of depth < d.
    formulas_: st.SearchStrategy[Formula] = leaves
    for _ in range(max_depth):
        formulas_ = st.one_of(leaves, *step(formulas_))
    return formulas_


def _connectives(
    sub: st.SearchStrategy[Formula], implies: bool = True
) -> list[st.SearchStrategy[Formula]]:
    nodes = [sub.map(Not), st.builds(And, sub, sub), st.builds(Or, sub, sub)]
    if implies:
        nodes.append(st.builds(Implies, sub, sub))
    return nodes


def _intervals(max_bound: int) -> st.SearchStrategy[tuple[int, int]]:
    return st.integers(0, max_bound).flatmap(
        lambda a: st.tuples(st.just(a), st.integers(a, max_bound))
    )


def state_formulas(
    variables: Sequence[str] = ("x", "y"),
    max_depth: int = 2,
    implies: bool = True,
    comparisons: Sequence[str] = ORDER_COMPARISONS,
) -> st.SearchStrategy[Formula]:
    """Formulas without temporal operators: predicates under ``!``, ``&``, ``|``, ``->``.

    Parameters
    ----------
    variables : sequence of str, default ("x", "y")
        The names the predicates read.
    max_depth : int, default 2
        Most connectives on a path from the root to a predicate (0: predicates only).
    implies : bool, default True
        Whether ``->`` may occur (the paper's fragment has only ``!``, ``&`` and ``|``).
    comparisons : sequence of str, default ``ORDER_COMPARISONS``
        As for :func:`predicates`.

    Returns
    -------
    SearchStrategy of Formula

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> from stlverify.stl.ast import Eventually, Always, Until
    >>> @settings(max_examples=10)
    ... @given(state_formulas(max_depth=3))
    ... def test_no_temporal_operator(formula):
    ...     assert formula.horizon == 0
    ...     assert not any(isinstance(n, Eventually | Always | Until) for n in formula.walk())
    >>> test_no_temporal_operator()
    """
    _check_count(max_depth, "max_depth", 0)
    return _layers(
        predicates(variables, comparisons=comparisons), max_depth,
        lambda sub: _connectives(sub, implies=implies),
    )


def formulas(
    variables: Sequence[str] = ("x", "y"),
    max_depth: int = 3,
    max_bound: int = 3,
    comparisons: Sequence[str] = ORDER_COMPARISONS,
    booleans: Sequence[str] = (),
    constants: bool = False,
) -> st.SearchStrategy[Formula]:
    """Full discrete-time STL: every node type, intervals with ``0 <= a <= b <= max_bound``.

    Parameters
    ----------
    variables : sequence of str, default ("x", "y")
        The names the predicates read.
    comparisons : sequence of str, default ``ORDER_COMPARISONS``
        As for :func:`predicates`.
    booleans : sequence of str, default ()
        Names drawn as Boolean atoms (``b``, :class:`~stlverify.stl.ast.Proposition`) besides
        the predicates; :func:`signals_for` gives them 0/1 signals. Keep them apart from
        `variables`, which take other values.
    constants : bool, default False
        Whether ``true`` and ``false`` occur as atoms.
    max_depth : int, default 3
        Most operators on a path from the root to a predicate.
    max_bound : int, default 3
        Largest interval end; the horizon is then at most ``max_depth * max_bound``.

    Returns
    -------
    SearchStrategy of Formula

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> @settings(max_examples=10)
    ... @given(formulas(max_depth=2, max_bound=4))
    ... def test_horizon_bounded(formula):
    ...     assert 0 <= formula.horizon <= 8
    >>> test_horizon_bounded()
    """
    _check_count(max_depth, "max_depth", 0)
    _check_count(max_bound, "max_bound", 0)
    interval = _intervals(max_bound)
    leaves = _with_boolean_atoms(predicates(variables, comparisons=comparisons), booleans,
                                 constants)

    def step(sub: st.SearchStrategy[Formula]) -> list[st.SearchStrategy[Formula]]:
        return [
            *_connectives(sub),
            st.builds(lambda ab, f: Eventually(*ab, f), interval, sub),
            st.builds(lambda ab, f: Always(*ab, f), interval, sub),
            st.builds(lambda ab, left, right: Until(*ab, left, right), interval, sub, sub),
        ]

    return _layers(leaves, max_depth, step)


def _with_boolean_atoms(
    atoms: st.SearchStrategy[Formula], booleans: Sequence[str], constants: bool
) -> st.SearchStrategy[Formula]:
    """`atoms`, or now and then a Boolean atom of `booleans` or a constant."""
    if isinstance(booleans, str):
        raise InvalidArgument(f"booleans: expected a sequence of names, got {booleans!r}")
    if not isinstance(constants, bool):
        raise InvalidArgument(f"constants: expected a bool, got {constants!r}")
    extra: list[st.SearchStrategy[Formula]] = []
    if booleans:
        extra.append(st.sampled_from(tuple(Proposition(name) for name in booleans)))
    if constants:
        extra.append(st.sampled_from((Constant(True), Constant(False))))
    return st.one_of(atoms, atoms, *extra) if extra else atoms


def fragment_formulas(
    variables: Sequence[str] = ("x", "y"),
    aligned: bool | None = None,
    outer: str | None = None,
    max_subformulas: int = 3,
    max_bound: int = 3,
    state_depth: int = 1,
) -> st.SearchStrategy[Formula]:
    """Formulas of the paper's fragment (eq. 1): ``Φ = F[a,b] φ | G[a,b] φ``.

    ``φ`` is an ``&``/``|`` tree of sub-formulae ``φ_i = F[c_i,d_i] ϕ_i | G[c_i,d_i] ϕ_i``, each
    ``ϕ_i`` a state formula (predicates under ``!``, ``&``, ``|``). With ``H = max_i d_i``, a
    sub-formula is *aligned* when ``c_i = 0`` and ``d_i = H`` (then the paper's flags are exact:
    docs/semantics.md, "Flags (F-MDP)"). The formula is drawn by the generator of the
    counterexample search (:func:`stlverify.theorem.draw.draw_fragment_formula`).

    Parameters
    ----------
    variables : sequence of str, default ("x", "y")
        The names the predicates read.
    aligned : bool or None, default None
        True: every sub-formula is ``[0, H]``. False: at least one is not (``c_i > 0`` or
        ``d_i < H``; needs ``max_bound >= 1``). None: either, both drawn often.
    outer : {"F", "G"} or None, default None
        The outer operator of Φ; None draws it.
    max_subformulas : int, default 3
        Number of sub-formulae, from 1 to this.
    max_bound : int, default 3
        Largest interval end, for Φ's ``[a, b]`` and for each ``[c_i, d_i]``.
    state_depth : int, default 1
        `max_depth` of the state formulas ``ϕ_i`` (see :func:`state_formulas`).

    Returns
    -------
    SearchStrategy of Formula

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> from stlverify.stl.ast import Always
    >>> @settings(max_examples=10)
    ... @given(fragment_formulas(outer="G", aligned=True, max_bound=2))
    ... def test_outer_always(formula):
    ...     assert isinstance(formula, Always) and formula.horizon <= 4
    >>> test_outer_always()
    """
    if aligned not in (None, True, False):
        raise InvalidArgument(f"aligned: expected None, True or False, got {aligned!r}")
    if outer not in (None, "F", "G"):
        raise InvalidArgument(f"outer: expected None, 'F' or 'G', got {outer!r}")
    _check_count(max_subformulas, "max_subformulas", 1)
    _check_count(max_bound, "max_bound", 0)
    _check_count(state_depth, "state_depth", 0)
    if aligned is False and max_bound < 1:
        raise InvalidArgument("aligned=False needs max_bound >= 1 (a misaligned [c,d] has d >= 1)")
    bodies = state_formulas(variables, state_depth, implies=False)
    return _fragment_over(
        lambda draw, _: draw(bodies), aligned, outer, max_subformulas, max_bound
    )


def bounded_formulas(
    predicates: Sequence[Predicate] | st.SearchStrategy[Predicate],
    max_depth: int = 3,
    max_horizon: int = 6,
    *,
    equalities: bool = True,
    constants: bool = False,
) -> st.SearchStrategy[Formula]:
    """Bounded STL formulas of depth <= `max_depth` and horizon <= `max_horizon`, every operator.

    ``!``, ``&``, ``|``, ``->``, ``<->`` (written ``(l -> r) & (r -> l)``: the AST has no node
    for it), ``F``, ``G`` and ``U`` with random ``[a,b]``. Temporal operators are drawn more
    often near the root, so that most formulas are not decided by their first state — what the
    compiled monitor and the solvers of :mod:`stlverify.solve.backward` need to be exercised.
    Unlike :func:`formulas`, the horizon (not each interval) is bounded, which keeps the
    trajectories a brute-force reference enumerates short.

    Parameters
    ----------
    predicates : sequence of Predicate, or SearchStrategy of Predicate
        The atoms: a fixed pool (say, predicates that split the states of a model, Boolean
        atoms :class:`~stlverify.stl.ast.Proposition` of its labels among them), or a
        strategy such as :func:`predicates`.
    max_depth : int, default 3
        Most operators on a path from the root to a predicate.
    max_horizon : int, default 6
        Largest ``hrz(Φ)``.
    equalities : bool, default True
        Also draw, for a pool predicate ``e < c`` (or ``<=``, ``>``, ``>=``), the equality
        ``e == c`` and the inequality ``e != c`` on the same expression and bound, where it
        meets the states the pool was chosen to split. False: the pool's atoms only, the
        behaviour before equality atoms existed.
    constants : bool, default False
        Also draw ``true`` and ``false``. Off by default: a formula that folds to a constant
        has infinite robustness, and the robustness profile refuses it.

    Returns
    -------
    SearchStrategy of Formula

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> from stlverify.stl.parse import parse
    >>> pool = [parse("x > 1"), parse("y > 2")]
    >>> @settings(max_examples=20, deadline=None)
    ... @given(bounded_formulas(pool, max_depth=2, max_horizon=4))
    ... def test_horizon_bounded(formula):
    ...     assert formula.horizon <= 4
    >>> test_horizon_bounded()
    """
    _check_count(max_depth, "max_depth", 0)
    _check_count(max_horizon, "max_horizon", 0)
    if not isinstance(equalities, bool):
        raise InvalidArgument(f"equalities: expected a bool, got {equalities!r}")
    if isinstance(predicates, st.SearchStrategy):
        atoms = predicates
        if equalities:
            atoms = st.one_of(atoms, atoms, st.builds(_equality_variant, atoms,
                                                      st.sampled_from(EQUALITIES)))
    else:
        pool = tuple(predicates)
        if not pool or not all(isinstance(atom, Predicate) for atom in pool):
            raise InvalidArgument(
                f"predicates: expected a non-empty sequence of Predicate, got {predicates!r}"
            )
        atoms = st.sampled_from(pool)
        if equalities:
            variants = tuple(dict.fromkeys(
                _equality_variant(atom, op) for atom in pool for op in EQUALITIES
                if type(atom) is Predicate and atom.op in ORDER_COMPARISONS
            ))
            if variants:
                atoms = st.one_of(atoms, atoms, st.sampled_from(variants))
    atoms = _with_boolean_atoms(atoms, (), constants)
    temporal = ("F", "G", "U")
    boolean = ("not", "and", "or", "implies", "iff")

    @st.composite
    def build(draw: st.DrawFn, depth: int, budget: int, top: bool) -> Formula:
        if depth == 0:
            return draw(atoms)
        kinds = [*boolean, *temporal] + ([*temporal] * 2 if top and budget else ["atom"])
        kind = draw(st.sampled_from(kinds))
        if kind in temporal and budget == 0:
            kind = "and"
        if kind == "atom":
            return draw(atoms)
        if kind in temporal:
            a = draw(st.integers(0, budget))
            b = draw(st.integers(a, budget))
            rest = budget - b
            if kind == "U":
                left = draw(build(depth - 1, rest, False))
                right = draw(build(depth - 1, rest, False))
                return Until(a, b, left, right)
            operand = draw(build(depth - 1, rest, top))
            return (Eventually if kind == "F" else Always)(a, b, operand)
        if kind == "not":
            return Not(draw(build(depth - 1, budget, top)))
        left = draw(build(depth - 1, budget, top))
        right = draw(build(depth - 1, budget, False))
        if kind == "iff":
            return And(Implies(left, right), Implies(right, left))
        return {"and": And, "or": Or, "implies": Implies}[kind](left, right)

    return build(max_depth, max_horizon, True)


def _equality_variant(atom: Predicate, op: str) -> Predicate:
    """``e == c`` or ``e != c`` on the expression and bound of `atom` (itself if no order one)."""
    if type(atom) is not Predicate or atom.op not in ORDER_COMPARISONS:
        return atom
    return Predicate(atom.terms, op, atom.bound)


def signals(
    variables: Sequence[str] = ("x", "y"),
    min_length: int = 1,
    max_length: int = 20,
    booleans: Sequence[str] = (),
) -> st.SearchStrategy[dict[str, np.ndarray]]:
    """Signals: a dict of equal-length float64 arrays, one per variable.

    Values are mostly multiples of 0.5 in [-5, 5] — so that they tie with each other and
    with the bounds of :func:`predicates` — and sometimes any float in [-5, 5].

    Parameters
    ----------
    variables : sequence of str, default ("x", "y")
        The keys.
    min_length, max_length : int, default 1, 20
        Range of the common length N.
    booleans : sequence of str, default ()
        Keys whose samples are 0 or 1 (the signals of Boolean atoms), besides `variables`.

    Returns
    -------
    SearchStrategy of dict of str to ndarray, each of shape ``(N,)``

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> @settings(max_examples=10)
    ... @given(signals(("x",), min_length=3, max_length=5))
    ... def test_length(signal):
    ...     assert 3 <= len(signal["x"]) <= 5
    >>> test_length()
    """
    names = _check_variables(variables) if variables else ()
    flags = _check_variables(booleans) if booleans else ()
    if not names and not flags:
        _check_variables(variables)
    _check_count(min_length, "min_length", 1)
    _check_count(max_length, "max_length", min_length)

    @st.composite
    def build(draw: st.DrawFn) -> dict[str, np.ndarray]:
        length = draw(st.integers(min_length, max_length))
        drawn = {
            name: np.array(
                draw(st.lists(_grid_or_float(), min_size=length, max_size=length)),
                dtype=np.float64,
            )
            for name in names if name not in flags
        }
        for name in flags:
            drawn[name] = np.array(
                draw(st.lists(st.sampled_from((0.0, 1.0)), min_size=length, max_size=length)),
                dtype=np.float64,
            )
        return drawn

    return build()


def signals_for(
    formula: Formula, extra: int = 0, slack: int = 5
) -> st.SearchStrategy[dict[str, np.ndarray]]:
    """Signals long enough to evaluate `formula` at every time ``t = 0 … extra``.

    Parameters
    ----------
    formula : Formula
        The formula; the signal has a key for each variable it reads (``"x"`` if none).
    extra : int, default 0
        The last time step that must be defined.
    slack : int, default 5
        Up to this many samples more than needed.

    Returns
    -------
    SearchStrategy of dict of str to ndarray
        Length N with ``hrz(formula) + extra + 1 <= N <= hrz(formula) + extra + 1 + slack``.
        A variable that a Boolean atom (:class:`~stlverify.stl.ast.Proposition`) reads is
        drawn as 0 or 1.

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> from stlverify.stl.ast import Eventually, Predicate
    >>> spec = Eventually(0, 4, Predicate.of({"x": 1}, ">", 1))
    >>> @settings(max_examples=10)
    ... @given(signals_for(spec, extra=2))
    ... def test_long_enough(signal):
    ...     assert len(signal["x"]) >= 4 + 2 + 1
    >>> test_long_enough()
    """
    if not isinstance(formula, Formula):
        raise InvalidArgument(f"formula: expected a Formula, got {formula!r}")
    _check_count(extra, "extra", 0)
    _check_count(slack, "slack", 0)
    needed = horizon(formula) + extra + 1
    flags = sorted({node.name for node in formula.walk() if isinstance(node, Proposition)})
    others = sorted(formula.variables() - set(flags))
    return signals(others or ([] if flags else ["x"]), needed, needed + slack, booleans=flags)


# ---------------------------------------------------------------------------------------------
# MDPs, and instances of Theorem 1


def _check_range(value: int | tuple[int, int], name: str, least: int) -> tuple[int, int]:
    if isinstance(value, int) and not isinstance(value, bool):
        value = (value, value)
    try:
        low, high = value
    except (TypeError, ValueError):
        raise InvalidArgument(
            f"{name}: expected an integer or a pair (low, high), got {value!r}"
        ) from None
    _check_count(low, f"{name}[0]", least)
    _check_count(high, f"{name}[1]", low)
    return low, high


def _check_values(values: Sequence[float]) -> tuple[float, ...]:
    if isinstance(values, str | bytes) or not isinstance(values, Sequence):
        raise InvalidArgument(f"values: expected a sequence of numbers, got {values!r}")
    try:
        numbers = tuple(float(value) for value in values)
    except (TypeError, ValueError):
        raise InvalidArgument(f"values: expected numbers, got {values!r}") from None
    if not numbers or not all(np.isfinite(numbers)):
        raise InvalidArgument(f"values: expected finite numbers, got {values!r}")
    return numbers


def _exact_row(weights: list[int], denominator: int, state: int) -> np.ndarray:
    # Largest remainders: numerators summing to `denominator` exactly, in proportion to weights.
    total = sum(weights)
    if total == 0:
        row = np.zeros(len(weights), np.int64)
        row[state] = denominator  # an all-zero draw is a self-loop
        return row
    quotient = np.array(weights, dtype=np.float64) * denominator / total
    row = np.floor(quotient).astype(np.int64)
    order = np.argsort(-(quotient - row), kind="stable")
    row[order[: denominator - int(row.sum())]] += 1
    return row


def mdps(
    n_states: int | tuple[int, int] = (1, 4),
    n_actions: int | tuple[int, int] = (1, 3),
    variables: Sequence[str] = ("x", "y"),
    sparsity: float = 0.5,
    values: Sequence[float] | st.SearchStrategy[float] = (0, 1, 2),
    denominator: int = 8,
) -> st.SearchStrategy[MDP]:
    """Small explicit MDPs: rows of exact fractions ``k/denominator``, valued states, an initial one.

    Each row of each action is drawn as integer weights, a share of them forced to zero, and
    rounded by largest remainders to numerators that sum to `denominator` exactly; with a
    power of two the probabilities and their sums are exact in floating point. A row whose
    weights are all zero becomes a self-loop. Shrinking goes towards fewer states and actions,
    sparser rows and the first of `values`.

    Parameters
    ----------
    n_states, n_actions : int or (int, int), default (1, 4) and (1, 3)
        The number of states and of actions, or the range they are drawn from.
    variables : sequence of str, default ("x", "y")
        The state variables.
    sparsity : float in [0, 1], default 0.5
        About the share of entries forced to zero (rounding adds some more).
    values : sequence of float or SearchStrategy of float, default (0, 1, 2)
        Each state's value of each variable: drawn from the sequence, or by the strategy.
        Few integer values make state formulas such as ``x > 0.5`` split the states.
    denominator : int, default 8
        Probabilities are multiples of ``1/denominator``; a power of two from 1 to 2**20.

    Returns
    -------
    SearchStrategy of MDP
        With ``initial`` set; actions named ``a0``, ``a1``, ...

    Examples
    --------
    >>> from hypothesis import given, settings
    >>> @settings(max_examples=20, deadline=None)
    ... @given(mdps(n_states=(2, 3), n_actions=2, denominator=16))
    ... def test_rows_are_exact_distributions(mdp):
    ...     P = mdp.to_dense()
    ...     assert (P.sum(axis=2) == 1.0).all() and ((P * 16) % 1 == 0).all()
    ...     assert 0 <= mdp.initial < mdp.n_states and mdp.n_actions == 2
    >>> test_rows_are_exact_distributions()
    """
    low_states, high_states = _check_range(n_states, "n_states", 1)
    low_actions, high_actions = _check_range(n_actions, "n_actions", 1)
    names = _check_variables(variables)
    if isinstance(sparsity, bool) or not isinstance(sparsity, int | float) or not (
        0.0 <= sparsity <= 1.0
    ):
        raise InvalidArgument(f"sparsity: expected a number in [0, 1], got {sparsity!r}")
    _check_count(denominator, "denominator", 1)
    if denominator & (denominator - 1) or denominator > 2**20:
        raise InvalidArgument(
            f"denominator: expected a power of two up to 2**20, got {denominator!r}"
        )
    if isinstance(values, st.SearchStrategy):
        value_strategy = values
    else:
        value_strategy = st.sampled_from(_check_values(values))
    # An entry is forced to zero when a byte falls below this; a byte shrinks to 0, to zero.
    cut = round(sparsity * 256)

    @st.composite
    def build(draw: st.DrawFn) -> MDP:
        S = draw(st.integers(low_states, high_states))
        A = draw(st.integers(low_actions, high_actions))
        P = np.zeros((A, S, S))
        for a in range(A):
            for s in range(S):
                weights = [
                    0 if draw(st.integers(0, 255)) < cut else draw(st.integers(1, denominator))
                    for _ in range(S)
                ]
                P[a, s] = _exact_row(weights, denominator, s) / denominator
        valuations = {
            name: [draw(value_strategy) for _ in range(S)] for name in names
        }
        return MDP.from_dense(P, valuations, initial=draw(st.integers(0, S - 1)))

    return build()


class _HypothesisChoices:
    """The choices of :mod:`stlverify.theorem.draw`, drawn by Hypothesis (and shrunk by it)."""

    def __init__(self, draw: st.DrawFn) -> None:
        self.draw = draw

    def coin(self) -> bool:
        return not self.draw(st.booleans())  # booleans shrink to False: the simple side is True

    def integer(self, low: int, high: int) -> int:
        return self.draw(st.integers(low, high))


def _fragment_over(
    state_formula: Callable[[st.DrawFn, _HypothesisChoices], Formula],
    aligned: bool | None,
    outer: str | None,
    max_subformulas: int,
    max_bound: int,
) -> st.SearchStrategy[Formula]:
    # fragment_formulas and instances: the search's generator, over the given state formulas
    @st.composite
    def build(draw: st.DrawFn) -> Formula:
        choices = _HypothesisChoices(draw)
        return draw_fragment_formula(
            choices, lambda: state_formula(draw, choices), max_bound=max_bound,
            max_subformulas=max_subformulas, outer=outer, aligned=aligned,
        )

    return build()


def instances(
    n_states: int | tuple[int, int] = (1, 3),
    n_actions: int | tuple[int, int] = (1, 3),
    variables: Sequence[str] = ("x",),
    values: Sequence[float] = (0, 1, 2),
    max_bound: int = 2,
    max_subformulas: int = 2,
    aligned: bool | None = None,
    outer: str | None = None,
    betas: Sequence[float] = (1.0, 10.0, 50.0, 1000.0),
    sparsity: float = 0.5,
    denominator: int = 8,
    formulas: st.SearchStrategy[Formula] | None = None,
) -> st.SearchStrategy[tuple[MDP, Formula, float]]:
    """Instances ``(mdp, formula, beta)`` of Theorem 1, for :func:`stlverify.theorem.check_bound`.

    The MDP comes from :func:`mdps`; the formula, by default, is of the paper's fragment
    (as in :func:`fragment_formulas`) with predicates ``v > θ`` and ``v < θ``, θ halfway
    between two consecutive `values`, so that every predicate splits the values the states
    take, and none is tied with one; β from `betas`.

    Parameters
    ----------
    n_states, n_actions, sparsity, denominator
        As for :func:`mdps`.
    variables : sequence of str, default ("x",)
        The state variables, which the predicates read.
    values : sequence of float, default (0, 1, 2)
        The values of the variables; at least two distinct.
    max_bound, max_subformulas, aligned, outer
        As for :func:`fragment_formulas` (the state formulas have at most one connective).
    betas : sequence of float, default (1, 10, 50, 1000)
        The β values drawn from.
    formulas : SearchStrategy of Formula, optional
        Draw the formula from this instead (it must read only `variables`).

    Returns
    -------
    SearchStrategy of (MDP, Formula, float)

    Examples
    --------
    Theorem 1's upper inequality holds for any policy, so it must hold on every instance
    (the lower one need not: do not assume it):

    >>> from hypothesis import given, settings
    >>> from stlverify.theorem import check_bound
    >>> @settings(max_examples=15, deadline=None)
    ... @given(instances(n_states=(1, 3), n_actions=(1, 2), max_bound=1))
    ... def test_upper_inequality(instance):
    ...     mdp, formula, beta = instance
    ...     check = check_bound(mdp, formula, beta)
    ...     assert check.pr_lse_min <= check.pr_lse_max <= check.pr_optimal + 1e-9
    ...     assert check.upper_holds
    >>> test_upper_inequality()
    """
    names = _check_variables(variables)
    numbers = sorted(set(_check_values(values)))
    if len(numbers) < 2:
        raise InvalidArgument(
            f"values: expected at least two distinct numbers, so that predicates split "
            f"states, got {values!r}"
        )
    if aligned not in (None, True, False):
        raise InvalidArgument(f"aligned: expected None, True or False, got {aligned!r}")
    if outer not in (None, "F", "G"):
        raise InvalidArgument(f"outer: expected None, 'F' or 'G', got {outer!r}")
    _check_count(max_subformulas, "max_subformulas", 1)
    _check_count(max_bound, "max_bound", 0)
    if aligned is False and max_bound < 1:
        raise InvalidArgument("aligned=False needs max_bound >= 1 (a misaligned [c,d] has d >= 1)")
    if isinstance(betas, str) or not isinstance(betas, Sequence) or not betas:
        raise InvalidArgument(f"betas: expected a non-empty sequence of numbers, got {betas!r}")
    if not all(
        isinstance(beta, int | float) and not isinstance(beta, bool) and 0 < beta < float("inf")
        for beta in betas
    ):
        raise InvalidArgument(f"betas: expected positive finite numbers, got {betas!r}")
    models = mdps(n_states, n_actions, names, sparsity, tuple(numbers), denominator)
    if formulas is None:
        thresholds = [(low + high) / 2 for low, high in itertools.pairwise(numbers)]
        formulas = _fragment_over(
            lambda _, choices: draw_state_formula(choices, names, thresholds, depth=1),
            aligned, outer, max_subformulas, max_bound,
        )
    elif not isinstance(formulas, st.SearchStrategy):
        raise InvalidArgument(f"formulas: expected a SearchStrategy, got {formulas!r}")
    return st.tuples(models, formulas, st.sampled_from(tuple(float(b) for b in betas)))
