"""Counter monitors: one saturating counter and one delay line of bits per sub-formula.

The paper's flags (Def. 1) and the exact monitor (docs/semantics.md, "Exact monitor") are both
of this kind. For a sub-formula ``φ_i = F[c,d] ϕ_i`` or ``G[c,d] ϕ_i`` the monitor keeps

- a counter ``k ∈ {0, …, h}`` summarising the states *before* the current one, exactly as the
  paper's flag with ``f_i = k / h``: on leaving σ, F: ``k' = h`` if σ ⊨ ϕ_i else
  ``max(k − 1, 0)``; G: ``k' = min(k + 1, h)`` if σ ⊨ ϕ_i else ``0`` (paper eq. (3) prints
  min and max the wrong way round);
- the current bit ``cur = (k > 0 or σ ⊨ ϕ_i)`` for F, ``(k = h and σ ⊨ ϕ_i)`` for G — whether
  ϕ_i held somewhere (F) or everywhere (G) on the last ``h + 1`` states;
- a delay line of the last ``D`` current bits, so that ``sat_i`` can be the bit of ``D`` steps
  ago (``D = 0``: ``sat_i = cur``).

A monitor state is the tuple of every sub-formula's (counter, delay line), numbered in mixed
radix. Everything works on whole arrays: :meth:`update` and :meth:`sat` return a table over
every label class and every monitor state at once.

Examples
--------
``F[0,2] ϕ`` remembers for two steps that ϕ held:

>>> import numpy as np
>>> from stlverify.stl.parse import parse
>>> from stlverify.stl.fragment import decompose
>>> monitor = CounterMonitor(decompose(parse("G[0,9] F[0,2] x > 0")), (Track("F", 2, 0),))
>>> labels = np.array([[True], [False], [False], [False]])
>>> states, sat = monitor.run(labels)
>>> states.tolist(), sat.tolist()
([0, 2, 1, 0], [True, True, True, False])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlverify.budget import DEFAULT_MEMORY_BUDGET as _DEFAULT_MEMORY_BUDGET
from stlverify.errors import SizeError
from stlverify.stl.fragment import Decomposition

__all__ = ["CounterMonitor", "Track", "DEFAULT_MEMORY_BUDGET"]

#: Default memory budget, in bytes, for anything a monitor or product would allocate (4 GiB).
DEFAULT_MEMORY_BUDGET = _DEFAULT_MEMORY_BUDGET


@dataclass(frozen=True)
class Track:
    """What a counter monitor keeps for one sub-formula.

    Parameters
    ----------
    operator : {"F", "G"}
        The sub-formula's operator.
    h : int
        Counter range ``0 … h``: the current bit covers the last ``h + 1`` states.
    delay : int
        Length ``D`` of the delay line: ``sat_i`` is the current bit of ``D`` steps ago.
    """

    operator: str
    h: int
    delay: int

    @property
    def size(self) -> int:
        """Number of (counter, delay line) values: ``(h + 1) · 2^D``."""
        return (self.h + 1) * 2**self.delay


class CounterMonitor:
    """A monitor made of one :class:`Track` per sub-formula of a decomposed formula.

    Subclasses choose the tracks: :class:`~stlverify.monitors.flags.FlagMonitor` (the
    paper's) and :class:`~stlverify.monitors.exact.ExactMonitor`.

    Parameters
    ----------
    decomposition : Decomposition
        The formula's layers (:func:`stlverify.stl.fragment.decompose`).
    tracks : sequence of Track
        One per sub-formula, in the decomposition's order.
    memory_budget : int, optional
        Bytes the monitor's tables may use; larger monitors raise :class:`SizeError`.

    Attributes
    ----------
    n_states : int
        Number of monitor states, the product of the tracks' sizes.
    initial : int
        The monitor state at t = 0: every counter and delay bit 0.
    """

    def __init__(
        self,
        decomposition: Decomposition,
        tracks: tuple[Track, ...],
        memory_budget: int = DEFAULT_MEMORY_BUDGET,
    ) -> None:
        self.decomposition = decomposition
        self.tracks = tuple(tracks)
        self.sizes = tuple(track.size for track in self.tracks)
        self.n_states = int(np.prod(self.sizes, dtype=object))
        # the per-state component table is the monitor's largest own allocation
        needed = self.n_states * len(self.tracks) * 8
        if needed > memory_budget:
            raise SizeError(f"a monitor with {self.n_states} states", needed, memory_budget)
        self.initial = 0
        self._components: np.ndarray | None = None

    @property
    def components(self) -> np.ndarray:
        """``components[m, i]``: the (counter, delay line) value of track i in monitor state m.

        Built on first use, so that a product too large for its budget is refused before
        the monitor's own table is allocated.
        """
        if self._components is None:
            self._components = np.stack(
                np.unravel_index(np.arange(self.n_states), self.sizes), axis=1
            ).astype(np.int64)
        return self._components

    @property
    def n_subformulas(self) -> int:
        """Number of sub-formulae, the length of a label."""
        return len(self.tracks)

    def counters(self) -> np.ndarray:
        """Counter of each track in each monitor state, shape ``(M, n)``."""
        h1 = np.array([track.h + 1 for track in self.tracks])
        return self.components % h1

    def _check_labels(self, labels: np.ndarray) -> np.ndarray:
        labels = np.asarray(labels, dtype=bool)
        if labels.ndim != 2 or labels.shape[1] != self.n_subformulas:
            raise ValueError(
                f"expected labels of shape (L, {self.n_subformulas}), got {labels.shape}"
            )
        return labels

    def _step(self, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Next monitor state and sat, each of shape ``(L, M)``."""
        labels = self._check_labels(labels)
        n_labels = labels.shape[0]
        next_components = np.empty((n_labels, self.n_states, self.n_subformulas), np.int64)
        bits = np.empty((self.n_subformulas, n_labels, self.n_states), bool)
        for i, track in enumerate(self.tracks):  # a loop over sub-formulae, not states
            value = self.components[:, i]
            k = (value % (track.h + 1))[None, :]
            line = (value // (track.h + 1))[None, :]
            holds = labels[:, i][:, None]
            if track.operator == "F":
                current = (k > 0) | holds
                k_next = np.where(holds, track.h, np.maximum(k - 1, 0))
            else:
                current = (k == track.h) & holds
                k_next = np.where(holds, np.minimum(k + 1, track.h), 0)
            if track.delay == 0:
                bits[i] = current
                line_next = np.zeros_like(line)
            else:
                bits[i] = ((line >> (track.delay - 1)) & 1).astype(bool)
                line_next = ((line << 1) | current) & (2**track.delay - 1)
            next_components[:, :, i] = k_next + (track.h + 1) * line_next
        next_state = np.ravel_multi_index(
            tuple(np.moveaxis(next_components, 2, 0)), self.sizes
        )
        sat = self.decomposition.combine(bits)
        return next_state, sat

    def update(self, labels: np.ndarray) -> np.ndarray:
        """Monitor state after leaving a state, for every label class and monitor state.

        Parameters
        ----------
        labels : array_like of bool, shape ``(L, n)``
            ``labels[l, i]``: whether states of class ``l`` satisfy ϕ_i.

        Returns
        -------
        numpy.ndarray of int64, shape ``(L, M)``
        """
        return self._step(labels)[0]

    def sat(self, labels: np.ndarray) -> np.ndarray:
        """Whether the window ending at the current state satisfies φ, per class and state.

        Parameters
        ----------
        labels : array_like of bool, shape ``(L, n)``

        Returns
        -------
        numpy.ndarray of bool, shape ``(L, M)``
        """
        return self._step(labels)[1]

    def run(self, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Monitor states and sat along one trajectory of labels (for tests and roll-outs).

        Parameters
        ----------
        labels : array_like of bool, shape ``(T + 1, n)``
            The label of each state of the trajectory ``s_0 … s_T``.

        Returns
        -------
        states : numpy.ndarray of int64, shape ``(T + 1,)``
            The monitor state at each time, ``states[0] == initial``.
        sat : numpy.ndarray of bool, shape ``(T + 1,)``
            ``sat`` at each time.
        """
        labels = self._check_labels(labels)
        classes, inverse = np.unique(labels, axis=0, return_inverse=True)
        next_state, sat = self._step(classes)
        states = np.empty(len(labels), np.int64)
        states[0] = self.initial
        for t in range(1, len(labels)):  # one trajectory: inherently sequential
            states[t] = next_state[inverse[t - 1], states[t - 1]]
        return states, sat[inverse.ravel(), states]

    def __repr__(self) -> str:
        tracks = ", ".join(f"{t.operator}(h={t.h}, delay={t.delay})" for t in self.tracks)
        return f"{type(self).__name__}({self.n_states} states: {tracks})"
