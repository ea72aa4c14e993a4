"""Per-episode schedules for the learning rate α_k and the exploration rate ε_k, k = 1 … N.

A schedule is a small frozen dataclass whose :meth:`~Schedule.values` gives all N values at
once, vectorised. The paper's learning rate ``α_k = 0.95^k`` (§5) is ``Exponential(0.95)``.

Examples
--------
>>> Exponential(0.95).values(3).round(6).tolist()
[0.95, 0.9025, 0.857375]
>>> Linear(1.0, 0.0).values(5).tolist()
[1.0, 0.75, 0.5, 0.25, 0.0]
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlverify.errors import ScheduleError

__all__ = [
    "ScheduleError",
    "Schedule",
    "Constant",
    "Exponential",
    "Power",
    "Linear",
    "as_schedule",
    "learning_rates",
    "exploration_rates",
    "schedule_spec",
    "schedule_from_spec",
]


def _real(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScheduleError(f"{what}: expected a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ScheduleError(f"{what}: expected a finite number, got {value!r}")
    return value


def _episodes(episodes: object) -> int:
    if isinstance(episodes, bool) or not isinstance(episodes, numbers.Integral):
        raise ScheduleError(f"episodes: expected a non-negative integer, got {episodes!r}")
    if episodes < 0:
        raise ScheduleError(f"episodes: expected a non-negative integer, got {episodes}")
    return int(episodes)


class Schedule:
    """A sequence of per-episode values; subclasses say how value k is computed."""

    def values(self, episodes: int) -> np.ndarray:  # pragma: no cover - abstract
        """Values for episodes ``k = 1 … episodes``, shape ``(episodes,)``, float64."""
        raise NotImplementedError

    @property
    def positive(self) -> bool:  # pragma: no cover - abstract
        """Whether every value is positive in exact arithmetic (floats may underflow to 0)."""
        raise NotImplementedError


@dataclass(frozen=True)
class Constant(Schedule):
    """The same value in every episode.

    Examples
    --------
    >>> Constant(0.1).values(3).tolist()
    [0.1, 0.1, 0.1]
    """

    value: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _real(self.value, "Constant value"))

    def values(self, episodes: int) -> np.ndarray:
        """``value`` for each of the episodes, shape ``(episodes,)``."""
        return np.full(_episodes(episodes), self.value)

    @property
    def positive(self) -> bool:
        """Whether `value` is positive."""
        return self.value > 0


@dataclass(frozen=True)
class Exponential(Schedule):
    """``value_k = scale · base^k``, k = 1 … N; the paper's α_k = 0.95^k is Exponential(0.95).

    Parameters
    ----------
    base : float
        Positive; below 1 for a decaying schedule.
    scale : float
        Positive, default 1.

    Examples
    --------
    >>> Exponential(0.5, scale=0.8).values(3).tolist()
    [0.4, 0.2, 0.1]
    """

    base: float
    scale: float = 1.0

    def __post_init__(self) -> None:
        base = _real(self.base, "Exponential base")
        scale = _real(self.scale, "Exponential scale")
        if base <= 0:
            raise ScheduleError(f"Exponential base: expected a positive number, got {base!r}")
        if scale <= 0:
            raise ScheduleError(f"Exponential scale: expected a positive number, got {scale!r}")
        object.__setattr__(self, "base", base)
        object.__setattr__(self, "scale", scale)

    def values(self, episodes: int) -> np.ndarray:
        """``scale · base^k`` for ``k = 1 … episodes``; late values of a decay underflow to 0."""
        k = np.arange(1, _episodes(episodes) + 1, dtype=np.float64)
        with np.errstate(under="ignore", over="ignore"):
            return self.scale * np.power(self.base, k)

    @property
    def positive(self) -> bool:
        """Always: `base` and `scale` are positive."""
        return True


@dataclass(frozen=True)
class Power(Schedule):
    """``value_k = scale / k^ω``, k = 1 … N (ω ∈ (1/2, 1] meets Robbins–Monro's conditions).

    Parameters
    ----------
    omega : float
        Non-negative exponent ω.
    scale : float
        Positive, default 1.

    Examples
    --------
    >>> Power(1.0).values(4).tolist()
    [1.0, 0.5, 0.3333333333333333, 0.25]
    """

    omega: float
    scale: float = 1.0

    def __post_init__(self) -> None:
        omega = _real(self.omega, "Power omega")
        scale = _real(self.scale, "Power scale")
        if omega < 0:
            raise ScheduleError(f"Power omega: expected a non-negative number, got {omega!r}")
        if scale <= 0:
            raise ScheduleError(f"Power scale: expected a positive number, got {scale!r}")
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "scale", scale)

    def values(self, episodes: int) -> np.ndarray:
        """``scale / k^omega`` for ``k = 1 … episodes``."""
        k = np.arange(1, _episodes(episodes) + 1, dtype=np.float64)
        with np.errstate(under="ignore"):
            return self.scale / np.power(k, self.omega)

    @property
    def positive(self) -> bool:
        """Always: `scale` is positive."""
        return True


@dataclass(frozen=True)
class Linear(Schedule):
    """From `start` in the first episode to `end` in the last, linearly.

    A run of one episode uses `start`.

    Examples
    --------
    >>> Linear(0.5, 0.1).values(3).tolist()
    [0.5, 0.3, 0.1]
    """

    start: float
    end: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", _real(self.start, "Linear start"))
        object.__setattr__(self, "end", _real(self.end, "Linear end"))

    def values(self, episodes: int) -> np.ndarray:
        """``start + (end − start) · (k − 1) / (episodes − 1)`` for ``k = 1 … episodes``."""
        return np.linspace(self.start, self.end, _episodes(episodes))

    @property
    def positive(self) -> bool:
        """Whether both ends are positive."""
        return self.start > 0 and self.end > 0


def as_schedule(value: float | Schedule, what: str = "schedule") -> Schedule:
    """A schedule from a number (a :class:`Constant`) or a schedule (returned as it is).

    Raises
    ------
    ScheduleError
        If `value` is neither.

    Examples
    --------
    >>> as_schedule(0.25)
    Constant(value=0.25)
    >>> as_schedule(Exponential(0.95))
    Exponential(base=0.95, scale=1.0)
    """
    if isinstance(value, Schedule):
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScheduleError(f"{what}: expected a number or a schedule, got {value!r}")
    return Constant(value)


def learning_rates(schedule: float | Schedule, episodes: int) -> np.ndarray:
    """The learning rates α_1 … α_N of a schedule, checked to lie in (0, 1] (paper eq. (5)).

    Values that a positive schedule (:class:`Exponential`, :class:`Power`) underflows to 0
    late in a long run are accepted: they are positive, only not representable.

    Raises
    ------
    ScheduleError
        Naming the first value outside (0, 1] and its episode.

    Examples
    --------
    >>> learning_rates(0.5, 2).tolist()
    [0.5, 0.5]
    >>> learning_rates(Exponential(0.95, scale=2.0), 3)
    Traceback (most recent call last):
    ...
    stlverify.errors.ScheduleError: learning_rate: expected values in (0, 1], got 1.9 ...
    """
    schedule = as_schedule(schedule, "learning_rate")
    values = schedule.values(episodes)
    bad = np.flatnonzero(~((values > 0) | (schedule.positive & (values == 0))) | (values > 1))
    if len(bad):
        raise ScheduleError(
            f"learning_rate: expected values in (0, 1], got {float(values[bad[0]])!r} in episode "
            f"{bad[0] + 1} ({schedule!r})"
        )
    return values


def exploration_rates(schedule: float | Schedule, episodes: int) -> np.ndarray:
    """The exploration rates ε_1 … ε_N of a schedule, checked to lie in [0, 1].

    Raises
    ------
    ScheduleError
        Naming the first value outside [0, 1] and its episode.

    Examples
    --------
    >>> exploration_rates(Linear(1.0, 0.0), 3).tolist()
    [1.0, 0.5, 0.0]
    >>> exploration_rates(1.5, 2)
    Traceback (most recent call last):
    ...
    stlverify.errors.ScheduleError: epsilon: expected values in [0, 1], got 1.5 ...
    """
    schedule = as_schedule(schedule, "epsilon")
    values = schedule.values(episodes)
    bad = np.flatnonzero(~((values >= 0) & (values <= 1)))
    if len(bad):
        raise ScheduleError(
            f"epsilon: expected values in [0, 1], got {float(values[bad[0]])!r} in episode "
            f"{bad[0] + 1} ({schedule!r})"
        )
    return values


# ---------------------------------------------------------------------------------------------
# Schedules as plain data: what a journal or a JSON file holds

#: Schedule kinds of a serialised schedule spec, and their classes.
_SCHEDULE_KINDS: dict[str, type[Schedule]] = {
    "constant": Constant,
    "exponential": Exponential,
    "power": Power,
    "linear": Linear,
}


def schedule_spec(schedule: Schedule) -> dict[str, Any]:
    """A built-in schedule as a JSON-ready mapping, ``{"kind": ..., <parameters>}``.

    Raises
    ------
    ScheduleError
        For a schedule that is not one of the built-in kinds.

    Examples
    --------
    >>> schedule_spec(Linear(1.0, 0.05))
    {'kind': 'linear', 'start': 1.0, 'end': 0.05}
    >>> schedule_spec(Exponential(0.95))
    {'kind': 'exponential', 'base': 0.95, 'scale': 1.0}
    """
    for kind, cls in _SCHEDULE_KINDS.items():
        if type(schedule) is cls:
            return {"kind": kind} | {f.name: getattr(schedule, f.name)
                                     for f in dataclasses.fields(cls)}
    raise ScheduleError(
        f"schedule: expected one of the built-in kinds ({', '.join(_SCHEDULE_KINDS)}), whose "
        f"parameters can be written down, got {schedule!r}"
    )


def schedule_from_spec(spec: Schedule | float | Mapping[str, Any], what: str = "schedule"
                       ) -> Schedule:
    """A schedule from a spec mapping, a number (a :class:`Constant`) or a schedule.

    The inverse of :func:`schedule_spec`.

    Parameters
    ----------
    spec : Schedule, float or mapping
        ``{"kind": "constant", "value": 0.1}``, ``{"kind": "linear", "start": 1, "end":
        0.05}``, ``{"kind": "exponential", "base": 0.95}`` (``scale`` optional),
        ``{"kind": "power", "omega": 0.8}`` (``scale`` optional).
    what : str
        What the schedule is for, in error messages.

    Raises
    ------
    ScheduleError
        For an unknown kind, a missing or unknown parameter, a value of another type, a
        schedule that is not a built-in kind, or parameters the schedule itself refuses.

    Examples
    --------
    >>> schedule_from_spec({"kind": "linear", "start": 1, "end": 0.05})
    Linear(start=1.0, end=0.05)
    >>> schedule_from_spec(0.1)
    Constant(value=0.1)
    >>> try:
    ...     schedule_from_spec({"kind": "cosine"}, "epsilon")
    ... except ScheduleError as error:
    ...     print(error)
    epsilon: expected a schedule kind in constant, exponential, power, linear, got 'cosine'
    """
    if isinstance(spec, Schedule):
        schedule_spec(spec)  # refuses schedules that could not be written down
        return spec
    if isinstance(spec, numbers.Real) and not isinstance(spec, bool):
        return Constant(float(spec))
    if not isinstance(spec, Mapping):
        raise ScheduleError(
            f"{what}: expected a schedule, a number or a mapping with a 'kind', got {spec!r}"
        )
    kind = spec.get("kind")
    if kind not in _SCHEDULE_KINDS:
        raise ScheduleError(
            f"{what}: expected a schedule kind in {', '.join(_SCHEDULE_KINDS)}, got {kind!r}"
        )
    cls = _SCHEDULE_KINDS[kind]
    fields = dataclasses.fields(cls)
    names = {f.name for f in fields}
    unknown = sorted(set(spec) - names - {"kind"})
    if unknown:
        raise ScheduleError(f"{what}: {kind} schedule has no parameter {unknown[0]!r} "
                            f"(it has {', '.join(sorted(names))})")
    required = [f.name for f in fields if f.default is dataclasses.MISSING]
    missing = [name for name in required if name not in spec]
    if missing:
        raise ScheduleError(f"{what}: {kind} schedule needs {missing[0]!r}, got {dict(spec)!r}")
    return cls(**{name: value for name, value in spec.items() if name != "kind"})
