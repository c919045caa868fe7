"""Blocks (supplement): arrange 5 blocks in a row ordered tallest to shortest by their longest edge, each with
its longest edge up.

The arrangement planner fits an oriented bounding box to each completed cloud, stands it on one end of its
longest axis (2 choices) with one of 4 right-angle yaws (8 goals per block, as the reference code), and puts
it at the next slot of the row: the row starts at `row_start` and grows along +y, each block touching the one
before it. The goal cost is the block's rank by longest edge among the blocks not yet placed (0 = longest),
so that the tallest remaining block is placed next.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import trimesh

from gpp.frames import TABLE_Z
from gpp.tasks.base import (
    EpisodeTruth,
    Goal,
    Task,
    TaskConfig,
    TaskState,
    check_clouds,
    check_obstacles,
    filter_goals,
    sort_goals,
)
from gpp.tasks.placement import yaw_rotation
from gpp.transforms import np_pose


@dataclasses.dataclass(frozen=True)
class BlocksConfig(TaskConfig):
    """Blocks task numbers (DESIGN.md / reference code unless noted)."""

    name: str = "blocks"
    scene: str = "blocks"
    n_objects: int = 5  # reference code
    object_set: str = "blocks"
    segmentation_slots: int = 5  # one slot per block; reference code
    segmentation_threshold: float = 0.80  # reference code
    mc_segmentation_threshold: float = 0.80  # not in DESIGN.md: the packing value
    beta: float = 0.005  # m; reference code
    cone_half_angle_deg: float = 5.0  # reference code
    planner_iterations: int = 30  # reference code
    grasps_per_iteration: int = 100  # reference code
    temporary_places_per_iteration: int = 1  # reference code
    max_cycles: int = 5  # one cycle per block; reference code
    row_x_range: tuple[float, float] = (-0.48, -0.30)  # m, world x of the row area; reference code
    row_start: tuple[float, float] = (-0.39, -0.18)  # m, world x, y where the row begins; reference code
    row_gap: float = 0.002  # m, clearance between neighbouring blocks (ours; the reference code uses 0)
    # Judge: a block is in the row iff its centre lies in the row area (x range above, any y).


def default_config() -> BlocksConfig:
    """The reference configuration of the blocks task."""
    return BlocksConfig()


def block_frame(cloud: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Oriented bounding box of a block cloud: world_from_box (4, 4) (axes sorted by decreasing extent, centre
    at the box centre) and extents (3,) [m], longest first."""
    to_box, extents = trimesh.bounds.oriented_bounds(np.asarray(cloud, dtype=np.float64))
    world_from_box = np.linalg.inv(to_box)
    order = np.argsort(-extents)
    rotation = world_from_box[:3, :3][:, order]
    if np.linalg.det(rotation) < 0:
        rotation[:, 2] = -rotation[:, 2]
    return np_pose(rotation, world_from_box[:3, 3]), np.asarray(extents)[order]


def row_points(obstacles: np.ndarray, config: BlocksConfig) -> np.ndarray:
    """Obstacle points (M, 3) world that belong to the row: inside its x range, above the table by 5 mm."""
    points = check_obstacles(obstacles)
    x_low, x_high = config.row_x_range
    keep = (points[:, 0] >= x_low) & (points[:, 0] <= x_high) & (points[:, 2] > TABLE_Z + 0.005)
    return points[keep]


def in_row(points: np.ndarray, config: BlocksConfig) -> bool:
    """Whether a (N, 3) cloud's mean lies in the row area."""
    x = float(np.mean(np.asarray(points)[:, 0]))
    return config.row_x_range[0] <= x <= config.row_x_range[1]


def plan_goals(
    completed_clouds: Sequence[np.ndarray],
    obstacles: np.ndarray | None,
    state: TaskState,
    rng: np.random.Generator,
    config: BlocksConfig | None = None,
) -> list[Goal]:
    """8 goals per block not yet in the row (longest axis up, either end, 4 yaws), at the row's next slot.

    completed_clouds: block clouds (N_i, 3), world [m]; those already in the row area are placed: they get no
    goal and, with the obstacle points in the row area, mark where the row ends. Cost: rank by longest edge
    among the unplaced blocks (0 = longest). Sorted by cost.
    """
    del rng  # the goal set is deterministic
    config = config or default_config()
    clouds = check_clouds(completed_clouds)
    placed = [cloud for cloud in clouds if in_row(cloud, config)]
    row = (
        np.concatenate([row_points(obstacles, config), *placed]) if placed else row_points(obstacles, config)
    )
    row_end_y = float(row[:, 1].max()) + config.row_gap if len(row) else config.row_start[1]
    unplaced = [i for i, cloud in enumerate(clouds) if not in_row(cloud, config)]
    frames = {i: block_frame(clouds[i]) for i in unplaced}
    longest = np.array([frames[i][1][0] for i in unplaced])
    ranks = np.argsort(np.argsort(-longest, kind="stable"), kind="stable")
    goals = []
    for rank, i in zip(ranks, unplaced, strict=True):
        world_from_box, _ = frames[i]
        box_from_world = np.linalg.inv(world_from_box)
        for up_sign in (1.0, -1.0):
            # Box axes (longest, second, third) -> world (z, x, y) with the longest along +-z.
            up = np.array([[0.0, 0.0, up_sign], [1.0, 0.0, 0.0], [0.0, up_sign, 0.0]]).T
            for quarter in range(4):
                rotation = yaw_rotation(0.5 * np.pi * quarter) @ up
                moved = (clouds[i] - world_from_box[:3, 3]) @ (rotation @ box_from_world[:3, :3]).T
                target = np.array(
                    [config.row_start[0], row_end_y - moved[:, 1].min(), TABLE_Z - moved[:, 2].min()]
                )
                turn = rotation @ box_from_world[:3, :3]
                displacement = np_pose(turn, target - turn @ world_from_box[:3, 3])
                goals.append(state.goal_from_displacement(i, displacement, float(rank)))
    return sort_goals(filter_goals(goals, state))


def judge_row(
    extents: np.ndarray, world_from_model: np.ndarray, config: BlocksConfig | None = None
) -> dict[str, Any]:
    """Order and orientation of the blocks in the row, on the ground truth.

    extents: (n, 3) each block's model-frame box extents [m]; world_from_model: (n, 4, 4) settled poses.
    Blocks whose centre lies in the row area are taken in row order (+y); `order_correct[k]` says block k's
    longest edge is no longer than the previous one's (true for the first), `longest_end_up[k]` that its
    longest edge is the model axis closest to vertical (the reference code's criteria). Task success iff all
    n blocks are in the row and both hold for every one.
    """
    config = config or default_config()
    extents = np.asarray(extents, dtype=np.float64).reshape(-1, 3)
    poses = np.asarray(world_from_model, dtype=np.float64).reshape(-1, 4, 4)
    # Model frame: origin at the bottom centre, so the block's centre is half its height up the model z axis.
    centres = (
        np.einsum("nij,nj->ni", poses[:, :3, :3], 0.5 * extents * np.array([0.0, 0.0, 1.0])) + poses[:, :3, 3]
    )
    x_low, x_high = config.row_x_range
    members = np.flatnonzero((centres[:, 0] >= x_low) & (centres[:, 0] <= x_high))
    members = members[np.argsort(centres[members, 1])]
    order_correct, longest_end_up = [], []
    previous = np.inf
    for k in members:
        longest_axis = int(np.argmax(extents[k]))
        up_axis = int(np.argmax(np.abs(poses[k][2, :3])))
        order_correct.append(bool(previous >= extents[k][longest_axis]))
        longest_end_up.append(longest_axis == up_axis)
        previous = extents[k][longest_axis]
    success = len(members) == len(extents) and all(order_correct) and all(longest_end_up)
    return {
        "task_success": bool(success and len(extents) > 0),
        "n_in_row": int(len(members)),
        "row_order": [int(k) for k in members],
        "order_correct": order_correct,
        "longest_end_up": longest_end_up,
    }


def judge(truth: EpisodeTruth, config: BlocksConfig | None = None) -> dict[str, Any]:
    """`judge_row` with each block's extents taken from its model points' bounding box."""
    extents = np.array([np.ptp(np.asarray(points), axis=0) for points in truth.model_points]).reshape(-1, 3)
    return judge_row(extents, truth.world_from_model, config)


TASK = Task(name="blocks", default_config=default_config, plan_goals=plan_goals, judge=judge)
