"""Synthetic clouds for the task tests: surface samples of trimesh primitives, seeded."""

from __future__ import annotations

import numpy as np
import trimesh


def surface_points(mesh: trimesh.Trimesh, count: int = 1024, seed: int = 0) -> np.ndarray:
    """(count, 3) points sampled uniformly on the mesh surface, deterministic from the seed."""
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return np.asarray(points, dtype=np.float64)


def transform(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) pose to (N, 3) points."""
    return points @ pose[:3, :3].T + pose[:3, 3]
