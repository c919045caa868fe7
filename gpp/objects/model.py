"""The object model every module shares: a named, watertight mesh in its model frame.

Model frame: metres, z up, origin at the bottom centre (x, y at the centre of the bounding box, z at the
lowest point), so that the identity pose on the table is the canonical task's goal orientation.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import trimesh


@dataclasses.dataclass(frozen=True)
class ObjectModel:
    """One object instance.

    name: unique within a set, `<category>_<index>` for generated objects, the file stem for folders.
    category: generator category ("mug", ...) or "custom" for meshes loaded from a folder.
    mesh: watertight triangle mesh, model frame [m].
    source: the file it was loaded from, or None for generated meshes.
    convex_parts: convex pieces whose union approximates the mesh, model frame [m], for MJX collision.
        Generators built from convex primitives fill it directly; otherwise None and
        `gpp.objects.decompose` computes (and caches) a convex decomposition.
    """

    name: str
    category: str
    mesh: trimesh.Trimesh
    source: str | None = None
    convex_parts: tuple[trimesh.Trimesh, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.mesh.faces) == 0:
            raise ValueError(f"object {self.name!r} has an empty mesh")

    @property
    def mesh_hash(self) -> str:
        """Content hash of vertices and faces (hex), the key of on-disk caches (convex decompositions)."""
        digest = hashlib.sha256()
        digest.update(np.ascontiguousarray(self.mesh.vertices, dtype=np.float64).tobytes())
        digest.update(np.ascontiguousarray(self.mesh.faces, dtype=np.int64).tobytes())
        return digest.hexdigest()[:24]

    @property
    def extent(self) -> float:
        """Longest side of the axis-aligned bounding box [m]."""
        return float(np.max(self.mesh.extents))
