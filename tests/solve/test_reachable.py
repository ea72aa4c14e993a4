"""Tests of stlverify.solve.reachable: backward induction over the reachable product states.

Every reference is computed another way: the full layers of ``every_state=True`` (every
product state of every layer, another code path), forward search on the explicit product
matrices (:meth:`Product.transition_matrix`, breadth first, with the verdict applied from its
definition), and exact evaluation of the returned policy on full layers. The compiled kernels
are held to their NumPy twins to the last bit.
"""

import numpy as np
import pytest
from conftest import Tally, is_strict
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stlverify.mdp.gridworld import GridWorld
from stlverify.mdp.model import MDP
from stlverify.policy import Policy
from stlverify.product import FlagMDP, exact_product
from stlverify.product.layers import monitor_layers
from stlverify.product.reachable import (
    LocalModel,
    StepPlan,
    choice_rows_twin,
    forward_step_twin,
    layer_backup_twin,
    layer_evaluate_twin,
)
from stlverify.product.reachable_kernels import (
    forward_step,
    layer_backup,
    layer_evaluate,
)
from stlverify.solve.backward import evaluate_satisfaction, solve_reward, solve_satisfaction
from stlverify.solve.objective import decide, verdict
from stlverify.solve import reachable as reachable_module
from stlverify.solve.qualitative import reachable_undecided
from stlverify.solve.reachable import (
    ReachablePolicy,
    reachable_evaluation,
    reachable_restricted,
    reachable_reward,
    reachable_satisfaction,
)
from stlverify.strategies import fragment_formulas

PROPERTY = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TALLY = Tally()


def random_mdp(rng: np.random.Generator, S: int, A: int) -> MDP:
    """A sparse random MDP: each row 1-3 successors, small integer x, y."""
    P = np.zeros((A, S, S))
    for a in range(A):
        for s in range(S):
            k = rng.integers(1, min(3, S) + 1)
            targets = rng.choice(S, size=k, replace=False)
            P[a, s, targets] = rng.integers(1, 4, size=k)
    P /= P.sum(axis=2, keepdims=True)
    valuations = {"x": rng.integers(0, 3, S).astype(float), "y": rng.integers(0, 3, S).astype(float)}
    return MDP.from_dense(P, valuations)


@st.composite
def cases(draw):
    # steered: of up to 4 draws, the first whose Pmax from its start is strictly between 0
    # and 1 (by the every-state induction); the tests still assert the share they see, which
    # at some hypothesis seeds fell to 15 % unsteered
    for _ in range(4):
        seed = draw(st.integers(0, 2**32 - 1))
        rng = np.random.default_rng(seed)
        mdp = random_mdp(rng, draw(st.integers(2, 9)), draw(st.integers(1, 3)))
        formula = draw(fragment_formulas(("x", "y"), max_subformulas=2, max_bound=3))
        s0 = draw(st.integers(0, mdp.n_states - 1))
        if is_strict(solve_satisfaction(exact_product(mdp, formula), s0).probability):
            break
    return mdp, formula, s0


def explicit_layers(product, start):
    """Undecided product states per time, by BFS on the explicit product matrices."""
    decomposition = product.decomposition
    sat = product.sat.ravel()
    union = sum(product.transition_matrix(a) for a in range(product.n_actions)).tocsr()
    layers = [np.array([start])]
    layers[0] = layers[0][verdict(decomposition, 0, sat[layers[0]]) == 0]
    for t in range(1, decomposition.T + 1):
        here = set()
        for code in layers[-1]:
            for target in union.indices[union.indptr[code]:union.indptr[code + 1]]:
                if union[code, target] > 0 and verdict(decomposition, t, sat[[target]])[0] == 0:
                    here.add(int(target))
        layers.append(np.array(sorted(here), np.int64))
    return layers


@PROPERTY
@given(case=cases(), maximise=st.booleans(), keep_trivial=st.booleans())
def test_reachable_optimum_equals_every_state_and_its_policy_attains_it(case, maximise,
                                                                         keep_trivial):
    mdp, formula, s0 = case
    product = exact_product(mdp, formula)
    everywhere = solve_satisfaction(product, s0, maximise, every_state=True)
    start = product.initial_state(s0)
    S0, M0 = product.decode(start)
    for compiled in (False, True):
        result = reachable_satisfaction(product, start, maximise, compiled=compiled)
        assert abs(np.clip(result.value, 0, 1) - everywhere.values[S0, M0]) <= 1e-12
    reached = solve_satisfaction(product, s0, maximise)
    assert abs(reached.probability - everywhere.probability) <= 1e-12
    # the policy table is filled where it matters: judged on full layers, it attains the optimum
    judged = full_layer_evaluation(product, reached.policy, s0)
    assert abs(judged - reached.probability) <= 1e-12
    TALLY.steer("optimum", is_strict(reached.probability), keep_trivial)


FORMULAS = [
    "F[0,3] G[0,1] x > 1",
    "G[0,3] F[0,2] y > 0",
    "G[1,3] (F[0,2] x > 1 & F[0,2] y > 1)",
    "F[0,2] (G[1,2] x > 0 | F[0,1] y > 1)",
    "G[0,2] (F[1,2] x < 1 & G[0,1] y > 0)",
]


def test_share_of_non_trivial_draws_in_a_seeded_sweep():
    # the same comparison on a fixed sweep, asserting that it is not all 0s and 1s
    rng = np.random.default_rng(12)
    interior, total = 0, 0
    for i in range(40):
        mdp = random_mdp(rng, int(rng.integers(3, 9)), int(rng.integers(2, 4)))
        product = exact_product(mdp, FORMULAS[i % len(FORMULAS)])
        s0 = int(rng.integers(0, mdp.n_states))
        for maximise in (True, False):
            everywhere = solve_satisfaction(product, s0, maximise, every_state=True)
            reached = solve_satisfaction(product, s0, maximise)
            assert abs(reached.probability - everywhere.probability) <= 1e-12
            interior += 0 < reached.probability < 1
            total += 1
    assert interior >= total // 4, (interior, total)




def global_layers(result, M):
    """A result's layers as global product codes ``s · M + m``, sorted."""
    return [np.sort(result.local.states[layer // M] * M + layer % M).tolist()
            for layer in result.layers]


@pytest.mark.parametrize("spec", FORMULAS)
def test_forward_layers_equal_explicit_search(spec):
    rng = np.random.default_rng(3)
    for _ in range(3):
        mdp = random_mdp(rng, 7, 2)
        product = exact_product(mdp, spec)
        start = product.initial_state(int(rng.integers(0, 7)))
        layers = explicit_layers(product, start)
        expected = [e.tolist() for e in layers]
        viable = satisfiable_in_time(product)
        kept = [[code for code in layer if viable[t][code // product.shape[1]]]
                for t, layer in enumerate(expected)]
        for compiled in (False, True):
            result = reachable_satisfaction(product, start, compiled=compiled)
            assert global_layers(result, product.shape[1]) == kept
        assert [layer.tolist() for layer in reachable_undecided(product, start)] == expected


def satisfiable_in_time(product):
    """Per time t, the MDP states from which some path reaches, by the last time Φ accepts
    anything, a state where Φ is accepted in some monitor state at some time: Storm's
    step-bounded Prob0 criterion, by breadth-first search on the dense transition matrices."""
    decomposition = product.decomposition
    S, M = product.shape
    T = decomposition.T
    sat = product.sat
    accepting, last = np.zeros(S, bool), -1
    for t in range(T + 1):
        positive = verdict(decomposition, t, sat) > 0
        if positive.any():
            accepting |= positive.any(axis=1)
            last = t
    graph = sum(matrix.toarray() for matrix in product.mdp.transitions) > 0
    steps = np.where(accepting, 0, T + 10)
    for k in range(1, T + 1):
        for s in range(S):
            if steps[s] > k and (graph[s] & (steps == k - 1)).any():
                steps[s] = k
    return [steps <= last - t for t in range(T + 1)]


def local_layers(product, start, rng):
    """A LocalModel with every layer's rows read, the layers (local codes) and the monitor."""
    monitor = monitor_layers(product)
    W = monitor.width
    local = LocalModel(product.mdp, product.labelling.class_of, W)
    s0, m0 = divmod(start, product.shape[1])
    layers = [local.add(np.array([s0])) * W + monitor.position(0, np.array([m0]))]
    for t in range(1, monitor.horizon + 1):
        local.expand(layers[-1] // W)
        layers.append(forward_step_twin(local, monitor.next_monitor(t - 1),
                                        monitor.decision(t), layers[-1]))
    return local, layers, monitor


def step_tables(monitor, t):
    """The tables of the step from layer t to layer t + 1."""
    return monitor.next_monitor(t), monitor.decision(t + 1)


def test_kernels_equal_their_twins_to_the_last_bit():
    rng = np.random.default_rng(5)
    for spec in FORMULAS:
        mdp = random_mdp(rng, 9, 3)
        product = exact_product(mdp, spec)
        M = product.shape[1]
        local, layers, monitor = local_layers(product, product.initial_state(0), rng)
        marks = np.zeros(local.n_local * M, np.int32)
        flags = np.zeros(len(marks), bool)
        for t in range(monitor.horizon):
            codes, following = layers[t], layers[t + 1]
            args = step_tables(monitor, t)
            np.testing.assert_array_equal(forward_step(local, *args, codes, flags),
                                          following)
            values = rng.random(len(following))
            for maximise in (True, False):
                for fast in (False, True):  # numpy's bincount and scipy's CSR product
                    plain = layer_backup_twin(local, *args, codes, following, values,
                                              maximise, fast=fast)
                    for parallel in (False, True):  # the serial kernel and the threaded one
                        compiled = layer_backup(local, *args, codes, following, values,
                                                maximise, marks, parallel=parallel)
                        np.testing.assert_array_equal(compiled[0], plain[0])
                        np.testing.assert_array_equal(compiled[1], plain[1])
            chosen = rng.integers(0, mdp.n_actions, len(codes))
            for fast in (False, True):
                np.testing.assert_array_equal(
                    layer_evaluate(local, *args, codes, chosen, following, values, marks),
                    layer_evaluate_twin(local, *args, codes, chosen, following, values,
                                        fast=fast),
                )
            assert not marks.any()  # the kernels leave their marks clear


def test_disabled_actions_are_never_chosen_by_the_step():
    # the step maximises and minimises over the enabled actions only: mask some in the local
    # tables and compare with a brute-force max over the enabled ones
    rng = np.random.default_rng(21)
    for spec in FORMULAS:
        mdp = random_mdp(rng, 8, 3)
        product = exact_product(mdp, spec)
        M = product.shape[1]
        local, layers, monitor = local_layers(product, product.initial_state(1), rng)
        mask = rng.random(local.enabled.shape) < 0.6
        mask[np.arange(len(mask)), rng.integers(0, 3, len(mask))] = True  # one at least
        local.enabled &= mask
        local.enabled[~local.expanded] = False
        marks = np.zeros(local.n_local * M, np.int32)
        for t in range(monitor.horizon):
            codes, following = layers[t], layers[t + 1]
            if not len(codes):
                continue
            args = step_tables(monitor, t)
            values = rng.random(len(following))
            ell = codes // M
            q = np.stack([layer_evaluate_twin(local, *args, codes, np.full(len(codes), a),
                                              following, values) for a in range(3)], 1)
            for maximise in (True, False):
                masked = np.where(local.enabled[ell], q, -np.inf if maximise else np.inf)
                expected = masked.max(1) if maximise else masked.min(1)
                for best, choice in (
                    layer_backup(local, *args, codes, following, values, maximise, marks),
                    layer_backup_twin(local, *args, codes, following, values, maximise),
                ):
                    np.testing.assert_array_equal(best, expected)
                    assert local.enabled[ell, choice].all()


def full_layer_evaluation(product, policy, s0):
    """Pr^π[Φ] by backward induction over every product state of every layer."""
    decomposition = product.decomposition
    values = decide(decomposition, decomposition.T, product.sat, np.zeros(product.shape))
    for t in range(decomposition.T - 1, -1, -1):
        values = decide(decomposition, t, product.sat,
                        product.evaluate_step(values, policy.table(t)))
    S0, M0 = product.decode(product.initial_state(s0))
    return float(np.clip(values[S0, M0], 0, 1))


@pytest.mark.parametrize("compiled", [False, True])
def test_reachable_evaluation_equals_full_layer_evaluation(compiled):
    rng = np.random.default_rng(8)
    for spec in FORMULAS:
        mdp = random_mdp(rng, 8, 3)
        product = exact_product(mdp, spec)
        T = product.decomposition.T
        policy = Policy("exact", rng.integers(0, 3, (T, *product.shape)))
        start = product.initial_state(2)
        expected = full_layer_evaluation(product, policy, 2)
        assert abs(evaluate_satisfaction(product, policy, 2) - expected) <= 1e-12
        result = reachable_evaluation(product, start, lambda t, s, m, table=policy.actions: table[t, s, m],
                                      compiled=compiled)
        assert abs(np.clip(result.value, 0, 1) - expected) <= 1e-12


def test_the_paper_grid_counts_far_fewer_reachable_states_than_full_layers():
    world = GridWorld(12, 12)
    spec = "G[0,10] (F[0,4] (x>1 & x<2 & y>3 & y<4) & F[0,4] (x>2 & x<3 & y>2 & y<3))"
    product = exact_product(world, spec)
    start = product.initial_state(world.cell_of(1.5, 1.5))
    result = reachable_satisfaction(product, start, compiled=True)
    everywhere = solve_satisfaction(product, world.cell_of(1.5, 1.5), every_state=True)
    assert abs(result.value - everywhere.probability) <= 1e-12
    assert 0 < everywhere.probability < 1
    layers = explicit_layers(product, start)
    assert result.layer_sizes == tuple(len(layer) for layer in layers)
    assert result.reachable_states < (product.decomposition.T + 1) * product.n_states / 5


def test_a_grid_is_solved_from_its_geometry_without_its_matrices():
    spec = "G[0,12] (F[0,4] (x>3 & x<4 & y>5 & y<6) & F[0,4] (x>5 & x<6 & y>3 & y<4))"
    for maximise in (True, False):
        world = GridWorld(30, 30)
        start = world.cell_of(4.5, 4.5)
        reached = solve_satisfaction(exact_product(world, spec), start, maximise)
        assert not world.transitions_built
        # the same problem on the explicit matrices, every state of every layer
        explicit = MDP(world.transitions, world.valuations, world.actions)
        everywhere = solve_satisfaction(exact_product(explicit, spec), start, maximise,
                                        every_state=True)
        assert abs(reached.probability - everywhere.probability) <= 1e-12
        if maximise:
            assert 0 < everywhere.probability < 1
    assert reached.reachable_states < reached.product_states


def test_the_policy_is_kept_on_the_reachable_states_and_reads_like_a_table():
    world = GridWorld(12, 12)
    spec = "G[0,10] (F[0,4] (x>1 & x<2 & y>3 & y<4) & F[0,4] (x>2 & x<3 & y>2 & y<3))"
    product = exact_product(world, spec)
    start = world.cell_of(1.5, 1.5)
    reached = solve_satisfaction(product, start)
    policy = reached.policy
    assert isinstance(policy, ReachablePolicy) and isinstance(policy, Policy)
    everywhere = solve_satisfaction(product, start, every_state=True)
    assert abs(evaluate_satisfaction(product, policy, start) - everywhere.probability) <= 1e-12
    # its dense layers, judged on every product state of every layer, attain the optimum too
    assert abs(full_layer_evaluation(product, policy, start) - everywhere.probability) <= 1e-12
    # the vectorised lookup (a search in the layer) reads what the dense layer (a scatter) holds
    table = policy.actions
    assert table.shape == (product.decomposition.T, *product.shape)
    rng = np.random.default_rng(0)
    for t in rng.integers(0, product.decomposition.T, 5):
        layer = policy.layers[t]
        reached_s = policy.local.states[layer // product.shape[1]]
        s = np.concatenate([reached_s, rng.integers(0, product.shape[0], 50)])
        m = np.concatenate([layer % product.shape[1], rng.integers(0, product.shape[1], 50)])
        np.testing.assert_array_equal(policy.actions_at(int(t), s, m), table[t, s, m])
        assert policy.action(int(t), int(s[0]), int(m[0])) == table[t, s[0], m[0]]


def test_the_twins_hand_over_to_the_kernels_with_the_same_answer(monkeypatch):
    world = GridWorld(20, 20)
    spec = "G[0,15] (F[0,5] (x>3 & x<4 & y>5 & y<6) & F[0,5] (x>6 & x<7 & y>3 & y<4))"
    product = exact_product(world, spec)
    start = product.initial_state(world.cell_of(4.5, 4.5))
    plain = reachable_satisfaction(product, start, compiled=False)
    monkeypatch.setattr(reachable_module, "COMPILED_FROM_CODES", plain.reachable_states // 3)
    monkeypatch.delitem(__import__("sys").modules, "stlverify.product.reachable_kernels")
    mixed = reachable_satisfaction(product, start)
    assert mixed.compiled and not plain.compiled
    assert mixed.value == plain.value  # the twins and the kernels agree to the last bit
    assert all(np.array_equal(a, b) for a, b in zip(mixed.choices, plain.choices))


@PROPERTY
@given(case=cases(), keep_trivial=st.booleans())
def test_problem_3_over_reachable_states_equals_every_state(case, keep_trivial):
    mdp, formula, s0 = case
    flags = FlagMDP(mdp, formula)
    everywhere = solve_reward(flags, 1.0, s0, every_state=True)
    for compiled in (False, True):
        reached = reachable_reward(flags, flags.initial_state(s0), compiled=compiled)
        assert abs(reached.value - everywhere.expected_count) <= 1e-12
    result = solve_reward(flags, 1.0, s0)
    assert result.values is None and isinstance(result.policy, ReachablePolicy)
    assert abs(result.expected_count - everywhere.expected_count) <= 1e-12
    # the reachable policy attains the optimum: its expected count on full layers
    S0, M0 = flags.decode(flags.initial_state(s0))
    values = flags.sat.astype(float) if flags.decomposition.T in flags.decomposition.window_times \
        else np.zeros(flags.shape)
    for t in range(flags.decomposition.T - 1, -1, -1):
        values = flags.evaluate_step(values, result.policy.table(t)) + (
            flags.sat if t in flags.decomposition.window_times else 0)
    assert abs(values[S0, M0] - everywhere.expected_count) <= 1e-12
    # non-trivial: a count that is not a whole number of windows (some window is uncertain)
    count = everywhere.expected_count
    TALLY.steer("problem 3", abs(count - round(count)) > 1e-9, keep_trivial)


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial(request):
    TALLY.assert_ran(request, {
        "optimum": test_reachable_optimum_equals_every_state_and_its_policy_attains_it,
        "problem 3": test_problem_3_over_reachable_states_equals_every_state,
    }, share=0.3)  # measured: 52 % and 42 % of 60 (were 32 % unsteered)


def random_choice_mdp(rng: np.random.Generator, S: int, A: int):
    """A random model kept by choices (Storm's layout): some actions missing in some states."""
    from stlverify.mdp.choices import ChoiceMDP

    choice_of = np.full((A, S), -1, np.int64)
    branches, targets, probabilities = [0], [], []
    for s in range(S):
        offered = rng.random(A) < 0.7
        offered[rng.integers(0, A)] = True
        for a in np.flatnonzero(offered):
            choice_of[a, s] = len(branches) - 1
            k = int(rng.integers(1, min(4, S) + 1))
            chosen = np.sort(rng.choice(S, size=k, replace=False))
            weights = rng.integers(1, 5, size=k).astype(float)
            targets.extend(chosen.tolist())
            probabilities.extend((weights / weights.sum()).tolist())
            branches.append(len(targets))
    valuations = {"x": rng.integers(0, 3, S).astype(float), "y": rng.integers(0, 3, S).astype(float)}
    return ChoiceMDP(choice_of, np.array(branches), np.array(targets), np.array(probabilities),
                     valuations, [f"a{a}" for a in range(A)], initial=0)


def test_the_choice_rows_kernel_and_twin_equal_the_models_rows_to_the_last_bit():
    from stlverify.product.reachable_kernels import choice_rows

    rng = np.random.default_rng(8)
    for _ in range(20):
        mdp = random_choice_mdp(rng, int(rng.integers(1, 12)), int(rng.integers(1, 4)))
        states = rng.integers(0, mdp.n_states, int(rng.integers(1, 15)))
        rows = mdp.rows(states)
        widest = int(np.diff(mdp._branches).max())
        successors, probabilities, enabled = choice_rows(
            mdp._choice_of, mdp._branches, mdp._targets, mdp._probabilities, states, widest)
        assert np.array_equal(successors, rows.successors)
        assert np.array_equal(probabilities, rows.probabilities)
        assert np.array_equal(enabled, rows.enabled)
        twin = choice_rows_twin(mdp._choice_of, mdp._branches, mdp._targets,
                                mdp._probabilities, states)
        for mine, theirs in zip(twin, (rows.successors, rows.probabilities, rows.enabled)):
            assert np.array_equal(mine, theirs)


def test_states_that_cannot_satisfy_in_time_are_left_out_and_the_values_stand():
    # on models kept by choices (their graph is read in bulk, so the engine prunes), the
    # optimum from the start equals the every-state induction's (which prunes nothing), with
    # the kernels and the twins, and some draws do leave states out
    rng = np.random.default_rng(21)
    pruned, interior = 0, 0
    for i in range(30):
        mdp = random_choice_mdp(rng, int(rng.integers(4, 12)), int(rng.integers(1, 3)))
        product = exact_product(mdp, ["F[2,4] G[0,0] x > 1", "F[0,3] G[0,1] (x > 1 & y > 1)",
                                      "F[1,3] G[0,1] y > 1"][i % 3])
        start = product.initial_state(0)
        S0, M0 = product.decode(start)
        for maximise in (True, False):
            everywhere = solve_satisfaction(product, 0, maximise, every_state=True)
            for compiled in (False, True):
                result = reachable_satisfaction(product, start, maximise, compiled=compiled)
                assert result.value == pytest.approx(everywhere.values[S0, M0], abs=1e-12)
            interior += 0 < everywhere.probability < 1
        explicit = explicit_layers(product, start)
        pruned += sum(len(layer) for layer in result.layers) < sum(map(len, explicit))
    assert pruned >= 5 and interior >= 10, (pruned, interior)


def test_reading_choices_stays_within_what_it_reserves():
    # the peak of reading a batch of choices, traced, against the bytes reserved before it
    import tracemalloc

    rng = np.random.default_rng(4)
    for _ in range(5):
        mdp = random_choice_mdp(rng, int(rng.integers(200, 600)), int(rng.integers(1, 4)))
        states = np.arange(mdp.n_states)
        local = LocalModel(mdp, np.zeros(mdp.n_states, np.int64), 1)
        reserved = local._read_bytes(len(states))
        tracemalloc.start()
        choice_rows_twin(mdp._choice_of, mdp._branches, mdp._targets, mdp._probabilities,
                         states)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert 0 < peak <= reserved


def test_restricted_optimum_from_one_product_equals_the_kernels_per_action():
    # the twin sums every action of a step in one sparse product; the kernels evaluate the
    # actions one at a time: the same first allowed best, bit for bit, and with every enabled
    # action allowed it is the optimum of the unrestricted engine
    rng = np.random.default_rng(8)
    for spec in FORMULAS:
        mdp = random_mdp(rng, 9, 3)
        product = exact_product(mdp, spec)
        start = product.initial_state(0)
        masks = {}

        def allowed_of(t, states, memories):
            key = (t, tuple(states), tuple(memories))
            if key not in masks:  # half the actions, one at least, the same for both runs
                mask = rng.random((len(states), 3)) < 0.5
                mask[np.arange(len(states)), rng.integers(0, 3, len(states))] = True
                masks[key] = mask
            return masks[key]

        for maximise in (True, False):
            twin = reachable_restricted(product, start, allowed_of, maximise, compiled=False)
            kernel = reachable_restricted(product, start, allowed_of, maximise, compiled=True)
            assert twin.value == kernel.value
            assert all(np.array_equal(a, b) for a, b in zip(twin.choices, kernel.choices))
            everything = reachable_restricted(product, start,
                                              lambda t, s, m: np.ones((len(s), 3), bool),
                                              maximise, compiled=False)
            plain = reachable_satisfaction(product, start, maximise, compiled=False)
            assert everything.value == plain.value


def test_dense_layers_summed_over_the_local_matrix_equal_the_kernels():
    # every undecided code of each layer (as every_state=True has them): the twin sums the
    # local model's own matrix times the values as an (n_local, W) array and picks its codes'
    # rows (StepPlan.pick), which the kernels and the twin's gathered rows match to the bit
    rng = np.random.default_rng(13)
    picked = 0
    for spec in FORMULAS:
        mdp = random_mdp(rng, 9, 3)
        product = exact_product(mdp, spec)
        monitor = monitor_layers(product)
        W = monitor.width
        local = LocalModel(mdp, monitor.class_of, W)
        local.add(np.arange(mdp.n_states))
        local.expand(np.arange(mdp.n_states))
        layers = []
        for t in range(monitor.horizon + 1):
            judged = monitor.decision(t)[local.local_class[: local.n_local]][:, : monitor.size(t)]
            ell, i = np.nonzero(judged == 0)
            layers.append(np.sort(ell * W + i))
        marks = np.zeros(local.n_local * W, np.int32)
        for t in range(monitor.horizon):
            codes, following = layers[t], layers[t + 1]
            args = step_tables(monitor, t)
            values = rng.random(len(following))
            plan = StepPlan(local, *args, codes, following, fast=True)
            picked += plan.pick and W > 1
            for maximise in (True, False):
                kernel = layer_backup(local, *args, codes, following, values, maximise, marks)
                for fast in (False, True):
                    twin = layer_backup_twin(local, *args, codes, following, values, maximise,
                                             fast=fast)
                    np.testing.assert_array_equal(twin[0], kernel[0])
                    np.testing.assert_array_equal(twin[1], kernel[1])
            chosen = local.enabled[codes // W].argmax(axis=1)
            np.testing.assert_array_equal(
                plan.evaluate(local, chosen, values),
                layer_evaluate(local, *args, codes, chosen, following, values, marks))
    assert picked >= 5  # the dense path ran on monitors of several positions
