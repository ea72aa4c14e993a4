"""Products and monitors as networkx graphs, for analysing and drawing them.

:func:`product_graph` is the part of a product (F-MDP, MDP × exact monitor, τ-MDP) reachable
from its initial state, optionally unrolled over time; :func:`monitor_graph` is a monitor's
automaton, one edge per label class. The reachable part is found on whole arrays, one
breadth-first layer at a time (sparse row selections per action, never a loop over states);
only the final graph is built edge by edge, as networkx needs. An MDP alone is
:meth:`stlverify.mdp.MDP.to_networkx`.

Examples
--------
Case study 1's F-MDP from (1.5, 1.5), and the flag automaton it runs (docs/semantics.md,
"Flags (F-MDP)"):

>>> from stlverify.mdp.gridworld import GridWorld
>>> from stlverify.product import FlagMDP
>>> world = GridWorld(6, 6)
>>> fmdp = FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)")
>>> graph = product_graph(fmdp, world.cell_of(1.5, 1.5))
>>> graph.number_of_nodes(), graph.graph["initial"]
(44, (7, 0))

Flag 0 everywhere but the corner cell 35, which is entered only from the region; flag 1 on
the 3 × 3 cells one move from the region: 35 + 9 nodes.
>>> automaton = monitor_graph(fmdp.monitor)
>>> sorted(automaton.edges(keys=True, data="sat"))
[(0, 0, '0', False), (0, 1, '1', False), (1, 0, '0', False), (1, 1, '1', True)]
"""

from __future__ import annotations

from typing import Any

import networkx as nx
import numpy as np

from stlverify.errors import SizeError, StlVerifyError
from stlverify.monitors import DEFAULT_MEMORY_BUDGET, CounterMonitor, JointMonitor
from stlverify.product import Product, TauMDP

__all__ = ["product_graph", "monitor_graph", "MAX_LABEL_BITS"]

#: Most sub-formulae :func:`monitor_graph` enumerates all ``2^n`` labels for.
MAX_LABEL_BITS = 16

# What networkx keeps per node and per edge of a MultiDiGraph with a few attributes, counted
# generously (dicts of dicts of dicts), for the memory check before building.
_BYTES_PER_NODE = 1024
_BYTES_PER_EDGE = 1024


def product_graph(
    product: Product | TauMDP,
    initial: int | None = None,
    horizon: int | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> nx.MultiDiGraph:
    """The product states reachable from the initial one, as a ``networkx.MultiDiGraph``.

    Nodes are ``(s, m)`` — MDP state and monitor state — for a :class:`~stlverify.product.
    Product` (:class:`~stlverify.product.FlagMDP`, :func:`~stlverify.product.exact_product`,
    ``FlagMDP.judged()``), and the history, a tuple of MDP states oldest first, for a
    :class:`~stlverify.product.TauMDP`. With `horizon`, the graph is unrolled over time: nodes
    are ``(t, s, m)`` (or ``(t, history)``) for the states reachable in exactly t steps,
    ``t = 0 … horizon``, and edges go from layer t to layer t + 1; ``horizon =
    product.decomposition.T`` gives every state a trajectory ``s_0 … s_T`` visits.

    Node attributes: ``state`` (the MDP state), ``sat`` (whether the window ending there
    satisfies φ, as the product computes it), and ``monitor`` (products) or ``history``
    (τ-MDP), and ``time`` when unrolled. Edge ``(u, v, key=action name)`` has ``action`` and
    ``probability``, one edge per positive probability. Graph attributes: ``initial`` (the
    initial node), ``actions``, ``horizon``.

    Parameters
    ----------
    product : Product or TauMDP
    initial : int, optional
        The initial MDP state; defaults to the MDP's.
    horizon : int, optional
        Unroll over ``0 … horizon`` steps; the stationary graph if None.
    memory_budget : int, optional
        Bytes the graph may take (counted generously, before building it); default 4 GiB.

    Returns
    -------
    networkx.MultiDiGraph

    Raises
    ------
    ModelError
        For a bad initial state.
    SizeError
        If the graph would exceed `memory_budget`.
    StlVerifyError
        For a bad `horizon` or `product`.

    Examples
    --------
    A coin flipped once a step; ``G[0,3] F[0,1] x > 0`` needs heads in every two steps. The
    flag is 1 after heads and 0 after tails; only tails with flag 0 fails the window:

    >>> from stlverify.mdp.model import MDP
    >>> from stlverify.product import FlagMDP
    >>> coin = MDP([[[0.5, 0.5], [0.5, 0.5]]], {"x": [0.0, 1.0]}, initial=0)
    >>> graph = product_graph(FlagMDP(coin, "G[0,3] F[0,1] x > 0"))
    >>> sorted(graph.nodes(data="sat"))
    [((0, 0), False), ((0, 1), True), ((1, 0), True), ((1, 1), True)]
    >>> timed = product_graph(FlagMDP(coin, "G[0,3] F[0,1] x > 0"), horizon=2)
    >>> [n for n in sorted(timed) if n[0] == 1]
    [(1, 0, 0), (1, 1, 0)]
    """
    if horizon is not None and (
        isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 0
    ):
        raise StlVerifyError(f"horizon: expected None or an integer >= 0, got {horizon!r}")
    horizon = None if horizon is None else int(horizon)
    if isinstance(product, Product):
        moves, n_states = _product_moves(product), product.n_states
    elif isinstance(product, TauMDP):
        moves, n_states = _tau_moves(product), product.n_states
    else:
        raise StlVerifyError(
            f"product: expected a Product (FlagMDP, exact_product) or a TauMDP, got "
            f"{type(product).__name__}"
        )
    start = product.initial_state(initial)
    layers, edges = _explore(moves, n_states, start, horizon)
    n_nodes = sum(len(layer) for layer in layers)
    n_edges = sum(len(source) for source, _, _, _ in edges)
    needed = n_nodes * _BYTES_PER_NODE + n_edges * _BYTES_PER_EDGE
    if needed > memory_budget:
        raise SizeError(
            f"a graph of {n_nodes} nodes and {n_edges} edges", needed, memory_budget
        )

    describe = _product_nodes(product) if isinstance(product, Product) else _tau_nodes(product)
    timed = horizon is not None
    graph = nx.MultiDiGraph(actions=list(product.mdp.actions), horizon=horizon)
    key_of = []  # per layer: code -> node
    for t, codes in enumerate(layers):
        keys, attributes = describe(codes)
        if timed:
            keys = _timed(product, keys, t)
            for attribute in attributes:
                attribute["time"] = t
        graph.add_nodes_from(zip(keys, attributes))
        key_of.append(dict(zip(codes.tolist(), keys)))
    names = product.mdp.actions
    for t, (source, target, action, probability) in enumerate(edges):
        here, there = key_of[t], key_of[t + 1 if timed else 0]
        graph.add_edges_from(
            (here[u], there[v], names[a], {"action": names[a], "probability": p})
            for u, v, a, p in zip(source.tolist(), target.tolist(), action.tolist(),
                                  probability.tolist())
        )
    graph.graph["initial"] = key_of[0][start]
    return graph


def monitor_graph(
    monitor: CounterMonitor | JointMonitor,
    labels: Any = None,
    reachable: bool = True,
) -> nx.MultiDiGraph:
    """A monitor's automaton as a ``networkx.MultiDiGraph``: one edge per label class.

    A label says which state formulas ϕ_i the state being left satisfies; it is written as a
    string of bits, bit i for ϕ_i (``"10"``: ϕ_0 holds, ϕ_1 does not). From monitor state m,
    a state of label ℓ leads to ``monitor.update(ℓ)[m]``: the edge ``(m, m', key=ℓ)``, whose
    attributes are ``label`` (a tuple of bool) and ``sat`` — whether the window ending in that
    state satisfies φ, ``monitor.sat(ℓ)[m]`` (docs/semantics.md, "Exact monitor": the verdict
    is read on entering a state, so it belongs to the pair of monitor state and label).

    Parameters
    ----------
    monitor : CounterMonitor or JointMonitor
        :class:`~stlverify.monitors.FlagMonitor`, :class:`~stlverify.monitors.ExactMonitor`,
        or a :class:`~stlverify.monitors.JointMonitor` of two.
    labels : array_like of bool, shape ``(L, n)``, optional
        The label classes to draw, e.g. ``product.labelling.classes`` for those an MDP has;
        default every one of the ``2^n`` labels.
    reachable : bool
        Only the monitor states reachable from the initial one under `labels` (default), or
        all ``monitor.n_states``.

    Returns
    -------
    networkx.MultiDiGraph
        Node attributes ``initial`` (bool), and ``counters`` (a tuple, one counter per
        sub-formula) for a counter monitor; graph attributes ``initial`` and ``subformulas``
        (their text, in label-bit order).

    Raises
    ------
    StlVerifyError
        For labels of the wrong shape, or more than :data:`MAX_LABEL_BITS` sub-formulae
        without `labels`.

    Examples
    --------
    The flag of ``G[0,5] F[0,2] x > 0`` counts down from 2 after ``x > 0`` last held:

    >>> from stlverify.stl.parse import parse
    >>> from stlverify.monitors import FlagMonitor
    >>> graph = monitor_graph(FlagMonitor(parse("G[0,5] F[0,2] x > 0")))
    >>> sorted(graph.edges(keys=True))
    [(0, 0, '0'), (0, 2, '1'), (1, 0, '0'), (1, 2, '1'), (2, 1, '0'), (2, 2, '1')]
    >>> [key for _, _, key, sat in graph.edges(keys=True, data="sat") if not sat]
    ['0']
    """
    n = monitor.n_subformulas
    if labels is None:
        if n > MAX_LABEL_BITS:
            raise StlVerifyError(
                f"labels: {n} sub-formulae have 2^{n} labels, over {MAX_LABEL_BITS} bits; "
                "pass the label classes to draw (e.g. product.labelling.classes)"
            )
        codes = np.arange(2**n)
        labels = ((codes[:, None] >> np.arange(n - 1, -1, -1)) & 1).astype(bool)
    else:
        labels = np.asarray(labels)
        if labels.ndim != 2 or labels.shape[1] != n or labels.dtype != bool:
            raise StlVerifyError(
                f"labels: expected a bool array of shape (L, {n}), got "
                f"{labels.dtype} of shape {labels.shape}"
            )
    next_state = monitor.update(labels)
    sat = monitor.sat(labels)
    if reachable:
        states = _reachable_monitor_states(next_state, monitor.initial, monitor.n_states)
    else:
        states = np.arange(monitor.n_states)
    keys = ["".join("1" if bit else "0" for bit in label) for label in labels.tolist()]
    graph = nx.MultiDiGraph(
        initial=int(monitor.initial),
        subformulas=[str(sub.formula) for sub in monitor.decomposition.subformulas],
    )
    counters = monitor.counters() if isinstance(monitor, CounterMonitor) else None
    graph.add_nodes_from(
        (m, {"initial": m == monitor.initial}
         | ({} if counters is None else {"counters": tuple(counters[m].tolist())}))
        for m in states.tolist()
    )
    label_tuples = [tuple(label) for label in labels.tolist()]
    for ell, key in enumerate(keys):  # a loop over label classes
        targets = next_state[ell, states].tolist()
        verdicts = sat[ell, states].tolist()
        graph.add_edges_from(
            (m, target, key, {"label": label_tuples[ell], "sat": verdict})
            for m, target, verdict in zip(states.tolist(), targets, verdicts)
        )
    return graph


# ---------------------------------------------------------------------------------------------
# Breadth-first search on arrays


def _product_moves(product: Product):
    """Successors of product states ``s·M + m``: per action, (source position, target, p)."""
    M = product.shape[1]
    class_of, next_monitor = product.labelling.class_of, product.next_monitor

    def moves(codes: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        s, m = np.divmod(codes, M)
        # the monitor moves on leaving (s, m), whatever the action and the next state
        m_next = next_monitor[class_of[s], m]
        out = []
        for matrix in product.mdp.transitions:  # a loop over actions
            block = matrix[s].tocoo()
            out.append((block.row, block.col.astype(np.int64) * M + m_next[block.row],
                        block.data))
        return out

    return moves


def _tau_moves(tau: TauMDP):
    def moves(codes: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        out = []
        for action in range(tau.n_actions):  # a loop over actions
            block = tau.transition_matrix(action)[codes].tocoo()
            out.append((block.row, block.col.astype(np.int64), block.data))
        return out

    return moves


def _explore(moves, n_states: int, start: int, horizon: int | None):
    """Layers of reachable codes and, per layer, the edges (source, target, action, p)."""
    layers = [np.array([start], np.int64)]
    edges = []
    seen = np.zeros(n_states, bool)
    seen[start] = True
    steps = 0
    while len(layers[-1]) and (horizon is None or steps < horizon):  # a loop over depth
        codes = layers[-1]
        found = moves(codes)
        source = np.concatenate([codes[row] for row, _, _ in found])
        target = np.concatenate([target for _, target, _ in found])
        action = np.concatenate(
            [np.full(len(row), a, np.int64) for a, (row, _, _) in enumerate(found)]
        )
        probability = np.concatenate([p for _, _, p in found])
        edges.append((source, target, action, probability))
        successors = np.unique(target)
        if horizon is None:
            successors = successors[~seen[successors]]
            seen[successors] = True
        layers.append(successors)
        steps += 1
    if horizon is None:
        # stationary graph: one node set; the last layer found nothing new
        layers = [np.sort(np.concatenate(layers))]
        edges = [tuple(np.concatenate(part) for part in zip(*edges))] if edges else []
    return layers, edges


def _reachable_monitor_states(next_state: np.ndarray, initial: int, n_states: int) -> np.ndarray:
    seen = np.zeros(n_states, bool)
    seen[initial] = True
    frontier = np.array([initial])
    while len(frontier):  # a loop over depth
        successors = np.unique(next_state[:, frontier])
        frontier = successors[~seen[successors]]
        seen[frontier] = True
    return np.flatnonzero(seen)


# ---------------------------------------------------------------------------------------------
# Node keys and attributes


def _product_nodes(product: Product):
    M = product.shape[1]
    sat = product.sat.ravel()

    def describe(codes: np.ndarray) -> tuple[list[tuple[int, int]], list[dict[str, Any]]]:
        s, m = np.divmod(codes, M)
        keys = list(zip(s.tolist(), m.tolist()))
        attributes = [
            {"state": state, "monitor": monitor, "sat": verdict}
            for (state, monitor), verdict in zip(keys, sat[codes].tolist())
        ]
        return keys, attributes

    return describe


def _tau_nodes(tau: TauMDP):
    def describe(codes: np.ndarray) -> tuple[list[tuple[int, ...]], list[dict[str, Any]]]:
        keys = [tau.histories.history(int(code)) for code in codes.tolist()]
        attributes = [
            {"state": history[-1], "history": history, "sat": verdict}
            for history, verdict in zip(keys, tau.sat[codes].tolist())
        ]
        return keys, attributes

    return describe


def _timed(product: Product | TauMDP, keys: list, t: int) -> list:
    if isinstance(product, Product):
        return [(t, *key) for key in keys]
    return [(t, key) for key in keys]
