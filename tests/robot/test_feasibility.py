"""The G x P feasibility matrix against a per-pair NumPy loop, and the meaning of its reasons."""

import jax.numpy as jnp
import numpy as np
import pytest

from gpp.robot import HOME_Q, Infeasible, feasibility_matrix, feasibility_matrix_detailed, make_obstacles
from gpp.robot.collision import DEFAULT_COLLISION
from gpp.robot.kinematics import fk_hand, within_limits
from gpp.robot.reference import np_collision_free, np_feasibility_pair
from gpp.transforms import np_pose


def _box_surface(centre, half, spacing=0.01):
    axes = [np.arange(-h, h + 1e-9, spacing) for h in half]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    on_surface = np.any(np.isclose(np.abs(grid), half, atol=spacing / 2), axis=1)
    return grid[on_surface] + centre


def _scene():
    rng = np.random.default_rng(7)
    grasps = []
    for _ in range(12):
        tilt = rng.uniform(-0.6, 0.6)
        yaw = rng.uniform(0, 2 * np.pi)
        rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
        grasps.append(np_pose(rz @ rx, rng.uniform(-0.02, 0.02, 3)))  # hand z up = approach from above
    places = [
        np_pose(np.eye(3), p)
        for p in ([0.36, -0.08, -0.05], [0.0, 0.40, -0.05], [-0.40, 0.0, -0.04], [1.10, 0.0, -0.05])
    ]  # workspace, temporary, box, out of reach
    obstacles = make_obstacles(
        [
            _box_surface([0.40, 0.02, -0.05], [0.03, 0.03, 0.03]),
            _box_surface([0.30, -0.10, -0.06], [0.02, 0.02, 0.02]),
        ]
    )
    return np.stack(grasps), np.stack(places), obstacles


def test_matrix_matches_per_pair_loop():
    grasps, places, obstacles = _scene()
    feasible, q = feasibility_matrix(grasps, places, obstacles, jnp.asarray(HOME_Q))
    feasible, q = np.asarray(feasible), np.asarray(q)
    assert feasible.shape == (12, 4) and q.shape == (12, 4, 6)
    assert 0 < feasible.sum() < feasible.size
    assert not feasible[:, 3].any()  # out of reach
    for g in range(12):
        for p in range(4):
            ok, q_ref = np_feasibility_pair(places[p] @ grasps[g], obstacles, np.asarray(HOME_Q))
            assert ok == feasible[g, p], (g, p)
            if ok:
                np.testing.assert_allclose(q[g, p], q_ref, atol=2e-3)
    # Chosen configurations reach the grasp, are within limits and collision-free.
    hands = np.asarray(fk_hand(q[feasible]))
    expected = np.einsum("pij,gjk->gpik", places, grasps)[feasible]
    np.testing.assert_allclose(hands, expected, atol=1e-3)
    assert np.asarray(within_limits(jnp.asarray(q[feasible]))).all()
    assert all(np_collision_free(x, obstacles, DEFAULT_COLLISION) for x in q[feasible])


def test_reasons_and_reference_configuration():
    grasps, places, obstacles = _scene()
    feasible, q, reason = (
        np.asarray(a) for a in feasibility_matrix_detailed(grasps, places, obstacles, jnp.asarray(HOME_Q))
    )
    assert np.array_equal(feasible, reason == Infeasible.FEASIBLE)
    assert np.all(reason[:, 3] == Infeasible.NO_IK_IN_LIMITS)
    # A grasp whose closing region holds another object's points is rejected for that reason.
    grasps_2, places_2 = grasps.copy(), places.copy()
    grasps_2[0] = np.eye(4)  # straight down onto the obstacle box's centre: its sides are between the fingers
    places_2[0][:3, 3] = (0.40, 0.02, -0.05)
    _, _, reason_2 = feasibility_matrix_detailed(grasps_2, places_2, obstacles, jnp.asarray(HOME_Q))
    assert int(np.asarray(reason_2)[0, 0]) == Infeasible.CLOSING_REGION_OCCUPIED
    # A per-pair reference configuration changes which solution is chosen, never feasibility.
    other = np.asarray(HOME_Q) + np.array([0, 0, 0, 0, 0, 2 * np.pi])
    feasible_2, q_2 = (
        np.asarray(a) for a in feasibility_matrix(grasps, places, obstacles, jnp.asarray(other))
    )
    assert np.array_equal(feasible, feasible_2)
    assert np.all(q_2[feasible][:, 5] > q[feasible][:, 5] - 1e-5)


@pytest.mark.slow
def test_gathered_arm_checks_equal_checking_every_solution():
    grasps, places, obstacles = _scene()
    # 12 x 4 pairs x 8 solutions = 384 entries; a buffer of 256 (the smallest rung) vs no buffer at all.
    gathered = feasibility_matrix_detailed(
        grasps, places, obstacles, jnp.asarray(HOME_Q), arm_check_fractions=(1e-9,)
    )
    everything = feasibility_matrix_detailed(
        grasps, places, obstacles, jnp.asarray(HOME_Q), arm_check_fractions=()
    )
    for a, b in zip(gathered, everything, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert np.asarray(gathered[0]).any()
