"""Bottles planner: coasters as the lowest segments or obstacle clusters, bottom detection both ways up,
upright goals on the coasters; the success judge."""

import dataclasses

import numpy as np
import pytest
import trimesh
from _task_clouds import surface_points, transform

from gpp.frames import TABLE_Z
from gpp.tasks import bottles
from gpp.tasks.base import EpisodeTruth, TaskState
from gpp.tasks.placement import rotation_between, yaw_rotation
from gpp.transforms import np_pose

HEIGHT = 0.20  # body 0.15 + neck 0.05


def _bottle_model() -> np.ndarray:
    """(1024, 3) surface points of a bottle, model frame: bottom centre at the origin, z up its axis."""
    body = trimesh.creation.cylinder(radius=0.035, height=0.15, sections=32)
    body.apply_translation([0, 0, 0.075])
    neck = trimesh.creation.cylinder(radius=0.012, height=0.05, sections=32)
    neck.apply_translation([0, 0, 0.175])
    return np.concatenate([surface_points(body, 900, seed=1), surface_points(neck, 124, seed=2)])


def _coaster_cloud(centre_xy: tuple[float, float], radius: float = 0.05, height: float = 0.01) -> np.ndarray:
    disc = trimesh.creation.cylinder(radius=radius, height=height, sections=48)
    points = surface_points(disc, 400, seed=3) + np.array([*centre_xy, TABLE_Z + height / 2])
    return points[points[:, 2] > TABLE_Z + 0.001]  # the camera sees no underside


def _lying(
    model: np.ndarray, xy: tuple[float, float], yaw: float, upside: float
) -> tuple[np.ndarray, np.ndarray]:
    """A bottle lying on its side on the table; upside=+1 or -1 picks which way its axis points."""
    tip = rotation_between([0, 0, 1], [upside, 0, 0])
    pose = np_pose(yaw_rotation(yaw) @ tip, [xy[0], xy[1], TABLE_Z + 0.035])
    return transform(model, pose), pose


@pytest.mark.parametrize("upside", [1.0, -1.0])
def test_bottom_found_both_ways_up(upside: float) -> None:
    model = _bottle_model()
    for yaw in (0.0, 1.1, 2.5):
        cloud, pose = _lying(model, (0.4, 0.0), yaw, upside)
        axis, bottom = bottles.bottle_axis(cloud)
        assert axis @ pose[:3, 2] > 0.99
        assert np.linalg.norm(bottom - pose[:3, 3]) < 0.005
    upright = model + np.array([0.35, 0.1, TABLE_Z])
    axis, bottom = bottles.bottle_axis(upright)
    assert axis[2] > 0.99 and np.linalg.norm(bottom - [0.35, 0.1, TABLE_Z]) < 0.005
    flipped = transform(
        model, np_pose(rotation_between([0, 0, 1], [0, 0, -1]), [0.35, 0.1, TABLE_Z + HEIGHT])
    )
    axis, bottom = bottles.bottle_axis(flipped)
    assert axis[2] < -0.99 and np.linalg.norm(bottom - [0.35, 0.1, TABLE_Z + HEIGHT]) < 0.005


def test_thick_end_slabs_survive_a_flared_neck_tip() -> None:
    """A completion-like cloud whose neck ends in a few wide stray points: the reference's 5 mm slabs take
    the neck for the wider end and swap the ends; slabs of a quarter of the length do not."""
    rng = np.random.default_rng(0)
    angles = rng.uniform(0, 2 * np.pi, 40)
    flare = np.stack([0.045 * np.cos(angles), 0.045 * np.sin(angles), rng.uniform(0.197, 0.2, 40)], axis=1)
    model = np.concatenate([_bottle_model(), flare])
    upright = model + np.array([0.35, 0.1, TABLE_Z])
    reference = dataclasses.replace(bottles.default_config(), end_fraction=0.0)
    assert bottles.bottle_axis(upright, reference)[0][2] < -0.99  # swapped by the thin slabs
    axis, bottom = bottles.bottle_axis(upright)
    assert axis[2] > 0.99 and np.linalg.norm(bottom - [0.35, 0.1, TABLE_Z]) < 0.005


def _check_upright_on(goal, cloud: np.ndarray, coaster: np.ndarray, model: np.ndarray) -> None:
    moved = transform(cloud, goal.world_from_obj)
    top = coaster[:, 2].max()
    assert moved[:, 2].min() == pytest.approx(top, abs=0.003)  # bottom on the coaster top
    centre = 0.5 * (coaster[:, :2].min(axis=0) + coaster[:, :2].max(axis=0))
    base = moved[moved[:, 2] < top + 0.01]
    assert np.linalg.norm(base[:, :2].mean(axis=0) - centre) < 0.004
    assert moved[:, 2].max() - top == pytest.approx(HEIGHT, abs=0.003)  # upright, neck up


def test_goals_on_coaster_segments(rng: np.random.Generator) -> None:
    model = _bottle_model()
    b0, _ = _lying(model, (0.33, -0.1), 0.3, 1.0)
    b1, _ = _lying(model, (0.45, 0.12), 2.0, -1.0)
    near, far = _coaster_cloud((0.33, 0.08)), _coaster_cloud((0.45, -0.12))
    goals = bottles.plan_goals([b0, near, b1, far], None, TaskState(), rng)
    assert len(goals) == 2 * 2 * 30
    assert {g.object_index for g in goals} == {0, 2}
    assert all(g.cost == 0.0 for g in goals)
    # The coaster farthest from the robot base is filled first.
    clouds = {0: b0, 2: b1}
    for goal in goals[:60]:
        _check_upright_on(goal, clouds[goal.object_index], far, model)
    for goal in goals[60:]:
        _check_upright_on(goal, clouds[goal.object_index], near, model)
    yaws = {round(float(np.arctan2(g.world_from_obj[1, 0], g.world_from_obj[0, 0])), 6) for g in goals[:30]}
    assert len(yaws) == 30


def test_coasters_from_obstacles_and_placed_bottles(rng: np.random.Generator) -> None:
    model = _bottle_model()
    free, _ = _lying(model, (0.33, -0.1), 0.3, 1.0)
    coaster_a, coaster_b = _coaster_cloud((0.33, 0.08)), _coaster_cloud((0.45, -0.12))
    goals = bottles.plan_goals([free], np.concatenate([coaster_a, coaster_b]), TaskState(), rng)
    assert len(goals) == 60 and {g.object_index for g in goals} == {0}
    # A lying bottle among the obstacles is no coaster (its cluster is too tall).
    other, _ = _lying(model, (0.45, 0.16), 0.0, 1.0)  # x from 0.45 to 0.65, clear of both coasters
    goals = bottles.plan_goals([free], np.concatenate([coaster_a, other, coaster_b]), TaskState(), rng)
    assert len(goals) == 60
    # A bottle already standing on coaster b: only coaster a remains, for the free bottle only.
    standing = model + np.array([0.45, -0.12, coaster_b[:, 2].max()])
    goals = bottles.plan_goals([standing, free], np.concatenate([coaster_a, coaster_b]), TaskState(), rng)
    assert len(goals) == 30 and {g.object_index for g in goals} == {1}
    for goal in goals:
        _check_upright_on(goal, free, coaster_a, model)


def test_no_coasters_no_goals(rng: np.random.Generator) -> None:
    free, _ = _lying(_bottle_model(), (0.33, -0.1), 0.3, 1.0)
    assert bottles.plan_goals([free], None, TaskState(), rng) == []


def test_judge_bottles() -> None:
    points = [_bottle_model()] * 2
    centres = np.array([[0.35, 0.1, TABLE_Z + 0.01], [0.42, -0.1, TABLE_Z + 0.015]])
    radii = np.array([0.045, 0.05])
    on = [np_pose(yaw_rotation(0.4), centres[0] + [0.01, 0.0, 0.0]), np_pose(np.eye(3), centres[1])]
    truth = EpisodeTruth(points, np.stack(on), centres, radii)
    verdict = bottles.judge(truth)
    assert {k: verdict[k] for k in ("task_success", "n_placed_correctly", "bottle_placed")} == {
        "task_success": True,
        "n_placed_correctly": 2,
        "bottle_placed": [True, True],
    }
    assert verdict["bottle_tilt_deg"] == [0.0, 0.0]
    assert verdict["bottle_coaster_offset_m"] == pytest.approx([0.01, 0.0], abs=1e-4)
    upside_down = np_pose(rotation_between([0, 0, 1], [0, 0, -1]), centres[1])
    verdict = bottles.judge(dataclasses.replace(truth, world_from_model=np.stack([on[0], upside_down])))
    assert verdict["bottle_placed"] == [True, False] and verdict["bottle_tilt_deg"][1] == pytest.approx(180.0)
    tilted = np_pose(rotation_between([0, 0, 1], [np.sin(0.44), 0, np.cos(0.44)]), centres[1])  # 25 deg
    assert bottles.judge(dataclasses.replace(truth, world_from_model=np.stack([on[0], tilted])))[
        "bottle_placed"
    ] == [True, False]
    high = np_pose(np.eye(3), centres[1] + [0.0, 0.0, 0.03])
    off = np_pose(np.eye(3), centres[1] + [0.06, 0.0, 0.0])
    for bad in (high, off):
        verdict = bottles.judge(dataclasses.replace(truth, world_from_model=np.stack([on[0], bad])))
        assert not verdict["task_success"] and verdict["n_placed_correctly"] == 1
    # Both bottles on one coaster: it counts once.
    verdict = bottles.judge(dataclasses.replace(truth, world_from_model=np.stack([on[0], on[0]])))
    assert verdict["n_placed_correctly"] == 1 and not verdict["task_success"]


def test_coasters_from_scene_fixtures() -> None:
    from gpp.sim.world import sample_coasters

    fixtures = sample_coasters(np.random.default_rng(1), 2)
    centres, radii = bottles.coasters_from_fixtures(fixtures)
    assert centres.shape == (2, 3) and radii.shape == (2,)
    for centre, radius, fixture in zip(centres, radii, fixtures, strict=True):
        assert radius == fixture.size[0] and 0.04 <= radius <= 0.06
        assert centre[2] == pytest.approx(TABLE_Z + 2 * fixture.size[1])  # the coaster's top face
