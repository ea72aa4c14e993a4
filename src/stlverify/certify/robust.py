"""Robust backward induction on interval MDP × exact monitor: certified bounds and a certified gap.

The semantics is docs/semantics.md, "Beyond the fragment" (interval MDPs): a policy's robust
value is the minimum of ``Pr[Φ]`` over every transition function inside the intervals, chosen
anew at every step and product state (the (s,a)-rectangular, dynamic adversary; on the product
"state" is ``(t, s, m)``, which only widens the adversary's choice and keeps every bound
sound). With the intervals holding jointly with probability ``≥ 1 − δ``
(:mod:`stlverify.certify.intervals`), with that probability

- ``lower = max_π min_P Pr^π_P[Φ] ≤ Pmax(true P)``, attained by the robust policy, a
  time-indexed table on MDP × exact monitor (``Policy("exact", (T, S, M))``);
- ``upper = max_π max_P Pr^π_P[Φ] ≥ Pmax(true P)``;
- ``policy_lower = min_P Pr^π_P[Φ] ≤ Pr^π(true P)`` for a given policy π (reading the exact
  monitor, or the flags — judged on MDP × flags × exact monitor, as
  :func:`stlverify.solve.satisfaction_probability` does);
- ``gap = upper − policy_lower ≥ Pmax − Pr^π``: the certified optimality gap of π.

The backward pass is that of :mod:`stlverify.solve.backward` — one ``(S, M)`` value layer per
step, Φ decided on entry by :func:`~stlverify.solve.backward.decide` — with the expectation
under a known P replaced by the adversary's optimum over each interval row, computed by the
greedy sort of :mod:`stlverify.certify.kernels`. With degenerate intervals (``l = u = P``) it
is exact backward induction.

Examples
--------
>>> from stlverify.mdp.gridworld import GridWorld
>>> from stlverify.certify.intervals import mdp_sampler, sample_interval_mdp
>>> world = GridWorld(6, 6)
>>> spec = "F[0,6] G[0,1] (x>4 & y>4)"
>>> model = sample_interval_mdp(mdp_sampler(world), 20_000, like=world, seed=0)
>>> result = certify(model, spec, initial=world.cell_of(1.5, 1.5))
>>> result.lower <= 0.999887 <= result.upper, round(result.upper - result.lower, 2) < 0.05
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.certify.intervals import IntervalMDP, mdp_sampler, sample_interval_mdp
from stlverify.certify.kernels import robust_q_values, robust_q_values_plain, stack_bounds
from stlverify.errors import ArgumentError, PolicyError, SizeError
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor, JointMonitor
from stlverify.policy import Policy
from stlverify.product import FlagMDP, Product, as_decomposition
from stlverify.solve.backward import decide

__all__ = [
    "RobustResult",
    "Certificate",
    "ValidatedCertificate",
    "robust_satisfaction",
    "robust_evaluate",
    "certify",
    "certify_known",
]


@dataclass(frozen=True, eq=False)
class RobustResult:
    """A robust optimum on interval MDP × exact monitor.

    Attributes
    ----------
    probability : float
        ``opt_π opt_P Pr^π_P[Φ]`` from the initial state.
    maximise : bool
        The policy maximises (True) or minimises.
    pessimistic : bool
        The adversary minimises ``Pr[Φ]`` (True) or maximises it.
    policy : Policy
        An optimal time-indexed policy on MDP × exact monitor, actions ``(T, S, M)``.
    values : ndarray of float64, shape ``(S, M)``
        The value of every product state at t = 0.
    initial : int
    initial_product_state : int
    horizon : int
    """

    probability: float
    maximise: bool
    pessimistic: bool
    policy: Policy
    values: np.ndarray
    initial: int
    initial_product_state: int
    horizon: int


@dataclass(frozen=True, eq=False)
class Certificate:
    """Certified bounds at confidence ``1 − δ`` from an interval MDP.

    Attributes
    ----------
    lower : float
        Certified lower bound on Pmax, attained by `robust_policy` on every model inside the
        intervals.
    upper : float
        Certified upper bound on Pmax.
    policy_lower : float or None
        Certified lower bound on the given policy's ``Pr[Φ]`` (None without a policy).
    gap : float or None
        ``upper − policy_lower``: certified bound on ``Pmax − Pr^π``.
    samples : ndarray of int64, shape ``(A, S)``
        Transitions sampled per (state, action).
    delta : float
        ``1 − confidence``.
    robust_policy : Policy
        The max-min policy, time-indexed on MDP × exact monitor.
    policy : Policy or None
        The policy certified.
    initial : int
    assumptions : tuple of str
        What the bounds rest on, one sentence each: the sampling, the support mode (and the
        minimum probability, if assumed), the interval method and the split of δ
        (:attr:`~stlverify.certify.intervals.IntervalMDP.assumptions`). The bounds hold with
        probability ``≥ 1 − δ`` under these and no others.
    """

    lower: float
    upper: float
    policy_lower: float | None
    gap: float | None
    samples: np.ndarray
    delta: float
    robust_policy: Policy
    policy: Policy | None
    initial: int
    assumptions: tuple[str, ...] = ()

    @property
    def confidence(self) -> float:
        """``1 − δ``."""
        return 1.0 - self.delta

    @property
    def width(self) -> float:
        """``upper − lower``, the width of the certified interval on Pmax."""
        return self.upper - self.lower

    @property
    def total_samples(self) -> int:
        """All transitions sampled."""
        return int(self.samples.sum())


@dataclass(frozen=True, eq=False)
class ValidatedCertificate:
    """A certificate computed from samples of a known model, with the exact answers beside it.

    Attributes
    ----------
    certificate : Certificate
    model : IntervalMDP
    pmax_exact : float
        :func:`stlverify.solve.max_satisfaction` on the true model.
    policy_exact : float or None
        :func:`stlverify.solve.satisfaction_probability` of the policy on the true model.
    """

    certificate: Certificate
    model: IntervalMDP
    pmax_exact: float
    policy_exact: float | None

    @property
    def contains_pmax(self) -> bool:
        """``lower ≤ pmax_exact ≤ upper`` (what holds with probability ``≥ 1 − δ``)."""
        c = self.certificate
        return bool(c.lower <= self.pmax_exact <= c.upper)

    @property
    def policy_bound_holds(self) -> bool:
        """``policy_lower ≤ policy_exact`` (True without a policy)."""
        if self.policy_exact is None:
            return True
        return bool(self.certificate.policy_lower <= self.policy_exact)


class _RobustProduct:
    """Interval MDP × a monitor, implicit: the robust backup of every product row."""

    def __init__(self, model: IntervalMDP, product: Product, compiled: bool) -> None:
        self.model = model
        self.product = product
        if model.radius is None:
            self.bounds = stack_bounds(model.lower, model.upper)
        else:  # L1 balls around the empirical distributions
            self.bounds = stack_bounds(model.lower, model.upper, model.nominal.transitions,
                                       model.radius)
        self.class_of = np.ascontiguousarray(product.labelling.class_of, np.int64)
        self.next_monitor = np.ascontiguousarray(product.next_monitor, np.int64)
        self.rows = np.arange(model.n_states, dtype=np.int64)
        self.kernel = robust_q_values if compiled else robust_q_values_plain
        self.check_memory()

    def check_memory(self) -> None:
        """Refuse, before allocating, a ``(S, M, A)`` layer of q-values over the budget."""
        S, M = self.product.shape
        needed = S * M * self.model.n_actions * 8 * 2
        if needed > self.product.memory_budget:
            raise SizeError(f"robust q-values of {S} x {M} states x {self.model.n_actions} "
                            "actions", needed, self.product.memory_budget)

    def q_values(self, values_next: np.ndarray, pessimistic: bool) -> np.ndarray:
        """``(S, M, A)``: the adversary's optimum of ``E[V_next]`` per product state and action."""
        return self.kernel(*self.bounds, self.model.n_actions, self.class_of, self.next_monitor,
                           values_next, pessimistic, self.rows)


def _check_model(model: object) -> IntervalMDP:
    if not isinstance(model, IntervalMDP):
        raise ArgumentError(
            f"model: expected a stlverify.certify.IntervalMDP, got {type(model).__name__}"
        )
    return model


def robust_satisfaction(
    model: IntervalMDP,
    formula: Any,
    initial: int | None = None,
    *,
    maximise: bool = True,
    pessimistic: bool = True,
    compiled: bool = True,
) -> RobustResult:
    """``max_π min_P Pr[Φ]`` (or any of the four combinations) by robust backward induction.

    Parameters
    ----------
    model : IntervalMDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    initial : int, optional
        Defaults to the model's initial state.
    maximise : bool
        The policy maximises (default) or minimises ``Pr[Φ]``.
    pessimistic : bool
        The adversary minimises (default) or maximises ``Pr[Φ]``.
    compiled : bool
        Use the numba kernel (default) or its plain-Python twin (tests only).

    Returns
    -------
    RobustResult

    Examples
    --------
    Degenerate intervals give the exact optimum:

    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> result = robust_satisfaction(IntervalMDP.exact(world), "F[0,6] G[0,1] (x>4 & y>4)",
    ...                              world.cell_of(1.5, 1.5))
    >>> round(result.probability, 6)
    0.999887
    """
    model = _check_model(model)
    decomposition = as_decomposition(formula)
    product = Product(model.nominal, ExactMonitor(decomposition))
    robust = _RobustProduct(model, product, compiled)
    T = decomposition.T
    s0 = product.initial_state(initial)
    actions = np.zeros((T, *product.shape), np.int16)
    values = decide(decomposition, T, product.sat, np.zeros(product.shape))
    disabled = ~model.nominal.enabled[:, None, :]  # (S, 1, A): never the best
    for t in range(T - 1, -1, -1):  # a loop over time steps; each one is a whole layer
        q = robust.q_values(values, pessimistic)
        if disabled.any():
            q = np.where(disabled, -np.inf if maximise else np.inf, q)
        choice = np.argmax(q, axis=2) if maximise else np.argmin(q, axis=2)
        actions[t] = choice
        best = np.take_along_axis(q, choice[..., None], axis=2)[..., 0]
        values = decide(decomposition, t, product.sat, best)
    np.clip(values, 0.0, 1.0, out=values)
    S0, M0 = product.decode(s0)
    return RobustResult(
        probability=float(values[S0, M0]),
        maximise=bool(maximise),
        pessimistic=bool(pessimistic),
        policy=Policy("exact", actions),
        values=values,
        initial=int(S0),
        initial_product_state=int(s0),
        horizon=T,
    )


def robust_evaluate(
    model: IntervalMDP,
    formula: Any,
    policy: Policy,
    initial: int | None = None,
    *,
    pessimistic: bool = True,
    compiled: bool = True,
) -> float:
    """``min_P Pr^π_P[Φ]`` (or ``max_P``) of a deterministic policy π.

    Parameters
    ----------
    model : IntervalMDP
    formula : Formula, Decomposition or str
    policy : Policy
        Stationary or time-indexed, reading the ``"exact"`` monitor or the ``"flags"``; a flag
        policy is judged on MDP × flags × exact monitor (the F-MDP itself when the formula is
        aligned).
    initial : int, optional
    pessimistic : bool
        Minimum (default) or maximum over the models.
    compiled : bool

    Returns
    -------
    float

    Raises
    ------
    PolicyError
        For a τ policy, a table that does not fit the product, or one that takes a disabled
        action where it acts (naming ``(t, state, action)``).

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.solve import max_satisfaction
    >>> world = GridWorld(6, 6)
    >>> spec = "F[0,6] G[0,1] (x>4 & y>4)"
    >>> best = max_satisfaction(world, spec, world.cell_of(1.5, 1.5))
    >>> value = robust_evaluate(IntervalMDP.exact(world), spec, best.policy, best.initial)
    >>> abs(value - best.probability) < 1e-12
    True
    """
    model = _check_model(model)
    if not isinstance(policy, Policy):
        raise PolicyError(
            f"policy: expected a stlverify.policy.Policy, got {type(policy).__name__}"
        )
    decomposition = as_decomposition(formula)
    T = decomposition.T
    reader_of = None
    if policy.memory == "exact":
        product = Product(model.nominal, ExactMonitor(decomposition))
        policy.check(model.n_actions, product.shape, T)
    elif policy.memory == "flags":
        flags = FlagMDP(model.nominal, decomposition)
        policy.check(model.n_actions, flags.shape, T)
        product = flags.judged()
        if isinstance(product.monitor, JointMonitor):
            reader_of = product.monitor.reader_state(np.arange(product.shape[1]))
    else:
        raise PolicyError(
            f"policy memory: expected 'exact' or 'flags' for a robust value, got {policy.memory!r}"
        )
    robust = _RobustProduct(model, product, compiled)
    s0 = product.initial_state(initial)
    values = decide(decomposition, T, product.sat, np.zeros(product.shape))
    disabled_choice = None  # the earliest (t, s, a) where a disabled action is taken, undecided
    for t in range(T - 1, -1, -1):
        table = np.asarray(policy.table(t), np.int64)
        if reader_of is not None:
            table = table[:, reader_of]  # the flag component of each joint monitor state
        q = robust.q_values(values, pessimistic)
        chosen = np.take_along_axis(q, table[..., None], axis=2)[..., 0]
        values = decide(decomposition, t, product.sat, chosen)
        # a disabled action's value is NaN (an empty row); where Φ is still open it spreads
        taken = np.isnan(values) & ~model.nominal.enabled[
            np.arange(product.shape[0])[:, None], table
        ]
        if taken.any():
            s, m = np.argwhere(taken)[0]
            disabled_choice = (t, int(s), int(table[s, m]))
    S0, M0 = product.decode(s0)
    value = float(values[S0, M0])
    if math.isnan(value) and disabled_choice is not None:
        t, s, a = disabled_choice
        raise PolicyError(
            f"{policy.memory} policy: at t = {t} in state {s} it takes action "
            f"{model.actions[a]!r}, which is not enabled there"
        )
    return float(np.clip(value, 0.0, 1.0))


def certify(
    model: IntervalMDP,
    formula: Any,
    policy: Policy | None = None,
    initial: int | None = None,
) -> Certificate:
    """Certified bounds on Pmax, the robust policy, and a policy's certified lower bound and gap.

    Parameters
    ----------
    model : IntervalMDP
        Built at joint confidence ``1 − δ``; the bounds hold with that probability.
    formula : Formula, Decomposition or str
    policy : Policy, optional
        E.g. a learned one (``"exact"`` or ``"flags"`` memory).
    initial : int, optional

    Returns
    -------
    Certificate

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> exact = certify(IntervalMDP.exact(world), "F[0,6] G[0,1] (x>4 & y>4)",
    ...                 initial=world.cell_of(1.5, 1.5))
    >>> round(exact.lower, 6), round(exact.upper, 6), exact.gap
    (0.999887, 0.999887, None)
    >>> exact.assumptions
    ('bounds given: the true transition function lies inside them (no sampling)',)
    """
    model = _check_model(model)
    low = robust_satisfaction(model, formula, initial, maximise=True, pessimistic=True)
    high = robust_satisfaction(model, formula, initial, maximise=True, pessimistic=False)
    policy_lower = gap = None
    if policy is not None:
        policy_lower = robust_evaluate(model, formula, policy, initial, pessimistic=True)
        gap = high.probability - policy_lower
    return Certificate(
        lower=low.probability,
        upper=high.probability,
        policy_lower=policy_lower,
        gap=gap,
        samples=model.samples,
        delta=model.delta,
        robust_policy=low.policy,
        policy=policy,
        initial=low.initial,
        assumptions=model.assumptions,
    )


def certify_known(
    mdp: MDP,
    formula: Any,
    samples: int,
    policy: Policy | None = None,
    initial: int | None = None,
    *,
    delta: float = 0.05,
    method: str = "clopper-pearson",
    support: Any = "all",
    min_probability: float | None = None,
    seed: object = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> ValidatedCertificate:
    """Validation on a known model: sample it, certify, and solve it exactly beside.

    Samples `samples` transitions per (state, action) of `mdp`
    (:func:`~stlverify.certify.intervals.mdp_sampler`), builds the interval MDP, certifies,
    and computes ``pmax_exact`` (:func:`stlverify.solve.max_satisfaction`) and
    ``policy_exact`` (:func:`stlverify.solve.satisfaction_probability`). `support` and
    `min_probability` are those of
    :func:`~stlverify.certify.intervals.interval_mdp_from_counts`: by default every state
    may follow every pair (no assumption); ``"declared"`` declares `mdp`'s successor sets.
    `memory_budget` bounds the interval MDP's construction (refused before sampling).

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> check = certify_known(world, "F[0,6] G[0,1] (x>4 & y>4)", 20_000,
    ...                       initial=world.cell_of(1.5, 1.5), seed=0)
    >>> round(check.pmax_exact, 6), check.contains_pmax
    (0.999887, True)
    """
    from stlverify.solve import max_satisfaction, satisfaction_probability

    model = sample_interval_mdp(mdp_sampler(mdp), samples, like=mdp, delta=delta,
                                method=method, support=support,
                                min_probability=min_probability, seed=seed,
                                memory_budget=memory_budget)
    certificate = certify(model, formula, policy, initial)
    pmax = max_satisfaction(mdp, formula, initial).probability
    policy_exact = (
        None if policy is None else satisfaction_probability(mdp, formula, policy, initial)
    )
    return ValidatedCertificate(certificate, model, pmax, policy_exact)
