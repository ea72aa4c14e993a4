"""Where a sweep's runs are done (this process, a local pool, a Dask cluster), and run_sweep.

:func:`run_sweep` does the runs on one of them, journals each result as it arrives, and
writes the table at the end. Every executor yields results as they finish and gives equal
results: a run depends on its parameters and seed alone (:mod:`stlverify.sweep.runs`). The
local pool's workers end with the sweep, however it ends; a scheduler address is checked,
then connected to with short timeouts.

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
import re
import socket
import sys
import uuid
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from stlverify.errors import SweepError
from stlverify.monitors.counter import DEFAULT_MEMORY_BUDGET
from stlverify.sweep.journal import Journal, output_paths
from stlverify.sweep.runs import Run, RunResult, integer_argument, run_one
from stlverify.sweep.tables import histogram_figure, histogram_groups, write_tables

__all__ = ["EXECUTORS", "run_sweep", "check_scheduler_address", "dask_client"]

#: Where :func:`run_sweep` runs: a local process pool, a Dask cluster, or this process.
EXECUTORS = ("local", "dask", "serial")
#: Runs in flight per worker slot: enough to keep workers busy, few enough to stop quickly.
_IN_FLIGHT_PER_SLOT = 4


def _warm_worker() -> None:
    """Load the compiled kernel in a fresh worker (from numba's disk cache) before any run."""
    from stlverify.learn.kernels import warm_up

    warm_up()


# ---------------------------------------------------------------------------------------------
# Workers that do not outlive the sweep

#: ``prctl`` option: a signal the kernel sends this process when its parent dies (Linux).
_PR_SET_PDEATHSIG = 1


def _ask_for_death_signal() -> None:
    """On Linux, have the kernel kill this process (SIGKILL) when its parent dies."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
        pass


def _watch_lifeline(lifeline: Any) -> None:
    # the sweep holds the only write end and never writes: EOF means it has gone
    try:
        while True:
            lifeline.recv_bytes()
    except (EOFError, OSError):
        pass
    os._exit(1)  # no cleanup to do: a run's result is worthless without the sweep


def _start_worker(lifeline: Any) -> None:
    """A local pool worker's initializer: die with the sweep, then warm up.

    The worker's parent is multiprocessing's fork server, not the sweep, so two guards: the
    kernel's parent-death signal (Linux; it fires when the fork server exits, which it does as
    soon as the sweep is gone), and, everywhere, a daemon thread blocked on the read end of a
    pipe whose only write end the sweep holds — the kernel closes it however the sweep ends,
    even by SIGKILL, and the thread then ends the worker. The sweep also closes it on purpose
    when it stops early (an error, Ctrl-C), so that no worker finishes a run nobody awaits.
    """
    import threading

    _ask_for_death_signal()
    threading.Thread(target=_watch_lifeline, args=(lifeline,), daemon=True,
                     name="stlverify-sweep-lifeline").start()
    _warm_worker()


# ---------------------------------------------------------------------------------------------
# Executors: each calls `ready` once it can take work (a Dask scheduler has answered), then
# yields results as they finish


def _serial(runs: list[Run], memory_budget: int, ready: Callable[[], None]
            ) -> Iterator[RunResult]:
    ready()
    for run in runs:
        yield run_one(run, memory_budget)


def _failed(run: Run, error: BaseException) -> SweepError:
    return SweepError(f"run {run.key} failed in a worker: {type(error).__name__}: {error}")


def _run_in_worker(run: Run, memory_budget: int) -> RunResult:
    """:func:`run_one` in a worker, its errors turned into a SweepError that pickles.

    Several of the package's errors take more than a message (``SizeError(what, needed,
    budget)``, ``ParseError``), which pickle's default for exceptions cannot rebuild: sent as
    they are, they would break the pool instead of naming the run.
    """
    try:
        return run_one(run, memory_budget)
    except Exception as error:
        raise _failed(run, error) from None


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


def _local(runs: list[Run], workers: int, memory_budget: int, ready: Callable[[], None]
           ) -> Iterator[RunResult]:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    context = _process_context()
    lifeline, keep_alive = context.Pipe(duplex=False)
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                               initializer=_start_worker, initargs=(lifeline,))
    pending: dict[Any, Run] = {}
    queue = iter(runs)

    def submit(count: int) -> None:
        for run in itertools.islice(queue, count):
            pending[pool.submit(_run_in_worker, run, memory_budget)] = run

    try:
        ready()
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
                except SweepError:
                    raise
                except Exception as error:
                    raise _failed(run, error) from error
                yield result
            submit(len(done))
    finally:
        if pending:  # stopped early: end the workers now, not after the runs they are doing
            keep_alive.close()
            pool.shutdown(wait=False, cancel_futures=True)
        else:
            pool.shutdown(wait=True)
            keep_alive.close()
        lifeline.close()


#: URL schemes of Dask's comm layers that take a host and a port.
_SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")
_ADDRESS = re.compile(
    r"(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]@]+)"
    r":(?P<port>[0-9]{1,5})/?"
)
#: Seconds to wait for a scheduler to answer: a probe of its port, then Dask's handshake.
_PROBE_SECONDS = 3.0
_CONNECT_SECONDS = 5.0


def check_scheduler_address(address: str, option: str = "scheduler") -> tuple[str, str, int]:
    """``(scheme, host, port)`` of a Dask scheduler address ``scheme://host:port``.

    Only the form is checked here; :func:`run_sweep` connects when there is work to send.
    `option` is how the caller named the address (``"--scheduler"`` on the command line).

    Raises
    ------
    SweepError
        For anything but ``tcp``, ``tls``, ``ws``, ``wss`` or ``ucx`` ``://host:port`` with a
        port in 1..65535.

    Examples
    --------
    >>> check_scheduler_address("tcp://127.0.0.1:8786")
    ('tcp', '127.0.0.1', 8786)
    >>> check_scheduler_address("bogus")
    Traceback (most recent call last):
    ...
    stlverify.errors.SweepError: scheduler: expected an address scheme://host:port such as ...
    """
    if not isinstance(address, str):
        raise SweepError(f"{option}: expected an address, got {address!r}")
    match = _ADDRESS.fullmatch(address)
    if match is None:
        raise SweepError(f"{option}: expected an address scheme://host:port such as "
                         f"tcp://127.0.0.1:8786, got {address!r}")
    scheme = match["scheme"].lower()
    if scheme not in _SCHEDULER_SCHEMES:
        raise SweepError(f"{option} {address}: expected a scheme in "
                         f"{', '.join(_SCHEDULER_SCHEMES)}, got {scheme!r}")
    port = int(match["port"])
    if not 1 <= port <= 65535:
        raise SweepError(f"{option} {address}: expected a port in 1..65535, got {port}")
    return scheme, match["host"].strip("[]"), port


def _probe(address: str, scheme: str, host: str, port: int) -> None:
    """Ask the port, briefly: refused, unroutable and silent addresses fail here, in seconds.

    A Dask scheduler speaks first on a plain TCP comm (its handshake), so for ``tcp`` the
    probe waits for its first byte too: something that accepts connections and says nothing
    would otherwise hold Dask's own connect for as long as it likes.
    """
    try:
        probe = socket.create_connection((host, port), timeout=_PROBE_SECONDS)
    except OSError as error:
        reason = "no answer" if isinstance(error, TimeoutError) else (
            error.strerror or str(error) or type(error).__name__)
        raise SweepError(f"scheduler {address}: cannot connect ({reason})") from None
    with probe:
        if scheme != "tcp":  # TLS and websockets wait for the client to speak first
            return
        try:
            first = probe.recv(1)
        except TimeoutError:
            first = None
        except OSError as error:
            raise SweepError(f"scheduler {address}: the connection failed "
                             f"({error.strerror or error})") from None
    if not first:
        what = ("closed the connection" if first == b"" else
                f"said nothing within {_PROBE_SECONDS:g} s")
        raise SweepError(f"scheduler {address}: not a Dask scheduler (it accepts connections "
                         f"but {what})")


def _connect(address: str):
    """A Client of the scheduler at `address`, or one line saying why there is none, in < 10 s."""
    from distributed import Client

    scheme, host, port = check_scheduler_address(address)
    if scheme != "ucx":  # the others listen on TCP
        _probe(address, scheme, host, port)
    try:
        return Client(address, timeout=_CONNECT_SECONDS)
    except Exception as error:  # whatever answered is not a Dask scheduler we can use
        detail = " ".join(str(error).split())[:200] or "no detail"
        raise SweepError(f"scheduler {address}: not a usable Dask scheduler "
                         f"({type(error).__name__}: {detail})") from None


def dask_client(scheduler: Any, workers: int | None):
    """``(client, things to close)`` for an address, a Client, a cluster, or None.

    The one way stlverify reaches Dask (the sweeps, and the abstraction of continuous
    systems).

    Parameters
    ----------
    scheduler : str, dask.distributed.Client, a cluster, or None
        An address ``scheme://host:port`` (checked, then connected to with short timeouts), a
        Client (used as it is, not closed), a cluster, or None for a new ``LocalCluster``.
    workers : int or None
        Single-threaded worker processes of that ``LocalCluster`` (default: the CPU count).

    Returns
    -------
    client : dask.distributed.Client
    owned : list
        What the caller closes when done (the client and cluster it did not pass in).

    Raises
    ------
    SweepError
        For an address that is malformed or where no usable scheduler answers.
    """
    from distributed import Client, LocalCluster

    if isinstance(scheduler, Client):
        return scheduler, []
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
        return client, [client, cluster]
    if isinstance(scheduler, str):
        client = _connect(scheduler)
        return client, [client]
    if hasattr(scheduler, "scheduler_address"):
        client = Client(scheduler)
        return client, [client]
    raise SweepError(
        "scheduler: expected a scheduler address, a dask.distributed Client or a cluster, got "
        f"{type(scheduler).__name__}"
    )


def _dask(runs: list[Run], scheduler: Any, workers: int | None, memory_budget: int,
          ready: Callable[[], None]) -> Iterator[RunResult]:
    try:
        from distributed import as_completed
    except ImportError:
        raise SweepError(
            "executor='dask' needs dask.distributed: pip install 'stlverify[dask]'"
        ) from None
    client, owned = dask_client(scheduler, workers)
    pending: dict[str, tuple[Any, Run]] = {}
    futures = as_completed()
    token = uuid.uuid4().hex[:8]
    queue = iter(runs)

    def submit(count: int) -> None:
        for run in itertools.islice(queue, count):
            # readable task names on the dashboard, unique per sweep
            future = client.submit(_run_in_worker, run, memory_budget,
                                   key=f"stlverify-sweep-{token}-{run.key}")
            pending[future.key] = future, run
            futures.add(future)

    try:
        client.run(_warm_worker)
        slots = max(sum(client.nthreads().values()), 1)
        ready()  # the scheduler and its workers answered: only now the progress bar
        submit(max(_IN_FLIGHT_PER_SLOT * slots, 16))
        for future in futures:
            _, run = pending.pop(future.key)
            try:
                result = future.result()
            except SweepError:
                raise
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


# ---------------------------------------------------------------------------------------------
# The sweep


def _difference(foreign: Run, runs: list[Run]) -> str:
    """How a journal's run differs from the nearest run of this sweep, in a few words."""
    theirs = foreign.as_dict()
    best: list[str] | None = None
    for run in runs:
        ours = run.as_dict()
        differing = [name for name in theirs.keys() | ours.keys()
                     if name != "model" and theirs.get(name) != ours.get(name)]
        if best is None or len(differing) < len(best):
            best, nearest = differing, ours
    if not best:  # pragma: no cover - a run of this sweep has the journal run's key
        return f"run {foreign.key}"
    if best == ["seed"]:
        return f"run {foreign.key} has seed {foreign.seed}, which this sweep does not"
    order = [name for name in theirs if name in best] + [n for n in best if n not in theirs]
    parts = [f"{name} {theirs.get(name)!r} where this sweep has {nearest.get(name)!r}"
             for name in order[:3]]
    more = f" and {len(order) - 3} more" if len(order) > 3 else ""
    return f"run {foreign.key} has " + ", ".join(parts) + more


def run_sweep(
    runs: Iterable[Run],
    executor: str = "local",
    scheduler: Any = None,
    workers: int | None = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool = True,
    histogram: bool = False,
    append: bool = False,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> list[RunResult]:
    """Do independent runs in parallel, write each result as it finishes, and tabulate them.

    Parameters
    ----------
    runs : iterable of Run
        Distinct runs (:func:`~stlverify.sweep.runs.plan`,
        :func:`~stlverify.experiments.case_studies.figure_2b_runs`).
    executor : {"local", "dask", "serial"}
        ``"local"``: a :class:`concurrent.futures.ProcessPoolExecutor` whose processes come
        from multiprocessing's fork server, with stlverify preloaded there, and which end when
        the sweep ends, however it ends (even by SIGKILL); ``"dask"``: a ``dask.distributed``
        cluster (the ``dask`` extra); ``"serial"``: one after the other in this process.
        Every executor gives equal results.
    scheduler : str, Client or cluster, optional
        For ``"dask"``: a scheduler address ``scheme://host:port`` (``"tcp://host:8786"``;
        checked first, then connected to only if there is work, with a timeout of a few
        seconds), a ``distributed.Client`` (used as it is, not closed), or a cluster such as
        a ``LocalCluster``. None starts a ``LocalCluster`` of `workers` single-threaded
        worker processes for the sweep.
    workers : int, optional
        Worker processes of the local pool, or of the LocalCluster started when `scheduler`
        is None; ``os.cpu_count()`` by default. Ignored for a given cluster.
    out : path, optional
        Where to keep results: ``<out>.jsonl``, the journal, gets one JSON line per run as it
        finishes (flushed and fsync'd); at the end ``<out>.csv`` and ``<out>.json`` get the
        table, sorted by run key, each written atomically. A suffix ``.csv``, ``.json`` or
        ``.jsonl`` on `out` is dropped first; the folder must exist
        (:func:`~stlverify.sweep.journal.output_paths` checks every file before any work).
        Runs already in the journal are not done again.
    progress : bool
        A progress bar of runs on stderr; False silences it.
    histogram : bool
        Also draw Fig. 2b (:func:`~stlverify.sweep.tables.histogram_figure`) of this sweep's
        runs to ``<out>-histogram.png`` and ``.svg``.
    append : bool
        Whether the journal may hold runs that are not among `runs` (other parameters or
        other seeds). By default such a journal is refused, so that a sweep never mixes its
        results with another's unasked; with ``append=True`` this sweep's runs are added to
        it and the tables list every run in the journal.
    memory_budget : int
        Bytes each run may use for its product, learner tables and exact evaluation
        (:func:`~stlverify.sweep.runs.run_one`); 4 GiB by default.

    Returns
    -------
    list of RunResult
        One per run of `runs`, sorted by run key.

    Raises
    ------
    SweepError
        For bad arguments (a malformed scheduler address among them), two runs with one key,
        a journal that another sweep holds, whose complete lines do not parse, or that holds
        other runs without `append`; tables in `out` whose journal is gone; a scheduler that cannot be reached; or a run that fails
        in a worker (the results finished before it are kept in the journal).
    OutputError
        For an `out` whose files cannot be written (a folder, a device, a missing folder).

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

    A sweep of other runs into the same journal is refused unless told to append:

    >>> other = figure_2b_runs(runs=1, episodes=100)
    >>> run_sweep(other, executor="serial", out=folder / "sweep", progress=False)
    Traceback (most recent call last):
    ...
    stlverify.errors.SweepError: .../sweep.jsonl holds 4 runs that are not in this sweep ...
    >>> both = run_sweep(other, executor="serial", out=folder / "sweep", progress=False,
    ...                  append=True)
    >>> len(both), len((folder / "sweep.jsonl").read_text().splitlines())
    (2, 6)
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
    memory_budget = integer_argument(memory_budget, "memory_budget", 1)
    if scheduler is not None and executor != "dask":
        raise SweepError(f"scheduler: only executor='dask' takes one, got executor={executor!r}")
    if isinstance(scheduler, str):
        check_scheduler_address(scheduler)
    paths = output_paths(out, histogram=histogram) if out is not None else None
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
        foreign = [result.run for key, result in finished.items() if key not in by_key]
        if foreign and not append:
            raise SweepError(
                f"{paths.journal} holds {len(foreign)} run{'s' * (len(foreign) > 1)} that "
                f"{'are' if len(foreign) > 1 else 'is'} not in this sweep "
                f"({_difference(foreign[0], runs) if runs else 'this sweep has no runs'}); "
                "append to it on purpose (append=True, --append) or use another out"
            )
        if not finished and not append:
            tables = [path for path in (paths.csv, paths.json) if path.exists()] if paths else []
            if tables:  # written by a sweep whose journal is gone: not this sweep's to replace
                raise SweepError(
                    f"{tables[0]} exists but its journal {paths.journal} holds no run; move "
                    "the table away, or use another out"
                )
        results = {key: result for key, result in finished.items() if key in by_key}
        todo = [by_key[key] for key in sorted(by_key) if key not in results]

        def start_bar() -> None:
            # once the executor takes work: an unreachable scheduler fails without a bar
            nonlocal bar
            if progress and bar is None:
                from tqdm import tqdm

                bar = tqdm(total=len(by_key), initial=len(results), unit="run", desc="sweep",
                           file=sys.stderr)

        if not todo:
            start_bar()
        else:
            if executor == "serial":
                stream = _serial(todo, memory_budget, start_bar)
            elif executor == "local":
                stream = _local(todo, min(workers or os.cpu_count() or 1, len(todo)),
                                memory_budget, start_bar)
            else:
                stream = _dask(todo, scheduler, workers, memory_budget, start_bar)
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
        table = {**finished, **results}  # with append, every run in the journal
        write_tables(paths, [table[key] for key in sorted(table)])
        if histogram:
            from stlverify.plot import save

            save(histogram_figure(ordered), paths.histogram)
    return ordered
