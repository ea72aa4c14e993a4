"""Models alone, no logic: finite MDPs, the paper's grid world, and model files.

Examples
--------
>>> from stlverify.mdp import GridWorld
>>> world = GridWorld(6, 6)
>>> world.n_states, world.n_actions
(36, 9)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.mdp.io import load_model, model_from_dict, model_to_dict, save_model
    from stlverify.mdp.model import MDP, ROW_SUM_TOLERANCE

# Imported on first use, so that a module of this package that needs no NumPy
# (stlverify.mdp.prism, which starts Storm's builder) is imported without it.
_WHERE = {"GridWorld": "gridworld", "load_model": "io", "model_from_dict": "io",
          "model_to_dict": "io", "save_model": "io", "MDP": "model",
          "ROW_SUM_TOLERANCE": "model"}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})

__all__ = [
    "MDP",
    "ROW_SUM_TOLERANCE",
    "GridWorld",
    "load_model",
    "model_from_dict",
    "model_to_dict",
    "save_model",
]
