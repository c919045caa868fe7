"""Host placement geometry: rotations between directions and stable support facets."""

import numpy as np
import trimesh
from _task_clouds import surface_points

from gpp.tasks.placement import facet_down_rotation, rotation_between, support_facets
from gpp.transforms import np_random_rotation


def test_rotation_between_maps_directions(rng: np.random.Generator) -> None:
    for _ in range(50):
        a, b = rng.normal(size=3), rng.normal(size=3)
        r = rotation_between(a, b)
        np.testing.assert_allclose(r @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(r), 1.0)
    for a in (np.array([0.0, 0.0, 1.0]), np.array([1.0, 2.0, 3.0])):  # opposite directions
        r = rotation_between(a, -a)
        np.testing.assert_allclose(r @ a, -a, atol=1e-12)
        assert np.isclose(np.linalg.det(r), 1.0)


def test_box_has_six_support_facets(rng: np.random.Generator) -> None:
    rotation = np_random_rotation(rng)
    points = surface_points(trimesh.creation.box(extents=(0.05, 0.08, 0.03)), 800) @ rotation.T
    normals, areas = support_facets(points)
    assert len(normals) == 6
    # Largest faces first: the two 0.05 x 0.08 faces, along the box's third axis.
    assert np.allclose(np.abs(normals[:2] @ rotation[:, 2]), 1.0, atol=1e-3)
    assert np.allclose(areas[:2], 0.05 * 0.08, rtol=0.1)  # samples miss the corners
    down = facet_down_rotation(normals[0])
    np.testing.assert_allclose(down @ normals[0], [0.0, 0.0, -1.0], atol=1e-12)


def test_obtuse_prism_excludes_the_tipping_face() -> None:
    # Triangle A(0,0) B(1,0) C(3,1): the centroid (4/3, 1/3) projects outside edge AB, so the face on AB
    # (outward normal -y) cannot support the prism; the other two sides and both caps can.
    triangle = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 1.0]]) * 0.05
    points = np.array([[x, y, z] for x, y in triangle for z in (0.0, 0.04)])
    normals, _ = support_facets(points)
    assert len(normals) == 4
    assert not np.any(normals @ np.array([0.0, -1.0, 0.0]) > 0.99)
    assert np.sum(np.abs(normals[:, 2]) > 0.99) == 2
