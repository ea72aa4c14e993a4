"""Model files: reading and writing MDPs as JSON (docs/semantics.md, "Model files").

The JSON format is one object::

    {"variables": ["x", "y"],
     "states": [[0.5, 0.5], [1.5, 0.5], ...],
     "actions": ["N", "S"],
     "transitions": [[state, action, next_state, probability], ...],
     "initial": 0}

``states[s]`` holds state ``s``'s values of the variables, in order. An action in
``transitions`` is either its index into ``actions`` or its name. Each
``(state, action, next_state)`` appears at most once; missing ones have probability 0. An action
with no transition from a state is disabled there; every other row must sum to 1 (tolerance
1e-9), and every state needs an enabled action (docs/semantics.md, "Model files").
``initial`` is optional, and so is ``state_names`` (a list of
unique strings, one per state). Anything else is refused with a
:class:`~stlverify.errors.ModelError` naming the first bad entry.

Reading is bounded: files past ``max_input_size`` bytes (:mod:`stlverify.inputs`) and numbers
of more than :data:`~stlverify.inputs.MAX_NUMBER_LENGTH` characters are refused before
anything is built from them.

For model checkers, :func:`export_drn` writes Storm's explicit DRN format (read back by
:func:`read_drn`) and :func:`export_prism` PRISM's explicit ``.tra``/``.sta``/``.lab`` files.
Both take the state labels as a mapping name -> Boolean array, so that this module knows
nothing of formulas; :mod:`stlverify.solve.unrolled` supplies the labels of Problem 1.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from stlverify.lazy import lazy_module
from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget, model_bytes
from stlverify.errors import ModelError
from stlverify.files import write_atomically
from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE, MAX_NUMBER_LENGTH, read_text
from stlverify.mdp.model import MDP
from stlverify.mdp.model import check_action_names as _check_action_names
from stlverify.mdp.model import check_state_index as _check_state_index
from stlverify.mdp.model import check_state_names as _check_state_names
from stlverify.mdp.model import describe as _describe
from stlverify.mdp.model import format_number as _format_number
from stlverify.mdp.model import is_integer as _is_integer
from stlverify.mdp.model import is_real as _is_real
from stlverify.mdp.model import matrices_from_entries as _matrices_from_entries

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = [
    "EXPORT_CHUNK_ENTRIES",
    "ExportCounts",
    "export_bytes",
    "export_drn",
    "export_prism",
    "load_model",
    "model_from_dict",
    "model_to_dict",
    "read_drn",
    "save_model",
]

# ============================================================================================
# JSON model files
# ============================================================================================

#: The keys a JSON model must have, and those it may have.
JSON_REQUIRED_KEYS = ("variables", "states", "actions", "transitions")
JSON_OPTIONAL_KEYS = ("initial", "state_names")


def load_model(
    path: str | os.PathLike[str],
    *,
    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
    deadlocks: str = "error",
) -> MDP:
    """Read an MDP from a JSON model file.

    Parameters
    ----------
    path : str or path-like
        The file, UTF-8 JSON in the format of this module's docstring (a byte-order mark is
        allowed). A pipe is read too; a device or a folder is refused.
    max_input_size : int
        Largest file accepted, in bytes (default 256 MiB).
    deadlocks : {"error", "self-loop"}
        A state without any transition: an error (default), or a self-loop under action 0,
        Storm's convention (as for :class:`~stlverify.mdp.model.MDP`).

    Returns
    -------
    MDP

    Raises
    ------
    ModelError
        If the file cannot be read, is larger than `max_input_size`, is not valid JSON (the
        message carries ``line:column``), holds a number of more than
        :data:`~stlverify.inputs.MAX_NUMBER_LENGTH` characters, or does not describe a valid
        MDP (the message names the first bad entry, e.g.
        ``model.json: transitions[17]: probability -0.1 is negative``).

    Examples
    --------
    >>> import json, pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "coin.json"
    >>> _ = path.write_text(json.dumps({
    ...     "variables": ["heads"], "states": [[0], [1]], "actions": ["flip"],
    ...     "transitions": [[0, 0, 0, 0.5], [0, "flip", 1, 0.5], [1, 0, 1, 1]],
    ...     "initial": 0}))
    >>> load_model(path)
    MDP(n_states=2, actions=('flip',), n_transitions=3, variables=('heads',), initial=0)
    """
    where = os.fspath(path)
    text = read_text(path, what="model file", error=ModelError, max_input_size=max_input_size)
    try:
        obj = json.loads(
            text,
            object_pairs_hook=_reject_duplicate_keys,
            parse_int=_json_int,
            parse_float=_json_float,
        )
    except json.JSONDecodeError as err:
        raise ModelError(f"{where}:{err.lineno}:{err.colno}: invalid JSON: {err.msg}") from None
    except RecursionError:
        raise ModelError(f"{where}: invalid model: JSON nested too deeply") from None
    except ModelError as err:
        if str(err).startswith(_TOO_LONG):  # the hook cannot know where the number is
            line, column = _number_position(text)
            raise ModelError(f"{where}:{line}:{column}: {err}") from None
        raise ModelError(f"{where}: {err}") from None
    try:
        return model_from_dict(obj, deadlocks=deadlocks)
    except ModelError as err:
        raise ModelError(f"{where}: {err}") from None


def save_model(mdp: MDP, path: str | os.PathLike[str]) -> None:
    """Write an MDP to a JSON model file, atomically.

    The text goes to a temporary file in the same directory, which then replaces `path`
    (``os.replace``), so readers see the old file or the new one, never half of one. Actions are
    written as indices, transitions ordered by state, action and next state, and probabilities
    and values with enough digits to read back exactly.

    Parameters
    ----------
    mdp : MDP
    path : str or path-like

    Raises
    ------
    OSError
        If the file cannot be written (nothing is left behind).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from stlverify.mdp import GridWorld
    >>> world = GridWorld(3, 2, initial=0)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "grid.json"
    >>> save_model(world, path)
    >>> load_model(path) == world
    True
    """
    if not isinstance(mdp, MDP):
        raise TypeError(f"save_model: expected an MDP, got {type(mdp).__name__}")
    write_atomically(path, _json_text(mdp))


def model_from_dict(obj: Mapping[str, Any], *, deadlocks: str = "error") -> MDP:
    """Build an MDP from a parsed JSON model (a dict in the format of this module's docstring).

    Entries are checked in the order variables, states, actions, transitions (entry by entry,
    then duplicates, then row sums by action and state), initial, state_names, and last a
    state without any transition (unless ``deadlocks="self-loop"``); the first bad one
    raises. An action with no transition from a state is disabled there.

    Raises
    ------
    ModelError
        Naming the first bad entry.

    Examples
    --------
    >>> model_from_dict({"variables": ["x"], "states": [[0.0], [1.0]], "actions": ["go"],
    ...                  "transitions": [[0, 0, 1, 1.0], [1, 0, 1, 1.0]]}).n_transitions
    2
    >>> model_from_dict({"variables": ["x"], "states": [[0.0], [1.0]], "actions": ["go"],
    ...                  "transitions": [[0, 0, 1, 1.0], [1, 0, 1, -0.1]]})
    Traceback (most recent call last):
    ...
    stlverify.errors.ModelError: transitions[1]: probability -0.1 is negative
    """
    if not isinstance(obj, Mapping):
        raise ModelError(f"expected a JSON object at the top level, got {_json_type(obj)}")
    for key in obj:
        if key not in JSON_REQUIRED_KEYS + JSON_OPTIONAL_KEYS:
            raise ModelError(
                f"unknown key {_describe(key)}; expected "
                f"{', '.join(JSON_REQUIRED_KEYS + JSON_OPTIONAL_KEYS)}"
            )
    for key in JSON_REQUIRED_KEYS:
        if key not in obj:
            raise ModelError(f"missing key {key!r}")

    variables = _names(obj["variables"], "variables", "variable")
    values = _states(obj["states"], variables)
    actions = obj["actions"]
    if not _is_list(actions):
        raise ModelError(f"actions: expected a list of names, got {_json_type(actions)}")
    if not actions:
        raise ModelError("actions: expected at least one action, got none")
    action_names = _check_action_names(list(actions), len(actions))
    n_states = values.shape[0]
    if not _is_list(obj["transitions"]):
        raise ModelError(
            f"transitions: expected a list of [state, action, next_state, probability], "
            f"got {_json_type(obj['transitions'])}"
        )
    matrices = _matrices_from_entries(n_states, action_names, obj["transitions"], "transitions")
    valuations = {name: values[:, i] for i, name in enumerate(variables)}
    initial = obj.get("initial")
    if initial is not None and not _is_integer(initial):
        raise ModelError(f"initial: expected a state index, got {_describe(initial)}")
    _check_state_index(initial, n_states, "initial state", optional=True)
    state_names = obj.get("state_names")
    if state_names is not None and not _is_list(state_names):
        raise ModelError(f"state_names: expected a list of names, got {_json_type(state_names)}")
    _check_state_names(state_names, n_states)
    return MDP.from_checked(
        matrices, valuations, action_names, initial, state_names, deadlocks=deadlocks
    )


def model_to_dict(mdp: MDP) -> dict[str, Any]:
    """The JSON model of an MDP, as plain Python lists, ints, floats and strings.

    Actions are given by index; transitions are ordered by state, action and next state.
    ``initial`` and ``state_names`` appear only if the model has them.

    Examples
    --------
    >>> mdp = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, actions=["go"], initial=0)
    >>> model_to_dict(mdp)  # doctest: +NORMALIZE_WHITESPACE
    {'variables': ['x'], 'states': [[0.0], [1.0]], 'actions': ['go'],
     'transitions': [[0, 0, 0, 0.5], [0, 0, 1, 0.5], [1, 0, 1, 1.0]], 'initial': 0}
    """
    states, actions, next_states, probabilities = (
        array.tolist() for array in _sorted_transitions(mdp)
    )
    obj: dict[str, Any] = {
        "variables": list(mdp.variables),
        "states": _state_values(mdp).tolist(),
        "actions": list(mdp.actions),
        "transitions": [list(entry) for entry in zip(states, actions, next_states, probabilities)],
    }
    if mdp.initial is not None:
        obj["initial"] = mdp.initial
    if mdp.state_names is not None:
        obj["state_names"] = list(mdp.state_names)
    return obj


def _json_text(mdp: MDP) -> str:
    """The JSON model file text: one state or transition per line, numbers exact."""
    dump = json.dumps
    lines = [
        "{",
        f'  "variables": {dump(list(mdp.variables))},',
        f'  "actions": {dump(list(mdp.actions))},',
    ]
    # repr of a Python float is the shortest text that reads back exactly, and valid JSON (the
    # model holds no inf or nan).
    rows = ["    [" + ", ".join(map(repr, row)) + "]" for row in _state_values(mdp).tolist()]
    lines.append('  "states": [')
    lines.append(",\n".join(rows))
    lines.append("  ],")
    entries = zip(*(array.tolist() for array in _sorted_transitions(mdp)))
    lines.append('  "transitions": [')
    lines.append(",\n".join(f"    [{s}, {a}, {t}, {p!r}]" for s, a, t, p in entries))
    tail = []
    if mdp.initial is not None:
        tail.append(f'  "initial": {mdp.initial}')
    if mdp.state_names is not None:
        tail.append(f'  "state_names": {dump(list(mdp.state_names))}')
    lines.append("  ]" + ("," if tail else ""))
    lines.extend(line + ("," if i < len(tail) - 1 else "") for i, line in enumerate(tail))
    lines.append("}")
    return "\n".join(lines) + "\n"


def _names(value: Any, where: str, what: str) -> list[str]:
    if not _is_list(value):
        raise ModelError(f"{where}: expected a list of names, got {_json_type(value)}")
    seen: dict[str, int] = {}
    for i, name in enumerate(value):
        if not isinstance(name, str) or not name:
            raise ModelError(f"{where}[{i}]: expected a non-empty string, got {_describe(name)}")
        if name in seen:
            raise ModelError(
                f"{where}[{i}]: duplicate {what} {name!r} (also {where}[{seen[name]}])"
            )
        seen[name] = i
    return list(value)


def _states(value: Any, variables: list[str]) -> np.ndarray:
    """The state values as a float array of shape (S, V)."""
    if not _is_list(value):
        raise ModelError(f"states: expected a list of value lists, got {_json_type(value)}")
    if not value:
        raise ModelError("states: expected at least one state, got none")
    n = len(variables)
    expected = f"{n} value{'s' if n != 1 else ''} ({', '.join(variables) or 'no variables'})"
    for s, row in enumerate(value):
        if not _is_list(row):
            raise ModelError(f"states[{s}]: expected a list of {expected}, got {_describe(row)}")
        if len(row) != n:
            raise ModelError(f"states[{s}]: expected {expected}, got {len(row)}")
        for i, v in enumerate(row):
            if not _is_real(v):
                raise ModelError(
                    f"states[{s}][{i}]: value {_describe(v)} of variable {variables[i]!r} is "
                    f"not a number"
                )
            if not np.isfinite(v):
                raise ModelError(
                    f"states[{s}][{i}]: value {v} of variable {variables[i]!r} is not finite"
                )
    return np.array(value, dtype=np.float64).reshape(len(value), n)


def _reject_duplicate_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    obj: dict[str, Any] = {}
    for key, value in pairs:
        if key in obj:
            raise ModelError(f"duplicate key {key!r} in a JSON object")
        obj[key] = value
    return obj


_TOO_LONG = "a number of"


def _check_number_length(text: str) -> None:
    if len(text) > MAX_NUMBER_LENGTH:
        raise ModelError(
            f"{_TOO_LONG} {len(text)} characters; expected at most {MAX_NUMBER_LENGTH}"
        )


def _json_int(text: str) -> int:
    _check_number_length(text)
    return int(text)


def _json_float(text: str) -> float:
    _check_number_length(text)
    return float(text)


def _number_position(text: str) -> tuple[int, int]:
    """Line and column of the first number longer than MAX_NUMBER_LENGTH in `text`."""
    match = re.search(rf"[-+0-9.eE]{{{MAX_NUMBER_LENGTH + 1},}}", text)
    offset = match.start() if match else 0
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def _is_list(value: Any) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, (str, bytes))


def _json_type(value: Any) -> str:
    if isinstance(value, Mapping):
        return "an object"
    if _is_list(value):
        return "a list"
    if isinstance(value, str):
        return f"a string {_describe(value)}"
    if value is None:
        return "null"
    return _describe(value)


# ============================================================================================
# Export to Storm's DRN and PRISM's explicit files
# ============================================================================================

#: Transitions the exporters turn into text at a time (and states, for PRISM's ``.sta`` and
#: ``.lab``): the files are written a chunk at a time, so an export's memory does not grow
#: with the model.
EXPORT_CHUNK_ENTRIES = 2**15
# Bytes while a chunk is built, measured with tracemalloc and rounded up: per transition (its
# numbers as Python objects, its line, its slot in the list or object array, its share of the
# joined chunk and of the UTF-8 copy), per other line, and per value of a valuation.
_BYTES_PER_ENTRY = 400
_BYTES_PER_LINE = 160
_BYTES_PER_VALUE = 120
_EXPORT_FIXED = 256 * 2**10


def export_bytes(mdp: MDP, n_labels: int = 1) -> int:
    """Bytes an export of `mdp` allocates at most, on top of the model: a chunk's text.

    :func:`export_drn` and :func:`export_prism` write a chunk of states at a time (about
    :data:`EXPORT_CHUNK_ENTRIES` transitions, or one state with more), so this does not grow
    with the model but for the labels' Boolean arrays (one byte per state and label).

    Examples
    --------
    >>> small = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, initial=0)
    >>> export_bytes(small) < 2**20
    True
    """
    S, A = mdp.n_states, mdp.n_actions
    widest = max(int(np.diff(matrix.indptr).max()) for matrix in mdp.transitions)
    entries = min(mdp.n_transitions, max(EXPORT_CHUNK_ENTRIES, A * widest))
    # besides the entries: at most as many action lines, and per state its state line and
    # valuation comment (PRISM's .sta: a chunk of states, a line each)
    states = min(S, EXPORT_CHUNK_ENTRIES)
    lines = entries + 2 * states
    values = states * max(1, len(mdp.variables))
    return (
        entries * _BYTES_PER_ENTRY
        + lines * _BYTES_PER_LINE
        + values * _BYTES_PER_VALUE
        + S * (n_labels + 2)
        + _EXPORT_FIXED
    )


def _reserve_export(mdp: MDP, labels: dict[str, np.ndarray], memory_budget: int) -> None:
    """Refuse an export whose text would not fit `memory_budget` next to the model."""
    budget = MemoryBudget(memory_budget, used=model_bytes(mdp))
    budget.reserve(
        export_bytes(mdp, len(labels)),
        f"the export's text (chunks of {EXPORT_CHUNK_ENTRIES} of {mdp.n_transitions} transitions)",
    )

#: Label names the exporters accept: identifiers, as PRISM requires; Storm reads them unquoted.
_LABEL_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
#: A DRN label: quoted (no quotes inside) or a run of non-blank characters (Storm's rule).
_DRN_LABEL = re.compile(r'"([^"]+?)"(?=\s|$|")|([^\s"]+?)(?=\s|$)')


@dataclass(frozen=True)
class ExportCounts:
    """What an export wrote.

    Attributes
    ----------
    states : int
        Number of states.
    choices : int
        Number of enabled (state, action) pairs (:attr:`MDP.enabled`), one choice each; a
        disabled action makes no choice.
    transitions : int
        Number of positive probabilities over all choices.
    paths : tuple of Path
        The files written.
    """

    states: int
    choices: int
    transitions: int
    paths: tuple[Path, ...]


def export_drn(
    mdp: MDP,
    path: str | os.PathLike[str],
    labels: Mapping[str, Any] | None = None,
    *,
    valuations: bool = True,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> ExportCounts:
    """Write an MDP in Storm's explicit DRN format, atomically.

    The file has the header sections Storm's ``DirectEncodingParser`` reads, in order
    ``@type: MDP``, ``@parameters`` and ``@reward_models`` (each followed by an empty line:
    no parameters, no rewards), ``@nr_states``, ``@nr_choices`` and ``@model``; then per state
    ``state i`` followed by its labels, and per enabled action a line ``action j`` indented by
    one tab (j the action's index; a disabled action has no choice, so a state has one
    choice per action it offers, :attr:`MDP.enabled`) with one line ``k : p``
    indented by two tabs per successor k, in ascending k. Probabilities are written with
    :func:`repr`, the shortest text that reads back as the same double. Action names and,
    with `valuations`, each state's values are written as ``//`` comments, which Storm skips.

    Parameters
    ----------
    mdp : MDP
    path : str or path-like
    labels : mapping of str to array_like of bool, shape ``(S,)``, optional
        State labels, e.g. ``{"accept": ...}``. Storm takes its initial states from the label
        ``init``; when absent it marks ``mdp.initial``. Names must be identifiers.
    valuations : bool, optional
        Write ``//[x=0.5, y=1.5]`` after each state line (default True).
    memory_budget : int, optional
        Bytes the model and the export may take together (default 4 GiB). The text is written
        a chunk of states at a time, so the export takes a few MB whatever the model's size
        (:func:`export_bytes`).

    Returns
    -------
    ExportCounts

    Raises
    ------
    ModelError
        If a label is malformed, or there is neither an ``init`` label nor an initial state.
    SizeError
        Before writing anything, if the model and the export would exceed `memory_budget`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> mdp = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, actions=["go"], initial=0)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "coin.drn"
    >>> counts = export_drn(mdp, path, {"goal": [False, True]})
    >>> counts.states, counts.choices, counts.transitions
    (2, 2, 3)
    >>> print(path.read_text().expandtabs(4), end="")
    // Exported by stlverify
    // actions: 0="go"
    @type: MDP
    @parameters
    <BLANKLINE>
    @reward_models
    <BLANKLINE>
    @nr_states
    2
    @nr_choices
    2
    @model
    state 0 init
    //[x=0]
        action 0
            0 : 0.5
            1 : 0.5
    state 1 goal
    //[x=1]
        action 0
            1 : 1.0
    """
    checked = _export_labels(mdp, labels)
    _reserve_export(mdp, checked, memory_budget)
    write_atomically(path, lambda stream: _write_drn(stream, mdp, checked, valuations))
    return ExportCounts(
        mdp.n_states, int(mdp.enabled.sum()), mdp.n_transitions, (Path(path),)
    )


def _write_drn(
    stream: BinaryIO, mdp: MDP, labels: dict[str, np.ndarray], valuations: bool
) -> None:
    """Write the DRN file to `stream`: the header, then the body a chunk of states at a time."""
    S, A = mdp.n_states, mdp.n_actions
    header = [
        "// Exported by stlverify",
        "// actions: " + " ".join(f"{a}={json.dumps(name)}" for a, name in enumerate(mdp.actions)),
        "@type: MDP",
        "@parameters",
        "",
        "@reward_models",
        "",
        "@nr_states",
        str(S),
        "@nr_choices",
        str(int(mdp.enabled.sum())),
        "@model",
    ]
    stream.write(("\n".join(header) + "\n").encode("utf-8"))
    per_state = 2 if valuations else 1  # the state line and its valuation comment
    for lo, hi, states, actions, next_states, probabilities in _transition_chunks(mdp):
        n = hi - lo
        # One choice per enabled (state, action) pair, none for a disabled one (its row is
        # empty); every enabled pair has an entry. Choice g (the g-th enabled pair from the
        # chunk's first state, in the order state, action) is preceded by its action line,
        # g earlier action lines and (s + 1) · per_state state lines.
        local = states - lo
        offered = mdp.enabled[lo:hi].ravel()  # pair s·A + a, s counted from lo
        pairs = np.flatnonzero(offered)
        choice_of = np.cumsum(offered) - 1
        group = choice_of[local * A + actions]
        entry_line = np.arange(len(states)) + (local + 1) * per_state + group + 1
        n_choices = len(pairs)
        first_entry = np.searchsorted(group, np.arange(n_choices))
        action_line = first_entry + (pairs // A + 1) * per_state + np.arange(n_choices)
        # every state has an enabled action: its first choice follows its state line(s)
        state_line = action_line[np.searchsorted(pairs // A, np.arange(n))] - per_state
        body = np.empty(len(states) + n_choices + n * per_state, dtype=object)
        body[entry_line] = [
            f"\t\t{k} : {p!r}" for k, p in zip(next_states.tolist(), probabilities.tolist())
        ]
        body[action_line] = [f"\taction {a}" for a in (pairs % A).tolist()]
        suffix = np.full(n, "", dtype=object)
        for name, marked in labels.items():  # a loop over labels
            here = marked[lo:hi]
            suffix[here] = suffix[here] + " " + name
        body[state_line] = [f"state {lo + s}{text}" for s, text in enumerate(suffix.tolist())]
        if valuations:
            columns = [
                [
                    f"{_variable_text(name)}={_format_number(v)}"
                    for v in mdp.signal[name][lo:hi].tolist()
                ]
                for name in mdp.variables
            ]
            body[state_line + 1] = [
                "//[" + ", ".join(values) + "]" for values in zip(*columns)
            ] or ["//[]"] * n
        stream.write(("\n".join(body.tolist()) + "\n").encode("utf-8"))


def _variable_text(name: str) -> str:
    return name if _LABEL_NAME.match(name) else json.dumps(name)


def read_drn(
    path: str | os.PathLike[str], *, max_input_size: int = DEFAULT_MAX_INPUT_SIZE
) -> tuple[tuple[sp.csr_matrix, ...], dict[str, np.ndarray]]:
    """Read an MDP from a DRN file: one transition matrix per action position, and the labels.

    A choice labelled ``action j`` with j a number, as :func:`export_drn` writes them, goes to
    matrix j; an action a state has no choice for is disabled there (its row is empty). If
    any label is not a number, choice j of each state goes to matrix j, so every state must
    have the same number of choices. Rewards in ``[...]`` are read past and ignored;
    parameters and placeholders are refused.

    Parameters
    ----------
    path : str or path-like
    max_input_size : int
        Largest file accepted, in bytes (default 256 MiB).

    Returns
    -------
    matrices : tuple of scipy.sparse.csr_matrix, each of shape ``(S, S)``
        In canonical form (sorted indices, no stored zeros).
    labels : dict of str to ndarray of bool, shape ``(S,)``
        In the order the labels first occur.

    Raises
    ------
    ModelError
        If the file cannot be read or is larger than `max_input_size`, or is not an MDP in
        DRN, naming the line.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> mdp = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]}, initial=0)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "coin.drn"
    >>> _ = export_drn(mdp, path, {"goal": [False, True]})
    >>> matrices, labels = read_drn(path)
    >>> matrices[0].toarray().tolist(), {name: marked.tolist() for name, marked in labels.items()}
    ([[0.5, 0.5], [0.0, 1.0]], {'init': [True, False], 'goal': [False, True]})
    """
    where = os.fspath(path)
    lines = read_text(
        path, what="DRN file", error=ModelError, max_input_size=max_input_size
    ).splitlines()
    sizes: dict[str, int] = {}
    position = 0
    model_type = None
    while position < len(lines):
        line = lines[position].rstrip()
        position += 1
        if not line or line.startswith("//"):
            continue
        if line.startswith("@type: "):
            model_type = line[len("@type: ") :].strip()
            if model_type != "MDP":
                raise ModelError(f"{where}:{position}: expected @type: MDP, got {model_type!r}")
        elif line.startswith("@value_type: "):
            if line.split(":", 1)[1].strip() != "double":
                raise ModelError(f"{where}:{position}: expected double values, got {line!r}")
        elif line in ("@parameters", "@reward_models"):
            following = lines[position].strip() if position < len(lines) else ""
            position += 1
            if line == "@parameters" and following:
                raise ModelError(f"{where}:{position}: parametric models are not supported")
        elif line in ("@nr_states", "@nr_choices"):
            text = lines[position].strip() if position < len(lines) else ""
            position += 1
            if not text.isdigit():
                raise ModelError(f"{where}:{position}: {line}: expected a count, got {text!r}")
            sizes[line] = int(text)
        elif line == "@model":
            break
        else:
            raise ModelError(f"{where}:{position}: unexpected line {line!r} in the DRN header")
    else:
        raise ModelError(f"{where}: no @model section")
    if model_type is None or "@nr_states" not in sizes:
        raise ModelError(f"{where}: @type and @nr_states must come before @model")
    n_states = sizes["@nr_states"]

    sources: list[int] = []
    choices: list[int] = []
    targets: list[int] = []
    values: list[float] = []
    n_choices = np.zeros(n_states, np.int64)
    # ``action j`` with j an index puts the choice in matrix j (the action is disabled where
    # a state has no such choice); any other label goes by position, choice j to matrix j
    positional: list[int] = []  # per choice in the file, its position in its state
    indexed: list[int] = []  # and its label, while every label so far is an index
    taken: set[int] = set()  # the labels of the current state
    named = False
    labels: dict[str, np.ndarray] = {}
    state = -1
    choice = -1
    for number, raw in enumerate(lines[position:], position + 1):  # a parser reads lines
        if not raw or raw.startswith("//"):
            continue
        line = raw.strip()
        if not line:
            continue
        if line.startswith("state "):
            fields = line[len("state ") :].split(" ", 1)
            if fields[0] != str(state + 1):
                raise ModelError(f"{where}:{number}: expected state {state + 1}, got {fields[0]!r}")
            state += 1
            if state >= n_states:
                raise ModelError(f"{where}:{number}: more states than @nr_states = {n_states}")
            choice = -1
            taken = set()
            rest = fields[1] if len(fields) > 1 else ""
            if rest.startswith("["):
                rest = rest[rest.index("]") + 1 :] if "]" in rest else ""
            for match in _DRN_LABEL.finditer(rest):
                name = match.group(1) or match.group(2)
                if name not in labels:
                    labels[name] = np.zeros(n_states, bool)
                labels[name][state] = True
        elif line.startswith("action "):
            if state < 0:
                raise ModelError(f"{where}:{number}: action before the first state")
            choice += 1
            n_choices[state] = choice + 1
            label = line[len("action ") :].strip()
            if label.startswith("[") and "]" in label:  # rewards come first
                label = label[label.index("]") + 1 :].strip()
            if label.isdigit() and not named:
                if int(label) in taken:
                    raise ModelError(f"{where}:{number}: action {label} twice in state {state}")
                taken.add(int(label))
                indexed.append(int(label))
            else:
                named = True
            positional.append(choice)
        else:
            target, colon, value = line.partition(":")
            if not colon or choice < 0:
                raise ModelError(
                    f"{where}:{number}: expected 'state', 'action' or 'k : p', got {line!r}"
                )
            try:
                targets.append(int(target))
                values.append(float(value))
            except ValueError:
                raise ModelError(f"{where}:{number}: expected 'k : p', got {line!r}") from None
            sources.append(state)
            choices.append(len(positional) - 1)
    if state + 1 != n_states:
        raise ModelError(f"{where}: @nr_states is {n_states}, but the model has {state + 1} states")
    if named and n_states and (n_choices != n_choices[0]).any():
        odd = int(np.argmax(n_choices != n_choices[0]))
        raise ModelError(
            f"{where}: state {odd} has {n_choices[odd]} choices, state 0 has {n_choices[0]}; "
            "expected the same actions in every state"
        )
    if "@nr_choices" in sizes and sizes["@nr_choices"] != int(n_choices.sum()):
        raise ModelError(
            f"{where}: @nr_choices is {sizes['@nr_choices']}, but the model has "
            f"{int(n_choices.sum())} choices"
        )
    matrix_of = np.array(positional if named else indexed, np.int64)
    source, which, target, value = (
        np.array(sources, np.int64),
        matrix_of[np.array(choices, np.int64)],
        np.array(targets, np.int64),
        np.array(values, np.float64),
    )
    if len(target) and (target.min() < 0 or target.max() >= n_states):
        raise ModelError(f"{where}: a successor state is out of range 0..{n_states - 1}")
    matrices = []
    n_matrices = int(n_choices[0]) if named or not len(matrix_of) else int(matrix_of.max()) + 1
    for j in range(n_matrices if n_states else 0):
        mine = which == j
        matrix = sp.csr_matrix(
            (value[mine], (source[mine], target[mine])), shape=(n_states, n_states)
        )
        matrix.sum_duplicates()
        matrix.eliminate_zeros()
        matrices.append(matrix)
    return tuple(matrices), labels


def export_prism(
    mdp: MDP,
    prefix: str | os.PathLike[str],
    labels: Mapping[str, Any] | None = None,
    *,
    variables: Sequence[str] | None = None,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> ExportCounts:
    """Write an MDP as PRISM's explicit files ``prefix.tra``, ``prefix.sta`` and ``prefix.lab``.

    The formats are those of PRISM's manual (appendix "Explicit Model Files") as its importer
    reads them: ``.tra`` starts with ``states choices transitions`` and has one line
    ``s a s' p`` per transition, ordered by state, choice and next state — the choice being
    the action's rank among those the state offers (its index when every action is enabled;
    a disabled action has no choice). When some state does not offer every action, each line
    also names its action, PRISM's optional fifth field ``s a s' p name``, so that a choice's
    action is known although its number is a rank (the unlabelled action ``[]`` of a PRISM
    model is written without a name, as PRISM writes it);
    ``.sta`` starts with ``(v1,...,vn)`` and has one line ``i:(x1,...,xn)`` per state;
    ``.lab`` starts with the declarations ``0="init" 1="deadlock" 2="..." ...`` and has a line
    ``s: i j ...`` for each state with a label. Fields are separated by single spaces, as
    PRISM splits them. Each file is written atomically.

    Parameters
    ----------
    mdp : MDP
    prefix : str or path-like
        The three files are `prefix` with ``.tra``, ``.sta`` and ``.lab`` appended.
    labels : mapping of str to array_like of bool, shape ``(S,)``, optional
        As for :func:`export_drn`; ``init`` defaults to ``mdp.initial``.
    variables : sequence of str, optional
        The valuations to write to ``.sta`` (default all). PRISM's state variables are
        integers, so each must have whole-number values. A model without variables gets one,
        ``s``, the state index.
    memory_budget : int, optional
        As for :func:`export_drn`.

    Returns
    -------
    ExportCounts
        ``paths`` are the ``.tra``, ``.sta`` and ``.lab`` files.

    Raises
    ------
    ModelError
        For a malformed label, no initial state, an unknown variable, or one whose values are
        not whole numbers; on a model with disabled actions, an action name with white space.
    SizeError
        Before writing anything, if the model and the export would exceed `memory_budget`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> mdp = MDP([[[0.5, 0.5], [0.0, 1.0]], [[1.0, 0.0], [0.0, 1.0]]], {"x": [0.0, 1.0]},
    ...           initial=0)
    >>> prefix = pathlib.Path(tempfile.mkdtemp()) / "coin"
    >>> counts = export_prism(mdp, prefix, {"goal": [False, True]})
    >>> counts.states, counts.choices, counts.transitions
    (2, 4, 5)
    >>> for path in counts.paths:
    ...     print(path.read_text(), end="")
    2 4 5
    0 0 0 0.5
    0 0 1 0.5
    0 1 0 1.0
    1 0 1 1.0
    1 1 1 1.0
    (x)
    0:(0)
    1:(1)
    0="init" 1="deadlock" 2="goal"
    0: 0
    1: 2

    With ``stay`` disabled in state 1, state 1's one choice is number 0, and its name says
    that it is ``go``:

    >>> masked = MDP([[[0.5, 0.5], [0.0, 1.0]], [[1.0, 0.0], [0.0, 0.0]]], {"x": [0.0, 1.0]},
    ...              actions=["go", "stay"], initial=0)
    >>> print(export_prism(masked, prefix).paths[0].read_text(), end="")
    2 3 4
    0 0 0 0.5 go
    0 0 1 0.5 go
    0 1 0 1.0 stay
    1 0 1 1.0 go
    """
    checked = _export_labels(mdp, labels)
    S = mdp.n_states
    names = list(mdp.variables) if variables is None else list(variables)
    if isinstance(variables, str):
        raise ModelError(f"variables: expected a list of names, got the string {variables!r}")
    columns = []
    for name in names:
        if name not in mdp.signal:
            raise ModelError(
                f"variables: unknown variable {name!r}; the model has "
                f"{', '.join(map(repr, mdp.variables)) or 'none'}"
            )
        if not _LABEL_NAME.match(name):
            raise ModelError(f"variable {name!r}: PRISM needs an identifier as a variable name")
        values = mdp.signal[name]
        whole = values == np.round(values)
        if not whole.all():
            s = int(np.argmin(whole))
            raise ModelError(
                f"variable {name!r} has the value {_format_number(values[s])} in state {s}; "
                "PRISM's state variables are integers (choose others with variables=...)"
            )
        columns.append(values)
    if not names:
        names, columns = ["s"], [np.arange(S, dtype=np.float64)]

    # init and deadlock come first, as PRISM writes them; every state has an enabled action,
    # so no state is a deadlock unless the caller says so.
    declared = {"init": checked["init"], "deadlock": np.zeros(S, bool)}
    declared.update(checked)
    _reserve_export(mdp, declared, memory_budget)

    # a choice's index is the action's rank among those its state offers (PRISM numbers the
    # choices of each state from 0): the action index itself when every action is enabled
    rank = np.cumsum(mdp.enabled, axis=1) - 1
    # where a rank is not the action's index, the line names the action (PRISM's fifth field)
    suffix = [""] * mdp.n_actions
    if not mdp.all_enabled:
        for a, name in enumerate(mdp.actions):
            if re.search(r"\s", name) or not name:
                raise ModelError(
                    f"action {name!r}: PRISM's .tra names actions without white space"
                )
            suffix[a] = "" if name == "[]" else f" {name}"

    def write_tra(stream: BinaryIO) -> None:
        stream.write(f"{S} {int(mdp.enabled.sum())} {mdp.n_transitions}\n".encode())
        for _, _, states, actions, next_states, probabilities in _transition_chunks(mdp):
            choices = rank[states, actions]
            lines = [
                f"{s} {c} {t} {p!r}{suffix[a]}\n"
                for s, c, t, p, a in zip(
                    states.tolist(), choices.tolist(), next_states.tolist(),
                    probabilities.tolist(), actions.tolist(),
                )
            ]
            stream.write("".join(lines).encode("utf-8"))

    def write_sta(stream: BinaryIO) -> None:
        stream.write(("(" + ",".join(names) + ")\n").encode("utf-8"))
        for lo in range(0, S, EXPORT_CHUNK_ENTRIES):  # a loop over chunks of states
            texts = [
                [str(int(v)) for v in column[lo : lo + EXPORT_CHUNK_ENTRIES].tolist()]
                for column in columns
            ]
            rows = zip(*texts)
            lines = [f"{lo + s}:(" + ",".join(values) + ")\n" for s, values in enumerate(rows)]
            stream.write("".join(lines).encode("utf-8"))

    def write_lab(stream: BinaryIO) -> None:
        declarations = " ".join(f'{i}="{name}"' for i, name in enumerate(declared))
        stream.write((declarations + "\n").encode("utf-8"))
        for lo in range(0, S, EXPORT_CHUNK_ENTRIES):  # a loop over chunks of states
            hi = min(S, lo + EXPORT_CHUNK_ENTRIES)
            ids = np.full(hi - lo, "", dtype=object)
            for i, marked in enumerate(declared.values()):  # a loop over labels
                here = marked[lo:hi]
                ids[here] = ids[here] + f" {i}"
            lines = [f"{lo + s}:{text}\n" for s, text in enumerate(ids.tolist()) if text]
            stream.write("".join(lines).encode("utf-8"))

    paths = tuple(Path(os.fspath(prefix) + extension) for extension in (".tra", ".sta", ".lab"))
    for target, writer in zip(paths, (write_tra, write_sta, write_lab)):
        write_atomically(target, writer)
    return ExportCounts(S, int(mdp.enabled.sum()), mdp.n_transitions, paths)


def _export_labels(mdp: MDP, labels: Mapping[str, Any] | None) -> dict[str, np.ndarray]:
    """Checked Boolean label arrays, ``init`` first (from ``mdp.initial`` if not given)."""
    S = mdp.n_states
    if labels is not None and not isinstance(labels, Mapping):
        raise ModelError(f"labels: expected a mapping name -> Booleans, got {_describe(labels)}")
    checked: dict[str, np.ndarray] = {}
    for name, given in (labels or {}).items():
        if not isinstance(name, str) or not _LABEL_NAME.match(name):
            raise ModelError(
                f"label {_describe(name)}: expected an identifier (letters, digits and _, not "
                "starting with a digit), as PRISM requires"
            )
        marked = np.asarray(given)
        if marked.shape != (S,):
            raise ModelError(
                f"label {name!r}: expected {S} Booleans (one per state), got shape {marked.shape}"
            )
        if marked.dtype != bool:
            if marked.dtype.kind not in "iu" or not np.isin(marked, (0, 1)).all():
                raise ModelError(f"label {name!r}: expected Booleans, got {marked.dtype} values")
            marked = marked.astype(bool)
        checked[name] = marked
    if "init" not in checked:
        if mdp.initial is None:
            raise ModelError(
                "no initial state: give an 'init' label or a model with an initial state"
            )
        init = np.zeros(S, bool)
        init[mdp.initial] = True
        checked["init"] = init
    elif not checked["init"].any():
        raise ModelError("label 'init' marks no state; Storm and PRISM need an initial state")
    return {"init": checked.pop("init"), **checked}


# ============================================================================================
# Shared by every format
# ============================================================================================


def _sorted_transitions(mdp: MDP) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All positive probabilities ordered by state, then action, then next state.

    Returns
    -------
    states, actions, next_states : int arrays of shape (n_transitions,)
    probabilities : float array of shape (n_transitions,)
    """
    parts = []
    for a, matrix in enumerate(mdp.transitions):
        coo = matrix.tocoo()
        parts.append((coo.row, np.full(coo.nnz, a), coo.col, coo.data))
    states, actions, next_states, probabilities = (
        np.concatenate([part[i] for part in parts]) for i in range(4)
    )
    order = np.lexsort((next_states, actions, states))
    return (
        states[order].astype(np.int64),
        actions[order].astype(np.int64),
        next_states[order].astype(np.int64),
        probabilities[order],
    )


def _transition_chunks(
    mdp: MDP,
) -> Iterator[tuple[int, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The positive probabilities a chunk of states at a time, ordered as in a file.

    Yields ``(lo, hi, states, actions, next_states, probabilities)`` for consecutive state
    ranges ``lo:hi`` covering all states, each holding about :data:`EXPORT_CHUNK_ENTRIES`
    entries (at least one state), ordered by state, then action, then next state. The
    exporters write one chunk before building the next, so their memory does not grow with
    the model.
    """
    S = mdp.n_states
    matrices = mdp.transitions
    lo = 0
    while lo < S:  # a loop over chunks of states
        base = sum(int(matrix.indptr[lo]) for matrix in matrices)
        # the last hi whose entries from lo fit the chunk, by bisection on the row pointers
        low, high = lo + 1, S
        while low < high:
            middle = (low + high + 1) // 2
            if sum(int(m.indptr[middle]) for m in matrices) - base <= EXPORT_CHUNK_ENTRIES:
                low = middle
            else:
                high = middle - 1
        hi = low
        parts = []
        for a, matrix in enumerate(matrices):  # a loop over actions
            begin, stop = int(matrix.indptr[lo]), int(matrix.indptr[hi])
            degree = np.diff(matrix.indptr[lo : hi + 1])
            parts.append((
                np.repeat(np.arange(lo, hi, dtype=np.int64), degree),
                np.full(stop - begin, a, np.int64),
                matrix.indices[begin:stop].astype(np.int64),
                matrix.data[begin:stop],
            ))
        states, actions, next_states, probabilities = (
            np.concatenate([part[i] for part in parts]) for i in range(4)
        )
        order = np.lexsort((next_states, actions, states))
        yield lo, hi, states[order], actions[order], next_states[order], probabilities[order]
        lo = hi


def _state_values(mdp: MDP) -> np.ndarray:
    """The valuations as a float array of shape (S, V), columns in variable order."""
    columns = [mdp.signal[name] for name in mdp.variables]
    if not columns:
        return np.zeros((mdp.n_states, 0))
    return np.column_stack(columns)


