"""`gpp scene`: writes scene.json, cloud.npz and scene.png; batches; clear errors."""

import numpy as np
import trimesh

from gpp import cli, frames
from gpp.sim.scenes import load_scene


def test_scene_command_writes_scene_cloud_and_picture(tmp_path, capsys):
    out = tmp_path / "blocks"
    assert cli.main(["scene", "--task", "blocks", "--seed", "2", "--out", str(out), "--batch", "2"]) == 0
    for sub in ("scene_000", "scene_001"):
        folder = out / sub
        assert (folder / "scene.png").stat().st_size > 10_000
        scene = load_scene(folder)
        assert scene.task == "blocks" and len(scene.objects) == 5
        with np.load(folder / "cloud.npz", allow_pickle=False) as cloud:
            points, ids, normals = cloud["points"], cloud["ids"], cloud["normals"]
        assert points.shape == normals.shape and points.shape[0] == ids.shape[0] > 200
        assert set(np.unique(ids)) <= set(range(-1, 5))
        assert np.all(points[:, 2] > frames.TABLE_Z + 0.005)
        # every object's points lie on its mesh at its saved pose
        for index, mesh in enumerate(scene.posed_meshes()):
            mine = points[ids == index]
            if len(mine):
                assert trimesh.proximity.closest_point(mesh, mine)[1].max() < 1e-3
    assert "scene_001" in capsys.readouterr().out


def test_scene_command_errors(tmp_path, capsys):
    assert cli.main(["scene", "--task", "stacking", "--out", str(tmp_path)]) == 1
    assert "valid tasks: blocks, bottles, canonical, packing" in capsys.readouterr().err
    assert cli.main(["scene", "--objects", str(tmp_path / "none"), "--out", str(tmp_path)]) == 1
    assert "is not a folder" in capsys.readouterr().err
    assert cli.main(["scene", "--backend", "bullet", "--task", "blocks", "--out", str(tmp_path)]) == 1
    assert "valid backends: auto, mjx, mujoco" in capsys.readouterr().err


def test_scene_command_robot_draws_the_arm(tmp_path):
    import types

    import matplotlib.image as mpimg

    from gpp.commands.scene import save_picture

    out = tmp_path / "robot"
    assert cli.main(["scene", "--task", "blocks", "--seed", "3", "--out", str(out), "--robot"]) == 0
    scene = load_scene(out)
    with np.load(out / "cloud.npz", allow_pickle=False) as data:
        cloud = types.SimpleNamespace(**{k: data[k] for k in ("points", "ids", "normals", "view")})
    save_picture(scene, cloud, tmp_path / "no_robot.png")
    with_arm, without = mpimg.imread(out / "scene.png"), mpimg.imread(tmp_path / "no_robot.png")
    assert with_arm.shape == without.shape
    # the arm covers a visible part of the picture
    assert np.mean(np.any(np.abs(with_arm - without) > 0.05, axis=-1)) > 0.01
