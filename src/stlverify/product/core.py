"""MDP × monitor: the F-MDP, the product with the exact monitor, and the τ-MDP.

A counter monitor's update depends on the current MDP state only through its *label* — which
state formulas ϕ_i it satisfies — so the product is kept implicit (docs/semantics.md,
"Implicit product"): values live in an ``(S, M)`` array, and one backward step is, per label
class ℓ and action a, the sparse-times-dense product ``P_a[rows_ℓ] @ V_next[:, update[ℓ]]``.
The ``S·M × S·M`` transition matrix is never built for solving;
:meth:`Product.transition_matrix` builds it from the same tables, for export and tests.

Product state ``(s, m)`` has index ``s · M + m``. Every product — :class:`Product` (and so
:class:`FlagMDP` and :func:`exact_product`) and :class:`TauMDP` — offers the protocol of
:class:`ProductModel`, which is all the solvers, the learner, roll-outs and the environments
read.
"""

from __future__ import annotations

import functools

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from stlverify.arrays import distinct_rows
from stlverify.lazy import lazy_module
from stlverify.budget import MemoryBudget, model_bytes
from stlverify.errors import ModelError, SizeError
from stlverify.mdp.model import MDP
from stlverify.monitors import (
    DEFAULT_MEMORY_BUDGET,
    CounterMonitor,
    ExactMonitor,
    FlagMonitor,
    HistoryMonitor,
    JointMonitor,
)
from stlverify.stl.ast import Formula
from stlverify.stl.fragment import Decomposition, as_decomposition
from stlverify.stl.semantics import evaluate_state_formula

sp = lazy_module("scipy.sparse")  # loaded on first use: see stlverify.lazy

__all__ = [
    "Labelling",
    "label_states",
    "check_variables",
    "ProductModel",
    "Product",
    "FlagMDP",
    "TauMDP",
    "exact_product",
    "as_decomposition",
    "check_initial_state",
    "COMPILED_FROM",
]


#: Products with at least this many state-action pairs use the compiled backup kernel.
COMPILED_FROM = 200_000


@dataclass(frozen=True)
class Labelling:
    """Which state formulas ϕ_i each MDP state satisfies, grouped into label classes.

    Attributes
    ----------
    truth : ndarray of bool, shape ``(S, n)``
        ``truth[s, i]``: state s satisfies ϕ_i.
    classes : ndarray of bool, shape ``(L, n)``
        The distinct rows of `truth`.
    class_of : ndarray of int64, shape ``(S,)``
        The class of each state.
    rows : tuple of ndarray
        ``rows[l]``: the states of class l, ascending.
    """

    truth: np.ndarray
    classes: np.ndarray
    class_of: np.ndarray
    rows: tuple[np.ndarray, ...]


def label_states(mdp: MDP, decomposition: Decomposition) -> Labelling:
    """Evaluate every sub-formula's state formula on every MDP state, vectorised.

    Parameters
    ----------
    mdp : MDP
    decomposition : Decomposition

    Returns
    -------
    Labelling

    Raises
    ------
    ModelError
        If a state formula reads a variable the MDP's states do not have.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> labels = label_states(GridWorld(6, 6), as_decomposition("F[0,6] G[0,1] (x>4 & y>4)"))
    >>> int(labels.truth.sum()), labels.classes.tolist()    # the top-right 2 x 2 cells
    (4, [[False], [True]])
    """
    check_variables(mdp, decomposition)
    signal = mdp.signal
    truth = np.stack(
        [evaluate_state_formula(sub.state_formula, signal) for sub in decomposition.subformulas],
        axis=1,
    )
    classes, class_of = distinct_rows(truth)
    order = np.argsort(class_of, kind="stable")
    bounds = np.searchsorted(class_of[order], np.arange(len(classes) + 1))
    rows = tuple(order[bounds[i] : bounds[i + 1]] for i in range(len(classes)))
    return Labelling(truth, classes, class_of, rows)


def check_variables(mdp: MDP, decomposition: Decomposition) -> None:
    """Raise :class:`ModelError` unless the MDP's states have every variable the formula reads.

    Raises
    ------
    ModelError
        Naming the first variable (alphabetically) the states lack.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> check_variables(GridWorld(6, 6), as_decomposition("F[0,3] G[0,0] z > 1"))
    Traceback (most recent call last):
    ...
    stlverify.errors.ModelError: the formula reads variable 'z', which the model's states do \
not have (they have 'x', 'y')
    """
    missing = sorted(
        {name for sub in decomposition.subformulas for name in sub.state_formula.variables()}
        - set(mdp.variables)
    )
    if missing:
        raise ModelError(
            f"the formula reads variable {missing[0]!r}, which the model's states do not have "
            f"(they have {', '.join(map(repr, mdp.variables)) or 'no variables'})"
        )


class ProductModel:
    """The product protocol: what every product offers the code that solves, learns or samples.

    :class:`Product` (so :class:`FlagMDP` and :func:`exact_product` too) and :class:`TauMDP`
    implement it; the solvers, the Q-learning tables, roll-outs and the Gymnasium environments
    read nothing else. A product state is an integer ``0 … n_states − 1``.

    Attributes
    ----------
    mdp : MDP
        The model the product is built on.
    decomposition : Decomposition
        Φ in the fragment's layers.
    labelling : Labelling
        The state formulas' truth on every MDP state.
    n_states, n_actions : int
    sat : ndarray of bool
        Whether the window ending in each product state satisfies φ (per the product's own
        memory); shape ``(S, M)`` for a :class:`Product`, ``(n,)`` for a :class:`TauMDP`.
    memory_budget : int
        Bytes the product's own tables may take; what is built from it is held to it too.
    memory_bytes : int
        Bytes the model and the product's tables hold (an upper bound): where the running
        total of what is built from it (:class:`~stlverify.budget.MemoryBudget`) starts.
    is_exact : bool
        Whether `sat` decides every window exactly.

    Methods
    -------
    initial_state(state=None)
        The product state of the MDP state `state` at t = 0.
    step(state, action, rng)
        Sample the next product state.
    q_values(values_next)
        ``E[V_next]`` for every action, shape ``(A, *values_next.shape)``.
    mdp_states(states)
        The MDP state of each product state.
    successors(states=None)
        One-step successors as CSR ``(indptr, targets)``.
    reachable_layers(start, horizon, keep=None)
        The product states reachable at each time, forward.
    """

    mdp: MDP
    decomposition: Decomposition
    n_states: int
    n_actions: int
    memory_budget: int
    memory_bytes: int

    def initial_state(self, state: int | None = None) -> int:  # pragma: no cover - abstract
        """The product state of MDP state `state` (default ``mdp.initial``) at t = 0."""
        raise NotImplementedError

    def mdp_states(self, states: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        """The MDP state of each product state in `states`."""
        raise NotImplementedError

    def successors(
        self, states: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - abstract
        """The product states one step after each of `states` (all by default), as CSR.

        Parameters
        ----------
        states : ndarray of int, optional
            Product states; every one by default.

        Returns
        -------
        indptr : ndarray of int64, shape ``(len(states) + 1,)``
        targets : ndarray of int64
            ``targets[indptr[i] : indptr[i + 1]]`` are the successors of ``states[i]``, one per
            edge of its MDP state's row of :meth:`MDP.adjacency`, in that row's order
            (ascending next MDP state).
        """
        raise NotImplementedError

    def n_successors(self, states: np.ndarray) -> int:  # pragma: no cover - abstract
        """How many successors :meth:`successors` lists for `states` (edges, not distinct)."""
        raise NotImplementedError

    def enabled(self, states: np.ndarray | int) -> np.ndarray:
        """Which actions each of `states` offers: those of its MDP state (:attr:`MDP.enabled`).

        Returns
        -------
        ndarray of bool, shape ``(*np.shape(states), A)``
        """
        return self.mdp.enabled[self.mdp_states(states)]

    def reachable_layers(
        self,
        start: int,
        horizon: int,
        keep: Callable[[np.ndarray, int], np.ndarray] | None = None,
        budget: MemoryBudget | None = None,
    ) -> list[np.ndarray]:
        """Forward reachability: the product states reachable at each time ``0 … horizon``.

        The one forward search of the package (the unrolled product, the linear programs and
        the graph precomputation all use it); each step handles a whole layer at once.

        Parameters
        ----------
        start : int
            The product state at t = 0.
        horizon : int
            The last time step.
        keep : callable, optional
            ``keep(states, t)`` → boolean mask of the states entered at t that are searched
            on (say, those with Φ undecided); the others are dropped from layer t. All by
            default.
        budget : MemoryBudget, optional
            Each layer's search reserves its bytes here first (its temporaries, released after,
            and the layer kept), so a search past the budget stops before allocating.

        Returns
        -------
        list of ndarray of int64
            ``layers[t]``: the sorted product states of time t.

        Raises
        ------
        SizeError
            If a layer's search would exceed `budget`.

        Examples
        --------
        >>> from stlverify.mdp.gridworld import GridWorld
        >>> product = exact_product(GridWorld(6, 6), "F[0,3] G[0,0] (x > 5 & y > 5)")
        >>> [len(layer) for layer in product.reachable_layers(product.initial_state(0), 3)]
        [1, 4, 9, 16]
        """
        layers = [np.array([start], np.int64)]
        if keep is not None:
            layers[0] = layers[0][keep(layers[0], 0)]
        for t in range(horizon):  # a loop over time layers, each handled as a whole
            if budget is not None:
                n = len(layers[t])
                budget.reserve(n * 24, f"counting the moves out of layer {t}")
                edges = self.n_successors(layers[t])
                budget.release(n * 24)
                # successors' index arithmetic (~7 arrays of edges), np.unique's sort, keep's mask
                scratch = n * 40 + edges * 85
                budget.reserve(scratch, f"layer {t + 1} of the forward search ({edges} moves)")
            _, targets = self.successors(layers[t])
            entered = np.unique(targets)
            layers.append(entered if keep is None else entered[keep(entered, t + 1)])
            if budget is not None:
                budget.release(scratch - layers[-1].nbytes)
        return layers


class Product(ProductModel):
    """MDP × counter monitor, implicit: values are ``(S, M)`` arrays.

    Parameters
    ----------
    mdp : MDP
    monitor : CounterMonitor or JointMonitor
        Its ``update``/``sat`` tables are built once for every label class.
    labelling : Labelling, optional
        Computed from the monitor's decomposition if not given.
    memory_budget : int, optional
        Bytes the product's tables may take (default 4 GiB); more raises :class:`SizeError`.

    Attributes
    ----------
    n_states : int
        ``S · M``.
    next_monitor : ndarray of int64, shape ``(L, M)``
        Monitor state after leaving a state of class ℓ in monitor state m.
    sat : ndarray of bool, shape ``(S, M)``
        Whether the window ending in product state (s, m) satisfies φ (per the monitor).
    """

    def __init__(
        self,
        mdp: MDP,
        monitor: CounterMonitor | JointMonitor,
        labelling: Labelling | None = None,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
    ) -> None:
        self.mdp = mdp
        self.monitor = monitor
        self.decomposition = monitor.decomposition
        S, M = mdp.n_states, monitor.n_states
        n_sub = len(self.decomposition.subformulas)
        n_classes = len(labelling.classes) if labelling is not None else min(S, 2**n_sub)
        entries = mdp.n_transitions  # a grid world counts them without building its matrices
        # the model is held already; the product adds the update and sat tables, sat, the
        # labelling (and np.unique's sort of it) and P_a's rows per label class
        needed = (
            n_classes * M * 9
            + S * M
            + (S * (2 * n_sub + 48) if labelling is None else 0)
            + entries * 12
            + mdp.n_actions * (S + n_classes) * 4
        )
        budget = MemoryBudget(memory_budget, used=model_bytes(mdp))
        budget.reserve(needed, f"a product of {S} x {M} = {S * M} states")
        #: bytes the model and the product's tables hold, the start of any running total
        self.memory_bytes = budget.used
        self.labelling = labelling or label_states(mdp, self.decomposition)
        self.memory_budget = memory_budget
        self.shape = (S, M)
        self.n_states = S * M
        self.n_actions = mdp.n_actions
        self.next_monitor = monitor.update(self.labelling.classes)
        #: ``sat_table[ℓ, m]``: whether the window ending in a state of label class ℓ in
        #: monitor state m satisfies φ; ``sat`` is it spread over the states
        self.sat_table = monitor.sat(self.labelling.classes)
        self._stacked: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @functools.cached_property
    def sat(self) -> np.ndarray:
        """Whether the window ending in product state (s, m) satisfies φ, ``(S, M)`` bool.

        Built on first use: solvers over the reachable states read :attr:`sat_table` instead.
        """
        return self.sat_table[self.labelling.class_of]

    @functools.cached_property
    def _blocks(self) -> list[list[sp.csr_matrix]]:
        # P_a restricted to the rows of each label class, built on first use
        return [[matrix[rows] for rows in self.labelling.rows] for matrix in self.mdp.transitions]

    @property
    def n_q_entries(self) -> int:
        """Entries of a tabular Q-function on the product: states × actions."""
        return self.n_states * self.n_actions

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

    def mdp_states(self, states: np.ndarray) -> np.ndarray:
        """The MDP state ``s`` of each product state ``s · M + m``."""
        return np.asarray(states) // self.shape[1]

    def n_successors(self, states: np.ndarray) -> int:
        """How many successors :meth:`successors` lists for `states`."""
        return int(np.diff(self.mdp.adjacency().indptr)[np.asarray(states) // self.shape[1]].sum())

    def kernel_bytes(self, compiled: bool | None = None) -> int:
        """Bytes the compiled backup's stacked tables will take, built on first use (0 after)."""
        if compiled is None:
            compiled = self.n_states * self.n_actions >= COMPILED_FROM
        if not compiled or self._stacked is not None:
            return 0
        entries = sum(matrix.nnz for matrix in self.mdp.transitions)
        return entries * 28 + (self.n_actions * self.shape[0] + 1) * 16  # int32 → int64 copies

    def backup_bytes(self, n_rows: int, compiled: bool | None = None) -> int:
        """Bytes one :meth:`backup` of `n_rows` MDP states allocates (see :meth:`kernel_bytes`).

        Parameters
        ----------
        n_rows : int
        compiled : bool, optional
            As for :meth:`backup`.
        """
        if compiled is None:
            compiled = self.n_states * self.n_actions >= COMPILED_FROM
        S, M = self.shape
        result = n_rows * M * 10 + n_rows * 8  # best and choice, the rows
        if not compiled:  # per class: a gathered (S, M) layer, P_a's rows, each action's values
            entries = sum(matrix.nnz for matrix in self.mdp.transitions)
            return result + S * M * 8 + entries * 12 + n_rows * M * 19
        return result

    def successors(self, states: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The product states one step after each of `states`, as CSR (:class:`ProductModel`).

        The monitor moves on leaving ``(s, m)`` whatever the action and the next MDP state, so
        the successors of ``(s, m)`` are ``(s', update(m))`` for the edges ``s → s'`` of
        :meth:`MDP.adjacency`.

        Examples
        --------
        >>> from stlverify.mdp.model import MDP
        >>> chain = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
        >>> product = exact_product(chain, "F[0,1] G[0,0] x > 0")
        >>> indptr, targets = product.successors(np.array([product.initial_state(0)]))
        >>> indptr.tolist(), product.mdp_states(targets).tolist()
        ([0, 2], [0, 1])
        """
        M = self.shape[1]
        states = np.arange(self.n_states) if states is None else np.asarray(states, np.int64)
        s, m = np.divmod(states, M)
        adjacency = self.mdp.adjacency()
        degree = np.diff(adjacency.indptr)[s]
        indptr = np.zeros(len(states) + 1, np.int64)
        np.cumsum(degree, out=indptr[1:])
        starts = np.repeat(adjacency.indptr[s], degree)
        within = np.arange(int(indptr[-1])) - np.repeat(indptr[:-1], degree)
        s_next = adjacency.indices[starts + within].astype(np.int64)
        m_next = np.repeat(self.next_monitor[self.labelling.class_of[s], m], degree)
        return indptr, s_next * M + m_next

    def transitions_from(
        self, states: np.ndarray, action: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`action`'s transitions out of the product states `states`, as COO triplets.

        Parameters
        ----------
        states : ndarray of int
            Product states ``s · M + m``.
        action : int

        Returns
        -------
        rows : ndarray of int32
            Position in `states` of each transition's source.
        targets : ndarray of int64
            The product state it moves to.
        probabilities : ndarray of float64
        """
        s, m = np.divmod(np.asarray(states, np.int64), self.shape[1])
        block = self.mdp.transitions[action][s].tocoo()
        # the monitor moves on leaving (s, m), whatever the action and the next state
        m_next = self.next_monitor[self.labelling.class_of[s], m]
        return block.row, block.col.astype(np.int64) * self.shape[1] + m_next[block.row], block.data

    def _gathered(self, values_next: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
        for label, rows in enumerate(self.labelling.rows):
            if len(rows):
                yield label, np.ascontiguousarray(values_next[:, self.next_monitor[label]])

    def expected(self, values_next: np.ndarray, action: int) -> np.ndarray:
        """``E[V_next(s', m')]`` after `action` from every product state, shape ``(S, M)``.

        Parameters
        ----------
        values_next : ndarray, shape ``(S, M)``
            Values one step later.
        action : int
        """
        out = np.empty(self.shape)
        for label, gathered in self._gathered(values_next):
            out[self.labelling.rows[label]] = self._blocks[action][label] @ gathered
        return out

    def q_values(self, values_next: np.ndarray, disabled: float | None = None) -> np.ndarray:
        """``E[V_next]`` for every action, shape ``(A, S, M)``.

        Where an action is not enabled its row is empty, so its entry is 0, or `disabled` if
        given (``-np.inf`` for a maximum, say).
        """
        out = np.empty((self.n_actions, *self.shape))
        for label, gathered in self._gathered(values_next):
            rows = self.labelling.rows[label]
            for action in range(self.n_actions):
                out[action, rows] = self._blocks[action][label] @ gathered
        if disabled is not None and not self.mdp.all_enabled:
            out[~self.mdp.enabled.T] = disabled
        return out

    def backup(
        self,
        values_next: np.ndarray,
        maximise: bool = True,
        compiled: bool | None = None,
        rows: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Best expected next value over actions, and the first action attaining it.

        Parameters
        ----------
        values_next : ndarray, shape ``(S, M)``
            Values one step later; only the successors of `rows` are read.
        maximise : bool
            Maximum (default) or minimum over actions.
        compiled : bool, optional
            Use the compiled kernel or its plain SciPy twin; they agree exactly. By default
            the kernel runs on products of at least ``COMPILED_FROM`` states, where it
            repays loading it.
        rows : ndarray of int, optional
            Compute only these MDP states (all by default).

        Returns
        -------
        best : ndarray of float64, shape ``(R, M)``
            ``R = S``, or ``len(rows)``; over the actions each state offers
            (:attr:`MDP.enabled`).
        action : ndarray of int16, shape ``(R, M)``
            The first enabled action attaining it.
        """
        if compiled is None:
            compiled = self.n_states * self.n_actions >= COMPILED_FROM
        rows = np.arange(self.shape[0]) if rows is None else np.asarray(rows, np.int64)
        best = np.empty((len(rows), self.shape[1]))
        choice = np.empty((len(rows), self.shape[1]), np.int16)
        if compiled:
            from stlverify.product.kernels import backup_kernel, stack_transitions

            if self._stacked is None:
                self._stacked = stack_transitions(self.mdp.transitions)
            backup_kernel(
                *self._stacked, self.n_actions, self.labelling.class_of, self.next_monitor,
                np.ascontiguousarray(values_next, dtype=np.float64), maximise, rows, best,
                choice,
            )
            return best, choice
        compare = np.greater if maximise else np.less
        classes = self.labelling.class_of[rows]
        masked = not self.mdp.all_enabled
        # a disabled action never wins: its value is the worst there is
        worst = -np.inf if maximise else np.inf
        for label in np.unique(classes):
            where = np.flatnonzero(classes == label)
            here = rows[where]
            gathered = np.ascontiguousarray(values_next[:, self.next_monitor[label]])
            # contiguous per-class arrays, scattered into the result once per class
            best_here = self.mdp.transitions[0][here] @ gathered
            if masked:
                best_here[~self.mdp.enabled[here, 0]] = worst
            choice_here = np.zeros(best_here.shape, np.int16)
            better = np.empty(best_here.shape, bool)
            for action in range(1, self.n_actions):
                value = self.mdp.transitions[action][here] @ gathered
                if masked:
                    value[~self.mdp.enabled[here, action]] = worst
                compare(value, best_here, out=better)
                np.copyto(best_here, value, where=better)
                np.copyto(choice_here, action, where=better)
            best[where] = best_here
            choice[where] = choice_here
        return best, choice

    def evaluate_step(self, values_next: np.ndarray, policy: np.ndarray) -> np.ndarray:
        """``E[V_next]`` under a deterministic decision rule, shape ``(S, M)``.

        Parameters
        ----------
        values_next : ndarray, shape ``(S, M)``
        policy : ndarray of int, shape ``(S, M)``
            The action taken in each product state.
        """
        out = np.empty(self.shape)
        for label, gathered in self._gathered(values_next):
            rows = self.labelling.rows[label]
            chosen = policy[rows]
            result = np.zeros(chosen.shape)
            for action in np.unique(chosen):
                value = self._blocks[int(action)][label] @ gathered
                result[chosen == action] = value[chosen == action]
            out[rows] = result
        return out

    def transition_matrix(self, action: int) -> sp.csr_matrix:
        """The explicit ``S·M × S·M`` matrix of `action` (for export and tests, not solving).

        Raises
        ------
        SizeError
            If it would not fit the memory budget.
        """
        matrix = self.mdp.transitions[action].tocoo()
        M = self.shape[1]
        nnz = matrix.nnz * M
        needed = nnz * (8 + 8 + 8) * 2
        if needed > self.memory_budget:
            raise SizeError(
                f"the explicit product matrix ({nnz} entries)", needed, self.memory_budget
            )
        monitor_states = np.arange(M)
        rows = (matrix.row[:, None] * M + monitor_states[None, :]).ravel()
        next_monitor = self.next_monitor[self.labelling.class_of[matrix.row]]
        cols = (matrix.col[:, None] * M + next_monitor).ravel()
        data = np.repeat(matrix.data, M)
        return sp.csr_matrix((data, (rows, cols)), shape=(self.n_states, self.n_states))

    def step(self, state: int, action: int, rng: np.random.Generator) -> int:
        """Sample the next product state (what a learner sees)."""
        s, m = divmod(int(state), self.shape[1])
        s_next = int(self.mdp.step(s, action, rng))
        return s_next * self.shape[1] + int(
            self.next_monitor[self.labelling.class_of[s], m]
        )

    def __repr__(self) -> str:
        S, M = self.shape
        return (
            f"{type(self).__name__}({S} x {M} = {self.n_states} states, "
            f"{self.n_actions} actions)"
        )


class FlagMDP(Product):
    """The paper's F-MDP (Def. 1): MDP × one flag per sub-formula.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        A formula of the paper's fragment.
    memory_budget : int, optional
        Bytes the product may take (default 4 GiB).

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> world = GridWorld(6, 6)
    >>> FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)").n_states             # case study 1
    72
    >>> spec = "G[0,12] (F[0,5] (x>1 & x<2 & y>3 & y<4) & F[0,5] (x>2 & x<3 & y>2 & y<3))"
    >>> fmdp = FlagMDP(world, spec)
    >>> fmdp.n_states, fmdp.n_q_entries, fmdp.is_exact                   # case study 2, h = 5
    (1296, 11664, True)
    """

    def __init__(
        self,
        mdp: MDP,
        formula: Formula | Decomposition | str,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
    ) -> None:
        decomposition = as_decomposition(formula)
        super().__init__(mdp, FlagMonitor(decomposition, memory_budget), None, memory_budget)
        self._judged: Product | None = None

    @property
    def is_exact(self) -> bool:
        """Whether the flags decide every window exactly (the formula is aligned)."""
        return self.decomposition.is_aligned

    @property
    def flag_sizes(self) -> tuple[int, ...]:
        """``τ_i``, the number of values of each flag."""
        return self.monitor.sizes

    def judged(self) -> Product:
        """MDP × flags × exact monitor: where a flag policy's true Pr[Φ] is computed.

        When the formula is aligned this is the F-MDP itself. Built on the first call and kept,
        so that every policy judged on this F-MDP (Q-learning's evaluations, Theorem 1's check)
        shares one.
        """
        if self.is_exact:
            return self
        if self._judged is None:
            exact = ExactMonitor(self.decomposition, self.memory_budget)
            joint = JointMonitor(self.monitor, exact)
            self._judged = Product(self.mdp, joint, self.labelling, self.memory_budget)
        return self._judged


def exact_product(
    mdp: MDP,
    formula: Formula | Decomposition | str,
    memory_budget: int = DEFAULT_MEMORY_BUDGET,
) -> Product:
    """MDP × exact monitor, on which Problem 1 is solved exactly.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> exact_product(GridWorld(6, 6), "F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)").n_states
    648
    """
    decomposition = as_decomposition(formula)
    return Product(mdp, ExactMonitor(decomposition, memory_budget), None, memory_budget)


class TauMDP(ProductModel):
    """The τ-MDP of Aksaray et al. (2016): states are feasible histories of the last τ states.

    Histories of fewer than τ states stand for the first τ − 1 steps from ``s_0``; the paper's
    state count is :attr:`n_full_histories`, ``1ᵀ · Adj^(τ−1) · 1``.

    Parameters
    ----------
    mdp : MDP
    formula : Formula, Decomposition or str
        A formula of the paper's fragment; τ = hrz(φ) + 1.
    memory_budget : int, optional
        Bytes the histories and their moves may take (default 4 GiB).

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> tau = TauMDP(GridWorld(6, 6), "F[0,6] G[0,1] (x>4 & y>4)")
    >>> tau.tau, tau.n_full_histories     # feasible pairs of cells: 36 cells, up to 9 moves
    (2, 256)
    """

    def __init__(
        self,
        mdp: MDP,
        formula: Formula | Decomposition | str,
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
    ) -> None:
        self.mdp = mdp
        self.decomposition = as_decomposition(formula)
        self.labelling = label_states(mdp, self.decomposition)
        n_sub = len(self.decomposition.subformulas)
        self.histories = HistoryMonitor(
            mdp.adjacency(), self.decomposition, self.labelling.truth, memory_budget,
            n_actions=mdp.n_actions,
            used=model_bytes(mdp) + mdp.n_states * (2 * n_sub + 48),  # the model, its labels
        )
        #: bytes the model, the labelling and the τ-MDP's tables hold (their construction's
        #: estimate), the start of any running total — as :attr:`Product.memory_bytes`
        self.memory_bytes = self.histories.memory_bytes
        self.memory_budget = memory_budget
        self.tau = self.histories.tau
        self.n_states = self.histories.n_states
        self.n_full_histories = self.histories.n_full
        self.n_actions = mdp.n_actions
        self.sat = self.histories.sat
        self.last = self.histories.last
        indptr, next_mdp_state, next_history = self.histories.successors()
        source = np.repeat(self.last, np.diff(indptr))
        self._indptr, self._next_history = indptr, next_history
        # probability of each history move under each action
        self._probabilities = [
            np.asarray(matrix[source, next_mdp_state]).ravel() for matrix in mdp.transitions
        ]
        self._matrices: dict[int, sp.csr_matrix] = {}

    is_exact = True

    @property
    def n_q_entries(self) -> int:
        """Entries of a tabular Q-function: histories × actions."""
        return self.n_states * self.n_actions

    def initial_state(self, state: int | None = None) -> int:
        """Index of the history ``(s_0,)``; `state` defaults to the MDP's initial state."""
        return self.histories.initial_state(check_initial_state(self.mdp, state))

    def mdp_states(self, states: np.ndarray) -> np.ndarray:
        """The last MDP state of each history."""
        return self.last[np.asarray(states)]

    def n_successors(self, states: np.ndarray) -> int:
        """How many successors :meth:`successors` lists for `states`."""
        states = np.asarray(states, np.int64)
        return int((self._indptr[states + 1] - self._indptr[states]).sum())

    def successors(self, states: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The histories one step after each of `states`, as CSR (:class:`ProductModel`).

        With `states` None, the τ-MDP's own move table (not to be written to): the moves of
        history h are ``targets[indptr[h] : indptr[h + 1]]``, sorted by the MDP state moved to.

        Examples
        --------
        >>> from stlverify.mdp.model import MDP
        >>> chain = MDP([[[0.5, 0.5], [0.0, 1.0]]], {"x": [0.0, 1.0]})
        >>> tau = TauMDP(chain, "F[0,2] G[0,1] x > 0")
        >>> indptr, targets = tau.successors(np.array([tau.initial_state(0)]))
        >>> indptr.tolist(), tau.mdp_states(targets).tolist()
        ([0, 2], [0, 1])
        """
        if states is None:
            return self._indptr, self._next_history
        states = np.asarray(states, np.int64)
        degree = self._indptr[states + 1] - self._indptr[states]
        indptr = np.zeros(len(states) + 1, np.int64)
        np.cumsum(degree, out=indptr[1:])
        within = np.arange(int(indptr[-1])) - np.repeat(indptr[:-1], degree)
        targets = self._next_history[np.repeat(self._indptr[states], degree) + within]
        return indptr, targets.astype(np.int64)

    def transition_matrix(self, action: int) -> sp.csr_matrix:
        """The ``n × n`` matrix of `action` over histories (cached); used for solving too."""
        if action not in self._matrices:
            matrix = sp.csr_matrix(
                (self._probabilities[action], self._next_history, self._indptr),
                shape=(self.n_states, self.n_states),
            )
            matrix.eliminate_zeros()
            self._matrices[action] = matrix
        return self._matrices[action]

    @property
    def history_mdp(self) -> MDP:
        """The τ-MDP as an :class:`MDP` over its histories (no valuations), built on first use:
        what the layer engine evaluates a τ policy on."""
        if "_history_mdp" not in vars(self):
            self._history_mdp = MDP([self.transition_matrix(a) for a in range(self.n_actions)],
                                    {}, actions=self.mdp.actions)
        return self._history_mdp

    def expected(self, values_next: np.ndarray, action: int) -> np.ndarray:
        """``E[V_next]`` after `action` from every history, shape ``(n,)``."""
        return self.transition_matrix(action) @ values_next

    def q_values(self, values_next: np.ndarray, disabled: float | None = None) -> np.ndarray:
        """``E[V_next]`` for every action, shape ``(A, n)``; `disabled` as for :class:`Product`."""
        out = np.stack([self.expected(values_next, a) for a in range(self.n_actions)])
        if disabled is not None and not self.mdp.all_enabled:
            out[~self.mdp.enabled[self.last].T] = disabled
        return out

    def step(self, state: int, action: int, rng: np.random.Generator) -> int:
        """Sample the next history (what a learner sees)."""
        s_next = int(self.mdp.step(int(self.last[state]), action, rng))
        moves = slice(self._indptr[state], self._indptr[state + 1])
        targets = self._next_history[moves]
        states = self.histories.last[targets]
        return int(targets[np.searchsorted(states, s_next)])

    def __repr__(self) -> str:
        return (
            f"TauMDP(tau={self.tau}, {self.n_full_histories} full histories, "
            f"{self.n_states} states, {self.n_actions} actions)"
        )


def check_initial_state(mdp: MDP, state: int | None) -> int:
    """`state` (default ``mdp.initial``) as a checked MDP state index.

    Raises
    ------
    ModelError
        If there is no initial state, or it is not a state index of `mdp`.
    """
    if state is None:
        if mdp.initial is None:
            raise ModelError("no initial state: the model has none and none was given")
        return int(mdp.initial)
    if isinstance(state, bool) or not isinstance(state, int | np.integer):
        raise ModelError(f"initial state: expected a state index, got {state!r}")
    if not 0 <= state < mdp.n_states:
        raise ModelError(f"initial state {state} out of range 0..{mdp.n_states - 1}")
    return int(state)
