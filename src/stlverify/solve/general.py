"""Problem 1 for any bounded STL formula, exactly: on MDP × compiled monitor.

Problem 1 for a general bounded formula Φ (docs/semantics.md, "Beyond the fragment") is
``max_π Pr^π[s_{0:T} ⊨ Φ]`` (or ``min_π``) over history-dependent policies, ``T = hrz(Φ)``.
The compiled monitor (:class:`~stlverify.monitors.compiled.CompiledMonitor`) summarises a
prefix exactly — two prefixes in one monitor state have the same accepting continuations — so
the optimum is Markov in MDP state × monitor state × time:

    ``V_t(s, m) = [verdict[next[m, ℓ(s)]] = ACCEPTED]`` where that verdict is decided,
    ``V_t(s, m) = max_a Σ_s' P_a(s, s') · V_{t+1}(s', next[m, ℓ(s)])`` elsewhere,
    ``Pr_max[Φ] = V_0(s_0, initial)``.

This module poses the question; the one backward engine
(:mod:`stlverify.solve.reachable`) answers it over the ``(t, s, m)`` the start reaches with
Φ open, each layer holding only the monitor states open and reachable at its time
(:class:`~stlverify.product.layers.AutomatonLayers`): ``F[0,k] p`` costs O(k · reached
states). On the paper's fragment the values are those of the exact counter monitor
(:func:`~stlverify.solve.backward.max_satisfaction`); the tests hold them equal.

**The policy's memory.** The optimal policy is a
:class:`~stlverify.solve.reachable.ReachablePolicy` with memory ``"automaton"`` over
``(S, M)``: at time t in MDP state s, with the compiled monitor in state m after reading
``s_0 … s_{t−1}``, take ``actions_at(t, s, m)``. It is stored on the reached states only; a
dense ``(T, S, M)`` table (``policy.actions``) is built only when asked for. It reads the
monitor of ``AutomatonProduct(mdp, formula)`` — deterministic, so building the product again
from the same model and formula gives the same monitor states. A state not reached gets its
first enabled action.

:func:`unroll_automaton` builds the same problem as an explicit MDP unrolled over time with
absorbing ``accept`` and ``reject`` (:class:`~stlverify.solve.unrolled.UnrolledProduct`), for
:func:`~stlverify.mdp.io.export_drn` and Storm's ``Pmax=? [F "accept"]``.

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
from types import MappingProxyType

import numpy as np
import scipy.sparse as sp

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget
from stlverify.errors import StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.monitors.compiled import Verdict
from stlverify.policy import Memory, Policy
from stlverify.product.automaton import AutomatonProduct
from stlverify.product.layers import JointLayers
from stlverify.solve.objective import SatisfactionResult
from stlverify.solve.reachable import reachable_evaluation, reachable_satisfaction
from stlverify.solve.unrolled import ACCEPT, REJECT, UnrolledProduct
from stlverify.stl.ast import Formula

__all__ = [
    "satisfaction",
    "max_probability",
    "min_probability",
    "solve_probability",
    "evaluate_probability",
    "probability_of_policy",
    "unroll_automaton",
    "unrolled_automaton_product",
]

# Bytes per transition entry and per state of the unrolled product, counted generously (the
# per-layer triplets, the CSR matrices, the MDP's validated copy and scipy's temporaries).
_BYTES_PER_ENTRY = 96
_BYTES_PER_STATE = 128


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
    if reader is product:
        def table_of(t, s, m):
            return policy.actions_at(t, s, m)

        value = reachable_evaluation(product, s0, table_of, budget).value
        return float(np.clip(value, 0.0, 1.0))
    # on MDP × the reader's monitor × the judged one: the policy reads the first
    joint = JointLayers(reader, product)
    S0 = int(product.decode(s0)[0])
    start = S0 * joint.n_monitor_states + reader.monitor.initial * product.shape[1] + (
        product.monitor.initial)
    pair = _Pair(product.mdp, joint, product.n_actions)

    def joint_table_of(t, s, m):
        return policy.actions_at(t, s, joint.reader_state(m))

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


def unroll_automaton(
    product: AutomatonProduct,
    initial: int | None = None,
    memory_budget: int | None = None,
) -> UnrolledProduct:
    """MDP × compiled monitor × time, reachable part, with absorbing ``reject`` and ``accept``.

    A state ``(t, s, m)`` — time, MDP state, monitor state before reading s — is kept when Φ
    is still open after reading s (``verdict[next[m, ℓ(s)]] = OPEN``); a transition that would
    enter a state where it is decided goes to ``accept`` or ``reject`` instead ("decided on
    entering", as in :mod:`stlverify.solve.unrolled`). After ``T + 1`` states every verdict is
    decided, so the layers are ``t = 0 … T − 1`` and ``Pr[F accept] = Pr[Φ]`` under every
    policy: Problem 1's value is ``Pmax=? [F "accept"]`` from the ``init`` state. Numbering,
    labels and valuations (``time``, ``state``, ``monitor``, ``verdict``) are those of
    :class:`~stlverify.solve.unrolled.UnrolledProduct`; its ``outer`` is ``""`` (Φ need not have
    an outer ``F`` or ``G``).

    Parameters
    ----------
    product : AutomatonProduct
    initial : int, optional
        The MDP's initial state; defaults to ``product.mdp.initial``.
    memory_budget : int, optional
        Bytes the construction may take; defaults to the product's budget.

    Returns
    -------
    UnrolledProduct

    Raises
    ------
    ModelError
        If there is no initial state, or it is out of range.
    SizeError
        Before allocating, if the next layer would pass the budget.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.solve.unrolled import reachability_probability
    >>> world = GridWorld(6, 6)
    >>> product = AutomatonProduct(world, "F[0,5] (x>1 U[0,2] y>2)")
    >>> unrolled = unroll_automaton(product, 0)
    >>> value = reachability_probability(unrolled)[unrolled.initial]
    >>> bool(abs(value - solve_probability(product, 0).probability) < 1e-12)
    True
    """
    product = _check_product(product)
    if memory_budget is None:
        memory_budget = product.memory_budget
    mdp = product.mdp
    T = product.horizon
    M = product.shape[1]
    monitor = product.monitor
    start = product.initial_state(initial)
    n_actions = mdp.n_actions
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    budget.reserve(2 * n_actions * _BYTES_PER_ENTRY + 2 * _BYTES_PER_STATE, "the unrolled product")

    def verdict_after(codes: np.ndarray) -> np.ndarray:
        s, m = np.divmod(codes, M)
        return monitor.verdict[product.after_reading(s, m)]

    def absorbing(judged: np.ndarray) -> np.ndarray:
        return np.where(judged == Verdict.ACCEPTED, ACCEPT, REJECT).astype(np.int64)

    start_verdict = int(verdict_after(np.array([start]))[0])
    layers = [np.array([start], np.int64) if start_verdict == Verdict.OPEN else
              np.zeros(0, np.int64)]
    rows: list[list[np.ndarray]] = [[] for _ in range(n_actions)]
    cols: list[list[np.ndarray]] = [[] for _ in range(n_actions)]
    data: list[list[np.ndarray]] = [[] for _ in range(n_actions)]
    offset = 2
    for t in range(T):  # a loop over time layers; each handles a whole layer at once
        codes = layers[t]
        s = codes // M
        counts = sum(
            int((matrix.indptr[s + 1] - matrix.indptr[s]).sum()) for matrix in mdp.transitions
        )
        budget.reserve(
            counts * (_BYTES_PER_ENTRY + _BYTES_PER_STATE),
            f"layer {t + 1} of the unrolled product (up to {counts} transitions)",
        )
        moves = [product.transitions_from(codes, a) for a in range(n_actions)]
        judged = [verdict_after(target) for _, target, _ in moves]
        open_targets = [target[v == Verdict.OPEN] for (_, target, _), v in zip(moves, judged)]
        following = np.unique(np.concatenate([np.zeros(0, np.int64), *open_targets]))
        assert t + 1 < T or len(following) == 0, "open after T + 1 states"
        next_offset = offset + len(codes)
        for a, ((row, target, probability), v) in enumerate(zip(moves, judged)):
            index = absorbing(v)
            still = v == Verdict.OPEN
            index[still] = next_offset + np.searchsorted(following, target[still])
            rows[a].append(offset + row.astype(np.int64))
            cols[a].append(index)
            data[a].append(probability)
        budget.release(counts * _BYTES_PER_STATE - len(following) * _BYTES_PER_STATE)
        layers.append(following)
        offset = next_offset

    layer_sizes = np.array([len(codes) for codes in layers[:T]], np.int64)
    layer_bounds = np.concatenate([[2], 2 + np.cumsum(layer_sizes)]).astype(np.int64)
    n_states = int(layer_bounds[-1])
    all_codes = np.concatenate([np.array([-1, -1], np.int64), *layers[:T]]).astype(np.int64)
    times = np.concatenate([[-1, -1], np.repeat(np.arange(T, dtype=np.int64), layer_sizes)])
    state = np.where(all_codes >= 0, all_codes // M, -1)
    monitor_state = np.where(all_codes >= 0, all_codes % M, -1)
    fixed = np.array([REJECT, ACCEPT], np.int64)
    matrices = []
    for a in range(n_actions):
        matrix = sp.csr_matrix(
            (
                np.concatenate([np.ones(2), *data[a]]),
                (np.concatenate([fixed, *rows[a]]), np.concatenate([fixed, *cols[a]])),
            ),
            shape=(n_states, n_states),
        )
        # entries meeting in one (row, column), e.g. two successors both accepted, are summed;
        # a sum of probabilities can round to just above 1
        np.minimum(matrix.data, 1.0, out=matrix.data)
        matrices.append(matrix)
    if start_verdict == Verdict.OPEN:
        initial_index = 2
    else:
        initial_index = ACCEPT if start_verdict == Verdict.ACCEPTED else REJECT
    verdict_value = np.zeros(n_states)
    verdict_value[REJECT], verdict_value[ACCEPT] = -1.0, 1.0
    valuations = {
        "time": times.astype(np.float64),
        "state": state.astype(np.float64),
        "monitor": monitor_state.astype(np.float64),
        "verdict": verdict_value,
    }
    unrolled_mdp = MDP(matrices, valuations, actions=mdp.actions, initial=initial_index)
    index = np.arange(n_states)
    labels = {"init": index == initial_index, "accept": index == ACCEPT,
              "reject": index == REJECT}
    for array in (*labels.values(), times, state, monitor_state, layer_bounds):
        array.flags.writeable = False
    return UnrolledProduct(
        mdp=unrolled_mdp,
        labels=MappingProxyType(labels),
        time=times,
        state=state,
        monitor_state=monitor_state,
        layer_bounds=layer_bounds,
        initial=initial_index,
        horizon=T,
        outer="",
    )


def unrolled_automaton_product(
    mdp: MDP,
    formula: Formula | str,
    initial: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> UnrolledProduct:
    """Build :class:`AutomatonProduct` and :func:`unroll_automaton` it, for export to Storm.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.mdp.io import export_drn
    >>> unrolled = unrolled_automaton_product(GridWorld(6, 6), "!F[0,3] x>4", 0)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "general.drn"
    >>> export_drn(unrolled.mdp, path, unrolled.labels).states == unrolled.n_states
    True
    """
    product = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    return unroll_automaton(product, initial, memory_budget)
