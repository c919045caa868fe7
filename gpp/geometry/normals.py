"""Outward normals of completed clouds, the reference code's way: k-NN PCA oriented towards a viewpoint from
which each point is visible (the cloud's own points as occluders), six axis viewpoints around the cloud.

The reference code (GeomPickPlace `EnvironmentPickPlace.EstimateNormals`) computes normals of completions
with PCL (k = 30) and flips each towards a viewpoint that sees it: viewpoints at 1 m along +-x, +-y, +-z
from the centroid, a point is occluded from a viewpoint when another point (farther from it than r) lies
within r of the segment between them, r = the 90th percentile of nearest-neighbour distances; a point
takes the last of those viewpoints that sees it, a point seen from none that of its nearest seen point.
Orienting away from the centroid instead (`gpp.geometry.cloud.estimate_normals`) flips the inner walls
of mugs, bowls and glasses and most of the points of thin parts.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from gpp.geometry.cloud import knn_indices, pca_normals

VIEW_DIRECTIONS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float32
)  # reference code: viewPointsForNormals, in this order


@dataclasses.dataclass(frozen=True)
class NormalsConfig:
    """Parameters of `visibility_normals` (reference code values)."""

    neighbours: int = 30  # k of the PCA; reference code (kNeighbors = 30)
    view_distance: float = 1.0  # m, viewpoints this far from the centroid; reference code (unit vectors)
    ray_radius_quantile: float = 0.9  # r = this quantile of nearest-neighbour distances; reference code


DEFAULT_NORMALS = NormalsConfig()


def occluded_from(
    points: jnp.ndarray, mask: jnp.ndarray, viewpoint: jnp.ndarray, radius: float
) -> jnp.ndarray:
    """(N,) bool: point j is occluded from `viewpoint` (3,) by another valid point i of the cloud (N, 3):
    i is farther than `radius` from j, projects onto the segment viewpoint -> j strictly inside it, and lies
    within `radius` of it (the reference code's IsPointOccluded)."""
    r2 = radius * radius
    to_query = points - viewpoint  # (N, 3) j
    length2 = jnp.sum(to_query * to_query, axis=1)  # (N,)
    to_occluder = points - viewpoint  # (N, 3) i

    def one(query, q_length2, q_point):
        projection = to_occluder @ query  # (N,) over occluders i
        alpha = projection / jnp.maximum(q_length2, 1e-12)
        closest = viewpoint[None, :] + alpha[:, None] * query[None, :]
        distance2 = jnp.sum((closest - points) ** 2, axis=1)
        separated = jnp.sum((points - q_point) ** 2, axis=1) > r2
        hit = mask & separated & (projection > 0.0) & (projection < q_length2) & (distance2 < r2)
        return jnp.any(hit)

    return jax.vmap(one)(to_query, length2, points)


@functools.partial(jax.jit, static_argnames=("k",))
def _pca_and_visibility(points, mask, viewpoints, radius, k: int):
    normals = pca_normals(points, knn_indices(points, mask, k))
    visible = ~jax.vmap(lambda v: occluded_from(points, mask, v, radius))(viewpoints)  # (V, N)
    return normals, visible


def visibility_normals(points: np.ndarray, config: NormalsConfig = DEFAULT_NORMALS) -> np.ndarray:
    """(N, 3) unit outward normals of a completed cloud (N, 3) [m], any frame; see the module docstring.

    Host wrapper around one jitted kernel (dense O(N^2) per viewpoint: meant for 1024-point completions).
    """
    points = np.asarray(points, np.float32).reshape(-1, 3)
    n = len(points)
    if n < 3:
        raise ValueError(f"need at least 3 points for normals, got {n}")
    nearest, _ = cKDTree(points).query(points, k=2)
    radius = float(np.sort(nearest[:, 1])[int(config.ray_radius_quantile * n)])
    centre = points.mean(axis=0)
    viewpoints = centre[None, :] + config.view_distance * VIEW_DIRECTIONS
    mask = np.ones(n, bool)
    normals, visible = _pca_and_visibility(points, mask, viewpoints, radius, k=min(config.neighbours, n))
    normals, visible = np.asarray(normals, np.float64), np.asarray(visible)
    assigned = np.full(n, -1)
    for v in range(len(viewpoints)):  # the last viewpoint that sees a point wins, as in the reference
        assigned[visible[v]] = v
    unseen = assigned < 0
    if unseen.all():
        assigned[:] = len(viewpoints) - 1
    elif unseen.any():
        _, nearest_seen = cKDTree(points[~unseen]).query(points[unseen])
        assigned[unseen] = assigned[~unseen][nearest_seen]
    towards = viewpoints[assigned].astype(np.float64) - points
    flip = np.sum(normals * towards, axis=1) < 0.0
    normals[flip] *= -1.0
    return normals
