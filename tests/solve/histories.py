"""The brute-force references of tests/solve/test_general.py and test_robustness.py.

Expectimax over whole state histories, and the sum over trajectories of a fixed policy;
leaves are judged by stlverify.stl.semantics (``satisfies``, ``robustness``) on the
history's signal. Nothing of stlverify's monitors, products or solvers is used, except that a
fixed "automaton" policy is fed the monitor state it reads (the monitor is tested in
tests/monitors/test_compiled.py).
"""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import strategies as st

from stlverify.mdp.model import MDP
from stlverify.stl.semantics import satisfies


def signal_of(mdp, history):
    return {name: np.asarray(values)[list(history)] for name, values in mdp.signal.items()}


def optimum_over_histories(mdp, T, leaf, s0, best):
    """``best_π E^π[leaf(s_0 … s_T)]`` over deterministic history-dependent π, by expectimax."""
    P = mdp.to_dense()
    memo = {}

    def value(history):
        if len(history) == T + 1:
            return float(leaf(history))
        if history not in memo:
            s = history[-1]
            memo[history] = best(
                sum(P[a, s, s2] * value((*history, s2)) for s2 in np.flatnonzero(P[a, s]))
                for a in range(mdp.n_actions)
            )
        return memo[history]

    return value((s0,))


def satisfied(mdp, formula):
    return lambda history: satisfies(formula, signal_of(mdp, history))


def policy_value_over_trajectories(mdp, product, policy, leaf, s0, T=None):
    """``E^π[leaf(s_0 … s_T)]`` by the sum over trajectories, the policy fed the monitor's run."""
    P = mdp.to_dense()
    T = product.horizon if T is None else T
    truth = product.labelling.truth
    total = 0.0

    def walk(history, probability):
        nonlocal total
        t = len(history) - 1
        if t == T:
            total += probability * float(leaf(history))
            return
        states, _ = product.monitor.run(truth[list(history[:-1])])
        action = policy.action(t, history[-1], int(states[-1]))
        for s2 in np.flatnonzero(P[action, history[-1]]):
            walk((*history, s2), probability * P[action, history[-1], s2])

    walk((s0,), 1.0)
    return total



@st.composite
def small_mdps(draw):
    """2 or 3 states whose valuations split the atoms of POOL, 1 or 2 actions, random rows.

    Steered towards non-trivial problems: every state has its own x (so x > 1 and x >= 3 tell
    states apart), mostly two actions, rows put weight on a random successor and on the state
    itself.
    """
    S = draw(st.integers(2, 3))
    A = draw(st.sampled_from((2, 1, 2)))  # mostly two actions: Pmin and Pmax differ
    P = np.zeros((A, S, S))
    for a, s in itertools.product(range(A), range(S)):
        weights = np.array([draw(st.integers(0, 2)) for _ in range(S)], float)
        weights[draw(st.integers(0, S - 1))] += 1
        weights[s] += draw(st.integers(0, 1))
        P[a, s] = weights / weights.sum()
    x = draw(st.permutations((0.0, 2.0, 3.0)))[:S]
    y = [draw(st.sampled_from((0.0, 1.0))) for _ in range(S)]
    return MDP.from_dense(P, {"x": list(x), "y": y}, initial=draw(st.integers(0, S - 1)))


def open_formulas(formulas, least_states=4):
    """Formulas whose compiled monitor over all letters has at least `least_states` states.

    Steering only (no value is taken from the monitor): drops formulas decided by their first
    state or equivalent to a constant, which would make the problem trivial.
    """
    from stlverify.monitors.compiled import CompiledMonitor

    return formulas.filter(lambda formula: CompiledMonitor(formula).n_states >= least_states)
