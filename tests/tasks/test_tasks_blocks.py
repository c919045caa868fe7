"""Blocks planner: longest edge up, in a row at the next slot, cost = rank by longest edge; the row judge."""

import numpy as np
import pytest
import trimesh
from _task_clouds import surface_points, transform

from gpp.frames import TABLE_Z
from gpp.tasks import blocks
from gpp.tasks.base import TaskState
from gpp.tasks.placement import rotation_between, yaw_rotation
from gpp.transforms import np_pose

CONFIG = blocks.default_config()
SIZES = [(0.03, 0.05, 0.02), (0.06, 0.03, 0.025), (0.035, 0.02, 0.04)]  # longest 0.05, 0.06, 0.04


def _clouds() -> list[np.ndarray]:
    clouds = []
    for i, size in enumerate(SIZES):
        points = surface_points(trimesh.creation.box(extents=size), 600, seed=i)
        pose = np_pose(yaw_rotation(0.5 + i), [0.32 + 0.06 * i, -0.1 + 0.1 * i, TABLE_Z + size[2] / 2])
        clouds.append(transform(points, pose))
    return clouds


def test_goals_stand_blocks_on_their_longest_edge_at_the_row_start(rng: np.random.Generator) -> None:
    clouds = _clouds()
    goals = blocks.plan_goals(clouds, None, TaskState(), rng)
    assert len(goals) == 3 * 8
    assert [g.object_index for g in goals[:8]] == [1] * 8  # the longest block first, cost 0
    assert [g.cost for g in goals] == [0.0] * 8 + [1.0] * 8 + [2.0] * 8
    assert {g.object_index for g in goals[8:16]} == {0}
    for goal in goals:
        moved = transform(clouds[goal.object_index], goal.world_from_obj)
        longest = max(SIZES[goal.object_index])
        assert np.ptp(moved[:, 2]) == pytest.approx(longest, abs=0.002)
        assert moved[:, 2].min() == pytest.approx(TABLE_Z, abs=1e-9)
        assert moved[:, 1].min() == pytest.approx(CONFIG.row_start[1], abs=1e-9)
        centre_x = 0.5 * (moved[:, 0].min() + moved[:, 0].max())
        assert centre_x == pytest.approx(CONFIG.row_start[0], abs=0.002)
    ups = {tuple(np.round(g.world_from_obj[:3, :3] @ g.world_from_obj[:3, :3].T[:, 2], 6)) for g in goals[:8]}
    assert len(ups) == 1  # all rotations are proper
    assert len({tuple(np.round(g.world_from_obj[:3, :3].ravel(), 3)) for g in goals[:8]}) == 8


def test_next_slot_after_the_row(rng: np.random.Generator) -> None:
    clouds = _clouds()
    standing = surface_points(trimesh.creation.box(extents=(0.03, 0.03, 0.07)), 500) + np.array(
        [CONFIG.row_start[0], CONFIG.row_start[1] + 0.015, TABLE_Z + 0.035]
    )
    goals = blocks.plan_goals([standing, *clouds], None, TaskState(), rng)
    assert 0 not in {g.object_index for g in goals}  # in the row already
    row_end = standing[:, 1].max()
    for goal in goals:
        moved = transform(clouds[goal.object_index - 1], goal.world_from_obj)
        assert moved[:, 1].min() == pytest.approx(row_end + CONFIG.row_gap, abs=1e-9)
    # The row can also come only from obstacle points (e.g. a second view of the row).
    goals = blocks.plan_goals(clouds, standing, TaskState(), rng)
    moved = transform(clouds[goals[0].object_index], goals[0].world_from_obj)
    assert moved[:, 1].min() == pytest.approx(row_end + CONFIG.row_gap, abs=1e-9)


def _row_pose(size: tuple[float, float, float], longest_up: bool, y: float) -> np.ndarray:
    axis = int(np.argmax(size))
    turn = rotation_between(np.eye(3)[axis], [0, 0, 1]) if longest_up else np.eye(3)
    up_extent = size[axis] if longest_up else size[2]
    # Model origin at the bottom centre; after the turn the model's bottom may be a side face.
    centre = np.array([CONFIG.row_start[0], y, TABLE_Z + up_extent / 2])
    return np_pose(turn, centre - turn @ np.array([0.0, 0.0, size[2] / 2]))


def test_judge_row_order_and_orientation() -> None:
    extents = np.array([SIZES[1], SIZES[0], SIZES[2]])  # longest 0.06, 0.05, 0.04: tallest to shortest
    good = np.stack([_row_pose(s, True, -0.18 + 0.05 * k) for k, s in enumerate(extents)])
    verdict = blocks.judge_row(extents, good)
    assert verdict["task_success"] and verdict["order_correct"] == [True] * 3
    assert verdict["longest_end_up"] == [True] * 3 and verdict["row_order"] == [0, 1, 2]
    swapped = good.copy()
    swapped[[0, 1], :3, 3] = swapped[[1, 0], :3, 3] + np.array([[0, 0, 0.005], [0, 0, -0.005]])
    verdict = blocks.judge_row(extents, swapped)
    assert verdict["row_order"] == [1, 0, 2] and verdict["order_correct"] == [True, False, True]
    assert not verdict["task_success"]
    lying = good.copy()
    lying[2, :3, :3] = rotation_between([1, 0, 0], [0, 0, 1])  # the 3.5 cm edge up, not the 4 cm one
    verdict = blocks.judge_row(extents, lying)
    assert verdict["longest_end_up"] == [True, True, False] and not verdict["task_success"]
    away = good.copy()
    away[1, 0, 3] = 0.40  # still in the workspace
    verdict = blocks.judge_row(extents, away)
    assert verdict["n_in_row"] == 2 and not verdict["task_success"]


def test_goal_filter_applies(rng: np.random.Generator) -> None:
    state = TaskState(goal_filter=lambda index, poses: np.full(len(poses), index != 1))
    goals = blocks.plan_goals(_clouds(), None, state, rng)
    assert {g.object_index for g in goals} == {0, 2}
    assert [g.cost for g in goals] == [1.0] * 8 + [2.0] * 8  # ranks are over all unplaced blocks
