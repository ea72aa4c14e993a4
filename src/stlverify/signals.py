"""Traces: a CSV file of sampled signals, read into the mapping STL's semantics evaluates.

A trace file has a header of variable names, then one row of numbers per time step; a column
named ``time`` is optional (``docs/cli.md``, "Input files"). The file is read whole through
:mod:`stlverify.inputs`, so it is bounded in size like every other input. ``stlverify
monitor --signal FILE.csv`` reads its trace with :func:`read_signal_csv`.
"""

from __future__ import annotations

import csv
import math
import os
from typing import TYPE_CHECKING

from stlverify.errors import SignalError

if TYPE_CHECKING:
    import numpy as np

__all__ = ["MAX_SIGNAL_COLUMNS", "read_signal_csv"]


#: Widest trace accepted, in columns: a formula reads a handful of variables.
MAX_SIGNAL_COLUMNS = 10_000


def read_signal_csv(
    path: str | os.PathLike[str], *, max_input_size: int | None = None
) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Read a trace: a header of variable names, then one row of numbers per time step.

    A column named ``time`` is optional; when present it must increase by the same step
    throughout and is returned separately (time bounds in formulas count steps, not seconds).
    The file is UTF-8 (a byte-order mark is dropped), read through :mod:`stlverify.inputs`.

    Parameters
    ----------
    path : str or path-like
        The CSV file, or a pipe.
    max_input_size : int, optional
        Largest file accepted, in bytes (default
        :data:`~stlverify.inputs.DEFAULT_MAX_INPUT_SIZE`).

    Returns
    -------
    signal : dict of str to ndarray
        Variable name -> values, shape ``(N,)``.
    time : ndarray or None
        The ``time`` column, shape ``(N,)``, if the file has one.

    Raises
    ------
    SignalError
        For a missing, unreadable or too large file, a device, a bad header or one of more than
        :data:`MAX_SIGNAL_COLUMNS` columns, a ragged or non-numeric row, no rows, or a time
        column that does not increase evenly; the message names the line.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from stlverify.stl.parse import parse
    >>> from stlverify.stl.semantics import robustness
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "trace.csv"
    >>> _ = path.write_text("time,x\\n0,0.5\\n1,2.0\\n2,1.5\\n")
    >>> signal, time = read_signal_csv(path)
    >>> signal["x"].tolist(), time.tolist()
    ([0.5, 2.0, 1.5], [0.0, 1.0, 2.0])
    >>> robustness(parse("F[0,2] x > 1"), signal)
    1.0
    >>> _ = path.write_text("x\\n1\\nfast\\n")
    >>> read_signal_csv(path)
    Traceback (most recent call last):
        ...
    stlverify.errors.SignalError: ...trace.csv: line 3, column 'x': expected a number, got 'fast'
    """
    import io
    import warnings
    from collections import Counter

    import numpy as np

    from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE, read_text

    text = read_text(
        path, what="trace", error=SignalError,
        max_input_size=DEFAULT_MAX_INPUT_SIZE if max_input_size is None else max_input_size,
    )
    stream = io.StringIO(text, newline="")
    reader = csv.reader(stream)
    try:
        header = next((row for row in reader if any(cell.strip() for cell in row)), None)
    except csv.Error as error:
        raise SignalError(f"{path}: line {reader.line_num}: cannot read the trace: {error}") from None
    if header is None:
        raise SignalError(f"{path}: empty file, expected a header of variable names")
    header_line = reader.line_num
    if len(header) > MAX_SIGNAL_COLUMNS:
        raise SignalError(
            f"{path}: line {header_line}: the header has {len(header)} columns; expected at "
            f"most {MAX_SIGNAL_COLUMNS}"
        )
    header = [name.strip() for name in header]
    for column, name in enumerate(header, start=1):
        if not name:
            raise SignalError(f"{path}: line {header_line}: column {column} has no name")
        try:
            float(name)
        except ValueError:
            pass
        else:
            raise SignalError(
                f"{path}: line {header_line}: expected a header of variable names, got the "
                f"number {name!r}"
            )
    duplicates = sorted(name for name, count in Counter(header).items() if count > 1)
    if duplicates:
        raise SignalError(f"{path}: line {header_line}: duplicate column {duplicates[0]!r}")
    body = text[stream.tell():]
    values = None
    if body.strip():
        # the fast path reads plain numbers in C; anything else (quotes, blanks, a bad cell)
        # goes to the reader below, which accepts what float() accepts and names the line
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                values = np.loadtxt(
                    io.StringIO(body), delimiter=",", comments=None, dtype=np.float64, ndmin=2
                )
        except ValueError:
            values = None
        if values is not None and (
            values.shape[1] != len(header) or not np.isfinite(values).all()
        ):
            values = None
        if values is None:
            values = _signal_rows(path, reader, header)
    if values is None or not len(values):
        raise SignalError(f"{path}: no samples after the header")
    signal = {name: values[:, column] for column, name in enumerate(header)}
    time = signal.pop("time", None)
    if time is not None and len(time) > 1:
        steps = np.diff(time)
        if not np.all(steps > 0):
            line = int(np.argmax(steps <= 0)) + header_line + 2
            raise SignalError(f"{path}: line {line}: the time column must increase")
        if not np.allclose(steps, steps[0], rtol=1e-6, atol=1e-12):
            line = int(np.argmax(~np.isclose(steps, steps[0], rtol=1e-6, atol=1e-12)))
            raise SignalError(
                f"{path}: line {line + header_line + 2}: the time column must have a constant "
                f"step (first step {steps[0]:g})"
            )
    if not signal:
        raise SignalError(f"{path}: no variable columns besides 'time'")
    return signal, time


def _signal_rows(path: str, reader, header: list[str]) -> np.ndarray:
    """The rows after the header, cell by cell: what the fast path of read_signal_csv refused."""
    import numpy as np

    rows: list[list[float]] = []
    try:
        for row in reader:
            if not any(cell.strip() for cell in row):
                continue
            line = reader.line_num
            if len(row) != len(header):
                raise SignalError(
                    f"{path}: line {line}: expected {len(header)} values, got {len(row)}"
                )
            numbers = []
            for column, cell in enumerate(row):
                try:
                    value = float(cell)
                except ValueError:
                    raise SignalError(
                        f"{path}: line {line}, column {header[column]!r}: expected a number, "
                        f"got {cell.strip()[:40]!r}"
                    ) from None
                if not math.isfinite(value):
                    raise SignalError(
                        f"{path}: line {line}, column {header[column]!r}: expected a finite "
                        f"number, got {cell.strip()[:40]!r}"
                    )
                numbers.append(value)
            rows.append(numbers)
    except csv.Error as error:
        raise SignalError(f"{path}: line {reader.line_num}: cannot read the trace: {error}") from None
    return np.array(rows, dtype=np.float64).reshape(len(rows), len(header))
