"""Convex hull helpers shared by the generators and the decomposition: hull meshes with a vertex budget.

MJX collides convex meshes; its cost grows with vertex count, so every convex part is kept to <= 64 vertices.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import ConvexHull


def hull_mesh(points: np.ndarray) -> trimesh.Trimesh:
    """Convex hull of (N, 3) points as a watertight trimesh with outward faces (qhull)."""
    points = np.asarray(points, dtype=np.float64)
    hull = ConvexHull(points)
    vertices = points[hull.vertices]
    remap = np.full(len(points), -1, dtype=np.int64)
    remap[hull.vertices] = np.arange(len(hull.vertices))
    faces = remap[hull.simplices]
    # orient every triangle along qhull's outward facet normal
    tri = vertices[faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.einsum("ij,ij->i", normals, hull.equations[:, :3]) < 0
    faces[flip] = faces[flip][:, ::-1]
    return trimesh.Trimesh(vertices, faces, process=False)


def simplify_hull_points(points: np.ndarray, max_vertices: int) -> np.ndarray:
    """Hull vertices of (N, 3) points reduced to at most max_vertices by farthest-point sampling.

    Farthest-point sampling keeps the extreme vertices first, so the reduced hull loses little volume
    (a few percent for smooth shapes at 64 vertices). Returns (M, 3), M <= max_vertices.
    """
    if max_vertices < 4:
        raise ValueError(f"max_vertices must be >= 4, got {max_vertices}")
    points = np.asarray(points, dtype=np.float64)
    vertices = points[ConvexHull(points).vertices]
    if len(vertices) <= max_vertices:
        return vertices
    centre = vertices.mean(axis=0)
    chosen = [int(np.argmax(np.linalg.norm(vertices - centre, axis=1)))]
    distance = np.linalg.norm(vertices - vertices[chosen[0]], axis=1)
    for _ in range(max_vertices - 1):
        nxt = int(np.argmax(distance))
        chosen.append(nxt)
        distance = np.minimum(distance, np.linalg.norm(vertices - vertices[nxt], axis=1))
    return vertices[np.sort(chosen)]
