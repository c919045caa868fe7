"""Plain NumPy reference of every cost: a Python loop over grasps, places and shape samples, NumPy over the
points of one cloud (what a researcher would write first). Tests compare the jitted scorer against it;
`eval/bench_costs.py` times it beside the scorer.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr

from gpp.costs.presets import CostPreset, get_preset
from gpp.costs.scoring import DEFAULT_COSTS, CostConfig
from gpp.geometry.reference import np_antipodal, np_is_stable_geometric


def np_truncated_normal_cdf(x: float, mu: np.ndarray, sigma: float, low: float = 0.0, high: float = math.pi):
    a, b = ndtr((low - mu) / sigma), ndtr((high - mu) / sigma)
    return np.clip((ndtr((np.clip(x, low, high) - mu) / sigma) - a) / np.maximum(b - a, 1e-30), 0.0, 1.0)


def _contact_cosines(points, normals, pose, left, right):
    x = (points[[left, right]] - pose[:3, 3]) @ pose[:3, :3]
    n = normals[[left, right]] @ pose[:3, :3]
    line = x[0] - x[1]
    length = np.linalg.norm(line)
    if length == 0:
        return -1.0, -1.0
    return float(line @ n[0] / length), float(-line @ n[1] / length)


def np_gq(points, normals, poses, config: CostConfig = DEFAULT_COSTS) -> np.ndarray:
    """(G,) Eq. 8 at each grasp's extreme contacts."""
    out = np.zeros(len(poses))
    theta_max = math.radians(config.gq.cone_half_angle_deg)
    for i, pose in enumerate(poses):
        _, left, right = np_antipodal(points, normals, pose, config.antipodal)
        if left < 0:
            continue
        cos_l, cos_r = _contact_cosines(points, normals, pose, left, right)
        if cos_l <= -1.0 and cos_r <= -1.0:
            continue
        mu = np.arccos(np.clip([cos_l, cos_r], -1.0, 1.0))
        out[i] = np.prod(np_truncated_normal_cdf(theta_max, mu, config.gq.sigma))
    return out


def np_cu_grasp(
    points, normals, completion, segmentation, poses, config: CostConfig = DEFAULT_COSTS
) -> np.ndarray:
    """(G,) Eq. 9 at each grasp's extreme contacts."""
    q = completion * segmentation
    out = np.zeros(len(poses))
    for i, pose in enumerate(poses):
        _, left, right = np_antipodal(points, normals, pose, config.antipodal)
        if left >= 0:
            out[i] = q[left] * q[right]
    return out


def np_cu_place(completion, segmentation, triangles) -> np.ndarray:
    """(P,) Eq. 10 over each placement's contact triangle."""
    q = completion * segmentation
    return np.array([np.prod(q[t]) for t in triangles])


def np_mc_grasp_counts(
    sample_points, sample_normals, sample_masks, poses, config: CostConfig = DEFAULT_COSTS
):
    """(G,) number of samples on which each grasp is antipodal (loop over grasps and samples)."""
    counts = np.zeros(len(poses), np.int64)
    for i, pose in enumerate(poses):
        for points, normals, mask in zip(sample_points, sample_normals, sample_masks, strict=False):
            counts[i] += np_antipodal(points[mask], normals[mask], pose, config.antipodal)[0]
    return counts


def np_mc_place_counts(sample_points, sample_masks, placements, config: CostConfig = DEFAULT_COSTS):
    """(P,) number of samples stable at each placement, judged by the reference hull test with the sample
    resting on its lowest point."""
    counts = np.zeros(len(placements), np.int64)
    for i, pose in enumerate(placements):
        for points, mask in zip(sample_points, sample_masks, strict=False):
            placed = points[mask] @ pose[:3, :3].T + pose[:3, 3]
            counts[i] += np_is_stable_geometric(placed, None, config.mc.place_tolerance)
    return counts


def np_score(
    preset: str | CostPreset,
    points: np.ndarray,
    normals: np.ndarray,
    completion: np.ndarray,
    segmentation: np.ndarray,
    poses: np.ndarray,
    placements: np.ndarray,
    triangles: np.ndarray | None = None,
    samples: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    config: CostConfig = DEFAULT_COSTS,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Reference of `score_grasps_and_places` on unpadded arrays (SP excluded: it is a network call).
    samples: (points (M, N, 3), normals (M, N, 3), masks (M, N)) for the MC estimators."""
    preset = get_preset(preset)
    floor = config.probability_floor
    grasp_probs, place_probs = [], []
    for estimator in preset.grasp:
        if estimator == "gq":
            grasp_probs.append(np_gq(points, normals, poses, config))
        elif estimator == "cu":
            grasp_probs.append(np_cu_grasp(points, normals, completion, segmentation, poses, config))
        elif estimator == "mc":
            counts = np_mc_grasp_counts(*samples, poses, config)
            grasp_probs.append((1.0 + counts) / (1.0 + len(samples[0])))
        else:
            raise ValueError("the NumPy reference has no SP estimator")
    for estimator in preset.place:
        if estimator == "cu":
            place_probs.append(np_cu_place(completion, segmentation, triangles))
        elif estimator == "mc":
            counts = np_mc_place_counts(samples[0], samples[2], placements, config)
            place_probs.append((1.0 + counts) / (1.0 + len(samples[0])))
        else:
            raise ValueError("the NumPy reference has no SP estimator")

    def terms(probs, factor, size):
        if not probs:
            return np.zeros(size), np.ones(size)
        clipped = [np.clip(p, floor, 1.0) for p in probs]
        return sum(-0.5 * factor * np.log(p) for p in clipped), np.prod(clipped, axis=0)

    grasp_costs, g = terms(grasp_probs, preset.grasp_factor, len(poses))
    place_costs, p = terms(place_probs, preset.place_factor, len(placements))
    return grasp_costs, place_costs, g, p
