"""The grasp-reachability goal filter: fake feasibility (fast) and the real UR5 test (slow)."""

import numpy as np
import pytest

from gpp.tasks.reachability import _bucket, _pad, grasp_reachability_filter


def test_filter_any_grasp_and_missing_objects() -> None:
    hands = {0: np.tile(np.eye(4), (2, 1, 1))}
    table = np.array([[True, False, False], [False, False, True]])
    keep = grasp_reachability_filter(hands, lambda h, p: table[: len(h), : len(p)])
    assert keep(0, np.tile(np.eye(4), (3, 1, 1))).tolist() == [True, False, True]
    assert keep(1, np.tile(np.eye(4), (3, 1, 1))).tolist() == [False, False, False]  # no grasps: nothing
    assert keep(0, np.zeros((0, 4, 4))).shape == (0,)


def test_buckets_and_padding() -> None:
    assert [_bucket(n) for n in (0, 1, 8, 9, 50, 64, 65)] == [8, 8, 8, 16, 64, 64, 128]
    poses = np.stack([np.eye(4) * (k + 1) for k in range(3)])
    padded = _pad(poses, 8)
    assert padded.shape == (8, 4, 4) and np.array_equal(padded[:3], poses) and np.all(padded[3:] == poses[0])


@pytest.mark.slow
def test_robot_feasibility_matches_the_matrix() -> None:
    import jax.numpy as jnp

    from gpp.robot import HOME_Q, feasibility_matrix, make_obstacles
    from gpp.tasks.placement import yaw_rotation
    from gpp.tasks.reachability import robot_feasibility
    from gpp.transforms import np_pose

    # Top-down grasps (hand z up = palm above) 4 cm above the object origin, three yaws.
    hands = np.stack([np_pose(yaw_rotation(a), [0.0, 0.0, 0.04]) for a in (0.0, 0.8, 1.6)])
    xy = [(0.40, 0.0), (0.35, 0.12), (1.50, 0.0), (0.42, -0.1)]  # reachable, reachable, too far, blocked
    poses = np.stack([np_pose(np.eye(3), [x, y, -0.08]) for x, y in xy])
    post = np.array([[0.42, -0.1, z] for z in np.linspace(-0.07, 0.1, 20)])  # through the last placement
    got = robot_feasibility(post)(hands, poses)
    expected, _ = feasibility_matrix(
        jnp.asarray(hands, jnp.float32),
        jnp.asarray(poses, jnp.float32),
        jnp.asarray(make_obstacles([post])),
        jnp.asarray(HOME_Q, jnp.float32),
    )
    np.testing.assert_array_equal(got, np.asarray(expected))
    assert got.tolist() == [[True, True, False, False]] * 3
    keep = grasp_reachability_filter({0: hands}, robot_feasibility(post))
    assert keep(0, poses).tolist() == [True, True, False, False]


def test_object_grasps_are_the_geometry_samplers_in_the_objects_frames() -> None:
    """sample_object_grasps draws with the planner's fast sampler: the poses of `sample_grasps`, per frame."""
    import trimesh

    from gpp.geometry.grasps import sample_grasps
    from gpp.tasks.reachability import sample_object_grasps

    mesh = trimesh.creation.box((0.06, 0.04, 0.08))
    points, faces = trimesh.sample.sample_surface_even(mesh, 600, seed=1)
    normals = mesh.face_normals[faces]
    frame = np.eye(4)
    frame[:3, 3] = [0.4, 0.0, -0.04]
    got = sample_object_grasps([points], [normals], [frame], 20, np.random.default_rng(3))
    expected = sample_grasps(points, normals, 20, np.random.default_rng(3)).world_from_hand
    assert got[0].shape == (20, 4, 4)
    np.testing.assert_allclose(frame @ got[0], expected, atol=1e-6)
