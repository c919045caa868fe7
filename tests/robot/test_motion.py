"""Motion planning: around a wall the straight line hits, 'no motion plan' for an impossible query within
its iteration budget, and the same seed giving the same path."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from gpp.robot import HOME_Q, ik_hand, make_obstacles
from gpp.robot.collision import CollisionConfig
from gpp.robot.kinematics import nearest_equivalent
from gpp.robot.motion import (
    NO_MOTION_PLAN,
    MotionConfig,
    StateChecker,
    interpolate,
    plan_motion,
    shortcut_path,
    time_parametrise,
)


def _down(x, y, z):
    pose = np.eye(4)
    pose[:3, 3] = (x, y, z)
    return pose


def _ik_near(pose, reference):
    solutions, valid = ik_hand(jnp.asarray(pose, jnp.float32))
    solutions = np.asarray(nearest_equivalent(solutions, jnp.asarray(reference, jnp.float32)))
    distance = np.where(np.asarray(valid), np.sum((solutions - reference) ** 2, axis=1), np.inf)
    return solutions[np.argmin(distance)].astype(np.float64)


def _wall():
    # A 0.35 x 0.43 m wall across the straight path, points every 2 cm (no capsule fits through).
    grid = np.mgrid[0.25:0.60:0.02, -0.01:0.011:0.02, -0.08:0.35:0.02].reshape(3, -1).T
    return make_obstacles([grid], voxel_size=0.02)


def test_plan_around_a_wall_is_collision_free_at_fine_resolution():
    home = np.asarray(HOME_Q)
    q_start, q_goal = _ik_near(_down(0.40, -0.22, 0.0), home), _ik_near(_down(0.40, 0.22, 0.0), home)
    checker = StateChecker(_wall())
    assert checker.state_valid(q_start) and checker.state_valid(q_goal)
    assert not checker.check(interpolate(q_start, q_goal, 0.01), stop_at_first_invalid=False).all()
    plan = plan_motion(q_start, q_goal, None, MotionConfig(rrt_connect_iterations=20_000), checker=checker)
    assert plan.found and plan.reason == "" and plan.method in ("rrt_connect", "rrt_star")
    np.testing.assert_allclose(plan.waypoints[0], q_start)
    np.testing.assert_allclose(plan.waypoints[-1], q_goal)
    dense = np.concatenate(
        [interpolate(a, b, 0.002) for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:], strict=True)]
    )
    # Between checked states no robot point moves more than sweep_step, so every clearance holds up to
    # sweep_step / 2 in continuous time (self-collision fully): re-check at 0.002 rad with margins shrunk
    # by that much; the arm never touches a wall point (margin 5 mm > 3 mm).
    half = 0.5 * MotionConfig().sweep_step
    relaxed = CollisionConfig(point_margin=0.005 - half, table_margin=-half, fixture_margin=-half)
    assert StateChecker(_wall(), relaxed).check(dense, stop_at_first_invalid=False).all()
    # Timing: no joint exceeds its velocity limit on any segment, and sampling hits the waypoints.
    velocity = np.abs(np.diff(plan.waypoints, axis=0)) / np.diff(plan.times)[:, None]
    assert np.all(velocity <= np.pi + 1e-9)
    np.testing.assert_allclose(plan.sample(plan.times), plan.waypoints, atol=1e-12)


def test_straight_line_when_free_and_impossible_query_times_out():
    home = np.asarray(HOME_Q)
    # Free space: the straight joint line is taken.
    checker_free = StateChecker(make_obstacles([np.array([[2.0, 2.0, 2.0]])]))
    target = _ik_near(_down(0.35, 0.10, 0.05), home)
    plan = plan_motion(home, target, None, checker=checker_free)
    assert plan.found and plan.method == "straight" and len(plan.waypoints) == 2
    # Impossible: a spherical shell of points (radius 0.75 m about the shoulder) with the table closes the
    # arm in; elbow-up and elbow-down versions of one hand pose are connected only through a straight
    # elbow (q3 = 0, 0.82 m from shoulder to wrist), which does not fit, and the elbow limit is +-pi.
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(6000, 3))
    shell = 0.75 * directions / np.linalg.norm(directions, axis=1, keepdims=True) + [0.0, 0.0, 0.089159]
    shell = shell[shell[:, 2] > -0.08]
    checker = StateChecker(make_obstacles([shell], voxel_size=0.02))
    checker.warm_up()
    elbow_up = _ik_near(_down(0.39, 0.0, 0.22), home)
    elbow_down = elbow_up.copy()
    solutions, valid = ik_hand(jnp.asarray(_down(0.39, 0.0, 0.22), jnp.float32))
    solutions, valid = np.asarray(solutions), np.asarray(valid)
    same_shoulder = valid & (np.abs(solutions[:, 0] - np.angle(np.exp(1j * elbow_up[0]))) < 1e-3)
    elbow_down = solutions[same_shoulder & (np.sign(solutions[:, 2]) != np.sign(elbow_up[2]))]
    elbow_down = [q for q in elbow_down if checker.state_valid(q)][0]
    assert checker.state_valid(elbow_up)
    config = MotionConfig(rrt_connect_iterations=300, rrt_star_iterations=200)
    plan = plan_motion(elbow_up, elbow_down, None, config, checker=checker)
    assert not plan.found and plan.reason == NO_MOTION_PLAN and len(plan.waypoints) == 0
    # Both planners ran and stopped at their iteration budgets (not at the wall-clock safety net).
    assert plan.iterations == {"rrt_connect": 300, "rrt_star": 200}
    assert not plan.hit_time_cap


def test_time_parametrise_respects_the_slowest_joint():
    waypoints = np.array([[0.0] * 6, [1.0, 0.5, 0, 0, 0, 0], [1.0, 0.5, 0, 0, 0, 2.0]])
    times = time_parametrise(waypoints, (1.0, 0.25, 1.0, 1.0, 1.0, 4.0))
    np.testing.assert_allclose(times, [0.0, 2.0, 2.5])


def test_same_seed_gives_the_same_path():
    home = np.asarray(HOME_Q)
    q_start, q_goal = _ik_near(_down(0.40, -0.22, 0.0), home), _ik_near(_down(0.40, 0.22, 0.0), home)
    checker = StateChecker(_wall())
    config = MotionConfig(rrt_connect_iterations=20_000, seed=7)
    first = plan_motion(q_start, q_goal, None, config, checker=checker)
    assert first.found and first.method == "rrt_connect" and len(first.waypoints) > 2
    # Another query with another seed in between: OMPL's seeds are reset per query, not per process.
    other = plan_motion(q_start, q_goal, None, dataclasses.replace(config, seed=8), checker=checker)
    again = plan_motion(q_start, q_goal, None, config, checker=checker)
    np.testing.assert_array_equal(again.waypoints, first.waypoints)
    assert again.iterations == first.iterations
    assert other.found and not np.array_equal(other.waypoints, first.waypoints)


def test_motion_config_rejects_bad_budgets():
    for bad in (dict(rrt_connect_iterations=-1), dict(time_cap=0.0), dict(seed=-2)):
        with pytest.raises(ValueError):
            MotionConfig(**bad)


def test_shortcut_path_jumps_to_the_farthest_reachable_waypoint_within_its_budget():
    waypoints = np.arange(7.0)[:, None] * np.ones(6)  # waypoint k = (k, ..., k)
    checked = []

    def reach_two_ahead(a, b):  # a straight motion is free iff it spans at most 2 waypoints
        checked.append((a[0], b[0]))
        return b[0] - a[0] <= 2

    path, checks = shortcut_path(waypoints, reach_two_ahead, max_checks=100)
    np.testing.assert_array_equal(path[:, 0], [0, 2, 4, 6])
    assert checks == len(checked) and (0.0, 6.0) not in checked  # start -> goal was checked before
    path, checks = shortcut_path(waypoints, reach_two_ahead, max_checks=3)
    assert checks == 3 and path[0, 0] == 0 and path[-1, 0] == 6
    assert np.all(np.diff(path[:, 0]) >= 1) and np.all(np.diff(path[:, 0]) <= 2)
