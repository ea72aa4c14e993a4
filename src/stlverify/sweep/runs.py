"""One learning run as plain data (:class:`Run`), doing it (:func:`run_one`), and planning many.

A :class:`Run` is everything one learning run depends on — the formula, the grid, the initial
state, the memory (F-MDP, τ-MDP or compiled monitor), episodes, β, γ, the learning-rate and
exploration schedules, the reward form, the seed and the checkpoints of its learning curve —
and nothing else: its Q-table comes from ``numpy.random.default_rng(seed)`` alone, so a run
gives the same numbers in any process, under any executor, in any order. :func:`run_one` does
one run in this process and judges its greedy policy exactly: a :class:`RunResult` holds the
policy's exact ``Pr[Φ]`` (:func:`~stlverify.solve.backward.satisfaction_probability`; the
exact engine's :meth:`Problem.probability <stlverify.problem.Problem.probability>` on the
compiled monitor), the exact optimum ``pmax``, a digest of the Q-table, timings, and with
checkpoints the exact learning curve (:mod:`stlverify.learn.curves`).
What a run builds (the grid, the product, Pmax) is cached per process, so that a worker builds
it once for all the runs it is given. :func:`plan` lists the runs of a sweep: every combination
of the given values.

Each run's key, ``<memory>-<digest of its parameters>-s<seed>``, is stable across processes,
machines and versions of Python, so that a journal can be resumed anywhere.

Examples
--------
>>> runs = plan(spec="F[0,6] G[0,1] (x>4 & y>4)", initial=7, seed=range(2), episodes=300,
...             memory="fmdp", learning_rate=0.1)
>>> [run.key for run in runs]                  # doctest: +ELLIPSIS
['fmdp-...-s000000', 'fmdp-...-s000001']
>>> result = run_one(runs[0])
>>> result.updates, 0.0 <= result.pr_exact <= result.pmax + 1e-12
(2400, True)
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import itertools
import json
import math
import numbers
import os
import socket
import stat
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from stlverify.errors import SweepError
from stlverify.learn.schedules import (
    Constant,
    Exponential,
    Schedule,
    ScheduleError,
    schedule_from_spec,
    schedule_spec,
)
from stlverify.monitors.counter import DEFAULT_MEMORY_BUDGET
from stlverify.policy import Memory

__all__ = [
    "MEMORIES",
    "PAPER_MEMORIES",
    "MEMORY_LABELS",
    "RECORD_FIELDS",
    "Run",
    "RunResult",
    "run_one",
    "plan",
    "integer_argument",
]

_LEARNED_ON = (Memory.FLAGS, Memory.TAU, Memory.AUTOMATON)
#: What a run learns on: the paper's F-MDP, the τ-MDP baseline, or MDP × compiled monitor
#: (any bounded formula, reward 1 at acceptance), spelled as in run keys
#: (:attr:`Memory.product_name <stlverify.policy.Memory.product_name>`).
MEMORIES = tuple(memory.product_name for memory in _LEARNED_ON)
#: The paper's two memories, what :func:`plan` sweeps by default.
PAPER_MEMORIES = MEMORIES[:2]
#: Names of the memories in figures and summaries.
MEMORY_LABELS = {memory.product_name: memory.label for memory in _LEARNED_ON}
_REWARDS = ("paper", "count")
#: The formats of a run's model file: JSON (:func:`stlverify.mdp.io.load_model`), or a PRISM
#: program or JANI model built by Storm (:func:`stlverify.mdp.prism.load_prism`).
MODEL_FORMATS = ("json", "prism", "jani")
#: The reward of a run on the compiled monitor: 1 at acceptance (no β, no other form).
AUTOMATON_REWARD = "accept"
#: The defaults of :func:`~stlverify.learn.qlearning.q_learning`: the paper's α_k = 0.95^k,
#: and ε = 0.1 (the paper gives none).
DEFAULT_LEARNING_RATE = Exponential(0.95)
DEFAULT_EPSILON = Constant(0.1)
#: Columns of the table and fields of a journal record, in order. A run on a grid leaves
#: ``model`` and ``model_digest`` out of its record (empty in the CSV); a run on a model file
#: has no ``grid``; ``model_format`` and ``constants`` are there only for a PRISM or JANI
#: model; a run without a learning curve leaves out ``checkpoints`` and ``curve`` (the
#: curve is JSON in the CSV, as the schedules are).
RECORD_FIELDS = (
    "key", "case", "spec", "grid", "model", "model_digest", "model_format", "constants",
    "initial", "memory", "episodes",
    "beta", "gamma", "learning_rate", "epsilon", "reward", "seed",
    "checkpoints", "pr_exact", "pmax", "updates", "q_entries", "mean_return", "q_digest",
    "train_seconds", "seconds", "worker", "curve",
)


# ---------------------------------------------------------------------------------------------
# One run


def integer_argument(value: object, what: str, low: int) -> int:
    """`value` as an int ≥ `low` (0 or 1), or a SweepError naming `what`.

    Examples
    --------
    >>> integer_argument(3, "runs", 1)
    3
    """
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


def _model_digest(path: str) -> str:
    """The first 16 hex digits of the SHA-256 of a model file's bytes."""
    try:
        # a FIFO or a device would block the read or never end it: only regular files
        if not stat.S_ISREG(os.stat(path).st_mode):
            raise SweepError(f"model: {path} is not a regular file")
        with open(path, "rb") as stream:
            return hashlib.file_digest(stream, "sha256").hexdigest()[:16]
    except OSError as error:
        raise SweepError(f"model: cannot read {path}: {error.strerror or error}") from None


@functools.lru_cache(maxsize=16)
def _model(path: str, digest: str, model_format: str = "json", constants: str | None = None):
    """The MDP of a model file, checked to be the file the run was planned on."""
    found = _model_digest(path)
    if found != digest:
        raise SweepError(
            f"model {path}: the file changed since the run was planned (content digest "
            f"{found}, the run's {digest}); plan the runs again"
        )
    if model_format == "json":
        from stlverify.mdp.io import load_model

        return load_model(path)
    from stlverify.mdp.prism import load_jani, load_prism

    load = load_prism if model_format == "prism" else load_jani
    return load(path, constants)


@functools.lru_cache(maxsize=64)
def _decomposition(spec: str):
    from stlverify.product import as_decomposition

    return as_decomposition(spec)


@functools.lru_cache(maxsize=64)
def _formula(spec: str):
    from stlverify.stl.parse import parse

    return parse(spec)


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
        Φ (text): a formula of the paper's fragment on the F-MDP and the τ-MDP, any bounded
        formula on the compiled monitor.
    initial : int
        The initial state's index: on a grid, the cell's ``row · nx + col``.
    memory : {"fmdp", "tau", "automaton"}
        Learn on the F-MDP, on the τ-MDP, or on MDP × compiled monitor with reward 1 at
        acceptance (:func:`~stlverify.learn.qlearning.q_learning_automaton`).
    episodes : int
    seed : int
        Non-negative; the run's only source of randomness.
    beta : float, optional
        The log-sum-exp constant: the paper's 50 by default on the F-MDP and the τ-MDP; none
        (and refused) on the compiled monitor.
    gamma : float, optional
        The discount: the paper's 0.9999 by default, 1 on the compiled monitor.
    learning_rate, epsilon : Schedule, float or mapping
        α_k and ε_k (see :func:`~stlverify.learn.schedules.schedule_from_spec`); stored as
        schedules. The defaults are those of :func:`~stlverify.learn.qlearning.q_learning`,
        ``0.95^k`` and 0.1.
    grid : str or (int, int), optional
        The paper's grid world of this size (``"6x6"`` or ``(6, 6)``), with its defaults;
        stored as ``(nx, ny)``. The 6 × 6 grid when neither `grid` nor `model` is given.
    model : path, optional
        Learn on the MDP of this JSON model file (:func:`stlverify.mdp.io.load_model`)
        instead of a grid; stored as an absolute path. Its content digest becomes part of the
        run's identity, so that a changed file is not taken for the one a journal's runs
        learned on; the path is not (the same file elsewhere is the same run).
    model_digest : str, optional
        The model file's content digest (16 hex digits of its SHA-256); computed from the
        file when not given. A worker refuses to run on a file whose content no longer has it.
    model_format : {"json", "prism", "jani"}
        How `model` is read: a JSON model file, or a PRISM program or JANI model that Storm
        builds (:func:`stlverify.mdp.prism.load_prism`, the ``storm`` extra) in each worker.
    constants : str, optional
        A PRISM or JANI model's undefined constants, ``"N=4,p=0.25"``; stored sorted by
        name, so that one set of values makes one run key.
    reward : {"paper", "count", "accept"}, optional
        ``"paper"`` by default on the F-MDP and the τ-MDP; the compiled monitor's is
        ``"accept"`` (1 at acceptance), its only one.
    case : str
        A label (e.g. ``"case study 2, h = 2"``); part of the run's identity like the rest.
    checkpoints : int
        K > 0: also record the exact learning curve at K checkpoints, episodes ``⌊i · N / K⌋``
        (:func:`~stlverify.learn.curves.learning_curve`; it changes no number of the run);
        0, the default, records none. Part of the run's identity only when positive, so the
        keys of runs without a curve are those they always had.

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

    On a model file (here a two-state chain that reaches ``x = 1`` with probability 0.9):

    >>> import json, pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "chain.json"
    >>> _ = path.write_text(json.dumps({
    ...     "variables": ["x"], "states": [[0], [1]], "actions": ["go"],
    ...     "transitions": [[0, 0, 1, 0.9], [0, 0, 0, 0.1], [1, 0, 1, 1.0]], "initial": 0}))
    >>> chain = Run(spec="F[0,1] G[0,0] x > 0.5", model=path, initial=0, memory="fmdp",
    ...             episodes=50, seed=0)
    >>> chain.grid, len(chain.model_digest), round(run_one(chain).pmax, 12)
    (None, 16, 0.9)

    Any bounded formula on the compiled monitor, with a learning curve of four checkpoints:

    >>> general = Run(spec="G[0,10] (x > 1 -> F[0,3] y > 2)", initial=5, memory="automaton",
    ...               episodes=2000, seed=1, learning_rate=0.1, checkpoints=4)
    >>> general.beta, general.gamma, general.reward
    (None, 1.0, 'accept')
    >>> result = run_one(general)
    >>> [episode for episode, _, _ in result.curve]
    [500, 1000, 1500, 2000]
    >>> result.curve[-1][2] == result.pr_exact
    True
    """

    spec: str
    initial: int
    memory: str
    episodes: int
    seed: int
    beta: float | None = None
    gamma: float | None = None
    learning_rate: Schedule = DEFAULT_LEARNING_RATE
    epsilon: Schedule = DEFAULT_EPSILON
    grid: tuple[int, int] | None = None
    model: str | None = field(default=None, compare=False)
    model_digest: str | None = None
    model_format: str = "json"
    constants: str | None = None
    reward: str | None = None
    case: str = ""
    checkpoints: int = 0

    def __post_init__(self) -> None:
        def put(name: str, value: object) -> None:
            object.__setattr__(self, name, value)

        if not isinstance(self.spec, str) or not self.spec.strip():
            raise SweepError(f"spec: expected the text of a formula, got {self.spec!r}")
        if not isinstance(self.case, str):
            raise SweepError(f"case: expected a label, got {self.case!r}")
        if self.memory not in MEMORIES:
            raise SweepError(f"memory: expected one of {MEMORIES}, got {self.memory!r}")
        if self.memory == "automaton":
            _formula(self.spec)  # any bounded formula
            if self.beta is not None:
                raise SweepError(f"beta: a run on the compiled monitor is rewarded 1 at "
                                 f"acceptance and takes no β, got {self.beta!r}")
            if self.reward not in (None, AUTOMATON_REWARD):
                raise SweepError(f"reward: a run on the compiled monitor is rewarded 1 at "
                                 f"acceptance ({AUTOMATON_REWARD!r}), got {self.reward!r}")
            put("reward", AUTOMATON_REWARD)
            put("gamma", 1.0 if self.gamma is None else self.gamma)
        else:
            _decomposition(self.spec)  # the paper's fragment
            if self.reward is None:
                put("reward", "paper")
            if self.reward not in _REWARDS:
                raise SweepError(f"reward: expected one of {_REWARDS}, got {self.reward!r}")
            put("beta", 50.0 if self.beta is None else self.beta)
            put("gamma", 0.9999 if self.gamma is None else self.gamma)
        put("initial", integer_argument(self.initial, "initial", 0))
        if self.model_format not in MODEL_FORMATS:
            raise SweepError(f"model_format: expected one of {MODEL_FORMATS}, got "
                             f"{self.model_format!r}")
        if self.constants is not None:
            if self.model_format == "json":
                raise SweepError(f"constants: only a PRISM or JANI model takes them, got "
                                 f"{self.constants!r}")
            self._check_constants(put)
        if self.model is None:
            if self.model_format != "json":
                raise SweepError(f"model_format {self.model_format!r} needs a model file")
            if self.model_digest is not None:
                raise SweepError(f"model_digest: a run on a grid has none, got "
                                 f"{self.model_digest!r}")
            put("grid", _grid((6, 6) if self.grid is None else self.grid))
            nx, ny = self.grid
            if self.initial >= nx * ny:
                raise SweepError(f"initial state {self.initial} out of range "
                                 f"0..{nx * ny - 1} of the {nx}x{ny} grid")
            _check_variables(self.spec, _source(self), self.memory)
        else:
            self._check_model(put)
        put("episodes", integer_argument(self.episodes, "episodes", 1))
        put("seed", integer_argument(self.seed, "seed", 0))
        put("checkpoints", integer_argument(self.checkpoints, "checkpoints", 0))
        if self.checkpoints > self.episodes:
            raise SweepError(f"checkpoints: expected at most one per episode "
                             f"({self.episodes}), got {self.checkpoints}")
        for name in ("beta", "gamma"):
            value = getattr(self, name)
            if value is None:  # the compiled monitor's β
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise SweepError(f"{name}: expected a real number, got {value!r}")
            put(name, float(value))
        if self.beta is not None and not (self.beta > 0 and math.isfinite(self.beta)):
            raise SweepError(f"beta: expected a positive finite number, got {self.beta!r}")
        if not 0 < self.gamma <= 1:
            raise SweepError(f"gamma: expected a number in (0, 1], got {self.gamma!r}")
        for name in ("learning_rate", "epsilon"):
            try:
                put(name, schedule_from_spec(getattr(self, name), name))
            except ScheduleError as error:  # a run's parameter, like the others
                raise SweepError(str(error)) from None
        _check_rates(self.learning_rate, self.epsilon, self.episodes)

    def _check_constants(self, put: Any) -> None:
        """Constants as canonical text ``N=4,p=0.25``, so that one set of values is one key."""
        from stlverify.errors import ModelError
        from stlverify.mdp.prism import parse_constants

        if not isinstance(self.constants, str):
            raise SweepError(f"constants: expected NAME=VALUE,... text, got {self.constants!r}")
        try:
            parse_constants(self.constants)  # every name and value checked
        except ModelError as error:
            raise SweepError(str(error)) from None
        pairs = sorted(tuple(part.strip() for part in pair.split("=", 1))
                       for pair in self.constants.split(",") if pair.strip())
        put("constants", ",".join(f"{name}={value}" for name, value in pairs) or None)

    def _check_model(self, put: Any) -> None:
        if self.grid is not None:
            raise SweepError(f"grid and model: a run learns on one of them, got grid "
                             f"{self.grid!r} and model {self.model!r}")
        if not isinstance(self.model, str | os.PathLike) or not os.fspath(self.model).strip():
            raise SweepError(f"model: expected the path of a model file, got {self.model!r}")
        put("model", os.path.abspath(os.fspath(self.model)))
        if self.model_digest is None:  # a run planned now: on the file as it is
            put("model_digest", _model_digest(self.model))
            mdp = _model(self.model, self.model_digest, self.model_format, self.constants)
            if self.initial >= mdp.n_states:
                raise SweepError(f"initial state {self.initial} out of range "
                                 f"0..{mdp.n_states - 1} of the model {self.model}")
            _check_variables(self.spec, _source(self), self.memory)
        elif not (isinstance(self.model_digest, str) and len(self.model_digest) == 16
                  and all(c in "0123456789abcdef" for c in self.model_digest)):
            raise SweepError(f"model_digest: expected 16 hex digits, got {self.model_digest!r}")

    def as_dict(self) -> dict[str, Any]:
        """The run as JSON-ready data: schedules as specs, the grid as ``"NXxNY"``.

        A run on a model file has ``"grid": None`` and ``model`` and ``model_digest``; a run
        on a grid has neither of those two keys, and a run without a curve no
        ``checkpoints``, so that its key is the one it always had.
        """
        where: dict[str, Any]
        if self.model is None:
            where = {"grid": f"{self.grid[0]}x{self.grid[1]}"}
        else:
            where = {"grid": None, "model": self.model, "model_digest": self.model_digest}
            if self.model_format != "json":  # a JSON model's run keeps the key it always had
                where.update(model_format=self.model_format, constants=self.constants)
        return {
            "case": self.case,
            "spec": self.spec,
            **where,
            "initial": self.initial,
            "memory": self.memory,
            "episodes": self.episodes,
            "beta": self.beta,
            "gamma": self.gamma,
            "learning_rate": schedule_spec(self.learning_rate),
            "epsilon": schedule_spec(self.epsilon),
            "reward": self.reward,
            "seed": self.seed,
            **({"checkpoints": self.checkpoints} if self.checkpoints else {}),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Run:
        """The run of :meth:`as_dict` (or of a journal record; other keys are ignored)."""
        names = [f.name for f in dataclasses.fields(cls)]
        # absent for a run on a grid, for one without a curve; None on the compiled monitor
        optional = ("model", "model_digest", "model_format", "constants", "checkpoints", "beta")
        missing = [name for name in names if name not in data and name not in optional]
        if missing:
            raise SweepError(f"a run record needs {missing[0]!r}, got keys {sorted(data)}")
        return cls(**{name: data[name] for name in names if name in data})

    @functools.cached_property
    def configuration(self) -> str:
        """A digest of every parameter but the seed: runs that differ only in seed share it."""
        data = self.as_dict()
        del data["seed"]
        data.pop("model", None)  # where the file is does not matter; its digest does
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
    curve : tuple of (int, int, float), or None
        With ``run.checkpoints``: at each checkpoint, the episodes and environment steps so
        far and the greedy policy's exact ``Pr[Φ]`` then (:class:`LearningCurve
        <stlverify.learn.curves.LearningCurve>`), the last one `pr_exact`'s policy; None
        without.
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
    curve: tuple[tuple[int, int, float], ...] | None = None

    def episodes_to(self, epsilon: float) -> int | None:
        """The first checkpoint after which the curve stays within ε of Pmax, or None.

        :func:`stlverify.learn.curves.episodes_to` on :attr:`curve`.

        Raises
        ------
        SweepError
            For a run without a curve.
        """
        from stlverify.learn.curves import episodes_to

        if self.curve is None:
            raise SweepError(f"run {self.key} has no learning curve (checkpoints=0)")
        episodes, _, values = (np.array(column) for column in zip(*self.curve, strict=True))
        return episodes_to(values, self.pmax, episodes, epsilon)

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
            **({} if self.curve is None else {"curve": {
                "episode": [e for e, _, _ in self.curve], "steps": [n for _, n, _ in self.curve],
                "value": [v for _, _, v in self.curve]}}),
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
            for name in ("grid", "model", "model_digest", "constants", "beta", "curve"):
                if data.get(name) == "":  # a CSV cell of a column the run does not use
                    data[name] = None
            if data.get("model_format") in ("", None):
                data.pop("model_format", None)
            if data.get("checkpoints") == "":
                del data["checkpoints"]
            for name in ("learning_rate", "epsilon", "curve"):
                if isinstance(data.get(name), str):
                    data[name] = json.loads(data[name])
            for name in ("initial", "episodes", "seed", "checkpoints"):
                if isinstance(data.get(name), str):
                    data[name] = int(data[name])
            for name in ("beta", "gamma"):
                if isinstance(data.get(name), str):
                    data[name] = float(data[name])
            run = Run.from_dict(data)
            curve = data.get("curve")
            if curve is not None:
                curve = tuple(zip((int(e) for e in curve["episode"]),
                                  (int(n) for n in curve["steps"]),
                                  (float(v) for v in curve["value"]), strict=True))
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
                curve=curve,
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


def _source(run: Run) -> tuple:
    """What a run learns on, as a hashable cache key: a grid's size, or a file and its digest."""
    if run.model is None:
        return ("grid", run.grid)
    return ("model", run.model, run.model_digest, run.model_format, run.constants)


@functools.lru_cache(maxsize=16)
def _world(source: tuple):
    if source[0] == "grid":
        from stlverify.mdp.gridworld import GridWorld

        return GridWorld(*source[1])
    return _model(*source[1:])


@functools.lru_cache(maxsize=16)
def _product(spec: str, source: tuple, memory: str, memory_budget: int):
    # built once per worker process and reused by every run on it
    from stlverify.product import FlagMDP, TauMDP

    cls = FlagMDP if Memory.parse(memory) is Memory.FLAGS else TauMDP
    return cls(_world(source), _decomposition(spec), memory_budget=memory_budget)


@functools.lru_cache(maxsize=64)
def _pmax(spec: str, source: tuple, initial: int, memory_budget: int) -> float:
    from stlverify.solve.backward import max_satisfaction

    return max_satisfaction(_world(source), _decomposition(spec), initial,
                            memory_budget=memory_budget).probability


@functools.lru_cache(maxsize=64)
def _check_variables(spec: str, source: tuple, memory: str) -> None:
    # here, not in a worker: a formula over variables the states lack is refused at planning
    if memory == "automaton":
        from stlverify.errors import ModelError

        world = _world(source)
        missing = sorted(_formula(spec).variables() - set(world.variables))
        if missing:
            raise ModelError(
                f"the formula reads variable {missing[0]!r}, which the model's states do not "
                f"have (they have {', '.join(map(repr, world.variables)) or 'none'})")
        return
    from stlverify.product import label_states

    label_states(_world(source), _decomposition(spec))


@functools.lru_cache(maxsize=8)
def _problem(spec: str, source: tuple, initial: int, memory_budget: int):
    # the runs on the compiled monitor and the runs with a curve learn through a Problem,
    # which builds each product once and caches it (per worker process, for all its runs)
    from stlverify.problem import Problem

    return Problem(_world(source), spec, initial, memory_budget=memory_budget)


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run_one(run: Run, memory_budget: int = DEFAULT_MEMORY_BUDGET) -> RunResult:
    """Do one run in this process: Q-learning, then the exact judgement of its greedy policy.

    The MDP (grid or model file), the product and Pmax are cached per process
    (:func:`functools.lru_cache`), so a worker builds them once for all the runs it is given.

    Parameters
    ----------
    run : Run
    memory_budget : int
        Bytes the product, the learner's tables and the exact evaluation may use (4 GiB by
        default); not part of the run's identity, since it changes no number, only whether
        the run fits.

    Raises
    ------
    SizeError
        If something the run builds would exceed `memory_budget` (before allocating it).
    SweepError
        For a model file whose content changed since the run was planned.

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
    memory_budget = integer_argument(memory_budget, "memory_budget", 1)
    from stlverify.learn.qlearning import q_learning
    from stlverify.solve.backward import satisfaction_probability

    start = time.perf_counter()
    source = _source(run)
    world = _world(source)
    curve = None
    if run.memory == "automaton" or run.checkpoints:
        problem = _problem(run.spec, source, run.initial, memory_budget)
        learner = {"on": run.memory, "gamma": run.gamma, "learning_rate": run.learning_rate,
                   "epsilon": run.epsilon, "seed": run.seed}
        if run.memory != "automaton":
            learner.update(beta=run.beta, reward=run.reward)
        if run.checkpoints:  # the same training, its greedy policy judged at each checkpoint
            learned_curve = problem.learning_curve(run.episodes, checkpoints=run.checkpoints,
                                                   **learner)
            learned = learned_curve.result
            curve = tuple(zip(learned_curve.episodes.tolist(), learned_curve.steps.tolist(),
                              learned_curve.value.tolist(), strict=True))
        else:
            learned = problem.q_learning(run.episodes, **learner)
    else:
        product = _product(run.spec, source, run.memory, memory_budget)
        learned = q_learning(
            product, run.episodes, run.beta, run.gamma, run.learning_rate, run.epsilon,
            run.seed, initial=run.initial, reward=run.reward, progress=False,
        )
    if run.memory == "automaton":
        pr_exact = problem.probability(learned.policy)
        pmax = problem.max_probability().probability
    else:
        pr_exact = satisfaction_probability(world, _decomposition(run.spec), learned.policy,
                                            run.initial, memory_budget=memory_budget)
        pmax = _pmax(run.spec, source, run.initial, memory_budget)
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
        curve=curve,
    )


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


def _is_number_or_none(value: Any) -> bool:
    return value is None or _is_number(value)


def _is_text(value: Any) -> bool:
    return isinstance(value, str)


def _is_text_or_none(value: Any) -> bool:
    return value is None or _is_text(value)


def _is_schedule(value: Any) -> bool:
    return isinstance(value, Schedule | numbers.Real | Mapping)


def _is_model(value: Any) -> bool:
    return value is None or isinstance(value, str | os.PathLike)


def _is_grid(value: Any) -> bool:
    return value is None or isinstance(value, str) or (
        isinstance(value, tuple) and len(value) == 2
        and all(isinstance(n, numbers.Integral) for n in value)
    )


def plan(
    *,
    spec: str | Sequence[str],
    initial: int | Sequence[int],
    seed: int | Iterable[int],
    episodes: int | Sequence[int],
    memory: str | Sequence[str] = PAPER_MEMORIES,
    beta: float | None | Sequence[float | None] = None,
    gamma: float | None | Sequence[float | None] = None,
    learning_rate: Any = DEFAULT_LEARNING_RATE,
    epsilon: Any = DEFAULT_EPSILON,
    grid: Any = None,
    model: Any = None,
    model_format: str = "json",
    constants: str | None = None,
    reward: str | None | Sequence[str | None] = None,
    case: str | Sequence[str] = "",
    checkpoints: int | Sequence[int] = 0,
) -> list[Run]:
    """The runs of a sweep: every combination of the given values (seeds × parameters).

    Each argument takes one value or a sequence of alternatives (a list, a tuple, a range),
    told apart by type: a schedule is a :class:`Schedule`, a number or a mapping
    (:func:`~stlverify.learn.schedules.schedule_from_spec`); a grid is ``"6x6"`` or a pair of
    integers; a model is a path.

    Parameters
    ----------
    spec, initial, seed, episodes, memory, beta, gamma, learning_rate, epsilon, grid, model,
    reward, case, checkpoints
        As in :class:`Run`; `memory` is the paper's two, ``("fmdp", "tau")``, by default.
    model_format, constants : str
        As in :class:`Run`: one value for every run.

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
        "model": _values(model, _is_model),
        "initial": _values(initial, _is_number),
        "memory": _values(memory, _is_text),
        "episodes": _values(episodes, _is_number),
        "beta": _values(beta, _is_number_or_none),
        "gamma": _values(gamma, _is_number_or_none),
        "learning_rate": _values(learning_rate, _is_schedule),
        "epsilon": _values(epsilon, _is_schedule),
        "reward": _values(reward, _is_text_or_none),
        "checkpoints": _values(checkpoints, _is_number),
        "seed": _values(seed, _is_number),
    }
    names = list(axes)
    fixed = {} if model_format == "json" and constants is None else {
        "model_format": model_format, "constants": constants}
    return [Run(**dict(zip(names, values, strict=True)), **fixed)
            for values in itertools.product(*axes.values())]
