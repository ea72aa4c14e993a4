"""Monte-Carlo roll-outs of a policy, judged by STL's semantics, with a binomial interval.

The paper reports every learned policy by its success rate over 500 roll-outs (§5). A roll-out
here simulates ``n`` trajectories ``s_0 … s_T`` (``T = hrz(Φ)``) of a deterministic
:class:`~stlverify.policy.Policy` at once: a loop over the T time steps, each step vectorised
over the trajectories. The policy is fed the memory it reads — the exact monitor's state, the
paper's flags, or the τ-MDP's history — but whether a trajectory satisfies Φ is decided by
:func:`stlverify.stl.semantics.satisfaction_trace` on the trajectory's valuations, never by a
monitor, so a roll-out is an independent check of the exact numbers of
:func:`stlverify.solve.satisfaction_probability`.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import binomtest

from stlverify.budget import MemoryBudget, check_budget
from stlverify.errors import RolloutError, SizeError
from stlverify.mdp.model import MDP
from stlverify.monitors import DEFAULT_MEMORY_BUDGET, ExactMonitor
from stlverify.policy import Policy, PolicyError, check_enabled
from stlverify.product import FlagMDP, Product, TauMDP, as_decomposition, exact_product
from stlverify.product.automaton import AutomatonProduct
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition
from stlverify.stl.semantics import satisfaction_trace
from stlverify.validation import as_generator

__all__ = [
    "INTERVALS",
    "RolloutError",
    "RolloutResult",
    "rollout",
    "sample_trajectory",
    "simulation_bytes",
]

#: Interval methods: Wilson's score interval and Clopper–Pearson's (``"exact"``).
INTERVALS = ("wilson", "exact")

# numpy's and scipy's fixed costs of one simulation, whatever its size
_SIMULATION_FIXED = 64 * 2**10


@dataclass(frozen=True, eq=False)
class RolloutResult:
    """The outcome of ``n`` roll-outs: the success count, its estimate and interval, the data.

    Attributes
    ----------
    successes : int
        Trajectories that satisfy Φ.
    n : int
        Trajectories simulated.
    estimate : float
        ``successes / n``.
    interval : tuple of float
        ``(low, high)``, a two-sided binomial confidence interval for ``Pr^π[s_{0:T} ⊨ Φ]``.
    confidence : float
        Its confidence level, e.g. 0.95.
    method : {"wilson", "exact"}
        Wilson's score interval or Clopper–Pearson's.
    trajectories : ndarray of int64, shape ``(n, T + 1)``
        The visited MDP states, read-only; ``trajectories[:, 0]`` is the initial state.
    satisfied : ndarray of bool, shape ``(n,)``
        Whether each trajectory satisfies Φ, read-only.
    initial : int
        The initial MDP state.
    """

    successes: int
    n: int
    estimate: float
    interval: tuple[float, float]
    confidence: float
    method: str
    trajectories: np.ndarray = field(repr=False)
    satisfied: np.ndarray = field(repr=False)
    initial: int

    @property
    def horizon(self) -> int:
        """T: each trajectory has T + 1 states."""
        return self.trajectories.shape[1] - 1

    def contains(self, probability: float) -> bool:
        """Whether `probability` lies in the closed interval."""
        low, high = self.interval
        return bool(low <= probability <= high)


def rollout(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    policy: Policy,
    n: int = 500,
    seed: int | np.random.Generator | None = None,
    initial: int | None = None,
    confidence: float = 0.95,
    interval: str = "wilson",
    *,
    product: Product | TauMDP | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> RolloutResult:
    """Simulate `n` trajectories of `policy` and estimate ``Pr^π[s_{0:T} ⊨ Φ]``.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment (the policy's memory is built from it); any
        bounded formula for an ``"automaton"`` policy.
    policy : Policy
        Deterministic, stationary or time-indexed, reading the ``"exact"`` monitor, the
        ``"flags"``, the ``"tau"`` history or the compiled monitor (``"automaton"``, fed
        the state of :class:`~stlverify.product.automaton.AutomatonProduct`); its table
        must fit that product.
    n : int, default 500
        Number of trajectories, at least 1.
    seed : int, numpy.random.Generator or None
        The only source of randomness (``np.random.default_rng(seed)``); a Generator passed in
        is advanced.
    initial : int, optional
        The initial MDP state; defaults to ``mdp.initial``.
    confidence : float, default 0.95
        The interval's confidence level, strictly between 0 and 1.
    interval : {"wilson", "exact"}
        Wilson's score interval, or Clopper–Pearson's exact one (``"clopper-pearson"`` is
        accepted too), both from :meth:`scipy.stats.binomtest(...).proportion_ci`.
    product : Product, TauMDP or AutomatonProduct, optional
        The product whose memory the policy reads — :func:`~stlverify.product.exact_product`,
        :class:`~stlverify.product.FlagMDP`, :class:`~stlverify.product.TauMDP` or
        :class:`~stlverify.product.automaton.AutomatonProduct` of the same `mdp` and
        `formula` — if already built; it is built otherwise. Worth passing for
        repeated roll-outs on large τ-MDPs.
    memory_budget : int, optional
        Bytes the product (built or given) and the simulation may take together (default
        4 GiB): the trajectories, the signals laid end to end and STL's evaluation of them,
        about ``n · (T + 1) · (24 + 16 · variables + 2 · nodes of Φ)`` bytes.

    Returns
    -------
    RolloutResult

    Raises
    ------
    RolloutError
        If `n` is not a positive integer, `confidence` is not in (0, 1), `interval` is unknown,
        `seed` is not a seed, or `product` does not match the policy's memory, `mdp` or
        `formula`.
    PolicyError
        If `policy` is not a :class:`~stlverify.policy.Policy` or its table does not fit the
        product (wrong memory for the shape, too few time layers, actions out of range), or it
        takes an action a sampled state does not offer, naming ``(t, state, action)``.
    ModelError
        For a bad initial state, or a formula reading variables the model lacks.
    FragmentError
        If `formula` is outside the fragment and `policy` is no ``"automaton"`` policy.
    SizeError
        Before simulating, if the product and the trajectories would not fit `memory_budget`.

    Notes
    -----
    At each step ``t = 0 … T − 1`` the actions are ``policy.table(t)`` read at every
    trajectory's (state, memory), and the next states are drawn by :meth:`MDP.step`: inverse-CDF
    sampling on the CSR rows, one uniform per trajectory, ``rng.random(n)`` per step. The memory
    is then advanced: a monitor state by ``next_monitor[class_of[s_t], m_t]`` (it summarises the
    states before the current one), a τ-history by the move to ``s_{t+1}``.

    Satisfaction is judged on the valuations alone: the n trajectories' signals are laid end to
    end and :func:`~stlverify.stl.semantics.satisfaction_trace` is read at every (T + 1)-th
    time, where each trajectory starts — which is ``satisfies(Φ, signal_of_trajectory)`` for all
    of them in one vectorised call.

    Examples
    --------
    Case study 1 of the paper, with the optimal policy of Problem 1:

    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.solve import max_satisfaction
    >>> world = GridWorld(6, 6)
    >>> spec = "F[0,6] G[0,1] (x>4 & y>4)"
    >>> best = max_satisfaction(world, spec, world.cell_of(1.5, 1.5))
    >>> result = rollout(world, spec, best.policy, n=500, seed=1, initial=best.initial)
    >>> result.n, result.trajectories.shape, result.method
    (500, (500, 8), 'wilson')
    >>> result.contains(best.probability)
    True

    Any bounded formula, with an ``"automaton"`` policy (here the optimum of
    :func:`~stlverify.solve.backward.max_probability`):

    >>> from stlverify.solve.backward import max_probability
    >>> until = "F[0,5] (x>1 U[0,2] y>2)"
    >>> best_until = max_probability(world, until, 0)
    >>> rollout(world, until, best_until.policy, n=500, seed=1, initial=0).contains(
    ...     best_until.probability)
    True

    Clopper–Pearson's interval is never empty, even when every trajectory succeeds:

    >>> exact = rollout(world, spec, best.policy, n=20, seed=2, initial=7, interval="exact")
    >>> exact.successes, exact.interval[1]
    (20, 1.0)
    """
    if isinstance(policy, Policy) and policy.memory == "automaton":
        # any bounded formula: the policy reads the compiled monitor
        decomposition = None
        phi = _as_formula(formula)
    else:
        decomposition = as_decomposition(formula)
        phi = decomposition.formula
    n = _check_count(n)
    confidence = _check_confidence(confidence)
    method = _check_interval(interval)
    rng = _generator(seed)
    if decomposition is None:
        trajectories = _simulate_automaton(
            mdp, phi, policy, n, rng, initial, product, memory_budget
        )
    else:
        trajectories = _simulate(
            mdp, decomposition, policy, n, rng, initial, product, memory_budget
        )
    satisfied = _judge(mdp, phi, trajectories)
    successes = int(np.count_nonzero(satisfied))
    ci = binomtest(successes, n).proportion_ci(confidence_level=confidence, method=method)
    trajectories.setflags(write=False)
    satisfied.setflags(write=False)
    return RolloutResult(
        successes=successes,
        n=n,
        estimate=successes / n,
        interval=(float(ci.low), float(ci.high)),
        confidence=confidence,
        method=method,
        trajectories=trajectories,
        satisfied=satisfied,
        initial=int(trajectories[0, 0]),
    )


def sample_trajectory(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    policy: Policy,
    seed: int | np.random.Generator | None = None,
    initial: int | None = None,
    *,
    satisfied: bool | None = None,
    max_tries: int = 10_000,
    product: Product | TauMDP | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> np.ndarray:
    """One trajectory ``s_0 … s_T`` of `policy`, e.g. to draw in a figure.

    Parameters
    ----------
    mdp, formula, policy, seed, initial, product, memory_budget
        As for :func:`rollout` (trajectories are sampled 256 at a time).
    satisfied : bool, optional
        If given, the first sampled trajectory whose verdict on Φ is this one (the paper's
        Fig. 2c–e show satisfying ones).
    max_tries : int, default 10000
        How many trajectories to sample at most when looking for one with that verdict.

    Returns
    -------
    ndarray of int64, shape ``(T + 1,)``
        The visited MDP states.

    Raises
    ------
    RolloutError
        If no trajectory with the verdict asked for turns up in `max_tries` samples, or as for
        :func:`rollout`.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.solve import max_satisfaction
    >>> world = GridWorld(6, 6)
    >>> spec = "F[0,6] G[0,1] (x>4 & y>4)"
    >>> best = max_satisfaction(world, spec, world.cell_of(1.5, 1.5))
    >>> path = sample_trajectory(world, spec, best.policy, seed=0, initial=7, satisfied=True)
    >>> path.shape, int(path[0]), world.coordinates(int(path[-1]))[0] >= 4
    ((8,), 7, True)
    """
    decomposition = as_decomposition(formula)
    rng = _generator(seed)
    if satisfied is None:
        trajectories = _simulate(
            mdp, decomposition, policy, 1, rng, initial, product, memory_budget
        )
        return trajectories[0]
    max_tries = _check_count(max_tries, "max_tries")
    if not isinstance(satisfied, bool | np.bool_):
        raise RolloutError(f"satisfied: expected True, False or None, got {satisfied!r}")
    tried = 0
    while tried < max_tries:
        batch = min(256, max_tries - tried)
        trajectories = _simulate(
            mdp, decomposition, policy, batch, rng, initial, product, memory_budget
        )
        verdicts = _judge(mdp, decomposition.formula, trajectories)
        hits = np.flatnonzero(verdicts == bool(satisfied))
        if hits.size:
            return trajectories[hits[0]]
        tried += batch
    verdict = "satisfies" if satisfied else "violates"
    raise RolloutError(
        f"no trajectory that {verdict} {decomposition.formula} in {max_tries} samples"
    )


# ---------------------------------------------------------------------------------------------
# Simulation


def _simulate(
    mdp: MDP,
    decomposition: Decomposition,
    policy: Policy,
    n: int,
    rng: np.random.Generator,
    initial: int | None,
    product: Product | TauMDP | None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> np.ndarray:
    """``(n, T + 1)`` states of `n` trajectories: a loop over time, vectorised over them.

    Reserves, on top of the product's bytes, what the simulation and :func:`_judge` allocate.
    """
    if not isinstance(policy, Policy):
        raise PolicyError(
            f"policy: expected a stlverify.policy.Policy, got {type(policy).__name__}"
        )
    if not isinstance(mdp, MDP):
        raise RolloutError(f"mdp: expected a stlverify MDP, got {type(mdp).__name__}")
    T = decomposition.T
    memory_budget = check_budget(memory_budget)
    needed = simulation_bytes(decomposition, n)
    if product is None and needed > memory_budget:  # before building a product for nothing
        raise SizeError(f"{n} trajectories of {T + 1} states", needed, memory_budget)
    memory = _memory_for(mdp, decomposition, policy, product, memory_budget)
    budget = MemoryBudget(memory_budget, used=getattr(memory, "memory_bytes", 0))
    budget.reserve(needed, f"{n} trajectories of {T + 1} states")
    states = np.empty((n, T + 1), np.int64)
    if isinstance(memory, TauMDP):
        histories = np.full(n, memory.initial_state(initial), np.int64)
        states[:, 0] = memory.last[histories[0]]
        for t in range(T):
            actions = policy.table(t)[histories]
            check_enabled(mdp, t, states[:, t], actions, policy.memory)
            states[:, t + 1] = mdp.step(states[:, t], actions, rng)
            histories = _next_histories(memory, histories, states[:, t + 1])
        return states
    s0, m0 = memory.decode(memory.initial_state(initial))
    monitor = np.full(n, int(m0), np.int64)
    states[:, 0] = int(s0)
    class_of = memory.labelling.class_of
    for t in range(T):
        here = states[:, t]
        actions = policy.table(t)[here, monitor]
        check_enabled(mdp, t, here, actions, policy.memory)
        states[:, t + 1] = mdp.step(here, actions, rng)
        monitor = memory.next_monitor[class_of[here], monitor]
    return states


def simulation_bytes(formula: Formula | Decomposition | str, n: int) -> int:
    """Bytes :func:`rollout` allocates for `n` trajectories of Φ, besides the product.

    Per visited state: the trajectory's int64 entry, each variable's signal laid end to end
    and its checked copy, and the Boolean arrays of STL's evaluation (a few per node of Φ); per
    trajectory, one step's temporaries. Measured with tracemalloc (~43 B a visited state for
    the paper's formulas) and rounded up.

    Examples
    --------
    >>> simulation_bytes("F[0,6] G[0,1] (x>4 & y>4)", 1000) < 1000 * 8 * 100
    True
    """
    decomposition = as_decomposition(formula)
    return _simulation_bytes(decomposition.formula, decomposition.T, n)


def _simulation_bytes(formula: Formula, T: int, n: int) -> int:
    visited = n * (T + 1)
    nodes = sum(1 for _ in formula.walk())
    variables = len(formula.variables())
    return visited * (24 + 16 * variables + 2 * nodes) + n * 128 + _SIMULATION_FIXED


def _as_formula(formula: Formula | Decomposition | str) -> Formula:
    if isinstance(formula, Decomposition):
        return formula.formula
    if isinstance(formula, str):
        from stlverify.stl.parse import parse

        return parse(formula)
    if not isinstance(formula, Formula):
        raise RolloutError(f"formula: expected a Formula or its text, got {formula!r}")
    return formula


def _simulate_automaton(
    mdp: MDP,
    formula: Formula,
    policy: Policy,
    n: int,
    rng: np.random.Generator,
    initial: int | None,
    product: AutomatonProduct | None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> np.ndarray:
    """:func:`_simulate` for an ``"automaton"`` policy of any bounded formula.

    The policy is fed the compiled monitor's state after ``s_0 … s_{t−1}``
    (:class:`~stlverify.product.automaton.AutomatonProduct`), advanced by
    ``next[m_t, class_of[s_t]]``; the steps and draws are :func:`_simulate`'s.
    """
    if not isinstance(mdp, MDP):
        raise RolloutError(f"mdp: expected a stlverify MDP, got {type(mdp).__name__}")
    T = formula.horizon
    memory_budget = check_budget(memory_budget)
    needed = _simulation_bytes(formula, T, n)
    if product is None:
        if needed > memory_budget:  # before building a product for nothing
            raise SizeError(f"{n} trajectories of {T + 1} states", needed, memory_budget)
        product = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    else:
        if not isinstance(product, AutomatonProduct):
            raise RolloutError(
                f"product: an automaton policy reads an AutomatonProduct, got {product!r}"
            )
        if product.mdp is not mdp and product.mdp != mdp:
            raise RolloutError("product: built on another MDP than the one given")
        if product.formula != formula:
            raise RolloutError(f"product: built for {product.formula}, not for {formula}")
    policy.check(mdp.n_actions, product.shape, T)
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    budget.reserve(needed, f"{n} trajectories of {T + 1} states")
    states = np.empty((n, T + 1), np.int64)
    s0, m0 = product.decode(product.initial_state(initial))
    monitor = np.full(n, int(m0), np.int64)
    states[:, 0] = int(s0)
    for t in range(T):
        here = states[:, t]
        actions = policy.table(t)[here, monitor]
        states[:, t + 1] = mdp.step(here, actions, rng)
        monitor = product.after_reading(here, monitor)
    return states


def _memory_for(
    mdp: MDP,
    decomposition: Decomposition,
    policy: Policy,
    product: Product | TauMDP | None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> Product | TauMDP:
    """The product whose memory `policy` reads, built or checked; the policy checked on it."""
    if product is None:
        if policy.memory == "tau":
            product = TauMDP(mdp, decomposition, memory_budget)
        elif policy.memory == "flags":
            product = FlagMDP(mdp, decomposition, memory_budget)
        else:
            product = exact_product(mdp, decomposition, memory_budget)
    else:
        expected = {
            "tau": (TauMDP, "a TauMDP"),
            "flags": (FlagMDP, "a FlagMDP"),
            "exact": (Product, "exact_product(mdp, formula)"),
        }[policy.memory]
        kind_fits = isinstance(product, expected[0]) and (
            policy.memory != "exact" or isinstance(product.monitor, ExactMonitor)
        )
        if not kind_fits:
            raise RolloutError(
                f"product: a {policy.memory} policy reads {expected[1]}, got {product!r}"
            )
        if product.mdp is not mdp and product.mdp != mdp:
            raise RolloutError("product: built on another MDP than the one given")
        if product.decomposition.formula != decomposition.formula:
            raise RolloutError(
                f"product: built for {product.decomposition.formula}, not for "
                f"{decomposition.formula}"
            )
    shape = (product.n_states,) if isinstance(product, TauMDP) else product.shape
    policy.check(mdp.n_actions, shape, decomposition.T)
    return product


def _next_histories(tau: TauMDP, histories: np.ndarray, next_states: np.ndarray) -> np.ndarray:
    """The history after moving to `next_states`, for every trajectory at once.

    The moves of history h are ``targets[indptr[h] : indptr[h + 1]]`` of
    :meth:`TauMDP.successors`, sorted by the state moved to, so one vectorised binary search
    over those segments finds each trajectory's move.
    """
    indptr, targets = tau.successors()
    low = indptr[histories].astype(np.int64)
    high = indptr[histories + 1].astype(np.int64) - 1
    last = tau.last
    while True:
        open_ = low < high
        if not open_.any():
            break
        middle = (low + high) // 2
        right = last[targets[middle]] < next_states
        low = np.where(open_ & right, middle + 1, low)
        high = np.where(open_ & ~right, middle, high)
    found = targets[low]
    # the MDP only moves along its adjacency, whose every edge is a history move
    assert np.array_equal(last[found], next_states), "a sampled move is not a history move"
    return found


# ---------------------------------------------------------------------------------------------
# Judging


def _judge(mdp: MDP, formula: Formula, trajectories: np.ndarray) -> np.ndarray:
    """``satisfies(Φ, signal of trajectory i)`` for every row, by STL's semantics alone."""
    n, length = trajectories.shape
    visited = trajectories.ravel()
    signal = {name: mdp.signal[name][visited] for name in formula.variables()}
    if not signal:  # a formula reading no variable (e.g. constants only) still needs a length
        signal = {"_": np.zeros(visited.size)}
    # Trajectories end to end: time i·(T+1) of the long signal reads exactly trajectory i.
    verdicts = satisfaction_trace(formula, signal)[::length]
    assert verdicts.shape == (n,)
    return np.ascontiguousarray(verdicts, dtype=bool)


# ---------------------------------------------------------------------------------------------
# Input checking


def _check_count(value: object, what: str = "n") -> int:
    if (
        isinstance(value, bool | np.bool_)
        or not isinstance(value, numbers.Integral)
        or value < 1
    ):
        raise RolloutError(f"{what}: expected a positive number of trajectories, got {value!r}")
    return int(value)


def _check_confidence(value: object) -> float:
    if (
        isinstance(value, bool | np.bool_)
        or not isinstance(value, numbers.Real)
        or not 0 < value < 1
    ):
        raise RolloutError(f"confidence: expected a level strictly between 0 and 1, got {value!r}")
    return float(value)


def _check_interval(value: object) -> str:
    if value == "clopper-pearson":
        return "exact"
    if value not in INTERVALS:
        raise RolloutError(
            f"interval: expected 'wilson' or 'exact' (Clopper-Pearson), got {value!r}"
        )
    return str(value)


def _generator(seed: object) -> np.random.Generator:
    return as_generator(seed, error=RolloutError)  # the one seed rule (stlverify.validation)