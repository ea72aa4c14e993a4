"""Problem 1 for any bounded STL formula, exactly: on MDP × compiled monitor.

Problem 1 for a general bounded formula Φ (docs/semantics.md, "Beyond the fragment") is
``max_π Pr^π[s_{0:T} ⊨ Φ]`` (or ``min_π``) over history-dependent policies, ``T = hrz(Φ)``.
The compiled monitor (:class:`~stlverify.monitors.compiled.CompiledMonitor`) summarises a
prefix exactly — two prefixes in one monitor state have the same accepting continuations — so
the optimum is Markov in MDP state × monitor state × time and backward induction on
:class:`~stlverify.product.automaton.AutomatonProduct` computes it:

    ``V_T(s, m) = [verdict[next[m, ℓ(s)]] = ACCEPTED]``,
    ``V_t(s, m) = max_a Σ_s' P_a(s, s') · V_{t+1}(s', next[m, ℓ(s)])``,
    ``Pr_max[Φ] = V_0(s_0, initial)``,

one step per label class ℓ, touching only the monitor states of ``layers[t]``; in an
``ACCEPTED`` (``REJECTED``) monitor state the value is 1 (0) whatever is done, so those columns
are set, not computed. On the paper's fragment the values are those of the exact counter monitor
(:func:`~stlverify.solve.backward.max_satisfaction`); the tests hold them equal.

**The policy's memory.** The optimal policy is a :class:`~stlverify.policy.Policy` with memory
``"automaton"`` and actions of shape ``(T, S, M)``: at time t in MDP state s, with the compiled
monitor in state m after reading ``s_0 … s_{t−1}``, take ``actions[t, s, m]``. It reads the
monitor of ``AutomatonProduct(mdp, formula)`` — deterministic, so building the product again
from the same model and formula gives the same monitor states. Entries for monitor states that
do not occur at t (or are decided) are 0 and never used.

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
from stlverify.policy import Policy, check_enabled, first_enabled_table
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.objective import SatisfactionResult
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
) -> SatisfactionResult:
    """``max_π`` (or ``min_π``) ``Pr^π[s_{0:T} ⊨ Φ]`` by backward induction on a built product.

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

    Returns
    -------
    SatisfactionResult
        ``policy`` reads the compiled monitor (memory ``"automaton"``, shape ``(T, S, M)``);
        ``values`` holds ``V_0(s, initial)`` for every MDP state s in the monitor's initial
        column and NaN elsewhere (only the initial monitor state occurs at t = 0);
        ``monitor_states`` is M.

    Raises
    ------
    ModelError
        For a bad initial state.
    SizeError
        If the policy table and the value layers would pass the memory budget.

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
    T = product.horizon
    S, M = product.shape
    s0 = product.initial_state(initial)
    monitor = product.monitor
    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    budget.reserve(T * S * M * 2, f"the optimal policy's table ({T} x {S * M} actions)")
    widest = max(monitor.layer_sizes)
    # two value layers, and one backup's gathered columns, per-action values and choices
    budget.reserve(
        S * M * 8 * 2 + S * widest * (8 * 3 + 2 + 1),
        f"backward induction over {S} x {M} product states",
    )
    # where nothing is computed, the first enabled action: no entry names a disabled one
    actions = first_enabled_table(product.mdp, T, M)
    values = _terminal(product)
    for t in range(T - 1, -1, -1):  # a loop over time layers
        values, open_columns, best_actions = _step(product, values, t, maximise)
        actions[t][:, open_columns] = best_actions
    np.clip(values, 0.0, 1.0, out=values)
    return SatisfactionResult.of_values(
        product, s0, values, maximise, Policy("automaton", actions), T, "backward",
        time.perf_counter() - start, budget.peak,
    )


def _terminal(product: AutomatonProduct) -> np.ndarray:
    """``V_T`` on the monitor states of time T, NaN elsewhere."""
    values = np.full(product.shape, np.nan)
    columns = product.layer(product.horizon)
    values[:, columns] = product.accepted(columns)
    return values


def _decided(product: AutomatonProduct, values: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Fill the decided monitor states among `columns` (1 accepted, 0 rejected); the open ones."""
    verdict = product.monitor.verdict[columns]
    decided = verdict != Verdict.OPEN
    values[:, columns[decided]] = (verdict[decided] == Verdict.ACCEPTED).astype(np.float64)
    return columns[~decided]


def _step(
    product: AutomatonProduct, values_next: np.ndarray, t: int, maximise: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    values = np.full(product.shape, np.nan)
    open_columns = _decided(product, values, product.layer(t))
    best, choice = product.backup(values_next, open_columns, maximise)
    values[:, open_columns] = best
    return values, open_columns, choice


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
        monitors, ``(S, M', M)`` values per step. A time-indexed policy needs at least
        ``T = product.horizon`` layers.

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
    S0, M0 = product.decode(s0)
    _check_enabled_choices(reader, policy, int(S0))
    if reader is product:
        S, M = product.shape
        budget = MemoryBudget(product.memory_budget, used=product.memory_bytes)
        budget.reserve(S * M * 8 * 3, f"evaluating a policy on {S} x {M} product states")
        values = _terminal(product)
        for t in range(T - 1, -1, -1):  # a loop over time layers
            following = values
            values = np.full(product.shape, np.nan)
            open_columns = _decided(product, values, product.layer(t))
            values[:, open_columns] = product.evaluate_step(following, policy.table(t),
                                                           open_columns)
        return float(np.clip(values[S0, M0], 0.0, 1.0))
    return _evaluate_joint(product, reader, policy, int(S0))


def _check_enabled_choices(reader: AutomatonProduct, policy: Policy, s0: int) -> None:
    """PolicyError if `policy` takes a disabled action where it may act.

    That is at time t, in an MDP state reachable from `s0` in t steps, in a monitor state
    of ``reader.layer(t)`` (docs/semantics.md, "Enabled actions").
    """
    mdp = reader.mdp
    if mdp.all_enabled:
        return
    adjacency = mdp.adjacency().T.tocsr()
    reached = np.zeros(mdp.n_states, bool)
    reached[s0] = True
    for t in range(reader.horizon):  # a loop over time layers
        states = np.flatnonzero(reached)
        columns = reader.layer(t)
        chosen = policy.table(t)[np.ix_(states, columns)]
        check_enabled(mdp, t, np.repeat(states, len(columns)), chosen.ravel(), policy.memory)
        reached = (adjacency @ reached.astype(np.int64)) > 0


def _evaluate_joint(
    product: AutomatonProduct, reader: AutomatonProduct, policy: Policy, s0: int
) -> float:
    """Backward evaluation on MDP × reader's monitor × product's monitor, values ``(S, M', M)``."""
    T = product.horizon
    S, M = product.shape
    M_reader = reader.shape[1]
    budget = MemoryBudget(product.memory_budget, used=product.memory_bytes + reader.memory_bytes)
    budget.reserve(S * M_reader * M * 8 * 4, f"a joint value layer of {S} x {M_reader} x {M}")
    pairs = np.stack([reader.labelling.class_of, product.labelling.class_of], axis=1)
    joint, joint_of = np.unique(pairs, axis=0, return_inverse=True)
    joint_of = joint_of.ravel()
    next_reader, next_judged = reader.monitor.next_state, product.monitor.next_state
    transitions = product.mdp.transitions
    # V_T: accepted once s_T is read, whatever the reader's state
    values = np.full((S, M_reader, M), np.nan)
    judged = product.layer(T)
    values[:, :, judged] = product.accepted(judged)[:, None, :]
    for t in range(T - 1, -1, -1):  # a loop over time layers
        following = values
        values = np.full((S, M_reader, M), np.nan)
        watched, judged = reader.layer(t), product.layer(t)
        table = policy.table(t)
        for label, (reading, judging) in enumerate(joint):  # a loop over joint label classes
            rows = np.flatnonzero(joint_of == label)
            gathered = following[:, next_reader[watched, reading]][
                :, :, next_judged[judged, judging]
            ].reshape(S, -1)
            chosen = table[np.ix_(rows, watched)]  # (R, C')
            result = np.zeros((len(rows), len(watched), len(judged)))
            for action in np.unique(chosen):  # a loop over actions
                value = (transitions[int(action)][rows] @ gathered).reshape(result.shape)
                np.copyto(result, value, where=(chosen == action)[:, :, None])
            values[np.ix_(rows, watched, judged)] = result
    return float(np.clip(values[s0, reader.monitor.initial, product.monitor.initial], 0.0, 1.0))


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
