"""Physics backends: C MuJoCo rollouts are batched correctly, and MJX agrees with C MuJoCo."""

import numpy as np
import pytest

from gpp import frames
from gpp.errors import GppError
from gpp.sim import physics as P
from gpp.sim import world as W
from sim.helpers import box_object, prism_object


def _drop_state(world: W.World, heights: list[float]) -> np.ndarray:
    poses = np.tile(np.eye(4), (world.n_objects, 1, 1))
    for i, height in enumerate(heights):
        poses[i, :3, 3] = [0.32 + 0.1 * i, 0.0, frames.TABLE_Z + height]
    return world.qpos_from_poses(poses)


def test_unknown_backend():
    with pytest.raises(GppError, match="valid backends: auto, mjx, mujoco"):
        P.PhysicsConfig(backend="bullet")


def test_mujoco_batch_equals_single_scenes():
    world = W.build_world([box_object("a", (0.04, 0.03, 0.02)), prism_object("b", 0.02, 0.05)])
    qpos = np.stack([_drop_state(world, [0.01, 0.02]), _drop_state(world, [0.03, 0.005])])
    qvel = np.zeros((2, world.model.nv))
    qvel[1, 3] = 2.0  # spin the second scene's first object
    config = P.PhysicsConfig(backend="mujoco", n_threads=2, max_state_bytes=20_000)  # forces chunking
    batch_q, batch_v = P.simulate(world.model, qpos, qvel, 120, config)
    for i in range(2):
        one_q, one_v = P.simulate(
            world.model, qpos[i : i + 1], qvel[i : i + 1], 120, P.PhysicsConfig("mujoco")
        )
        assert np.allclose(batch_q[i], one_q[0], atol=1e-9) and np.allclose(batch_v[i], one_v[0], atol=1e-9)
    assert not np.allclose(batch_q[0], batch_q[1])
    # the objects fell onto the table
    z = world.poses_from_qpos(batch_q)[:, :, 2, 3]
    assert np.all(np.abs(z - frames.TABLE_Z) < 2e-3)


def test_different_models_in_one_call():
    w1 = W.build_world([box_object("a", (0.04, 0.03, 0.02))])
    w2 = W.build_world([prism_object("b", 0.02, 0.05, sections=7)])
    qpos = np.stack([_drop_state(w1, [0.02]), _drop_state(w2, [0.02])])
    q, _ = P.simulate(
        [w1.model, w2.model], qpos, np.zeros((2, 6)), 100, P.PhysicsConfig("mujoco", n_threads=2)
    )
    q1, _ = P.simulate(w1.model, qpos[:1], np.zeros((1, 6)), 100, P.PhysicsConfig("mujoco"))
    q2, _ = P.simulate(w2.model, qpos[1:], np.zeros((1, 6)), 100, P.PhysicsConfig("mujoco"))
    assert np.allclose(q[0], q1[0]) and np.allclose(q[1], q2[0])


def test_mjx_and_mujoco_settle_a_box_to_the_same_pose():
    """A box dropped 1 cm onto the table, tilted a little: both backends settle it to the same pose."""
    world = W.build_world([box_object("a", (0.05, 0.04, 0.03))])
    pose = np.eye(4)
    tilt = 0.15
    pose[:3, :3] = [[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]]
    pose[:3, 3] = [0.4, 0.0, frames.TABLE_Z + 0.01 + 0.02 * np.sin(tilt)]
    qpos = world.qpos_from_poses(pose[None])[None]
    qvel = np.zeros((1, world.model.nv))
    q_c, v_c = P.simulate(world.model, qpos, qvel, 150, P.PhysicsConfig("mujoco"))
    q_j, v_j = P.simulate(world.model, qpos, qvel, 150, P.PhysicsConfig("mjx"))
    pose_c, pose_j = world.poses_from_qpos(q_c)[0, 0], world.poses_from_qpos(q_j)[0, 0]
    assert np.linalg.norm(pose_c[:3, 3] - pose_j[:3, 3]) < 1e-3  # m
    assert np.degrees(np.arccos(np.clip((np.trace(pose_c[:3, :3].T @ pose_j[:3, :3]) - 1) / 2, -1, 1))) < 1.0
    # settled flat on the table: rotated back to identity, bottom at the table
    assert abs(pose_c[2, 2]) > 0.999 and abs(pose_c[2, 3] - frames.TABLE_Z) < 1e-3
    assert np.abs(v_c).max() < 0.02 and np.abs(v_j).max() < 0.02


def test_mjx_rollouts_are_shared_by_worlds_of_the_same_objects():
    """A world rebuilt from the same objects (every make_scenes call builds its own) reuses the compiled MJX
    rollout; a world of other objects does not."""
    box = box_object("a", (0.05, 0.04, 0.03))
    first, again = W.build_world([box]), W.build_world([box])
    other = W.build_world([prism_object("p", 0.03, 0.05)])
    assert first.model is not again.model
    _, fn = P._mjx_rollout_fn(first.model, 7)
    assert P._mjx_rollout_fn(again.model, 7)[1] is fn
    assert P._mjx_rollout_fn(first.model, 8)[1] is not fn
    assert P._mjx_rollout_fn(other.model, 7)[1] is not fn
    qpos = np.stack([first.qpos_from_poses(np.eye(4)[None] + 0.0)] * 2)
    qpos[:, 2] = frames.TABLE_Z + 0.05
    qvel = np.zeros((2, first.model.nv))
    q_a, _ = P.simulate(first.model, qpos, qvel, 7, P.PhysicsConfig("mjx"))
    q_b, _ = P.simulate(again.model, qpos, qvel, 7, P.PhysicsConfig("mjx"))
    np.testing.assert_array_equal(q_a, q_b)
