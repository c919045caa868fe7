"""The shipped weights load and beat trivial baselines on a fixed small set of test1 scenes."""

import numpy as np
import pytest

from gpp.perception.checkpoint import default_weights, load_checkpoint
from gpp.perception.data import DataConfig, make_shard
from gpp.perception.evaluate import completion_report, segmentation_report
from gpp.perception.metrics import score_segmentation


@pytest.fixture(scope="module")
def shipped():
    segmenter = load_checkpoint(default_weights("segmentation", "packing"), "segmentation")
    completer = load_checkpoint(default_weights("completion", "packing"), "completion")
    return segmenter, completer


@pytest.fixture(scope="module")
def scenes(shipped):
    segmenter, completer = shipped
    config = DataConfig(
        source="sim",
        split="test1",
        task="packing",
        scenes_per_shard=1,
        seed=2024,
        max_objects=segmenter.config.num_slots,
        num_points=segmenter.config.num_points,
        partial_points=completer.config.num_points_in,
    )
    return make_shard(config, 0)


def test_shipped_configs_are_the_reference_architecture(shipped):
    segmenter, completer = shipped
    assert segmenter.config.num_slots == 6 and segmenter.config.num_points == 2048
    assert completer.config.num_points_in == completer.config.num_points_out == 1024
    assert completer.config.decoder_widths == (1024, 1024) and completer.config.beta == 0.006
    assert segmenter.config.temperature != 1.0 and completer.config.calibration_scale != 1.0  # calibrated


def test_segmentation_beats_one_segment_baseline(shipped, scenes):
    segmenter, _ = shipped
    metrics, _ = segmentation_report(segmenter, scenes["seg_points"], scenes["seg_ids"])
    baseline = []
    for ids in scenes["seg_ids"]:
        labels = np.zeros(len(ids), int)
        baseline.append(score_segmentation(np.eye(segmenter.config.num_slots)[labels], labels, ids).iou)
    baseline_iou = float(np.concatenate(baseline).mean())
    print(f"mean IoU {metrics['mean_iou']:.3f}, one-segment baseline {baseline_iou:.3f}")
    assert metrics["mean_iou"] > baseline_iou + 0.05


def test_completion_beats_mirrored_partial(shipped, scenes):
    _, completer = shipped
    metrics, _ = completion_report(completer, scenes["comp_partial"], scenes["comp_gt"])
    print(f"Chamfer {metrics['chamfer_mm']:.2f} mm, mirrored {metrics['baseline_chamfer_mm']:.2f} mm")
    assert metrics["chamfer_mm"] < metrics["baseline_chamfer_mm"]
