"""Problems 1 and 3 as linear programs (cvxpy) over time-unrolled products.

Both problems are finite-horizon, so unrolling time makes the MDP acyclic, and on an acyclic
MDP the optimal values are the unique optimum of the textbook linear program for optimal
reachability (Baier & Katoen, *Principles of Model Checking*, ch. 10):

- **Problem 1** — on the unrolled MDP × exact monitor × time of :mod:`stlverify.solve.unrolled`,
  with absorbing ``accept`` and ``reject``, ``max_π Pr^π[s_{0:T} ⊨ Φ] = max_π Pr^π[F accept]``:
  minimise ``Σ_v x_v`` subject to ``x_v ≥ Σ_{v'} P_a(v, v') x_{v'}`` for every state v and
  action a, with ``x_accept = 1`` and ``x_reject = 0`` (for the minimum: maximise subject to
  ``≤``).
- **Problem 3** — on the F-MDP × time, layers ``t = 0 … T`` reachable from the initial state,
  reward ``r_v = sat[s, k]`` at window times (the count form, docs/semantics.md, "Rewards and
  the count form"): minimise ``Σ_v x_v`` subject to ``x_v ≥ r_v + Σ_{v'} P_a(v, v') x_{v'}``, the
  last layer's ``x_v = r_v``.

The constants (accept, reject, the last layer) are substituted, so the variables are the
remaining states U and every constraint of every action is one row of a single stacked sparse
system ``(I − P_a[U, U])_a x ≥ (b_a)_a``. An optimal policy is read off the solution: in each
unrolled state the first action whose Q-value ``b_a + P_a x`` attains the best.

Backward induction (:mod:`stlverify.solve.backward`) solves the same problems faster and on
larger models; the linear programs are an independent check of it, and a formulation to which
further constraints (costs, several objectives) can be added.

Examples
--------
>>> from stlverify.mdp.gridworld import GridWorld
>>> from stlverify.solve.backward import max_satisfaction
>>> world = GridWorld(6, 6)
>>> spec, start = "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5)
>>> by_lp = max_satisfaction_lp(world, spec, start)
>>> by_lp.method, round(by_lp.probability, 6)
('lp', 0.999887)
>>> abs(by_lp.probability - max_satisfaction(world, spec, start).probability) < 1e-7
True
"""

from __future__ import annotations

import math
import os
import sys
import time
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp

from stlverify.budget import MemoryBudget
from stlverify.errors import LinearProgramError, LinearProgramSizeError, StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.monitors import DEFAULT_MEMORY_BUDGET
from stlverify.product import FlagMDP, Product, exact_product
from stlverify.solve.objective import (
    RewardResult,
    SatisfactionResult,
    check_beta,
)
from stlverify.solve.unrolled import ACCEPT, UnrolledProduct, unroll
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition, as_decomposition

__all__ = [
    "DEFAULT_SOLVER_OPTIONS",
    "LP_MAX_STATES",
    "LinearProgramError",
    "LinearProgramSizeError",
    "lp_bytes",
    "max_expected_reward_lp",
    "max_satisfaction_lp",
    "satisfaction_lp",
    "reward_lp",
]

#: Largest unrolled product (states, reject and accept included) a linear program is built for.
LP_MAX_STATES = 100_000

#: Options passed to each solver unless overridden: tolerances tight enough that the values
#: agree with backward induction to 1e-7. cvxpy hands every keyword of ``solve`` to HiGHS's
#: ``setOptionValue`` (1e-10 is the smallest feasibility tolerance HiGHS accepts) and to
#: Clarabel's ``DefaultSettings``.
DEFAULT_SOLVER_OPTIONS: Mapping[str, Mapping[str, Any]] = {
    "HIGHS": {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10},
    "CLARABEL": {
        "tol_gap_abs": 1e-12,
        "tol_gap_rel": 1e-12,
        "tol_feas": 1e-12,
        "tol_ktratio": 1e-10,
        "max_iter": 500,
    },
}

# What a linear program allocates, per nonzero of its stacked system ``(I − P_a)_a`` (the
# transitions among the variables plus one diagonal entry per variable and action): the
# sparse matrices built here, cvxpy's canonicalised copies and HiGHS's own model, presolve and
# factors in C++ — invisible to tracemalloc, so calibrated by the peak RSS of child processes
# (~390 B a nonzero for grid worlds of 2·10^4 to 2·10^6 nonzeros, both problems), rounded up;
# plus cvxpy's fixed cost per solve.
_LP_BYTES_PER_NONZERO = 512
_LP_FIXED = 8 * 2**20

# Tried in order when no solver is named: a simplex vertex first, an interior point if that fails.
_FALLBACK_ORDER = ("HIGHS", "CLARABEL")

# Actions whose Q-value is within this (relative) distance of the best count as attaining it, so
# that ties the solver's rounding splits are broken towards the first action, as backward does.
_TIE_TOLERANCE = 1e-9


_highs_banner_silenced = False


def _silence_highs_banner() -> None:
    """Let HiGHS print its once-per-process banner into /dev/null, not onto stdout.

    highspy prints it from C++ when the first ``Highs`` object is built, before any option can
    turn output off; on stdout it would break ``stlverify solve --json`` (one JSON object).
    """
    global _highs_banner_silenced
    if _highs_banner_silenced:
        return
    _highs_banner_silenced = True
    try:
        import ctypes

        import highspy

        sys.stdout.flush()
        saved = os.dup(1)
    except (ImportError, OSError, ValueError, AttributeError):
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        highspy.Highs()
        try:
            ctypes.CDLL(None).fflush(None)  # the banner may sit in C's stdout buffer
        except (OSError, AttributeError, TypeError):
            pass
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def max_satisfaction_lp(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    initial: int | None = None,
    maximise: bool = True,
    solver: str | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
    max_states: int = LP_MAX_STATES,
    solver_options: Mapping[str, Any] | None = None,
) -> SatisfactionResult:
    """Problem 1 as a linear program: ``max_π`` (or ``min_π``) ``Pr^π[s_{0:T} ⊨ Φ]``.

    Solved on the time-unrolled MDP × exact monitor
    (:func:`stlverify.solve.unrolled.unrolled_product`): for the maximum, minimise ``Σ_v x_v``
    subject to ``x_v ≥ Σ_{v'} P_a(v, v') x_{v'}`` for every unrolled state v and action a,
    ``x_accept = 1``, ``x_reject = 0``; for the minimum, maximise subject to ``≤``. The answer is
    ``x`` at the initial state.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    initial : int, optional
        The initial MDP state; defaults to ``mdp.initial``.
    maximise : bool
        Maximum over policies (default) or minimum.
    solver : str, optional
        A cvxpy solver name (``"HIGHS"``, ``"CLARABEL"``, …). By default HiGHS, and Clarabel
        if HiGHS is missing or fails.
    memory_budget : int, optional
        Bytes the product, the unrolled product and the linear program may take together
        (default 4 GiB; the program's estimate, :func:`lp_bytes`, counts the solver's memory).
    max_states : int, optional
        Refuse unrolled products with more states than this (default :data:`LP_MAX_STATES`).
    solver_options : mapping, optional
        Passed to the solver through cvxpy, over :data:`DEFAULT_SOLVER_OPTIONS`.

    Returns
    -------
    SatisfactionResult
        With ``method="lp"``; ``values`` is NaN except at the initial product state;
        ``policy`` is optimal, time-indexed on MDP × exact monitor, shape ``(T, S, M)``, with
        the first enabled action where the initial state does not reach undecided.

    Raises
    ------
    FragmentError
        If `formula` is outside the fragment.
    ModelError
        For a bad initial state or a formula reading variables the model lacks.
    SizeError
        If the unrolled product exceeds `max_states` (:class:`LinearProgramSizeError`) or the
        memory budget.
    LinearProgramError
        If the solver is unknown or does not report an optimum.

    Examples
    --------
    Action 0 tosses a fair coin between ``x = 0`` and ``x = 1``, action 1 stays put. From
    ``x = 0``, ``x > 0`` holds within one step with probability 1/2 at best (toss), 0 at worst:

    >>> from stlverify.mdp.model import MDP
    >>> coin = MDP([[[0.5, 0.5], [0.5, 0.5]], [[1.0, 0.0], [0.0, 1.0]]], {"x": [0.0, 1.0]})
    >>> best = max_satisfaction_lp(coin, "F[0,1] G[0,0] x > 0", initial=0)
    >>> round(best.probability, 9), best.policy.actions[0, 0].tolist()
    (0.5, [0])
    >>> round(max_satisfaction_lp(coin, "F[0,1] G[0,0] x > 0", 0, maximise=False).probability, 9)
    0.0
    """
    product = exact_product(mdp, as_decomposition(formula), memory_budget)
    return satisfaction_lp(
        product, initial, maximise, solver, max_states, solver_options, memory_budget=memory_budget
    )


def satisfaction_lp(
    product: Product,
    initial: int | None = None,
    maximise: bool = True,
    solver: str | None = None,
    max_states: int = LP_MAX_STATES,
    solver_options: Mapping[str, Any] | None = None,
    unrolled: UnrolledProduct | None = None,
    memory_budget: int | None = None,
) -> SatisfactionResult:
    """Problem 1 as a linear program on an already built MDP × exact or compiled monitor.

    What :func:`max_satisfaction_lp` runs after building the product. Any bounded formula:
    on MDP × compiled monitor (:class:`~stlverify.product.automaton.AutomatonProduct`) the
    program is posed on :func:`~stlverify.solve.unrolled.unroll_automaton`'s unrolled product.

    Parameters
    ----------
    product : stlverify.product.Product or AutomatonProduct
        MDP × exact monitor (:func:`~stlverify.product.exact_product`), or MDP × compiled
        monitor.
    initial, maximise, solver, max_states, solver_options
        As for :func:`max_satisfaction_lp`.
    unrolled : UnrolledProduct, optional
        ``unroll(product, initial)`` (``unroll_automaton``), if built already; built here
        otherwise.
    memory_budget : int, optional
        Bytes the unrolled product and the program may take; the product's by default.

    Returns
    -------
    SatisfactionResult
        Its policy is given on the unrolled states only
        (:class:`~stlverify.solve.reachable.ReachablePolicy`); elsewhere each state's first
        enabled action.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> product = exact_product(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> round(satisfaction_lp(product, world.cell_of(1.5, 1.5)).probability, 6)
    0.999887
    """
    if memory_budget is None:
        memory_budget = product.memory_budget
    start = time.perf_counter()
    from stlverify.product.automaton import AutomatonProduct
    from stlverify.product.layers import monitor_layers
    from stlverify.solve.reachable import ReachablePolicy

    automaton = isinstance(product, AutomatonProduct)
    s0 = product.initial_state(initial)
    S, M = product.shape
    T = product.horizon if automaton else product.decomposition.T
    if unrolled is None:
        if automaton:
            from stlverify.solve.unrolled import unroll_automaton

            unrolled = unroll_automaton(product, initial, memory_budget)
        else:
            unrolled = unroll(product, initial, memory_budget)
    _check_states(unrolled.n_states, max_states, "the unrolled product")
    budget = MemoryBudget(memory_budget, used=max(unrolled.memory_bytes, product.memory_bytes))
    budget.reserve(
        lp_bytes(unrolled.n_transitions, unrolled.n_states, product.n_actions),
        f"the linear program on {unrolled.n_states} unrolled states "
        f"({unrolled.n_transitions} transitions)",
    )
    variables = np.arange(2, unrolled.n_states)  # every state but reject and accept
    matrices, constants = [], []
    for matrix in unrolled.mdp.transitions:  # a loop over actions
        rows = matrix[2:]
        matrices.append(rows[:, 2:])
        constants.append(rows[:, ACCEPT].toarray().ravel())
    chosen = np.zeros(0, np.int16)
    if unrolled.initial == ACCEPT:
        probability = 1.0
    elif len(variables) == 0:  # the initial state is already rejected
        probability = 0.0
    else:
        x, choice = _solve_layered(matrices, constants, maximise, solver, solver_options,
                                   unrolled.mdp.enabled[2:])
        probability = min(1.0, max(0.0, float(x[unrolled.initial - 2])))  # also no -0.0
        chosen = choice
    listed = variables[: len(chosen)]
    policy = ReachablePolicy.from_states(
        "automaton" if automaton else "exact", product.shape, product.mdp,
        monitor_layers(product), T, unrolled.time[listed], unrolled.state[listed],
        unrolled.monitor_state[listed], chosen,
    )
    values = np.full((S, M), np.nan)
    values[product.decode(s0)] = probability
    return SatisfactionResult.of_values(
        product, s0, values, maximise, policy, T, "lp", time.perf_counter() - start,
        budget.peak,
    )


def max_expected_reward_lp(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    beta: float = 1.0,
    initial: int | None = None,
    solver: str | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
    max_states: int = LP_MAX_STATES,
    solver_options: Mapping[str, Any] | None = None,
) -> RewardResult:
    """Problem 3 as a linear program: ``max_π E^π[Σ_t r_t]`` on the F-MDP, count form.

    The F-MDP × time is unrolled forward from the initial state, layers ``t = 0 … T``; a state
    ``(t, s, k)`` earns ``r = sat[s, k]`` if t is a window time, else 0 (docs/semantics.md,
    "Rewards and the count form": the reward ``e^{β·sat}`` is affine in ``sat``). Minimise ``Σ_v
    x_v`` subject to ``x_v ≥ r_v + Σ_{v'} P_a(v, v') x_{v'}`` for every state v of layers ``0 … T −
    1`` and action a, with ``x_v = r_v`` on layer T. ``x`` at the initial state is the expected
    count.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    beta : float
        The log-sum-exp constant β > 0; it scales the reported reward, not the policy.
    initial : int, optional
        Defaults to ``mdp.initial``.
    solver : str, optional
        A cvxpy solver name; by default HiGHS, then Clarabel (see :func:`max_satisfaction_lp`).
    memory_budget : int, optional
        Bytes the F-MDP, its unrolling and the linear program may take together (default 4 GiB;
        see :func:`lp_bytes`).
    max_states : int, optional
        Refuse unrolled F-MDPs with more states than this (default :data:`LP_MAX_STATES`).
    solver_options : mapping, optional
        Passed to the solver through cvxpy, over :data:`DEFAULT_SOLVER_OPTIONS`.

    Returns
    -------
    RewardResult
        ``values`` is NaN except at the initial F-MDP state; ``policy`` is optimal,
        time-indexed on the F-MDP, shape ``(T, S, M)``, the first enabled action where unreached;
        ``optimal_actions`` is None.

    Raises
    ------
    StlVerifyError
        For a β that is not positive and finite.
    FragmentError, ModelError, SizeError, LinearProgramError
        As for :func:`max_satisfaction_lp`.

    Examples
    --------
    With the coin of :func:`max_satisfaction_lp`, from ``x = 0``: toss until ``x = 1``, then
    stay. The windows ``t = 0, 1, 2`` see ``x > 0`` with probabilities 0, 1/2 and 3/4:

    >>> from stlverify.mdp.model import MDP
    >>> coin = MDP([[[0.5, 0.5], [0.5, 0.5]], [[1.0, 0.0], [0.0, 1.0]]], {"x": [0.0, 1.0]})
    >>> result = max_expected_reward_lp(coin, "F[0,2] G[0,0] x > 0", beta=2.0, initial=0)
    >>> result.n_windows, round(result.expected_count, 9), result.policy.actions[1].tolist()
    (3, 1.25, [[0], [1]])
    >>> round(result.expected_reward, 6) == round(3 + math.expm1(2.0) * 1.25, 6)
    True
    """
    check_beta(beta)  # before building anything
    product = FlagMDP(mdp, as_decomposition(formula), memory_budget)
    return reward_lp(
        product, beta, initial, solver, max_states, solver_options, memory_budget=memory_budget
    )


def reward_lp(
    product: FlagMDP,
    beta: float = 1.0,
    initial: int | None = None,
    solver: str | None = None,
    max_states: int = LP_MAX_STATES,
    solver_options: Mapping[str, Any] | None = None,
    memory_budget: int | None = None,
) -> RewardResult:
    """Problem 3 as a linear program on an already built F-MDP (see :func:`max_expected_reward_lp`).

    Parameters
    ----------
    product : FlagMDP
    beta, initial, solver, max_states, solver_options
        As for :func:`max_expected_reward_lp`.
    memory_budget : int, optional
        Bytes the unrolled F-MDP and the program may take; the product's by default.

    Returns
    -------
    RewardResult

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> flags = FlagMDP(GridWorld(6, 6), "F[0,6] G[0,1] (x>4 & y>4)")
    >>> round(reward_lp(flags, 50, 35).expected_count, 6)
    7.0
    """
    beta = check_beta(beta)
    if memory_budget is None:
        memory_budget = product.memory_budget
    start = time.perf_counter()
    decomposition = product.decomposition
    S, M = product.shape
    T = decomposition.T
    s0 = product.initial_state(initial)
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    layers = product.reachable_layers(s0, T, budget=budget)
    sizes = np.array([len(codes) for codes in layers], np.int64)
    _check_states(int(sizes.sum()), max_states, "the unrolled F-MDP")
    entries = sum(  # the transitions out of layers 0 … T−1, over all actions
        int((matrix.indptr[codes // M + 1] - matrix.indptr[codes // M]).sum())
        for codes in layers[:-1]
        for matrix in product.mdp.transitions
    )
    budget.reserve(
        lp_bytes(entries, int(sizes.sum()), product.n_actions),
        f"the linear program on {int(sizes.sum())} unrolled F-MDP states ({entries} transitions)",
    )
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    codes = np.concatenate(layers)
    times = np.repeat(np.arange(T + 1), sizes)
    states, flags = np.divmod(codes, M)
    windows = decomposition.window_times
    reward = np.where(np.isin(times, list(windows)), product.sat[states, flags], False)
    reward = reward.astype(np.float64)
    n_variables = int(bounds[T])  # layers 0 … T−1; layer T is terminal, its value its reward
    matrices, constants = [], []
    for matrix in _layer_matrices(product, layers, bounds):  # a loop over actions
        matrices.append(matrix[:, :n_variables])
        constants.append(reward[:n_variables] + matrix[:, n_variables:] @ reward[n_variables:])
    choice = np.zeros(0, np.int16)
    if n_variables == 0:  # T = 0: the initial state is the last layer
        count = float(reward[0])
    else:
        x, choice = _solve_layered(matrices, constants, True, solver, solver_options,
                                   product.mdp.enabled[states[:n_variables]])
        count = max(0.0, float(x[0]))
    # kept on the unrolled F-MDP states only, as the backward engine keeps its policy
    from stlverify.product.layers import CounterLayers
    from stlverify.solve.reachable import ReachablePolicy

    listed = np.arange(len(choice))
    actions = ReachablePolicy.from_states(
        "flags", product.shape, product.mdp, CounterLayers(product, decisions=False), T,
        times[listed], states[listed], flags[listed], choice,
    )
    values = np.full((S, M), np.nan)
    S0, M0 = product.decode(s0)
    values[S0, M0] = count
    return RewardResult.of_count(
        product, s0, count, beta, actions, values, None, time.perf_counter() - start,
        budget.peak,
    )


def lp_bytes(n_transitions: int, n_states: int, n_actions: int) -> int:
    """Bytes a linear program on an unrolled model allocates at most, besides the model.

    Its matrices, cvxpy's copies and the solver's (HiGHS's C++ memory included, calibrated
    by peak RSS) grow with the nonzeros of the stacked system, at most `n_transitions` plus
    one diagonal entry per state and action.

    Parameters
    ----------
    n_transitions : int
        Transitions of the unrolled model (over all actions).
    n_states : int
        Its states (those that become variables, or more).
    n_actions : int

    Examples
    --------
    >>> lp_bytes(10_000, 1_000, 9) // 2**20
    17
    """
    return (int(n_transitions) + int(n_states) * int(n_actions)) * _LP_BYTES_PER_NONZERO + _LP_FIXED


def _check_states(n_states: int, max_states: int, what: str) -> None:
    if isinstance(max_states, bool) or not isinstance(max_states, int | np.integer):
        raise StlVerifyError(f"max_states: expected an integer, got {max_states!r}")
    if n_states > max_states:
        raise LinearProgramSizeError(what, n_states, int(max_states))


def _layer_matrices(
    product: FlagMDP, layers: list[np.ndarray], bounds: np.ndarray
) -> list[sp.csr_matrix]:
    """Per action, the ``(n_0 + … + n_{T−1}) × n`` matrix from layers ``< T`` to all layers."""
    n_rows, n_columns = int(bounds[-2]), int(bounds[-1])
    triplets: list[tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]] = [
        ([], [], []) for _ in range(product.n_actions)
    ]
    for t in range(len(layers) - 1):  # a loop over time layers
        for a in range(product.n_actions):  # a loop over actions
            row, code, probability = product.transitions_from(layers[t], a)
            rows, cols, data = triplets[a]
            rows.append(bounds[t] + row.astype(np.int64))
            cols.append(bounds[t + 1] + np.searchsorted(layers[t + 1], code))
            data.append(probability)
    matrices = []
    for rows, cols, data in triplets:
        if not rows:
            matrices.append(sp.csr_matrix((n_rows, n_columns)))
            continue
        entries = (np.concatenate(data), (np.concatenate(rows), np.concatenate(cols)))
        matrices.append(sp.csr_matrix(entries, shape=(n_rows, n_columns)))
    return matrices


def _solve_layered(
    matrices: list[sp.csr_matrix],
    constants: list[np.ndarray],
    maximise: bool,
    solver: str | None,
    solver_options: Mapping[str, Any] | None,
    enabled: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal values ``x = max_a (b_a + P_a x)`` (or min) of an acyclic MDP, by one LP.

    Parameters
    ----------
    matrices : list of sparse matrix, each ``(n, n)``
        ``P_a`` among the variable states, acyclic (strictly upper block-triangular in time).
    constants : list of ndarray, each ``(n,)``
        ``b_a``: reward plus the expected value of the constant states.
    maximise : bool
    solver, solver_options
        As for :func:`max_satisfaction_lp`.
    enabled : ndarray of bool, shape ``(n, A)``
        Which actions each variable state offers; a disabled one has no constraint.

    Returns
    -------
    x : ndarray of float64, shape ``(n,)``
    choice : ndarray of int16, shape ``(n,)``
        The first enabled action attaining the best Q-value in each state.
    """
    import cvxpy as cp

    n = matrices[0].shape[0]
    identity = sp.identity(n, format="csr")
    # one stacked system for all actions: (I − P_a) x ≥ b_a (≤ for the minimum), one row per
    # state that offers a (docs/semantics.md, "Enabled actions")
    system = sp.vstack(
        [(identity - matrix)[enabled[:, a]] for a, matrix in enumerate(matrices)], format="csr"
    )
    bound = np.concatenate([b[enabled[:, a]] for a, b in enumerate(constants)])
    x = cp.Variable(n)
    if maximise:
        problem = cp.Problem(cp.Minimize(cp.sum(x)), [system @ x >= bound])
    else:
        problem = cp.Problem(cp.Maximize(cp.sum(x)), [system @ x <= bound])
    installed = cp.installed_solvers()
    if solver is None:
        candidates = [name for name in _FALLBACK_ORDER if name in installed]
        if not candidates:
            raise LinearProgramError(
                f"no LP solver: expected HIGHS or CLARABEL to be installed, found {installed}"
            )
    else:
        name = str(solver).upper()
        if name not in installed:
            raise LinearProgramError(
                f"solver: expected one of the installed cvxpy solvers {installed}, got {solver!r}"
            )
        candidates = [name]
    if "HIGHS" in candidates:
        _silence_highs_banner()
    failures = []
    for name in candidates:
        options = {**DEFAULT_SOLVER_OPTIONS.get(name, {}), **(solver_options or {})}
        # cvxpy warns of inaccurate solutions; a failure is reported in the error instead
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                problem.solve(solver=name, **options)
            except (cp.error.SolverError, ValueError, TypeError) as error:
                failures.append(f"{name}: {error}")
                continue
        if problem.status == cp.OPTIMAL and x.value is not None:
            for warning in caught:
                warnings.warn_explicit(
                    warning.message, warning.category, warning.filename, warning.lineno
                )
            break
        failures.append(f"{name}: status {problem.status!r}")
    else:
        raise LinearProgramError(
            "the linear program was not solved to optimality (" + "; ".join(failures) + ")",
            status=problem.status,
        )
    values = np.asarray(x.value, dtype=np.float64)
    q = np.stack([b + matrix @ values for matrix, b in zip(matrices, constants)])
    q[~enabled.T] = -np.inf if maximise else np.inf
    best = q.max(axis=0) if maximise else q.min(axis=0)
    slack = _TIE_TOLERANCE * np.maximum(1.0, np.abs(best))
    attains = q >= best - slack if maximise else q <= best + slack
    return values, attains.argmax(axis=0).astype(np.int16)
