"""A sweep's results as tables: read back, summarised per configuration, drawn as Fig. 2b.

``<out>.csv`` and ``<out>.json`` hold one row per run
(:data:`~stlverify.sweep.runs.RECORD_FIELDS`: the run's parameters, then its results), sorted
by run key; :func:`load_results` reads them, or a journal, back into
:class:`~stlverify.sweep.runs.RunResult` objects. :func:`summary` gives the
spread of the learned ``Pr[Φ]`` per configuration and :func:`histogram_figure` the paper's
Fig. 2b.
"""

from __future__ import annotations

import csv
import io
import json
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from stlverify.errors import SweepError
from stlverify.files import write_atomically
from stlverify.sweep.journal import OutputPaths, read_journal
from stlverify.sweep.runs import MEMORY_LABELS, RECORD_FIELDS, Run, RunResult

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "load_results",
    "summary",
    "histogram_figure",
    "histogram_groups",
    "csv_text",
    "write_tables",
    "SWEEP_CURVE_COLUMNS",
    "curve_rows",
    "write_sweep_curves",
    "episodes_to_rows",
]

#: The columns of a sweep's learning curves (``stlverify sweep --curve``): those of
#: ``stlverify learn --curve`` (:data:`~stlverify.learn.curves.CURVE_COLUMNS`), then the run's
#: memory and key, which tell the runs of different configurations apart.
SWEEP_CURVE_COLUMNS = ("seed", "episode", "steps", "value", "pmax", "regret", "memory", "key")


def csv_text(records: list[dict[str, Any]]) -> str:
    """The CSV text of result records: a header of :data:`RECORD_FIELDS`, schedules as JSON."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=RECORD_FIELDS, lineterminator="\n")
    writer.writeheader()
    for record in records:
        # schedules as compact JSON; floats as repr, which reads back to the same float
        writer.writerow({
            name: json.dumps(value, separators=(",", ":")) if isinstance(value, dict) else value
            for name, value in record.items()
        })
    return buffer.getvalue()


def load_results(path: str | os.PathLike[str]) -> list[RunResult]:
    """Read results back from a journal (``.jsonl``) or a table (``.csv``, ``.json``).

    A journal's half-written last line is skipped (not cut off: the file is only read). The
    results come in the file's order.

    Raises
    ------
    SweepError
        For another suffix, or a record that does not describe a run.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from stlverify.experiments import figure_2b_runs
    >>> from stlverify.sweep import run_sweep
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> runs = figure_2b_runs(runs=1, episodes=200)
    >>> results = run_sweep(runs, executor="serial", out=folder / "fig2b.csv", progress=False)
    >>> sorted(path.name for path in folder.iterdir())
    ['fig2b.csv', 'fig2b.json', 'fig2b.jsonl']
    >>> load_results(folder / "fig2b.csv") == results == load_results(folder / "fig2b.jsonl")
    True
    >>> import shutil; shutil.rmtree(folder)
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".jsonl":
        return read_journal(path)
    if suffix == ".json":
        records = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(records, list):
            raise SweepError(f"{path}: expected a list of result records")
    elif suffix == ".csv":
        with open(path, encoding="utf-8", newline="") as stream:
            records = list(csv.DictReader(stream))
    else:
        raise SweepError(f"path: expected a .jsonl, .csv or .json file, got {str(path)!r}")
    results = []
    for number, record in enumerate(records, start=1):
        try:
            results.append(RunResult.from_record(record))
        except SweepError as error:
            raise SweepError(f"{path}, record {number}: {error}") from None
    return results


def _groups(runs: Iterable[Run]) -> dict[str, list[int]]:
    """Positions of the runs by configuration (all but the seed), in order of appearance."""
    groups: dict[str, list[int]] = {}
    for position, run in enumerate(runs):
        groups.setdefault(run.memory + "-" + run.configuration, []).append(position)
    return groups


def summary(results: Iterable[RunResult], tolerance: float = 1e-9) -> list[dict[str, Any]]:
    """Per configuration (all parameters but the seed): the spread of the learned ``Pr[Φ]``.

    Parameters
    ----------
    results : iterable of RunResult
    tolerance : float
        A run is at the optimum if its ``pr_exact ≥ pmax − tolerance``.

    Returns
    -------
    list of dict
        ``case``, ``memory``, ``configuration`` (the digest in the runs' keys), ``runs``,
        ``mean``, ``std`` (population), ``min``, ``median``, ``max``, ``pmax``,
        ``at_optimum`` (fraction of runs), ``train_seconds`` (total).

    Examples
    --------
    >>> from stlverify.experiments import figure_2b_runs
    >>> from stlverify.sweep.runs import run_one
    >>> results = [run_one(run) for run in figure_2b_runs(runs=2, episodes=200)]
    >>> [(row["memory"], row["runs"]) for row in summary(results)]
    [('fmdp', 2), ('tau', 2)]
    """
    results = list(results)
    rows = []
    for positions in _groups(result.run for result in results).values():
        members = [results[position] for position in positions]
        values = np.array([result.pr_exact for result in members])
        pmax = members[0].pmax
        run = members[0].run
        rows.append({
            "case": run.case,
            "memory": run.memory,
            "configuration": run.configuration,
            "runs": len(members),
            "mean": float(values.mean()),
            "std": float(values.std()),
            "min": float(values.min()),
            "median": float(np.median(values)),
            "max": float(values.max()),
            "pmax": pmax,
            "at_optimum": float(np.mean(values >= pmax - tolerance)),
            "train_seconds": float(sum(result.train_seconds for result in members)),
        })
    return rows


def histogram_groups(runs: Sequence[Run]) -> dict[str, list[int]]:
    """Positions of the runs by memory label; one configuration per memory, or an error.

    Raises
    ------
    SweepError
        If the runs of one memory differ in more than their seed.
    """
    by_label: dict[str, list[int]] = {}
    for positions in _groups(runs).values():
        label = MEMORY_LABELS[runs[positions[0]].memory]
        if label in by_label:
            raise SweepError(
                f"a histogram shows one configuration per memory; the {label} runs have "
                "several (they differ in more than the seed): plot a subset"
            )
        by_label[label] = positions
    return by_label


def histogram_figure(results: Sequence[RunResult], bins: int | Sequence[float] = 20,
                     title: str | None = None) -> Figure:
    """The paper's Fig. 2b from a sweep: histograms of the learned ``Pr[Φ]``, one per memory.

    Drawn by :func:`stlverify.plot.satisfaction_histogram`, with the exact Pmax as a dashed
    line when all runs share it.

    Raises
    ------
    SweepError
        If there are no results, or the runs of one memory differ in more than their seed.

    Examples
    --------
    >>> from stlverify.experiments import figure_2b_runs
    >>> from stlverify.sweep.runs import run_one
    >>> results = [run_one(run) for run in figure_2b_runs(runs=2, episodes=200)]
    >>> figure = histogram_figure(results, bins=5)
    >>> sorted({bar.get_gid() for bar in figure.axes[0].patches})
    ['histogram:F-MDP', 'histogram:τ-MDP']
    """
    from stlverify.plot import satisfaction_histogram

    results = list(results)
    if not results:
        raise SweepError("results: expected at least one result to plot, got none")
    by_label = histogram_groups([result.run for result in results])
    pmaxes = {result.pmax for result in results}
    first = results[0].run
    if title is None:
        name = first.case or first.spec
        title = f"{name}: Pr over {max(map(len, by_label.values()))} runs"
    return satisfaction_histogram(
        {label: [results[position].pr_exact for position in positions]
         for label, positions in by_label.items()},
        exact=pmaxes.pop() if len(pmaxes) == 1 else None,
        bins=bins,
        title=title,
    )


def write_tables(paths: OutputPaths, results: Sequence[RunResult]) -> None:
    """Write ``<out>.csv`` and ``<out>.json``, each atomically, rows in the given order."""
    records = [result.as_record() for result in results]
    write_atomically(paths.csv, csv_text(records))
    write_atomically(paths.json, json.dumps(records, indent=1, ensure_ascii=False) + "\n")


def curve_rows(results: Iterable[RunResult]) -> list[dict[str, Any]]:
    """One dict per checkpoint of each result's curve, keys :data:`SWEEP_CURVE_COLUMNS`.

    Results without a curve are skipped; ``regret`` is ``pmax − value``.

    Examples
    --------
    >>> from stlverify.sweep.runs import plan, run_one
    >>> runs = plan(spec="F[0,6] G[0,1] (x>4 & y>4)", initial=7, seed=range(2), episodes=400,
    ...             memory="fmdp", learning_rate=0.1, checkpoints=2)
    >>> rows = curve_rows(run_one(run) for run in runs)
    >>> [(row["seed"], row["episode"]) for row in rows]
    [(0, 200), (0, 400), (1, 200), (1, 400)]
    >>> all(row["regret"] == row["pmax"] - row["value"] for row in rows)
    True
    """
    rows = []
    for result in results:
        for episode, steps, value in result.curve or ():
            rows.append({"seed": result.run.seed, "episode": episode, "steps": steps,
                         "value": value, "pmax": result.pmax, "regret": result.pmax - value,
                         "memory": result.run.memory, "key": result.key})
    return rows


def write_sweep_curves(path: str | os.PathLike[str], results: Iterable[RunResult]) -> int:
    """Write the results' learning curves to one CSV atomically; the number of rows written.

    Floats are written with :func:`repr`, so a value read back with :func:`float` is the
    run's to the bit.
    """
    rows = curve_rows(results)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(SWEEP_CURVE_COLUMNS)
    for row in rows:
        writer.writerow([repr(row[name]) if isinstance(row[name], float) else row[name]
                         for name in SWEEP_CURVE_COLUMNS])
    write_atomically(path, buffer.getvalue())
    return len(rows)


def episodes_to_rows(results: Iterable[RunResult], epsilon: float) -> list[dict[str, Any]]:
    """Per run with a curve: its key, memory, seed, final exact value and episodes to ε.

    ``episodes_to`` is :meth:`RunResult.episodes_to <stlverify.sweep.runs.RunResult.episodes_to>`:
    the first checkpoint after which the greedy policy stays within `epsilon` of Pmax, None
    if the run is not within it at the end.
    """
    return [{"key": result.key, "memory": result.run.memory, "seed": result.run.seed,
             "final": result.curve[-1][2], "episodes_to": result.episodes_to(epsilon)}
            for result in results if result.curve]
