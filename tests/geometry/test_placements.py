"""Support facets, temporary places and both stability judges."""

import numpy as np
import trimesh

from gpp import frames
from gpp.geometry.physics_stability import judge_placements_physics
from gpp.geometry.placements import (
    is_stable_geometric,
    placements_from_poses,
    sample_temporary_places,
    stable_resting_batch,
    support_facets,
)
from gpp.geometry.reference import np_is_stable_geometric
from gpp.objects.model import ObjectModel
from gpp.objects.sets import to_model_frame

AGREEMENT_TOLERANCE = 0.10  # the hull-free JAX test may call up to 10% of random tilted poses differently


def test_cylinder_stable_placements_are_its_caps_and_its_side():
    cylinder = trimesh.creation.cylinder(radius=0.03, height=0.10, sections=24)
    facets = support_facets(cylinder.vertices)
    normals = facets.normals
    caps = np.abs(normals[:, 2]) > 1 - 1e-9
    side = np.abs(normals[:, 2]) < 1e-9
    assert np.all(caps | side), "every supporting facet is a cap or a side face"
    assert sorted(np.sign(normals[caps, 2]).tolist()) == [-1.0, 1.0], "both caps, once each"
    assert side.sum() == 24, "each flat of the 24-sided side supports the cylinder"


def test_box_tilted_30_degrees_on_an_edge_is_unstable_under_both_judges():
    mesh = to_model_frame(trimesh.creation.box((0.06, 0.04, 0.10)))
    obj = ObjectModel("box", "box", mesh, convex_parts=(mesh,))
    angle = np.radians(30.0)
    rotation = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    tilted = np.eye(4)
    tilted[:3, :3] = rotation
    tilted[2, 3] = -(mesh.vertices @ rotation.T)[:, 2].min()  # resting on an edge, table at z = 0
    flat = np.eye(4)
    points = mesh.sample(3000, seed=0) if "seed" in mesh.sample.__code__.co_varnames else mesh.sample(3000)
    place = lambda pose: points @ pose[:3, :3].T + pose[:3, 3]  # noqa: E731
    assert not is_stable_geometric(place(tilted), table_z=0.0)
    assert is_stable_geometric(place(flat), table_z=0.0)
    cylinder = to_model_frame(trimesh.creation.cylinder(radius=0.03, height=0.08, sections=16))
    upright = ObjectModel("cylinder", "custom", cylinder, convex_parts=(cylinder,))
    # one batched rollout over two objects and three placements
    judged, standing = judge_placements_physics(
        [obj, upright], [np.stack([flat, tilted]), flat[None]], table_z=0.0
    )
    assert judged.stable.tolist() == [True, False]
    assert judged.rotation[1] > np.radians(20.0), "the tilted box falls onto a face"
    assert standing.stable.tolist() == [True] and standing.translation[0] < 0.005


def test_temporary_places_rest_on_the_table_at_the_temporary_position(box):
    points, _ = box
    places = sample_temporary_places(points, 12, 0)
    assert len(places) == 12
    for pose, triangle in zip(places.placed_from_cloud, places.support_triangles, strict=True):
        placed = points @ pose[:3, :3].T + pose[:3, 3]
        assert abs(placed[:, 2].min() - frames.TABLE_Z) < 1e-6
        assert np.allclose(placed.mean(axis=0)[:2], frames.TEMPORARY_PLACE_XY, atol=1e-6)
        assert np.all(np.abs(placed[triangle, 2] - frames.TABLE_Z) < 1e-6), "the contact triangle is down"
        assert np_is_stable_geometric(placed, frames.TABLE_Z)
    again = sample_temporary_places(points, 12, 0)
    assert np.array_equal(places.placed_from_cloud, again.placed_from_cloud)


def test_jax_stability_test_agrees_with_the_hull_judge(box):
    points, _ = box
    rng = np.random.default_rng(0)
    sampled = sample_temporary_places(points, 20, 1).placed_from_cloud
    from gpp.transforms import np_pose, np_random_rotation

    random = np.stack([np_pose(np_random_rotation(rng), np.zeros(3)) for _ in range(60)])
    poses = np.concatenate([sampled, random])
    got = np.asarray(stable_resting_batch(points, np.ones(len(points), bool), poses.astype(np.float32)))
    want = np.array([np_is_stable_geometric(points @ p[:3, :3].T + p[:3, 3]) for p in poses])
    assert got[:20].all() and want[:20].all(), "sampled places are stable under both"
    assert np.mean(got != want) <= AGREEMENT_TOLERANCE
    assert not np.any(want & ~got), "the JAX test is implied by the hull test"


def test_placements_from_poses_finds_the_contact_triangle(box):
    points, _ = box
    places = sample_temporary_places(points, 5, 2)
    found = placements_from_poses(points, places.placed_from_cloud)
    for pose, triangle in zip(found.placed_from_cloud, found.support_triangles, strict=True):
        assert np.all(triangle >= 0)
        placed = points @ pose[:3, :3].T + pose[:3, 3]
        assert np.all(placed[triangle, 2] - placed[:, 2].min() < 1e-6)
