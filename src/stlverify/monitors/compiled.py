"""A monitor compiled from any bounded-time STL formula: a minimal DFA over label classes.

The fragment's counter monitors (:mod:`stlverify.monitors.counter`) handle only the paper's
three layers. :class:`CompiledMonitor` takes any formula of :mod:`stlverify.stl` — any nesting,
``!`` anywhere, ``& | ->``, ``F``, ``G`` and ``U`` with ``[a,b]`` intervals — and builds a
deterministic automaton that reads the trajectory ``s_0 … s_T`` (``T = hrz(Φ)``) one state at a
time and says whether ``s_{0:T} ⊨ Φ`` at time 0 (docs/semantics.md, "Beyond the fragment").

Construction:

1. **Letters.** The formula's distinct predicates are its atoms; a state's *label class* is the
   truth vector of the atoms in it. The caller passes the classes that occur in the model
   (:func:`atom_truth`, :func:`label_classes`), so letters that never occur cost nothing.
2. **Residuals.** A monitor state is a residual formula — what the rest of the trajectory must
   satisfy — kept in a canonical hash-consed form (:mod:`stlverify.monitors.progression`).
   Reading a state replaces the residual by its progression; states are built breadth-first,
   time layer by time layer, from Φ itself, so only reachable ones exist. A residual encodes
   the relative time itself (``F[0,6]`` becomes ``F[0,5]``), so the automaton carries time.
3. **Minimisation.** The transition graph is acyclic apart from the two constants, and every
   step lowers a residual's horizon. Going up by horizon, two residuals are merged exactly
   when, letter by letter, their successors were merged (Revuz's minimisation of acyclic
   automata), and a residual all of whose successors are ``true`` (``false``) is ``true``
   (``false``). Two monitor states are then the same exactly when they have the same set of
   accepting continuations over the given letters, so the automaton is the smallest exact one
   with time in its states, and its verdicts come as early as the letters allow.

A state's **verdict** is ``ACCEPTED`` (every continuation satisfies Φ), ``REJECTED`` (none
does) or ``OPEN``; the decided ones are absorbing, and after ``T + 1`` states every verdict is
decided (checked while building).

Examples
--------
>>> from stlverify.stl.parse import parse
>>> monitor = CompiledMonitor(parse("F[0,2] x > 1"))     # all 2 letters: x > 1 or not
>>> monitor.n_states, monitor.layer_sizes       # F[0,2], F[0,1], x > 1 at the last step, sinks
(5, (1, 2, 2, 2))
>>> import numpy as np
>>> states, verdicts = monitor.run(np.array([[False], [False], [True]]))
>>> [Verdict(v).name for v in verdicts]
['OPEN', 'OPEN', 'OPEN', 'ACCEPTED']
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from enum import IntEnum

import numpy as np

from stlverify.arrays import distinct, distinct_rows, first_of_runs
from stlverify.errors import FormulaError, ModelError, SizeError
from stlverify.monitors.counter import DEFAULT_MEMORY_BUDGET
from stlverify.monitors.progression import FALSE, TRUE, ResidualStore, atoms_of
from stlverify.stl.ast import Formula, Predicate, horizon
from stlverify.stl.semantics import evaluate_state_formula

__all__ = [
    "CompiledMonitor",
    "Verdict",
    "atom_truth",
    "label_classes",
    "all_label_classes",
    "DEFAULT_MAX_STATES",
]

#: Default cap on the number of residuals a compiled monitor may reach while it is built.
DEFAULT_MAX_STATES = 1_000_000

# Bytes the construction keeps per residual and letter (its successor list, the final table,
# the minimisation signature), and per node of the residual store and letter (its memoised
# successors) plus a fixed overhead (node tables, hash-consing dictionary), measured roughly
# against tracemalloc peaks on CPython; an estimate within a factor of about 1.5, not an
# accounting.
_BYTES_PER_STATE_LETTER = 40
_BYTES_PER_NODE_LETTER = 8
_BYTES_PER_NODE = 500
_BYTES_PER_JUNCTION = 500  # a memoised ∧/∨: its frozenset of operands and dictionary entry


#: How many built monitors :meth:`CompiledMonitor.shared` keeps, each of at most
#: :data:`SHARED_BYTES` (its construction's estimate): a large monitor is not held on after
#: its product is gone, and building one again costs little beside its product.
SHARED = 4
SHARED_BYTES = 32 * 2**20
_shared: dict[tuple, CompiledMonitor] = {}


class Verdict(IntEnum):
    """What a monitor state says about the trajectory read so far."""

    #: Some continuations satisfy Φ and some do not.
    OPEN = 0
    #: Every continuation satisfies Φ (absorbing).
    ACCEPTED = 1
    #: No continuation satisfies Φ (absorbing).
    REJECTED = 2


def _as_formula(formula: Formula | str) -> Formula:
    if isinstance(formula, str):
        from stlverify.stl.parse import parse

        return parse(formula)
    if not isinstance(formula, Formula):
        raise FormulaError(f"expected a Formula or its text, got {formula!r}")
    return formula


def all_label_classes(n_atoms: int, memory_budget: int = DEFAULT_MEMORY_BUDGET) -> np.ndarray:
    """Every truth vector of `n_atoms` atoms, shape ``(2**n_atoms, n_atoms)``, atom 0 slowest.

    Raises
    ------
    SizeError
        If the table would not fit `memory_budget`.

    Examples
    --------
    >>> all_label_classes(2).tolist()
    [[False, False], [False, True], [True, False], [True, True]]
    """
    needed = 2**n_atoms * max(n_atoms, 1)
    if needed > memory_budget:
        raise SizeError(f"all {2**n_atoms} label classes of {n_atoms} atoms", needed,
                        memory_budget)
    return np.array(list(itertools.product((False, True), repeat=n_atoms)), dtype=bool).reshape(
        2**n_atoms, n_atoms
    )


def atom_truth(
    formula: Formula | str | Sequence[Predicate], valuations: Mapping[str, object]
) -> np.ndarray:
    """Truth of each atom of `formula` in each model state, from the states' valuations.

    Parameters
    ----------
    formula : Formula, str or sequence of Predicate
        The formula (its atoms are :attr:`CompiledMonitor.atoms`, in that order) or the atoms.
    valuations : mapping of str to array_like
        Variable name -> value in each state, shape ``(S,)`` each (e.g. ``mdp.signal``).

    Returns
    -------
    ndarray of bool, shape ``(S, n_atoms)``

    Raises
    ------
    ModelError
        If an atom reads a variable the valuations do not have.

    Examples
    --------
    >>> atom_truth("F[0,3] (x > 1 & y > 2)", {"x": [0, 2, 2], "y": [3, 0, 3]}).tolist()
    [[False, True], [True, False], [True, True]]
    """
    if isinstance(formula, Formula | str):
        atoms = atoms_of(_as_formula(formula))
    else:
        atoms = tuple(formula)
    missing = sorted({name for atom in atoms for name in atom.variables()} - set(valuations))
    if missing:
        raise ModelError(
            f"the formula reads variable {missing[0]!r}, which the model's states do not have "
            f"(they have {', '.join(map(repr, valuations)) or 'no variables'})"
        )
    if not atoms:
        return np.zeros((0, 0), dtype=bool)
    return np.stack([evaluate_state_formula(atom, valuations) for atom in atoms], axis=1)


def label_classes(truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a truth table and the class of each state.

    Parameters
    ----------
    truth : array_like of bool, shape ``(S, n_atoms)``

    Returns
    -------
    classes : ndarray of bool, shape ``(L, n_atoms)``
        The distinct rows, sorted.
    class_of : ndarray of int64, shape ``(S,)``

    Examples
    --------
    >>> classes, class_of = label_classes([[True, False], [False, False], [True, False]])
    >>> classes.tolist(), class_of.tolist()
    ([[False, False], [True, False]], [1, 0, 1])
    """
    truth = np.asarray(truth, dtype=bool)
    if truth.ndim != 2:
        raise ModelError(f"expected a truth table of shape (S, n_atoms), got {truth.shape}")
    return distinct_rows(truth)


class CompiledMonitor:
    """Deterministic finite automaton deciding a bounded STL formula on ``s_0 … s_T``.

    Parameters
    ----------
    formula : Formula or str
        Any formula of :mod:`stlverify.stl` (bounded by construction).
    classes : array_like of bool, shape ``(L, n_atoms)``, optional
        The letters: truth vectors of :attr:`atoms` that occur (see :func:`atom_truth` and
        :func:`label_classes`). Default: all ``2**n_atoms`` of them.
    minimise : bool, default True
        Merge states with the same accepting continuations (see the module docstring). Without
        it, states are the distinct canonical residuals and a verdict is decided only when the
        residual is the constant ``true`` or ``false``; exact either way.
    memory_budget : int, optional
        Bytes the construction may use (default 4 GiB), estimated as it goes.
    max_states : int, optional
        Most residuals the construction may reach (default ``DEFAULT_MAX_STATES``).

    Attributes
    ----------
    formula : Formula
    atoms : tuple of Predicate
        The letters' coordinates, in order of first appearance in `formula`.
    classes : ndarray of bool, shape ``(L, n_atoms)``
    horizon : int
        ``T = hrz(formula)``: the monitor reads ``T + 1`` states.
    n_states : int
        Number of monitor states ``M``, all reachable from :attr:`initial`.
    initial : int
        The state before anything is read, 0.
    next_state : ndarray of int64, shape ``(M, L)``
        ``next_state[m, l]``: the state after reading a state of class ``l`` in state ``m``.
    verdict : ndarray of int8, shape ``(M,)``
        A :class:`Verdict` per state.
    accepted_state, rejected_state : int or None
        The absorbing ``ACCEPTED`` / ``REJECTED`` state, if reachable.
    layers : tuple of ndarray of int64
        ``layers[t]``: the states reachable after exactly ``t`` states were read,
        ``t = 0 … T + 1``; a state may lie in several layers. ``layers[T + 1]`` holds decided
        states only.
    layer_sizes : tuple of int
    n_residuals : int
        Distinct canonical residuals reached before minimisation.

    Raises
    ------
    FormulaError
        If `formula` is not a formula.
    ModelError
        If `classes` is not a boolean table with one column per atom and distinct rows.
    SizeError
        If the construction passes `memory_budget` or `max_states`; refused as soon as the
        running estimate passes it.

    Examples
    --------
    Case study 1 over its two letters (in the goal or not), and over every truth vector of its
    two atoms:

    >>> monitor = CompiledMonitor("F[0,6] G[0,1] (x>4 & y>4)", [[False, False], [True, True]])
    >>> monitor.n_states, max(monitor.layer_sizes)
    (15, 3)
    >>> CompiledMonitor("F[0,6] G[0,1] (x>4 & y>4)").n_states
    15
    """

    is_exact = True

    def __init__(
        self,
        formula: Formula | str,
        classes: np.ndarray | Sequence[Sequence[bool]] | None = None,
        *,
        minimise: bool = True,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
        max_states: int = DEFAULT_MAX_STATES,
    ) -> None:
        self.formula = _as_formula(formula)
        self.atoms = atoms_of(self.formula)
        self.horizon = horizon(self.formula)
        self.classes = self._check_classes(classes, memory_budget)
        self.minimised = bool(minimise)
        self.memory_budget = memory_budget
        self.max_states = max_states
        store = ResidualStore(self.atoms, self.classes)
        residuals, successors = self._explore(store)
        self.n_residuals = len(residuals)
        if self.minimised:
            block, block_verdict = self._minimise(store, residuals, successors)
        else:
            block = np.arange(len(residuals))
            block_verdict = np.where(
                residuals == TRUE, Verdict.ACCEPTED,
                np.where(residuals == FALSE, Verdict.REJECTED, Verdict.OPEN),
            ).astype(np.int8)
        self._store = store
        self._finish(residuals, successors, block, block_verdict)

    @classmethod
    def shared(
        cls,
        formula: Formula | str,
        classes: np.ndarray | Sequence[Sequence[bool]] | None = None,
        *,
        minimise: bool = True,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
        max_states: int = DEFAULT_MAX_STATES,
    ) -> CompiledMonitor:
        """The monitor ``CompiledMonitor(formula, classes, ...)`` builds, built once.

        A built monitor is never changed, so one built already for the same formula, letters
        and minimisation (the latest :data:`SHARED` of them are kept) is returned instead of
        building it again, if it fits `memory_budget` and `max_states`; else it is built
        as by the constructor, which raises what the constructor raises. The command line
        builds a formula's monitor over every letter while Storm builds the model, and the
        product takes it if the model has every letter.

        Examples
        --------
        >>> first = CompiledMonitor.shared("F[0,3] g > 0.5")
        >>> CompiledMonitor.shared("F[0,3] g > 0.5", [[False], [True]]) is first
        True
        """
        formula = _as_formula(formula)
        n_atoms = len(atoms_of(formula))
        table = (all_label_classes(n_atoms, memory_budget) if classes is None
                 else np.asarray(classes))
        key = (formula, bool(minimise), table.shape, table.astype(bool).tobytes())
        kept = _shared.get(key)
        if kept is None or not kept._fits(memory_budget, max_states):
            kept = cls(formula, table, minimise=minimise, memory_budget=memory_budget,
                       max_states=max_states)
        _shared.pop(key, None)
        if kept._built_bytes() <= SHARED_BYTES:
            _shared[key] = kept  # the latest last
            while len(_shared) > SHARED:
                del _shared[next(iter(_shared))]
        return kept

    def _built_bytes(self) -> int:
        """What building this monitor was estimated to take (:meth:`_check_size`'s final
        estimate)."""
        store, n_letters = self._store, self._store.n_letters
        return (
            self.n_residuals * n_letters * _BYTES_PER_STATE_LETTER
            + store.n_nodes * (n_letters * _BYTES_PER_NODE_LETTER + _BYTES_PER_NODE)
            + store.n_junctions * _BYTES_PER_JUNCTION
        )

    def _fits(self, memory_budget: int, max_states: int) -> bool:
        """Whether building this monitor again would pass `memory_budget` and `max_states`."""
        return self._built_bytes() <= memory_budget and self.n_residuals <= max_states

    # -- construction --------------------------------------------------------------------------

    def _check_classes(self, classes: object, memory_budget: int) -> np.ndarray:
        n_atoms = len(self.atoms)
        if classes is None:
            return all_label_classes(n_atoms, memory_budget)
        table = np.asarray(classes)
        if table.dtype != bool and not (
            table.dtype.kind in "iu" and np.isin(table, (0, 1)).all()
        ):
            raise ModelError(f"label classes: expected a boolean array, got dtype {table.dtype}")
        table = table.astype(bool)
        if table.ndim != 2 or table.shape[1] != n_atoms or table.shape[0] == 0:
            raise ModelError(
                f"label classes: expected shape (L, {n_atoms}) with L >= 1 (one column per atom "
                f"of {self.formula}), got {np.asarray(classes).shape}"
            )
        if len(distinct_rows(table)[0]) != len(table):
            raise ModelError("label classes: expected distinct rows, got a repeated one")
        return table

    def _check_size(self, n_states: int, store: ResidualStore) -> None:
        n_letters = store.n_letters
        needed = (
            n_states * n_letters * _BYTES_PER_STATE_LETTER
            + store.n_nodes * (n_letters * _BYTES_PER_NODE_LETTER + _BYTES_PER_NODE)
            + store.n_junctions * _BYTES_PER_JUNCTION
        )
        if needed > self.memory_budget:
            raise SizeError(
                f"a compiled monitor of more than {n_states} states over {n_letters} label "
                f"classes for {self.formula}", needed, self.memory_budget,
            )
        if n_states > self.max_states:
            capped = self.max_states * n_letters * _BYTES_PER_STATE_LETTER
            raise SizeError(
                f"a compiled monitor of more than max_states={self.max_states} states for "
                f"{self.formula}", max(needed, capped + 1), min(capped, self.memory_budget),
            )

    def _explore(self, store: ResidualStore) -> tuple[np.ndarray, np.ndarray]:
        """Residuals reachable from Φ, breadth first by time, and their successor indices."""
        root = store.add_formula(self.formula)
        index = {root: 0}
        residuals = [root]
        rows: list[list[int]] = []  # successor nodes of residuals[i], filled in index order
        layer = [root]
        T = self.horizon
        for t in range(T + 1):
            following: dict[int, None] = {}
            for node in layer:
                # after t states, a residual must be decidable by the T + 1 - t still to come
                assert store.is_constant(node) or store.horizon(node) + 1 <= T + 1 - t, (
                    f"residual {store.describe(node)} at t={t} outlives T={T}"
                )
                following.update(dict.fromkeys(store.successors(node)))
            for node in following:
                if node not in index:
                    index[node] = len(residuals)
                    residuals.append(node)
                    self._check_size(len(residuals), store)
            layer = list(following)
        # the verdict at T is total: after T + 1 states every residual is true or false
        assert all(store.is_constant(node) for node in layer), (
            f"undecided residual after T + 1 = {T + 1} states: "
            f"{next(store.describe(n) for n in layer if not store.is_constant(n))}"
        )
        for node in residuals:
            rows.append(store.successors(node))
        lookup = np.full(store.n_nodes, -1, dtype=np.int64)
        lookup[np.array(residuals, dtype=np.int64)] = np.arange(len(residuals))
        successors = lookup[np.array(rows, dtype=np.int64).reshape(len(residuals), -1)]
        assert (successors >= 0).all()
        return np.array(residuals, dtype=np.int64), successors

    def _minimise(
        self, store: ResidualStore, residuals: np.ndarray, successors: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Block of each residual (same block = same accepting continuations), block verdicts."""
        n, n_letters = successors.shape
        need = np.array(
            [0 if store.is_constant(int(r)) else store.horizon(int(r)) + 1 for r in residuals]
        )
        block = np.full(n, -1, dtype=np.int64)
        accepted, rejected = 0, 1  # block numbers of "everything" and "nothing"
        block[residuals == TRUE] = accepted
        block[residuals == FALSE] = rejected
        signatures = {
            np.full(n_letters, accepted, np.int64).tobytes(): accepted,
            np.full(n_letters, rejected, np.int64).tobytes(): rejected,
        }
        for value in range(1, int(need.max()) + 1):  # one horizon at a time, low to high
            group = np.flatnonzero(need == value)
            signature = block[successors[group]]
            assert (signature >= 0).all(), "a successor of higher or equal horizon"
            for state, row in zip(group.tolist(), signature, strict=True):
                key = row.tobytes()
                found = signatures.get(key)
                if found is None:
                    found = signatures[key] = len(signatures)
                block[state] = found
        verdict = np.full(len(signatures), Verdict.OPEN, dtype=np.int8)
        verdict[accepted], verdict[rejected] = Verdict.ACCEPTED, Verdict.REJECTED
        return block, verdict

    def _finish(
        self,
        residuals: np.ndarray,
        successors: np.ndarray,
        block: np.ndarray,
        block_verdict: np.ndarray,
    ) -> None:
        """Number the blocks breadth first from the initial one; tables, layers, sinks."""
        n_blocks = len(block_verdict)
        # each block's residual of least horizon: it fits in every layer the block lies in
        hrz = np.array([self._store.horizon(int(r)) for r in residuals])
        by_block = np.lexsort((hrz, block))
        ordered = block[by_block]
        first = np.flatnonzero(first_of_runs(ordered))
        used = ordered[first]
        representative = np.full(n_blocks, -1, dtype=np.int64)
        representative[used] = by_block[first]
        present = representative >= 0
        block_next = np.full((n_blocks, successors.shape[1]), -1, dtype=np.int64)
        block_next[present] = block[successors[representative[present]]]
        number = np.full(n_blocks, -1, dtype=np.int64)
        order: list[int] = []
        layers_in_blocks = []
        frontier = np.array([block[0]], dtype=np.int64)
        for _ in range(self.horizon + 2):
            layers_in_blocks.append(frontier)
            fresh = frontier[number[frontier] < 0]
            number[fresh] = np.arange(len(order), len(order) + len(fresh))
            order.extend(fresh.tolist())
            frontier = distinct(block_next[frontier])
        blocks = np.array(order, dtype=np.int64)
        self.n_states = len(blocks)
        self.initial = 0
        self.next_state = number[block_next[blocks]]
        self.verdict = block_verdict[blocks]
        assert (self.next_state >= 0).all(), "a successor outside the first T + 1 layers"
        self.layers = tuple(np.sort(number[layer]) for layer in layers_in_blocks)
        self.layer_sizes = tuple(len(layer) for layer in self.layers)
        assert (self.verdict[self.layers[-1]] != Verdict.OPEN).all(), "open after T + 1 states"
        decided = self.verdict != Verdict.OPEN
        assert (self.next_state[decided] == np.arange(self.n_states)[decided, None]).all()
        self._representative = residuals[representative[blocks]]
        accepted = np.flatnonzero(self.verdict == Verdict.ACCEPTED)
        rejected = np.flatnonzero(self.verdict == Verdict.REJECTED)
        assert len(accepted) <= 1 or not self.minimised
        self.accepted_state = int(accepted[0]) if len(accepted) == 1 else None
        self.rejected_state = int(rejected[0]) if len(rejected) == 1 else None

    # -- use -----------------------------------------------------------------------------------

    @property
    def n_atoms(self) -> int:
        """Number of atoms, the length of a letter."""
        return len(self.atoms)

    @property
    def n_classes(self) -> int:
        """Number of letters ``L``."""
        return len(self.classes)

    def classify(self, truth: np.ndarray) -> np.ndarray:
        """Letter index of each row of a truth table (e.g. of :func:`atom_truth`).

        Parameters
        ----------
        truth : array_like of bool, shape ``(S, n_atoms)``

        Returns
        -------
        ndarray of int64, shape ``(S,)``

        Raises
        ------
        ModelError
            If a row is not among :attr:`classes`.
        """
        truth = np.asarray(truth, dtype=bool)
        if truth.ndim != 2 or truth.shape[1] != self.n_atoms:
            raise ModelError(f"expected a truth table of shape (S, {self.n_atoms}), "
                             f"got {truth.shape}")
        known = {row.tobytes(): i for i, row in enumerate(self.classes)}
        packed, inverse = distinct_rows(truth)
        letter = np.empty(len(packed), dtype=np.int64)
        for i, row in enumerate(packed):
            found = known.get(row.tobytes())
            if found is None:
                state = int(np.flatnonzero(inverse.ravel() == i)[0])
                raise ModelError(
                    f"state {state}: truth vector {row.astype(int).tolist()} of atoms "
                    f"{[str(a) for a in self.atoms]} is not among the monitor's label classes"
                )
            letter[i] = found
        return letter[inverse.ravel()]

    def update(self, labels: np.ndarray) -> np.ndarray:
        """Monitor state after reading a state of each label, from every monitor state.

        Same shape as the counter monitors' ``update``, so it can be a product's
        ``next_monitor``.

        Parameters
        ----------
        labels : array_like of bool, shape ``(K, n_atoms)``
            Truth vectors, each among :attr:`classes`.

        Returns
        -------
        ndarray of int64, shape ``(K, M)``
        """
        return self.next_state[:, self.classify(labels)].T

    def accepts(self, labels: np.ndarray) -> np.ndarray:
        """Whether reading a state of each label leads to ``ACCEPTED``, shape ``(K, M)``."""
        return self.verdict[self.update(labels)] == Verdict.ACCEPTED

    def decides(self, labels: np.ndarray) -> np.ndarray:
        """Whether reading a state of each label leads to a decided verdict, shape ``(K, M)``."""
        return self.verdict[self.update(labels)] != Verdict.OPEN

    def layer_next(self, t: int) -> np.ndarray:
        """:attr:`next_state` from layer `t` into layer ``t + 1``, as positions in the layers.

        For a backward induction that keeps only the monitor states of each time: with
        ``V_next`` of shape ``(S, len(layers[t + 1]))``, ``V_next[:, layer_next(t)[:, l]]`` is
        what ``V_next_full[:, next_state[layers[t], l]]`` would be.

        Parameters
        ----------
        t : int
            ``0 <= t <= T``.

        Returns
        -------
        ndarray of int64, shape ``(len(layers[t]), L)``
            ``layers[t + 1][layer_next(t)] == next_state[layers[t]]``.
        """
        if isinstance(t, bool) or not isinstance(t, int | np.integer) or not 0 <= t <= self.horizon:
            raise ValueError(f"t: expected an integer 0 <= t <= T = {self.horizon}, got {t!r}")
        following = self.layers[t + 1]
        successors = self.next_state[self.layers[t]]
        position = np.searchsorted(following, successors)
        assert (following[position] == successors).all()
        return position

    def run(self, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Monitor states and verdicts along one trajectory of labels (for tests and roll-outs).

        Parameters
        ----------
        labels : array_like of bool, shape ``(N, n_atoms)``
            The truth vector of each state read, ``s_0 … s_{N-1}``.

        Returns
        -------
        states : ndarray of int64, shape ``(N + 1,)``
            ``states[t]``: the monitor state after reading ``t`` states.
        verdicts : ndarray of int8, shape ``(N + 1,)``
        """
        letters = self.classify(np.asarray(labels, dtype=bool).reshape(-1, self.n_atoms))
        states = np.empty(len(letters) + 1, dtype=np.int64)
        states[0] = self.initial
        for t, letter in enumerate(letters):  # one trajectory: inherently sequential
            states[t + 1] = self.next_state[states[t], letter]
        return states, self.verdict[states]

    def residual(self, state: int) -> str:
        """A residual formula the monitor state stands for, as text (``'true'``, ``'false'``)."""
        if not 0 <= state < self.n_states:
            raise ValueError(f"state: expected 0 <= state < {self.n_states}, got {state}")
        # a decided state stands for true or false, whatever residual first reached it (an
        # unsimplified tautology such as ¬a → ¬a is accepted, but not the constant true)
        if self.verdict[state] == Verdict.ACCEPTED:
            return "true"
        if self.verdict[state] == Verdict.REJECTED:
            return "false"
        return self._store.describe(int(self._representative[state]))

    def __repr__(self) -> str:
        return (
            f"CompiledMonitor({self.formula}: {self.n_states} states over {self.n_classes} "
            f"label classes, T = {self.horizon})"
        )
