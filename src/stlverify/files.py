"""Output paths: checked before any work starts, then written atomically.

Every command that writes follows one convention (``docs/cli.md``, "Output paths"):

- an empty path is refused;
- a path that names a device, a FIFO, a socket, or a folder where a file is expected (also
  any path ending in ``/``) is refused, and nothing there is touched;
- a symbolic link is followed, and its target is written atomically;
- an existing regular file is replaced atomically; a missing file is created;
- the folder a file goes in must exist and be writable; an output *folder* may be missing (it
  is created) but its parent must exist.

A reader sees the old file or the new one, never half of one, and an interrupted write leaves
no stray file behind.

Examples
--------
>>> import pathlib, tempfile
>>> target = pathlib.Path(tempfile.mkdtemp()) / "table.md"
>>> write_atomically(target, "| a |\\n")
>>> target.read_text()
'| a |\\n'
>>> output_file("/dev/null")
Traceback (most recent call last):
    ...
stlverify.errors.OutputError: --out: /dev/null is a character device, not a regular file; refusing to replace it
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import BinaryIO

from stlverify.errors import OutputError

__all__ = ["write_atomically", "output_file", "output_folder"]

_KINDS = (
    (stat.S_ISREG, "a regular file"),
    (stat.S_ISDIR, "a folder"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"  # pragma: no cover - door files and the like


def _text(path: str | os.PathLike[str], option: str) -> str:
    text = os.fspath(path)
    if not isinstance(text, str):
        raise OutputError(f"{option}: expected a path, got {path!r}")
    if not text.strip():
        raise OutputError(f"{option}: expected a path, got an empty value")
    if "\0" in text:
        raise OutputError(f"{option}: the path {text!r} contains a NUL character")
    return text


def _check_writable_folder(folder: Path, option: str, shown: str) -> None:
    try:
        mode = folder.stat().st_mode
    except FileNotFoundError:
        raise OutputError(f"{option}: folder {shown} does not exist") from None
    except OSError as error:
        raise OutputError(f"{option}: cannot use folder {shown}: {error.strerror}") from None
    if not stat.S_ISDIR(mode):
        raise OutputError(f"{option}: {shown} is {_kind(mode)}, not a folder")
    probe = folder / f".stlverify-probe-{secrets.token_hex(6)}"
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    except OSError as error:
        raise OutputError(
            f"{option}: cannot write in folder {shown}: {error.strerror or error}"
        ) from None
    probe.unlink(missing_ok=True)


def output_file(
    path: str | os.PathLike[str], option: str = "--out", suffixes: Sequence[str] = ("",)
) -> Path:
    """Check that `path` may be written as a regular file, before any work starts.

    Parameters
    ----------
    path : str or path-like
        The output path as the user gave it.
    option : str
        How the user named it (a flag or a parameter), for the message.
    suffixes : sequence of str
        The files actually written are ``path + suffix`` for each suffix (PRISM's ``.tra``,
        ``.sta``, ``.lab``); each is checked.

    Returns
    -------
    Path
        `path` with symbolic links resolved: the file to write (for several suffixes, the
        resolved prefix).

    Raises
    ------
    OutputError
        For an empty path, a path ending in a separator, a folder, a device, a FIFO or a socket,
        a missing or unwritable parent folder. Nothing is written.
    """
    text = _text(path, option)
    if text.endswith(("/", os.sep)) or Path(text).name in ("", ".", ".."):
        raise OutputError(f"{option}: {text!r} names a folder; expected a file path")
    prefix = Path(text)
    for suffix in suffixes:
        candidate = Path(text + suffix)
        target = Path(os.path.realpath(candidate))
        try:
            mode = target.stat().st_mode
        except FileNotFoundError:
            pass
        except OSError as error:
            raise OutputError(f"{option}: cannot use {candidate}: {error.strerror}") from None
        else:
            if not stat.S_ISREG(mode):
                raise OutputError(
                    f"{option}: {candidate} is {_kind(mode)}, not a regular file; "
                    "refusing to replace it"
                )
        _check_writable_folder(target.parent, option, str(candidate.parent or "."))
    if suffixes == ("",):
        return Path(os.path.realpath(prefix))
    return prefix.parent.resolve() / prefix.name


def output_folder(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """Check that `path` may be used as an output folder; it may be missing (then it is made).

    Returns
    -------
    Path
        The folder with symbolic links resolved.

    Raises
    ------
    OutputError
        For an empty path, something that exists and is not a folder, a missing parent, or a
        folder that cannot be written. Nothing is created.
    """
    text = _text(path, option)
    folder = Path(os.path.realpath(text))
    try:
        mode = folder.stat().st_mode
    except FileNotFoundError:
        _check_writable_folder(folder.parent, option, str(Path(text).parent))
        return folder
    except OSError as error:
        raise OutputError(f"{option}: cannot use {text}: {error.strerror}") from None
    if not stat.S_ISDIR(mode):
        raise OutputError(f"{option}: {text} exists and is {_kind(mode)}, not a folder")
    _check_writable_folder(folder, option, text)
    return folder


def write_atomically(
    path: str | os.PathLike[str], content: str | bytes | Callable[[BinaryIO], None]
) -> None:
    """Write `content` (text, bytes, or a function writing to a binary stream) to `path`.

    A symbolic link is followed: its target is what gets replaced. The temporary file is
    created with ``O_EXCL`` beside the target (so never someone else's file, and on the same
    file system) with mode 0o666, so the umask decides the permissions as for any new file; it
    is fsync'd, then renamed over the target with :func:`os.replace`, and the folder is
    fsync'd so that the rename survives a crash.

    Raises
    ------
    OutputError
        If `path` names anything but a regular file or a missing one (a device, a FIFO, a
        socket, a folder): it is left as it is.
    OSError
        If the folder is missing or not writable; the target is then untouched.
    """
    target = Path(os.path.realpath(path))
    try:
        mode = target.stat().st_mode
    except FileNotFoundError:
        pass
    else:
        if not stat.S_ISREG(mode):
            raise OutputError(
                f"{os.fspath(path)} is {_kind(mode)}, not a regular file; refusing to replace it"
            )
    for _ in range(100):
        temporary = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        try:
            descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            break
        except FileExistsError:  # pragma: no cover - a 48-bit collision
            continue
    else:  # pragma: no cover
        raise FileExistsError(f"cannot create a temporary file next to {target}")
    try:
        with os.fdopen(descriptor, "wb") as stream:
            if isinstance(content, str):
                stream.write(content.encode("utf-8"))
            elif isinstance(content, bytes):
                stream.write(content)
            else:
                content(stream)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    _fsync_folder(target.parent)


def _fsync_folder(folder: Path) -> None:
    """Make a rename in `folder` durable; a no-op where folders cannot be opened."""
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without O_RDONLY folders
        return
    try:
        os.fsync(descriptor)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(descriptor)
