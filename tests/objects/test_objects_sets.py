"""Object sets: split counts, disjointness, sampling, mesh folders with repair, and every error case."""

import numpy as np
import pytest
import trimesh

from gpp.errors import GppError
from gpp.objects.sets import (
    SPLIT_COUNTS,
    SPLITS,
    TASK_SETS,
    load_mesh_folder,
    load_object_set,
    members,
    sample_objects,
)

# DESIGN.md ("Splits"): train/test counts per category, test2 novel categories
DESIGN_COUNTS = {
    "train": {"boat": 23, "bottle": 56, "box": 19, "car": 52, "dinosaur": 21, "mug": 56, "wine_glass": 36},
    "test1": {"boat": 7, "bottle": 18, "box": 6, "car": 17, "dinosaur": 7, "mug": 19, "wine_glass": 12},
    "test2": {"airplane": 74, "bowl": 31, "stapler": 30},
}


def test_split_counts_at_least_design():
    assert SPLITS == ("train", "test1", "test2")
    for split, counts in DESIGN_COUNTS.items():
        listed = members(split)
        for category, count in counts.items():
            assert sum(c == category for c, _ in listed) >= count
        assert {c for c, _ in listed} == set(counts)
    assert set(SPLIT_COUNTS) == set(SPLITS)


def test_train_and_test1_are_disjoint_instances():
    train, test1 = set(members("train")), set(members("test1"))
    assert not train & test1
    assert {c for c, _ in train} == {c for c, _ in test1}
    a = load_object_set("train", categories=["mug"])
    b = load_object_set("test1", categories=["mug"])
    assert not {o.mesh_hash for o in a} & {o.mesh_hash for o in b}
    assert len({o.name for o in a + b}) == len(a) + len(b)


def test_task_sets():
    for name in ("bottles", "coasters", "blocks"):
        assert name in TASK_SETS
    bottles = load_object_set("bottles")
    assert bottles and all(o.category == "task_bottle" for o in bottles)
    assert not set(members("bottles")) & set(members("bottles_train"))


def test_load_object_set_filters_and_is_seeded():
    objects = load_object_set("test2", categories=["stapler"], seed=3)
    assert len(objects) == 30 and all(o.category == "stapler" for o in objects)
    again = load_object_set("test2", categories=["stapler"], seed=3)
    other = load_object_set("test2", categories=["stapler"], seed=4)
    assert [o.mesh_hash for o in objects] == [o.mesh_hash for o in again]
    assert objects[0].mesh_hash != other[0].mesh_hash


def test_set_errors_name_the_valid_choices():
    with pytest.raises(GppError, match="unknown object set 'test3'.*test1.*test2.*train"):
        load_object_set("test3")
    with pytest.raises(GppError, match="exactly one"):
        load_object_set()
    with pytest.raises(GppError, match="exactly one"):
        load_object_set("test1", objects_dir="/tmp")
    with pytest.raises(GppError, match="'bowl' is not in 'test1'.*boat.*wine_glass"):
        load_object_set("test1", categories=["bowl"])
    with pytest.raises(GppError, match="unknown category 'teapot'"):
        load_object_set("test2", categories=["teapot"])


def test_sample_objects_draws_distinct_members_reproducibly():
    drawn = sample_objects("test1", 6, np.random.default_rng(5))
    assert len({o.name for o in drawn}) == 6
    assert [o.name for o in sample_objects("test1", 6, np.random.default_rng(5))] == [o.name for o in drawn]
    assert [o.name for o in sample_objects("test1", 6, np.random.default_rng(6))] != [o.name for o in drawn]
    names = {f"{c}_{i}" for c, i in members("test1")}
    assert {o.name for o in drawn} <= names
    pool = load_object_set("test2", categories=["bowl"])
    picked = sample_objects(pool, 3, np.random.default_rng(0))
    assert len({o.name for o in picked}) == 3 and all(o in pool for o in picked)
    with pytest.raises(GppError, match="cannot draw 32"):
        sample_objects(pool, 32, np.random.default_rng(0))
    with pytest.raises(GppError, match="cannot draw 100"):
        sample_objects("coasters", 100, np.random.default_rng(0))


# --- folders of meshes ------------------------------------------------------------------------------------


def _box(offset=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    mesh = trimesh.creation.box([0.04, 0.03, 0.02])
    mesh.apply_translation(offset)
    return mesh


def test_folder_loads_obj_stl_ply_into_the_model_frame(tmp_path):
    _box((0.3, -0.2, 0.5)).export(tmp_path / "a_box.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.05, sections=16).export(tmp_path / "can.obj")
    trimesh.creation.icosphere(subdivisions=1, radius=0.03).export(tmp_path / "ball.ply")
    (tmp_path / "notes.txt").write_text("not a mesh")
    objects = load_object_set(objects_dir=tmp_path)
    assert [o.name for o in objects] == ["a_box", "ball", "can"]
    for obj in objects:
        assert obj.category == "custom" and obj.source.startswith(str(tmp_path))
        assert obj.mesh.is_watertight and obj.mesh.volume > 0 and obj.convex_parts is None
        lo, hi = obj.mesh.bounds
        assert lo[2] == pytest.approx(0.0, abs=1e-9)
        np.testing.assert_allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9)
    np.testing.assert_allclose(objects[0].mesh.extents, [0.04, 0.03, 0.02], atol=1e-6)  # STL is float32


def test_folder_repairs_holes_and_inverted_normals(tmp_path):
    holed = _box()
    holed.update_faces(np.arange(1, len(holed.faces)))  # drop one triangle: not watertight
    assert not holed.is_watertight
    holed.export(tmp_path / "holed.ply")
    inverted = _box()
    inverted.invert()
    assert inverted.volume < 0
    inverted.export(tmp_path / "inverted.stl")
    with_warnings = load_mesh_folder(tmp_path)
    assert sorted(o.name for o in with_warnings) == ["holed", "inverted"]
    for obj in with_warnings:
        assert obj.mesh.is_watertight and obj.mesh.volume == pytest.approx(0.04 * 0.03 * 0.02, rel=1e-6)


def test_unrepairable_and_unreadable_meshes_are_skipped_with_a_warning(tmp_path):
    _box().export(tmp_path / "good.obj")
    tube = trimesh.creation.cylinder(radius=0.02, height=0.05, sections=16)
    sides = np.abs(tube.face_normals[:, 2]) < 0.5
    tube.update_faces(np.nonzero(sides)[0])  # an open tube: fill_holes closes only 3- and 4-sided holes
    tube.export(tmp_path / "open.stl")
    (tmp_path / "garbage.obj").write_text("this is not a mesh\n")
    with pytest.warns(UserWarning) as caught:
        objects = load_mesh_folder(tmp_path)
    assert [o.name for o in objects] == ["good"]
    messages = " ".join(str(w.message) for w in caught)
    assert "open.stl" in messages and "garbage.obj" in messages


def test_a_mesh_in_millimetres_is_skipped_with_the_hint_not_a_crash(tmp_path):
    from gpp.geometry.mesh_io import load_mesh_arg

    _box().export(tmp_path / "good.obj")
    millimetres = _box()
    millimetres.apply_scale(1000.0)  # 40 x 30 x 20 "m": what a CAD export in mm reads as
    millimetres.export(tmp_path / "in_mm.stl")
    with pytest.warns(UserWarning, match=r"in_mm.stl: its longest extent is 40 m.*scaling by 0.001"):
        objects = load_mesh_folder(tmp_path)
    assert [o.name for o in objects] == ["good"]
    with pytest.raises(GppError, match=r"cannot use mesh file .*in_mm.stl.*millimetres"):
        load_mesh_arg(tmp_path / "in_mm.stl")


def test_folder_errors(tmp_path):
    with pytest.raises(GppError, match="does not exist"):
        load_mesh_folder(tmp_path / "missing")
    with pytest.raises(GppError, match=r"no mesh files.*\.obj, \.stl, \.ply"):
        load_mesh_folder(tmp_path)
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.warns(UserWarning, match="flat.obj"), pytest.raises(GppError, match="no usable meshes"):
        load_mesh_folder(tmp_path)
    (tmp_path / "file.stl").write_text("x")
    with pytest.raises(GppError, match="is not a folder"):
        load_mesh_folder(tmp_path / "file.stl")


def test_sample_objects_from_a_folder(tmp_path):
    for k in range(3):
        _box((0.0, 0.0, 0.01 * k)).export(tmp_path / f"box{k}.stl")
    drawn = sample_objects(tmp_path, 2, np.random.default_rng(0))
    assert len({o.name for o in drawn}) == 2 and all(o.category == "custom" for o in drawn)
    assert [o.name for o in sample_objects(str(tmp_path), 2, np.random.default_rng(0))] == [
        o.name for o in drawn
    ]
    with pytest.raises(GppError, match="unknown object set"):
        sample_objects(str(tmp_path / "no_such_dir"), 1, np.random.default_rng(0))


def test_repeated_stems_get_unique_names(tmp_path):
    _box().export(tmp_path / "part.obj")
    _box().export(tmp_path / "part.stl")
    assert sorted(o.name for o in load_mesh_folder(tmp_path)) == ["part_obj", "part_stl"]
