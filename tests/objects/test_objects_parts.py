"""Convex parts for MJX: convex, <= 64 vertices, covering the mesh, cavities open; CoACD and its cache."""

import numpy as np
import pytest
import trimesh
from _objects_checks import distance_to_union, inside_any, is_convex_mesh

from gpp.objects import decompose
from gpp.objects.decompose import DecompositionConfig, convex_parts
from gpp.objects.generators import CATEGORIES, generate
from gpp.objects.hulls import hull_mesh, simplify_hull_points
from gpp.objects.model import ObjectModel

SHELLS = ("mug", "bowl", "wine_glass")


@pytest.mark.parametrize("category", sorted(CATEGORIES))
def test_generator_parts_are_convex_small_and_cover_the_mesh(category):
    for index in (0, 1):
        obj = generate(category, index)
        parts = obj.convex_parts
        assert parts and len(parts) <= 40
        for part in parts:
            assert len(part.vertices) <= 64
            assert part.is_watertight and part.volume > 0
            assert is_convex_mesh(part)
        points, _ = trimesh.sample.sample_surface(obj.mesh, 400, seed=index)
        assert distance_to_union(parts, points).max() <= 0.003
        total = sum(p.volume for p in parts)
        assert obj.mesh.volume * 0.999 <= total <= obj.mesh.volume * (2.0 if category in SHELLS else 1.2)
        assert convex_parts(obj) is parts  # generators' parts are used as they are


@pytest.mark.parametrize("category", SHELLS)
def test_cavities_stay_open_in_the_parts(category):
    for index in (0, 1, 2):
        obj = generate(category, index)
        height = obj.mesh.extents[2]
        probes = np.array([[0.0, 0.0, 0.75 * height], [0.0, 0.0, 0.95 * height]])
        assert not inside_any(obj.convex_parts, probes).any()


def test_parts_beyond_the_budget_are_simplified():
    obj = generate("coaster", 0)  # a 32-sided cylinder: 64 hull vertices
    parts = convex_parts(obj, max_vertices=32)
    assert all(len(p.vertices) <= 32 for p in parts)
    assert sum(p.volume for p in parts) > 0.95 * obj.mesh.volume


@pytest.mark.parametrize("category", ["bowl", "wine_glass"])
def test_parts_merge_to_a_budget_and_keep_covering(category):
    obj = generate(category, 1)
    merged = convex_parts(obj, max_parts=8)
    assert len(merged) == 8 < len(obj.convex_parts)
    assert all(len(p.vertices) <= 64 and is_convex_mesh(p) for p in merged)
    points, _ = trimesh.sample.sample_surface(obj.mesh, 400, seed=0)
    assert distance_to_union(merged, points).max() <= 0.003
    height = obj.mesh.extents[2]
    assert not inside_any(merged, np.array([[0.0, 0.0, 0.75 * height]])).any()  # still a cavity at 8 parts
    assert len(convex_parts(obj, max_parts=1)) == 1
    assert convex_parts(obj, max_parts=100) is obj.convex_parts
    with pytest.raises(ValueError):
        decompose.merge_parts([p.vertices for p in obj.convex_parts], 0)


def test_merging_prefers_neighbours():
    """Two touching cubes and a far one: merging to two joins the touching pair."""
    cube = trimesh.creation.box([0.01, 0.01, 0.01]).vertices
    pieces = [cube, cube + [0.01, 0.0, 0.0], cube + [0.1, 0.0, 0.0]]
    merged = decompose.merge_parts(pieces, 2)
    spans = sorted(np.ptp(p[:, 0]) for p in merged)
    np.testing.assert_allclose(spans, [0.01, 0.02])


def test_simplify_hull_points_keeps_extremes():
    points = trimesh.creation.icosphere(subdivisions=3, radius=0.05).vertices
    reduced = simplify_hull_points(points, 64)
    assert len(reduced) <= 64
    assert hull_mesh(reduced).volume > 0.85 * hull_mesh(points).volume
    with pytest.raises(ValueError):
        simplify_hull_points(points, 3)


def _l_shape() -> ObjectModel:
    """A tiny non-convex mesh (two boxes in an L, 12-sided rounded end) that CoACD splits quickly."""
    a = trimesh.creation.box([0.10, 0.02, 0.02])
    b = trimesh.creation.cylinder(radius=0.012, height=0.08, sections=24)
    b.apply_translation([0.04, 0.0, 0.03])
    mesh = trimesh.boolean.union([a, b], engine="manifold")
    return ObjectModel(name="l_shape", category="custom", mesh=mesh)


def test_coacd_decomposition_is_simplified_and_cached(tmp_path, monkeypatch):
    obj = _l_shape()
    parts = convex_parts(obj, max_vertices=12, cache_dir=tmp_path)
    assert len(parts) >= 2  # non-convex: more than one hull
    assert all(len(p.vertices) <= 12 and is_convex_mesh(p) for p in parts)
    files = list(tmp_path.glob(f"{obj.mesh_hash}_*.npz"))
    assert len(files) == 1
    with np.load(files[0], allow_pickle=False) as data:
        assert data["vertices"].shape[1] == 3 and int(data["counts"].sum()) == len(data["vertices"])

    def fail(*args, **kwargs):
        raise AssertionError("CoACD ran again despite the cache")

    monkeypatch.setattr(decompose, "coacd_parts", fail)
    again = convex_parts(obj, max_vertices=12, cache_dir=tmp_path)
    assert len(again) == len(parts)
    for p, q in zip(parts, again, strict=True):
        np.testing.assert_allclose(np.sort(p.vertices, axis=0), np.sort(q.vertices, axis=0))
    assert len(convex_parts(obj, cache_dir=tmp_path, max_parts=1)) == 1
    bigger = convex_parts(obj, max_vertices=64, cache_dir=tmp_path)  # same cache, another vertex budget
    points, _ = trimesh.sample.sample_surface(obj.mesh, 300, seed=0)
    assert distance_to_union(bigger, points).max() <= 0.003


def test_cache_dir_follows_gpp_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("GPP_CACHE", str(tmp_path))
    assert decompose.default_cache_dir() == tmp_path / "hulls"
    assert DecompositionConfig().key() != DecompositionConfig(threshold=0.1).key()
