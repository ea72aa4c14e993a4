"""Exact answers with the model known: backward induction and linear programming."""

from stlverify.solve.backward import (
    evaluate_satisfaction,
    max_expected_reward,
    max_satisfaction,
    min_satisfaction,
    satisfaction_probability,
    solve_reward,
    solve_satisfaction,
)
from stlverify.solve.objective import RewardResult, SatisfactionResult

__all__ = [
    "SatisfactionResult",
    "RewardResult",
    "max_satisfaction",
    "min_satisfaction",
    "max_expected_reward",
    "satisfaction_probability",
    "solve_satisfaction",
    "solve_reward",
    "evaluate_satisfaction",
]
