"""Hand collision kernel vs the NumPy loop, and the grasp sampler's guarantees."""

import jax
import numpy as np
import pytest

from gpp.geometry.antipodal import DEFAULT_ANTIPODAL, hand_columns
from gpp.geometry.cloud import voxel_downsample
from gpp.geometry.collision import hand_below, hand_collides, hand_collides_batch
from gpp.geometry.grasps import (
    GraspSamplerConfig,
    antipodal_pairs,
    blocked_pairs,
    draw_hands,
    hand_poses_from_pairs,
    pair_frames,
    sample_grasps,
    sample_in_rounds,
    sampler_pairs,
)
from gpp.geometry.reference import np_antipodal, np_hand_collides
from gpp.transforms import np_pose, np_random_rotation

from .geometry_shapes import pose_from_axes


def test_collision_kernel_matches_numpy_loop(box):
    points, _ = box
    rng = np.random.default_rng(0)
    poses = np.stack([np_pose(np_random_rotation(rng), rng.normal(0, 0.05, 3)) for _ in range(150)])
    mask = np.ones(len(points), bool)
    got = np.asarray(jax.jit(lambda p: hand_collides_batch(points, mask, p))(poses.astype(np.float32)))
    want = np.array([np_hand_collides(points, pose) for pose in poses])
    assert 10 < want.sum() < 140, "need both colliding and free poses"
    assert np.array_equal(got, want)
    # the cloud given as its three coordinate columns (the planner's sampler lays them out once per cloud):
    # the same hand-frame coordinates bit for bit, so the same answers
    columns = tuple(np.ascontiguousarray(points[:, j], np.float32) for j in range(3))
    by_columns = jax.jit(lambda p: hand_collides_batch(columns, mask, p))(poses.astype(np.float32))
    assert np.array_equal(np.asarray(by_columns), want)
    pose = poses[0].astype(np.float32)
    for a, b in zip(hand_columns(pose, columns), hand_columns(pose, points.astype(np.float32)), strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_point_in_a_finger_collides_and_in_the_closing_region_does_not():
    pose = np.eye(4)
    finger = np.array([[0.0, 0.045, 0.0]], np.float32)  # right finger spans y in [0.0425, 0.0525]
    between = np.array([[0.0, 0.02, 0.0]], np.float32)
    palm = np.array([[0.0, 0.0, 0.04]], np.float32)
    one = np.ones(1, bool)
    assert bool(hand_collides(finger, one, pose)) and bool(hand_collides(palm, one, pose))
    assert not bool(hand_collides(between, one, pose))
    assert not bool(hand_collides(finger, ~one, pose)), "masked points never collide"


def test_hand_below_table():
    assert bool(hand_below(np.eye(4), table_z=0.0))  # the fingers reach 3.75 cm below the hand origin
    lifted = np_pose(np.eye(3), np.array([0.0, 0.0, 0.05]))
    assert not bool(hand_below(lifted, table_z=0.0))


def test_voxel_downsample_keeps_one_centroid_per_voxel():
    points = np.array([[0.001, 0.001, 0.001], [0.003, 0.002, 0.001], [0.011, 0.0, 0.0]])
    voxels = voxel_downsample(points, 0.005)
    assert len(voxels) == 2
    assert np.allclose(sorted(voxels[:, 0]), [0.002, 0.011], atol=1e-6)


@pytest.mark.parametrize("prefilter", ["device", "host"])
def test_antipodal_pairs_match_brute_force(box, prefilter):
    points, normals = box
    points, normals = points[:120], normals[:120]
    found = antipodal_pairs(
        points, normals, DEFAULT_ANTIPODAL.cos_theta, 0.085, chunk=37, prefilter=prefilter
    )
    pairs = {tuple(p) for p in found}
    brute = set()
    for i in range(len(points)):
        for j in range(len(points)):
            line = points[i] - points[j]
            length = np.linalg.norm(line)
            if 0 < length < 0.085:
                line = line / length
                if (
                    line @ normals[i] >= DEFAULT_ANTIPODAL.cos_theta
                    and -line @ normals[j] >= DEFAULT_ANTIPODAL.cos_theta
                ):
                    brute.add((i, j))
    assert pairs == brute and len(pairs) > 0


@pytest.mark.parametrize(
    ("n", "shift", "cos_theta"), [(300, 0.0, 0.7), (2100, 0.0, 0.9), (500, 40.0, 0.8), (257, 0.0, -0.2)]
)
def test_device_pair_prefilter_gives_the_host_pairs_in_order(box, n, shift, cos_theta):
    """The float32 device pre-filter (several row blocks at 2,100 points, a cloud far from the origin, a
    negative cone) keeps every pair of the exact test: the very pairs of the float64 host path, in order."""
    rng = np.random.default_rng(n)
    points, normals = box
    index = rng.integers(0, len(points), n)
    jitter = rng.normal(0.0, 0.002, (n, 3))  # float64 points, not float32-representable
    cloud = points[index] + jitter + shift
    tilted = normals[index] + rng.normal(0.0, 0.2, (n, 3))
    tilted /= np.linalg.norm(tilted, axis=1, keepdims=True)
    host = antipodal_pairs(cloud, tilted, cos_theta, 0.085, prefilter="host")
    device = antipodal_pairs(cloud, tilted, cos_theta, 0.085, prefilter="device")
    assert len(host) > 50
    assert np.array_equal(device, host)
    with pytest.raises(ValueError, match="valid choices: device, host"):
        antipodal_pairs(cloud, tilted, cos_theta, 0.085, prefilter="gpu")


def test_sampled_grasps_are_antipodal_collision_free_and_seeded(box):
    points, normals = box
    a = sample_grasps(points, normals, 40, 7)
    b = sample_grasps(points, normals, 40, 7)
    assert len(a.world_from_hand) == 40
    assert np.array_equal(a.world_from_hand, b.world_from_hand), "same seed, same grasps"
    voxels = voxel_downsample(points, 0.005)
    for pose in a.world_from_hand:
        assert np_antipodal(points, normals, pose)[0]
        assert not np_hand_collides(voxels, pose)
        assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-9)
    c = sample_grasps(points, normals, 40, 8)
    assert not np.array_equal(a.world_from_hand, c.world_from_hand)


def test_sampler_on_a_cloud_without_pairs_returns_nothing():
    points = np.random.default_rng(0).normal(size=(50, 3)).astype(np.float32)
    normals = np.tile([[0, 0, 1]], (50, 1)).astype(np.float32)  # all normals parallel: no antipodal pair
    assert len(sample_grasps(points, normals, 10, 0).world_from_hand) == 0


def test_pose_helper_is_right_handed():
    pose = pose_from_axes([1, 0, 0], [0, 1, 0], [0, 0, 0])
    assert np.allclose(pose, np.eye(4))


def _wide_cup():
    """A closed cylinder 86 mm across (wider than the 85 mm opening, like the benchmark's mug): its pairs
    across the body are chords that leave the open fingers within 2.5 mm of the contacts."""
    import trimesh

    mesh = trimesh.creation.cylinder(radius=0.043, height=0.05, sections=64)
    points, faces = trimesh.sample.sample_surface_even(mesh, 500, seed=1)
    return points.astype(np.float32), mesh.face_normals[faces].astype(np.float32)


def test_blocked_pairs_are_pairs_on_which_every_hand_collides():
    points, normals = _wide_cup()
    config = GraspSamplerConfig()
    gripper, half_depth = config.antipodal.gripper, config.antipodal.half_extents[2]
    pairs = antipodal_pairs(points, normals, config.antipodal.cos_theta, gripper.max_width)
    voxels = voxel_downsample(points, config.collision_voxel)
    blocked = blocked_pairs(points, pairs, voxels, gripper, half_depth)
    assert 0.1 < blocked.mean() < 0.9, "the chords across the body are blocked, the caps' pairs are not"
    rng = np.random.default_rng(0)
    for pair in pairs[blocked][rng.choice(int(blocked.sum()), 25, replace=False)]:
        poses = hand_poses_from_pairs(
            points,
            np.tile(pair, (40, 1)),
            rng.uniform(0, 2 * np.pi, 40),
            rng.uniform(-half_depth, half_depth, 40),
        )
        assert all(np_hand_collides(voxels, pose, gripper) for pose in poses)
    free = 0
    for pair in pairs[~blocked][:60]:
        poses = hand_poses_from_pairs(
            points,
            np.tile(pair, (40, 1)),
            rng.uniform(0, 2 * np.pi, 40),
            rng.uniform(-half_depth, half_depth, 40),
        )
        free += any(not np_hand_collides(voxels, pose, gripper) for pose in poses)
    assert free > 0
    # points as points (no margin): no box contains a cylinder of radius > 0 around the line for every offset
    bare = GraspSamplerConfig(collision_margin=0.0).antipodal.gripper
    assert not blocked_pairs(points, pairs, voxels, bare, half_depth).any()


def test_sampler_pairs_drop_the_blocked_pairs_only():
    points, normals = _wide_cup()
    config = GraspSamplerConfig()
    everything = antipodal_pairs(
        points, normals, config.antipodal.cos_theta, config.antipodal.gripper.max_width
    )
    kept = sampler_pairs(points, normals, np.random.default_rng(0), config)
    unpruned = sampler_pairs(
        points, normals, np.random.default_rng(0), GraspSamplerConfig(prune_blocked_pairs=False)
    )
    assert np.array_equal(unpruned, everything)
    blocked = blocked_pairs(
        points,
        everything,
        voxel_downsample(points, 0.005),
        config.antipodal.gripper,
        config.antipodal.half_extents[2],
    )
    assert np.array_equal(kept, everything[~blocked])


def test_rounds_stop_at_the_candidate_budget_and_size_from_the_acceptance():
    points, normals = _wide_cup()
    pairs = antipodal_pairs(points, normals, DEFAULT_ANTIPODAL.cos_theta, 0.085)
    config = GraspSamplerConfig(max_batch=100)
    batches = []

    def reject(poses, needed):
        batches.append(len(poses))
        return np.zeros(len(poses), bool), None

    rounds = sample_in_rounds(points, pairs, 50, np.random.default_rng(0), config, reject, max_candidates=250)
    assert rounds.tested == 250 and sum(batches) == 250 and len(rounds.poses) == 0
    assert rounds.acceptance == 0.0 and max(batches) <= 100
    batches.clear()
    rounds = sample_in_rounds(points, pairs, 50, np.random.default_rng(0), config, reject)
    assert len(batches) == config.max_rounds and rounds.tested == config.max_rounds * 100, (
        "uncapped: all rounds"
    )

    def every_fourth(poses, needed):
        return np.arange(len(poses)) % 4 == 3, None

    rounds = sample_in_rounds(points, pairs, 10, np.random.default_rng(0), GraspSamplerConfig(), every_fourth)
    # first round: ceil(1.3 * 10 / 0.25) = 52 -> 64 candidates; the 10th accepted is candidate 39
    assert rounds.tested == 64 and len(rounds.poses) == 10 and rounds.looked == 40 and rounds.passed == 10
    batches.clear()
    sample_in_rounds(
        points, pairs, 100, np.random.default_rng(0), GraspSamplerConfig(), reject, acceptance=0.5
    )
    assert batches[0] == 260, "the first round is sized from the acceptance given"


def test_sampler_on_a_cup_as_wide_as_the_opening():
    points, normals = _wide_cup()
    samples = sample_grasps(points, normals, 20, 3)
    assert len(samples.world_from_hand) == 20
    gripper = GraspSamplerConfig().antipodal.gripper
    voxels = voxel_downsample(points, 0.005)
    for pose in samples.world_from_hand:
        assert np_antipodal(points, normals, pose)[0]
        assert not np_hand_collides(voxels, pose, gripper)


def test_hand_draws_build_any_rows_with_the_numbers_of_the_per_pair_poses(box):
    """`draw_hands(...).poses(rows)`, in float64 or into a float32 array, are those rows of
    `hand_poses_from_pairs` on the same rng draws (pair, roll, offset), bit for bit: the planner builds its
    candidates in blocks and the kept ones alone."""
    points, normals = box
    pairs = antipodal_pairs(points, normals, DEFAULT_ANTIPODAL.cos_theta, 0.085)
    frames = pair_frames(points, pairs)
    rng = np.random.default_rng(5)
    index = rng.integers(0, len(pairs), 300)
    angles, offsets = rng.uniform(0.0, 2.0 * np.pi, 300), rng.uniform(-0.0375, 0.0375, 300)
    plain = hand_poses_from_pairs(points, pairs[index], angles, offsets)
    for kept_frames in (None, frames):
        draws = draw_hands(points, pairs, 300, np.random.default_rng(5), 0.0375, kept_frames)
        rows = np.array([299, 0, 17, 17, 140])
        assert len(draws) == 300 and np.array_equal(draws.poses(), plain)
        assert np.array_equal(draws.poses(rows), plain[rows])
        block = np.full((40, 4, 4), np.nan, np.float32)
        draws.poses(slice(100, 140), out=block)
        assert np.array_equal(block, plain[100:140].astype(np.float32))


@pytest.mark.parametrize(
    "cos_theta, scale",
    [
        (np.cos(np.radians(25.0)), 1.0),
        (DEFAULT_ANTIPODAL.cos_theta, 1.0),
        (0.0, 1.0),
        (-0.3, 1.0),
        (0.5, 1000.0),
    ],
)
def test_antipodal_pairs_match_the_direct_test_on_noisy_clouds_with_duplicates(cos_theta, scale):
    """The matrix-product pre-filter keeps every pair of the direct N x N test: the same pairs in the same
    order, for cones wide and narrow, none (cos 0), obtuse (cos < 0) and a cloud in millimetres."""
    rng = np.random.default_rng(4)
    points = rng.normal(0.0, 0.03, (160, 3))
    points[150:] = points[:10]  # duplicated points: zero-length lines are never pairs
    normals = points / np.linalg.norm(points, axis=1, keepdims=True) + rng.normal(0.0, 0.2, (160, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    points, max_width = points * scale, 0.085 * scale
    got = antipodal_pairs(points, normals, cos_theta, max_width, chunk=64)
    line = points[:, None, :] - points[None, :, :]
    length = np.linalg.norm(line, axis=-1)
    safe = np.where(length > 0, length, 1.0)
    cos_i = np.einsum("ijk,ik->ij", line, normals) / safe
    cos_j = -np.einsum("ijk,jk->ij", line, normals) / safe
    want = np.argwhere((length > 0) & (length < max_width) & (cos_i >= cos_theta) & (cos_j >= cos_theta))
    assert len(want) > 20
    assert np.array_equal(got, want)


def test_draw_hands_on_kept_pair_frames_gives_the_very_same_poses(box):
    points, normals = box
    pairs = antipodal_pairs(points, normals, DEFAULT_ANTIPODAL.cos_theta, 0.085)
    frames = pair_frames(points, pairs)
    plain = draw_hands(points, pairs, 700, np.random.default_rng(3), 0.0375).poses()
    kept = draw_hands(points, pairs, 700, np.random.default_rng(3), 0.0375, frames).poses()
    assert len(pairs) > 10 and np.array_equal(plain, kept)  # bit for bit: the planner's plans do not move
    # the hands are rigid frames with y along their pair, centred within the offset of its midpoint
    rotations = kept[:, :3, :3]
    assert np.allclose(rotations @ rotations.transpose(0, 2, 1), np.eye(3), atol=1e-9)
    assert np.allclose(np.linalg.det(rotations), 1.0)
    empty = pair_frames(points, np.zeros((0, 2), np.int64))
    assert empty.mid.shape == empty.y.shape == (0, 3)
