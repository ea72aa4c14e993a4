"""One set of argument checks: counts, real numbers, β, probabilities, and seeds.

Each check returns the value in its canonical type (``int``, ``float``, a float array, a
``numpy.random.Generator``) or raises the project's error with an "expected X, got Y" message
naming the argument. The error class is :class:`~stlverify.errors.ArgumentError` unless the
caller passes its own (``error=LearningError``), so that a module keeps raising the class it
documents. Booleans are refused wherever a number is expected: ``True`` is an ``int`` to
Python, but never a sensible count or rate.

This module imports only numpy and :mod:`stlverify.errors`, so every layer may use it.

Examples
--------
>>> check_count(3, "episodes"), check_beta(50), check_probability(0.25, "epsilon")
(3, 50.0, 0.25)
>>> check_count(0, "episodes")
Traceback (most recent call last):
...
stlverify.errors.ArgumentError: episodes: expected a positive integer, got 0
>>> as_generator(7).random() == np.random.default_rng(7).random()
True
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from stlverify.errors import ArgumentError, StlVerifyError

__all__ = [
    "check_count",
    "check_real",
    "check_beta",
    "check_probability",
    "check_probabilities",
    "as_generator",
]

# What a "real number" is: Python's and numpy's integers and floats, not bool. This is what
# stlverify.solve.backward.check_beta accepts.
_REAL_TYPES = (int, float, np.integer, np.floating)


def _is_bool(value: object) -> bool:
    return isinstance(value, bool | np.bool_)


def _is_real(value: object) -> bool:
    return not _is_bool(value) and isinstance(value, _REAL_TYPES)


def check_count(
    value: object, what: str, *, least: int = 1, error: type[StlVerifyError] = ArgumentError
) -> int:
    """`value` as an ``int`` if it is an integer ``>= least`` (default 1: a positive count).

    Parameters
    ----------
    value : object
        The argument to check; Python or numpy integers, not bool.
    what : str
        Its name, for the message.
    least : int, optional
        The smallest value allowed (default 1).
    error : type, optional
        The exception class to raise (default :class:`~stlverify.errors.ArgumentError`).

    Returns
    -------
    int

    Raises
    ------
    StlVerifyError
        `error`, if `value` is not an integer or is below `least`.

    Examples
    --------
    >>> check_count(np.int64(5), "runs"), check_count(0, "seed", least=0)
    (5, 0)
    >>> check_count(2.0, "runs")
    Traceback (most recent call last):
    ...
    stlverify.errors.ArgumentError: runs: expected a positive integer, got 2.0
    """
    if _is_bool(value) or not isinstance(value, numbers.Integral) or value < least:
        wanted = "a positive integer" if least == 1 else f"an integer >= {least}"
        raise error(f"{what}: expected {wanted}, got {value!r}")
    return int(value)


def check_real(
    value: object, what: str, *, error: type[StlVerifyError] = ArgumentError
) -> float:
    """`value` as a ``float`` if it is a finite real number.

    Parameters
    ----------
    value : object
        Python or numpy integers and floats, not bool.
    what : str
        Its name, for the message.
    error : type, optional
        The exception class to raise.

    Returns
    -------
    float

    Raises
    ------
    StlVerifyError
        `error`, for anything else, NaN and infinities included.

    Examples
    --------
    >>> check_real(np.float32(0.5), "threshold")
    0.5
    >>> check_real(float("nan"), "threshold")
    Traceback (most recent call last):
    ...
    stlverify.errors.ArgumentError: threshold: expected a finite real number, got nan
    """
    if not _is_real(value) or not math.isfinite(value):
        raise error(f"{what}: expected a finite real number, got {value!r}")
    return float(value)


def check_beta(
    value: object, what: str = "beta", *, error: type[StlVerifyError] = ArgumentError
) -> float:
    """β, the log-sum-exp constant, as a ``float`` if it is a positive finite real number.

    The same rule as :func:`stlverify.solve.backward.check_beta` (docs/semantics.md,
    "Rewards and the count form": β > 0 and finite).

    Parameters
    ----------
    value : object
        Python or numpy integers and floats, not bool.
    what : str, optional
        Its name, for the message (default ``"beta"``).
    error : type, optional
        The exception class to raise.

    Returns
    -------
    float

    Raises
    ------
    StlVerifyError
        `error`, unless ``0 < value < inf``.

    Examples
    --------
    >>> check_beta(50), check_beta(np.float32(2.5))
    (50.0, 2.5)
    >>> check_beta(0)
    Traceback (most recent call last):
    ...
    stlverify.errors.ArgumentError: beta: expected a positive finite number, got 0
    """
    if not _is_real(value) or not (value > 0 and math.isfinite(value)):
        raise error(f"{what}: expected a positive finite number, got {value!r}")
    return float(value)


def check_probability(
    value: object,
    what: str,
    *,
    low_open: bool = False,
    high_open: bool = False,
    error: type[StlVerifyError] = ArgumentError,
) -> float:
    """`value` as a ``float`` if it lies in ``[0, 1]``, or the interval with open ends asked for.

    Parameters
    ----------
    value : object
        Python or numpy integers and floats, not bool.
    what : str
        Its name, for the message.
    low_open, high_open : bool, optional
        Exclude 0 (a learning rate, ``(0, 1]``), 1, or both (a confidence level, ``(0, 1)``).
    error : type, optional
        The exception class to raise.

    Returns
    -------
    float

    Raises
    ------
    StlVerifyError
        `error`, for a value outside the interval or not a real number (NaN included).

    Examples
    --------
    >>> check_probability(1, "epsilon"), check_probability(0.95, "confidence", low_open=True,
    ...                                                    high_open=True)
    (1.0, 0.95)
    >>> check_probability(0.0, "learning_rate", low_open=True)
    Traceback (most recent call last):
    ...
    stlverify.errors.ArgumentError: learning_rate: expected a number in (0, 1], got 0.0
    """
    inside = _is_real(value) and (
        (value > 0 if low_open else value >= 0) and (value < 1 if high_open else value <= 1)
    )
    if not inside:
        interval = f"{'(' if low_open else '['}0, 1{')' if high_open else ']'}"
        raise error(f"{what}: expected a number in {interval}, got {value!r}")
    return float(value)


def check_probabilities(
    values: Any, what: str, *, error: type[StlVerifyError] = ArgumentError
) -> np.ndarray:
    """`values` as a float64 array if every entry is a probability in ``[0, 1]``.

    Parameters
    ----------
    values : array_like of real numbers
        Any shape; booleans are refused.
    what : str
        Its name, for the message, which names the first bad entry (in C order).
    error : type, optional
        The exception class to raise.

    Returns
    -------
    numpy.ndarray of float64
        A new array of the same shape.

    Raises
    ------
    StlVerifyError
        `error`, for a non-numeric array or an entry outside ``[0, 1]`` (NaN included).

    Examples
    --------
    >>> check_probabilities([[0.5, 0.5], [1, 0]], "P").tolist()
    [[0.5, 0.5], [1.0, 0.0]]
    >>> check_probabilities([0.5, 1.5], "weights")
    Traceback (most recent call last):
    ...
    stlverify.errors.ArgumentError: weights: expected probabilities in [0, 1], got 1.5 at index 1
    """
    try:
        array = np.asarray(values)
    except (TypeError, ValueError):
        raise error(f"{what}: expected an array of probabilities, got {values!r}") from None
    if array.dtype.kind not in "iuf":
        raise error(
            f"{what}: expected an array of probabilities, got an array of {array.dtype}"
        )
    array = array.astype(np.float64)  # a copy, whatever the input
    bad = ~((array >= 0) & (array <= 1))
    if bad.any():
        first = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), array.shape))
        where = "" if array.ndim == 0 else f" at index {first[0] if len(first) == 1 else first}"
        raise error(
            f"{what}: expected probabilities in [0, 1], got {float(array[first])!r}{where}"
        )
    return array


def as_generator(
    seed: object, what: str = "seed", *, error: type[StlVerifyError] = ArgumentError
) -> np.random.Generator:
    """The one way a seed becomes a ``numpy.random.Generator``.

    Parameters
    ----------
    seed : None, int, numpy.random.SeedSequence or numpy.random.Generator
        A non-negative integer or a ``SeedSequence`` seeds a new generator
        (``numpy.random.default_rng``), the same numbers in every process; a ``Generator`` is
        returned as it is, so that its stream goes on; None draws fresh entropy from the
        operating system (not reproducible).
    what : str, optional
        Its name, for the message (default ``"seed"``).
    error : type, optional
        The exception class to raise.

    Returns
    -------
    numpy.random.Generator

    Raises
    ------
    StlVerifyError
        `error`, for a bool, a negative integer, a float, a legacy ``RandomState`` or anything
        else.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> as_generator(rng) is rng
    True
    >>> int(as_generator(np.int64(3)).integers(10)) == int(np.random.default_rng(3).integers(10))
    True
    >>> as_generator(-1)
    Traceback (most recent call last):
    ...
    stlverify.errors.ArgumentError: seed: expected None, a non-negative integer, a numpy \
SeedSequence or a numpy Generator, got -1
    """
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if not _is_bool(seed) and isinstance(seed, numbers.Integral) and seed >= 0:
        return np.random.default_rng(int(seed))
    raise error(
        f"{what}: expected None, a non-negative integer, a numpy SeedSequence or a numpy "
        f"Generator, got {seed!r}"
    )
