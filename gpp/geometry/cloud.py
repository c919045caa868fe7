"""Point-cloud helpers shared by the grasp and place geometry: padding, voxel grids, k-NN PCA normals.

Clouds enter the JAX kernels as fixed-size padded arrays with a boolean validity mask, so that one compiled
kernel serves clouds of any size up to the padding; the host helpers here build those arrays.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def pad_cloud(points: np.ndarray, size: int, *extra: np.ndarray) -> tuple[np.ndarray, ...]:
    """Pad (N, 3) points (and per-point arrays in `extra`) to `size` rows; returns (points, mask, *extra).

    Padding rows are zeros with mask False. Raises ValueError if N > size.
    """
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    n = points.shape[0]
    if n > size:
        raise ValueError(f"cloud has {n} points, more than the padded size {size}")
    out_points = np.zeros((size, 3), np.float32)
    out_points[:n] = points
    mask = np.zeros(size, bool)
    mask[:n] = True
    padded = []
    for array in extra:
        array = np.asarray(array)
        out = np.zeros((size,) + array.shape[1:], array.dtype)
        out[:n] = array
        padded.append(out)
    return (out_points, mask, *padded)


def voxel_downsample(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Host: (N, 3) points [m] -> (V, 3) centroids of the occupied voxels of edge `voxel_size` [m].

    The centroid (not the voxel centre) keeps surface points within half a voxel of where they were, as
    PCL's VoxelGrid does; the reference code checks hand collisions against such a grid (5 mm).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        return points.astype(np.float32)
    keys = np.floor(points / voxel_size).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, points)
    return (sums / counts[:, None]).astype(np.float32)


def knn_indices(points: jnp.ndarray, mask: jnp.ndarray, k: int) -> jnp.ndarray:
    """(N, 3) points, (N,) mask -> (N, k) int32 indices of each point's k nearest valid points (itself
    included). Dense O(N^2): meant for clouds of a few thousand points (completed clouds have 1024)."""
    sq = jnp.sum(points * points, axis=1)
    d2 = sq[:, None] + sq[None, :] - 2.0 * points @ points.T
    d2 = jnp.where(mask[None, :], d2, jnp.inf)
    _, idx = jax.lax.top_k(-d2, k)
    return idx.astype(jnp.int32)


def pca_normals(points: jnp.ndarray, neighbours: jnp.ndarray) -> jnp.ndarray:
    """(N, 3) points and (N, k) neighbour indices -> (N, 3) unit normals (smallest-eigenvalue axis of the
    neighbourhood covariance), unoriented."""
    nbr = points[neighbours]  # (N, k, 3)
    centred = nbr - jnp.mean(nbr, axis=1, keepdims=True)
    cov = jnp.einsum("nki,nkj->nij", centred, centred)
    _, vecs = jnp.linalg.eigh(cov)
    return vecs[:, :, 0]


def orient_away_from(normals: jnp.ndarray, points: jnp.ndarray, centre: jnp.ndarray) -> jnp.ndarray:
    """Flip each (N, 3) normal so that it points away from `centre` (3,): the reference code's orientation
    for completed clouds (outward for star-shaped objects)."""
    sign = jnp.where(jnp.sum(normals * (points - centre), axis=1) < 0.0, -1.0, 1.0)
    return normals * sign[:, None]


def orient_like(normals: jnp.ndarray, reference: jnp.ndarray) -> jnp.ndarray:
    """Flip each (N, 3) normal to agree in sign with the matching row of `reference` (N, 3)."""
    sign = jnp.where(jnp.sum(normals * reference, axis=1) < 0.0, -1.0, 1.0)
    return normals * sign[:, None]


def masked_centroid(points: jnp.ndarray, mask: jnp.ndarray) -> jnp.ndarray:
    """Mean (3,) of the valid rows of (N, 3) points."""
    weight = mask.astype(points.dtype)
    return jnp.sum(points * weight[:, None], axis=0) / jnp.maximum(jnp.sum(weight), 1.0)


def estimate_normals(points: jnp.ndarray, mask: jnp.ndarray, k: int = 16) -> jnp.ndarray:
    """Outward normals of a completed cloud: k-NN PCA, oriented away from the cloud's centroid.

    points: (N, 3) float32 [m], any frame; mask: (N,) bool valid rows; k: neighbourhood size (the reference
    code uses 30 on dense ground-truth clouds; 16 suits 1024-point completions). Returns (N, 3) unit normals
    (padding rows are meaningless). See docs/geometry_costs.md for the measured orientation error.
    """
    idx = knn_indices(points, mask, k)
    normals = pca_normals(points, idx)
    return orient_away_from(normals, points, masked_centroid(points, mask))


def farthest_point_indices(points: jnp.ndarray, n: int) -> jnp.ndarray:
    """Indices (n,) of a farthest-point sample of points (N, 3), N >= n: row 0 first, then each time the
    row farthest from those taken (ties: the lowest index, as np.argmax). Jittable and vmappable (one
    lax.fori_loop of n - 1 steps over N distances)."""
    if n > points.shape[0]:
        raise ValueError(f"cannot take {n} farthest points of {points.shape[0]}")

    def step(i, state):
        taken, nearest = state
        d = jnp.sum(jnp.square(points - points[taken[i - 1]]), axis=-1)
        nearest = jnp.minimum(nearest, d)
        return taken.at[i].set(jnp.argmax(nearest).astype(jnp.int32)), nearest

    taken = jnp.zeros(n, jnp.int32)
    nearest = jnp.full(points.shape[0], jnp.inf, points.dtype)
    taken, _ = jax.lax.fori_loop(1, n, step, (taken, nearest))
    return taken
