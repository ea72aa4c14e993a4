"""stlverify.graphs against plain breadth-first searches and automata worked by hand."""

from collections import deque

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from scipy.sparse.csgraph import breadth_first_order

from stlverify.errors import SizeError, StlVerifyError
from stlverify.graphs import monitor_graph, product_graph
from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor, FlagMonitor, JointMonitor
from stlverify.product import FlagMDP, TauMDP, exact_product
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.strategies import instances


def _label(mdp, product, s):
    """Which ϕ_i state s satisfies, from STL's semantics on a one-sample signal."""
    signal = {name: mdp.signal[name][s : s + 1] for name in mdp.variables}
    return tuple(satisfies(sub.state_formula, signal) for sub in product.decomposition.subformulas)


def _plain_successors(mdp, product):
    """(s, m) -> set of (s', m'), from mdp.distribution and one-label monitor updates."""
    cache = {}

    def successors(s, m):
        if (s, m) not in cache:
            label = np.array([_label(mdp, product, s)])
            m_next = int(product.monitor.update(label)[0, m])
            cache[s, m] = {(int(t), m_next) for a in range(mdp.n_actions)
                           for t in mdp.distribution(s, a)[0]}
        return cache[s, m]

    return successors


def _plain_reachable(mdp, product, s0):
    successors = _plain_successors(mdp, product)
    start = (s0, product.monitor.initial)
    seen, queue = {start}, deque([start])
    while queue:
        for node in successors(*queue.popleft()):
            if node not in seen:
                seen.add(node)
                queue.append(node)
    return seen


@settings(max_examples=60, deadline=None)
@given(instances(n_states=(2, 5), n_actions=(1, 3), max_bound=3, max_subformulas=2))
def test_product_graph_nodes_are_a_plain_bfs(instance):
    mdp, formula, _ = instance
    for product in (FlagMDP(mdp, formula), exact_product(mdp, formula)):
        graph = product_graph(product, mdp.initial)
        assert set(graph.nodes) == _plain_reachable(mdp, product, mdp.initial)
        # a third count: scipy's BFS on the explicit product matrix
        explicit = sum(product.transition_matrix(a) for a in range(mdp.n_actions))
        order = breadth_first_order(sp.csr_matrix(explicit), product.initial_state(mdp.initial),
                                    return_predecessors=False)
        assert graph.number_of_nodes() == len(order)


@settings(max_examples=40, deadline=None)
@given(instances(n_states=(2, 4), n_actions=(1, 2), max_bound=2, max_subformulas=2))
def test_timed_product_graph_layers_are_a_plain_layered_bfs(instance):
    mdp, formula, _ = instance
    product = FlagMDP(mdp, formula)
    T = product.decomposition.T
    graph = product_graph(product, mdp.initial, horizon=T)
    successors = _plain_successors(mdp, product)
    layer = {(mdp.initial, product.monitor.initial)}
    for t in range(T + 1):
        assert {node[1:] for node in graph.nodes if node[0] == t} == layer
        layer = {after for node in layer for after in successors(*node)}
    assert all(graph.nodes[node]["time"] == node[0] for node in graph.nodes)
    assert graph.graph["initial"] == (0, mdp.initial, product.monitor.initial)


@settings(max_examples=60, deadline=None)
@given(instances(n_states=(2, 5), n_actions=(1, 3), max_bound=2, max_subformulas=2))
def test_product_graph_edges_carry_the_mdp_probabilities(instance):
    mdp, formula, _ = instance
    product = FlagMDP(mdp, formula)
    graph = product_graph(product, mdp.initial)
    P = mdp.to_dense()
    for (s, m) in graph.nodes:
        data = graph.nodes[s, m]
        assert (data["state"], data["monitor"]) == (s, m)
        assert data["sat"] == bool(product.sat[s, m])
        for a, name in enumerate(mdp.actions):
            out = [(v, p) for _, v, key, p in graph.out_edges((s, m), keys=True,
                                                              data="probability") if key == name]
            assert sorted(v[0] for v, _ in out) == np.flatnonzero(P[a, s]).tolist()
            assert all(p == P[a, s, v[0]] for v, p in out)


def test_tau_graph_nodes_are_the_feasible_histories_from_the_start():
    world = GridWorld(3, 3)
    tau = TauMDP(world, "F[0,4] G[0,2] (x > 2)")
    graph = product_graph(tau, 4)
    # plain enumeration: histories of at most tau states, each step a move some action makes
    moves = {s: set(world.successors(s).tolist()) for s in range(world.n_states)}
    seen, queue = {(4,)}, deque([(4,)])
    while queue:
        history = queue.popleft()
        for t in moves[history[-1]]:
            after = (history + (t,))[-tau.tau:]
            if after not in seen:
                seen.add(after)
                queue.append(after)
    assert set(graph.nodes) == seen
    assert all(graph.nodes[h]["state"] == h[-1] for h in graph.nodes)
    # a full history is satisfied iff G[0,2] x > 2 holds on it: all in the last column
    for h in graph.nodes:
        if len(h) == tau.tau:
            assert graph.nodes[h]["sat"] == all(s % 3 == 2 for s in h)


def test_product_graph_refuses_bad_arguments_and_big_graphs():
    product = FlagMDP(GridWorld(4, 4), "F[0,3] G[0,1] (x > 2)")
    with pytest.raises(StlVerifyError, match="horizon: expected None or an integer >= 0"):
        product_graph(product, 0, horizon=-1)
    with pytest.raises(StlVerifyError, match="product: expected a Product"):
        product_graph(GridWorld(2, 2), 0)
    with pytest.raises(SizeError, match="a graph of"):
        product_graph(product, 0, memory_budget=10_000)


# ---------------------------------------------------------------------------------------------
# Monitor automata, worked by hand


def test_flag_automaton_of_an_eventually():
    # F[0,2]: the flag jumps to 2 when x > 0 holds and counts down otherwise; sat = k > 0 or x
    graph = monitor_graph(FlagMonitor(parse("G[0,5] F[0,2] x > 0")))
    expected = {(0, 0, "0", False), (0, 2, "1", True), (1, 0, "0", True),
                (1, 2, "1", True), (2, 1, "0", True), (2, 2, "1", True)}
    assert set(graph.edges(keys=True, data="sat")) == expected
    assert dict(graph.nodes(data="counters")) == {0: (0,), 1: (1,), 2: (2,)}
    assert graph.graph["initial"] == 0 and graph.nodes[0]["initial"]


def test_exact_automaton_with_a_delay_line():
    # F[0,3] (G[0,0] x > 0 & F[0,1] y > 0): H = 1. Sub-formula 0 needs x one step ago (a delay
    # bit, no counter); sub-formula 1 needs y now or one step ago (a counter 0..1). State
    # m = 2·(x held last step) + (y held last step); the next state is the label itself, and
    # sat = x held last step and (y held last step or y holds now).
    graph = monitor_graph(ExactMonitor(parse("F[0,3] (G[0,0] x > 0 & F[0,1] y > 0)")))
    assert sorted(graph.nodes) == [0, 1, 2, 3]
    edges = set(graph.edges(keys=True, data="sat"))
    expected = set()
    for m in range(4):
        for bx in (0, 1):
            for by in (0, 1):
                sat = m // 2 == 1 and (m % 2 == 1 or by == 1)
                expected.add((m, 2 * bx + by, f"{bx}{by}", sat))
    assert edges == expected
    assert graph.graph["subformulas"] == ["G[0,0] (x > 0)", "F[0,1] (y > 0)"]


def test_monitor_graph_on_given_labels_and_unreachable_states():
    monitor = FlagMonitor(parse("G[0,5] F[0,2] x > 0"))
    # only states where x > 0 fails: from 0 nothing else is reached
    only_false = monitor_graph(monitor, labels=np.array([[False]]))
    assert list(only_false.edges(keys=True)) == [(0, 0, "0")]
    everything = monitor_graph(monitor, labels=np.array([[False]]), reachable=False)
    assert sorted(everything.edges(keys=True)) == [(0, 0, "0"), (1, 0, "0"), (2, 1, "0")]
    with pytest.raises(StlVerifyError, match=r"expected a bool array of shape \(L, 1\)"):
        monitor_graph(monitor, labels=np.array([[0, 1]]))


def test_monitor_graph_of_a_product_labelling():
    world = GridWorld(6, 6)
    product = FlagMDP(world, "G[0,12] (F[0,2] (x>1 & x<2 & y>3 & y<4) & F[0,2] (x>2 & x<3))")
    graph = monitor_graph(product.monitor, labels=product.labelling.classes)
    # no cell is in both regions, so label "11" never occurs
    assert {key for _, _, key in graph.edges(keys=True)} == {"00", "01", "10"}
    # counters (k0, k1) in 0..2 each; (2, 2) and (1, 1) would need both regions at one step
    assert sorted(graph.nodes) == [0, 1, 2, 3, 5, 6, 7]
    assert {graph.nodes[m]["counters"] for m in graph.nodes} == {
        (0, 0), (0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)}


def test_one_state_chain_product_graph():
    loop = MDP([[[1.0]]], {"x": [1.0]}, initial=0)
    graph = product_graph(FlagMDP(loop, "G[0,2] F[0,1] x > 0"))
    # flag 0 at the start, then 1 for ever
    assert sorted(graph.edges(keys=True, data="probability")) == [
        ((0, 0), (0, 1), "a0", 1.0), ((0, 1), (0, 1), "a0", 1.0)]


def test_joint_monitor_graph_is_the_pairs_of_its_two_automata():
    spec = parse("F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)")
    reader, judge = FlagMonitor(spec), ExactMonitor(spec)
    graph = monitor_graph(JointMonitor(reader, judge))
    first, second = monitor_graph(reader), monitor_graph(judge)
    # plain BFS on pairs, each component moving in its own automaton under the same label
    step = {}
    for automaton, table in ((first, {}), (second, {})):
        for m, target, key in automaton.edges(keys=True):
            table[m, key] = target
        step[automaton is first] = table
    start = (reader.initial, judge.initial)
    seen, queue = {start}, deque([start])
    while queue:
        r, j = queue.popleft()
        for key in ("00", "01", "10", "11"):
            after = (step[True][r, key], step[False][j, key])
            if after not in seen:
                seen.add(after)
                queue.append(after)
    assert set(graph.nodes) == {r * judge.n_states + j for r, j in seen}
    # the joint verdict is the judge's
    judge_sat = {(m, key): sat for m, _, key, sat in second.edges(keys=True, data="sat")}
    for m, _, key, sat in graph.edges(keys=True, data="sat"):
        assert sat == judge_sat[m % judge.n_states, key]
