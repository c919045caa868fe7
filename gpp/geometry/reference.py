"""Plain NumPy references for the geometry kernels: one grasp / one placement at a time, no JAX.

They follow the reference code's formulation literally (all contacts, no fixed sizes) and are what the
tests compare the JAX kernels against and what `eval/bench_costs.py` times as the researcher's loop.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from gpp.geometry.antipodal import DEFAULT_ANTIPODAL, AntipodalConfig
from gpp.geometry.gripper import DEFAULT_GRIPPER, GripperConfig


def np_antipodal(
    points: np.ndarray,
    normals: np.ndarray,
    world_from_hand: np.ndarray,
    config: AntipodalConfig = DEFAULT_ANTIPODAL,
) -> tuple[bool, int, int]:
    """One grasp on one (N, 3) cloud with outward normals -> (antipodal, left index, right index).

    Indices are -1 when no point is in the closing region.
    """
    rotation, translation = world_from_hand[:3, :3], world_from_hand[:3, 3]
    x = (points - translation) @ rotation
    n = normals @ rotation
    inside = np.all(np.abs(x) <= np.asarray(config.half_extents), axis=1)
    idx = np.nonzero(inside)[0]
    if len(idx) == 0:
        return False, -1, -1
    x, n = x[idx], n[idx]
    y = x[:, 1]
    li, ri = int(np.argmin(y)), int(np.argmax(y))
    left = y <= y[li] + config.contact_width
    right = y >= y[ri] - config.contact_width
    lx, ln, rx, rn = x[left], n[left], x[right], n[right]
    lines = lx[:, None, :] - rx[None, :, :]
    length = np.linalg.norm(lines, axis=-1)
    distinct = length > 0
    length = np.where(distinct, length, 1.0)
    cos_l = np.sum(lines * ln[:, None, :], axis=-1) / length
    cos_r = -np.sum(lines * rn[None, :, :], axis=-1) / length
    ok = distinct & (cos_l >= config.cos_theta) & (cos_r >= config.cos_theta)
    return bool(ok.any()), int(idx[li]), int(idx[ri])


def np_hand_collides(
    points: np.ndarray, world_from_hand: np.ndarray, gripper: GripperConfig = DEFAULT_GRIPPER
) -> bool:
    """True iff some (N, 3) point lies inside a finger or the palm box of the hand at `world_from_hand`."""
    x = (points - world_from_hand[:3, 3]) @ world_from_hand[:3, :3]
    for lo, hi in gripper.collision_boxes():
        if np.any(np.all((x >= lo) & (x <= hi), axis=1)):
            return True
    return False


def np_is_stable_geometric(
    points: np.ndarray, table_z: float | None = None, tolerance: float = 0.004
) -> bool:
    """The reference code's stability judge on a cloud at its placement (world frame, z up).

    Convex hull of the cloud, centroid as centre of mass; the hull triangles hit by the ray from the
    centroid straight down must have every vertex within `tolerance` [m] of the table. `table_z` defaults
    to the cloud's lowest point (the object resting on the table).
    """
    points = np.asarray(points, dtype=np.float64)
    if table_z is None:
        table_z = float(points[:, 2].min())
    try:
        hull = ConvexHull(points)
    except QhullError:
        return False
    centre = points.mean(axis=0)
    t0, t1, t2 = (points[hull.simplices[:, i]] for i in range(3))
    hit = ray_down_hits(centre, t0, t1, t2)
    if not hit.any():
        return False
    z = np.stack([t0[hit, 2], t1[hit, 2], t2[hit, 2]], axis=1)
    return bool(np.all(np.abs(z - table_z) < tolerance))


def ray_down_hits(centre: np.ndarray, t0: np.ndarray, t1: np.ndarray, t2: np.ndarray) -> np.ndarray:
    """(T,) bool: triangles (T, 3) each of t0, t1, t2 hit by the ray from `centre` along -z (edges count)."""
    u, v = t1 - t0, t2 - t0
    n = np.cross(u, v)
    a = np.sum(n * (t0 - centre), axis=1)
    b = -n[:, 2]
    plane = (b != 0) & (a * b >= 0)
    r = np.where(plane, a / np.where(b == 0, 1.0, b), 0.0)
    hit_point = centre[None, :] + r[:, None] * np.array([0.0, 0.0, -1.0])
    uu, uv, vv = np.sum(u * u, 1), np.sum(u * v, 1), np.sum(v * v, 1)
    w = hit_point - t0
    wu, wv = np.sum(w * u, 1), np.sum(w * v, 1)
    d = uv * uv - uu * vv
    d = np.where(d == 0, 1e-300, d)
    s = (uv * wv - vv * wu) / d
    t = (uv * wu - uu * wv) / d
    eps = 1e-9
    return plane & (s >= -eps) & (t >= -eps) & (s + t <= 1 + eps)
