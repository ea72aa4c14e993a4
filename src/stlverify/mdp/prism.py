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
import math
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from stlverify.errors import ModelError, StlVerifyError
from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE, read_text
from stlverify.mdp.model import MDP

__all__ = ["DTMC_ACTION", "UNLABELLED", "load_jani", "load_prism", "parse_constants"]

#: The action of the choices that carry no label (PRISM's ``[]`` commands).
UNLABELLED = "[]"
#: The one action of a DTMC.
DTMC_ACTION = "step"
# the labels Storm adds to every model
_STORM_LABELS = ("init", "deadlock")


def _stormpy():
    try:
        import stormpy
    except ImportError:
        raise StlVerifyError(
            "reading PRISM and JANI models needs Storm: pip install 'stlverify[storm]' (stormpy)"
        ) from None
    return stormpy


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


def parse_constants(text: str | Mapping[str, Any] | None) -> dict[str, Any]:
    """Constant definitions from ``"N=4,p=0.3"`` text (as PRISM's ``-const``) or a mapping.

    Parameters
    ----------
    text : str, mapping of str to value, or None
        ``NAME=VALUE`` pairs separated by commas; values are integers, decimals (read exactly,
        as PRISM reads them) or ``true``/``false``.

    Returns
    -------
    dict of str to int, Fraction, float or bool

    Raises
    ------
    ModelError
        For a pair without ``=``, an empty name, a name given twice or a value that is not a
        number or a Boolean.

    Examples
    --------
    >>> parse_constants("N=4, p=0.25, fair=true")
    {'N': 4, 'p': Fraction(1, 4), 'fair': True}
    >>> parse_constants("N")
    Traceback (most recent call last):
    ...
    stlverify.errors.ModelError: constants: expected NAME=VALUE, got 'N'
    """
    if text is None:
        return {}
    if isinstance(text, Mapping):
        return {str(name): value for name, value in text.items()}
    if not isinstance(text, str):
        raise ModelError(f"constants: expected NAME=VALUE,... text or a mapping, got {text!r}")
    result: dict[str, Any] = {}
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        name, sep, value = part.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise ModelError(f"constants: expected NAME=VALUE, got {part!r}")
        if name in result:
            raise ModelError(f"constants: {name!r} given twice")
        if value in ("true", "false"):
            result[name] = value == "true"
        elif re.fullmatch(r"[+-]?\d+", value):
            result[name] = int(value)
        else:
            try:
                result[name] = Fraction(value)
            except (ValueError, ZeroDivisionError):
                raise ModelError(
                    f"constants: {name}: expected a number or true/false, got {value!r}"
                ) from None
    return result


def _expression(manager, stormpy, name: str, kind, value: Any):
    """Storm's expression for `value` as a constant of type `kind`, checked."""
    if kind.is_boolean:
        if not isinstance(value, bool | np.bool_):
            raise ModelError(f"constant {name} is a bool, got {value!r}")
        return manager.boolean(bool(value))
    if isinstance(value, bool | np.bool_):
        raise ModelError(f"constant {name} is a number, got {value!r}")
    if kind.is_integer:
        if isinstance(value, Fraction) and value.denominator == 1:
            value = int(value)
        if not isinstance(value, int | np.integer):
            raise ModelError(f"constant {name} is an int, got {value!r}")
        return manager.integer(int(value))
    try:
        exact = Fraction(value)
    except (TypeError, ValueError):
        raise ModelError(f"constant {name} is a double, got {value!r}") from None
    if not math.isfinite(float(exact)):
        raise ModelError(f"constant {name}: expected a finite number, got {value!r}")
    return manager.rational(stormpy.Rational(exact))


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

    Notes
    -----
    Storm builds the model quickly; copying its transitions out is a Python loop over its
    rows (stormpy offers no bulk access), about 4 µs per transition: 1.5 s for a 100 × 100
    grid (10⁴ states, 3.3·10⁵ transitions).
    """
    stormpy = _stormpy()
    where = os.fspath(path)
    text = read_text(path, what="PRISM file", error=ModelError, max_input_size=max_input_size)
    with _quiet(stormpy), tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / "model.prism"
        copy.write_text(text, encoding="utf-8")
        try:
            program = stormpy.parse_prism_program(
                str(copy), prism_compatibility=True, simplify=False
            )
        except RuntimeError as error:
            raise ModelError(f"{where}: {_storm_message(error)}") from None
        kind = program.model_type.name
        _check_model_type(kind, where)
        program = _define(program, stormpy, parse_constants(constants), where)
        return _build(stormpy, program, where, {label.name for label in program.labels})


def load_jani(
    path: str | os.PathLike[str],
    constants: str | Mapping[str, Any] | None = None,
    *,
    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
) -> MDP:
    """Build a JANI model with Storm and return it as an MDP (see the module docstring).

    JANI has no labels of its own: Storm turns transient Boolean variables into labels, and
    those become 0/1 signals as PRISM labels do. Parameters, returns and errors are those of
    :func:`load_prism`.
    """
    stormpy = _stormpy()
    where = os.fspath(path)
    text = read_text(path, what="JANI file", error=ModelError, max_input_size=max_input_size)
    with _quiet(stormpy):
        try:
            model, _ = stormpy.parse_jani_model_from_string(text)
        except RuntimeError as error:
            raise ModelError(f"{where}: {_storm_message(error)}") from None
        _check_model_type(model.model_type.name, where)
        model = _define(model, stormpy, parse_constants(constants), where)
        transient = {
            variable.name for variable in model.global_variables if variable.is_transient
        }
        return _build(stormpy, model, where, transient, transient=transient)


def _check_model_type(kind: str, where: str) -> None:
    if kind in ("MDP", "DTMC"):
        return
    names = {"CTMC": "a CTMC", "MA": "a Markov automaton", "CTMDP": "a CTMDP",
             "POMDP": "a POMDP", "SMG": "a stochastic game", "LTS": "an LTS"}
    raise ModelError(
        f"{where}: unsupported model type: {names.get(kind, kind)}; expected an MDP or a DTMC "
        "(stlverify's models are discrete-time and fully observed)"
    )


def _build(
    stormpy, description, where: str, own_labels: set[str], transient: set[str] = frozenset()
) -> MDP:
    """Build the explicit model as an MDP. `transient` variables (JANI's) have no value in a
    state: they are left out, and the transient Booleans come back as labels."""
    options = stormpy.BuilderOptions()
    options.set_build_state_valuations()
    options.set_build_choice_labels()
    options.set_build_all_labels()
    try:
        model = stormpy.build_model(description, options=options)
    except (RuntimeError, stormpy.exceptions.StormError) as error:
        raise ModelError(f"{where}: Storm cannot build the model: {_storm_message(error)}") \
            from None
    kind = model.model_type.name
    _check_model_type(kind, where)
    S = model.nr_states
    valuations = model.state_valuations
    signals: dict[str, np.ndarray] = {}
    for variable in sorted(valuations.get_all_variables(), key=lambda v: v.name):
        if variable.name in transient:
            continue
        values = valuations.get_values_states(variable)
        signals[variable.name] = np.array([float(value) for value in values], np.float64)
    variables = list(signals)
    labels = model.labeling
    for name in sorted(labels.get_labels(), key=lambda n: (n in _STORM_LABELS, n)):
        if name in signals:
            if name in _STORM_LABELS and name not in own_labels:
                continue  # Storm's own label yields to the program's variable
            raise ModelError(
                f"{where}: label {name!r} has the name of a variable: both would be the signal "
                f"{name!r}; rename one of them"
            )
        truth = np.zeros(S, np.float64)
        truth[list(labels.get_states(name))] = 1.0
        signals[name] = truth
    matrices, actions = _matrices(model, kind == "DTMC")
    initial_states = list(model.initial_states)
    columns = [
        [f"{name}={value:g}" for value in signals[name].tolist()] for name in variables
    ]
    names = [",".join(values) for values in zip(*columns)] if columns else None
    if names is not None and len(set(names)) != S:
        names = None
    initial = int(initial_states[0]) if len(initial_states) == 1 else None
    return MDP(matrices, signals, actions, initial, names)


def _matrices(model, dtmc: bool) -> tuple[list[sp.csr_matrix], list[str]]:
    """One CSR matrix per action: choice ``c`` of state ``s`` goes to the action of its label."""
    S = model.nr_states
    matrix = model.transition_matrix
    choice_labels = None if dtmc or not model.has_choice_labeling() else model.choice_labeling
    rows: dict[str, list[np.ndarray]] = {}
    columns: dict[str, list[np.ndarray]] = {}
    values: dict[str, list[np.ndarray]] = {}
    for s in range(S):  # a loop over Storm's rows: its matrix offers no bulk access
        seen: dict[str, int] = {}
        for choice in range(matrix.get_row_group_start(s), matrix.get_row_group_end(s)):
            if dtmc:
                name = DTMC_ACTION
            else:
                names = sorted(choice_labels.get_labels_of_choice(choice)) if choice_labels else []
                name = "+".join(names) if names else UNLABELLED
                seen[name] = seen.get(name, 0) + 1
                if seen[name] > 1:
                    name = f"{name}#{seen[name]}"
            entries = [(entry.column, entry.value) for entry in matrix.get_row(choice)]
            rows.setdefault(name, []).append(np.full(len(entries), s, np.int64))
            columns.setdefault(name, []).append(np.array([c for c, _ in entries], np.int64))
            values.setdefault(name, []).append(np.array([v for _, v in entries], np.float64))
    actions = sorted(rows)
    matrices = []
    for name in actions:
        built = sp.csr_matrix(
            (np.concatenate(values[name]),
             (np.concatenate(rows[name]), np.concatenate(columns[name]))),
            shape=(S, S),
        )
        built.sum_duplicates()
        built.sort_indices()
        matrices.append(built)
    return matrices, actions
