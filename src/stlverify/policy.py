"""Deterministic policies as action tables, tagged with the memory they read.

A policy for an STL objective reads the MDP state and some memory of the past: the exact
monitor (what Problem 1's optimum needs), the paper's flags (what Q-learning on the F-MDP
learns), or the τ-MDP's history. It is stationary — one action per product state — or
time-indexed, one table per step ``t = 0 … T − 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from stlverify.errors import PolicyError

__all__ = ["Memory", "Policy", "MEMORIES", "check_enabled", "first_enabled_table"]


class Memory(StrEnum):
    """What a policy or a learner reads besides the MDP state: one vocabulary everywhere.

    A member equals its value as a string (``Memory.FLAGS == "flags"``), so code and files
    that spell memories as strings keep working. The command line and the sweep journals
    spell the F-MDP ``fmdp`` (``--on fmdp|tau``); :meth:`parse` accepts both spellings and
    :attr:`product_name` gives that one back.

    Examples
    --------
    >>> Memory.parse("fmdp") is Memory.FLAGS, Memory.parse("tau"), Memory("exact")
    (True, 'tau', 'exact')
    >>> Memory.FLAGS.product_name, Memory.FLAGS.label
    ('fmdp', 'F-MDP')
    """

    #: The exact monitor of Problem 1 (docs/semantics.md, "Exact monitor").
    EXACT = "exact"
    #: The paper's flags: F-MDP states (docs/semantics.md, "Flags (F-MDP)").
    FLAGS = "flags"
    #: The τ-MDP's history of the last τ states (docs/semantics.md, "τ-MDP").
    TAU = "tau"
    #: The compiled monitor of any bounded formula (docs/semantics.md, "Beyond the fragment").
    AUTOMATON = "automaton"

    def __repr__(self) -> str:
        # shown as the string it equals, so that results print as they did before the enum
        return repr(self.value)

    @classmethod
    def parse(cls, value: object, what: str = "memory", error: type = PolicyError) -> Memory:
        """`value` as a member: a member, its value, or the product spelling ``"fmdp"``."""
        if isinstance(value, cls):
            return value
        if isinstance(value, str):
            if value == "fmdp":
                return Memory.FLAGS
            try:
                return cls(value)
            except ValueError:
                pass
        expected = ", ".join(repr(m.value) for m in cls) + " (or 'fmdp' for 'flags')"
        raise error(f"{what}: expected one of {expected}, got {value!r}")

    @property
    def product_name(self) -> str:
        """The product's name on the command line and in sweep journals: fmdp, tau, exact."""
        return "fmdp" if self is Memory.FLAGS else self.value

    @property
    def label(self) -> str:
        """How tables and figures name it: ``F-MDP``, ``τ-MDP``, ``exact monitor``."""
        return {"exact": "exact monitor", "flags": "F-MDP", "tau": "τ-MDP",
                "automaton": "compiled monitor"}[self.value]

#: The memories a policy may read (the values of :class:`Memory`).
MEMORIES = tuple(member.value for member in Memory)


@dataclass(frozen=True, eq=False)
class Policy:
    """An action table over product states, stationary or indexed by time.

    Parameters
    ----------
    memory : Memory or {"exact", "flags", "tau", "automaton"}
        What the policy reads besides the MDP state: the exact monitor's state, the
        paper's flags (F-MDP states), the τ-MDP's history, or the state of the compiled
        monitor of any bounded formula
        (:class:`~stlverify.product.automaton.AutomatonProduct`). Stored as a :class:`Memory`.
    actions : ndarray of int
        ``"exact"``/``"flags"``/``"automaton"``: shape ``(S, M)`` (stationary) or
        ``(T, S, M)``, the action in product state ``(s, m)`` (at time t); ``"tau"``: shape
        ``(n,)`` or ``(T, n)`` over histories.

    Examples
    --------
    >>> import numpy as np
    >>> stay = Policy("flags", np.zeros((36, 2), dtype=int))
    >>> stay.stationary, stay.action(0, state=5, memory=1)
    (True, 0)
    """

    memory: Memory
    actions: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "memory", Memory.parse(self.memory, "policy memory"))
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


def check_enabled(
    mdp: Any, t: int, states: np.ndarray, chosen: np.ndarray, memory: str = "exact"
) -> None:
    """Raise :class:`PolicyError` if a policy chooses, at time t, an action a state lacks.

    Parameters
    ----------
    mdp : stlverify.mdp.MDP
    t : int
        The time step, for the message.
    states : ndarray of int
        MDP states reached at t.
    chosen : ndarray of int
        The action the policy takes in each.
    memory : str
        The policy's memory, for the message.

    Raises
    ------
    PolicyError
        Naming the first ``(t, state, action)`` whose action is not enabled
        (docs/semantics.md, "Enabled actions").
    """
    if mdp.all_enabled or len(states) == 0:
        return
    offered = mdp.enabled[states, chosen]
    if not offered.all():
        i = int(np.argmin(offered))
        s, a = int(states[i]), int(chosen[i])
        raise PolicyError(
            f"{memory} policy: at t = {t} in state {s} it takes action {mdp.actions[a]!r}, "
            f"which is not enabled there; expected one of "
            f"{', '.join(repr(mdp.actions[b]) for b in np.flatnonzero(mdp.enabled[s]))}"
        )


def first_enabled_table(mdp: Any, horizon: int, n_memory: int) -> np.ndarray:
    """A ``(T, S, M)`` int16 action table holding each MDP state's first enabled action.

    What the solvers start their policy tables from, so that an entry they do not compute
    (a state not reached, or decided) never names a disabled action.

    Examples
    --------
    >>> from stlverify.mdp.model import MDP
    >>> mdp = MDP([[[0.0, 0.0], [0.0, 1.0]], [[1.0, 0.0], [1.0, 0.0]]], {})
    >>> first_enabled_table(mdp, 1, 2).tolist()
    [[[1, 1], [0, 0]]]
    """
    first = mdp.first_enabled
    table = np.empty((horizon, mdp.n_states, n_memory), np.int16)
    table[...] = first[None, :, None]
    return table
