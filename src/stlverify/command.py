"""The ``stlverify`` script: :func:`stlverify.cli.main`, Storm's builder started first.

A command line naming a PRISM or JANI model (``--prism``, ``--jani``) forks Storm's builder
before anything else is imported (:func:`stlverify.mdp.builder.start`), so that stormpy loads
while the command line is read; everything else is :func:`stlverify.cli.main`'s, but the
exit, which skips the interpreter's teardown where no other thread is left (:func:`_leave`).
``python -m stlverify.cli`` runs the same command without the early start.

Examples
--------
>>> import sys
>>> saved, sys.argv = sys.argv, ["stlverify", "--version"]
>>> try:
...     main()
... except SystemExit as stop:
...     print("exit status", stop.code)
... finally:
...     sys.argv = saved
stlverify 0.1.0
exit status 0
"""

from __future__ import annotations

import atexit
import sys

__all__ = ["main"]


def main() -> int:
    """Run the ``stlverify`` command on ``sys.argv``; its exit status.

    A command that ends with no thread but the main one leaves without the interpreter's
    teardown (:func:`_leave`)."""
    if any(argument in ("--prism", "--jani") or argument.startswith(("--prism=", "--jani="))
           for argument in sys.argv[1:]):
        from stlverify.mdp.builder import start

        start(_serve)
    from stlverify.cli import main as command

    status = command()
    _leave(status)
    return status


def _serve(job: dict, receive: int) -> int:
    """The early builder's work, in its process: the loader's own code, imported there."""
    from stlverify.mdp.prism import serve_early_job

    return serve_early_job(job, receive)


def _leave(status: int) -> None:
    """Exit with `status` now: the exit handlers run and the output is flushed, but the
    interpreter does not tear its modules and objects down one by one, which takes a solve
    of a large model 20-30 ms after its answer is printed. Only where the main thread is the
    only one left (another would be joined first) and the exit handlers can be run."""
    import os
    import threading

    run_handlers = getattr(atexit, "_run_exitfuncs", None)
    if threading.active_count() != 1 or run_handlers is None:
        return
    run_handlers()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more to say there
            pass
    os._exit(status)
