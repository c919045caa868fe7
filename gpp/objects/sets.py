"""Object sets: the paper's splits (train, test1, test2), the task sets, and folders of OBJ/STL/PLY meshes.

Splits list (category, index) members and generate objects only when asked, so drawing a few objects for a
scene (`sample_objects`) costs a few milliseconds and loading a whole split a second or two.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

from gpp.errors import GppError, unknown_name
from gpp.objects.generators import CATEGORIES, generate
from gpp.objects.model import ObjectModel

SPLITS = ("train", "test1", "test2")
# Instances per category; DESIGN.md ("Splits", from the reference code's 3DNet Cat200 subset).
SPLIT_COUNTS: dict[str, dict[str, int]] = {
    "train": {"boat": 23, "bottle": 56, "box": 19, "car": 52, "dinosaur": 21, "mug": 56, "wine_glass": 36},
    "test1": {"boat": 7, "bottle": 18, "box": 6, "car": 17, "dinosaur": 7, "mug": 19, "wine_glass": 12},
    "test2": {"airplane": 74, "bowl": 31, "stapler": 30},
}
# First generator index of each split: train and test1 draw disjoint instances of the same categories.
SPLIT_INDEX_START = {"train": 0, "test1": 1000, "test2": 0}
# Task sets (DESIGN.md, bottles and blocks tasks): one category each; the *_train sets feed network training
# with instances disjoint from the evaluation set.
TASK_SETS: dict[str, tuple[str, int, int]] = {  # name -> (category, count, first index)
    "bottles": ("task_bottle", 60, 1000),
    "bottles_train": ("task_bottle", 240, 0),
    "coasters": ("coaster", 20, 0),
    "blocks": ("block", 100, 1000),
    "blocks_train": ("block", 400, 0),
}
MESH_SUFFIXES = (".obj", ".stl", ".ply")


def set_names() -> tuple[str, ...]:
    """Every name `load_object_set(split=...)` and `sample_objects` accept."""
    return SPLITS + tuple(TASK_SETS)


def members(split: str, categories: Sequence[str] | None = None) -> list[tuple[str, int]]:
    """(category, index) pairs of a split or task set, in a fixed order, without generating anything.

    categories: restrict a split to these categories (each must belong to it). Unknown names raise GppError.
    """
    if split in TASK_SETS:
        category, count, start = TASK_SETS[split]
        table = {category: count}
        start_of = start
    elif split in SPLITS:
        table = SPLIT_COUNTS[split]
        start_of = SPLIT_INDEX_START[split]
    else:
        raise unknown_name("object set", split, set_names())
    chosen = list(table)
    if categories is not None:
        for category in categories:
            if category not in table:
                if category in CATEGORIES:
                    raise GppError(
                        f"category {category!r} is not in {split!r}; its categories: "
                        f"{', '.join(sorted(table))}"
                    )
                raise unknown_name("category", category, list(table))
        chosen = [c for c in chosen if c in set(categories)]
    return [(c, start_of + i) for c in chosen for i in range(table[c])]


def load_object_set(
    split: str | None = None,
    objects_dir: str | Path | None = None,
    seed: int = 0,
    categories: list[str] | None = None,
) -> list[ObjectModel]:
    """All objects of a split / task set (generated from `seed`) or of a folder of meshes.

    Exactly one of split and objects_dir must be given. categories filters either (for a folder it matches
    ObjectModel.category, which is "custom" for loaded meshes).
    """
    if (split is None) == (objects_dir is None):
        raise GppError("give exactly one of a split (" + ", ".join(set_names()) + ") or an objects folder")
    if objects_dir is not None:
        objects = load_mesh_folder(objects_dir)
        if categories is not None:
            objects = [o for o in objects if o.category in categories]
            if not objects:
                raise GppError(f"no objects of categories {categories} in {objects_dir}")
        return objects
    return [generate(category, index, seed) for category, index in members(split, categories)]


def sample_objects(
    source: str | Path | Sequence[ObjectModel],
    n: int,
    rng: np.random.Generator,
    seed: int = 0,
    categories: list[str] | None = None,
) -> list[ObjectModel]:
    """n distinct objects drawn uniformly without replacement, generating only those drawn.

    source: a split / task set name, a folder of meshes (a Path, or a string that is not a set name), or an
    already loaded list of objects. rng: drives which members are drawn; seed: the generator seed of the
    set (as in load_object_set).
    """
    if isinstance(source, Path) or (
        isinstance(source, str) and source not in set_names() and Path(source).is_dir()
    ):
        source = load_mesh_folder(source)
    if isinstance(source, str):
        pool = members(source, categories)
        if n > len(pool):
            raise GppError(f"cannot draw {n} distinct objects from {source!r}, which has {len(pool)}")
        picks = rng.choice(len(pool), size=n, replace=False)
        return [generate(*pool[int(i)], seed) for i in picks]
    objects = list(source)
    if n > len(objects):
        raise GppError(f"cannot draw {n} distinct objects from a set of {len(objects)}")
    return [objects[int(i)] for i in rng.choice(len(objects), size=n, replace=False)]


def to_model_frame(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Translate a mesh so that its bounding box is centred in x, y and its lowest point is at z = 0."""
    lo, hi = mesh.bounds
    mesh = mesh.copy()
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return mesh


def _repair(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    trimesh.repair.fill_holes(mesh)
    trimesh.repair.fix_normals(mesh)
    return mesh


def _is_solid(mesh: trimesh.Trimesh) -> bool:
    return bool(
        len(mesh.faces) > 0 and mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 1e-12
    )


# The largest object a mesh may describe [m]: the gripper opens 8.5 cm and the workspace is 18 x 36 cm, so a
# mesh over 1 m is almost surely in other units (and its ground-truth cloud would not fit in memory).
MAX_EXTENT_M = 1.0


def load_mesh_file(path: str | Path) -> ObjectModel | None:
    """One mesh file as an ObjectModel (category "custom", name = file stem), repaired where trimesh can.

    Returns None (with a warning naming the file) when the mesh cannot be read or made a watertight volume,
    or is larger than MAX_EXTENT_M. Units are taken as metres; the mesh is only translated into the model
    frame.
    """
    path = Path(path)
    try:
        loaded = trimesh.load(path, force="mesh", process=True)
    except Exception as error:  # trimesh raises many types for malformed files
        warnings.warn(f"skipping {path}: cannot read it as a mesh ({error})", stacklevel=2)
        return None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        warnings.warn(f"skipping {path}: it contains no triangles", stacklevel=2)
        return None
    mesh = loaded
    if not _is_solid(mesh):
        mesh = _repair(mesh)
        if not _is_solid(mesh):
            warnings.warn(
                f"skipping {path}: not watertight or without volume, and trimesh could not repair it "
                "(fill_holes, fix_normals, merge_vertices)",
                stacklevel=2,
            )
            return None
    longest = float(np.max(mesh.extents))
    if longest > MAX_EXTENT_M:
        # the usual cause is a file in millimetres; left in, it would ask the ground-truth ray grid (1 mm
        # pitch, quadratic in the size) for over 100 GiB
        warnings.warn(
            f"skipping {path}: its longest extent is {longest:g} m, over the {MAX_EXTENT_M:g} m an object "
            "may have (meshes are read as metres; a file in millimetres needs scaling by 0.001, e.g. "
            "trimesh's mesh.apply_scale(0.001) before export)",
            stacklevel=2,
        )
        return None
    if longest < 0.005:
        warnings.warn(f"{path}: longest extent {longest:g} m; meshes are read as metres", stacklevel=2)
    return ObjectModel(name=path.stem, category="custom", mesh=to_model_frame(mesh), source=str(path))


def load_mesh_folder(path: str | Path) -> list[ObjectModel]:
    """Every OBJ/STL/PLY mesh in a folder (not recursive, sorted by file name) as ObjectModels.

    Broken meshes are skipped with a warning; a missing folder, a folder without meshes, or one whose meshes
    are all unusable raises GppError. Names are file stems, made unique with the suffix when stems repeat.
    """
    folder = Path(path)
    if not folder.exists():
        raise GppError(f"objects folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise GppError(f"objects folder {str(folder)!r} is not a folder")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise GppError(
            f"objects folder {str(folder)!r} has no mesh files (valid suffixes: {', '.join(MESH_SUFFIXES)})"
        )
    stems = [p.stem for p in files]
    objects = []
    for file in files:
        obj = load_mesh_file(file)
        if obj is None:
            continue
        if stems.count(file.stem) > 1:
            obj = ObjectModel(
                name=f"{file.stem}_{file.suffix.lower()[1:]}",
                category=obj.category,
                mesh=obj.mesh,
                source=obj.source,
            )
        objects.append(obj)
    if not objects:
        raise GppError(f"no usable meshes in {str(folder)!r}: all {len(files)} files were skipped")
    return objects
