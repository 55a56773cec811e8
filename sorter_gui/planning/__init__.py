"""Pick-order planning: the paper's NN-seeded genetic algorithm and beyond (no Qt)."""

from sorter_gui.planning.ga import GenerationStats
from sorter_gui.planning.planner import METHODS, PlanResult, plan
from sorter_gui.planning.problem import InstanceError, PlanItem, PlanProblem

__all__ = [
    "METHODS",
    "GenerationStats",
    "InstanceError",
    "PlanItem",
    "PlanProblem",
    "PlanResult",
    "plan",
]
