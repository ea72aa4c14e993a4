"""Two counter monitors run side by side: the memory a policy reads and the exact judge.

A policy learned on the F-MDP reads the paper's flags; whether a trajectory satisfies Φ is
decided by the exact monitor. When the formula is aligned the two coincide; otherwise the
policy is evaluated on MDP × flags × exact monitor (docs/semantics.md, "Flags (F-MDP)"), which
is this monitor.
"""

from __future__ import annotations

import numpy as np

from stlverify.monitors.counter import CounterMonitor

__all__ = ["JointMonitor"]


class JointMonitor:
    """The pair (`reader`, `judge`) of two monitors of one formula; ``sat`` is the judge's.

    Monitor state ``m = m_reader · M_judge + m_judge``.

    Parameters
    ----------
    reader : CounterMonitor
        The monitor a policy reads, e.g. :class:`~stlverify.monitors.flags.FlagMonitor`.
    judge : CounterMonitor
        The monitor that decides satisfaction, normally
        :class:`~stlverify.monitors.exact.ExactMonitor`.

    Examples
    --------
    >>> from stlverify.stl.parse import parse
    >>> from stlverify.monitors import ExactMonitor, FlagMonitor
    >>> spec = parse("F[0,5] (F[1,3] x > 1 & G[0,2] y > 1)")
    >>> joint = JointMonitor(FlagMonitor(spec), ExactMonitor(spec))
    >>> joint.n_states, joint.reader_state(np.array([17, 18]))
    (216, array([0, 1]))
    """

    is_exact = True

    def __init__(self, reader: CounterMonitor, judge: CounterMonitor) -> None:
        if reader.n_subformulas != judge.n_subformulas:
            raise ValueError("JointMonitor: the two monitors must read the same sub-formulae")
        self.reader = reader
        self.judge = judge
        self.decomposition = judge.decomposition
        self.n_subformulas = judge.n_subformulas
        self.n_states = reader.n_states * judge.n_states
        self.initial = reader.initial * judge.n_states + judge.initial

    def reader_state(self, state: np.ndarray) -> np.ndarray:
        """The reader's component of joint monitor states."""
        return np.asarray(state) // self.judge.n_states

    def update(self, labels: np.ndarray) -> np.ndarray:
        """Next joint state for every label class and joint state, shape ``(L, M_r · M_j)``."""
        first = self.reader.update(labels)
        second = self.judge.update(labels)
        return (first[:, :, None] * self.judge.n_states + second[:, None, :]).reshape(
            len(first), -1
        )

    def sat(self, labels: np.ndarray) -> np.ndarray:
        """The judge's verdict for every label class and joint state, shape ``(L, M_r · M_j)``."""
        verdict = self.judge.sat(labels)
        return np.broadcast_to(
            verdict[:, None, :], (len(verdict), self.reader.n_states, self.judge.n_states)
        ).reshape(len(verdict), -1)

    def __repr__(self) -> str:
        return f"JointMonitor({self.reader!r}, {self.judge!r})"
