"""The ``stlverify`` script: :func:`stlverify.cli.main`, Storm's builder started first.

A command line naming a PRISM or JANI model (``--prism``, ``--jani``) forks Storm's builder
before anything else is imported (:func:`stlverify.mdp.builder.start`), so that stormpy loads
while the command line is read; everything else is :func:`stlverify.cli.main`'s.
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

import sys

__all__ = ["main"]


def main() -> int:
    """Run the ``stlverify`` command on ``sys.argv``; its exit status."""
    if any(argument in ("--prism", "--jani") or argument.startswith(("--prism=", "--jani="))
           for argument in sys.argv[1:]):
        from stlverify.mdp.builder import start

        start()
    from stlverify.cli import main as command

    return command()
