"""The ``stlverify`` command.

Each subcommand prints a short human-readable report, or with ``--json`` one JSON object on
stdout. A user error (bad specification, model or trace, missing file) prints one line on
stderr and exits with status 2, never a traceback (``docs/semantics.md``, "Command-line
contract"; ``docs/cli.md`` for the conventions below).

Conventions shared by every subcommand: flags are never abbreviated and never given twice;
values may be negative numbers (``--beta -1`` reaches the check of β, not the parser);
``--out`` is checked before any work starts (:mod:`stlverify.files`); every input file is
read through :mod:`stlverify.inputs`, bounded by ``--max-input-size``; every product is built
within ``--memory-budget``. The arguments and checks behind them are in
:mod:`stlverify.cli.common`.

Each subcommand is one module of this package with three functions: ``add(commands)`` adds
its parser to the subparsers and returns it, ``run(args)`` does the work and returns the
result as a JSON-ready dict, ``render(result)`` is the human-readable report. A new
subcommand is a new module and one line in :data:`SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence

from stlverify import __version__
from stlverify.cli import (
    abstract,
    bound,
    certify,
    evaluate,
    export,
    learn,
    monitor,
    reproduce,
    simulate,
    solve,
    sweep,
    test,
)
from stlverify.cli.common import Parser, finite
from stlverify.errors import ParseError, SizeError, StlVerifyError, UsageError

__all__ = ["SUBCOMMANDS", "build_parser", "main"]

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_USAGE = 2

#: The subcommand modules, in the order ``stlverify --help`` lists them.
SUBCOMMANDS = (reproduce, solve, learn, bound, sweep, monitor, export, evaluate, certify, test,
               abstract, simulate)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of the ``stlverify`` command.

    With `only` (a subcommand's name) the parser has that subcommand alone: what :func:`main`
    builds for a command line naming it, sparing the other parsers' construction (about
    15 ms, before a PRISM model's builder starts); it parses that subcommand's arguments as
    the whole parser does.
    """
    parser = Parser(
        prog="stlverify",
        description="Verify and learn Signal Temporal Logic objectives on Markov decision "
        "processes.",
    )
    parser.add_argument("--version", action="version", version=f"stlverify {__version__}")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND", parser_class=Parser)
    for subcommand in SUBCOMMANDS:
        if only is not None and _name(subcommand) != only:
            continue
        # looked up on each build, so that a test may replace a module's run
        subcommand.add(commands).set_defaults(run=subcommand.run, render=subcommand.render)
    return parser


def _name(subcommand) -> str:
    """A subcommand module's command name (its module's own name)."""
    return subcommand.__name__.rpartition(".")[2]


def _one_line(error: BaseException) -> str:
    text = error.one_line() if isinstance(error, ParseError) else str(error)
    return " ".join(text.split())


#: Advice in library messages that names a keyword argument, and the flag that does the same;
#: where the subcommand has no such flag, the advice is dropped rather than left pointing at
#: nothing.
_HINTS = (
    ("dt", "; pass dt= to convert real times to steps", "; pass --dt to convert real times to steps"),
    ("reward", "use reward='count'", "use --reward count"),
    ("max_input_size", ", or max_input_size= in Python", ""),
)


def _for_the_command_line(text: str, error: BaseException, args: argparse.Namespace | None) -> str:
    """`text` with library advice turned into the subcommand's flags (see _HINTS)."""
    for dest, library, flag in _HINTS:
        if library in text:
            text = text.replace(library, flag if hasattr(args, dest) else "")
    if isinstance(error, SizeError) and hasattr(args, "memory_budget"):
        text += " (raise it with --memory-budget)"
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 1 internal error)."""
    args = None
    try:
        words = list(sys.argv[1:] if argv is None else argv)
        named = words[0] if words and words[0] in {_name(c) for c in SUBCOMMANDS} else None
        args = build_parser(only=named).parse_args(words)
        if not hasattr(args, "run"):
            raise UsageError("expected a command (see stlverify --help)")
        result = args.run(args)
        text = (
            json.dumps(finite(result), allow_nan=False) if args.json else args.render(result)
        )
    except StlVerifyError as error:
        message = _for_the_command_line(_one_line(error), error, args)
        print(f"stlverify: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except (MemoryError, RecursionError, OverflowError) as error:
        # a last line of defence: sizes are checked before allocating where they can be
        print(
            f"stlverify: error: the input is too large to handle here "
            f"({type(error).__name__}: {_one_line(error) or 'no detail'})",
            file=sys.stderr,
        )
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("stlverify: interrupted", file=sys.stderr)
        return 130
    except Exception as error:  # a bug, not a user mistake: say so in one line
        if os.environ.get("STLVERIFY_DEBUG"):
            raise
        print(
            f"stlverify: internal error: {type(error).__name__}: {_one_line(error)} "
            "(set STLVERIFY_DEBUG=1 for the traceback, and please report it)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader went away (e.g. `| head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return EXIT_OK
