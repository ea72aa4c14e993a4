"""Boolean semantics and quantitative robustness of discrete-time STL on sampled signals."""

from __future__ import annotations

import numbers
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from stlverify.errors import FormulaError, SignalError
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
    format_number,
    horizon,
)

__all__ = [
    "robustness",
    "satisfies",
    "robustness_trace",
    "satisfaction_trace",
    "evaluate_state_formula",
    "check_signal",
]


# ---------------------------------------------------------------------------------------------
# Input checking


def check_signal(
    signal: Mapping[str, object], variables: Iterable[str] = ()
) -> tuple[dict[str, np.ndarray], int]:
    """Validate a signal and return its samples as float64 arrays and its length.

    Every entry of `signal` is checked, not only those in `variables`: a signal is a set of
    equal-length, 1-D, finite, real-valued sample arrays, and a malformed entry is almost
    always a mistake worth reporting.

    Parameters
    ----------
    signal : mapping of str to array_like
        Variable name -> samples, shape ``(N,)`` each.
    variables : iterable of str, optional
        Names that must be present (typically ``formula.variables()``).

    Returns
    -------
    values : dict of str to ndarray
        The same names mapped to float64 arrays of shape ``(N,)`` (no copy where the input
        already is one; do not modify them).
    n_samples : int
        The common length N.

    Raises
    ------
    SignalError
        If `signal` is not a mapping or has no entries, lacks one of `variables`, or has an
        entry that is not 1-D, is empty, is not numeric, holds NaN or infinity (the message
        names the variable and the first bad sample), or if the entries' lengths differ.

    Examples
    --------
    >>> values, n = check_signal({"x": [0, 1, 2], "y": [0.5, 0.5, 0.5]}, ["x"])
    >>> n, values["x"].dtype
    (3, dtype('float64'))
    >>> check_signal({"x": [0.0, float("nan")]})
    Traceback (most recent call last):
    ...
    stlverify.errors.SignalError: variable 'x': sample 1 is nan, expected a finite number
    """
    if not isinstance(signal, Mapping):
        raise SignalError(
            "expected a signal: a mapping from variable names to 1-D arrays, "
            f"got {type(signal).__name__}"
        )
    available = ", ".join(repr(name) for name in signal) or "none"
    for name in sorted(set(variables)):
        if name not in signal:
            raise SignalError(
                f"signal has no variable {name!r}, which the formula reads; "
                f"available: {available}"
            )
    if not signal:
        raise SignalError(
            "signal has no variables, so it has no samples; expected e.g. {'x': [...]}"
        )
    values = {name: _samples(name, raw) for name, raw in signal.items()}
    lengths = {name: len(samples) for name, samples in values.items()}
    if len(set(lengths.values())) > 1:
        listing = ", ".join(f"{name!r} has {length}" for name, length in lengths.items())
        raise SignalError(f"signal variables have unequal lengths: {listing} samples")
    return values, next(iter(lengths.values()))


def _samples(name: str, raw: object) -> np.ndarray:
    try:
        array = np.asarray(raw)
    except (TypeError, ValueError) as error:  # ragged nested sequences
        raise SignalError(f"variable {name!r}: expected a 1-D array of numbers ({error})") from None
    if array.ndim != 1:
        raise SignalError(f"variable {name!r}: expected a 1-D array, got shape {array.shape}")
    if array.size == 0:
        raise SignalError(f"variable {name!r}: expected at least one sample, got an empty array")
    if array.dtype.kind == "O":
        for index, value in enumerate(array):
            if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
                raise SignalError(
                    f"variable {name!r}: sample {index} is {value!r}, expected a real number"
                )
    elif array.dtype.kind not in "iuf":
        raise SignalError(
            f"variable {name!r}: expected real numbers, got dtype {array.dtype} "
            f"(sample 0 is {array[0]!r})"
        )
    array = array.astype(np.float64, copy=False)
    bad = ~np.isfinite(array)
    if bad.any():
        index = int(np.argmax(bad))
        raise SignalError(
            f"variable {name!r}: sample {index} is {array[index]}, expected a finite number"
        )
    return array


def _check_formula(formula: object) -> Formula:
    if not isinstance(formula, Formula):
        raise FormulaError(
            f"expected a Formula, got {formula!r}; build one with stlverify.parse(text)"
        )
    return formula


def _check_time(t: object) -> int:
    if isinstance(t, bool | np.bool_) or not isinstance(t, int | np.integer) or t < 0:
        raise SignalError(f"t: expected a non-negative integer time step, got {t!r}")
    return int(t)


def _prepare(
    formula: object, signal: Mapping[str, object], t: object
) -> tuple[Formula, dict[str, np.ndarray], int]:
    """Check all inputs; return the formula, the samples, and the number of valid times."""
    formula = _check_formula(formula)
    t = _check_time(t)
    values, n_samples = check_signal(signal, formula.variables())
    hrz = horizon(formula)
    needed = t + hrz + 1
    if n_samples < needed:
        raise SignalError(
            f"trace has {n_samples} samples; {formula} at t={t} needs at least "
            f"t+hrz+1 = {t}+{hrz}+1 = {needed}"
        )
    return formula, values, n_samples - hrz


# ---------------------------------------------------------------------------------------------
# One recursive evaluator, two algebras (robustness: min/max/negation; Boolean: and/or/not)


@dataclass(frozen=True)
class _Algebra:
    atom: Callable[[np.ndarray, str, float], np.ndarray]  # (expression, op, bound) -> values
    negate: Callable[[np.ndarray], np.ndarray]
    meet: Callable[..., np.ndarray]  # elementwise min / and
    join: Callable[..., np.ndarray]  # elementwise max / or
    top: float | bool  # neutral element of meet (the empty min)
    bottom: float | bool  # neutral element of join
    dtype: type
    # (x, a, b, n) -> y with y[t] = join / meet of x[t+a .. t+b] for t < n; len(x) >= n + b
    window_join: Callable[[np.ndarray, int, int, int], np.ndarray]
    window_meet: Callable[[np.ndarray, int, int, int], np.ndarray]


def _filtered_window(filter_name: str) -> Callable[[np.ndarray, int, int, int], np.ndarray]:
    def window(x: np.ndarray, a: int, b: int, n: int) -> np.ndarray:
        import scipy.ndimage  # on first use: ~0.1 s that `stlverify solve` does not need

        filter1d = getattr(scipy.ndimage, filter_name)
        # A size-w filter at origin 0 puts x[j - w//2 : j - w//2 + w] at output j (checked in
        # the tests), so output t + a + w//2 is the window [t+a, t+b]. Those windows lie
        # inside x, so the boundary mode never matters. O(len(x)) regardless of w.
        width = b - a + 1
        start = a + width // 2
        return filter1d(x, size=width, mode="nearest")[start : start + n]

    return window


def _counted_window(full: bool) -> Callable[[np.ndarray, int, int, int], np.ndarray]:
    def window(x: np.ndarray, a: int, b: int, n: int) -> np.ndarray:
        # Number of true samples in [t+a, t+b] from prefix counts: exact and O(len(x)).
        counts = np.concatenate(([0], np.cumsum(x, dtype=np.int64)))
        inside = counts[b + 1 : b + 1 + n] - counts[a : a + n]
        return inside == b - a + 1 if full else inside > 0

    return window


_COMPARE = {"<": np.less, "<=": np.less_equal, ">": np.greater, ">=": np.greater_equal,
            "==": np.equal, "!=": np.not_equal}


def _predicate_robustness(expression: np.ndarray, op: str, bound: float) -> np.ndarray:
    if op == "==":  # RTAMT's equality: -|e - c|, 0 exactly where it holds
        return 0.0 - np.abs(expression - bound)  # 0.0, not -0.0, where it holds
    if op == "!=":
        return np.abs(expression - bound)
    return expression - bound if op in (">", ">=") else bound - expression


def _predicate_truth(expression: np.ndarray, op: str, bound: float) -> np.ndarray:
    return _COMPARE[op](expression, bound)


_ROBUSTNESS = _Algebra(
    atom=_predicate_robustness,
    negate=np.negative,
    meet=np.minimum,
    join=np.maximum,
    top=np.inf,
    bottom=-np.inf,
    dtype=np.float64,
    window_join=_filtered_window("maximum_filter1d"),
    window_meet=_filtered_window("minimum_filter1d"),
)

_BOOLEAN = _Algebra(
    atom=_predicate_truth,
    negate=np.logical_not,
    meet=np.logical_and,
    join=np.logical_or,
    top=True,
    bottom=False,
    dtype=np.bool_,
    window_join=_counted_window(full=False),
    window_meet=_counted_window(full=True),
)


def _expression(predicate: Predicate, values: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    """``sum_i c_i * x_i`` at times 0..n-1, accumulated in the order of ``predicate.terms``."""
    total = np.zeros(n)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported just below
        for name, coefficient in predicate.terms:
            total = total + coefficient * values[name][:n]
    overflow = ~np.isfinite(total)
    if overflow.any():
        index = int(np.argmax(overflow))
        raise SignalError(
            f"predicate {predicate}: the expression overflows float64 at sample {index}"
        )
    return total


def _boolean_signal(proposition: Proposition, values: Mapping[str, np.ndarray],
                    n: int) -> np.ndarray:
    """The 0/1 samples of a Boolean atom's signal at times 0..n-1, checked to be 0 or 1."""
    samples = values[proposition.name][:n]
    bad = (samples != 0.0) & (samples != 1.0)
    if bad.any():
        index = int(np.argmax(bad))
        raise SignalError(
            f"{proposition.name!r} is read as a Boolean atom (a label or Boolean variable), so "
            f"its signal must be 0 or 1, but at sample (or model state) {index} it is "
            f"{format_number(samples[index])}; compare it explicitly instead, e.g. "
            f"{proposition.name} > 0.5 or {proposition.name} = {format_number(samples[index])}"
        )
    return samples


def _atom(formula: Predicate, values: Mapping[str, np.ndarray], n: int,
          algebra: _Algebra) -> np.ndarray:
    match formula:
        case Constant():
            # the neutral elements: +inf / -inf in robustness, True / False as verdicts
            value = algebra.top if formula.value else algebra.bottom
            return np.full(n, value, dtype=algebra.dtype)
        case Proposition():
            return algebra.atom(_boolean_signal(formula, values, n), formula.op, formula.bound)
    return algebra.atom(_expression(formula, values, n), formula.op, formula.bound)


def _evaluate(
    formula: Formula, values: Mapping[str, np.ndarray], n: int, algebra: _Algebra
) -> np.ndarray:
    """The formula's value at times 0..n-1; the caller guarantees ``n + hrz(formula) <= N``.

    Each child is evaluated over exactly the times its parent reads, so a child with a smaller
    horizon than its sibling is simply evaluated on a shorter stretch than the data allows.
    """
    match formula:
        case Predicate():
            return _atom(formula, values, n, algebra)
        case Not(operand):
            return algebra.negate(_evaluate(operand, values, n, algebra))
        case And(left, right):
            return algebra.meet(
                _evaluate(left, values, n, algebra), _evaluate(right, values, n, algebra)
            )
        case Or(left, right):
            return algebra.join(
                _evaluate(left, values, n, algebra), _evaluate(right, values, n, algebra)
            )
        case Implies(left, right):
            return algebra.join(
                algebra.negate(_evaluate(left, values, n, algebra)),
                _evaluate(right, values, n, algebra),
            )
        case Eventually(a, b, operand):
            return algebra.window_join(_evaluate(operand, values, n + b, algebra), a, b, n)
        case Always(a, b, operand):
            return algebra.window_meet(_evaluate(operand, values, n + b, algebra), a, b, n)
        case Until(a, b, left, right):
            # join over t' = t+k, k in [a, b], of meet(right(t'), meet of left over [t, t'));
            # `before` carries the meet of left over [t, t+k). A loop over the b+1 offsets
            # of the interval, each step vectorised over all n times.
            left_values = _evaluate(left, values, n + b, algebra)
            right_values = _evaluate(right, values, n + b, algebra)
            result = np.full(n, algebra.bottom, dtype=algebra.dtype)
            before = np.full(n, algebra.top, dtype=algebra.dtype)
            for k in range(b + 1):
                if k >= a:
                    result = algebra.join(result, algebra.meet(right_values[k : k + n], before))
                before = algebra.meet(before, left_values[k : k + n])
            return result
    raise FormulaError(f"expected a Formula node, got {formula!r}")


# ---------------------------------------------------------------------------------------------
# Public API


def robustness_trace(formula: Formula, signal: Mapping[str, object]) -> np.ndarray:
    """Robustness of `formula` at every time the signal defines it.

    Robustness is the standard quantitative semantics (as in RTAMT and stlpy): for a predicate
    ``e > c`` or ``e >= c`` it is ``e - c``, for ``e < c`` or ``e <= c`` it is ``c - e``;
    ``!`` negates, ``&`` is min, ``|`` is max, ``a -> b`` is ``max(-a, b)``; ``F[a,b]`` is the
    max and ``G[a,b]`` the min over ``[t+a, t+b]``; ``l U[a,b] r`` is the max over
    ``t'`` in ``[t+a, t+b]`` of ``min(r(t'), min of l over [t, t'))`` (the empty min is +inf).

    Parameters
    ----------
    formula : Formula
        Any discrete-time STL formula.
    signal : mapping of str to array_like
        Variable name -> samples, equal-length 1-D arrays of shape ``(N,)``.

    Returns
    -------
    ndarray of float64, shape ``(N - hrz(formula),)``
        Entry t is the robustness at time t, for t = 0 … N−1−hrz.

    Raises
    ------
    SignalError
        For a malformed signal (see :func:`check_signal`), or if ``N < hrz(formula) + 1``.
    FormulaError
        If `formula` is not a :class:`~stlverify.stl.ast.Formula`.

    Notes
    -----
    The predicate expression ``e`` is accumulated in float64 term by term, in the order of
    ``Predicate.terms`` (sorted by variable name), starting from 0; then ``e - c`` or ``c - e``
    is taken. Every other step is a min, max or negation, which are exact, so the result is
    bit-for-bit what that recurrence gives, and its sign agrees with :func:`satisfaction_trace`
    wherever it is not 0. A predicate whose expression overflows float64 raises
    :class:`SignalError`.

    Examples
    --------
    >>> from stlverify.stl.ast import Eventually, Predicate
    >>> spec = Eventually(0, 2, Predicate.of({"x": 1}, ">", 1))
    >>> robustness_trace(spec, {"x": [0.0, 3.0, 1.0, -1.0, 2.5]})
    array([2. , 2. , 1.5])
    """
    formula, values, n = _prepare(formula, signal, 0)
    return _evaluate(formula, values, n, _ROBUSTNESS)


def satisfaction_trace(formula: Formula, signal: Mapping[str, object]) -> np.ndarray:
    """Boolean verdict of `formula` at every time the signal defines it.

    Predicates are decided by the comparison itself (``e < c`` is false at ``e == c``), never
    by the sign of the robustness; the connectives and operators are the Boolean versions of
    those in :func:`robustness_trace` (any / all over the window; until with `left` required
    on ``[t, t')``).

    Parameters
    ----------
    formula : Formula
        Any discrete-time STL formula.
    signal : mapping of str to array_like
        Variable name -> samples, equal-length 1-D arrays of shape ``(N,)``.

    Returns
    -------
    ndarray of bool, shape ``(N - hrz(formula),)``
        Entry t is whether the signal satisfies `formula` at time t.

    Raises
    ------
    SignalError
        For a malformed signal (see :func:`check_signal`), or if ``N < hrz(formula) + 1``.
    FormulaError
        If `formula` is not a :class:`~stlverify.stl.ast.Formula`.

    Examples
    --------
    >>> from stlverify.stl.ast import Always, Predicate
    >>> spec = Always(0, 1, Predicate.of({"x": 1}, ">=", 1))
    >>> satisfaction_trace(spec, {"x": [1.0, 1.0, 0.0, 2.0]})
    array([ True, False, False])
    """
    formula, values, n = _prepare(formula, signal, 0)
    return _evaluate(formula, values, n, _BOOLEAN)


def robustness(formula: Formula, signal: Mapping[str, object], t: int = 0) -> float:
    """Robustness of `formula` on `signal` at time `t` (see :func:`robustness_trace`).

    Parameters
    ----------
    formula : Formula
        Any discrete-time STL formula.
    signal : mapping of str to array_like
        Variable name -> samples, equal-length 1-D arrays of shape ``(N,)``.
    t : int, default 0
        The time step, ``0 <= t <= N - 1 - hrz(formula)``.

    Returns
    -------
    float
        Positive means satisfied, negative violated; 0 is a boundary case that
        :func:`satisfies` decides. Equality ``e == c`` has robustness ``−|e − c|`` (0 where it
        holds), ``e != c`` ``|e − c|`` (0 where it fails), both as in RTAMT; a Boolean atom
        ``b − 1/2`` (never 0); ``true`` and ``false`` ``+inf`` and ``-inf`` (docs/stl.md,
        "Semantics").

    Raises
    ------
    SignalError
        For a malformed signal, a `t` that is not a non-negative integer, or a trace shorter
        than ``t + hrz(formula) + 1`` samples.
    FormulaError
        If `formula` is not a :class:`~stlverify.stl.ast.Formula`.

    Examples
    --------
    >>> from stlverify.stl.ast import Eventually, Predicate
    >>> spec = Eventually(0, 2, Predicate.of({"x": 1}, ">", 1))
    >>> robustness(spec, {"x": [0.0, 3.0, 1.0, -1.0]})
    2.0
    >>> robustness(spec, {"x": [0.0, 3.0, 1.0, -1.0]}, t=1)
    2.0
    >>> from stlverify.stl.parse import parse
    >>> robustness(parse("F[0,2] (x = 1) & !crashed"), {"x": [0, 3, 1.5], "crashed": [0, 0, 1]})
    -0.5
    >>> robustness(spec, {"x": [0.0, 3.0, 1.0, -1.0]}, t=2)  # doctest: +NORMALIZE_WHITESPACE
    Traceback (most recent call last):
    ...
    stlverify.errors.SignalError: trace has 4 samples; F[0,2] (x > 1) at t=2 needs at least
    t+hrz+1 = 2+2+1 = 5
    """
    formula, values, _ = _prepare(formula, signal, t)
    # Times 0..t only: the trace prefix the answer needs (checking the signal is O(N) anyway).
    return float(_evaluate(formula, values, int(t) + 1, _ROBUSTNESS)[-1])


def satisfies(formula: Formula, signal: Mapping[str, object], t: int = 0) -> bool:
    """Whether `signal` satisfies `formula` at time `t` (see :func:`satisfaction_trace`).

    Parameters
    ----------
    formula : Formula
        Any discrete-time STL formula.
    signal : mapping of str to array_like
        Variable name -> samples, equal-length 1-D arrays of shape ``(N,)``.
    t : int, default 0
        The time step, ``0 <= t <= N - 1 - hrz(formula)``.

    Returns
    -------
    bool

    Raises
    ------
    SignalError
        For a malformed signal, a `t` that is not a non-negative integer, or a trace shorter
        than ``t + hrz(formula) + 1`` samples.
    FormulaError
        If `formula` is not a :class:`~stlverify.stl.ast.Formula`.

    Examples
    --------
    Strict and non-strict comparisons differ at equality, where the robustness is 0:

    >>> from stlverify.stl.ast import Predicate
    >>> satisfies(Predicate.of({"x": 1}, "<", 2), {"x": [2.0]})
    False
    >>> satisfies(Predicate.of({"x": 1}, "<=", 2), {"x": [2.0]})
    True
    """
    formula, values, _ = _prepare(formula, signal, t)
    return bool(_evaluate(formula, values, int(t) + 1, _BOOLEAN)[-1])


def evaluate_state_formula(formula: Formula, signal: Mapping[str, object]) -> np.ndarray:
    """Truth of a formula without temporal operators at every sample.

    This is how a state formula is labelled on the states of an MDP: pass the valuations as
    the signal (one "sample" per state).

    Parameters
    ----------
    formula : Formula
        Predicates combined with ``!``, ``&``, ``|`` and ``->`` only.
    signal : mapping of str to array_like
        Variable name -> values, equal-length 1-D arrays of shape ``(N,)``.

    Returns
    -------
    ndarray of bool, shape ``(N,)``
        Entry i is whether sample i satisfies `formula`.

    Raises
    ------
    FormulaError
        If `formula` contains ``F``, ``G`` or ``U`` (the message names that node), or is not a
        :class:`~stlverify.stl.ast.Formula`.
    SignalError
        For a malformed signal (see :func:`check_signal`).

    Examples
    --------
    >>> from stlverify.stl.ast import Predicate
    >>> region = Predicate.of({"x": 1}, ">", 4) & Predicate.of({"y": 1}, ">", 4)
    >>> evaluate_state_formula(region, {"x": [4.5, 4.5, 0.5], "y": [4.5, 4.0, 4.5]})
    array([ True, False, False])
    """
    formula = _check_formula(formula)
    for node in formula.walk():
        match node:
            case Eventually() | Always() | Until():
                raise FormulaError(
                    f"expected a state formula (predicates with !, &, |, ->), got the temporal "
                    f"operator {node} in {formula}"
                )
    values, n_samples = check_signal(signal, formula.variables())
    return _evaluate(formula, values, n_samples, _BOOLEAN)
