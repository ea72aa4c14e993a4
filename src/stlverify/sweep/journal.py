"""The durable journal of a sweep: one JSON line per finished run, appended as results arrive.

``<out>.jsonl`` gets one self-describing line per finished run (its record and the layout's
version), written with one ``write`` on an ``O_APPEND`` descriptor and fsync'd before the next
result is taken: a sweep killed at any moment leaves whole lines and at most one cut-off last
line, which :meth:`Journal.load` drops. A second sweep cannot write the same journal at the same
time (a ``flock``). :func:`output_paths` names the files of an ``out`` and checks them, before
any work starts, with :func:`stlverify.files.output_file`; the tables beside the journal are
written atomically by :func:`stlverify.files.write_atomically`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Self

from stlverify.errors import SweepError
from stlverify.files import output_file
from stlverify.sweep.runs import RunResult

__all__ = ["SCHEMA", "Journal", "read_journal", "parse_line", "parse_tail", "OutputPaths",
           "output_paths"]

#: Version of the journal's record layout, written on every line.
SCHEMA = 1
_TABLE_SUFFIXES = (".csv", ".json", ".jsonl")


@dataclass(frozen=True)
class OutputPaths:
    """The files of a sweep's ``out``: the journal, the two tables, the histogram's stem."""

    journal: Path
    csv: Path
    json: Path
    histogram: Path


def output_paths(out: str | os.PathLike[str], option: str = "out",
                 histogram: bool = False) -> OutputPaths:
    """The files a sweep into `out` writes, each checked to be writable before any work starts.

    A suffix ``.csv``, ``.json`` or ``.jsonl`` on `out` is dropped first; the files are then
    ``<out>.jsonl``, ``<out>.csv``, ``<out>.json`` (and with `histogram`,
    ``<out>-histogram.png`` and ``.svg``), in a folder that must exist.

    Parameters
    ----------
    out : path
    option : str
        How the caller named `out` (``"--out"`` on the command line), for messages.
    histogram : bool
        Check the histogram's files too.

    Raises
    ------
    SweepError
        For another suffix.
    OutputError
        For an empty path, a folder, a device, a FIFO or a socket where a file goes, or a
        missing or unwritable folder (:func:`stlverify.files.output_file`).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> paths = output_paths(folder / "fig2b.csv")
    >>> [path.name for path in (paths.journal, paths.csv, paths.json)]
    ['fig2b.jsonl', 'fig2b.csv', 'fig2b.json']
    >>> output_paths(folder / "fig2b.txt")
    Traceback (most recent call last):
    ...
    stlverify.errors.SweepError: out: expected a path ending in .csv, .json, .jsonl or with ...
    """
    text = os.fspath(out) if isinstance(out, str | os.PathLike) else out
    if not isinstance(text, str):
        raise SweepError(f"{option}: expected a path, got {out!r}")
    path = Path(text)
    if text.strip() and not text.endswith(("/", os.sep)):
        if path.suffix.lower() in _TABLE_SUFFIXES:
            text = text[: -len(path.suffix)]
        elif path.suffix:
            raise SweepError(f"{option}: expected a path ending in .csv, .json, .jsonl or with "
                             f"no suffix, got {text!r}")
    suffixes = (".jsonl", ".csv", ".json") + (
        ("-histogram.png", "-histogram.svg") if histogram else ())
    output_file(text, option=option)  # the stem itself: not a folder, a device, a FIFO
    stem = output_file(text, option=option, suffixes=suffixes)
    return OutputPaths(stem.with_name(stem.name + ".jsonl"), stem.with_name(stem.name + ".csv"),
                       stem.with_name(stem.name + ".json"),
                       stem.with_name(stem.name + "-histogram"))


def _fsync_folder(folder: Path) -> None:
    """Make a new file's name in `folder` durable (the journal is appended, never renamed)."""
    try:
        handle = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms that cannot open folders
        return
    try:
        os.fsync(handle)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(handle)


class Journal:
    """An append-only JSONL file of results, locked against a second sweep writing it.

    Opening it takes an exclusive lock (``flock``, where the platform has it) for as long as it
    is open; :meth:`load` reads what is there and repairs a cut-off last line, :meth:`append`
    adds one durable line per result.

    Parameters
    ----------
    path : Path
        The ``.jsonl`` file; created if missing, in a folder that must exist.

    Raises
    ------
    SweepError
        If another sweep holds the journal open.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from stlverify.sweep.runs import Run, run_one
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "sweep.jsonl"
    >>> result = run_one(Run(spec="F[0,6] G[0,1] (x>4 & y>4)", initial=7, memory="fmdp",
    ...                      episodes=50, seed=0))
    >>> with Journal(path) as journal:
    ...     journal.load(), journal.append(result)
    ({}, None)
    >>> read_journal(path) == [result]
    True
    >>> with open(path, "ab") as stream:           # a sweep killed in the middle of a line
    ...     _ = stream.write(b'{"schema": 1, "key": "fm')
    >>> with Journal(path) as journal:
    ...     list(journal.load()) == [result.key]    # the cut-off line is dropped
    True
    >>> path.read_bytes().count(b"\\n"), path.read_bytes().endswith(b"\\n")
    (1, True)
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        created = not path.exists()
        self._handle = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
        try:
            self._lock()
        except BaseException:
            os.close(self._handle)
            raise
        if created:
            _fsync_folder(path.parent)

    def _lock(self) -> None:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return
        try:
            fcntl.flock(self._handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(
                f"{self.path}: another sweep is writing this journal; wait for it, or use "
                "another out"
            ) from None

    def load(self) -> dict[str, RunResult]:
        """The results written so far; a half-written last line is cut off the file."""
        results: dict[str, RunResult] = {}
        complete = 0  # bytes up to the end of the last whole line
        tail = b""
        with open(self.path, "rb") as stream:
            for number, line in enumerate(stream, start=1):
                if not line.endswith(b"\n"):
                    tail = line
                    break
                complete += len(line)
                if line.strip():
                    self._add(results, parse_line(line, f"{self.path}, line {number}"))
        if tail:
            result = parse_tail(tail)
            if result is None:
                os.truncate(self.path, complete)
            else:  # cut just before its newline: the record is whole
                self._add(results, result)
                os.write(self._handle, b"\n")
            os.fsync(self._handle)
        return results

    def _add(self, results: dict[str, RunResult], result: RunResult) -> None:
        known = results.setdefault(result.key, result)
        if known != result:
            raise SweepError(
                f"{self.path} holds two different results of run {result.key}: "
                f"{known.as_record()} and {result.as_record()}"
            )

    def append(self, result: RunResult) -> None:
        """Write one result as a line, and make it durable before returning."""
        record = {"schema": SCHEMA, **result.as_record()}
        line = (json.dumps(record, ensure_ascii=False, allow_nan=False) + "\n").encode()
        # one write on an O_APPEND descriptor: a kill leaves a whole line or a cut-off tail
        view = memoryview(line)
        while view:
            view = view[os.write(self._handle, view):]
        os.fsync(self._handle)

    def close(self) -> None:
        os.close(self._handle)  # releases the lock

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def parse_tail(tail: bytes) -> RunResult | None:
    """The record of a last line without its newline, or None if it was cut short."""
    try:
        return parse_line(tail, "the last line")
    except SweepError:
        return None


def parse_line(line: bytes, where: str) -> RunResult:
    """The result of one journal line; `where` (file and line) starts any error message."""
    try:
        record = json.loads(line)
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise SweepError(f"{where}: not a JSON record ({error})") from None
    if not isinstance(record, dict) or record.get("schema") != SCHEMA:
        raise SweepError(f"{where}: expected a result record of schema {SCHEMA}, got "
                         f"{str(record)[:80]!r}")
    try:
        return RunResult.from_record(record)
    except SweepError as error:
        raise SweepError(f"{where}: {error}") from None


def read_journal(path: str | os.PathLike[str]) -> list[RunResult]:
    """The results in a journal, in the file's order, without locking or repairing it.

    A half-written last line is skipped (not cut off: the file is only read).

    Raises
    ------
    SweepError
        For a whole line that is not a result record.
    """
    path = Path(path)
    results = []
    with open(path, "rb") as stream:
        for number, line in enumerate(stream, start=1):
            if not line.endswith(b"\n"):
                result = parse_tail(line)
                results += [] if result is None else [result]
            elif line.strip():
                results.append(parse_line(line, f"{path}, line {number}"))
    return results
