"""Policy files and the DTMC a policy induces (stlverify.policy_io): Storm checks the induced
DTMC on its own, and a policy read back has the value it had."""

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import extra

from stlverify import GridWorld, Problem
from stlverify.errors import PolicyError
from stlverify.experiments.case_studies import CASE_STUDIES
from stlverify.policy_io import (
    POLICY_FORMAT,
    export_induced_drn,
    induced_dtmc,
    load_policy,
    policy_document,
    save_policy,
)

MODELS = Path(__file__).resolve().parent / "models"
WORLD = GridWorld(6, 6)
START = WORLD.cell_of(1.5, 1.5)
GENERAL = "G[0,10] (x > 1 -> F[0,3] y > 2)"  # outside the fragment: the compiled monitor


def grid_problems():
    cases = [(study.name, study.spec) for study in CASE_STUDIES[:2]]
    return [*cases, ("general", GENERAL)]


def delivery():
    from stlverify.mdp.prism import load_prism

    extra("stormpy")
    return load_prism(MODELS / "delivery.prism", "N=3,p=0.7")


@pytest.mark.parametrize("name, spec", grid_problems())
def test_storm_checks_the_induced_dtmc(tmp_path, name, spec):
    stormpy = extra("stormpy")  # noqa: F841
    from stlverify.storm import check_drn

    problem = Problem(WORLD, spec, START)
    best = problem.max_probability()
    path = tmp_path / "induced.drn"
    n_states = export_induced_drn(problem, best.policy, path)
    storm = check_drn(path, 'P=? [F "accept"]')
    assert storm.states == n_states
    assert 0.5 < best.probability < 1
    assert abs(storm.value - best.probability) <= 1e-9
    assert abs(storm.value - problem.probability(best.policy)) <= 1e-9


@pytest.mark.parametrize("spec", ["F[0,8] goal > 0.5", "F[0,8] G[0,0] goal > 0.5",
                                  "G[0,6] (open > 0.5 -> F[0,3] pos > 1.5)"])
def test_storm_checks_the_induced_dtmc_of_a_prism_model(tmp_path, spec):
    from stlverify.storm import check_drn

    mdp = delivery()
    problem = Problem(mdp, spec)
    best = problem.max_probability(every_state=problem.in_fragment)
    path = tmp_path / "induced.drn"
    export_induced_drn(problem, best.policy, path)
    value = check_drn(path, 'P=? [F "accept"]').value
    assert 0 < best.probability < 1
    assert abs(value - best.probability) <= 1e-9
    # the policy never takes an action the state does not offer
    dtmc = induced_dtmc(problem, best.policy)
    inner = dtmc.time >= 0
    assert mdp.enabled[dtmc.state[inner], dtmc.action[inner]].all()


@pytest.mark.parametrize("name, spec", grid_problems())
def test_a_policy_read_back_has_its_value(tmp_path, name, spec):
    problem = Problem(WORLD, spec, START)
    best = problem.max_probability()
    path = tmp_path / "policy.json"
    written = save_policy(problem, best.policy, path)
    again = load_policy(path, problem)
    assert again.memory == best.policy.memory
    assert problem.probability(again) == pytest.approx(best.probability, abs=1e-12)
    # without the problem to check against: the same table at the entries
    plain = load_policy(path)
    assert problem.probability(plain) == pytest.approx(best.probability, abs=1e-12)
    document = json.loads(path.read_text())
    assert document["format"] == POLICY_FORMAT and len(document["entries"]) == written.entries
    actions = WORLD.actions
    for t, s, m, action in document["entries"]:
        assert actions[best.policy.action(t, s, m)] == action


def test_a_prism_policy_read_back_has_its_value(tmp_path):
    mdp = delivery()
    for spec in ("F[0,8] goal > 0.5", "F[0,8] G[0,0] goal > 0.5"):
        problem = Problem(mdp, spec)
        best = problem.max_probability(every_state=problem.in_fragment)
        save_policy(problem, best.policy, tmp_path / "p.json")
        again = load_policy(tmp_path / "p.json", problem)
        assert problem.probability(again) == pytest.approx(best.probability, abs=1e-12)
        # entries not listed take each state's first enabled action, never a disabled one
        table = np.asarray(again.actions)
        assert mdp.enabled[np.arange(mdp.n_states)[None, :, None], table].all()


def test_the_reachable_solvers_policy_only_takes_enabled_actions(tmp_path):
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    from stlverify.storm import check_drn

    problem = Problem(delivery(), "F[0,8] G[0,0] goal > 0.5")
    best = problem.max_probability()
    policy = best.policy
    table = np.asarray(policy.actions)
    mdp = problem.model
    assert mdp.enabled[np.arange(mdp.n_states)[None, :, None], table].all()
    # the induced DTMC, checked row by row against the model: each state it reaches takes an
    # enabled action, moves one step in time, and gives each successor MDP state that is not
    # absorbed into accept or reject exactly the model's probability
    dtmc = induced_dtmc(problem, policy)
    P = mdp.to_dense()
    matrix = dtmc.matrix.toarray()
    assert np.allclose(matrix.sum(axis=1), 1.0, atol=1e-12)
    transient = np.flatnonzero(dtmc.time >= 0)
    assert len(transient) > 10
    for i in transient:
        s, a = dtmc.state[i], dtmc.action[i]
        assert mdp.enabled[s, a]
        for j in np.flatnonzero(matrix[i]):
            if dtmc.time[j] >= 0:
                assert dtmc.time[j] == dtmc.time[i] + 1
                assert matrix[i, j] == pytest.approx(P[a, s, dtmc.state[j]], abs=1e-12)
    # Pr[F accept] by one sparse linear solve over the transient states, and by Storm on the
    # DRN export: both the optimum (Storm's own Pmax=? [F<=8 "goal"] is 0.91686987)
    accept = np.flatnonzero(dtmc.labels["accept"])[0]
    Q = dtmc.matrix[transient][:, transient]
    b = dtmc.matrix[transient][:, [accept]].toarray().ravel()
    reach = spsolve((sp.eye(len(transient)) - Q).tocsc(), b)
    by_solve = float(reach[np.flatnonzero(transient == dtmc.initial)[0]])
    assert by_solve == pytest.approx(0.91686987, abs=1e-8)
    assert by_solve == pytest.approx(best.probability, abs=1e-12)
    export_induced_drn(problem, policy, tmp_path / "induced.drn")
    storm = check_drn(tmp_path / "induced.drn", 'P=? [F "accept"]')
    assert storm.value == pytest.approx(by_solve, abs=1e-9)


def test_entries_are_what_the_policy_reaches():
    # the forward set by hand: walk the product from the start, taking the policy's actions
    problem = Problem(WORLD, CASE_STUDIES[0].spec, START)
    best = problem.max_probability()
    product = problem.exact_product
    from stlverify.solve.objective import verdict

    decomposition = problem.decomposition
    layer = {(START, product.monitor.initial)}
    expected = set()
    for t in range(problem.horizon):
        following = set()
        for s, m in layer:
            if verdict(decomposition, t, bool(product.sat[s, m])) != 0:
                continue  # decided: no action matters
            expected.add((t, s, m))
            a = best.policy.action(t, s, m)
            targets, _ = WORLD.distribution(s, a)
            m_next = int(product.next_monitor[product.labelling.class_of[s], m])
            following |= {(int(s2), m_next) for s2 in targets}
        layer = following
    document = policy_document(problem, best.policy)
    assert {tuple(entry[:3]) for entry in document["entries"]} == expected
    assert len(expected) > 20


@pytest.fixture
def saved(tmp_path):
    problem = Problem(WORLD, CASE_STUDIES[0].spec, START)
    path = tmp_path / "policy.json"
    save_policy(problem, problem.max_probability().policy, path)
    return problem, path, json.loads(path.read_text())


def rewrite(path, document):
    path.write_text(json.dumps(document))
    return path


def test_malformed_policy_files_are_refused(saved, tmp_path):
    problem, _, document = saved
    bad = tmp_path / "bad.json"
    cases = [
        ("{", r"bad\.json:1:2: invalid JSON"),
        ("[]", "expected a JSON object"),
        (json.dumps({**document, "format": "x"}), "not a policy file"),
        (json.dumps({**document, "version": 2}), "policy file version 2"),
        (json.dumps({**document, "entries": [[0, 7, 0]]}),
         r"entries\[0\]: expected \[t, state, monitor state, action name\]"),
        (json.dumps({**document, "entries": [[0, 99, 0, "N"]]}),
         r"entries\[0\]: state 99 out of range 0\.\.35"),
        (json.dumps({**document, "entries": [[0, 7, 0, "fly"]]}), "unknown action 'fly'"),
        (json.dumps({**document, "horizon": "7"}), "horizon: expected int"),
        (json.dumps({k: v for k, v in document.items() if k != "monitor"}),
         "missing field 'monitor'"),
    ]
    for text, message in cases:
        bad.write_text(text)
        with pytest.raises(PolicyError, match=message):
            load_policy(bad, problem)


def test_a_policy_for_another_problem_is_refused(saved, tmp_path):
    problem, path, document = saved
    with pytest.raises(PolicyError, match="initial state 7, not 0"):
        load_policy(path, Problem(WORLD, CASE_STUDIES[0].spec, 0))
    with pytest.raises(PolicyError, match="is for the formula"):
        load_policy(path, Problem(WORLD, "F[0,6] G[0,1] (x>3 & y>4)", START))
    with pytest.raises(PolicyError, match="has 36 states, this one 49"):
        load_policy(path, Problem(GridWorld(7, 7), CASE_STUDIES[0].spec, START))
    changed = json.loads(json.dumps(document))
    changed["monitor"]["next"][0] = changed["monitor"]["next"][1]
    with pytest.raises(PolicyError, match="monitor differs"):
        load_policy(rewrite(tmp_path / "m.json", changed), problem)


@pytest.mark.parametrize("spec, value", [("F[0,0] G[0,0] x>1", 1.0), ("F[0,0] G[0,0] x<1", 0.0)])
def test_a_formula_decided_at_once_has_no_entries(tmp_path, spec, value):
    # T = 0: the initial state decides; the induced DTMC is accept or reject alone
    problem = Problem(WORLD, spec, START)
    best = problem.max_probability()
    assert best.probability == value  # x = 1.5 in the start cell
    written = save_policy(problem, best.policy, tmp_path / "p.json")
    assert written.entries == 0 and written.horizon == 0
    assert problem.probability(load_policy(tmp_path / "p.json", problem)) == value
    dtmc = induced_dtmc(problem, best.policy)
    assert dtmc.n_states == 2 and dtmc.probability() == value


@pytest.mark.parametrize("spec", ["F[0,6] G[0,1] (x>4 & y>4)",      # aligned: the F-MDP is exact
                                  "F[0,6] (G[0,2] (x>3) & F[1,2] (y>3))"])  # judged jointly
def test_a_learned_flag_policy_goes_out_and_back(tmp_path, spec):
    extra("stormpy")
    from stlverify.learn import Constant, Linear
    from stlverify.storm import check_drn

    problem = Problem(WORLD, spec, START)
    learned = problem.q_learning(3000, 50, 0.9999, Constant(0.1), Linear(1.0, 0.05),
                                 seed=1).policy
    exact = problem.probability(learned)
    assert 0.5 < exact < 1
    export_induced_drn(problem, learned, tmp_path / "induced.drn")
    assert abs(check_drn(tmp_path / "induced.drn", 'P=? [F "accept"]').value - exact) <= 1e-9
    save_policy(problem, learned, tmp_path / "p.json")
    again = load_policy(tmp_path / "p.json", problem)
    assert again.memory == "flags"
    assert problem.probability(again) == pytest.approx(exact, abs=1e-12)
    document = json.loads((tmp_path / "p.json").read_text())
    assert document["monitor"]["kind"] == "flags"
    keys = [tuple(entry[:3]) for entry in document["entries"]]
    assert len(keys) == len(set(keys)) > 10
    for t, s, m, action in document["entries"]:
        assert WORLD.actions[learned.action(t, s, m)] == action


def test_a_tau_policy_is_refused(tmp_path):
    problem = Problem(WORLD, CASE_STUDIES[0].spec, START)
    learned = problem.q_learning(10, 50, seed=0, on="tau").policy
    with pytest.raises(PolicyError, match="expected 'exact', 'automaton'"):
        save_policy(problem, learned, tmp_path / "p.json")


@pytest.mark.parametrize("spec", [GENERAL, "F[0,6] G[0,1] (x>4 & y>4)"])
def test_the_minimising_policy_goes_out_and_back_and_storm_checks_it(tmp_path, spec):
    # export --policy --min: the policy attaining Pmin, kept on the states it reaches; read
    # back, it has Pmin's value, and Storm's P=? on the DTMC it induces agrees
    extra("stormpy")
    from stlverify.cli import main
    from stlverify.solve.reachable import ReachablePolicy
    from stlverify.storm import check_drn

    start = WORLD.cell_of(2.5, 2.5)
    problem = Problem(WORLD, spec, start)
    worst = problem.min_probability()
    path, drn = tmp_path / "min.json", tmp_path / "min.drn"
    assert main(["export", "--spec", spec, "--grid", "6x6", "--init", str(start),
                 "--policy", str(path), "--min", "--format", "drn", "--out", str(drn)]) == 0
    document = json.loads(path.read_text())
    again = load_policy(path, problem)
    assert isinstance(again, ReachablePolicy)
    assert sum(len(layer) for layer in again.layers) == len(document["entries"])
    assert problem.probability(again) == pytest.approx(worst.probability, abs=1e-12)
    storm = check_drn(drn, 'P=? [F "accept"]')
    assert abs(storm.value - worst.probability) <= 1e-9
    # Storm's own minimum on the unrolled product: the written policy attains it
    unrolled = tmp_path / "unrolled.drn"
    assert main(["export", "--spec", spec, "--grid", "6x6", "--init", str(start),
                 "--format", "drn", "--out", str(unrolled)]) == 0
    assert abs(check_drn(unrolled, 'Pmin=? [F "accept"]').value - storm.value) <= 1e-9
    best = problem.max_probability().probability
    assert worst.probability < best  # the two policies differ
