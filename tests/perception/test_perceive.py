"""`gpp perceive` on a saved scene (network and ground-truth segmentation) and its input errors."""

import json

import numpy as np
import pytest
from conftest import TINY_COMP, TINY_SEG

from gpp.cli import main
from gpp.perception.checkpoint import save_checkpoint
from gpp.perception.completion import init_completer
from gpp.perception.segmentation import init_segmenter


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    from gpp.objects.generators import generate
    from gpp.sensor.camera import reference_clouds
    from gpp.sim.scenes import Scene, save_scene

    objects = (generate("box", 0), generate("mug", 0))
    poses = np.stack([np.eye(4), np.eye(4)])
    poses[0, :3, 3] = (0.34, -0.06, -0.08)
    poses[1, :3, 3] = (0.44, 0.07, -0.08)
    scene = Scene("canonical", objects, poses, 0)
    directory = tmp_path_factory.mktemp("scene")
    save_scene(scene, directory)
    cloud = reference_clouds([scene])[0]
    np.savez(
        directory / "cloud.npz", points=cloud.points, ids=cloud.ids, normals=cloud.normals, view=cloud.view
    )
    return directory


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    root = tmp_path_factory.mktemp("weights")
    save_checkpoint(root / "seg", init_segmenter(TINY_SEG))
    save_checkpoint(root / "comp", init_completer(TINY_COMP))
    return root


def test_perceive_with_ground_truth_segmentation(scene_dir, weights, tmp_path):
    out = tmp_path / "out"
    assert (
        main(
            [
                "perceive",
                "--scene",
                str(scene_dir),
                "--out",
                str(out),
                "--gt-segmentation",
                "--completer",
                str(weights / "comp"),
            ]
        )
        == 0
    )
    summary = json.loads((out / "perception.json").read_text())
    assert sorted(o["gt_name"] for o in summary["objects"]) == ["box_0", "mug_0"]
    with np.load(out / "object_0.npz", allow_pickle=False) as data:
        assert data["completion_points"].shape == (TINY_COMP.num_points_out, 3)
        assert data["completion_certainty"].shape == (TINY_COMP.num_points_out,)
        np.testing.assert_array_equal(data["segment_certainty"], 1.0)
    assert (out / "object_0.png").read_bytes()[:4] == b"\x89PNG"
    # the scene.json path names the scene as well as its folder
    again = tmp_path / "again"
    args = ["perceive", "--scene", str(scene_dir / "scene.json"), "--out", str(again), "--gt-segmentation"]
    assert main([*args, "--completer", str(weights / "comp")]) == 0
    assert json.loads((again / "perception.json").read_text())["objects"] == summary["objects"]


def test_perceive_with_the_network(scene_dir, weights, tmp_path):
    out = tmp_path / "out"
    assert (
        main(
            [
                "perceive",
                "--scene",
                str(scene_dir),
                "--out",
                str(out),
                "--segmenter",
                str(weights / "seg"),
                "--completer",
                str(weights / "comp"),
            ]
        )
        == 0
    )
    summary = json.loads((out / "perception.json").read_text())
    assert summary["segmentation"] == "network"
    for k, entry in enumerate(summary["objects"]):
        with np.load(out / f"object_{k}.npz", allow_pickle=False) as data:
            assert np.all(data["segment_certainty"] >= 0.6)  # canonical threshold: nothing below it labelled
            assert len(data["segment_points"]) == entry["segment_points"]


def test_perceive_errors(scene_dir, weights, tmp_path, capsys):
    assert main(["perceive", "--scene", str(tmp_path), "--out", str(tmp_path / "o")]) == 1
    assert "scene" in capsys.readouterr().err
    assert (
        main(
            [
                "perceive",
                "--scene",
                str(scene_dir),
                "--out",
                str(tmp_path / "o"),
                "--gt-segmentation",
                "--completer",
                str(tmp_path / "missing"),
            ]
        )
        == 1
    )
    assert "config.json" in capsys.readouterr().err
    assert (
        main(
            [
                "perceive",
                "--scene",
                str(scene_dir),
                "--out",
                str(tmp_path / "o"),
                "--task",
                "juggling",
                "--completer",
                str(weights / "comp"),
            ]
        )
        == 1
    )
    assert "valid tasks" in capsys.readouterr().err
