"""The problems every solver shares: result types, when Φ is decided, β and the count form.

This is the layer below backward induction, the linear programs, the unrolled product, the
graph precomputation and the environments; it imports none of them.

- **When Φ is decided** (docs/semantics.md, "Problems 1 and 3"): with window times
  ``a + H … b + H = T``, the window ending at a window time t decides Φ when it can — outer
  ``F`` accepts at a satisfied window, outer ``G`` rejects at an unsatisfied one — and the
  window at ``t = T`` decides whatever is left. :func:`verdict` is that rule; :func:`decide`
  applies it to Problem 1's values, :func:`undecided` to forward reachability.
- **Rewards and the count form** (docs/semantics.md, "Rewards and the count form"): since
  ``sat`` is Boolean, ``e^{β·sat} = 1 + (e^β − 1)·sat`` and ``−e^{−β·sat} = −1 +
  (1 − e^{−β})·sat``, so Problem 3's objective is an increasing affine function of the expected
  number of satisfied windows: :func:`reward_of_count`.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from stlverify import validation
from stlverify.errors import StlVerifyError
from stlverify.policy import Policy
from stlverify.stl.fragment import Decomposition

__all__ = [
    "SatisfactionResult",
    "RewardResult",
    "verdict",
    "decide",
    "undecided",
    "check_beta",
    "check_reward_beta",
    "reward_of_count",
]


@dataclass(frozen=True, eq=False)
class SatisfactionResult:
    """Problem 1's optimum: the probability, the optimal policy, and the sizes.

    Attributes
    ----------
    probability : float
        ``max_π`` (or ``min_π``) ``Pr^π[s_{0:T} ⊨ Φ]`` from the initial state.
    maximise : bool
        Whether this is the maximum (True) or the minimum.
    initial : int
        The MDP's initial state.
    initial_product_state : int
        Index ``s_0 · M + m_0`` in the product.
    policy : Policy
        An optimal time-indexed policy on MDP × exact monitor, actions of shape ``(T, S, M)``.
        Solved over the states the start reaches (the default), a
        :class:`~stlverify.solve.reachable.ReachablePolicy`: given on those states only (action
        0 elsewhere), the whole table built only when :attr:`Policy.actions` is read.
    values : ndarray of float64, shape ``(S, M)``, or None
        The optimal probability from every product state at t = 0 with ``every_state=True``
        or the LP; None when solved over the states the start reaches only.
    product_states : int
        ``S · M`` states per time layer.
    monitor_states : int
        M, the exact monitor's states.
    horizon : int
        T, so the product has T + 1 layers.
    method : str
        ``"backward"`` or ``"lp"``.
    seconds : float
        Wall-clock time of the solve.
    memory_bytes : int
        The most the solve had reserved against its memory budget at once, the model and
        the product included: an upper bound of what it allocated.
    reachable_states : int or None
        Solved over the states the start reaches: how many undecided product states
        ``(t, s, m)`` it reaches, summed over the layers; None otherwise.
    """

    probability: float
    maximise: bool
    initial: int
    initial_product_state: int
    policy: Policy | None
    values: np.ndarray | None
    product_states: int
    monitor_states: int
    horizon: int
    method: str
    seconds: float
    memory_bytes: int = 0
    reachable_states: int | None = None

    @classmethod
    def of_values(
        cls, product, initial_product_state: int, values: np.ndarray, maximise: bool,
        policy: Policy | None, horizon: int, method: str, seconds: float, memory_bytes: int,
    ) -> SatisfactionResult:
        """The result of a Problem 1 solver (backward induction, the LP, the compiled
        monitor's induction) on `product`, from its ``(S, M)`` values at t = 0."""
        S0, M0 = product.decode(initial_product_state)
        return cls.of_probability(product, initial_product_state, float(values[S0, M0]),
                                  maximise, policy, horizon, method, seconds, memory_bytes,
                                  values=values)

    @classmethod
    def of_probability(
        cls, product, initial_product_state: int, probability: float, maximise: bool,
        policy: Policy | None, horizon: int, method: str, seconds: float, memory_bytes: int,
        values: np.ndarray | None = None, reachable_states: int | None = None,
    ) -> SatisfactionResult:
        """The result of a Problem 1 solver on `product` from its probability at the start
        (the solvers over the states the start reaches keep no ``(S, M)`` values)."""
        return cls(
            probability=probability,
            maximise=maximise,
            initial=int(product.decode(initial_product_state)[0]),
            initial_product_state=initial_product_state,
            policy=policy,
            values=values,
            product_states=product.n_states,
            monitor_states=product.shape[1],
            horizon=horizon,
            method=method,
            seconds=seconds,
            memory_bytes=memory_bytes,
            reachable_states=reachable_states,
        )


@dataclass(frozen=True, eq=False)
class RewardResult:
    """Problem 3's optimum on the F-MDP, in the count form.

    docs/semantics.md, "Rewards and the count form".

    Attributes
    ----------
    expected_count : float
        ``max_π E^π[#{t ∈ [a+H, b+H] : sat_t}]``, the expected number of satisfied windows.
    expected_reward : float
        ``max_π E^π[Σ_t r_t]`` for the given β: ``n + (e^β − 1)·count`` (outer F) or
        ``−n + (1 − e^{−β})·count`` (outer G), n the number of windows; ``inf`` if
        ``e^β`` overflows.
    beta : float
    n_windows : int
    policy : Policy
        An optimal time-indexed policy on the F-MDP, actions of shape ``(T, S, M)``; solved
        over the states the start reaches (the default), a
        :class:`~stlverify.solve.reachable.ReachablePolicy` given on those states.
    optimal_actions : ndarray of bool, shape ``(T, S, M, A)``, or None
        Every action within a relative ``tie_tolerance`` of the best, per state and time
        (only if requested).
    values : ndarray of float64, shape ``(S, M)``, or None
        Optimal expected count from every F-MDP state at t = 0 (with ``every_state=True``,
        ``action_sets=True`` or the LP); None when solved over the states the start reaches.
    initial, initial_product_state, product_states, horizon, seconds, memory_bytes
        As in :class:`SatisfactionResult`.
    """

    expected_count: float
    expected_reward: float
    beta: float
    n_windows: int
    policy: Policy
    optimal_actions: np.ndarray | None
    values: np.ndarray | None
    initial: int
    initial_product_state: int
    product_states: int
    horizon: int
    seconds: float
    memory_bytes: int = 0

    @classmethod
    def of_count(
        cls, flags, initial_product_state: int, count: float, beta: float, actions: np.ndarray,
        values: np.ndarray, optimal_actions: np.ndarray | None, seconds: float,
        memory_bytes: int,
    ) -> RewardResult:
        """The result of a Problem 3 solver (backward induction or the LP) on the F-MDP
        `flags`, from the optimal expected count of satisfied windows."""
        decomposition = flags.decomposition
        n = len(decomposition.window_times)
        S0, _ = flags.decode(initial_product_state)
        return cls(
            expected_count=count,
            expected_reward=float(reward_of_count(decomposition.outer, n, beta, count)),
            beta=float(beta),
            n_windows=n,
            policy=actions if isinstance(actions, Policy) else Policy("flags", actions),
            optimal_actions=optimal_actions,
            values=values,
            initial=int(S0),
            initial_product_state=initial_product_state,
            product_states=flags.n_states,
            horizon=decomposition.T,
            seconds=seconds,
            memory_bytes=memory_bytes,
        )


def verdict(decomposition: Decomposition, t: int, sat: np.ndarray) -> np.ndarray:
    """Whether Φ is decided at time `t`: +1 satisfied, −1 violated, 0 undecided.

    The one statement of the rule (docs/semantics.md, "Problems 1 and 3"); a state entered
    at t whose verdict is not 0 fixes ``s_{0:T} ⊨ Φ`` whatever follows.

    Parameters
    ----------
    decomposition : Decomposition
        Gives the outer operator and the window times ``[a + H, b + H]``.
    t : int
        The time step, ``0 … T``.
    sat : ndarray of bool
        Whether the window ending now is satisfied, any shape.

    Returns
    -------
    ndarray of int8, the shape of `sat`

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.stl.fragment import as_decomposition
    >>> parts = as_decomposition("G[1,2] G[0,0] x > 0")           # windows at t = 1, 2
    >>> [verdict(parts, t, np.array([True, False])).tolist() for t in range(3)]
    [[0, 0], [0, -1], [1, -1]]
    """
    sat = np.asarray(sat, bool)
    if t not in decomposition.window_times:
        return np.zeros(sat.shape, np.int8)
    if t == decomposition.T:
        return np.where(sat, 1, -1).astype(np.int8)
    if decomposition.outer == "F":
        return sat.astype(np.int8)
    return np.where(sat, 0, -1).astype(np.int8)


def decide(
    decomposition: Decomposition, t: int, sat: np.ndarray, continuation: np.ndarray
) -> np.ndarray:
    """Problem 1's value at time `t` from the window verdict and the value of going on.

    1 where :func:`verdict` says satisfied, 0 where violated, `continuation` elsewhere.

    Parameters
    ----------
    decomposition : Decomposition
        Gives the outer operator and the window times ``[a + H, b + H]``.
    t : int
        The time step, ``0 … T``.
    sat : ndarray of bool
        Whether the window ending now is satisfied.
    continuation : ndarray of float
        The probability of satisfying Φ if nothing is decided now; unused at ``t = T``.

    Returns
    -------
    ndarray of float
        `continuation` itself where t is no window time.

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.stl.fragment import as_decomposition
    >>> parts = as_decomposition("F[0,2] G[0,0] x > 0")          # windows at t = 0, 1, 2
    >>> decide(parts, 1, np.array([True, False]), np.array([0.3, 0.3])).tolist()
    [1.0, 0.3]
    >>> decide(parts, 2, np.array([True, False]), np.array([0.3, 0.3])).tolist()
    [1.0, 0.0]
    """
    if t not in decomposition.window_times:
        return continuation  # nothing is decided between windows
    judged = verdict(decomposition, t, sat)
    return np.where(judged == 0, continuation, (judged > 0).astype(np.float64))


def undecided(decomposition: Decomposition, t: int, sat: np.ndarray) -> np.ndarray:
    """Where Φ is still open at time `t` (:func:`verdict` 0): which states forward search keeps.

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.stl.fragment import as_decomposition
    >>> parts = as_decomposition("F[0,2] G[0,0] x > 0")
    >>> undecided(parts, 1, np.array([True, False])).tolist()
    [False, True]
    """
    return verdict(decomposition, t, sat) == 0


def check_beta(beta: object, error: type[StlVerifyError] = StlVerifyError) -> float:
    """β as a float, or `error` unless it is a positive finite real number.

    The one β check (:func:`stlverify.validation.check_beta`) under the solvers' error class.

    Examples
    --------
    >>> check_beta(50), check_beta(np.float32(2.5))
    (50.0, 2.5)
    """
    return validation.check_beta(beta, "beta", error=error)


def check_reward_beta(
    beta: object, decomposition: Decomposition, reward: str,
    error: type[StlVerifyError] = StlVerifyError,
) -> float:
    """β for a learner's reward: :func:`check_beta`, and for the paper's reward e^(β·sat) under
    an outer F, small enough that a return of ``n_windows · e^β`` stays a finite double.

    The count form (``reward="count"``, r = sat) never overflows (docs/semantics.md, "Rewards
    and the count form"); Q-learning and the environments share this rule.

    Examples
    --------
    >>> from stlverify.stl.fragment import decompose
    >>> from stlverify.stl.parse import parse
    >>> d = decompose(parse("F[0,6] G[0,1] x > 4"))
    >>> check_reward_beta(50, d, "paper"), check_reward_beta(1e6, d, "count")
    (50.0, 1000000.0)
    """
    beta = check_beta(beta, error)
    if reward == "paper" and decomposition.outer == "F":
        n = len(decomposition.window_times)
        if beta >= math.log(sys.float_info.max / n):
            raise error(
                f"beta = {beta!r}: the paper's reward e^(beta·sat) overflows float64 over "
                f"{n} windows (n · e^beta > {sys.float_info.max:.3g}); use reward='count' "
                "(--reward count on the command line: r = sat, the count form), which never "
                "overflows"
            )
    return beta


def reward_of_count(outer: str, n_windows: int, beta: float, count: float) -> float:
    """``E[Σ_t r_t]`` from the expected number of satisfied windows (the count form).

    ``n + (e^β − 1)·count`` for an outer F, ``−n + (1 − e^{−β})·count`` for an outer G; ``inf``
    only where the true value exceeds the largest double (docs/semantics.md, "Rewards and the
    count form").

    Examples
    --------
    >>> reward_of_count("F", 3, 2.0, 0.0), reward_of_count("F", 3, 1e6, 0.0)
    (3.0, 3.0)
    >>> reward_of_count("F", 3, 1e6, 0.5), round(reward_of_count("G", 3, 2.0, 1.0), 6)
    (inf, -2.135335)
    """
    if outer == "G":
        return float(-n_windows - math.expm1(-beta) * count)
    if count == 0.0:
        return float(n_windows)
    try:
        return float(n_windows + math.expm1(beta) * count)
    except OverflowError:  # e^β beyond the largest double; the count itself is exact
        return math.inf
