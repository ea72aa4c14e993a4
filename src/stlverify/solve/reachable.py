"""The one backward engine: induction over the product states the start reaches with Φ undecided.

Every exact answer of the toolkit — Problem 1's maximum and minimum, a policy's value,
Problem 3's count of windows — is computed here, whatever the monitor (the paper's flags, the
exact counter monitor, the compiled DFA of any bounded formula: :mod:`stlverify.product.layers`)
and the model (grid geometry, CSR matrices, PRISM and JANI, all through
:meth:`~stlverify.mdp.MDP.rows`). ``every_state=True`` widens the layers to every product
state of every time; it is the same induction over larger layers.

Problem 1's answer from one initial state needs values only where a trajectory from it can be
with Φ still open: states where Φ is decided are terminal (their value is the verdict, 1 or 0)
and the rest cannot be visited. On the paper's patrolling grids these are few — a counter
``k > 0`` of ``F[0,h] A`` means the agent was in A ``h − k + 1`` steps ago, so position and
counters are correlated: a 200 × 200 grid with h = 10 and T = 100 has 4.84 million ``(s, m)``
pairs per time layer, of which the start reaches at most about 4,000 undecided, on 361 cells.

So the layers are explored forward jointly over ``(t, s, m)``, reading the model's rows only for
the MDP states met (:class:`stlverify.product.reachable.LocalModel`; a grid world computes them
from its geometry, without its matrices), then gone back over layer by layer, each step a pass
over that layer's codes only. Work and memory follow the reachable states, not ``T · S · M``
(docs/semantics.md, "Implicit product").

The passes run compiled (:mod:`stlverify.product.reachable_kernels`) or as their NumPy twins
(:mod:`stlverify.product.reachable`), which agree to the last bit. By default the twins run
while numba is not loaded yet — loading it costs a fresh process 1-2 s, more than most whole
solves, and the twins' steps are sparse products in compiled code — and the kernels take over
from :data:`COMPILED_FROM_CODES` product states (summed over the layers so far) on.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass

import numpy as np

from stlverify.budget import MemoryBudget
from stlverify.errors import PolicyError, SizeError
from stlverify.policy import Memory, Policy
from stlverify.product.layers import MonitorLayers, monitor_layers
from stlverify.product.reachable import (
    LocalModel,
    choice_type,
    code_type,
    StepPlan,
    forward_step_twin,
    holds_graph,
    steps_to,
    layer_backup_twin,
    layer_evaluate_twin,
)

__all__ = [
    "COMPILED_FROM_CODES",
    "SCIPY_FROM_CODES",
    "SCIPY_FROM_ENTRIES",
    "EvaluationCache",
    "ReachablePolicy",
    "ReachableValue",
    "reachable_evaluation",
    "reachable_restricted",
    "reachable_reward",
    "reachable_satisfaction",
]

#: The NumPy twins run until the layers explored so far hold this many product states, not
#: counting a layer that repeats the one before (a settled window, whose steps share their
#: plan: the twins redo only the sums there), then the compiled kernels take over (at once if
#: numba is loaded already). Measured in fresh processes (solve seconds, twin / kernels, load
#: 2): csma D=6,W=10 F[0,100], 2.1 M such states of 8.2 M: 0.72 / 1.53; gather N=100,B=5
#: F[0,200], 1.3 M: 0.50 / 0.93; grid N=317 U[0,400], 5.7 M: 1.09 / 1.24; gather F[0,400],
#: 14.5 M: 2.15 / 3.31. Loading numba and the cached kernels costs a fresh process about
#: 1-2 s, the twins take about 150 ns a state there and the kernels about 75 ns, so they
#: break even near 30 million.
COMPILED_FROM_CODES = 30_000_000

#: The NumPy twins sum their steps with scipy's compiled sparse product
#: (:class:`~stlverify.product.reachable.SparseRows`) once the layers explored hold this many
#: product states, not counting a layer that repeats the one before (at once if scipy.sparse
#: is loaded already): importing it costs a fresh process 0.1-0.2 s. Measured in fresh
#: processes at load 1-1.3 (solve seconds, numpy's bincount / scipy), by such states: csma
#: D=6,W=10 F[0,100], 2.1 M (of 8.2 M): 0.58-0.61 / 0.64-0.66; grid N=317 U[0,400], 5.7 M:
#: 1.33-1.37 / 1.05-1.08; gather N=100,B=5 F[0,400], 14.5 M: 2.21-2.22 / 1.93-2.02; and at
#: load 2, gather F[0,200], 1.3 M: 0.36-0.41 / 0.47-0.51; grid U[0,200], 0.76 M: 0.40-0.44 /
#: 0.59-0.71.
SCIPY_FROM_CODES = 3_000_000

#: … or once the layers explored, settled ones included, hold this many entries of their
#: padded rows (codes × successors × action slots): what every backward step sums, plan or
#: no plan. Measured in fresh processes at load 1 (solve seconds, numpy's bincount / scipy):
#: the 200 x 200 grid world's G[0,100] (F[0,20] A & F[0,20] B) (bench_storm issue-200-h20;
#: 9.5 M states, 342 M entries, almost all in settled layers), 2.1 / 0.9; csma D=6,W=10
#: F[0,100] (148 M) keeps numpy's (above: 0.58-0.61 / 0.64-0.66), grid N=317 U[0,400]
#: (205 M) takes scipy's.
SCIPY_FROM_ENTRIES = 180_000_000


#: The forward search runs unpruned until its work (successors listed) passes this share of
#: the model's transitions, then starts again, pruned by Storm's step-bounded Prob0 analysis
#: (:func:`_latest_layers`), which reads every transition once.
PRUNE_AFTER = 0.25


@dataclass(frozen=True, eq=False)
class ReachableValue:
    """Problem 1's value from one initial product state, computed over its reachable part.

    Attributes
    ----------
    value : float
        ``V_0`` of the initial product state (not clipped).
    layer_sizes : tuple of int
        Undecided product states reachable at each time ``t = 0 … T``.
    compiled : bool
        Whether the compiled kernels ran (for some layers at least), else the NumPy twins.
    local : LocalModel
        The MDP states met, numbered locally.
    layers : tuple of ndarray of int32 (int64 where ``S · W ≥ 2³¹``)
        The states of each time layer, sorted local codes ``ℓ · W + i`` (i: the monitor
        state's position in its layer, :mod:`stlverify.product.layers`).
    choices : tuple of ndarray of int8 (int16 for more than 127 actions)
        For an optimum, the first optimal action in each state of ``layers[t]``,
        ``t = 0 … T − 1`` (empty for an evaluation).
    monitor : MonitorLayers
        The monitor's numbering per layer.
    first_values : ndarray of float64
        ``V_0`` of every code of ``layers[0]``.
    """

    value: float
    layer_sizes: tuple[int, ...]
    compiled: bool
    local: LocalModel
    layers: tuple[np.ndarray, ...] = ()
    choices: tuple[np.ndarray, ...] = ()
    monitor: MonitorLayers | None = None
    first_values: np.ndarray | None = None

    @property
    def reachable_states(self) -> int:
        """Undecided product states reachable over all layers, ``Σ_t |layer_t|``."""
        return sum(self.layer_sizes)

    def policy(self, shape: tuple[int, int], memory: Memory = Memory.EXACT) -> ReachablePolicy:
        """The optimal actions as a time-indexed :class:`ReachablePolicy` on ``(S, M)``."""
        return ReachablePolicy(memory, shape, self.local, self.layers[:-1], self.choices,
                               self.monitor)

    def initial_values(self, shape: tuple[int, int]) -> np.ndarray:
        """``V_0`` as an ``(S, M)`` array: the values of layer 0, the verdict where Φ is
        decided at 0 in a monitor state of layer 0, NaN in monitor states not in layer 0.

        Only meaningful for a solve with ``every_state=True`` (else layer 0 is the start).
        """
        S, M = shape
        monitor, local = self.monitor, self.local
        W = monitor.width
        size = monitor.size(0)
        columns = monitor.state(0, np.arange(size))
        values = np.full((S, M), np.nan)
        ell = local.local_of(np.arange(S))
        met = ell >= 0
        classes = monitor.class_of
        judged = monitor.decision(0)[classes[:, None], np.arange(size)[None, :]]
        block = np.where(judged > 0, 1.0, 0.0)
        if len(self.layers[0]):
            ell0, i0 = np.divmod(self.layers[0], W)
            block[local.states[ell0], i0] = self.first_values
        block[~met] = np.where(judged[~met] > 0, 1.0, np.where(judged[~met] < 0, 0.0, np.nan))
        values[:, columns] = block
        return values


class ReachablePolicy(Policy):
    """A time-indexed policy given only on the product states reachable from a start.

    What backward induction over reachable states yields: for each time t, the actions of the
    undecided ``(s, m)`` the start reaches, and nothing for the states it cannot reach, which
    no trajectory from it visits. It reads like any :class:`~stlverify.policy.Policy`;
    :meth:`table` fills the unreached entries of a layer with each state's first enabled
    action, and :attr:`actions` builds the whole ``(T, S, M)`` table on first use (its memory
    is ``T · S · M`` int16): only ask for it where that fits.

    Parameters
    ----------
    memory : Memory
    shape : tuple of int
        ``(S, M)``, M in the monitor's own numbering.
    local : LocalModel
    layers, choices : sequence of ndarray
        Per time ``t = 0 … T − 1``: the sorted local codes, and the action in each.
    monitor : MonitorLayers, optional
        How the codes number monitor states per layer; positions are the states themselves
        by default (a counter monitor).
    """

    def __init__(self, memory, shape, local, layers, choices, monitor=None) -> None:
        object.__setattr__(self, "memory", Memory.parse(memory, "policy memory"))
        object.__setattr__(self, "shape", tuple(shape))
        object.__setattr__(self, "local", local)
        object.__setattr__(self, "layers", tuple(layers))
        object.__setattr__(self, "choices", tuple(choices))
        object.__setattr__(self, "monitor", monitor)

    @classmethod
    def from_states(cls, memory, shape, mdp, monitor: MonitorLayers, horizon: int, times,
                    states, memories, actions) -> ReachablePolicy:
        """The policy taking ``actions[k]`` at time ``times[k]`` in ``(states[k],
        memories[k])`` (m in the monitor's own numbering), and each state's first enabled
        action elsewhere: how a solver that lists its states (the linear program on the
        unrolled product) keeps its policy on those states only.
        """
        times, states = np.asarray(times, np.int64), np.asarray(states, np.int64)
        memories, actions = np.asarray(memories, np.int64), np.asarray(actions, np.int16)
        local = LocalModel(mdp, np.zeros(mdp.n_states, np.int64), monitor.width)
        ell = local.add(states)
        W = monitor.width
        layers, choices = [], []
        for t in range(horizon):  # a loop over time layers
            here = times == t
            codes = ell[here] * W + monitor.position(t, memories[here])
            order = np.argsort(codes, kind="stable")
            layers.append(codes[order])
            choices.append(actions[here][order])
        return cls(memory, shape, local, layers, choices, monitor)

    def __repr__(self) -> str:
        return (f"ReachablePolicy(memory={self.memory!r}, horizon={len(self.layers)}, "
                f"states={sum(len(layer) for layer in self.layers)})")

    @property
    def stationary(self) -> bool:
        return False

    @property
    def horizon(self) -> int:
        """T, the number of time layers."""
        return len(self.layers)

    @property
    def width(self) -> int:
        """W: codes are ``ℓ · W + i``."""
        return self.shape[1] if self.monitor is None else self.monitor.width

    def _codes(self, t: int, states, memories) -> np.ndarray:
        ell = self.local.local_of(np.asarray(states, np.int64))
        memories = np.asarray(memories, np.int64)
        position = memories if self.monitor is None else self.monitor.position(t, memories)
        return np.where((ell >= 0) & (position >= 0), ell * self.width + position, -1)

    def reached(self, t: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reached product states of layer t and their actions: MDP states, monitor
        states (the monitor's numbering) and actions, in the layer's order."""
        ell, position = np.divmod(self.layers[t], self.width)
        memories = position if self.monitor is None else self.monitor.state(t, position)
        return self.local.states[ell], memories, self.choices[t]

    def actions_at(self, t: int, states, memories) -> np.ndarray:
        """The actions at time `t` in product states ``(states[i], memories[i])``.

        A state the start does not reach gets its first enabled action.
        """
        codes = self._codes(t, states, memories)
        layer, choice = self.layers[t], self.choices[t]
        position = np.searchsorted(layer, codes)
        found = (position < len(layer)) & (codes >= 0)
        found[found] = layer[position[found]] == codes[found]
        out = self._unreached(np.asarray(states, np.int64), found)
        out[found] = choice[position[found]]
        return out

    def _unreached(self, states: np.ndarray, found: np.ndarray) -> np.ndarray:
        """Actions for states the start does not reach: each state's first enabled action."""
        out = np.zeros(len(states), np.int16)
        if not self.local.mdp.all_enabled and not found.all():
            out[~found] = self._first_enabled[states[~found]]
        return out

    @functools.cached_property
    def _first_enabled(self) -> np.ndarray:
        return self.local.mdp.first_enabled

    def table(self, t: int) -> np.ndarray:
        S, M = self.shape
        out = np.repeat(self._unreached(np.arange(S), np.zeros(S, bool))[:, None], M, axis=1)
        states, memories, choice = self.reached(t)
        out[states, memories] = choice
        out.setflags(write=False)
        return out

    def action(self, t: int, state: int, memory: int | None = None) -> int:
        if memory is None:
            raise PolicyError(
                f"{self.memory} policy: action() needs memory=, the monitor state, besides state="
            )
        return int(self.actions_at(t, [state], [memory])[0])

    @property
    def actions(self) -> np.ndarray:
        table = np.zeros((len(self.layers), *self.shape), np.int16)
        for t in range(len(self.layers)):  # a loop over time layers
            table[t] = self.table(t)
        table.setflags(write=False)
        return table

    def check(self, n_actions: int, shape: tuple[int, ...], horizon: int) -> None:
        if tuple(shape) != self.shape or len(self.layers) < horizon:
            raise PolicyError(
                f"{self.memory} policy: expected an action table of shape {(horizon, *shape)} "
                f"(T = {horizon} time layers), got {(len(self.layers), *self.shape)}"
            )


class _Passes:
    """Runs each pass as the NumPy twin or the compiled kernel, switching once to the kernel."""

    def __init__(self, local: LocalModel, compiled: bool | None, budget: MemoryBudget | None):
        self.local = local
        self.auto = compiled is None
        self.compiled = bool(compiled) or (
            compiled is None and "stlverify.product.reachable_kernels" in sys.modules)
        self.budget = budget
        self.marks = np.zeros(0, np.int32)
        self.flags = np.zeros(0, bool)
        self.plan: StepPlan | None = None
        self.used_kernel = False
        self.work = 0  # product states in layers that are not copies of the one before
        self.entries = 0  # padded-row entries of every layer explored
        local.compiled = self.compiled

    def count(self, n_codes: int, settled: bool = False) -> None:
        """Count a layer of `n_codes` explored (`settled`: a copy of the one before, whose
        backward steps share their plan, so the twins redo only the sums there)."""
        # every layer's backward sums cost its entries, a settled one's too
        self.entries += n_codes * self.local.width * max(self.local.slots, 1)
        if self.entries >= SCIPY_FROM_ENTRIES:
            self.local.fast_sums = True
        if settled:
            return
        self.work += n_codes
        if self.work >= SCIPY_FROM_CODES:
            self.local.fast_sums = True
        if self.auto and not self.compiled and self.work >= COMPILED_FROM_CODES:
            self.compiled = self.local.compiled = True

    def _marks(self) -> np.ndarray:
        """Zeroed int32 scratch over the local codes: each next code's position + 1, per step."""
        needed = self.local.n_local * self.local.n_monitor
        if len(self.marks) < needed:
            size = max(needed, 2 * len(self.marks))
            if self.budget is not None:
                self.budget.reserve(size * 5, f"marks over {size} local product states")
                self.budget.release(self.marks.nbytes + len(self.flags))
            if size >= 2**31:
                raise SizeError(f"marks over {size} local product states", size * 5, 2**31 * 5)
            self.marks = np.zeros(size, np.int32)
            self.flags = np.zeros(size, bool)
        return self.marks

    def _flags(self) -> np.ndarray:
        self._marks()
        return self.flags

    def forward(self, next_monitor, decision, codes):
        if self.compiled:
            from stlverify.product.reachable_kernels import forward_step

            self.used_kernel = True
            return forward_step(self.local, next_monitor, decision, codes, self._flags())
        return forward_step_twin(self.local, next_monitor, decision, codes, self._flags())

    def backup(self, next_monitor, decision, codes, next_codes, next_values, maximise):
        if self.compiled:
            from stlverify.product.reachable_kernels import layer_backup

            self.used_kernel = True
            return layer_backup(self.local, next_monitor, decision, codes, next_codes,
                                next_values, maximise, self._marks())
        if self.plan is None or not self.plan.matches(codes, next_codes, next_monitor,
                                                      decision):
            self.plan = None  # the last step's plan goes before this one is built
            self.plan = StepPlan(self.local, next_monitor, decision, codes, next_codes)
        else:
            self.plan.settle(self.local)
        return layer_backup_twin(self.local, next_monitor, decision, codes, next_codes,
                                 next_values, maximise, plan=self.plan)

    def evaluate(self, next_monitor, decision, codes, chosen, next_codes, next_values):
        if self.compiled:
            from stlverify.product.reachable_kernels import layer_evaluate

            self.used_kernel = True
            return layer_evaluate(self.local, next_monitor, decision, codes, chosen,
                                  next_codes, next_values, self._marks())
        return layer_evaluate_twin(self.local, next_monitor, decision, codes, chosen,
                                   next_codes, next_values, self._marks())


def _start(product, monitor: MonitorLayers, start: int) -> tuple[int, int]:
    """The start's MDP state and its monitor state's position in layer 0."""
    s0, m0 = divmod(int(start), product.shape[1])
    position = int(monitor.position(0, np.array([m0]))[0])
    if position < 0:
        raise PolicyError(f"initial product state {start}: monitor state {m0} does not occur "
                          "at t = 0")
    return s0, position


def _latest_layers(mdp, monitor: MonitorLayers, budget) -> np.ndarray | None:
    """For each MDP state, the last time from which Φ can still be satisfied there, or None.

    Φ is satisfied only on entering, at some time t' with ``decision(t')`` positive, a state of
    an *accepting* label class (one with a positive entry in some decision table). From MDP
    state s at time t that takes at least ``steps_to(accepting)[s]`` steps, so where
    ``t + steps > t_last`` (the last time anything is accepted) no policy satisfies Φ: the
    value is 0, under max and min alike, and the state is left out of its layer — Storm's
    step-bounded ``Prob0`` analysis. None where nothing can be left out: every class accepts,
    or the model's graph is not held in bulk (a grid world computes its rows on demand).
    """
    L = int(monitor.class_of.max(initial=0)) + 1
    accepting = np.zeros(L, bool)
    last = -1
    seen: dict[int, bool] = {}
    for t in range(monitor.horizon + 1):  # a loop over time layers (their tables are shared)
        decision = monitor.decision(t)
        if id(decision) not in seen:
            positive = decision > 0
            seen[id(decision)] = bool(positive.any())
            accepting[: len(positive)] |= positive.any(axis=1)[:L]
        if seen[id(decision)]:
            last = t
    present = np.zeros(L, bool)
    present[monitor.class_of] = True
    if last < 0:
        accepting[:] = False  # nothing is ever accepted: every value is 0
    elif accepting[present].all():
        return None
    n_transitions = getattr(mdp, "n_transitions", 0)
    if budget is not None:
        budget.reserve(n_transitions * 40 + mdp.n_states * 40, "the states' steps to Φ's "
                       "accepting labels")
    steps = steps_to(mdp, accepting[monitor.class_of], max(last, 0))
    if budget is not None:
        budget.release(n_transitions * 40 + mdp.n_states * 32)
    return None if steps is None else last - steps


def _explore(product, start: int, budget, compiled, decisions: bool = True,
             every_state: bool = False, prune: bool = False):
    """The forward layers over local codes, the passes object that ran them, and the monitor.

    With `decisions` false no state is a leaf: every state the start reaches is explored (what
    Problem 3's count of satisfied windows needs). With `every_state` each layer holds every
    product state undecided at its time, reached or not. With `prune` a state from which Φ
    can no longer be satisfied in time is left out of its layer (:func:`_latest_layers`): its
    value is 0, which is what the passes read for a successor not in the next layer. The
    pruning reads the whole model's graph, so it is done only for a search whose work (the
    successors it lists) passes :data:`PRUNE_AFTER` of the graph's size, and only where the
    model holds its graph (not a grid world's geometry); a smaller search is kept whole.
    """
    monitor = (product if isinstance(product, MonitorLayers)
               else monitor_layers(product, decisions))
    mdp = product.mdp
    W, T = monitor.width, monitor.horizon
    local = LocalModel(mdp, monitor.class_of, W, budget)
    passes = _Passes(local, compiled, budget)
    code = code_type(mdp.n_states, W)  # the layers' codes: int32 where they fit
    s0, i0 = _start(product, monitor, start)
    ell0 = int(local.add(np.array([s0]))[0])
    if every_state:
        local.add(np.arange(mdp.n_states))
        local.expand(np.arange(local.n_local))
        layers = []
        for t in range(T + 1):  # a loop over time layers
            if budget is not None:
                # the layer's codes, and its values and actions in the backward pass
                per_state = np.dtype(code).itemsize + 8 + 2
                budget.reserve(local.n_local * monitor.size(t) * per_state,
                               f"layer {t} of every product state")
            layers.append(_every_code(local, monitor, t).astype(code))
            passes.count(len(layers[-1]))
        return layers, passes, monitor
    if not (prune and decisions and holds_graph(mdp)):  # (a grid world's graph is not held)
        return _search(monitor, local, passes, budget, s0, ell0, i0, None), passes, monitor
    # Storm's Prob0 analysis (_latest_layers) reads the whole model's graph. A search that
    # stays small against that graph costs less unpruned (its values are the same: a state
    # the pruning leaves out has value 0, and so has it in the layer): search without first,
    # and only if the search's work passes PRUNE_AFTER of the graph start again, pruned.
    graph = max(int(getattr(mdp, "n_transitions", 0) or 0), 1)
    layers = _search(monitor, local, passes, budget, s0, ell0, i0, None,
                     give_up_after=PRUNE_AFTER * graph)
    if layers is not None:
        return layers, passes, monitor
    latest = _latest_layers(mdp, monitor, budget)
    return _search(monitor, local, passes, budget, s0, ell0, i0, latest), passes, monitor


def _search(monitor, local, passes, budget, s0, ell0, i0, latest, give_up_after=None):
    """The forward layers from the start's code (local state `ell0`, monitor position `i0`),
    each state entered at t kept only if ``latest`` (when given) allows t; None, with every
    layer's reservation released, once the work (successors listed) passes `give_up_after`."""
    W, T = monitor.width, monitor.horizon
    open_at_0 = monitor.decision(0)[monitor.class_of[s0], i0] == 0
    if latest is not None and latest[s0] < 0:
        open_at_0 = False  # Φ cannot be satisfied from the start: nothing to explore
    code = code_type(local.mdp.n_states, W)  # the layers' codes: int32 where they fit
    layers = [np.array([ell0 * W + i0] if open_at_0 else [], code)]
    work = 0
    for t in range(1, T + 1):  # a loop over time layers
        codes = layers[-1]
        next_monitor, decision = monitor.next_monitor(t - 1), monitor.decision(t)
        if t >= 2 and decision is monitor.decision(t - 1) and (
                next_monitor is monitor.next_monitor(t - 2)) and len(codes) == len(
                layers[-2]) and (codes is layers[-2] or np.array_equal(codes, layers[-2])):
            # the same states entered under the same monitor tables: the same successors (the
            # layers of a long window settle so; the array is shared, not copied)
            layers.append(codes)
            passes.count(len(codes), settled=True)
            work += len(codes) * local.width
        else:
            local.expand(codes // W, layers_left=T - t + 1)
            if budget is not None:
                budget.reserve(len(codes) * local.width * 16,
                               f"layer {t} of the forward search ({len(codes)} product states)")
            entered = passes.forward(next_monitor, decision, codes).astype(code, copy=False)
            if latest is not None:
                entered = entered[latest[local.states[entered // W]] >= t]
            if budget is not None:
                budget.release(len(codes) * local.width * 16 - entered.nbytes)
            layers.append(entered)
            passes.count(len(entered))
            work += len(codes) * local.width
        if give_up_after is not None and work > give_up_after:
            if budget is not None:
                budget.release(sum({id(layer): layer.nbytes for layer in layers}.values()))
            return None
    return layers


def _every_code(local: LocalModel, monitor: MonitorLayers, t: int) -> np.ndarray:
    """Every code of layer t undecided on entering: all local states × the monitor's layer."""
    W, size = monitor.width, monitor.size(t)
    judged = monitor.decision(t)[local.local_class[: local.n_local]][:, :size]
    ell, i = np.nonzero(judged == 0)
    return ell * W + i


def _step_bytes(n_codes: int, local: LocalModel, compiled: bool) -> int:
    """Bytes one backward step over `n_codes` allocates: its results and, for the twin, the
    gathered rows (each code's successors, their values, its actions' probabilities, sums)."""
    if compiled:
        return n_codes * 10
    return n_codes * 10 + StepPlan.bytes_for(local, n_codes, local.n_monitor)


def reachable_satisfaction(
    product,
    initial_product_state: int,
    maximise: bool = True,
    budget: MemoryBudget | None = None,
    compiled: bool | None = None,
    every_state: bool = False,
) -> ReachableValue:
    """``max_π`` (or ``min_π``) ``Pr^π[Φ]`` from one product state, over its reachable part only.

    Parameters
    ----------
    product : stlverify.product.Product or AutomatonProduct
        MDP × exact monitor (:func:`~stlverify.product.exact_product`), MDP × flags × exact
        monitor, or MDP × compiled monitor
        (:class:`~stlverify.product.automaton.AutomatonProduct`).
    initial_product_state : int
        ``s_0 · M + m_0``.
    maximise : bool
        ``max_π`` (default) or ``min_π``, over the actions enabled in each state.
    budget : MemoryBudget, optional
        The local tables, the layers, each step's arrays and the optimal actions
        (``result.choices``, two bytes per state) are reserved here first.
    compiled : bool, optional
        Run the compiled kernels or their NumPy twins; they agree exactly. By default as the
        module says: the twins while the work is small, unless numba is loaded.
    every_state : bool
        Every product state of every layer, not only those the start reaches
        (:meth:`ReachableValue.initial_values` then holds ``V_0`` everywhere).

    Returns
    -------
    ReachableValue

    Raises
    ------
    SizeError
        If the search or a step would exceed `budget`.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.product import exact_product
    >>> world = GridWorld(6, 6)
    >>> product = exact_product(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> best = reachable_satisfaction(product, product.initial_state(world.cell_of(1.5, 1.5)))
    >>> round(best.value, 6), best.layer_sizes
    (0.999887, (1, 9, 16, 25, 40, 40, 40, 0))
    """
    layers, passes, monitor = _explore(product, initial_product_state, budget, compiled,
                                       every_state=every_state, prune=not every_state)
    T = monitor.horizon
    next_codes, next_values = layers[T], np.zeros(0)
    choices = [np.zeros(0, np.int16)] * T
    for t in range(T - 1, -1, -1):  # a loop over time layers, each one pass over its codes
        codes = layers[t]
        step = _step_bytes(len(codes), passes.local, passes.compiled)
        if budget is not None:
            budget.reserve(step, f"backward step {t} ({len(codes)} product states)")
        best, choice = passes.backup(monitor.next_monitor(t), monitor.decision(t + 1), codes,
                                     next_codes, next_values, maximise)
        choices[t] = choice
        if budget is not None:
            # best stays as layer t's values, choice as its optimal actions
            budget.release(step - best.nbytes - choice.nbytes)
            budget.release(next_values.nbytes)
        next_codes, next_values = codes, best
    return _answer(product, monitor, initial_product_state, layers, next_values, passes,
                   choices)


class _Forward:
    """One product's forward structure from one start, as :class:`EvaluationCache` keeps it:
    the layers, the passes that explored them (with their local model), the monitor, and per
    time the step's plan and the states and monitor states of its codes."""

    def __init__(self, product, compiled, layers, passes, monitor, steps, nbytes):
        self.product, self.compiled = product, compiled
        self.layers, self.passes, self.monitor = layers, passes, monitor
        self.steps, self.nbytes = steps, nbytes


class EvaluationCache:
    """What :func:`reachable_evaluation` explores, kept to evaluate many policies on a product.

    A policy's evaluation explores, forward from its start, every product state that can be
    reached with Φ open: the reached layers, their successors and each step's index tables.
    None of that depends on the policy. Passed as ``cache=``, this object keeps it from the
    first evaluation on a product and start, and later evaluations there run the backward
    pass only, on the same arrays in the same order, so to the same bits.

    Its arrays count against the evaluation's memory budget: they are reserved in each
    evaluation's budget that reads them, and an exploration whose structure does not fit in
    the budget beside the evaluation is not kept (the evaluation runs as without a cache).
    Only the NumPy twins' plans are kept; with the compiled kernels (which build no plans)
    the layers and local model are. It holds per reached product state, never a dense
    ``(T, S, M)`` table, at most :attr:`size` products and starts, the latest first, and at
    most :attr:`limit` bytes in all (the oldest go first; a structure larger than that is
    not kept).

    Parameters
    ----------
    size : int
        How many products and starts to keep.
    limit : int, optional
        The bytes kept at most; unlimited by default (each evaluation's budget still holds).

    Examples
    --------
    >>> import numpy as np
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.product import exact_product
    >>> from stlverify.solve.backward import evaluate_satisfaction, solve_satisfaction
    >>> world = GridWorld(6, 6)
    >>> product = exact_product(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> start = world.cell_of(1.5, 1.5)
    >>> best = solve_satisfaction(product, start).policy
    >>> cache = EvaluationCache()
    >>> first = evaluate_satisfaction(product, best, start, cache=cache)
    >>> len(cache)
    1
    >>> first == evaluate_satisfaction(product, best, start, cache=cache)
    True
    """

    def __init__(self, size: int = 4, limit: int | None = None) -> None:
        self.size = int(size)
        self.limit = limit
        self._entries: list[tuple[int, _Forward]] = []

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def nbytes(self) -> int:
        """Bytes the kept structures hold."""
        return sum(entry.nbytes for _, entry in self._entries)

    def get(self, product, start: int, compiled: bool | None) -> _Forward | None:
        """The structure kept for `product` (the same object) from `start`, or None."""
        for position, (kept_start, entry) in enumerate(self._entries):
            if entry.product is product and kept_start == start and entry.compiled == compiled:
                self._entries.insert(0, self._entries.pop(position))
                return entry
        return None

    def put(self, start: int, entry: _Forward) -> None:
        """Keep `entry` for its product from `start`, dropping the oldest beyond :attr:`size`
        entries or :attr:`limit` bytes; an entry larger than the limit is not kept."""
        if self.limit is not None and entry.nbytes > self.limit:
            return
        self._entries.insert(0, (int(start), entry))
        del self._entries[self.size:]
        while self.limit is not None and self.nbytes > self.limit:
            self._entries.pop()

    def discard(self, entry: _Forward) -> None:
        """Drop `entry` if kept."""
        self._entries = [(start, kept) for start, kept in self._entries if kept is not entry]

    def clear(self) -> None:
        """Drop every kept structure."""
        self._entries.clear()


def _forward_bytes(layers, passes) -> int:
    """Bytes of the layers (each array once) and the local model (with its local numbers of
    every MDP state) and scratch of `passes`."""
    distinct = {id(layer): layer.nbytes for layer in layers}
    local = passes.local
    return (sum(distinct.values()) + local.nbytes + local.n_states_bytes + local.kept_bytes
            + passes.marks.nbytes + passes.flags.nbytes)


def reachable_evaluation(
    product,
    initial_product_state: int,
    table_of,
    budget: MemoryBudget | None = None,
    compiled: bool | None = None,
    cache: EvaluationCache | None = None,
) -> ReachableValue:
    """The exact ``Pr^π[Φ]`` of a deterministic policy from one product state, reachable part only.

    Parameters
    ----------
    product : stlverify.product.Product or AutomatonProduct
        The product the policy is judged on.
    initial_product_state : int
    table_of : callable
        ``table_of(t, s, m)`` → the action taken at time t in product states ``(s, m)``
        (arrays of int64, m in the monitor's own numbering), as an integer array.
    budget, compiled
        As for :func:`reachable_satisfaction`.
    cache : EvaluationCache, optional
        Keeps the forward structure for the next evaluation on this product and start, or
        gives the one kept; the value is the same to the bit.

    Returns
    -------
    ReachableValue

    Raises
    ------
    PolicyError
        If the policy takes an action a state does not offer.
    """
    kept = cache.get(product, initial_product_state, compiled) if cache is not None else None
    if kept is not None:
        used = budget.used if budget is not None else 0
        try:
            return _evaluate_kept(product, initial_product_state, table_of, budget, kept)
        except SizeError:  # not beside this budget's use: dropped, explored again
            cache.discard(kept)
            if budget is not None:
                budget.release(budget.used - used)
            return reachable_evaluation(product, initial_product_state, table_of, budget,
                                        compiled)
    layers, passes, monitor = _explore(product, initial_product_state, budget, compiled)
    # with a cache, each step's plan is kept while it fits beside the evaluation in the budget
    steps = [None] * monitor.horizon if cache is not None else None
    held = _forward_bytes(layers, passes) if cache is not None else 0
    extras = 0  # the bytes reserved for keeping the steps, beyond the evaluation's
    local = passes.local
    W, T = monitor.width, monitor.horizon
    next_codes, next_values = layers[T], np.zeros(0)
    for t in range(T - 1, -1, -1):  # a loop over time layers
        codes = layers[t]
        step = _step_bytes(len(codes), local, passes.compiled) + len(codes) * 24
        if budget is not None:
            try:
                budget.reserve(step, f"evaluation step {t} ({len(codes)} product states)")
            except SizeError:
                if steps is None:
                    raise
                # the steps kept so far crowd the evaluation out: dropped, it runs uncached
                budget.release(extras)
                steps = None
                budget.reserve(step, f"evaluation step {t} ({len(codes)} product states)")
        ell, i = np.divmod(codes, W)
        m = monitor.state(t, i)
        states = local.states[ell]
        chosen = _chosen(product, local, table_of, t, ell, states, m)
        if steps is not None:
            plan, extra = None, ell.nbytes + states.nbytes + np.asarray(m).nbytes
            later = steps[t + 1][3] if t + 1 < T and steps[t + 1] is not None else None
            if later is not None and later.matches(codes, next_codes, monitor.next_monitor(t),
                                                   monitor.decision(t + 1)):
                plan = later  # a settled window's steps share their plan
            elif not passes.compiled:  # the twin's step, its plan kept for the next policy
                plan = StepPlan(local, monitor.next_monitor(t), monitor.decision(t + 1), codes,
                                next_codes, passes._marks(), rows=False)
                extra += plan.nbytes
            try:
                if budget is not None:
                    budget.reserve(extra, f"keeping the forward structure of step {t}")
            except SizeError:
                if budget is not None:
                    budget.release(extras)
                steps = None  # it does not fit: this evaluation runs as without a cache
            else:
                held += extra
                extras += extra
                steps[t] = (ell, states, m, plan)
            value = (plan.evaluate(local, chosen, next_values) if plan is not None else
                     passes.evaluate(monitor.next_monitor(t), monitor.decision(t + 1), codes,
                                     chosen, next_codes, next_values))
        else:
            value = passes.evaluate(monitor.next_monitor(t), monitor.decision(t + 1), codes,
                                    chosen, next_codes, next_values)
        if budget is not None:
            budget.release(step - value.nbytes)
            budget.release(next_values.nbytes)
        next_codes, next_values = codes, value
    if steps is not None:
        cache.put(initial_product_state,
                  _Forward(product, compiled, layers, passes, monitor, steps, held))
    return _answer(product, monitor, initial_product_state, layers, next_values, passes)


def _chosen(product, local, table_of, t, ell, states, m) -> np.ndarray:
    """The policy's actions at time t in the codes of local states `ell` (MDP `states`) and
    monitor states `m`, refused unless each is enabled there."""
    chosen = np.asarray(table_of(t, states, m), np.int64)
    bad = (chosen < 0) | (chosen >= product.n_actions)
    bad[~bad] = ~local.enabled[ell[~bad], chosen[~bad]]
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise PolicyError(
            f"policy: at t = {t} in state {int(states[k])} (monitor state "
            f"{int(m[k])}) it takes action {int(chosen[k])}, which that state does not offer"
        )
    return chosen


def _evaluate_kept(product, start, table_of, budget, kept: _Forward) -> ReachableValue:
    """:func:`reachable_evaluation` on a kept forward structure: the backward pass only, the
    same arithmetic on the same arrays. Its bytes are reserved in `budget` first, and each
    step's what the step allocates (the successors' values and the chosen action's
    probabilities, ``(n, D)`` each, and the results)."""
    layers, passes, monitor = kept.layers, kept.passes, kept.monitor
    local = passes.local
    passes.budget = local.budget = budget
    if budget is not None:
        budget.reserve(kept.nbytes, f"the forward structure kept ({kept.nbytes} bytes)")
    T = monitor.horizon
    next_codes, next_values = layers[T], np.zeros(0)
    for t in range(T - 1, -1, -1):  # a loop over time layers
        codes = layers[t]
        ell, states, m, plan = kept.steps[t]
        step = (plan.evaluate_bytes if plan is not None else
                _step_bytes(len(codes), local, passes.compiled) + len(codes) * 24)
        if budget is not None:
            budget.reserve(step, f"evaluation step {t} ({len(codes)} product states)")
        chosen = _chosen(product, local, table_of, t, ell, states, m)
        if plan is not None:
            value = plan.evaluate(local, chosen, next_values)
        else:  # the compiled kernel's step
            value = passes.evaluate(monitor.next_monitor(t), monitor.decision(t + 1), codes,
                                    chosen, next_codes, next_values)
        if budget is not None:
            budget.release(step - value.nbytes)
            budget.release(next_values.nbytes)
        next_codes, next_values = codes, value
    return _answer(product, monitor, start, layers, next_values, passes)


def reachable_restricted(
    product,
    initial_product_state: int,
    allowed_of,
    maximise: bool = True,
    budget: MemoryBudget | None = None,
    compiled: bool | None = None,
) -> ReachableValue:
    """``max_π`` (``min_π``) ``Pr^π[Φ]`` over policies restricted to allowed actions, reached part.

    The optimum when, at time t in ``(s, m)``, only the actions of ``allowed_of(t, s, m)``
    (an ``(n, A)`` bool array, within the enabled ones) may be taken: what Theorem 1's range
    over Problem 3's optimal policies asks (:mod:`stlverify.theorem.check`). Each action's
    expected next value is one :func:`reachable_evaluation`-style pass (a loop over actions),
    then the first allowed best is taken, the one tie rule.

    Parameters
    ----------
    product, initial_product_state, maximise, budget, compiled
        As for :func:`reachable_satisfaction`.
    allowed_of : callable
        ``allowed_of(t, s, m)`` → bool array ``(len(s), A)``; every state needs one allowed
        enabled action.

    Returns
    -------
    ReachableValue
    """
    layers, passes, monitor = _explore(product, initial_product_state, budget, compiled)
    local = passes.local
    W, T = monitor.width, monitor.horizon
    A = product.n_actions
    next_codes, next_values = layers[T], np.zeros(0)
    choices = [np.zeros(0, np.int16)] * T
    for t in range(T - 1, -1, -1):  # a loop over time layers
        codes = layers[t]
        step = len(codes) * (A * 9 + 10) + _step_bytes(len(codes), local, passes.compiled)
        if budget is not None:
            budget.reserve(step, f"restricted step {t} ({len(codes)} product states)")
        ell, i = np.divmod(codes, W)
        allowed = np.asarray(allowed_of(t, local.states[ell], monitor.state(t, i)), bool)
        allowed = allowed & local.enabled[ell]
        if passes.compiled:
            q = np.empty((len(codes), A))
            for a in range(A):  # a loop over actions
                q[:, a] = passes.evaluate(monitor.next_monitor(t), monitor.decision(t + 1),
                                          codes, np.full(len(codes), a), next_codes,
                                          next_values)
        else:  # the twin's one product gives every action's sum
            q = StepPlan(local, monitor.next_monitor(t), monitor.decision(t + 1), codes,
                         next_codes, rows=False).action_sums(local, next_values)
        q[~allowed] = -np.inf if maximise else np.inf
        # argmax/argmin: the first allowed best
        choice = (np.argmax(q, axis=1) if maximise else np.argmin(q, axis=1)).astype(
            choice_type(A))
        best = q[np.arange(len(codes)), choice]
        choices[t] = choice
        if budget is not None:
            budget.release(step - best.nbytes - choice.nbytes)
            budget.release(next_values.nbytes)
        next_codes, next_values = codes, best
    return _answer(product, monitor, initial_product_state, layers, next_values, passes,
                   choices)


def reachable_reward(
    product,
    initial_product_state: int,
    budget: MemoryBudget | None = None,
    compiled: bool | None = None,
) -> ReachableValue:
    """Problem 3's optimal expected count of satisfied windows from one F-MDP state.

    docs/semantics.md, "Rewards and the count form": ``max_π E^π[#{t ∈ windows : sat_t}]``.
    No state is a leaf here (every window counts), so the layers hold every product state the
    start reaches, and a step adds the window's verdict at the window times.

    Parameters
    ----------
    product : stlverify.product.FlagMDP
        Or any MDP × counter monitor product.
    initial_product_state : int
    budget, compiled
        As for :func:`reachable_satisfaction`.

    Returns
    -------
    ReachableValue
        ``value`` is the expected count.

    Examples
    --------
    >>> from stlverify.mdp.gridworld import GridWorld
    >>> from stlverify.product import FlagMDP
    >>> world = GridWorld(6, 6)
    >>> flags = FlagMDP(world, "F[0,6] G[0,1] (x>4 & y>4)")
    >>> round(reachable_reward(flags, flags.initial_state(world.cell_of(1.5, 1.5))).value, 6)
    3.781479
    """
    layers, passes, monitor = _explore(product, initial_product_state, budget, compiled,
                                       decisions=False)
    local = passes.local
    sat_table = product.sat_table
    M = product.shape[1]
    decomposition = product.decomposition
    T = decomposition.T
    windows = set(decomposition.window_times)

    def count(codes: np.ndarray, t: int) -> np.ndarray:
        # the window ending at time t, where one does: 1 if satisfied
        if t not in windows:
            return np.zeros(len(codes))
        ell, m = np.divmod(codes, M)
        return sat_table[local.local_class[ell], m].astype(np.float64)

    next_codes = layers[T]
    next_values = count(next_codes, T)
    choices = [np.zeros(0, np.int16)] * T
    for t in range(T - 1, -1, -1):  # a loop over time layers
        codes = layers[t]
        step = _step_bytes(len(codes), local, passes.compiled) + len(codes) * 8
        if budget is not None:
            budget.reserve(step, f"backward step {t} ({len(codes)} F-MDP states)")
        best, choice = passes.backup(monitor.next_monitor(t), monitor.decision(t + 1), codes,
                                     next_codes, next_values, True)
        best += count(codes, t)
        choices[t] = choice
        if budget is not None:
            budget.release(step - best.nbytes - choice.nbytes)
            budget.release(next_values.nbytes)
        next_codes, next_values = codes, best
    return ReachableValue(float(next_values[0]), tuple(len(layer) for layer in layers),
                          passes.used_kernel, local, tuple(layers), tuple(choices), monitor,
                          next_values)


def _answer(product, monitor, start, layers, values_0, passes, choices=()) -> ReachableValue:
    """V_0 of the start: its layer-0 value if undecided at 0, else the verdict."""
    sizes = tuple(len(layer) for layer in layers)
    s0, i0 = _start(product, monitor, start)
    judged = monitor.decision(0)[monitor.class_of[s0], i0]
    if judged == 0:
        ell0 = int(passes.local.local_of(np.array([s0]))[0])
        code = ell0 * monitor.width + i0
        k = int(np.searchsorted(layers[0], code))
        # not in layer 0: Φ cannot be satisfied from the start in time (value 0)
        value = float(values_0[k]) if k < len(layers[0]) and layers[0][k] == code else 0.0
    else:  # decided on entering at t = 0: the verdict is the window's
        value = 1.0 if judged > 0 else 0.0
    return ReachableValue(value, sizes, passes.used_kernel, passes.local, tuple(layers),
                          tuple(choices), monitor, values_0)
