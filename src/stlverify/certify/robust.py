"""Robust backward induction on interval MDP × exact monitor: certified bounds and a certified gap.

The semantics is docs/semantics.md, "Beyond the fragment" (interval MDPs): a policy's robust
value is the minimum of ``Pr[Φ]`` over every transition function inside the intervals, chosen
anew at every step and product state (the (s,a)-rectangular, dynamic adversary; on the product
"state" is ``(t, s, m)``, which only widens the adversary's choice and keeps every bound
sound). With the intervals holding jointly with probability ``≥ 1 − δ``
(:mod:`stlverify.certify.intervals`), with that probability

- ``lower = max_π min_P Pr^π_P[Φ] ≤ Pmax(true P)``, attained by the robust policy, a
  time-indexed policy on MDP × exact monitor kept on the product states the start reaches
  (:class:`~stlverify.solve.reachable.ReachablePolicy`);
- ``upper = max_π max_P Pr^π_P[Φ] ≥ Pmax(true P)``;
- ``policy_lower = min_P Pr^π_P[Φ] ≤ Pr^π(true P)`` for a given policy π (reading the exact
  monitor, or the flags — judged on MDP × flags × exact monitor, as
  :func:`stlverify.solve.satisfaction_probability` does);
- ``gap = upper − policy_lower ≥ Pmax − Pr^π``: the certified optimality gap of π.

The backward pass is the one engine's (:mod:`stlverify.solve.reachable`): the time layers of
the product states the start reaches — here through the intervals' support, every successor
with a positive upper bound — Φ decided on entering by the monitor's layer tables, with the
expectation under a known P replaced by the adversary's optimum over each interval row,
computed by the greedy sort of :mod:`stlverify.certify.kernels`
(:func:`~stlverify.certify.kernels.robust_layer_backup`). ``every_state=True`` backs up every
product state instead. With degenerate intervals (``l = u = P``) it is exact backward
induction.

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
import scipy.sparse as sp

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
from stlverify.certify.intervals import IntervalMDP, mdp_sampler, sample_interval_mdp
from stlverify.certify.kernels import robust_layer_backup, stack_bounds
from stlverify.errors import ArgumentError, PolicyError, SizeError
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor, JointMonitor
from stlverify.policy import Policy
from stlverify.product import FlagMDP, Product, as_decomposition
from stlverify.product.layers import monitor_layers
from stlverify.solve.reachable import ReachablePolicy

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
    policy : ReachablePolicy
        An optimal time-indexed policy on MDP × exact monitor, kept on the product states
        the start reaches (each other state takes its first enabled action).
    values : ndarray of float64, shape ``(S, M)``, or None
        The value of every product state at t = 0, with ``every_state=True``; else None.
    initial : int
    initial_product_state : int
    horizon : int
    """

    probability: float
    maximise: bool
    pessimistic: bool
    policy: Policy
    values: np.ndarray | None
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


class _RobustLayers:
    """Interval MDP × a monitor, layer by layer over the product states a start reaches.

    The layers are the one engine's (:mod:`stlverify.solve.reachable`): codes ``s · W + i``
    (MDP state s, monitor position i of :func:`~stlverify.product.layers.monitor_layers`),
    the states undecided on entering at each time, reached through the intervals' support
    (every successor with a positive upper bound). With `every_state` a layer holds every
    undecided product state instead.
    """

    def __init__(self, model: IntervalMDP, product, compiled: bool, every_state: bool,
                 budget: MemoryBudget) -> None:
        self.model, self.product, self.compiled = model, product, compiled
        self.every_state, self.budget = every_state, budget
        if model.radius is None:
            self.bounds = stack_bounds(model.lower, model.upper)
        else:  # L1 balls around the empirical distributions
            self.bounds = stack_bounds(model.lower, model.upper, model.nominal.transitions,
                                       model.radius)
        self.monitor = monitor_layers(product)
        self.class_of = np.ascontiguousarray(self.monitor.class_of, np.int64)
        # each backward step reads the next layer's values from an S · W array
        budget.reserve(model.n_states * self.monitor.width * 8, "the robust backward step's "
                       f"values over {model.n_states} x {self.monitor.width} product states")

    def start(self, product_state: int) -> tuple[int, int]:
        """The start's MDP state and its monitor position at t = 0."""
        s0, m0 = divmod(int(product_state), self.product.shape[1])
        return s0, int(self.monitor.position(0, np.array([m0]))[0])

    def layers(self, product_state: int) -> list[np.ndarray]:
        """Layers 0 … T of sorted codes, each undecided on entering."""
        monitor, W, T = self.monitor, self.monitor.width, self.monitor.horizon
        S = self.model.n_states
        if self.every_state:
            layers = []
            for t in range(T + 1):  # a loop over time layers
                self.budget.reserve(S * monitor.size(t) * 26, f"layer {t} of every product "
                                    "state")
                judged = monitor.decision(t)[self.class_of][:, : monitor.size(t)]
                s, i = np.nonzero(judged == 0)
                layers.append(s * W + i)
            return layers
        s0, i0 = self.start(product_state)
        open_at_0 = monitor.decision(0)[self.class_of[s0], i0] == 0
        layers = [np.array([s0 * W + i0] if open_at_0 else [], np.int64)]
        # (S, S): entry [j, s] where some action's row s has j among its entries
        structure = [sp.csr_matrix((np.ones(m.nnz, np.int32), m.indices, m.indptr),
                                   shape=m.shape) for m in self.model.upper]
        entering = sum(structure[1:], structure[0]).T.tocsr()
        for t in range(1, T + 1):  # a loop over time layers
            s, i = np.divmod(layers[-1], W)
            m_next = monitor.next_monitor(t - 1)[self.class_of[s], i]
            # the states left in each next monitor position, then every state they can enter
            leaving = sp.csr_matrix((np.ones(len(s), np.int32), (s, m_next)), shape=(S, W))
            reached = (entering @ leaving).tocoo()
            j, i_next = reached.row.astype(np.int64), reached.col.astype(np.int64)
            keep = monitor.decision(t)[self.class_of[j], i_next] == 0
            codes = np.sort(j[keep] * W + i_next[keep])
            self.budget.reserve(codes.nbytes, f"layer {t} of the robust forward search "
                                f"({len(codes)} product states)")
            layers.append(codes)
        return layers

    def backward(self, layers, pessimistic: bool, maximise: bool = True, chosen_at=None):
        """Per layer the robust values and the actions taken (the best, or ``chosen_at(t,
        codes)``'s); the values of layer 0 first."""
        monitor, T = self.monitor, self.monitor.horizon
        values, choices = [None] * T, [None] * T
        next_values = np.zeros(0)
        for t in range(T - 1, -1, -1):  # a loop over time layers; each one pass over its codes
            codes = layers[t]
            self.budget.reserve(len(codes) * 10, f"robust backward step {t} ({len(codes)} "
                                "product states)")
            chosen = None if chosen_at is None else chosen_at(t, codes)
            best, choice = robust_layer_backup(
                self.bounds, self.model.n_states, self.model.n_actions, self.class_of,
                monitor.next_monitor(t), monitor.decision(t + 1), monitor.width, codes,
                layers[t + 1], next_values, pessimistic, maximise, chosen, self.compiled)
            values[t], choices[t] = best, choice
            next_values = best
        return values, choices

    def value(self, product_state: int, layer_0: np.ndarray, values_0: np.ndarray) -> float:
        """The start's value: its verdict if decided at t = 0, else its backed-up value."""
        s0, i0 = self.start(product_state)
        judged = self.monitor.decision(0)[self.class_of[s0], i0]
        if judged != 0:
            return 1.0 if judged > 0 else 0.0
        W = self.monitor.width
        return float(values_0[np.searchsorted(layer_0, s0 * W + i0)])

    def every_value(self, layer_0: np.ndarray, values_0: np.ndarray) -> np.ndarray:
        """``(S, M)`` values at t = 0 from an every-state layer 0 and the verdicts."""
        monitor, W = self.monitor, self.monitor.width
        out = np.zeros(self.product.shape)
        positions = np.arange(monitor.size(0))
        memories = monitor.state(0, positions)
        judged = monitor.decision(0)[self.class_of][:, positions]
        out[:, memories] = np.where(judged > 0, 1.0, 0.0)
        s, i = np.divmod(layer_0, W)
        out[s, monitor.state(0, i)] = values_0
        return out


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
    every_state: bool = False,
) -> RobustResult:
    """``max_π min_P Pr[Φ]`` (or any of the four combinations) by robust backward induction.

    The induction runs over the product states the start reaches through the intervals'
    support, layer by layer (the one engine's layers, :mod:`stlverify.solve.reachable`), and
    keeps the policy on those states only.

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
    every_state : bool
        Back up every product state of every layer, reached or not, and return ``V_0``
        everywhere in ``result.values`` (None otherwise).

    Returns
    -------
    RobustResult

    Raises
    ------
    SizeError
        If the layers or a step would exceed the product's memory budget.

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
    budget = MemoryBudget(product.memory_budget)
    engine = _RobustLayers(model, product, compiled, every_state, budget)
    s0 = product.initial_state(initial)
    layers = engine.layers(s0)
    values, choices = engine.backward(layers, pessimistic, maximise)
    T = decomposition.T
    probability = engine.value(s0, layers[0], values[0]) if T else engine.value(
        s0, layers[0], np.zeros(0))
    monitor, W = engine.monitor, engine.monitor.width
    times, states, memories = [], [], []
    for t in range(T):  # a loop over time layers: the policy on the codes of each
        s, i = np.divmod(layers[t], W)
        times.append(np.full(len(s), t))
        states.append(s)
        memories.append(monitor.state(t, i))
    policy = ReachablePolicy.from_states(
        "exact", product.shape, model.nominal, monitor, T, np.concatenate([[], *times]),
        np.concatenate([[], *states]), np.concatenate([[], *memories]),
        np.concatenate([[], *choices[:T]]) if T else [])
    every = None
    if every_state:
        every = np.clip(engine.every_value(layers[0], values[0] if T else np.zeros(0)), 0.0,
                        1.0)
    S0, M0 = product.decode(s0)
    return RobustResult(
        probability=float(np.clip(probability, 0.0, 1.0)),
        maximise=bool(maximise),
        pessimistic=bool(pessimistic),
        policy=policy,
        values=every,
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
    engine = _RobustLayers(model, product, compiled, False,
                           MemoryBudget(product.memory_budget))
    s0 = product.initial_state(initial)
    layers = engine.layers(s0)
    monitor, W = engine.monitor, engine.monitor.width

    def chosen_at(t: int, codes: np.ndarray) -> np.ndarray:
        s, i = np.divmod(codes, W)
        m = monitor.state(t, i)
        table = np.asarray(policy.table(t), np.int64)
        actions = table[s, m if reader_of is None else reader_of[m]]
        bad = (actions < 0) | (actions >= model.n_actions)
        bad[~bad] = ~model.nominal.enabled[s[~bad], actions[~bad]]
        if bad.any():  # reached and undecided: its NaN would reach the start
            k = int(np.flatnonzero(bad)[0])
            name = (model.actions[actions[k]] if 0 <= actions[k] < model.n_actions
                    else int(actions[k]))
            raise PolicyError(f"{policy.memory} policy: at t = {t} in state {int(s[k])} it "
                              f"takes action {name!r}, which is not enabled there")
        return actions

    values, _ = engine.backward(layers, pessimistic, chosen_at=chosen_at)
    value = engine.value(s0, layers[0], values[0] if T else np.zeros(0))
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
