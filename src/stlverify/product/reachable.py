"""The product states an initial state reaches with Φ undecided, and one step over them in NumPy.

Backward induction restricted to the product states the initial state reaches with Φ
undecided (:mod:`stlverify.solve.reachable`; docs/semantics.md, "Implicit product") never
touches the model's other states. It asks the model for the rows of the MDP states it meets
(:meth:`stlverify.mdp.MDP.rows`; a grid world computes them from its geometry), a batch per
time layer, and numbers them locally in the order met: a :class:`LocalModel`. A product state
is then the *local code* ``ℓ · W + i`` of a local MDP state ℓ and the position i of a monitor
state among those of its time layer (:mod:`stlverify.product.layers`: every monitor state for
the counter monitors, only those reachable at t for the compiled DFA), and a time layer is a
sorted array of local codes. Memory follows the states met: ``ℓ · W`` codes, not ``S · M``.

The monitor enters a step as two small tables (:class:`~stlverify.product.layers.MonitorStep`):

- ``next_monitor[ℓ, i]``: the position in layer t + 1 of the monitor state after reading a
  state of label class ℓ in position i of layer t;
- ``decision[ℓ, j]``: Φ's verdict on entering, at t + 1, a state of class ℓ in position j of
  layer t + 1: +1 satisfied, −1 violated, 0 undecided (the rule of
  :func:`stlverify.solve.objective.verdict` for the counter monitors, the DFA's verdict after
  reading the state for a compiled monitor).

One backward step computes, for every code of layer t and every action a enabled in ℓ,

    Q(ℓ, i, a) = Σ_d P_a(ℓ, d) · V_{t+1}(succ(ℓ, d), j),   j = next_monitor[class(ℓ), i],

where ``V_{t+1}`` of a successor is 1 or 0 where the decision is +1 or −1, else its value in
layer t + 1. The best action is the **first enabled best**: the lowest-numbered enabled action
whose Q equals the best one (the one tie-breaking rule of every solver). The sums run over the
padded row in order ``d = 0 … D − 1``, here and in the compiled kernels of
:mod:`stlverify.product.reachable_kernels`, so the two agree to the last bit. This module does
not load numba.

Here a step is one sparse product (:class:`StepPlan`): the expanded rows as a matrix over the
*available* actions of each state only (:class:`LocalRows`, a row per state and action slot,
its non-zero entries in the order d), times the vector of every local code's ``V_{t+1}``, in
compiled code (numpy's ``bincount`` or scipy's CSR product, both adding each row's terms in
entry order from 0), then the first enabled best over the few slots. A layer that repeats the
one before (a settled window) reuses the last step's plan.
"""

from __future__ import annotations

import sys

import numpy as np

from stlverify.arrays import choice_type, code_type, distinct, first_of_runs
from stlverify.budget import MemoryBudget
from stlverify.mdp.rows import rows_bytes

__all__ = [
    "LocalModel",
    "LocalRows",
    "SparseRows",
    "StepPlan",
    "choice_rows_twin",
    "choice_type",
    "code_type",
    "distinct",
    "holds_graph",
    "steps_to",
    "forward_step_twin",
    "layer_backup_twin",
    "layer_evaluate_twin",
]

def _state_graph(mdp) -> tuple[np.ndarray, np.ndarray] | None:
    """Every ``(state, successor)`` pair of some action, read in bulk from the model's own
    arrays: a Storm-built model's choices, or the CSR matrices where they exist. None for a
    model whose transitions are computed on demand (a grid world's geometry), whose whole
    graph the reachable solve never reads."""
    choice_of = getattr(mdp, "_choice_of", None)
    if choice_of is not None:  # a ChoiceMDP: Storm's layout, states -> choices -> branches
        branches = np.asarray(mdp._branches)
        n_states, n_choices = choice_of.shape[1], len(branches) - 1
        offered = choice_of >= 0
        first = np.where(offered, choice_of, n_choices).min(axis=0)
        end = first + offered.sum(axis=0)
        if first[0] == 0 and end[-1] == n_choices and np.array_equal(first[1:], end[:-1]):
            # each state's choices are consecutive, in the order of states (as Storm numbers
            # them), and so are their entries: one repeat over the states
            degree = (branches[end] - branches[first]).astype(np.int64)
            index = code_type(n_states, 1)
            return np.repeat(np.arange(n_states, dtype=index), degree), np.asarray(mdp._targets)
        state_of_choice = np.zeros(n_choices, np.int64)
        actions, states = np.nonzero(offered)
        state_of_choice[choice_of[actions, states]] = states
        sources = np.repeat(state_of_choice, np.diff(branches.astype(np.int64)))
        return sources, np.asarray(mdp._targets, np.int64)
    if not holds_graph(mdp):
        return None
    sources, targets = [], []
    for matrix in mdp.transitions:  # a loop over actions
        sources.append(np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr)))
        targets.append(matrix.indices.astype(np.int64))
    return np.concatenate(sources), np.concatenate(targets)


def holds_graph(mdp) -> bool:
    """Whether `mdp` holds its transitions as arrays (a Storm-built model's choices, or CSR
    matrices built), not computing them on demand (a grid world's geometry): what
    :func:`steps_to` and reading every state's rows at once need.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.mdp.model import MDP
    >>> holds_graph(GridWorld(6, 6)), holds_graph(MDP([[[1.0]]], {}))
    (False, True)
    """
    return getattr(mdp, "_choice_of", None) is not None or getattr(mdp, "transitions_built",
                                                                    True)


def steps_to(mdp, goal: np.ndarray, limit: int) -> np.ndarray | None:
    """The fewest steps from each MDP state to a state of `goal` under some actions (0 in
    `goal`), counted up to `limit`; ``limit + 1`` for a state farther (or never there).

    A breadth-first search backwards over the model's graph, one vectorised pass per step,
    O(transitions) in all. None where the model has no graph to read in bulk
    (:func:`_state_graph`).

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> chain = MDP([[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]], {})
    >>> steps_to(chain, np.array([False, False, True]), 5).tolist()
    [2, 1, 0]
    >>> steps_to(chain, np.array([True, False, False]), 5).tolist()
    [0, 6, 6]
    """
    graph = _state_graph(mdp)
    if graph is None:
        return None
    S = len(goal)
    predecessors, start = _predecessors(*graph, S)
    steps = np.full(S, limit + 1, np.int64)
    frontier = np.flatnonzero(goal)
    steps[frontier] = 0
    for k in range(1, limit + 1):  # a loop over steps; each handles the whole frontier
        if not len(frontier):
            break
        begin, end = start[frontier], start[frontier + 1]
        lengths = end - begin
        taken = np.arange(int(lengths.sum())) + np.repeat(begin - np.cumsum(lengths) + lengths,
                                                         lengths)
        found = predecessors[taken]
        found = distinct(found[steps[found] > limit])
        steps[found] = k
        frontier = found
    return steps


def _predecessors(sources: np.ndarray, targets: np.ndarray,
                  n_states: int) -> tuple[np.ndarray, np.ndarray]:
    """The graph reversed, each ``(state, successor)`` pair once: the predecessors of state
    s are ``predecessors[start[s]:start[s + 1]]``, ascending.

    Each pair is packed into one integer, successor above state, and the integers sorted
    (32-bit ones where both fit in 16 bits: NumPy sorts those fastest).
    """
    bits = max(int(n_states - 1).bit_length(), 1)
    if 2 * bits <= 32:
        keys = np.left_shift(targets.astype(np.uint32), np.uint32(bits))
        keys |= sources.astype(np.uint32)
    else:
        bits = 32
        keys = np.left_shift(targets.astype(np.int64), 32)
        keys |= sources.astype(np.int64)
    keys.sort()
    keys = keys[first_of_runs(keys)]  # a pair of several choices or actions once
    predecessors = (keys & ((1 << bits) - 1)).astype(code_type(n_states, 1))
    start = np.zeros(n_states + 1, np.int64)
    np.cumsum(np.bincount(keys >> bits, minlength=n_states), out=start[1:])
    return predecessors, start


class LocalModel:
    """The MDP states met so far, numbered in the order met, with the rows of those expanded.

    Parameters
    ----------
    mdp : MDP
        Asked for rows through :meth:`~stlverify.mdp.MDP.rows`, a batch at a time.
    class_of : ndarray of int64, shape ``(S,)``
        Each MDP state's label class.
    n_monitor : int
        M, to size the codes.
    budget : MemoryBudget, optional
        Every growth of the tables is reserved here first.

    Attributes
    ----------
    n_local : int
        States met (numbered ``0 … n_local − 1``).
    states : ndarray of int64
        The MDP state of each local number (``states[:n_local]``).
    local_class : ndarray of int64
        The label class of each.
    successors : ndarray of int64, shape ``(capacity, D)``
        For an expanded state, the local numbers of its successors (``-1`` padding).
    probabilities : ndarray of float64, shape ``(capacity, D, E)``
        ``P_a(ℓ, successors[ℓ, d])`` at ``[ℓ, d, e]`` for the action ``a = actions[ℓ, e]``:
        the rows over each state's *available* actions only (enabled, or with a probability
        in the row), E the most of any state met, not over all A (a model with 12 actions of
        which 3 are enabled per state keeps a quarter of the padded table).
    actions : ndarray of int16, shape ``(capacity, E)``
        The action of each slot, ascending, ``-1`` beyond a state's available ones.
    enabled : ndarray of bool, shape ``(capacity, A)``
    expanded : ndarray of bool
        Whether a state's row has been read.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> local = LocalModel(world, np.zeros(36, np.int64), 1)
    >>> local.add(np.array([world.state_of(0, 0)])).tolist()
    [0]
    >>> local.expand(np.array([0]))
    >>> local.n_local, local.states[:local.n_local].tolist()
    (4, [0, 1, 6, 7])
    """

    def __init__(self, mdp, class_of: np.ndarray, n_monitor: int,
                 budget: MemoryBudget | None = None) -> None:
        self.mdp = mdp
        self.class_of = class_of
        self.n_monitor = n_monitor
        self.n_actions = mdp.n_actions
        self.budget = budget
        self.n_local = 0
        if budget is not None:
            budget.reserve(mdp.n_states * 8, f"the local numbers of {mdp.n_states} MDP states")
        self._local_of = np.full(mdp.n_states, -1, np.int64)
        self.capacity = 0
        self.width = 1
        self.states = np.zeros(0, np.int64)
        self.local_class = np.zeros(0, np.int64)
        self.successors = np.zeros((0, 1), np.int64)
        self.slots = 1  # E
        self.probabilities = np.zeros((0, 1, 1))
        self.actions = np.full((0, 1), -1, np.int16)
        self.enabled = np.zeros((0, self.n_actions), bool)
        self.expanded = np.zeros(0, bool)
        #: Read a Storm-built model's rows with the compiled kernel
        #: (:func:`stlverify.product.reachable_kernels.choice_rows`) instead of
        #: :meth:`~stlverify.mdp.MDP.rows`; the engine sets it once its kernels run.
        self.compiled = False
        #: Sum the backward steps with scipy's compiled sparse product
        #: (:meth:`SparseRows.dot`); the engine sets it where the work pays scipy's import.
        self.fast_sums = "scipy.sparse" in sys.modules
        self._widest: int | None = None
        self._entering: tuple | None = None
        self._accepted: tuple | None = None
        self._rows: LocalRows | None = None
        self._rows_key: tuple | None = None
        self._version = 0  # advanced whenever rows are read or the tables regrown
        self._candidates: int | None = None

    @property
    def nbytes(self) -> int:
        """Bytes the tables hold (besides the ``S`` local numbers)."""
        return self._bytes(self.capacity, self.width, self.slots)

    def _bytes(self, capacity: int, width: int, slots: int) -> int:
        return capacity * (8 + 8 + 1 + self.n_actions + 2 * slots + 8 * width
                           + 8 * width * slots)

    @property
    def kept_bytes(self) -> int:
        """Bytes of what the steps keep on the local model: its sparse rows
        (:meth:`step_rows`) and the verdicts on entering its codes (:meth:`accepted`)."""
        total = 0 if self._rows is None else self._rows.nbytes
        for kept in (self._accepted, self._entering):
            if kept is not None:
                total += kept[2].nbytes
        return total

    @property
    def n_states_bytes(self) -> int:
        """Bytes of the local numbers of every MDP state (8 per state)."""
        return self._local_of.nbytes

    def _grow(self, capacity: int, width: int, slots: int = 1) -> None:
        capacity = max(capacity, 2 * self.capacity, 64)
        width, slots = max(width, self.width), max(slots, self.slots)
        needed = self._bytes(capacity, width, slots)
        if self.budget is not None:
            self.budget.reserve(needed, f"the rows of {capacity} MDP states met")
            self.budget.release(self.nbytes)
        n, old = self.n_local, self
        successors = np.full((capacity, width), -1, np.int64)
        successors[:n, : old.width] = old.successors[:n]
        probabilities = np.zeros((capacity, width, slots))
        probabilities[:n, : old.width, : old.slots] = old.probabilities[:n]
        actions = np.full((capacity, slots), -1, np.int16)
        actions[:n, : old.slots] = old.actions[:n]
        for name, dtype in (("states", np.int64), ("local_class", np.int64),
                            ("expanded", bool)):
            array = np.zeros(capacity, dtype)
            array[:n] = getattr(old, name)[:n]
            setattr(self, name, array)
        enabled = np.zeros((capacity, self.n_actions), bool)
        enabled[:n] = old.enabled[:n]
        self.successors, self.probabilities, self.enabled = successors, probabilities, enabled
        self.actions = actions
        self.capacity, self.width, self.slots = capacity, width, slots
        self._version += 1

    def add(self, states: np.ndarray) -> np.ndarray:
        """The local numbers of MDP `states`, numbering those not met before."""
        states = np.asarray(states, np.int64)
        local = self._local_of[states]
        new = distinct(states[local < 0])
        if len(new):
            if self.n_local + len(new) > self.capacity:
                self._grow(self.n_local + len(new), self.width, self.slots)
            numbers = np.arange(self.n_local, self.n_local + len(new))
            self._local_of[new] = numbers
            self.states[numbers] = new
            self.local_class[numbers] = self.class_of[new]
            self.n_local += len(new)
            local = self._local_of[states]
        return local

    def local_of(self, states: np.ndarray) -> np.ndarray:
        """The local numbers of MDP `states`, ``-1`` for those not met."""
        return self._local_of[np.asarray(states, np.int64)]

    #: A search with L layers left reads the rows of every state not read yet at once where
    #: they are fewer than L times this: a batch of rows costs a few dozen NumPy calls
    #: (0.15-0.25 ms) and a state's row about 1.2-2.6 µs in bulk, so a search that would
    #: read the rest a layer at a time costs more (gather N=100,B=5's until over 400 steps,
    #: its 6,001 states met in 186 batches: 26 ms, against 8 ms at once).
    READ_ALL_PER_LAYER = 100

    def expand(self, local: np.ndarray, layers_left: int | None = None) -> None:
        """Read the rows of the local states `local` not read yet, numbering their successors;
        with `layers_left` (the layers a forward search has still to explore), every state's
        where that costs less (:attr:`READ_ALL_PER_LAYER`)."""
        local = np.asarray(local, np.int64)
        todo = distinct(local[~self.expanded[local]])
        if not len(todo):
            return
        if layers_left is not None and self._read_all_pays(layers_left):
            self.add(np.arange(self.mdp.n_states))  # the states not met, in their order
            todo = np.flatnonzero(~self.expanded[: self.n_local])
        scratch = self._read_bytes(len(todo))
        if self.budget is not None and scratch:
            self.budget.reserve(scratch, f"reading the choices of {len(todo)} MDP states")
        global_successors, probabilities, enabled = self._read(self.states[todo])
        if self.budget is not None and scratch:
            self.budget.release(scratch)
        n_bytes = global_successors.nbytes + probabilities.nbytes + enabled.nbytes
        if self.budget is not None:
            self.budget.reserve(n_bytes * 2, f"the rows of {len(todo)} MDP states")
        width = global_successors.shape[1]
        valid = global_successors >= 0
        successors = np.full(global_successors.shape, -1, np.int64)
        successors[valid] = self.add(global_successors[valid])
        # each state's available actions in slots 0, 1, … ascending
        available = enabled | (probabilities != 0).any(axis=2)
        row, action = np.nonzero(available)
        counts = np.bincount(row, minlength=len(todo))
        slots = max(1, int(counts.max(initial=0)))
        slot = np.arange(len(row)) - np.repeat(np.cumsum(counts) - counts, counts)
        if width > self.width or slots > self.slots or self.n_local > self.capacity:
            self._grow(self.n_local, width, slots)
        self.successors[todo, :width] = successors
        # (a state's rows are read once, into tables grown with zeros and -1)
        self.probabilities[todo[row], :width, slot] = probabilities[row, action]
        self.actions[todo[row], slot] = action
        self.enabled[todo] = enabled
        self.expanded[todo] = True
        self._version += 1
        if self.budget is not None:
            self.budget.release(n_bytes * 2)

    def _read_all_pays(self, layers_left: int) -> bool:
        """Whether reading every state's rows now costs less than a batch per layer left
        (:attr:`READ_ALL_PER_LAYER`), the model holding its graph, and fits in half of what
        the budget has left: a search that reaches few of a large model's states must not be
        refused for the rows of the others."""
        S = self.mdp.n_states
        unread = S - int(self.expanded[: self.n_local].sum())
        if unread >= layers_left * self.READ_ALL_PER_LAYER or not holds_graph(self.mdp):
            return False
        if self.budget is None:
            return True
        needed = (self._bytes(S, self.width, self.slots) - self.nbytes
                  + 2 * self._read_bytes(unread))
        return needed <= (self.budget.limit - self.budget.used) / 2

    def step_rows(self) -> LocalRows:
        """The rows of the states expanded so far as one sparse matrix (:class:`LocalRows`),
        built on first use and kept while no row is read and no flag changes."""
        key = (self._version, self.n_local, id(self.enabled))
        if self._rows is None or self._rows_key != key:
            needed = 0
            if self.budget is not None:
                entries = int(np.count_nonzero(self.probabilities[: self.n_local]))
                needed = LocalRows.bytes_for(self, entries)
                self.budget.reserve(needed, f"the sparse rows of {self.n_local} local states")
                if self._rows is not None:
                    self.budget.release(self._rows.nbytes)
            self._rows = None
            rows = LocalRows(self)
            if self.budget is not None:
                self.budget.release(needed - rows.nbytes)
            self._rows, self._rows_key = rows, key
        return self._rows

    def accepted(self, decision: np.ndarray, W: int) -> np.ndarray:
        """1.0 at each local code ``ℓ · W + j`` where Φ is accepted on entering it
        (``decision[class(ℓ), j] > 0``), else 0; kept while the table and states stay."""
        key = (id(decision), self.n_local, W)
        if self._accepted is None or self._accepted[0] != key or self._accepted[1] is not decision:
            classes = self.local_class[: self.n_local]
            judged = decision[classes, 0] if W == 1 else decision[classes][:, :W].ravel()
            self._accepted = (key, decision, (judged > 0).astype(np.float64))
        return self._accepted[2]

    def entering(self, decision: np.ndarray) -> np.ndarray:
        """For layers of one monitor state (W = 1): ``decision[class(ℓ), 0]`` of every local
        state ℓ met so far, the verdict on entering it; kept while the table and the states
        met stay the same (a window's steps share one table)."""
        key = (id(decision), self.n_local)
        if self._entering is None or self._entering[0] != key or self._entering[1] is not decision:
            verdicts = decision[self.local_class[: self.n_local], 0]
            self._entering = (key, decision, verdicts)
        return self._entering[2]

    def _read_bytes(self, n: int) -> int:
        """Bytes reading the rows of n states may take at its peak, reserved before reading:
        for a model kept by choices its entry arrays and the padded rows it returns; for one
        that pads its own rows (:func:`~stlverify.mdp.rows.padded_rows`), about 64 bytes per
        candidate transition (K per state, the model's average, at least the width so far)
        and twice the rows."""
        if getattr(self.mdp, "_choice_of", None) is None:
            if self._candidates is None:  # the model's average transitions per state, once
                S = max(self.mdp.n_states, 1)
                self._candidates = -(-int(self.mdp.n_transitions) // S)
            K = max(self._candidates, self.width, 1)
            return n * (K * 64 + 2 * rows_bytes(1, self.n_actions, K))
        if self._widest is None:
            self._widest = int(np.diff(self.mdp._branches).max(initial=0))
        entries = n * self.n_actions * max(self._widest, 1)
        return entries * (96 + 8 * self.n_actions * max(self._widest, 1)) + n * 64

    def _read(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The rows of MDP `states`: successors ``(n, D)``, probabilities ``(n, A, D)`` and
        enabled actions ``(n, A)``, as :meth:`~stlverify.mdp.MDP.rows` gives them."""
        choice_of = getattr(self.mdp, "_choice_of", None)
        if choice_of is not None and self.compiled:
            # a Storm-built model's choices, read by the kernel (its twin is choice_rows_twin)
            from stlverify.product.reachable_kernels import choice_rows

            return choice_rows(choice_of, self.mdp._branches, self.mdp._targets,
                               self.mdp._probabilities, states, self._widest)
        if choice_of is not None:
            return choice_rows_twin(choice_of, self.mdp._branches, self.mdp._targets,
                                    self.mdp._probabilities, states)
        rows = self.mdp.rows(states)
        return rows.successors, rows.probabilities, rows.enabled



def choice_rows_twin(choice_of, branches, targets, probabilities,
                     states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The padded rows of `states` from a model kept by choices (Storm's layout), in NumPy.

    What :meth:`stlverify.mdp.choices.ChoiceMDP.rows` gives (the tests hold the two, and the
    kernel :func:`stlverify.product.reachable_kernels.choice_rows`, equal): per state the union
    of its actions' successors ascending, padded with -1 to the widest, the ``(n, A, D)``
    probabilities and the ``(n, A)`` enabled actions; one pass over the entries of the
    states' choices. Within a choice the targets are distinct, so each probability lands in
    its own cell.

    Examples
    --------
    >>> successors, probabilities, enabled = choice_rows_twin(
    ...     np.array([[0, 2], [1, -1]]), np.array([0, 2, 3, 4]), np.array([0, 1, 1, 1]),
    ...     np.array([0.5, 0.5, 1.0, 1.0]), np.array([1, 0]))
    >>> successors.tolist(), probabilities.tolist(), enabled.tolist()
    ([[1, -1], [0, 1]], [[[1.0, 0.0], [0.0, 0.0]], [[0.5, 0.5], [0.0, 1.0]]], [[True, False], [True, True]])
    """
    states = np.asarray(states, np.int64)
    n, A = len(states), choice_of.shape[0]
    chosen = choice_of[:, states]  # (A, n)
    action, row = np.nonzero(chosen >= 0)
    choice = chosen[action, row].astype(np.int64)
    begin = np.asarray(branches[choice], np.int64)
    length = np.asarray(branches[choice + 1], np.int64) - begin
    owner = np.repeat(np.arange(len(choice)), length)
    entry = np.arange(int(length.sum())) + np.repeat(begin - np.cumsum(length) + length, length)
    target = np.asarray(targets[entry], np.int64)
    span = int(target.max(initial=0)) + 1
    key = row[owner] * span + target
    union = distinct(key)
    union_row = union // span
    first = np.searchsorted(union_row, np.arange(n))
    width = max(1, int(np.bincount(union_row, minlength=n).max(initial=0)))
    slot_of_union = np.arange(len(union)) - first[union_row]
    successors = np.full((n, width), -1, np.int64)
    successors[union_row, slot_of_union] = union - union_row * span
    weights = np.zeros((n, A, width))
    weights[row[owner], action[owner], slot_of_union[np.searchsorted(union, key)]] = (
        probabilities[entry])
    enabled = np.zeros((n, A), bool)
    enabled[row, action] = True
    return successors, weights, enabled


def forward_step_twin(local: LocalModel, next_monitor: np.ndarray, decision: np.ndarray,
                      codes: np.ndarray, marks: np.ndarray | None = None) -> np.ndarray:
    """The sorted distinct undecided successors of layer `codes` (rows already expanded).

    `marks`, a zeroed bool array of at least ``n_local · W`` entries, saves a sort: the
    successors are marked there, read back in order, and the marks cleared.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> chain = MDP([[[0.5, 0.5], [0.0, 1.0]]], {})
    >>> local = LocalModel(chain, np.zeros(2, np.int64), 1)
    >>> local.expand(local.add(np.array([0])))
    >>> forward_step_twin(local, np.zeros((1, 1), np.int64), np.zeros((1, 1), np.int8),
    ...                   np.array([0])).tolist()
    [0, 1]
    """
    W = next_monitor.shape[1]
    if W == 1:  # one monitor state per layer (F, U windows): codes are local states
        succ = local.successors[codes]
        keep = succ >= 0
        keep &= local.entering(decision)[succ] == 0
        targets = succ[keep]
    else:
        ell, m = np.divmod(codes, W)
        m_next = next_monitor[local.local_class[ell], m]
        succ = local.successors[ell]
        keep = succ >= 0
        keep &= decision[local.local_class[succ], m_next[:, None]] == 0
        targets = (succ * W + m_next[:, None])[keep]
    if marks is None:
        return distinct(targets)
    marks[targets] = True
    entered = np.flatnonzero(marks[: local.n_local * W])
    marks[entered] = False
    return entered


class SparseRows:
    """Rows of a sparse matrix in compressed-row form, summed against a vector in entry order.

    Row r's entries are ``indices[indptr[r]:indptr[r + 1]]`` and ``data[…]``; :meth:`dot`
    returns ``Σ data · x[indices]`` per row, each sum started at 0 and added in the order the
    entries are stored — the order of the compiled kernels, so the two agree to the last bit.
    With `fast`, the sums run in scipy's compiled CSR product (``csr_matvec``, the same order);
    else with :func:`numpy.bincount`, which adds each weight to its row's bin in entry order.
    scipy.sparse costs a fresh process about 0.1 s to import, so the engine asks for it only
    where the work is large (:data:`stlverify.solve.reachable.SCIPY_FROM_CODES`).

    Examples
    --------
    >>> rows = SparseRows(np.array([0, 2, 2, 3]), np.array([0, 1, 1]), np.array([0.5, 0.5, 1.0]), 2)
    >>> rows.dot(np.array([1.0, 3.0])).tolist(), rows.dot(np.array([1.0, 3.0]), fast=True).tolist()
    ([2.0, 0.0, 3.0], [2.0, 0.0, 3.0])
    >>> rows.take(np.array([2, 0])).dot(np.array([1.0, 3.0])).tolist()
    [3.0, 2.0]
    """

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray,
                 n_columns: int) -> None:
        self.indptr, self.indices, self.data = indptr, indices, data
        self.n_columns = int(n_columns)
        self._owner: np.ndarray | None = None
        self._csr = None

    @property
    def n_rows(self) -> int:
        return len(self.indptr) - 1

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays (and the row of each entry, or scipy's copy, once made)."""
        extra = 0 if self._owner is None else self._owner.nbytes
        if self._csr is not None:
            extra += self._csr.indptr.nbytes + self._csr.indices.nbytes
        return self.indptr.nbytes + self.indices.nbytes + self.data.nbytes + extra

    def take(self, rows: np.ndarray, fast: bool = False) -> SparseRows:
        """The rows `rows`, in that order (a loop-free gather of their entries; with `fast`,
        scipy's compiled row gather)."""
        rows = np.asarray(rows, np.int64)
        if fast:
            picked = self._scipy()[rows]
            out = SparseRows(picked.indptr, picked.indices, picked.data, self.n_columns)
            out._csr = picked
            return out
        begin = self.indptr[rows]
        lengths = self.indptr[rows + 1] - begin
        indptr = np.zeros(len(rows) + 1, np.int64)
        np.cumsum(lengths, out=indptr[1:])
        entry = np.arange(int(indptr[-1]), dtype=np.int64)
        entry += np.repeat(begin - indptr[:-1], lengths)
        return SparseRows(indptr, self.indices[entry], self.data[entry], self.n_columns)

    def _scipy(self):
        """The same rows as a ``scipy.sparse.csr_matrix`` (sharing the arrays), made once."""
        if self._csr is None:
            from scipy.sparse import csr_matrix

            self._csr = csr_matrix((self.data, self.indices, self.indptr),
                                   shape=(self.n_rows, self.n_columns), copy=False)
        return self._csr

    def dot(self, x: np.ndarray, fast: bool = False) -> np.ndarray:
        """``Σ_e data[e] · x[indices[e]]`` over each row's entries in order, from 0."""
        if fast:
            return self._scipy() @ x
        if self._owner is None:
            self._owner = np.repeat(np.arange(self.n_rows, dtype=np.int64),
                                    np.diff(self.indptr))
        weights = np.take(x, self.indices)
        weights *= self.data
        return np.bincount(self._owner, weights, minlength=self.n_rows)


class LocalRows:
    """Every expanded local state's rows as one sparse matrix over its *available* actions.

    A state's available actions (enabled, or with any probability in its row) take slots
    ``0 … E − 1`` in ascending order, E the most of any state (:attr:`LocalModel.actions`);
    row ``k · n + ℓ`` (n local states) holds slot k of state ℓ, its entries
    ``P_a(ℓ, successors[ℓ, d])`` for ``d = 0 … D − 1`` where non-zero, in that order, and
    columns the local states: the local model's ``(n, D, E)`` table without its zeros.

    Attributes
    ----------
    matrix : SparseRows
        ``E · n`` rows, ``n`` columns.
    width : int
        E.
    actions : ndarray of int8 (int16 beyond 127 actions), shape ``(E, n)``
        The action in each slot, -1 beyond a state's available ones.
    enabled : ndarray of bool, shape ``(E, n)``
        Whether the slot's action is enabled.
    slot : ndarray of int16, shape ``(n, A)``
        Each action's slot, -1 where not available.
    """

    def __init__(self, local: LocalModel) -> None:
        n, A, D, E = local.n_local, local.n_actions, local.width, local.slots
        actions = local.actions[:n]
        # the non-zero entries in (ℓ, e, d) order, read off the local (n, D, E) table
        nonzero = np.ascontiguousarray((local.probabilities[:n] != 0).transpose(0, 2, 1))
        flat = np.flatnonzero(nonzero)
        del nonzero
        pair = flat // D  # ℓ · E + e
        ell = pair // E
        e = (pair - ell * E).astype(np.int16)
        d = flat - pair * D
        self.width, self.n_local = E, n
        self.actions = np.ascontiguousarray(actions.T).astype(choice_type(A))
        owner, slots = np.nonzero(actions >= 0)
        chosen = actions[owner, slots].astype(np.int64)
        self.enabled = np.zeros((E, n), bool)
        self.enabled[slots, owner] = local.enabled[owner, chosen]
        self.slot = np.full((n, A), -1, np.int16)
        self.slot[owner, chosen] = slots
        #: Whether every available action is enabled (an expanded state has one at least,
        #: in slot 0; a state not expanded has none, and is in no layer that is backed up)
        self.all_enabled = bool(np.array_equal(self.enabled, self.actions >= 0))
        # row k · n + ℓ: sorted by slot (a stable radix sort of small integers) the entries
        # go to (k, ℓ, d) order, d ascending within each row
        order = np.argsort(e, kind="stable")
        row = e[order].astype(np.int64) * n + ell[order]
        indptr = np.zeros(E * n + 1, np.int64)
        np.cumsum(np.bincount(row, minlength=E * n), out=indptr[1:])
        index_type = np.int32 if n < 2**31 else np.int64
        indices = local.successors[:n].ravel()[(ell * D + d)[order]].astype(index_type)
        data = local.probabilities[:n].ravel()[((ell * D + d) * E + e)[order]]
        self.matrix = SparseRows(indptr, indices, data, n)

    @staticmethod
    def bytes_for(local: LocalModel, entries: int) -> int:
        """Bytes building the table of `entries` non-zero probabilities may take at its peak:
        two masks over the padded table, about nine integer arrays over the entries and
        four over the ``(ℓ, a)`` pairs."""
        n, A, D, E = local.n_local, local.n_actions, local.width, local.slots
        return 2 * n * D * E + entries * 72 + n * (A * 3 + E * 40)

    @property
    def nbytes(self) -> int:
        return (self.matrix.nbytes + self.actions.nbytes + self.enabled.nbytes
                + self.slot.nbytes)


class StepPlan:
    """What one backward step from layer t to layer t + 1 reads, besides layer t + 1's values.

    The step as a sparse matrix (:class:`SparseRows`) with a row per code of layer t and
    available action (slot k of code i in row ``k · n + i``) and a column per code of the
    local model: ``Q = matrix · x``, where ``x`` holds each code's ``V_{t+1}`` — 1 where Φ is
    accepted on entering it, its value where it is in layer t + 1, else 0 — adds the terms in
    the padded row's order ``d = 0 … D − 1``, as the kernels do (:class:`LocalRows`). Where
    the layer holds most of the local states (one monitor state per layer), the matrix is the
    local model's own and the codes' rows are picked after the product. Where a long window's
    layers have settled (the same states under the same monitor tables, shared arrays:
    :func:`stlverify.solve.reachable.reachable_satisfaction`), consecutive steps have the
    same plan, and it is built once.

    Parameters
    ----------
    local, next_monitor, decision, codes, next_codes
        As for :func:`layer_backup_twin`.
    positions : ndarray of int32, optional
        Unused (kept for the callers that pass scratch).
    rows : bool
        Keep the slots' enabled flags (what a backup reads); an evaluation does not need them.
    fast : bool, optional
        Sum with scipy's compiled product (:meth:`SparseRows.dot`); by default as the local
        model says (``local.fast_sums``).
    """

    #: A layer holding at least this share of the local codes (``n_local · W``) is summed
    #: over the local model's own matrix — times the values as an ``(n_local, W)`` array
    #: where W > 1 (scipy's product of a sparse and a dense matrix) — its rows picked after
    #: the product (no gather of its rows, which costs about five times a row's product),
    #: until the plan is used a second time (:meth:`settle`).
    PICK_FROM = 0.2

    def __init__(self, local, next_monitor, decision, codes, next_codes, positions=None,
                 rows=True, fast=None):
        self.codes, self.next_codes = codes, next_codes
        self.next_monitor, self.decision = next_monitor, decision
        self.fast = local.fast_sums if fast is None else bool(fast)
        table = local.step_rows()
        self.table = table
        W = next_monitor.shape[1]
        n_local = table.n_local
        n = len(codes)
        if W == 1:  # one monitor state per layer: codes are local states
            self.ell, self._m = np.asarray(codes, np.int64), None
        else:
            self.ell, self._m = np.divmod(codes, W)
        self.W = W
        self.width = table.width
        self.whole = W == 1 and n == n_local and (n == 0 or int(self.ell[-1]) == n - 1)
        self.pick = not self.whole and self.picks(n, n_local, W, self.fast)
        self.matrix = table.matrix
        self._picked = None  # where W > 1, the flat index of each slot and code in the sums
        if not (self.whole or self.pick):
            self._take(local)
        self.enabled = None  # the slots' enabled flags, (E, n), gathered on first use
        self._actions = None  # and their actions
        self._local_class = local.local_class
        self._accepted = local.accepted(decision, W)
        self._own: np.ndarray | None = None  # a settled plan's own copy of _accepted

    def _take(self, local) -> None:
        """The matrix of the codes' own rows (row ``k · n + i``: slot k of code i)."""
        table, ell = self.table, self.ell
        picked = (np.arange(table.width, dtype=np.int64)[:, None] * table.n_local
                  + ell[None, :]).ravel()
        matrix = table.matrix.take(picked, self.fast)
        if self.W > 1:  # the successor's code: its local state · W + the next monitor position
            m_next = self.next_monitor[local.local_class[ell], self._m]
            lengths = np.diff(matrix.indptr)
            indices = matrix.indices.astype(np.int64) * self.W
            indices += np.repeat(np.tile(m_next, table.width), lengths)
            matrix = SparseRows(matrix.indptr, indices, matrix.data, table.n_local * self.W)
        self.matrix, self.pick, self._picked = matrix, False, None

    def settle(self, local) -> None:
        """Called when the plan serves another step (a settled window): from now on it sums
        the codes' own rows only, and writes layer t + 1's values into its own copy of the
        accepted codes' ones (the same codes every step: no copy or restore per step)."""
        if self.pick:
            self._take(local)
        if self._own is None:
            self._own = self._accepted.copy()

    @property
    def nbytes(self) -> int:
        """Bytes the plan's own arrays hold (not the local model's table it may share)."""
        own = 0 if self.matrix is self.table.matrix else self.matrix.nbytes
        for array in (self._picked, self._m, self._accepted, self._own):  # (accepted: shared)
            if array is not None:
                own += array.nbytes
        for array, shared in ((self.enabled, self.table.enabled),
                              (self._actions, self.table.actions)):
            if array is not None and array is not shared:
                own += array.nbytes
        return own + self.ell.nbytes

    @property
    def evaluate_bytes(self) -> int:
        """Bytes :meth:`evaluate` allocates: the values of every local code, the sums of the
        matrix's rows, and a few arrays over the codes."""
        return self._accepted.nbytes + self.matrix.n_rows * 8 + len(self.codes) * 40

    @classmethod
    def picks(cls, n_codes: int, n_local: int, W: int, fast: bool) -> bool:
        """Whether a step over `n_codes` codes sums the local model's own matrix."""
        return n_codes >= cls.PICK_FROM * n_local * W and (W == 1 or fast)

    @staticmethod
    def bytes_for(local, n_codes: int, W: int) -> int:
        """Bytes one step over `n_codes` codes may allocate beside its results: its matrix
        (at most one entry per slot and successor), the values of every code and the sums
        (of every local code and slot where it sums the local model's matrix)."""
        D = local.width
        E = local._rows.width if local._rows is not None else local.slots
        W = max(W, 1)
        sums = local.n_local * E * W * 8 if StepPlan.picks(
            n_codes, local.n_local, W, local.fast_sums) else local.n_local * E * 16
        return n_codes * E * (D * 28 + 48) + local.n_local * W * 16 + sums

    def matches(self, codes, next_codes, next_monitor, decision) -> bool:
        """Whether this plan is the one of the step from `codes` to `next_codes` under these
        monitor tables (the same arrays, not equal ones)."""
        return (self.codes is codes and self.next_codes is next_codes
                and self.next_monitor is next_monitor and self.decision is decision)

    def sums(self, next_values: np.ndarray) -> np.ndarray:
        """``Q`` of every slot of every code, ``(E, n)`` (0 in a slot beyond a code's
        available actions)."""
        # x: 1 where accepted on entering, else 0 (the local model's array over every local
        # code, n_local · W) … and layer t + 1's values where undecided: written into that
        # array for the product and put back after it, not a copy of it per step (with a
        # counter monitor of many states the copy cost more than the step)
        if self._own is not None:  # a settled plan: its own copy, the same codes each step
            self._own[self.next_codes] = next_values
            return self._sums(self._own)
        x = self._accepted
        saved = x[self.next_codes] if len(next_values) else None
        if saved is not None:
            x[self.next_codes] = next_values
        try:
            return self._sums(x)
        finally:
            if saved is not None:
                x[self.next_codes] = saved

    def _sums(self, x: np.ndarray) -> np.ndarray:
        if not self.pick:
            return self.matrix.dot(x, self.fast).reshape(self.width, -1)
        if self.W == 1:
            # (take, not [:, ell], whose result NumPy lays out column by column)
            return self.matrix.dot(x, self.fast).reshape(self.width, -1).take(self.ell, axis=1)
        # Y[k · n_local + ℓ, j] = Σ P · V(successor, j); code (ℓ, i) reads j = its next position
        sums = self.matrix.dot(x.reshape(self.table.n_local, self.W), True)
        if self._picked is None:
            m_next = self.next_monitor[self._local_class[self.ell], self._m]
            rows = (np.arange(self.width, dtype=np.int64)[:, None] * self.table.n_local
                    + self.ell[None, :])
            self._picked = rows * self.W + m_next[None, :]
        return sums.ravel()[self._picked]

    def evaluate(self, local, chosen: np.ndarray, next_values: np.ndarray) -> np.ndarray:
        """Expected V_{t+1} under the action ``chosen[i]`` in each code, ``(n,)``: what
        :func:`layer_evaluate_twin` returns for this step."""
        q = self.sums(next_values)
        slot = self.table.slot[self.ell, np.asarray(chosen, np.int64)].astype(np.int64)
        out = q[np.maximum(slot, 0), np.arange(len(self.codes))]
        out[slot < 0] = 0.0  # an action with no row: no probability anywhere
        return out

    def action_sums(self, local, next_values: np.ndarray) -> np.ndarray:
        """Expected V_{t+1} of every action in each code, ``(n, A)`` (0 for an action without
        a row): :meth:`evaluate` of every action from one product."""
        q = self.sums(next_values)
        n = len(self.codes)
        out = np.zeros((n, local.n_actions))
        actions = self.table.actions if self.whole else self.table.actions.take(self.ell, axis=1)
        for k in range(self.width):  # a loop over action slots
            has = np.flatnonzero(actions[k] >= 0)
            out[has, actions[k][has]] = q[k][has]
        return out

    def best(self, next_values: np.ndarray, maximise: bool) -> tuple[np.ndarray, np.ndarray]:
        """The best Q over the enabled slots of each code and its first action (the lowest
        slot attaining it: slots ascend with the actions)."""
        q = self.sums(next_values)
        n = len(self.codes)
        if self._actions is None:  # the slots' actions, gathered once per plan
            self._actions = self.table.actions if self.whole else self.table.actions.take(self.ell, axis=1)
        if maximise and self.table.all_enabled:
            # every available action is enabled, and a slot beyond a code's actions sums to
            # 0, never above an available one: the first slot of the largest sum
            masked = q
        else:
            if self.enabled is None:
                self.enabled = (self.table.enabled if self.whole else
                                self.table.enabled.take(self.ell, axis=1))
            masked = np.where(self.enabled, q, -np.inf if maximise else np.inf)
        best = masked.max(axis=0) if maximise else masked.min(axis=0)
        # the action of the lowest slot attaining it: from the last slot down
        choice = self._actions[self.width - 1]
        for k in range(self.width - 2, -1, -1):  # a loop over action slots
            choice = np.where(masked[k] == best, self._actions[k], choice)
        if self.width == 1:
            choice = choice.copy()
        return best, choice


def layer_backup_twin(
    local: LocalModel,
    next_monitor: np.ndarray,
    decision: np.ndarray,
    codes: np.ndarray,
    next_codes: np.ndarray,
    next_values: np.ndarray,
    maximise: bool,
    positions: np.ndarray | None = None,
    plan: StepPlan | None = None,
    fast: bool | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One backward step over the codes of a layer: best expected V_{t+1} and its first action.

    Parameters
    ----------
    local : LocalModel
        With the rows of every code's state expanded.
    next_monitor : ndarray of int64, shape ``(L, W)``
        The monitor's update per label class, from positions in layer t to positions in
        layer t + 1.
    decision : ndarray of int8, shape ``(L, W)``
        Φ's verdict on entering a state of class ℓ in position j of layer t + 1.
    codes : ndarray of int64
        Layer t's local codes, sorted.
    next_codes, next_values : ndarray of int64, ndarray of float64
        Layer t + 1's sorted undecided codes and their values.
    maximise : bool
    positions : ndarray of int32, optional
        Unused scratch (the step reads values through a vector over the local codes).
    plan : StepPlan, optional
        This step's plan if built already (:meth:`StepPlan.matches`); else it is built.
    fast : bool, optional
        As for :class:`StepPlan`.

    Returns
    -------
    best : ndarray of float64, shape ``(len(codes),)``
    choice : ndarray of int8 (int16 beyond 127 actions), shape ``(len(codes),)``
        The first enabled action attaining `best`.
    """
    if plan is None or not plan.matches(codes, next_codes, next_monitor, decision):
        plan = StepPlan(local, next_monitor, decision, codes, next_codes, fast=fast)
    return plan.best(next_values, maximise)


def layer_evaluate_twin(
    local: LocalModel,
    next_monitor: np.ndarray,
    decision: np.ndarray,
    codes: np.ndarray,
    chosen: np.ndarray,
    next_codes: np.ndarray,
    next_values: np.ndarray,
    positions: np.ndarray | None = None,
    fast: bool | None = None,
) -> np.ndarray:
    """Expected V_{t+1} under the action `chosen[i]` in each code (see :func:`layer_backup_twin`)."""
    plan = StepPlan(local, next_monitor, decision, codes, next_codes, rows=False, fast=fast)
    return plan.evaluate(local, chosen, next_values)
