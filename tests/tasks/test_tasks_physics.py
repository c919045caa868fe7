"""End to end with physics (slow): each task's planner on a settled scene with ground-truth clouds, the
chosen goal executed by teleporting the object there, the scene settled, and the task judged."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gpp.tasks import blocks, bottles, packing
from gpp.tasks.base import EpisodeTruth, TaskState

pytestmark = pytest.mark.slow


def _world_clouds(scene, gt, rng: np.random.Generator, poses: np.ndarray) -> list[np.ndarray]:
    clouds = []
    for (points, _), pose in zip(gt, poses, strict=True):
        sub = points[rng.choice(len(points), min(1024, len(points)), replace=False)]
        clouds.append(sub @ pose[:3, :3].T + pose[:3, 3])
    return clouds


def _run(task_module, scene, obstacles: np.ndarray | None, cycles: int, seed: int = 0):
    """Plan, teleport the best goal's object there, settle 1 s; final poses and per-cycle drifts [m]."""
    from gpp.sensor.ground_truth import ground_truth_cloud
    from gpp.sim.physics import simulate
    from gpp.sim.scenes import scene_world

    world, _ = scene_world(scene)
    rng = np.random.default_rng(seed)
    gt = [ground_truth_cloud(o) for o in scene.objects]
    poses = scene.world_from_obj.copy()
    drifts = []
    for _ in range(cycles):
        goals = task_module.plan_goals(_world_clouds(scene, gt, rng, poses), obstacles, TaskState(), rng)
        assert goals, "the planner found no goal"
        goal = goals[0]
        target = goal.world_from_obj @ poses[goal.object_index]
        poses[goal.object_index] = target
        qpos, _ = simulate(
            world.model, world.qpos_from_poses(poses)[None], np.zeros((1, world.model.nv)), 500
        )
        poses = world.poses_from_qpos(qpos[0])
        drifts.append(float(np.linalg.norm(poses[goal.object_index][:3, 3] - target[:3, 3])))
    return poses, drifts


def test_packing_goals_settle_in_the_box() -> None:
    from gpp.sim.scenes import make_scenes

    scene = make_scenes("packing", "test1", 1, seed=0)[0]
    poses, drifts = _run(packing, scene, None, cycles=6)
    truth = EpisodeTruth([np.asarray(o.mesh.vertices) for o in scene.objects], poses)
    verdict = packing.judge(truth)
    assert verdict["n_in_box"] == 6 and verdict["task_success"]
    assert np.median(drifts) < 0.005
    assert verdict["packing_height_m"] < 0.15  # below the rim


def test_bottles_goals_stand_on_the_coasters() -> None:
    from gpp.sim.scenes import make_scenes

    scene = make_scenes("bottles", "bottles", 1, seed=0)[0]
    coasters = [f for f in scene.fixtures if f.name.startswith("coaster")]
    obstacles = np.concatenate([trimesh.sample.sample_surface(f.mesh(), 800, seed=1)[0] for f in coasters])
    poses, drifts = _run(bottles, scene, obstacles, cycles=2)
    centres, radii = bottles.coasters_from_fixtures(scene.fixtures)
    truth = EpisodeTruth([np.asarray(o.mesh.vertices) for o in scene.objects], poses, centres, radii)
    assert bottles.judge(truth)["task_success"]
    assert max(drifts) < 0.01


def test_blocks_goals_make_an_ordered_row() -> None:
    from gpp.sim.scenes import make_scenes

    scene = make_scenes("blocks", "blocks", 1, seed=0)[0]
    poses, drifts = _run(blocks, scene, None, cycles=5)
    extents = np.array([o.mesh.extents for o in scene.objects])
    verdict = blocks.judge_row(extents, poses)
    assert verdict["n_in_row"] == 5
    assert verdict["task_success"], verdict
    assert max(drifts) < 0.01
