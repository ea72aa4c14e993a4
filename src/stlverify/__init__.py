"""stlverify: verify and learn Signal Temporal Logic objectives on Markov decision processes.

The public names below are imported on first use, so ``import stlverify`` stays fast and a
command that only monitors a trace never loads the solvers.

Examples
--------
>>> import stlverify
>>> world = stlverify.GridWorld(6, 6)
>>> best = stlverify.max_satisfaction(world, "F[0,6] G[0,1] (x>4 & y>4)", world.cell_of(1.5, 1.5))
>>> round(best.probability, 6)
0.999887
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS = {
    "parse": "stlverify.stl.parse",
    "robustness": "stlverify.stl.semantics",
    "satisfies": "stlverify.stl.semantics",
    "MDP": "stlverify.mdp.model",
    "GridWorld": "stlverify.mdp.gridworld",
    "load_model": "stlverify.mdp.io",
    "load_prism": "stlverify.mdp.prism",
    "load_jani": "stlverify.mdp.prism",
    "FlagMDP": "stlverify.product",
    "TauMDP": "stlverify.product",
    "Policy": "stlverify.policy",
    "Memory": "stlverify.policy",
    "load_policy": "stlverify.policy_io",
    "save_policy": "stlverify.policy_io",
    "max_satisfaction": "stlverify.solve.backward",
    "min_satisfaction": "stlverify.solve.backward",
    "max_expected_reward": "stlverify.solve.backward",
    "satisfaction_probability": "stlverify.solve.backward",
    "q_learning": "stlverify.learn.qlearning",
    "rollout": "stlverify.learn.rollout",
    "check_bound": "stlverify.theorem",
    "Problem": "stlverify.problem",
    "StlVerifyError": "stlverify.errors",
    "ParseError": "stlverify.errors",
    "FormulaError": "stlverify.errors",
    "FragmentError": "stlverify.errors",
    "SignalError": "stlverify.errors",
    "ModelError": "stlverify.errors",
    "SizeError": "stlverify.errors",
    "BuildLimitError": "stlverify.errors",
    "OutputError": "stlverify.errors",
    "ArgumentError": "stlverify.errors",
    "UsageError": "stlverify.errors",
    "PolicyError": "stlverify.errors",
    "AgentError": "stlverify.errors",
    "LearningError": "stlverify.errors",
    "ScheduleError": "stlverify.errors",
    "RolloutError": "stlverify.errors",
    "LinearProgramError": "stlverify.errors",
    "LinearProgramSizeError": "stlverify.errors",
    "EnvError": "stlverify.errors",
    "PlotError": "stlverify.errors",
    "SweepError": "stlverify.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'stlverify' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
