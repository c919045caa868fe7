"""What every cost reads: one object's completed cloud, its per-point uncertainties, grasps and places.

All arrays are padded to a fixed N with a validity mask so that one compiled scorer serves every object.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from gpp.geometry.cloud import pad_cloud


class ObjectCloud(NamedTuple):
    """points: (N, 3) float32 world frame [m]; normals: (N, 3) outward unit normals; mask: (N,) bool."""

    points: jnp.ndarray
    normals: jnp.ndarray
    mask: jnp.ndarray


class Uncertainties(NamedTuple):
    """Per completed point probabilities, (N,) float32 each.

    completion: P(point within beta of the true surface) = Ubar of the completion network.
    segmentation: P(segmented correctly) of the point's nearest segmented point (U of the segmentation
        network), see `segmentation_prob_of_completion`.
    """

    completion: jnp.ndarray
    segmentation: jnp.ndarray


def certain(n: int) -> Uncertainties:
    """Uncertainties of a perfectly known shape (ground-truth perception): all ones."""
    return Uncertainties(jnp.ones(n, jnp.float32), jnp.ones(n, jnp.float32))


def segmentation_prob_of_completion(
    completed_points: np.ndarray, segment_points: np.ndarray, segment_probs: np.ndarray
) -> np.ndarray:
    """Host: each completed point takes the segmentation probability of its nearest segmented point, as
    the reference code does. (N, 3), (S, 3), (S,) -> (N,) float32."""
    if len(segment_points) == 0:
        raise ValueError("the segment has no points")
    _, idx = cKDTree(np.asarray(segment_points, np.float64)).query(np.asarray(completed_points, np.float64))
    return np.asarray(segment_probs, np.float32)[idx]


def make_object_cloud(
    points: np.ndarray,
    normals: np.ndarray,
    completion_prob: np.ndarray | None = None,
    segmentation_prob: np.ndarray | None = None,
    size: int | None = None,
) -> tuple[ObjectCloud, Uncertainties]:
    """Host: pad one object's (N, 3) points/normals and (N,) probabilities (default 1) to `size` rows."""
    points = np.asarray(points, np.float32)
    n = len(points)
    size = n if size is None else size
    completion_prob = (
        np.ones(n, np.float32) if completion_prob is None else np.asarray(completion_prob, np.float32)
    )
    segmentation_prob = (
        np.ones(n, np.float32) if segmentation_prob is None else np.asarray(segmentation_prob, np.float32)
    )
    for name, array in (
        ("normals", normals),
        ("completion_prob", completion_prob),
        ("segmentation_prob", segmentation_prob),
    ):
        if len(array) != n:
            raise ValueError(f"{name} has {len(array)} rows but the cloud has {n} points")
    p, mask, nrm, ubar, u = pad_cloud(
        points, size, np.asarray(normals, np.float32), completion_prob, segmentation_prob
    )
    u = np.where(mask, u, 1.0).astype(np.float32)
    ubar = np.where(mask, ubar, 1.0).astype(np.float32)
    return ObjectCloud(jnp.asarray(p), jnp.asarray(nrm), jnp.asarray(mask)), Uncertainties(
        jnp.asarray(ubar), jnp.asarray(u)
    )
