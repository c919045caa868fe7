"""Host-side quality metrics of segmentations and completions against ground truth (NumPy/SciPy)."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree


@dataclasses.dataclass(frozen=True)
class SegmentationScore:
    """One scene's segmentation against ground truth.

    iou: (n_objects,) IoU of each ground-truth object with its matched predicted instance (0 if unmatched).
    point_correct: (N,) bool, the point's argmax slot is the slot matched to its ground-truth object
        (background points are never correct: every slot is an object).
    slot_of_object: (n_objects,) matched slot of each ground-truth object, -1 if none.
    """

    iou: np.ndarray
    point_correct: np.ndarray
    slot_of_object: np.ndarray


def score_segmentation(probs: np.ndarray, labels: np.ndarray, gt_ids: np.ndarray) -> SegmentationScore:
    """Match predicted instances to ground-truth objects (Hungarian on IoU) and score one scene.

    probs: (N, K) slot probabilities; labels: (N,) thresholded labels (-1 unlabeled); gt_ids: (N,)
    ground-truth object index (>= 0) or -1 for background. Objects are the distinct non-negative gt ids.
    """
    probs, labels, gt_ids = np.asarray(probs), np.asarray(labels), np.asarray(gt_ids)
    num_slots = probs.shape[1]
    objects = np.unique(gt_ids[gt_ids >= 0])
    gt_masks = gt_ids[None, :] == objects[:, None]  # (G, N)
    pred_masks = labels[None, :] == np.arange(num_slots)[:, None]  # (K, N)
    inter = gt_masks.astype(np.float64) @ pred_masks.T.astype(np.float64)
    union = gt_masks.sum(1)[:, None] + pred_masks.sum(1)[None, :] - inter
    iou_matrix = np.where(union > 0, inter / np.maximum(union, 1), 0.0)
    rows, cols = linear_sum_assignment(-iou_matrix)
    slot_of_object = np.full(len(objects), -1, dtype=np.int64)
    iou = np.zeros(len(objects))
    for r, c in zip(rows, cols, strict=True):
        if iou_matrix[r, c] > 0:
            slot_of_object[r] = c
            iou[r] = iou_matrix[r, c]
    # Point correctness uses the argmax (unthresholded) slot, matched the same way.
    argmax = probs.argmax(axis=1)
    lookup = np.full(int(gt_ids.max(initial=-1)) + 2, -2, dtype=np.int64)
    lookup[objects] = slot_of_object
    expected = np.where(gt_ids >= 0, lookup[np.clip(gt_ids, 0, None)], -2)
    return SegmentationScore(
        iou=iou, point_correct=(argmax == expected) & (expected >= 0), slot_of_object=slot_of_object
    )


def completion_scores(
    points: np.ndarray, gt_points: np.ndarray, beta: float
) -> dict[str, np.ndarray | float]:
    """Chamfer distance [m] (mean of both directed mean NN distances), per-point distance to the ground truth
    (M,) [m] and the within-beta flags (M,) of one completion points (M, 3) against gt_points (G, 3)."""
    to_gt, _ = cKDTree(gt_points).query(points)
    to_pred, _ = cKDTree(points).query(gt_points)
    return {
        "chamfer": 0.5 * (float(to_gt.mean()) + float(to_pred.mean())),
        "distance": to_gt,
        "within_beta": to_gt <= beta,
    }
