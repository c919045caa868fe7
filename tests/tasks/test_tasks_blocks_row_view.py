"""Blocks row view: the sensor's second view sees a block already in the row, and the planner puts the next
block after it (both as the episode loop feeds it: the other views' points as obstacles, or as a segment)."""

import numpy as np
import pytest
from _task_clouds import surface_points, transform

from gpp.frames import TABLE_Z
from gpp.objects.generators import generate
from gpp.sensor.camera import camera_views, render_clouds
from gpp.sim.scenes import Scene
from gpp.tasks import blocks
from gpp.tasks.base import TaskState
from gpp.tasks.placement import rotation_between, yaw_rotation
from gpp.transforms import np_pose

CONFIG = blocks.default_config()


def _standing_pose(mesh_vertices: np.ndarray, y_low: float) -> np.ndarray:
    """Pose of a block in the row: longest model axis vertical, centred on the row's x, -y face at y_low."""
    axis = int(np.argmax(np.ptp(mesh_vertices, axis=0)))
    turn = rotation_between(np.eye(3)[axis], [0.0, 0.0, 1.0])
    turned = mesh_vertices @ turn.T
    centre_x = 0.5 * (turned[:, 0].min() + turned[:, 0].max())
    shift = [CONFIG.row_start[0] - centre_x, y_low - turned[:, 1].min(), TABLE_Z - turned[:, 2].min()]
    return np_pose(turn, shift)


@pytest.fixture(scope="module")
def scene() -> Scene:
    """Block 0 standing at the row's start; blocks 1 and 2 lying in the workspace."""
    objects = tuple(generate("block", index) for index in (1000, 1001, 1002))
    poses = np.stack(
        [
            _standing_pose(np.asarray(objects[0].mesh.vertices), CONFIG.row_start[1]),
            np_pose(yaw_rotation(0.4), [0.36, -0.08, TABLE_Z]),
            np_pose(yaw_rotation(-1.1), [0.42, 0.08, TABLE_Z]),
        ]
    )
    return Scene("blocks", objects, poses, seed=0)


def _world_vertices(scene: Scene, index: int, displacement: np.ndarray | None = None) -> np.ndarray:
    pose = scene.world_from_obj[index] if displacement is None else displacement @ scene.world_from_obj[index]
    return transform(np.asarray(scene.objects[index].mesh.vertices), pose)


def _completed(scene: Scene, index: int) -> np.ndarray:
    """Stand-in for a completed cloud: 1024 surface samples of the object, world frame."""
    return transform(surface_points(scene.objects[index].mesh, 1024, seed=index), scene.world_from_obj[index])


def _next_block_starts(scene: Scene, goals: list, scene_index: list[int]) -> np.ndarray:
    """For every goal, the lowest y [m] of its block's true mesh moved to the goal (cloud k is object
    scene_index[k])."""
    assert goals
    moved = [_world_vertices(scene, scene_index[g.object_index], g.world_from_obj) for g in goals]
    return np.array([vertices[:, 1].min() for vertices in moved])


def test_second_view_sees_the_row(scene: Scene) -> None:
    assert len(camera_views("blocks")) == 2
    (cloud,) = render_clouds([scene])
    workspace, row = cloud.view == 0, cloud.view == 1
    assert not np.any(cloud.ids[workspace] == 0)  # the workspace view cannot see the row
    seen = cloud.points[row & (cloud.ids == 0)]
    assert len(seen) > 100 and np.all(cloud.ids[row] == 0)  # only the placed block is over the row
    placed = _world_vertices(scene, 0)
    assert np.all((seen >= placed.min(axis=0) - 1e-3) & (seen <= placed.max(axis=0) + 1e-3))
    # Its +y face (where the row continues) faces the camera: the row's end is seen to the millimetre.
    assert seen[:, 1].max() == pytest.approx(placed[:, 1].max(), abs=1e-3)


def test_next_goal_clears_the_block_in_the_row(scene: Scene, rng: np.random.Generator) -> None:
    (cloud,) = render_clouds([scene])
    first = cloud.view == 0
    placed_end = _world_vertices(scene, 0)[:, 1].max()
    clouds = [_completed(scene, 1), _completed(scene, 2)]

    # Full perception: the workspace view is segmented, the row view's points are obstacles (episode loop).
    goals = blocks.plan_goals(clouds, cloud.points[~first], TaskState(), rng)
    starts = _next_block_starts(scene, goals, [1, 2])
    assert np.all(starts == pytest.approx(placed_end + CONFIG.row_gap, abs=1e-3))

    # Ground-truth segmentation: the row view's segment of block 0 is a cloud in the row, so it gets no goal.
    row_segment = cloud.points[~first & (cloud.ids == 0)]
    goals = blocks.plan_goals([row_segment, *clouds], None, TaskState(), rng)
    assert goals and 0 not in {g.object_index for g in goals}
    starts = _next_block_starts(scene, goals, [0, 1, 2])
    assert np.all(starts == pytest.approx(placed_end + CONFIG.row_gap, abs=1e-3))

    # Without the row view (the workspace view alone) the next block would be planned into the placed one.
    goals = blocks.plan_goals(clouds, cloud.points[first], TaskState(), rng)
    assert np.all(_next_block_starts(scene, goals, [1, 2]) < placed_end - 0.01)
