"""Graph-based precomputation: where the satisfaction probability is 0 or 1 without numbers.

Probabilistic model checkers find the states with probability 0 or 1 from the transition
graph alone before any arithmetic (Prob0/Prob1 in Baier and Katoen, ch. 10). Two uses here:

- :func:`settled_rows` — inside backward induction, at each step, the MDP states all of whose
  successors (under every action) have value 0 in every monitor state, or 1 in every one. Their
  value is known and their rows are skipped; on large grids, where a ``G`` formula fails early
  almost everywhere, most rows are.
- :func:`zero_one_sets` — the exact per-layer sets of product states with max (or min)
  probability 0 and 1, by Boolean backward induction on the support of the transitions. Tests
  hold the numbers to them; users can ask which states are hopeless or safe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from stlverify.budget import MemoryBudget
from stlverify.product import Product
from stlverify.solve.objective import decide, undecided

__all__ = ["settled_rows", "ZeroOneSets", "zero_one_sets", "reachable_undecided"]


def settled_rows(
    adjacency: sp.csr_matrix, values_next: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """MDP states whose expected next value is known from the graph: all-0 or all-1 successors.

    Parameters
    ----------
    adjacency : csr_matrix of bool, shape ``(S, S)``
        Union of the actions' supports (:meth:`stlverify.mdp.model.MDP.adjacency`).
    values_next : ndarray, shape ``(S, M)``
        Values one step later.

    Returns
    -------
    active : ndarray of bool, shape ``(S,)``
        Rows that still need computing.
    known : ndarray of float64, shape ``(S,)``
        The expected next value, for every action and monitor state, of the other rows (0 or 1).

    Examples
    --------
    >>> import numpy as np, scipy.sparse as sp
    >>> chain = sp.csr_matrix(np.array([[1, 1, 0], [0, 1, 0], [0, 0, 1]], bool))
    >>> values = np.array([[0.0, 0.5], [0.0, 0.0], [1.0, 1.0]])
    >>> active, known = settled_rows(chain, values)
    >>> active.tolist(), known.tolist()
    ([True, False, False], [0.0, 0.0, 1.0])
    """
    zero = ~values_next.any(axis=1)
    one = (values_next == 1.0).all(axis=1)
    degree = np.diff(adjacency.indptr)
    to_zero = adjacency @ zero.astype(np.int64)
    to_one = adjacency @ one.astype(np.int64)
    all_zero = to_zero == degree
    all_one = (to_one == degree) & ~all_zero
    return ~(all_zero | all_one), all_one.astype(np.float64)


@dataclass(frozen=True)
class ZeroOneSets:
    """Per-layer product states whose optimal probability is exactly 0 or 1.

    Attributes
    ----------
    zero, one : ndarray of bool, shape ``(T + 1, S, M)``
        For the maximum: no policy satisfies Φ (zero) / some policy surely does (one).
        For the minimum: some policy surely fails (zero) / every policy surely satisfies (one).
    maximise : bool
    """

    zero: np.ndarray
    one: np.ndarray
    maximise: bool


def zero_one_sets(product: Product, maximise: bool = True) -> ZeroOneSets:
    """Prob0/Prob1 for Problem 1 on a product, by Boolean backward induction over time.

    Parameters
    ----------
    product : stlverify.product.Product
        MDP × exact monitor (or any counter-monitor product).
    maximise : bool
        Sets for the maximal (default) or minimal probability.

    Returns
    -------
    ZeroOneSets

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.product import exact_product
    >>> product = exact_product(GridWorld(6, 6), "F[0,2] G[0,0] (x > 5 & y > 5)")
    >>> sets = zero_one_sets(product)
    >>> corner = 35 * product.shape[1] + product.monitor.initial
    >>> bool(sets.one[0].ravel()[corner]), bool(sets.zero[0].ravel()[0])  # in it; too far
    (True, True)
    """
    decomposition = product.decomposition
    T = decomposition.T
    S, M = product.shape
    patterns = [sp.csr_matrix(matrix, dtype=bool).astype(np.int64) for matrix in
                product.mdp.transitions]
    degrees = [np.diff(pattern.indptr) for pattern in patterns]
    zero = np.empty((T + 1, S, M), bool)
    one = np.empty((T + 1, S, M), bool)
    sat = product.sat
    one[T] = sat
    zero[T] = ~sat
    for t in range(T - 1, -1, -1):
        # per action: does every / some successor lie in the set at t + 1?
        some_one = np.zeros((S, M), bool)
        any_possible = np.zeros((S, M), bool)
        every_one = np.ones((S, M), bool)
        for pattern, degree in zip(patterns, degrees, strict=True):
            in_zero = _successor_counts(product, pattern, zero[t + 1])
            in_one = _successor_counts(product, pattern, one[t + 1])
            # an empty row (the action disabled there) is no choice at all
            offered = (degree > 0)[:, None]
            sure_one = offered & (in_one == degree[:, None])
            if maximise:
                any_possible |= in_zero < degree[:, None]  # some successor not hopeless
                some_one |= sure_one
            else:
                any_possible |= offered & (in_zero == degree[:, None])  # some action surely fails
                every_one &= sure_one | ~offered
        if maximise:
            continuation_zero, continuation_one = ~any_possible, some_one
        else:
            continuation_zero, continuation_one = any_possible, every_one
        one[t] = decide(decomposition, t, sat, continuation_one.astype(float)) == 1.0
        zero[t] = decide(decomposition, t, sat, (~continuation_zero).astype(float)) == 0.0
    return ZeroOneSets(zero, one, maximise)


def _successor_counts(product, pattern: sp.csr_matrix, members: np.ndarray) -> np.ndarray:
    """For every (s, m): how many successors (s', update(m)) lie in `members`."""
    counts = np.empty(product.shape, np.int64)
    values = members.astype(np.int64)
    for label, rows in enumerate(product.labelling.rows):
        if len(rows):
            counts[rows] = pattern[rows] @ values[:, product.next_monitor[label]]
    return counts


def reachable_undecided(
    product: Product, initial_product_state: int, budget: MemoryBudget | None = None
) -> list[np.ndarray]:
    """Product states reachable at each time with Φ still undecided, forward from the start.

    Only these need values for the initial state's answer: a trajectory that has accepted or
    rejected stops mattering, and nothing else can be visited. They are the layers of the
    unrolled product (:mod:`stlverify.solve.unrolled`).

    Parameters
    ----------
    product : stlverify.product.Product
    initial_product_state : int
        ``s_0 · M + m_0``.
    budget : MemoryBudget, optional
        Reserved against layer by layer (:meth:`~stlverify.product.ProductModel.reachable_layers`).

    Returns
    -------
    list of ndarray of int64
        ``layers[t]``: sorted indices ``s · M + m`` of the undecided states at time t,
        ``t = 0 … T`` (the last one empty: the window at T decides).

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.product import exact_product
    >>> product = exact_product(GridWorld(6, 6), "F[0,3] G[0,0] (x > 5 & y > 5)")
    >>> [len(layer) for layer in reachable_undecided(product, product.initial_state(0))]
    [1, 4, 9, 0]
    """
    decomposition = product.decomposition
    sat = product.sat.ravel()

    def keep(codes: np.ndarray, t: int) -> np.ndarray:
        return undecided(decomposition, t, sat[codes])

    return product.reachable_layers(initial_product_state, decomposition.T, keep, budget)
