"""Tasks of the paper: arrangement planners (completed clouds -> goal placements) and ground-truth judges.

`get_task(name)` returns a `Task` with its `default_config()`, `plan_goals(...)` and `judge(...)`; the task
names are also the scene layout names of gpp.sim.world.
"""

from __future__ import annotations

from gpp.errors import unknown_name
from gpp.tasks import blocks, bottles, canonical, packing
from gpp.tasks.base import EpisodeTruth, Goal, Task, TaskConfig, TaskState

TASKS: dict[str, Task] = {
    task.name: task for task in (canonical.TASK, packing.TASK, bottles.TASK, blocks.TASK)
}


def task_names() -> list[str]:
    """Registered task names, in the paper's order."""
    return list(TASKS)


def get_task(name: str) -> Task:
    """The registered task called `name`; an unknown name raises GppError listing the valid ones."""
    try:
        return TASKS[name]
    except KeyError:
        raise unknown_name("task", name, list(TASKS)) from None


__all__ = ["EpisodeTruth", "Goal", "Task", "TaskConfig", "TaskState", "TASKS", "get_task", "task_names"]
