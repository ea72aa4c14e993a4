"""Many independent Q-learning runs (seeds × parameters) on a local process pool or a Dask cluster.

A :class:`Run` is everything one learning run depends on — the formula, the grid, the initial
state, the memory (F-MDP or τ-MDP), episodes, β, γ, the learning-rate and exploration
schedules, the reward form and the seed — and nothing else: its Q-table comes from
``numpy.random.default_rng(seed)`` alone, so a run gives the same numbers in any process,
under any executor, in any order. :func:`run_one` does one run here; :func:`run_sweep` does
many on a ``ProcessPoolExecutor`` or a Dask cluster and collects one table, a
:class:`RunResult` per run: the learned greedy policy's exact ``Pr[Φ]``
(:func:`~stlverify.solve.backward.satisfaction_probability`), the exact optimum ``pmax``
(:func:`~stlverify.solve.backward.max_satisfaction`), a digest of the Q-table, and timings.

With ``out``, each result is appended to a journal (``<out>.jsonl``, one self-describing JSON
line per finished run, flushed and fsync'd) the moment it arrives, and a rerun with the same
``out`` skips the runs already there: a sweep killed half-way loses no finished run, and a
half-written last line is dropped. The table (``<out>.csv`` and ``<out>.json``, sorted by run
key) is written atomically at the end.

Each run's key, ``<memory>-<digest of its parameters>-s<seed>``, is stable across processes,
machines and versions of Python, so that a journal can be resumed anywhere.

Examples
--------
The paper's Fig. 2b: 75 runs × 10 000 episodes on each of the F-MDP and the τ-MDP (τ = 3):

>>> runs = figure_2b_runs()
>>> len(runs), runs[0].memory, runs[0].episodes, runs[0].seed, runs[0].initial
(150, 'fmdp', 10000, 0, 7)
>>> runs[0].learning_rate, runs[0].epsilon
(Constant(value=0.1), Linear(start=1.0, end=0.05))

A small sweep in this process (``executor="local"`` or ``"dask"`` runs it in parallel, with the
same results):

>>> small = figure_2b_runs(runs=2, episodes=300)
>>> results = run_sweep(small, executor="serial", progress=False)
>>> [result.key for result in results]         # doctest: +ELLIPSIS
['fmdp-...-s000000', 'fmdp-...-s000001', 'tau-...-s000000', 'tau-...-s000001']
>>> all(0.0 <= result.pr_exact <= result.pmax + 1e-12 for result in results)
True
>>> results[0] == run_one(small[0])            # timings and worker are not compared
True
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import functools
import hashlib
import io
import itertools
import json
import math
import numbers
import os
import socket
import sys
import time
import uuid
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np

from stlverify.errors import SweepError
from stlverify.files import write_atomically
from stlverify.learn.schedules import (
    Constant,
    Exponential,
    Linear,
    Schedule,
    ScheduleError,
    schedule_from_spec,
    schedule_spec,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "SweepError",
    "MEMORIES",
    "EXECUTORS",
    "RECORD_FIELDS",
    "Run",
    "RunResult",
    "schedule_spec",
    "schedule_from_spec",
    "plan",
    "figure_2b_runs",
    "run_one",
    "run_sweep",
    "load_results",
    "summary",
    "histogram_figure",
]

#: What a run learns on: the paper's F-MDP, or the τ-MDP baseline.
MEMORIES = ("fmdp", "tau")
#: Names of the memories in figures and summaries.
MEMORY_LABELS = {"fmdp": "F-MDP", "tau": "τ-MDP"}
#: Where :func:`run_sweep` runs: a local process pool, a Dask cluster, or this process.
EXECUTORS = ("local", "dask", "serial")
#: Version of the journal's record layout, written on every line.
SCHEMA = 1

_REWARDS = ("paper", "count")
#: The defaults of :func:`~stlverify.learn.qlearning.q_learning`: the paper's α_k = 0.95^k,
#: and ε = 0.1 (the paper gives none).
DEFAULT_LEARNING_RATE = Exponential(0.95)
DEFAULT_EPSILON = Constant(0.1)
#: Columns of the table and fields of a journal record, in order.
RECORD_FIELDS = (
    "key", "case", "spec", "grid", "initial", "memory", "episodes", "beta", "gamma",
    "learning_rate", "epsilon", "reward", "seed",
    "pr_exact", "pmax", "updates", "q_entries", "mean_return", "q_digest",
    "train_seconds", "seconds", "worker",
)
#: Runs in flight per worker slot: enough to keep workers busy, few enough to stop quickly.
_IN_FLIGHT_PER_SLOT = 4


# ---------------------------------------------------------------------------------------------
# One run


def _integer(value: object, what: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        bound = "a positive" if low == 1 else "a non-negative"
        raise SweepError(f"{what}: expected {bound} integer, got {value!r}")
    return int(value)


def _grid(value: object) -> tuple[int, int]:
    if isinstance(value, str):
        parts = value.lower().split("x")
        if len(parts) == 2 and all(part.strip().isdigit() for part in parts):
            value = tuple(int(part) for part in parts)
    if (
        not isinstance(value, tuple | list)
        or len(value) != 2
        or not all(isinstance(n, numbers.Integral) and not isinstance(n, bool) and n > 0
                   for n in value)
    ):
        raise SweepError(f"grid: expected 'NXxNY' or (nx, ny) of positive integers, "
                         f"got {value!r}")
    return int(value[0]), int(value[1])


@functools.lru_cache(maxsize=64)
def _decomposition(spec: str):
    from stlverify.product import as_decomposition

    return as_decomposition(spec)


@functools.lru_cache(maxsize=256)
def _check_rates(learning_rate: Schedule, epsilon: Schedule, episodes: int) -> None:
    # here, not in a worker: a bad schedule is refused before the sweep starts
    from stlverify.learn.schedules import exploration_rates, learning_rates

    learning_rates(learning_rate, episodes)
    exploration_rates(epsilon, episodes)


@dataclass(frozen=True, kw_only=True)
class Run:
    """One independent learning run: the parameters that determine it, and its seed.

    Parameters
    ----------
    spec : str
        Φ, a formula of the paper's fragment (text).
    initial : int
        The initial cell's state index, ``row · nx + col``.
    memory : {"fmdp", "tau"}
        Learn on the F-MDP or on the τ-MDP.
    episodes : int
    seed : int
        Non-negative; the run's only source of randomness.
    beta, gamma : float
        The paper's 50 and 0.9999 by default.
    learning_rate, epsilon : Schedule, float or mapping
        α_k and ε_k (see :func:`schedule_from_spec`); stored as schedules. The defaults are
        those of :func:`~stlverify.learn.qlearning.q_learning`, ``0.95^k`` and 0.1.
    grid : str or (int, int)
        The paper's grid world of this size (``"6x6"`` or ``(6, 6)``), with its defaults;
        stored as ``(nx, ny)``.
    reward : {"paper", "count"}
    case : str
        A label (e.g. ``"case study 2, h = 2"``); part of the run's identity like the rest.

    Raises
    ------
    SweepError
        For a parameter of the wrong type or out of range.
    ScheduleError
        For learning rates outside (0, 1] or exploration rates outside [0, 1].
    ParseError, FragmentError
        For a formula that does not parse or lies outside the fragment.

    Examples
    --------
    >>> run = Run(spec="F[0,6] G[0,1] (x>4 & y>4)", initial=7, memory="fmdp", episodes=2000,
    ...           seed=3, epsilon={"kind": "linear", "start": 1.0, "end": 0.05})
    >>> run.epsilon, run.grid
    (Linear(start=1.0, end=0.05), (6, 6))
    >>> run.key                                   # doctest: +ELLIPSIS
    'fmdp-...-s000003'
    >>> Run.from_dict(run.as_dict()) == run
    True
    """

    spec: str
    initial: int
    memory: str
    episodes: int
    seed: int
    beta: float = 50.0
    gamma: float = 0.9999
    learning_rate: Schedule = DEFAULT_LEARNING_RATE
    epsilon: Schedule = DEFAULT_EPSILON
    grid: tuple[int, int] = (6, 6)
    reward: str = "paper"
    case: str = ""

    def __post_init__(self) -> None:
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        if not isinstance(self.spec, str) or not self.spec.strip():
            raise SweepError(f"spec: expected the text of a formula, got {self.spec!r}")
        _decomposition(self.spec)
        if not isinstance(self.case, str):
            raise SweepError(f"case: expected a label, got {self.case!r}")
        if self.memory not in MEMORIES:
            raise SweepError(f"memory: expected one of {MEMORIES}, got {self.memory!r}")
        if self.reward not in _REWARDS:
            raise SweepError(f"reward: expected one of {_REWARDS}, got {self.reward!r}")
        put("grid", _grid(self.grid))
        nx, ny = self.grid
        put("initial", _integer(self.initial, "initial", 0))
        if self.initial >= nx * ny:
            raise SweepError(f"initial state {self.initial} out of range 0..{nx * ny - 1} of "
                             f"the {nx}x{ny} grid")
        put("episodes", _integer(self.episodes, "episodes", 1))
        put("seed", _integer(self.seed, "seed", 0))
        for name in ("beta", "gamma"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise SweepError(f"{name}: expected a real number, got {value!r}")
            put(name, float(value))
        if not (self.beta > 0 and math.isfinite(self.beta)):
            raise SweepError(f"beta: expected a positive finite number, got {self.beta!r}")
        if not 0 < self.gamma <= 1:
            raise SweepError(f"gamma: expected a number in (0, 1], got {self.gamma!r}")
        for name in ("learning_rate", "epsilon"):
            try:
                put(name, schedule_from_spec(getattr(self, name), name))
            except ScheduleError as error:  # a run's parameter, like the others
                raise SweepError(str(error)) from None
        _check_rates(self.learning_rate, self.epsilon, self.episodes)

    def as_dict(self) -> dict[str, Any]:
        """The run as JSON-ready data: schedules as specs, the grid as ``"NXxNY"``."""
        return {
            "case": self.case,
            "spec": self.spec,
            "grid": f"{self.grid[0]}x{self.grid[1]}",
            "initial": self.initial,
            "memory": self.memory,
            "episodes": self.episodes,
            "beta": self.beta,
            "gamma": self.gamma,
            "learning_rate": schedule_spec(self.learning_rate),
            "epsilon": schedule_spec(self.epsilon),
            "reward": self.reward,
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Run:
        """The run of :meth:`as_dict` (or of a journal record; other keys are ignored)."""
        names = [f.name for f in dataclasses.fields(cls)]
        missing = [name for name in names if name not in data]
        if missing:
            raise SweepError(f"a run record needs {missing[0]!r}, got keys {sorted(data)}")
        return cls(**{name: data[name] for name in names})

    @functools.cached_property
    def configuration(self) -> str:
        """A digest of every parameter but the seed: runs that differ only in seed share it."""
        data = self.as_dict()
        del data["seed"]
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:10]

    @functools.cached_property
    def key(self) -> str:
        """``<memory>-<configuration>-s<seed, 6 digits>``: unique, stable, sorts by seed."""
        return f"{self.memory}-{self.configuration}-s{self.seed:06d}"


@dataclass(frozen=True)
class RunResult:
    """What one run learned, judged exactly.

    Equality compares the run and the numbers it determines, not `train_seconds`,
    `seconds` or `worker`: results that compare equal came out of the same computation.

    Attributes
    ----------
    run : Run
    pr_exact : float
        The exact ``Pr[Φ]`` of the learned greedy policy.
    pmax : float
        The exact ``max_π Pr^π[Φ]`` from the run's initial state.
    updates : int
        Q-updates made, ``episodes · (T + 1)``.
    q_entries : int
        Entries of the Q-table, product states × actions.
    mean_return : float
        Mean undiscounted return per episode.
    q_digest : str
        The first 16 hex digits of the SHA-256 of the Q-table's float64 bytes (C order).
    train_seconds : float
        Time in the learning kernel (compilation excluded).
    seconds : float
        Wall-clock time of the whole run in its worker (setup, learning, evaluation).
    worker : str
        ``host:pid`` of the process that ran it.
    """

    run: Run
    pr_exact: float
    pmax: float
    updates: int
    q_entries: int
    mean_return: float
    q_digest: str
    train_seconds: float = field(compare=False)
    seconds: float = field(compare=False)
    worker: str = field(compare=False)

    @property
    def key(self) -> str:
        """The run's key."""
        return self.run.key

    def as_record(self) -> dict[str, Any]:
        """One flat JSON-ready row: the key, the run's parameters, then the results."""
        return {
            "key": self.key,
            **self.run.as_dict(),
            "pr_exact": self.pr_exact,
            "pmax": self.pmax,
            "updates": self.updates,
            "q_entries": self.q_entries,
            "mean_return": self.mean_return,
            "q_digest": self.q_digest,
            "train_seconds": self.train_seconds,
            "seconds": self.seconds,
            "worker": self.worker,
        }

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> RunResult:
        """The result of :meth:`as_record`, from JSON values or CSV text.

        Raises
        ------
        SweepError
            If a field is missing or malformed, or the stored key is not the run's key.
        """
        try:
            data = dict(record)
            for name in ("learning_rate", "epsilon"):
                if isinstance(data.get(name), str):
                    data[name] = json.loads(data[name])
            for name in ("initial", "episodes", "seed"):
                if isinstance(data.get(name), str):
                    data[name] = int(data[name])
            for name in ("beta", "gamma"):
                if isinstance(data.get(name), str):
                    data[name] = float(data[name])
            run = Run.from_dict(data)
            result = cls(
                run=run,
                pr_exact=float(data["pr_exact"]),
                pmax=float(data["pmax"]),
                updates=int(data["updates"]),
                q_entries=int(data["q_entries"]),
                mean_return=float(data["mean_return"]),
                q_digest=str(data["q_digest"]),
                train_seconds=float(data["train_seconds"]),
                seconds=float(data["seconds"]),
                worker=str(data["worker"]),
            )
        except SweepError:
            raise
        except (KeyError, TypeError, ValueError) as error:
            raise SweepError(f"a malformed result record ({type(error).__name__}: {error})"
                             ) from None
        if data.get("key") != run.key:
            raise SweepError(
                f"a result record keyed {data.get('key')!r} describes run {run.key!r}: written "
                "by another version, or edited"
            )
        return result


@functools.lru_cache(maxsize=16)
def _world(grid: tuple[int, int]):
    from stlverify.mdp.gridworld import GridWorld

    return GridWorld(*grid)


@functools.lru_cache(maxsize=16)
def _product(spec: str, grid: tuple[int, int], memory: str):
    # built once per worker process and reused by every run on it
    from stlverify.product import FlagMDP, TauMDP

    cls = FlagMDP if memory == "fmdp" else TauMDP
    return cls(_world(grid), _decomposition(spec))


@functools.lru_cache(maxsize=64)
def _pmax(spec: str, grid: tuple[int, int], initial: int) -> float:
    from stlverify.solve.backward import max_satisfaction

    return max_satisfaction(_world(grid), _decomposition(spec), initial).probability


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_one(run: Run) -> RunResult:
    """Do one run in this process: Q-learning, then the exact judgement of its greedy policy.

    The grid, the product and Pmax are cached per process (:func:`functools.lru_cache`), so a
    worker builds them once for all the runs it is given.

    Parameters
    ----------
    run : Run

    Returns
    -------
    RunResult

    Examples
    --------
    >>> run = Run(spec="F[0,6] G[0,1] (x>4 & y>4)", initial=7, memory="tau", episodes=500,
    ...           seed=1, learning_rate=0.1)
    >>> result = run_one(run)
    >>> result.updates, result.q_entries, round(result.pmax, 6)   # 292 histories × 9 actions
    (4000, 2628, 0.999887)
    """
    if not isinstance(run, Run):
        raise SweepError(f"run: expected a stlverify.sweep.Run, got {type(run).__name__}")
    from stlverify.learn.qlearning import q_learning
    from stlverify.solve.backward import satisfaction_probability

    start = time.perf_counter()
    world = _world(run.grid)
    product = _product(run.spec, run.grid, run.memory)
    learned = q_learning(
        product, run.episodes, run.beta, run.gamma, run.learning_rate, run.epsilon, run.seed,
        initial=run.initial, reward=run.reward, progress=False,
    )
    pr_exact = satisfaction_probability(world, product.decomposition, learned.policy,
                                        run.initial)
    pmax = _pmax(run.spec, run.grid, run.initial)
    q = np.ascontiguousarray(learned.q, dtype=np.float64)
    return RunResult(
        run=run,
        pr_exact=float(pr_exact),
        pmax=float(pmax),
        updates=int(learned.updates),
        q_entries=int(learned.q_entries),
        mean_return=float(np.mean(learned.returns)),
        q_digest=hashlib.sha256(q.tobytes()).hexdigest()[:16],
        train_seconds=float(learned.train_seconds),
        seconds=time.perf_counter() - start,
        worker=_worker_name(),
    )


def _warm_worker() -> None:
    """Load the compiled kernel in a fresh worker (from numba's disk cache) before any run."""
    from stlverify.learn.kernels import warm_up

    warm_up()


# ---------------------------------------------------------------------------------------------
# Planning


def _values(value: Any, one: Any) -> list:
    """`value` as a list of alternatives: ``[value]`` if `one(value)`, else its elements."""
    if one(value):
        return [value]
    if isinstance(value, Iterable) and not isinstance(value, str | bytes | Mapping):
        values = list(value)
        if values:
            return values
    raise SweepError(f"expected a value or a non-empty sequence of values, got {value!r}")


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real)


def _is_text(value: Any) -> bool:
    return isinstance(value, str)


def _is_schedule(value: Any) -> bool:
    return isinstance(value, Schedule | numbers.Real | Mapping)


def _is_grid(value: Any) -> bool:
    return isinstance(value, str) or (
        isinstance(value, tuple) and len(value) == 2
        and all(isinstance(n, numbers.Integral) for n in value)
    )


def plan(
    *,
    spec: str | Sequence[str],
    initial: int | Sequence[int],
    seed: int | Iterable[int],
    episodes: int | Sequence[int],
    memory: str | Sequence[str] = MEMORIES,
    beta: float | Sequence[float] = 50.0,
    gamma: float | Sequence[float] = 0.9999,
    learning_rate: Any = DEFAULT_LEARNING_RATE,
    epsilon: Any = DEFAULT_EPSILON,
    grid: Any = (6, 6),
    reward: str | Sequence[str] = "paper",
    case: str | Sequence[str] = "",
) -> list[Run]:
    """The runs of a sweep: every combination of the given values (seeds × parameters).

    Each argument takes one value or a sequence of alternatives (a list, a tuple, a range),
    told apart by type: a schedule is a :class:`Schedule`, a number or a mapping
    (:func:`schedule_from_spec`); a grid is ``"6x6"`` or a pair of integers.

    Parameters
    ----------
    spec, initial, seed, episodes, memory, beta, gamma, learning_rate, epsilon, grid, reward,
    case
        As in :class:`Run`; `memory` is both by default.

    Returns
    -------
    list of Run
        The Cartesian product, seeds varying fastest.

    Raises
    ------
    SweepError
        For a bad value, or an empty sequence.

    Examples
    --------
    >>> runs = plan(spec="F[0,6] G[0,1] (x>4 & y>4)", initial=7, seed=range(3),
    ...             episodes=2000, beta=[10, 50])
    >>> len(runs), sorted({(run.memory, run.beta) for run in runs})
    (12, [('fmdp', 10.0), ('fmdp', 50.0), ('tau', 10.0), ('tau', 50.0)])
    """
    axes = {
        "case": _values(case, _is_text),
        "spec": _values(spec, _is_text),
        "grid": _values(grid, _is_grid),
        "initial": _values(initial, _is_number),
        "memory": _values(memory, _is_text),
        "episodes": _values(episodes, _is_number),
        "beta": _values(beta, _is_number),
        "gamma": _values(gamma, _is_number),
        "learning_rate": _values(learning_rate, _is_schedule),
        "epsilon": _values(epsilon, _is_schedule),
        "reward": _values(reward, _is_text),
        "seed": _values(seed, _is_number),
    }
    names = list(axes)
    return [Run(**dict(zip(names, values, strict=True)))
            for values in itertools.product(*axes.values())]


def figure_2b_runs(runs: int = 75, episodes: int = 10_000, first_seed: int = 0) -> list[Run]:
    """The paper's Fig. 2b: case study 2 with h = 2 (τ = 3), F-MDP and τ-MDP, the tuned schedule.

    β = 50 and γ = 0.9999 as in the paper; α = 0.1 and ε falling linearly from 1 to 0.05, the
    tuned schedule of :mod:`stlverify.experiments.reproduce`; start in the cell of
    (1.5, 1.5); seeds ``first_seed … first_seed + runs − 1`` for each memory.

    Examples
    --------
    >>> runs = figure_2b_runs(runs=3, episodes=500)
    >>> [(run.memory, run.seed) for run in runs]
    [('fmdp', 0), ('fmdp', 1), ('fmdp', 2), ('tau', 0), ('tau', 1), ('tau', 2)]
    >>> runs[0].case, runs[0].beta, runs[0].gamma
    ('case study 2, h = 2', 50.0, 0.9999)
    """
    from stlverify.experiments.case_studies import BETA, CASE_STUDIES, GAMMA
    from stlverify.experiments.reproduce import TUNED_EPSILON, TUNED_LEARNING_RATE

    study = CASE_STUDIES[1]
    runs = _integer(runs, "runs", 1)
    first_seed = _integer(first_seed, "first_seed", 0)
    grid = (6, 6)
    return plan(
        case=study.name,
        spec=study.spec,
        grid=grid,
        initial=int(_world(grid).cell_of(*study.initial_point)),
        memory=MEMORIES,
        episodes=episodes,
        beta=BETA,
        gamma=GAMMA,
        learning_rate=Constant(TUNED_LEARNING_RATE),
        epsilon=Linear(*TUNED_EPSILON),
        seed=range(first_seed, first_seed + runs),
    )


# ---------------------------------------------------------------------------------------------
# The journal: one line per finished run, appended as results arrive


def _fsync_folder(folder: Path) -> None:
    try:
        handle = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms that cannot open folders
        return
    try:
        os.fsync(handle)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(handle)


class _Journal:
    """An append-only JSONL file of results, locked against a second sweep writing it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        created = not path.exists()
        self._handle = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
        try:
            self._lock()
        except BaseException:
            os.close(self._handle)
            raise
        if created:
            _fsync_folder(path.parent)

    def _lock(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return
        try:
            fcntl.flock(self._handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(
                f"{self.path}: another sweep is writing this journal; wait for it, or use "
                "another out"
            ) from None

    def load(self) -> dict[str, RunResult]:
        """The results written so far; a half-written last line is cut off the file."""
        results: dict[str, RunResult] = {}
        complete = 0  # bytes up to the end of the last whole line
        tail = b""
        with open(self.path, "rb") as stream:
            for number, line in enumerate(stream, start=1):
                if not line.endswith(b"\n"):
                    tail = line
                    break
                complete += len(line)
                if line.strip():
                    self._add(results, _parse_line(line, f"{self.path}, line {number}"))
        if tail:
            result = _parse_tail(tail)
            if result is None:
                os.truncate(self.path, complete)
            else:  # cut just before its newline: the record is whole
                self._add(results, result)
                os.write(self._handle, b"\n")
            os.fsync(self._handle)
        return results

    def _add(self, results: dict[str, RunResult], result: RunResult) -> None:
        known = results.setdefault(result.key, result)
        if known != result:
            raise SweepError(
                f"{self.path} holds two different results of run {result.key}: "
                f"{known.as_record()} and {result.as_record()}"
            )

    def append(self, result: RunResult) -> None:
        """Write one result as a line, and make it durable before returning."""
        record = {"schema": SCHEMA, **result.as_record()}
        line = (json.dumps(record, ensure_ascii=False, allow_nan=False) + "\n").encode()
        # one write on an O_APPEND descriptor: a kill leaves a whole line or a cut-off tail
        view = memoryview(line)
        while view:
            view = view[os.write(self._handle, view):]
        os.fsync(self._handle)

    def close(self) -> None:
        os.close(self._handle)  # releases the lock

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _parse_tail(tail: bytes) -> RunResult | None:
    """The record of a last line without its newline, or None if it was cut short."""
    try:
        return _parse_line(tail, "the last line")
    except SweepError:
        return None


def _parse_line(line: bytes, where: str) -> RunResult:
    try:
        record = json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise SweepError(f"{where}: not a JSON record ({error})") from None
    if not isinstance(record, dict) or record.get("schema") != SCHEMA:
        raise SweepError(f"{where}: expected a result record of schema {SCHEMA}, got "
                         f"{str(record)[:80]!r}")
    try:
        return RunResult.from_record(record)
    except SweepError as error:
        raise SweepError(f"{where}: {error}") from None


# ---------------------------------------------------------------------------------------------
# The table


_TABLE_SUFFIXES = (".csv", ".json", ".jsonl")


@dataclass(frozen=True)
class _Paths:
    journal: Path
    csv: Path
    json: Path
    histogram: Path


def _paths(out: str | os.PathLike[str]) -> _Paths:
    path = Path(out)
    if path.suffix.lower() in _TABLE_SUFFIXES:
        path = path.with_suffix("")
    elif path.suffix:
        raise SweepError(f"out: expected a path ending in .csv, .json, .jsonl or with no "
                         f"suffix, got {str(out)!r}")
    if not path.name:
        raise SweepError(f"out: expected a file name, got {str(out)!r}")
    return _Paths(path.with_name(path.name + ".jsonl"), path.with_name(path.name + ".csv"),
                  path.with_name(path.name + ".json"),
                  path.with_name(path.name + "-histogram"))


def _write_atomically(path: Path, text: str) -> None:
    write_atomically(path, text)
    _fsync_folder(path.parent)  # the rename itself survives a crash too


def _csv_text(records: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=RECORD_FIELDS, lineterminator="\n")
    writer.writeheader()
    for record in records:
        # schedules as compact JSON; floats as repr, which reads back to the same float
        writer.writerow({
            name: json.dumps(value, separators=(",", ":")) if isinstance(value, dict) else value
            for name, value in record.items()
        })
    return buffer.getvalue()


def load_results(path: str | os.PathLike[str]) -> list[RunResult]:
    """Read results back from a journal (``.jsonl``) or a table (``.csv``, ``.json``).

    A journal's half-written last line is skipped (not cut off: the file is only read). The
    results come in the file's order.

    Raises
    ------
    SweepError
        For another suffix, or a record that does not describe a run.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> runs = figure_2b_runs(runs=1, episodes=200)
    >>> results = run_sweep(runs, executor="serial", out=folder / "fig2b.csv", progress=False)
    >>> sorted(path.name for path in folder.iterdir())
    ['fig2b.csv', 'fig2b.json', 'fig2b.jsonl']
    >>> load_results(folder / "fig2b.csv") == results == load_results(folder / "fig2b.jsonl")
    True
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".jsonl":
        results = []
        with open(path, "rb") as stream:
            for number, line in enumerate(stream, start=1):
                if not line.endswith(b"\n"):
                    result = _parse_tail(line)
                    results += [] if result is None else [result]
                elif line.strip():
                    results.append(_parse_line(line, f"{path}, line {number}"))
        return results
    if suffix == ".json":
        records = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(records, list):
            raise SweepError(f"{path}: expected a list of result records")
    elif suffix == ".csv":
        with open(path, encoding="utf-8", newline="") as stream:
            records = list(csv.DictReader(stream))
    else:
        raise SweepError(f"path: expected a .jsonl, .csv or .json file, got {str(path)!r}")
    results = []
    for number, record in enumerate(records, start=1):
        try:
            results.append(RunResult.from_record(record))
        except SweepError as error:
            raise SweepError(f"{path}, record {number}: {error}") from None
    return results


def _groups(runs: Iterable[Run]) -> dict[str, list[int]]:
    """Positions of the runs by configuration (all but the seed), in order of appearance."""
    groups: dict[str, list[int]] = {}
    for position, run in enumerate(runs):
        groups.setdefault(run.memory + "-" + run.configuration, []).append(position)
    return groups


def summary(results: Iterable[RunResult], tolerance: float = 1e-9) -> list[dict[str, Any]]:
    """Per configuration (all parameters but the seed): the spread of the learned ``Pr[Φ]``.

    Parameters
    ----------
    results : iterable of RunResult
    tolerance : float
        A run is at the optimum if its ``pr_exact ≥ pmax − tolerance``.

    Returns
    -------
    list of dict
        ``case``, ``memory``, ``configuration`` (the digest in the runs' keys), ``runs``,
        ``mean``, ``std`` (population), ``min``, ``median``, ``max``, ``pmax``,
        ``at_optimum`` (fraction of runs), ``train_seconds`` (total).

    Examples
    --------
    >>> results = run_sweep(figure_2b_runs(runs=2, episodes=200), executor="serial",
    ...                     progress=False)
    >>> [(row["memory"], row["runs"]) for row in summary(results)]
    [('fmdp', 2), ('tau', 2)]
    """
    results = list(results)
    rows = []
    for positions in _groups(result.run for result in results).values():
        members = [results[position] for position in positions]
        values = np.array([result.pr_exact for result in members])
        pmax = members[0].pmax
        run = members[0].run
        rows.append({
            "case": run.case,
            "memory": run.memory,
            "configuration": run.configuration,
            "runs": len(members),
            "mean": float(values.mean()),
            "std": float(values.std()),
            "min": float(values.min()),
            "median": float(np.median(values)),
            "max": float(values.max()),
            "pmax": pmax,
            "at_optimum": float(np.mean(values >= pmax - tolerance)),
            "train_seconds": float(sum(result.train_seconds for result in members)),
        })
    return rows


def _histogram_groups(runs: Sequence[Run]) -> dict[str, list[int]]:
    """Positions of the runs by memory label; one configuration per memory, or an error."""
    by_label: dict[str, list[int]] = {}
    for positions in _groups(runs).values():
        label = MEMORY_LABELS[runs[positions[0]].memory]
        if label in by_label:
            raise SweepError(
                f"a histogram shows one configuration per memory; the {label} runs have "
                "several (they differ in more than the seed): plot a subset"
            )
        by_label[label] = positions
    return by_label


def histogram_figure(results: Sequence[RunResult], bins: int | Sequence[float] = 20,
                     title: str | None = None) -> Figure:
    """The paper's Fig. 2b from a sweep: histograms of the learned ``Pr[Φ]``, one per memory.

    Drawn by :func:`stlverify.plot.satisfaction_histogram`, with the exact Pmax as a dashed
    line when all runs share it.

    Raises
    ------
    SweepError
        If there are no results, or the runs of one memory differ in more than their seed.

    Examples
    --------
    >>> results = run_sweep(figure_2b_runs(runs=2, episodes=200), executor="serial",
    ...                     progress=False)
    >>> figure = histogram_figure(results, bins=5)
    >>> sorted({bar.get_gid() for bar in figure.axes[0].patches})
    ['histogram:F-MDP', 'histogram:τ-MDP']
    """
    from stlverify.plot import satisfaction_histogram

    results = list(results)
    if not results:
        raise SweepError("results: expected at least one result to plot, got none")
    by_label = _histogram_groups([result.run for result in results])
    pmaxes = {result.pmax for result in results}
    first = results[0].run
    if title is None:
        name = first.case or first.spec
        title = f"{name}: Pr over {max(map(len, by_label.values()))} runs"
    return satisfaction_histogram(
        {label: [results[position].pr_exact for position in positions]
         for label, positions in by_label.items()},
        exact=pmaxes.pop() if len(pmaxes) == 1 else None,
        bins=bins,
        title=title,
    )


# ---------------------------------------------------------------------------------------------
# Executors: each yields results as they finish


def _serial(runs: list[Run]) -> Iterator[RunResult]:
    for run in runs:
        yield run_one(run)


def _failed(run: Run, error: BaseException) -> SweepError:
    return SweepError(f"run {run.key} failed in a worker: {type(error).__name__}: {error}")


def _process_context():
    """Where the local pool's workers come from: the fork server, with stlverify preloaded.

    Not a fork of this process, which may run threads (tqdm's, a Dask client's) whose locks
    a child would inherit held. The fork server is a fresh single-threaded process; with the
    package imported there once, each worker starts in a fraction of a second instead of
    importing it (about a second each). Without a fork server (Windows), workers are spawned.
    """
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    # '__main__' is the default preload; it only takes effect before the server starts
    context.set_forkserver_preload(["__main__", __name__])
    return context


def _local(runs: list[Run], workers: int) -> Iterator[RunResult]:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    context = _process_context()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_warm_worker)
    pending: dict[Any, Run] = {}
    queue = iter(runs)

    def submit(count: int) -> None:
        for run in itertools.islice(queue, count):
            pending[pool.submit(run_one, run)] = run

    try:
        submit(_IN_FLIGHT_PER_SLOT * workers)
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                run = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as error:
                    raise SweepError(
                        f"the local pool broke while doing run {run.key}: a worker process "
                        "died (killed, out of memory, or a script that starts a sweep without "
                        "the `if __name__ == \"__main__\":` guard that multiprocessing needs)"
                    ) from error
                except Exception as error:
                    raise _failed(run, error) from error
                yield result
            submit(len(done))
    finally:
        pool.shutdown(wait=not pending, cancel_futures=True)


def _dask_client(scheduler: Any, workers: int | None):
    """``(client, things to close)`` for an address, a Client, a cluster, or None."""
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, []
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
        return client, [client, cluster]
    if isinstance(scheduler, str) or hasattr(scheduler, "scheduler_address"):
        client = Client(scheduler)
        return client, [client]
    raise SweepError(
        "scheduler: expected a scheduler address, a dask.distributed Client or a cluster, got "
        f"{type(scheduler).__name__}"
    )


def _dask(runs: list[Run], scheduler: Any, workers: int | None) -> Iterator[RunResult]:
    try:
        from distributed import as_completed
    except ImportError:
        raise SweepError(
            "executor='dask' needs dask.distributed: pip install 'stlverify[dask]'"
        ) from None
    client, owned = _dask_client(scheduler, workers)
    pending: dict[str, tuple[Any, Run]] = {}
    futures = as_completed()
    token = uuid.uuid4().hex[:8]
    queue = iter(runs)

    def submit(count: int) -> None:
        for run in itertools.islice(queue, count):
            # readable task names on the dashboard, unique per sweep
            future = client.submit(run_one, run, key=f"stlverify-sweep-{token}-{run.key}")
            pending[future.key] = future, run
            futures.add(future)

    try:
        client.run(_warm_worker)
        slots = max(sum(client.nthreads().values()), 1)
        submit(max(_IN_FLIGHT_PER_SLOT * slots, 16))
        for future in futures:
            _, run = pending.pop(future.key)
            try:
                result = future.result()
            except Exception as error:
                raise _failed(run, error) from error
            future.release()
            yield result
            submit(1)
    finally:
        if pending:
            client.cancel([future for future, _ in pending.values()], force=True)
        for thing in owned:
            thing.close()


# ---------------------------------------------------------------------------------------------
# The sweep


def run_sweep(
    runs: Iterable[Run],
    executor: str = "local",
    scheduler: Any = None,
    workers: int | None = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool = True,
    histogram: bool = False,
) -> list[RunResult]:
    """Do independent runs in parallel, write each result as it finishes, and tabulate them.

    Parameters
    ----------
    runs : iterable of Run
        Distinct runs (:func:`plan`, :func:`figure_2b_runs`).
    executor : {"local", "dask", "serial"}
        ``"local"``: a :class:`concurrent.futures.ProcessPoolExecutor` whose processes come
        from multiprocessing's fork server, with stlverify preloaded there;
        ``"dask"``: a ``dask.distributed`` cluster (the ``dask`` extra); ``"serial"``: one
        after the other in this process. Every executor gives equal results.
    scheduler : str, Client or cluster, optional
        For ``"dask"``: a scheduler address (``"tcp://host:8786"``), a
        ``distributed.Client`` (used as it is, not closed), or a cluster such as a
        ``LocalCluster``. None starts a ``LocalCluster`` of `workers` single-threaded worker
        processes for the sweep.
    workers : int, optional
        Worker processes of the local pool, or of the LocalCluster started when `scheduler`
        is None; ``os.cpu_count()`` by default. Ignored for a given cluster.
    out : path, optional
        Where to keep results: ``<out>.jsonl``, the journal, gets one JSON line per run as it
        finishes (flushed and fsync'd); at the end ``<out>.csv`` and ``<out>.json`` get the
        table, sorted by run key, each written atomically. A suffix ``.csv``, ``.json`` or
        ``.jsonl`` on `out` is dropped first. Runs already in the journal are not done
        again; other runs in it are kept there and left out of the table.
    progress : bool
        A progress bar of runs on stderr; False silences it.
    histogram : bool
        Also draw Fig. 2b (:func:`histogram_figure`) to ``<out>-histogram.png`` and ``.svg``.

    Returns
    -------
    list of RunResult
        One per run, sorted by run key.

    Raises
    ------
    SweepError
        For bad arguments, two runs with one key, a journal that another sweep holds or whose
        complete lines do not parse, or a run that fails in a worker (the results finished
        before it are kept in the journal).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> runs = figure_2b_runs(runs=2, episodes=200)
    >>> first = run_sweep(runs[:1], executor="serial", out=folder / "sweep", progress=False)
    >>> again = run_sweep(runs, executor="serial", out=folder / "sweep", progress=False)
    >>> len(again), again[0].worker == first[0].worker   # the finished run was not redone
    (4, True)
    >>> len((folder / "sweep.jsonl").read_text().splitlines())
    4
    >>> import shutil; shutil.rmtree(folder)
    """
    runs = list(runs)
    by_key: dict[str, Run] = {}
    for run in runs:
        if not isinstance(run, Run):
            raise SweepError(f"runs: expected stlverify.sweep.Run objects, got "
                             f"{type(run).__name__}")
        if run.key in by_key:
            raise SweepError(f"runs: run {run.key} is given twice")
        by_key[run.key] = run
    if executor not in EXECUTORS:
        raise SweepError(f"executor: expected one of {EXECUTORS}, got {executor!r}")
    if workers is not None:
        workers = _integer(workers, "workers", 1)
    if scheduler is not None and executor != "dask":
        raise SweepError(f"scheduler: only executor='dask' takes one, got executor={executor!r}")
    paths = _paths(out) if out is not None else None
    if histogram:
        if paths is None:
            raise SweepError("histogram=True needs out, the path to write it to")
        if not runs:
            raise SweepError("histogram=True needs at least one run to plot")
        _histogram_groups(runs)  # refuse before running, not after

    journal = _Journal(paths.journal) if paths is not None else None
    bar = None
    try:
        finished = journal.load() if journal is not None else {}
        results = {key: result for key, result in finished.items() if key in by_key}
        todo = [by_key[key] for key in sorted(by_key) if key not in results]
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(by_key), initial=len(results), unit="run", desc="sweep",
                       file=sys.stderr)
        if todo:
            if executor == "serial":
                stream = _serial(todo)
            elif executor == "local":
                stream = _local(todo, min(workers or os.cpu_count() or 1, len(todo)))
            else:
                stream = _dask(todo, scheduler, workers)
            with contextlib.closing(stream):
                for result in stream:
                    if journal is not None:
                        journal.append(result)
                    results[result.key] = result
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if journal is not None:
            journal.close()

    ordered = [results[key] for key in sorted(results)]
    if paths is not None:
        records = [result.as_record() for result in ordered]
        _write_atomically(paths.csv, _csv_text(records))
        _write_atomically(paths.json, json.dumps(records, indent=1, ensure_ascii=False) + "\n")
        if histogram:
            from stlverify.plot import save

            save(histogram_figure(ordered), paths.histogram)
    return ordered

