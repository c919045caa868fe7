"""Canonical oracle: the goal takes the matched object to identity rotation on the table at the goal xy."""

import numpy as np
import pytest
import trimesh
from _task_clouds import surface_points, transform

from gpp.frames import CANONICAL_GOAL_XY, TABLE_Z
from gpp.tasks import canonical
from gpp.tasks.base import EpisodeTruth, TaskState
from gpp.tasks.placement import yaw_rotation
from gpp.transforms import np_pose, np_random_rotation


def _model_box(extents: tuple[float, float, float]) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation([0.0, 0.0, extents[2] / 2])  # model frame: origin at the bottom centre
    return mesh


def test_goal_pose_is_canonical(rng: np.random.Generator) -> None:
    meshes = [_model_box((0.04, 0.06, 0.10)), _model_box((0.08, 0.03, 0.05))]
    poses = np.stack(
        [np_pose(np_random_rotation(rng), [0.35, -0.1, 0.0]), np_pose(yaw_rotation(0.7), [0.42, 0.1, -0.08])]
    )
    model_clouds = [surface_points(m, 600, seed=i) for i, m in enumerate(meshes)]
    clouds = [transform(c, p) for c, p in zip(model_clouds, poses, strict=True)]
    state = TaskState(gt_world_from_model=poses, gt_model_centroids=np.array([m.centroid for m in meshes]))
    # Clouds in the opposite order from the ground truth: matching must pair them by position.
    goals = canonical.plan_goals(clouds[::-1], None, state, rng)
    assert [g.object_index for g in goals] == [0, 1] and all(g.cost == 0.0 for g in goals)
    for goal, model_cloud in zip(goals, model_clouds[::-1], strict=True):
        cloud = transform(model_cloud, poses[[1, 0][goal.object_index]])
        expected = model_cloud + np.array([*CANONICAL_GOAL_XY, TABLE_Z])
        np.testing.assert_allclose(transform(cloud, goal.world_from_obj), expected, atol=1e-9)


def test_goal_respects_cloud_frames(rng: np.random.Generator) -> None:
    mesh = _model_box((0.05, 0.05, 0.08))
    world_from_model = np_pose(np_random_rotation(rng), [0.4, 0.0, 0.0])
    model_cloud = surface_points(mesh, 300)
    world_cloud = transform(model_cloud, world_from_model)
    frame = np_pose(np_random_rotation(rng), [0.3, 0.1, 0.2])  # the frame the perceived cloud is expressed in
    state = TaskState(
        world_from_obj=frame[None],
        gt_world_from_model=world_from_model[None],
        gt_model_centroids=mesh.centroid[None],
    )
    (goal,) = canonical.plan_goals([world_cloud], None, state, rng)
    moved = transform(world_cloud, goal.displacement(frame))
    np.testing.assert_allclose(moved, model_cloud + np.array([*CANONICAL_GOAL_XY, TABLE_Z]), atol=1e-9)


def test_oracle_needs_ground_truth(rng: np.random.Generator) -> None:
    with pytest.raises(ValueError, match="gt_world_from_model"):
        canonical.plan_goals([np.zeros((10, 3)) + np.arange(10)[:, None] * 0.01], None, TaskState(), rng)


def test_judge_canonical() -> None:
    points = [surface_points(_model_box((0.04, 0.04, 0.04)), 100)]
    at_goal = np_pose(
        yaw_rotation(np.deg2rad(5.0)), [CANONICAL_GOAL_XY[0] + 0.005, CANONICAL_GOAL_XY[1], TABLE_Z]
    )
    verdict = canonical.judge(EpisodeTruth(points, at_goal[None]))
    assert verdict["task_success"] and verdict["angle_error_deg"] == pytest.approx(5.0)
    turned = at_goal @ np_pose(yaw_rotation(np.deg2rad(30.0)), [0.0, 0.0, 0.0])
    assert not canonical.judge(EpisodeTruth(points, turned[None]))["task_success"]
    far = at_goal.copy()
    far[0, 3] += 0.05
    assert not canonical.judge(EpisodeTruth(points, far[None]))["task_success"]
