"""Every exception stlverify defines lives in ``stlverify.errors`` and is importable from the top.

The walk imports every module of the package, so a class defined anywhere else is found;
modules whose optional extra is not installed are skipped, except under CI (their exceptions still live in
``stlverify.errors``, which imports nothing but the standard library).
"""

import importlib
import inspect
import pkgutil
import subprocess
import sys

import pytest

from conftest import REQUIRE_EXTRAS

import stlverify
from stlverify import errors


def _modules():
    modules = [stlverify]
    for info in pkgutil.walk_packages(stlverify.__path__, "stlverify."):
        try:
            modules.append(importlib.import_module(info.name))
        except ModuleNotFoundError as error:
            # an optional extra (gymnasium, matplotlib, dask ...) is missing; anything of our
            # own that fails to import is a real failure, and so is a missing extra under CI
            if REQUIRE_EXTRAS or error.name is None or error.name.split(".")[0] == "stlverify":
                raise
    return modules


def _defined_exceptions():
    found = {}
    for module in _modules():
        for value in vars(module).values():
            if (inspect.isclass(value) and issubclass(value, BaseException)
                    and value.__module__.split(".")[0] == "stlverify"):
                found[f"{value.__module__}.{value.__qualname__}"] = value
    return found


def test_the_walk_finds_the_exceptions_of_the_upper_layers():
    # the walk itself must see the classes it is meant to police, not an empty set
    names = {cls.__name__ for cls in _defined_exceptions().values()}
    assert {"StlVerifyError", "ModelError", "PolicyError", "LearningError", "RolloutError",
            "ScheduleError", "LinearProgramError", "UsageError"} <= names


def test_every_exception_is_defined_in_errors():
    elsewhere = sorted(name for name, cls in _defined_exceptions().items()
                       if cls.__module__ != "stlverify.errors")
    assert not elsewhere, f"define these in stlverify/errors.py and import them: {elsewhere}"


def test_every_exception_is_importable_from_the_top():
    for name, cls in _defined_exceptions().items():
        assert getattr(stlverify, cls.__name__) is cls, name
        assert cls.__name__ in stlverify.__all__, name
        assert cls.__name__ in errors.__all__, name


def test_errors_all_lists_exactly_the_classes_of_the_module():
    classes = {name for name, value in vars(errors).items()
               if inspect.isclass(value) and issubclass(value, BaseException)
               and value.__module__ == "stlverify.errors"}
    assert classes == {name for name in errors.__all__ if inspect.isclass(getattr(errors, name))}


def test_every_exception_is_a_stlverify_error():
    for name in errors.__all__:
        value = getattr(errors, name)
        if inspect.isclass(value):
            assert issubclass(value, errors.StlVerifyError), name


@pytest.mark.parametrize("name", ["PolicyError", "LearningError", "ScheduleError",
                                  "RolloutError", "EnvError", "PlotError", "SweepError",
                                  "ModelError", "OutputError"])
def test_bad_value_errors_are_value_errors(name):
    assert issubclass(getattr(errors, name), ValueError)


@pytest.mark.parametrize(("module", "name"), [
    ("stlverify.cli", "UsageError"),
    ("stlverify.policy", "PolicyError"),
    ("stlverify.learn.qlearning", "LearningError"),
    ("stlverify.learn.rollout", "RolloutError"),
    ("stlverify.learn.schedules", "ScheduleError"),
    ("stlverify.solve.lp", "LinearProgramError"),
    ("stlverify.solve.lp", "LinearProgramSizeError"),
])
def test_the_old_import_places_still_work(module, name):
    assert getattr(importlib.import_module(module), name) is getattr(errors, name)


def test_errors_imports_only_the_standard_library():
    code = ("import sys, stlverify.errors; "
            "print(sorted(m for m in ('numpy', 'scipy', 'networkx', 'cvxpy') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == "[]"


def test_linear_program_size_error_names_both_counts():
    error = errors.LinearProgramSizeError("the unrolled product", 200_001, 100_000)
    assert isinstance(error, errors.SizeError)
    assert "200001" in str(error) and "100000" in str(error)
    assert (error.needed, error.budget) == (200_001, 100_000)
