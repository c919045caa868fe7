"""Object sets: seeded procedural generators, splits, folders of meshes and convex decompositions."""

from gpp.objects.model import ObjectModel

__all__ = ["ObjectModel"]
