"""Tests of stlverify.stl.semantics against a plain recursive definition and hand-worked cases."""

import math

import numpy as np
import pytest
from conftest import Tally, extra
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.ndimage import maximum_filter1d

from stlverify.errors import FormulaError, SignalError
from stlverify.stl.ast import (
    COMPARISONS,
    Always,
    And,
    Constant,
    Eventually,
    Implies,
    Not,
    Or,
    Predicate,
    Proposition,
    Until,
)
from stlverify.stl.semantics import (
    check_signal,
    evaluate_state_formula,
    robustness,
    robustness_trace,
    satisfaction_trace,
    satisfies,
)
from stlverify.strategies import formulas, signals, signals_for, state_formulas

# ---------------------------------------------------------------------------------------------
# The reference: the definitions written out once more, one time step at a time, in plain
# Python floats. Nothing from the module under test is used here.


def expression(predicate, signal, t):
    value = 0.0
    for name, coefficient in predicate.terms:
        value = value + coefficient * float(signal[name][t])
    return value


def boolean_sample(proposition, signal, t):
    value = float(signal[proposition.name][t])
    assert value in (0.0, 1.0), "a Boolean atom's signal is 0/1 in these tests"
    return value


def reference_robustness(formula, signal, t):
    def rho(f, t):
        match f:
            case Constant():
                return math.inf if f.value else -math.inf
            case Proposition():
                b = boolean_sample(f, signal, t)
                return b - 0.5 if f.positive else 0.5 - b
            case Predicate(_, op, bound):
                e = expression(f, signal, t)
                if op in ("==", "!="):
                    return -abs(e - bound) if op == "==" else abs(e - bound)
                return e - bound if op in (">", ">=") else bound - e
            case Not(g):
                return -rho(g, t)
            case And(left, right):
                return min(rho(left, t), rho(right, t))
            case Or(left, right):
                return max(rho(left, t), rho(right, t))
            case Implies(left, right):
                return max(-rho(left, t), rho(right, t))
            case Eventually(a, b, g):
                return max(rho(g, s) for s in range(t + a, t + b + 1))
            case Always(a, b, g):
                return min(rho(g, s) for s in range(t + a, t + b + 1))
            case Until(a, b, left, right):
                return max(
                    min([rho(right, s)] + [rho(left, u) for u in range(t, s)])
                    for s in range(t + a, t + b + 1)
                )
        raise AssertionError(f)

    return rho(formula, t)


def reference_satisfaction(formula, signal, t):
    def sat(f, t):
        match f:
            case Constant():
                return f.value
            case Proposition():
                return boolean_sample(f, signal, t) == (1.0 if f.positive else 0.0)
            case Predicate(_, op, bound):
                e = expression(f, signal, t)
                return {"<": e < bound, "<=": e <= bound, ">": e > bound, ">=": e >= bound,
                        "==": e == bound, "!=": e != bound}[op]
            case Not(g):
                return not sat(g, t)
            case And(left, right):
                return sat(left, t) and sat(right, t)
            case Or(left, right):
                return sat(left, t) or sat(right, t)
            case Implies(left, right):
                return (not sat(left, t)) or sat(right, t)
            case Eventually(a, b, g):
                return any(sat(g, s) for s in range(t + a, t + b + 1))
            case Always(a, b, g):
                return all(sat(g, s) for s in range(t + a, t + b + 1))
            case Until(a, b, left, right):
                return any(
                    sat(right, s) and all(sat(left, u) for u in range(t, s))
                    for s in range(t + a, t + b + 1)
                )
        raise AssertionError(f)

    return sat(formula, t)


def length(signal):
    return len(next(iter(signal.values())))


@st.composite
def formula_and_signal(draw, max_depth=3, max_bound=3, extra=4):
    # every atom: order comparisons, == and !=, the Boolean atom b (a 0/1 signal), true, false
    formula = draw(formulas(("x", "y"), max_depth=max_depth, max_bound=max_bound,
                            comparisons=COMPARISONS, booleans=("b",), constants=True))
    signal = draw(signals_for(formula, extra=draw(st.integers(1, extra))))
    if not verdicts_mixed(formula, signal):  # redraw half the cases with one verdict throughout
        assume(draw(st.booleans()))
    return formula, signal


# Steering: a draw is trivial when the formula has the same verdict at every time of the
# signal; half of those are redrawn, and the share of the others is asserted at the end.
TALLY = Tally()


def verdicts_mixed(formula, signal):
    """The formula holds at some time of the signal and fails at another (by the reference)."""
    n_times = length(signal) - formula.horizon
    return len({reference_satisfaction(formula, signal, t) for t in range(n_times)}) == 2


def p(coefficients, op, bound):
    return Predicate.of(coefficients, op, bound)


# ---------------------------------------------------------------------------------------------
# Vectorised traces equal the recursive definition at every valid t.
# Exact equality is possible and asserted: predicates are computed by the same float64
# operations in the same order, everything else is min / max / negation.


@settings(max_examples=100, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal())
def test_robustness_trace_equals_recursive_definition(case):
    formula, signal = case
    trace = robustness_trace(formula, signal)
    n_times = length(signal) - formula.horizon
    assert trace.dtype == np.float64
    assert trace.shape == (n_times,)
    expected = [reference_robustness(formula, signal, t) for t in range(n_times)]
    assert trace.tolist() == expected
    TALLY.record("robustness", verdicts_mixed(formula, signal))


@settings(max_examples=100, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal())
def test_satisfaction_trace_equals_recursive_definition(case):
    formula, signal = case
    trace = satisfaction_trace(formula, signal)
    n_times = length(signal) - formula.horizon
    assert trace.dtype == np.bool_
    assert trace.shape == (n_times,)
    assert trace.tolist() == [reference_satisfaction(formula, signal, t) for t in range(n_times)]
    TALLY.record("satisfaction", len(set(trace.tolist())) == 2)


@st.composite
def long_window_case(draw):
    # One temporal operator with wide intervals: even and odd window widths, windows as long
    # as the trace, offsets a > 0 (exercises the sliding-window index arithmetic).
    a = draw(st.integers(0, 12))
    b = draw(st.integers(a, 15))
    body = draw(state_formulas(("x", "y"), max_depth=1))
    make = draw(st.sampled_from([Eventually, Always]))
    formula = make(a, b, body)
    return formula, draw(signals_for(formula, extra=draw(st.integers(0, 20))))


@settings(max_examples=100, deadline=None)
@given(long_window_case())
def test_wide_windows_equal_recursive_definition(case):
    formula, signal = case
    n_times = length(signal) - formula.horizon
    assert robustness_trace(formula, signal).tolist() == [
        reference_robustness(formula, signal, t) for t in range(n_times)
    ]
    assert satisfaction_trace(formula, signal).tolist() == [
        reference_satisfaction(formula, signal, t) for t in range(n_times)
    ]


@settings(max_examples=80, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal(max_depth=2, max_bound=2, extra=3))
def test_pointwise_functions_agree_with_traces(case):
    formula, signal = case
    rho = robustness_trace(formula, signal)
    sat = satisfaction_trace(formula, signal)
    for t in range(len(rho)):
        value = robustness(formula, signal, t)
        verdict = satisfies(formula, signal, t)
        assert type(value) is float and type(verdict) is bool
        assert value == rho[t] and verdict == sat[t]


@settings(max_examples=100, suppress_health_check=[HealthCheck.filter_too_much])
@given(formula_and_signal())
def test_sign_of_robustness_agrees_with_verdict(case):
    formula, signal = case
    rho = robustness_trace(formula, signal)
    sat = satisfaction_trace(formula, signal)
    assert np.all(sat[rho > 0])
    assert not np.any(sat[rho < 0])
    TALLY.record("sign", len(set(sat.tolist())) == 2)


def test_sliding_window_filter_convention():
    # The convention semantics.py relies on: a size-w scipy filter at origin 0 puts
    # x[j - w//2 : j - w//2 + w] at output j.
    x = np.array([3.0, -1.0, 4.0, 1.0, -5.0, 9.0, 2.0, 6.0])
    for width in range(1, len(x) + 1):
        filtered = maximum_filter1d(x, size=width)
        for j in range(width // 2, len(x) - (width - 1 - width // 2)):
            assert filtered[j] == max(x[j - width // 2 : j - width // 2 + width])


# ---------------------------------------------------------------------------------------------
# Hand-worked examples


def test_predicates_strict_and_non_strict_at_equality():
    signal = {"x": [0.0, 1.0, 2.0]}
    # x - 1 = [-1, 0, 1]; at x = 1 the robustness is 0 and only <= / >= hold.
    assert robustness_trace(p({"x": 1}, ">", 1), signal).tolist() == [-1.0, 0.0, 1.0]
    assert robustness_trace(p({"x": 1}, ">=", 1), signal).tolist() == [-1.0, 0.0, 1.0]
    assert robustness_trace(p({"x": 1}, "<", 1), signal).tolist() == [1.0, 0.0, -1.0]
    assert robustness_trace(p({"x": 1}, "<=", 1), signal).tolist() == [1.0, 0.0, -1.0]
    assert satisfaction_trace(p({"x": 1}, ">", 1), signal).tolist() == [False, False, True]
    assert satisfaction_trace(p({"x": 1}, ">=", 1), signal).tolist() == [False, True, True]
    assert satisfaction_trace(p({"x": 1}, "<", 1), signal).tolist() == [True, False, False]
    assert satisfaction_trace(p({"x": 1}, "<=", 1), signal).tolist() == [True, True, False]


def test_affine_predicate():
    # 2x - y > 1 at x = 1, y = 0.5: e = 2 - 0.5 = 1.5, robustness 0.5.
    spec = p({"x": 2, "y": -1}, ">", 1)
    assert robustness(spec, {"x": [1.0], "y": [0.5]}) == 0.5
    # x + y < 1 at 0.5 + 0.5: exactly equal, so false with robustness 0; <= holds.
    signal = {"x": [0.5], "y": [0.5]}
    assert robustness(p({"x": 1, "y": 1}, "<", 1), signal) == 0.0
    assert not satisfies(p({"x": 1, "y": 1}, "<", 1), signal)
    assert satisfies(p({"x": 1, "y": 1}, "<=", 1), signal)


def test_predicate_is_float64_accumulation_in_term_order():
    # Documented contract: e = (0 + 1*x) + 1*y in float64, then e - c. In binary floating
    # point 0.1 + 0.2 is 0.30000000000000004, just above 0.3.
    spec = p({"x": 1, "y": 1}, ">", 0.3)
    signal = {"x": [0.1], "y": [0.2]}
    assert robustness(spec, signal) == (0.1 + 0.2) - 0.3 > 0
    assert satisfies(spec, signal)


def test_connectives():
    x_pos, y_pos = p({"x": 1}, ">", 0), p({"y": 1}, ">", 0)
    signal = {"x": [-1.0, 1.0, 3.0], "y": [-2.0, -2.0, 0.5]}
    assert robustness_trace(Not(x_pos), signal).tolist() == [1.0, -1.0, -3.0]
    assert robustness_trace(x_pos & y_pos, signal).tolist() == [-2.0, -2.0, 0.5]
    assert robustness_trace(x_pos | y_pos, signal).tolist() == [-1.0, 1.0, 3.0]
    # x > 0 -> y > 0 = max(-(x), y): t0 max(1, -2) = 1; t1 max(-1, -2) = -1; t2 max(-3, .5)
    assert robustness_trace(x_pos.implies(y_pos), signal).tolist() == [1.0, -1.0, 0.5]
    assert satisfaction_trace(x_pos.implies(y_pos), signal).tolist() == [True, False, True]


def test_eventually_and_always_windows():
    x_pos = p({"x": 1}, ">", 0)
    signal = {"x": [5.0, -1.0, 2.0, -3.0, -4.0]}
    # horizon 2, times 0..2; window [t+1, t+2]:
    # t0: {-1, 2}, t1: {2, -3}, t2: {-3, -4}
    assert robustness_trace(Eventually(1, 2, x_pos), signal).tolist() == [2.0, 2.0, -3.0]
    assert robustness_trace(Always(1, 2, x_pos), signal).tolist() == [-1.0, -3.0, -4.0]
    assert satisfaction_trace(Eventually(1, 2, x_pos), signal).tolist() == [True, True, False]
    assert satisfaction_trace(Always(1, 2, x_pos), signal).tolist() == [False, False, False]
    # The 5 at t=0 is outside every window [t+1, t+2].
    assert robustness(Always(0, 0, x_pos), signal) == 5.0


def test_nested_temporal_operators():
    spec = Always(0, 1, Eventually(1, 2, p({"x": 1}, ">", 0)))
    signal = {"x": [0.0, 1.0, -2.0, 3.0, -4.0, -5.0]}
    # F[1,2] at t = 0..3: max(1,-2) = 1, max(-2,3) = 3, max(3,-4) = 3, max(-4,-5) = -4;
    # G[0,1] of those at t = 0..2: min(1,3) = 1, min(3,3) = 3, min(3,-4) = -4.
    assert spec.horizon == 3
    assert robustness_trace(spec, signal).tolist() == [1.0, 3.0, -4.0]


def test_children_with_different_horizons():
    # x > 0 (horizon 0) & F[1,2] y > 0 (horizon 2): the conjunction is defined at t = 0, 1.
    spec = p({"x": 1}, ">", 0) & Eventually(1, 2, p({"y": 1}, ">", 0))
    signal = {"x": [1.0, -1.0, 2.0, 3.0], "y": [0.0, 0.0, 5.0, -1.0]}
    # t0: min(1, max(0, 5)) = 1; t1: min(-1, max(5, -1)) = -1
    assert robustness_trace(spec, signal).tolist() == [1.0, -1.0]
    assert satisfaction_trace(spec, signal).tolist() == [True, False]


def test_until_left_is_required_strictly_before_the_witness():
    left, right = p({"x": 1}, ">", 0), p({"y": 1}, ">", 0)
    spec = Until(1, 2, left, right)
    signal = {"x": [3.0, -1.0, 2.0], "y": [10.0, 1.0, 4.0]}
    # t' = 1: min(y(1) = 1, x(0) = 3) = 1   (x(1) = -1 at the witness itself does not count)
    # t' = 2: min(y(2) = 4, min(x(0), x(1)) = -1) = -1
    # max(1, -1) = 1
    assert robustness(spec, signal) == 1.0
    assert satisfies(spec, signal)


def test_until_with_witness_at_t_needs_no_left():
    left, right = p({"x": 1}, ">", 0), p({"y": 1}, ">", 0)
    # [0,1]; t' = 0: min(y(0) = 2, empty min = +inf) = 2, although x(0) = -5.
    signal = {"x": [-5.0, -5.0], "y": [2.0, -1.0]}
    assert robustness(Until(0, 1, left, right), signal) == 2.0
    assert satisfies(Until(0, 1, left, right), signal)
    # t' = 0: min(-1, inf) = -1; t' = 1: min(3, x(0) = -2) = -2; max = -1: violated.
    signal = {"x": [-2.0, 5.0], "y": [-1.0, 3.0]}
    assert robustness(Until(0, 1, left, right), signal) == -1.0
    assert not satisfies(Until(0, 1, left, right), signal)


def test_until_left_counts_from_t_not_from_t_plus_a():
    left, right = p({"x": 1}, ">", 0), p({"y": 1}, ">", 0)
    spec = Until(2, 2, left, right)
    # Only t' = 2: y(2) = 1 > 0, but left must hold on [0, 2) and x(0) = -1: min(1, -1) = -1.
    signal = {"x": [-1.0, 1.0, 1.0], "y": [0.0, 0.0, 1.0]}
    assert robustness(spec, signal) == -1.0
    assert not satisfies(spec, signal)
    # From t = 1 the left operand only needs x(1), x(2): min(y(3) = 2, 1, 1) = 1.
    signal = {"x": [-1.0, 1.0, 1.0, 1.0], "y": [0.0, 0.0, 1.0, 2.0]}
    assert robustness_trace(spec, signal).tolist() == [-1.0, 1.0]


def test_until_boolean_with_strict_boundary():
    # Robustness 0 everywhere relevant, the verdict decided by strictness alone.
    signal = {"x": [1.0, 1.0, 1.0], "y": [1.0, 0.0, 2.0]}
    strict = Until(1, 2, p({"x": 1}, ">", 1), p({"y": 1}, ">", 1))
    loose = Until(1, 2, p({"x": 1}, ">=", 1), p({"y": 1}, ">", 1))
    # t' = 1: y(1) = 0 fails; t' = 2: y(2) = 2 > 1, left on {0, 1}: x = 1, 1.
    assert robustness(strict, signal) == 0.0
    assert not satisfies(strict, signal)  # x > 1 is false at x = 1
    assert satisfies(loose, signal)  # x >= 1 holds


def paper_example():
    # Paper eq. (2): within every 4-step window of [0, 10], visit (5, 6) and visit (1, 2).
    s = {"s": 1}
    a = p(s, ">", 5) & p(s, "<", 6)
    b = p(s, ">", 1) & p(s, "<", 2)
    return Always(0, 7, Eventually(0, 3, a) & Eventually(0, 3, b))


def test_paper_example_satisfied():
    spec = paper_example()
    assert spec.horizon == 10  # 7 + 3: needs 11 samples
    # Alternating 5.5, 1.5: every window [t, t+3] holds both values. A's robustness at 5.5 is
    # min(5.5 - 5, 6 - 5.5) = 0.5, B's at 1.5 is min(0.5, 0.5) = 0.5; so F A = F B = 0.5 in
    # every window and the whole formula has robustness 0.5: satisfied.
    signal = {"s": [5.5, 1.5] * 5 + [5.5]}
    assert robustness(spec, signal) == 0.5
    assert satisfies(spec, signal)


def test_paper_example_violated_by_a_long_stay():
    spec = paper_example()
    # s stays at 5.5 on samples 2..5, so window t = 2 ([2, 5]) never visits (1, 2): F B at
    # t = 2 is max of B's robustness at 5.5 = min(5.5 - 1, 2 - 5.5) = -3.5. Every other
    # window F value is >= -3.5 and every satisfied one is 0.5, so G gives -3.5.
    signal = {"s": [5.5, 1.5, 5.5, 5.5, 5.5, 5.5, 1.5, 5.5, 1.5, 5.5, 1.5]}
    assert robustness(spec, signal) == -3.5
    assert not satisfies(spec, signal)
    # Extended to 14 samples (times 0..3): 1.5 sits at 1, 6, 8, 10, 12 and every 4-window has
    # a 5.5, so [2, 5] is the only window without both; G[0,7] at t covers window 2 iff t <= 2.
    longer = {"s": signal["s"] + [5.5, 1.5, 5.5]}
    assert satisfaction_trace(spec, longer).tolist() == [False, False, False, True]


def test_paper_example_strict_boundary():
    spec = paper_example()
    # s alternates 6 and 1.5: s < 6 fails at s = 6, so (5, 6) is never visited, but A's
    # robustness there is min(6 - 5, 6 - 6) = 0. Robustness 0 and verdict false.
    signal = {"s": [6.0, 1.5] * 5 + [6.0]}
    assert robustness(spec, signal) == 0.0
    assert not satisfies(spec, signal)
    # With s <= 6 instead, the same signal satisfies it.
    s = {"s": 1}
    closed = Always(
        0,
        7,
        Eventually(0, 3, p(s, ">", 5) & p(s, "<=", 6))
        & Eventually(0, 3, p(s, ">", 1) & p(s, "<", 2)),
    )
    assert satisfies(closed, signal)


def test_signal_forms_accepted():
    spec = p({"x": 1}, ">", 1)
    assert robustness(spec, {"x": (2, 3)}) == 1.0  # tuple of ints
    assert robustness(spec, {"x": np.array([2], dtype=np.int32)}) == 1.0
    assert robustness(spec, {"x": np.array([2.5], dtype=np.float32)}) == 1.5
    assert robustness(spec, {"x": [2.0, 3.0]}, t=np.int64(1)) == 2.0
    # Variables the formula does not read may be there, if well formed.
    assert robustness(spec, {"x": [2.0], "unused": [0.0]}) == 1.0


def test_robustness_uses_only_the_needed_prefix_at_t():
    # Robustness at t does not depend on samples before t.
    spec = Eventually(0, 1, p({"x": 1}, ">", 0))
    assert robustness(spec, {"x": [100.0, -1.0, -2.0]}, t=1) == -1.0


# ---------------------------------------------------------------------------------------------
# Errors


X_POS = p({"x": 1}, ">", 1)


@pytest.mark.parametrize(
    ("signal", "message"),
    [
        ({"y": [1.0]}, r"signal has no variable 'x', which the formula reads; available: 'y'"),
        ({}, r"no variable 'x'.*available: none"),
        ({"x": [1.0, 2.0, 3.0], "y": [1.0, 2.0]}, r"unequal lengths: 'x' has 3, 'y' has 2"),
        ({"x": [[1.0, 2.0], [3.0, 4.0]]}, r"'x': expected a 1-D array, got shape \(2, 2\)"),
        ({"x": 3.0}, r"'x': expected a 1-D array, got shape \(\)"),
        ({"x": [[1.0], [2.0, 3.0]]}, r"'x': expected a 1-D array"),
        ({"x": []}, r"'x': expected at least one sample, got an empty array"),
        ({"x": ["a", "b"]}, r"'x': expected real numbers, got dtype <U1"),
        ({"x": [True, False]}, r"'x': expected real numbers, got dtype bool"),
        ({"x": [1 + 2j]}, r"'x': expected real numbers, got dtype complex128"),
        ({"x": [1.0, None, 2.0]}, r"'x': sample 1 is None, expected a real number"),
        ({"x": [1.0, 2.0, math.nan]}, r"'x': sample 2 is nan, expected a finite number"),
        ({"x": [math.inf, 1.0]}, r"'x': sample 0 is inf, expected a finite number"),
        ({"x": [0.0, -math.inf]}, r"'x': sample 1 is -inf, expected a finite number"),
        ({"x": [1.0], "z": [math.nan]}, r"'z': sample 0 is nan"),  # even if not read
        ([1.0, 2.0], r"expected a signal: a mapping from variable names to 1-D arrays, got list"),
    ],
)
def test_signal_errors(signal, message):
    for function in (robustness, satisfies, robustness_trace, satisfaction_trace):
        with pytest.raises(SignalError, match=message):
            function(X_POS, signal)
    with pytest.raises(SignalError, match=message):
        evaluate_state_formula(X_POS, signal)


def test_no_variables_at_all():
    constant = Predicate((), "<", 1)  # 0 < 1
    with pytest.raises(SignalError, match=r"signal has no variables"):
        robustness(constant, {})
    assert robustness(constant, {"x": [7.0, 8.0]}) == 1.0


def test_trace_too_short_says_how_long_it_must_be():
    spec = Eventually(0, 5, X_POS)
    message = (
        r"trace has 3 samples; F\[0,5\] \(x > 1\) at t=0 needs at least "
        r"t\+hrz\+1 = 0\+5\+1 = 6"
    )
    for function in (robustness, satisfies, robustness_trace, satisfaction_trace):
        with pytest.raises(SignalError, match=message):
            function(spec, {"x": [1.0, 2.0, 3.0]})
    with pytest.raises(SignalError, match=r"trace has 7 samples; .* at t=2 needs at least .* = 8"):
        robustness(spec, {"x": [0.0] * 7}, t=2)
    assert robustness(spec, {"x": [0.0] * 7 + [4.0]}, t=2) == 3.0  # exactly long enough


@pytest.mark.parametrize("t", [-1, 1.5, 1.0, True, "0", None])
def test_bad_time(t):
    for function in (robustness, satisfies):
        with pytest.raises(SignalError, match=r"t: expected a non-negative integer time step"):
            function(X_POS, {"x": [1.0, 2.0]}, t)


def test_overflowing_predicate():
    spec = p({"x": 1e300}, ">", 0)
    with pytest.raises(SignalError, match=r"expression overflows float64 at sample 1"):
        robustness_trace(spec, {"x": [1.0, 1e10]})


def test_not_a_formula():
    with pytest.raises(FormulaError, match=r"expected a Formula, got 'x > 1'"):
        robustness("x > 1", {"x": [2.0]})
    with pytest.raises(FormulaError, match=r"expected a Formula"):
        evaluate_state_formula("x > 1", {"x": [2.0]})


def test_check_signal_returns_float_arrays():
    values, n = check_signal({"x": [1, 2], "y": np.array([0.5, 1.5])}, ["x"])
    assert n == 2
    assert set(values) == {"x", "y"}
    assert values["x"].dtype == np.float64 and values["x"].tolist() == [1.0, 2.0]


# ---------------------------------------------------------------------------------------------
# State formulas


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_evaluate_state_formula_equals_per_sample_definition(data):
    formula = data.draw(state_formulas(("x", "y"), max_depth=3))
    signal = data.draw(signals(("x", "y"), min_length=1, max_length=30))
    labels = evaluate_state_formula(formula, signal)
    assert labels.dtype == np.bool_
    assert labels.shape == (length(signal),)
    assert labels.tolist() == [
        reference_satisfaction(formula, signal, i) for i in range(length(signal))
    ]


def test_evaluate_state_formula_example():
    # The paper's region A of case study 2 on four grid centroids.
    a = p({"x": 1}, ">", 1) & p({"x": 1}, "<", 2) & p({"y": 1}, ">", 3) & p({"y": 1}, "<", 4)
    valuations = {"x": [1.5, 1.5, 2.5, 1.0], "y": [3.5, 2.5, 3.5, 3.5]}
    assert evaluate_state_formula(a, valuations).tolist() == [True, False, False, False]
    assert evaluate_state_formula(~a, valuations).tolist() == [False, True, True, True]


@pytest.mark.parametrize(
    ("formula", "node"),
    [
        (Eventually(0, 1, X_POS), r"F\[0,1\] \(x > 1\)"),
        (X_POS & Always(0, 0, X_POS), r"G\[0,0\] \(x > 1\)"),
        (Not(Until(0, 2, X_POS, X_POS)), r"\(x > 1\) U\[0,2\] \(x > 1\)"),
    ],
)
def test_evaluate_state_formula_rejects_temporal_operators(formula, node):
    with pytest.raises(FormulaError, match=r"expected a state formula.*temporal operator " + node):
        evaluate_state_formula(formula, {"x": [1.0, 2.0, 3.0]})


# ---------------------------------------------------------------------------------------------
# The atoms of the model's language: Boolean atoms, equality, constants


def test_boolean_atom_reads_the_zero_one_signal_exactly():
    b = Proposition("b")
    signal = {"b": [0.0, 1.0, 1.0, 0.0]}
    assert satisfaction_trace(b, signal).tolist() == [False, True, True, False]
    assert satisfaction_trace(~b, signal).tolist() == [True, False, False, True]
    # robustness b - 1/2: never 0, so the sign is the verdict, and !b has -rho(b)
    assert robustness_trace(b, signal).tolist() == [-0.5, 0.5, 0.5, -0.5]
    assert robustness_trace(~b, signal).tolist() == [0.5, -0.5, -0.5, 0.5]
    assert robustness_trace(Proposition("b", positive=False), signal).tolist() == [
        0.5, -0.5, -0.5, 0.5]


@pytest.mark.parametrize("value", [2.0, 0.5, -1.0])
def test_boolean_atom_on_a_signal_that_is_not_zero_one_is_refused(value):
    signal = {"n": [0.0, 1.0, value]}
    for evaluate in (satisfaction_trace, robustness_trace, evaluate_state_formula):
        with pytest.raises(SignalError, match=r"'n' is read as a Boolean atom.* 2 it is "
                           r".*compare it explicitly instead, e\.g\. n > 0\.5 or n = "):
            evaluate(Proposition("n"), signal)
    # the explicit comparison is the accepted spelling, and works
    assert satisfaction_trace(p({"n": 1}, ">", 0.5), signal).tolist() == [False, True, value > 0.5]


def test_equality_is_exact_and_its_robustness_is_rtamts():
    signal = {"x": [2.0, 3.0, 3.5, 3.0 + 2**-50]}
    equal, unequal = p({"x": 1}, "==", 3), p({"x": 1}, "!=", 3)
    assert satisfaction_trace(equal, signal).tolist() == [False, True, False, False]
    assert satisfaction_trace(unequal, signal).tolist() == [True, False, True, True]
    assert robustness_trace(equal, signal).tolist() == [-1.0, 0.0, -0.5, -(2**-50)]
    assert robustness_trace(unequal, signal).tolist() == [1.0, 0.0, 0.5, 2**-50]
    assert math.copysign(1, robustness(equal, signal, 1)) == 1  # 0.0, not -0.0


def test_constants_are_the_neutral_elements():
    signal = {"x": [0.0, 2.0, 5.0]}
    x = p({"x": 1}, ">", 1)
    assert robustness_trace(Constant(True), signal).tolist() == [math.inf] * 3
    assert robustness_trace(Constant(False), signal).tolist() == [-math.inf] * 3
    assert robustness_trace(Constant(True) & x, signal).tolist() == [-1.0, 1.0, 4.0]
    assert robustness_trace(Constant(False) | x, signal).tolist() == [-1.0, 1.0, 4.0]
    assert robustness(Until(0, 2, Constant(True), x), signal) == robustness(
        Eventually(0, 2, x), signal) == 4.0
    assert satisfaction_trace(Constant(False), signal).tolist() == [False] * 3


# RTAMT (the test extra installs it) is the independent reference for robustness. Its language differs
# from ours in three places, which the translation below states: a Boolean atom b is our
# `b > 0.5` (RTAMT reads a bare `b` as the signal's value, docs/stl.md, "Boolean atoms"), and
# RTAMT has no `true`/`false` and spells inequality `!==`.


def rtamt_text(formula):
    match formula:
        case Proposition():
            text = f"({formula.name} > 0.5)"
            return text if formula.positive else f"(not {text})"
        case Constant():
            raise AssertionError("RTAMT has no constants")
        case Predicate(terms, op, bound):
            expression = " + ".join(f"({c!r})*{name}" for name, c in terms) or "0"
            return f"(({expression}) {'!==' if op == '!=' else op} ({bound!r}))"
        case Not(g):
            return f"(not {rtamt_text(g)})"
        case And(left, right):
            return f"({rtamt_text(left)} and {rtamt_text(right)})"
        case Or(left, right):
            return f"({rtamt_text(left)} or {rtamt_text(right)})"
        case Implies(left, right):
            return f"({rtamt_text(left)} implies {rtamt_text(right)})"
        case Eventually(a, b, g):
            return f"(eventually[{a}:{b}] {rtamt_text(g)})"
        case Always(a, b, g):
            return f"(always[{a}:{b}] {rtamt_text(g)})"
        case Until(a, b, left, right):
            return f"({rtamt_text(left)} until[{a}:{b}] {rtamt_text(right)})"
    raise AssertionError(formula)


def rtamt_robustness(formula, signal):
    """RTAMT's discrete-time robustness of `formula` at every time of `signal`."""
    import warnings

    rtamt = extra("rtamt")
    spec = rtamt.StlDiscreteTimeSpecification()
    names = sorted(signal)
    for name in names:
        spec.declare_var(name, "float")
    spec.declare_var("out", "float")
    spec.spec = f"out = {rtamt_text(formula)}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec.parse()
        n = length(signal)
        dataset = {"time": list(range(n)), **{k: [float(v) for v in signal[k]] for k in names}}
        return [value for _, value in spec.evaluate(dataset)]


#: The traces compared with RTAMT this session (Done-when: at least 500).
RTAMT_TRACES = []


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_new_atoms_agree_with_rtamt_on_random_traces(data):
    # 100 formulas x 5 traces = 500 traces per run, every time step of each compared.
    extra("rtamt")
    formula = data.draw(formulas(("x", "y"), max_depth=2, max_bound=2, comparisons=COMPARISONS,
                                 booleans=("b",)))
    new_atoms = [node for node in formula.walk() if isinstance(node, Predicate)
                 and (isinstance(node, Proposition) or node.op in ("==", "!="))]
    assume(new_atoms)
    hits = 0
    for _ in range(5):
        signal = data.draw(signals_for(formula, extra=3))
        ours = robustness_trace(formula, signal)
        theirs = rtamt_robustness(formula, signal)[: len(ours)]
        assert ours.tolist() == pytest.approx(theirs, abs=1e-9)
        verdicts = satisfaction_trace(formula, signal)
        # RTAMT has no Boolean semantics: where its robustness is non-zero its sign decides
        rho = np.asarray(theirs)
        assert np.all(verdicts[rho > 1e-9]) and not np.any(verdicts[rho < -1e-9])
        RTAMT_TRACES.append(len(ours))
        hits += any(satisfaction_trace(atom, signal).any() for atom in new_atoms
                    if not isinstance(atom, Proposition))
    TALLY.record("rtamt equality hit", hits > 0 or all(
        isinstance(atom, Proposition) for atom in new_atoms))
    TALLY.record("rtamt", len(set(verdicts.tolist())) == 2)


def test_boolean_atom_differs_from_rtamts_bare_name_as_documented():
    # RTAMT reads a bare name as its value: b = 0 gives robustness 0 for both b and not b, so
    # under the strict rho > 0 reading `not b` would fail where it holds. Ours is b - 1/2.
    import warnings

    rtamt = extra("rtamt")
    signal = {"b": [0.0, 1.0]}
    b = Proposition("b")
    for text, theirs in (("b", [0.0, 1.0]), ("not b", [0.0, -1.0])):
        spec = rtamt.StlDiscreteTimeSpecification()
        spec.declare_var("b", "float")
        spec.declare_var("out", "float")
        spec.spec = f"out = {text}"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            spec.parse()
            assert [v for _, v in spec.evaluate({"time": [0, 1], "b": signal["b"]})] == theirs
    assert robustness_trace(b, signal).tolist() == [-0.5, 0.5]
    assert robustness_trace(~b, signal).tolist() == [0.5, -0.5]
    assert satisfaction_trace(~b, signal).tolist() == [True, False]
    # ours is RTAMT's `b > 0.5`, exactly
    assert rtamt_robustness(b, signal) == [-0.5, 0.5]


def test_zero_of_equality_and_the_constants_differ_from_rtamt_as_documented():
    # docs/stl.md, "How it differs from RTAMT": where e == c holds RTAMT gives -0.0 and we 0.0
    # (equal numbers); RTAMT's language has no true or false, which are atoms here
    import warnings

    rtamt = extra("rtamt")
    equal = Predicate.of({"x": 1}, "==", 1)
    theirs = rtamt_robustness(equal, {"x": [1.0, 3.0]})
    ours = robustness_trace(equal, {"x": [1.0, 3.0]}).tolist()
    assert theirs == ours == [0.0, -2.0]
    assert math.copysign(1, theirs[0]) == -1 and math.copysign(1, ours[0]) == 1
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("out", "float")
    spec.spec = "out = true"
    with warnings.catch_warnings(), pytest.raises(Exception, match="true"):
        warnings.simplefilter("ignore")
        spec.parse()
    assert robustness_trace(Constant(True), {"x": [0.0]}).tolist() == [math.inf]


# ---------------------------------------------------------------------------------------------
# Last: the property tests above drew non-trivial cases


def test_property_draws_were_mostly_non_trivial():
    if not TALLY.assert_share(0.3):
        pytest.skip("no property test of this file ran")


def test_rtamt_saw_at_least_500_traces(request):
    selected = {getattr(item, "function", None) for item in request.session.items}
    if test_new_atoms_agree_with_rtamt_on_random_traces not in selected or not RTAMT_TRACES:
        pytest.skip("the RTAMT comparison was not selected, or did not run")
    assert len(RTAMT_TRACES) >= 500
