"""Object sets: seeded procedural generators, splits, folders of meshes and convex decompositions."""

from gpp.objects.decompose import convex_parts
from gpp.objects.generators import CATEGORIES, generate
from gpp.objects.model import ObjectModel
from gpp.objects.sets import SPLITS, TASK_SETS, load_mesh_folder, load_object_set, sample_objects

__all__ = [
    "CATEGORIES",
    "SPLITS",
    "TASK_SETS",
    "ObjectModel",
    "convex_parts",
    "generate",
    "load_mesh_folder",
    "load_object_set",
    "sample_objects",
]
