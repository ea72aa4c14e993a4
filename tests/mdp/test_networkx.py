"""MDP.to_networkx and MDP.from_networkx: an exact round trip, and graphs built by hand."""

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.errors import ModelError
from stlverify.mdp import MDP, GridWorld


@st.composite
def models(draw):
    """Random MDPs with arbitrary float probabilities, names, valuations, maybe an initial."""
    n_states = draw(st.integers(1, 7))
    n_actions = draw(st.integers(1, 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    P = rng.random((n_actions, n_states, n_states))
    P[rng.random(P.shape) < 0.5] = 0.0
    P[:, np.arange(n_states), rng.integers(0, n_states, n_states)] += 0.1
    P /= P.sum(axis=2, keepdims=True)
    valuations = {f"v{i}": rng.normal(size=n_states) for i in range(draw(st.integers(0, 3)))}
    actions = draw(st.none() | st.lists(st.text(min_size=1, max_size=4), min_size=n_actions,
                                        max_size=n_actions, unique=True))
    names = draw(st.none() | st.lists(st.text(min_size=1, max_size=4), min_size=n_states,
                                      max_size=n_states, unique=True))
    initial = draw(st.none() | st.integers(0, n_states - 1))
    return MDP.from_dense(P, valuations, actions, initial, names)


@settings(max_examples=150, deadline=None)
@given(models())
def test_round_trip_is_exact(mdp):
    graph = mdp.to_networkx()
    back = MDP.from_networkx(graph)
    assert back == mdp
    for mine, theirs in zip(back.transitions, mdp.transitions):
        assert np.array_equal(mine.toarray(), theirs.toarray())  # bit for bit
    assert back.actions == mdp.actions and back.state_names == mdp.state_names
    assert back.initial == mdp.initial and back.variables == mdp.variables
    for name in mdp.variables:
        assert np.array_equal(back.signal[name], mdp.signal[name])


@settings(max_examples=100, deadline=None)
@given(models())
def test_graph_has_one_edge_per_positive_probability(mdp):
    graph = mdp.to_networkx()
    P = mdp.to_dense()
    assert graph.number_of_nodes() == mdp.n_states
    assert graph.number_of_edges() == int((P > 0).sum())
    for s, t, key, data in graph.edges(keys=True, data=True):
        a = mdp.actions.index(key)
        assert data["action"] == key and data["probability"] == P[a, s, t]


def test_round_trip_of_the_paper_grid_and_through_a_relabelled_graph():
    world = GridWorld(4, 3, initial=5)
    assert MDP.from_networkx(world.to_networkx()) == MDP(
        world.transitions, world.valuations, world.actions, 5
    )
    # nodes that are not 0..S-1 are numbered in node order and named str(node)
    graph = nx.relabel_nodes(world.to_networkx(), {s: f"c{s}" for s in range(12)})
    graph.graph["initial"] = "c5"
    relabelled = MDP.from_networkx(graph)
    assert relabelled.state_names == tuple(f"c{s}" for s in range(12))
    assert relabelled.initial == 5
    assert all((m != o).nnz == 0 for m, o in zip(relabelled.transitions, world.transitions))


def test_a_graph_built_by_hand():
    graph = nx.DiGraph()
    graph.add_node(1, valuation={"x": 2.0})
    graph.add_node(0, valuation={"x": 1.0})          # node order differs from index order
    graph.add_edge(0, 1, action="go", probability=0.25)
    graph.add_edge(0, 0, action="go", probability=0.75)
    graph.add_edge(1, 1, action="go", probability=1.0)
    mdp = MDP.from_networkx(graph)
    assert mdp.to_dense().tolist() == [[[0.75, 0.25], [0.0, 1.0]]]
    assert mdp.signal["x"].tolist() == [1.0, 2.0]
    assert mdp.state_names is None and mdp.initial is None and mdp.actions == ("go",)


def test_multigraph_keys_stand_in_for_missing_actions():
    graph = nx.MultiDiGraph()
    graph.add_nodes_from([0, 1])
    graph.add_edge(0, 1, key="a", probability=1.0)
    graph.add_edge(0, 0, key="b", probability=1.0)
    graph.add_edge(1, 1, key="a", probability=1.0)
    graph.add_edge(1, 1, key="b", probability=1.0)
    mdp = MDP.from_networkx(graph)
    assert mdp.actions == ("a", "b")
    assert mdp.to_dense().tolist() == [[[0.0, 1.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]]


@pytest.mark.parametrize(("build", "match"), [
    (lambda g: nx.Graph(g), "expected a networkx DiGraph"),
    (lambda g: g.remove_edge(0, 1, "go") or g, r"row \(state 0, action 'go'\) sums to 0.5"),
    (lambda g: (g.add_edge(1, 0, "go", action="go", probability=0.5), g)[1],
     r"row \(state 1, action 'go'\) sums to 1.5"),
    (lambda g: g.edges[0, 1, "go"].pop("probability") and g, "edge .*no 'probability'"),
    (lambda g: g.nodes[1]["valuation"].pop("x") and g, "node 1: no value of variable 'x'"),
    (lambda g: g.graph.update(initial=7) or g, "initial state 7 is not a node"),
    (lambda g: g.edges[0, 1, "go"].update(probability=-0.5) or g, "negative"),
])
def test_bad_graphs_are_model_errors(build, match):
    mdp = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, actions=["go"], initial=0)
    with pytest.raises(ModelError, match=match):
        MDP.from_networkx(build(mdp.to_networkx()))
