"""What every task shares: goal placements, the perceived state handed to an arrangement planner, the ground
truth handed to a task judge, and the configuration fields of DESIGN.md that differ between tasks.

Frames: a perceived object `i` is known to the planners only through its completed cloud (world frame) and the
frame `TaskState.world_from_obj[i]` it is expressed in (identity by default, i.e. the cloud's own world
coordinates). A goal is the pose of that same frame at the goal, so `goal.world_from_obj @
inv(state.world_from_obj[i])` maps the current cloud onto its goal placement (with identity frames the goal
*is* that displacement, as in the reference code).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from gpp.transforms import np_invert


@dataclasses.dataclass(frozen=True)
class Goal:
    """One goal placement proposed by an arrangement planner.

    world_from_obj: (4, 4) float64, pose of object `object_index`'s frame at the goal (see module docstring).
    cost: task cost c of Eq. 6 (packing: resulting height in cm; 0 for canonical and bottles; blocks: rank).
    object_index: index into the completed clouds the planner was given.
    """

    world_from_obj: np.ndarray
    cost: float
    object_index: int

    def __post_init__(self) -> None:
        pose = np.asarray(self.world_from_obj, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"a goal pose is a finite (4, 4) matrix, got shape {pose.shape}")
        rotation = pose[:3, :3]
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
            raise ValueError("a goal pose's rotation must be orthonormal with determinant +1")
        if not np.isfinite(self.cost):
            raise ValueError(f"a goal cost must be finite, got {self.cost}")
        object.__setattr__(self, "world_from_obj", pose)
        object.__setattr__(self, "cost", float(self.cost))
        object.__setattr__(self, "object_index", int(self.object_index))

    def displacement(self, world_from_obj_current: np.ndarray) -> np.ndarray:
        """(4, 4) world-frame transform taking the object's current cloud to its goal placement."""
        return self.world_from_obj @ np_invert(np.asarray(world_from_obj_current, dtype=np.float64))


@dataclasses.dataclass(frozen=True)
class TaskState:
    """What an arrangement planner knows besides the clouds and obstacles, all optional.

    world_from_obj: (n, 4, 4) frames the n completed clouds are expressed in (default identities).
    gt_world_from_model: (m, 4, 4) ground-truth poses of the m simulated objects (oracles only: canonical).
    gt_model_centroids: (m, 3) centroids of those objects in their model frames [m], to match clouds to them.
    goal_filter: goal_filter(object_index, world_from_obj (C, 4, 4)) -> (C,) bool, which candidate goal poses
        to keep (e.g. "some sampled grasp reaches it", `gpp.tasks.reachability`); None keeps all.
    """

    world_from_obj: np.ndarray | None = None
    gt_world_from_model: np.ndarray | None = None
    gt_model_centroids: np.ndarray | None = None
    goal_filter: Callable[[int, np.ndarray], np.ndarray] | None = None

    def frame(self, index: int) -> np.ndarray:
        """(4, 4) frame of cloud `index` (identity when none was given)."""
        if self.world_from_obj is None:
            return np.eye(4)
        return np.asarray(self.world_from_obj[index], dtype=np.float64)

    def goal_from_displacement(self, index: int, displacement: np.ndarray, cost: float) -> Goal:
        """The goal of cloud `index` that a (4, 4) world-frame `displacement` of its cloud reaches."""
        return Goal(np.asarray(displacement, dtype=np.float64) @ self.frame(index), cost, index)

    def keep(self, index: int, world_from_obj: np.ndarray) -> np.ndarray:
        """(C,) bool: which of the (C, 4, 4) candidate goal poses of object `index` the goal filter keeps."""
        poses = np.asarray(world_from_obj, dtype=np.float64).reshape(-1, 4, 4)
        if self.goal_filter is None or len(poses) == 0:
            return np.ones(len(poses), dtype=bool)
        keep = np.asarray(self.goal_filter(index, poses), dtype=bool).reshape(-1)
        if keep.shape != (len(poses),):
            raise ValueError(f"goal_filter returned shape {keep.shape} for {len(poses)} poses")
        return keep


@dataclasses.dataclass(frozen=True)
class EpisodeTruth:
    """Ground truth a task judge reads at the end of an episode (or after any step).

    model_points: per object, (V_i, 3) points in its model frame [m] (mesh vertices or ground-truth cloud);
        the model frame has its origin at the bottom centre, z up (gpp.objects.model).
    world_from_model: (n, 4, 4) settled ground-truth poses.
    coaster_top_centres: (m, 3) world centres of the coasters' top faces [m] (bottles task).
    coaster_radii: (m,) coaster radii [m] (bottles task).
    """

    model_points: Sequence[np.ndarray]
    world_from_model: np.ndarray
    coaster_top_centres: np.ndarray | None = None
    coaster_radii: np.ndarray | None = None

    def __post_init__(self) -> None:
        poses = np.asarray(self.world_from_model, dtype=np.float64).reshape(-1, 4, 4)
        if len(self.model_points) != len(poses):
            raise ValueError(f"{len(self.model_points)} objects' points but {len(poses)} poses")
        object.__setattr__(self, "world_from_model", poses)

    def world_points(self, index: int) -> np.ndarray:
        """(V_i, 3) points of object `index` in the world frame [m]."""
        points = np.asarray(self.model_points[index], dtype=np.float64)
        pose = self.world_from_model[index]
        return points @ pose[:3, :3].T + pose[:3, 3]


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """Numbers of DESIGN.md that differ between tasks; every task's config extends this.

    Names follow DESIGN.md. The defaults are the reference values of the paper's main tasks, canonical and
    packing (reference code); each task's config declares only what differs (bottles and blocks most).
    """

    name: str = ""
    scene: str = ""  # scene layout name in gpp.sim.world (canonical / packing / bottles / blocks)
    n_objects: int = 0  # objects dropped into a scene
    object_set: str = "test1"  # default split or task object set
    segmentation_slots: int = 6  # BoNet instance slots K; reference code
    segmentation_threshold: float = 0.60  # points below this score are unlabeled; reference code
    mc_segmentation_threshold: float = 0.80  # MC resampling below this probability; reference (packing)
    beta: float = 0.006  # m, completion "correct point" distance; reference code
    cone_half_angle_deg: float = 12.0  # antipodal friction cone half-angle; reference code
    planner_iterations: int = 20  # Algorithm 1 sampling iterations N; reference code
    grasps_per_iteration: int = 500  # reference code
    temporary_places_per_iteration: int = 3  # reference code
    max_cycles: int = 1  # perception-action cycles (regrasp plans attempted) per episode

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of every field (for results files)."""
        return dataclasses.asdict(self)


class GoalPlanner(Protocol):
    """Arrangement planner: completed clouds (each (1024, 3), world) and obstacle points -> goals."""

    def __call__(
        self,
        completed_clouds: Sequence[np.ndarray],
        obstacles: np.ndarray,
        state: TaskState,
        rng: np.random.Generator,
        config: Any = None,
    ) -> list[Goal]: ...


@dataclasses.dataclass(frozen=True)
class Task:
    """A registered task: its config factory, arrangement planner and ground-truth judge.

    plan_goals(completed_clouds, obstacles, state, rng, config=None) -> list[Goal], sorted by cost.
    judge(truth: EpisodeTruth, config=None) -> dict of JSON-ready metrics, always with "task_success".
    """

    name: str
    default_config: Callable[[], TaskConfig]
    plan_goals: GoalPlanner
    judge: Callable[..., dict[str, Any]]


def check_clouds(completed_clouds: Sequence[np.ndarray]) -> list[np.ndarray]:
    """Validate planner input: each cloud (N, 3) finite with N >= 4 -> list of float64 arrays."""
    clouds = []
    for index, cloud in enumerate(completed_clouds):
        array = np.asarray(cloud, dtype=np.float64)
        if array.ndim != 2 or array.shape[1] != 3 or len(array) < 4 or not np.all(np.isfinite(array)):
            raise ValueError(
                f"completed cloud {index} must be a finite (N>=4, 3) array, got shape {array.shape}"
            )
        clouds.append(array)
    return clouds


def check_obstacles(obstacles: np.ndarray | None) -> np.ndarray:
    """Obstacle points (M, 3) world frame; None or empty -> (0, 3)."""
    if obstacles is None:
        return np.zeros((0, 3))
    array = np.asarray(obstacles, dtype=np.float64).reshape(-1, 3)
    return array[np.all(np.isfinite(array), axis=1)]


def filter_goals(goals: list[Goal], state: TaskState) -> list[Goal]:
    """The goals that `state.goal_filter` keeps (all when it is None), in order."""
    if state.goal_filter is None or not goals:
        return goals
    keep = {}
    for index in sorted({g.object_index for g in goals}):
        mine = [k for k, g in enumerate(goals) if g.object_index == index]
        flags = state.keep(index, np.stack([goals[k].world_from_obj for k in mine]))
        keep.update(zip(mine, flags, strict=True))
    return [g for k, g in enumerate(goals) if keep[k]]


def sort_goals(goals: list[Goal]) -> list[Goal]:
    """Goals by increasing cost; ties keep the planner's order (stable sort)."""
    return sorted(goals, key=lambda goal: goal.cost)
