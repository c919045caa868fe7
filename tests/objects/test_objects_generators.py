"""Procedural generators: determinism, watertight model-frame meshes in range, stability, features."""

import numpy as np
import pytest
import trimesh
from _objects_checks import contact_patches, support_margin

from gpp.errors import GppError
from gpp.objects import generators
from gpp.objects.generators import CATEGORIES, COASTER_HEIGHT, TASK_BOTTLE_WIDTH, generate

ALL = sorted(CATEGORIES)
SHAPES = [c for c in ALL if c not in ("block", "coaster", "task_bottle")]
INDICES = (0, 1, 2)


def _radius_by_level(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """Distinct vertex heights and the largest distance from the z axis at each (revolved meshes)."""
    z = np.round(mesh.vertices[:, 2], 9)
    levels = np.unique(z)
    radius = np.hypot(mesh.vertices[:, 0], mesh.vertices[:, 1])
    return levels, np.array([radius[z == level].max() for level in levels])


def test_ten_categories_and_task_objects_are_registered():
    expected = {
        "boat",
        "bottle",
        "box",
        "car",
        "dinosaur",
        "mug",
        "wine_glass",
        "airplane",
        "bowl",
        "stapler",
    }
    assert expected | {"task_bottle", "coaster", "block"} == set(CATEGORIES)
    assert CATEGORIES["mug"] == (0.05, 0.12) and CATEGORIES["wine_glass"] == (0.08, 0.18)


@pytest.mark.parametrize("category", ALL)
def test_generation_is_deterministic(category):
    first = generate(category, 3, seed=7)
    generators._generate_arrays.cache_clear()
    second = generate(category, 3, seed=7)
    np.testing.assert_array_equal(first.mesh.vertices, second.mesh.vertices)
    np.testing.assert_array_equal(first.mesh.faces, second.mesh.faces)
    assert len(first.convex_parts) == len(second.convex_parts)
    assert first.name == f"{category}_3" and first.category == category and first.source is None


@pytest.mark.parametrize("category", ALL)
def test_instances_and_seeds_differ(category):
    base = generate(category, 0)
    for other in (generate(category, 1), generate(category, 0, seed=1)):
        assert not np.allclose(base.mesh.extents, other.mesh.extents, rtol=1e-4)
        assert base.mesh_hash != other.mesh_hash


def test_returned_meshes_are_independent_copies():
    a = generate("mug", 0)
    a.mesh.apply_translation([1.0, 0.0, 0.0])
    assert generate("mug", 0).mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("category", ALL)
@pytest.mark.parametrize("index", INDICES)
def test_watertight_model_frame_size_and_stable(category, index):
    obj = generate(category, index)
    mesh = obj.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume and mesh.volume > 0
    assert mesh.body_count == 1  # one connected object, no floating pieces
    lo, hi = mesh.bounds
    assert lo[2] == pytest.approx(0.0, abs=1e-9)  # bottom at z = 0
    np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9)  # x, y centred
    low, high = CATEGORIES[category]
    if category == "block":
        assert np.all((mesh.extents >= low - 1e-9) & (mesh.extents <= high + 1e-9))
    elif category == "coaster":
        assert low - 1e-9 <= mesh.extents[0] <= high + 1e-9
        assert COASTER_HEIGHT[0] - 1e-9 <= mesh.extents[2] <= COASTER_HEIGHT[1] + 1e-9
    elif category == "task_bottle":
        assert low - 1e-9 <= mesh.extents[2] <= high + 1e-9
        assert mesh.extents[:2].min() >= TASK_BOTTLE_WIDTH[0] - 1e-9
        assert mesh.extents[:2].max() <= TASK_BOTTLE_WIDTH[1] + 1e-9
    else:
        assert low - 1e-9 <= obj.extent <= high + 1e-9
    assert len(mesh.faces) <= 2000
    # rests on its base in the identity pose: centre of mass over the support polygon, with a margin
    assert support_margin(mesh) > 1e-3


def test_sizes_spread_over_the_range():
    extents = np.array([generate("car", i).extent for i in range(12)])
    low, high = CATEGORIES["car"]
    assert extents.min() < low + 0.35 * (high - low) and extents.max() > high - 0.35 * (high - low)


def test_unknown_category_lists_valid_names():
    with pytest.raises(GppError, match="unknown category 'teapot'.*wine_glass"):
        generate("teapot", 0)
    with pytest.raises(ValueError):
        generate("mug", -1)


# --- defining features ------------------------------------------------------------------------------------


@pytest.mark.parametrize("index", INDICES)
def test_mug_has_cavity_and_handle(index):
    mesh = generate("mug", index).mesh
    assert mesh.volume < 0.75 * mesh.convex_hull.volume
    height = mesh.extents[2]
    assert not mesh.contains([[0.0, 0.0, 0.6 * height]])[0]  # open cavity on the axis
    # the handle sticks out on +x beyond the round body
    assert mesh.bounds[1][0] > mesh.bounds[1][1] + 0.15 * mesh.extents[1] / 2


@pytest.mark.parametrize("index", INDICES)
def test_bowl_is_concave_and_wider_at_the_rim(index):
    mesh = generate("bowl", index).mesh
    assert mesh.volume < 0.6 * mesh.convex_hull.volume
    assert not mesh.contains([[0.0, 0.0, 0.7 * mesh.extents[2]]])[0]
    base = mesh.vertices[mesh.vertices[:, 2] < 1e-9]
    assert np.ptp(base[:, 0]) < 0.8 * mesh.extents[0]


@pytest.mark.parametrize("index", INDICES)
def test_wine_glass_has_foot_narrow_stem_and_open_bowl(index):
    mesh = generate("wine_glass", index).mesh
    levels, radius = _radius_by_level(mesh)
    height = mesh.extents[2]
    middle = (levels > 0.05 * height) & (levels < 0.75 * height)
    stem = radius[middle].min()
    assert stem < 0.15 * radius.max()  # narrow stem
    assert radius[0] > 3 * stem  # foot disc
    assert not mesh.contains([[0.0, 0.0, 0.9 * height]])[0]  # open bowl


@pytest.mark.parametrize("category", ["bottle", "task_bottle"])
@pytest.mark.parametrize("index", INDICES)
def test_bottle_has_body_shoulder_and_neck(category, index):
    mesh = generate(category, index).mesh
    top = mesh.vertices[mesh.vertices[:, 2] > 0.9 * mesh.extents[2]]
    assert np.ptp(top[:, 0]) < 0.6 * mesh.extents[0]  # neck much narrower than the body
    assert mesh.volume > 0.9 * mesh.convex_hull.volume * 0.8  # a solid, mostly convex body


@pytest.mark.parametrize("index", INDICES)
def test_car_stands_on_four_wheels(index):
    mesh = generate("car", index).mesh
    assert contact_patches(mesh) == 4
    assert mesh.extents[0] > mesh.extents[1] > 0  # long axis x


@pytest.mark.parametrize("index", range(6))
def test_airplane_has_wings_and_a_tail_fin(index):
    mesh = generate("airplane", index).mesh
    assert mesh.extents[1] > 3 * mesh.extents[2]  # wing span vs height
    highest = mesh.vertices[np.argmax(mesh.vertices[:, 2])]
    assert highest[0] < -0.2 * mesh.extents[0]  # the fin is at the tail (-x)
    near_axis = mesh.vertices[np.abs(mesh.vertices[:, 1]) < 0.05 * mesh.extents[1]]
    assert np.ptp(near_axis[:, 0]) > 0.9 * mesh.extents[0]  # a fuselage along x


@pytest.mark.parametrize("index", INDICES)
def test_stapler_has_two_arms(index):
    mesh = generate("stapler", index).mesh
    x = mesh.bounds[0][0] + 0.75 * mesh.extents[0]
    origin = np.array([[x, 0.0, mesh.bounds[1][2] + 1.0]])
    hits, _, _ = mesh.ray.intersects_location(origin, np.array([[0.0, 0.0, -1.0]]), multiple_hits=True)
    z = np.unique(np.round(hits[:, 2], 7))
    assert len(z) == 4  # enter/leave the top arm, then the base arm


@pytest.mark.parametrize("index", range(6))
def test_dinosaur_stands_on_two_or_four_feet(index):
    mesh = generate("dinosaur", index).mesh
    assert contact_patches(mesh) in (2, 4)
    assert mesh.extents[0] == max(mesh.extents)  # head to tail along x
    assert mesh.volume < 0.6 * mesh.convex_hull.volume  # limbs, neck and tail stick out


@pytest.mark.parametrize("index", INDICES)
def test_boat_has_a_pointed_bow_and_superstructure(index):
    mesh = generate("boat", index).mesh
    bow = mesh.vertices[mesh.vertices[:, 0] > mesh.bounds[1][0] - 0.02 * mesh.extents[0]]
    assert np.ptp(bow[:, 1]) < 0.25 * mesh.extents[1]
    highest = mesh.vertices[np.argmax(mesh.vertices[:, 2])]
    assert highest[0] < 0.3 * mesh.extents[0]  # cabin / mast, not the bow, is the top


def test_boxes_are_convex_with_varied_proportions():
    ratios = []
    for index in range(8):
        mesh = generate("box", index).mesh
        assert mesh.volume > 0.95 * mesh.convex_hull.volume
        e = np.sort(mesh.extents)
        ratios.append(e[0] / e[2])
    assert np.std(ratios) > 0.1


def test_blocks_and_coasters_are_exact_primitives():
    block = generate("block", 4).mesh
    assert block.volume == pytest.approx(np.prod(block.extents), rel=1e-9)
    coaster = generate("coaster", 2).mesh
    radius, height = coaster.extents[0] / 2, coaster.extents[2]
    assert coaster.volume == pytest.approx(np.pi * radius**2 * height, rel=0.01)
