"""The one backward engine (stlverify.solve.reachable) on every monitor: counters and the DFA.

References computed another way: the expectimax over histories on masked models
(``conftest.brute_force_optimum``, which judges whole trajectories by STL's semantics and
chooses among the actions whose rows are not empty), the counter monitor's engine on the
paper's fragment, the sum over the monitor states of the whole automaton (the per-layer
numbering is checked against ``CompiledMonitor.next_state``), and the twins against the
kernels bit for bit on the compiled monitor's tables.
"""

import itertools

import numpy as np
import pytest
from conftest import Tally, brute_force_optimum, masked_models, split_formulas
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.mdp.model import MDP
from stlverify.monitors.compiled import Verdict
from stlverify.policy import Policy
from stlverify.product import exact_product
from stlverify.product.automaton import AutomatonProduct
from stlverify.product.layers import AutomatonLayers, JointLayers
from stlverify.product.reachable import (
    LocalModel,
    forward_step_twin,
    layer_backup_twin,
    layer_evaluate_twin,
)
from stlverify.product.reachable_kernels import forward_step, layer_backup, layer_evaluate
from stlverify.solve.backward import solve_satisfaction
from stlverify.solve.backward import evaluate_probability, solve_probability
from stlverify.solve.reachable import reachable_satisfaction
from stlverify.stl.ast import Predicate
from stlverify.strategies import bounded_formulas

TALLY = Tally()

#: Atoms between the values 0, 1, 2 that masked_models draws.
POOL = (
    Predicate.of({"x": 1}, ">", 0.5),
    Predicate.of({"x": 1}, ">", 1.5),
    Predicate.of({"y": 1}, ">", 0.5),
)


def masked_mdp(model):
    P, valuations, s0, _ = model
    return MDP.from_dense(P, valuations, initial=s0)


@settings(max_examples=50, deadline=None)
@given(model=masked_models(n_states=(2, 3), n_actions=(2, 3)),
       formula=bounded_formulas(POOL, max_depth=3, max_horizon=5),
       compiled=st.booleans(), keep_trivial=st.booleans())
def test_the_engine_on_the_compiled_monitor_is_expectimax_on_masked_models(
        model, formula, compiled, keep_trivial):
    mdp = masked_mdp(model)
    product = AutomatonProduct(mdp, formula)
    s0 = mdp.initial
    values = {}
    for best, maximise in ((max, True), (min, False)):
        expected = brute_force_optimum(mdp, formula, s0, best)
        result = solve_probability(product, s0, maximise, compiled=compiled)
        assert result.probability == pytest.approx(expected, abs=1e-12)
        # its policy takes only enabled actions and attains the value
        assert evaluate_probability(product, result.policy, s0) == pytest.approx(
            expected, abs=1e-12)
        # every_state widens the layers: the same value at the start, the same engine
        wide = solve_probability(product, s0, maximise, every_state=True, compiled=compiled)
        assert wide.values[s0, product.monitor.initial] == pytest.approx(expected, abs=1e-12)
        for s in range(mdp.n_states):
            assert wide.values[s, product.monitor.initial] == pytest.approx(
                brute_force_optimum(mdp, formula, s, best), abs=1e-12)
        values[maximise] = expected
    TALLY.steer("expectimax", values[True] != values[False] or 0 < values[True] < 1,
                keep_trivial)


@settings(max_examples=40, deadline=None)
@given(model=masked_models(n_states=(2, 3), n_actions=(2, 3)),
       formula=split_formulas(("x", "y"), (0, 1, 2), max_bound=2),
       keep_trivial=st.booleans())
def test_counter_and_compiled_monitor_agree_on_the_fragment(model, formula, keep_trivial):
    # one decided-window rule and one tie rule: both monitors give the optimum, and the
    # counter's optimal policy attains it when judged on the compiled monitor too
    mdp = masked_mdp(model)
    counter, automaton = exact_product(mdp, formula), AutomatonProduct(mdp, formula)
    s0 = mdp.initial
    for maximise in (True, False):
        by_counter = solve_satisfaction(counter, s0, maximise)
        by_dfa = solve_probability(automaton, s0, maximise)
        assert by_dfa.probability == pytest.approx(by_counter.probability, abs=1e-12)
    TALLY.steer("fragment", 0 < by_counter.probability < 1, keep_trivial)


def test_a_decided_start_is_its_verdict_on_both_monitors():
    # engine-merge-notes: row (0.7, 0.2, 0.1), F[0,2] x > 0 from a state with x > 0 is
    # satisfied on entering at t = 0, whatever the actions: exactly 1 on both monitors
    P = np.array([[[0.7, 0.2, 0.1], [0, 1, 0], [0, 0, 1]],
                  [[0.5, 0.5, 0.0], [0, 1, 0], [0, 0, 1]]])
    mdp = MDP.from_dense(P, {"x": [1.0, 0.0, 0.0]}, initial=0)
    spec = "F[0,2] G[0,0] x > 0"
    assert solve_satisfaction(exact_product(mdp, spec), 0).probability == 1.0
    assert solve_probability(AutomatonProduct(mdp, spec), 0).probability == 1.0
    assert solve_probability(AutomatonProduct(mdp, spec), 0, every_state=True).values[
        0, 0] == 1.0


def test_ties_go_to_the_first_enabled_best_action_on_every_path():
    # actions 0 and 1 move alike (an exact tie), action 2 is worse; state 0 offers all
    # three, state 1 only 1 and 2. The first enabled best: action 0 in state 0, 1 in state 1.
    go = [[0.0, 0.5, 0.5], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]]
    worse = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    P = np.array([go, go, worse])
    P[0, 1] = 0.0  # action 0 disabled in state 1
    mdp = MDP.from_dense(P, {"x": [0.0, 0.0, 1.0]}, initial=0)
    spec = "F[0,3] G[0,0] x > 0.5"
    for result in (solve_satisfaction(exact_product(mdp, spec), 0),
                   solve_satisfaction(exact_product(mdp, spec), 0, every_state=True),
                   solve_probability(AutomatonProduct(mdp, spec), 0),
                   solve_probability(AutomatonProduct(mdp, spec), 0, compiled=True),
                   solve_probability(AutomatonProduct(mdp, spec), 0, every_state=True)):
        # the counter's and the automaton's monitor start in their state 0
        assert result.policy.action(0, 0, 0) == 0
        m1 = 0
        if isinstance(result.policy.monitor, AutomatonLayers):
            m1 = int(result.policy.monitor.monitor.next_state[0, 0])
        assert result.policy.action(1, 1, m1) == 1


def test_a_window_adds_one_monitor_state_per_layer_not_k():
    from stlverify.mdp.gridworld import GridWorld

    world = GridWorld(8, 8)
    for k in (20, 40):
        product = AutomatonProduct(world, f"(x < 7) U[0,{k}] (x > 7 & y > 7)")
        layers = product.monitor_layers
        assert product.monitor.n_states >= k  # the whole automaton counts every window
        assert layers.width == 1  # each layer: the one open residual
        # the engine's layers settle: one table for the steps of the window
        assert layers.next_monitor(3) is layers.next_monitor(k // 2)
    # G[0,1000] (r -> F[0,20] g): some twenty obligations at a time, not a thousand states
    product = AutomatonProduct(world, "G[0,200] (x > 3 -> F[0,20] y > 3)")
    assert product.monitor.n_states > 2000 and product.monitor_layers.width <= 22


def engine_layers(product, layers, start):
    """Forward layers by the twin, as the engine builds them (for the kernel tests)."""
    W = layers.width
    local = LocalModel(product.mdp, layers.class_of, W)
    s0, m0 = divmod(start, product.shape[1])
    i0 = int(layers.position(0, np.array([m0]))[0])
    ell0 = int(local.add(np.array([s0]))[0])
    codes = [np.array([ell0 * W + i0]) if layers.decision(0)[layers.class_of[s0], i0] == 0
             else np.zeros(0, np.int64)]
    for t in range(1, layers.horizon + 1):
        local.expand(codes[-1] // W)
        codes.append(forward_step_twin(local, layers.next_monitor(t - 1), layers.decision(t),
                                       codes[-1]))
    return local, codes


def test_per_layer_numbering_follows_the_whole_automaton():
    # the position tables against CompiledMonitor.next_state and its verdicts, entry by entry
    rng = np.random.default_rng(3)
    for spec in ("G[0,6] (x > 0.5 -> F[0,2] y > 0.5)", "(x > 0.5) U[1,4] (y > 0.5)",
                 "!F[0,3] x > 1.5 | G[1,2] y > 0.5"):
        mdp = MDP.from_dense(rng.dirichlet(np.ones(4), size=(2, 4)),
                             {"x": [0.0, 1.0, 2.0, 0.0], "y": [0.0, 1.0, 1.0, 0.0]})
        monitor = AutomatonProduct(mdp, spec).monitor
        layers = AutomatonLayers(monitor, np.zeros(4, np.int64))
        for t in range(monitor.horizon + 1):
            states = layers.state(t, np.arange(layers.size(t)))
            np.testing.assert_array_equal(layers.position(t, states), np.arange(len(states)))
            for letter in range(monitor.n_classes):
                after = monitor.next_state[states, letter]
                verdict = monitor.verdict[after]
                expected = np.where(verdict == Verdict.ACCEPTED, 1,
                                    np.where(verdict == Verdict.REJECTED, -1, 0))
                np.testing.assert_array_equal(layers.decision(t)[letter, : len(states)],
                                              expected)
                if t < monitor.horizon:
                    open_after = verdict == Verdict.OPEN
                    positions = layers.next_monitor(t)[letter, : len(states)][open_after]
                    np.testing.assert_array_equal(layers.state(t + 1, positions),
                                                  after[open_after])


def test_kernels_equal_their_twins_on_the_compiled_monitor():
    rng = np.random.default_rng(11)
    specs = ("G[0,6] (x > 0.5 -> F[0,2] y > 0.5)", "(x > 0.5) U[1,4] (y > 0.5)",
             "F[0,5] (x > 1.5 U[0,2] y > 0.5)")
    for spec in specs:
        P = rng.dirichlet(np.ones(6), size=(3, 6)) * (rng.random((3, 6, 6)) < 0.6)
        P[0] += np.eye(6) * 1e-3  # every row of action 0 non-empty
        P[1, 2] = 0.0  # action 1 disabled in state 2
        P /= np.where(P.sum(axis=2, keepdims=True) > 0, P.sum(axis=2, keepdims=True), 1)
        mdp = MDP.from_dense(P, {"x": rng.integers(0, 3, 6).astype(float),
                                 "y": rng.integers(0, 2, 6).astype(float)})
        product = AutomatonProduct(mdp, spec)
        reader = AutomatonProduct(mdp, "G[0,3] F[0,1] x > 0.5")
        for layers in (product.monitor_layers, JointLayers(reader, product)):
            start = product.initial_state(0) if layers is product.monitor_layers else (
                reader.monitor.initial * product.shape[1] + product.monitor.initial)
            shape_m = product.shape[1] if layers is product.monitor_layers else (
                layers.n_monitor_states)

            class Pair:  # what engine_layers reads of a product
                pass

            pair = Pair()
            pair.mdp, pair.shape = mdp, (mdp.n_states, shape_m)
            local, codes = engine_layers(pair, layers, start)
            marks = np.zeros(local.n_local * layers.width, np.int32)
            flags = np.zeros(len(marks), bool)
            for t in range(layers.horizon):
                args = (layers.next_monitor(t), layers.decision(t + 1))
                np.testing.assert_array_equal(forward_step(local, *args, codes[t], flags),
                                              codes[t + 1])
                values = rng.random(len(codes[t + 1]))
                for maximise, fast in itertools.product((True, False), (False, True)):
                    plain = layer_backup_twin(local, *args, codes[t], codes[t + 1], values,
                                              maximise, fast=fast)  # bincount, scipy
                    for parallel in (False, True):
                        kernel = layer_backup(local, *args, codes[t], codes[t + 1], values,
                                              maximise, marks, parallel=parallel)
                        np.testing.assert_array_equal(kernel[0], plain[0])
                        np.testing.assert_array_equal(kernel[1], plain[1])
                        assert local.enabled[codes[t] // layers.width, kernel[1]].all()
                chosen = local.states[codes[t] // layers.width] * 0 + local.enabled[
                    codes[t] // layers.width].argmax(axis=1)
                for fast in (False, True):
                    np.testing.assert_array_equal(
                        layer_evaluate(local, *args, codes[t], chosen, codes[t + 1], values,
                                       marks),
                        layer_evaluate_twin(local, *args, codes[t], chosen, codes[t + 1],
                                            values, fast=fast))
                assert not marks.any() and not flags.any()


def test_whole_solves_agree_bit_for_bit_between_kernels_and_twins():
    rng = np.random.default_rng(2)
    P = rng.dirichlet(np.ones(7), size=(3, 7)) * (rng.random((3, 7, 7)) < 0.5)
    P[:, :, 0] += 0.05  # every row non-empty
    P /= P.sum(axis=2, keepdims=True)
    mdp = MDP.from_dense(P, {"x": [1.0, 1.0, 0.0, 1.0, 2.0, 1.0, 0.0],
                             "y": [0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0]})
    for spec in ("G[0,8] (x > 0.5 -> F[0,3] y > 0.5)", "(x > 0.5) U[0,9] (y > 0.5)"):
        product = AutomatonProduct(mdp, spec)
        for maximise in (True, False):
            plain = reachable_satisfaction(product, 0, maximise, compiled=False)
            kernel = reachable_satisfaction(product, 0, maximise, compiled=True)
            assert plain.value == kernel.value and 0 < plain.value < 1
            for a, b in zip(plain.choices, kernel.choices, strict=True):
                np.testing.assert_array_equal(a, b)


def test_a_policy_judged_against_another_formula_uses_both_monitors():
    # the reader's optimum for G[0,4] x > 0.5, judged on F[0,4] y > 0.5: equal to the sum
    # over trajectories (tests/solve/histories.py)
    from histories import policy_value_over_trajectories, satisfied

    rng = np.random.default_rng(8)
    mdp = MDP.from_dense(rng.dirichlet(np.ones(4), size=(2, 4)),
                         {"x": [1.0, 1.0, 0.0, 1.0], "y": [0.0, 0.0, 1.0, 1.0]})
    reads = AutomatonProduct(mdp, "G[0,4] x > 0.5")
    judged = AutomatonProduct(mdp, "F[0,4] y > 0.5")
    policy = solve_probability(reads, 0).policy
    dense = Policy("automaton", policy.actions)
    value = evaluate_probability(judged, policy, 0, reads=reads)
    from stlverify.stl.parse import parse

    expected = policy_value_over_trajectories(mdp, reads, dense,
                                              satisfied(mdp, parse("F[0,4] y > 0.5")), 0, 4)
    assert value == pytest.approx(expected, abs=1e-12) and 0 < value < 1


def test_share_of_non_trivial_draws():
    TALLY.assert_share(0.3)
