"""Tabular ε-greedy Q-learning on the F-MDP or the τ-MDP (paper eq. (5)), episodes in a kernel.

Each episode starts at the initial product state and runs the steps ``t = 0 … T``: at ``x_t`` an
ε-greedy action (with probability ε_k a uniformly random one, else the greedy argmax, ties to
the lowest index; both among the actions the state offers, docs/semantics.md, "Enabled
actions"), a sampled next state ``x_{t+1}``, the reward ``r_t = R(x_t, t)`` and the
update of eq. (5), ``Q(x_t, a_t) ← (1 − α_k) Q(x_t, a_t) + α_k [r_t + γ max_a Q(x_{t+1}, a)]``;
``t = T`` is terminal (target ``r_T``), so an episode makes ``T + 1`` updates. The reward is
the paper's, ``e^{β·sat}`` (outer F) or ``−e^{−β·sat}`` (outer G) at window times and 0 at
others, or the count form ``sat`` (docs/semantics.md, "Rewards and the count form").

The random numbers are drawn from one :class:`numpy.random.Generator` in chunks of episodes,
outside the compiled kernel (:mod:`stlverify.learn.kernels`), so the Q-table depends on the
seed alone — not on the chunking, on ``evaluate_every`` or ``checkpoints``, or on whether
the kernel or its plain-Python twin ran. A checkpoint only ends a chunk there and reads the
Q-table: the stream of uniforms, the updates and the final table are those of a run without
checkpoints (docs/semantics.md, "Learning curves"; the tests compare them).
"""

from __future__ import annotations

import math
import numbers
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from stlverify.errors import LearningError, SizeError
from stlverify.budget import MemoryBudget
from stlverify.learn.kernels import (
    UNIFORMS_PER_STEP,
    tables_bytes,
    build_automaton_tables,
    build_tables,
    q_learning_kernel,
    q_learning_twin,
    warm_up,
)
from stlverify.learn.schedules import (
    Constant,
    Exponential,
    Schedule,
    exploration_rates,
    learning_rates,
)
from stlverify.policy import Policy
from stlverify.product import FlagMDP, TauMDP
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.backward import evaluate_satisfaction
from stlverify.solve.backward import evaluate_probability
from stlverify.solve.objective import check_reward_beta
from stlverify.validation import as_generator, check_count

__all__ = [
    "LearningError",
    "QLearningResult",
    "q_learning",
    "greedy_policy",
    "q_learning_automaton",
    "greedy_automaton_policy",
    "REWARDS",
    "AUTOMATON_REWARD",
    "checkpoint_list",
]

#: The reward forms :func:`q_learning` accepts.
REWARDS = ("paper", "count")

#: The reward of :func:`q_learning_automaton`, as its results name it: 1 at acceptance.
AUTOMATON_REWARD = "accept"

#: Updates per chunk of episodes (one array of uniforms): 3 · 8 bytes each, 24 MiB a chunk.
CHUNK_UPDATES = 1 << 20
#: The plain-Python twin runs about 10^5 updates a second: smaller chunks for its progress bar.
TWIN_CHUNK_UPDATES = 1 << 14
#: Runs of at least this many updates show a progress bar (when ``progress=True``).
PROGRESS_FROM = 50_000_000
TWIN_PROGRESS_FROM = 200_000


@dataclass(frozen=True, eq=False)
class QLearningResult:
    """What :func:`q_learning` learned, and how long it took.

    Attributes
    ----------
    q : ndarray of float64, shape ``(X, A)``
        The learned Q-table over product states (F-MDP or automaton index ``s · M + m``, or
        τ-MDP history) and actions; read-only; −∞ where the action is not enabled
        (:attr:`MDP.enabled`).
    policy : Policy
        The greedy stationary policy (ties to the lowest action): ``Policy("flags", (S, M))``
        on an F-MDP, ``Policy("tau", (n,))`` on a τ-MDP, ``Policy("automaton", (S, M))`` on
        MDP × compiled monitor (:func:`q_learning_automaton`).
    returns : ndarray of float64, shape ``(episodes,)``
        The undiscounted return ``Σ_t r_t`` of each episode.
    evaluations : list of (int, float)
        ``(episode, value of the greedy policy after it)`` at each checkpoint (every
        `evaluate_every` episodes, or the given `checkpoints`): its exact Pr by default.
    updates : int
        Q-updates made, ``episodes · (T + 1)``.
    train_seconds : float
        Time in the kernel calls only (compilation excluded).
    q_entries : int
        ``X · A``.
    episodes : int
    beta, gamma : float
        β is NaN for :func:`q_learning_automaton`, which has none.
    seed : int, Generator or None
        As passed.
    reward : str
        ``"paper"`` or ``"count"``; ``"accept"`` for :func:`q_learning_automaton`.
    initial : int
        The MDP state every episode started in.
    episode_steps : ndarray of int64, shape ``(episodes,)``
        The environment steps of each episode: ``T + 1`` on the F-MDP and the τ-MDP (an
        episode runs every step, as the paper's rewards go on after Φ is decided); on MDP ×
        compiled monitor the steps until Φ is decided, where :class:`~stlverify.envs.
        AutomatonEnv` ends its episode.
    """

    q: np.ndarray
    policy: Policy
    returns: np.ndarray
    evaluations: list[tuple[int, float]]
    updates: int
    train_seconds: float
    q_entries: int
    episodes: int
    beta: float
    gamma: float
    seed: int | np.random.Generator | None
    reward: str
    initial: int
    episode_steps: np.ndarray | None = None

    @property
    def updates_per_second(self) -> float:
        """``updates / train_seconds`` (``inf`` for a run too short to time)."""
        return self.updates / self.train_seconds if self.train_seconds > 0 else math.inf


def greedy_policy(product: FlagMDP | TauMDP, q: np.ndarray) -> Policy:
    """The greedy stationary policy of a Q-table, ties to the lowest action, never a disabled one.

    Parameters
    ----------
    product : FlagMDP or TauMDP
    q : ndarray, shape ``(X, A)`` or ``(X · A,)``

    Returns
    -------
    Policy
        ``"flags"`` of shape ``(S, M)``, or ``"tau"`` of shape ``(n,)``.

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> fmdp = FlagMDP(GridWorld(6, 6), "F[0,6] G[0,1] (x>4 & y>4)")
    >>> q = np.zeros((fmdp.n_states, fmdp.n_actions))
    >>> q[5, 2] = q[5, 7] = 1.0                     # state 2, flag 1: a tie between W and NE
    >>> greedy_policy(fmdp, q).action(0, state=2, memory=1)
    2
    """
    q = np.asarray(q).reshape(product.n_states, product.n_actions)
    if not product.mdp.all_enabled:  # the argmax over the enabled actions only
        q = np.where(product.enabled(np.arange(product.n_states)), q, -np.inf)
    actions = q.argmax(axis=1)
    if isinstance(product, TauMDP):
        return Policy("tau", actions)
    return Policy("flags", actions.reshape(product.shape))


def _check_product(product: object) -> None:
    if not isinstance(product, FlagMDP | TauMDP):
        raise LearningError(
            f"product: expected a FlagMDP or a TauMDP, got {type(product).__name__}"
        )


def _real_in(value: object, what: str, low: float, high: float, low_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise LearningError(f"{what}: expected a real number, got {value!r}")
    value = float(value)
    inside = (value > low if low_open else value >= low) and value <= high
    if not inside:
        bracket = "(" if low_open else "["
        raise LearningError(f"{what}: expected a number in {bracket}{low}, {high}], got {value!r}")
    return value


def q_learning(
    product: FlagMDP | TauMDP,
    episodes: int,
    beta: float,
    gamma: float = 0.9999,
    learning_rate: float | Schedule = Exponential(0.95),
    epsilon: float | Schedule = Constant(0.1),
    seed: int | np.random.Generator | None = None,
    *,
    initial: int | None = None,
    reward: str = "paper",
    evaluate_every: int | None = None,
    progress: bool = False,
    compiled: bool = True,
    memory_budget: int | None = None,
    checkpoints: Iterable[int] | None = None,
    evaluate: Callable[[Policy], float] | None = None,
) -> QLearningResult:
    """Learn a stationary policy on an F-MDP or τ-MDP by ε-greedy tabular Q-learning (eq. (5)).

    Parameters
    ----------
    product : FlagMDP or TauMDP
        Where to learn: the paper's F-MDP or the τ-MDP baseline.
    episodes : int
        Number of episodes N, each of ``T + 1`` steps from the initial state.
    beta : float
        The log-sum-exp constant β > 0 of the paper's reward.
    gamma : float
        Discount factor γ ∈ (0, 1]; the paper's 0.9999 by default.
    learning_rate : float or Schedule
        α_k ∈ (0, 1] per episode k = 1 … N; the paper's ``Exponential(0.95)`` (``0.95^k``)
        by default. A number is a :class:`~stlverify.learn.schedules.Constant`.
    epsilon : float or Schedule
        ε_k ∈ [0, 1], the probability of a uniformly random action; 0.1 by default (the
        paper does not state its exploration).
    seed : int, numpy.random.Generator or None
        The only source of randomness; the same seed gives the same Q-table.
    initial : int, optional
        The initial MDP state; defaults to the model's.
    reward : {"paper", "count"}
        ``"paper"``: ``e^{β·sat}`` (outer F) or ``−e^{−β·sat}`` (outer G) at window times,
        else 0; ``"count"``: ``sat`` at window times (docs/semantics.md, "Rewards and the count
        form"), which never overflows.
    evaluate_every : int, optional
        Every so many episodes, evaluate the greedy policy exactly on `product`
        (:func:`~stlverify.solve.backward.evaluate_satisfaction`; a flag policy on
        :meth:`FlagMDP.judged <stlverify.product.FlagMDP.judged>`, built once) into
        ``evaluations``.
    checkpoints : iterable of int, optional
        The episodes after which to evaluate instead (strictly increasing, in
        ``1 … episodes``); not with `evaluate_every`. Neither changes a number of the run.
    evaluate : callable, optional
        ``evaluate(policy) -> float``, called with the greedy policy
        (:func:`greedy_policy`, ties as the result's) at each checkpoint; the exact
        evaluation on `product` by default. :mod:`stlverify.learn.curves` passes
        :meth:`Problem.probability <stlverify.problem.Problem.probability>`.
    progress : bool
        Show a progress bar on stderr for long runs (off by default: library code does not
        print unless asked).
    compiled : bool
        Run the numba kernel (default) or its plain-Python twin (slow; for checking).
    memory_budget : int, optional
        Bytes the model, the product, the kernel's tables, the Q-table, the schedules and
        the random numbers of one chunk may take together; the product's budget by default.

    Returns
    -------
    QLearningResult

    Raises
    ------
    LearningError
        For a product that is neither a FlagMDP nor a TauMDP, a non-positive `episodes` or
        `evaluate_every`, bad `checkpoints`, a bad β (not positive, or so large that the
        paper's reward overflows), γ outside (0, 1], an unknown `reward`.
    ScheduleError
        For learning rates outside (0, 1] or exploration rates outside [0, 1].
    ModelError
        For a bad initial state.
    SizeError
        Before allocating, if the tables, the Q-table, the schedules and one chunk's random
        numbers would exceed the memory budget (counted on top of the model and product).

    Examples
    --------
    Case study 1 with the paper's parameters (2000 episodes, β = 50, γ = 0.9999,
    ``α_k = 0.95^k``), judged exactly against the optimum:

    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.solve.backward import max_satisfaction
    >>> world = GridWorld(6, 6)
    >>> spec, start = "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5)
    >>> result = q_learning(FlagMDP(world, spec), 2000, beta=50, seed=1, initial=start,
    ...                     evaluate_every=1000)
    >>> result.updates, result.q.shape, result.policy.memory
    (16000, (72, 9), 'flags')
    >>> [episode for episode, _ in result.evaluations]
    [1000, 2000]
    >>> pmax = max_satisfaction(world, spec, start).probability
    >>> result.evaluations[-1][1] <= pmax + 1e-12
    True
    """
    _check_product(product)
    episodes = check_count(episodes, "episodes", error=LearningError)
    if reward not in REWARDS:
        raise LearningError(f"reward: expected one of {REWARDS}, got {reward!r}")
    decomposition = product.decomposition
    beta = check_reward_beta(beta, decomposition, reward, LearningError)
    gamma = _real_in(gamma, "gamma", 0.0, 1.0, low_open=True)
    checkpoints = checkpoint_list(episodes, evaluate_every, checkpoints)
    if memory_budget is None:
        memory_budget = product.memory_budget
    budget = MemoryBudget(memory_budget, used=getattr(product, "memory_bytes", 0))
    adjacency = product.mdp.adjacency()
    width = max(int(np.diff(adjacency.indptr).max(initial=0)), 1)
    steps = product.decomposition.T + 1
    chunk_updates = CHUNK_UPDATES if compiled else TWIN_CHUNK_UPDATES
    chunk = min(episodes, max(1, chunk_updates // steps))
    budget.reserve(
        tables_bytes(product, width)
        + product.n_states * product.n_actions * 8 * 3  # the Q-table, its copy, the policy
        + episodes * 8 * 3  # schedules and per-episode returns
        + chunk * steps * UNIFORMS_PER_STEP * 8,  # one chunk's random numbers
        f"{episodes} episodes of Q-learning on {product.n_states} product states",
    )
    rng = as_generator(seed, error=LearningError)
    alphas = learning_rates(learning_rate, episodes)
    epsilons = exploration_rates(epsilon, episodes)
    start_state = product.initial_state(initial)
    tables = build_tables(product, reward, beta)
    steps = tables.steps
    # written now, so that first touches of the table's pages are not counted as training
    q = tables.initial_q()  # −∞ where an action is disabled
    returns = np.empty(episodes)
    lengths = np.empty(episodes, np.int64)
    updates = episodes * steps
    if evaluate is None:
        judged = product.judged() if isinstance(product, FlagMDP) and len(checkpoints) else None

        def evaluate(policy: Policy) -> float:
            return evaluate_satisfaction(product, policy, initial, judged=judged)

    def value(q_now: np.ndarray) -> float:
        return evaluate(greedy_policy(product, q_now))

    seconds, evaluations = train(q, tables, start_state, gamma, alphas, epsilons, rng, returns,
                                 chunk, compiled, progress, checkpoints, value, lengths)
    q_table = q.reshape(tables.n_states, tables.n_actions)
    q_table.setflags(write=False)
    returns.setflags(write=False)
    lengths.setflags(write=False)
    return QLearningResult(
        q=q_table,
        policy=greedy_policy(product, q_table),
        returns=returns,
        evaluations=evaluations,
        updates=updates,
        train_seconds=seconds,
        q_entries=product.n_q_entries,
        episodes=episodes,
        beta=beta,
        gamma=gamma,
        seed=seed,
        reward=reward,
        initial=int(tables.mdp_state[start_state]),
        episode_steps=lengths,
    )


# ---------------------------------------------------------------------------------------------
# Any bounded formula: Q-learning on MDP × compiled monitor


def checkpoint_list(
    episodes: int, evaluate_every: int | None, checkpoints: Iterable[int] | None
) -> np.ndarray:
    """The episodes after which a run evaluates: ``evaluate_every``'s multiples, or `checkpoints`.

    Returns
    -------
    ndarray of int64
        Strictly increasing, in ``1 … episodes``; empty for neither.

    Raises
    ------
    LearningError
        For both given, a non-positive `evaluate_every`, or checkpoints that are not
        integers, not strictly increasing, or outside ``1 … episodes``.

    Examples
    --------
    >>> checkpoint_list(10, 4, None).tolist(), checkpoint_list(10, None, [1, 10]).tolist()
    ([4, 8], [1, 10])
    """
    if evaluate_every is not None and checkpoints is not None:
        raise LearningError("checkpoints: expected evaluate_every or checkpoints, not both")
    if evaluate_every is not None:
        every = check_count(evaluate_every, "evaluate_every", error=LearningError)
        return np.arange(every, episodes + 1, every, dtype=np.int64)
    if checkpoints is None:
        return np.zeros(0, np.int64)
    values = list(checkpoints)
    if not all(isinstance(e, numbers.Integral) and not isinstance(e, bool) for e in values):
        raise LearningError(f"checkpoints: expected episode numbers (integers), got {values!r}")
    found = np.asarray(values, np.int64)
    if len(found) and (found[0] < 1 or found[-1] > episodes or np.any(np.diff(found) <= 0)):
        raise LearningError(
            f"checkpoints: expected strictly increasing episodes in 1..{episodes}, got "
            f"{values[:5]}{'...' if len(values) > 5 else ''}"
        )
    return found


def train(q, tables, start_state, gamma, alphas, epsilons, rng, returns, chunk, compiled,
          progress, checkpoints, evaluate, lengths=None) -> tuple[float, list[tuple[int, float]]]:
    """Run the episodes in chunks of `chunk` on the kernel or its twin, updating `q` in place.

    Consecutive chunks draw from one stream of `rng`, so the chunking changes no number: a
    checkpoint (an episode of the array `checkpoints`) only ends a chunk there, and
    ``evaluate(q)`` reads the table after it; its value is recorded. Returns the seconds spent
    in the kernel (the evaluations excluded) and the evaluations ``(episodes, value)``.
    `lengths`, if given, receives each episode's environment steps.
    """
    episodes, steps = len(alphas), tables.steps
    if compiled:
        warm_up()
        run, long_run = q_learning_kernel, PROGRESS_FROM
    else:
        run, long_run = q_learning_twin, TWIN_PROGRESS_FROM
    if lengths is None:
        lengths = np.empty(episodes, np.int64)
    bar = None
    if progress and episodes * steps >= long_run:
        from tqdm import tqdm

        bar = tqdm(total=episodes, unit="episode", file=sys.stderr, desc="Q-learning")
    seconds = 0.0
    evaluations: list[tuple[int, float]] = []
    begin, following = 0, 0  # following: the index of the next checkpoint
    try:
        while begin < episodes:
            end = min(begin + chunk, episodes)
            if following < len(checkpoints):
                end = min(end, int(checkpoints[following]))
            uniforms = rng.random((end - begin, steps, UNIFORMS_PER_STEP))
            clock = time.perf_counter()
            run(q, tables, start_state, gamma, alphas[begin:end], epsilons[begin:end],
                uniforms, returns[begin:end], lengths[begin:end])
            seconds += time.perf_counter() - clock
            if bar is not None:
                bar.update(end - begin)
            if following < len(checkpoints) and end == checkpoints[following]:
                evaluations.append((end, evaluate(q)))
                following += 1
            begin = end
    finally:
        if bar is not None:
            bar.close()
    return seconds, evaluations


def greedy_automaton_policy(product: AutomatonProduct, q: np.ndarray) -> Policy:
    """The greedy stationary ``"automaton"`` policy of a Q-table over ``(s, m)``, ties to the
    lowest action.

    Parameters
    ----------
    product : AutomatonProduct
    q : ndarray, shape ``(S · M, A)`` or ``(S · M · A,)``

    Returns
    -------
    Policy
        Memory ``"automaton"``, shape ``(S, M)``: what
        :func:`~stlverify.solve.backward.evaluate_probability` evaluates exactly.

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> product = AutomatonProduct(GridWorld(6, 6), "F[0,5] (x>1 U[0,2] y>2)")
    >>> q = np.zeros((product.n_states, product.n_actions))
    >>> q[product.encode(3, 0), 4] = 1.0
    >>> policy = greedy_automaton_policy(product, q)
    >>> policy.memory, policy.actions.shape == product.shape, policy.action(0, 3, memory=0)
    ('automaton', True, 4)
    """
    if not isinstance(product, AutomatonProduct):
        raise LearningError(
            f"product: expected an AutomatonProduct, got {type(product).__name__}"
        )
    q = np.asarray(q, np.float64).reshape(product.n_states, product.n_actions)
    enabled = np.repeat(product.mdp.enabled, product.shape[1], axis=0)
    # the argmax over the enabled actions only (a table never trained there may hold 0)
    actions = np.where(enabled, q, -np.inf).argmax(axis=1)
    return Policy("automaton", actions.reshape(product.shape))


def q_learning_automaton(
    product: AutomatonProduct,
    episodes: int,
    gamma: float = 1.0,
    learning_rate: float | Schedule = Constant(0.1),
    epsilon: float | Schedule = Constant(0.1),
    seed: int | np.random.Generator | None = None,
    *,
    initial: int | None = None,
    evaluate_every: int | None = None,
    progress: bool = False,
    compiled: bool = True,
    memory_budget: int | None = None,
    checkpoints: Iterable[int] | None = None,
    evaluate: Callable[[Policy], float] | None = None,
) -> QLearningResult:
    """Learn a policy for any bounded formula by ε-greedy Q-learning on MDP × compiled monitor.

    The learner of :func:`q_learning` on :class:`~stlverify.product.automaton.AutomatonProduct`
    instead of an F-MDP, with the reward of Problem 1 itself: 1 at the step where the compiled
    monitor accepts Φ, 0 otherwise, and the episode over once Φ is decided (accepted or
    rejected) — at ``t = T`` at the latest, where the verdict is total (docs/semantics.md,
    "Beyond the fragment"). An episode's return is therefore 1 exactly when its trajectory
    satisfies Φ, and with γ = 1 the optimal Q-values are the probabilities of Problem 1:
    ``max_a Q*((s, m), a)`` is the largest probability of satisfying what the monitor state m
    still asks for, from s.

    **No time in the state.** A state of the compiled monitor is a residual formula: it carries
    the relative time itself, and what it still asks for is decided within its own horizon,
    whatever the absolute time it is reached at. So the value of ``(s, m)`` does not depend on
    t and a stationary policy over ``(s, m)`` attains Pmax; the Q-table is ``(S · M, A)``, not
    time-indexed. (The tests check that the exact solver's time-indexed optimum, read at the
    first time each monitor state occurs, is such a stationary policy and attains Pmax.)

    The episodes run in the compiled kernel of :mod:`stlverify.learn.kernels` on the tables of
    :func:`~stlverify.learn.kernels.build_automaton_tables`: a decided monitor state is an
    absorbing state of reward 0 whose Q-values stay exactly 0, so the kernel's fixed ``T + 1``
    steps per episode learn what episodes ending at the decision learn, bit for bit.

    Parameters
    ----------
    product : AutomatonProduct
        MDP × the monitor compiled from Φ (any bounded formula).
    episodes : int
        Number of episodes N, each from ``(s_0, initial monitor state)``.
    gamma : float
        Discount factor γ ∈ (0, 1]; 1 by default, so that Q estimates probabilities (γ < 1
        prefers policies that accept sooner).
    learning_rate : float or Schedule
        α_k ∈ (0, 1] per episode; ``Constant(0.1)`` by default (the paper's ``0.95^k`` stops
        learning after about a hundred episodes).
    epsilon : float or Schedule
        ε_k ∈ [0, 1], the probability of a uniformly random action; 0.1 by default.
    seed : int, numpy.random.Generator or None
        The only source of randomness; the same seed gives the same Q-table.
    initial : int, optional
        The initial MDP state; defaults to the model's.
    evaluate_every : int, optional
        Every so many episodes, evaluate the greedy policy exactly
        (:func:`~stlverify.solve.backward.evaluate_probability`) into ``evaluations``.
    checkpoints : iterable of int, optional
        The episodes after which to evaluate instead (strictly increasing, in
        ``1 … episodes``); not with `evaluate_every`. Neither changes a number of the run.
    evaluate : callable, optional
        ``evaluate(policy) -> float``, called with the greedy policy
        (:func:`greedy_automaton_policy`, ties as the result's) at each checkpoint; the exact
        evaluation on `product` by default. :mod:`stlverify.learn.curves` passes
        :meth:`Problem.probability <stlverify.problem.Problem.probability>`.
    progress : bool
        Show a progress bar on stderr for long runs.
    compiled : bool
        Run the numba kernel (default) or its plain-Python twin (slow; for checking).
    memory_budget : int, optional
        Bytes the model, the product, the tables, the Q-table, the schedules and one chunk's
        random numbers may take together; the product's budget by default.

    Returns
    -------
    QLearningResult
        ``q`` over product states ``s · M + m``; ``policy`` a stationary ``"automaton"``
        policy of shape ``(S, M)`` (:func:`greedy_automaton_policy`); ``returns`` each
        episode's 0 or 1; ``reward`` is ``"accept"`` and ``beta`` NaN (no β here);
        ``updates`` counts the kernel's ``N · (T + 1)`` updates, those after a decision
        (which change nothing) included.

    Raises
    ------
    LearningError
        For a product that is no AutomatonProduct, a non-positive `episodes` or
        `evaluate_every`, bad `checkpoints`, γ outside (0, 1].
    ScheduleError
        For learning rates outside (0, 1] or exploration rates outside [0, 1].
    ModelError
        For a bad initial state.
    SizeError
        Before allocating, if the tables, the Q-table, the schedules and one chunk's random
        numbers would exceed the memory budget.

    Examples
    --------
    The response pattern, outside the paper's fragment, on its grid from the corner cell
    (5, 0): the learned policy is evaluated exactly and compared with the optimum.

    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.solve.backward import evaluate_probability, solve_probability
    >>> world = GridWorld(6, 6)
    >>> product = AutomatonProduct(world, "G[0,10] (x > 1 -> F[0,3] y > 2)")
    >>> result = q_learning_automaton(product, 3000, seed=1, initial=5)
    >>> result.policy.memory, result.q.shape, result.reward
    ('automaton', (1440, 9), 'accept')
    >>> pmax = solve_probability(product, 5).probability
    >>> learned = evaluate_probability(product, result.policy, 5)
    >>> round(pmax, 6), bool(pmax - 0.01 < learned <= pmax + 1e-12)
    (0.996746, True)
    """
    if not isinstance(product, AutomatonProduct):
        raise LearningError(
            f"product: expected an AutomatonProduct (any bounded formula), got "
            f"{type(product).__name__}"
        )
    episodes = check_count(episodes, "episodes", error=LearningError)
    gamma = _real_in(gamma, "gamma", 0.0, 1.0, low_open=True)
    checkpoints = checkpoint_list(episodes, evaluate_every, checkpoints)
    if memory_budget is None:
        memory_budget = product.memory_budget
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    adjacency = product.mdp.adjacency()
    width = max(int(np.diff(adjacency.indptr).max(initial=0)), 1)
    steps = product.horizon + 1
    chunk_updates = CHUNK_UPDATES if compiled else TWIN_CHUNK_UPDATES
    chunk = min(episodes, max(1, chunk_updates // steps))
    budget.reserve(
        tables_bytes(product, width)
        + product.n_states * product.n_actions * 8 * 3  # the Q-table, its copy, the policy
        + episodes * 8 * 3  # schedules and per-episode returns
        + chunk * steps * UNIFORMS_PER_STEP * 8,  # one chunk's random numbers
        f"{episodes} episodes of Q-learning on {product.n_states} product states",
    )
    rng = as_generator(seed, error=LearningError)
    alphas = learning_rates(learning_rate, episodes)
    epsilons = exploration_rates(epsilon, episodes)
    start_state = product.initial_state(initial)
    tables = build_automaton_tables(product)
    q = tables.initial_q()  # −∞ where an action is disabled
    returns = np.empty(episodes)
    lengths = np.empty(episodes, np.int64)
    if evaluate is None:

        def evaluate(policy: Policy) -> float:
            return evaluate_probability(product, policy, initial)

    def value(q_now: np.ndarray) -> float:
        return evaluate(greedy_automaton_policy(product, q_now))

    seconds, evaluations = train(q, tables, start_state, gamma, alphas, epsilons, rng, returns,
                                 chunk, compiled, progress, checkpoints, value, lengths)
    q_table = q.reshape(tables.n_states, tables.n_actions)
    q_table.setflags(write=False)
    returns.setflags(write=False)
    lengths.setflags(write=False)
    return QLearningResult(
        q=q_table,
        policy=greedy_automaton_policy(product, q_table),
        returns=returns,
        evaluations=evaluations,
        updates=episodes * steps,
        train_seconds=seconds,
        q_entries=tables.n_states * tables.n_actions,
        episodes=episodes,
        beta=math.nan,
        gamma=gamma,
        seed=seed,
        reward=AUTOMATON_REWARD,
        initial=int(tables.mdp_state[start_state]),
        episode_steps=lengths,
    )
