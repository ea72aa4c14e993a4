"""Shared test setup: the hypothesis profile, and the references several test files compare with.

The references are written from the definitions (docs/semantics.md, "Windows", "Flags (F-MDP)"
and "Problems 1 and 3"), using nothing from stlverify's monitors, products or solvers:

- :class:`Spec`: Φ's pieces read straight off the formula tree, and the paper's flags;
- :class:`Verdicts`: ``s_{0:T} ⊨ Φ`` by STL semantics of the whole formula (``satisfies``);
- :func:`optimum_over_histories`: Problem 1's max (or min) over deterministic
  history-dependent policies, by expectimax over every history;
- :func:`flag_policy_value`: a flag policy's ``Pr[Φ]``, by the sum over its trajectories;
- :class:`Tally`: the share of property-test draws that are non-trivial, asserted per module;
- :func:`storm_value`: Storm's own value of a property, as written, on a PRISM file;
- :func:`choice_model`: a random dense model and the same model in Storm's layout of
  choices (:class:`~stlverify.mdp.choices.ChoiceMDP`);
- :func:`extra`: the one way a test imports an optional dependency: skipped without it, except
  under CI (``CI`` or ``STLVERIFY_REQUIRE_EXTRAS=1`` set), where a missing extra fails;
  :func:`needs` likewise for a feature of an installed extra.

Test files import them with ``from conftest import ...`` (``tests/`` is on ``sys.path`` because
this file is collected from it).
"""

import importlib
import itertools
import math
import os

import numpy as np
import pytest
from hypothesis import reject, settings, target
from hypothesis import strategies as st

from stlverify.mdp.model import MDP
from stlverify.stl.ast import Always, And, Eventually, Or
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.strategies import fragment_formulas, instances

# No wall-clock limits anywhere: a slow machine must not fail a correct test.
settings.register_profile("stlverify", deadline=None)
settings.load_profile("stlverify")


# ---------------------------------------------------------------------------------------------
# Optional dependencies: skipped on a developer's machine, required in CI


def _set(name):
    return os.environ.get(name, "").strip().lower() not in ("", "0", "false", "no")


#: Whether a missing optional dependency fails instead of skipping: under CI (``CI`` set, as
#: CI services and ``.ci/run`` do) or with ``STLVERIFY_REQUIRE_EXTRAS=1``. CI installs every
#: extra the README's Quickstart names, so a skip there would hide a test that never ran.
REQUIRE_EXTRAS = _set("CI") or _set("STLVERIFY_REQUIRE_EXTRAS")

#: The start of the reason ``pytest.importorskip`` gives (the safety net below reads it).
_IMPORT_SKIP = "could not import"


def extra(module, reason=None):
    """Import `module`, an optional dependency; skip the test (or module) without it.

    Under :data:`REQUIRE_EXTRAS` the import must succeed: a missing module fails the test
    (at module level, the collection) instead. Call it at module level for a module that
    needs the extra throughout, or inside the tests that need it.
    """
    try:
        return importlib.import_module(module)
    except ImportError as error:
        why = f"{_IMPORT_SKIP} {module!r}: {error}" + (f" ({reason})" if reason else "")
    if REQUIRE_EXTRAS:
        pytest.fail(f"{why}; CI (CI or STLVERIFY_REQUIRE_EXTRAS set) requires every extra "
                    "the README's Quickstart installs", pytrace=False)
    pytest.skip(why, allow_module_level=True)


def needs(condition, reason):
    """Skip the test unless `condition` (a feature of an installed extra), failing under CI.

    For an extra that is installed but too old for the test (say, a stormpy without interval
    models): CI installs what the README names, so there the test must run.
    """
    if condition:
        return
    if REQUIRE_EXTRAS:
        pytest.fail(f"{reason}; CI requires it", pytrace=False)
    pytest.skip(reason)


def _fail_import_skips(report):
    """The safety net: a skip from a direct ``pytest.importorskip`` fails under CI too."""
    if REQUIRE_EXTRAS and report.skipped and isinstance(report.longrepr, tuple):
        reason = str(report.longrepr[2])
        if reason.startswith("Skipped: ") or _IMPORT_SKIP in reason:
            reason = reason.removeprefix("Skipped: ")
        if reason.startswith(_IMPORT_SKIP):
            report.outcome = "failed"
            report.longrepr = f"{reason}; CI requires every extra the README installs"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_import_skips(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_import_skips(outcome.get_result())


# ---------------------------------------------------------------------------------------------
# The fragment and the paper's flags


def outer_parts(formula):
    """``(outer, a, b, φ)`` of ``Φ = F[a,b] φ`` or ``G[a,b] φ``."""
    match formula:
        case Eventually(a, b, inner):
            return "F", a, b, inner
        case Always(a, b, inner):
            return "G", a, b, inner
    raise AssertionError(f"not an outer F/G: {formula}")


def leaves(inner):
    """The sub-formulae ``(op, c, d, ϕ)`` of φ, left to right."""
    match inner:
        case And(left, right) | Or(left, right):
            return leaves(left) + leaves(right)
        case Eventually(c, d, body):
            return [("F", c, d, body)]
        case Always(c, d, body):
            return [("G", c, d, body)]
    raise AssertionError(f"not a sub-formula layer: {inner}")


def combine(inner, bits):
    """φ's value from one value per leaf (left to right): ∧ is min, ∨ is max."""
    position = iter(range(len(bits)))

    def walk(node):
        match node:
            case And(left, right):
                return np.minimum(walk(left), walk(right))
            case Or(left, right):
                return np.maximum(walk(left), walk(right))
        return bits[next(position)]

    return walk(inner)


class Spec:
    """Φ's pieces as the tests compute them: H, T, the windows, the sub-formulae, the flags."""

    def __init__(self, formula):
        self.formula = formula if not isinstance(formula, str) else parse(formula)
        self.outer, self.a, self.b, self.inner = outer_parts(self.formula)
        self.leaves = leaves(self.inner)
        self.H = max(d for _, _, d, _ in self.leaves)
        self.T = self.b + self.H
        self.windows = range(self.a + self.H, self.b + self.H + 1)
        self.flag_sizes = tuple(d + 1 for _, _, d, _ in self.leaves)
        self.aligned = all((c, d) == (0, self.H) for _, c, d, _ in self.leaves)

    def truth(self, valuations):
        """``truth[s][i]``: state s satisfies ϕ_i, each judged by `satisfies` on one sample."""
        n = len(next(iter(valuations.values())))
        return [
            tuple(
                satisfies(body, {k: [float(v[s])] for k, v in valuations.items()})
                for _, _, _, body in self.leaves
            )
            for s in range(n)
        ]

    # docs/semantics.md, "Flags (F-MDP)": min/max the right way round
    def flags_after(self, flags, label):
        """The flags after leaving a state with these sub-formula labels."""
        new = []
        for (op, _, d, _), k, holds in zip(self.leaves, flags, label):
            if op == "F":
                new.append(d if holds else max(k - 1, 0))
            else:
                new.append(min(k + 1, d) if holds else 0)
        return tuple(new)

    def flag_sat(self, flags, label):
        """The F-MDP's sat of φ in a state with these labels and flags."""
        bits = [
            (k > 0 or holds) if op == "F" else (k == d and holds)
            for (op, _, d, _), k, holds in zip(self.leaves, flags, label)
        ]
        return bool(combine(self.inner, bits))

    def flag_index(self, flags):
        return int(np.ravel_multi_index(flags, self.flag_sizes))


def flags_along(spec, truth, trajectory):
    """The paper's flags at every time of `trajectory` (all 0 at t = 0)."""
    flags = [tuple(0 for _ in spec.leaves)]
    for s in trajectory[:-1]:
        flags.append(spec.flags_after(flags[-1], truth[s]))
    return flags


# ---------------------------------------------------------------------------------------------
# Problem 1 by brute force


def signal_of(valuations, trajectory):
    """The signal a trajectory of states gives: each variable's values along it."""
    return {
        name: np.asarray(values, float)[list(trajectory)] for name, values in valuations.items()
    }


class Verdicts:
    """``s_{0:T} ⊨ Φ`` by STL semantics of the whole formula at time 0, cached per trajectory.

    `spec` is a :class:`Spec`, or any bounded formula (a ``Formula`` or its text).
    """

    def __init__(self, spec, valuations):
        formula = spec.formula if isinstance(spec, Spec) else spec
        self.formula = parse(formula) if isinstance(formula, str) else formula
        self.valuations, self.cache = valuations, {}

    def __call__(self, trajectory):
        trajectory = tuple(int(s) for s in trajectory)
        if trajectory not in self.cache:
            signal = signal_of(self.valuations, trajectory)
            self.cache[trajectory] = satisfies(self.formula, signal)
        return self.cache[trajectory]



# ---------------------------------------------------------------------------------------------
# Learning curves


def value_over_trajectories(problem, policy, on):
    """``Pr^π[Φ]`` by the sum over trajectories, the policy fed its memory as the learner's
    product defines it, every trajectory judged by STL semantics (no solver)."""
    mdp, T = problem.model, problem.horizon
    P = mdp.to_dense()
    verdict = Verdicts(problem.formula, {k: np.asarray(v, float) for k, v in mdp.signal.items()})
    if on == "fmdp":
        product = problem.flag_mdp
        classes = product.labelling.class_of
        step = lambda s, m: int(product.next_monitor[classes[s], m])  # noqa: E731
        start = int(product.decode(product.initial_state(problem.initial))[1])
    else:
        product = problem.automaton_product
        step = lambda s, m: int(product.after_reading(s, m))  # noqa: E731
        start = int(product.monitor.initial)
    total = 0.0

    def walk(history, m, probability):
        nonlocal total
        if len(history) == T + 1:
            total += probability * float(verdict(history))
            return
        s = history[-1]
        action = policy.action(len(history) - 1, s, m)
        for s2 in np.flatnonzero(P[action, s]):
            walk((*history, int(s2)), step(s, m), probability * P[action, s, s2])

    walk((problem.initial,), start, 1.0)
    return total


def first_settled(value, pmax, episodes, epsilon):
    """The definition: the first i such that every j >= i is within epsilon."""
    for i in range(len(value)):
        if all(pmax - v <= epsilon for v in value[i:]):
            return int(episodes[i])
    return None


def optimum_over_histories(P, spec, verdict, s0, best=max, enabled=None):
    """``best_π Pr^π[Φ]`` over deterministic history-dependent π: the best action per history.

    `P` is the dense ``(A, S, S)`` array; `spec` a :class:`Spec` or the horizon ``T`` as an
    int; `verdict` a :class:`Verdicts` (or any function of a trajectory ``s_0 … s_T``); `best`
    is ``max`` or ``min``. `enabled`, an ``(S, A)`` bool array, restricts each history's
    choice to the actions its last state offers (docs/semantics.md, "Enabled actions");
    every action by default.
    """
    A, S, _ = P.shape
    T = spec.T if isinstance(spec, Spec) else int(spec)
    offered = np.ones((S, A), bool) if enabled is None else np.asarray(enabled, bool)
    memo = {}

    def value(history):
        if len(history) == T + 1:
            return float(verdict(history))
        if history not in memo:
            last = history[-1]
            memo[history] = best(
                sum(P[a, last, s] * value(history + (s,)) for s in range(S) if P[a, last, s] > 0)
                for a in range(A) if offered[last, a]
            )
        return memo[history]

    return value((int(s0),))


def flag_policy_value(P, spec, valuations, policy, s0):
    """``Pr^π[s_{0:T} ⊨ Φ]`` of a ``"flags"`` policy, by the sum over its trajectories.

    `P` the dense ``(A, S, S)`` array, `spec` a :class:`Spec`; at time t the policy reads
    ``s_t`` and the paper's flags after ``s_0 … s_{t−1}`` (:func:`flags_along`, indexed by
    :meth:`Spec.flag_index`); a whole trajectory is judged by :class:`Verdicts`. Any policy
    table, stationary ``(S, M)`` or ``(T, S, M)``, of any alignment.
    """
    truth, verdict = spec.truth(valuations), Verdicts(spec, valuations)

    def walk(trajectory, flags, probability):
        t = len(trajectory) - 1
        if t == spec.T:
            return probability * float(verdict(trajectory))
        s = trajectory[-1]
        a = policy.action(t, s, spec.flag_index(flags))
        after = spec.flags_after(flags, truth[s])
        return sum(walk((*trajectory, s2), after, probability * P[a, s, s2])
                   for s2 in np.flatnonzero(P[a, s]))

    return walk((int(s0),), tuple(0 for _ in spec.leaves), 1.0)


def brute_force_optimum(mdp, formula, s0=None, best=max):
    """Problem 1 on an :class:`~stlverify.mdp.model.MDP` by :func:`optimum_over_histories`.

    Any bounded formula: it is judged on ``s_0 … s_T`` with ``T = hrz(Φ)``; only the actions
    each state offers are chosen from. The mask is read as the rows of ``mdp.to_dense()``
    that are not all zero, not from ``mdp.enabled``.
    """
    formula = parse(formula) if isinstance(formula, str) else formula
    valuations = {name: np.asarray(column, float) for name, column in mdp.valuations.items()}
    s0 = mdp.initial if s0 is None else s0
    P = mdp.to_dense()
    return optimum_over_histories(P, formula.horizon, Verdicts(formula, valuations), s0, best,
                                  enabled=(P > 0).any(axis=2).T)


def dense_numbers(P, labels, spec, initial, enabled=None):
    """Pr1, best count, min/max Pr over count-optimal policies, on MDP × flags (aligned).

    A dense backward induction over MDP × the paper's flags × time: `P` the ``(A, S, S)``
    array, ``labels[s]`` the sub-formula labels of state s, `spec` a :class:`Spec` whose
    sub-formulae are all ``[0, H]`` (then the flags are exact and Problem 1's optimum is
    Markov in MDP × flags × decided). `enabled`, an ``(S, A)`` bool array, leaves out the
    actions a state does not offer (their Q-value is −∞ for a maximum, +∞ for a minimum).
    """
    assert spec.aligned, "dense_numbers needs an aligned formula"
    A, S, _ = P.shape
    offered = np.ones((S, A), bool) if enabled is None else np.asarray(enabled, bool)
    combos = list(itertools.product(*(range(n) for n in spec.flag_sizes)))
    index = {k: i for i, k in enumerate(combos)}
    update = np.array([[index[spec.flags_after(k, labels[s])] for k in combos] for s in range(S)])
    sat = np.array([[spec.flag_sat(k, labels[s]) for k in combos] for s in range(S)])
    outer, T, windows = spec.outer, spec.T, set(spec.windows)

    def q(values, disabled=-np.inf):
        Q = np.stack([np.take_along_axis(P[x] @ values, update, axis=1) for x in range(A)])
        Q[~offered.T] = disabled
        return Q

    def decide(t, continuation):
        if t not in windows:
            return continuation
        if t == T:
            return sat.astype(float)
        return np.where(sat, 1.0, continuation) if outer == "F" else np.where(sat, continuation, 0)

    values = sat.astype(float) if T in windows else np.zeros(sat.shape)
    optimal = [None] * T
    for t in reversed(range(T)):
        Q = q(values)
        best = Q.max(axis=0)
        optimal[t] = Q >= best - 1e-12 * np.maximum(1.0, np.abs(best))
        values = best + (sat if t in windows else 0.0)
    count = values[initial, 0]
    results = []
    for choose in (None, np.min, np.max):
        values = decide(T, None)
        for t in reversed(range(T)):
            Q = q(values, np.inf if choose is np.min else -np.inf)
            if choose is None:
                best = Q.max(axis=0)
            else:
                masked = np.where(optimal[t], Q, np.inf if choose is np.min else -np.inf)
                best = choose(masked, axis=0)
            values = decide(t, best)
        results.append(values[initial, 0])
    return results[0], count, results[1], results[2]


# ---------------------------------------------------------------------------------------------
# Random models and formulas, steered towards non-trivial probabilities


@st.composite
def mixing_models(draw, n_states=(2, 3), n_actions=(2, 2), values=(0, 1, 2),
                  variables=("x", "y")):
    """``(P, valuations, s0)``: a dense ``(A, S, S)`` stochastic array and small valuations.

    Weights are integers 0-3 and every row has at least two successors (when S > 1), so that
    probabilities mix and are rarely 0 or 1; zeros remain where S > 2. Valuations are drawn
    from `values`, which :func:`split_formulas`' thresholds fall between.
    """
    S = draw(st.integers(*n_states))
    A = draw(st.integers(*n_actions))
    P = np.zeros((A, S, S))
    for a in range(A):
        for s in range(S):
            weights = np.array(draw(st.lists(st.integers(0, 3), min_size=S, max_size=S)), float)
            first = draw(st.integers(0, S - 1))
            weights[[first, (first + 1) % S]] += 1.0  # two successors at least
            P[a, s] = weights / weights.sum()
    valuations = {}
    for name in variables:
        column = [draw(st.sampled_from(values)) for _ in range(S)]
        if S > 1 and len(set(column)) == 1:  # a constant variable splits nothing
            column[-1] = values[(values.index(column[-1]) + 1) % len(values)]
        valuations[name] = np.array(column, float)
    return P, valuations, draw(st.integers(0, S - 1))


@st.composite
def action_masks(draw, n_states, n_actions):
    """An ``(S, A)`` bool mask of enabled actions, every state with at least one, steered.

    With two or more actions and states, one state offers a single action and another
    several, so that the mask restricts some choice and leaves another open.
    """
    S, A = n_states, n_actions
    mask = np.zeros((S, A), bool)
    for s in range(S):
        count = draw(st.integers(1, A))
        mask[s, draw(st.permutations(range(A)))[:count]] = True
    if S >= 2 and A >= 2:
        single, several = draw(st.permutations(range(S)))[:2]
        mask[single] = False
        mask[single, draw(st.integers(0, A - 1))] = True
        mask[several, :2] = True
    return mask


@st.composite
def masked_models(draw, n_states=(2, 3), n_actions=(2, 3), values=(0, 1, 2),
                  variables=("x", "y")):
    """``(P, valuations, s0, mask)``: :func:`mixing_models` with the rows of the actions the
    mask (:func:`action_masks`) disables emptied, so that ``P[a, s]`` is zero exactly where
    ``mask[s, a]`` is false."""
    P, valuations, s0 = draw(mixing_models(n_states, n_actions, values, variables))
    mask = draw(action_masks(P.shape[1], P.shape[0]))
    P = P * mask.T[:, :, None]
    return P, valuations, s0, mask


def masked_instances(n_states=(2, 3), n_actions=(2, 3), variables=("x",), values=(0, 1, 2),
                     **fragment):
    """``(mdp, formula, mask)``: an MDP from :func:`masked_models` (its disabled actions'
    rows empty) and a formula from :func:`split_formulas`."""

    def build(model, formula):
        P, valuations, s0, mask = model
        return MDP.from_dense(P, valuations, initial=s0), formula, mask

    return st.builds(build, masked_models(n_states, n_actions, values, variables),
                     split_formulas(variables, values, **fragment))


def mixing_instances(n_states=(2, 3), n_actions=(2, 2), variables=("x",), values=(0, 1, 2),
                     betas=(1.0, 10.0, 50.0, 1000.0), **fragment):
    """``(mdp, formula, beta)`` like :func:`stlverify.strategies.instances`, steered: the model
    from :func:`mixing_models`, the formula from :func:`split_formulas`."""

    def build(model, formula, beta):
        P, valuations, s0 = model
        return MDP.from_dense(P, valuations, initial=s0), formula, beta

    return st.builds(build, mixing_models(n_states, n_actions, values, variables),
                     split_formulas(variables, values, **fragment), st.sampled_from(betas))


def split_formulas(variables=("x", "y"), values=(0, 1, 2), **fragment):
    """Fragment formulas whose predicates ``v > θ``, ``v < θ`` put θ between two of `values`.

    These are :func:`stlverify.strategies.instances`' formulas; `fragment` takes its
    ``max_bound``, ``max_subformulas``, ``aligned`` and ``outer``.
    """
    drawn = instances(n_states=1, n_actions=1, variables=variables, values=values, **fragment)
    return drawn.map(lambda instance: instance[1])


def steered_formulas(variables=("x", "y"), values=(0, 1, 2), **fragment):
    """Mostly :func:`split_formulas`; one draw in four any fragment formula (affine predicates,
    negations, ties with the values) from :func:`stlverify.strategies.fragment_formulas`."""
    state_depth = fragment.pop("state_depth", 1)
    split = split_formulas(variables, values, **fragment)
    return st.one_of(split, split, split,
                     fragment_formulas(variables, state_depth=state_depth, **fragment))


def is_strict(probability):
    """Strictly between 0 and 1 (beyond rounding)."""
    return 1e-12 < probability < 1 - 1e-12


# ---------------------------------------------------------------------------------------------
# Storm, as its users pose a property


def storm_value(path, prop, constants=None):
    """Storm's value of the property text `prop` at the initial state of the PRISM file `path`.

    Storm parses the program (PRISM compatibility mode) and the property itself, defines the
    undefined `constants` (a mapping of name to int, bool or number), builds the model with the
    property's state formulas kept, and model-checks it; nothing of stlverify is involved.
    """
    from fractions import Fraction

    stormpy = extra("stormpy")
    program = stormpy.parse_prism_program(str(path), prism_compatibility=True)
    manager = program.expression_manager
    definitions = {}
    for name, value in (constants or {}).items():
        if isinstance(value, bool):
            expression = manager.boolean(value)
        elif isinstance(value, int):
            expression = manager.integer(value)
        else:
            expression = manager.rational(stormpy.Rational(Fraction(str(value))))
        definitions[program.get_constant(name).expression_variable] = expression
    if definitions:
        program = program.define_undefined_constants(definitions)
    properties = stormpy.parse_properties(prop, program)
    model = stormpy.build_model(program, properties)
    result = stormpy.model_checking(model, properties[0])
    (initial,) = model.initial_states
    return result.get_value(initial)


# ---------------------------------------------------------------------------------------------
# Non-trivial draws


class Tally:
    """Counts, per name, how many property-test draws were non-trivial.

    A property test calls ``TALLY.record("name", nontrivial)`` for each draw; a final test of
    the module calls ``TALLY.assert_share(0.3)``, which checks every name recorded at least
    ``least`` times (so a run that selected only some tests does not fail it).
    """

    def __init__(self):
        self.counts = {}

    def record(self, name, nontrivial):
        seen, good = self.counts.get(name, (0, 0))
        self.counts[name] = (seen + 1, good + bool(nontrivial))
        return bool(nontrivial)

    def steer(self, name, nontrivial, keep_trivial):
        """Record a draw, after rejecting a trivial one unless `keep_trivial`.

        Call it at the end of a property test, after its assertions (a rejected draw was
        checked all the same): `keep_trivial` is a drawn boolean, so about half the trivial
        draws are replaced by new ones, and ``target`` steers generation towards non-trivial
        ones. Returns whether the draw was non-trivial.
        """
        target(float(bool(nontrivial)), label=f"non-trivial {name}")
        if not nontrivial and not keep_trivial:
            reject()
        return self.record(name, nontrivial)

    def shares(self):
        return {name: good / seen for name, (seen, good) in self.counts.items()}

    def assert_share(self, share=0.3, least=10):
        checked = {name: counts for name, counts in self.counts.items() if counts[0] >= least}
        low = {name: f"{good}/{seen}" for name, (seen, good) in checked.items()
               if good < share * seen}
        assert not low, f"non-trivial share below {share:.0%}: {low}"
        return checked

    def assert_ran(self, request, tests, share=0.3, least=10):
        """The share check of a module's last test, which cannot pass vacuously.

        `tests` maps each name the module records to the property test that records it.
        Every name whose test was selected in this session and ran (recorded a draw: a test
        that skipped or failed first is reported by itself) must have been recorded at least
        `least` times, with a non-trivial share of at least `share`; with none of them
        selected and run, the check skips.
        """
        selected = {getattr(item, "function", None) for item in request.session.items}
        expected = [name for name, test in tests.items()
                    if test in selected and self.counts.get(name, (0, 0))[0] > 0]
        if not expected:
            pytest.skip("no property test of this module was selected and ran")
        few = {name: self.counts[name][0] for name in expected
               if self.counts[name][0] < least}
        assert not few, f"property tests recorded fewer than {least} draws: {few}"
        return self.assert_share(share, least)


# ---------------------------------------------------------------------------------------------
# Models with rare successors: what certificates and the certified learner must not miss

#: The model of the certificates' issue: the goal with 0.999, a trap with 0.001.
TRAP = MDP([[[0, 0.999, 0.001], [0, 1, 0], [0, 0, 1]]], {"x": [0, 1, 0], "y": [0, 0, 1]},
           initial=0)
TRAP_SPEC = "F[0,1] G[0,0] (x > 0.5)"
#: Formulas over :func:`rare_successor_mdps`: reach the goal and stay (the rare trap breaks
#: it), or avoid the trap.
RARE_FORMULAS = ("F[0,2] G[0,1] (x > 0.5)", "G[0,2] G[0,0] (y < 0.5)",
                 "F[0,1] G[0,0] (x > 0.5)")


@st.composite
def rare_successor_mdps(draw, actions=st.integers(1, 2)):
    """States 0 (start), 1 (goal, x = 1), 2 (trap, y = 1, absorbing), 3 (elsewhere).

    Every row of states 0, 1, 3 puts a rare mass ``p ∈ [10⁻⁴, 0.05]`` (log-uniform) on the
    trap, the rest on 0, 1 and 3 in drawn proportions (some zero); `actions` draws how many
    actions (named a, b, ...).
    """
    n_actions = draw(actions)
    matrices = []
    for _ in range(n_actions):
        rows = []
        for s in range(4):
            if s == 2:
                rows.append([0.0, 0.0, 1.0, 0.0])
                continue
            rare = 10.0 ** draw(st.floats(-4.0, math.log10(0.05)))
            weights = np.array([draw(st.integers(0, 4)) for _ in range(3)], float)
            if weights.sum() == 0:
                weights[1] = 1.0
            main = (1 - rare) * weights / weights.sum()
            rows.append([main[0], main[1], rare, main[2]])
        matrices.append(np.array(rows))
    return MDP(matrices, {"x": [0, 1, 0, 0], "y": [0, 0, 1, 0]},
               actions=[chr(ord("a") + a) for a in range(n_actions)], initial=0)



def robust_every_state(model, formula, initial=None, maximise=True, pessimistic=True,
                       policy=None):
    """Robust backward induction over every product state, dense: the reference the layered
    engine (stlverify.certify.robust) is held to.

    One ``(S, M)`` value layer per step on interval MDP × exact monitor, Φ decided on entering
    by :func:`stlverify.solve.backward.decide`, the adversary's optimum per row by the plain
    twin of the greedy sort (:func:`stlverify.certify.kernels.robust_q_values_plain`), the
    policy's first enabled best action (or `policy`'s, an ``"exact"`` one). Returns the start's
    value and the ``(S, M)`` values at t = 0 (unclipped).
    """
    from stlverify.certify.kernels import robust_q_values_plain, stack_bounds
    from stlverify.monitors import ExactMonitor
    from stlverify.product import Product, as_decomposition
    from stlverify.solve.backward import decide

    decomposition = as_decomposition(formula)
    product = Product(model.nominal, ExactMonitor(decomposition))
    bounds = (stack_bounds(model.lower, model.upper) if model.radius is None else
              stack_bounds(model.lower, model.upper, model.nominal.transitions, model.radius))
    class_of = np.ascontiguousarray(product.labelling.class_of, np.int64)
    next_monitor = np.ascontiguousarray(product.next_monitor, np.int64)
    rows = np.arange(model.n_states, dtype=np.int64)
    values = decide(decomposition, decomposition.T, product.sat, np.zeros(product.shape))
    disabled = ~model.nominal.enabled[:, None, :]
    for t in range(decomposition.T - 1, -1, -1):
        q = robust_q_values_plain(*bounds, model.n_actions, class_of, next_monitor, values,
                                  pessimistic, rows)
        if policy is None:
            q = np.where(disabled, -np.inf if maximise else np.inf, q)
            choice = np.argmax(q, axis=2) if maximise else np.argmin(q, axis=2)
        else:
            choice = np.asarray(policy.table(t), np.int64)
        best = np.take_along_axis(q, choice[..., None], axis=2)[..., 0]
        values = decide(decomposition, t, product.sat, best)
    S0, M0 = product.decode(product.initial_state(initial))
    return float(values[S0, M0]), values


# ---------------------------------------------------------------------------------------------
# Models in Storm's layout


def choice_model(rng, S, A, storm_order=False, max_support=4):
    """A random dense ``(A, S, S)`` model with some actions disabled (every state offers one),
    the enabled mask ``(S, A)``, and the same model as a ChoiceMDP: its choices numbered
    state by state, as Storm numbers them (`storm_order`), or in a random order, which
    nothing may rely on; each choice's support 1 to `max_support` states."""
    from stlverify.mdp.choices import ChoiceMDP

    P = np.zeros((A, S, S))
    enabled = rng.random((S, A)) < 0.6
    enabled[np.arange(S), rng.integers(0, A, S)] = True
    pairs = [(a, s) for s in range(S) for a in range(A) if enabled[s, a]]
    order = np.arange(len(pairs)) if storm_order else rng.permutation(len(pairs))
    choice_of = np.full((A, S), -1, np.int64)
    branches, targets, probabilities = [0], [], []
    for c, k in enumerate(order):
        a, s = pairs[k]
        choice_of[a, s] = c
        support = np.sort(rng.choice(S, rng.integers(1, min(S, max_support) + 1),
                                     replace=False))
        weights = rng.random(len(support)) + 0.1
        weights /= weights.sum()
        P[a, s, support] = weights
        targets += support.tolist()
        probabilities += weights.tolist()
        branches.append(len(targets))
    model = ChoiceMDP(choice_of, np.array(branches), np.array(targets),
                      np.array(probabilities), {"x": np.arange(S, dtype=float)},
                      tuple(f"a{i}" for i in range(A)), initial=0)
    return P, enabled, model
