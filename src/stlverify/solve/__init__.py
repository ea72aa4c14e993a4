"""Exact answers with the model known: backward induction and linear programming."""

from stlverify.solve.backward import (
    evaluate_probability,
    evaluate_satisfaction,
    max_expected_reward,
    max_probability,
    max_satisfaction,
    min_probability,
    min_satisfaction,
    probability_of_policy,
    satisfaction,
    satisfaction_probability,
    solve_probability,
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
    "satisfaction",
    "max_probability",
    "min_probability",
    "solve_probability",
    "evaluate_probability",
    "probability_of_policy",
]
