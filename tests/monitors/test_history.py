"""Tests of the τ-MDP's history monitor against brute-force enumeration of state sequences.

Feasible histories are found by listing all |S|^n sequences and keeping those whose consecutive
pairs are edges; counts come from numpy matrix powers; a history's verdict from a plain recursive
STL evaluator (and from :func:`stlverify.stl.semantics.satisfies`) on the window's valuations.
"""

import itertools
import operator
from collections import namedtuple

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import Tally, steered_formulas
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlverify.errors import SizeError
from stlverify.monitors import HistoryMonitor, count_feasible_histories
from stlverify.stl.ast import Always, And, Eventually, Implies, Not, Or, Predicate
from stlverify.stl.fragment import decompose
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies

COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}
GRID = [k / 2 for k in range(-6, 7)]


def holds(formula, signal, t):
    """Whether `signal` satisfies `formula` at time `t` (discrete-time STL, by the definition)."""
    if isinstance(formula, Predicate):
        value = 0.0
        for name, coefficient in formula.terms:
            value = value + coefficient * float(signal[name][t])
        return COMPARE[formula.op](value, formula.bound)
    if isinstance(formula, Not):
        return not holds(formula.operand, signal, t)
    if isinstance(formula, And):
        return holds(formula.left, signal, t) and holds(formula.right, signal, t)
    if isinstance(formula, Or):
        return holds(formula.left, signal, t) or holds(formula.right, signal, t)
    if isinstance(formula, Implies):
        return (not holds(formula.left, signal, t)) or holds(formula.right, signal, t)
    if isinstance(formula, Eventually):
        return any(holds(formula.operand, signal, t + k) for k in range(formula.a, formula.b + 1))
    if isinstance(formula, Always):
        return all(holds(formula.operand, signal, t + k) for k in range(formula.a, formula.b + 1))
    raise AssertionError(f"unexpected node {formula!r}")


def leaves(inner):
    """The state formulas ϕ_i and the largest d_i, read off φ's tree."""
    if isinstance(inner, And | Or):
        left, right = leaves(inner.left), leaves(inner.right)
        return left[0] + right[0], max(left[1], right[1])
    return [inner.operand], inner.b


def feasible(adjacency, n):
    """Every sequence of n states whose consecutive pairs are edges, by brute force."""
    S = len(adjacency)
    return {
        seq
        for seq in itertools.product(range(S), repeat=n)
        if all(adjacency[u][v] for u, v in itertools.pairwise(seq))
    }


def walks(adjacency, n):
    """1ᵀ · Adj^(n−1) · 1 with numpy."""
    A = np.array(adjacency, dtype=np.int64)
    return int(np.ones(len(A), np.int64) @ np.linalg.matrix_power(A, n - 1) @ np.ones(len(A)))


@st.composite
def graphs(draw, max_states=4, min_states=1):
    """A random sparse adjacency (every state has a successor, as in an MDP's)."""
    S = draw(st.integers(min_states, max_states))
    rows = []
    for _ in range(S):
        row = draw(st.lists(st.booleans(), min_size=S, max_size=S))
        if not any(row):
            row[draw(st.integers(0, S - 1))] = True
        rows.append(row)
    return rows


Case = namedtuple("Case", "adjacency formula valuations monitor H")


@st.composite
def cases(draw, min_horizon=0):
    """(adjacency, formula, valuations, truth, monitor) with τ = H + 1 >= min_horizon + 1."""
    adjacency = draw(graphs(min_states=2))  # one state has one full history: one verdict
    S = len(adjacency)
    # mostly thresholds between -1, 0 and 1, which split the GRID values (tests/conftest.py)
    formula = draw(steered_formulas(values=(-1, 0, 1), max_bound=3, max_subformulas=3))
    states, H = leaves(formula.operand)
    assume(H >= min_horizon)
    valuations = {}
    for name in ("x", "y"):
        column = draw(st.lists(st.sampled_from(GRID), min_size=S, max_size=S))
        if len(set(column)) == 1:  # a constant variable splits nothing
            column[-1] = GRID[(GRID.index(column[-1]) + 3) % len(GRID)]
        valuations[name] = np.array(column)
    truth = np.array([[holds(phi, valuations, s) for phi in states] for s in range(S)], dtype=bool)
    monitor = HistoryMonitor(sp.csr_matrix(np.array(adjacency)), decompose(formula), truth)
    if not full_sat_mixed(monitor):  # redraw 2 in 3 of the cases where φ is constant on them
        assume(draw(st.integers(0, 2)) == 0)
    return Case(adjacency, formula, valuations, monitor, H)


# Steering: a draw is trivial when every full history gets the same verdict; two in three of
# those are redrawn, and the share of the others is asserted at the end of this file.
TALLY = Tally()


def full_sat_mixed(monitor):
    """Some full history satisfies φ and another does not."""
    full = monitor.length == monitor.tau
    return len(set(np.asarray(monitor.sat)[full].tolist())) == 2


@settings(max_examples=80, deadline=None)
@given(cases())
def test_histories_are_exactly_the_feasible_sequences(case):
    adjacency, monitor, tau = case.adjacency, case.monitor, case.H + 1
    assert monitor.tau == tau
    listed = [monitor.history(i) for i in range(monitor.n_states)]
    assert len(set(listed)) == len(listed)
    for n in range(1, tau + 1):
        assert {h for h in listed if len(h) == n} == feasible(adjacency, n)
    assert monitor.n_full == walks(adjacency, tau) == len(feasible(adjacency, tau))
    assert monitor.n_states == sum(walks(adjacency, n) for n in range(1, tau + 1))
    assert monitor.length.tolist() == [len(h) for h in listed]
    assert monitor.last.tolist() == [h[-1] for h in listed]
    # index() inverts history(), one length at a time
    for n in range(1, tau + 1):
        indices = [i for i, h in enumerate(listed) if len(h) == n]
        assert monitor.index([listed[i] for i in indices]).tolist() == indices
    for s in range(len(adjacency)):
        assert monitor.history(monitor.initial_state(s)) == (s,)


@settings(max_examples=120, suppress_health_check=[HealthCheck.filter_too_much])
@given(cases())
def test_sat_of_a_full_history_is_stl_on_its_window(case):
    monitor, inner = case.monitor, case.formula.operand
    for i in range(monitor.n_states):
        history = monitor.history(i)
        if len(history) < monitor.tau:
            assert not monitor.sat[i]
            continue
        window = {name: values[list(history)] for name, values in case.valuations.items()}
        expected = holds(inner, window, 0)
        assert bool(monitor.sat[i]) == expected, (str(case.formula), history)
        assert satisfies(inner, window, 0) == expected
    TALLY.record("full histories", full_sat_mixed(monitor))


@settings(max_examples=80, deadline=None)
@given(cases())
def test_successors_append_then_shift_once_full(case):
    adjacency, monitor, tau = case.adjacency, case.monitor, case.H + 1
    indptr, next_state, next_history = monitor.successors()
    assert len(indptr) == monitor.n_states + 1
    for i in range(monitor.n_states):
        history = monitor.history(i)
        moves = {
            (int(s), monitor.history(int(j)))
            for s, j in zip(
                next_state[indptr[i] : indptr[i + 1]], next_history[indptr[i] : indptr[i + 1]]
            )
        }
        kept = history if len(history) < tau else history[1:]
        expected = {(v, kept + (v,)) for v in range(len(adjacency)) if adjacency[history[-1]][v]}
        assert moves == expected
        assert indptr[i + 1] - indptr[i] == len(expected)  # no duplicate moves


def test_successors_when_the_history_is_one_state():
    # τ = 1: a history is the current state alone, so every move (s -> v) leads to history (v,).
    rng = np.random.default_rng(7)
    formula = decompose(parse("F[0,3] G[0,0] x > 0"))
    for _ in range(10):
        S = int(rng.integers(2, 7))
        adjacency = rng.random((S, S)) < 0.5
        adjacency[np.arange(S), rng.integers(0, S, S)] = True
        monitor = HistoryMonitor(sp.csr_matrix(adjacency), formula, rng.random((S, 1)) < 0.5)
        assert monitor.tau == 1 and monitor.n_states == S
        indptr, _, next_history = monitor.successors()
        for i in range(S):
            targets = next_history[indptr[i] : indptr[i + 1]].tolist()
            assert [monitor.history(j) for j in targets] == [
                (int(v),) for v in np.flatnonzero(adjacency[i])
            ]


def test_one_state_histories_without_successors_are_right():
    # The τ = 1 parts that do work: the histories and their verdicts.
    adjacency = np.array([[1, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=bool)
    monitor = HistoryMonitor(
        sp.csr_matrix(adjacency),
        decompose(parse("F[0,3] G[0,0] x > 0")),
        np.array([[True], [False], [True]]),
    )
    assert monitor.tau == 1 and monitor.n_full == monitor.n_states == 3
    assert [monitor.history(i) for i in range(3)] == [(0,), (1,), (2,)]
    assert monitor.sat.tolist() == [True, False, True]


@settings(max_examples=100, deadline=None)
@given(graphs(max_states=5), st.integers(1, 6))
def test_count_feasible_histories_is_the_matrix_power(adjacency, length):
    expected = walks(adjacency, length)
    assert count_feasible_histories(sp.csr_matrix(np.array(adjacency)), length) == expected
    if len(adjacency) ** length <= 4096:
        assert expected == len(feasible(adjacency, length))


def test_count_feasible_histories_by_hand():
    # 0 -> 0, 0 -> 1, 1 -> 2, 2 -> 0: length 3 walks are 000 001 012 120 200 201
    adjacency = sp.csr_matrix(np.array([[1, 1, 0], [0, 0, 1], [1, 0, 0]]))
    assert [count_feasible_histories(adjacency, n) for n in (1, 2, 3)] == [3, 4, 6]
    with pytest.raises(ValueError, match="length >= 1"):
        count_feasible_histories(adjacency, 0)


def test_hand_worked_history_monitor():
    # The chain 0 -> 0, 0 -> 1, 1 -> 1 and φ = G[0,1] (x > 0), τ = 2, x = (0, 1):
    # full histories (0,0) (0,1) (1,1); only (1,1) keeps x > 0 on both states.
    adjacency = sp.csr_matrix(np.array([[1, 1], [0, 1]]))
    monitor = HistoryMonitor(
        adjacency, decompose(parse("F[0,4] G[0,1] x > 0")), np.array([[False], [True]])
    )
    assert [monitor.history(i) for i in range(monitor.n_states)] == [
        (0,),
        (1,),
        (0, 0),
        (0, 1),
        (1, 1),
    ]
    assert monitor.sat.tolist() == [False, False, False, False, True]
    indptr, _, next_history = monitor.successors()
    moves = {
        monitor.history(i): [monitor.history(j) for j in next_history[indptr[i] : indptr[i + 1]]]
        for i in range(monitor.n_states)
    }
    assert moves == {
        (0,): [(0, 0), (0, 1)],
        (1,): [(1, 1)],
        (0, 0): [(0, 0), (0, 1)],
        (0, 1): [(1, 1)],
        (1, 1): [(1, 1)],
    }


def test_index_refuses_infeasible_and_overlong_histories():
    adjacency = sp.csr_matrix(np.array([[1, 1], [0, 1]]))
    monitor = HistoryMonitor(
        adjacency, decompose(parse("F[0,4] G[0,1] x > 0")), np.array([[False], [True]])
    )
    with pytest.raises(KeyError, match="infeasible"):
        monitor.index([[1, 0]])
    with pytest.raises(KeyError, match="1 to 2 states"):
        monitor.index([[0, 0, 0]])


def test_histories_over_the_budget_are_refused():
    # 36 states all connected, τ = 4: 36^4 full histories cannot fit in a kilobyte.
    adjacency = sp.csr_matrix(np.ones((36, 36), dtype=bool))
    formula = decompose(parse("F[0,2] F[0,3] x > 0"))
    with pytest.raises(SizeError, match="memory budget"):
        HistoryMonitor(adjacency, formula, np.ones((36, 1), bool), memory_budget=1024)


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")
