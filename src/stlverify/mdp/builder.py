"""Storm's builder started with the command: a child that imports stormpy while the arguments
are read.

Importing stormpy takes a fresh process about 0.1 s, as long as a small model's whole build.
:func:`load_prism` and :func:`load_jani` build in a child process anyway (under the memory
budget and the timeout, :func:`~stlverify.mdp.prism.build_limits`); the ``stlverify`` script
forks that child as its first step (:func:`start`), before it imports the command line, when
its arguments name ``--prism`` or ``--jani``. The child imports stormpy and waits for its job,
which the first load sends as data (the model's file, its constants, the build's options);
what that load would have done in a child forked then, this one does (the same code:
:func:`stlverify.mdp.prism.serve_early_job`). A command that never loads the model closes the pipe by
exiting, and the child exits too.

Nothing here imports more than the standard library's ``os`` and ``json``: the fork comes
before anything else is loaded.

Examples
--------
>>> import pathlib, tempfile
>>> from stlverify.mdp.prism import load_prism, serve_early_job
>>> coin = pathlib.Path(tempfile.mkdtemp()) / "coin.prism"
>>> _ = coin.write_text("dtmc module coin x : [0..1] init 0; "
...                     "[] x = 0 -> 0.5 : (x' = 1) + 0.5 : true; endmodule")
>>> start(serve_early_job)       # the child imports stormpy meanwhile
>>> load_prism(coin).n_states    # the first load builds there
2
>>> take() is None               # and took it
True
"""

from __future__ import annotations

import json
import os

__all__ = ["EarlyBuilder", "start", "take"]


class EarlyBuilder:
    """The child :func:`start` forked: its pid, the write end of its job pipe, and the read
    end of a pipe that reaches end of file when it exits. (Not a dataclass: that module
    imports ``inspect``, 10-20 ms before the fork.)"""

    __slots__ = ("pid", "job", "done")

    def __init__(self, pid: int, job: int, done: int) -> None:
        self.pid, self.job, self.done = pid, job, done

    def send(self, message: dict) -> None:
        """The job, framed by its length (the same pipe carries the signals after it)."""
        data = json.dumps(message).encode("utf-8")
        data = len(data).to_bytes(8, "little") + data
        while data:
            data = data[os.write(self.job, data):]


_started: EarlyBuilder | None = None


def start(serve) -> None:
    """Fork the builder child now (where ``fork`` exists; once). The child reads nothing from
    the terminal and writes nothing to it.

    Parameters
    ----------
    serve : callable
        ``serve(job, receive)``, run in the child with the job the first load sends and the
        read end of the pipe the signals follow on; its exit status
        (:func:`stlverify.mdp.prism.serve_early_job`, passed in by the script, so that this
        module imports nothing of stlverify's).
    """
    global _started
    if _started is not None or not hasattr(os, "fork"):
        return
    job_read, job_write = os.pipe()
    done_read, done_write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns
        status = 3
        try:
            os.close(job_write)
            os.close(done_read)
            quiet = os.open(os.devnull, os.O_RDWR)
            for fd in (0, 1, 2):  # a shell pipeline's end is not held open by the child
                os.dup2(quiet, fd)
            try:
                import stormpy  # noqa: F401
            except ImportError:
                pass
            message = _read_job(job_read)
            if message is None:  # the command loaded no model
                status = 0
            else:
                status = serve(message, job_read)
        finally:
            os._exit(status)
    os.close(job_read)
    os.close(done_write)
    _started = EarlyBuilder(pid, job_write, done_read)


def take() -> EarlyBuilder | None:
    """The child :func:`start` forked, for the first load that asks (None afterwards, or if
    none was started)."""
    global _started
    early, _started = _started, None
    return early


def _read_job(end: int) -> dict | None:
    """The framed job from the command, or None at end of file before one came."""
    head = _read_exactly(end, 8)
    if head is None:
        return None
    body = _read_exactly(end, int.from_bytes(head, "little"))
    return None if body is None else json.loads(body.decode("utf-8"))


def _read_exactly(end: int, size: int) -> bytes | None:
    data = b""
    while len(data) < size:
        chunk = os.read(end, size - len(data))
        if not chunk:
            return None
        data += chunk
    return data
