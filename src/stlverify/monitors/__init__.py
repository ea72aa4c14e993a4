"""What a policy must remember: the paper's flags, the exact monitor, the τ-MDP's histories.

And, for any bounded formula, the compiled monitor (:mod:`stlverify.monitors.compiled`).
"""

from stlverify.monitors.compiled import (
    CompiledMonitor,
    Verdict,
    all_label_classes,
    atom_truth,
    label_classes,
)
from stlverify.monitors.counter import DEFAULT_MEMORY_BUDGET, CounterMonitor, Track
from stlverify.monitors.exact import ExactMonitor
from stlverify.monitors.flags import FlagMonitor
from stlverify.monitors.history import HistoryMonitor, count_feasible_histories
from stlverify.monitors.joint import JointMonitor

__all__ = [
    "CounterMonitor",
    "Track",
    "FlagMonitor",
    "ExactMonitor",
    "JointMonitor",
    "HistoryMonitor",
    "count_feasible_histories",
    "DEFAULT_MEMORY_BUDGET",
    "CompiledMonitor",
    "Verdict",
    "atom_truth",
    "label_classes",
    "all_label_classes",
]
