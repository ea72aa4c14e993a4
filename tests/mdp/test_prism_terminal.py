"""A PRISM model built only as far as the formula needs: ``load_prism(terminal=)``.

Every figure is checked a second way: the terminal letters against STL semantics over every
trajectory of letters (brute force), an atom's integer form against the atom's own
evaluation, and the build that stops against the whole build (values, reached product
states, the optimal policy on them) and against Storm's own builder and model checking.
"""

import dataclasses
import json
import functools
import itertools
import re
from pathlib import Path

import numpy as np
import pytest
from conftest import Tally, Verdicts, extra, storm_value
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

stormpy = extra("stormpy")

from stlverify import Problem  # noqa: E402
from stlverify.mdp.prism import UNLABELLED, load_jani, load_prism  # noqa: E402
from stlverify.monitors.compiled import CompiledMonitor, all_label_classes  # noqa: E402
from stlverify.monitors.progression import atoms_of  # noqa: E402
from stlverify.stl.terminal import (  # noqa: E402
    _closed_form,
    _integer_form,
    terminal_condition,
    terminal_letters,
)
from stlverify.stl.ast import (  # noqa: E402
    Always,
    And,
    Eventually,
    Formula,
    Or,
    Predicate,
    Proposition,
    Until,
)  # noqa: E402
from stlverify.stl.parse import parse  # noqa: E402
from stlverify.stl.semantics import evaluate_state_formula  # noqa: E402
from stlverify.strategies import bounded_formulas  # noqa: E402

TESTS = Path(__file__).resolve().parents[1] / "models"
BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks" / "models"
TALLY = Tally()
SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])


# ---------------------------------------------------------------------------------------------
# The terminal letters, by brute force over trajectories of letters

#: The atoms of the drawn formulas (a and !a among them: the monitor treats every atom as a
#: letter's own coordinate, so the reference does too).
POOL = [Proposition("a"), Proposition("b"), Proposition("a", positive=False)]


def independent(formula, atoms):
    """`formula` with atom i replaced by the Boolean signal p<i>: every truth vector occurs."""
    if isinstance(formula, Predicate):
        return Proposition(f"p{atoms.index(formula)}")
    changes = {field.name: independent(getattr(formula, field.name), atoms)
               for field in dataclasses.fields(formula)
               if isinstance(getattr(formula, field.name), Formula)}
    return dataclasses.replace(formula, **changes)


def brute_force_terminal(formula):
    """Per letter (atom 0 slowest): entering it decides Φ after every undecided prefix, by STL
    semantics over every trajectory of letters."""
    atoms = list(atoms_of(formula))
    letters = all_label_classes(len(atoms))
    n, T = len(letters), formula.horizon
    verdict = Verdicts(independent(formula, atoms),
                       {f"p{i}": letters[:, i].astype(float) for i in range(len(atoms))})

    @functools.cache
    def outcomes(prefix):
        if len(prefix) == T + 1:
            return frozenset([verdict(prefix)])
        return frozenset().union(*(outcomes(prefix + (v,)) for v in range(n)))

    return [all(len(outcomes(prefix + (v,))) == 1
                for t in range(T + 1)
                for prefix in itertools.product(range(n), repeat=t)
                if len(outcomes(prefix)) == 2)
            for v in range(n)]


@SETTINGS
@given(bounded_formulas(POOL, max_depth=3, max_horizon=3, equalities=False), st.booleans())
def test_terminal_letters_are_the_letters_that_decide_after_every_open_prefix(formula, keep):
    expected = brute_force_terminal(formula)
    monitor = CompiledMonitor(formula, all_label_classes(len(atoms_of(formula))))
    assert terminal_letters(monitor).tolist() == expected
    TALLY.steer("letters", any(expected) and not all(expected), keep)


@st.composite
def closed_forms(draw):
    """``F[0,k] p``, ``G[0,k] p`` or ``a U[0,k] b`` over the pool's atoms, k = 0 … 3."""
    k = draw(st.integers(0, 3))
    a, b = draw(st.sampled_from(POOL)), draw(st.sampled_from(POOL))
    return draw(st.sampled_from([Eventually(0, k, a), Always(0, k, a), Until(0, k, a, b)]))


@SETTINGS
@given(closed_forms())
def test_the_closed_forms_are_the_monitors_terminal_letters(formula):
    atoms = atoms_of(formula)
    expected = brute_force_terminal(formula)
    monitor = CompiledMonitor(formula, all_label_classes(len(atoms)))
    assert terminal_letters(monitor).tolist() == expected == _closed_form(formula, atoms)
    assert terminal_condition(formula).mask == tuple(expected)


# ---------------------------------------------------------------------------------------------
# An atom over one integer variable as a PRISM expression


def holds_in_text(text, name, x):
    """The integer form's truth at x, read back from its text (the forms it writes)."""
    if text in ("true", "false"):
        return text == "true"
    negated = text.startswith("!")
    body = text[1:] if negated else text
    bounds = re.findall(rf"\({name} (>=|<=) (-?\d+)\)", body)
    assert bounds and len(bounds) <= 2, text
    value = all(x >= int(k) if op == ">=" else x <= int(k) for op, k in bounds)
    return value != negated


@SETTINGS
@given(st.floats(-8, 8, allow_nan=False).filter(lambda c: abs(c) > 1e-3),
       st.sampled_from(["<", "<=", ">", ">=", "==", "!="]),
       st.one_of(st.integers(-20, 20).map(float), st.floats(-30, 30, allow_nan=False)))
def test_the_integer_form_of_an_atom_holds_where_the_atom_does(coefficient, op, bound):
    atom = Predicate((("x", coefficient),), op, bound)
    text = _integer_form(atom)
    xs = list(range(-60, 61)) + [2**62, -(2**62), 2**63 - 1, -(2**63)]
    truth = evaluate_state_formula(atom, {"x": np.array(xs, dtype=np.float64)})
    assert [holds_in_text(text, "x", x) for x in xs] == truth.tolist()


def test_an_atom_with_an_exact_grid_threshold():
    # 0.1·x > 0.3 holds from x = 3 on, as 0.1·3 rounds to 0.30000000000000004 > 0.3: the
    # form follows the engine's double evaluation, not the real numbers (from x = 4)
    atom = Predicate((("x", 0.1),), ">", 0.3)
    assert _integer_form(atom) == "(x >= 3)"
    assert _integer_form(Predicate((("x", 1.0),), "<", 4.5)) == "(x <= 4)"
    assert _integer_form(Predicate((("x", -2.0),), ">=", 3.0)) == "(x <= -2)"


def test_no_condition_where_nothing_decides_or_an_atom_reads_two_signals():
    assert terminal_condition(parse("G[0,3] F[0,1] g > 0.5")) is None
    assert terminal_condition(parse("F[0,3] x + y > 2")) is None
    assert terminal_condition(parse("F[0,3] g > 0.5")).mask == (False, True)


def test_no_monitor_is_built_where_no_first_letter_decides():
    # G(r -> F g) has no deciding letter (the monitor of a short one says so); the long one's
    # thousand-layer monitor is not built to find that out
    short = CompiledMonitor("G[0,30] (r > 0.5 -> F[0,5] g > 0.5)")
    assert not terminal_letters(short).any()
    assert terminal_condition(parse("G[0,1000] (r > 0.5 -> F[0,20] g > 0.5)")) is None
    # a monitor past max_states: no condition (the whole build), not an error
    either = parse("(x < 4.5 U[0,50] g > 0.5) | F[0,3] y > 1")
    # letters (x, g, y): y with x false decides (it accepts while F[0,3] y is open, and
    # otherwise finds the until alone, which !x & !g rejects), and so does g with y; g
    # without y does not (after !x at t = 0 only F[0,3] y is open), nor x & !g & y at t > 3
    condition = terminal_condition(either)
    assert condition.mask == (False, True, False, True, False, False, False, True)
    assert terminal_condition(either, max_states=10) is None


# ---------------------------------------------------------------------------------------------
# The build that stops against the whole build

MODELS = {
    "delivery": (TESTS / "delivery.prism", "N=3,p=0.7",
                 ["pos > 1.5", "pos < 2.5", "carrying > 0.5", "delivered > 0.5", "goal > 0.5",
                  "tries > 0.5", "open < 0.5", "done > 0.5"]),
    "election": (TESTS / "election.prism", None,
                 ["elected > 0.5", "stalled > 0.5", "votes > 1.5", "crashed > 0.5",
                  "phase < 0.5"]),
    "grid": (TESTS / "grid6x6.prism", None,
             ["col > 3.5", "row > 3.5", "goal > 0.5", "col < 1.5", "row < 2.5"]),
    "gather": (BENCHMARKS / "gather.prism", "N=4,B=2",
               ["x < 2.5", "y > 0.5", "carrying > 0.5", "stored > 1.5", "success > 0.5",
                "home > 0.5", "depot > 0.5", "stored == 1"]),
}


def formulas_over(pool):
    return bounded_formulas([parse(text) for text in pool], max_depth=3, max_horizon=8)


@st.composite
def instances(draw):
    """A test model and a formula over its signals: any bounded formula, or one of the shapes
    whose letters decide it (``a U b``, ``F a``, ``G a & φ``, ``F a | φ``), so that most
    builds stop somewhere."""
    name = draw(st.sampled_from(sorted(MODELS)))
    path, constants, pool = MODELS[name]
    general = draw(formulas_over(pool))
    a, b = (draw(st.sampled_from([parse(text) for text in pool])) for _ in range(2))
    k = draw(st.integers(max(general.horizon, 1), general.horizon + 4))
    shape = draw(st.sampled_from(["any", "until", "eventually", "always and", "eventually or"]))
    formula = {
        "any": general,
        "until": Until(0, k, a, b),
        "eventually": Eventually(0, k, a),
        "always and": And(Always(0, k, a), general),
        "eventually or": Or(Eventually(0, k, a), general),
    }[shape]
    return path, constants, formula


def walk_pairs(pruned, full, formula, high_pruned, high_full):
    """Every reached undecided (t, s, m) of the pruned build, paired with the whole build's
    (by state names, each build's monitor run along the same histories); asserts that the two
    optimal policies take the same action there. Returns the number of pairs."""
    index_full = {name: s for s, name in enumerate(full.model.state_names)}
    product_p, product_f = pruned.automaton_product, full.automaton_product
    monitor_p, monitor_f = product_p.monitor, product_f.monitor
    class_p, class_f = product_p.labelling.class_of, product_f.labelling.class_of
    T = formula.horizon
    s0 = pruned.model.initial
    layer = {(s0, int(monitor_p.next_state[0, class_p[s0]]),
              int(monitor_f.next_state[0, class_f[index_full[pruned.model.state_names[s0]]]]))}
    pairs = 0
    for t in range(T + 1):
        following = set()
        for s, m_p, m_f in layer:
            open_p, open_f = monitor_p.verdict[m_p] == 0, monitor_f.verdict[m_f] == 0
            # decided in the pruned product wherever in the whole one; possibly earlier, as
            # its monitor reads fewer label classes (those only past deciding states missing)
            assert open_f or not open_p
            if not open_p or t == T:
                continue
            pairs += 1
            s_full = index_full[pruned.model.state_names[s]]
            a_p = high_pruned.policy.action(t, s, m_p)
            a_f = high_full.policy.action(t, s_full, m_f)
            assert pruned.model.actions[a_p] == full.model.actions[a_f], (t, s, m_p, m_f)
            for a in pruned.model.enabled_actions(s):
                for s2 in pruned.model.distribution(s, int(a))[0]:
                    s2_full = index_full[pruned.model.state_names[s2]]
                    following.add((int(s2), int(monitor_p.next_state[m_p, class_p[s2]]),
                                   int(monitor_f.next_state[m_f, class_f[s2_full]])))
        layer = following
    return pairs


@SETTINGS
@given(instances(), st.booleans())
def test_the_build_that_stops_answers_as_the_whole_build(instance, keep):
    path, constants, formula = instance
    full_mdp = load_prism(path, constants)
    pruned_mdp = load_prism(path, constants, terminal=formula)
    assert pruned_mdp.n_states <= full_mdp.n_states
    names = set(full_mdp.state_names)
    assert set(pruned_mdp.state_names) <= names
    condition = terminal_condition(formula)
    if condition is not None:  # Storm's builder stopped at exactly the deciding states
        unlabelled = pruned_mdp.action_index(UNLABELLED) if UNLABELLED in pruned_mdp.actions \
            else None
        for s in np.flatnonzero(condition.letters_of(pruned_mdp.signal)):
            assert pruned_mdp.enabled_actions(s).tolist() == [unlabelled]
            assert pruned_mdp.distribution(s, unlabelled)[0].tolist() == [s]
    else:
        assert pruned_mdp.n_states == full_mdp.n_states
    full, pruned = Problem(full_mdp, formula), Problem(pruned_mdp, formula)
    high_f, high_p = full.max_probability(), pruned.max_probability()
    low_f, low_p = full.min_probability(), pruned.min_probability()
    assert abs(high_f.probability - high_p.probability) <= 1e-12
    assert abs(low_f.probability - low_p.probability) <= 1e-12
    assert high_p.reachable_states <= high_f.reachable_states
    # the choices by rank (a solve's build: no choice labels) hold the same optima, to the bit
    ranked_mdp = load_prism(path, constants, terminal=formula, action_names=False)
    assert all(name == UNLABELLED or name.startswith(UNLABELLED + "#")
               for name in ranked_mdp.actions)
    assert ranked_mdp.n_actions == int(pruned_mdp.enabled.sum(axis=1).max())
    ranked = Problem(ranked_mdp, formula)
    assert ranked.max_probability().probability == high_p.probability
    assert ranked.min_probability().probability == low_p.probability
    pairs = walk_pairs(pruned, full, formula, high_p, high_f)
    smaller = pruned_mdp.n_states < full_mdp.n_states
    TALLY.steer("build", smaller and pairs > 0 and 0 < high_f.probability, keep)


def test_the_share_of_non_trivial_draws(request):
    TALLY.assert_ran(request, {
        "letters": test_terminal_letters_are_the_letters_that_decide_after_every_open_prefix,
        "build": test_the_build_that_stops_answers_as_the_whole_build,
    })


# ---------------------------------------------------------------------------------------------
# Against Storm: its builder for the same property, its model checking


@pytest.mark.parametrize("k", [200, 400])
def test_the_gathering_until_builds_the_states_storms_builder_builds(k):
    path = BENCHMARKS / "gather.prism"
    formula = parse(f"x < 4.5 U[0,{k}] success > 0.5")
    mdp = load_prism(path, "N=100,B=5", signals=formula.variables(), terminal=formula)
    program = stormpy.parse_prism_program(str(path), prism_compatibility=True)
    program, _ = stormpy.instantiate_constants(program, "N=100,B=5")
    properties = stormpy.parse_properties(f'Pmax=? [x<=4 U<={k} "success"]', program)
    model = stormpy.build_model(program, properties)
    assert mdp.n_states == model.nr_states == 6001
    ours = Problem(mdp, formula).max_probability().probability
    result = stormpy.model_checking(model, properties[0])
    assert abs(ours - result.get_value(model.initial_states[0])) <= 1e-9


@pytest.mark.parametrize("prop, spec, same", [
    ('Pmax=? [F<=12 "done"]', "F[0,12] done > 0.5", True),
    ('Pmin=? [F<=12 "done"]', "F[0,12] done > 0.5", True),
    # Storm stops at the atomic operands of an until only, not at !"goal": it builds more
    ('Pmax=? [!"goal" U<=9 carrying]', "goal < 0.5 U[0,9] carrying > 0.5", False),
    ('Pmin=? [pos<=1 U<=10 "done"]', "pos < 1.5 U[0,10] done > 0.5", True),
])
def test_storms_own_check_equals_the_build_that_stops(prop, spec, same):
    path = TESTS / "delivery.prism"
    formula = parse(spec)
    mdp = load_prism(path, "N=3,p=0.7", signals=formula.variables(), terminal=formula)
    problem = Problem(mdp, formula)
    ours = (problem.min_probability() if prop.startswith("Pmin")
            else problem.max_probability()).probability
    assert abs(ours - storm_value(path, prop, {"N": 3, "p": 0.7})) <= 1e-9
    storms = storm_states(path, prop, "N=3,p=0.7")
    assert mdp.n_states == storms if same else mdp.n_states < storms


def storm_states(path, prop, constants):
    """The states Storm's builder builds for the property (its terminal states unexplored)."""
    program = stormpy.parse_prism_program(str(path), prism_compatibility=True)
    program, _ = stormpy.instantiate_constants(program, constants)
    return stormpy.build_model(program, stormpy.parse_properties(prop, program)).nr_states


def test_the_delivery_until_stops_where_storm_does():
    path = TESTS / "delivery.prism"
    formula = parse("pos < 1.5 U[0,10] done > 0.5")
    whole = load_prism(path, "N=3,p=0.7", signals=formula.variables())
    stopped = load_prism(path, "N=3,p=0.7", signals=formula.variables(), terminal=formula)
    assert stopped.n_states == storm_states(path, 'Pmax=? [pos<=1 U<=10 "done"]', "N=3,p=0.7")
    assert stopped.n_states < whole.n_states


def test_a_formula_over_storms_deadlock_label_builds_everything():
    # Storm labels no terminal state "deadlock": a formula reading it stops nowhere
    path = TESTS / "delivery.prism"
    formula = parse("F[0,9] deadlock > 0.5")
    whole = load_prism(path, "N=3,p=0.7", signals=formula.variables())
    stopped = load_prism(path, "N=3,p=0.7", signals=formula.variables(), terminal=formula)
    assert stopped.n_states == whole.n_states


def test_a_jani_model_stops_at_its_variables_not_at_its_labels():
    path = TESTS / "counter.jani"
    whole = load_jani(path, "K=3")
    over_x = parse("F[0,6] x > 1.5")
    stopped = load_jani(path, "K=3", terminal=over_x)
    assert stopped.n_states < whole.n_states
    for formula, mdp in ((over_x, stopped),):
        problem, reference = Problem(mdp, formula), Problem(whole, formula)
        assert problem.max_probability().probability == pytest.approx(
            reference.max_probability().probability, abs=1e-12)
        assert problem.min_probability().probability == pytest.approx(
            reference.min_probability().probability, abs=1e-12)
    # the label goal is a transient variable: the build does not stop at it
    over_goal = parse("F[0,6] goal > 0.5")
    assert load_jani(path, "K=3", terminal=over_goal).n_states == whole.n_states


def test_solve_builds_only_what_the_formula_needs_unless_an_initial_state_is_named(capsys):
    from stlverify.cli import main

    path = TESTS / "delivery.prism"
    spec = "pos < 1.5 U[0,10] done > 0.5"
    base = ["solve", "--prism", str(path), "--constants", "N=3,p=0.7", "--spec", spec, "--json"]
    reports = {}
    for name, extra_flags in (("stopped", []), ("named", ["--init", "0"]),
                              ("profile", ["--robustness-profile"])):
        assert main(base + extra_flags) == 0
        reports[name] = json.loads(capsys.readouterr().out)
    whole = load_prism(path, "N=3,p=0.7").n_states
    assert reports["stopped"]["mdp_states"] == storm_states(
        path, 'Pmax=? [pos<=1 U<=10 "done"]', "N=3,p=0.7") < whole
    assert reports["named"]["mdp_states"] == reports["profile"]["mdp_states"] == whole
    probabilities = {report["probability"] for report in reports.values()}
    assert max(probabilities) - min(probabilities) <= 1e-12
    assert abs(reports["stopped"]["probability"]
               - storm_value(path, 'Pmax=? [pos<=1 U<=10 "done"]', {"N": 3, "p": 0.7})) <= 1e-9


def test_terminal_states_storm_reads_otherwise_make_the_whole_model_be_built(monkeypatch):
    # an expression that is not the letters' (every state terminal): the built states of
    # terminal letter do not match Storm's label of it, and the model is built whole
    import stlverify.mdp.prism as prism

    monkeypatch.setattr(prism, "_expression_text", lambda tree, texts: "(pos >= 0)")
    path = TESTS / "delivery.prism"
    formula = parse("pos < 1.5 U[0,10] done > 0.5")
    built = load_prism(path, "N=3,p=0.7", signals=formula.variables(), terminal=formula)
    assert built.n_states == load_prism(path, "N=3,p=0.7").n_states
