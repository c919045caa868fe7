"""UR5 kinematics: FK against per-joint DH products, FK(IK(T)) == T, unreachable poses, frames, home."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gpp.robot import FLANGE_FROM_HAND, HOME_Q, fk, fk_hand, ik, ik_hand
from gpp.robot.kinematics import JOINT_LOWER, JOINT_UPPER, nearest_equivalent
from gpp.robot.reference import np_fk, np_ik


def _random_q(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (n, 6))


def test_fk_matches_per_joint_dh_products():
    q = _random_q(40, 0)
    expected = np.stack([np_fk(x) for x in q])
    with jax.enable_x64(True):
        np.testing.assert_allclose(np.asarray(fk(jnp.asarray(q))), expected, atol=1e-12)
    np.testing.assert_allclose(np.asarray(fk(q.astype(np.float32))), expected, atol=2e-6)


def test_fk_ik_roundtrip_float64_every_solution():
    q = _random_q(400, 1)
    with jax.enable_x64(True):
        poses = fk(jnp.asarray(q))
        solutions, valid = jax.jit(ik)(poses)
        reached = np.asarray(fk(solutions))
    solutions, valid = np.asarray(solutions), np.asarray(valid)
    assert solutions.shape == (400, 8, 6) and valid.shape == (400, 8)
    assert valid.any(axis=1).all()
    error = np.abs(reached - np.asarray(poses)[:, None]).max(axis=(2, 3))
    assert error[valid].max() < 1e-6
    # The configuration that made the pose is among the solutions (angles mod 2 pi).
    gap = np.abs(np.angle(np.exp(1j * (solutions - q[:, None, :])))).max(axis=2)
    assert np.all(np.min(np.where(valid, gap, np.inf), axis=1) < 1e-6)
    # Generic poses have all 8 solutions far more often than not.
    assert np.mean(valid.sum(axis=1) == 8) > 0.5


def test_fk_ik_roundtrip_float32_tolerance():
    # float32 kernels: FK(IK(T)) within 5e-4 (position m, rotation entries); stated, not 1e-6.
    q = _random_q(200, 2).astype(np.float32)
    solutions, valid = jax.jit(ik)(fk(q))
    error = np.abs(np.asarray(fk(solutions)) - np.asarray(fk(q))[:, None]).max(axis=(2, 3))
    assert np.asarray(valid).any(axis=1).mean() > 0.97
    assert error[np.asarray(valid)].max() < 5e-4


def test_ik_agrees_with_numpy_reference_solution_set():
    q = _random_q(30, 3)
    with jax.enable_x64(True):
        solutions, valid = ik(fk(jnp.asarray(q)))
    for i in range(len(q)):
        reference = np.array(np_ik(np_fk(q[i])))
        ours = np.asarray(solutions[i])[np.asarray(valid[i])]
        assert len(reference) == len(ours)
        for sol in reference:
            assert np.min(np.abs(np.angle(np.exp(1j * (ours - sol)))).max(axis=1)) < 1e-8


def test_unreachable_poses_have_all_false_mask():
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[0, :3, 3] = (1.2, 0.0, 0.1)  # beyond the arm's reach (~0.95 m)
    poses[1, :3, 3] = (0.0, 0.0, 1.5)  # straight above, too high
    poses[2, :3, 3] = (0.0, 0.0, 0.2)  # wrist centre on the base axis: inside the d4 cylinder
    poses[2, :3, :3] = np.diag([1.0, -1.0, -1.0])
    with jax.enable_x64(True):
        _, valid = ik(jnp.asarray(poses))
    assert not np.asarray(valid).any()
    _, valid32 = ik(poses.astype(np.float32))
    assert not np.asarray(valid32).any()


def test_batched_shapes_and_hand_variants():
    q = _random_q(6, 4).reshape(2, 3, 6).astype(np.float32)
    assert fk(q).shape == (2, 3, 4, 4)
    solutions, valid = ik(fk(q))
    assert solutions.shape == (2, 3, 8, 6) and valid.shape == (2, 3, 8)
    np.testing.assert_allclose(np.asarray(fk_hand(q)), np.asarray(fk(q)) @ FLANGE_FROM_HAND, atol=1e-6)
    hand_solutions, hand_valid = ik_hand(fk_hand(q))
    error = np.abs(np.asarray(fk_hand(hand_solutions)) - np.asarray(fk_hand(q))[..., None, :, :]).max(
        axis=(-1, -2)
    )
    assert error[np.asarray(hand_valid)].max() < 5e-4


def test_flange_from_hand_layout():
    # Gripper centre 0.1275 m along the flange's approach (z) axis; hand y = closing, z = -approach.
    np.testing.assert_allclose(FLANGE_FROM_HAND[:3, 3], [0.0, 0.0, 0.1275])
    np.testing.assert_allclose(FLANGE_FROM_HAND[:3, 2], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(FLANGE_FROM_HAND[:3, 1], [0.0, -1.0, 0.0])
    flange = np_fk(np.array(HOME_Q))
    hand = np.asarray(fk_hand(jnp.asarray(HOME_Q, jnp.float32)))
    np.testing.assert_allclose(hand[:3, 3], flange[:3, 3] + 0.1275 * flange[:3, 2], atol=1e-5)


def test_home_is_over_the_workspace_pointing_down():
    hand = np.asarray(fk_hand(jnp.asarray(HOME_Q, jnp.float32)))
    np.testing.assert_allclose(hand[:3, 3], [0.39, 0.0, 0.22], atol=1e-4)
    np.testing.assert_allclose(hand[:3, 2], [0.0, 0.0, 1.0], atol=1e-4)  # approach straight down
    assert abs(np.sin(HOME_Q[4])) > 0.99
    assert np.all(np.array(HOME_Q) >= JOINT_LOWER) and np.all(np.array(HOME_Q) <= JOINT_UPPER)


@pytest.mark.parametrize("reference", [0.0, 5.0, -5.0])
def test_nearest_equivalent_moves_by_whole_turns_inside_limits(reference):
    q = jnp.asarray(_random_q(20, 5), jnp.float32)
    shifted = np.asarray(nearest_equivalent(q, jnp.full(6, reference, jnp.float32)))
    turns = (shifted - np.asarray(q)) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-5)
    assert np.all(shifted >= np.array(JOINT_LOWER) - 1e-6) and np.all(shifted <= np.array(JOINT_UPPER) + 1e-6)
    # No other equivalent inside the limits is closer to the reference.
    for k in (-1.0, 1.0):
        other = shifted + 2 * np.pi * k
        inside = (other >= np.array(JOINT_LOWER)) & (other <= np.array(JOINT_UPPER))
        assert np.all(~inside | (np.abs(other - reference) >= np.abs(shifted - reference) - 1e-5))
