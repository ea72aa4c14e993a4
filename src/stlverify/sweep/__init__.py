"""Many independent Q-learning runs (seeds × parameters) on a local process pool or a Dask cluster.

One topic per module:

- :mod:`stlverify.sweep.runs` — a :class:`Run` (everything one learning run depends on, and
  its seed), :func:`run_one`, the :class:`RunResult` it gives, :func:`plan`;
- :mod:`stlverify.sweep.journal` — the durable journal ``<out>.jsonl`` that a rerun resumes;
- :mod:`stlverify.sweep.executors` — this process, a local pool, a Dask cluster, and
  :func:`run_sweep`;
- :mod:`stlverify.sweep.tables` — :func:`load_results`, :func:`summary`,
  :func:`histogram_figure`.

A run's Q-table comes from ``numpy.random.default_rng(seed)`` alone, so a run gives the same
numbers in any process, under any executor, in any order. With ``out``, each result is
appended to the journal the moment it arrives, and a rerun with the same ``out`` skips the runs
already there: a sweep killed half-way loses no finished run, and a half-written last line is
dropped. The table (``<out>.csv`` and ``<out>.json``, sorted by run key) is written atomically
at the end.

Examples
--------
The paper's Fig. 2b (:func:`stlverify.experiments.figure_2b_runs`): 75 runs × 10 000 episodes
on each of the F-MDP and the τ-MDP (τ = 3):

>>> from stlverify.experiments import figure_2b_runs
>>> runs = figure_2b_runs()
>>> len(runs), runs[0].memory, runs[0].episodes, runs[0].seed, runs[0].initial
(150, 'fmdp', 10000, 0, 7)
>>> runs[0].learning_rate, runs[0].epsilon
(Constant(value=0.1), Linear(start=1.0, end=0.05))

A small sweep in this process (``executor="local"`` or ``"dask"`` runs it in parallel, with the
same results):

>>> small = figure_2b_runs(runs=2, episodes=300)
>>> results = run_sweep(small, executor="serial", progress=False)
>>> [result.key for result in results]         # doctest: +ELLIPSIS
['fmdp-...-s000000', 'fmdp-...-s000001', 'tau-...-s000000', 'tau-...-s000001']
>>> all(0.0 <= result.pr_exact <= result.pmax + 1e-12 for result in results)
True
>>> results[0] == run_one(small[0])            # timings and worker are not compared
True
"""

from __future__ import annotations

from typing import Any

from stlverify.errors import SweepError
from stlverify.learn.schedules import schedule_from_spec, schedule_spec
from stlverify.sweep.executors import EXECUTORS, run_sweep
from stlverify.sweep.journal import Journal
from stlverify.sweep.runs import (
    MEMORIES,
    MEMORY_LABELS,
    PAPER_MEMORIES,
    RECORD_FIELDS,
    Run,
    RunResult,
    plan,
    run_one,
)
from stlverify.sweep.tables import histogram_figure, load_results, summary

__all__ = [
    "SweepError",
    "MEMORIES",
    "PAPER_MEMORIES",
    "MEMORY_LABELS",
    "EXECUTORS",
    "RECORD_FIELDS",
    "Run",
    "RunResult",
    "Journal",
    "schedule_spec",
    "schedule_from_spec",
    "plan",
    "run_one",
    "run_sweep",
    "load_results",
    "summary",
    "histogram_figure",
]


def __getattr__(name: str) -> Any:
    # figure_2b_runs is the paper's, so it lives in stlverify.experiments (above this package);
    # imported on first use so that this package never imports the experiments on load
    if name == "figure_2b_runs":
        from stlverify.experiments.case_studies import figure_2b_runs

        return figure_2b_runs
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
