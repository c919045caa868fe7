"""Completion fused with the observation (gpp.perception.pipeline.fuse_observation and its depth-image
helpers) on a synthetic view: a sensed square patch under the canonical camera."""

import numpy as np

from gpp.frames import TABLE_Z
from gpp.perception.pipeline import (
    PerceivedObject,
    depth_image,
    fuse_observation,
    fused_support,
    in_seen_free_space,
)
from gpp.sensor.camera import CameraConfig, camera_views, pixel_rays

CAMERA = CameraConfig()
WORLD_FROM_CAMERA = camera_views("canonical", CAMERA)[0].world_from_camera
TOP = TABLE_Z + 0.05  # m, height of the sensed patch (the top face of an object)


def _patch(half: float = 0.02) -> np.ndarray:
    """Sensed points of a horizontal square patch at z = TOP under the camera, one per pixel ray."""
    rays = pixel_rays(CAMERA) @ WORLD_FROM_CAMERA[:3, :3].T
    origin = WORLD_FROM_CAMERA[:3, 3]
    t = (TOP - origin[2]) / rays[:, 2]
    points = origin + t[:, None] * rays
    centre = origin[:2]
    keep = np.all(np.abs(points[:, :2] - centre) <= half, axis=1)
    return points[keep]


def test_depth_image_holds_the_patch_and_the_table_elsewhere():
    patch = _patch()
    depth = depth_image(patch, WORLD_FROM_CAMERA, CAMERA)
    camera_height = WORLD_FROM_CAMERA[2, 3]
    assert depth.shape == (CAMERA.height, CAMERA.width)
    np.testing.assert_allclose(depth[64, 64], camera_height - TOP, atol=1e-6)
    np.testing.assert_allclose(
        depth[0, 0], camera_height - TABLE_Z, atol=1e-6
    )  # depth along the optical axis
    assert np.sum(np.isclose(depth, camera_height - TOP, atol=1e-6)) == len(patch)


def test_free_space_is_in_front_of_the_seen_surface_only():
    depth = depth_image(_patch(), WORLD_FROM_CAMERA, CAMERA)
    centre = WORLD_FROM_CAMERA[:3, 3].copy()
    above = np.array([centre[0], centre[1], TOP + 0.01])  # between the camera and the patch
    below = np.array([centre[0], centre[1], TOP - 0.01])  # behind the patch: unseen
    on = np.array([centre[0], centre[1], TOP + 0.002])  # within the margin
    beside = np.array([centre[0] + 0.06, centre[1], TABLE_Z + 0.01])  # over the seen table, in front of it
    outside = np.array([centre[0] + 1.0, centre[1], TOP + 0.01])  # not in the image
    carved = in_seen_free_space(
        np.stack([above, below, on, beside, outside]), depth, WORLD_FROM_CAMERA, CAMERA
    )
    assert carved.tolist() == [True, False, False, True, False]


def test_fusion_drops_seen_empty_space_and_replaces_seen_surface_by_sensed_points():
    patch = _patch()
    rng = np.random.default_rng(0)
    centre = WORLD_FROM_CAMERA[:3, 3]
    # completion: 300 points near the seen top (1-3 mm under it), 300 on the unseen bottom, 100 floating above
    near = patch[rng.choice(len(patch), 300)] - np.array([0.0, 0.0, 0.002])
    bottom = np.column_stack([rng.uniform(-0.02, 0.02, (300, 2)) + centre[:2], np.full(300, TABLE_Z + 0.001)])
    floating = np.column_stack([rng.uniform(-0.02, 0.02, (100, 2)) + centre[:2], np.full(100, TOP + 0.02)])
    completed = np.concatenate([near, bottom, floating]).astype(np.float32)
    obj = PerceivedObject(
        slot=0,
        segment_points=patch.astype(np.float32),
        segment_certainty=np.full(len(patch), 0.9, np.float32),
        completion_points=completed,
        completion_certainty=np.full(len(completed), 0.5, np.float32),
        completion_segmentation_certainty=np.full(len(completed), 0.8, np.float32),
        gt_id=0,
    )
    normals = np.tile([0.0, 0.0, 1.0], (len(completed), 1))
    depth = depth_image(patch, WORLD_FROM_CAMERA, CAMERA)
    fused = fuse_observation(obj, normals, depth, WORLD_FROM_CAMERA, CAMERA, 512, rng)
    assert fused.points.shape == (512, 3) and fused.normals.shape == (512, 3)
    assert not np.any(fused.points[:, 2] > TOP + 0.01)  # floating points were carved
    sensed = fused.observed
    np.testing.assert_allclose(fused.points[sensed, 2], TOP, atol=1e-6)  # sensed rows are patch points
    np.testing.assert_array_equal(fused.completion_certainty[sensed], 1.0)
    np.testing.assert_allclose(fused.segmentation_certainty[sensed], 0.9)
    np.testing.assert_allclose(fused.points[~sensed, 2], TABLE_Z + 0.001, atol=1e-6)  # bottom kept
    np.testing.assert_allclose(fused.completion_certainty[~sensed], 0.5)
    # the sensed top replaces the 300 near points: about 300 of the 600 remaining rows
    assert 0.35 < sensed.mean() < 0.65
    np.testing.assert_allclose(np.abs(fused.normals[sensed, 2]), 1.0, atol=1e-3)
    assert np.all(fused.normals[sensed, 2] > 0)  # oriented towards the camera
    # fused_support: every point the fused cloud draws from (no floating point), without the draws
    support = fused_support(obj, depth, WORLD_FROM_CAMERA, CAMERA)
    assert len(support) == 300 + len(patch) and not np.any(support[:, 2] > TOP + 0.01)
    rows = {tuple(p) for p in np.round(support, 6)}
    assert all(tuple(p) in rows for p in np.round(np.asarray(fused.points, np.float64), 6))


def test_gt_seg_episodes_plan_on_fused_clouds_and_raw_completions_on_request(tmp_path):
    """One canonical scene with the shipped completion: the fused planning clouds keep the completion's size,
    carry sensed rows (Ubar = 1, exactly on the segment) and completed rows; fuse_observation=False gives
    the raw completion. Compared on the same scene and perception seed."""
    from gpp.evaluation.episodes import EpisodeConfig, RunOptions, _Runner
    from gpp.evaluation.results import ResultsLog

    clouds = {}
    for fuse in (True, False):
        config = EpisodeConfig(perception="gt-seg", motion_planning=False, fuse_observation=fuse)
        runner = _Runner(
            config,
            0,
            RunOptions(batch=1, workers=1, show_progress=False),
            ResultsLog(tmp_path / "r.jsonl"),
            None,
        )
        episode = runner._start(0)
        (cycle,) = runner._sense_and_perceive([episode])
        clouds[fuse] = cycle
    fused, raw = clouds[True], clouds[False]
    assert fused.gt_ids == raw.gt_ids and len(fused.objects) >= 1
    sensed_rows = 0
    for obj_fused, obj_raw in zip(fused.objects, raw.objects, strict=True):
        assert obj_fused.cloud.shape == obj_raw.cloud.shape == (1024, 3)
        np.testing.assert_allclose(np.linalg.norm(obj_fused.normals, axis=1), 1.0, atol=1e-4)
        sensed = obj_fused.uncertainty == 1.0
        sensed_rows += int(sensed.sum())
        assert np.all(obj_raw.uncertainty < 1.0)  # raw completion: calibrated Ubar, never exactly 1
        assert 0 < sensed.sum() < 1024  # both sensed and completed rows
    assert sensed_rows > 0
