"""Random formulas of the paper's fragment, one generator for the search and the strategies.

The generator asks a source of choices for coin flips and integers, nothing else, so that the
same code draws from a NumPy generator (:class:`NumpyChoices`, used by
:func:`~stlverify.theorem.search.search_counterexamples`) and from Hypothesis (the strategies
:func:`~stlverify.strategies.fragment_formulas` and :func:`~stlverify.strategies.instances`,
which shrink through the same choices).

Examples
--------
>>> import numpy as np
>>> choices = NumpyChoices(np.random.default_rng(3))
>>> def state_formula():
...     return draw_state_formula(choices, ("x",), (0.5, 1.5), depth=1)
>>> spec = draw_fragment_formula(choices, state_formula, max_bound=2, max_subformulas=2)
>>> print(spec)
F[0,0] (F[0,1] (x < 0.5) | F[0,0] (x < 0.5))
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol

import numpy as np

from stlverify.stl.ast import Always, And, Eventually, Formula, Not, Or, Predicate

__all__ = [
    "Choices",
    "NumpyChoices",
    "draw_threshold_predicate",
    "draw_state_formula",
    "draw_and_or_tree",
    "draw_fragment_formula",
]


class Choices(Protocol):
    """A source of random choices: what the generator draws everything from."""

    def coin(self) -> bool:
        """A fair coin; its simpler side (where a shrinker should go) is True."""

    def integer(self, low: int, high: int) -> int:
        """An integer of ``low … high``, both included; `low` is the simpler end."""


class NumpyChoices:
    """Choices from a :class:`numpy.random.Generator`.

    Parameters
    ----------
    rng : numpy.random.Generator

    Examples
    --------
    >>> import numpy as np
    >>> choices = NumpyChoices(np.random.default_rng(0))
    >>> [choices.integer(1, 3) for _ in range(5)], choices.coin()
    ([3, 2, 2, 1, 1], True)
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def coin(self) -> bool:
        """``rng.random() < 0.5``."""
        return bool(self.rng.random() < 0.5)

    def integer(self, low: int, high: int) -> int:
        """``rng.integers(low, high + 1)``."""
        return int(self.rng.integers(low, high + 1))


def draw_threshold_predicate(
    choices: Choices, variables: Sequence[str], thresholds: Sequence[float]
) -> Predicate:
    """``v > θ`` or ``v < θ``, the variable from `variables`, θ from `thresholds`.

    Examples
    --------
    >>> import numpy as np
    >>> print(draw_threshold_predicate(NumpyChoices(np.random.default_rng(1)), "xy", (0.5,)))
    x < 0.5
    """
    name = variables[choices.integer(0, len(variables) - 1)]
    op = ">" if choices.coin() else "<"
    bound = thresholds[choices.integer(0, len(thresholds) - 1)]
    return Predicate.of({name: 1.0}, op, bound)


def draw_state_formula(
    choices: Choices, variables: Sequence[str], thresholds: Sequence[float], depth: int
) -> Formula:
    """A state formula: threshold predicates under at most `depth` nested ``!``, ``&``, ``|``.

    Each level is a predicate (the coin's simple side) or one of the three connectives.

    Examples
    --------
    >>> import numpy as np
    >>> choices = NumpyChoices(np.random.default_rng(4))
    >>> print(draw_state_formula(choices, ("x", "y"), (0.5, 1.5), depth=2))
    y < 0.5 & x < 0.5 | y < 1.5
    """
    if depth == 0 or choices.coin():
        return draw_threshold_predicate(choices, variables, thresholds)
    kind = choices.integer(0, 2)
    if kind == 0:
        return Not(draw_state_formula(choices, variables, thresholds, depth - 1))
    left = draw_state_formula(choices, variables, thresholds, depth - 1)
    right = draw_state_formula(choices, variables, thresholds, depth - 1)
    return And(left, right) if kind == 1 else Or(left, right)


def draw_and_or_tree(choices: Choices, parts: Sequence[Formula]) -> Formula:
    """A random binary tree of ``&`` and ``|`` over `parts`, kept in their order.

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.stl.parse import parse
    >>> parts = [parse("F[0,1] x > 0"), parse("G[0,1] y > 0"), parse("F[0,2] z > 0")]
    >>> print(draw_and_or_tree(NumpyChoices(np.random.default_rng(2)), parts))
    (F[0,1] (x > 0) | G[0,1] (y > 0)) & F[0,2] (z > 0)
    """
    if len(parts) == 1:
        return parts[0]
    split = choices.integer(1, len(parts) - 1)
    node = And if choices.coin() else Or
    return node(draw_and_or_tree(choices, parts[:split]), draw_and_or_tree(choices, parts[split:]))


def draw_fragment_formula(
    choices: Choices,
    state_formula: Callable[[], Formula],
    *,
    max_bound: int,
    max_subformulas: int,
    outer: str | None = None,
    aligned: bool | None = None,
    from_zero: bool = False,
    max_windows: int | None = None,
) -> Formula:
    """``Φ = F[a,b] φ`` or ``G[a,b] φ``, φ an ``&``/``|`` tree of ``F[c,d] ϕ`` and ``G[c,d] ϕ``.

    The draw, in order: Φ's operator (unless `outer` fixes it), ``b`` then ``a``; whether the
    sub-formulae are aligned (unless `aligned` fixes it); the inner horizon ``H = max d``;
    the number of sub-formulae; their intervals — all ``[0, H]`` when aligned, else each
    ``d`` in ``0 … H`` and ``c`` in ``0 … d``, one widened to reach ``H``, and one moved if
    the draw came out aligned by chance; then each sub-formula's operator and its state
    formula ϕ from `state_formula`; then the tree.

    Parameters
    ----------
    choices : Choices
    state_formula : callable
        Draws one ϕ (it may use `choices` too).
    max_bound : int
        Largest interval end, for ``[a, b]`` and every ``[c, d]``.
    max_subformulas : int
        Most sub-formulae.
    outer : {"F", "G"} or None
        Φ's operator, or None to draw it.
    aligned : bool or None
        True: every sub-formula is ``[0, H]``; False: at least one is not; None: draw it. A
        formula is always aligned when ``max_bound`` is 0, or when `from_zero` allows only one
        sub-formula.
    from_zero : bool
        Intervals ``[0, b]`` and ``[0, d]`` only (the theorem's own hypothesis); a misaligned
        formula then has at least two sub-formulae.
    max_windows : int, optional
        At most this many windows ``b − a + 1``.

    Returns
    -------
    Formula

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.stl.fragment import decompose
    >>> choices = NumpyChoices(np.random.default_rng(7))
    >>> spec = draw_fragment_formula(
    ...     choices, lambda: draw_state_formula(choices, ("x",), (0.5,), 0),
    ...     max_bound=3, max_subformulas=3, outer="G", aligned=False, from_zero=True)
    >>> print(spec)
    G[0,3] (F[0,2] (x < 0.5) & (F[0,1] (x < 0.5) & G[0,2] (x > 0.5)))
    >>> decompose(spec).is_aligned
    False
    """
    outer = outer or ("F" if choices.coin() else "G")
    most = max_bound
    if max_windows is not None and from_zero:
        most = min(most, max_windows - 1)
    b = choices.integer(0, most)
    if from_zero:
        a = 0
    else:
        least = 0 if max_windows is None else max(0, b - max_windows + 1)
        a = choices.integer(least, b)
    aligned = aligned if aligned is not None else choices.coin()
    if max_bound == 0 or (from_zero and max_subformulas < 2):
        aligned = True
    H = choices.integer(0 if aligned else 1, max_bound)
    count = choices.integer(1 if aligned or not from_zero else 2, max_subformulas)
    if aligned:
        intervals = [(0, H)] * count
    else:
        intervals = []
        for _ in range(count):
            d = choices.integer(0, H)
            intervals.append((0 if from_zero else choices.integer(0, d), d))
        widest = choices.integer(0, count - 1)
        intervals[widest] = (intervals[widest][0], H)  # H really is the inner horizon
        if all(interval == (0, H) for interval in intervals):  # drawn aligned by chance
            if from_zero:
                other = (widest + 1) % count
                intervals[other] = (0, choices.integer(0, H - 1))
            else:
                intervals[widest] = (choices.integer(1, H), H)
    operators = {"F": Eventually, "G": Always}
    parts = []
    for c, d in intervals:
        operator = operators["F" if choices.coin() else "G"]
        parts.append(operator(c, d, state_formula()))
    return operators[outer](a, b, draw_and_or_tree(choices, parts))
