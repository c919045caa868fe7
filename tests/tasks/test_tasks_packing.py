"""Packing planner: goals inside the box, lowered onto what is there, sorted by packing height; the judges."""

import dataclasses

import numpy as np
import pytest
import trimesh
from _task_clouds import surface_points, transform

from gpp.tasks import packing
from gpp.tasks.base import EpisodeTruth, TaskState
from gpp.tasks.placement import yaw_rotation
from gpp.transforms import np_pose, np_random_rotation

CONFIG = dataclasses.replace(packing.default_config(), candidates_per_object=24, lookahead=False)


def _clouds(rng: np.random.Generator, count: int = 3) -> list[np.ndarray]:
    sizes = [(0.05, 0.08, 0.03), (0.04, 0.04, 0.10), (0.06, 0.05, 0.05), (0.03, 0.09, 0.04)]
    clouds = []
    for i in range(count):
        points = surface_points(trimesh.creation.box(extents=sizes[i % len(sizes)]), 512, seed=i)
        clouds.append(points @ np_random_rotation(rng).T + np.array([0.38, -0.12 + 0.08 * i, -0.03]))
    return clouds


def _goal_clouds(goals, clouds):
    return [transform(clouds[g.object_index], g.world_from_obj) for g in goals]


def test_goals_inside_empty_box_on_its_floor(rng: np.random.Generator) -> None:
    clouds = _clouds(rng)
    goals = packing.plan_goals(clouds, None, TaskState(), rng, CONFIG)
    assert len(goals) == 3 * CONFIG.goals_per_object
    assert {g.object_index for g in goals} == {0, 1, 2}
    lower, upper = packing.box_bounds(CONFIG)
    for goal, moved in zip(goals, _goal_clouds(goals, clouds), strict=True):
        assert np.all(moved[:, :2] >= lower + CONFIG.wall_margin - 1e-9)
        assert np.all(moved[:, :2] <= upper - CONFIG.wall_margin + 1e-9)
        assert moved[:, 2].min() == pytest.approx(CONFIG.box_floor_z, abs=1e-9)
        # Without lookahead the cost is the height of this placement alone, in cm.
        assert goal.cost == pytest.approx(100 * (moved[:, 2].max() - CONFIG.box_floor_z), abs=1e-6)
        # A rigid displacement: distances between points are kept.
        original = clouds[goal.object_index]
        assert np.linalg.norm(moved[0] - moved[1]) == pytest.approx(np.linalg.norm(original[0] - original[1]))
    costs = [g.cost for g in goals]
    assert costs == sorted(costs)
    # The flattest orientation of the 3 cm thick box is the best placement for it.
    assert min(g.cost for g in goals if g.object_index == 0) == pytest.approx(3.0, abs=0.1)


def test_goals_lowered_onto_contents(rng: np.random.Generator) -> None:
    # A 6 cm slab fills the half of the box with x below the centre; goals must rest on it, not in it.
    lower, upper = packing.box_bounds(CONFIG)
    xs, ys = np.meshgrid(
        np.arange(lower[0] + 0.002, CONFIG.box_xy[0], 0.004), np.arange(lower[1] + 0.002, upper[1], 0.004)
    )
    slab_top = CONFIG.box_floor_z + 0.06
    contents = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, slab_top)], axis=1)
    clouds = _clouds(rng, 2)
    goals = packing.plan_goals(
        clouds, contents, TaskState(), rng, dataclasses.replace(CONFIG, goals_per_object=24)
    )
    over_slab = 0
    slab_edge = xs.max()
    for goal, moved in zip(goals, _goal_clouds(goals, clouds), strict=True):
        in_slab_region = moved[:, 0] <= slab_edge
        # Nothing sinks into the slab, and each goal rests on the floor or on the slab.
        assert np.all(moved[in_slab_region, 2] >= slab_top - 1e-9)
        lowest = moved[:, 2].min()
        on_floor = np.isclose(lowest, CONFIG.box_floor_z, atol=1e-9)
        assert on_floor or np.any(np.isclose(moved[:, 2], slab_top, atol=1e-9))
        if not on_floor:
            over_slab += 1
            assert goal.cost >= 100 * 0.06 - 1e-6  # the slab is already 6 cm high
            # It rests on the slab only where it reaches over it (within the heightmap's one-cell dilation).
            assert moved[:, 0].min() <= slab_edge + 2 * CONFIG.heightmap_cell
    assert 0 < over_slab < len(goals)
    # The cheapest goals avoid the slab.
    first = _goal_clouds(goals[:1], clouds)[0]
    assert first[:, 0].min() >= CONFIG.box_xy[0] - 2 * CONFIG.heightmap_cell


def test_packed_clouds_get_no_goals_and_count_as_contents(rng: np.random.Generator) -> None:
    clouds = _clouds(rng, 2)
    inside = surface_points(trimesh.creation.box(extents=(0.30, 0.30, 0.04)), 2000) + np.array(
        [*CONFIG.box_xy, CONFIG.box_floor_z + 0.02]
    )
    goals = packing.plan_goals([clouds[0], inside, clouds[1]], None, TaskState(), rng, CONFIG)
    assert {g.object_index for g in goals} == {0, 2}
    assert all(g.cost >= 4.0 - 1e-6 for g in goals)


def test_lookahead_costs_bound_the_next_height_and_are_seeded(rng: np.random.Generator) -> None:
    clouds = _clouds(rng, 3)
    config = dataclasses.replace(CONFIG, lookahead=True, candidates_per_object=8, rollout_samples=4)
    first = packing.plan_goals(clouds, None, TaskState(), np.random.default_rng(3), config)
    again = packing.plan_goals(clouds, None, TaskState(), np.random.default_rng(3), config)
    assert [g.cost for g in first] == [g.cost for g in again]
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a.world_from_obj, b.world_from_obj)
    for goal, moved in zip(first, _goal_clouds(first, clouds), strict=True):
        assert goal.cost >= 100 * (moved[:, 2].max() - config.box_floor_z) - 1e-6


def test_max_goals_caps_the_list(rng: np.random.Generator) -> None:
    clouds = _clouds(rng, 4)
    goals = packing.plan_goals(clouds, None, TaskState(), rng, dataclasses.replace(CONFIG, max_goals=7))
    assert len(goals) == 7


def test_judge_packing_height_and_membership() -> None:
    cube = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    cube.apply_translation([0, 0, 0.025])
    points = [np.asarray(cube.vertices)] * 3
    floor = CONFIG.box_floor_z
    poses = np.stack(
        [
            np_pose(np.eye(3), [CONFIG.box_xy[0] - 0.05, 0.0, floor]),  # on the floor
            np_pose(np.eye(3), [CONFIG.box_xy[0] - 0.05, 0.0, floor + 0.05]),  # stacked on the first
            np_pose(yaw_rotation(0.3), [0.40, 0.0, -0.08]),  # still on the table outside the box
        ]
    )
    truth = EpisodeTruth(points, poses)
    verdict = packing.judge(truth, CONFIG)
    assert verdict["in_box"] == [True, True, False] and verdict["n_in_box"] == 2
    assert verdict["packing_height_m"] == pytest.approx(0.10)
    assert not verdict["task_success"]
    assert packing.packing_height(EpisodeTruth(points[:1], poses[2:])) == 0.0


def test_goal_filter_keeps_only_reachable_placements(rng: np.random.Generator) -> None:
    from gpp.tasks.reachability import grasp_reachability_filter

    clouds = _clouds(rng, 2)
    hands = {0: np.tile(np.eye(4), (3, 1, 1)), 1: np.zeros((0, 4, 4))}  # object 1 has no grasp

    def feasible(obj_from_hand: np.ndarray, world_from_obj: np.ndarray) -> np.ndarray:
        # A stand-in for the robot: only the half of the box nearer the robot (larger x) is reachable.
        reach = world_from_obj[:, 0, 3] > CONFIG.box_xy[0]
        return np.broadcast_to(reach, (len(obj_from_hand), len(world_from_obj)))

    state = TaskState(goal_filter=grasp_reachability_filter(hands, feasible))
    goals = packing.plan_goals(clouds, None, state, rng, CONFIG)
    assert goals and {g.object_index for g in goals} == {0}
    assert all(g.world_from_obj[0, 3] > CONFIG.box_xy[0] for g in goals)


def test_wall_points_are_not_contents(rng: np.random.Generator) -> None:
    # The sensor sees the inner faces of the walls; points a hair inside must not raise the border cells.
    lower, upper = packing.box_bounds(CONFIG)
    zs = np.linspace(CONFIG.box_floor_z, CONFIG.box_floor_z + 0.15, 30)
    along = np.linspace(lower[0], upper[0], 60)
    inset = 1e-5
    walls = []
    for z in zs:
        walls += [[x, lower[1] + inset, z] for x in along] + [[x, upper[1] - inset, z] for x in along]
        walls += [[lower[0] + inset, y, z] for y in along] + [[upper[0] - inset, y, z] for y in along]
    clouds = _clouds(rng, 2)
    config = dataclasses.replace(CONFIG, goals_per_object=24)
    goals = packing.plan_goals(clouds, np.array(walls), TaskState(), rng, config)
    near_wall = 0
    for moved in _goal_clouds(goals, clouds):
        assert moved[:, 2].min() == pytest.approx(CONFIG.box_floor_z, abs=1e-9)  # on the floor, not the rim
        near_wall += bool(np.min(np.concatenate([moved[:, :2] - lower, upper - moved[:, :2]])) < 0.01)
    assert near_wall > 0  # some goals were within the border cells the wall points would have raised
