"""Certifying a policy's ``Pr[Φ]`` from roll-outs: Wald's SPRT, a confidence sequence, sample sizes.

Everything here works on a **sampler**: a callable ``sampler(n, rng)`` returning ``n`` Boolean
outcomes, one per independent trajectory (True: the trajectory satisfies Φ), drawing on the
``numpy.random.Generator`` it is given and on nothing else. Adapters build one from

- a policy on a known MDP (:func:`policy_sampler`; roll-outs judged by STL's semantics),
- a Gymnasium environment of the package (:func:`env_sampler`, :mod:`stlverify.envs`),
- a user's own simulator: ``reset`` and ``step`` functions and the formula
  (:func:`simulator_sampler`),
- a function returning one outcome at a time (:func:`batched`).

The three tools:

- :class:`SequentialTest` / :func:`sprt` — Wald's sequential probability ratio test of
  ``H0: Pr ≥ θ`` against ``H1: Pr ≤ θ − ε``. With the default ``bounds="ville"`` the
  thresholds are ``log(1/α)`` and ``log β``; since the likelihood ratio is a non-negative
  martingale under each simple hypothesis, Ville's inequality makes the error probabilities
  *at most* α and β exactly (and, the Bernoulli family having a monotone likelihood ratio, for
  every ``p ≥ θ``, resp. ``p ≤ θ − ε``), whatever the stopping. Wald's classic thresholds
  ``log((1 − β)/α)``, ``log(β/(1 − α))`` (``bounds="wald"``) stop sooner but guarantee only
  ``α/(1 − β)`` and ``β/(1 − α)``.
- :class:`ConfidenceSequence` — intervals ``C_n`` with ``Pr[∃n: p ∉ C_n] ≤ α``, so the user may
  look after every sample and stop whenever they like. It is Robbins' beta-binomial mixture
  martingale: under ``p``, ``M_n(p) = B(a + S_n, b + n − S_n) / (B(a, b) · p^S_n (1−p)^(n−S_n))``
  is a non-negative martingale with ``M_0 = 1``, and ``C_n = {p : M_n(p) < 1/α}`` (Ville).
  Chosen over a stitched Hoeffding boundary because it is exact for Bernoulli outcomes (no
  sub-Gaussian slack, so it is narrow near 0 and 1, where certified probabilities live), has a
  closed form, and its intervals are always inside [0, 1]; the prior is Jeffreys'
  ``Beta(1/2, 1/2)`` by default.
- :func:`hoeffding_sample_size` — the fixed sample size ``n = ⌈ln(2/δ) / (2ε²)⌉`` for which
  ``Pr[|p̂ − p| ≥ ε] ≤ 2·exp(−2nε²) ≤ δ`` (Chernoff–Hoeffding; Okamoto 1958 for the binomial).

Examples
--------
>>> import numpy as np
>>> coin = lambda n, rng: rng.random(n) < 0.9          # a sampler: Pr = 0.9
>>> sprt(coin, threshold=0.8, epsilon=0.1, seed=1).accepted   # "Pr >= 0.8" accepted
True
>>> hoeffding_sample_size(0.01, 0.05)
18445
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import betaln, xlogy

from stlverify.errors import ArgumentError
from stlverify.validation import as_generator, check_count, check_probability

__all__ = [
    "Sampler",
    "SequentialTest",
    "SprtResult",
    "sprt",
    "ConfidenceSequence",
    "SequenceResult",
    "hoeffding_sample_size",
    "batched",
    "policy_sampler",
    "env_sampler",
    "simulator_sampler",
    "draw",
]

#: A sampler: ``sampler(n, rng)`` returns ``n`` Boolean outcomes, shape ``(n,)``.
Sampler = Callable[[int, np.random.Generator], np.ndarray]

#: The SPRT's threshold rules.
BOUNDS = ("ville", "wald")


def draw(sampler: Sampler, n: int, rng: np.random.Generator) -> np.ndarray:
    """Call `sampler` for `n` outcomes and check what it returns.

    Returns
    -------
    ndarray of bool, shape ``(n,)``

    Raises
    ------
    ArgumentError
        If the sampler does not return `n` Boolean (or 0/1) outcomes.

    Examples
    --------
    >>> import numpy as np
    >>> draw(lambda n, rng: np.ones(n, int), 3, np.random.default_rng(0)).tolist()
    [True, True, True]
    """
    outcomes = np.asarray(sampler(n, rng))
    if outcomes.shape != (n,):
        raise ArgumentError(
            f"sampler: expected {n} outcomes of shape ({n},), got shape {outcomes.shape}"
        )
    if outcomes.dtype != bool:
        if outcomes.dtype.kind not in "iuf" or not np.isin(outcomes, (0, 1)).all():
            raise ArgumentError(
                f"sampler: expected Boolean outcomes (or 0/1), got {outcomes[:5].tolist()!r}..."
            )
        outcomes = outcomes.astype(bool)
    return outcomes


# ---------------------------------------------------------------------------------------------
# Wald's SPRT


@dataclass(frozen=True)
class SprtResult:
    """The outcome of one sequential test.

    Attributes
    ----------
    accepted : bool or None
        True: ``Pr ≥ θ`` accepted; False: ``Pr ≤ θ − ε`` accepted (``Pr ≥ θ`` rejected);
        None: undecided after `max_samples`.
    samples : int
        Outcomes used (up to the one that decided).
    successes : int
        Satisfying trajectories among them.
    log_likelihood_ratio : float
        ``Λ = Σ log(f_{θ−ε}(x) / f_θ(x))`` after the last sample used.
    threshold, epsilon, alpha, beta : float
        θ, ε and the error probabilities asked for.
    bounds : {"ville", "wald"}
    """

    accepted: bool | None
    samples: int
    successes: int
    log_likelihood_ratio: float
    threshold: float
    epsilon: float
    alpha: float
    beta: float
    bounds: str


class SequentialTest:
    """Wald's SPRT of ``H0: Pr ≥ θ`` against ``H1: Pr ≤ θ − ε``, on Boolean outcomes.

    Λ, the log-likelihood ratio of ``p1 = θ − ε`` to ``p0 = θ``, grows by ``log(p1/p0)`` per
    success and ``log((1 − p1)/(1 − p0))`` per failure; the test accepts H1 once
    ``Λ ≥ upper`` and H0 once ``Λ ≤ lower``.

    Parameters
    ----------
    threshold : float
        θ, in [0, 1].
    epsilon : float
        The indifference width ε, ``0 < ε ≤ θ``.
    alpha : float
        Bound on ``Pr[reject H0]`` when ``Pr ≥ θ``, in (0, 1).
    beta : float
        Bound on ``Pr[accept H0]`` when ``Pr ≤ θ − ε``, in (0, 1).
    bounds : {"ville", "wald"}
        ``"ville"`` (default): ``upper = log(1/α)``, ``lower = log β``, errors at most α and β
        exactly; ``"wald"``: Wald's approximate ``log((1 − β)/α)`` and ``log(β/(1 − α))``.

    Raises
    ------
    ArgumentError
        For a threshold outside [0, 1], ε outside (0, θ], α or β outside (0, 1).

    Examples
    --------
    >>> import numpy as np
    >>> test = SequentialTest(0.5, 0.2, alpha=0.05, beta=0.05)
    >>> round(test.upper, 4), round(test.lower, 4)
    (2.9957, -2.9957)
    >>> accepted, used = test.decide(np.array([[True] * 20, [False] * 20]))
    >>> accepted.tolist(), used.tolist()        # six successes, or nine failures, decide
    ([1, -1], [6, 9])
    """

    def __init__(
        self,
        threshold: float,
        epsilon: float,
        alpha: float = 0.05,
        beta: float = 0.05,
        bounds: str = "ville",
    ) -> None:
        self.threshold = check_probability(threshold, "threshold")
        epsilon = check_probability(epsilon, "epsilon", low_open=True)
        if epsilon > self.threshold:
            raise ArgumentError(
                f"epsilon: expected a number in (0, threshold] = (0, {self.threshold!r}], "
                f"got {epsilon!r}"
            )
        self.epsilon = epsilon
        self.alpha = check_probability(alpha, "alpha", low_open=True, high_open=True)
        self.beta = check_probability(beta, "beta", low_open=True, high_open=True)
        if bounds not in BOUNDS:
            raise ArgumentError(f"bounds: expected one of {BOUNDS}, got {bounds!r}")
        self.bounds = bounds
        if bounds == "ville":
            self.upper = math.log(1.0 / self.alpha)
            self.lower = math.log(self.beta)
        else:
            self.upper = math.log((1.0 - self.beta) / self.alpha)
            self.lower = math.log(self.beta / (1.0 - self.alpha))
        p0, p1 = self.threshold, self.threshold - self.epsilon
        with np.errstate(divide="ignore"):
            # θ = 1 makes a failure impossible under H0 (+inf); θ = ε a success under H1 (−inf)
            self.success_step = float(np.log(p1) - np.log(p0))
            self.failure_step = float(np.log1p(-p1) - np.log1p(-p0))

    def decide(self, outcomes: Any) -> tuple[np.ndarray, np.ndarray]:
        """Run the test on given outcomes, vectorised over independent runs.

        Parameters
        ----------
        outcomes : array_like of bool, shape ``(..., n)``
            Each row along the last axis is one run's outcomes in order.

        Returns
        -------
        accepted : ndarray of int8, shape ``(...)``
            ``+1`` H0 (``Pr ≥ θ``) accepted, ``−1`` H1 accepted, 0 undecided after n.
        used : ndarray of int64, shape ``(...)``
            Outcomes used: the index of the deciding one plus 1, or n if undecided.
        """
        outcomes = np.asarray(outcomes, dtype=bool)
        n = outcomes.shape[-1]
        steps = np.where(outcomes, self.success_step, self.failure_step)
        with np.errstate(invalid="ignore"):
            path = np.cumsum(steps, axis=-1)  # inf − inf after a decision is never read
            crossed_up = path >= self.upper
            crossed_down = path <= self.lower
        crossed = crossed_up | crossed_down
        any_crossed = crossed.any(axis=-1)
        first = np.where(any_crossed, np.argmax(crossed, axis=-1), n - 1)
        up = np.take_along_axis(crossed_up, first[..., None], axis=-1)[..., 0]
        accepted = np.where(any_crossed, np.where(up, -1, 1), 0).astype(np.int8)
        return accepted, np.where(any_crossed, first + 1, n).astype(np.int64)

    def run(
        self,
        sampler: Sampler,
        seed: object = None,
        max_samples: int = 1_000_000,
        batch: int = 256,
    ) -> SprtResult:
        """Draw outcomes in batches of `batch` until the test decides or `max_samples` are used.

        Outcomes of the last batch after the deciding one are drawn but not used; the result
        is the same as testing one outcome at a time on the same stream.

        Parameters
        ----------
        sampler : Sampler
        seed : None, int, SeedSequence or Generator
            The only source of randomness (:func:`stlverify.validation.as_generator`).
        max_samples : int
            Give up (``accepted=None``) after this many outcomes.
        batch : int
            Outcomes drawn per call of the sampler.

        Returns
        -------
        SprtResult
        """
        rng = as_generator(seed)
        max_samples = check_count(max_samples, "max_samples")
        batch = check_count(batch, "batch")
        llr, used, successes = 0.0, 0, 0
        while used < max_samples:
            size = min(batch, max_samples - used)
            outcomes = draw(sampler, size, rng)
            steps = np.where(outcomes, self.success_step, self.failure_step)
            with np.errstate(invalid="ignore"):
                path = llr + np.cumsum(steps)
            crossed = (path >= self.upper) | (path <= self.lower)
            if crossed.any():
                k = int(np.argmax(crossed))
                successes += int(outcomes[: k + 1].sum())
                final = float(path[k])
                return SprtResult(final < self.upper, used + k + 1, successes, final,
                                  self.threshold, self.epsilon, self.alpha, self.beta,
                                  self.bounds)
            llr = float(path[-1])
            used += size
            successes += int(outcomes.sum())
        return SprtResult(None, used, successes, llr, self.threshold, self.epsilon,
                          self.alpha, self.beta, self.bounds)


def sprt(
    sampler: Sampler,
    threshold: float,
    epsilon: float,
    alpha: float = 0.05,
    beta: float = 0.05,
    *,
    seed: object = None,
    max_samples: int = 1_000_000,
    batch: int = 256,
    bounds: str = "ville",
) -> SprtResult:
    """Wald's SPRT of ``Pr ≥ θ`` against ``Pr ≤ θ − ε`` on roll-outs (see :class:`SequentialTest`).

    Examples
    --------
    >>> coin = lambda n, rng: rng.random(n) < 0.6
    >>> result = sprt(coin, threshold=0.9, epsilon=0.1, seed=3)
    >>> result.accepted, result.samples < 100
    (False, True)
    """
    test = SequentialTest(threshold, epsilon, alpha, beta, bounds)
    return test.run(sampler, seed, max_samples, batch)


# ---------------------------------------------------------------------------------------------
# The confidence sequence


@dataclass(frozen=True)
class SequenceResult:
    """Where a confidence sequence stood when sampling stopped.

    Attributes
    ----------
    low, high : float
        The interval ``C_n``; ``Pr[∃n: p ∉ C_n] ≤ 1 − confidence``.
    successes, samples : int
    confidence : float
        ``1 − α``.
    """

    low: float
    high: float
    successes: int
    samples: int
    confidence: float

    @property
    def width(self) -> float:
        """``high − low``."""
        return self.high - self.low


class ConfidenceSequence:
    """Robbins' beta-binomial mixture confidence sequence for a Bernoulli mean.

    Parameters
    ----------
    alpha : float
        ``Pr[∃n: p ∉ C_n] ≤ α``, in (0, 1).
    prior : (float, float)
        The mixing ``Beta(a, b)``, both positive; Jeffreys' ``(1/2, 1/2)`` by default.

    Examples
    --------
    >>> sequence = ConfidenceSequence(0.05)
    >>> low, high = sequence.interval(90, 100)
    >>> round(float(low), 4), round(float(high), 4)
    (0.7725, 0.9709)
    >>> bool(sequence.contains(0.9, 90, 100)), bool(sequence.contains(0.7, 90, 100))
    (True, False)
    """

    def __init__(self, alpha: float = 0.05, prior: tuple[float, float] = (0.5, 0.5)) -> None:
        self.alpha = check_probability(alpha, "alpha", low_open=True, high_open=True)
        a, b = prior
        for value, what in ((a, "prior a"), (b, "prior b")):
            if isinstance(value, bool) or not isinstance(value, int | float) or not (
                0 < value < math.inf
            ):
                raise ArgumentError(f"{what}: expected a positive finite number, got {value!r}")
        self.prior = (float(a), float(b))

    def log_martingale(self, p: Any, successes: Any, n: Any) -> np.ndarray:
        """``log M_n(p)``, broadcast over `p`, `successes` and `n` (``0 ≤ successes ≤ n``)."""
        a, b = self.prior
        p, s, n = np.broadcast_arrays(
            np.asarray(p, np.float64), np.asarray(successes, np.float64),
            np.asarray(n, np.float64),
        )
        with np.errstate(divide="ignore"):
            likelihood = xlogy(s, p) + xlogy(n - s, 1.0 - p)
        return betaln(a + s, b + n - s) - betaln(a, b) - likelihood

    def contains(self, p: Any, successes: Any, n: Any) -> np.ndarray:
        """Whether ``p ∈ C_n``, i.e. ``M_n(p) < 1/α``, broadcast like :meth:`log_martingale`."""
        return self.log_martingale(p, successes, n) < math.log(1.0 / self.alpha)

    def interval(self, successes: Any, n: Any) -> tuple[np.ndarray, np.ndarray]:
        """The end points of ``C_n``, by vectorised bisection (to about 1e-15).

        ``C_n`` is an interval because ``log`` of the likelihood is concave in p; it contains
        the estimate ``S/n`` (there ``M_n ≤ 1``). With ``n = 0`` it is [0, 1].

        Returns
        -------
        low, high : ndarray of float64, of the broadcast shape of the arguments
        """
        s, n = np.broadcast_arrays(np.asarray(successes, np.float64), np.asarray(n, np.float64))
        centre = np.divide(s, n, out=np.full(s.shape, 0.5), where=n > 0)
        bound = math.log(1.0 / self.alpha)

        def outside(p: np.ndarray) -> np.ndarray:
            return self.log_martingale(p, s, n) >= bound

        def search(end: float) -> np.ndarray:
            far = np.full(s.shape, end)
            # the end itself may be inside (e.g. S = 0 and p = 0)
            inside_end = ~outside(far)
            near, out = centre.copy(), far.copy()
            for _ in range(60):  # halves |near − out| each time: 2^-60 < 1e-15
                middle = 0.5 * (near + out)
                is_out = outside(middle)
                out = np.where(is_out, middle, out)
                near = np.where(is_out, near, middle)
            return np.where(inside_end, far, near)

        return search(0.0), search(1.0)

    def run(
        self,
        sampler: Sampler,
        max_samples: int,
        seed: object = None,
        width: float | None = None,
        batch: int = 256,
    ) -> SequenceResult:
        """Sample until the interval is narrower than `width`, or `max_samples` are used.

        Stopping on the width is allowed: the coverage holds at every n at once.

        Returns
        -------
        SequenceResult
        """
        rng = as_generator(seed)
        max_samples = check_count(max_samples, "max_samples")
        batch = check_count(batch, "batch")
        if width is not None:
            width = check_probability(width, "width", low_open=True)
        used = successes = 0
        low, high = 0.0, 1.0
        while used < max_samples:
            size = min(batch, max_samples - used)
            outcomes = draw(sampler, size, rng)
            counts = successes + np.cumsum(outcomes)
            ns = used + np.arange(1, size + 1)
            if width is None:
                lows, highs = self.interval(counts[-1:], ns[-1:])
                k = size - 1
            else:
                lows, highs = self.interval(counts, ns)
                narrow = highs - lows <= width
                k = int(np.argmax(narrow)) if narrow.any() else size - 1
                lows, highs = lows[k : k + 1], highs[k : k + 1]
            low, high = float(lows[0]), float(highs[0])
            successes, used = int(counts[k]), int(ns[k])
            if width is not None and high - low <= width:
                break
        return SequenceResult(low, high, successes, used, 1.0 - self.alpha)


# ---------------------------------------------------------------------------------------------
# Sample-size planning


def hoeffding_sample_size(epsilon: float, delta: float, two_sided: bool = True) -> int:
    """The smallest n with ``Pr[|p̂ − p| ≥ ε] ≤ δ`` by the Chernoff–Hoeffding (Okamoto) bound.

    ``n = ⌈ln(2/δ) / (2ε²)⌉`` (``ln(1/δ)`` for one side); it holds for every p.

    Parameters
    ----------
    epsilon : float
        Half-width, in (0, 1).
    delta : float
        ``1 − confidence``, in (0, 1).
    two_sided : bool

    Returns
    -------
    int

    Raises
    ------
    ArgumentError
        For ε or δ outside (0, 1).

    Examples
    --------
    >>> hoeffding_sample_size(0.05, 0.05), hoeffding_sample_size(0.05, 0.05, two_sided=False)
    (738, 600)
    """
    epsilon = check_probability(epsilon, "epsilon", low_open=True, high_open=True)
    delta = check_probability(delta, "delta", low_open=True, high_open=True)
    tails = 2.0 if two_sided else 1.0
    n = math.ceil(math.log(tails / delta) / (2.0 * epsilon * epsilon))
    # guard against rounding in the division: the bound must hold at n
    while tails * math.exp(-2.0 * n * epsilon * epsilon) > delta:
        n += 1
    return max(n, 1)


# ---------------------------------------------------------------------------------------------
# Samplers


def batched(outcome: Callable[[np.random.Generator], object]) -> Sampler:
    """A sampler from a function returning one outcome per call.

    Examples
    --------
    >>> import numpy as np
    >>> sampler = batched(lambda rng: rng.random() < 0.5)
    >>> sampler(4, np.random.default_rng(0)).shape
    (4,)
    """

    def sampler(n: int, rng: np.random.Generator) -> np.ndarray:
        return np.fromiter((bool(outcome(rng)) for _ in range(n)), bool, count=n)

    return sampler


def policy_sampler(mdp: Any, formula: Any, policy: Any, initial: int | None = None) -> Sampler:
    """Roll-outs of `policy` on a known MDP, judged by STL's semantics (a test reference).

    Uses :func:`stlverify.learn.rollout.rollout` with the policy's product built once.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
    policy : Policy
        Reading the exact monitor, the flags or a τ-history.
    initial : int, optional

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.solve import max_satisfaction
    >>> world = GridWorld(6, 6)
    >>> best = max_satisfaction(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    >>> sampler = policy_sampler(world, "F[0,6] G[0,1] (x>4 & y>4)", best.policy, best.initial)
    >>> int(sampler(200, np.random.default_rng(0)).sum()) >= 195
    True
    """
    from stlverify.learn.rollout import rollout
    from stlverify.product import FlagMDP, TauMDP, as_decomposition, exact_product

    decomposition = as_decomposition(formula)
    product = {"exact": exact_product, "flags": FlagMDP, "tau": TauMDP}[policy.memory](
        mdp, decomposition
    )

    def sampler(n: int, rng: np.random.Generator) -> np.ndarray:
        result = rollout(mdp, decomposition, policy, n, seed=rng, initial=initial,
                         product=product)
        return np.array(result.satisfied)

    return sampler


def env_sampler(env: Any, policy: Any) -> Sampler:
    """Episodes of a Gymnasium environment of the package (:mod:`stlverify.envs`).

    The outcome of an episode is ``info["satisfied"]`` once it terminates. Each episode
    reseeds the environment with a seed drawn from the sampler's generator, so the outcomes
    depend on that generator only.

    Parameters
    ----------
    env : FlagMDPEnv or TauMDPEnv
    policy : Policy or callable
        A ``"flags"`` policy (for a :class:`~stlverify.envs.FlagMDPEnv`, whose observation is
        the F-MDP state ``s · M + m``) or ``"tau"`` policy (for a TauMDPEnv), stationary or
        time-indexed; or ``policy(observation, info) -> action``.

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.envs import FlagMDPEnv
    >>> from stlverify.mdp.model import MDP
    >>> chain = MDP.from_dense([[[0, 1, 0], [0, 0, 1], [0, 0, 1]]], {"x": [0.0, 1.0, 2.0]},
    ...                        initial=0)
    >>> sampler = env_sampler(FlagMDPEnv(chain, "F[0,2] G[0,0] x > 1.5"), lambda obs, info: 0)
    >>> sampler(3, np.random.default_rng(0)).tolist()
    [True, True, True]
    """
    from stlverify.policy import Policy

    if isinstance(policy, Policy):
        table_policy = policy

        def act(observation: Any, info: Mapping[str, Any]) -> int:
            state = observation["state"] if isinstance(observation, dict) else observation
            t = int(info["t"])
            if not table_policy.stationary and t >= table_policy.actions.shape[0]:
                return 0  # the step at t = T only reads the last window; it does not move
            return int(table_policy.table(t).ravel()[int(state)])

    elif callable(policy):
        act = policy
    else:
        raise ArgumentError(
            f"policy: expected a stlverify Policy or a callable (observation, info) -> action, "
            f"got {type(policy).__name__}"
        )

    def one(rng: np.random.Generator) -> bool:
        observation, info = env.reset(seed=int(rng.integers(2**63 - 1)))
        while True:
            observation, _, terminated, truncated, info = env.step(act(observation, info))
            if terminated or truncated:
                break
        if "satisfied" not in info:
            raise ArgumentError("env: the episode ended without a verdict on the formula")
        return bool(info["satisfied"])

    return batched(one)


def simulator_sampler(
    formula: Any,
    reset: Callable[[np.random.Generator], Any],
    step: Callable[[Any, int, np.random.Generator], Any],
    observe: Callable[[Any], Mapping[str, float]],
) -> Sampler:
    """Trajectories of a user's own simulator, judged by STL's semantics.

    A trajectory is ``x_0 = reset(rng)``, ``x_{t+1} = step(x_t, t, rng)`` for
    ``t = 0 … T − 1`` (the user's policy lives inside `step`), ``T = hrz(Φ)``; its outcome is
    ``satisfies(Φ, signal)``, the signal holding ``observe(x_t)`` (variable name -> value).

    Parameters
    ----------
    formula : Formula or str
        Any bounded STL formula.
    reset, step, observe : callable

    Examples
    --------
    A walk on the integers that steps right with probability 0.7, for ``F[0,3] x >= 2``:

    >>> import numpy as np
    >>> sampler = simulator_sampler("F[0,3] x >= 2", lambda rng: 0,
    ...                             lambda x, t, rng: x + (1 if rng.random() < 0.7 else -1),
    ...                             lambda x: {"x": x})
    >>> outcomes = sampler(2000, np.random.default_rng(0))
    >>> bool(abs(outcomes.mean() - 0.7**2) < 0.03)   # x = 2 by t = 3 iff right, right first
    True
    """
    from stlverify.stl.ast import horizon
    from stlverify.stl.parse import parse
    from stlverify.stl.semantics import satisfies

    if isinstance(formula, str):
        formula = parse(formula)
    T = horizon(formula)

    def one(rng: np.random.Generator) -> bool:
        state = reset(rng)
        observations = [observe(state)]
        for t in range(T):
            state = step(state, t, rng)
            observations.append(observe(state))
        names = observations[0].keys()
        signal = {name: np.array([float(o[name]) for o in observations]) for name in names}
        return satisfies(formula, signal)

    return batched(one)
