"""Stable placements (Tournassoud): support facets of the convex hull, the temporary-place sampler, and the
stability judges (the reference code's hull test on the host, and a JAX test for batches of shape samples).

A hull triangle supports the object iff the centroid (the centre of mass, as in the reference code)
projects into it along its normal. A temporary place puts a random support facet down, turns the object
by a random yaw, moves its centroid over `xy` and its lowest point onto the table.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import ConvexHull, QhullError

from gpp import frames
from gpp.geometry.reference import np_is_stable_geometric, ray_down_hits


@dataclasses.dataclass(frozen=True)
class SupportFacets:
    """Support facets of one cloud (duplicates of one plane merged).

    normals: (F, 3) outward unit normals of the supporting hull planes (cloud frame).
    triangles: (F, 3) int indices into the cloud of the hull triangle under the centroid: the three
        contacts t1, t2, t3 of Eq. 10 (CU cost).
    centroid: (3,) mean of the cloud [m].
    """

    normals: np.ndarray
    triangles: np.ndarray
    centroid: np.ndarray


@dataclasses.dataclass(frozen=True)
class Placements:
    """Placements of one cloud.

    placed_from_cloud: (P, 4, 4) float64, maps cloud-frame points to their placed position (world frame,
        z up). For a cloud given in the world frame at the object's current pose this is
        "placed_from_current": the object's pose there is placed_from_cloud @ world_from_obj.
    support_triangles: (P, 3) int cloud indices of the contact triangle of each placement (-1 if unknown).
    """

    placed_from_cloud: np.ndarray
    support_triangles: np.ndarray

    def __len__(self) -> int:
        return len(self.placed_from_cloud)


def _in_triangle(
    point: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray, eps: float = 1e-9
) -> np.ndarray:
    """(T,) bool: point (T, 3) on the planes of triangles a, b, c (T, 3) lies inside (edges count)."""
    v0, v1, v2 = c - a, b - a, point - a
    d00, d01, d02 = np.sum(v0 * v0, 1), np.sum(v0 * v1, 1), np.sum(v0 * v2, 1)
    d11, d12 = np.sum(v1 * v1, 1), np.sum(v1 * v2, 1)
    denom = d00 * d11 - d01 * d01
    denom = np.where(denom == 0, 1e-300, denom)
    u = (d11 * d02 - d01 * d12) / denom
    v = (d00 * d12 - d01 * d02) / denom
    return (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps)


def support_facets(
    points: np.ndarray, merge_angle: float = 1e-3, merge_offset: float = 1e-4
) -> SupportFacets:
    """Host: the supporting hull triangles of a (N, 3) cloud [m]; triangles of one plane are merged
    (normals within `merge_angle` rad and offsets within `merge_offset` m). Degenerate clouds -> none."""
    points = np.asarray(points, np.float64)
    centroid = points.mean(axis=0)
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return SupportFacets(np.zeros((0, 3)), np.zeros((0, 3), np.int64), centroid)
    normals, offsets = hull.equations[:, :3], hull.equations[:, 3]
    simplices = hull.simplices
    distance = normals @ centroid + offsets  # <= 0 inside
    projection = centroid[None, :] - distance[:, None] * normals
    a, b, c = (points[simplices[:, i]] for i in range(3))
    support = np.nonzero(_in_triangle(projection, a, b, c))[0]
    kept: list[int] = []
    for index in support:
        duplicate = any(
            normals[index] @ normals[j] > np.cos(merge_angle)
            and abs(offsets[index] - offsets[j]) < merge_offset
            for j in kept
        )
        if not duplicate:
            kept.append(int(index))
    kept_arr = np.asarray(kept, np.int64)
    return SupportFacets(normals[kept_arr].reshape(-1, 3), simplices[kept_arr].reshape(-1, 3), centroid)


def rotation_to_down(normal: np.ndarray) -> np.ndarray:
    """(3,3) rotation taking unit `normal` to (0, 0, -1)."""
    target = np.array([0.0, 0.0, -1.0])
    n = normal / np.linalg.norm(normal)
    v = np.cross(n, target)
    c = float(n @ target)
    if c < -1.0 + 1e-12:  # normal is +z: turn half a revolution about x
        return np.diag([1.0, -1.0, -1.0])
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def place_on_facet(
    points: np.ndarray, normal: np.ndarray, yaw: float, xy: tuple[float, float], table_z: float
) -> np.ndarray:
    """(4, 4) placed_from_cloud putting the facet with outward `normal` down, turned by `yaw` [rad] about
    the vertical, the centroid over `xy` [m] and the lowest point at `table_z` [m]."""
    points = np.asarray(points, np.float64)
    centroid = points.mean(axis=0)
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ rotation_to_down(normal)
    rotated = (points - centroid) @ rotation.T
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = np.array([xy[0], xy[1], table_z - rotated[:, 2].min()]) - rotation @ centroid
    return out


def sample_temporary_places(
    points: np.ndarray,
    n: int,
    rng: np.random.Generator | int,
    xy: tuple[float, float] = frames.TEMPORARY_PLACE_XY,
    table_z: float = frames.TABLE_Z,
    facets: SupportFacets | None = None,
) -> Placements:
    """Sample `n` temporary places of a (N, 3) cloud: random support facet, random yaw, facet down,
    centroid over `xy`, lowest point on the table. No support facet -> zero placements."""
    rng = np.random.default_rng(rng)
    facets = support_facets(points) if facets is None else facets
    if len(facets.normals) == 0 or n <= 0:
        return Placements(np.zeros((0, 4, 4)), np.zeros((0, 3), np.int64))
    chosen = rng.integers(0, len(facets.normals), n)
    yaws = rng.uniform(0.0, 2.0 * np.pi, n)
    normals = facets.normals[chosen]
    poses = np.stack([place_on_facet(points, normals[j], yaws[j], xy, table_z) for j in range(n)])
    return Placements(poses, facets.triangles[chosen])


def placements_from_poses(points: np.ndarray, placed_from_cloud: np.ndarray) -> Placements:
    """Wrap given (P, 4, 4) placements, finding each one's contact triangle: the hull triangle hit by the
    ray from the placed centroid straight down (-1s where none)."""
    points = np.asarray(points, np.float64)
    triangles = np.full((len(placed_from_cloud), 3), -1, np.int64)
    for i, pose in enumerate(placed_from_cloud):
        placed = points @ pose[:3, :3].T + pose[:3, 3]
        try:
            hull = ConvexHull(placed)
        except (QhullError, ValueError):
            continue
        t = hull.simplices
        hit = np.nonzero(ray_down_hits(placed.mean(0), placed[t[:, 0]], placed[t[:, 1]], placed[t[:, 2]]))[0]
        if len(hit):
            lowest = hit[np.argmin(placed[t[hit]][:, :, 2].mean(axis=1))]
            triangles[i] = t[lowest]
    return Placements(np.asarray(placed_from_cloud, np.float64), triangles)


def is_stable_geometric(
    points_placed: np.ndarray, table_z: float | None = None, tolerance: float = 0.004
) -> bool:
    """The geometric stability judge of DESIGN.md on a cloud at its placement (world frame, z up): the hull
    triangles hit by the ray from the centroid straight down have every vertex within `tolerance` [m]
    (reference code: 4 mm) of the table (`table_z`, default the cloud's lowest point)."""
    return np_is_stable_geometric(points_placed, table_z, tolerance)


def stable_resting(
    points: jnp.ndarray, mask: jnp.ndarray, placed_from_cloud: jnp.ndarray, tolerance: float = 0.004
) -> jnp.ndarray:
    """JAX stability test for one (shape sample, placement): bool.

    The cloud is placed and rests on its lowest valid point; the contact set S is the valid points within
    `tolerance` [m] of it; stable iff the centroid's vertical projection lies inside the 2-D convex hull
    of S (no angular gap >= pi around it). This is implied by the reference hull test (a facet whose
    vertices all lie within the tolerance contains the projection) and agrees with it on placed clouds
    (measured in tests and docs); it needs no hull, so it vmaps over shape samples and placements.
    points: (N, 3) [m]; mask: (N,) bool; placed_from_cloud: (4, 4).
    """
    r, t = placed_from_cloud[:3, :3], placed_from_cloud[:3, 3]
    px, py, pz = points[:, 0], points[:, 1], points[:, 2]
    x = px * r[0, 0] + py * r[0, 1] + pz * r[0, 2] + t[0]
    y = px * r[1, 0] + py * r[1, 1] + pz * r[1, 2] + t[1]
    z = px * r[2, 0] + py * r[2, 1] + pz * r[2, 2] + t[2]
    weight = mask.astype(points.dtype)
    count = jnp.maximum(jnp.sum(weight), 1.0)
    cx, cy = jnp.sum(x * weight) / count, jnp.sum(y * weight) / count
    z_min = jnp.min(jnp.where(mask, z, jnp.inf))
    contact = mask & (z <= z_min + tolerance)
    return centroid_inside(x - cx, y - cy, contact)


def centroid_inside(dx: jnp.ndarray, dy: jnp.ndarray, contact: jnp.ndarray) -> jnp.ndarray:
    """True iff the origin lies inside the 2-D convex hull of the contact points (dx, dy) (K,): no angular
    gap of pi or more between consecutive contacts around it (a contact at the origin counts as inside)."""
    on_centre = jnp.any(contact & (dx * dx + dy * dy < 1e-12))
    raw = jnp.arctan2(dy, dx)
    angle = jnp.sort(jnp.where(contact, raw, jnp.inf))
    n_contact = jnp.sum(contact)
    valid_next = jnp.arange(angle.shape[0] - 1) < n_contact - 1
    gaps = jnp.where(valid_next, angle[1:] - angle[:-1], 0.0)
    wrap = angle[0] + 2.0 * jnp.pi - jnp.max(jnp.where(contact, raw, -jnp.inf))
    max_gap = jnp.maximum(jnp.max(gaps), wrap)
    return on_centre | ((n_contact >= 3) & (max_gap < jnp.pi - 1e-6))


def stable_resting_batch(
    points: jnp.ndarray, mask: jnp.ndarray, placed_from_cloud: jnp.ndarray, tolerance: float = 0.004
) -> jnp.ndarray:
    """`stable_resting` of one (N, 3) cloud at (P, 4, 4) placements -> (P,) bool."""
    return jax.vmap(lambda pose: stable_resting(points, mask, pose, tolerance))(placed_from_cloud)
