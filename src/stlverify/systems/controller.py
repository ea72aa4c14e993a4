"""The controller file, format ``stlverify-controller/1``: self-contained, runnable without stlverify.

A JSON object with

- ``"format": "stlverify-controller/1"``;
- ``states``: the state variables' names;
- ``edges``: per axis, the partition's edges; cells are numbered in C order over the axes,
  the last axis fastest; a cell is ``[e_k, e_{k+1})`` per axis, closed at the upper end;
- ``inputs``: the input vectors;
- ``predicates``: the atomic predicates, in order, as text such as ``x1 > 2.5``;
- ``monitor``: ``initial``; ``next[m][letter]``, ``letter`` the string of 0s and 1s giving
  each predicate's truth at the current state, in the order of ``predicates``; ``verdict[m]``,
  one of ``open``, ``accepted``, ``rejected``;
- ``table[t][m][c]``: an input index, for ``t = 0 … T − 1``; ``table[t][m]`` is ``null``
  where monitor state m cannot occur at time t or is decided there.

Semantics: at time t, let m be the monitor state after reading the letters of
``x_0 … x_{t−1}`` (``initial`` at t = 0) and c the cell containing ``x_t``. Apply
``inputs[table[t][m][c]]``. Once m is decided, or outside the domain, any input will do
(:class:`Controller` applies input 0).

Examples
--------
>>> from stlverify.systems.system import system_from_dict
>>> from stlverify.systems.partition import uniform_partition
>>> from stlverify.systems.abstraction import abstract
>>> from stlverify.systems.induction import certify_system
>>> system = system_from_dict({"states": ["x"], "domain": [[0, 10]],
...     "dynamics": {"A": [[1.0]], "B": [[1.0]]}, "inputs": [[-1], [0], [1]],
...     "noise": {"std": [0.2]}})
>>> spec = "F[0,5] (x > 7)"
>>> result = certify_system(abstract(system, uniform_partition([[0, 10]], 50)), spec)
>>> data = controller_document(result)
>>> data["format"], data["predicates"], data["monitor"]["verdict"][:2]
('stlverify-controller/1', ['x > 7'], ['open', 'accepted'])
>>> controller = Controller.from_document(data)
>>> controller.inputs[controller.choose(0, np.array([0]), np.array([[4.0]]))[0]].tolist()
[1.0]
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET
from stlverify.errors import PolicyError, SizeError
from stlverify.files import write_atomically
from stlverify.inputs import DEFAULT_MAX_INPUT_SIZE, read_text
from stlverify.monitors.compiled import Verdict
from stlverify.stl.parse import parse
from stlverify.stl.ast import Predicate

__all__ = ["FORMAT", "Controller", "controller_document", "write_controller",
           "load_controller"]

#: The format tag of the controller file.
FORMAT = "stlverify-controller/1"

_VERDICTS = {Verdict.OPEN: "open", Verdict.ACCEPTED: "accepted", Verdict.REJECTED: "rejected"}


def controller_document(result) -> dict:
    """The controller file's content for a :class:`~stlverify.systems.induction.SystemCertificate`."""
    monitor = result.monitor
    letters = ["".join("1" if v else "0" for v in row) for row in monitor.classes]
    table = []
    for t in range(result.horizon):
        rows: list = [None] * monitor.n_states
        layer = monitor.layers[t]
        for position, m in enumerate(layer.tolist()):
            choices = result.table[t][position]
            if (choices >= 0).any():
                rows[m] = np.maximum(choices, 0).astype(int).tolist()
        table.append(rows)
    return {
        "format": FORMAT,
        "states": list(result.model.system.states),
        "edges": [e.tolist() for e in result.model.partition.edges],
        "inputs": result.model.system.inputs.tolist(),
        "predicates": [str(atom) for atom in monitor.atoms],
        "monitor": {
            "initial": int(monitor.initial),
            "next": [{letter: int(monitor.next_state[m, l]) for l, letter in enumerate(letters)}
                     for m in range(monitor.n_states)],
            "verdict": [_VERDICTS[Verdict(v)] for v in monitor.verdict],
        },
        "table": table,
    }


def write_controller(result, path: str | os.PathLike[str]) -> None:
    """Write the controller file of `result` to `path`, atomically."""
    write_atomically(path, json.dumps(controller_document(result), separators=(",", ":")))


def _fail(source: str, message: str) -> PolicyError:
    return PolicyError(f"{source}: {message}")


def _int(value: object, low: int, high: int, what: str, source: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value < high:
        raise _fail(source, f"{what}: expected an integer in [{low}, {high}), got {value!r:.40}")
    return value


@dataclass(frozen=True, eq=False)
class Controller:
    """A controller read from its file, vectorised over runs.

    Attributes
    ----------
    states : tuple of str
    edges : tuple of ndarray
    inputs : ndarray of float64, shape ``(U, m)``
    predicates : tuple of Predicate
    initial : int
    next_state : ndarray of int64, shape ``(M, 2**P)``
        By letter code (predicate 0 the most significant bit); −1 where the file has none.
    verdict : ndarray of int8, shape ``(M,)``
    table : list of list of (ndarray or None)
    """

    states: tuple[str, ...]
    edges: tuple[np.ndarray, ...]
    inputs: np.ndarray
    predicates: tuple[Predicate, ...]
    initial: int
    next_state: np.ndarray
    verdict: np.ndarray
    table: list

    @property
    def horizon(self) -> int:
        """T, the number of steps with inputs."""
        return len(self.table)

    @classmethod
    def from_document(cls, data: object, source: str = "controller", *,
                      memory_budget: int = DEFAULT_MEMORY_BUDGET) -> Controller:
        """Validate a decoded controller file.

        Raises
        ------
        PolicyError
            Naming the first bad field.
        SizeError
            If its monitor table (states × letters) would pass `memory_budget`.
        """
        if not isinstance(data, dict):
            raise _fail(source, f"expected a JSON object, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            raise _fail(source, f"format: expected {FORMAT!r}, got {data.get('format')!r:.40}")
        for key in ("states", "edges", "inputs", "predicates", "monitor", "table"):
            if key not in data:
                raise _fail(source, f"missing field {key!r}")
        states = data["states"]
        if not isinstance(states, list) or not states or not all(
                isinstance(s, str) and s.isidentifier() for s in states):
            raise _fail(source, "states: expected a list of variable names")
        raw_edges = data["edges"]
        if not isinstance(raw_edges, list) or len(raw_edges) != len(states):
            raise _fail(source, f"edges: expected {len(states)} lists, one per state")
        edges = []
        for i, e in enumerate(raw_edges):
            try:
                array = np.array(e, dtype=np.float64)
            except (TypeError, ValueError):
                raise _fail(source, f"edges[{i}]: expected numbers") from None
            if array.ndim != 1 or len(array) < 2 or not np.isfinite(array).all() or \
                    not (np.diff(array) > 0).all():
                raise _fail(source, f"edges[{i}]: expected at least two increasing finite "
                            "numbers")
            edges.append(array)
        n_cells = math.prod(len(e) - 1 for e in edges)
        try:
            inputs = np.array(data["inputs"], dtype=np.float64)
        except (TypeError, ValueError):
            raise _fail(source, "inputs: expected a list of input vectors") from None
        if inputs.ndim != 2 or len(inputs) == 0 or not np.isfinite(inputs).all():
            raise _fail(source, "inputs: expected a non-empty list of finite input vectors")
        raw_predicates = data["predicates"]
        if not isinstance(raw_predicates, list) or len(raw_predicates) > 24:
            raise _fail(source, "predicates: expected a list of at most 24 predicates")
        predicates = []
        for i, text in enumerate(raw_predicates):
            try:
                atom = parse(text) if isinstance(text, str) else None
            except Exception:  # a parse error, named below
                atom = None
            if not isinstance(atom, Predicate) or not set(atom.variables()) <= set(states):
                raise _fail(source, f"predicates[{i}]: expected a predicate on the states, "
                            f"got {text!r:.60}")
            predicates.append(atom)
        monitor = data["monitor"]
        if not isinstance(monitor, dict) or not {"initial", "next", "verdict"} <= set(monitor):
            raise _fail(source, "monitor: expected an object with initial, next and verdict")
        verdicts = monitor["verdict"]
        names = {name: v for v, name in _VERDICTS.items()}
        if not isinstance(verdicts, list) or not verdicts or not all(
                isinstance(v, str) and v in names for v in verdicts):
            raise _fail(source, "monitor.verdict: expected a list of 'open', 'accepted' or "
                        "'rejected'")
        M = len(verdicts)
        verdict = np.array([names[v] for v in verdicts], dtype=np.int8)
        initial = _int(monitor["initial"], 0, M, "monitor.initial", source)
        raw_next = monitor["next"]
        if not isinstance(raw_next, list) or len(raw_next) != M:
            raise _fail(source, f"monitor.next: expected {M} objects, one per monitor state")
        P = len(predicates)
        needed = M * 2**P * 8
        if needed > memory_budget:
            raise SizeError(f"the monitor table of {source} ({M} states x 2^{P} letters)",
                            needed, memory_budget)
        next_state = np.full((M, 2**P), -1, dtype=np.int64)
        for m, row in enumerate(raw_next):
            if not isinstance(row, dict):
                raise _fail(source, f"monitor.next[{m}]: expected an object")
            for letter, target in row.items():
                if len(letter) != P or set(letter) - {"0", "1"}:
                    raise _fail(source, f"monitor.next[{m}]: bad letter {letter!r:.40}")
                next_state[m, int(letter, 2) if P else 0] = _int(
                    target, 0, M, f"monitor.next[{m}][{letter}]", source)
        raw_table = data["table"]
        if not isinstance(raw_table, list):
            raise _fail(source, "table: expected a list, one entry per time step")
        table = []
        for t, rows in enumerate(raw_table):
            if not isinstance(rows, list) or len(rows) != M:
                raise _fail(source, f"table[{t}]: expected {M} entries, one per monitor state")
            parsed = []
            for m, row in enumerate(rows):
                if row is None:
                    parsed.append(None)
                    continue
                if not isinstance(row, list) or len(row) != n_cells:
                    raise _fail(source, f"table[{t}][{m}]: expected null or {n_cells} input "
                                "indices")
                if not all(type(v) is int for v in row):  # not bool, not 1.5
                    raise _fail(source, f"table[{t}][{m}]: expected integers")
                try:
                    array = np.array(row, dtype=np.int64)
                except (TypeError, ValueError, OverflowError):
                    raise _fail(source, f"table[{t}][{m}]: expected integers") from None
                if array.ndim != 1 or (array < 0).any() or (array >= len(inputs)).any():
                    raise _fail(source, f"table[{t}][{m}]: expected input indices in "
                                f"[0, {len(inputs)})")
                parsed.append(array)
            table.append(parsed)
        return cls(tuple(states), tuple(edges), inputs, tuple(predicates), initial, next_state,
                   verdict, table)

    def cells(self, x: np.ndarray) -> np.ndarray:
        """The cell of each state ``(N, n)``, −1 outside the edges."""
        x = np.atleast_2d(x)
        cell = np.zeros(len(x), np.int64)
        outside = np.zeros(len(x), bool)
        for i, e in enumerate(self.edges):
            k = np.searchsorted(e, x[:, i], side="right") - 1
            k[x[:, i] == e[-1]] = len(e) - 2
            outside |= (x[:, i] < e[0]) | (x[:, i] > e[-1]) | np.isnan(x[:, i])
            cell = cell * (len(e) - 1) + np.clip(k, 0, len(e) - 2)
        cell[outside] = -1
        return cell

    def letters(self, x: np.ndarray) -> np.ndarray:
        """Letter code of each state ``(N, n)`` (predicate 0 the most significant bit)."""
        from stlverify.stl.semantics import evaluate_state_formula

        signal = {name: x[:, i] for i, name in enumerate(self.states)}
        code = np.zeros(len(x), np.int64)
        for atom in self.predicates:
            code = code * 2 + evaluate_state_formula(atom, signal).astype(np.int64)
        return code

    def read(self, m: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Monitor states after reading the states x ``(N, n)`` from monitor states m ``(N,)``."""
        following = self.next_state[m, self.letters(x)]
        if (following < 0).any():
            raise PolicyError("controller: a state's letter has no monitor transition")
        return following

    def choose(self, t: int, m: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Input indices at time t for monitor states m ``(N,)`` and states x ``(N, n)``."""
        choice = np.zeros(len(x), np.int64)
        if t >= self.horizon:
            return choice
        cell = self.cells(x)
        for state in np.unique(m):  # a loop over monitor states
            row = self.table[t][state]
            if row is None or self.verdict[state] != Verdict.OPEN:
                continue
            where = (m == state) & (cell >= 0)
            choice[where] = row[cell[where]]
        return choice


def load_controller(path: str | os.PathLike[str], *,
                    max_input_size: int = DEFAULT_MAX_INPUT_SIZE,
                    memory_budget: int = DEFAULT_MEMORY_BUDGET) -> Controller:
    """Read and validate a controller file.

    Raises
    ------
    PolicyError
        For a file that is not JSON or not a valid controller.
    """
    text = read_text(path, what="controller file", error=PolicyError,
                     max_input_size=max_input_size)
    try:
        data = json.loads(text, parse_constant=lambda name: float("nan"))
    except json.JSONDecodeError as failure:
        raise PolicyError(f"{os.fspath(path)}: not JSON: {failure.msg} at line "
                          f"{failure.lineno} column {failure.colno}") from None
    except RecursionError:
        raise PolicyError(f"{os.fspath(path)}: nested too deeply") from None
    return Controller.from_document(data, os.fspath(path), memory_budget=memory_budget)
