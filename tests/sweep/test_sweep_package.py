"""The sweep package: one topic per module, every public name at the top, no import circle."""

import importlib
import subprocess
import sys

import stlverify.sweep as sweep

MODULES = ["runs", "journal", "executors", "tables"]


def test_every_public_name_of_the_modules_used_to_be_importable_from_the_package():
    # the names of the single module this package replaced
    before = ["SweepError", "MEMORIES", "EXECUTORS", "RECORD_FIELDS", "Run", "RunResult",
              "schedule_spec", "schedule_from_spec", "plan", "figure_2b_runs", "run_one",
              "run_sweep", "load_results", "summary", "histogram_figure"]
    for name in before:
        assert getattr(sweep, name) is not None, name
    assert set(sweep.__all__) >= set(before) - {"figure_2b_runs"}
    from stlverify.experiments import figure_2b_runs

    assert sweep.figure_2b_runs is figure_2b_runs  # the paper's runs live in experiments
    for module in MODULES:
        module = importlib.import_module(f"stlverify.sweep.{module}")
        for name in module.__all__:
            assert hasattr(module, name), (module.__name__, name)


def test_the_package_loads_without_the_experiments_or_the_executors_extras():
    code = ("import sys, stlverify.sweep; "
            "print(sorted(m for m in ('stlverify.experiments', 'distributed', 'tqdm', "
            "'matplotlib') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True, timeout=120)
    assert result.stdout.strip() == "[]"
