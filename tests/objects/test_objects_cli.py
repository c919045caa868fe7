"""`gpp objects`: meshes, gallery and summary for a tiny split and a folder; errors exit 1 with the reason."""

import json

import numpy as np
import pytest
import trimesh
from _objects_checks import support_margin

from gpp import cli
from gpp.objects.generators import generate
from gpp.objects.sets import members, set_names


def test_objects_command_writes_meshes_gallery_and_summary(tmp_path, capsys):
    out = tmp_path / "out"
    code = cli.main(
        [
            "objects",
            "--split",
            "test1",
            "--categories",
            "mug",
            "box",
            "--per-category",
            "2",
            "--out",
            str(out),
            "--parts",
        ]
    )
    assert code == 0
    names = sorted(p.name for p in out.glob("*.obj"))
    assert names == ["box_1000.obj", "box_1001.obj", "mug_1000.obj", "mug_1001.obj"]
    import matplotlib.image

    image = matplotlib.image.imread(out / "gallery.png")
    assert image.ndim == 3 and image.shape[0] > 50 and image.shape[1] > 50
    assert image[..., :3].std() > 0.01  # something is drawn
    summary = json.loads((out / "objects.json").read_text())
    assert summary["split"] == "test1" and len(summary["objects"]) == 4
    reloaded = trimesh.load(out / "mug_1000.obj", force="mesh")
    original = generate("mug", 1000)
    assert reloaded.is_watertight
    assert reloaded.volume == pytest.approx(original.mesh.volume, rel=1e-4)
    np.testing.assert_allclose(reloaded.bounds, original.mesh.bounds, atol=1e-6)
    assert "wrote 4 objects" in capsys.readouterr().out
    parts_file = (out / "parts" / "mug_1000.obj").read_text()
    assert parts_file.count("\no part_") == len(original.convex_parts)
    assert summary["objects"][2]["convex_parts"] == len(original.convex_parts)


def test_objects_command_reads_a_folder(tmp_path):
    src = tmp_path / "meshes"
    src.mkdir()
    trimesh.creation.box([0.05, 0.04, 0.03]).export(src / "crate.stl")
    out = tmp_path / "out"
    assert cli.main(["objects", "--objects", str(src), "--out", str(out), "--no-gallery"]) == 0
    assert (out / "crate.obj").exists() and not (out / "gallery.png").exists()
    loaded = trimesh.load(out / "crate.obj", force="mesh")
    assert loaded.bounds[0][2] == pytest.approx(0.0, abs=1e-6) and support_margin(loaded) > 0.01


def test_objects_command_errors(tmp_path, capsys):
    assert cli.main(["objects", "--split", "test9", "--out", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err
    assert "unknown object set 'test9'" in err and all(name in err for name in set_names())
    assert cli.main(["objects", "--out", str(tmp_path / "x")]) == 1
    assert "exactly one of --split" in capsys.readouterr().err
    assert cli.main(["objects", "--objects", str(tmp_path / "none"), "--out", str(tmp_path / "x")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # nothing written on bad input


@pytest.mark.slow
def test_every_split_member_passes_the_checks():
    """All ~1,270 instances of every split and task set: watertight, model frame, stable, parts <= 64."""
    for split in set_names():
        for category, index in members(split):
            obj = generate(category, index)
            assert obj.mesh.is_watertight and obj.mesh.volume > 0, obj.name
            assert obj.mesh.body_count == 1, obj.name
            assert obj.mesh.bounds[0][2] == pytest.approx(0.0, abs=1e-9), obj.name
            assert support_margin(obj.mesh) > 1e-3, obj.name
            assert all(len(p.vertices) <= 64 for p in obj.convex_parts), obj.name
            assert len(obj.mesh.faces) <= 2000, obj.name
