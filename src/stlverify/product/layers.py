"""A monitor as the layer engine reads it: its states numbered per time layer, two tables a step.

The one backward engine (:mod:`stlverify.solve.reachable`) walks the product states
``(t, s, m)`` reached from the initial state with Φ undecided, whatever the monitor. It reads
a monitor only through this interface (docs/semantics.md, "Implicit product"):

- :attr:`MonitorLayers.width` W: the most monitor states any time layer holds; a product state
  of layer t is the code ``ℓ · W + i`` of a local MDP state ℓ and the *position* i of its
  monitor state among those of layer t;
- :meth:`MonitorLayers.next_monitor` ``(t)``, shape ``(L, W)``: the position in layer t + 1 of
  the monitor state after reading a state of label class ℓ in position i of layer t;
- :meth:`MonitorLayers.decision` ``(t)``, shape ``(L, W)`` of int8: Φ's verdict on entering at
  time t a state of class ℓ in position i, +1 satisfied, −1 violated, 0 undecided.

:class:`CounterLayers` serves the counter monitors (the exact monitor, the paper's flags, flags
× exact monitor): every monitor state at every time, positions equal to states, and the
decision from the decided-window rule, stated once in :func:`stlverify.solve.objective.verdict`.
:class:`AutomatonLayers` serves the compiled DFA of any bounded formula: layer t holds only the
open monitor states reachable after t states were read, so ``F[0,k] p`` has one monitor state
per layer (not the k + 3 of the whole automaton), and its decision is the DFA's verdict after
reading the state. Where consecutive steps have equal tables they are one array, so the
engine's settled-layer shortcut recognises them by identity.

Examples
--------
>>> from stlverify.mdp.gridworld import GridWorld
>>> from stlverify.product.automaton import AutomatonProduct
>>> product = AutomatonProduct(GridWorld(6, 6), "F[0,50] (x > 4 & y > 4)")
>>> layers = monitor_layers(product)
>>> product.monitor.n_states, layers.width, layers.next_monitor(3) is layers.next_monitor(4)
(53, 1, True)
"""

from __future__ import annotations

import numpy as np

from stlverify.monitors.compiled import Verdict

__all__ = ["AutomatonLayers", "CounterLayers", "HistoryLayers", "JointLayers", "MonitorLayers", "monitor_layers"]


class MonitorLayers:
    """What the layer engine reads of a monitor (see the module docstring).

    Attributes
    ----------
    horizon : int
        T: the engine's layers are ``t = 0 … T``.
    width : int
        W, the most monitor states of any layer.
    n_monitor_states : int
        M, the monitor's own numbering of its states (a policy's table is ``(S, M)``).
    class_of : ndarray of int64, shape ``(S,)``
        Each MDP state's label class.
    """

    horizon: int
    width: int
    n_monitor_states: int
    class_of: np.ndarray

    def next_monitor(self, t: int) -> np.ndarray:
        """``(L, W)`` int64: positions in layer t + 1 after reading class ℓ in position i at t."""
        raise NotImplementedError

    def decision(self, t: int) -> np.ndarray:
        """``(L, W)`` int8: Φ's verdict on entering at t a state of class ℓ in position i."""
        raise NotImplementedError

    def position(self, t: int, monitor_states: np.ndarray) -> np.ndarray:
        """Positions in layer t of the monitor's states, −1 for those not in it."""
        raise NotImplementedError

    def state(self, t: int, positions: np.ndarray) -> np.ndarray:
        """The monitor's states at `positions` of layer t."""
        raise NotImplementedError

    def size(self, t: int) -> int:
        """Monitor states in layer t."""
        raise NotImplementedError


class CounterLayers(MonitorLayers):
    """A counter monitor's product (:class:`~stlverify.product.Product`) as layers.

    Every monitor state lies in every layer (the counters carry no time), so positions are the
    states themselves and the next-state table is the product's at every step. The decision
    at t is :func:`stlverify.solve.objective.verdict` of the product's window table: one array
    per kind of time (no window ends, a window of the outer operator ends, the last window),
    shared by every t of that kind.

    Parameters
    ----------
    product : stlverify.product.Product
        An MDP × counter monitor product (exact, flags, or flags × exact).
    decisions : bool
        False for Problem 3's count of windows: nothing is ever decided, every state reached
        is kept.
    """

    def __init__(self, product, decisions: bool = True) -> None:
        from stlverify.solve.objective import verdict

        self.product = product
        decomposition = product.decomposition
        self.horizon = decomposition.T
        self.width = self.n_monitor_states = product.shape[1]
        self.class_of = product.labelling.class_of
        self._next = np.ascontiguousarray(product.next_monitor, dtype=np.int64)
        undecided = np.zeros(product.sat_table.shape, np.int8)
        kinds: dict[bool, np.ndarray] = {}
        self._decisions = []
        windows = set(decomposition.window_times)
        for t in range(self.horizon + 1):  # a loop over time layers
            if not decisions or t not in windows:
                self._decisions.append(undecided)
                continue
            last = t == self.horizon
            if last not in kinds:
                kinds[last] = verdict(decomposition, t, product.sat_table)
            self._decisions.append(kinds[last])

    def next_monitor(self, t: int) -> np.ndarray:
        return self._next

    def decision(self, t: int) -> np.ndarray:
        return self._decisions[t]

    def position(self, t: int, monitor_states: np.ndarray) -> np.ndarray:
        return np.asarray(monitor_states, np.int64)

    def state(self, t: int, positions: np.ndarray) -> np.ndarray:
        return np.asarray(positions, np.int64)

    def size(self, t: int) -> int:
        return self.width


class HistoryLayers(CounterLayers):
    """The τ-MDP's histories as an MDP with a one-state monitor: the window verdict is a
    function of the history (``tau.sat``), two label classes, decided by
    :func:`stlverify.solve.objective.verdict` as for the counters.

    Parameters
    ----------
    tau : stlverify.product.TauMDP
    """

    def __init__(self, tau) -> None:
        from stlverify.solve.objective import verdict

        decomposition = tau.decomposition
        self.horizon = decomposition.T
        self.width = self.n_monitor_states = 1
        self.class_of = np.asarray(tau.sat, bool).astype(np.int64)
        self._next = np.zeros((2, 1), np.int64)
        sat_table = np.array([[False], [True]])
        kinds: dict[bool, np.ndarray] = {}
        undecided = np.zeros((2, 1), np.int8)
        windows = set(decomposition.window_times)
        self._decisions = []
        for t in range(self.horizon + 1):  # a loop over time layers
            if t not in windows:
                self._decisions.append(undecided)
                continue
            last = t == self.horizon
            if last not in kinds:
                kinds[last] = verdict(decomposition, t, sat_table)
            self._decisions.append(kinds[last])


class AutomatonLayers(MonitorLayers):
    """A compiled monitor's product as layers: only the open states reachable at each t.

    Layer t holds the states of ``monitor.layers[t]`` whose verdict is open (a product state
    with a decided monitor state is decided on entering, so it never lies in a layer), in the
    monitor's order; the initial state always, so that a formula decided before anything is
    read still has its layer 0. Equal tables of consecutive steps are one array.

    Parameters
    ----------
    monitor : CompiledMonitor
    class_of : ndarray of int64, shape ``(S,)``
        Each MDP state's letter among the monitor's classes.
    decisions : bool
        False for a monitor that a policy only reads (:class:`JointLayers`): every state of
        ``monitor.layers[t]``, decided ones too, and nothing is ever decided.
    horizon : int, optional
        Layers ``0 … horizon`` (default the monitor's T); a read monitor may run on past its
        own T, in its absorbing decided states.
    """

    def __init__(self, monitor, class_of: np.ndarray, decisions: bool = True,
                 horizon: int | None = None) -> None:
        self.monitor = monitor
        self.horizon = T = monitor.horizon if horizon is None else horizon
        self.n_monitor_states = monitor.n_states
        self.class_of = class_of
        verdict = monitor.verdict
        # verdict after reading a letter, as the engine's decision: +1, -1 or 0
        decided_as = np.zeros(3, np.int8)
        decided_as[Verdict.ACCEPTED], decided_as[Verdict.REJECTED] = 1, -1
        self._states = []
        for t in range(T + 1):  # a loop over time layers
            states = monitor.layers[min(t, len(monitor.layers) - 1)]
            keep = verdict[states] == Verdict.OPEN
            if t == 0 or not decisions:
                keep |= (states == monitor.initial) | (not decisions)
            self._states.append(states[keep])
        self.width = max(1, max(len(states) for states in self._states))
        L, W = monitor.n_classes, self.width
        self._next: list[np.ndarray] = []
        self._decisions: list[np.ndarray] = []
        for t in range(T + 1):  # a loop over time layers
            states = self._states[t]
            after = monitor.next_state[states].T  # (L, |layer t|)
            decision = np.full((L, W), -1, np.int8)  # padding: never entered
            decision[:, : len(states)] = decided_as[verdict[after]] if decisions else 0
            self._decisions.append(self._shared(self._decisions, decision))
            if t < T:
                following = self._states[t + 1]
                position = np.searchsorted(following, after)
                position = np.minimum(position, max(len(following) - 1, 0))
                found = (following[position] == after) if len(following) else (after < 0)
                assert decisions or found.all(), "a read monitor state outside its next layer"
                table = np.zeros((L, W), np.int64)
                # where the state after reading is decided, no code moves on: any position
                table[:, : len(states)] = np.where(found, position, 0)
                self._next.append(self._shared(self._next, table))

    @staticmethod
    def _shared(previous: list[np.ndarray], table: np.ndarray) -> np.ndarray:
        if previous and np.array_equal(previous[-1], table):
            return previous[-1]
        table.setflags(write=False)
        return table

    def next_monitor(self, t: int) -> np.ndarray:
        return self._next[t]

    def decision(self, t: int) -> np.ndarray:
        return self._decisions[t]

    def position(self, t: int, monitor_states: np.ndarray) -> np.ndarray:
        states = self._states[t]
        monitor_states = np.asarray(monitor_states, np.int64)
        if not len(states):
            return np.full(monitor_states.shape, -1, np.int64)
        position = np.minimum(np.searchsorted(states, monitor_states), len(states) - 1)
        return np.where(states[position] == monitor_states, position, -1)

    def state(self, t: int, positions: np.ndarray) -> np.ndarray:
        return self._states[t][np.asarray(positions, np.int64)]

    def size(self, t: int) -> int:
        return len(self._states[t])


class JointLayers(MonitorLayers):
    """Two compiled monitors on one MDP: the one a policy reads and the one Φ is judged by.

    A policy solved for one formula, judged against another (say a robustness threshold's):
    the layer t of the pair holds ``(r, j)`` with r any state the reader reaches at t (it
    keeps running after its own verdict: the policy reads it) and j an open state of the judged
    monitor; position ``i_r · W_j + i_j``, and a joint state ``r · M_j + j`` in the monitors'
    numbering. Only the judged monitor decides.

    Parameters
    ----------
    reader, judged : AutomatonProduct
        On the same MDP.
    """

    def __init__(self, reader, judged) -> None:
        self.judged = judged.monitor_layers
        self.horizon = self.judged.horizon
        self.reader = AutomatonLayers(reader.monitor, reader.labelling.class_of, False,
                                      max(self.horizon, reader.monitor.horizon))
        pairs = np.stack([reader.labelling.class_of, judged.labelling.class_of], axis=1)
        joint, class_of = np.unique(pairs, axis=0, return_inverse=True)
        self.class_of = class_of.ravel().astype(np.int64)
        self._letters = joint
        self._wide = self.judged.width
        self.width = self.reader.width * self._wide
        self.n_monitor_states = reader.monitor.n_states * judged.monitor.n_states
        self._judged_states = judged.monitor.n_states
        self._next: dict[tuple[int, int], np.ndarray] = {}
        self._decisions: dict[int, np.ndarray] = {}

    def _combine(self, reading: np.ndarray, judging: np.ndarray, decide: bool) -> np.ndarray:
        # one row per joint letter: the reader's row of its letter with the judged one's
        r = reading[self._letters[:, 0]]  # (L, W_r)
        j = judging[self._letters[:, 1]]  # (L, W_j)
        if decide:
            return np.repeat(j[:, None, :], r.shape[1], axis=1).reshape(len(r), -1)
        return (r[:, :, None] * self._wide + j[:, None, :]).reshape(len(r), -1)

    def next_monitor(self, t: int) -> np.ndarray:
        key = (id(self.reader.next_monitor(t)), id(self.judged.next_monitor(t)))
        if key not in self._next:
            self._next[key] = self._combine(self.reader.next_monitor(t),
                                            self.judged.next_monitor(t), False)
        return self._next[key]

    def decision(self, t: int) -> np.ndarray:
        key = id(self.judged.decision(t))
        if key not in self._decisions:
            self._decisions[key] = self._combine(self.reader.decision(t),
                                                 self.judged.decision(t), True)
        return self._decisions[key]

    def position(self, t: int, monitor_states: np.ndarray) -> np.ndarray:
        r, j = np.divmod(np.asarray(monitor_states, np.int64), self._judged_states)
        i_r, i_j = self.reader.position(t, r), self.judged.position(t, j)
        return np.where((i_r >= 0) & (i_j >= 0), i_r * self._wide + i_j, -1)

    def state(self, t: int, positions: np.ndarray) -> np.ndarray:
        i_r, i_j = np.divmod(np.asarray(positions, np.int64), self._wide)
        return self.reader.state(t, i_r) * self._judged_states + self.judged.state(t, i_j)

    def reader_state(self, joint_states: np.ndarray) -> np.ndarray:
        """The reader's state of joint states ``r · M_j + j``."""
        return np.asarray(joint_states, np.int64) // self._judged_states

    def size(self, t: int) -> int:
        return self.reader.size(t) * self._wide


def monitor_layers(product, decisions: bool = True) -> MonitorLayers:
    """The layers of `product`'s monitor: its own ``monitor_layers`` where it has them (a
    compiled monitor's product, :class:`~stlverify.product.automaton.AutomatonProduct`, keeps
    its :class:`AutomatonLayers`), else :class:`CounterLayers` of a counter monitor's product."""
    own = getattr(product, "monitor_layers", None)
    if isinstance(own, MonitorLayers):
        return own
    return CounterLayers(product, decisions)
