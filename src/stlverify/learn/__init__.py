"""Model-free learning: tabular Q-learning on the F-MDP, the τ-MDP or MDP × compiled monitor,
schedules, roll-outs."""

from stlverify.learn.qlearning import LearningError, QLearningResult, greedy_policy, q_learning
from stlverify.learn.qlearning import q_learning_automaton
from stlverify.learn.schedules import (
    Constant,
    Exponential,
    Linear,
    Power,
    Schedule,
    ScheduleError,
    as_schedule,
)

__all__ = [
    "q_learning",
    "q_learning_automaton",
    "QLearningResult",
    "greedy_policy",
    "LearningError",
    "Schedule",
    "ScheduleError",
    "Constant",
    "Exponential",
    "Power",
    "Linear",
    "as_schedule",
]

try:
    from stlverify.learn.rollout import RolloutResult, rollout
except ModuleNotFoundError as error:  # written concurrently; only its absence is tolerated
    if error.name != "stlverify.learn.rollout":
        raise
else:
    __all__ += ["rollout", "RolloutResult"]
