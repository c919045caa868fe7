"""Sharded dataset generation: content, determinism, resumption and the loader's errors."""

import json

import numpy as np
import pytest

from gpp.errors import GppError
from gpp.perception.data import DataConfig, generate_dataset, load_dataset, make_shard

CONFIG = DataConfig(
    source="synthetic",
    num_shards=3,
    scenes_per_shard=1,
    max_objects=3,
    num_points=256,
    partial_points=64,
    gt_points=128,
    min_segment_points=10,
)


def test_shard_contents():
    shard = make_shard(CONFIG, 0)
    scenes = len(shard["seg_points"])
    assert shard["seg_points"].shape == (scenes, 256, 3) and shard["seg_ids"].shape == (scenes, 256)
    # Objects are removed one at a time: the scene is seen with n, n-1, ..., 1 objects.
    np.testing.assert_array_equal(shard["seg_num_objects"], np.arange(scenes, 0, -1))
    for ids, count in zip(shard["seg_ids"], shard["seg_num_objects"], strict=True):
        assert ids.max() < count
    assert shard["comp_partial"].shape[1:] == (64, 3) and shard["comp_gt"].shape[1:] == (128, 3)
    assert len(shard["comp_name"]) == len(shard["comp_partial"]) == len(shard["comp_visible"])
    assert np.all(shard["comp_visible"] >= CONFIG.min_segment_points)
    # A partial view lies on its object's surface: every partial point is near the ground-truth samples.
    for partial, gt in zip(shard["comp_partial"], shard["comp_gt"], strict=True):
        assert np.linalg.norm(partial[:, None] - gt[None], axis=-1).min(axis=1).mean() < 0.02


def test_generation_resumes_and_is_deterministic(tmp_path):
    generate_dataset(tmp_path, CONFIG, progress=False)
    first = load_dataset(tmp_path)
    stamps = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("shard_*.npz")}
    (tmp_path / "shard_00001.npz").unlink()
    generate_dataset(tmp_path, CONFIG, progress=False)
    for path in tmp_path.glob("shard_*.npz"):
        if path.name != "shard_00001.npz":
            assert path.stat().st_mtime_ns == stamps[path.name]  # complete shards are not redone
    again = load_dataset(tmp_path)
    for key in first:
        np.testing.assert_array_equal(first[key], again[key])


def test_loader_and_generator_errors(tmp_path):
    with pytest.raises(GppError, match="dataset.json"):
        load_dataset(tmp_path)
    generate_dataset(tmp_path, CONFIG, progress=False)
    with pytest.raises(GppError, match="another config"):
        generate_dataset(tmp_path, DataConfig(source="synthetic", num_shards=5), progress=False)
    (tmp_path / "shard_00002.npz").unlink()
    with pytest.raises(GppError, match="shard_00002.npz"):
        load_dataset(tmp_path)
    assert len(load_dataset(tmp_path, partial=True)["seg_points"]) > 0
    (tmp_path / "shard_00000.npz").write_bytes(b"garbage")
    with pytest.raises(GppError, match="shard_00000.npz"):
        load_dataset(tmp_path, partial=True)
    assert json.loads((tmp_path / "dataset.json").read_text())["num_shards"] == 3
    with pytest.raises(GppError, match="data source"):
        DataConfig(source="nope")
