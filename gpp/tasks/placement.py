"""Host geometry the arrangement planners share: rotations between directions, yaw rotations and the stable
support facets of a point cloud's convex hull (Tournassoud's centroid test, as in DESIGN.md). Poses are built
with gpp.transforms.np_pose.

Plain NumPy/SciPy on one cloud at a time: arrangement planning is host code and handles a few objects.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

# Hull triangles whose outward normals agree within this angle form one support facet (one flat face).
_COPLANAR_COS = np.cos(np.deg2rad(2.0))


def rotation_between(from_dir: np.ndarray, to_dir: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation R with R @ from_dir = to_dir (both (3,), any length > 0)."""
    a = np.asarray(from_dir, dtype=np.float64)
    b = np.asarray(to_dir, dtype=np.float64)
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    axis = np.cross(a, b)
    sin = np.linalg.norm(axis)
    cos = float(np.dot(a, b))
    if sin < 1e-12:
        if cos > 0:
            return np.eye(3)
        # Opposite directions: half a turn about any axis perpendicular to a.
        helper = np.eye(3)[int(np.argmin(np.abs(a)))]
        perp = np.cross(a, helper)
        perp /= np.linalg.norm(perp)
        return 2.0 * np.outer(perp, perp) - np.eye(3)
    k = axis / sin
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * skew + (1.0 - cos) * (skew @ skew)


def yaw_rotation(angle_rad: float | np.ndarray) -> np.ndarray:
    """Rotations about the world z axis: (3, 3) for one angle, (..., 3, 3) for an array (...,) of angles."""
    angle = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((*angle.shape, 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def support_facets(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stable support facets of a cloud: planes of its convex hull that the centroid projects into.

    points: (N, 3) any frame [m]; the centroid of the points stands in for the centre of mass (DESIGN.md).
    Returns normals (F, 3), outward unit normals of the supporting facets (place the object with a normal
    pointing down to rest on that facet), and areas (F,) [m^2]; sorted by decreasing area. Degenerate
    (flat or too small) clouds give no facets.
    """
    points = np.asarray(points, dtype=np.float64)
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        return np.zeros((0, 3)), np.zeros(0)
    centroid = points.mean(axis=0)
    normals = hull.equations[:, :3]
    triangles = points[hull.simplices]  # (T, 3, 3)
    areas = 0.5 * np.linalg.norm(
        np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1
    )

    unassigned = np.ones(len(normals), dtype=bool)
    out_normals, out_areas = [], []
    for seed in np.argsort(-areas):
        if not unassigned[seed]:
            continue
        group = unassigned & (normals @ normals[seed] >= _COPLANAR_COS)
        unassigned &= ~group
        normal = np.sum(normals[group] * areas[group, None], axis=0)
        normal /= np.linalg.norm(normal)
        # Project the centroid along the normal onto the facet's plane and test it against its triangles.
        offset = float(np.mean(triangles[group].reshape(-1, 3) @ normal))
        projected = centroid + (offset - centroid @ normal) * normal
        if _inside_any_triangle(projected, triangles[group], normal):
            out_normals.append(normal)
            out_areas.append(float(areas[group].sum()))
    if not out_normals:
        return np.zeros((0, 3)), np.zeros(0)
    order = np.argsort(-np.asarray(out_areas))
    return np.asarray(out_normals)[order], np.asarray(out_areas)[order]


def _inside_any_triangle(point: np.ndarray, triangles: np.ndarray, normal: np.ndarray) -> bool:
    """Whether `point` (on the plane) lies inside any of the (T, 3, 3) triangles (edges included)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    tolerance = -1e-12
    side_ab = np.cross(b - a, point - a) @ normal
    side_bc = np.cross(c - b, point - b) @ normal
    side_ca = np.cross(a - c, point - c) @ normal
    orientation = np.sign(np.cross(b - a, c - a) @ normal)
    inside = (side_ab * orientation >= tolerance) & (side_bc * orientation >= tolerance)
    inside &= side_ca * orientation >= tolerance
    return bool(np.any(inside))


def facet_down_rotation(normal: np.ndarray) -> np.ndarray:
    """(3, 3) rotation that turns the outward facet normal to point straight down (-z)."""
    return rotation_between(normal, np.array([0.0, 0.0, -1.0]))
