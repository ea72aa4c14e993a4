"""stlverify.validation against the definitions it states, at and around every boundary."""

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlverify.errors import ArgumentError, LearningError, StlVerifyError
from stlverify.solve.backward import check_beta as solver_check_beta
from stlverify.validation import (
    as_generator,
    check_beta,
    check_count,
    check_probabilities,
    check_probability,
    check_real,
)

NOT_NUMBERS = [True, False, np.bool_(True), "1", None, [1], 1j, Fraction(1, 2)]


def test_argument_error_is_a_value_error_of_the_project():
    assert issubclass(ArgumentError, StlVerifyError) and issubclass(ArgumentError, ValueError)


# ---------------------------------------------------------------------------------------------
# counts


@pytest.mark.parametrize("value", [1, 2, 10**20, np.int8(1), np.uint64(7)])
def test_positive_integers_are_counts(value):
    result = check_count(value, "n")
    assert type(result) is int and result == int(value)


@pytest.mark.parametrize("value", [0, -1, 1.0, 2.5, float("inf"), *NOT_NUMBERS])
def test_anything_else_is_not_a_count(value):
    with pytest.raises(ArgumentError, match=r"^n: expected a positive integer, got "):
        check_count(value, "n")


def test_count_with_another_least_and_another_error():
    assert check_count(0, "seed", least=0) == 0
    with pytest.raises(LearningError, match=r"^steps: expected an integer >= 2, got 1$"):
        check_count(1, "steps", least=2, error=LearningError)


# ---------------------------------------------------------------------------------------------
# reals and beta


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**30, 10**30))
def test_real_is_exactly_a_finite_number(value):
    finite = math.isfinite(value)
    if finite:
        assert check_real(value, "r") == float(value)
    else:
        with pytest.raises(ArgumentError, match=r"^r: expected a finite real number, got "):
            check_real(value, "r")


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True) | st.integers(-100, 100)
       | st.sampled_from(NOT_NUMBERS))
def test_beta_agrees_with_the_solvers_check(value):
    # the solver's check is the rule this one replaces: same acceptance, same value
    try:
        expected = solver_check_beta(value)
    except StlVerifyError as error:
        with pytest.raises(ArgumentError) as ours:
            check_beta(value)
        assert str(ours.value) == str(error)
    else:
        assert check_beta(value) == expected


@pytest.mark.parametrize(("value", "ok"), [
    (1e-300, True), (5e-324, True), (1.7e308, True), (0.0, False), (-0.0, False),
    (-1, False), (float("inf"), False), (float("nan"), False), (np.float16(0.5), True),
])
def test_beta_boundaries(value, ok):
    if ok:
        assert check_beta(value) == float(value) > 0
    else:
        with pytest.raises(ArgumentError, match="beta: expected a positive finite number"):
            check_beta(value)


# ---------------------------------------------------------------------------------------------
# probabilities


@pytest.mark.parametrize(("low_open", "high_open", "text"), [
    (False, False, "[0, 1]"), (True, False, "(0, 1]"), (False, True, "[0, 1)"),
    (True, True, "(0, 1)"),
])
def test_probability_ends(low_open, high_open, text):
    def accepts(value):
        try:
            check_probability(value, "p", low_open=low_open, high_open=high_open)
        except ArgumentError as error:
            assert str(error) == f"p: expected a number in {text}, got {value!r}"
            return False
        return True

    assert accepts(0.0) is not low_open and accepts(0) is not low_open
    assert accepts(1.0) is not high_open and accepts(1) is not high_open
    assert accepts(0.5) and accepts(np.nextafter(0.0, 1.0)) and accepts(np.nextafter(1.0, 0.0))
    for outside in (-1e-300, np.nextafter(1.0, 2.0), 2, float("nan"), float("inf"), True):
        assert not accepts(outside)


def test_probabilities_name_the_first_bad_entry():
    assert check_probabilities(np.array([0, 1], np.int64), "p").dtype == np.float64
    with pytest.raises(ArgumentError, match=r"got nan at index \(1, 0\)$"):
        check_probabilities([[0.5, 0.5], [float("nan"), 2.0]], "P")
    with pytest.raises(ArgumentError, match=r"^p: expected probabilities in \[0, 1\], got 2.0$"):
        check_probabilities(2.0, "p")
    with pytest.raises(ArgumentError, match=r"got -0.5 at index 2$"):
        check_probabilities([0.5, 1.0, -0.5, 3.0], "weights")
    with pytest.raises(ArgumentError, match="expected an array of probabilities, got an array "
                                            "of bool"):
        check_probabilities([True, False], "p")
    with pytest.raises(ArgumentError, match="expected an array of probabilities"):
        check_probabilities([[0.5], [0.5, 0.5]], "p")


def test_probabilities_are_copied():
    given_array = np.array([0.25, 0.75])
    checked = check_probabilities(given_array, "p")
    checked[0] = 1.0
    assert given_array[0] == 0.25


# ---------------------------------------------------------------------------------------------
# seeds


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**128))
def test_an_integer_seed_is_numpys_default_rng(seed):
    assert np.array_equal(as_generator(seed).random(5), np.random.default_rng(seed).random(5))


def test_generators_and_seed_sequences():
    rng = np.random.default_rng(3)
    first = rng.random()
    assert as_generator(rng) is rng and as_generator(rng).random() != first
    sequence = np.random.SeedSequence(11)
    expected = np.random.default_rng(np.random.SeedSequence(11)).random()
    assert as_generator(sequence).random() == expected
    assert as_generator(np.uint32(5)).random() == np.random.default_rng(5).random()
    assert isinstance(as_generator(None), np.random.Generator)


@pytest.mark.parametrize("seed", [-1, 1.0, True, np.bool_(False), "7", np.random.RandomState(0),
                                  [1, 2]])
def test_bad_seeds(seed):
    with pytest.raises(LearningError, match=r"^seed: expected None, a non-negative integer"):
        as_generator(seed, error=LearningError)
