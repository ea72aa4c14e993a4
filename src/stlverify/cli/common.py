"""What the subcommands share: the parser, the byte-count, limit and model arguments, checks.

Every subcommand module of :mod:`stlverify.cli` builds its flags from these, so that the
conventions of ``docs/cli.md`` hold for all of them: flags never abbreviated nor given twice,
values that may start with a minus, ``--max-input-size`` and ``--memory-budget`` read the same
way, the model named by ``--grid``, ``--model``, ``--prism`` or ``--jani`` loaded in one place,
and a flag's bad number refused by name before any work starts.
"""

from __future__ import annotations

import argparse
import math
import re
from typing import Any, NoReturn

from stlverify.errors import UsageError

__all__ = [
    "Parser",
    "add_build_timeout",
    "add_limits",
    "add_model_arguments",
    "byte_count",
    "check_open_unit",
    "check_range",
    "finite",
    "initial_state",
    "load_world",
    "memory_budget",
    "parse_spec",
    "formula_of",
]


class _Once(argparse.Action):
    """Store a flag's value, refusing the flag a second time instead of letting the last win."""

    def __init__(self, option_strings, dest, nargs=None, const=None, **kwargs) -> None:
        self._flag = nargs == 0
        super().__init__(option_strings, dest, nargs=nargs, const=const, **kwargs)
        self._seen_in: argparse.Namespace | None = None

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        if self._seen_in is namespace:
            raise argparse.ArgumentError(self, "given more than once")
        self._seen_in = namespace
        setattr(namespace, self.dest, self.const if self._flag else values)


class _OnceTrue(_Once):
    """``store_true`` that refuses a repeated flag."""

    def __init__(self, option_strings, dest, default=False, **kwargs) -> None:
        super().__init__(option_strings, dest, nargs=0, const=True, default=default, **kwargs)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2.

    No abbreviated flags, no repeated flags, and a word such as ``-1``, ``-1e-3``, ``-.5``,
    ``-1,2``, ``-inf`` or ``-x>1`` is a value, not an unknown option.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self.register("action", None, _Once)
        self.register("action", "store", _Once)
        self.register("action", "store_true", _OnceTrue)
        # argparse takes only -N and -N.N for values; every flag of ours but -h starts with
        # "--", so any other word starting with one "-" is a value: -1e-3, -.5, -1,2, -inf,
        # and a formula such as -x>1 (a one-letter -o stays a flag, should one be added)
        self._negative_number_matcher = re.compile(r"^-(?:[^-A-Za-z]|[A-Za-z].)")

    def parse_known_args(self, args=None, namespace=None):
        parsed, extras = super().parse_known_args(args, namespace)
        if extras and " " in self.prog:  # a subcommand names its own unknown flags
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return parsed, extras

    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{message} (see {self.prog} --help)")


_UNITS = {
    "": 1, "b": 1,
    "kb": 10**3, "mb": 10**6, "gb": 10**9, "tb": 10**12,
    "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40,
}


def byte_count(text: str) -> int:
    """A positive number of bytes: ``4294967296``, ``4e9``, ``4GiB``, ``500MB``, ``1.5 GiB``."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", text)
    unit = match.group(2).lower() if match else ""
    if match is None or unit not in _UNITS or len(match.group(1)) > 30:
        raise argparse.ArgumentTypeError(
            f"expected a number of bytes such as 4GiB, 500MB or 1000000, got {text!r}"
        )
    value = float(match.group(1)) * _UNITS[unit]
    if not 1 <= value < 2**63:
        raise argparse.ArgumentTypeError(
            f"expected a number of bytes from 1 to 2^63 - 1, got {text!r}"
        )
    return int(value)


def memory_budget(args: argparse.Namespace) -> dict[str, int]:
    """``memory_budget=`` for the library calls: the flag's value, or the library's default."""
    budget = getattr(args, "memory_budget", None)
    return {} if budget is None else {"memory_budget": budget}


def add_limits(command: argparse.ArgumentParser, products: bool = True) -> None:
    """--max-input-size on a subcommand that reads files; --memory-budget if it builds products."""
    from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE

    command.add_argument(
        "--max-input-size", type=byte_count, default=DEFAULT_MAX_INPUT_SIZE, metavar="BYTES",
        help="largest input file read, e.g. 1GiB (default 256MiB)",
    )
    if products:
        command.add_argument(
            "--memory-budget", type=byte_count, default=None, metavar="BYTES",
            help="memory a product may take, e.g. 8GiB or 500MB (default 4GiB); larger "
            "products are refused before they are built",
        )


def parse_spec(text: str, dt: float | None = None):
    """The formula `text` (``--spec``), parsed; `dt` converts real-time bounds to steps."""
    from stlverify.stl.parse import parse

    return parse(text, dt=dt)


def formula_of(args: argparse.Namespace, directions: tuple[str, ...] = ("max", "min")):
    """The formula of ``--spec`` or ``--property``, and the property's direction (None for --spec).

    A ``--property`` (Storm's ``Pmax=? [F<=k "goal"]``) is translated to STL by
    :func:`stlverify.stl.storm_property.parse_property`, with the numeric ``--constants`` known
    in it; a direction outside `directions` (``Pmin`` where the command maximises) is refused.
    """
    text = getattr(args, "property", None)
    if text is None:
        return parse_spec(args.spec), None
    from stlverify.mdp.prism import parse_constants
    from stlverify.stl.storm_property import parse_property

    constants = getattr(args, "constants", None)
    known = {name: value for name, value in parse_constants(constants).items()
             if not isinstance(value, bool)} if constants is not None else {}
    formula, direction = parse_property(text, {k: float(v) for k, v in known.items()})
    if direction not in directions:
        wanted = " or ".join(f"P{d}=?" for d in directions)
        raise UsageError(f"--property: this command computes {wanted}, got P{direction}=?")
    return formula, direction


def check_range(
    value: float, flag: str, low: float, high: float, low_open: bool = True
) -> None:
    """Refuse a flag's number outside ``(low, high]`` (``[low, high]``) before any work."""
    inside = (value > low if low_open else value >= low) and value <= high
    if not inside or not math.isfinite(value):
        bracket = "(" if low_open else "["
        wanted = "a positive finite number" if (low, high) == (0, math.inf) else (
            f"a number in {bracket}{low:g}, {high:g}]"
        )
        raise UsageError(f"{flag}: expected {wanted}, got {value!r}")


def check_open_unit(value: float, flag: str) -> None:
    """Refuse an error probability outside the open interval (0, 1)."""
    if not 0 < value < 1:
        raise UsageError(f"{flag}: expected a number in (0, 1), got {value!r}")


def add_model_arguments(command: argparse.ArgumentParser) -> None:
    """--spec or --property, the model (--grid, --model, --prism or --jani), --init, --json and
    the limits."""
    formula = command.add_mutually_exclusive_group(required=True)
    formula.add_argument("--spec", help="the STL formula")
    formula.add_argument(
        "--property", metavar="PROP",
        help="instead of --spec, a Storm/PRISM step-bounded property such as "
        "'Pmax=? [F<=25 \"elected\"]' or 'Pmin=? [!\"crash\" U<=10 \"goal\"]', translated to "
        "STL (printed as its spec; docs/stl.md, \"Storm's properties\")",
    )
    source = command.add_mutually_exclusive_group(required=True)
    source.add_argument(
        "--grid", metavar="NXxNY",
        help="the paper's grid world of NX x NY cells, e.g. 6x6 (its slip model: "
        "docs/semantics.md, \"The paper's grid world\")",
    )
    source.add_argument("--model", metavar="FILE", help="a JSON model file")
    source.add_argument("--prism", metavar="FILE",
                        help="a PRISM program (mdp or dtmc), built by Storm (the storm extra)")
    source.add_argument("--jani", metavar="FILE", help="a JANI model, built by Storm")
    command.add_argument(
        "--constants", metavar="N=V,...",
        help="PRISM/JANI only: values of the constants the file leaves undefined",
    )
    add_build_timeout(command)
    command.add_argument(
        "--p-intended", type=float, default=0.93,
        help="grid only: probability that a move goes as intended (default 0.93)",
    )
    command.add_argument(
        "--init", metavar="I",
        help="initial state: an index, or x,y on a grid (the cell containing that point); "
        "default: the model's initial state",
    )
    command.add_argument("--json", action="store_true", help="print one JSON object")
    add_limits(command)


def add_build_timeout(command: argparse.ArgumentParser) -> None:
    """--timeout: the seconds Storm's builder may take on a PRISM or JANI model."""
    command.add_argument(
        "--timeout", type=float, default=None, metavar="SECONDS",
        help="PRISM/JANI only: seconds Storm's builder may take (default: no limit); its "
        "memory is bounded by --memory-budget",
    )


def load_world(args: argparse.Namespace, signals=None, terminal=None):
    """The MDP named by --grid, --model, --prism or --jani, and the state named by --init.

    `signals` (the variables a formula reads) lets a PRISM or JANI model be built with only
    those labels and variables (:func:`stlverify.mdp.prism.load_prism`); a callable that
    returns them (reading the formula) runs while Storm starts in its child. `terminal` (a
    formula, or a callable returning it, after `signals`) lets a PRISM or JANI model be built
    only as far as that formula needs from its initial state (``load_prism(terminal=)``),
    except with --init, which may name a state such a build does not have; with it, the
    model's choices are numbered by rank in each state, not named by their commands
    (``action_names=False``: a solve writes no policy).
    """
    from stlverify.errors import ModelError

    # sweep reads its models here too, without the PRISM flags
    prism, jani = getattr(args, "prism", None), getattr(args, "jani", None)
    if callable(signals) and prism is None and jani is None:
        signals = signals()  # the formula first, as for a PRISM model (whose build it overlaps)
    constants = getattr(args, "constants", None)
    if constants is not None and prism is None and jani is None:
        raise UsageError("--constants needs --prism or --jani")
    if getattr(args, "timeout", None) is not None and prism is None and jani is None:
        raise UsageError("--timeout needs --prism or --jani (it bounds Storm's builder)")
    if prism is not None or jani is not None:
        from stlverify.mdp.prism import load_jani, load_prism

        timeout = getattr(args, "timeout", None)
        if timeout is not None:
            check_range(timeout, "--timeout", 0, math.inf)
        load, path = (load_prism, prism) if prism is not None else (load_jani, jani)
        stop: dict = {}
        if terminal is not None:  # a solve: it writes no policy, so choices go by rank
            stop["action_names"] = False
            if getattr(args, "init", None) is None:  # from the initial state: built only as
                stop["terminal"] = terminal  # far as the formula needs
        meanwhile = _import_solver
        if terminal is not None:
            def meanwhile():  # noqa: F811  (a solve's monitor too, built while Storm builds)
                _import_solver()
                formula = terminal() if callable(terminal) else terminal
                if formula is not None:
                    from stlverify.product.automaton import compile_ahead

                    compile_ahead(formula)
        mdp = load(path, constants, max_input_size=args.max_input_size, signals=signals,
                   timeout=timeout, meanwhile=meanwhile, **stop, **memory_budget(args))
    elif args.grid is not None:
        from stlverify.mdp.gridworld import GridWorld

        text = args.grid.lower().replace("×", "x")
        try:
            nx, ny = (int(part) for part in text.split("x"))
        except ValueError:
            raise UsageError(f"--grid: expected NXxNY such as 6x6, got {args.grid!r}") from None
        mdp = GridWorld(nx, ny, p_intended=args.p_intended)
    else:
        from stlverify.mdp.io import load_model

        mdp = load_model(args.model, max_input_size=args.max_input_size)
    return mdp, initial_state(mdp, args.init, args.grid is not None, ModelError)


def _import_solver() -> None:
    """What every subcommand runs next, imported while Storm's builder runs in its child:
    the solvers, and the reader of the archive the child writes."""
    import tarfile  # noqa: F401  (read_umb's, imported where it reads)

    import stlverify.mdp.umb  # noqa: F401
    import stlverify.problem  # noqa: F401


def initial_state(mdp, text: str | None, on_grid: bool, error: type[Exception]) -> int:
    """The state named by `text` (``--init``: an index, or x,y on a grid), else the model's."""
    if text is None:
        if mdp.initial is None:
            raise error(
                "no initial state: pass --init"
                + ("" if on_grid else " (the model file has no \"initial\")")
            )
        return int(mdp.initial)
    parts = text.split(",")
    if len(parts) == 1:
        try:
            state = int(parts[0])
        except ValueError:
            raise UsageError(f"--init: expected a state index or x,y, got {text!r}") from None
        if not 0 <= state < mdp.n_states:
            raise error(f"--init: state {state} out of range 0..{mdp.n_states - 1}")
        return state
    if len(parts) == 2 and on_grid:
        try:
            x, y = (float(part) for part in parts)
        except ValueError:
            raise UsageError(f"--init: expected x,y as two numbers, got {text!r}") from None
        return int(mdp.cell_of(x, y))
    if len(parts) == 2:
        raise UsageError("--init x,y needs --grid; give a state index for a model file")
    raise UsageError(f"--init: expected a state index or x,y, got {text!r}")


def finite(value: Any, where: str = "") -> Any:
    """`value`, checked to hold only finite numbers: JSON has no infinities or NaN, and a null
    where a number is documented would be read as a number that is missing, not one that
    overflowed."""
    if isinstance(value, float) and not math.isfinite(value):
        raise UsageError(
            f"--json: the result's {where or 'value'} is {value} (an overflow), which JSON "
            "cannot carry; the text output (without --json) shows it"
        )
    if isinstance(value, dict):
        return {key: finite(item, key if not where else f"{where}.{key}")
                for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [finite(item, f"{where}[{i}]") for i, item in enumerate(value)]
    return value
