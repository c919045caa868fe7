"""Shape builder for the procedural generators: convex hulls and surfaces of revolution, unioned (manifold3d).

Every piece has a convex decomposition known by construction: a hull is its own convex part, a solid of
revolution is a stack of frustums, and a shell of revolution (mug wall, bowl) is a ring of sector hulls per
height band. The union of the pieces, minus the cavities of the shells, is the watertight mesh; the pieces,
merged vertically where that adds little volume, become `ObjectModel.convex_parts`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import manifold3d
import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from gpp.objects.hulls import hull_mesh, simplify_hull_points

MAX_PART_VERTICES = 64  # MJX convex mesh geoms, DESIGN.md ("<= 64 vertices per hull")


def circle_points(
    radius_x: float, radius_y: float, z: float, segments: int, phase: float = 0.0
) -> np.ndarray:
    """(segments, 3) points of an axis-aligned ellipse at height z, angles 2 pi k / segments + phase."""
    angles = 2.0 * np.pi * np.arange(segments) / segments + phase
    return np.stack([radius_x * np.cos(angles), radius_y * np.sin(angles), np.full(segments, z)], axis=1)


def box_points(lo: np.ndarray | list[float], hi: np.ndarray | list[float]) -> np.ndarray:
    """(8, 3) corners of the axis-aligned box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], dtype=float)
    return lo + corners * (hi - lo)


def bevelled_box_points(
    lo: np.ndarray | list[float], hi: np.ndarray | list[float], bevel: float
) -> np.ndarray:
    """(24, 3) points whose hull is the box [lo, hi] with its edges chamfered by `bevel` (absolute)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    points = []
    for axis in range(3):
        inset = np.full(3, bevel)
        inset[axis] = 0.0
        points.append(box_points(lo + inset, hi - inset))
    return np.concatenate(points)


def ellipsoid_points(
    centre: np.ndarray | list[float], radii: np.ndarray | list[float], rings: int = 3, segments: int = 8
) -> np.ndarray:
    """(rings * segments + 2, 3) points on an ellipsoid (poles and latitude rings), a low-poly hull source."""
    centre, radii = np.asarray(centre, float), np.asarray(radii, float)
    points = [np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0])]
    for ring in range(1, rings + 1):
        polar = np.pi * ring / (rings + 1)
        phase = 0.5 * (ring % 2) * 2 * np.pi / segments
        for k in range(segments):
            azimuth = 2 * np.pi * k / segments + phase
            points.append(
                np.array([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), -np.cos(polar)])
            )
    return centre + np.stack(points) * radii


def section_points(
    centre: np.ndarray,
    axis: np.ndarray,
    radius_u: float,
    radius_v: float,
    segments: int = 8,
    up: np.ndarray | None = None,
) -> np.ndarray:
    """(segments, 3) points of an ellipse centred at `centre` in the plane normal to `axis`.

    radius_v is along the projection of `up` (default world z, or x when axis is vertical) onto that plane.
    """
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, float)
    if abs(np.dot(axis, up / np.linalg.norm(up))) > 0.95:
        up = np.array([1.0, 0.0, 0.0])
    v = up - np.dot(up, axis) * axis
    v /= np.linalg.norm(v)
    u = np.cross(v, axis)
    angles = 2 * np.pi * np.arange(segments) / segments
    return (
        np.asarray(centre, float)
        + radius_u * np.cos(angles)[:, None] * u
        + radius_v * np.sin(angles)[:, None] * v
    )


def _counter_clockwise(polygon: np.ndarray) -> np.ndarray:
    """The (P, 2) polygon with positive signed area (manifold3d fills counter-clockwise contours)."""
    x, y = polygon[:, 0], polygon[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return polygon if area > 0 else polygon[::-1]


def _revolve(polygon: np.ndarray, segments: int, scale_y: float, x: float, y: float) -> manifold3d.Manifold:
    solid = manifold3d.Manifold.revolve(manifold3d.CrossSection([_counter_clockwise(polygon)]), segments)
    if scale_y != 1.0:
        solid = solid.scale([1.0, scale_y, 1.0])
    return solid.translate([x, y, 0.0])


@dataclasses.dataclass(frozen=True)
class Profile:
    """A surface of revolution about the vertical axis through (x, y): samples of height and radii.

    z: (K,) non-decreasing heights [m]; r_out: (K,) outer radius; r_in: (K,) inner radius (0 = solid at that
    height, > 0 = open cavity of that radius, which must reach the top sample). scale_y squashes y (ovals).
    """

    z: np.ndarray
    r_out: np.ndarray
    r_in: np.ndarray
    x: float = 0.0
    y: float = 0.0
    scale_y: float = 1.0
    segments: int = 24
    sector_size: int = 3  # revolve segments per convex sector of a shell band
    merge_tolerance: float = 0.03  # merge vertical bands whose joint hull adds <= this fraction of volume

    def __post_init__(self) -> None:
        for name in ("z", "r_out", "r_in"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        if not (self.z.shape == self.r_out.shape == self.r_in.shape) or np.any(np.diff(self.z) < 0):
            raise ValueError("profile samples must share one shape and z must be non-decreasing")
        if np.any(self.r_in >= self.r_out - 1e-9) or np.any(self.r_in < 0):
            raise ValueError("profile needs 0 <= r_in < r_out at every sample")
        if self.segments % self.sector_size:
            raise ValueError("segments must be a multiple of sector_size")

    def polygon(self) -> np.ndarray:
        """(P, 2) closed (r, z) polygon, counter-clockwise, outer side up and inner side (or axis) down."""
        outer = list(zip(self.r_out, self.z, strict=True))
        inner = list(zip(self.r_in[::-1], self.z[::-1], strict=True))
        # consecutive points on the axis are collinear: keep only the first and last of each run
        polygon = outer + inner
        kept: list[tuple[float, float]] = []
        for i, point in enumerate(polygon):
            on_axis = point[0] <= 0.0
            prev_on = i > 0 and polygon[i - 1][0] <= 0.0
            next_on = i + 1 < len(polygon) and polygon[i + 1][0] <= 0.0
            if on_axis and prev_on and next_on:
                continue
            if kept and np.allclose(kept[-1], point):
                continue
            kept.append(point)
        return _counter_clockwise(np.asarray(kept, float))

    def manifold(self) -> manifold3d.Manifold:
        """The revolved solid (cavity included) as a manifold3d solid, model units."""
        return _revolve(self.polygon(), self.segments, self.scale_y, self.x, self.y)

    def cavity(self) -> manifold3d.Manifold | None:
        """The open cavity (r < r_in, extended 1 m above the top) as a solid to subtract, or None."""
        hollow = np.nonzero(self.r_in > 0)[0]
        if len(hollow) == 0:
            return None
        first = hollow[0]
        bottom = self.z[first - 1] if first > 0 else self.z[first]
        pts = [(0.0, bottom)] + [(self.r_in[k], self.z[k]) for k in hollow]
        top = self.z[hollow[-1]] + 1.0
        pts += [(self.r_in[hollow[-1]], top), (0.0, top)]
        return _revolve(np.asarray(pts), self.segments, self.scale_y, self.x, self.y)

    def _place(self, points: np.ndarray) -> np.ndarray:
        return points * np.array([1.0, self.scale_y, 1.0]) + np.array([self.x, self.y, 0.0])

    def part_columns(self) -> list[list[np.ndarray]]:
        """Convex pieces in vertical columns (the solid core, then one per shell sector), bottom to top.

        Each piece is a (M, 3) point set whose hull is one band of the solid: a frustum where the band is
        solid, a sector of the wall where it is hollow. The union of all hulls covers the revolved mesh.
        """
        n = self.segments
        angles = 2 * np.pi * np.arange(n + 1) / n
        core: list[np.ndarray] = []
        sectors: list[list[np.ndarray]] = [[] for _ in range(n // self.sector_size)]
        for k in range(len(self.z) - 1):
            z0, z1 = self.z[k], self.z[k + 1]
            if z1 - z0 < 1e-9:
                continue
            if self.r_in[k] == 0.0 and self.r_in[k + 1] == 0.0:
                ring0 = circle_points(self.r_out[k], self.r_out[k], z0, n)
                ring1 = circle_points(self.r_out[k + 1], self.r_out[k + 1], z1, n)
                core.append(self._place(np.concatenate([ring0, ring1])))
                continue
            for s in range(n // self.sector_size):
                a = angles[s * self.sector_size : (s + 1) * self.sector_size + 1]
                ends = a[[0, -1]]
                pts = []
                for z, r_o, r_i in (
                    (z0, self.r_out[k], self.r_in[k]),
                    (z1, self.r_out[k + 1], self.r_in[k + 1]),
                ):
                    pts.append(np.stack([r_o * np.cos(a), r_o * np.sin(a), np.full(len(a), z)], axis=1))
                    pts.append(np.stack([r_i * np.cos(ends), r_i * np.sin(ends), np.full(2, z)], axis=1))
                sectors[s].append(self._place(np.concatenate(pts)))
        return [core] + [column for column in sectors if column]


def merge_column(
    column: list[np.ndarray], tolerance: float, max_vertices: int = MAX_PART_VERTICES
) -> list[np.ndarray]:
    """Greedily merge vertically adjacent convex pieces while the hull adds <= tolerance of their volume.

    The pieces of a column are disjoint bands, so the sum of their hull volumes is the volume they cover.
    """
    merged: list[np.ndarray] = []
    volumes: list[float] = []
    for piece in column:
        hull = ConvexHull(piece)
        piece, volume = piece[hull.vertices], float(hull.volume)
        if merged:
            joined = ConvexHull(np.concatenate([merged[-1], piece]))
            if (
                joined.volume <= (1.0 + tolerance) * (volumes[-1] + volume)
                and len(joined.vertices) <= max_vertices
            ):
                merged[-1] = joined.points[joined.vertices]
                volumes[-1] += volume
                continue
        merged.append(piece)
        volumes.append(volume)
    return merged


def clip_hull_points(points: np.ndarray, x_min: float) -> np.ndarray:
    """Vertices of the convex hull of (N, 3) points intersected with the half-space x >= x_min."""
    hull = ConvexHull(points)
    vertices = hull.points
    keep = vertices[hull.vertices][vertices[hull.vertices, 0] >= x_min]
    edges = np.concatenate([hull.simplices[:, [0, 1]], hull.simplices[:, [1, 2]], hull.simplices[:, [2, 0]]])
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    crossing = (a[:, 0] - x_min) * (b[:, 0] - x_min) < 0
    a, b = a[crossing], b[crossing]
    t = (x_min - a[:, 0]) / (b[:, 0] - a[:, 0])
    cut = a + t[:, None] * (b - a)
    return np.concatenate([keep, cut])


class ShapeBuilder:
    """Collects convex hulls and profiles, then yields (watertight mesh, convex parts) in the model frame."""

    def __init__(self) -> None:
        self.hulls: list[np.ndarray] = []
        self.clips: list[float | None] = []
        self.profiles: list[Profile] = []

    def hull(self, *point_sets: np.ndarray, keep_x_above: float | None = None) -> None:
        """Add the convex hull of the given points (one convex part).

        keep_x_above: clip the convex part to x >= this value (parts that reach into a cavity; the mesh itself
        has every cavity subtracted anyway).
        """
        self.hulls.append(np.concatenate([np.asarray(p, float) for p in point_sets]))
        self.clips.append(keep_x_above)

    def revolve(self, profile: Profile) -> None:
        """Add a surface of revolution (its cavity, if any, is cut from every hull as well)."""
        self.profiles.append(profile)

    def centroid_estimate(self) -> np.ndarray:
        """Volume-weighted centre of the hulls added so far (pieces overlap a little), (3,) [m]."""
        volumes, centres = [], []
        for points in self.hulls:
            hull = hull_mesh(points)
            volumes.append(hull.volume)
            centres.append(hull.center_mass)
        for profile in self.profiles:
            mesh = _to_trimesh(profile.manifold())
            volumes.append(mesh.volume)
            centres.append(mesh.center_mass)
        return np.average(np.asarray(centres), axis=0, weights=np.asarray(volumes))

    def build(
        self,
        scale_for: Callable[[np.ndarray], np.ndarray],
        max_vertices: int = MAX_PART_VERTICES,
    ) -> tuple[trimesh.Trimesh, tuple[trimesh.Trimesh, ...]]:
        """Union everything, move to the model frame (bottom centre), scale, and return (mesh, convex parts).

        scale_for: maps the unscaled bounding-box extents (3,) to the per-axis scale factors (3,) to apply
        (uniform for the categories, per axis for blocks, coasters and task bottles).
        """
        solids = [manifold3d.Manifold.hull_points(p) for p in self.hulls]
        union = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)
        cavities = [c for c in (p.cavity() for p in self.profiles) if c is not None]
        if cavities and solids:
            union = manifold3d.Manifold.batch_boolean([union] + cavities, manifold3d.OpType.Subtract)
        union = manifold3d.Manifold.batch_boolean(
            [union] + [p.manifold() for p in self.profiles], manifold3d.OpType.Add
        )
        mesh = _to_trimesh(union)
        lo, hi = mesh.bounds
        shift = -np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
        scale = np.broadcast_to(np.asarray(scale_for(hi - lo), dtype=float), (3,))
        transform = np.diag(np.append(scale, 1.0))
        transform[:3, 3] = shift * scale
        mesh.apply_transform(transform)

        pieces = []
        for points, clip in zip(self.hulls, self.clips, strict=True):
            if clip is not None and points[:, 0].min() < clip:
                points = clip_hull_points(points, clip)
            pieces.append(points)
        for profile in self.profiles:
            for column in profile.part_columns():
                pieces.extend(merge_column(column, profile.merge_tolerance, max_vertices))
        parts = []
        for points in pieces:
            placed = (points + shift) * scale
            parts.append(hull_mesh(simplify_hull_points(placed, max_vertices)))
        return mesh, tuple(parts)


def _to_trimesh(solid: manifold3d.Manifold) -> trimesh.Trimesh:
    """Manifold -> trimesh, dropping zero-volume slivers that unions of touching hulls can leave behind."""
    pieces = solid.decompose()
    total = sum(abs(p.volume()) for p in pieces)
    kept = [p for p in pieces if abs(p.volume()) > 1e-6 * total]
    if len(kept) != len(pieces):
        solid = manifold3d.Manifold.batch_boolean(kept, manifold3d.OpType.Add)
    out = solid.to_mesh()
    # no vertex merging: manifold3d's topology is already closed, and merging near-duplicates could break it
    mesh = trimesh.Trimesh(
        np.asarray(out.vert_properties[:, :3], dtype=np.float64),
        np.asarray(out.tri_verts, dtype=np.int64),
        process=False,
    )
    if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
        raise RuntimeError("manifold3d union is not a watertight volume")
    return mesh
