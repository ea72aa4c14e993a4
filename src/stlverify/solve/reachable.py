"""Backward induction over the product states the initial state reaches with Φ undecided.

Problem 1's answer from one initial state needs values only where a trajectory from it can be
with Φ still open: states where Φ is decided are terminal (their value is the verdict, 1 or 0)
and the rest cannot be visited. On the paper's patrolling grids these are few — a counter
``k > 0`` of ``F[0,h] A`` means the agent was in A ``h − k + 1`` steps ago, so position and
counters are correlated — e.g. 13,060 of the 193,600 ``(s, m)`` pairs of a 40 × 40 grid with
h = 20. So the layers are explored forward jointly over ``(t, s, m)``
(:func:`~stlverify.solve.qualitative.reachable_undecided`: per time a sorted array of product
codes ``s · M + m``), then gone back over layer by layer, each step a pass over that layer's
codes only (:mod:`stlverify.product.reachable`, compiled in
:mod:`stlverify.product.reachable_kernels`). Work and memory follow the reachable states, not
``T · S · M``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlverify.budget import MemoryBudget
from stlverify.product import Product
from stlverify.product.core import COMPILED_FROM
from stlverify.product.reachable import (
    layer_backup_twin,
    layer_evaluate_twin,
    successor_values,
    verdict_mode,
)
from stlverify.solve.qualitative import reachable_undecided

__all__ = ["ReachableValue", "reachable_evaluation", "reachable_satisfaction"]


@dataclass(frozen=True, eq=False)
class ReachableValue:
    """Problem 1's value from one initial product state, computed over its reachable part.

    Attributes
    ----------
    value : float
        ``V_0`` of the initial product state (not clipped).
    layer_sizes : tuple of int
        Undecided product states reachable at each time ``t = 0 … T``.
    compiled : bool
        Whether the compiled kernel ran (else its NumPy twin).
    layers : tuple of ndarray of int64
        Those states, sorted product codes ``s · M + m`` per time.
    choices : tuple of ndarray of int16
        For an optimum, the first optimal action in each state of ``layers[t]``,
        ``t = 0 … T − 1`` (empty for an evaluation).
    """

    value: float
    layer_sizes: tuple[int, ...]
    compiled: bool
    layers: tuple[np.ndarray, ...] = ()
    choices: tuple[np.ndarray, ...] = ()

    def fill_policy(self, actions: np.ndarray) -> None:
        """Write the optimal actions into a ``(T, S, M)`` table at the reachable (t, s, m)."""
        for t, choice in enumerate(self.choices):  # a loop over time layers
            actions[t].reshape(-1)[self.layers[t]] = choice

    @property
    def reachable_states(self) -> int:
        """Undecided product states reachable over all layers, ``Σ_t |layer_t|``."""
        return sum(self.layer_sizes)


def reachable_satisfaction(
    product: Product,
    initial_product_state: int,
    maximise: bool = True,
    budget: MemoryBudget | None = None,
    compiled: bool | None = None,
) -> ReachableValue:
    """``max_π`` (or ``min_π``) ``Pr^π[Φ]`` from one product state, over its reachable part only.

    Parameters
    ----------
    product : stlverify.product.Product
        MDP × exact monitor (:func:`~stlverify.product.exact_product`).
    initial_product_state : int
        ``s_0 · M + m_0``.
    maximise : bool
        ``max_π`` (default) or ``min_π``.
    budget : MemoryBudget, optional
        The layers, the kernel's tables, each step's arrays and the optimal actions
        (``result.choices``, two bytes per state) are reserved here first.
    compiled : bool, optional
        Run the compiled kernel or its NumPy twin; they agree exactly. By default the
        kernel runs when the reachable state-action pairs number at least ``COMPILED_FROM``.

    Returns
    -------
    ReachableValue

    Raises
    ------
    SizeError
        If the search or a step would exceed `budget`.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.product import exact_product
    >>> world = GridWorld(6, 6)
    >>> product = exact_product(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> best = reachable_satisfaction(product, product.initial_state(world.cell_of(1.5, 1.5)))
    >>> round(best.value, 6), best.layer_sizes
    (0.999887, (1, 9, 16, 25, 40, 40, 40, 0))
    """
    layers, stacked, compiled, step = _prepare(product, initial_product_state, budget, compiled)
    transitions = product.mdp.transitions
    class_of, next_monitor = product.labelling.class_of, product.next_monitor
    sat = product.sat.ravel()
    decomposition = product.decomposition
    T = decomposition.T
    next_codes, next_values = layers[T], np.zeros(0)
    choices = [np.zeros(0, np.int16)] * T
    for t in range(T - 1, -1, -1):  # a loop over time layers, each one pass over its codes
        codes, mode = layers[t], verdict_mode(decomposition, t + 1)
        if budget is not None:
            budget.reserve(step(len(codes)), f"backward step {t} ({len(codes)} product states)")
        if compiled:
            from stlverify.product.reachable_kernels import layer_backup

            best, choice = layer_backup(stacked, product.n_actions, class_of, next_monitor, sat,
                                        codes, next_codes, next_values, mode, maximise)
        else:
            best, choice = layer_backup_twin(transitions, class_of, next_monitor, sat, codes,
                                             next_codes, next_values, mode, maximise)
        choices[t] = choice
        if budget is not None:
            # best stays as layer t's values, choice as its optimal actions
            budget.release(step(len(codes)) - best.nbytes - choice.nbytes)
            budget.release(next_values.nbytes)
        next_codes, next_values = codes, best
    return _answer(product, initial_product_state, layers, next_values, compiled, choices)


def reachable_evaluation(
    product: Product,
    initial_product_state: int,
    table_of,
    budget: MemoryBudget | None = None,
    compiled: bool | None = None,
) -> ReachableValue:
    """The exact ``Pr^π[Φ]`` of a deterministic policy from one product state, reachable part only.

    Parameters
    ----------
    product : stlverify.product.Product
        The product the policy is judged on.
    initial_product_state : int
    table_of : callable
        ``table_of(t, s, m)`` → the action taken at time t in product states ``(s, m)``
        (arrays of int64), as an integer array.
    budget, compiled
        As for :func:`reachable_satisfaction`.

    Returns
    -------
    ReachableValue
    """
    layers, stacked, compiled, step = _prepare(product, initial_product_state, budget, compiled)
    transitions = product.mdp.transitions
    class_of, next_monitor = product.labelling.class_of, product.next_monitor
    M = product.shape[1]
    sat = product.sat.ravel()
    decomposition = product.decomposition
    T = decomposition.T
    next_codes, next_values = layers[T], np.zeros(0)
    for t in range(T - 1, -1, -1):  # a loop over time layers
        codes, mode = layers[t], verdict_mode(decomposition, t + 1)
        if budget is not None:
            budget.reserve(step(len(codes)) + len(codes) * 24,
                           f"evaluation step {t} ({len(codes)} product states)")
        s, m = np.divmod(codes, M)
        chosen = np.asarray(table_of(t, s, m), np.int64)
        if compiled:
            from stlverify.product.reachable_kernels import layer_evaluate

            value = layer_evaluate(stacked, class_of, next_monitor, sat, codes, chosen,
                                   next_codes, next_values, mode)
        else:
            value = layer_evaluate_twin(transitions, class_of, next_monitor, sat, codes, chosen,
                                        next_codes, next_values, mode)
        if budget is not None:
            budget.release(step(len(codes)) + len(codes) * 24 - value.nbytes)
            budget.release(next_values.nbytes)
        next_codes, next_values = codes, value
    return _answer(product, initial_product_state, layers, next_values, compiled)


def _prepare(product, start, budget, compiled):
    """The forward layers, the kernel's tables if it runs, and each step's byte count."""
    A = product.n_actions
    if compiled is None:
        compiled = product.n_states * A >= COMPILED_FROM
    stacked = None
    if compiled:
        from stlverify.product.reachable_kernels import (
            forward_layers,
            reachable_tables,
            table_bytes,
        )

        needed = table_bytes(product.mdp)
        if budget is not None:
            budget.reserve(needed, "the compiled step's transition tables")
        stacked = reachable_tables(product.mdp)
        if budget is not None:
            budget.release(needed - stacked.nbytes)
        decomposition = product.decomposition
        modes = [verdict_mode(decomposition, t) for t in range(decomposition.T + 1)]
        layers = forward_layers(stacked, product.labelling.class_of, product.next_monitor,
                                product.sat.ravel(), start, modes, budget)
        edges = 0
    else:
        layers = reachable_undecided(product, start, budget)
        degree = np.diff(product.mdp.adjacency().indptr)
        # per code: its row's successors under one action, at most the union's
        edges = max((int(degree[layer // product.shape[1]].sum()) for layer in layers),
                    default=0)

    def step(n_codes: int) -> int:
        # best and choice; the twin per action: the rows' block (COO), targets, their values,
        # the search, the weights and the sums, and the codes' divmod
        if compiled:
            return n_codes * 10
        return n_codes * 10 + edges * 80 + n_codes * 64

    return layers, stacked, compiled, step


def _answer(product, start, layers, values_0, compiled, choices=()) -> ReachableValue:
    """V_0 of the start: its layer-0 value if undecided at 0, else the verdict."""
    sizes = tuple(len(layer) for layer in layers)
    if len(layers[0]):
        value = float(values_0[0])
    else:  # decided on entering at t = 0
        mode = verdict_mode(product.decomposition, 0)
        empty = np.zeros(0, np.int64)
        value = float(successor_values(np.array([start]), product.sat.ravel(), mode, empty,
                                       np.zeros(0))[0])
    return ReachableValue(value, sizes, compiled, tuple(layers), tuple(choices))
