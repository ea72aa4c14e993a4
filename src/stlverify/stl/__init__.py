"""The logic alone: STL formulas, their text form, semantics and the paper's fragment."""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    **dict.fromkeys(
        ["Formula", "Predicate", "Proposition", "Constant", "Not", "And", "Or", "Implies",
         "Eventually", "Always", "Until", "horizon"],
        "stlverify.stl.ast",
    ),
    "parse": "stlverify.stl.parse",
    "parse_property": "stlverify.stl.storm_property",
    **dict.fromkeys(
        ["robustness", "robustness_trace", "satisfies", "satisfaction_trace",
         "evaluate_state_formula", "check_signal"],
        "stlverify.stl.semantics",
    ),
    **dict.fromkeys(["decompose", "is_aligned", "is_state_formula"], "stlverify.stl.fragment"),
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'stlverify.stl' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
