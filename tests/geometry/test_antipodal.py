"""Antipodal kernel: analytic box cases and agreement with the plain NumPy loop."""

import jax
import numpy as np

from gpp.geometry.antipodal import BLOCKS_ANTIPODAL, DEFAULT_ANTIPODAL, antipodal_batch, antipodal_test
from gpp.geometry.grasps import antipodal_pairs, hand_poses_from_pairs
from gpp.geometry.reference import np_antipodal
from gpp.transforms import np_pose, np_random_rotation

from .geometry_shapes import pose_from_axes

MISMATCH_TOLERANCE = 0  # the kernel keeps 32 contacts per finger; these clouds never have more


def test_box_across_parallel_faces_is_antipodal_and_across_an_edge_is_not(box):
    points, normals = box
    mask = np.ones(len(points), bool)
    across_faces = pose_from_axes([0, 0, 1], [1, 0, 0], [0, 0, 0])  # closes along x: faces 6 cm apart
    # closing along the xy diagonal through the vertical edges: every contact normal is 45 deg off the line
    across_edge = pose_from_axes([0, 0, 1], [1, 1, 0], [0, 0, 0])
    assert bool(antipodal_test(points, normals, mask, across_faces).antipodal)
    assert not bool(antipodal_test(points, normals, mask, across_edge).antipodal)
    assert np_antipodal(points, normals, across_faces)[0]
    assert not np_antipodal(points, normals, across_edge)[0]


def test_empty_closing_region_is_not_antipodal(box):
    points, normals = box
    far = np_pose(np.eye(3), np.array([1.0, 0.0, 0.0]))
    result = antipodal_test(points, normals, np.ones(len(points), bool), far)
    assert not bool(result.antipodal) and not bool(result.has_contacts)


def test_cone_half_angle_decides_a_tilted_contact():
    # two contacts 4 cm apart along y, normals tilted 8 deg away from the line: antipodal at 12, not at 5 deg
    tilt = np.radians(8.0)
    points = np.array([[0, -0.02, 0], [0, 0.02, 0]] * 20, np.float32)
    normals = np.array([[0, -np.cos(tilt), np.sin(tilt)], [0, np.cos(tilt), np.sin(tilt)]] * 20, np.float32)
    pose = np.eye(4)
    mask = np.ones(len(points), bool)
    assert bool(antipodal_test(points, normals, mask, pose, DEFAULT_ANTIPODAL).antipodal)
    assert not bool(antipodal_test(points, normals, mask, pose, BLOCKS_ANTIPODAL).antipodal)


def test_batched_kernel_matches_numpy_loop(box):
    points, normals = box
    rng = np.random.default_rng(3)
    random_poses = np.stack([np_pose(np_random_rotation(rng), rng.normal(0, 0.015, 3)) for _ in range(100)])
    # unchecked sampler candidates: about a fifth are antipodal
    pairs = antipodal_pairs(points, normals, DEFAULT_ANTIPODAL.cos_theta, 0.085)
    chosen = pairs[rng.integers(0, len(pairs), 100)]
    candidates = hand_poses_from_pairs(
        points, chosen, rng.uniform(0, 2 * np.pi, 100), rng.uniform(-0.03, 0.03, 100)
    )
    poses = np.concatenate([random_poses, candidates])
    mask = np.ones(len(points), bool)
    result = jax.jit(lambda p: antipodal_batch(points, normals, mask, p))(poses.astype(np.float32))
    reference = [np_antipodal(points, normals, pose) for pose in poses]
    flags = np.array([r[0] for r in reference])
    assert flags.sum() > 5, "the random poses must include antipodal grasps for this test to mean anything"
    assert np.sum(np.asarray(result.antipodal) != flags) <= MISMATCH_TOLERANCE
    has = np.array([r[1] >= 0 for r in reference])
    assert np.array_equal(np.asarray(result.has_contacts), has)
    # the extreme contacts are the reference's argmin / argmax of y (ties aside: compare the y values)
    for i in np.nonzero(has)[0][:50]:
        y = ((points - poses[i][:3, 3]) @ poses[i][:3, :3])[:, 1]
        assert abs(y[int(result.left[i])] - y[reference[i][1]]) < 1e-6
        assert abs(y[int(result.right[i])] - y[reference[i][2]]) < 1e-6


def test_padding_rows_are_ignored(box):
    points, normals = box
    pose = pose_from_axes([0, 0, 1], [1, 0, 0], [0, 0, 0])
    padded = np.concatenate([points, np.zeros((50, 3), np.float32)])  # zeros sit inside the closing region
    padded_normals = np.concatenate([normals, np.tile([[0, 0, 1]], (50, 1)).astype(np.float32)])
    mask = np.arange(len(padded)) < len(points)
    a = antipodal_test(padded, padded_normals, mask, pose)
    b = antipodal_test(points, normals, np.ones(len(points), bool), pose)
    assert bool(a.antipodal) == bool(b.antipodal)
    assert float(a.cos_left) == float(b.cos_left)
