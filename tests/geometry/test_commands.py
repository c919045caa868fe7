"""gpp grasps / gpp places: smoke runs on a tiny box and the error path."""

import json

import numpy as np
import pytest
import trimesh

from gpp.cli import main


def test_missing_or_unreadable_mesh_is_a_clear_error(tmp_path, capsys):
    assert main(["grasps", "--mesh", str(tmp_path / "nope.obj"), "--out", str(tmp_path / "g.json")]) == 1
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.stl"
    bad.write_text("not a mesh")
    assert main(["places", "--mesh", str(bad), "--out", str(tmp_path / "p.json")]) == 1
    assert "bad.stl" in capsys.readouterr().err
    assert main(["grasps", "--mesh", str(tmp_path / "x.step"), "--out", str(tmp_path / "g.json")]) == 1


@pytest.mark.slow
def test_grasps_and_places_commands_write_their_json(tmp_path):
    mesh = tmp_path / "box.obj"
    trimesh.creation.box((0.05, 0.04, 0.07)).export(mesh)
    out = tmp_path / "g.json"
    assert main(["grasps", "--mesh", str(mesh), "--n", "8", "--out", str(out), "--png"]) == 0
    grasps = json.loads(out.read_text())["grasps"]
    assert len(grasps) == 8 and all(g["antipodal"] for g in grasps)
    assert all(0.0 <= g["gq"] <= 1.0 and np.asarray(g["pose"]).shape == (4, 4) for g in grasps)
    assert out.with_suffix(".png").stat().st_size > 1000
    out = tmp_path / "p.json"
    assert main(["places", "--mesh", str(mesh), "--n", "4", "--out", str(out), "--backend", "mujoco"]) == 0
    places = json.loads(out.read_text())["places"]
    assert len(places) == 4
    for place in places:
        pose = np.asarray(place["pose"])
        assert abs(pose[3, 3] - 1.0) < 1e-12 and place["stable_geometric"] and place["stable_physics"]
