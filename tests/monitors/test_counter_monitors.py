"""Tests of the counter monitors (flags, exact, joint) against window satisfaction written out.

The reference is docs/semantics.md, "Windows": "window t satisfies φ" means STL's semantics of
φ at time t − H.
It is computed here twice — by a plain recursive evaluator written in this file, and by
:func:`stlverify.stl.semantics.satisfies` — and the labels the monitors read are evaluated by
the same plain evaluator, never by the code under test. Sub-formulae, intervals and horizons
are read off the formula tree here too, not taken from :func:`decompose`.
"""

import itertools
import math
import operator

import numpy as np
import pytest
from conftest import Tally
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from stlverify.errors import FragmentError, SizeError
from stlverify.monitors import ExactMonitor, FlagMonitor, JointMonitor
from stlverify.stl.ast import Always, And, Eventually, Implies, Not, Or, Predicate
from stlverify.stl.parse import parse
from stlverify.stl.semantics import satisfies
from stlverify.strategies import fragment_formulas, signals

# ---------------------------------------------------------------------------------------------
# The reference, one time step at a time in plain Python floats.

COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}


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
    """The sub-formulae of φ, left to right, as (operator, c, d, state formula)."""
    if isinstance(inner, And | Or):
        return leaves(inner.left) + leaves(inner.right)
    if isinstance(inner, Eventually):
        return [("F", inner.a, inner.b, inner.operand)]
    if isinstance(inner, Always):
        return [("G", inner.a, inner.b, inner.operand)]
    raise AssertionError(f"not a phi-layer node: {inner!r}")


def horizon_of(formula):
    """H = max_i d_i, the horizon of φ (its sub-formulae read only their current state)."""
    return max(d for _, _, d, _ in leaves(formula.operand))


def labels_of(subs, signal, length):
    """labels[t, i]: whether the state at time t satisfies the state formula ϕ_i."""
    return np.array(
        [[holds(state, signal, t) for _, _, _, state in subs] for t in range(length)],
        dtype=bool,
    ).reshape(length, len(subs))


def exact_size(subs, H):
    return math.prod((d - c + 1) * 2 ** (H - d) for _, c, d, _ in subs)


def flag_size(subs):
    return math.prod(d + 1 for _, _, d, _ in subs)


def is_aligned(subs, H):
    return all(c == 0 and d == H for _, c, d, _ in subs)


@st.composite
def formula_and_signal(draw, aligned, max_bound=4, extra=12):
    formula = draw(fragment_formulas(("x", "y"), aligned=aligned, max_bound=max_bound))
    b, H = formula.b, horizon_of(formula)
    # long enough for Φ at time 0 (T + 1 samples), sometimes longer
    signal = draw(signals(("x", "y"), min_length=b + H + 1, max_length=b + H + 1 + extra))
    if not windows_mixed(formula, signal):  # redraw half the signals where φ never changes
        assume(draw(st.booleans()))
    return formula, signal


# Steering: a draw is trivial when every window of the signal gets the same verdict; half of
# those are redrawn, and the share of the others is asserted at the end of this file.
TALLY = Tally()


def windows_mixed(formula, signal):
    """Some window of the signal satisfies φ and another does not."""
    n, H = len(signal["x"]), horizon_of(formula)
    verdicts = {satisfies(formula.operand, signal, t) for t in range(n - H)}
    return len(verdicts) == 2


def check_windows(monitor, formula, signal):
    """sat_t of `monitor` along the signal equals window t satisfaction, for every t >= H."""
    inner, subs, H = formula.operand, leaves(formula.operand), horizon_of(formula)
    n = len(signal["x"])
    states, sat = monitor.run(labels_of(subs, signal, n))
    assert states[0] == monitor.initial
    assert np.all((0 <= states) & (states < monitor.n_states))
    for t in range(H, n):
        expected = holds(inner, signal, t - H)
        assert bool(sat[t]) == expected, f"window {t} of {formula}"
        assert satisfies(inner, signal, t - H) == expected  # both references agree
    TALLY.record("windows", len(set(sat[H:].tolist())) == 2)
    return sat


# ---------------------------------------------------------------------------------------------
# Monitors against window satisfaction


@settings(max_examples=100, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal(aligned=True))
def test_flags_decide_every_window_of_aligned_formulas(case):
    formula, signal = case
    flags = FlagMonitor(formula)
    assert flags.is_exact
    check_windows(flags, formula, signal)
    check_windows(ExactMonitor(formula), formula, signal)


@settings(max_examples=120, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal(aligned=False))
def test_exact_monitor_decides_every_window_of_misaligned_formulas(case):
    formula, signal = case
    check_windows(ExactMonitor(formula), formula, signal)


@settings(max_examples=80, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal(aligned=None))
def test_windows_decide_the_outer_formula_as_stl_at_time_zero(case):
    # docs/semantics.md, "Windows": Φ = F[a,b] φ holds on s_0:T iff some window t in
    # [a+H, b+H] satisfies φ;
    # G[a,b] φ iff all do — which must be STL's semantics of Φ at time 0.
    formula, signal = case
    outer = "F" if isinstance(formula, Eventually) else "G"
    a, b, H = formula.a, formula.b, horizon_of(formula)
    sat = check_windows(ExactMonitor(formula), formula, signal)
    windows = [bool(sat[t]) for t in range(a + H, b + H + 1)]
    verdict = any(windows) if outer == "F" else all(windows)
    assert verdict == holds(formula, signal, 0) == satisfies(formula, signal)


@settings(max_examples=80, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal(aligned=False))
def test_flags_on_misaligned_formulas_are_the_papers_flags(case):
    # The paper's construction kept as it is: flag i tests φ_i's operator on the last d_i + 1
    # states, s_{t-d_i .. t}, whatever c_i is — a shifted window when misaligned.
    formula, signal = case
    inner, subs, H = formula.operand, leaves(formula.operand), horizon_of(formula)
    flags = FlagMonitor(formula)
    assert not flags.is_exact
    n = len(signal["x"])
    labels = labels_of(subs, signal, n)
    _, sat = flags.run(labels)
    for t in range(H, n):
        bits = [
            labels[t - d : t + 1, i].any() if op == "F" else labels[t - d : t + 1, i].all()
            for i, (op, _, d, _) in enumerate(subs)
        ]
        assert bool(sat[t]) == combine_like(inner, iter(bits))


def combine_like(inner, bits):
    """φ's ∧/∨ tree over the given sub-formula values, consumed left to right."""
    if isinstance(inner, And):
        left = combine_like(inner.left, bits)
        return combine_like(inner.right, bits) and left
    if isinstance(inner, Or):
        left = combine_like(inner.left, bits)
        return combine_like(inner.right, bits) or left
    return bool(next(bits))


@settings(max_examples=80, deadline=None)
@given(
    fragment_formulas(("x",), aligned=None, max_bound=4, state_depth=0),
    st.lists(st.booleans(), min_size=1, max_size=25),
)
def test_flag_counters_are_definition_1(formula, truth):
    # Def. 1 with the typo fixed, in closed form rather than as the recursion: an F flag is
    # h − (steps since ϕ last held, minus one) while positive; a G flag counts the run of
    # consecutive states satisfying ϕ that ends just before now, saturating at h. At t = 0
    # every flag is 0.
    subs = leaves(formula.operand)
    labels = np.array([[value] * len(subs) for value in truth], dtype=bool)
    flags = FlagMonitor(formula)
    states, _ = flags.run(labels)
    counters = flags.counters()[states]
    for t in range(len(truth)):
        for i, (op, _, h, _) in enumerate(subs):
            before = truth[:t]
            if op == "F":
                last = max((j for j, value in enumerate(before) if value), default=None)
                expected = 0 if last is None else max(h - (t - 1 - last), 0)
            else:
                run = len(before) - max((j + 1 for j, v in enumerate(before) if not v), default=0)
                expected = min(run, h)
            assert counters[t, i] == expected, (formula, truth, t, i)


def test_flags_differ_from_windows_on_a_hand_built_misaligned_trajectory():
    # φ = F[0,1] (x > 0) & G[0,3] (y > 0), H = 3: window t reads φ at t − 3, so it asks for
    # x > 0 at t−3 or t−2 (and y > 0 on t−3..t). The paper's F flag (h = 1) instead asks for
    # x > 0 at t−1 or t. With y > 0 throughout and x > 0 only at time 3:
    #   window t    :  3      4      5     6
    #   true window :  no     no     yes   yes     (x at {0,1}, {1,2}, {2,3}, {3,4})
    #   paper flags :  yes    yes    no    no      (x at {2,3}, {3,4}, {4,5}, {5,6})
    formula = parse("F[0,3] (F[0,1] x > 0 & G[0,3] y > 0)")
    signal = {"x": np.array([0.0, 0, 0, 1, 0, 0, 0]), "y": np.ones(7)}
    labels = np.array([[x > 0, y > 0] for x, y in zip(signal["x"], signal["y"])])
    flags, exact = FlagMonitor(formula), ExactMonitor(formula)
    assert not flags.is_exact and exact.is_exact
    _, flag_sat = flags.run(labels)
    _, exact_sat = exact.run(labels)
    assert flag_sat[3:].tolist() == [True, True, False, False]
    assert exact_sat[3:].tolist() == [False, False, True, True]
    inner = formula.operand
    assert [satisfies(inner, signal, t - 3) for t in range(3, 7)] == [False, False, True, True]
    # and Φ itself: the flags would say F[0,3] holds from window 3 on; it does, but only
    # because of windows 5 and 6 — on the prefix s_0..s_4 (Φ' = F[0,1] φ) they disagree.
    prefix = {name: values[:5] for name, values in signal.items()}
    shorter = parse("F[0,1] (F[0,1] x > 0 & G[0,3] y > 0)")
    assert not satisfies(shorter, prefix)
    assert any(flag_sat[3:5]) and not any(exact_sat[3:5])


@pytest.mark.parametrize(
    "text, aligned",
    [
        ("F[0,6] G[0,1] (x>4 & y>4)", True),
        ("G[0,12] (F[0,2] x>1 & F[0,2] y>1)", True),
        ("F[2,5] (G[0,3] x>0 | F[0,3] y>0 & G[0,3] x<1)", True),
        ("G[0,3] F[0,0] x>0", True),
        ("F[0,3] (F[0,1] x > 0 & G[0,3] y > 0)", False),  # d < H
        ("F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)", False),  # c > 0 and d < H
        ("G[0,2] F[1,3] x > 0", False),  # one sub-formula, c > 0
    ],
)
def test_is_exact_says_whether_the_formula_is_aligned(text, aligned):
    assert FlagMonitor(parse(text)).is_exact is aligned
    assert ExactMonitor(parse(text)).is_exact is True


# ---------------------------------------------------------------------------------------------
# Sizes, and the exact monitor being the paper's flags when aligned


@pytest.mark.parametrize(
    "text, flag_states, exact_states",
    [
        # F[1,3]: counter 0..2, no delay -> 3; G[0,2]: counter 0..2, delay 1 -> 6
        ("F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)", 4 * 3, 3 * 6),
        # H = 4. F[2,4]: 3 values, no delay; G[0,1]: 2 values, 3 delay bits -> 16
        ("G[0,1] (F[2,4] x>0 | G[0,1] y>0)", 5 * 2, 3 * 16),
        # the paper's case study 2 at h = 5: 6 x 6 flags, aligned
        ("G[0,12] (F[0,5] x>1 & F[0,5] y>1)", 36, 36),
        ("F[0,6] G[0,1] (x>4 & y>4)", 2, 2),
    ],
)
def test_sizes_by_hand(text, flag_states, exact_states):
    assert FlagMonitor(parse(text)).n_states == flag_states
    assert ExactMonitor(parse(text)).n_states == exact_states


@settings(max_examples=100, deadline=None)
@given(fragment_formulas(("x", "y"), max_bound=4))
def test_sizes_are_the_products_of_the_tracks(formula):
    subs, H = leaves(formula.operand), horizon_of(formula)
    flags, exact = FlagMonitor(formula), ExactMonitor(formula)
    assert exact.n_states == exact_size(subs, H)
    assert flags.n_states == flag_size(subs)
    assert flags.flag_sizes == tuple(d + 1 for _, _, d, _ in subs)
    if is_aligned(subs, H):
        assert exact.n_states == flags.n_states


@settings(max_examples=100, deadline=None)
@given(fragment_formulas(("x", "y"), aligned=True, max_bound=4))
def test_exact_monitor_is_the_flags_when_aligned(formula):
    subs = leaves(formula.operand)
    flags, exact = FlagMonitor(formula), ExactMonitor(formula)
    every_label = np.array(list(itertools.product([False, True], repeat=len(subs))), dtype=bool)
    assert exact.n_states == flags.n_states
    assert np.array_equal(exact.update(every_label), flags.update(every_label))
    assert np.array_equal(exact.sat(every_label), flags.sat(every_label))


@settings(max_examples=100, deadline=None)
@given(fragment_formulas(("x", "y"), max_bound=3))
def test_tables_have_the_documented_shapes(formula):
    subs = leaves(formula.operand)
    every_label = np.array(list(itertools.product([False, True], repeat=len(subs))), dtype=bool)
    for monitor in (FlagMonitor(formula), ExactMonitor(formula)):
        update, sat = monitor.update(every_label), monitor.sat(every_label)
        assert update.shape == sat.shape == (len(every_label), monitor.n_states)
        assert sat.dtype == bool
        assert update.min() >= 0 and update.max() < monitor.n_states
        assert monitor.initial == 0


# ---------------------------------------------------------------------------------------------
# The joint monitor: reader and judge side by side, the judge's verdict


@settings(max_examples=60, deadline=None)
@given(fragment_formulas(("x", "y"), max_bound=3))
def test_joint_monitor_runs_both_and_reports_the_judge(formula):
    subs, H = leaves(formula.operand), horizon_of(formula)
    flags, exact = FlagMonitor(formula), ExactMonitor(formula)
    joint = JointMonitor(flags, exact)
    assert joint.n_states == flag_size(subs) * exact_size(subs, H)
    every_label = np.array(list(itertools.product([False, True], repeat=len(subs))), dtype=bool)
    update, sat = joint.update(every_label), joint.sat(every_label)
    reader_update, judge_update = flags.update(every_label), exact.update(every_label)
    judge_sat = exact.sat(every_label)
    M_j = exact.n_states
    for label in range(len(every_label)):
        for m_r in range(flags.n_states):
            for m_j in range(M_j):
                m = m_r * M_j + m_j
                assert joint.reader_state(update[label, m]) == reader_update[label, m_r]
                assert update[label, m] % M_j == judge_update[label, m_j]
                assert sat[label, m] == judge_sat[label, m_j]
    assert joint.reader_state(joint.initial) == flags.initial
    assert joint.initial % M_j == exact.initial


def test_joint_monitor_refuses_monitors_of_different_formulas():
    with pytest.raises(ValueError, match="same sub-formulae"):
        JointMonitor(
            FlagMonitor(parse("F[0,2] F[0,1] x>0")),
            ExactMonitor(parse("F[0,2] (F[0,1] x>0 & G[0,1] y>0)")),
        )


# ---------------------------------------------------------------------------------------------
# Errors


def test_labels_of_the_wrong_shape_are_refused():
    flags = FlagMonitor(parse("F[0,3] (F[0,1] x > 0 & G[0,1] y > 0)"))
    with pytest.raises(ValueError, match=r"shape \(L, 2\)"):
        flags.update(np.array([[True], [False]]))
    with pytest.raises(ValueError, match=r"shape \(L, 2\)"):
        flags.run(np.array([True, False]))


def test_formulas_outside_the_fragment_are_refused():
    for monitor in (FlagMonitor, ExactMonitor):
        with pytest.raises(FragmentError):
            monitor(parse("F[0,3] x > 0"))
        with pytest.raises(FragmentError):
            monitor(parse("F[0,3] (x > 0 U[0,2] y > 0)"))


@pytest.mark.parametrize("monitor", [FlagMonitor, ExactMonitor])
def test_a_monitor_over_the_budget_is_refused(monitor):
    # 3 sub-formulae of horizon 9: 10^3 flag values, more exact states; a table over M states
    # cannot take fewer than M bytes.
    formula = parse("F[0,1] (F[0,9] x > 0 & G[0,9] y > 0 & F[0,9] x < 1)")
    with pytest.raises(SizeError, match="memory budget"):
        monitor(formula, memory_budget=999)
    assert monitor(formula).n_states == 1000


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")
