"""A certified learner: optimistic interval-MDP planning, a pessimistic certificate (MBIE).

Model-based and driven by samples only: the transitions are drawn through a transition
sampler (:data:`stlverify.certify.intervals.TransitionSampler`, e.g.
:func:`~stlverify.certify.intervals.mdp_sampler` of a model the learner never reads), along
episodes. It follows *model-based interval estimation* (MBIE, Strehl and Littman, *An analysis
of model-based interval estimation for Markov decision processes*, JCSS 74(8), 2008) on the
product MDP × exact monitor, for the finite horizon T of Φ, with interval MDPs in place of
MBIE's L1 confidence sets. Round k:

1. From the counts so far build the interval MDP at confidence ``1 − δ_k``,
   ``δ_k = 6δ / (π² k²)`` (:func:`~stlverify.certify.intervals.interval_mdp_from_counts`,
   with the support mode asked for); ``Σ_k δ_k = δ``, so by a union bound the intervals of
   *every* round hold at once with probability at least ``1 − δ``.
2. Robust backward induction (:func:`~stlverify.certify.robust.robust_satisfaction`) gives
   the optimistic value ``upper_k = max_π max_P Pr[Φ] ≥ Pmax`` with its policy π⁺, and the
   pessimistic ``lower_k = max_π min_P Pr[Φ]`` with the robust policy π⁻_k, whose true value
   is at least ``lower_k``.
3. Keep ``lower = max_k lower_k`` (and that round's π⁻) and ``upper = min_k upper_k``: on
   the event that all rounds' intervals hold, both bounds hold. Stop, *certified*, when
   ``lower ≥ upper − gap``: then ``Pr^π⁻ ≥ lower ≥ Pmax − gap``.
4. Otherwise run a batch of episodes of π⁺ from the initial state, each drawing one
   transition per step until Φ is decided (optimism in the face of uncertainty: the samples
   go where the optimistic plan leads), add them to the counts, and go on. Batches grow
   geometrically (``growth``); the sample budget caps the last one. Every enabled pair is
   sampled once before round 1 (an interval needs a sample).

The claim (docs/semantics.md, "Beyond the fragment", certified learner): with probability
at least ``1 − δ`` over the samples, under the assumptions the result names, the returned
policy's true value is at least `lower` and Pmax at most `upper`; `certified` means
``lower ≥ upper − gap``. With `min_probability`, a round whose counts are too few for P
(the chance of missing a successor not below ``δ_k``) is built without it, which assumes
less.

Examples
--------
>>> from stlverify.certify.intervals import mdp_sampler
>>> from stlverify.mdp.model import MDP
>>> from stlverify.solve import satisfaction_probability
>>> coin = MDP([[[0.2, 0.8], [0.0, 1.0]], [[0.6, 0.4], [0.0, 1.0]]], {"x": [0.0, 1.0]},
...            actions=["good", "bad"], initial=0)
>>> result = certified_learning(mdp_sampler(coin), "F[0,1] G[0,0] x > 0.5", coin, gap=0.1,
...                             delta=0.05, max_samples=100_000, support="declared", seed=0)
>>> result.certified, result.lower <= 0.8 <= result.upper, result.upper - result.lower <= 0.1
(True, True, True)
>>> satisfaction_probability(coin, "F[0,1] G[0,0] x > 0.5", result.policy) >= result.lower
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from stlverify.certify.intervals import TransitionSampler, interval_mdp_from_counts
from stlverify.certify.robust import robust_satisfaction
from stlverify.errors import ArgumentError
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor
from stlverify.policy import Policy
from stlverify.product import Product, as_decomposition
from stlverify.solve.objective import verdict
from stlverify.validation import as_generator, check_count, check_probability

__all__ = ["CertifiedLearningResult", "certified_learning", "round_delta"]


@dataclass(frozen=True, eq=False)
class CertifiedLearningResult:
    """What the certified learner certified, and what it cost.

    Attributes
    ----------
    lower : float
        Certified lower bound on the true value of `policy` (so on Pmax).
    upper : float
        Certified upper bound on Pmax.
    certified : bool
        ``lower ≥ upper − gap``: `policy` is gap-optimal (with probability ``≥ 1 − δ``).
    gap, delta : float
        As asked for.
    policy : Policy
        The robust (pessimistic) policy of the round that gave `lower`, time-indexed on
        MDP × exact monitor.
    samples : int
        Transitions drawn, the initial one per enabled pair included.
    episodes : int
        Episodes run.
    rounds : int
        Interval MDPs built (each at ``δ_k``, :func:`round_delta`).
    history : tuple of (int, float, float)
        Per round: samples so far, and that round's own lower and upper bound.
    assumptions : tuple of str
        What the bounds rest on: those of the last round's interval MDP
        (:attr:`~stlverify.certify.intervals.IntervalMDP.assumptions`) and the split of δ
        over the rounds.
    counts : tuple of scipy.sparse.csr_matrix
        The final transition counts per action, ``(S, S)``.
    initial : int
    """

    lower: float
    upper: float
    certified: bool
    gap: float
    delta: float
    policy: Policy
    samples: int
    episodes: int
    rounds: int
    history: tuple[tuple[int, float, float], ...]
    assumptions: tuple[str, ...]
    counts: tuple[sp.csr_matrix, ...]
    initial: int


def round_delta(delta: float, k: int) -> float:
    """``δ_k = 6δ / (π² k²)``, the confidence spent on round k ≥ 1; ``Σ_k δ_k = δ``.

    Examples
    --------
    >>> round(sum(round_delta(0.05, k) for k in range(1, 100_000)), 6)
    0.05
    """
    return 6.0 * delta / (math.pi**2 * k * k)


def certified_learning(
    sampler: TransitionSampler,
    formula: Any,
    like: MDP,
    *,
    gap: float,
    delta: float,
    max_samples: int,
    support: str = "all",
    min_probability: float | None = None,
    method: str = "clopper-pearson",
    initial: int | None = None,
    first_episodes: int = 64,
    growth: float = 1.5,
    seed: object = None,
) -> CertifiedLearningResult:
    """Learn a policy from samples until it is certified gap-optimal (see the module docstring).

    Parameters
    ----------
    sampler : callable
        ``sampler(state, action, n, rng)`` returns the counts of n sampled successors.
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    like : MDP
        Gives the valuations, action names, enabled actions and initial state; with
        ``support="declared"`` also its successor sets (the topology, declared known). Its
        probabilities are never read.
    gap : float
        In (0, 1]: stop once ``lower ≥ upper − gap``.
    delta : float
        In (0, 1): the bounds hold with probability at least ``1 − δ``.
    max_samples : int
        The sample budget; the learner stops uncertified when it is spent.
    support : {"all", "declared", "observed"}
        As for :func:`~stlverify.certify.intervals.interval_mdp_from_counts`; ``"all"`` (no
        assumption) by default.
    min_probability : float, optional
        Assume every true successor has probability ≥ P (see the module docstring).
    method : str
        The interval construction, Clopper–Pearson by default.
    initial : int, optional
        Defaults to `like`'s initial state.
    first_episodes : int
        Episodes of the first batch.
    growth : float
        Each batch is `growth` times the one before (> 1).
    seed : None, int, SeedSequence or Generator

    Returns
    -------
    CertifiedLearningResult

    Raises
    ------
    ArgumentError
        For a gap, δ, budget or growth out of range, a budget below one sample per enabled
        pair, or a bad support (as `interval_mdp_from_counts` refuses it).
    """
    if not isinstance(like, MDP):
        raise ArgumentError(f"like: expected a stlverify MDP, got {type(like).__name__}")
    gap = check_probability(gap, "gap", low_open=True)
    delta = check_probability(delta, "delta", low_open=True, high_open=True)
    max_samples = check_count(max_samples, "max_samples")
    first_episodes = check_count(first_episodes, "first_episodes")
    if not (isinstance(growth, int | float) and growth > 1 and math.isfinite(growth)):
        raise ArgumentError(f"growth: expected a number > 1, got {growth!r}")
    if support not in ("all", "declared", "observed"):
        raise ArgumentError(
            f"support: expected 'all', 'declared' or 'observed', got {support!r}"
        )
    rng = as_generator(seed)
    decomposition = as_decomposition(formula)
    T = decomposition.T
    template = _structure_free(like)
    declared = ([matrix > 0 for matrix in like.transitions] if support == "declared"
                else support)
    S, A = like.n_states, like.n_actions
    enabled = like.enabled  # (S, A)
    if max_samples < int(enabled.sum()):
        raise ArgumentError(
            f"max_samples: expected at least one sample per enabled (state, action), "
            f"{int(enabled.sum())}, got {max_samples}"
        )
    counts = np.zeros((A, S, S), np.int64)
    for a in range(A):  # one sample per enabled pair: a loop over the sampler's calls
        for s in np.flatnonzero(enabled[:, a]):
            counts[a, s] += _draw(sampler, s, a, 1, rng, S)
    samples = int(enabled.sum())
    product = Product(template, ExactMonitor(decomposition))
    s0, m0 = (int(x) for x in product.decode(product.initial_state(initial)))
    lower, upper = -math.inf, math.inf
    policy = None
    history = []
    episodes = 0
    batch = float(first_episodes)
    k = 0
    model = None
    while True:
        k += 1
        model = _round_model(counts, template, round_delta(delta, k), method, declared,
                             min_probability)
        optimistic = robust_satisfaction(model, decomposition, s0, pessimistic=False)
        pessimistic = robust_satisfaction(model, decomposition, s0, pessimistic=True)
        history.append((samples, pessimistic.probability, optimistic.probability))
        if pessimistic.probability > lower:
            lower, policy = pessimistic.probability, pessimistic.policy
        upper = min(upper, optimistic.probability)
        if lower >= upper - gap:
            break
        room = (max_samples - samples) // T
        if room < 1:
            break
        n_episodes = int(min(round(batch), room))
        samples += _run_episodes(sampler, optimistic.policy, product, decomposition, s0, m0,
                                 n_episodes, counts, rng)
        episodes += n_episodes
        batch *= growth
    assumptions = model.assumptions[:-1] + (
        f"delta {delta!r}: split over the rounds, delta_k = 6 delta / (pi^2 k^2) to round k "
        f"(a union bound: every round's intervals hold at once); {k} rounds, the last at "
        f"{round_delta(delta, k):.3g}",
    )
    return CertifiedLearningResult(
        lower=float(lower),
        upper=float(upper),
        certified=bool(lower >= upper - gap),
        gap=gap,
        delta=delta,
        policy=policy,
        samples=samples,
        episodes=episodes,
        rounds=k,
        history=tuple(history),
        assumptions=assumptions,
        counts=tuple(sp.csr_matrix(counts[a]) for a in range(A)),
        initial=s0,
    )


def _structure_free(like: MDP) -> MDP:
    """`like`'s valuations, names, initial state and enabled pairs, with self-loops only."""
    S = like.n_states
    loops = [sp.csr_matrix(sp.diags(like.enabled[:, a].astype(np.float64)), shape=(S, S))
             for a in range(like.n_actions)]
    for matrix in loops:
        matrix.eliminate_zeros()
    return MDP(loops, like.valuations, actions=like.actions, initial=like.initial,
               state_names=like.state_names)


def _round_model(counts, template, delta_k, method, support, min_probability):
    """Round k's interval MDP; without P while the counts are too few for it."""
    if min_probability is not None:
        try:
            return interval_mdp_from_counts(counts, like=template, delta=delta_k,
                                            method=method, support=support,
                                            min_probability=min_probability)
        except ArgumentError as error:
            if "samples per" not in str(error):  # the data contradict P: the user must know
                raise
    return interval_mdp_from_counts(counts, like=template, delta=delta_k, method=method,
                                    support=support)


def _draw(sampler, s, a, n, rng, S) -> np.ndarray:
    row = np.asarray(sampler(int(s), int(a), int(n), rng))
    if row.shape != (S,) or row.dtype.kind not in "iu" or row.min() < 0 or row.sum() != n:
        raise ArgumentError(
            f"sampler: expected {S} non-negative integer counts summing to {n} for "
            f"(state {s}, action {a}), got {row!r}"
        )
    return row.astype(np.int64)


def _run_episodes(sampler, policy, product, decomposition, s0, m0, n, counts, rng) -> int:
    """Run `n` episodes of `policy` through `sampler`, add their transitions; return how many.

    All episodes advance together, one time step at a time; at each step the episodes at the
    same (s, a) get the successors of one sampler call, in a random order (they are
    exchangeable: the successor does not depend on the monitor state).
    """
    S = product.shape[0]
    state = np.full(n, s0, np.int64)
    memory = np.full(n, m0, np.int64)
    sat = product.sat
    class_of = product.labelling.class_of
    next_monitor = product.next_monitor
    drawn = 0
    for t in range(decomposition.T):  # a loop over time steps, each over all episodes
        live = verdict(decomposition, t, sat[state, memory]) == 0
        state, memory = state[live], memory[live]
        if not len(state):
            break
        action = np.asarray(policy.table(t), np.int64)[state, memory]
        memory = next_monitor[class_of[state], memory]
        pair = action * S + state
        order = np.argsort(pair, kind="stable")
        keys, starts, sizes = np.unique(pair[order], return_index=True, return_counts=True)
        successor = np.empty(len(state), np.int64)
        for key, start, size in zip(keys, starts, sizes):  # a loop over the pairs visited
            a, s = divmod(int(key), S)
            row = _draw(sampler, s, a, size, rng, S)
            counts[a, s] += row
            successor[order[start:start + size]] = rng.permutation(np.repeat(np.arange(S), row))
        drawn += len(state)
        state = successor
    return drawn
