"""SP data: one pipeline scene gives consistent labelled samples; shards resume to the same data; errors."""

import json

import numpy as np
import pytest

from gpp.errors import GppError
from gpp.geometry.gripper import DEFAULT_GRIPPER
from gpp.perception.checkpoint import save_checkpoint
from gpp.perception.completion import CompletionConfig, init_completer
from gpp.perception.success_data import (
    SPDataConfig,
    generate_sp_dataset,
    load_sp_dataset,
    select_grasp_samples,
)

TINY_COMPLETER = CompletionConfig(
    num_points_in=128,
    num_points_out=128,
    encoder_widths1=(8, 16),
    encoder_widths2=(16, 32),
    decoder_widths=(32,),
    uncertainty_widths=(32,),
)


@pytest.fixture
def completer_dir(tmp_path):
    return str(save_checkpoint(tmp_path / "completer", init_completer(TINY_COMPLETER, 0), dtype="float32"))


def test_load_errors_name_the_files(tmp_path):
    with pytest.raises(GppError, match="dataset.json"):
        load_sp_dataset(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps({"num_shards": 2}))
    with pytest.raises(GppError, match="shard_00000.npz"):
        load_sp_dataset(tmp_path)
    with pytest.raises(GppError, match="no shards"):
        load_sp_dataset(tmp_path, partial=True)
    with pytest.raises(GppError, match="perception mode"):
        SPDataConfig(perception="oracle")


def _one_sample_shard() -> dict[str, np.ndarray]:
    from gpp.perception.success_data import _empty

    return {k: np.zeros((1, *v.shape[1:]), v.dtype) for k, v in _empty(8).items()}


def test_a_field_only_some_shards_hold_is_left_out(tmp_path):
    """A dataset resumed across the version that added grasp_hits_own: the old shards lack it, so the
    loaded dataset leaves it out instead of misaligning its rows."""
    (tmp_path / "dataset.json").write_text(json.dumps({"num_shards": 2}))
    old = {k: v for k, v in _one_sample_shard().items() if k != "grasp_hits_own"}
    np.savez(tmp_path / "shard_00000.npz", **old)
    np.savez(tmp_path / "shard_00001.npz", **_one_sample_shard())
    data = load_sp_dataset(tmp_path)
    assert "grasp_hits_own" not in data and len(data["grasp_antipodal"]) == 2
    np.savez(tmp_path / "shard_00000.npz", **_one_sample_shard())
    assert len(load_sp_dataset(tmp_path)["grasp_hits_own"]) == 2


def test_obstacle_free_grasp_samples_keep_the_grasp_rows_of_the_field_only():
    data = {k: np.concatenate([v, v, v]) for k, v in _one_sample_shard().items()}
    data["grasp_obstacle_free"] = np.array([True, False, True])
    data["grasp_count"] = np.array([5, 6, 7], np.int32)
    chosen = select_grasp_samples(data, "obstacle_free")
    np.testing.assert_array_equal(chosen["grasp_count"], [5, 7])
    assert all(len(v) == 2 for k, v in chosen.items() if k.startswith("grasp_"))
    assert len(chosen["place_label"]) == 3  # the place rows are not grasps
    assert select_grasp_samples(data, "all") is data
    with pytest.raises(GppError, match="all, obstacle_free"):
        select_grasp_samples(data, "feasible")
    del data["grasp_obstacle_free"]
    with pytest.raises(GppError, match="data/sp20/test1 has no grasp_obstacle_free"):
        select_grasp_samples(data, "obstacle_free", "data/sp20/test1")


def test_hand_test_rejects_a_hand_around_an_obstacle_point():
    """_hands_clear is the planner's hand test: a point between the fingers (closing region) or in a
    finger fails it; the same hand with the point far away, or high above the table, passes."""
    from gpp.perception.success_data import _hands_clear
    from gpp.robot.collision import CollisionConfig, make_obstacles

    hand = np.eye(4, dtype=np.float32)
    hand[:3, 3] = [-0.4, 0.0, 0.3]
    config = CollisionConfig(packing_box=False)
    inside = make_obstacles([hand[None, :3, 3].astype(np.float64)])
    far = make_obstacles([np.array([[0.5, 0.5, 0.5]])])
    clear = np.asarray(_hands_clear(np.stack([hand, hand]), np.concatenate([inside, far]), config))
    assert not clear.any()
    assert np.asarray(_hands_clear(hand[None], far, config)).all()
    low = hand.copy()
    low[2, 3] = -0.2  # the fingers in the table
    assert not np.asarray(_hands_clear(low[None], far, config)).any()


def test_a_dataset_grows_by_its_shard_count_only(tmp_path):
    from gpp.perception.success_data import _check_manifest, _config_json

    stored = SPDataConfig(num_shards=4)
    (tmp_path / "dataset.json").write_text(json.dumps(_config_json(stored)))
    _check_manifest(tmp_path, SPDataConfig(num_shards=4))  # the same config resumes
    _check_manifest(tmp_path, SPDataConfig(num_shards=9))  # more shards: the manifest takes the count
    assert json.loads((tmp_path / "dataset.json").read_text()) == _config_json(SPDataConfig(num_shards=9))
    with pytest.raises(GppError, match="holds 9 shards and 3 were asked for"):
        _check_manifest(tmp_path, SPDataConfig(num_shards=3))
    with pytest.raises(GppError, match="differs in grasps_per_object, num_shards"):
        _check_manifest(tmp_path, SPDataConfig(num_shards=12, grasps_per_object=7))
    assert json.loads((tmp_path / "dataset.json").read_text())["num_shards"] == 9
    (tmp_path / "dataset.json").write_text(json.dumps({**_config_json(stored), "extra": 1}))
    with pytest.raises(GppError, match="differs in extra"):
        _check_manifest(tmp_path, stored)
    (tmp_path / "dataset.json").write_text("{not json")
    with pytest.raises(GppError, match="cannot read"):
        _check_manifest(tmp_path, stored)


def test_missing_perception_weights_fail_early(tmp_path):
    config = SPDataConfig(completer=str(tmp_path / "nowhere"), num_shards=1)
    with pytest.raises(GppError, match="config.json"):
        generate_sp_dataset(tmp_path / "data", config, progress=False)


@pytest.mark.slow
def test_pipeline_samples_are_consistent_and_resume(tmp_path, completer_dir):
    config = SPDataConfig(
        split="test1",
        num_shards=2,
        scenes_per_shard=1,
        grasps_per_object=8,
        places_per_object=1,
        perception="gt_segmentation",
        completer=completer_dir,
    )
    directory = generate_sp_dataset(tmp_path / "data", config, progress=False)
    data = load_sp_dataset(directory)
    n_grasp, n_place = len(data["grasp_label"]), len(data["place_label"])
    assert n_place > 0
    assert data["grasp_inputs"].shape == (n_grasp, 128, 3)
    assert data["place_inputs"].shape == (n_place, TINY_COMPLETER.num_points_out, 3)
    assert not np.any(data["grasp_label"] & ~data["grasp_antipodal"])  # success needs antipodal
    assert not np.any(data["grasp_label"] & data["grasp_hits_own"])  # and a hand clear of its object
    # the planner's hand test against the other objects' completions and the fixtures: stored per grasp
    assert data["grasp_obstacle_free"].dtype == bool and len(data["grasp_obstacle_free"]) == n_grasp
    half = np.asarray(DEFAULT_GRIPPER.closing_half_extents)
    assert np.all(np.abs(data["grasp_inputs"]) <= half + 1e-5)
    np.testing.assert_allclose(data["place_inputs"][:, :, 2].min(axis=1), 0.0, atol=1e-5)
    # the completion certainty of every input row: probabilities, zero only for an empty closing region
    assert data["grasp_certainty"].shape == (n_grasp, 128)
    assert data["place_certainty"].shape == data["place_inputs"].shape[:2]
    for key in ("grasp_certainty", "place_certainty"):
        assert np.all((data[key] >= 0) & (data[key] <= 1)) and len(np.unique(data[key])) > 2
    assert np.all(data["grasp_certainty"][data["grasp_count"] == 0] == 0)
    assert set(data["place_category"]) <= {"boat", "bottle", "box", "car", "dinosaur", "mug", "wine_glass"}
    # resumption: a deleted shard is regenerated identically, the kept one is not rewritten
    kept = directory / "shard_00000.npz"
    stamp = kept.stat().st_mtime_ns
    (directory / "shard_00001.npz").unlink()
    generate_sp_dataset(directory, config, progress=False)
    again = load_sp_dataset(directory)
    assert kept.stat().st_mtime_ns == stamp
    for key in data:
        np.testing.assert_array_equal(again[key], data[key])
    with pytest.raises(GppError, match="another config"):
        generate_sp_dataset(directory, SPDataConfig(split="test2", completer=completer_dir), progress=False)
