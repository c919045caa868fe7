"""Tiny primitive objects for sim and sensor tests (boxes and prisms with their convex parts set)."""

from __future__ import annotations

import numpy as np
import trimesh

from gpp.objects.model import ObjectModel


def box_object(name: str, extents: tuple[float, float, float]) -> ObjectModel:
    """A box in its model frame (bottom centre at the origin)."""
    mesh = trimesh.creation.box(extents=extents)
    mesh.apply_translation([0.0, 0.0, extents[2] / 2.0])
    return ObjectModel(name, "box", mesh, convex_parts=(mesh.copy(),))


def prism_object(name: str, radius: float, height: float, sections: int = 10) -> ObjectModel:
    """A cylinder-like prism (few sides: cheap convex collisions)."""
    mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
    mesh.apply_translation([0.0, 0.0, height / 2.0])
    return ObjectModel(name, "bottle", mesh, convex_parts=(mesh.copy(),))


def primitive_pool() -> list[ObjectModel]:
    """Six distinct primitives, 2-12 cm."""
    return [
        box_object("box_a", (0.05, 0.04, 0.03)),
        prism_object("prism_a", 0.03, 0.10),
        box_object("box_b", (0.09, 0.03, 0.02)),
        prism_object("prism_b", 0.02, 0.06),
        box_object("box_c", (0.05, 0.05, 0.05)),
        prism_object("prism_c", 0.04, 0.04),
    ]


def surface_samples(obj: ObjectModel, pose: np.ndarray, count: int, seed: int) -> np.ndarray:
    """(count, 3) points on the object's surface, world frame."""
    points, _ = trimesh.sample.sample_surface(obj.mesh, count, seed=seed)
    return points @ pose[:3, :3].T + pose[:3, 3]
