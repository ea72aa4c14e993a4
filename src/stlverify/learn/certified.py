"""A certified learner: optimistic interval-MDP planning, a pessimistic certificate (MBIE).

Model-based and driven by samples only: the transitions are drawn through a transition
sampler (:data:`stlverify.certify.intervals.TransitionSampler`, e.g.
:func:`~stlverify.certify.intervals.mdp_sampler` of a model the learner never reads), along
episodes. It follows *model-based interval estimation* (MBIE, Strehl and Littman, *An analysis
of model-based interval estimation for Markov decision processes*, JCSS 74(8), 2008) on the
product MDP × exact monitor, for the finite horizon T of Φ, with per-entry interval MDPs in
place of MBIE's L1 confidence sets. Round k:

1. From the counts so far build the interval MDP
   (:func:`~stlverify.certify.intervals.interval_mdp_from_counts`, the support mode asked
   for) with ``method="confidence-sequence"``: per entry Robbins' beta-binomial confidence
   sequence at level ``δ/m`` (m the entries of the support the learner started from), which
   holds at every sample size at once. The sample sizes are chosen from the data (the
   optimistic plan goes where earlier samples looked good), so a fixed-n interval would not
   do; with the time-uniform one, the intervals of *every* round hold at once with
   probability at least ``1 − δ``, with no split of δ over rounds (MBIE's union bound over
   all sample counts, in its tight form).
2. Robust backward induction (:func:`~stlverify.certify.robust.robust_satisfaction`) gives
   the optimistic value ``upper_k = max_π max_P Pr[Φ] ≥ Pmax`` with its policy π⁺, and the
   pessimistic ``lower_k = max_π min_P Pr[Φ]`` with the robust policy π⁻_k, whose true value
   is at least ``lower_k``.
3. Keep ``lower = max_k lower_k`` (and that round's π⁻) and ``upper = min_k upper_k``: on
   the event that all rounds' intervals hold, both bounds hold. Stop, *certified*, when
   ``lower ≥ upper − gap``: then ``Pr^π⁻ ≥ lower ≥ upper − gap ≥ Pmax − gap``.
4. Otherwise run a batch of episodes of π⁺ from the initial state, each drawing one
   transition per step until Φ is decided (optimism in the face of uncertainty: the samples
   go where the optimistic plan leads), add them to the counts, and go on. Batches grow
   geometrically (``growth``); the sample budget caps the last one. Every enabled pair is
   sampled once before round 1 (an interval needs a sample).

**Support.** As for ``certify`` (docs/certify.md): ``"all"`` (default, no assumption),
``"declared"`` (the successor sets of `like`, their probabilities unknown), ``"observed"``
(only on request). With ``min_probability=P`` (every true successor has probability ≥ P),
``δ_support = δ/2`` goes to the chance of missing a successor: a fixed sample count
``n_P = ⌈ln(C/δ_support) / −ln(1 − P)⌉`` is set in advance (C the sum over the pairs of
``min(candidates, ⌊1/P⌋)``), and a pair's unseen successors are excluded once it has n_P
samples. The event "some true successor is unseen in its pair's first n_P samples" has
probability at most δ_support (a union bound, n_P being fixed), and off it a pair with n_P
samples or more has seen all its successors at every later round. The intervals get
``δ − δ_support``.

The claim (docs/certify.md, "Certified learning"): with probability at least ``1 − δ`` over
the samples, under the assumptions the result names, the returned policy's true value is at
least `lower` and Pmax at most `upper`; `certified` means ``lower ≥ upper − gap``.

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

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget, model_bytes
from stlverify.certify.intervals import (
    TransitionSampler,
    interval_bytes,
    interval_mdp_from_counts,
)
from stlverify.certify.robust import robust_satisfaction
from stlverify.errors import ArgumentError
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor
from stlverify.policy import Policy
from stlverify.product import Product, as_decomposition
from stlverify.solve.objective import verdict
from stlverify.validation import as_generator, check_count, check_probability

__all__ = ["CertifiedLearningResult", "certified_learning", "min_probability_samples"]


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
        Interval MDPs built.
    history : tuple of (int, float, float)
        Per round: samples so far, and that round's own lower and upper bound.
    assumptions : tuple of str
        What the bounds rest on: the sampling, the support, P if given, the intervals and
        δ's split.
    counts : tuple of scipy.sparse.csr_matrix
        The final transition counts per action, ``(S, S)``.
    initial : int
    min_probability_samples : int or None
        With `min_probability`, n_P: the samples after which a pair's unseen successors are
        excluded.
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
    min_probability_samples: int | None = None


def min_probability_samples(candidates: Any, P: float, delta_support: float) -> int:
    """n_P: the fewest samples per pair after which the unseen successors may be excluded.

    The smallest n with ``Σ_pairs min(c, ⌊1/P⌋) (1 − P)^n ≤ δ_support`` (c a pair's
    candidate successors, given per pair): a true successor, of probability at least P, is
    unseen in a pair's first n samples with probability at most ``(1 − P)^n``, and a pair
    has at most ``min(c, ⌊1/P⌋)`` of them.

    Examples
    --------
    >>> min_probability_samples([3, 3], 0.1, 0.025)    # 6 · 0.9^n <= 0.025 from n = 53 on
    53
    >>> 6 * 0.9**52 > 0.025 >= 6 * 0.9**53
    True
    """
    P = check_probability(P, "min_probability", low_open=True)
    c = np.minimum(np.asarray(candidates, np.int64), math.floor(1.0 / P + 1e-12))
    total = float(c.sum())
    if P == 1.0 or total <= delta_support:
        return 1
    n = max(1, math.ceil(math.log(total / delta_support) / -math.log1p(-P)))
    while n > 1 and total * math.exp((n - 1) * math.log1p(-P)) <= delta_support:
        n -= 1  # the rounding of the logarithms, never past the smallest
    while total * math.exp(n * math.log1p(-P)) > delta_support:
        n += 1
    return n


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
    initial: int | None = None,
    first_episodes: int = 64,
    growth: float = 1.5,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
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
        Assume every true successor has probability ≥ P (see the module docstring); with
        ``"all"`` or ``"declared"``.
    initial : int, optional
        Defaults to `like`'s initial state.
    first_episodes : int
        Episodes of the first batch.
    growth : float
        Each batch is `growth` times the one before (> 1).
    memory_budget : int
        Bytes the counts and one round's interval MDP may take (4 GiB); more is refused
        before anything is sampled.
    seed : None, int, SeedSequence or Generator

    Returns
    -------
    CertifiedLearningResult

    Raises
    ------
    ArgumentError
        For a gap, δ, budget or growth out of range, a budget below one sample per enabled
        pair, a bad support or `min_probability` with the observed support.
    SizeError
        For counts and intervals past `memory_budget`.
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
    if min_probability is not None:
        min_probability = check_probability(min_probability, "min_probability", low_open=True)
        if support == "observed":
            raise ArgumentError("min_probability: expected the 'all' or 'declared' support, "
                                "got 'observed' (which already assumes every successor was seen)")
    rng = as_generator(seed)
    decomposition = as_decomposition(formula)
    T = decomposition.T
    S, A = like.n_states, like.n_actions
    enabled = like.enabled  # (S, A)
    if max_samples < int(enabled.sum()):
        raise ArgumentError(
            f"max_samples: expected at least one sample per enabled (state, action), "
            f"{int(enabled.sum())}, got {max_samples}"
        )
    # the base support, which successors an interval may give mass to before any exclusion:
    # every state after an enabled pair (all), the declared successor sets, or None (observed)
    entries = (sum(int(like.transitions[a].nnz) for a in range(A)) if support == "declared"
               else int(enabled.sum()) * S)
    budget = MemoryBudget(memory_budget, used=model_bytes(like))
    # the counts, (A, S, S) int64, and one round's interval MDP (its construction included)
    budget.reserve(8 * A * S * S + interval_bytes(S, entries),
                   "the certified learner's counts and interval MDP")
    if support == "declared":
        base = [sp.csr_matrix(like.transitions[a] > 0) for a in range(A)]
    elif support == "all":
        base = [sp.csr_matrix(np.repeat(enabled[:, a][:, None], S, axis=1)) for a in range(A)]
    else:
        base = None
    template = _structure_free(like)
    n_P = None
    delta_support = 0.0
    if min_probability is not None:
        delta_support = delta / 2
        candidates = np.concatenate([np.diff(m.indptr)[enabled[:, a]]
                                     for a, m in enumerate(base)])
        n_P = min_probability_samples(candidates, min_probability, delta_support)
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
        model = _round_model(counts, template, delta - delta_support, support, base, n_P,
                             memory_budget)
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
        assumptions=_assumptions(support, min_probability, n_P, delta, delta_support,
                                 model.union_size, k),
        counts=tuple(sp.csr_matrix(counts[a]) for a in range(A)),
        initial=s0,
        min_probability_samples=n_P,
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


def _round_model(counts, template, delta_intervals, support, base, n_P, memory_budget):
    """A round's interval MDP: time-uniform intervals over the base support's entries.

    With n_P (min_probability), the rows with at least n_P samples keep only their observed
    successors; the union bound stays over the base support, fixed in advance.
    """
    if support == "observed":
        return interval_mdp_from_counts(counts, like=template, delta=delta_intervals,
                                        method="confidence-sequence", support="observed",
                                        memory_budget=memory_budget)
    union = sum(m.nnz for m in base)
    if n_P is None:
        mask = base
    else:
        mask = []
        for a, rows in enumerate(base):
            seen = counts[a].sum(axis=1) >= n_P
            keep = sp.diags((~seen).astype(np.float64)) @ rows
            observed = sp.diags(seen.astype(np.float64)) @ sp.csr_matrix(counts[a] > 0)
            mask.append(sp.csr_matrix((keep + observed) > 0))
    return interval_mdp_from_counts(counts, like=template, delta=delta_intervals,
                                    method="confidence-sequence", support=mask,
                                    union_size=union, memory_budget=memory_budget)


def _assumptions(support, P, n_P, delta, delta_support, union, rounds) -> tuple[str, ...]:
    """What a certified-learning result rests on, one ASCII sentence each."""
    lines = ["samples: each (state, action)'s successors are independent draws from its fixed "
             "true distribution, wherever the learner chose to sample"]
    lines.append({
        "all": "support all: no assumption on unseen successors (every state may follow "
               "every (state, action))",
        "declared": "support declared: ASSUMED that every true successor lies in the "
                    "declared successor sets; their probabilities unknown",
        "observed": "support observed: ASSUMED that every true successor was observed; an "
                    "unseen successor is taken as impossible",
    }[support])
    if P is not None:
        lines.append(f"min-probability {P!r}: ASSUMED that every true successor has "
                     f"probability >= {P!r}; a pair's unseen successors excluded once it has "
                     f"{n_P} samples")
    lines.append(f"intervals: beta-binomial confidence sequence per entry (valid at every "
                 f"sample size at once, so under adaptive sampling), union bound over {union} "
                 f"entries")
    if P is None:
        lines.append(f"delta {delta!r}: all of it to the intervals, which hold in all "
                     f"{rounds} rounds at once")
    else:
        lines.append(f"delta {delta!r}: {delta_support!r} to a successor unseen after "
                     f"{n_P} samples, {delta - delta_support!r} to the intervals, which hold "
                     f"in all {rounds} rounds at once")
    return tuple(lines)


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
