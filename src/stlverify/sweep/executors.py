"""Where a sweep's runs are done — this process, a local process pool, a Dask cluster — and
:func:`run_sweep`, which does them, journals each result as it arrives, and writes the table.

Every executor yields results as they finish and gives equal results: a run depends on its
parameters and seed alone (:mod:`stlverify.sweep.runs`).

Examples
--------
>>> from stlverify.experiments import figure_2b_runs
>>> small = figure_2b_runs(runs=2, episodes=300)
>>> results = run_sweep(small, executor="serial", progress=False)
>>> [result.key for result in results]         # doctest: +ELLIPSIS
['fmdp-...-s000000', 'fmdp-...-s000001', 'tau-...-s000000', 'tau-...-s000001']
"""

from __future__ import annotations

import contextlib
import itertools
import os
import sys
import uuid
from collections.abc import Iterable, Iterator
from typing import Any

from stlverify.errors import SweepError
from stlverify.sweep.journal import Journal, output_paths
from stlverify.sweep.runs import Run, RunResult, integer_argument, run_one
from stlverify.sweep.tables import histogram_figure, histogram_groups, write_tables

__all__ = ["EXECUTORS", "run_sweep"]

#: Where :func:`run_sweep` runs: a local process pool, a Dask cluster, or this process.
EXECUTORS = ("local", "dask", "serial")
#: Runs in flight per worker slot: enough to keep workers busy, few enough to stop quickly.
_IN_FLIGHT_PER_SLOT = 4


def _warm_worker() -> None:
    """Load the compiled kernel in a fresh worker (from numba's disk cache) before any run."""
    from stlverify.learn.kernels import warm_up

    warm_up()


def _serial(runs: list[Run]) -> Iterator[RunResult]:
    for run in runs:
        yield run_one(run)


def _failed(run: Run, error: BaseException) -> SweepError:
    return SweepError(f"run {run.key} failed in a worker: {type(error).__name__}: {error}")


def _process_context():
    """Where the local pool's workers come from: the fork server, with stlverify preloaded.

    Not a fork of this process, which may run threads (tqdm's, a Dask client's) whose locks
    a child would inherit held. The fork server is a fresh single-threaded process; with the
    package imported there once, each worker starts in a fraction of a second instead of
    importing it (about a second each). Without a fork server (Windows), workers are spawned.
    """
    import multiprocessing

    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    # '__main__' is the default preload; it only takes effect before the server starts
    context.set_forkserver_preload(["__main__", __name__])
    return context


def _local(runs: list[Run], workers: int) -> Iterator[RunResult]:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    context = _process_context()
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_warm_worker)
    pending: dict[Any, Run] = {}
    queue = iter(runs)

    def submit(count: int) -> None:
        for run in itertools.islice(queue, count):
            pending[pool.submit(run_one, run)] = run

    try:
        submit(_IN_FLIGHT_PER_SLOT * workers)
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                run = pending.pop(future)
                try:
                    result = future.result()
                except BrokenProcessPool as error:
                    raise SweepError(
                        f"the local pool broke while doing run {run.key}: a worker process "
                        "died (killed, out of memory, or a script that starts a sweep without "
                        "the `if __name__ == \"__main__\":` guard that multiprocessing needs)"
                    ) from error
                except Exception as error:
                    raise _failed(run, error) from error
                yield result
            submit(len(done))
    finally:
        pool.shutdown(wait=not pending, cancel_futures=True)


def _dask_client(scheduler: Any, workers: int | None):
    """``(client, things to close)`` for an address, a Client, a cluster, or None."""
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, []
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
        return client, [client, cluster]
    if isinstance(scheduler, str) or hasattr(scheduler, "scheduler_address"):
        client = Client(scheduler)
        return client, [client]
    raise SweepError(
        "scheduler: expected a scheduler address, a dask.distributed Client or a cluster, got "
        f"{type(scheduler).__name__}"
    )


def _dask(runs: list[Run], scheduler: Any, workers: int | None) -> Iterator[RunResult]:
    try:
        from distributed import as_completed
    except ImportError:
        raise SweepError(
            "executor='dask' needs dask.distributed: pip install 'stlverify[dask]'"
        ) from None
    client, owned = _dask_client(scheduler, workers)
    pending: dict[str, tuple[Any, Run]] = {}
    futures = as_completed()
    token = uuid.uuid4().hex[:8]
    queue = iter(runs)

    def submit(count: int) -> None:
        for run in itertools.islice(queue, count):
            # readable task names on the dashboard, unique per sweep
            future = client.submit(run_one, run, key=f"stlverify-sweep-{token}-{run.key}")
            pending[future.key] = future, run
            futures.add(future)

    try:
        client.run(_warm_worker)
        slots = max(sum(client.nthreads().values()), 1)
        submit(max(_IN_FLIGHT_PER_SLOT * slots, 16))
        for future in futures:
            _, run = pending.pop(future.key)
            try:
                result = future.result()
            except Exception as error:
                raise _failed(run, error) from error
            future.release()
            yield result
            submit(1)
    finally:
        if pending:
            client.cancel([future for future, _ in pending.values()], force=True)
        for thing in owned:
            thing.close()


def run_sweep(
    runs: Iterable[Run],
    executor: str = "local",
    scheduler: Any = None,
    workers: int | None = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool = True,
    histogram: bool = False,
) -> list[RunResult]:
    """Do independent runs in parallel, write each result as it finishes, and tabulate them.

    Parameters
    ----------
    runs : iterable of Run
        Distinct runs (:func:`~stlverify.sweep.runs.plan`,
        :func:`~stlverify.experiments.case_studies.figure_2b_runs`).
    executor : {"local", "dask", "serial"}
        ``"local"``: a :class:`concurrent.futures.ProcessPoolExecutor` whose processes come
        from multiprocessing's fork server, with stlverify preloaded there;
        ``"dask"``: a ``dask.distributed`` cluster (the ``dask`` extra); ``"serial"``: one
        after the other in this process. Every executor gives equal results.
    scheduler : str, Client or cluster, optional
        For ``"dask"``: a scheduler address (``"tcp://host:8786"``), a
        ``distributed.Client`` (used as it is, not closed), or a cluster such as a
        ``LocalCluster``. None starts a ``LocalCluster`` of `workers` single-threaded worker
        processes for the sweep.
    workers : int, optional
        Worker processes of the local pool, or of the LocalCluster started when `scheduler`
        is None; ``os.cpu_count()`` by default. Ignored for a given cluster.
    out : path, optional
        Where to keep results: ``<out>.jsonl``, the journal, gets one JSON line per run as it
        finishes (flushed and fsync'd); at the end ``<out>.csv`` and ``<out>.json`` get the
        table, sorted by run key, each written atomically. A suffix ``.csv``, ``.json`` or
        ``.jsonl`` on `out` is dropped first. Runs already in the journal are not done
        again; other runs in it are kept there and left out of the table.
    progress : bool
        A progress bar of runs on stderr; False silences it.
    histogram : bool
        Also draw Fig. 2b (:func:`~stlverify.sweep.tables.histogram_figure`) to
        ``<out>-histogram.png`` and ``.svg``.

    Returns
    -------
    list of RunResult
        One per run, sorted by run key.

    Raises
    ------
    SweepError
        For bad arguments, two runs with one key, a journal that another sweep holds or whose
        complete lines do not parse, or a run that fails in a worker (the results finished
        before it are kept in the journal).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from stlverify.experiments import figure_2b_runs
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> runs = figure_2b_runs(runs=2, episodes=200)
    >>> first = run_sweep(runs[:1], executor="serial", out=folder / "sweep", progress=False)
    >>> again = run_sweep(runs, executor="serial", out=folder / "sweep", progress=False)
    >>> len(again), again[0].worker == first[0].worker   # the finished run was not redone
    (4, True)
    >>> len((folder / "sweep.jsonl").read_text().splitlines())
    4
    >>> import shutil; shutil.rmtree(folder)
    """
    runs = list(runs)
    by_key: dict[str, Run] = {}
    for run in runs:
        if not isinstance(run, Run):
            raise SweepError(f"runs: expected stlverify.sweep.Run objects, got "
                             f"{type(run).__name__}")
        if run.key in by_key:
            raise SweepError(f"runs: run {run.key} is given twice")
        by_key[run.key] = run
    if executor not in EXECUTORS:
        raise SweepError(f"executor: expected one of {EXECUTORS}, got {executor!r}")
    if workers is not None:
        workers = integer_argument(workers, "workers", 1)
    if scheduler is not None and executor != "dask":
        raise SweepError(f"scheduler: only executor='dask' takes one, got executor={executor!r}")
    paths = output_paths(out) if out is not None else None
    if histogram:
        if paths is None:
            raise SweepError("histogram=True needs out, the path to write it to")
        if not runs:
            raise SweepError("histogram=True needs at least one run to plot")
        histogram_groups(runs)  # refuse before running, not after

    journal = Journal(paths.journal) if paths is not None else None
    bar = None
    try:
        finished = journal.load() if journal is not None else {}
        results = {key: result for key, result in finished.items() if key in by_key}
        todo = [by_key[key] for key in sorted(by_key) if key not in results]
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(by_key), initial=len(results), unit="run", desc="sweep",
                       file=sys.stderr)
        if todo:
            if executor == "serial":
                stream = _serial(todo)
            elif executor == "local":
                stream = _local(todo, min(workers or os.cpu_count() or 1, len(todo)))
            else:
                stream = _dask(todo, scheduler, workers)
            with contextlib.closing(stream):
                for result in stream:
                    if journal is not None:
                        journal.append(result)
                    results[result.key] = result
                    if bar is not None:
                        bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        if journal is not None:
            journal.close()

    ordered = [results[key] for key in sorted(results)]
    if paths is not None:
        write_tables(paths, ordered)
        if histogram:
            from stlverify.plot import save

            save(histogram_figure(ordered), paths.histogram)
    return ordered

