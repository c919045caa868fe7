"""Perception of one sensed scene: segmentation into objects, then completion of every segment, with the
per-point uncertainties the planners consume (paper Section IV-A)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from gpp.errors import GppError
from gpp.perception.completion import CompleterParams, complete
from gpp.perception.segmentation import SegmenterParams, resample_indices, segment, segment_cloud

_segment_jit = jax.jit(segment)
_complete_batch = jax.jit(jax.vmap(complete, in_axes=(None, 0)))


@dataclasses.dataclass(frozen=True)
class PerceivedObject:
    """One segmented and completed object, world frame [m].

    slot: segmentation slot (or ground-truth id with ground-truth segmentation).
    segment_points (n, 3), segment_certainty (n,): the segment C_i and U_i.
    completion_points (M, 3), completion_certainty (M,): the completion Cbar_i and Ubar_i.
    completion_segmentation_certainty (M,): U of the nearest segment point of each completed point (the
        paper's heuristic for P(V_i) at completed points).
    gt_id: the ground-truth object most of the segment's points belong to, -1 if unknown / background.
    """

    slot: int
    segment_points: np.ndarray
    segment_certainty: np.ndarray
    completion_points: np.ndarray
    completion_certainty: np.ndarray
    completion_segmentation_certainty: np.ndarray
    gt_id: int


def perceive(
    points: np.ndarray,
    completer: CompleterParams,
    segmenter: SegmenterParams | None = None,
    gt_ids: np.ndarray | None = None,
    min_segment_points: int = 20,
    seed: int = 0,
) -> list[PerceivedObject]:
    """Segment (or use gt_ids when segmenter is None) and complete a scene cloud points (N, 3) world [m].

    gt_ids (N,): ground-truth object ids (-1 fixtures); required without a segmenter, else used only to
    name each segment's majority object. Segments with fewer than min_segment_points points are dropped.
    """
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise GppError(f"scene cloud must be a non-empty (N, 3) array, got shape {points.shape}")
    if gt_ids is not None:
        gt_ids = np.asarray(gt_ids).astype(np.int64)
        if gt_ids.shape != (len(points),):
            raise GppError(f"ids must have shape ({len(points)},), got {gt_ids.shape}")
    if segmenter is None:
        if gt_ids is None:
            raise GppError("ground-truth segmentation needs the cloud's ids")
        labels, certainty = gt_ids, np.ones(len(points), np.float32)
    else:
        out = segment_cloud(segmenter, points, seed, _segment_jit)
        labels, certainty = out["labels"], out["certainty"]
    slots = [s for s in np.unique(labels[labels >= 0]) if np.sum(labels == s) >= min_segment_points]
    if not slots:
        return []
    rng = np.random.default_rng(seed)
    n_in = completer.config.num_points_in
    batch = np.zeros((len(slots), n_in, 3), np.float32)
    members = []
    for k, s in enumerate(slots):
        mine = np.flatnonzero(labels == s)
        members.append(mine)
        batch[k] = points[mine[resample_indices(len(mine), n_in, rng)]]
    # Pad the batch to a multiple of 8 so that scenes with different object counts share compilations.
    padded = int(np.ceil(len(slots) / 8) * 8)
    batch_padded = np.concatenate([batch, np.repeat(batch[:1], padded - len(slots), axis=0)])
    completion = jax.tree.map(np.asarray, _complete_batch(completer, jnp.asarray(batch_padded)))
    result = []
    for k, (s, mine) in enumerate(zip(slots, members, strict=True)):
        comp_points = completion.points[k]
        _, nearest = cKDTree(points[mine]).query(comp_points)
        gt_id = -1
        if gt_ids is not None:
            values, counts = np.unique(gt_ids[mine], return_counts=True)
            gt_id = int(values[np.argmax(counts)])
        result.append(
            PerceivedObject(
                slot=int(s),
                segment_points=points[mine],
                segment_certainty=certainty[mine].astype(np.float32),
                completion_points=comp_points,
                completion_certainty=completion.certainty[k],
                completion_segmentation_certainty=certainty[mine][nearest].astype(np.float32),
                gt_id=gt_id,
            )
        )
    return result
