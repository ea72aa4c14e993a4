"""The paper's case studies (§5) as data: specification, initial cell, parameters, reported value.

Examples
--------
>>> [study.name for study in CASE_STUDIES]
['case study 1', 'case study 2, h = 2', 'case study 2, h = 4', 'case study 2, h = 5']
>>> CASE_STUDIES[0].spec
'F[0,6] G[0,1] (x>4 & y>4)'
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from stlverify.sweep.runs import Run

__all__ = [
    "CaseStudy",
    "CASE_STUDIES",
    "REGION_A",
    "REGION_B",
    "GOAL",
    "patrol_spec",
    "BETA",
    "GAMMA",
    "LEARNING_RATE_BASE",
    "TUNED_LEARNING_RATE",
    "TUNED_EPSILON",
    "figure_2b_runs",
]

#: Case study 1's goal region: the top-right 2 × 2 cells.
GOAL = "x>4 & y>4"
#: Case study 2's regions A and B (paper eq. 13).
REGION_A = "x>1 & x<2 & y>3 & y<4"
REGION_B = "x>2 & x<3 & y>2 & y<3"


def patrol_spec(h: int) -> str:
    """Case study 2: ``G[0,12] (F[0,h] A & F[0,h] B)``."""
    return f"G[0,12] (F[0,{h}] ({REGION_A}) & F[0,{h}] ({REGION_B}))"


@dataclass(frozen=True)
class CaseStudy:
    """One of the paper's experiments.

    Attributes
    ----------
    name : str
    spec : str
        The STL formula Φ.
    initial_point : (float, float)
        The start, a point inside the initial cell of the 6 × 6 grid. The paper prints it for
        case study 1, (1.5, 1.5); for case study 2 it does not, so it is a parameter, by
        default the same cell.
    episodes : int
        Q-learning episodes (paper: 2000 and 10 000).
    paper_value : float
        The satisfaction probability the paper reports for its learned policy (500 roll-outs).
    regions : dict of str to str
        Named state formulas to draw.
    """

    name: str
    spec: str
    initial_point: tuple[float, float]
    episodes: int
    paper_value: float
    regions: dict[str, str]
    h: int | None = None


CASE_STUDIES = (
    CaseStudy("case study 1", "F[0,6] G[0,1] (x>4 & y>4)", (1.5, 1.5), 2000, 0.996,
              {"goal": GOAL}),
    CaseStudy("case study 2, h = 2", patrol_spec(2), (1.5, 1.5), 10_000, 0.6794,
              {"A": REGION_A, "B": REGION_B}, h=2),
    CaseStudy("case study 2, h = 4", patrol_spec(4), (1.5, 1.5), 10_000, 0.8237,
              {"A": REGION_A, "B": REGION_B}, h=4),
    CaseStudy("case study 2, h = 5", patrol_spec(5), (1.5, 1.5), 10_000, 0.8432,
              {"A": REGION_A, "B": REGION_B}, h=5),
)

#: The paper's Q-learning parameters (§5): β, γ and α_k = 0.95^k.
BETA = 50.0
GAMMA = 0.9999
LEARNING_RATE_BASE = 0.95
#: A second learning configuration beside the paper's. With the paper's α_k = 0.95^k per
#: episode the learning rate is below 1e-4 after 200 episodes, and the exact numbers show the
#: greedy policy learns almost nothing; a constant rate with exploration decaying from 1 to
#: 0.05 over the episodes (same β, γ and episodes) reaches the optimum or near it.
TUNED_LEARNING_RATE = 0.1
#: The tuned exploration rate, falling linearly from the first value to the second.
TUNED_EPSILON = (1.0, 0.05)


def figure_2b_runs(runs: int = 75, episodes: int = 10_000, first_seed: int = 0) -> list[Run]:
    """The paper's Fig. 2b: case study 2 with h = 2 (τ = 3), F-MDP and τ-MDP, the tuned schedule.

    β = 50 and γ = 0.9999 as in the paper; α = 0.1 and ε falling linearly from 1 to 0.05
    (:data:`TUNED_LEARNING_RATE`, :data:`TUNED_EPSILON`); start in the cell of (1.5, 1.5) of
    the 6 × 6 grid; seeds ``first_seed … first_seed + runs − 1`` for each memory; 75 runs of
    10 000 episodes each as in the paper by default. The runs are
    :class:`stlverify.sweep.Run` objects, for :func:`stlverify.sweep.run_sweep`.

    Raises
    ------
    SweepError
        For a count or seed that is not a positive (non-negative) integer.

    Examples
    --------
    >>> runs = figure_2b_runs(runs=3, episodes=500)
    >>> [(run.memory, run.seed) for run in runs]
    [('fmdp', 0), ('fmdp', 1), ('fmdp', 2), ('tau', 0), ('tau', 1), ('tau', 2)]
    >>> runs[0].case, runs[0].beta, runs[0].gamma, runs[0].initial
    ('case study 2, h = 2', 50.0, 0.9999, 7)
    """
    from stlverify.learn.schedules import Constant, Linear
    from stlverify.mdp.gridworld import GridWorld
    from stlverify.sweep.runs import PAPER_MEMORIES, integer_argument, plan

    study = CASE_STUDIES[1]
    runs = integer_argument(runs, "runs", 1)
    first_seed = integer_argument(first_seed, "first_seed", 0)
    grid = (6, 6)
    return plan(
        case=study.name,
        spec=study.spec,
        grid=grid,
        initial=int(GridWorld(*grid).cell_of(*study.initial_point)),
        memory=PAPER_MEMORIES,
        episodes=episodes,
        beta=BETA,
        gamma=GAMMA,
        learning_rate=Constant(TUNED_LEARNING_RATE),
        epsilon=Linear(*TUNED_EPSILON),
        seed=range(first_seed, first_seed + runs),
    )
