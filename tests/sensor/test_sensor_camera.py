"""Depth camera: JAX kernel vs trimesh reference, ids on the right surfaces, batching, fixtures, noise."""

import numpy as np
import pytest
import trimesh
from sim.helpers import box_object, primitive_pool, prism_object

from gpp import frames
from gpp.errors import GppError
from gpp.sensor import camera as C
from gpp.sim import scenes as S
from gpp.sim import world as W

JAX = C.CameraConfig(backend="jax")


@pytest.fixture(scope="module")
def scenes():
    return S.make_scenes("packing", primitive_pool(), 2, seed=3)


@pytest.fixture(scope="module")
def jax_clouds(scenes):
    return C.render_clouds(scenes, JAX)


def _pose(x, y, z, yaw=0.0):
    pose = np.eye(4)
    pose[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
    pose[:3, 3] = (x, y, z)
    return pose


def test_camera_geometry():
    (view,) = C.camera_views("canonical")
    assert np.allclose(view.world_from_camera[:3, 3], [0.39, 0.0, frames.TABLE_Z + 0.70])
    assert np.allclose(view.world_from_camera[:3, 2], [0, 0, -1])  # looks down
    assert len(C.camera_views("packing")) == 2
    workspace, row = C.camera_views("blocks")  # the blocks row has its own view (as the packing box)
    assert np.allclose(row.world_from_camera[:3, 3], [-0.39, 0.0, frames.TABLE_Z + 0.70])
    assert np.allclose(row.world_from_camera[:3, :3], workspace.world_from_camera[:3, :3])
    rays = C.pixel_rays(C.CameraConfig())
    assert rays.shape == (128 * 128, 3) and np.allclose(rays[:, 2], 1.0)
    assert np.isclose(rays[:, 0].max(), 63.5 / 220.0)
    with pytest.raises(GppError, match="valid backends"):
        C.CameraConfig(backend="opengl")


def test_jax_matches_trimesh_reference(scenes, jax_clouds):
    for cloud, ref in zip(jax_clouds, C.reference_clouds(scenes), strict=True):
        assert len(cloud.points) > 1000
        assert len(cloud.points) == len(ref.points)  # same pixels hit (both pixel ordered)
        assert np.mean(cloud.ids == ref.ids) > 0.999
        same = cloud.ids == ref.ids
        assert np.abs(cloud.points[same] - ref.points[same]).max() < 1e-4  # m (float32 kernel)
        assert (
            np.mean(np.sum(cloud.normals[same] * ref.normals[same], axis=1) > 0.999) > 0.995
        )  # edge pixels may hit the neighbouring face
        assert np.all(cloud.points[:, 2] > frames.TABLE_Z + 0.005)  # table points removed


def test_points_lie_on_the_object_their_id_names(scenes, jax_clouds):
    for scene, cloud in zip(scenes, jax_clouds, strict=True):
        for index, mesh in enumerate(scene.posed_meshes()):
            mine = cloud.points[cloud.ids == index]
            assert len(mine) > 0
            _, distance, _ = trimesh.proximity.closest_point(mesh, mine)
            assert distance.max() < 1e-3
        # normals are unit and face the camera that saw the point
        origins = np.stack([v.world_from_camera[:3, 3] for v in C.camera_views(scene.task)])[cloud.view]
        assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-5)
        assert np.all(np.sum(cloud.normals * (origins - cloud.points), axis=1) > 0)


def test_batched_equals_per_scene(scenes, jax_clouds):
    for scene, batched in zip(scenes, jax_clouds, strict=True):
        (single,) = C.render_clouds([scene], JAX)
        # same pixels and ids; coordinates equal up to float32 rounding of a differently vectorised program
        assert np.array_equal(single.ids, batched.ids) and np.array_equal(single.view, batched.view)
        assert np.abs(single.points - batched.points).max() < 1e-6
        assert np.abs(single.normals - batched.normals).max() < 1e-5


def test_bruteforce_kernel_agrees_with_raster():
    obj = box_object("b", (0.06, 0.05, 0.04))
    scene = S.Scene("canonical", (obj,), _pose(0.40, 0.02, frames.TABLE_Z, 0.4)[None], 0)
    (raster,) = C.render_clouds([scene], JAX)
    (brute,) = C.render_clouds([scene], C.CameraConfig(backend="jax", method="bruteforce"))
    assert len(raster.points) == len(brute.points) > 100
    assert np.array_equal(raster.ids, brute.ids)
    assert np.abs(raster.points - brute.points).max() < 1e-5


def test_occlusion_and_fixtures():
    """A box on a coaster: the coaster top shows as fixture points (-1) around the box, at its height."""
    coaster = W.Fixture("coaster_0", "cylinder", (0.05, 0.005), (0.40, 0.0, frames.TABLE_Z + 0.005))
    obj = prism_object("p", 0.02, 0.05, sections=8)
    scene = S.Scene("bottles", (obj,), _pose(0.40, 0.0, frames.TABLE_Z + 0.01)[None], 0, (coaster,))
    for cloud in (C.render_clouds([scene], JAX)[0], C.reference_clouds([scene])[0]):
        fixture = cloud.points[cloud.ids == -1]
        assert len(fixture) > 200
        assert np.allclose(fixture[:, 2], frames.TABLE_Z + 0.01, atol=2e-4)
        radius = np.hypot(fixture[:, 0] - 0.40, fixture[:, 1])
        assert radius.max() <= 0.0501 and radius.min() >= 0.019  # the prism hides the coaster's centre
        top = cloud.points[cloud.ids == 0]
        assert np.allclose(top[:, 2].max(), frames.TABLE_Z + 0.06, atol=1e-4)


def test_noise_model_is_seeded():
    obj = box_object("b", (0.08, 0.08, 0.04))
    scene = S.Scene("canonical", (obj,), _pose(0.40, 0.0, frames.TABLE_Z)[None], 5)
    exact = C.render_clouds([scene], JAX)[0]
    noise = C.NoiseConfig(depth_sigma=0.002, dropout=0.2, normal_sigma_deg=5.0)
    for backend in ("jax", "embree"):
        config = C.CameraConfig(backend=backend, noise=noise, noise_seed=1)
        a = C.render_clouds([scene], config)[0]
        b = C.render_clouds([scene], config)[0]
        assert np.array_equal(a.points, b.points)
        kept = len(a.points) / len(exact.points)
        assert 0.7 < kept < 0.9
        top = a.points[np.abs(a.normals[:, 2]) > 0][:, 2]
        spread = np.std(top[np.abs(top - (frames.TABLE_Z + 0.04)) < 0.01])
        assert 0.001 < spread < 0.003
