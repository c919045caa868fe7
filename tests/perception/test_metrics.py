"""Segmentation matching and completion scores on hand-made cases."""

import numpy as np

from gpp.perception.metrics import completion_scores, score_segmentation


def test_perfect_segmentation_in_any_slot_order():
    gt = np.array([0, 0, 1, 1, 1, 2, -1, -1])
    slot = np.array([3, 3, 0, 0, 0, 1, 2, 2])  # objects in slots 3, 0, 1; background in slot 2
    probs = np.eye(4)[slot] * 0.9
    score = score_segmentation(probs, slot, gt)
    np.testing.assert_allclose(score.iou, 1.0)
    np.testing.assert_array_equal(score.slot_of_object, [3, 0, 1])
    np.testing.assert_array_equal(score.point_correct, gt >= 0)


def test_merged_objects_lose_one_match():
    gt = np.array([0, 0, 1, 1])
    labels = np.zeros(4, int)
    score = score_segmentation(np.eye(2)[labels], labels, gt)
    assert sorted(score.iou.tolist()) == [0.0, 0.5]
    assert score.point_correct.sum() == 2


def test_unlabeled_points_count_against_iou():
    gt = np.array([0, 0, 0, 0])
    labels = np.array([0, 0, -1, -1])
    score = score_segmentation(np.eye(2)[[0, 0, 0, 0]], labels, gt)
    assert score.iou[0] == 0.5
    assert score.point_correct.all()  # correctness uses the argmax, not the threshold


def test_completion_scores():
    gt = np.array([[0.0, 0, 0], [0.01, 0, 0]])
    points = np.array([[0.0, 0, 0.003], [0.01, 0, 0.008]])
    score = completion_scores(points, gt, beta=0.006)
    np.testing.assert_allclose(score["distance"], [0.003, 0.008])
    np.testing.assert_array_equal(score["within_beta"], [True, False])
    assert abs(score["chamfer"] - 0.5 * (0.0055 + 0.0055)) < 1e-12
