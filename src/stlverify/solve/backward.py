"""Finite-horizon backward induction: max and min Pr[Φ], max expected reward, exact evaluation.

All three run on implicit products (docs/semantics.md, "Implicit product"), one ``(S, M)``
value layer per time step, ``t = T, T − 1, …, 0``:

- **Problem 1** — ``max_π Pr^π[s_{0:T} ⊨ Φ]`` on MDP × exact monitor × {undecided, decided}
  × time. "Decided" needs no array of its own: a decided trajectory's value is 1 (Φ already
  holds) or 0 (Φ already fails), so at each window time the layer is overwritten there.
  For ``Φ = F[a,b] φ`` a satisfied window accepts; for ``G[a,b] φ`` an unsatisfied one rejects;
  at ``t = T`` the last window decides.
- **Problem 3** — ``max_π E^π[Σ_t r_t]`` on the F-MDP, ``r_t = e^{β·sat_t}`` (outer F) or
  ``−e^{−β·sat_t}`` (outer G) at window times. Since ``sat`` is Boolean,
  ``e^{β·sat} = 1 + (e^β − 1)·sat`` and ``−e^{−β·sat} = −1 + (1 − e^{−β})·sat``: the objective is
  an increasing affine function of the expected number of satisfied windows, which is what
  is computed (no overflow for any β; optimal policies do not depend on β).
- **Exact evaluation** of a given policy — stationary or time-indexed, reading the exact
  monitor, the flags (judged on MDP × flags × exact monitor) or the τ-MDP history.
- **Any bounded formula** (docs/semantics.md, "Beyond the fragment"): ``max_π`` (or ``min_π``)
  ``Pr^π[s_{0:T} ⊨ Φ]`` on MDP × compiled monitor
  (:class:`~stlverify.product.automaton.AutomatonProduct`; :func:`satisfaction`,
  :func:`max_probability`, :func:`min_probability`, :func:`solve_probability`), and the exact
  value of an ``"automaton"`` policy (:func:`evaluate_probability`,
  :func:`probability_of_policy`). The compiled monitor summarises a prefix exactly, so the
  optimum is Markov in MDP state × monitor state × time:

      ``V_t(s, m) = [verdict[next[m, ℓ(s)]] = ACCEPTED]`` where that verdict is decided,
      ``V_t(s, m) = max_a Σ_s' P_a(s, s') · V_{t+1}(s', next[m, ℓ(s)])`` elsewhere.

Every one of them is posed here and answered by the one backward engine,
:mod:`stlverify.solve.reachable`, over the ``(t, s, m)`` the start reaches with Φ open (each
layer of a compiled monitor holding only the monitor states open and reachable at its time,
:class:`~stlverify.product.layers.AutomatonLayers`, so ``F[0,k] p`` costs O(k · reached
states)), or over every product state with ``every_state=True``. Policies are kept on the
states solved (:class:`~stlverify.solve.reachable.ReachablePolicy`): an ``"automaton"``
policy, at time t in MDP state s with the compiled monitor in state m after reading
``s_0 … s_{t−1}``, takes ``actions_at(t, s, m)``; a state not reached gets its first enabled
action; the dense ``(T, S, M)`` table (``policy.actions``) is built only when asked for. On the
paper's fragment the compiled monitor's values are those of the exact counter monitor; the
tests hold them equal.

Examples
--------
>>> from stlverify.mdp.gridworld import GridWorld
>>> world = GridWorld(6, 6)
>>> best = satisfaction(world, "G[0,10] (x > 1 -> F[0,3] y > 2)", world.cell_of(1.5, 1.5))
>>> round(best.probability, 6), best.monitor_states, best.policy.memory
(0.999987, 40, 'automaton')
"""

from __future__ import annotations

import time

import numpy as np

from stlverify.budget import MemoryBudget
from stlverify.errors import StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.monitors import DEFAULT_MEMORY_BUDGET, ExactMonitor, JointMonitor
from stlverify.policy import Memory, Policy, check_enabled, first_enabled_table
from stlverify.product import FlagMDP, Product, TauMDP, exact_product
from stlverify.product.automaton import AutomatonProduct
from stlverify.product.layers import JointLayers
from stlverify.solve.objective import (
    RewardResult,
    SatisfactionResult,
    check_beta,
    decide,
    reward_of_count,
    undecided,
)
from stlverify.solve.qualitative import settled_rows
from stlverify.solve.reachable import (
    EvaluationCache,
    reachable_evaluation,
    reachable_reward,
    reachable_satisfaction,
)
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition, as_decomposition

__all__ = [
    "RewardResult",
    "SatisfactionResult",
    "check_beta",
    "decide",
    "evaluate_probability",
    "evaluate_satisfaction",
    "max_expected_reward",
    "max_probability",
    "max_satisfaction",
    "min_probability",
    "min_satisfaction",
    "probability_of_policy",
    "reward_of_count",
    "satisfaction",
    "satisfaction_probability",
    "solve_probability",
    "solve_reward",
    "solve_satisfaction",
]


def solve_satisfaction(
    product: Product,
    initial: int | None = None,
    maximise: bool = True,
    every_state: bool = False,
    memory_budget: int | None = None,
) -> SatisfactionResult:
    """Problem 1 by backward induction on an already built MDP × exact monitor.

    What :func:`max_satisfaction` and :func:`min_satisfaction` run after building the product;
    call it directly to solve several problems (initial states, max and min) on one product.

    Parameters
    ----------
    product : stlverify.product.Product
        MDP × exact monitor (:func:`~stlverify.product.exact_product`).
    initial : int, optional
        The initial MDP state; defaults to ``product.mdp.initial``.
    maximise : bool
        ``max_π`` (default) or ``min_π``.
    every_state : bool
        As for :func:`max_satisfaction`.
    memory_budget : int, optional
        Bytes the policy table and the value arrays may take; the product's by default.

    Returns
    -------
    SatisfactionResult

    Raises
    ------
    ModelError
        For a bad initial state.
    SizeError
        If the computation would exceed the memory budget.

    Notes
    -----
    One backward engine (:func:`stlverify.solve.reachable.reachable_satisfaction`): without
    `every_state` the work and the memory follow the product states the initial state
    reaches with Φ undecided; with it, every product state of every layer, and the result
    keeps the ``(S, M)`` values at t = 0. The policy is kept on the states solved
    (:class:`~stlverify.solve.reachable.ReachablePolicy`); its dense ``(T, S, M)`` table is
    built only when ``policy.actions`` is asked for.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> product = exact_product(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> best = solve_satisfaction(product, world.cell_of(1.5, 1.5))
    >>> worst = solve_satisfaction(product, world.cell_of(1.5, 1.5), maximise=False)
    >>> round(best.probability, 6), worst.probability
    (0.999887, 0.0)
    """
    if memory_budget is None:
        memory_budget = product.memory_budget
    start = time.perf_counter()
    decomposition = product.decomposition
    T = decomposition.T
    S, M = product.shape
    s0 = product.initial_state(initial)
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    # docs/semantics.md, "Implicit product": the one engine, over the (t, s, m) the start
    # reaches undecided, or over every product state of every layer
    reached = reachable_satisfaction(product, s0, maximise, budget, every_state=every_state)
    policy = reached.policy(product.shape)
    if every_state:
        values = np.clip(reached.initial_values(product.shape), 0.0, 1.0)
        return SatisfactionResult.of_values(
            product, s0, values, maximise, policy, T, "backward",
            time.perf_counter() - start, budget.peak,
        )
    return SatisfactionResult.of_probability(
        product, s0, float(np.clip(reached.value, 0.0, 1.0)), maximise, policy, T, "backward",
        time.perf_counter() - start, budget.peak, reachable_states=reached.reachable_states,
    )


def max_satisfaction(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    initial: int | None = None,
    method: str = "backward",
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
    every_state: bool = False,
) -> SatisfactionResult:
    """Problem 1, exactly: ``max_π Pr^π[s_{0:T} ⊨ Φ]`` over all (history-dependent) policies.

    Its optimum is Markov in MDP × exact monitor × time (docs/semantics.md, "Problems 1 and
    3"), where it is computed by backward induction (:func:`solve_satisfaction`), or as a linear
    program with ``method="lp"``.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    initial : int, optional
        The initial MDP state; defaults to ``mdp.initial``.
    method : {"backward", "lp"}
    memory_budget : int, optional
        Bytes the product and the policy table may take (default 4 GiB).
    every_state : bool
        Compute the optimum from every product state (``result.values``), not only the
        states the initial one reaches with Φ undecided; those are all the answer needs, and
        on large models far fewer. Without it, ``values`` is NaN where nothing was computed.

    Returns
    -------
    SatisfactionResult

    Raises
    ------
    FragmentError
        If `formula` is outside the fragment.
    ModelError
        For a bad initial state or a formula reading variables the model lacks.
    SizeError
        If the product or the policy table would exceed the memory budget.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> result = max_satisfaction(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    >>> round(result.probability, 6), result.product_states
    (0.999887, 72)
    """
    if method == "lp":
        from stlverify.solve.lp import max_satisfaction_lp

        if every_state:
            raise StlVerifyError(
                "every_state=True needs method='backward': the LP is posed on the states the "
                "initial state reaches"
            )
        return max_satisfaction_lp(mdp, formula, initial, memory_budget=memory_budget)
    if method != "backward":
        raise StlVerifyError(f"method: expected 'backward' or 'lp', got {method!r}")
    product = exact_product(mdp, formula, memory_budget)
    return solve_satisfaction(product, initial, True, every_state, memory_budget)


def min_satisfaction(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    initial: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
    every_state: bool = False,
) -> SatisfactionResult:
    """``min_π Pr^π[s_{0:T} ⊨ Φ]``, by backward induction (see :func:`max_satisfaction`).

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> min_satisfaction(world, "F[0,6] G[0,1] (x>4 & y>4)", 0).probability   # stay put
    0.0
    """
    product = exact_product(mdp, formula, memory_budget)
    return solve_satisfaction(product, initial, False, every_state, memory_budget)


def max_expected_reward(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    beta: float = 1.0,
    initial: int | None = None,
    action_sets: bool = False,
    tie_tolerance: float = 1e-12,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> RewardResult:
    """Problem 3, exactly: ``max_π E^π[Σ_t r_t]`` on the F-MDP, optimal over time-indexed policies.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    beta : float
        The log-sum-exp constant β > 0; it scales the reported reward, not the policy.
    initial : int, optional
        Defaults to ``mdp.initial``.
    action_sets : bool
        Also return every optimal action per state and time (``(T, S, M, A)`` booleans).
    tie_tolerance : float
        Actions within ``tie_tolerance · max(1, |best|)`` of the best count as optimal.
    memory_budget : int, optional

    Returns
    -------
    RewardResult

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> spec = "F[0,6] G[0,1] (x>4 & y>4)"
    >>> result = max_expected_reward(world, spec, beta=50, initial=world.cell_of(1.5, 1.5))
    >>> result.n_windows, round(result.expected_count, 6)
    (7, 3.781479)
    """
    check_beta(beta)  # before building anything
    product = FlagMDP(mdp, formula, memory_budget)
    return solve_reward(product, beta, initial, action_sets, tie_tolerance, memory_budget)


def solve_reward(
    product: FlagMDP,
    beta: float = 1.0,
    initial: int | None = None,
    action_sets: bool = False,
    tie_tolerance: float = 1e-12,
    memory_budget: int | None = None,
    every_state: bool = False,
) -> RewardResult:
    """Problem 3 by backward induction on an already built F-MDP (see :func:`max_expected_reward`).

    Parameters
    ----------
    product : FlagMDP
    beta, initial, action_sets, tie_tolerance
        As for :func:`max_expected_reward`.
    memory_budget : int, optional
        Bytes the policy table, the action sets and the value arrays may take; the product's
        by default.
    every_state : bool
        Solve every F-MDP state of every layer (and keep their values) instead of only those
        the initial state reaches (:func:`stlverify.solve.reachable.reachable_reward`); the
        action sets need every state.

    Returns
    -------
    RewardResult

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> flags = FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> corner = solve_reward(flags, 50, 35)      # in the goal already: every window holds
    >>> corner.expected_count, corner.n_windows
    (7.0, 7)
    """
    beta = check_beta(beta)
    if memory_budget is None:
        memory_budget = product.memory_budget
    start = time.perf_counter()
    decomposition = product.decomposition
    T = decomposition.T
    S, M = product.shape
    A = product.n_actions
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    if not (every_state or action_sets):
        # docs/semantics.md, "Implicit product": only the (t, s, m) the start reaches
        s0 = product.initial_state(initial)
        reached = reachable_reward(product, s0, budget)
        return RewardResult.of_count(
            product, s0, reached.value, beta, reached.policy(product.shape, Memory.FLAGS), None,
            None, time.perf_counter() - start, budget.peak,
        )
    budget.reserve(T * S * M * 2, f"the optimal policy's table ({T} x {S * M} actions)")
    if action_sets:
        # the action sets, and per step every action's Q-values with their comparisons
        budget.reserve(T * S * M * A + S * M * A * (8 + 1 + 1) + S * M * 8 * 3,
                       "the optimal action sets")
    # the reward, two value layers, and one backup of every row
    budget.reserve(S * M * 8 * 3 + product.backup_bytes(S) + product.kernel_bytes(),
                   f"backward induction over {S * M} F-MDP states")
    s0 = product.initial_state(initial)
    windows = decomposition.window_times
    reward = product.sat.astype(np.float64)
    values = reward if T in windows else np.zeros(product.shape)
    actions = np.zeros((T, *product.shape), np.int16)
    optimal = np.zeros((T, *product.shape, product.n_actions), bool) if action_sets else None
    for t in range(T - 1, -1, -1):
        if action_sets:
            q = product.q_values(values, disabled=-np.inf)  # disabled actions never optimal
            best = q.max(axis=0)
            actions[t] = q.argmax(axis=0)
            slack = tie_tolerance * np.maximum(1.0, np.abs(best))
            optimal[t] = np.moveaxis(q >= best - slack, 0, -1)
        else:
            best, actions[t] = product.backup(values)
        values = best + reward if t in windows else best
    S0, M0 = product.decode(s0)
    return RewardResult.of_count(
        product, s0, float(values[S0, M0]), beta, actions, values, optimal,
        time.perf_counter() - start, budget.peak,
    )


def satisfaction_probability(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    policy: Policy,
    initial: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> float:
    """The exact ``Pr^π[s_{0:T} ⊨ Φ]`` of a deterministic policy.

    A flag policy is judged on MDP × flags × exact monitor (the flags alone when the formula
    is aligned), so a misaligned formula's flag policy is measured against the true Φ; a τ
    policy on the τ-MDP, whose histories decide every window exactly.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
    policy : Policy
        Stationary or time-indexed, reading the ``"exact"`` monitor, the ``"flags"`` or the
        ``"tau"`` history.
    initial : int, optional
        Defaults to ``mdp.initial``.
    memory_budget : int, optional

    Returns
    -------
    float

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> spec = "F[0,6] G[0,1] (x>4 & y>4)"
    >>> best = max_satisfaction(world, spec, world.cell_of(1.5, 1.5))
    >>> value = satisfaction_probability(world, spec, best.policy, world.cell_of(1.5, 1.5))
    >>> abs(value - best.probability) < 1e-12
    True
    """
    if not isinstance(policy, Policy):
        raise StlVerifyError(
            f"policy: expected a stlverify.policy.Policy, got {type(policy).__name__}"
        )
    decomposition = as_decomposition(formula)
    if policy.memory == "tau":
        product = TauMDP(mdp, decomposition, memory_budget)
    elif policy.memory == "exact":
        product = exact_product(mdp, decomposition, memory_budget)
    else:
        product = FlagMDP(mdp, decomposition, memory_budget)
    return evaluate_satisfaction(product, policy, initial)


def evaluate_satisfaction(
    product: Product | TauMDP,
    policy: Policy,
    initial: int | None = None,
    *,
    judged: Product | None = None,
    cache: EvaluationCache | None = None,
) -> float:
    """The exact ``Pr^π[s_{0:T} ⊨ Φ]`` of a deterministic policy, on the product it reads.

    What :func:`satisfaction_probability` runs after building the product; call it directly
    to judge many policies on one product.

    Parameters
    ----------
    product : Product, FlagMDP or TauMDP
        The product whose memory `policy` reads: MDP × exact monitor
        (:func:`~stlverify.product.exact_product`) for an ``"exact"`` policy, the F-MDP for
        ``"flags"`` (judged on :meth:`FlagMDP.judged`), the τ-MDP for ``"tau"``.
    policy : Policy
    initial : int, optional
        Defaults to ``product.mdp.initial``.
    judged : Product, optional
        For a ``"flags"`` policy: the F-MDP's MDP × flags × exact monitor, if built already
        (``product.judged()`` otherwise).
    cache : EvaluationCache, optional
        Keeps the forward exploration for the next policy on this product and start
        (:class:`~stlverify.solve.reachable.EvaluationCache`); the value is the same to the bit.

    Returns
    -------
    float

    Raises
    ------
    StlVerifyError
        If `policy` is no Policy or reads another memory than `product` has, or `judged` is
        not a judge of `product`.
    PolicyError
        If its table does not fit the product (from :meth:`Policy.check`).

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> product = exact_product(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> best = solve_satisfaction(product, world.cell_of(1.5, 1.5))
    >>> round(evaluate_satisfaction(product, best.policy, world.cell_of(1.5, 1.5)), 6)
    0.999887
    """
    if not isinstance(policy, Policy):
        raise StlVerifyError(
            f"policy: expected a stlverify.policy.Policy, got {type(policy).__name__}"
        )
    fits = {
        "tau": isinstance(product, TauMDP),
        "flags": isinstance(product, FlagMDP),
        "exact": isinstance(product, Product) and isinstance(product.monitor, ExactMonitor),
    }
    if not fits.get(policy.memory, False):
        raise StlVerifyError(
            f"product: a {policy.memory!r} policy is evaluated on the product whose memory it "
            f"reads, got {product!r}"
        )
    decomposition = product.decomposition
    T = decomposition.T
    mdp = product.mdp
    if policy.memory == "tau":
        return _evaluate_tau(product, policy, initial)
    if policy.memory == "exact":
        policy.check(mdp.n_actions, product.shape, T)
        reader_of = None
    else:
        flags = product
        policy.check(mdp.n_actions, flags.shape, T)
        if judged is None:
            product = flags.judged()
        elif (judged is flags and flags.is_exact) or (
            isinstance(judged, Product) and isinstance(judged.monitor, JointMonitor)
            and judged.mdp is flags.mdp and judged.decomposition == decomposition
        ):
            product = judged
        else:
            raise StlVerifyError(
                f"judged: expected the F-MDP's MDP x flags x exact monitor, got {judged!r}"
            )
        reader_of = (
            product.monitor.reader_state(np.arange(product.shape[1]))
            if isinstance(product.monitor, JointMonitor)
            else None
        )
    s0 = product.initial_state(initial)

    def table_of(t: int, s: np.ndarray, m: np.ndarray) -> np.ndarray:
        # with a joint monitor, the policy reads the flag component of its state
        chosen = policy.actions_at(t, s, m if reader_of is None else reader_of[m])
        check_enabled(mdp, t, s, chosen, policy.memory)
        return chosen

    # over the (t, s, m) the start reaches with Φ undecided only (docs/semantics.md,
    # "Implicit product")
    budget = MemoryBudget(product.memory_budget, used=product.memory_bytes)
    value = reachable_evaluation(product, s0, table_of, budget, cache=cache).value
    return float(np.clip(value, 0.0, 1.0))


class _HistoryChain:
    """The τ-MDP as the layer engine reads a product: its histories as an MDP, a one-state
    monitor deciding on ``tau.sat``."""

    def __init__(self, tau: TauMDP) -> None:
        from stlverify.product.layers import HistoryLayers

        self.mdp = tau.history_mdp
        self.monitor_layers = HistoryLayers(tau)
        self.shape = (tau.n_states, 1)
        self.n_actions = tau.n_actions


def _evaluate_tau(tau: TauMDP, policy: Policy, initial: int | None) -> float:
    T = tau.decomposition.T
    policy.check(tau.n_actions, (tau.n_states,), T)
    h0 = tau.initial_state(initial)

    def table_of(t: int, h: np.ndarray, m: np.ndarray) -> np.ndarray:
        chosen = policy.table(t)[h]
        check_enabled(tau.mdp, t, tau.mdp_states(h), chosen, "tau")
        return chosen

    # the one engine, over the histories the start reaches with Φ undecided
    budget = MemoryBudget(tau.memory_budget, used=tau.memory_bytes)
    value = reachable_evaluation(_HistoryChain(tau), h0, table_of, budget).value
    return float(np.clip(value, 0.0, 1.0))


def _check_product(product: object) -> AutomatonProduct:
    if not isinstance(product, AutomatonProduct):
        raise StlVerifyError(
            f"product: expected an AutomatonProduct, got {type(product).__name__}"
        )
    return product


def solve_probability(
    product: AutomatonProduct,
    initial: int | None = None,
    maximise: bool = True,
    memory_budget: int | None = None,
    every_state: bool = False,
    compiled: bool | None = None,
) -> SatisfactionResult:
    """``max_π`` (or ``min_π``) ``Pr^π[s_{0:T} ⊨ Φ]`` by the layer engine on a built product.

    The one backward induction (:func:`stlverify.solve.reachable.reachable_satisfaction`) over
    the ``(t, s, m)`` the start reaches with Φ open, layer t holding only the monitor states
    open and reachable at t (:class:`~stlverify.product.layers.AutomatonLayers`).

    Parameters
    ----------
    product : AutomatonProduct
        MDP × compiled monitor of Φ.
    initial : int, optional
        The initial MDP state; defaults to ``product.mdp.initial``.
    maximise : bool
        ``max_π`` (default) or ``min_π``.
    memory_budget : int, optional
        Bytes the solve may take on top of the product; the product's budget by default.
    every_state : bool
        Solve every product state of every layer, and keep ``V_0`` of every MDP state in the
        initial monitor state (``result.values``).
    compiled : bool, optional
        As for :func:`~stlverify.solve.reachable.reachable_satisfaction`.

    Returns
    -------
    SatisfactionResult
        ``policy`` is a :class:`~stlverify.solve.reachable.ReachablePolicy` with memory
        ``"automaton"`` over ``(S, M)``, given on the reached states; ``values`` (with
        `every_state`) holds ``V_0(s, initial)`` for every MDP state s in the monitor's
        initial column and NaN elsewhere; ``monitor_states`` is M.

    Raises
    ------
    ModelError
        For a bad initial state.
    SizeError
        If the layers and their steps would pass the memory budget.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> product = AutomatonProduct(world, "!F[0,3] x>4")
    >>> start = world.cell_of(3.5, 1.5)
    >>> best = solve_probability(product, start)
    >>> worst = solve_probability(product, start, maximise=False)
    >>> best.probability, round(worst.probability, 6)
    (1.0, 1.3e-05)
    """
    product = _check_product(product)
    if memory_budget is None:
        memory_budget = product.memory_budget
    start = time.perf_counter()
    s0 = product.initial_state(initial)
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    reached = reachable_satisfaction(product, s0, maximise, budget, compiled, every_state)
    policy = reached.policy(product.shape, Memory.AUTOMATON)
    if every_state:
        values = np.clip(reached.initial_values(product.shape), 0.0, 1.0)
        return SatisfactionResult.of_values(
            product, s0, values, maximise, policy, product.horizon, "backward",
            time.perf_counter() - start, budget.peak,
        )
    return SatisfactionResult.of_probability(
        product, s0, float(np.clip(reached.value, 0.0, 1.0)), maximise, policy,
        product.horizon, "backward", time.perf_counter() - start, budget.peak,
        reachable_states=reached.reachable_states,
    )


def max_probability(
    mdp: MDP,
    formula: Formula | str,
    initial: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> SatisfactionResult:
    """``max_π Pr^π[s_{0:T} ⊨ Φ]`` for any bounded formula Φ, exactly.

    Builds :class:`AutomatonProduct` and runs :func:`solve_probability`.

    Parameters
    ----------
    mdp : MDP
    formula : Formula or str
        Any bounded formula (``!``, ``->``, ``U`` and nesting allowed).
    initial : int, optional
        The initial MDP state; defaults to ``mdp.initial``.
    memory_budget : int, optional
        Bytes the model, the monitor, the product and the solve may take (default 4 GiB).

    Returns
    -------
    SatisfactionResult

    Raises
    ------
    ModelError
        For a bad initial state or a formula reading variables the model lacks.
    SizeError
        If the monitor, the product or the policy table would pass the memory budget.

    Examples
    --------
    Reaching the top-right 2 × 2 cells within 6 steps:

    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> best = max_probability(world, "F[0,6] (x>4 & y>4)", world.cell_of(1.5, 1.5))
    >>> round(best.probability, 6)
    0.999887
    """
    product = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    return solve_probability(product, initial, True)


def min_probability(
    mdp: MDP,
    formula: Formula | str,
    initial: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> SatisfactionResult:
    """``min_π Pr^π[s_{0:T} ⊨ Φ]`` for any bounded formula Φ; see :func:`max_probability`.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> min_probability(world, "F[0,6] (x>4 & y>4)", world.cell_of(1.5, 1.5)).probability
    0.0
    """
    product = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    return solve_probability(product, initial, False)


def satisfaction(
    mdp: MDP,
    formula: Formula | str,
    initial: int | None = None,
    maximise: bool = True,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> SatisfactionResult:
    """Problem 1 for any bounded formula: :func:`max_probability` or :func:`min_probability`.

    The one entry point for the exact side: every formula, fragment or not, is solved on the
    compiled monitor, so every result's policy has the same memory (``"automaton"``). On the
    paper's fragment the value is that of :func:`~stlverify.solve.backward.max_satisfaction`
    (``min_satisfaction``) on the exact counter monitor.

    Parameters
    ----------
    mdp : MDP
    formula : Formula or str
    initial : int, optional
    maximise : bool
        ``max_π`` (default) or ``min_π``.
    memory_budget : int, optional

    Returns
    -------
    SatisfactionResult

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> spec = "F[0,6] G[0,1] (x>4 & y>4)"             # case study 1, in the fragment
    >>> round(satisfaction(world, spec, world.cell_of(1.5, 1.5)).probability, 6)
    0.999887
    """
    product = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    return solve_probability(product, initial, maximise)


def evaluate_probability(
    product: AutomatonProduct,
    policy: Policy,
    initial: int | None = None,
    reads: AutomatonProduct | None = None,
    cache: EvaluationCache | None = None,
) -> float:
    """The exact ``Pr^π[s_{0:T} ⊨ Φ]`` of a deterministic ``"automaton"`` policy.

    Parameters
    ----------
    product : AutomatonProduct
        MDP × compiled monitor of the Φ to judge.
    policy : Policy
        Memory ``"automaton"``, stationary ``(S, M')`` or time-indexed ``(T', S, M')``, reading
        the compiled monitor of `reads`.
    initial : int, optional
        Defaults to ``product.mdp.initial``.
    reads : AutomatonProduct, optional
        The product whose monitor `policy` reads, on the same MDP: by default `product`
        itself; another one (say, the product of the formula the policy was solved for) to
        judge the policy against a different Φ. Then the evaluation runs on MDP × both
        monitors (:class:`~stlverify.product.layers.JointLayers`), over the states the start
        reaches. A time-indexed policy needs at least ``T = product.horizon`` layers.
    cache : EvaluationCache, optional
        Keeps the forward exploration for the next policy on this product and start, when
        `reads` is `product` (:class:`~stlverify.solve.reachable.EvaluationCache`); the value
        is the same to the bit.

    Returns
    -------
    float

    Raises
    ------
    StlVerifyError
        If `policy` is no ``"automaton"`` Policy, or `reads` is on another MDP.
    PolicyError
        If its table does not fit (:meth:`Policy.check`).
    SizeError
        If the value layers (joint ones with `reads`) would pass ``product.memory_budget``.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> product = AutomatonProduct(world, "F[0,5] (x>1 U[0,2] y>2)")
    >>> best = solve_probability(product, 0)
    >>> abs(evaluate_probability(product, best.policy, 0) - best.probability) < 1e-12
    True
    """
    product = _check_product(product)
    reader = product if reads is None else _check_product(reads)
    if not isinstance(policy, Policy) or policy.memory != "automaton":
        raise StlVerifyError(
            "policy: expected a stlverify.policy.Policy with memory 'automaton', got "
            f"{policy.memory + ' policy' if isinstance(policy, Policy) else type(policy).__name__}"
        )
    if reader.mdp is not product.mdp:
        raise StlVerifyError("reads: expected a product on the same MDP object as product")
    T = product.horizon
    policy.check(product.n_actions, reader.shape, T)
    s0 = product.initial_state(initial)
    budget = MemoryBudget(product.memory_budget, used=product.memory_bytes)
    mdp = product.mdp
    if reader is product:
        def table_of(t, s, m):
            chosen = policy.actions_at(t, s, m)
            check_enabled(mdp, t, s, chosen, policy.memory)
            return chosen

        value = reachable_evaluation(product, s0, table_of, budget, cache=cache).value
        return float(np.clip(value, 0.0, 1.0))
    # on MDP × the reader's monitor × the judged one: the policy reads the first
    joint = JointLayers(reader, product)
    S0 = int(product.decode(s0)[0])
    start = S0 * joint.n_monitor_states + reader.monitor.initial * product.shape[1] + (
        product.monitor.initial)
    pair = _Pair(product.mdp, joint, product.n_actions)

    def joint_table_of(t, s, m):
        chosen = policy.actions_at(t, s, joint.reader_state(m))
        check_enabled(mdp, t, s, chosen, policy.memory)
        return chosen

    value = reachable_evaluation(pair, start, joint_table_of, budget).value
    return float(np.clip(value, 0.0, 1.0))


class _Pair:
    """An MDP with joint monitor layers, as :func:`reachable_evaluation` reads a product."""

    def __init__(self, mdp, layers: JointLayers, n_actions: int) -> None:
        self.mdp, self.monitor_layers, self.n_actions = mdp, layers, n_actions
        self.shape = (mdp.n_states, layers.n_monitor_states)


def probability_of_policy(
    mdp: MDP,
    formula: Formula | str,
    policy: Policy,
    initial: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> float:
    """The exact ``Pr^π[Φ]`` of an ``"automaton"`` policy solved for `formula` on `mdp`.

    Rebuilds ``AutomatonProduct(mdp, formula)`` — the monitor the policy reads — and runs
    :func:`evaluate_probability`.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> spec = "G[0,5] F[0,2] G[0,1] x > 1"
    >>> best = max_probability(world, spec, 0)
    >>> probability_of_policy(world, spec, best.policy, 0) == best.probability
    True
    """
    product = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    return evaluate_probability(product, policy, initial)
