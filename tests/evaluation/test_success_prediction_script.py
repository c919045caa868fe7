"""eval/success_prediction.py scores the networks named by --networks, each on its own label unless
--grasp-label names the other one."""

import dataclasses
import json

import numpy as np
import pytest
from _eval_scripts import load_eval_script

from gpp.errors import GppError
from gpp.perception.success import SuccessConfig, init_success, save_success

SMALL = {"encoder_widths1": (8, 16), "encoder_widths2": (16, 32), "head_widths": (32,)}


def _dataset(directory, rng, n=40):
    directory.mkdir(parents=True)
    (directory / "dataset.json").write_text(json.dumps({"num_shards": 1}))
    antipodal = rng.random(n) < 0.6
    np.savez(
        directory / "shard_00000.npz",
        grasp_inputs=rng.normal(0, 0.02, (n, 128, 3)).astype(np.float32),
        grasp_label=antipodal & (rng.random(n) < 0.3),
        grasp_antipodal=antipodal,
        grasp_obstacle_free=rng.random(n) < 0.5,
        place_inputs=np.zeros((0, 64, 3), np.float32),
        place_label=np.zeros(0, bool),
    )


def test_grasp_network_scored_on_its_own_label_or_the_named_one(tmp_path):
    script = load_eval_script("success_prediction")
    rng = np.random.default_rng(8)
    for split in ("test1", "test2"):
        _dataset(tmp_path / "data" / split, rng)
    config = SuccessConfig.for_kind("grasp", label="antipodal", **SMALL)
    save_success(tmp_path / "weights" / "sp_grasp" / "default", init_success(config, seed=3))
    want = {}
    for label in ("antipodal", "judge"):
        data = np.load(tmp_path / "data" / "test1" / "shard_00000.npz")
        want[label] = data["grasp_antipodal" if label == "antipodal" else "grasp_label"].mean()
    for grasp_label, expected in ((None, want["antipodal"]), ("judge", want["judge"])):
        out = tmp_path / f"out_{grasp_label}"
        args = script.Args(
            data_dir=tmp_path / "data",
            weights=tmp_path / "weights",
            out=out,
            networks=("grasp",),
            grasp_label=grasp_label,
        )
        assert script.main(args) == 0
        report = json.loads((out / "report.json").read_text())
        assert set(report["scores"]) == {"grasp"}
        assert report["scores"]["grasp"]["test1"]["positive_rate"] == pytest.approx(expected)
        assert (out / "reliability_grasp.png").is_file()
    assert want["antipodal"] != pytest.approx(want["judge"])
    with pytest.raises(GppError, match="valid SP networks"):
        script.main(script.Args(data_dir=tmp_path / "data", weights=tmp_path / "weights", networks=("hand",)))


def test_grasp_samples_obstacle_free_scores_only_those_grasps(tmp_path):
    script = load_eval_script("success_prediction")
    rng = np.random.default_rng(10)
    for split in ("test1", "test2"):
        _dataset(tmp_path / "data" / split, rng)
    save_success(
        tmp_path / "weights" / "sp_grasp" / "default",
        init_success(SuccessConfig.for_kind("grasp", **SMALL), 5),
    )
    data = np.load(tmp_path / "data" / "test1" / "shard_00000.npz")
    free = data["grasp_obstacle_free"]
    args = script.Args(
        data_dir=tmp_path / "data", weights=tmp_path / "weights", out=tmp_path / "out", networks=("grasp",),
        grasp_samples="obstacle_free",
    )  # fmt: skip
    assert script.main(args) == 0
    scores = json.loads((tmp_path / "out" / "report.json").read_text())["scores"]["grasp"]["test1"]
    assert scores["n"] == int(free.sum()) < len(free)
    assert scores["positive_rate"] == pytest.approx(data["grasp_label"][free].mean())
    with pytest.raises(GppError, match="valid SP grasp samples"):
        script.main(dataclasses.replace(args, grasp_samples="feasible"))


def test_the_networks_are_scored_in_the_named_compute_dtype(tmp_path):
    """--compute-dtype bfloat16 scores the networks as the planner's sp cost does on a CPU with bfloat16
    units: the same positives, AUROC within rounding; an unknown dtype is a user error naming the choices."""
    script = load_eval_script("success_prediction")
    rng = np.random.default_rng(9)
    for split in ("test1", "test2"):
        _dataset(tmp_path / "data" / split, rng, n=60)
    save_success(
        tmp_path / "weights" / "sp_grasp" / "default",
        init_success(SuccessConfig.for_kind("grasp", **SMALL), 4),
    )
    scores = {}
    for dtype in ("float32", "bfloat16"):
        out = tmp_path / dtype
        args = script.Args(
            data_dir=tmp_path / "data", weights=tmp_path / "weights", out=out, networks=("grasp",),
            compute_dtype=dtype,
        )  # fmt: skip
        assert script.main(args) == 0
        scores[dtype] = json.loads((out / "report.json").read_text())["scores"]["grasp"]["test1"]
    assert scores["float32"]["positive_rate"] == scores["bfloat16"]["positive_rate"]
    assert scores["bfloat16"]["auroc"] == pytest.approx(scores["float32"]["auroc"], abs=0.05)
    with pytest.raises(GppError, match="valid SP compute dtypes"):
        script.main(
            script.Args(data_dir=tmp_path / "data", weights=tmp_path / "weights", compute_dtype="fp8")
        )
