"""MDP × compiled monitor: the implicit product for any bounded STL formula.

:class:`~stlverify.monitors.compiled.CompiledMonitor` decides any bounded formula Φ on
``s_0 … s_T`` (``T = hrz(Φ)``) as a minimal DFA over the label classes of the model — the
distinct truth vectors of Φ's atoms in its states (docs/semantics.md, "Beyond the fragment").
Its product with an MDP is kept implicit, as :class:`~stlverify.product.core.Product` keeps the
counter monitors' (docs/semantics.md, "Implicit product"): values live in ``(S, M)`` arrays and
one backward step is, per label class ℓ and action a, ``P_a[rows_ℓ] @ V_next[:, next[:, ℓ]]``;
the ``S·M × S·M`` matrix is never built.

A product state is ``(s_t, m_t)``, index ``s · M + m``, with ``m_t`` the monitor state after
``s_0 … s_{t−1}`` — the counter monitors' convention: the monitor moves on *leaving* a state,
and ``m_0`` is the monitor's initial state. So the monitor state after reading ``s_t`` too is
``next[m_t, class_of[s_t]]``, and Φ holds exactly when that state is ``ACCEPTED`` at ``t = T``
(:attr:`AutomatonProduct.accepted`). Only the monitor states of ``layers[t]`` occur at time t;
the layer engine (:mod:`stlverify.solve.reachable`) numbers only those per layer
(:attr:`AutomatonProduct.monitor_layers`).

Examples
--------
>>> from stlverify.mdp.gridworld import GridWorld
>>> product = AutomatonProduct(GridWorld(6, 6), "G[0,10] (x > 1 -> F[0,3] y > 2)")
>>> product.shape, product.horizon, product.monitor.n_classes
((36, 40), 13, 4)
"""

from __future__ import annotations

import contextlib
from functools import cached_property

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET, MemoryBudget, model_bytes
from stlverify.errors import FragmentError, ModelError, SizeError, StlVerifyError
from stlverify.lazy import lazy_module
from stlverify.mdp.model import MDP
from stlverify.monitors.compiled import CompiledMonitor, Verdict, atom_truth, label_classes
from stlverify.monitors.progression import atoms_of
from stlverify.product.core import Labelling, check_initial_state
from stlverify.stl.ast import Formula

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = ["AHEAD_ATOMS", "AutomatonProduct", "compile_ahead"]


def _as_formula(formula: Formula | str) -> Formula:
    if isinstance(formula, str):
        from stlverify.stl.parse import parse

        return parse(formula)
    if not isinstance(formula, Formula):
        raise StlVerifyError(f"formula: expected a Formula or its text, got {formula!r}")
    return formula


#: A formula of at most this many atoms has its monitor built ahead (:func:`compile_ahead`),
#: over its ``2**n`` letters. One: a model has both letters of one atom unless the atom is
#: constant on it, while two atoms often exclude a letter (a goal that is never a hazard),
#: and then the monitor over all four is built for nothing (gather N=100,B=5's
#: ``x < 4.5 U[0,400] success > 0.5`` took 25 ms longer so, its build being shorter).
AHEAD_ATOMS = 1


def compile_ahead(formula: Formula | str) -> None:
    """Build the compiled monitor of `formula` over every letter of its atoms, for a product
    built later on a model that has every letter (:meth:`CompiledMonitor.shared`).

    Work that needs no model: the command line does it while Storm builds the model. Nothing
    is built for a formula of the paper's fragment (solved on its counter monitor), with more
    than :data:`AHEAD_ATOMS` atoms, or whose monitor is too large to build under the default
    budget (the product, built on the model, then says so).

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> spec = "F[0,3] G[0,2] g > 0.5 | G[0,4] g > 0.5"
    >>> compile_ahead(spec)
    >>> ahead = CompiledMonitor.shared(spec)
    >>> chain = MDP([[[0.0, 1.0], [1.0, 0.0]]], {"g": [0.0, 1.0]}, initial=0)  # both letters
    >>> AutomatonProduct(chain, spec).monitor is ahead
    True
    """
    from stlverify.stl.fragment import as_decomposition

    formula = _as_formula(formula)
    try:
        as_decomposition(formula)
    except FragmentError:
        if len(atoms_of(formula)) <= AHEAD_ATOMS:
            with contextlib.suppress(StlVerifyError):  # the product says what it is
                CompiledMonitor.shared(formula)
        return


class AutomatonProduct:
    """MDP × compiled monitor of any bounded formula, implicit: values are ``(S, M)`` arrays.

    Parameters
    ----------
    mdp : MDP
    formula : Formula or str
        Any bounded formula of :mod:`stlverify.stl`.
    truth : array_like of bool, shape ``(S, n_atoms)``, optional
        The truth of each atom of `formula` (:func:`~stlverify.monitors.progression.atoms_of`
        order) in each state; by default computed from ``mdp.signal``
        (:func:`~stlverify.monitors.compiled.atom_truth`). Given, it lets the atoms stand for
        any state property, e.g. a robustness threshold (:mod:`stlverify.solve.robustness`).
    minimise : bool, default True
        Build the minimal monitor (as :class:`CompiledMonitor`).
    memory_budget : int, optional
        Bytes the model, the monitor's construction and the product's tables may take
        together (default 4 GiB).

    Attributes
    ----------
    mdp : MDP
    formula : Formula
    monitor : CompiledMonitor
        Compiled over the label classes that occur in `mdp`.
    labelling : Labelling
        ``truth`` of the atoms, their distinct rows ``classes`` (the monitor's letters),
        ``class_of`` each state and the ``rows`` of each class.
    shape : (int, int)
        ``(S, M)``.
    n_states, n_actions : int
        ``S · M`` and the MDP's actions.
    horizon : int
        ``T = hrz(Φ)``: a policy acts at ``t = 0 … T − 1``.
    memory_budget : int
    memory_bytes : int
        What the model and the product's tables hold: the start of any solve's running total.

    Raises
    ------
    ModelError
        If `formula` reads a variable the states lack, or `truth` has the wrong shape.
    SizeError
        Before allocating, if the labelling, the monitor or the product's tables would pass
        `memory_budget`.

    Examples
    --------
    Case study 1 of the paper: the monitor's 15 states, at most 3 at any one time:

    >>> from stlverify.mdp.gridworld import GridWorld
    >>> product = AutomatonProduct(GridWorld(6, 6), "F[0,6] G[0,1] (x>4 & y>4)")
    >>> product.shape, max(product.monitor.layer_sizes)
    ((36, 15), 3)
    """

    def __init__(
        self,
        mdp: MDP,
        formula: Formula | str,
        *,
        truth: np.ndarray | None = None,
        minimise: bool = True,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
    ) -> None:
        if not isinstance(mdp, MDP):
            raise StlVerifyError(f"mdp: expected a stlverify MDP, got {type(mdp).__name__}")
        self.mdp = mdp
        self.formula = _as_formula(formula)
        S, A = mdp.n_states, mdp.n_actions
        n_atoms = len(atoms_of(self.formula))
        budget = MemoryBudget(memory_budget, used=model_bytes(mdp))
        # the truth table, np.unique's sort of it and the class of each state
        budget.reserve(S * (2 * n_atoms + 48), f"the truth of {n_atoms} atoms in {S} states")
        if truth is None:
            truth = atom_truth(self.formula, mdp.signal)
        else:
            truth = np.asarray(truth)
            if truth.dtype != bool or truth.shape != (S, n_atoms):
                raise ModelError(
                    f"truth: expected a boolean array of shape ({S}, {n_atoms}) (states x atoms "
                    f"of {self.formula}), got {truth.dtype} of shape {truth.shape}"
                )
        classes, class_of = label_classes(truth)
        self.monitor = CompiledMonitor.shared(
            self.formula, classes, minimise=minimise, memory_budget=budget.limit - budget.used
        )
        M, L = self.monitor.n_states, self.monitor.n_classes
        entries = mdp.n_transitions  # counted without building a grid's matrices
        # the monitor's tables (next_state, verdict, layers) and the product's: P_a's rows per
        # label class (data, indices, indptr) and the rows of each class
        budget.reserve(
            M * L * 8 + M * 9 + sum(len(layer) for layer in self.monitor.layers) * 8
            + entries * 12 + A * (S + L) * 4 + S * 8,
            f"a product of {S} x {M} = {S * M} states",
        )
        self.memory_bytes = budget.used
        self.memory_budget = memory_budget
        order = np.argsort(class_of, kind="stable")
        bounds = np.searchsorted(class_of[order], np.arange(L + 1))
        rows = tuple(order[bounds[i] : bounds[i + 1]] for i in range(L))
        self.labelling = Labelling(truth, classes, class_of, rows)
        self.shape = (S, M)
        self.n_states = S * M
        self.n_actions = A
        self.horizon = self.monitor.horizon

    @cached_property
    def _blocks(self) -> list[list[sp.csr_matrix]]:
        """``P_a``'s rows per label class, for the whole-matrix steps (built on first use: the
        layer engine reads rows, and a grid world then never builds its matrices)."""
        return [[matrix[r] for r in self.labelling.rows] for matrix in self.mdp.transitions]

    @cached_property
    def monitor_layers(self):
        """The monitor as the layer engine reads it
        (:class:`~stlverify.product.layers.AutomatonLayers`): per time, only the open
        monitor states reachable then."""
        from stlverify.product.layers import AutomatonLayers

        return AutomatonLayers(self.monitor, self.labelling.class_of)

    # -- indices -------------------------------------------------------------------------------

    def encode(self, state: np.ndarray | int, monitor_state: np.ndarray | int) -> np.ndarray:
        """Product index ``s · M + m``."""
        return np.asarray(state) * self.shape[1] + np.asarray(monitor_state)

    def decode(self, index: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """``(s, m)`` of product indices."""
        return np.divmod(np.asarray(index), self.shape[1])

    def initial_state(self, state: int | None = None) -> int:
        """Product index of ``(s_0, initial monitor state)``; `state` defaults to the MDP's."""
        state = check_initial_state(self.mdp, state)
        return int(self.encode(state, self.monitor.initial))

    def after_reading(self, states: np.ndarray, monitor_states: np.ndarray) -> np.ndarray:
        """The monitor state after reading MDP state `states` too: ``next[m, class_of[s]]``."""
        return self.monitor.next_state[monitor_states, self.labelling.class_of[states]]

    def accepted(self, columns: np.ndarray) -> np.ndarray:
        """Whether Φ is accepted once ``s`` is read in monitor state m, shape ``(S, len(columns))``.

        At ``t = T`` this is ``V_T``: the verdict after ``T + 1`` states is total.
        """
        after = self.monitor.next_state[np.asarray(columns)][:, self.labelling.class_of].T
        return self.monitor.verdict[after] == Verdict.ACCEPTED

    def layer(self, t: int) -> np.ndarray:
        """The monitor states that occur at time `t` (``layers[t]``, the last one after ``T + 1``)."""
        layers = self.monitor.layers
        return layers[min(int(t), len(layers) - 1)]

    # -- one step ------------------------------------------------------------------------------

    def backup(
        self, values_next: np.ndarray, columns: np.ndarray, maximise: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """Best expected next value over actions in the monitor states `columns`, every MDP state.

        Parameters
        ----------
        values_next : ndarray, shape ``(S, M)``
            Values one step later; only the columns ``next[columns, ℓ]`` are read.
        columns : ndarray of int, shape ``(C,)``
            Monitor states m.
        maximise : bool
            Maximum (default) or minimum over actions.

        Returns
        -------
        best : ndarray of float64, shape ``(S, C)``
            Over the actions each MDP state offers (:attr:`MDP.enabled`).
        action : ndarray of int16, shape ``(S, C)``
            The first enabled action attaining `best`.
        """
        columns = np.asarray(columns, np.int64)
        S = self.shape[0]
        best = np.empty((S, len(columns)))
        choice = np.zeros((S, len(columns)), np.int16)
        compare = np.greater if maximise else np.less
        masked = not self.mdp.all_enabled
        worst = -np.inf if maximise else np.inf  # a disabled action never wins
        for label, rows in enumerate(self.labelling.rows):  # a loop over label classes
            if not len(rows):
                continue
            gathered = np.ascontiguousarray(
                values_next[:, self.monitor.next_state[columns, label]]
            )
            best_here = self._blocks[0][label] @ gathered
            if masked:
                best_here[~self.mdp.enabled[rows, 0]] = worst
            choice_here = np.zeros(best_here.shape, np.int16)
            for action in range(1, self.n_actions):  # a loop over actions
                value = self._blocks[action][label] @ gathered
                if masked:
                    value[~self.mdp.enabled[rows, action]] = worst
                better = compare(value, best_here)
                np.copyto(best_here, value, where=better)
                np.copyto(choice_here, action, where=better)
            best[rows] = best_here
            choice[rows] = choice_here
        return best, choice

    def evaluate_step(
        self, values_next: np.ndarray, table: np.ndarray, columns: np.ndarray
    ) -> np.ndarray:
        """``E[V_next]`` under a decision rule in the monitor states `columns`, shape ``(S, C)``.

        Parameters
        ----------
        values_next : ndarray, shape ``(S, M)``
        table : ndarray of int, shape ``(S, M)``
            The action in each product state (only the `columns` are read).
        columns : ndarray of int, shape ``(C,)``
        """
        columns = np.asarray(columns, np.int64)
        out = np.empty((self.shape[0], len(columns)))
        for label, rows in enumerate(self.labelling.rows):  # a loop over label classes
            if not len(rows):
                continue
            gathered = np.ascontiguousarray(
                values_next[:, self.monitor.next_state[columns, label]]
            )
            chosen = table[np.ix_(rows, columns)]
            result = np.zeros(chosen.shape)
            for action in np.unique(chosen):  # a loop over actions
                value = self._blocks[int(action)][label] @ gathered
                np.copyto(result, value, where=chosen == action)
            out[rows] = result
        return out

    def transitions_from(
        self, states: np.ndarray, action: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`action`'s transitions out of the product states `states`, as COO triplets.

        Returns
        -------
        rows : ndarray of int32
            Position in `states` of each transition's source.
        targets : ndarray of int64
            The product state ``(s', next[m, class_of[s]])`` it moves to.
        probabilities : ndarray of float64
        """
        s, m = np.divmod(np.asarray(states, np.int64), self.shape[1])
        block = self.mdp.transitions[action][s].tocoo()
        m_next = self.after_reading(s, m)
        return block.row, block.col.astype(np.int64) * self.shape[1] + m_next[block.row], block.data

    def step(self, state: int, action: int, rng: np.random.Generator) -> int:
        """Sample the next product state."""
        s, m = divmod(int(state), self.shape[1])
        s_next = int(self.mdp.step(s, action, rng))
        return s_next * self.shape[1] + int(self.after_reading(s, m))

    def transition_matrix(self, action: int) -> sp.csr_matrix:
        """The explicit ``S·M × S·M`` matrix of `action` (for export and tests, not solving).

        Raises
        ------
        SizeError
            If it would not fit the memory budget.
        """
        S, M = self.shape
        nnz = self.mdp.transitions[action].nnz * M
        needed = nnz * (8 + 8 + 8) * 2
        if needed > self.memory_budget:
            raise SizeError(
                f"the explicit product matrix ({nnz} entries)", needed, self.memory_budget
            )
        states = np.arange(S * M)
        rows, targets, probabilities = self.transitions_from(states, action)
        return sp.csr_matrix((probabilities, (rows, targets)), shape=(S * M, S * M))

    def __repr__(self) -> str:
        S, M = self.shape
        return (
            f"AutomatonProduct({self.formula}: {S} x {M} = {self.n_states} states, "
            f"{self.n_actions} actions, T = {self.horizon})"
        )
