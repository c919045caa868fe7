"""Regrasp planning (Section V, Algorithm 1): the regrasp graph, a true A*, and the sampling loop.

`plan_regrasp(objects, goals, obstacles, components, config, key)` plans; `default_components(cost)` wires
the real samplers, cost scorer, UR5 feasibility and motion planner (import it from
`gpp.planning.components`, it loads the robot and cost kernels). The search is `gpp.planning.astar.astar`.
"""

from gpp.planning.astar import RegraspGraph, SearchResult, exhaustive, first_plan, heuristic_table
from gpp.planning.regrasp import (
    Components,
    CostWeights,
    ObjectToPlan,
    PlanDiagnostics,
    PlannerConfig,
    PlanStep,
    RegraspPlan,
    plan_regrasp,
)

__all__ = [
    "Components",
    "CostWeights",
    "ObjectToPlan",
    "PlanDiagnostics",
    "PlanStep",
    "PlannerConfig",
    "RegraspGraph",
    "RegraspPlan",
    "SearchResult",
    "exhaustive",
    "first_plan",
    "heuristic_table",
    "plan_regrasp",
]
