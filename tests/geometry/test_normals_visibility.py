"""Visibility-oriented normals of completed clouds (gpp.geometry.normals) and the sampler's voxel-cube
collision model (gpp.geometry.grasps.SamplerGripper)."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from gpp.geometry.antipodal import AntipodalConfig
from gpp.geometry.cloud import estimate_normals
from gpp.geometry.collision import hand_collides
from gpp.geometry.grasps import GraspSamplerConfig, SamplerGripper
from gpp.geometry.gripper import DEFAULT_GRIPPER
from gpp.geometry.normals import occluded_from, visibility_normals


def _occluded_loop(points, viewpoint, radius):
    out = np.zeros(len(points), bool)
    for j, q in enumerate(points):
        d = q - viewpoint
        for p in points:
            if np.sum((q - p) ** 2) <= radius**2:
                continue
            o = p - viewpoint
            proj = o @ d
            if proj <= 0 or proj >= d @ d:
                continue
            closest = viewpoint + proj / (d @ d) * d
            if np.sum((closest - p) ** 2) < radius**2:
                out[j] = True
                break
    return out


def test_occlusion_kernel_matches_the_reference_loop():
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.05, 0.05, (60, 3)).astype(np.float32)
    viewpoint = np.array([0.0, 0.0, 1.0], np.float32)
    got = np.asarray(occluded_from(jnp.asarray(points), jnp.ones(60, bool), jnp.asarray(viewpoint), 0.01))
    np.testing.assert_array_equal(got, _occluded_loop(points.astype(np.float64), viewpoint, 0.01))
    assert 0 < got.sum() < 60


def _bowl(n: int = 700, outer: float = 0.05, inner: float = 0.042):
    """A hemispherical bowl shell (rim up, 8 mm wall): (N, 3) points, inner-surface mask, unit sphere dirs."""
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(2 * n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dirs[:, 2] = -np.abs(dirs[:, 2])  # the lower hemisphere
    points = np.concatenate([outer * dirs[:n], inner * dirs[n:]])
    is_inner = np.arange(2 * n) >= n
    return points, is_inner, dirs


def test_visibility_normals_turn_the_inner_surface_inwards_where_the_centroid_rule_fails():
    points, is_inner, dirs = _bowl()
    visible = visibility_normals(points)
    centroid = np.asarray(estimate_normals(jnp.asarray(points, jnp.float32), jnp.ones(len(points), bool)))
    deep = is_inner & (points[:, 2] < -0.035)  # the inner bottom: faces up, the centroid is above it
    inward_visible = np.mean(np.sum(visible[deep] * -dirs[deep], axis=1) > 0)
    inward_centroid = np.mean(np.sum(centroid[deep] * -dirs[deep], axis=1) > 0)
    assert inward_visible > 0.8
    assert inward_centroid < 0.2
    outer = ~is_inner & (points[:, 2] < -0.02)
    assert np.mean(np.sum(visible[outer] * dirs[outer], axis=1) > 0) > 0.8
    np.testing.assert_allclose(np.linalg.norm(visible, axis=1), 1.0, atol=1e-5)


def test_sampler_gripper_grows_the_collision_boxes_but_not_the_closing_region():
    near_finger = np.array([[0.0, -0.041, 0.0]], np.float32)  # in the closing region, 1.5 mm from a finger
    pose, mask = np.eye(4, dtype=np.float32), np.ones(1, bool)
    assert not bool(hand_collides(near_finger, mask, pose, DEFAULT_GRIPPER))
    grown = GraspSamplerConfig().antipodal.gripper
    assert isinstance(grown, SamplerGripper) and grown.collision_margin == 0.0025
    assert bool(hand_collides(near_finger, mask, pose, grown))
    assert grown.closing_half_extents == DEFAULT_GRIPPER.closing_half_extents
    far = np.array([[0.0, -0.039, 0.0]], np.float32)
    assert not bool(hand_collides(far, mask, pose, grown))


def test_sampler_config_wraps_any_antipodal_config_and_keeps_its_cone():
    config = dataclasses.replace(GraspSamplerConfig(), antipodal=AntipodalConfig(cone_half_angle_deg=5.0))
    assert config.antipodal.cone_half_angle_deg == 5.0
    assert config.antipodal.gripper.collision_margin == 0.0025
    assert GraspSamplerConfig(collision_margin=0.0).antipodal.gripper.collision_boxes().tolist() == (
        DEFAULT_GRIPPER.collision_boxes().tolist()
    )
    assert hash(config) == hash(dataclasses.replace(config))
    with pytest.raises(ValueError, match="collision_margin"):
        GraspSamplerConfig(collision_margin=-0.001)
