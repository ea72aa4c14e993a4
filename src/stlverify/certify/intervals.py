"""Interval MDPs from sampled or logged transitions, at joint confidence ``1 − δ``.

An :class:`IntervalMDP` holds, per action a, lower and upper bounds ``l_a(s, s') ≤ P_a(s, s')
≤ u_a(s, s')`` on the entries of a *support* (the successors a transition may have); outside it
the probability is 0. Its valuations, action names and initial state are those of the MDP it
approximates, so the formulas and monitors of the package apply unchanged.

**From counts.** ``counts[a][s, s']`` transitions ``s → s'`` observed under a, ``n(s, a)`` their
row sum (at least 1 for every pair). Interval constructions (``method``):

- ``"clopper-pearson"`` (default): per support entry, the two-sided Clopper–Pearson interval of
  ``counts`` out of ``n(s, a)`` at level ``1 − δ/m``, m the number of support entries — a
  union bound over the entries, so that every interval holds at once with probability
  ``≥ 1 − δ``. The default because it is exact for binomial counts (never below its level),
  and narrow near 0 and 1, where most entries of a grid world lie; on the paper's grid the
  certified Pmax interval is about 2.4 times narrower than with Hoeffding's and 2.2 times
  narrower than with the L1 balls (docs/certify.md has the figures).
- ``"hoeffding"``: ``p̂ ± sqrt(ln(2m/δ) / (2n))``, the same union bound.
- ``"confidence-sequence"``: per support entry, Robbins' beta-binomial mixture confidence
  sequence (:class:`~stlverify.certify.sequential.ConfidenceSequence`) at level ``δ/m``,
  rounded outward by 1e-12. It holds at *every* sample size at once, so it stays valid when
  the sample sizes were chosen from the data (adaptive sampling: the certified learner,
  :mod:`stlverify.learn.certified`), which a fixed-n interval such as Clopper–Pearson's does
  not; 1.2 to 1.4 times wider than Clopper–Pearson's from 10² to 10⁵ samples (at level
  0.05/984).
- ``"l1"``: Weissman et al.'s L1 ball per (s, a), ``‖p̂ − p‖₁ ≤ r`` with
  ``r = sqrt(2/n · ln((2^k − 2) · K/δ))`` (k the support size of the row, K the number of
  (s, a) pairs, a union bound over the pairs), stored as its interval hull
  with its interval hull ``p̂ ± r/2`` (each entry of a distribution in the ball moves by at
  most r/2). The robust solvers optimise over the ball itself (:attr:`IntervalMDP.radius`);
  the hull is what the interval DRN export writes, a sound relaxation.

Every interval is then tightened to the part the row-sum constraint can reach,
``l_i ← max(l_i, 1 − Σ_{j≠i} u_j)`` and ``u_i ← min(u_i, 1 − Σ_{j≠i} l_j)``, which leaves the
set of distributions unchanged.

**The support** (``support``) is the set of successors an interval may give mass to; outside
it the probability is taken to be 0. Every mode but the default is an *assumption*, named in
:attr:`IntervalMDP.assumptions` and in every certificate built on it (docs/semantics.md,
"Certificates and their assumptions"):

- ``"all"`` (default): every state. No assumption: an unseen successor gets the interval of
  0 observations out of n (for Clopper–Pearson ``[0, 1 − (δ/2m)^{1/n}]``), and the union bound
  runs over all ``m = S · K`` entries (K enabled pairs).
- ``"declared"``: the successor sets of `like` (or a Boolean ``(S, S)`` mask per action),
  known; their probabilities unknown. Holds if every true successor is declared.
- ``"observed"``: the observed successors only. Holds if every true successor was observed;
  a rare successor (probability 10⁻³ at 200 samples) is then forced to mass 0, and the
  certificate can be wrong far more often than δ (tests/certify/test_certify_support.py).
  Only on request.

``min_probability=P`` (with ``"all"`` or ``"declared"``) is the standard PAC assumption of
statistical model checking (Ashok, Křetínský and Weininger, CAV 2019): every true successor
has probability at least P. A true successor of (s, a) is then missed by all ``n(s, a)``
samples with probability at most ``(1 − P)^n``, and a pair has at most ``min(c, ⌊1/P⌋)`` true
successors (c its candidates), so all are seen except with probability
``δ_support = Σ_(s,a) min(c, ⌊1/P⌋) (1 − P)^{n(s,a)}`` (a union bound). On that event the
observed successors *are* the true support, a fixed set; the unseen candidates are excluded,
the intervals are built over the observed entries at ``δ − δ_support``, and every observed
entry's lower bound is raised to P. The certificate holds with probability ``≥ 1 − δ`` under
the assumption; ``δ_support ≥ δ`` is refused (more samples are needed).

Examples
--------
>>> import numpy as np
>>> from stlverify.mdp.model import MDP
>>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, initial=0)
>>> model = sample_interval_mdp(mdp_sampler(coin), 1000, like=coin, delta=0.05, seed=0)
>>> model.lower[0].toarray().round(3).tolist(), model.upper[0].toarray().round(3).tolist()
([[0.481, 0.439], [0.0, 0.995]], [[0.561, 0.519], [0.005, 1.0]])
>>> bool(model.contains(coin))
True
>>> known = sample_interval_mdp(mdp_sampler(coin), 1000, like=coin, support="declared", seed=0)
>>> known.upper[0].toarray().round(3).tolist()              # state 1 is known to stay
[[0.559, 0.517], [0.0, 1.0]]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.stats import beta as beta_distribution

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
from stlverify.errors import ArgumentError, ModelError
from stlverify.mdp.model import MDP
from stlverify.validation import as_generator, check_count, check_probability

__all__ = [
    "INTERVAL_METHODS",
    "SUPPORT_MODES",
    "IntervalMDP",
    "interval_bytes",
    "TransitionSampler",
    "interval_mdp_from_counts",
    "sample_counts",
    "sample_interval_mdp",
    "mdp_sampler",
]

#: The interval constructions of :func:`interval_mdp_from_counts`.
INTERVAL_METHODS = ("clopper-pearson", "hoeffding", "l1", "confidence-sequence")

#: ``sample(state, action, n, rng)`` returns the counts of n sampled successors, shape ``(S,)``.
TransitionSampler = Callable[[int, int, int, np.random.Generator], np.ndarray]

#: Slack allowed on a row's bounds summing around 1 (rounding in the bounds' arithmetic).
ROW_TOLERANCE = 1e-12


@dataclass(frozen=True, eq=False)
class IntervalMDP:
    """An MDP whose transition probabilities are known only to lie in intervals.

    Build one with :func:`interval_mdp_from_counts`, :func:`sample_interval_mdp`,
    :meth:`from_bounds` or :meth:`exact`.

    Attributes
    ----------
    lower, upper : tuple of scipy.sparse.csr_matrix, each ``(S, S)``
        Per action, the bounds on the support entries; both matrices of an action share one
        structure (the support; explicit zeros in `lower` are kept), read-only.
    nominal : MDP
        A model inside the intervals — the empirical one ``counts / n`` for counts — carrying
        the valuations, action names, initial state and state names.
    samples : ndarray of int64, shape ``(A, S)``
        ``n(s, a)``, the transitions sampled from each pair (0 when built from bounds).
    delta : float
        ``1 − confidence`` of the joint guarantee (0 when built from bounds: no randomness).
    method : str
        The construction, one of :data:`INTERVAL_METHODS`, or ``"bounds"``.
    radius : ndarray of float64, shape ``(A, S)``, or None
        For ``method="l1"``: the radius r of the L1 ball ``‖p − p̂‖₁ ≤ r`` around the
        empirical distribution (`nominal`) of each (s, a) — the set the guarantee is about;
        `lower` and `upper` are then its interval hull. None for interval constructions.
    support : str
        ``"all"``, ``"declared"``, ``"observed"`` (see the module docstring), or ``"bounds"``
        for given bounds.
    min_probability : float or None
        P of the assumption "every true successor has probability ≥ P", if made.
    delta_support : float
        The share of δ spent on missing a successor under `min_probability` (0 otherwise);
        the intervals hold jointly at ``1 − (δ − delta_support)``.
    union_size : int
        The number of events of the intervals' union bound: support entries, or (s, a)
        pairs for the L1 balls.
    """

    lower: tuple[sp.csr_matrix, ...]
    upper: tuple[sp.csr_matrix, ...]
    nominal: MDP
    samples: np.ndarray
    delta: float
    method: str
    radius: np.ndarray | None = None
    support: str = "bounds"
    min_probability: float | None = None
    delta_support: float = 0.0
    union_size: int = 0

    # -- what it shares with the MDP it approximates ------------------------------------------

    @property
    def n_states(self) -> int:
        """S."""
        return self.nominal.n_states

    @property
    def n_actions(self) -> int:
        """A."""
        return self.nominal.n_actions

    @property
    def actions(self) -> tuple[str, ...]:
        """The action names."""
        return self.nominal.actions

    @property
    def variables(self) -> tuple[str, ...]:
        """The state variables."""
        return self.nominal.variables

    @property
    def signal(self) -> Mapping[str, np.ndarray]:
        """Variable name -> value per state (what state formulas read)."""
        return self.nominal.signal

    @property
    def initial(self) -> int | None:
        """The initial state, if any."""
        return self.nominal.initial

    @property
    def n_entries(self) -> int:
        """Support entries over all actions: the intervals the guarantee covers."""
        return int(sum(matrix.nnz for matrix in self.upper))

    @property
    def confidence(self) -> float:
        """``1 − δ``."""
        return 1.0 - self.delta

    @property
    def assumptions(self) -> tuple[str, ...]:
        """What a certificate built on these intervals rests on, one sentence each.

        The sampling, the support mode (and P if given), the interval method and the split
        of δ, in that order; printed with every certificate (docs/semantics.md,
        "Certificates and their assumptions"). ASCII only, so that they fit in any file's
        comments.

        Examples
        --------
        >>> from stlverify.mdp.model import MDP
        >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
        >>> IntervalMDP.exact(coin).assumptions
        ('bounds given: the true transition function lies inside them (no sampling)',)
        """
        return _assumptions(self)

    def width(self) -> np.ndarray:
        """``u − l`` of every support entry, concatenated over actions."""
        return np.concatenate([u.data - l.data for l, u in zip(self.lower, self.upper)])

    # -- other constructors --------------------------------------------------------------------

    @classmethod
    def from_bounds(
        cls,
        lower: Any,
        upper: Any,
        like: MDP,
        *,
        samples: Any = None,
        delta: float = 0.0,
        method: str = "bounds",
    ) -> IntervalMDP:
        """An interval MDP from given bounds; the support is where ``upper > 0``.

        Parameters
        ----------
        lower, upper : sequence of A matrices ``(S, S)`` (dense or sparse), or ``(A, S, S)``
            ``0 ≤ lower ≤ upper ≤ 1``, ``lower`` zero outside the support, and every row with
            ``Σ lower ≤ 1 ≤ Σ upper``.
        like : MDP
            Gives the valuations, action names, initial state and state names.

        Raises
        ------
        ModelError
            For bounds of the wrong shape, outside [0, 1], crossing, or a row that no
            distribution fits.

        Examples
        --------
        >>> from stlverify.mdp.model import MDP
        >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, initial=0)
        >>> model = IntervalMDP.from_bounds([[[0.4, 0.3], [0, 1]]], [[[0.7, 0.6], [0, 1]]], coin)
        >>> model.nominal.transitions[0].toarray().tolist()       # a member, from the bounds
        [[0.55, 0.45], [0.0, 1.0]]
        """
        if not isinstance(like, MDP):
            raise ModelError(f"like: expected a stlverify MDP, got {type(like).__name__}")
        S, A = like.n_states, like.n_actions
        lowers, uppers = [], []
        for a in range(A):
            low = _dense_action(lower, a, A, S, "lower")
            high = _dense_action(upper, a, A, S, "upper")
            for name, array in (("lower", low), ("upper", high)):
                bad = ~((array >= 0) & (array <= 1))
                if bad.any():
                    s, t = np.argwhere(bad)[0]
                    raise ModelError(
                        f"{name} bound ({like.actions[a]!r}, state {s}, next state {t}): "
                        f"expected a probability in [0, 1], got {array[s, t]!r}"
                    )
            crossed = (low > high) | ((high == 0) & (low > 0))
            if crossed.any():
                s, t = np.argwhere(crossed)[0]
                raise ModelError(
                    f"bounds ({like.actions[a]!r}, state {s}, next state {t}): expected "
                    f"lower <= upper, got {low[s, t]!r} > {high[s, t]!r}"
                )
            support = sp.csr_matrix(high > 0)
            lowers.append(_on_support(support, low))
            uppers.append(_on_support(support, high))
        samples = np.zeros((A, S), np.int64) if samples is None else np.asarray(samples)
        return _assemble(lowers, uppers, like, samples, delta, method, None)

    @classmethod
    def exact(cls, mdp: MDP) -> IntervalMDP:
        """The degenerate interval MDP ``l = u = P`` of a known model.

        Examples
        --------
        >>> from stlverify.mdp.model import MDP
        >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
        >>> float(IntervalMDP.exact(coin).width().max())
        0.0
        """
        return cls.from_bounds(mdp.transitions, mdp.transitions, mdp)

    # -- membership and members ----------------------------------------------------------------

    def contains(self, mdp: MDP, tolerance: float = 1e-12) -> bool:
        """Whether every transition probability of `mdp` lies in its interval (0 off support).

        Examples
        --------
        >>> from stlverify.mdp.model import MDP
        >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
        >>> IntervalMDP.exact(coin).contains(coin)
        True
        """
        if mdp.n_states != self.n_states or mdp.n_actions != self.n_actions:
            return False
        for matrix, low, high in zip(mdp.transitions, self.lower, self.upper):
            rows = np.repeat(np.arange(self.n_states), np.diff(high.indptr))
            support = sp.csr_matrix((np.ones(len(rows)), high.indices, high.indptr),
                                    shape=high.shape)
            outside = matrix - matrix.multiply(support)
            if outside.nnz and np.abs(outside.data).max() > tolerance:
                return False
            p = np.asarray(matrix[rows, high.indices]).ravel()  # on the structure, zeros too
            if (p < low.data - tolerance).any() or (p > high.data + tolerance).any():
                return False
        if self.radius is not None:
            for a, (matrix, centre) in enumerate(zip(mdp.transitions, self.nominal.transitions)):
                distance = np.abs((matrix - centre).toarray()).sum(axis=1)
                if (distance > self.radius[a] + tolerance).any():
                    return False
        return True

    def draw_model(self, seed: object = None, vertex: bool = False) -> MDP:
        """A random MDP inside the intervals, e.g. to test a certificate against.

        A *vertex* is built per row by taking the lower bounds and giving the remaining mass
        to the entries in a random order, each up to its upper bound; otherwise the row is a
        random convex combination of three such vertices.

        Parameters
        ----------
        seed : None, int, SeedSequence or Generator
        vertex : bool

        Returns
        -------
        MDP
            With this model's valuations, action names, initial state and state names.

        Examples
        --------
        >>> from stlverify.mdp.model import MDP
        >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
        >>> model = IntervalMDP.from_bounds([[[0.4, 0.3], [0, 1]]], [[[0.7, 0.6], [0, 1]]], coin)
        >>> row = model.draw_model(0, vertex=True).transitions[0].toarray()[0]
        >>> row.round(12).tolist() in ([0.7, 0.3], [0.4, 0.6])
        True
        """
        rng = as_generator(seed)
        if self.radius is not None:
            return self._draw_in_balls(rng, vertex)
        matrices = []
        for low, high in zip(self.lower, self.upper):
            if vertex:
                data = _random_vertex(low, high, rng)
            else:
                weights = rng.dirichlet(np.ones(3))
                data = sum(w * _random_vertex(low, high, rng) for w in weights)
                data = np.clip(data, low.data, high.data)
            matrices.append(sp.csr_matrix((data, high.indices, high.indptr), shape=high.shape))
        return _like(self.nominal, matrices)


    def _draw_in_balls(self, rng: np.random.Generator, vertex: bool) -> MDP:
        """Members of the L1 balls: the ball's optimum for random values (a vertex), or a mix."""
        matrices = []
        for a, (centre, high) in enumerate(zip(self.nominal.transitions, self.upper)):
            data = np.empty(high.nnz)
            for s in range(self.n_states):  # a loop over rows: drawing test models, not solving
                entries = slice(high.indptr[s], high.indptr[s + 1])
                k = high.indptr[s + 1] - high.indptr[s]
                row_centre = np.asarray(centre[s, high.indices[entries]].toarray()).ravel()
                members = [
                    _ball_greedy(rng.random(k), row_centre, float(self.radius[a, s]))
                    for _ in range(1 if vertex else 3)
                ]
                weights = np.ones(1) if vertex else rng.dirichlet(np.ones(3))
                mixed = sum(w * member for w, member in zip(weights, members))
                data[entries] = np.clip(mixed, 0.0, 1.0)  # the weights' sum may round past 1
            matrices.append(sp.csr_matrix((data, high.indices, high.indptr), shape=high.shape))
        return _like(self.nominal, matrices)


def _ball_greedy(values: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """UCRL2's greedy for ``min values · p`` over the ball: mass to the worst, from the best."""
    order = np.argsort(values, kind="mergesort")
    p = centre.copy()
    moved = min(radius / 2.0, 1.0 - p[order[0]])
    p[order[0]] += moved
    for j in order[:0:-1]:
        taken = min(p[j], moved)
        p[j] -= taken
        moved -= taken
    return p


# ---------------------------------------------------------------------------------------------
# From counts


def interval_mdp_from_counts(
    counts: Any,
    *,
    like: MDP | None = None,
    valuations: Mapping[str, Any] | None = None,
    actions: Sequence[str] | None = None,
    initial: int | None = None,
    state_names: Sequence[str] | None = None,
    delta: float = 0.05,
    method: str = "clopper-pearson",
    support: Any = "all",
    min_probability: float | None = None,
    union_size: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> IntervalMDP:
    """An interval MDP at joint confidence ``1 − δ`` from logged transition counts.

    Parameters
    ----------
    counts : sequence of A matrices ``(S, S)`` (dense or sparse), or an ``(A, S, S)`` array
        ``counts[a][s, s']``: observed transitions ``s → s'`` under a; non-negative
        integers, every (s, a) observed at least once.
    like : MDP, optional
        The model the data come from, for its valuations, action names, initial state and
        state names; or give `valuations` (and optionally the others) instead.
    valuations, actions, initial, state_names
        As for :class:`~stlverify.mdp.model.MDP`, when `like` is not given.
    delta : float
        In (0, 1): every interval holds at once with probability at least ``1 − δ``.
    method : {"clopper-pearson", "hoeffding", "l1", "confidence-sequence"}
        See the module docstring; Clopper–Pearson by default.
    support : {"all", "declared", "observed"} or a Boolean mask per action
        The possible successors (see the module docstring): every state (default, no
        assumption), the successor sets of `like` (``"declared"``; a mask declares its own),
        or the observed ones (an assumption, only on request).
    min_probability : float, optional
        P in (0, 1]: assume every true successor has probability ≥ P, exclude the unseen
        candidates and charge the chance of missing one to δ (the module docstring). Only
        with the ``"all"`` or a declared support.
    union_size : int, optional
        The number of entries the union bound is taken over (interval methods), at least the
        support's; by default the support's. A caller whose support shrinks with the data
        (the certified learner) fixes it to the support it started from.
    memory_budget : int
        Bytes the construction may take (4 GiB; :func:`interval_bytes`); more is refused
        before it is allocated. The default support has ``S`` entries per pair.

    Returns
    -------
    IntervalMDP

    Raises
    ------
    ArgumentError
        For δ outside (0, 1), an unknown method or support, counts that are not non-negative
        integers, a pair (s, a) never sampled, an observed successor outside a declared
        support, ``"declared"`` without `like`, a `min_probability` outside (0, 1] or with
        the observed support, too few samples for it (the chance of missing a successor
        reaches δ), or counts that contradict it (more observed successors than 1/P fit).
    ModelError
        For counts of the wrong shape, or bad valuations.
    SizeError
        For a construction past `memory_budget`.

    Examples
    --------
    >>> import numpy as np
    >>> counts = np.array([[[60, 40], [0, 100]]])
    >>> model = interval_mdp_from_counts(counts, valuations={"x": [0.0, 1.0]}, delta=0.1)
    >>> model.samples.tolist(), model.n_entries, model.support     # every state may follow
    ([[100, 100]], 4, 'all')
    >>> observed = interval_mdp_from_counts(counts, valuations={"x": [0.0, 1.0]}, delta=0.1,
    ...                                     support="observed")
    >>> observed.n_entries, float(observed.upper[0][1, 0])  # 1 -> 0 never seen: impossible
    (3, 0.0)
    >>> print(observed.assumptions[1])
    support observed: ASSUMED that every true successor was observed; an unseen successor is taken as impossible
    >>> interval_mdp_from_counts(counts, valuations={"x": [0.0, 1.0]}, delta=1.5)
    Traceback (most recent call last):
    ...
    stlverify.errors.ArgumentError: delta: expected a number in (0, 1), got 1.5
    """
    delta = check_probability(delta, "delta", low_open=True, high_open=True)
    if method not in INTERVAL_METHODS:
        raise ArgumentError(f"method: expected one of {INTERVAL_METHODS}, got {method!r}")
    template = _template(counts, like, valuations, actions, initial, state_names)
    S, A = template.n_states, template.n_actions
    MemoryBudget(memory_budget).reserve(
        interval_bytes(S, _entry_bound(support, template, None)),
        f"the interval MDP of {S} states x {A} actions")
    matrices = [_count_matrix(counts, a, A, S, template.actions[a]) for a in range(A)]
    totals = np.stack([np.asarray(m.sum(axis=1)).ravel() for m in matrices]).astype(np.int64)
    offered = template.enabled.T  # (A, S): the pairs `like` disables have no samples, no row
    if ((totals == 0) & offered).any():
        a, s = np.argwhere((totals == 0) & offered)[0]
        raise ArgumentError(
            f"counts: expected at least one sample from every (state, action), got 0 samples "
            f"from (state {s}, action {template.actions[a]!r})"
        )
    if ((totals > 0) & ~offered).any():
        a, s = np.argwhere((totals > 0) & ~offered)[0]
        raise ArgumentError(
            f"counts: expected no samples from (state {s}, action {template.actions[a]!r}), "
            f"which `like` disables, got {totals[a, s]}"
        )
    if min_probability is not None:
        min_probability = check_probability(min_probability, "min_probability", low_open=True)
    mode = _support_mode(support, like, min_probability)
    supports = [_support(support, a, A, S, matrices[a], template.actions[a], template)
                for a in range(A)]
    if not template.all_enabled:  # a disabled pair's row is empty, whatever the support says
        supports = [sp.csr_matrix(sp.diags(offered[a].astype(np.float64)) @ mask) > 0
                    for a, mask in enumerate(supports)]
    delta_support = 0.0
    if min_probability is not None:
        delta_support = _missing_risk(supports, totals, offered, min_probability, delta)
        # on the event that every true successor was seen, the observed ones are the support
        supports = [sp.csr_matrix(matrix > 0) for matrix in matrices]
    delta_intervals = delta - delta_support
    n_entries = sum(mask.nnz for mask in supports)
    if union_size is not None:
        union_size = check_count(union_size, "union_size")
        if union_size < n_entries:
            raise ArgumentError(f"union_size: expected at least the support's {n_entries} "
                                f"entries, got {union_size}")
        n_entries = union_size
    lowers, uppers = [], []
    radii = np.zeros((A, S))
    for a, (matrix, mask) in enumerate(zip(matrices, supports)):
        k = _on_support(mask, matrix.toarray()).data.astype(np.float64)
        rows = np.repeat(np.arange(S), np.diff(mask.indptr))
        n = totals[a][rows].astype(np.float64)
        if method == "clopper-pearson":
            level = delta_intervals / n_entries  # both tails together, per entry
            low = np.where(k > 0, beta_distribution.ppf(level / 2, k, n - k + 1), 0.0)
            high = np.where(k < n, beta_distribution.isf(level / 2, k + 1, n - k), 1.0)
        elif method == "confidence-sequence":
            from stlverify.certify.sequential import ConfidenceSequence

            low, high = ConfidenceSequence(delta_intervals / n_entries).interval(k, n)
            low, high = low - 1e-12, high + 1e-12  # outward: bisection and betaln's rounding
        elif method == "hoeffding":
            half = np.sqrt(math.log(2 * n_entries / delta_intervals) / (2 * n))
            low, high = k / n - half, k / n + half
        else:
            size = np.diff(mask.indptr)[rows].astype(np.float64)
            # ln(2^k − 2) without overflow; a single successor has a radius of 0
            log_ways = np.where(
                size > 1, size * math.log(2) + np.log1p(-np.exp2(1 - np.maximum(size, 2))), -np.inf
            )
            radius = np.sqrt(
                np.maximum(2.0 / n * (log_ways + math.log(S * A / delta_intervals)), 0.0)
            )
            low, high = k / n - radius / 2, k / n + radius / 2
            radii[a, rows] = radius
        if min_probability is not None:  # every entry is a true successor, so at least P
            low = np.maximum(low, min_probability)
            _check_min_probability(low, rows, S, min_probability, template.actions[a])
        lowers.append(sp.csr_matrix((np.clip(low, 0, 1), mask.indices, mask.indptr),
                                    shape=(S, S)))
        uppers.append(sp.csr_matrix((np.clip(high, 0, 1), mask.indices, mask.indptr),
                                    shape=(S, S)))
    empirical = [sp.csr_matrix(matrix / np.maximum(totals[a], 1)[:, None])
                 for a, matrix in enumerate(matrices)]
    union = n_entries if method != "l1" else int(offered.sum())
    return _assemble(lowers, uppers, template, totals, delta, method, empirical,
                     radii if method == "l1" else None, support=mode,
                     min_probability=min_probability, delta_support=delta_support,
                     union_size=union)


def sample_counts(
    sampler: TransitionSampler, n_states: int, n_actions: int, n: int, seed: object = None,
    *, enabled: Any = None,
) -> tuple[sp.csr_matrix, ...]:
    """Sample `n` transitions from every enabled (state, action) and count them.

    Parameters
    ----------
    sampler : callable
        ``sampler(state, action, n, rng)`` returns the counts of n sampled successors,
        non-negative integers of shape ``(S,)`` summing to n (e.g. :func:`mdp_sampler`).
    n_states, n_actions, n : int
    seed : None, int, SeedSequence or Generator
    enabled : array_like of bool, shape ``(S, A)``, optional
        Which pairs to sample (:attr:`MDP.enabled`); the others' rows are 0, and the
        sampler is not called for them. Every pair by default.

    Returns
    -------
    tuple of A scipy.sparse.csr_matrix ``(S, S)`` of int64

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
    >>> sample_counts(mdp_sampler(coin), 2, 1, 10, seed=0)[0].toarray().tolist()
    [[6, 4], [0, 10]]
    """
    S = check_count(n_states, "n_states")
    A = check_count(n_actions, "n_actions")
    n = check_count(n, "n (samples per state-action pair)")
    rng = as_generator(seed)
    offered = np.ones((S, A), bool) if enabled is None else np.asarray(enabled, bool)
    if offered.shape != (S, A):
        raise ArgumentError(f"enabled: expected shape {(S, A)}, got {offered.shape}")
    matrices = []
    for a in range(A):  # a loop over actions and states: each call samples n transitions
        rows = []
        for s in range(S):
            if not offered[s, a]:
                rows.append(np.zeros(S, np.int64))
                continue
            row = np.asarray(sampler(s, a, n, rng))
            if row.shape != (S,) or row.dtype.kind not in "iu" or row.min() < 0 or row.sum() != n:
                raise ArgumentError(
                    f"sampler: expected {S} non-negative integer counts summing to {n} for "
                    f"(state {s}, action {a}), got {row!r}"
                )
            rows.append(row.astype(np.int64))
        matrices.append(sp.csr_matrix(np.stack(rows)))
    return tuple(matrices)


def sample_interval_mdp(
    sampler: TransitionSampler,
    n: int,
    *,
    like: MDP | None = None,
    valuations: Mapping[str, Any] | None = None,
    actions: Sequence[str] | None = None,
    initial: int | None = None,
    state_names: Sequence[str] | None = None,
    n_states: int | None = None,
    delta: float = 0.05,
    method: str = "clopper-pearson",
    support: Any = "all",
    min_probability: float | None = None,
    seed: object = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> IntervalMDP:
    """Sample `n` transitions per (state, action) and build the interval MDP.

    :func:`sample_counts` followed by :func:`interval_mdp_from_counts`; the number of
    actions is that of `like` or of `actions`, the number of states that of the valuations.
    A construction past `memory_budget` (:func:`interval_bytes`) is refused before sampling,
    with :class:`~stlverify.errors.SizeError`.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(3, 3)
    >>> model = sample_interval_mdp(mdp_sampler(world), 10_000, like=world, seed=1)
    >>> model.n_states, model.n_actions, model.contains(world)
    (9, 9, True)
    """
    delta = check_probability(delta, "delta", low_open=True, high_open=True)
    template = _template(None, like, valuations, actions, initial, state_names, n_states)
    _support_mode(support, like, min_probability)  # refuse a bad support before sampling
    S, A = template.n_states, template.n_actions
    # the counts: one action's dense rows while sampling, then every action's sparse counts
    MemoryBudget(memory_budget).reserve(
        16 * S * S + 12 * int(template.enabled.sum()) * min(S, n)
        + interval_bytes(S, _entry_bound(support, template, n)),
        f"the sampled interval MDP of {S} states x {A} actions")
    counts = sample_counts(sampler, S, A, n, seed, enabled=template.enabled)
    return interval_mdp_from_counts(counts, like=template, delta=delta, method=method,
                                    support=support, min_probability=min_probability,
                                    memory_budget=memory_budget)


def mdp_sampler(mdp: MDP) -> TransitionSampler:
    """A transition sampler of a known MDP (for validation): multinomial counts per pair.

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.mdp.model import MDP
    >>> coin = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
    >>> mdp_sampler(coin)(1, 0, 5, np.random.default_rng(0)).tolist()
    [0, 5]
    """
    if not isinstance(mdp, MDP):
        raise ArgumentError(f"mdp: expected a stlverify MDP, got {type(mdp).__name__}")

    def sample(state: int, action: int, n: int, rng: np.random.Generator) -> np.ndarray:
        matrix = mdp.transitions[action]
        start, end = matrix.indptr[state], matrix.indptr[state + 1]
        probabilities = matrix.data[start:end]
        counts = np.zeros(mdp.n_states, np.int64)
        counts[matrix.indices[start:end]] = rng.multinomial(n, probabilities / probabilities.sum())
        return counts

    return sample


def interval_bytes(n_states: int, entries: int) -> int:
    """Bytes :func:`interval_mdp_from_counts` may take for `entries` support entries.

    One action at a time, its counts and support are read densely (about six ``(S, S)``
    arrays of 8 bytes, with their comparisons); per entry, the bounds and the tightened,
    nominal and support matrices kept (about 64 bytes) and one action's temporaries of the
    interval arithmetic, a confidence sequence's bisection included (at most 160 bytes).

    Examples
    --------
    >>> interval_bytes(36, 11_664)      # case study 2's grid, the default support: 2.6 MiB
    2674944
    """
    S = int(n_states)
    return 48 * S * S + 224 * int(entries)


def _entry_bound(support: Any, template: MDP, n: int | None) -> int:
    """At most how many support entries a construction will have (for the memory budget)."""
    pairs = int(template.enabled.sum())
    S = template.n_states
    if isinstance(support, str) and support == "declared":
        return sum(int(matrix.nnz) for matrix in template.transitions)
    if isinstance(support, str) and support == "observed" and n is not None:
        return pairs * min(S, n)
    if not isinstance(support, str):  # a mask per action: its entries (checked later)
        try:
            return sum(int(m.nnz) if sp.issparse(m) else int(np.count_nonzero(m))
                       for m in support)
        except TypeError:
            return pairs * S
    return pairs * S  # "all", or observed counts: at most every state per pair


# ---------------------------------------------------------------------------------------------
# Helpers


def _template(
    counts: Any,
    like: MDP | None,
    valuations: Mapping[str, Any] | None,
    actions: Sequence[str] | None,
    initial: int | None,
    state_names: Sequence[str] | None,
    n_states: int | None = None,
) -> MDP:
    """An MDP (self-loops) carrying the valuations, action names, initial state and names."""
    if like is not None:
        if not isinstance(like, MDP):
            raise ArgumentError(f"like: expected a stlverify MDP, got {type(like).__name__}")
        return like
    if valuations is None:
        raise ArgumentError("expected like=MDP or valuations=..., got neither")
    sizes = {len(np.atleast_1d(values)) for values in valuations.values()}
    if n_states is None:
        if not sizes and counts is None:
            raise ArgumentError(
                "n_states: expected a number of states when there are no valuations"
            )
        S = sizes.pop() if sizes else _count_shape(counts)[1]
    else:
        S = check_count(n_states, "n_states")
    if actions is not None:
        A = len(actions)
    elif counts is not None:
        A = _count_shape(counts)[0]
    else:
        raise ArgumentError("actions: expected the action names (or like=MDP), got None")
    loops = [sp.eye(S, format="csr")] * A
    return MDP(loops, valuations, actions=actions, initial=initial, state_names=state_names)


def _count_shape(counts: Any) -> tuple[int, int]:
    if sp.issparse(counts):
        return 1, counts.shape[0]
    if isinstance(counts, np.ndarray) and counts.ndim == 3:
        return counts.shape[0], counts.shape[1]
    first = counts[0]
    return len(counts), first.shape[0] if hasattr(first, "shape") else len(first)


def _dense_action(matrices: Any, a: int, A: int, S: int, what: str) -> np.ndarray:
    """Action a's ``(S, S)`` matrix as a dense float array, shape checked."""
    try:
        if len(matrices) != A:
            raise ModelError(f"{what}: expected {A} matrices (one per action), got {len(matrices)}")
        matrix = matrices[a]
    except TypeError:
        raise ModelError(f"{what}: expected one matrix per action, got {matrices!r}") from None
    array = matrix.toarray() if sp.issparse(matrix) else np.asarray(matrix)
    if array.shape != (S, S):
        raise ModelError(f"{what}[{a}]: expected shape ({S}, {S}), got {array.shape}")
    if array.dtype.kind not in "biuf":
        raise ModelError(f"{what}[{a}]: expected numbers, got an array of {array.dtype}")
    return array.astype(np.float64)


def _count_matrix(counts: Any, a: int, A: int, S: int, name: str) -> sp.csr_matrix:
    array = _dense_action(counts, a, A, S, "counts")
    raw = counts[a]
    if getattr(raw, "dtype", None) == bool or (
        not hasattr(raw, "dtype") and np.asarray(raw).dtype == bool
    ):
        raise ArgumentError(f"counts[{a}]: expected non-negative integers, got Booleans")
    bad = ~((array >= 0) & (array == np.floor(array)) & np.isfinite(array))
    if bad.any():
        s, t = np.argwhere(bad)[0]
        value = float(array[s, t])
        shown = int(value) if math.isfinite(value) and value == int(value) else value
        raise ArgumentError(
            f"counts ({name!r}, state {s}, next state {t}): expected a non-negative integer, "
            f"got {shown!r}"
        )
    return sp.csr_matrix(array.astype(np.int64))


#: The named support modes of :func:`interval_mdp_from_counts`.
SUPPORT_MODES = ("all", "declared", "observed")


def _support_mode(support: Any, like: MDP | None, min_probability: float | None) -> str:
    """The support's mode name, after refusing a bad combination."""
    if isinstance(support, str):
        if support not in SUPPORT_MODES:
            raise ArgumentError(
                f"support: expected one of {SUPPORT_MODES} or a Boolean mask per action, "
                f"got {support!r}"
            )
        mode = support
    elif support is None:
        raise ArgumentError(
            f"support: expected one of {SUPPORT_MODES} or a Boolean mask per action, got None "
            "(the observed support is an assumption: ask for it by name)"
        )
    else:
        mode = "declared"
    if mode == "declared" and isinstance(support, str) and like is None:
        raise ArgumentError(
            "support='declared': expected like=MDP, whose successor sets are declared, "
            "or a Boolean mask per action"
        )
    if min_probability is not None and mode == "observed":
        raise ArgumentError(
            "min_probability: expected the 'all' or a declared support, got 'observed' "
            "(which already assumes every successor was seen)"
        )
    return mode


def _support(
    support: Any, a: int, A: int, S: int, counts: sp.csr_matrix, name: str,
    like: MDP,
) -> sp.csr_matrix:
    """The support of action a as a canonical Boolean CSR matrix."""
    if isinstance(support, str) and support == "observed":
        return sp.csr_matrix(counts > 0)
    if isinstance(support, str) and support == "all":
        return sp.csr_matrix(np.ones((S, S), bool))
    if isinstance(support, str):  # "declared": the successor sets of `like`
        mask = like.transitions[a].toarray() > 0
    else:
        mask = _dense_action(support, a, A, S, "support") != 0
    missing = (counts.toarray() > 0) & ~mask
    if missing.any():
        s, t = np.argwhere(missing)[0]
        raise ArgumentError(
            f"support ({name!r}, state {s}): expected every observed successor in the declared "
            f"support, got a transition to {t} outside it"
        )
    return sp.csr_matrix(mask)


def _missing_risk(
    supports: list[sp.csr_matrix], totals: np.ndarray, offered: np.ndarray, P: float,
    delta: float,
) -> float:
    """``Σ_(s,a) min(c, ⌊1/P⌋) (1 − P)^n(s,a)``: the chance that a true successor is unseen.

    A union bound over the true successors, at most ``min(c, ⌊1/P⌋)`` per pair (c its
    candidates), each unseen in n samples with probability ``(1 − p)^n ≤ (1 − P)^n``.
    Refuses a risk of δ or more, with the samples per pair that would bring it to δ/2.
    """
    risk = 0.0
    pairs = 0
    most = 0
    for a, mask in enumerate(supports):
        candidates = np.diff(mask.indptr)[offered[a]]
        n = totals[a][offered[a]].astype(np.float64)
        successors = np.minimum(candidates, math.floor(1.0 / P + 1e-12))
        risk += float(np.sum(successors * np.exp(n * math.log1p(-P)))) if P < 1 else 0.0
        pairs += int(offered[a].sum())
        most = max(most, int(successors.max(initial=0)))
    if risk >= delta:
        needed = math.ceil(math.log(2 * pairs * max(most, 1) / delta) / -math.log1p(-P))
        raise ArgumentError(
            f"min_probability {P!r}: the chance of never seeing a successor of probability "
            f">= {P!r} is {min(risk, 1.0):.3g} over the pairs, not below delta = {delta!r}; "
            f"expected about {needed} samples per (state, action) or more"
        )
    return risk


def _check_min_probability(
    low: np.ndarray, rows: np.ndarray, S: int, P: float, action: str
) -> None:
    """Refuse a row whose observed successors cannot all have probability ≥ P."""
    total = np.bincount(rows, low, minlength=S)
    bad = total > 1 + ROW_TOLERANCE
    if bad.any():
        s = int(np.argmax(bad))
        raise ArgumentError(
            f"min_probability {P!r}: (state {s}, action {action!r}) has "
            f"{int(np.sum(rows == s))} observed successors whose lower bounds, each at least "
            f"{P!r}, sum to {total[s]:.6g} > 1: the assumption is false for these data"
        )


def _assumptions(model: IntervalMDP) -> tuple[str, ...]:
    """The sentences of :attr:`IntervalMDP.assumptions`."""
    if model.support == "bounds":
        return ("bounds given: the true transition function lies inside them (no sampling)",)
    lines = ["samples: independent draws from each (state, action)'s fixed true distribution"]
    if model.support == "all":
        lines.append("support all: no assumption on unseen successors (every state may follow "
                     "every (state, action))")
    elif model.support == "declared":
        lines.append("support declared: ASSUMED that every true successor lies in the "
                     "declared successor sets; their probabilities unknown")
    else:
        lines.append("support observed: ASSUMED that every true successor was observed; an "
                     "unseen successor is taken as impossible")
    P = model.min_probability
    if P is not None:
        lines.append(f"min-probability {P!r}: ASSUMED that every true successor has "
                     f"probability >= {P!r}; unseen successors excluded, observed ones "
                     f"bounded below by {P!r}")
    events = "(state, action) pairs" if model.method == "l1" else "entries"
    described = {"clopper-pearson": "Clopper-Pearson interval per entry",
                 "hoeffding": "Hoeffding interval per entry",
                 "confidence-sequence": "beta-binomial confidence sequence per entry (valid "
                                        "at every sample size at once)",
                 "l1": "Weissman L1 ball per (state, action)"}[model.method]
    lines.append(f"intervals: {described}, union bound over {model.union_size} {events}")
    intervals = model.delta - model.delta_support
    if P is None:
        lines.append(f"delta {model.delta!r}: all of it to the intervals")
    else:
        lines.append(f"delta {model.delta!r}: {model.delta_support:.3g} to missing a successor "
                     f"(union bound over (1 - P)^n per true successor), {intervals:.6g} to the "
                     "intervals")
    return tuple(lines)


def _on_support(support: sp.csr_matrix, values: np.ndarray) -> sp.csr_matrix:
    """`values` on the entries of `support`, zeros kept explicitly."""
    support = sp.csr_matrix(support, dtype=bool)
    support.sort_indices()
    rows = np.repeat(np.arange(support.shape[0]), np.diff(support.indptr))
    data = np.asarray(values, np.float64)[rows, support.indices]
    return sp.csr_matrix((data, support.indices.copy(), support.indptr.copy()),
                         shape=support.shape)


def _assemble(
    lowers: list[sp.csr_matrix],
    uppers: list[sp.csr_matrix],
    template: MDP,
    samples: np.ndarray,
    delta: float,
    method: str,
    nominal: list[sp.csr_matrix] | None,
    radius: np.ndarray | None = None,
    **support: Any,
) -> IntervalMDP:
    """Check every row, tighten the bounds to what the row sum allows, and freeze."""
    tight_lowers, tight_uppers = [], []
    for a, (low, high) in enumerate(zip(lowers, uppers)):
        S = high.shape[0]
        rows = np.repeat(np.arange(S), np.diff(high.indptr))
        low_sum = np.bincount(rows, low.data, minlength=S)
        high_sum = np.bincount(rows, high.data, minlength=S)
        present = np.diff(high.indptr) > 0  # an empty row: a disabled action
        infeasible = present & ((low_sum > 1 + ROW_TOLERANCE) | (high_sum < 1 - ROW_TOLERANCE))
        if infeasible.any():
            s = int(np.argmax(infeasible))
            raise ModelError(
                f"bounds (state {s}, action {template.actions[a]!r}): expected sum(lower) <= 1 "
                f"<= sum(upper), got {low_sum[s]!r} and {high_sum[s]!r}"
            )
        new_low = np.maximum(low.data, 1.0 - (high_sum[rows] - high.data))
        new_high = np.minimum(high.data, 1.0 - (low_sum[rows] - low.data))
        new_high = np.maximum(new_high, 0.0)
        new_low = np.clip(new_low, 0.0, new_high)
        for data, target in ((new_low, tight_lowers), (new_high, tight_uppers)):
            matrix = sp.csr_matrix((data, high.indices.copy(), high.indptr.copy()),
                                   shape=high.shape)
            for array in (matrix.data, matrix.indices, matrix.indptr):
                array.flags.writeable = False
            target.append(matrix)
    if nominal is None:
        nominal = [
            sp.csr_matrix((_feasible_point(low, high), high.indices, high.indptr),
                          shape=high.shape)
            for low, high in zip(tight_lowers, tight_uppers)
        ]
    samples = np.array(samples, np.int64)
    samples.flags.writeable = False
    if radius is not None:
        radius = np.array(radius, np.float64)
        radius.flags.writeable = False
    return IntervalMDP(tuple(tight_lowers), tuple(tight_uppers), _like(template, nominal),
                       samples, float(delta), method, radius, **support)


def _feasible_point(low: sp.csr_matrix, high: sp.csr_matrix) -> np.ndarray:
    """Per row ``l + (1 − Σl) · (u − l) / Σ(u − l)``: inside every interval, summing to 1."""
    S = high.shape[0]
    rows = np.repeat(np.arange(S), np.diff(high.indptr))
    slack = high.data - low.data
    total_slack = np.bincount(rows, slack, minlength=S)
    missing = 1.0 - np.bincount(rows, low.data, minlength=S)
    share = np.divide(slack, total_slack[rows], out=np.zeros_like(slack),
                      where=total_slack[rows] > 0)
    return low.data + missing[rows] * share


def _random_vertex(low: sp.csr_matrix, high: sp.csr_matrix, rng: np.random.Generator) -> np.ndarray:
    """Per row: the lower bounds, then the remaining mass to the entries in a random order."""
    S = high.shape[0]
    rows = np.repeat(np.arange(S), np.diff(high.indptr))
    order = np.lexsort((rng.random(len(rows)), rows))  # a random order within each row
    slack = (high.data - low.data)[order]
    missing = np.maximum(1.0 - np.bincount(rows, low.data, minlength=S), 0.0)
    before = np.cumsum(slack) - slack  # slack of earlier entries, over all rows
    row_start = np.concatenate([[0.0], np.cumsum(np.bincount(rows, slack, minlength=S))])[:-1]
    given = np.clip(missing[rows[order]] - (before - row_start[rows[order]]), 0.0, slack)
    data = low.data.copy()
    data[order] += given
    return np.minimum(data, high.data)


def _like(template: MDP, matrices: list[sp.csr_matrix]) -> MDP:
    """An MDP with these transitions and the template's valuations, names and initial state."""
    return MDP(matrices, template.valuations, actions=template.actions,
               initial=template.initial, state_names=template.state_names)
