"""The paper's grid world (section 5): an agent moving between the cells of a grid, with slips.

The world is an ``nx`` by ``ny`` grid of unit cells; the plane is measured so that cell
``(col, row)`` is the square ``[col, col+1] x [row, row+1]`` (row 0 at the bottom). Its state
index is ``row * nx + col`` and its valuation its centroid ``x = col + 0.5``, ``y = row + 0.5``.

The actions are the eight compass moves and ``stay``, in the order N, NW, W, SW, S, SE, E, NE,
stay (counterclockwise from north). A move goes as intended with probability ``p_intended``
(0.93); the rest slips, by default split evenly over the two directions 45 degrees either side
of the intended one and staying put (0.07 / 3 each, the paper's "0.023"). A move that would
leave the grid leaves the agent where it is. ``stay`` is deterministic. All of this is
configurable; these are the paper's defaults (docs/semantics.md, "The paper's grid world").
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np

from stlverify.lazy import lazy_module
from stlverify.errors import ModelError, SizeError
from stlverify.mdp.model import MDP, describe, format_number, freeze_matrix
from stlverify.mdp.rows import Rows, padded_rows

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = ["ACTIONS", "DEFAULT_SLIP", "MEMORY_BUDGET", "MOVES", "GridWorld"]

#: The eight compass moves, counterclockwise from north, as (column, row) offsets.
MOVES: Mapping[str, tuple[int, int]] = {
    "N": (0, 1),
    "NW": (-1, 1),
    "W": (-1, 0),
    "SW": (-1, -1),
    "S": (0, -1),
    "SE": (1, -1),
    "E": (1, 0),
    "NE": (1, 1),
}

#: The paper's action set, in its order.
ACTIONS: tuple[str, ...] = (*MOVES, "stay")

#: Relative weights of the slip outcomes: 45 degrees counterclockwise, 45 degrees clockwise,
#: and staying put, equally likely.
DEFAULT_SLIP: Mapping[int | str, float] = {45: 1.0, -45: 1.0, "stay": 1.0}

#: Default limit on the memory the transition matrices may take, in bytes.
MEMORY_BUDGET = 4 * 2**30

# Bytes one stored probability takes in CSR (float64 value + int32 column), and bytes per
# (state, outcome) pair of the temporary arrays of one action's build: the int64 targets and
# float64 probabilities, their concatenations, the int32 index copies, COO → CSR's arrays
# before duplicates are summed (measured ~75 with tracemalloc); and per state, the index,
# column and row arrays and one outcome's moved coordinates.
_BYTES_PER_ENTRY = 12
_BYTES_PER_OUTCOME_BUILT = 88
_BYTES_PER_STATE_BUILT = 64


class GridWorld(MDP):
    """The paper's grid world as an :class:`~stlverify.mdp.MDP`, with the grid's geometry.

    Parameters
    ----------
    nx, ny : int
        The number of columns and rows.
    p_intended : float
        The probability that a move goes in the intended direction (default 0.93).
    slip : mapping, optional
        Where the remaining ``1 - p_intended`` goes: relative weights (normalised to sum to
        ``1 - p_intended``) keyed by rotation of the intended direction in degrees,
        counterclockwise positive (a nonzero multiple of 45: ``45``, ``-45``, ``90``, ``-90``,
        ``135``, ``-135``, ``180``), or ``"stay"`` for not moving. Default :data:`DEFAULT_SLIP`:
        ``{45: 1, -45: 1, "stay": 1}``.
    stay_deterministic : bool
        If true (default), ``stay`` keeps the agent in place with probability 1. If false,
        ``stay`` keeps it with probability ``p_intended`` and moves it to each of the eight
        neighbouring cells with probability ``(1 - p_intended) / 8``.
    infeasible : {"outcome", "action"}
        What leaving the grid does. ``"outcome"`` (default; docs/semantics.md, "The paper's
        grid world"): each outcome that would leave the grid (intended or slipped) leaves the
        agent where it is instead, so its probability adds to staying. ``"action"``: an
        action whose *intended* move would leave the grid keeps the agent in place with
        probability 1 (the paper's "the resulting state after taking an infeasible action is
        the current state", read literally); slips
        from feasible actions that would leave the grid still stay.
    actions : sequence of str, optional
        A subset of :data:`ACTIONS` to offer, in the order given; default all nine.
    initial : int, optional
        The initial state; :meth:`cell_of` turns a point into one.
    memory_budget : int, optional
        Refuse grids whose transition matrices would need more bytes than this (default
        :data:`MEMORY_BUDGET`, 4 GiB) with a :class:`~stlverify.errors.SizeError`.

    Raises
    ------
    ModelError
        For a bad parameter.
    SizeError
        If the matrices would exceed `memory_budget`.

    Notes
    -----
    The matrices are built with numpy over all cells at once (one pass per action and outcome);
    a 1000 x 1000 grid (10^6 states, about 3.3 * 10^7 transitions) takes a few seconds.

    Examples
    --------
    >>> world = GridWorld(6, 6, initial=GridWorld(6, 6).cell_of(1.5, 1.5))
    >>> world
    GridWorld(nx=6, ny=6, p_intended=0.93, n_states=36, n_actions=9, initial=7)
    >>> world.actions
    ('N', 'NW', 'W', 'SW', 'S', 'SE', 'E', 'NE', 'stay')
    >>> float(world.signal["x"][7]), float(world.signal["y"][7])
    (1.5, 1.5)

    From the interior cell (1, 1), ``N`` reaches (1, 2) with 0.93 and each of (0, 2), (2, 2)
    and (1, 1) itself with 0.07 / 3:

    >>> next_states, probabilities = world.distribution(world.state_of(1, 1), "N")
    >>> [world.coordinates(s) for s in next_states]
    [(1, 1), (0, 2), (1, 2), (2, 2)]
    >>> probabilities.round(4)
    array([0.0233, 0.0233, 0.93  , 0.0233])
    """

    def __init__(
        self,
        nx: int,
        ny: int,
        p_intended: float = 0.93,
        *,
        slip: Mapping[int | str, float] | None = None,
        stay_deterministic: bool = True,
        infeasible: Literal["outcome", "action"] = "outcome",
        actions: Sequence[str] | None = None,
        initial: int | None = None,
        memory_budget: int | None = None,
    ) -> None:
        self._nx = _check_size(nx, "nx")
        self._ny = _check_size(ny, "ny")
        if (
            not isinstance(p_intended, numbers.Real)
            or isinstance(p_intended, bool)
            or not (0 <= p_intended <= 1)
        ):
            raise ModelError(
                f"p_intended: expected a probability in [0, 1], got {describe(p_intended)}"
            )
        self._p_intended = float(p_intended)
        self._slip = _slip_probabilities(DEFAULT_SLIP if slip is None else slip, self._p_intended)
        if not isinstance(stay_deterministic, bool):
            raise ModelError(
                f"stay_deterministic: expected True or False, got {describe(stay_deterministic)}"
            )
        self._stay_deterministic = stay_deterministic
        if infeasible not in ("outcome", "action"):
            raise ModelError(
                f"infeasible: expected 'outcome' or 'action', got {describe(infeasible)}"
            )
        self._infeasible = infeasible
        action_names = _check_actions(actions)

        n_states = self._nx * self._ny
        outcomes = [self._outcomes(name) for name in action_names]
        needed = n_states * (
            _BYTES_PER_ENTRY * sum(map(len, outcomes))
            + _BYTES_PER_OUTCOME_BUILT * max(map(len, outcomes))
            + _BYTES_PER_STATE_BUILT
        )
        if memory_budget is None:
            budget = MEMORY_BUDGET
        elif (
            isinstance(memory_budget, numbers.Integral)
            and not isinstance(memory_budget, bool)
            and memory_budget > 0
        ):
            budget = int(memory_budget)
        else:
            raise ModelError(
                "memory_budget: expected a positive number of bytes, got "
                f"{describe(memory_budget)}"
            )
        if needed > budget:
            raise SizeError(
                f"the {self._nx}x{self._ny} grid world's transition matrices", needed, budget
            )

        # the matrices are built on first use (:attr:`transitions`); solvers that visit only
        # the states reachable from a start read their rows from the geometry (:meth:`rows`)
        self._action_names = action_names
        self._outcome_lists = outcomes
        self._built: tuple[sp.csr_matrix, ...] | None = None
        self._count: int | None = None  # n_transitions, counted once
        state = np.arange(n_states, dtype=np.int64)
        col, row = state % self._nx, state // self._nx
        valuations = {"x": col + 0.5, "y": row + 0.5}
        self._setup(None, valuations, action_names, initial, None)

    @property
    def _transitions(self) -> tuple[sp.csr_matrix, ...]:
        # MDP's methods read the matrices here: built once, on the first read
        if self._built is None:
            state = np.arange(self.n_states, dtype=np.int64)
            col, row = state % self._nx, state // self._nx
            matrices = [
                self._matrix(name, outcome, state, col, row)
                for name, outcome in zip(self._action_names, self._outcome_lists)
            ]
            for matrix in matrices:
                matrix.eliminate_zeros()
                freeze_matrix(matrix)
            self._built = tuple(matrices)
        return self._built

    @_transitions.setter
    def _transitions(self, matrices) -> None:
        self._built = None if matrices is None else tuple(matrices)

    @property
    def transitions_built(self) -> bool:
        """Whether the transition matrices exist yet (they are built on first use)."""
        return self._built is not None

    @property
    def n_transitions(self) -> int:
        """The number of positive probabilities ``P_a[s, s']``, counted without the matrices.

        Every outcome of an interior cell (one not on the grid's edge) stays on the grid, so
        all interior cells have the rows of one of them; only the edge is counted row by row.

        Examples
        --------
        >>> world = GridWorld(7, 5)
        >>> world.n_transitions == sum(matrix.nnz for matrix in world.transitions)
        True
        """
        if self._built is not None:
            return sum(matrix.nnz for matrix in self._built)
        if self._count is not None:
            return self._count
        edge = np.zeros((self._ny, self._nx), bool)
        edge[[0, -1], :] = True
        edge[:, [0, -1]] = True
        on_edge = np.flatnonzero(edge)
        count = int((self.rows(on_edge).probabilities > 0).sum())
        interior = self.n_states - len(on_edge)
        if interior:
            inside = self.state_of(1, 1)
            count += interior * int((self.rows(np.array([inside])).probabilities > 0).sum())
        self._count = count
        return count

    @property
    def n_states(self) -> int:
        """``S = nx · ny``."""
        return self._nx * self._ny

    @property
    def n_actions(self) -> int:
        """``A``, the number of actions."""
        return len(self._action_names)

    def rows(self, states: np.ndarray) -> Rows:
        """The transitions out of `states`, from the grid's geometry (no matrix is built).

        The same probabilities as :attr:`transitions` (outcomes landing in one cell summed in
        the order of :meth:`_outcomes`).

        Examples
        --------
        >>> world = GridWorld(6, 6)
        >>> rows = world.rows(np.array([world.state_of(0, 0)]))
        >>> [world.coordinates(s) for s in rows.successors[0]]
        [(0, 0), (1, 0), (0, 1), (1, 1)]
        >>> rows.probabilities[0, world.action_index("NE")].round(4).tolist()  # slips: stay, E, N
        [0.0233, 0.0233, 0.0233, 0.93]
        """
        state = np.asarray(states, np.int64)
        col, row = state % self._nx, state // self._nx
        # every (action, outcome) as one column: its offset, probability, and whether it is
        # the action's intended move
        offsets, chances, action_of, first = [], [], [], []
        for a, outcomes in enumerate(self._outcome_lists):
            for k, (offset, probability) in enumerate(outcomes):
                offsets.append(offset)
                chances.append(probability)
                action_of.append(a)
                first.append(k == 0)
        dx, dy = np.array(offsets, np.int64).T
        new_col, new_row = col[:, None] + dx, row[:, None] + dy
        stays = ~self._inside(new_col, new_row)
        weights = np.broadcast_to(np.array(chances), stays.shape)
        if self._infeasible == "action":
            # an action whose intended move leaves the grid stays put with probability 1
            action_of = np.array(action_of)
            intended = {a: MOVES.get(name, (0, 0)) for a, name in enumerate(self._action_names)}
            move = np.array([intended[a] for a in action_of], np.int64).T
            blocked = ~self._inside(col[:, None] + move[0], row[:, None] + move[1])
            blocked &= np.array([self._action_names[a] != "stay" for a in action_of])
            stays = stays | blocked
            weights = np.where(blocked, np.where(np.array(first), 1.0, 0.0), weights)
        targets = np.where(stays, state[:, None], new_row * self._nx + new_col)
        return padded_rows(state, targets, np.asarray(weights, np.float64),
                           len(self._action_names), np.asarray(action_of, np.int64))

    def _outcomes(self, action: str) -> list[tuple[tuple[int, int], float]]:
        """The (column, row) offsets an action can produce and their probabilities."""
        if action == "stay":
            if self._stay_deterministic:
                return [((0, 0), 1.0)]
            rest = (1.0 - self._p_intended) / len(MOVES)
            return [((0, 0), self._p_intended)] + [(offset, rest) for offset in MOVES.values()]
        heading = list(MOVES).index(action)
        outcomes = [(MOVES[action], self._p_intended)]
        for rotation, probability in self._slip.items():
            if rotation == "stay":
                outcomes.append(((0, 0), probability))
            else:
                # MOVES is counterclockwise in steps of 45 degrees.
                outcomes.append((list(MOVES.values())[(heading + rotation // 45) % 8], probability))
        return outcomes

    def _matrix(
        self,
        action: str,
        outcomes: list[tuple[tuple[int, int], float]],
        state: np.ndarray,
        col: np.ndarray,
        row: np.ndarray,
    ) -> sp.csr_matrix:
        n_states = state.size
        blocked = None
        if self._infeasible == "action" and action != "stay":
            dx, dy = MOVES[action]
            blocked = ~self._inside(col + dx, row + dy)
        targets, probabilities = [], []
        for (dx, dy), probability in outcomes:
            new_col, new_row = col + dx, row + dy
            stays = ~self._inside(new_col, new_row)
            if blocked is not None:
                stays |= blocked
            targets.append(np.where(stays, state, new_row * self._nx + new_col))
            probabilities.append(np.full(n_states, probability))
        if blocked is not None:
            # The whole action stays: give the intended outcome all the mass, the others none.
            probabilities[0] = np.where(blocked, 1.0, probabilities[0])
            for p in probabilities[1:]:
                p[blocked] = 0.0
        index_dtype = np.int32 if n_states < 2**31 else np.int64
        matrix = sp.coo_matrix(
            (
                np.concatenate(probabilities),
                (
                    np.tile(state, len(outcomes)).astype(index_dtype),
                    np.concatenate(targets).astype(index_dtype),
                ),
            ),
            shape=(n_states, n_states),
        ).tocsr()  # sums the outcomes that land in the same cell
        matrix.sum_duplicates()
        return matrix

    def _inside(self, col: np.ndarray, row: np.ndarray) -> np.ndarray:
        return (col >= 0) & (col < self._nx) & (row >= 0) & (row < self._ny)

    # ----------------------------------------------------------------------------------------
    # Parameters (read-only)

    @property
    def nx(self) -> int:
        """The number of columns."""
        return self._nx

    @property
    def ny(self) -> int:
        """The number of rows."""
        return self._ny

    @property
    def p_intended(self) -> float:
        """The probability that a move goes in the intended direction."""
        return self._p_intended

    @property
    def slip(self) -> dict[int | str, float]:
        """The slip outcomes (rotation in degrees, or ``"stay"``) and their probabilities."""
        return dict(self._slip)

    @property
    def stay_deterministic(self) -> bool:
        """Whether ``stay`` keeps the agent in place with probability 1."""
        return self._stay_deterministic

    @property
    def infeasible(self) -> str:
        """``"outcome"`` or ``"action"``: what a move off the grid does (see the class doc)."""
        return self._infeasible

    # ----------------------------------------------------------------------------------------
    # Geometry

    def state_of(self, col: int, row: int) -> int:
        """The state index ``row * nx + col`` of a cell.

        Examples
        --------
        >>> GridWorld(6, 4).state_of(5, 2)
        17
        """
        for value, size, what in ((col, self._nx, "column"), (row, self._ny, "row")):
            if not isinstance(value, numbers.Integral) or isinstance(value, bool):
                raise ModelError(f"{what}: expected an integer, got {describe(value)}")
            if not 0 <= value < size:
                raise ModelError(f"{what} {value} out of range 0..{size - 1}")
        return int(row) * self._nx + int(col)

    def coordinates(self, state: int) -> tuple[int, int]:
        """The cell ``(col, row)`` of a state index.

        Examples
        --------
        >>> GridWorld(6, 4).coordinates(17)
        (5, 2)
        """
        if not isinstance(state, numbers.Integral) or isinstance(state, bool):
            raise ModelError(f"state: expected an integer, got {describe(state)}")
        if not 0 <= state < self.n_states:
            raise ModelError(f"state {state} out of range 0..{self.n_states - 1}")
        row, col = divmod(int(state), self._nx)
        return col, row

    def cell_of(self, x: float, y: float) -> int:
        """The state whose cell contains the point ``(x, y)``.

        The point must lie strictly inside one cell: a point on the grid's outer boundary, on
        an edge between cells (a whole-number ``x`` or ``y``), or outside the grid is refused,
        since it names no cell, or more than one.

        Raises
        ------
        ModelError
            If the point is not strictly inside a cell.

        Examples
        --------
        >>> world = GridWorld(6, 6)
        >>> world.cell_of(1.5, 1.5)
        7
        >>> world.cell_of(2.0, 1.5)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        stlverify.errors.ModelError: point (2, 1.5) lies on an edge between cells (x = 2); ...
        """
        for value, what in ((x, "x"), (y, "y")):
            if (
                not isinstance(value, numbers.Real)
                or isinstance(value, bool)
                or not math.isfinite(value)
            ):
                raise ModelError(f"point: {what} must be a finite number, got {describe(value)}")
        point = f"({format_number(x)}, {format_number(y)})"
        if not (0 < x < self._nx and 0 < y < self._ny):
            raise ModelError(
                f"point {point} is not strictly inside the {self._nx}x{self._ny} grid "
                f"(0 < x < {self._nx}, 0 < y < {self._ny})"
            )
        for value, what in ((x, "x"), (y, "y")):
            if float(value).is_integer():
                raise ModelError(
                    f"point {point} lies on an edge between cells ({what} = "
                    f"{format_number(value)}); give a point strictly inside one cell, such as "
                    f"its centre (col + 0.5, row + 0.5)"
                )
        return math.floor(y) * self._nx + math.floor(x)

    def __repr__(self) -> str:
        return (
            f"GridWorld(nx={self._nx}, ny={self._ny}, "
            f"p_intended={format_number(self._p_intended)}, "
            f"n_states={self.n_states}, n_actions={self.n_actions}, initial={self.initial})"
        )


def _check_size(value: Any, what: str) -> int:
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < 1:
        raise ModelError(f"{what}: expected a positive number of cells, got {describe(value)}")
    return int(value)


def _check_actions(actions: Sequence[str] | None) -> tuple[str, ...]:
    if actions is None:
        return ACTIONS
    if isinstance(actions, str) or not isinstance(actions, Sequence) or not actions:
        raise ModelError(
            f"actions: expected a non-empty list of action names, got {describe(actions)}"
        )
    for i, name in enumerate(actions):
        if name not in ACTIONS:
            raise ModelError(
                f"actions[{i}]: unknown grid action {describe(name)}, expected one of "
                f"{', '.join(ACTIONS)}"
            )
        if name in actions[:i]:
            raise ModelError(f"actions[{i}]: duplicate action {name!r}")
    return tuple(actions)


def _slip_probabilities(
    slip: Mapping[int | str, float], p_intended: float
) -> dict[int | str, float]:
    """Normalise slip weights to probabilities summing to ``1 - p_intended``."""
    if not isinstance(slip, Mapping):
        raise ModelError(f"slip: expected a mapping rotation -> weight, got {describe(slip)}")
    weights: dict[int | str, float] = {}
    for key, weight in slip.items():
        if key == "stay":
            rotation: int | str = "stay"
        elif (
            isinstance(key, numbers.Integral)
            and not isinstance(key, bool)
            and key % 45 == 0
            and key % 360 != 0
        ):
            rotation = (int(key) + 180) % 360 - 180  # into -180..135
            if rotation == -180:
                rotation = 180
        else:
            raise ModelError(
                f"slip: {describe(key)} is not a slip outcome; expected 'stay' or a nonzero "
                f"multiple of 45 degrees"
            )
        if (
            not isinstance(weight, numbers.Real)
            or isinstance(weight, bool)
            or not (math.isfinite(weight) and weight >= 0)
        ):
            raise ModelError(
                f"slip[{key!r}]: expected a non-negative weight, got {describe(weight)}"
            )
        if rotation in weights:
            raise ModelError(f"slip: {key!r} is the same outcome as another key")
        weights[rotation] = float(weight)
    total = sum(weights.values())
    rest = 1.0 - p_intended
    if total == 0:
        if rest > 0:
            raise ModelError(
                f"slip: the weights sum to 0, but 1 - p_intended = {rest:.12g} must go somewhere"
            )
        return {}
    return {rotation: rest * weight / total for rotation, weight in weights.items()}
