"""Canonical placement: place any one of 5 objects at a fixed pose, identity rotation in the object's model
frame, resting on the table at gpp.frames.CANONICAL_GOAL_XY; goal cost 0; one attempt per episode.

The arrangement planner is the paper's oracle: it reads the ground-truth pose of the simulated object nearest
to each completed cloud (as the reference code does) and returns the transform that takes it to the goal.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from gpp.frames import CANONICAL_GOAL_XY, TABLE_Z
from gpp.tasks.base import EpisodeTruth, Goal, Task, TaskConfig, TaskState, check_clouds, filter_goals
from gpp.transforms import np_invert, np_pose


@dataclasses.dataclass(frozen=True)
class CanonicalConfig(TaskConfig):
    """Canonical task numbers (DESIGN.md unless noted; the rest are TaskConfig's defaults)."""

    name: str = "canonical"
    scene: str = "canonical"
    n_objects: int = 5  # reference code
    mc_segmentation_threshold: float = 0.75  # reference code (canonical)
    max_cycles: int = 1  # one attempt per episode; paper Sec. VI
    goal_xy: tuple[float, float] = CANONICAL_GOAL_XY  # m, world; reference code
    # Judge tolerances (ours; the paper reports only place execution for this task).
    goal_position_tolerance: float = 0.02  # m, xy distance of the model origin from the goal
    goal_height_tolerance: float = 0.01  # m, |z - table| of the model origin (resting on the table)
    goal_angle_tolerance_deg: float = 15.0  # rotation angle between the model frame and identity


def default_config() -> CanonicalConfig:
    """The reference configuration of the canonical task."""
    return CanonicalConfig()


def goal_world_from_model(config: CanonicalConfig | None = None) -> np.ndarray:
    """(4, 4) the canonical goal pose of any object's model frame: identity rotation, origin on the table."""
    config = config or default_config()
    return np_pose(np.eye(3), np.array([config.goal_xy[0], config.goal_xy[1], TABLE_Z]))


def match_clouds_to_objects(
    completed_clouds: Sequence[np.ndarray], gt_world_from_model: np.ndarray, gt_model_centroids: np.ndarray
) -> np.ndarray:
    """(n,) index of the ground-truth object with its centroid nearest each cloud's mean (reference code)."""
    poses = np.asarray(gt_world_from_model, dtype=np.float64).reshape(-1, 4, 4)
    centroids_model = np.asarray(gt_model_centroids, dtype=np.float64).reshape(-1, 3)
    if len(poses) != len(centroids_model) or len(poses) == 0:
        raise ValueError(
            f"need one model centroid per ground-truth pose, got {len(centroids_model)} and {len(poses)}"
        )
    centroids_world = np.einsum("nij,nj->ni", poses[:, :3, :3], centroids_model) + poses[:, :3, 3]
    means = np.array([np.mean(cloud, axis=0) for cloud in completed_clouds]).reshape(-1, 3)
    distances = np.linalg.norm(means[:, None, :] - centroids_world[None, :, :], axis=-1)
    return np.argmin(distances, axis=1)


def plan_goals(
    completed_clouds: Sequence[np.ndarray],
    obstacles: np.ndarray | None,
    state: TaskState,
    rng: np.random.Generator,
    config: CanonicalConfig | None = None,
) -> list[Goal]:
    """One goal per completed cloud: the transform taking its matched object to the canonical pose, cost 0.

    completed_clouds: n clouds (N_i, 3), world frame [m]. obstacles: unused (the goal area is kept clear).
    state: needs gt_world_from_model (m, 4, 4) and gt_model_centroids (m, 3) (the oracle's ground truth).
    Returns n goals in cloud order; goal i is `world_from_model_goal @ inv(world_from_model_gt[j]) @
    state.frame(i)` for the matched object j.
    """
    del obstacles, rng  # the oracle needs neither
    config = config or default_config()
    clouds = check_clouds(completed_clouds)
    if not clouds:
        return []
    if state.gt_world_from_model is None or state.gt_model_centroids is None:
        raise ValueError("the canonical oracle needs state.gt_world_from_model and state.gt_model_centroids")
    matches = match_clouds_to_objects(clouds, state.gt_world_from_model, state.gt_model_centroids)
    target = goal_world_from_model(config)
    poses = np.asarray(state.gt_world_from_model, dtype=np.float64).reshape(-1, 4, 4)
    goals = []
    for index, match in enumerate(matches):
        displacement = target @ np_invert(poses[match])
        goals.append(state.goal_from_displacement(index, displacement, 0.0))
    return filter_goals(goals, state)


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """Angle [deg] of a (3, 3) rotation (its distance from the identity)."""
    cos = (np.trace(rotation) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def judge(truth: EpisodeTruth, config: CanonicalConfig | None = None) -> dict[str, Any]:
    """Task success iff some object rests at the canonical pose within the config's tolerances.

    Reports, for the object whose model origin is nearest the goal: its index, xy and height errors [m], its
    rotation angle from identity and its tilt (model z from world z) [deg].
    """
    config = config or default_config()
    target = goal_world_from_model(config)
    poses = truth.world_from_model
    if len(poses) == 0:
        return {"task_success": False, "object_index": None}
    xy_errors = np.linalg.norm(poses[:, :2, 3] - target[:2, 3], axis=1)
    nearest = int(np.argmin(xy_errors))
    pose = poses[nearest]
    height_error = abs(float(pose[2, 3] - TABLE_Z))
    angle = rotation_angle_deg(pose[:3, :3])
    tilt = float(np.degrees(np.arccos(np.clip(pose[2, 2], -1.0, 1.0))))
    success = (
        xy_errors[nearest] <= config.goal_position_tolerance
        and height_error <= config.goal_height_tolerance
        and angle <= config.goal_angle_tolerance_deg
    )
    return {
        "task_success": bool(success),
        "object_index": nearest,
        "position_error_m": float(xy_errors[nearest]),
        "height_error_m": height_error,
        "angle_error_deg": angle,
        "tilt_deg": tilt,
    }


TASK = Task(name="canonical", default_config=default_config, plan_goals=plan_goals, judge=judge)
