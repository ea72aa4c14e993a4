"""PRISM and JANI models in, through Storm: the explicit model with its valuations as an MDP.

:func:`load_prism` and :func:`load_jani` hand a PRISM program or a JANI model to Storm (the
optional ``storm`` extra, stormpy), which builds the explicit model with state valuations,
state labels and choice labels. The result is an :class:`~stlverify.mdp.model.MDP`:

- **signals**: every program variable is a signal, integers as their values, Booleans as 0
  or 1; every state label (``label "goal" = ...;``) is a signal too, 1 where the label holds
  and 0 elsewhere, so a formula names it as ``goal > 0.5`` (docs/stl.md, "Signals of a PRISM
  model"). Storm's own labels ``init`` and ``deadlock`` are kept as well, unless a variable
  of that name exists; a label of the program that has a variable's name is refused.
- **actions**: one action per distinct choice label (PRISM's ``[go]``), in sorted order;
  choices without a label are the action ``"[]"``. An action is disabled in a state exactly
  when that state has no choice of its label (its row of ``P_a`` is empty). A state with two
  choices of the same label (two ``[go]`` commands enabled at once) gets actions ``"go"``,
  ``"go#2"``, … for them, in Storm's order of the choices. A DTMC becomes an MDP with the one
  action ``"step"``; continuous-time models (CTMC, Markov automata) and POMDPs are refused.
- **initial state**: the model's, if it has exactly one (``MDP.initial``); otherwise none, and
  the caller names one.
- **deadlocks**: Storm gives a state without any enabled command a self-loop (labelled
  ``deadlock``), as PRISM does; that self-loop is the unlabelled action ``"[]"``.
- **state names**: each state's valuation as text, ``"pos=0,carrying=1"``
  (:attr:`MDP.state_names`).

Constants left undefined in the file are given by ``constants=``, a mapping or the text
``"N=4,p=0.3"`` (as PRISM's ``-const``); a constant defined in the file cannot be redefined.

Examples
--------
>>> import pathlib, tempfile
>>> path = pathlib.Path(tempfile.mkdtemp()) / "walk.prism"
>>> _ = path.write_text('''
... mdp
... const int N;
... module walk
...   x : [0..N] init 0;
...   [right] true -> 0.9 : (x' = min(x + 1, N)) + 0.1 : true;
...   [stay] true -> true;
... endmodule
... label "goal" = x = N;
... ''')
>>> mdp = load_prism(path, constants={"N": 2})
>>> mdp.actions, mdp.variables, mdp.n_states, mdp.initial
(('right', 'stay'), ('x', 'goal', 'deadlock', 'init'), 3, 0)
>>> from stlverify import Problem
>>> round(Problem(mdp, "F[0,3] goal > 0.5").max_probability().probability, 6)  # 2 of 3 moves
0.972
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import select
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any

from stlverify.budget import DEFAULT_MEMORY_BUDGET, check_budget
from stlverify.errors import BuildLimitError, ModelError, StlVerifyError, format_bytes
from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE, read_text
from stlverify.lazy import lazy_module

if TYPE_CHECKING:
    from stlverify.mdp.model import MDP
    from stlverify.mdp.umb import UmbModel
    from stlverify.stl.ast import Formula

# NumPy (and the modules that need it) on first use: Storm's builder starts in a child
# process before this one has imported NumPy, which it then imports in parallel
np = lazy_module("numpy")

__all__ = [
    "DTMC_ACTION", "UNLABELLED", "build_limits", "load_jani", "load_prism", "parse_constants",
]

#: The action of the choices that carry no label (PRISM's ``[]`` commands).
UNLABELLED = "[]"
#: The one action of a DTMC.
DTMC_ACTION = "step"
# the labels Storm adds to every model
_STORM_LABELS = ("init", "deadlock")


def _require_stormpy() -> None:
    """Refuse now, naming the extra, if stormpy is missing (it is imported where Storm runs)."""
    import importlib.util

    try:
        found = importlib.util.find_spec("stormpy") is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        raise StlVerifyError(
            "reading PRISM and JANI models needs Storm: pip install 'stlverify[storm]' (stormpy)"
        )


@contextlib.contextmanager
def _quiet(stormpy) -> Iterator[None]:
    """Storm's own error log off: its messages become the exceptions raised here, in one line."""
    developer = stormpy.developer
    level = developer.get_log_level()
    developer.set_log_level(developer.LogLevel.OFF)
    try:
        yield
    finally:
        developer.set_log_level(level)


def _storm_message(error: BaseException) -> str:
    text = str(error)
    for prefix in ("WrongFormatException: ", "InvalidArgumentException: ",
                   "InvalidJaniException: ", "NotSupportedException: "):
        text = text.replace(prefix, "")
    return " ".join(text.split())


#: A constant's name: a PRISM identifier (ASCII letters, digits, underscores).
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: A constant's number: decimal, optionally with a fraction and an exponent (ASCII only).
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE]([+-]?[0-9]+))?")
#: Storm's integers are 64-bit.
_INT64 = (-(2**63), 2**63 - 1)
#: Longest number text and largest decimal exponent read: a double has at most 17
#: significant digits and exponents within ±324, and a longer text only costs time.
_MAX_NUMBER_TEXT, _MAX_EXPONENT = 100, 400


def parse_constants(text: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """Constant definitions from ``"N=4,p=0.3"`` text (as PRISM's ``-const``) or a mapping.

    Every name and value is checked here, before Storm sees it: names are PRISM identifiers,
    integers fit Storm's 64 bits, decimals are finite doubles (read exactly, as PRISM reads
    them), and nothing else (``nan``, ``inf``, ``1e999``, ``1_0``, ``0x10``, ``N=1;x``) is a
    value.

    Parameters
    ----------
    text : str, mapping of str to value, or None
        ``NAME=VALUE`` pairs separated by commas; values are integers, decimals or
        ``true``/``false``.

    Returns
    -------
    dict of str to int, Fraction or bool

    Raises
    ------
    ModelError
        For a pair without ``=``, an empty pair, a name that is not an identifier or is given
        twice, or a value that is not a number or a Boolean, or out of range.

    Examples
    --------
    >>> parse_constants("N=4, p=0.25, fair=true")
    {'N': 4, 'p': Fraction(1, 4), 'fair': True}
    >>> parse_constants("N")
    Traceback (most recent call last):
    ...
    stlverify.errors.ModelError: constants: expected NAME=VALUE, got 'N'
    >>> parse_constants("p=1e999")
    Traceback (most recent call last):
    ...
    stlverify.errors.ModelError: constants: p: expected a finite number, got '1e999'
    """
    if text is None:
        return {}
    if isinstance(text, Mapping):
        result = {}
        for name, value in text.items():
            if not isinstance(name, str) or not _NAME.fullmatch(name):
                raise ModelError(f"constants: {name!r} is not a constant name (an identifier)")
            result[name] = value
        return result
    if not isinstance(text, str):
        raise ModelError(f"constants: expected NAME=VALUE,... text or a mapping, got {text!r}")
    result: dict[str, Any] = {}
    parts = text.split(",")
    for k, part in enumerate(parts):
        part = part.strip()
        if not part:
            if k == len(parts) - 1 and k > 0:
                continue  # a trailing comma
            raise ModelError(f"constants: empty definition in {text!r}")
        name, sep, value = part.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise ModelError(f"constants: expected NAME=VALUE, got {part!r}")
        if not _NAME.fullmatch(name):
            raise ModelError(f"constants: {name!r} is not a constant name (an identifier)")
        if name in result:
            raise ModelError(f"constants: {name!r} given twice")
        result[name] = _constant_value(name, value)
    return result


def _constant_value(name: str, value: str) -> int | Fraction | bool:
    if value in ("true", "false"):
        return value == "true"
    number = _NUMBER.fullmatch(value)
    if number is None or len(value) > _MAX_NUMBER_TEXT:
        raise ModelError(f"constants: {name}: expected a number or true/false, got {value!r}")
    exponent = number.group(1)
    if exponent is not None and abs(int(exponent)) > _MAX_EXPONENT:
        raise ModelError(f"constants: {name}: expected a finite number, got {value!r}")
    exact = Fraction(value)
    if not math.isfinite(_as_double(exact)):
        raise ModelError(f"constants: {name}: expected a finite number, got {value!r}")
    if exact.denominator == 1 and re.fullmatch(r"[+-]?[0-9]+", value):
        return int(exact)
    return exact


def _as_double(value: Fraction) -> float:
    try:
        return float(value)
    except OverflowError:
        return math.inf


def _expression(manager, stormpy, name: str, kind, value: Any):
    """Storm's expression for `value` as a constant of type `kind`, checked."""
    if kind.is_boolean:
        if not isinstance(value, bool | _numpy("bool_")):
            raise ModelError(f"constant {name} is a bool, got {value!r}")
        return manager.boolean(bool(value))
    if isinstance(value, bool | _numpy("bool_")):
        raise ModelError(f"constant {name} is a number, got {value!r}")
    if kind.is_integer:
        if isinstance(value, Fraction) and value.denominator == 1:
            value = int(value)
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int | _numpy("integer")):
            raise ModelError(f"constant {name} is an int, got {value!r}")
        if not _INT64[0] <= int(value) <= _INT64[1]:
            raise ModelError(f"constant {name}: expected a 64-bit integer, got {value!r}")
        return manager.integer(int(value))
    try:
        exact = Fraction(value)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"constant {name} is a double, got {value!r}") from None
    if not math.isfinite(_as_double(exact)):
        raise ModelError(f"constant {name}: expected a finite number, got {value!r}")
    return manager.rational(stormpy.Rational(exact))


def _numpy(name: str) -> type:
    """NumPy's type `name` if NumPy is imported (only then can a value be one), else bool."""
    numpy = sys.modules.get("numpy")
    return getattr(numpy, name) if numpy is not None else bool


def _define(program, stormpy, constants: Mapping[str, Any], where: str):
    """`program` with its undefined constants defined from `constants`."""
    manager = program.expression_manager
    by_name = {constant.name: constant for constant in program.constants}
    definitions = {}
    for name, value in constants.items():
        if name not in by_name:
            known = ", ".join(sorted(by_name)) or "none"
            raise ModelError(f"{where}: unknown constant {name!r} (the model's constants: {known})")
        constant = by_name[name]
        if constant.defined:
            raise ModelError(f"{where}: constant {name!r} is defined in the file already")
        definitions[constant.expression_variable] = _expression(
            manager, stormpy, name, constant.type, value
        )
    missing = [c for c in program.constants if not c.defined and c.name not in constants]
    if missing:
        names = ", ".join(f"{c.name} ({_type_name(c.type)})" for c in missing)
        raise ModelError(
            f"{where}: undefined constant{'s' if len(missing) > 1 else ''} {names}: give "
            f"{'them' if len(missing) > 1 else 'it'} a value (constants= in Python, "
            "--constants NAME=VALUE on the command line)"
        )
    return program.define_undefined_constants(definitions) if definitions else program


def _type_name(kind) -> str:
    return "bool" if kind.is_boolean else "int" if kind.is_integer else "double"


def load_prism(
    path: str | os.PathLike[str],
    constants: str | Mapping[str, Any] | None = None,
    *,
    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
    signals: Iterable[str] | None = None,
    memory_budget: int | None = None,
    timeout: float | None = None,
    meanwhile: Callable[[], Any] | None = None,
    terminal: Formula | Callable[[], Formula | None] | None = None,
    action_names: bool = True,
) -> MDP:
    """Build a PRISM program with Storm and return it as an MDP (see the module docstring).

    Parameters
    ----------
    path : str or path-like
        A PRISM program (``mdp`` or ``dtmc``), read in PRISM compatibility mode.
    constants : str or mapping, optional
        Values of the constants the file leaves undefined (:func:`parse_constants`).
    max_input_size : int
        Largest file accepted, in bytes.
    signals : iterable of str, or callable, optional
        The only signals wanted (the variables and labels a formula reads,
        ``formula.variables()``): the others are not built, Storm builds
        no state valuations unless a variable is wanted, and the MDP has no state names. A
        name the model does not have makes the whole model be built, so that the formula's
        error lists every signal. None (default): every signal, and the state names. A
        callable returning them (or None) is called in this process while Storm parses the
        file in the builder's, so that reading the formula overlaps Storm's start; what it
        raises is raised here, the build abandoned.
    memory_budget : int, optional
        Bytes Storm's builder may allocate (default
        :data:`~stlverify.budget.DEFAULT_MEMORY_BUDGET`); see :func:`build_limits`.
    timeout : float, optional
        Seconds Storm's builder may take; None for no limit.
    meanwhile : callable, optional
        Called in this process while Storm's builder runs in its child (work that does not
        need the model, such as importing the solver), so that the two overlap.
    terminal : Formula, or callable returning one or None, optional
        Build the model only as far as this formula needs from the model's initial state:
        a state whose label class decides the formula from every monitor state that can be
        open (:mod:`stlverify.stl.terminal`) is built, with its valuation and labels,
        but Storm does not explore its successors (it gets a self-loop, the unlabelled action
        ``"[]"``). Pmax, Pmin, a policy's value and the optimal choices of this formula from
        the initial state are the whole model's (not with ``every_state=True``, nor for a
        question that reads past the verdict, such as the robustness profile), and its
        reached product states are the same or fewer (docs/semantics.md, "Beyond the
        fragment"); state indices are not, and states past a deciding one are missing. A callable is called here after
        `signals`, while Storm parses. Used only where it can stop somewhere: a formula with
        a terminal letter, at most :data:`~stlverify.stl.terminal.MAX_TERMINAL_ATOMS`
        atoms, each over one variable or label of the program (not Storm's ``deadlock`` or
        ``init``; for :func:`load_jani`, variables only). None (default): every reachable
        state. docs/models.md, "Built only as far as the formula needs".
    action_names : bool
        Name each choice by its command's label (default). False: Storm builds no choice
        labels (about a tenth of a large MDP's build), and each state's choices are the
        actions ``"[]"``, ``"[]#2"``, … in Storm's order: every optimum and every value of
        the formula is the same, but actions no longer match across states by name — for
        a solve that writes no policy.

    Returns
    -------
    MDP

    Raises
    ------
    StlVerifyError
        If stormpy is not installed (naming the ``storm`` extra).
    ModelError
        For a file that cannot be read, a syntax error (with Storm's line:column), an
        undefined or unknown constant, a continuous-time model or a POMDP, or a label with a
        variable's name.
    BuildLimitError
        If Storm's builder reaches `memory_budget` or `timeout` before the model is built.

    Notes
    -----
    Storm builds the explicit model and writes it as a binary archive
    (:mod:`stlverify.mdp.umb`), which is read into the MDP's arrays without a loop over
    states; the build runs in a child process under the memory limit and the timeout
    (:func:`build_limits`).
    """
    return _load("prism", path, constants, max_input_size, signals, memory_budget, timeout,
                 meanwhile, terminal, action_names)


def _prism_description(copy: str, values: Mapping[str, Any], where: str):
    """How the builder's process describes a PRISM program (`copy`, with the constants'
    `values`): Storm's program and its :class:`_Source`."""

    def describe(stormpy):
        try:
            program = stormpy.parse_prism_program(copy, prism_compatibility=True, simplify=False)
        except RuntimeError as error:
            raise ModelError(f"{where}: {_storm_message(error)}") from None
        _check_model_type(program.model_type.name, where)
        program = _define(program, stormpy, values, where)
        labels = {label.name for label in program.labels}
        variables = {variable.name for variable in program.variables}
        clash = sorted(labels & variables)
        if clash:
            raise ModelError(
                f"{where}: label {clash[0]!r} has the name of a variable: both would be "
                f"the signal {clash[0]!r}; rename one of them"
            )
        dtmc = program.model_type.name == "DTMC"
        return program, _Source(where, labels, variables, frozenset(), dtmc)

    return describe


def load_jani(
    path: str | os.PathLike[str],
    constants: str | Mapping[str, Any] | None = None,
    *,
    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
    signals: Iterable[str] | None = None,
    memory_budget: int | None = None,
    timeout: float | None = None,
    meanwhile: Callable[[], Any] | None = None,
    terminal: Formula | Callable[[], Formula | None] | None = None,
    action_names: bool = True,
) -> MDP:
    """Build a JANI model with Storm and return it as an MDP (see the module docstring).

    JANI has no labels of its own: Storm turns transient Boolean variables into labels, and
    those become 0/1 signals as PRISM labels do. Parameters, returns and errors are those of
    :func:`load_prism`; `terminal` stops the build only for a formula whose atoms read
    the model's (non-transient) variables, not its labels.
    """
    return _load("jani", path, constants, max_input_size, signals, memory_budget, timeout,
                 meanwhile, terminal, action_names)


def _load(kind: str, path, constants, max_input_size, signals, memory_budget, timeout,
          meanwhile, terminal, action_names) -> MDP:
    """:func:`load_prism` (`kind` ``"prism"``) or :func:`load_jani`: the file read within
    its size limit and copied into a private folder, the constants parsed, the model built
    from the copy (:func:`_build`)."""
    import tempfile  # here, not at the top: the builder's process never needs it

    _require_stormpy()
    where = os.fspath(path)
    text = read_text(path, what=f"{kind.upper()} file", error=ModelError,
                     max_input_size=max_input_size)
    values = parse_constants(constants)
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / f"model.{kind}"
        copy.write_text(text, encoding="utf-8")
        job = {"kind": kind, "copy": str(copy), "values": values, "where": where}
        return _build(job, Path(folder), signals, memory_budget, timeout, meanwhile, terminal,
                      action_names=action_names)


def _jani_description(copy: str, values: Mapping[str, Any], where: str):
    """How the builder's process describes a JANI model (`copy`): Storm's model and its
    :class:`_Source`, the transient variables as labels."""

    def describe(stormpy):
        try:
            model, _ = stormpy.parse_jani_model_from_string(
                Path(copy).read_text(encoding="utf-8"))
        except RuntimeError as error:
            raise ModelError(f"{where}: {_storm_message(error)}") from None
        _check_model_type(model.model_type.name, where)
        model = _define(model, stormpy, values, where)
        every = list(model.global_variables)
        for automaton in model.automata:
            every.extend(automaton.variables)
        transient = frozenset(variable.name for variable in every if variable.is_transient)
        variables = {variable.name for variable in every if not variable.is_transient}
        return model, _Source(where, set(transient), variables, transient,
                              model.model_type.name == "DTMC")

    return describe


_DESCRIPTIONS = {"prism": _prism_description, "jani": _jani_description}


def _description(job: Mapping[str, Any]):
    return _DESCRIPTIONS[job["kind"]](job["copy"], job["values"], job["where"])


def _job_json(job: Mapping[str, Any]) -> dict | None:
    """`job` as JSON for a builder started before it (:mod:`stlverify.mdp.builder`): the
    constants as ``[kind, text]``; None if one is of a type without an exact text (a value
    given from Python, such as a float)."""
    values = {}
    for name, value in job["values"].items():
        if isinstance(value, bool):
            values[name] = ["bool", value]
        elif isinstance(value, int):
            values[name] = ["int", str(value)]
        elif isinstance(value, Fraction):
            values[name] = ["fraction", f"{value.numerator}/{value.denominator}"]
        else:
            return None
    return {**job, "values": values}


def _job_from_json(data: Mapping[str, Any]) -> dict:
    kinds = {"bool": bool, "int": int, "fraction": Fraction}
    values = {name: kinds[kind](text) for name, (kind, text) in data["values"].items()}
    return {**data, "values": values}


def _check_model_type(kind: str, where: str) -> None:
    if kind in ("MDP", "DTMC"):
        return
    names = {"CTMC": "a CTMC", "MA": "a Markov automaton", "CTMDP": "a CTMDP",
             "POMDP": "a POMDP", "SMG": "a stochastic game", "LTS": "an LTS"}
    raise ModelError(
        f"{where}: unsupported model type: {names.get(kind, kind)}; expected an MDP or a DTMC "
        "(stlverify's models are discrete-time and fully observed)"
    )


class _Source:
    """What is known of a model before Storm builds it: its file, labels and variables."""

    def __init__(self, where: str, labels: set[str], variables: set[str],
                 transient: frozenset[str], dtmc: bool) -> None:
        self.where, self.labels, self.variables = where, labels, variables
        self.transient, self.dtmc = transient, dtmc

    def as_json(self) -> str:
        return json.dumps({"where": self.where, "labels": sorted(self.labels),
                           "variables": sorted(self.variables),
                           "transient": sorted(self.transient), "dtmc": self.dtmc})

    @classmethod
    def from_json(cls, text: str) -> _Source:
        data = json.loads(text)
        return cls(data["where"], set(data["labels"]), set(data["variables"]),
                   frozenset(data["transient"]), bool(data["dtmc"]))

    def wanted(self, signals: Iterable[str] | None) -> tuple[set[str] | None, bool]:
        """The signals to build (None: all) and whether Storm must build state valuations."""
        if signals is None:
            return None, True
        wanted = {str(name) for name in signals}
        known = self.labels | self.variables | set(_STORM_LABELS)
        if not wanted <= known:
            return None, True  # an unknown name: everything, so that its error lists all
        return wanted, any(
            name in self.variables or (name not in self.labels and name not in _STORM_LABELS)
            for name in wanted
        )


def _build(job: Mapping[str, Any], folder: Path, signals, memory_budget, timeout,
           meanwhile=None, terminal=None, action_names=True, early=True) -> MDP:
    """Build the explicit model (in a child process, under the limits), read it as an MDP.

    Storm is imported, and the file parsed and described (:func:`_description` of `job`:
    the model description and its :class:`_Source`) in the child too, so that this process
    need not import stormpy at all, and its own work (`meanwhile`) overlaps all of Storm's.
    The child is the one the ``stlverify`` script started (:mod:`stlverify.mdp.builder`;
    with `early`, if one waits and `job` has a JSON form), sent `job` as data, else one
    forked now. A callable `signals` (and `terminal`) is that work too: called here while the
    child parses, the answer (the signals, and the terminal condition of
    :mod:`stlverify.stl.terminal`) is sent to the child through a pipe before the build
    starts."""
    where = job["where"]
    info, stop_file = folder / "source.json", folder / "terminal.txt"
    data = _job_json(job) if early and hasattr(os, "fork") else None
    child = None
    if data is not None:
        from stlverify.mdp import builder

        child = builder.take()
    later = (callable(signals) or callable(terminal)) and hasattr(os, "fork")
    condition = None
    if not later:
        signals, condition = _asked(signals, terminal)
    if child is not None:
        budget = _budget(memory_budget)
        _check_timeout(timeout)
        try:
            child.send({
                "job": data, "folder": str(folder), "budget": budget, "later": later,
                "signals": None if later else signals,
                "stop": None if later or condition is None else condition.as_json(),
                "action_names": action_names,
            })
        except OSError:  # it is gone (killed from outside): a child forked now instead
            os.close(child.job)
            os.close(child.done)
            os.waitpid(child.pid, 0)
            child = None
    # the pipe the signals go through: the early child's job pipe, or one made now
    ends = (None, child.job) if child is not None else os.pipe() if later else None
    unclosed = {end for end in ends or () if end is not None}

    def close(end: int) -> None:
        if end in unclosed:
            unclosed.discard(end)
            os.close(end)

    def build():  # in a child forked now
        import stormpy

        if ends is not None:  # the signals come from this process's parent
            close(ends[1])
        stop = None if condition is None else condition.as_json()
        with _quiet(stormpy):
            return _storm_model(stormpy, _description(job), folder, where,
                                ends[0] if later else None, signals, stop, action_names)

    def work() -> None:  # here, while the child parses and builds
        nonlocal signals, condition
        if ends is not None:
            if ends[0] is not None:
                close(ends[0])
            try:
                if later:
                    signals, condition = _asked(signals, terminal)
                    sent = json.dumps({
                        "signals": signals,
                        "terminal": None if condition is None else condition.as_json(),
                    }).encode("utf-8")
                    with contextlib.suppress(BrokenPipeError):  # the child failed: it says why
                        while sent:
                            sent = sent[os.write(ends[1], sent):]
            finally:
                close(ends[1])
        if meanwhile is not None:
            meanwhile()

    try:
        archive = build_limits(build, folder, where, memory_budget, timeout, work,
                               None if child is None else (child.pid, child.done))
    finally:
        for end in list(unclosed):  # build_limits stopped before `work` (a bad timeout)
            close(end)
    from stlverify.mdp.umb import read_umb

    source = _Source.from_json(info.read_text(encoding="utf-8"))
    wanted, _ = source.wanted(signals)
    stop_label = stop_file.read_text(encoding="utf-8") if stop_file.exists() else None
    variables = None if wanted is None else wanted - source.labels
    aps = None if wanted is None else (wanted & source.labels) | (wanted & set(_STORM_LABELS))
    if aps is not None and stop_label is not None:
        aps.add(stop_label)
    umb = read_umb(archive, aps=aps, variables=variables)
    stopped = None if stop_label is None else umb.aps.pop(stop_label, None)
    mdp = _mdp(umb, source, wanted)
    if stop_label is None:
        return mdp
    if stopped is not None and condition is not None and np.array_equal(
        stopped, condition.letters_of(mdp.signal)
    ):
        return mdp
    # Storm's terminal states are not the letters that decide the formula (an expression
    # Storm reads otherwise than the engine): the whole model, as without `terminal`
    archive.unlink()
    stop_file.unlink()
    return _build(job, folder, signals, memory_budget, timeout, early=False)


def _storm_model(stormpy, describe, folder: Path, where: str, receive: int | None, signals,
                 stop: str | None, action_names: bool):
    """In the builder's process: describe the model (its :class:`_Source` written into
    `folder`), take the signals and terminal condition (from the pipe `receive`, else
    `signals` and `stop`), and build it with Storm."""
    description, source = describe(stormpy)
    (folder / "source.json").write_text(source.as_json(), encoding="utf-8")
    if receive is not None:
        signals, stop = _receive(receive, where)
        os.close(receive)
    _, valuations = source.wanted(signals)
    stopping = None if stop is None else _terminal_formula(stormpy, description, stop)
    if stopping is None:
        options = stormpy.BuilderOptions()
    else:  # Storm's builder makes the states of F's atomic expression terminal
        options = stormpy.BuilderOptions([stopping[0]])
        (folder / "terminal.txt").write_text(stopping[1], encoding="utf-8")
    if valuations:
        options.set_build_state_valuations()
    if not source.dtmc and action_names:
        options.set_build_choice_labels()
    options.set_build_all_labels()
    return stormpy.build_model(description, options=options)


def serve_early_job(message: Mapping[str, Any], receive: int) -> int:
    """The early child's work (:mod:`stlverify.mdp.builder`): build `message`'s job as a
    child forked by :func:`build_limits` would, reading the signals after it from `receive`
    where they come later. Returns the child's exit status."""
    job = _job_from_json(message["job"])
    folder, where = Path(message["folder"]), job["where"]
    later = bool(message["later"])
    if not later:
        os.close(receive)

    def build():
        import stormpy

        with _quiet(stormpy):
            return _storm_model(stormpy, _description(job), folder, where,
                                receive if later else None, message["signals"],
                                message["stop"], bool(message["action_names"]))

    return _child_build(build, folder, where, int(message["budget"]))


def _asked(signals, terminal):
    """The signals to build (sorted, or None) and the terminal condition (or None)."""
    if callable(signals):
        signals = signals()
    signals = None if signals is None else sorted({str(name) for name in signals})
    if callable(terminal):
        terminal = terminal()
    condition = None
    if terminal is not None:
        from stlverify.stl.terminal import terminal_condition

        condition = terminal_condition(terminal)
        if condition is not None and signals is not None:
            signals = sorted(set(signals) | terminal.variables())
    return signals, condition


def _terminal_formula(stormpy, program, stop: Mapping[str, Any]):
    """``P=? [F (e)]`` whose atomic expression e holds exactly in the terminal states, and the
    name of the label Storm gives e; None where that cannot be said (an atom over Storm's own
    labels or a JANI model's transient ones, an expression Storm's parser does not take
    whole)."""
    kind = type(program).__name__
    if kind == "PrismProgram":
        booleans = {v.name for v in program.global_boolean_variables}
        integers = {v.name for v in program.global_integer_variables}
        for module in program.modules:
            booleans |= {v.name for v in module.boolean_variables}
            integers |= {v.name for v in module.integer_variables}
        labels = {label.name: f"({label.expression})" for label in program.labels}
    elif kind == "JaniModel":  # its labels are transient variables: not in a state's valuation
        every = list(program.global_variables)
        for automaton in program.automata:
            every.extend(automaton.variables)
        kept = [v for v in every if not v.is_transient]
        booleans = {v.name for v in kept if v.expression_variable.has_boolean_type()}
        integers = {v.name for v in kept if v.expression_variable.has_integer_type()}
        labels = {}
    else:
        return None
    texts = []
    for atom in stop["atoms"]:
        name = atom["signal"]
        if name in integers and atom["int"] is not None:
            texts.append(atom["int"])
        elif name in integers:
            return None  # a Boolean atom over an integer variable: not said here
        elif name in booleans or name in labels:
            texts.append(_literal(name if name in booleans else labels[name], atom["bool"]))
        else:
            return None
    text = _expression_text(stop["tree"], texts)
    # Storm's parser reads a bare constant as a Boolean literal, not an atomic expression
    text = {"true": "(0 = 0)", "false": "(0 = 1)"}.get(text, text)
    try:
        formula = stormpy.parse_properties(f"P=? [F ({text})]", program)[0].get_raw_formula()
        expression = formula.subformula.subformula
    except (RuntimeError, AttributeError, IndexError, stormpy.exceptions.StormError):
        return None  # not an expression Storm reads: no terminal states, the whole build
    if type(expression).__name__ != "AtomicExpressionFormula":
        return None
    return formula, str(expression)


def _literal(text: str, truth: list[bool]) -> str:
    """The atom over a 0/1 signal `text` that is ``truth[0]`` at 0 and ``truth[1]`` at 1."""
    return {(False, False): "false", (True, True): "true", (False, True): text,
            (True, False): f"!{text}"}[tuple(truth)]


def _expression_text(tree, texts: list[str]) -> str:
    """The decision tree of :class:`~stlverify.stl.terminal.TerminalCondition` as text."""
    if tree is True or tree is False:
        return "true" if tree else "false"
    atom, when_true, when_false = tree
    test = texts[atom]
    yes, no = _expression_text(when_true, texts), _expression_text(when_false, texts)
    if test in ("true", "false"):
        return yes if test == "true" else no
    if (yes, no) == ("true", "false"):
        return test
    if (yes, no) == ("false", "true"):
        return f"!({test})"
    if yes == "true":
        return f"({test} | {no})"
    if no == "true":
        return f"(!({test}) | {yes})"
    if yes == "false":
        return f"(!({test}) & {no})"
    if no == "false":
        return f"({test} & {yes})"
    return f"(({test} & {yes}) | (!({test}) & {no}))"


def _receive(end: int, where: str) -> tuple[list[str] | None, Any]:
    """The signals and terminal condition the parent sends (JSON, until it closes its end);
    refused if it sent none."""
    data = b""
    while chunk := os.read(end, 1 << 16):
        data += chunk
    if not data:  # the parent stopped before it knew them: nothing to build
        raise ModelError(f"{where}: the build was abandoned")
    message = json.loads(data.decode("utf-8"))
    return message["signals"], message["terminal"]


def _mdp(umb: UmbModel, source: _Source, wanted: set[str] | None) -> MDP:
    """The MDP of a read archive: signals, one CSR matrix per action, initial state, names."""
    from stlverify.mdp.choices import ChoiceMDP

    S = umb.n_states
    signals: dict[str, np.ndarray] = {}
    for name in sorted(umb.variables):
        if name not in source.transient:
            signals[name] = umb.variables[name].astype(np.float64)
    variables = list(signals)
    truths = dict(umb.aps)
    if wanted is None or "init" in wanted:
        truths["init"] = umb.initial
    variable_names = set(umb.variable_names) - source.transient | source.variables
    for name in sorted(truths, key=lambda n: (n in _STORM_LABELS, n)):
        if name in variable_names:
            if name in _STORM_LABELS and name not in source.labels:
                continue  # Storm's own label yields to the program's variable
            raise ModelError(
                f"{source.where}: label {name!r} has the name of a variable: both would be "
                f"the signal {name!r}; rename one of them"
            )
        if wanted is None or name in wanted:
            signals[name] = truths[name].astype(np.float64)
    actions, choice_of = _actions(umb, source.dtmc or umb.players == 0)
    initial_states = np.flatnonzero(umb.initial)
    names = None
    if wanted is None and variables:
        columns = [[f"{name}={value:g}" for value in signals[name].tolist()]
                   for name in variables]
        names = [",".join(values) for values in zip(*columns)]
        if len(set(names)) != S:
            names = None
    initial = int(initial_states[0]) if initial_states.size == 1 else None
    index = np.int32 if max(S, umb.branch_to_target.size) < 2**31 - 1 else np.int64
    return ChoiceMDP(choice_of, umb.choice_to_branches.astype(index),
                     umb.branch_to_target.astype(index), umb.branch_to_probability,
                     signals, tuple(actions), initial, names)


def _actions(umb: UmbModel, dtmc: bool) -> tuple[list[str], np.ndarray]:
    """The actions, sorted, and the ``(A, S)`` choice of each in each state (-1: none).

    Choice ``c`` of state ``s`` goes to the action of its label, the k-th choice of one label
    in a state to that label's k-th action (``go``, ``go#2``)."""
    S, C = umb.n_states, umb.n_choices
    counts = np.diff(umb.state_to_choices).astype(np.int64)
    choice_state = np.repeat(np.arange(S, dtype=np.int64), counts)
    index = np.int32 if C < 2**31 - 1 else np.int64
    if dtmc or umb.choice_action is None:
        # one name for every choice: the k-th choice of each state is action k, named as
        # below ("[]", "[]#2", …), the actions sorted by name; one scatter, not a mask per k
        base = DTMC_ACTION if dtmc else UNLABELLED
        rank = np.arange(C, dtype=np.int64)
        rank -= np.repeat(np.asarray(umb.state_to_choices[:-1], np.int64), counts)
        K = int(rank.max()) + 1 if C else 1
        names = [base if k == 0 else f"{base}#{k + 1}" for k in range(K)]
        order = sorted(range(K), key=names.__getitem__)
        row = np.empty(K, np.int64)
        row[order] = np.arange(K)
        choice_of = np.full((K, S), -1, index)
        choice_of[row[rank], choice_state] = np.arange(C, dtype=index)
        return [names[k] for k in order], choice_of
    label = umb.choice_action.astype(np.int64)
    base = [name if name else UNLABELLED for name in umb.action_names]
    pieces: dict[str, np.ndarray] = {}  # action name -> its choices, in order of state
    for code, name in enumerate(base):
        choices = np.flatnonzero(label == code)
        if choices.size == 0:
            continue
        states = choice_state[choices]
        first = np.ones(choices.size, bool)
        first[1:] = states[1:] != states[:-1]
        if first.all():
            pieces[_action_name(pieces, name)] = choices
            continue
        # several choices of one label in a state: rank them in Storm's order
        starts = np.maximum.accumulate(np.where(first, np.arange(choices.size), 0))
        rank = np.arange(choices.size) - starts
        for k in range(int(rank.max()) + 1):
            pieces[_action_name(pieces, name if k == 0 else f"{name}#{k + 1}")] = \
                choices[rank == k]
    actions = sorted(pieces)
    choice_of = np.full((len(actions), S), -1, index)
    for a, name in enumerate(actions):
        choice_of[a, choice_state[pieces[name]]] = pieces[name]
    return actions, choice_of


def _action_name(taken: Mapping[str, Any], name: str) -> str:
    if name in taken:  # a label that reads like another's numbered copy ("go#2")
        raise ModelError(f"choice label {name!r} is used twice: rename it")
    return name


def build_limits(
    build: Callable[[], Any],
    folder: str | os.PathLike[str],
    where: str,
    memory_budget: int | None = None,
    timeout: float | None = None,
    meanwhile: Callable[[], Any] | None = None,
    child: tuple[int, int] | None = None,
) -> Path:
    """Run Storm's `build` in a child process under a memory limit and a timeout.

    The child (a ``fork`` of this process) limits its address space to what it holds plus
    `memory_budget` (``RLIMIT_AS``), calls `build`, and writes the model it returns into
    `folder` as a UMB archive (:func:`stlverify.mdp.umb.write_umb`), whose path is returned:
    the arrays reach this process as one file, not as Python objects. A build that runs out
    of memory, or is still running after `timeout` seconds (the child is then killed), raises
    :class:`BuildLimitError` naming how long it ran, how much memory it took and the flag
    that raises the limit. Where ``fork`` is missing (Windows) the build runs in this process,
    without either limit.

    Parameters
    ----------
    build : callable
        Returns Storm's sparse model.
    folder : str or path-like
        A private temporary folder.
    where : str
        The model file, for messages.
    memory_budget : int, optional
        Bytes the build may allocate; default
        :data:`~stlverify.budget.DEFAULT_MEMORY_BUDGET`.
    timeout : float, optional
        Seconds; None for no limit.
    meanwhile : callable, optional
        Called here while the child builds (before the build, without ``fork``); the
        timeout counts from the fork, so its time is the child's too.
    child : tuple of int, optional
        A child already building (the ``stlverify`` script's, :mod:`stlverify.mdp.builder`,
        sent its job as data): its pid and the read end of a pipe that closes when it exits.
        `build` is then not called, and the timeout counts from now.

    Returns
    -------
    Path
        The UMB archive.

    Raises
    ------
    BuildLimitError
        At either limit.
    ModelError
        If Storm cannot build the model, or builds one of an unsupported type.
    """
    budget = _budget(memory_budget)
    _check_timeout(timeout)
    folder = Path(folder)
    archive = folder / "model.umb"
    if child is None and not hasattr(os, "fork"):
        if meanwhile is not None:
            meanwhile()
        _build_and_write(build, archive, where)
        return archive
    started = time.monotonic()
    if child is not None:
        pid, read_end = child
    else:
        read_end, write_end = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns into the caller's code
            status = _CHILD_FAILED
            try:
                os.close(read_end)
                status = _child_build(build, folder, where, budget)
            finally:
                os._exit(status)
        os.close(write_end)
    try:
        if meanwhile is not None:
            meanwhile()
    except BaseException:  # the caller's work failed: the child goes too, reaped
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(read_end)
        raise
    try:
        # the pipe's write end closes when the child exits: readable (EOF) at its end
        left = None if timeout is None else max(0.0, timeout - (time.monotonic() - started))
        finished, _, _ = select.select([read_end], [], [], left)
        if not finished:
            os.kill(pid, signal.SIGKILL)
    finally:
        os.close(read_end)
    _, status, usage = os.wait4(pid, 0)
    seconds = time.monotonic() - started
    peak = usage.ru_maxrss * (1 if sys.platform == "darwin" else 1024)
    if not finished:
        raise BuildLimitError(
            f"{where}: Storm's builder had not finished the model after {seconds:.1f} s "
            f"(the timeout; {format_bytes(peak)} of memory by then); --timeout raises the limit"
        )
    code = os.waitstatus_to_exitcode(status)
    failure = folder / "failure.txt"
    if code == 0 and archive.exists():
        return archive
    if code == _CHILD_FAILED and failure.exists():
        raise ModelError(failure.read_text(encoding="utf-8"))
    if code in (_CHILD_OUT_OF_MEMORY, -signal.SIGABRT, -signal.SIGSEGV, -signal.SIGKILL):
        raise BuildLimitError(
            f"{where}: Storm's builder stopped at the memory budget of {format_bytes(budget)} "
            f"after {seconds:.1f} s, the model unfinished; --memory-budget raises the limit"
        )
    raise ModelError(f"{where}: Storm's builder failed (exit status {code}) after "
                     f"{seconds:.1f} s")


_CHILD_FAILED = 3
_CHILD_OUT_OF_MEMORY = 4


def _budget(memory_budget: int | None) -> int:
    return DEFAULT_MEMORY_BUDGET if memory_budget is None else check_budget(memory_budget)


def _check_timeout(timeout: float | None) -> None:
    if timeout is not None and not (isinstance(timeout, int | float) and timeout > 0
                                    and math.isfinite(timeout)):
        raise StlVerifyError(f"timeout: expected a positive number of seconds, got {timeout!r}")


def _child_build(build: Callable[[], Any], folder: Path, where: str, budget: int) -> int:
    """In the builder's process: stormpy imported, the address space limited to what it holds
    plus `budget`, `build` run and its model written into `folder`; the exit status."""
    with contextlib.suppress(ImportError):
        import stormpy  # noqa: F401  (its libraries are not the build's allocations)
    _limit_address_space(budget)
    try:
        _build_and_write(build, folder / "model.umb", where)
        return 0
    except MemoryError:
        return _CHILD_OUT_OF_MEMORY
    except StlVerifyError as error:
        (folder / "failure.txt").write_text(str(error), encoding="utf-8")
        return _CHILD_FAILED


def _limit_address_space(budget: int) -> None:
    """Let this process map at most `budget` bytes more than it has mapped now (Linux)."""
    try:
        import resource

        with open("/proc/self/statm") as statm:
            mapped = int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    except (ImportError, OSError, ValueError):
        return  # no /proc (macOS): the timeout still holds
    limit = mapped + budget
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))


def _build_and_write(build: Callable[[], Any], archive: Path, where: str) -> None:
    import stormpy

    try:
        model = build()
    except (RuntimeError, stormpy.exceptions.StormError) as error:
        if "bad_alloc" in str(error) or "std::bad_alloc" in repr(error):
            raise MemoryError(str(error)) from None
        raise ModelError(f"{where}: Storm cannot build the model: {_storm_message(error)}") \
            from None
    _check_model_type(model.model_type.name, where)
    from stlverify.mdp.umb import write_umb

    write_umb(model, archive)
