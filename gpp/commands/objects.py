"""Write an object set (a split, a task set or a mesh folder) as OBJ files plus a gallery PNG.

Example: gpp objects --split test1 --out /tmp/test1   (or --objects DIR to check a folder of meshes)

Writes DIR/<name>.obj per object (<category>_<index>.obj for generated sets), DIR/gallery.png and
DIR/objects.json (name, category, source file, longest extent, volume, face and convex-part counts).

With --parts, also DIR/parts/<name>.obj: the convex parts MJX collides (one OBJ object per part); for folder
meshes that runs CoACD (seconds per mesh, cached by mesh hash for every later run).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from gpp.errors import GppError


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path
    """Output folder (created if missing)."""
    split: str | None = None
    """Object set: train, test1, test2 or a task set (bottles, bottles_train, coasters, blocks, ...)."""
    objects: Path | None = None
    """A folder of OBJ/STL/PLY meshes to load instead of a generated split."""
    seed: int = 0
    """Generator seed of the set (the same seed always gives the same objects)."""
    categories: tuple[str, ...] = ()
    """Only these categories of the split (empty: all)."""
    per_category: int = 0
    """Only the first N instances of each category (0: all), for quick previews."""
    gallery: bool = True
    """Draw gallery.png."""
    columns: int = 10
    """Objects per gallery row."""
    parts: bool = False
    """Also write the convex parts for MJX to DIR/parts/<name>.obj (CoACD, cached, for folder meshes)."""


def run(args: Args) -> int:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from gpp.objects.gallery import save_gallery
    from gpp.objects.sets import load_object_set, members

    if (args.split is None) == (args.objects is None):
        raise GppError("give exactly one of --split NAME or --objects DIR")
    if args.columns < 1:
        raise GppError(f"--columns must be >= 1, got {args.columns}")
    if args.per_category < 0:
        raise GppError(f"--per-category must be >= 0, got {args.per_category}")
    categories = list(args.categories) or None
    # resolve names and load folders first, so that bad input fails before any output is made
    if args.objects is not None:
        loaded = load_object_set(objects_dir=args.objects, categories=categories)
        if args.per_category:
            loaded = loaded[: args.per_category]
    else:
        chosen = members(args.split, categories)
        if args.per_category:
            first = {c: min(i for d, i in chosen if d == c) for c, _ in chosen}
            chosen = [(c, i) for c, i in chosen if i - first[c] < args.per_category]
    args.out.mkdir(parents=True, exist_ok=True)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeRemainingColumn(),
    )
    with Progress(*columns) as progress:
        if args.split is not None:
            task = progress.add_task(f"generating {args.split}", total=len(chosen))
            from gpp.objects.generators import generate

            objects = []
            for category, index in chosen:
                objects.append(generate(category, index, args.seed))
                progress.advance(task)
        else:
            objects = loaded
        part_counts: dict[str, int] = {}
        if args.parts:
            import trimesh

            from gpp.objects.decompose import convex_parts

            (args.out / "parts").mkdir(exist_ok=True)
            decompose = progress.add_task("convex parts", total=len(objects))
            for obj in objects:
                parts = convex_parts(obj)
                scene = trimesh.Scene({f"part_{k}": part for k, part in enumerate(parts)})
                scene.export(args.out / "parts" / f"{obj.name}.obj")
                part_counts[obj.name] = len(parts)
                progress.advance(decompose)
        write = progress.add_task("writing meshes", total=len(objects))
        summary = []
        for obj in objects:
            obj.mesh.export(args.out / f"{obj.name}.obj")
            n_parts = part_counts.get(obj.name, None if obj.convex_parts is None else len(obj.convex_parts))
            summary.append(
                {
                    "name": obj.name,
                    "category": obj.category,
                    "source": obj.source,
                    "file": f"{obj.name}.obj",
                    "extent_m": round(obj.extent, 6),
                    "extents_m": [round(float(e), 6) for e in obj.mesh.extents],
                    "volume_m3": float(obj.mesh.volume),
                    "faces": len(obj.mesh.faces),
                    "convex_parts": n_parts,
                }
            )
            progress.advance(write)
        (args.out / "objects.json").write_text(
            json.dumps(
                {
                    "split": args.split,
                    "objects_dir": None if args.objects is None else str(args.objects),
                    "seed": args.seed,
                    "objects": summary,
                },
                indent=1,
            )
        )
        if args.gallery:
            draw = progress.add_task("drawing gallery", total=len(objects))
            save_gallery(
                objects,
                args.out / "gallery.png",
                columns=args.columns,
                progress=lambda: progress.advance(draw),
            )
    print(f"wrote {len(objects)} objects to {args.out}" + (" and gallery.png" if args.gallery else ""))
    return 0
