"""Object sets: seeded procedural generators, splits, folders of meshes and convex decompositions."""

from gpp.objects.decompose import DecompositionConfig, convex_parts, merge_parts
from gpp.objects.generators import CATEGORIES, generate
from gpp.objects.model import ObjectModel
from gpp.objects.sets import (
    SPLITS,
    TASK_SETS,
    load_mesh_folder,
    load_object_set,
    members,
    sample_objects,
    set_names,
)

__all__ = [
    "CATEGORIES",
    "SPLITS",
    "TASK_SETS",
    "DecompositionConfig",
    "ObjectModel",
    "convex_parts",
    "generate",
    "load_mesh_folder",
    "load_object_set",
    "members",
    "merge_parts",
    "sample_objects",
    "set_names",
]
