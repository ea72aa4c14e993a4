"""Deterministic policies as action tables, tagged with the memory they read.

A policy for an STL objective reads the MDP state and some memory of the past: the exact
monitor (what Problem 1's optimum needs), the paper's flags (what Q-learning on the F-MDP
learns), or the τ-MDP's history. It is stationary — one action per product state — or
time-indexed, one table per step ``t = 0 … T − 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlverify.errors import PolicyError

__all__ = ["Policy", "MEMORIES"]

#: The memories a policy may read.
MEMORIES = ("exact", "flags", "tau", "automaton")


@dataclass(frozen=True, eq=False)
class Policy:
    """An action table over product states, stationary or indexed by time.

    Parameters
    ----------
    memory : {"exact", "flags", "tau", "automaton"}
        What the policy reads besides the MDP state: the exact monitor's state, the
        paper's flags (F-MDP states), the τ-MDP's history, or the state of the compiled
        monitor of any bounded formula (:class:`~stlverify.product.automaton.AutomatonProduct`).
    actions : ndarray of int
        ``"exact"``/``"flags"``/``"automaton"``: shape ``(S, M)`` (stationary) or
        ``(T, S, M)``, the action in product state ``(s, m)`` (at time t); ``"tau"``: shape ``(n,)`` or ``(T, n)`` over
        histories.

    Examples
    --------
    >>> import numpy as np
    >>> stay = Policy("flags", np.zeros((36, 2), dtype=int))
    >>> stay.stationary, stay.action(0, state=5, memory=1)
    (True, 0)
    """

    memory: str
    actions: np.ndarray

    def __post_init__(self) -> None:
        if self.memory not in MEMORIES:
            raise PolicyError(f"policy memory: expected one of {MEMORIES}, got {self.memory!r}")
        actions = np.asarray(self.actions)
        if actions.dtype.kind not in "iu":
            raise PolicyError(f"policy actions: expected integers, got dtype {actions.dtype}")
        if actions.size and (actions.min() < 0 or actions.max() > np.iinfo(np.int16).max):
            bad = actions[(actions < 0) | (actions > np.iinfo(np.int16).max)].ravel()[0]
            raise PolicyError(f"policy actions: action {bad} out of range 0..32767")
        # a read-only view: no copy of a large table, and the caller's array stays writable
        actions = actions.astype(np.int16, copy=False).view()
        actions.setflags(write=False)
        object.__setattr__(self, "actions", actions)

    @property
    def stationary(self) -> bool:
        """Whether the same table is used at every time step."""
        return self.actions.ndim == (1 if self.memory == "tau" else 2)

    def table(self, t: int) -> np.ndarray:
        """The action table used at time `t`."""
        return self.actions if self.stationary else self.actions[t]

    def action(self, t: int, state: int, memory: int | None = None) -> int:
        """The action at time `t` in MDP state `state` with memory state `memory`.

        For ``"tau"`` policies `state` is the history index and `memory` is unused.
        """
        if memory is None and self.memory != "tau":
            raise PolicyError(
                f"{self.memory} policy: action() needs memory=, the "
                f"{'flag' if self.memory == 'flags' else 'monitor'} state, besides state="
            )
        table = self.table(t)
        return int(table[state] if self.memory == "tau" else table[state, memory])

    def check(self, n_actions: int, shape: tuple[int, ...], horizon: int) -> None:
        """Raise :class:`PolicyError` unless the table fits a product of `shape` states.

        Parameters
        ----------
        n_actions : int
            Actions of the MDP; every entry must be in ``0 … n_actions − 1``.
        shape : tuple of int
            ``(S, M)`` or ``(n,)``, the product's states.
        horizon : int
            T; a time-indexed table needs at least T layers.
        """
        expected = shape if self.stationary else (horizon, *shape)
        actual = self.actions.shape if self.stationary else (
            min(self.actions.shape[0], horizon), *self.actions.shape[1:]
        )
        if actual != expected:
            layers = "" if self.stationary else f" (T = {horizon} time layers)"
            raise PolicyError(
                f"{self.memory} policy: expected an action table of shape {expected}{layers}, "
                f"got {self.actions.shape}"
            )
        if self.actions.size and (self.actions.min() < 0 or self.actions.max() >= n_actions):
            bad = self.actions[(self.actions < 0) | (self.actions >= n_actions)].ravel()[0]
            raise PolicyError(
                f"{self.memory} policy: action {bad} out of range 0..{n_actions - 1}"
            )
