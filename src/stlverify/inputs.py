"""Input files: read whole, bounded in size, never blocking on a device or an idle FIFO.

Every file stlverify reads — model files, traces, DRN files — goes through :func:`read_bytes`
or :func:`read_text`, so one rule holds for all of them (``docs/cli.md``, "Input files"):

- a regular file larger than the limit is refused before a byte of it is read;
- a pipe or FIFO (``/dev/stdin`` in a pipeline, ``<(...)`` in a shell) is read up to the
  limit and refused beyond it; a FIFO nobody writes to reads as empty instead of blocking;
- a device (``/dev/zero``, a terminal), a folder or a socket is refused without reading;
- text is UTF-8, and a leading byte-order mark is dropped.

The limit is :data:`DEFAULT_MAX_INPUT_SIZE` unless the caller passes another
(``max_input_size=`` in the library, ``--max-input-size`` on the command line).

Examples
--------
>>> import pathlib, tempfile
>>> from stlverify.errors import SignalError
>>> path = pathlib.Path(tempfile.mkdtemp()) / "trace.csv"
>>> _ = path.write_bytes(b"\\xef\\xbb\\xbfx\\n1\\n")
>>> read_text(path, what="trace", error=SignalError)
'x\\n1\\n'
>>> read_text(path, what="trace", error=SignalError, max_input_size=4)
Traceback (most recent call last):
    ...
stlverify.errors.SignalError: trace ...trace.csv is 7 B, over the input size limit of 4 B (raise it with --max-input-size, or max_input_size= in Python)
>>> read_text("/dev/zero", what="trace", error=SignalError)
Traceback (most recent call last):
    ...
stlverify.errors.SignalError: cannot read trace /dev/zero: it is a character device, not a regular file or a pipe
"""

from __future__ import annotations

import errno
import os
import stat

from stlverify.errors import StlVerifyError, format_bytes

__all__ = ["DEFAULT_MAX_INPUT_SIZE", "MAX_NUMBER_LENGTH", "read_bytes", "read_text"]

#: Default largest input file, in bytes (256 MiB): far beyond any hand-made model or trace,
#: small enough that parsing it stays within the default 4 GiB memory budget.
DEFAULT_MAX_INPUT_SIZE = 256 * 2**20

#: The longest number text accepted in any input (a model file, a formula): 17 significant
#: digits identify a double, no state index or time bound has hundreds of digits, and Python
#: refuses to convert integers of over 4300.
MAX_NUMBER_LENGTH = 400

_CHUNK = 2**20

_REFUSED = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _too_large(what: str, shown: str, limit: int, size: int | None = None) -> str:
    """The message for an input over the limit; `size` is None for a pipe (size unknown)."""
    over = f"over the input size limit of {format_bytes(limit)}"
    measured = over if size is None else f"{format_bytes(size)}, {over}"
    return (
        f"{what} {shown} is {measured} "
        "(raise it with --max-input-size, or max_input_size= in Python)"
    )


def read_bytes(
    path: str | os.PathLike[str],
    *,
    what: str,
    error: type[StlVerifyError],
    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
) -> bytes:
    """The whole content of `path`, refused past `max_input_size` bytes.

    Parameters
    ----------
    path : str or path-like
        A regular file, or a pipe or FIFO.
    what : str
        What the file is, for messages (``"model file"``, ``"trace"``).
    error : type
        The exception to raise, a subclass of :class:`~stlverify.errors.StlVerifyError`
        (:class:`~stlverify.errors.ModelError` for models, ...).
    max_input_size : int
        The largest accepted size in bytes, at least 1.

    Returns
    -------
    bytes

    Raises
    ------
    error
        For a missing or unreadable file, a device, a folder or a socket (nothing is read), a
        regular file larger than the limit (nothing is read), or a pipe that delivers more.
    """
    if isinstance(max_input_size, bool) or not isinstance(max_input_size, int) or (
        max_input_size < 1
    ):
        raise error(f"max_input_size: expected a positive number of bytes, got {max_input_size!r}")
    shown = os.fspath(path)
    try:
        # O_NONBLOCK: opening a FIFO nobody writes to must not wait for a writer
        descriptor = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as failure:
        raise error(f"cannot read {what} {shown}: {failure.strerror or failure}") from None
    try:
        mode = os.fstat(descriptor)
        if stat.S_ISDIR(mode.st_mode):
            raise error(f"cannot read {what} {shown}: {os.strerror(errno.EISDIR)}")
        for test, kind in _REFUSED:
            if test(mode.st_mode):
                raise error(
                    f"cannot read {what} {shown}: it is {kind}, not a regular file or a pipe"
                )
        if stat.S_ISREG(mode.st_mode) and mode.st_size > max_input_size:
            raise error(_too_large(what, shown, max_input_size, mode.st_size))
        os.set_blocking(descriptor, True)  # a pipe with a writer is waited for, as by cat
        chunks: list[bytes] = []
        total = 0
        while True:
            chunk = os.read(descriptor, min(_CHUNK, max_input_size + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_input_size:
                raise error(_too_large(what, shown, max_input_size))
    except OSError as failure:
        raise error(f"cannot read {what} {shown}: {failure.strerror or failure}") from None
    finally:
        os.close(descriptor)
    return b"".join(chunks)


def read_text(
    path: str | os.PathLike[str],
    *,
    what: str,
    error: type[StlVerifyError],
    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
) -> str:
    """The whole of `path` as UTF-8 text without a leading byte-order mark; see :func:`read_bytes`.

    Raises
    ------
    error
        As :func:`read_bytes`, and for bytes that are not UTF-8 (naming the first bad byte).
    """
    content = read_bytes(path, what=what, error=error, max_input_size=max_input_size)
    try:
        return content.decode("utf-8-sig")
    except UnicodeDecodeError as failure:
        raise error(
            f"{os.fspath(path)}: not UTF-8 text (byte {failure.start})"
        ) from None
