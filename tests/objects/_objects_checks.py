"""Geometric checks for the object tests: stability on the base, convex-part coverage, contact patches."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull


def support_margin(mesh: trimesh.Trimesh, contact_tol: float = 1e-6) -> float:
    """Distance [m] from the centre of mass's (x, y) to the edge of the support polygon, negative if outside.

    The support polygon is the 2-D convex hull of the vertices touching the table (z <= contact_tol).
    """
    contact = mesh.vertices[mesh.vertices[:, 2] <= mesh.bounds[0][2] + contact_tol][:, :2]
    if len(contact) < 3:
        return -np.inf
    hull = ConvexHull(contact)
    com = mesh.center_mass[:2]
    return float(-np.max(hull.equations[:, :2] @ com + hull.equations[:, 2]))


def contact_patches(mesh: trimesh.Trimesh, contact_tol: float = 1e-6) -> int:
    """Number of separate face patches where the mesh touches the table (faces lying in its lowest plane)."""
    low = mesh.vertices[:, 2] <= mesh.bounds[0][2] + contact_tol
    faces = np.nonzero(low[mesh.faces].all(axis=1))[0]
    if len(faces) == 0:
        return 0
    patch = trimesh.Trimesh(mesh.vertices, mesh.faces[faces], process=False)
    patch.merge_vertices()
    return len(patch.split(only_watertight=False))


def inside_any(parts: tuple[trimesh.Trimesh, ...], points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(N,) bool: point inside (or within tol of) at least one convex part, via the parts' facet planes."""
    inside = np.zeros(len(points), dtype=bool)
    for part in parts:
        hull = ConvexHull(part.vertices)
        inside |= np.max(points @ hull.equations[:, :3].T + hull.equations[:, 3], axis=1) <= tol
    return inside


def distance_to_union(parts: tuple[trimesh.Trimesh, ...], points: np.ndarray) -> np.ndarray:
    """(N,) distance [m] from each point to the union of the convex parts (0 inside)."""
    distance = np.zeros(len(points))
    outside = ~inside_any(parts, points)
    if outside.any():
        best = np.full(int(outside.sum()), np.inf)
        for part in parts:
            _, d, _ = trimesh.proximity.closest_point(part, points[outside])
            best = np.minimum(best, d)
        distance[outside] = best
    return distance


def is_convex_mesh(part: trimesh.Trimesh) -> bool:
    """Every vertex is a hull vertex and the hull has the part's volume."""
    hull = ConvexHull(part.vertices)
    return len(hull.vertices) == len(part.vertices) and abs(hull.volume - part.volume) <= 1e-6 * hull.volume
