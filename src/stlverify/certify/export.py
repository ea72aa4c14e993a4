"""The time-unrolled interval product for Storm: build, robust solve, write and read interval DRN.

As :mod:`stlverify.solve.unrolled` does for a known model, :func:`unrolled_interval_product` unrolls
interval MDP × exact monitor × time into states ``(t, s, m)``, ``t = 0 … T − 1``, the
undecided ones reachable from ``(0, s_0, initial)`` through the support, plus the absorbing
``reject`` (index 0) and ``accept`` (index 1); a transition that would enter a decided state
goes to accept or reject instead (docs/semantics.md, "Exact monitor"). Each transition
carries the interval of the MDP entry it comes from; where several MDP successors land on the
same unrolled state (both accepted, say) their bounds add up — exactly, because the set of
distributions of a box cut by ``Σ p = 1``, merged over groups of entries, is the box of the
summed bounds cut by the same constraint. Then, for every policy and adversary,
``Pr[F "accept"] = Pr[Φ]``, and Storm's robust value iteration on the file
(``Pmax=? [F "accept"]`` with an uncertainty resolution mode) answers the same question as
:func:`stlverify.certify.robust.robust_satisfaction`.

An interval MDP built with L1 balls (``method="l1"``) is unrolled with their interval hulls —
Storm has no L1 balls — a sound relaxation whose robust values bound the ball's from outside.

The file is Storm's DRN with ``@value_type: double-interval`` and entries ``k : [l, u]``
(Storm's ``DirectEncodingParser``; stormpy reads it with
``stormpy.build_model_from_drn[stormpy.Interval]``).

Examples
--------
>>> import pathlib, tempfile
>>> from stlverify.mdp.model import MDP
>>> from stlverify.certify.intervals import IntervalMDP
>>> coin = MDP([[[0.5, 0.5], [0.5, 0.5]]], {"x": [0.0, 1.0]}, initial=0)
>>> model = IntervalMDP.from_bounds([[[0.2, 0.4], [0.2, 0.4]]], [[[0.6, 0.8], [0.6, 0.8]]], coin)
>>> unrolled = unrolled_interval_product(model, "F[0,1] G[0,0] x > 0")
>>> unrolled.n_states, unrolled.lower[0][2].toarray().round(12).tolist()
(3, [[0.2, 0.4, 0.0]])
>>> [round(float(robust_reachability(unrolled, pessimistic=p)[unrolled.initial]), 12)
...  for p in (True, False)]
[0.4, 0.8]
>>> path = pathlib.Path(tempfile.mkdtemp()) / "coin.drn"
>>> _ = export_interval_drn(unrolled, path)
>>> lower, upper, labels = read_interval_drn(path)
>>> upper[0].toarray().round(12).tolist()[2], labels["accept"].tolist()
([0.6, 0.8, 0.0], [False, True, False])
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import scipy.sparse as sp

from stlverify.certify.intervals import IntervalMDP
from stlverify.certify.kernels import robust_q_values, stack_bounds
from stlverify.errors import ArgumentError, ModelError, StlVerifyError
from stlverify.files import write_atomically
from stlverify.mdp.io import ExportCounts
from stlverify.mdp.model import MDP
from stlverify.monitors import ExactMonitor
from stlverify.product import Product, as_decomposition
from stlverify.solve.backward import decide
from stlverify.solve.unrolled import ACCEPT, REJECT, unrolled_product

__all__ = [
    "IntervalUnrolledProduct",
    "unrolled_interval_product",
    "robust_reachability",
    "export_interval_drn",
    "read_interval_drn",
    "check_interval_drn",
]


@dataclass(frozen=True, eq=False)
class IntervalUnrolledProduct:
    """Interval MDP × exact monitor × time, reachable part, with absorbing reject and accept.

    Attributes
    ----------
    lower, upper : tuple of scipy.sparse.csr_matrix, each ``(n, n)``
        Per action, the bounds of the unrolled transitions (one structure per action).
    labels : mapping of str to ndarray of bool, shape ``(n,)``
        ``init``, ``accept`` and ``reject``.
    time, state, monitor_state : ndarray of int64, shape ``(n,)``
        ``(t, s, m)`` of each state; ``-1`` for reject and accept.
    layer_bounds : ndarray of int64, shape ``(T + 1,)``
        Layer t is ``layer_bounds[t] : layer_bounds[t + 1]``.
    initial : int
    horizon : int
    actions : tuple of str
    assumptions : tuple of str
        Those of the interval MDP it unrolls (:attr:`IntervalMDP.assumptions`), and for
        L1 balls that their interval hulls are written; :func:`export_interval_drn` writes
        them into the file's header comments.
    """

    lower: tuple[sp.csr_matrix, ...]
    upper: tuple[sp.csr_matrix, ...]
    labels: Mapping[str, np.ndarray]
    time: np.ndarray
    state: np.ndarray
    monitor_state: np.ndarray
    layer_bounds: np.ndarray
    initial: int
    horizon: int
    actions: tuple[str, ...]
    assumptions: tuple[str, ...] = ()

    @property
    def n_states(self) -> int:
        """Unrolled states, reject and accept included."""
        return self.upper[0].shape[0]

    @property
    def n_actions(self) -> int:
        """Actions, those of the interval MDP."""
        return len(self.upper)

    @property
    def n_transitions(self) -> int:
        """Interval entries over all actions."""
        return int(sum(matrix.nnz for matrix in self.upper))


def unrolled_interval_product(
    model: IntervalMDP, formula: Any, initial: int | None = None
) -> IntervalUnrolledProduct:
    """Unroll interval MDP × exact monitor over time ``0 … T − 1`` (see the module docstring).

    The states are those of :func:`stlverify.solve.unrolled.unrolled_product` on a model with the
    interval MDP's support, in the same order.

    Parameters
    ----------
    model : IntervalMDP
    formula : Formula, Decomposition or str
    initial : int, optional
        Defaults to the model's initial state.

    Returns
    -------
    IntervalUnrolledProduct
    """
    if not isinstance(model, IntervalMDP):
        raise ArgumentError(f"model: expected an IntervalMDP, got {type(model).__name__}")
    decomposition = as_decomposition(formula)
    T = decomposition.T
    # a model with exactly the support: the unrolled states are those the intervals reach
    structure = MDP(
        [sp.csr_matrix((np.repeat(1.0 / np.maximum(np.diff(u.indptr), 1), np.diff(u.indptr)),
                        u.indices, u.indptr), shape=u.shape) for u in model.upper],
        model.nominal.valuations, actions=model.actions, initial=model.initial,
    )
    skeleton = unrolled_product(structure, decomposition, initial)
    product = Product(model.nominal, ExactMonitor(decomposition))
    M = product.shape[1]
    n = skeleton.n_states
    bounds = skeleton.layer_bounds
    codes = np.where(skeleton.state >= 0, skeleton.state * M + skeleton.monitor_state, -1)
    rows: list[list[np.ndarray]] = [[] for _ in model.upper]
    cols: list[list[np.ndarray]] = [[] for _ in model.upper]
    lows: list[list[np.ndarray]] = [[] for _ in model.upper]
    highs: list[list[np.ndarray]] = [[] for _ in model.upper]
    for t in range(T):  # a loop over time layers, each handled at once
        start, stop = int(bounds[t]), int(bounds[t + 1])
        if start == stop:
            continue
        s, m = skeleton.state[start:stop], skeleton.monitor_state[start:stop]
        m_next = product.next_monitor[product.labelling.class_of[s], m]
        if t + 1 < T:
            following = codes[int(bounds[t + 1]) : int(bounds[t + 2])]
        else:
            following = np.zeros(0, np.int64)
        for a, (low, high) in enumerate(zip(model.lower, model.upper)):
            block_high = high[s].tocoo()
            block_low = low[s]
            target = block_high.col.astype(np.int64) * M + m_next[block_high.row]
            verdict = decide(decomposition, t + 1, product.sat.ravel()[target],
                             np.full(len(target), np.nan))
            position = np.searchsorted(following, target)
            found = position < len(following)
            found[found] = following[position[found]] == target[found]
            column = np.where(verdict == 1.0, ACCEPT, REJECT).astype(np.int64)
            column[found] = int(bounds[t + 1]) + position[found]
            assert not (np.isnan(verdict) & ~found).any(), "an undecided successor is missing"
            rows[a].append(start + block_high.row.astype(np.int64))
            cols[a].append(column)
            # same rows, same structure: the lower data in the order of the upper's entries
            lows[a].append(np.asarray(block_low[block_high.row, block_high.col]).ravel()
                           if block_high.nnz else np.zeros(0))  # all rows disabled
            highs[a].append(block_high.data)
    lower_matrices, upper_matrices = [], []
    absorbing = np.array([REJECT, ACCEPT], np.int64)
    for a in range(model.n_actions):
        row = np.concatenate([absorbing, *rows[a]])
        col = np.concatenate([absorbing, *cols[a]])
        key, inverse = np.unique(row * n + col, return_inverse=True)
        low = np.minimum(np.bincount(inverse, np.concatenate([np.ones(2), *lows[a]])), 1.0)
        high = np.minimum(np.bincount(inverse, np.concatenate([np.ones(2), *highs[a]])), 1.0)
        key_rows, key_cols = np.divmod(key, n)
        indptr = np.concatenate([[0], np.cumsum(np.bincount(key_rows, minlength=n))])
        lower_matrices.append(sp.csr_matrix((low, key_cols, indptr), shape=(n, n)))
        upper_matrices.append(sp.csr_matrix((high, key_cols, indptr), shape=(n, n)))
    return IntervalUnrolledProduct(
        lower=tuple(lower_matrices),
        upper=tuple(upper_matrices),
        labels=MappingProxyType(dict(skeleton.labels)),
        time=skeleton.time,
        state=skeleton.state,
        monitor_state=skeleton.monitor_state,
        layer_bounds=skeleton.layer_bounds,
        initial=skeleton.initial,
        horizon=T,
        actions=model.actions,
        assumptions=model.assumptions + (
            ("L1 balls written as their interval hulls (a sound relaxation)",)
            if model.radius is not None else ()
        ),
    )


def robust_reachability(
    unrolled: IntervalUnrolledProduct, maximise: bool = True, pessimistic: bool = True
) -> np.ndarray:
    """Robust ``Pr[F accept]`` from every unrolled state, one backward pass over the layers.

    Parameters
    ----------
    unrolled : IntervalUnrolledProduct
    maximise : bool
        The policy maximises (default) or minimises.
    pessimistic : bool
        The adversary minimises (default) or maximises ``Pr[F accept]``.

    Returns
    -------
    ndarray of float64, shape ``(n,)``
    """
    n = unrolled.n_states
    values = np.zeros((n, 1))
    values[ACCEPT] = 1.0
    stacked = stack_bounds(unrolled.lower, unrolled.upper)
    class_of = np.zeros(n, np.int64)
    next_monitor = np.zeros((1, 1), np.int64)
    bounds = unrolled.layer_bounds
    for t in reversed(range(len(bounds) - 1)):  # a loop over time layers
        start, stop = int(bounds[t]), int(bounds[t + 1])
        if start == stop:
            continue
        q = robust_q_values(*stacked, unrolled.n_actions, class_of, next_monitor, values,
                            pessimistic, np.arange(start, stop, dtype=np.int64))[:, 0]
        # over the enabled actions only: a disabled one's row is empty
        offered = np.stack([np.diff(u.indptr[start:stop + 1]) > 0 for u in unrolled.upper], 1)
        q[~offered] = -np.inf if maximise else np.inf
        values[start:stop, 0] = q.max(axis=1) if maximise else q.min(axis=1)
    return values[:, 0]


def export_interval_drn(
    unrolled: IntervalUnrolledProduct, path: str | os.PathLike[str]
) -> ExportCounts:
    """Write the unrolled interval product as Storm's interval DRN, atomically.

    The layout of :func:`stlverify.mdp.io.export_drn` (``state i`` lines with the labels, then
    ``action j`` with one ``k : [l, u]`` line per successor), with
    ``@value_type: double-interval``; bounds are written with :func:`repr`, which reads back as
    the same double. The header's comments name the certificate's assumptions
    (``// assumption: ...``, one line each).

    Returns
    -------
    ExportCounts
    """
    n = unrolled.n_states
    lines = [
        "// Exported by stlverify (interval MDP x exact monitor x time)",
        "// actions: "
        + " ".join(f"{a}={json.dumps(name)}" for a, name in enumerate(unrolled.actions)),
        *(f"// assumption: {line}" for line in unrolled.assumptions),
        "@type: MDP",
        "@value_type: double-interval",
        "@parameters",
        "",
        "@reward_models",
        "",
        "@nr_states",
        str(n),
        "@nr_choices",
        str(sum(int((np.diff(u.indptr) > 0).sum()) for u in unrolled.upper)),
        "@model",
    ]
    suffix = np.full(n, "", dtype=object)
    for name in ("init", "accept", "reject"):  # a loop over labels
        marked = np.asarray(unrolled.labels[name])
        suffix[marked] = suffix[marked] + " " + name
    per_action = [
        (u.indptr, u.indices.tolist(), l.data.tolist(), u.data.tolist())
        for l, u in zip(unrolled.lower, unrolled.upper)
    ]
    for s in range(n):  # writing a file is a loop over its lines
        lines.append(f"state {s}{suffix[s]}")
        for a, (indptr, indices, low, high) in enumerate(per_action):
            if indptr[s] == indptr[s + 1]:
                continue  # a disabled action: no choice
            lines.append(f"\taction {a}")
            lines.extend(
                f"\t\t{indices[k]} : [{low[k]!r}, {high[k]!r}]"
                for k in range(indptr[s], indptr[s + 1])
            )
    write_atomically(path, "\n".join(lines) + "\n")
    choices = sum(int((np.diff(u.indptr) > 0).sum()) for u in unrolled.upper)
    return ExportCounts(n, choices, unrolled.n_transitions, (Path(path),))


def read_interval_drn(
    path: str | os.PathLike[str],
) -> tuple[tuple[sp.csr_matrix, ...], tuple[sp.csr_matrix, ...], dict[str, np.ndarray]]:
    """Read an interval DRN file: lower and upper matrices per action position, and the labels.

    A choice ``action j`` (j a number) goes to matrix j, any other to the matrix of its
    position; an action without a choice in a state is disabled there. Plain ``k : p``
    entries read as ``[p, p]``.

    Returns
    -------
    lower, upper : tuple of scipy.sparse.csr_matrix ``(n, n)``
    labels : dict of str to ndarray of bool

    Raises
    ------
    ModelError
        For a file that is not an interval MDP in this layout, naming the line.
    """
    where = os.fspath(path)
    try:
        lines = Path(path).read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise ModelError(f"cannot read DRN file {where}: {err}") from None
    n_states = None
    position = 0
    while position < len(lines):  # the header
        line = lines[position].strip()
        position += 1
        if line == "@nr_states":
            n_states = int(lines[position].strip())
        elif line.startswith("@type:") and line.split(":", 1)[1].strip() != "MDP":
            raise ModelError(f"{where}:{position}: expected @type: MDP, got {line!r}")
        elif line == "@model":
            break
    if n_states is None:
        raise ModelError(f"{where}: no @nr_states before @model")
    source, choice_of, target, lows, highs = [], [], [], [], []
    labels: dict[str, np.ndarray] = {}
    state = choice = -1
    for number, raw in enumerate(lines[position:], position + 1):  # a parser reads lines
        line = raw.strip()
        if not line or line.startswith("//"):
            continue
        if line.startswith("state "):
            fields = line.split()
            state, choice = int(fields[1]), -1
            for name in fields[2:]:
                labels.setdefault(name, np.zeros(n_states, bool))[state] = True
        elif line.startswith("action "):
            label = line[len("action "):].strip()
            # ``action j`` as export_interval_drn writes it (no choice where j is disabled)
            choice = int(label) if label.isdigit() else choice + 1
        else:
            successor, _, value = line.partition(":")
            value = value.strip()
            try:
                if value.startswith("["):
                    low, high = (float(x) for x in value.strip("[]").split(","))
                else:
                    low = high = float(value)
                successor_index = int(successor)
            except ValueError:
                raise ModelError(f"{where}:{number}: expected 'k : [l, u]', got {line!r}") from None
            source.append(state)
            choice_of.append(choice)
            target.append(successor_index)
            lows.append(low)
            highs.append(high)
    source_array, choice_array = np.array(source), np.array(choice_of)
    lower, upper = [], []
    for j in range(int(choice_array.max()) + 1 if len(choice_array) else 0):
        mine = choice_array == j
        for data, out in ((np.array(lows), lower), (np.array(highs), upper)):
            out.append(sp.csr_matrix((data[mine], (source_array[mine], np.array(target)[mine])),
                                     shape=(n_states, n_states)))
    return tuple(lower), tuple(upper), labels


def check_interval_drn(
    path: str | os.PathLike[str],
    maximise: bool = True,
    pessimistic: bool = True,
    *,
    resolution: str | None = None,
    precision: float = 1e-12,
) -> float:
    """Storm's robust ``Pmax`` (or ``Pmin``) of ``F "accept"`` on an interval DRN file.

    Parameters
    ----------
    path : str or path-like
        A file written by :func:`export_interval_drn`.
    maximise : bool
        ``Pmax`` (default) or ``Pmin``.
    pessimistic : bool
        Nature minimises (default) or maximises the probability: Storm's
        ``UncertaintyResolutionMode.MINIMIZE`` / ``MAXIMIZE``.
    resolution : {"robust", "cooperative"}, optional
        Instead of `pessimistic`, Storm's relative modes: nature against the policy's
        objective (robust) or with it (cooperative).
    precision : float
        Absolute termination precision of Storm's value iteration.

    Returns
    -------
    float
        The value at the initial state.

    Raises
    ------
    StlVerifyError
        If stormpy is not installed, or if an interval of the file has lower bound 0: Storm's
        robust value iteration requires every entry's lower bound to be positive ("graph
        preservation"), which a support with possible but unseen successors (``"all"``, the
        default, or ``"declared"``) does not give; such a file is still a correct interval
        DRN, only not one Storm 1.9 solves.
    """
    lower, _, _ = read_interval_drn(path)
    zero = [int((matrix.data <= 0).sum()) for matrix in lower]
    if sum(zero):
        raise StlVerifyError(
            f"{os.fspath(path)}: {sum(zero)} intervals have lower bound 0 (possible but unseen "
            "successors); Storm's robust value iteration requires positive lower bounds "
            "(graph preservation)"
        )
    try:
        import stormpy
    except ImportError:
        raise StlVerifyError(
            "Storm is not installed: pip install 'stlverify[storm]' (stormpy)"
        ) from None
    from fractions import Fraction

    modes = stormpy.UncertaintyResolutionMode
    if resolution is None:
        mode = modes.MINIMIZE if pessimistic else modes.MAXIMIZE
    elif resolution in ("robust", "cooperative"):
        mode = modes.ROBUST if resolution == "robust" else modes.COOPERATIVE
    else:
        raise ArgumentError(
            f"resolution: expected None, 'robust' or 'cooperative', got {resolution!r}"
        )
    model = stormpy.build_model_from_drn[stormpy.Interval](str(path))
    prop = stormpy.parse_properties(f'P{"max" if maximise else "min"}=? [F "accept"]')[0]
    env = stormpy.Environment()
    minmax = env.solver().min_max()
    minmax.precision = stormpy.Rational(Fraction(precision).limit_denominator(10**15))
    minmax.relative_termination_criterion = False
    result = stormpy.model_checking(model, prop, uncertainty_resolution_mode=mode,
                                    environment=env)
    (initial,) = list(model.initial_states)
    return float(result.get_value(initial))
