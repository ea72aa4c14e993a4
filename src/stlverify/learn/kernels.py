"""The compiled tabular Q-learning kernel (paper eq. (5)), its flat tables, and its plain twin.

Q-learning cannot be vectorised over steps — each update reads what the one before wrote — so
the episodes run in one small numba kernel over flat tables built once, vectorised, from the
product (:func:`build_tables`):

- ``mdp_state[x]``: the MDP state of product state x;
- ``next_state[x · D + j]``: the product state after the j-th *move* of x, the moves being the
  row of x's MDP state in ``mdp.adjacency()`` (sorted, padded to the widest row, D); the
  F-MDP's is ``s' · M + next_monitor[class_of[s], m]``, the τ-MDP's the history after
  appending ``s'`` (from ``histories.successors()``);
- ``cumulative[(s · A + a) · D + j]``: the running sum of ``P_a(s, ·)`` over those moves,
  normalised, so the next move is the first j with ``cumulative > u`` for a uniform
  ``u ∈ [0, 1)`` — a short linear scan, which skips moves of probability 0 (their running sum
  does not grow); the last move of positive probability, and any after it, hold 2, a guard
  that ends the scan inside the row whatever the rounding;
- ``reward[x]``: the reward of product state x at a window time, ``reward_on[t]``: whether t
  is one.
- ``live[x]``: 1 where a step from x is a step of the environment (every state of the F-MDP
  and the τ-MDP, whose episodes run all ``T + 1`` steps; on MDP × compiled monitor the states
  where Φ is still open, since that environment ends its episode at the decision), so that
  the kernel counts each episode's environment steps (``lengths``) for the learning curves;
- ``offered[offered_indptr[s] : offered_indptr[s + 1]]``: the actions MDP state s offers
  (:attr:`MDP.enabled`), ascending. Where an action is disabled its Q-value is −∞ from the
  start and never updated, so the greedy argmax and the bootstrap's max skip it with no test;
  a random action is drawn among the offered ones (one test per exploring step, only when
  some action is disabled somewhere: the all-enabled model keeps the plain draw).

All randomness comes in as an array of uniforms, three per step (ε-test, random action, next
state), drawn outside the kernel, so the kernel and its twin see the same numbers and give
bit-identical Q-tables. The twin (:func:`q_learning_twin`) is written for reading, not speed
— argmax with NumPy, the next move by binary search — and is the reference the tests hold
the kernel to.

Examples
--------
>>> import numpy as np
>>> from stlverify.mdp.model import MDP
>>> from stlverify.product import FlagMDP
>>> mdp = MDP.from_dense([[[0.0, 1.0], [0.0, 1.0]]], {"x": [0.0, 1.0]}, initial=0)
>>> tables = build_tables(FlagMDP(mdp, "F[0,1] G[0,0] x > 0.5"), reward="count", beta=1.0)
>>> tables.next_state.tolist(), tables.reward.tolist(), tables.reward_on.tolist()
([1, 1], [0.0, 1.0], [1, 1])
>>> q, returns = np.zeros(2), np.zeros(1)
>>> uniforms = np.full((1, 2, 3), 0.5)
>>> q_learning_kernel(q, tables, 0, 0.9, np.ones(1), np.zeros(1), uniforms, returns)
>>> q.tolist(), returns.tolist()     # Q(0) = 0 + 0.9 · Q(1) = 0, then Q(1) = r = 1
([0.0, 1.0], [1.0])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from stlverify.errors import SizeError
from stlverify.monitors.compiled import Verdict
from stlverify.product import FlagMDP, TauMDP
from stlverify.product.automaton import AutomatonProduct

__all__ = [
    "QTables",
    "build_tables",
    "build_automaton_tables",
    "offered_actions",
    "q_learning_kernel",
    "q_learning_twin",
    "warm_up",
    "reached_under",
    "UNIFORMS_PER_STEP",
]

#: Uniform numbers drawn per step: the ε-test, the random action, the next state.
UNIFORMS_PER_STEP = 3

#: Larger than any uniform in [0, 1): marks the last move of positive probability.
_BEYOND = 2.0


@dataclass(frozen=True, eq=False)
class QTables:
    """The flat tables the kernel reads (see the module docstring for their layout).

    Attributes
    ----------
    n_states, n_actions, width : int
        X product states, A actions, D moves per state at most.
    mdp_state : ndarray of int32, shape ``(X,)``
    next_state : ndarray of int32, shape ``(X · D,)``
    cumulative : ndarray of float64, shape ``(S · A · D,)``
    reward : ndarray of float64, shape ``(X,)``
    reward_on : ndarray of uint8, shape ``(T + 1,)``
    live : ndarray of uint8, shape ``(X,)``
        1 where a step counts as an environment step.
    positive : ndarray of uint8, shape ``(S · A · D,)``, optional
        1 where the move has a positive probability (``P_a(s, s') > 0``): what
        :func:`reached_under` follows.
    offered_indptr : ndarray of int32, shape ``(S + 1,)``
    offered : ndarray of int32
        The enabled actions of each MDP state, as CSR.
    all_enabled : bool
        Whether every action is enabled everywhere (then the random action is drawn plainly).
    """

    n_states: int
    n_actions: int
    width: int
    mdp_state: np.ndarray
    next_state: np.ndarray
    cumulative: np.ndarray
    reward: np.ndarray
    reward_on: np.ndarray
    offered_indptr: np.ndarray
    offered: np.ndarray
    all_enabled: bool = True
    live: np.ndarray | None = None
    positive: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.live is None:  # every step an environment step
            object.__setattr__(self, "live", np.ones(self.n_states, np.uint8))

    def initial_q(self) -> np.ndarray:
        """A fresh Q-table, ``(X · A,)``: 0, and −∞ where the action is disabled."""
        q = np.zeros(self.n_states * self.n_actions)
        if not self.all_enabled:
            S = len(self.offered_indptr) - 1
            enabled = np.zeros((S, self.n_actions), bool)
            rows = np.repeat(np.arange(S), np.diff(self.offered_indptr))
            enabled[rows, self.offered] = True
            q[~enabled[self.mdp_state].ravel()] = -np.inf
        return q

    @property
    def steps(self) -> int:
        """``T + 1``, the steps (and Q-updates) of one episode."""
        return len(self.reward_on)


def _moves(adjacency) -> tuple[np.ndarray, np.ndarray, int]:
    """``(degree, padded, D)``: row lengths and each row's columns padded to D with 0."""
    degree = np.diff(adjacency.indptr).astype(np.int64)
    width = max(int(degree.max(initial=0)), 1)
    columns = np.arange(width)
    inside = columns[None, :] < degree[:, None]
    positions = np.minimum(adjacency.indptr[:-1, None] + columns[None, :], adjacency.nnz - 1)
    padded = np.where(inside, adjacency.indices[np.maximum(positions, 0)], 0)
    return degree, padded, width


def _cumulative(mdp, degree: np.ndarray, padded: np.ndarray,
                width: int) -> tuple[np.ndarray, np.ndarray]:
    """Normalised running sums of ``P_a(s, ·)`` over the moves, last positive one set to 2;
    and which moves have a positive probability (``P_a(s, s') > 0``, read from the rows)."""
    S, A = mdp.n_states, mdp.n_actions
    inside = np.arange(width)[None, :] < degree[:, None]
    rows = np.broadcast_to(np.arange(S)[:, None], padded.shape)[inside]
    columns = padded[inside]
    probability = np.zeros((S, A, width))
    for a, matrix in enumerate(mdp.transitions):  # a loop over actions
        layer = np.zeros((S, width))
        layer[inside] = np.asarray(matrix[rows, columns]).ravel()
        probability[:, a] = layer
    cumulative = np.cumsum(probability, axis=2)
    total = cumulative[:, :, -1:]
    # a disabled action's row is empty: its (never read) sums stay 0, then the guard
    np.divide(cumulative, total, out=cumulative, where=total > 0)
    positive = probability > 0
    last_positive = width - 1 - np.argmax(positive[:, :, ::-1], axis=2)
    cumulative[np.arange(width)[None, None, :] >= last_positive[:, :, None]] = _BEYOND
    return cumulative.ravel(), np.ascontiguousarray(positive.ravel(), np.uint8)


def _move_tables(mdp, degree, padded, width) -> dict:
    cumulative, positive = _cumulative(mdp, degree, padded, width)
    return {"cumulative": cumulative, "positive": positive}


def tables_bytes(product: FlagMDP | TauMDP, width: int) -> int:
    """Bytes :func:`build_tables` allocates at its peak, temporaries included (an upper bound).

    Parameters
    ----------
    product : FlagMDP or TauMDP
    width : int
        D, the most moves out of one MDP state.
    """
    S, A, X = product.mdp.n_states, product.n_actions, product.n_states
    moves = S * width * (1 + 8 + 8 + 8) + S * 8  # _moves: mask, positions, padded, gather
    # _cumulative: probability, cumsum, masks (S·A·D); rows, columns and one layer (S·D)
    cumulative = S * A * width * (8 + 8 + 1 + 1 + 8) + S * width * (1 + 8 + 8 + 8 + 24)
    # next states as int64 then int32, the monitor's or history's index arrays, reward
    per_state = X * width * (8 + 4 + 8 + 1) + X * (8 + 4 + 8 + 8 + 1 + 2)
    return moves + cumulative + per_state


def build_tables(product: FlagMDP | TauMDP, reward: str, beta: float) -> QTables:
    """The kernel's flat tables for a product, built with whole-array operations.

    Parameters
    ----------
    product : FlagMDP or TauMDP
    reward : {"paper", "count"}
        ``"paper"``: ``e^{β·sat}`` (outer F) or ``−e^{−β·sat}`` (outer G) at window times;
        ``"count"``: ``sat`` (docs/semantics.md, "Rewards and the count form").
    beta : float
        β; the caller has checked that the rewards are finite.

    Returns
    -------
    QTables

    Raises
    ------
    SizeError
        If the tables would exceed the product's memory budget.
    """
    mdp = product.mdp
    adjacency = mdp.adjacency()
    width = max(int(np.diff(adjacency.indptr).max(initial=0)), 1)
    needed = tables_bytes(product, width)
    if needed > product.memory_budget:
        raise SizeError(
            f"Q-learning tables for {product.n_states} product states", needed,
            product.memory_budget,
        )
    degree, padded, width = _moves(adjacency)
    X, A = product.n_states, product.n_actions
    if isinstance(product, TauMDP):
        last = np.asarray(product.last, np.int64)
        mdp_state = last
        indptr, next_history = product.successors()
        inside = np.arange(width)[None, :] < degree[last][:, None]
        positions = np.minimum(indptr[:-1, None] + np.arange(width)[None, :], len(next_history) - 1)
        next_state = np.where(inside, next_history[np.maximum(positions, 0)], 0)
        # the history's moves are its last state's adjacency row, in the same order
        assert np.array_equal(
            np.where(inside, last[next_state], 0), np.where(inside, padded[last], 0)
        )
        sat = np.asarray(product.sat, bool)
    else:
        S, M = product.shape
        mdp_state = np.repeat(np.arange(S, dtype=np.int64), M)
        monitor_next = product.next_monitor[product.labelling.class_of]  # (S, M)
        next_state = padded[:, None, :] * M + monitor_next[:, :, None]
        sat = np.asarray(product.sat, bool).ravel()
    decomposition = product.decomposition
    if reward == "count":
        values = sat.astype(np.float64)
    elif decomposition.outer == "F":
        values = np.where(sat, math.exp(beta), 1.0)
    else:
        values = np.where(sat, -math.exp(-beta), -1.0)
    reward_on = np.zeros(decomposition.T + 1, np.uint8)
    reward_on[list(decomposition.window_times)] = 1
    return QTables(
        n_states=X,
        n_actions=A,
        width=width,
        mdp_state=np.ascontiguousarray(mdp_state, np.int32),
        next_state=np.ascontiguousarray(next_state, np.int32).ravel(),
        **_move_tables(mdp, degree, padded, width),
        reward=np.ascontiguousarray(values, np.float64),
        reward_on=reward_on,
        **offered_actions(mdp),
    )


def offered_actions(mdp) -> dict:
    """The actions each MDP state offers, as :class:`QTables` holds them (CSR over states)."""
    enabled = mdp.enabled
    offered_indptr = np.zeros(mdp.n_states + 1, np.int32)
    np.cumsum(enabled.sum(axis=1), out=offered_indptr[1:])
    return {"offered_indptr": offered_indptr, "offered": np.nonzero(enabled)[1].astype(np.int32),
            "all_enabled": mdp.all_enabled}


def build_automaton_tables(product: AutomatonProduct) -> QTables:
    """The kernel's flat tables for MDP × compiled monitor, reward 1 on acceptance.

    Product state ``x = s · M + m`` (m the monitor state before reading s, as in
    :class:`~stlverify.product.automaton.AutomatonProduct`); its moves go to
    ``s' · M + next[m, class_of[s]]``. The reward of x is 1 exactly when Φ is open in m and
    accepted once s is read — the step at which the automaton accepts — and 0 otherwise, at
    every step (``reward_on`` is all ones). A decided monitor state is absorbing with reward
    0, so once Φ is decided every later update writes ``(1 − α)·0 + α·(0 + γ·0) = 0`` to a
    row that holds 0: the kernel's fixed ``T + 1`` steps learn exactly what episodes ending at
    the decision would, and an episode's return is 1 if Φ was accepted, else 0.

    Parameters
    ----------
    product : AutomatonProduct

    Returns
    -------
    QTables

    Raises
    ------
    SizeError
        If the tables would exceed the product's memory budget, or the product has more
        states than the kernel's int32 indices hold.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> from stlverify.product.automaton import AutomatonProduct
    >>> chain = MDP.from_dense([[[0, 1], [0, 1]]], {"x": [0.0, 2.0]}, initial=0)
    >>> product = AutomatonProduct(chain, "F[0,1] x > 1")
    >>> tables = build_automaton_tables(product)   # monitor: F[0,1] x>1, true, x>1, false
    >>> product.shape, tables.reward.reshape(product.shape).tolist()
    ((2, 4), [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 1.0, 0.0]])
    """
    mdp = product.mdp
    adjacency = mdp.adjacency()
    width = max(int(np.diff(adjacency.indptr).max(initial=0)), 1)
    X = product.n_states
    if X * width >= 2**31:
        # the kernel indexes moves with int32: more than 2**31 - 1 of them cannot be read
        raise SizeError(
            f"the kernel's int32 move table of {X} product states x {width} moves",
            X * width * 4, (2**31 - 1) * 4,
        )
    needed = tables_bytes(product, width)
    if needed > product.memory_budget:
        raise SizeError(f"Q-learning tables for {X} product states", needed,
                        product.memory_budget)
    degree, padded, width = _moves(adjacency)
    S, M = product.shape
    monitor = product.monitor
    after = monitor.next_state[:, product.labelling.class_of].T  # (S, M): next[m, class_of[s]]
    next_state = padded[:, None, :] * M + after[:, :, None]
    accepting = (monitor.verdict[None, :] == Verdict.OPEN) & (
        monitor.verdict[after] == Verdict.ACCEPTED
    )
    return QTables(
        n_states=X,
        n_actions=product.n_actions,
        width=width,
        mdp_state=np.ascontiguousarray(np.repeat(np.arange(S, dtype=np.int64), M), np.int32),
        next_state=np.ascontiguousarray(next_state, np.int32).ravel(),
        **_move_tables(mdp, degree, padded, width),
        reward=np.ascontiguousarray(accepting.ravel(), np.float64),
        reward_on=np.ones(product.horizon + 1, np.uint8),
        **offered_actions(mdp),
        # the environment's episode ends at the decision: a step from a decided x is none
        live=np.ascontiguousarray(
            np.broadcast_to(monitor.verdict[None, :] == Verdict.OPEN, (S, M)).ravel(), np.uint8
        ),
    )


@njit(cache=True)
def _episodes(
    q, n_actions, width, mdp_state, next_state, cumulative, reward, reward_on, x0, gamma,
    alphas, epsilons, uniforms, returns, offered_indptr, offered, all_enabled, live, lengths,
):  # pragma: no cover - compiled; held to q_learning_twin bit for bit by the tests
    """Run ``len(alphas)`` episodes of ε-greedy Q-learning from x0, updating `q` in place."""
    A = n_actions
    steps = reward_on.shape[0]
    last_step = steps - 1
    for e in range(alphas.shape[0]):
        alpha = alphas[e]
        keep = 1.0 - alpha
        epsilon = epsilons[e]
        x = x0
        # the greedy action of x, carried from step to step: the bootstrap's max over the
        # next state's row finds it anyway
        base = x * A
        greedy = 0
        best = q[base]
        for b in range(1, A):
            if q[base + b] > best:
                best = q[base + b]
                greedy = b
        total = 0.0
        length = 0
        for t in range(steps):
            length += live[x]
            if uniforms[e, t, 0] < epsilon:
                if all_enabled:
                    a = int(uniforms[e, t, 1] * A)
                    if a >= A:
                        a = A - 1
                else:  # uniformly among the actions the MDP state offers
                    low = offered_indptr[mdp_state[x]]
                    n = offered_indptr[mdp_state[x] + 1] - low
                    i = int(uniforms[e, t, 1] * n)
                    if i >= n:
                        i = n - 1
                    a = offered[low + i]
            else:
                a = greedy
            r = reward[x] if reward_on[t] else 0.0
            total += r
            k = x * A + a
            if t < last_step:
                row = (mdp_state[x] * A + a) * width
                u = uniforms[e, t, 2]
                j = 0
                while cumulative[row + j] <= u:
                    j += 1
                y = next_state[x * width + j]
                base = y * A
                greedy = 0
                best = q[base]
                for b in range(1, A):
                    if q[base + b] > best:
                        best = q[base + b]
                        greedy = b
                q[k] = keep * q[k] + alpha * (r + gamma * best)  # paper eq. (5)
                if y == x:  # the row just written is the next one: its argmax may move
                    greedy = 0
                    best = q[base]
                    for b in range(1, A):
                        if q[base + b] > best:
                            best = q[base + b]
                            greedy = b
                x = y
            else:
                q[k] = keep * q[k] + alpha * r  # t = T is terminal: no bootstrap
        returns[e] = total
        lengths[e] = length


def q_learning_kernel(
    q: np.ndarray,
    tables: QTables,
    initial: int,
    gamma: float,
    alphas: np.ndarray,
    epsilons: np.ndarray,
    uniforms: np.ndarray,
    returns: np.ndarray,
    lengths: np.ndarray | None = None,
) -> None:
    """Run episodes with the compiled kernel, updating `q` in place.

    Parameters
    ----------
    q : ndarray of float64, shape ``(X · A,)``
        The Q-table, row-major: ``q[x · A + a]``.
    tables : QTables
    initial : int
        The product state every episode starts in.
    gamma : float
        The discount factor γ.
    alphas, epsilons : ndarray of float64, shape ``(N,)``
        Learning and exploration rate of each episode.
    uniforms : ndarray of float64, shape ``(N, T + 1, 3)``
        Uniforms in [0, 1): per step the ε-test, the random action, the next state.
    returns : ndarray of float64, shape ``(N,)``
        Written: each episode's undiscounted return.
    lengths : ndarray of int64, shape ``(N,)``, optional
        Written: each episode's environment steps (its steps from states with ``live``).
    """
    if lengths is None:
        lengths = np.empty(len(alphas), np.int64)
    _episodes(
        q, tables.n_actions, tables.width, tables.mdp_state, tables.next_state,
        tables.cumulative, tables.reward, tables.reward_on, int(initial), float(gamma),
        alphas, epsilons, uniforms, returns, tables.offered_indptr, tables.offered,
        bool(tables.all_enabled), tables.live, lengths,
    )


def q_learning_twin(
    q: np.ndarray,
    tables: QTables,
    initial: int,
    gamma: float,
    alphas: np.ndarray,
    epsilons: np.ndarray,
    uniforms: np.ndarray,
    returns: np.ndarray,
    lengths: np.ndarray | None = None,
) -> None:
    """The kernel in plain Python, same arguments and same arithmetic (the tests' reference)."""
    A, D = tables.n_actions, tables.width
    Q = q.reshape(tables.n_states, A)
    T = tables.steps - 1
    for e in range(len(alphas)):
        alpha, epsilon = float(alphas[e]), float(epsilons[e])
        x = int(initial)
        total = 0.0
        length = 0
        for t in range(T + 1):
            length += int(tables.live[x])
            explore, pick, move = (float(u) for u in uniforms[e, t])
            if explore < epsilon:
                s = int(tables.mdp_state[x])
                offered = tables.offered[tables.offered_indptr[s] : tables.offered_indptr[s + 1]]
                if tables.all_enabled:
                    a = min(int(pick * A), A - 1)
                else:
                    a = int(offered[min(int(pick * len(offered)), len(offered) - 1)])
            else:
                a = int(np.argmax(Q[x]))  # ties go to the lowest; −∞ where disabled
            r = float(tables.reward[x]) if tables.reward_on[t] else 0.0
            total += r
            if t < T:
                s = int(tables.mdp_state[x])
                row = tables.cumulative[(s * A + a) * D : (s * A + a + 1) * D]
                j = int(np.searchsorted(row, move, side="right"))
                y = int(tables.next_state[x * D + j])
                target = r + gamma * float(Q[y].max())
            else:
                y, target = x, r
            Q[x, a] = (1.0 - alpha) * float(Q[x, a]) + alpha * target
            x = y
        returns[e] = total
        if lengths is not None:
            lengths[e] = length


def reached_under(
    tables: QTables, start: int, actions: np.ndarray, keep=None
) -> np.ndarray:
    """The product states a stationary policy reaches at ``t = 0 … T − 1`` from `start`.

    The forward search of the kernel's own tables under one action per product state: layer
    t + 1 is the moves of positive probability (:attr:`QTables.positive`) out of layer t under
    ``actions[x]``, from the states `keep` lets through.

    Parameters
    ----------
    tables : QTables
        Built with ``positive`` (as :func:`build_tables` and :func:`build_automaton_tables`
        build them).
    start : int
        The product state at t = 0.
    actions : ndarray of int, shape ``(X,)``
        The action in each product state.
    keep : callable, optional
        ``keep(t, states)`` → a boolean mask of the states of layer t whose action matters
        (say, those with Φ open); only they are searched on. All by default.

    Returns
    -------
    ndarray of int64
        The distinct states of the layers ``0 … T − 1`` that `keep` lets through, ascending:
        two policies that agree there reach the same states with the same actions.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> from stlverify.product import FlagMDP
    >>> chain = MDP.from_dense([[[0, 1, 0], [0, 0, 1], [0, 0, 1]], [[1, 0, 0], [0, 1, 0],
    ...                         [0, 0, 1]]], {"x": [0.0, 1.0, 2.0]}, initial=0)
    >>> fmdp = FlagMDP(chain, "F[0,3] G[0,0] x > 1.5")
    >>> tables = build_tables(fmdp, "count", 1.0)
    >>> fmdp.shape                                # G[0,0] needs no flag: x = s
    (3, 1)
    >>> reached_under(tables, 0, np.zeros(3, int)).tolist()     # walk right: 0, 1, 2
    [0, 1, 2]
    >>> reached_under(tables, 0, np.ones(3, int)).tolist()      # stay put
    [0]
    """
    A, D = tables.n_actions, tables.width
    columns = np.arange(D)
    layer = np.array([start], np.int64)
    found = []
    for t in range(tables.steps - 1):  # a loop over time layers
        if keep is not None:
            layer = layer[keep(t, layer)]
        found.append(layer)
        rows = (tables.mdp_state[layer].astype(np.int64) * A + actions[layer])[:, None] * D
        moves = tables.positive[rows + columns].astype(bool)
        layer = np.unique(tables.next_state[layer[:, None] * D + columns][moves])
    return np.unique(np.concatenate(found)) if found else np.zeros(0, np.int64)


_warm = False


def warm_up() -> None:
    """Load (or compile) the kernel once per process, on a one-state problem.

    The arguments have the dtypes and layouts of real calls, so no later call compiles.
    """
    global _warm
    if _warm:
        return
    tables = QTables(
        n_states=1,
        n_actions=1,
        width=1,
        mdp_state=np.zeros(1, np.int32),
        next_state=np.zeros(1, np.int32),
        cumulative=np.full(1, _BEYOND),
        reward=np.ones(1),
        reward_on=np.ones(2, np.uint8),
        offered_indptr=np.array([0, 1], np.int32),
        offered=np.zeros(1, np.int32),
        all_enabled=True,
    )
    q_learning_kernel(
        np.zeros(1), tables, 0, 0.5, np.ones(1), np.zeros(1), np.zeros((1, 2, 3)), np.zeros(1)
    )
    _warm = True

