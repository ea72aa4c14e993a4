"""The time-unrolled product MDP × exact monitor × time, for model checkers (Problem 1).

Problem 1, ``max_π Pr^π[s_{0:T} ⊨ Φ]`` (docs/semantics.md, "Problems 1 and 3"), is a
finite-horizon problem on the implicit product of :mod:`stlverify.product`. Model checkers such
as Storm and PRISM check *unbounded* reachability, so this module unrolls time into the state: a
state is ``(t, s, m)`` — time, MDP state, exact-monitor state — restricted to what is reachable
from ``(0, s_0, initial)``, plus two absorbing states ``reject`` and ``accept``. Then

    Problem 1's value  =  ``Pmax=? [F "accept"]`` from the state labelled ``init``,

and the maximising scheduler, memoryless on the unrolled MDP, is Problem 1's optimal policy
(Markov in time × product state).

**When Φ is decided.** With ``T = b + H`` and window times ``t ∈ [a+H, T]``, the window at time
t is satisfied iff ``product.sat[s_t, m_t]``. The verdict of a state ``(t, s, m)`` is
:func:`stlverify.solve.objective.verdict`:

- outer ``F``: accept if t is a window time and sat; reject if ``t = T`` and not sat;
- outer ``G``: reject if t is a window time and not sat; accept if ``t = T`` and sat;
- undecided otherwise (in particular for every ``t < a + H``).

A decided state is never created: a transition that would *enter* a decided ``(t+1, s', m')``
goes to ``accept`` or ``reject`` instead ("decided on entering"). So every unrolled state
``(t, s, m)`` is undecided at t, and the layers are ``t = 0 … T−1`` (layer T would be decided
throughout). Entering accept happens exactly on the trajectories whose prefix ``s_{0:t}``
already fixes ``s_{0:T} ⊨ Φ``, and every trajectory is decided by t = T, so
``Pr[F accept] = Pr[Φ]`` under every policy. If the initial state itself is decided (possible
only when ``a + H = 0``), the ``init`` label goes on ``accept`` or ``reject``.

State numbering: ``REJECT = 0``, ``ACCEPT = 1``, then the layers in order of time, each layer
sorted by ``(s, m)`` — which is the lexicographic order of the valuations
``(time, state, monitor, verdict)`` (``-1, -1, -1, ∓1`` for reject/accept), as PRISM's ``.sta``
files like it.

Examples
--------
>>> from stlverify.mdp.gridworld import GridWorld
>>> world = GridWorld(6, 6)
>>> unrolled = unrolled_product(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
>>> unrolled.horizon, unrolled.n_states, unrolled.n_transitions
(7, 173, 4032)
>>> round(float(reachability_probability(unrolled)[unrolled.initial]), 6)
0.999887
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from stlverify.lazy import lazy_module
from stlverify.budget import MemoryBudget
from stlverify.errors import StlVerifyError
from stlverify.mdp.model import MDP
from stlverify.monitors import DEFAULT_MEMORY_BUDGET
from stlverify.monitors.compiled import Verdict
from stlverify.product import Product, exact_product
from stlverify.product.automaton import AutomatonProduct
from stlverify.solve.objective import verdict
from stlverify.solve.qualitative import reachable_undecided
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition, as_decomposition

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = [
    "ACCEPT",
    "REJECT",
    "UnrolledProduct",
    "reachability_probability",
    "unroll",
    "unroll_automaton",
    "unrolled_automaton_product",
    "unrolled_product",
]

#: Index of the absorbing state reached when Φ is violated.
REJECT = 0
#: Index of the absorbing state reached when Φ is satisfied.
ACCEPT = 1

# What the unrolling allocates, in bytes, measured with tracemalloc and rounded up
# (tests/solve/test_memory.py holds the estimate above the measured peak):
# per transition kept while the layers are built: its (row, column, probability) triplet;
_KEPT_PER_ENTRY = 24
# per transition of a layer's largest action, while it is found: the selected CSR rows and
# their COO copy, the successor codes, their verdicts and places in the next layer;
_SCRATCH_PER_ENTRY = 96
# per transition of the largest action, while its matrix is assembled: the concatenated
# triplets, scipy's COO -> CSR conversion and the CSR kept (at most the 24 B of the triplets
# it replaces, so the matrices of earlier actions fit in what their triplets freed);
_ASSEMBLY_PER_ENTRY = 64
# per unrolled state: the (t, s, m) arrays and their temporaries, the valuations, the labels,
# each action's row pointers (the last counted per action separately);
_PER_STATE = 160
_PER_STATE_AND_ACTION = 8
# scipy's and numpy's fixed costs per call, whatever the size
_FIXED = 64 * 2**10
# unroll_automaton: bytes per transition entry and per state of the unrolled product, counted
# generously (the per-layer triplets, the CSR matrices, the MDP's validated copy and scipy's
# temporaries)
_BYTES_PER_ENTRY = 96
_BYTES_PER_STATE = 128


@dataclass(frozen=True, eq=False)
class UnrolledProduct:
    """MDP × exact monitor × time, reachable part, with absorbing ``reject`` and ``accept``.

    Attributes
    ----------
    mdp : MDP
        The unrolled MDP: ``n_states`` states, the original actions (each enabled where the
        MDP state offers it; ``reject`` and ``accept`` loop on themselves under each). Valuations ``time``,
        ``state``, ``monitor`` (``-1`` on reject/accept) and ``verdict`` (``-1`` reject,
        ``0`` undecided, ``+1`` accept), as floats; its initial state is :attr:`initial`.
    labels : mapping of str to ndarray of bool, shape ``(n_states,)``
        ``init``, ``accept`` and ``reject``.
    time, state, monitor_state : ndarray of int64, shape ``(n_states,)``
        The ``(t, s, m)`` of each unrolled state; ``-1`` for reject and accept.
    layer_bounds : ndarray of int64, shape ``(T + 1,)``
        Layer t (the states of time t) is ``layer_bounds[t] : layer_bounds[t + 1]``; a layer
        may be empty.
    initial : int
        The unrolled state of ``(0, s_0, initial monitor state)``, or reject/accept if that is
        already decided.
    horizon : int
        ``T = b + H``.
    outer : {"F", "G"}
        Φ's outer operator.
    memory_bytes : int
        The largest running total of the construction (the model and product included): an
        upper bound of what was allocated, and what the unrolled product holds at most.
    """

    mdp: MDP
    labels: Mapping[str, np.ndarray]
    time: np.ndarray
    state: np.ndarray
    monitor_state: np.ndarray
    layer_bounds: np.ndarray
    initial: int
    horizon: int
    outer: str
    memory_bytes: int = 0

    @property
    def n_states(self) -> int:
        """Number of unrolled states, reject and accept included."""
        return self.mdp.n_states

    @property
    def n_actions(self) -> int:
        """Number of actions, those of the original MDP."""
        return self.mdp.n_actions

    @property
    def n_choices(self) -> int:
        """Number of enabled (state, action) pairs."""
        return int(self.mdp.enabled.sum())

    @property
    def n_transitions(self) -> int:
        """Positive probabilities summed over actions (the nonzeros of all matrices)."""
        return self.mdp.n_transitions

    def __repr__(self) -> str:
        return (
            f"UnrolledProduct(T={self.horizon}, {self.n_states} states, "
            f"{self.n_actions} actions, {self.n_transitions} transitions, "
            f"initial={self.initial})"
        )


def unrolled_product(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    initial: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> UnrolledProduct:
    """Unroll MDP × exact monitor over time ``0 … T−1``, forward from the initial state.

    Builds MDP × exact monitor and calls :func:`unroll` on it; see the module docstring for
    when Φ is decided.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        Φ, a formula of the paper's fragment.
    initial : int, optional
        The MDP's initial state ``s_0``; defaults to ``mdp.initial``.
    memory_budget : int, optional
        Bytes the construction may take (default 4 GiB).

    Returns
    -------
    UnrolledProduct

    Raises
    ------
    FragmentError
        If `formula` is outside the fragment.
    ModelError
        If there is no initial state, or it is out of range, or the formula reads a variable
        the MDP lacks.
    SizeError
        Before allocating, if the product tables or the next layer would exceed the budget.

    Examples
    --------
    One state, one action; ``x > 0`` always holds, so ``G[0,2] F[0,1] x > 0`` is certain:

    >>> from stlverify.mdp.model import MDP
    >>> loop = MDP([[[1.0]]], {"x": [1.0]}, initial=0)
    >>> unrolled = unrolled_product(loop, "G[0,2] F[0,1] x > 0")
    >>> unrolled.horizon, unrolled.n_states, unrolled.layer_bounds.tolist()
    (3, 5, [2, 3, 4, 5])
    >>> unrolled.time.tolist(), unrolled.mdp.transitions[0][4].indices.tolist()
    ([-1, -1, 0, 1, 2], [1])
    >>> float(reachability_probability(unrolled)[unrolled.initial])
    1.0
    """
    decomposition = as_decomposition(formula)
    product = exact_product(mdp, decomposition, memory_budget)
    return unroll(product, initial, memory_budget)


def unroll(
    product: Product,
    initial: int | None = None,
    memory_budget: int | None = None,
) -> UnrolledProduct:
    """Unroll an already built MDP × exact monitor over time ``0 … T−1``, from `initial`.

    The layers are :func:`~stlverify.solve.qualitative.reachable_undecided`; each layer's
    transitions are then found for all its states at once (one sparse row selection per action).

    Parameters
    ----------
    product : stlverify.product.Product
        MDP × exact monitor (:func:`~stlverify.product.exact_product`), or any product whose
        ``sat`` decides every window exactly.
    initial : int, optional
        The MDP's initial state ``s_0``; defaults to ``product.mdp.initial``.
    memory_budget : int, optional
        Bytes the construction may take, counted on top of the product's ``memory_bytes``;
        defaults to the product's budget.

    Returns
    -------
    UnrolledProduct

    Raises
    ------
    ModelError
        If there is no initial state, or it is out of range.
    SizeError
        Before allocating, if the next layer would exceed the budget.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> product = exact_product(GridWorld(6, 6), "F[0,6] G[0,1] (x>4 & y>4)")
    >>> unroll(product, 0).n_states == unrolled_product(GridWorld(6, 6),
    ...                                                 "F[0,6] G[0,1] (x>4 & y>4)", 0).n_states
    True
    """
    if memory_budget is None:
        memory_budget = product.memory_budget
    mdp = product.mdp
    decomposition = product.decomposition
    start = product.initial_state(initial)
    T = decomposition.T
    outer = decomposition.outer
    sat = product.sat.ravel()
    n_actions = mdp.n_actions

    def absorbing_index(judged: np.ndarray) -> np.ndarray:
        return np.where(judged > 0, ACCEPT, REJECT)

    budget = MemoryBudget(memory_budget, used=product.memory_bytes)
    budget.reserve(_FIXED, "the unrolled product")
    start_verdict = int(verdict(decomposition, 0, sat[[start]])[0])
    layers = reachable_undecided(product, start, budget)
    # per action: lists of (global row, global column, probability) blocks, one per layer
    rows: list[list[np.ndarray]] = [[] for _ in range(n_actions)]
    cols: list[list[np.ndarray]] = [[] for _ in range(n_actions)]
    data: list[list[np.ndarray]] = [[] for _ in range(n_actions)]
    entries = np.zeros(n_actions, np.int64)  # per action, over all layers
    offset = 2  # index of the first state of the current layer
    for t in range(T):  # a loop over time layers; each step handles a whole layer at once
        codes = layers[t]
        if len(codes) == 0:
            continue
        s = codes // product.shape[1]
        counts = [
            int((matrix.indptr[s + 1] - matrix.indptr[s]).sum()) for matrix in mdp.transitions
        ]
        # refuse before building the layer: its triplets, kept, and the scratch of one action
        scratch = max(counts) * _SCRATCH_PER_ENTRY + len(codes) * 64
        budget.reserve(
            sum(counts) * _KEPT_PER_ENTRY + scratch,
            f"layer {t + 1} of the unrolled product ({sum(counts)} transitions)",
        )
        entries += counts
        next_codes = layers[t + 1]
        next_offset = offset + len(codes)
        for a in range(n_actions):  # a loop over actions
            row, code, probability = product.transitions_from(codes, a)
            # where each successor goes: its place in layer t+1, or reject/accept
            judged = verdict(decomposition, t + 1, sat[code])
            index = absorbing_index(judged)
            open_ = judged == 0
            index[open_] = next_offset + np.searchsorted(next_codes, code[open_])
            rows[a].append(offset + row.astype(np.int64))
            cols[a].append(index)
            data[a].append(probability)
        offset = next_offset
        budget.release(scratch)

    n_states = 2 + sum(len(codes) for codes in layers[:T])
    # the states' arrays, then one action's matrix at a time: assembled (its scratch counts
    # the CSR kept), after which its triplets are dropped — they take more than the CSR
    budget.reserve(
        n_states * (_PER_STATE + n_actions * _PER_STATE_AND_ACTION)
        + (int(entries.max()) + 2) * _ASSEMBLY_PER_ENTRY,
        f"the unrolled product's {n_states} states and {int(entries.sum())} transitions",
    )
    layer_sizes = np.array([len(codes) for codes in layers[:T]], np.int64)
    layer_bounds = np.concatenate([[2], 2 + np.cumsum(layer_sizes)]).astype(np.int64)
    n_states = int(layer_bounds[-1])
    M = product.shape[1]
    all_codes = np.concatenate([np.array([-1, -1], np.int64), *layers[:T]]).astype(np.int64)
    time = np.concatenate([[-1, -1], np.repeat(np.arange(T, dtype=np.int64), layer_sizes)])
    state = np.where(all_codes >= 0, all_codes // M, -1)
    monitor_state = np.where(all_codes >= 0, all_codes % M, -1)
    state[:2] = monitor_state[:2] = -1

    absorbing = np.array([REJECT, ACCEPT], np.int64)
    unrolled_matrices = []
    for a in range(n_actions):
        row = np.concatenate([absorbing, *rows[a]])
        col = np.concatenate([absorbing, *cols[a]])
        value = np.concatenate([np.ones(2), *data[a]])
        rows[a] = cols[a] = data[a] = []  # the layers' triplets, now copied
        # entries that meet in the same (row, column) — e.g. two successors both accepted —
        # are summed by the conversion; a sum of probabilities can round to just above 1
        matrix = sp.csr_matrix((value, (row, col)), shape=(n_states, n_states))
        np.minimum(matrix.data, 1.0, out=matrix.data)
        unrolled_matrices.append(matrix)

    initial_index = 2 if start_verdict == 0 else (ACCEPT if start_verdict > 0 else REJECT)
    verdict_value = np.zeros(n_states)
    verdict_value[REJECT], verdict_value[ACCEPT] = -1.0, 1.0
    valuations = {
        "time": time.astype(np.float64),
        "state": state.astype(np.float64),
        "monitor": monitor_state.astype(np.float64),
        "verdict": verdict_value,
    }
    # the matrices are fresh canonical CSR float64: taken as they are (still checked), not copied
    unrolled_mdp = MDP.from_checked(unrolled_matrices, valuations, mdp.actions, initial_index)
    labels = {
        "init": np.arange(n_states) == initial_index,
        "accept": np.arange(n_states) == ACCEPT,
        "reject": np.arange(n_states) == REJECT,
    }
    for array in (*labels.values(), time, state, monitor_state, layer_bounds):
        array.flags.writeable = False
    return UnrolledProduct(
        mdp=unrolled_mdp,
        labels=MappingProxyType(labels),
        time=time,
        state=state,
        monitor_state=monitor_state,
        layer_bounds=layer_bounds,
        initial=initial_index,
        horizon=T,
        outer=outer,
        memory_bytes=budget.peak,
    )


def reachability_probability(unrolled: UnrolledProduct, maximise: bool = True) -> np.ndarray:
    """Optimal ``Pr[F accept]`` from every unrolled state, by backward induction over layers.

    The unrolled MDP is acyclic apart from the self-loops of reject and accept, and a layer-t
    state moves only to layer t+1 or to reject/accept; so one pass from the last layer to
    the first, each layer taking the best action's expected value of already final values,
    is exact (the plain reference the tests hold Storm and the solvers to).

    Parameters
    ----------
    unrolled : UnrolledProduct
    maximise : bool, optional
        Maximum over policies (default; Problem 1) or minimum.

    Returns
    -------
    numpy.ndarray of float64, shape ``(n_states,)``
        ``values[unrolled.initial]`` is Problem 1's value.

    Examples
    --------
    A fair coin decides ``F[0,0] G[0,0] x > 0`` at t = 0 — already in the initial state — and
    then ``F[0,1] G[0,0] x > 0`` by t = 1:

    >>> from stlverify.mdp.model import MDP
    >>> coin = MDP([[[0.5, 0.5], [0.5, 0.5]]], {"x": [0.0, 1.0]}, initial=0)
    >>> reachability_probability(unrolled_product(coin, "F[0,0] G[0,0] x > 0")).tolist()
    [0.0, 1.0]
    >>> unrolled = unrolled_product(coin, "F[0,1] G[0,0] x > 0")
    >>> float(reachability_probability(unrolled)[unrolled.initial])
    0.5
    """
    values = np.zeros(unrolled.n_states)
    values[ACCEPT] = 1.0
    bounds = unrolled.layer_bounds
    for t in reversed(range(len(bounds) - 1)):  # a loop over time layers
        start, stop = int(bounds[t]), int(bounds[t + 1])
        if start == stop:
            continue
        expected = np.stack([matrix[start:stop] @ values for matrix in unrolled.mdp.transitions])
        # over the enabled actions only (docs/semantics.md, "Enabled actions")
        expected[~unrolled.mdp.enabled[start:stop].T] = -np.inf if maximise else np.inf
        values[start:stop] = expected.max(axis=0) if maximise else expected.min(axis=0)
    return values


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
    >>> from stlverify.solve.backward import solve_probability
    >>> world = GridWorld(6, 6)
    >>> product = AutomatonProduct(world, "F[0,5] (x>1 U[0,2] y>2)")
    >>> unrolled = unroll_automaton(product, 0)
    >>> value = reachability_probability(unrolled)[unrolled.initial]
    >>> bool(abs(value - solve_probability(product, 0).probability) < 1e-12)
    True
    """
    if not isinstance(product, AutomatonProduct):
        raise StlVerifyError(
            f"product: expected an AutomatonProduct, got {type(product).__name__}"
        )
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
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "automaton.drn"
    >>> export_drn(unrolled.mdp, path, unrolled.labels).states == unrolled.n_states
    True
    """
    product = AutomatonProduct(mdp, formula, memory_budget=memory_budget)
    return unroll_automaton(product, initial, memory_budget)
