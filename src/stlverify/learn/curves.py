"""Exact learning curves: the greedy policy's exact value at checkpoints of a Q-learning run.

At checkpoint episode e the curve records the exact probability, from the learner's initial
state, that the greedy policy of the learner's Q-table at that moment satisfies Φ (ties broken
as :func:`~stlverify.learn.qlearning.greedy_policy` breaks them), computed by the exact
engine (:meth:`Problem.probability <stlverify.problem.Problem.probability>`) and not from
roll-outs; beside it Pmax, the regret ``Pmax − value`` and its running sum over the
checkpoints, and the episodes and environment steps so far (docs/semantics.md, "Learning
curves"). Checkpoints never change training: a checkpoint only ends a chunk of episodes
there and reads the table, so the random stream, the updates and the final table are those
of the run without checkpoints.

Every learner is covered: Q-learning on the F-MDP (the paper's log-sum-exp reward or the
count reward), on the τ-MDP, and on MDP × compiled monitor (any bounded formula), with any
schedules.

Examples
--------
Case study 1 with a constant learning rate, ten checkpoints:

>>> from stlverify import GridWorld, Problem
>>> world = GridWorld(6, 6)
>>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
>>> curve = learning_curve(problem, 2000, checkpoints=10, beta=50, learning_rate=0.1, seed=1)
>>> curve.episodes.tolist()[:3], curve.steps.tolist()[:3]       # 8 steps an episode
([200, 400, 600], [1600, 3200, 4800])
>>> round(curve.pmax, 6), bool(curve.value[-1] <= curve.pmax + 1e-12)
(0.999887, True)
>>> bool(curve.value[-1] == problem.probability(curve.result.policy))
True
"""

from __future__ import annotations

import csv
import io
import math
import numbers
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stlverify.errors import LearningError
from stlverify.policy import Policy

if TYPE_CHECKING:
    from stlverify.learn.qlearning import QLearningResult
    from stlverify.learn.schedules import Schedule
    from stlverify.problem import Problem

__all__ = [
    "CURVE_COLUMNS",
    "SPACINGS",
    "LearningCurve",
    "checkpoint_episodes",
    "learning_curve",
    "curve_csv",
    "write_curve_csv",
    "episodes_to",
    "tau_value_on_reached",
]

#: The columns of a learning curve's CSV, in order (``stlverify learn --curve``).
CURVE_COLUMNS = ("seed", "episode", "steps", "value", "pmax", "regret")

#: How :func:`checkpoint_episodes` spaces its checkpoints.
SPACINGS = ("linear", "log")


def checkpoint_episodes(
    episodes: int, count: int | None = None, every: int | None = None, spacing: str = "linear"
) -> np.ndarray:
    """The checkpoint episodes of a run: `count` of them, or every `every` episodes.

    Parameters
    ----------
    episodes : int
        N, the run's episodes.
    count : int, optional
        K checkpoints. ``spacing="linear"``: episodes ``⌊i · N / K⌋`` for i = 1 … K, from
        N/K to N in equal steps when K divides N (``stlverify learn --checkpoints K``);
        ``"log"``: K points spaced evenly in log N from 1 to N, rounded, repeats dropped (so
        possibly fewer than K).
    every : int, optional
        A checkpoint every so many episodes (its multiples up to N); instead of `count`.
    spacing : {"linear", "log"}

    Returns
    -------
    ndarray of int64
        Strictly increasing, in ``1 … N``.

    Raises
    ------
    LearningError
        For non-positive numbers, `count` above N, both or neither of `count` and `every`,
        or an unknown spacing.

    Examples
    --------
    >>> checkpoint_episodes(10_000, 4).tolist()
    [2500, 5000, 7500, 10000]
    >>> checkpoint_episodes(1000, every=300).tolist()
    [300, 600, 900]
    >>> checkpoint_episodes(1000, 4, spacing="log").tolist()
    [1, 10, 100, 1000]
    """
    episodes = _count(episodes, "episodes")
    if (count is None) == (every is None):
        raise LearningError("checkpoints: expected a count of checkpoints or every=, one of them")
    if spacing not in SPACINGS:
        raise LearningError(f"spacing: expected one of {SPACINGS}, got {spacing!r}")
    if every is not None:
        every = _count(every, "every")
        return np.arange(every, episodes + 1, every, dtype=np.int64)
    count = _count(count, "checkpoints")
    if count > episodes:
        raise LearningError(
            f"checkpoints: expected at most one per episode ({episodes}), got {count}"
        )
    if spacing == "log":
        points = np.rint(np.geomspace(1, episodes, count)).astype(np.int64)
        return np.unique(np.clip(points, 1, episodes))
    return np.arange(1, count + 1, dtype=np.int64) * episodes // count


def _count(value: object, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
        raise LearningError(f"{what}: expected a positive integer, got {value!r}")
    return int(value)


def episodes_to(value: np.ndarray, pmax: float, episodes: np.ndarray, epsilon: float) -> int | None:
    """The first checkpoint after which the value stays within `epsilon` of Pmax, or None.

    Parameters
    ----------
    value : ndarray of float, shape ``(K,)``
        The greedy policy's exact value at each checkpoint.
    pmax : float
    episodes : ndarray of int, shape ``(K,)``
        The checkpoint episodes.
    epsilon : float
        ε ≥ 0; within ε means ``Pmax − value ≤ ε``.

    Returns
    -------
    int or None
        The episode of the first checkpoint from which on every checkpoint is within ε;
        None if the last one is not (the run never settled within ε).

    Examples
    --------
    >>> import numpy as np
    >>> episodes_to(np.array([0.1, 0.9, 0.5, 0.96, 0.99]), 1.0, np.arange(1, 6) * 100, 0.05)
    400
    >>> episodes_to(np.array([0.96, 0.5]), 1.0, np.array([1, 2]), 0.05) is None
    True
    """
    if isinstance(epsilon, bool) or not isinstance(epsilon, numbers.Real) or not epsilon >= 0:
        raise LearningError(f"epsilon: expected a non-negative number, got {epsilon!r}")
    outside = np.flatnonzero(pmax - np.asarray(value, np.float64) > epsilon)
    if len(value) == 0:
        return None
    first = 0 if len(outside) == 0 else int(outside[-1]) + 1
    return None if first == len(value) else int(episodes[first])


@dataclass(frozen=True, eq=False)
class LearningCurve:
    """The exact value of a learner's greedy policy at its checkpoints.

    Attributes
    ----------
    episodes : ndarray of int64, shape ``(K,)``
        The checkpoint episodes.
    steps : ndarray of int64, shape ``(K,)``
        Environment steps so far (:attr:`QLearningResult.episode_steps
        <stlverify.learn.qlearning.QLearningResult>` summed).
    value : ndarray of float64, shape ``(K,)``
        The greedy policy's exact ``Pr[Φ]`` after each checkpoint episode.
    pmax : float
        The exact optimum ``max_π Pr^π[Φ]`` from the same initial state.
    regret : ndarray of float64, shape ``(K,)``
        ``pmax − value``.
    cumulative_regret : ndarray of float64, shape ``(K,)``
        The running sum of `regret` over the checkpoints.
    seed : int, Generator or None
        The learner's seed, as passed.
    on : str
        ``"fmdp"``, ``"tau"`` or ``"automaton"``.
    result : QLearningResult
        The training run itself (its final table, policy and timings).
    policies : tuple of Policy, or None
        The greedy policy at each checkpoint, if asked for (``keep_policies=True``).
    """

    episodes: np.ndarray
    steps: np.ndarray
    value: np.ndarray
    pmax: float
    regret: np.ndarray
    cumulative_regret: np.ndarray
    seed: int | np.random.Generator | None
    on: str
    result: QLearningResult
    policies: tuple[Policy, ...] | None = None

    def episodes_to(self, epsilon: float) -> int | None:
        """The first checkpoint after which the value stays within ε of Pmax, or None.

        :func:`episodes_to` on this curve.
        """
        return episodes_to(self.value, self.pmax, self.episodes, epsilon)

    def rows(self) -> list[dict[str, Any]]:
        """One dict per checkpoint with the keys of :data:`CURVE_COLUMNS`."""
        seed = self.seed if isinstance(self.seed, numbers.Integral) else ""
        return [
            {"seed": seed, "episode": int(e), "steps": int(n), "value": float(v),
             "pmax": float(self.pmax), "regret": float(r)}
            for e, n, v, r in zip(self.episodes, self.steps, self.value, self.regret, strict=True)
        ]


def learning_curve(
    problem: Problem,
    episodes: int,
    *,
    checkpoints: int | Sequence[int] | None = None,
    every: int | None = None,
    spacing: str = "linear",
    on: str | None = None,
    beta: float | None = None,
    gamma: float | None = None,
    learning_rate: float | Schedule | None = None,
    epsilon: float | Schedule | None = None,
    seed: int | np.random.Generator | None = None,
    reward: str = "paper",
    keep_policies: bool = False,
    compiled: bool = True,
) -> LearningCurve:
    """Learn with :meth:`Problem.q_learning` and record the exact learning curve.

    Parameters
    ----------
    problem : Problem
    episodes : int
    checkpoints : int or sequence of int, optional
        A count K (:func:`checkpoint_episodes` with `spacing`), or the checkpoint episodes
        themselves; 50 when neither this nor `every` is given.
    every : int, optional
        A checkpoint every so many episodes instead.
    spacing : {"linear", "log"}
        For a count of checkpoints.
    on, beta, gamma, learning_rate, epsilon, seed, reward, compiled
        As for :meth:`Problem.q_learning <stlverify.problem.Problem.q_learning>`.
    keep_policies : bool
        Keep each checkpoint's greedy policy in :attr:`LearningCurve.policies`.

    Returns
    -------
    LearningCurve
        Its last value is ``problem.probability(result.policy)`` when the last checkpoint is
        the last episode; its result equals, table and returns, that of
        ``problem.q_learning(...)`` without checkpoints.

    Raises
    ------
    LearningError
        For bad checkpoints, or as :meth:`Problem.q_learning` raises.

    Examples
    --------
    The τ-MDP of case study 1, log-spaced checkpoints:

    >>> from stlverify import GridWorld, Problem
    >>> world = GridWorld(6, 6)
    >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    >>> curve = learning_curve(problem, 1000, checkpoints=4, spacing="log", on="tau",
    ...                        beta=50, learning_rate=0.1, seed=0)
    >>> curve.episodes.tolist(), curve.on
    ([1, 10, 100, 1000], 'tau')
    >>> bool(np.all(curve.regret == curve.pmax - curve.value))
    True
    """
    if checkpoints is None and every is None:
        checkpoints = 50
    if isinstance(checkpoints, numbers.Integral) and not isinstance(checkpoints, bool):
        marks = checkpoint_episodes(episodes, int(checkpoints), spacing=spacing)
    elif checkpoints is None:
        marks = checkpoint_episodes(episodes, every=every)
    else:
        if every is not None:
            raise LearningError("checkpoints: expected a count, the episodes or every=, one")
        marks = checkpoints
    kept: list[Policy] = []
    same = _SameValue(problem, on, reward)

    def evaluate(policy: Policy) -> float:
        if keep_policies:
            kept.append(policy)
        return same.value(policy)

    result = problem.q_learning(
        episodes, beta, gamma, learning_rate, epsilon, seed, on=on, reward=reward,
        compiled=compiled, checkpoints=marks, evaluate=evaluate,
    )
    pmax = float(problem.max_probability().probability)
    at = np.array([e for e, _ in result.evaluations], np.int64)
    value = np.array([v for _, v in result.evaluations], np.float64)
    steps = np.cumsum(result.episode_steps)[at - 1] if len(at) else np.zeros(0, np.int64)
    regret = pmax - value
    if on is None:
        on = "fmdp" if problem.in_fragment else "automaton"
    for array in (at, steps, value, regret):
        array.setflags(write=False)
    cumulative = np.cumsum(regret)
    cumulative.setflags(write=False)
    return LearningCurve(
        episodes=at, steps=steps, value=value, pmax=pmax, regret=regret,
        cumulative_regret=cumulative, seed=seed, on=on, result=result,
        policies=tuple(kept) if keep_policies else None,
    )


#: How many evaluated policies :class:`_SameValue` remembers.
_REMEMBERED = 8


class _SameValue:
    """:meth:`Problem.probability` of each checkpoint's greedy policy, run again only when the
    policy changed where it matters.

    A policy's exact value depends only on its actions in the states it reaches (at t < T,
    with Φ open): each state's value is computed from its own action and its successors'
    values. So a greedy policy that agrees with an evaluated one on every state that one
    reached (:func:`~stlverify.learn.kernels.reached_under` on the learner's tables) reaches
    the same states with the same actions, and has the same value to the bit; the engine is
    not run for it. The last :data:`_REMEMBERED` evaluated policies are kept (a slowly
    learning table flips back and forth between a few greedy policies), the latest first.
    """

    def __init__(self, problem: Problem, on: str | None, reward: str) -> None:
        from stlverify.errors import SizeError
        from stlverify.learn.kernels import build_automaton_tables, build_tables
        from stlverify.solve.objective import undecided

        self.problem = problem
        self.seen: list[tuple[np.ndarray, np.ndarray, float]] = []
        on = on or ("fmdp" if problem.in_fragment else "automaton")
        self.on = on
        self.keep = None
        try:
            if on == "automaton":
                product = problem.automaton_product
                self.tables = build_automaton_tables(product)
                live = self.tables.live.astype(bool)
                self.keep = lambda t, states: live[states]
            else:
                product = problem.flag_mdp if on == "fmdp" else problem.tau_mdp
                self.tables = build_tables(product, "count", 1.0)  # the moves, not the reward
                if on == "tau" or product.is_exact:  # the flags decide Φ when aligned
                    sat = np.asarray(product.sat, bool).ravel()
                    decomposition = product.decomposition
                    self.keep = lambda t, states: undecided(decomposition, t, sat[states])
        except (SizeError, AttributeError):  # pragma: no cover - then every policy is run
            self.tables = None
        if self.tables is not None:
            self.start = product.initial_state(problem.initial)

    def value(self, policy: Policy) -> float:
        actions = np.asarray(policy.actions, np.int64).ravel()
        for position, (reached, before, value) in enumerate(self.seen):
            if np.array_equal(actions[reached], before):
                self.seen.insert(0, self.seen.pop(position))
                return value
        if self.on == "tau" and self.tables is not None:
            # the τ-MDP's engine sweeps every history (about 10^6 at h = 5, seconds each):
            # the greedy policy is evaluated over the histories it reaches instead
            value = tau_value_on_reached(self.problem.tau_mdp, self.tables, self.start, actions)
        else:
            value = self.problem.probability(policy)
        if self.tables is not None:
            from stlverify.learn.kernels import reached_under

            reached = reached_under(self.tables, self.start, actions, self.keep)
            self.seen.insert(0, (reached, actions[reached], value))
            del self.seen[_REMEMBERED:]
        return value


def tau_value_on_reached(tau, tables, start: int, actions: np.ndarray) -> float:
    """The exact ``Pr^π[Φ]`` of a stationary τ-MDP policy, over the histories it reaches.

    Backward induction over the layers of histories reached from `start` under ``actions``
    with Φ open (docs/semantics.md, "Implicit product"): a history decided at t has its
    verdict, an open one the expectation over its moves of positive probability
    (:attr:`QTables.positive <stlverify.learn.kernels.QTables>`, ``P_a`` read from the
    model's matrices). Equal to :meth:`Problem.probability` on the same policy up to
    rounding (the tests hold them within 1e-12), and far cheaper on a large τ-MDP, whose
    exact engine sweeps every history.

    Parameters
    ----------
    tau : TauMDP
    tables : QTables
        The Q-learning kernel's tables of `tau` (:func:`~stlverify.learn.kernels.build_tables`).
    start : int
        The initial history.
    actions : ndarray of int, shape ``(n,)``
        The action in each history.

    Returns
    -------
    float
    """
    from stlverify.solve.objective import decide, undecided

    decomposition = tau.decomposition
    T = decomposition.T
    A, D = tables.n_actions, tables.width
    sat = np.asarray(tau.sat, bool)
    last = np.asarray(tau.last, np.int64)
    columns = np.arange(D)
    transitions = tau.mdp.transitions
    layers, steps = [np.array([start], np.int64)], []
    for t in range(T):  # a loop over time layers: forward, under the policy
        layer = layers[t]
        open_ = undecided(decomposition, t, sat[layer])
        source = layer[open_]
        chosen = np.asarray(actions[source], np.int64)
        moves = tables.positive[((last[source] * A + chosen) * D)[:, None] + columns].astype(bool)
        following = tables.next_state[source[:, None] * D + columns].astype(np.int64)
        layers.append(np.unique(following[moves]))
        steps.append((open_, source, chosen, moves, following))
    values = decide(decomposition, T, sat[layers[T]], np.zeros(len(layers[T])))
    for t in range(T - 1, -1, -1):  # a loop over time layers: backward
        open_, source, chosen, moves, following = steps[t]
        probability = np.zeros(moves.shape)
        rows, cols = np.nonzero(moves)
        for action in np.unique(chosen):  # a loop over actions
            pick = chosen[rows] == action
            probability[rows[pick], cols[pick]] = np.asarray(
                transitions[int(action)][last[source[rows[pick]]],
                                         last[following[rows[pick], cols[pick]]]]).ravel()
        position = np.searchsorted(layers[t + 1], following)
        position[~moves] = 0
        gathered = np.where(moves, values[np.minimum(position, len(values) - 1)]
                            if len(values) else 0.0, 0.0)
        continuation = np.zeros(len(layers[t]))
        continuation[open_] = (probability * gathered).sum(axis=1)
        values = decide(decomposition, t, sat[layers[t]], continuation)
    return float(np.clip(values[0], 0.0, 1.0))


def curve_csv(curves: Iterable[LearningCurve], columns: Sequence[str] = CURVE_COLUMNS,
              extra: Sequence[dict[str, Any]] | None = None) -> str:
    """The curves as CSV text, one row per checkpoint, the header `columns` first.

    Parameters
    ----------
    curves : iterable of LearningCurve
    columns : sequence of str
        :data:`CURVE_COLUMNS` by default; more columns (say ``memory``) are read from
        `extra`, one dict per curve.
    extra : sequence of dict, optional

    Returns
    -------
    str

    Notes
    -----
    Numbers are written with :func:`repr`, so a value read back with :func:`float` is the
    curve's to the bit.

    Examples
    --------
    >>> from stlverify import GridWorld, Problem
    >>> world = GridWorld(6, 6)
    >>> problem = Problem(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    >>> curve = learning_curve(problem, 100, checkpoints=2, beta=50, seed=3)
    >>> print(curve_csv([curve]).splitlines()[0])
    seed,episode,steps,value,pmax,regret
    """
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(columns)
    curves = list(curves)
    extra = [{}] * len(curves) if extra is None else list(extra)
    for curve, more in zip(curves, extra, strict=True):
        for row in curve.rows():
            row = {**row, **more}
            writer.writerow([_cell(row[column]) for column in columns])
    return out.getvalue()


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    return str(value)


def write_curve_csv(path: str | os.PathLike[str], curves: Iterable[LearningCurve],
                    columns: Sequence[str] = CURVE_COLUMNS,
                    extra: Sequence[dict[str, Any]] | None = None) -> None:
    """Write :func:`curve_csv` to `path` atomically (:func:`stlverify.files.write_atomically`)."""
    from stlverify.files import write_atomically

    write_atomically(path, curve_csv(curves, columns, extra))
