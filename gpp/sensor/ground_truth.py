"""Full ground-truth point cloud of one object: multi-view ray casting, 2 mm voxels, outward PCA normals.

DESIGN.md (reference code): views from the 6 axis directions and 4 diagonals at 0.60 m, voxel 2 mm,
normals from k = 30 neighbours oriented toward the viewpoint that saw the point. The views here cast a
dense grid of rays (1 mm apart at the object) so that every visible 2 mm voxel is hit; the result, in the
model frame, is cached in memory and on disk (npz, no pickle) by mesh hash and settings.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from gpp.objects.model import ObjectModel


@dataclasses.dataclass(frozen=True)
class GroundTruthConfig:
    """Settings of the ground-truth cloud (reference values from DESIGN.md)."""

    distance: float = 0.60  # m, viewpoint to object centre; reference code
    voxel: float = 0.002  # m; reference code
    k_neighbours: int = 30  # normals; reference code
    ray_pitch: float = 0.001  # m between neighbouring rays at the object centre (half a voxel)
    cache_dir: str | None = None  # None: $GPP_CACHE_DIR/ground_truth or ~/.cache/gpp/ground_truth

    def key(self) -> str:
        data = {k: v for k, v in dataclasses.asdict(self).items() if k != "cache_dir"}
        return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:10]


def view_directions() -> np.ndarray:
    """(10, 3) unit vectors from the object centre to the viewpoints: +-x, +-y, +-z and 4 upper diagonals."""
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    diagonals = np.array([[1, 1, 1], [1, -1, 1], [-1, 1, 1], [-1, -1, 1]], dtype=np.float64) / np.sqrt(3.0)
    return np.concatenate([axes, diagonals])


def _cast_views(mesh: trimesh.Trimesh, config: GroundTruthConfig) -> tuple[np.ndarray, np.ndarray]:
    """Hits of all views: points (N,3) and the viewpoint (N,3) each point was seen from, model frame."""
    centre = mesh.bounds.mean(axis=0)
    radius = float(np.linalg.norm(mesh.extents)) / 2.0 * 1.02
    n = max(8, int(np.ceil(2.0 * radius / config.ray_pitch)))
    grid = (np.arange(n) + 0.5) / n * 2.0 * radius - radius
    gu, gv = (a.ravel() for a in np.meshgrid(grid, grid))
    intersector = mesh.ray
    points, viewpoints = [], []
    for direction in view_directions():
        viewpoint = centre + config.distance * direction
        helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        u = np.cross(helper, direction)
        u /= np.linalg.norm(u)
        v = np.cross(direction, u)
        targets = centre + gu[:, None] * u + gv[:, None] * v  # grid on the plane through the centre
        rays = targets - viewpoint
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        tri = intersector.intersects_first(np.broadcast_to(viewpoint, rays.shape), rays)
        hit = tri >= 0
        corners = mesh.triangles[tri[hit]]
        normal = mesh.face_normals[tri[hit]]
        denom = np.einsum("ij,ij->i", rays[hit], normal)
        t = np.einsum("ij,ij->i", corners[:, 0] - viewpoint, normal) / np.where(
            np.abs(denom) < 1e-12, 1e-12, denom
        )
        points.append(viewpoint + rays[hit] * t[:, None])
        viewpoints.append(np.broadcast_to(viewpoint, (int(hit.sum()), 3)))
    return np.concatenate(points), np.concatenate(viewpoints)


def _voxel_first(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices of one point per occupied voxel (the one nearest the voxel centre)."""
    cells = np.floor(points / voxel).astype(np.int64)
    offset = np.linalg.norm(points - (cells + 0.5) * voxel, axis=1)
    order = np.lexsort((offset, cells[:, 2], cells[:, 1], cells[:, 0]))
    sorted_cells = cells[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(sorted_cells[1:] != sorted_cells[:-1], axis=1)
    return np.sort(order[first])


def pca_normals(points: np.ndarray, viewpoints: np.ndarray, k: int) -> np.ndarray:
    """(N,3) unit normals: smallest principal axis of the k nearest neighbours, facing the viewpoint."""
    k = min(k, len(points))
    _, neighbours = cKDTree(points).query(points, k=k)
    local = points[neighbours] - points[neighbours].mean(axis=1, keepdims=True)  # (N,k,3)
    covariance = np.einsum("nki,nkj->nij", local, local)
    _, vectors = np.linalg.eigh(covariance)
    normals = vectors[:, :, 0]
    flip = np.einsum("ij,ij->i", normals, viewpoints - points) < 0
    normals[flip] *= -1.0
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def compute_ground_truth_cloud(
    mesh: trimesh.Trimesh, config: GroundTruthConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Uncached computation: (points (N,3), normals (N,3)) float32, mesh frame [m]."""
    points, viewpoints = _cast_views(mesh, config)
    if len(points) == 0:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.float32)
    keep = _voxel_first(points, config.voxel)
    points, viewpoints = points[keep], viewpoints[keep]
    normals = pca_normals(points, viewpoints, config.k_neighbours)
    return points.astype(np.float32), normals.astype(np.float32)


_MEMORY: dict[tuple[str, str], tuple[np.ndarray, np.ndarray]] = {}


def _cache_dir(config: GroundTruthConfig) -> Path:
    if config.cache_dir is not None:
        return Path(config.cache_dir)
    root = os.environ.get("GPP_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "gpp")
    return Path(root) / "ground_truth"


def ground_truth_cloud(
    obj: ObjectModel, config: GroundTruthConfig = GroundTruthConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth cloud of `obj`: points (N,3) and outward unit normals (N,3), float32, model frame [m].

    Cached in memory and on disk by mesh hash and settings.
    """
    key = (obj.mesh_hash, config.key())
    if key in _MEMORY:
        return _MEMORY[key]
    path = _cache_dir(config) / f"gt_{key[0]}_{key[1]}.npz"
    result = None
    if path.is_file():
        try:
            with np.load(path, allow_pickle=False) as data:
                result = (data["points"].astype(np.float32), data["normals"].astype(np.float32))
        except (OSError, KeyError, ValueError):  # corrupt cache entry: recompute and overwrite
            result = None
    if result is None:
        result = compute_ground_truth_cloud(obj.mesh, config)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp.npz")
            np.savez(tmp, points=result[0], normals=result[1])
            os.replace(tmp, path)
        except OSError:  # read-only cache: keep the in-memory copy only
            pass
    _MEMORY[key] = result
    return result
