"""Generate perception data and train + calibrate the segmentation and completion networks.

Examples:
  python train/perception_train.py --recipe tiny --data-dir /tmp/pdata --out /tmp/pweights   # CPU smoke run
  python train/perception_train.py --recipe full --workers 16 --out assets/weights           # GPU job
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import gpp  # noqa: F401  (process flags before jax)
from gpp.perception.recipes import Recipe, get_recipe, run_recipe


@dataclasses.dataclass(frozen=True)
class Args:
    recipe: str = "tiny"  # tiny (CPU test) or full (GPU)
    data_dir: Path = Path("data/perception")  # shards; an interrupted run resumes from here
    out: Path = Path("assets/weights")  # checkpoints: OUT/segmentation/<task>, OUT/completion/<task>
    workers: int = 1  # data generation processes
    parts: tuple[str, ...] = ("data", "segmentation", "completion")  # run a subset, e.g. data first
    resume: Path | None = None  # weights directory (like --out) to continue training from
    fresh: tuple[str, ...] = ()  # networks (segmentation, completion) trained from scratch even with --resume
    source: str | None = None  # override the recipe's data source (sim or synthetic)
    data_time_budget_s: float | None = None  # override the recipe's data generation budget
    train_shards: int | None = None  # override the recipe's number of training shards
    segmentation_steps: int | None = None
    shape_steps: int | None = None
    uncertainty_steps: int | None = None
    segmentation_seconds: float | None = None  # override the recipe's time budgets
    shape_seconds: float | None = None
    uncertainty_seconds: float | None = None
    segmentation_batch_size: int | None = None  # override the recipe's batch sizes
    shape_batch_size: int | None = None
    uncertainty_batch_size: int | None = None
    # the completer's shape loss weighs its coverage half (true surface -> completion) this much against its
    # accuracy half (TrainConfig.coverage_weight; 1 = the symmetric Chamfer distance, the recipes' setting)
    coverage_weight: float | None = None
    # the segmenter's input gains k-NN shape features (SegmentationConfig.local_shape); a changed input width
    # trains from scratch: --resume cannot continue a segmenter without them
    segmentation_local_shape: bool = False
    # override the recipe's segmenter backbone (SegmentationConfig.backbone): heightmap (ours: a top-down
    # height map through a 2D U-Net; the full and cpu recipes' and the shipped one) or dgcnn (the reference's
    # point network; the shipped "dgcnn" set); another backbone trains from scratch (as with local_shape)
    segmentation_backbone: str | None = None


def recipe_from_args(args: Args) -> Recipe:
    """The named recipe with the command line's overrides."""
    recipe = get_recipe(args.recipe)
    if args.source is not None:
        recipe = dataclasses.replace(
            recipe,
            train_data=dataclasses.replace(recipe.train_data, source=args.source),
            validation_data=dataclasses.replace(recipe.validation_data, source=args.source),
        )
    segmentation = {"local_shape": True} if args.segmentation_local_shape else {}
    if args.segmentation_backbone is not None:
        segmentation["backbone"] = args.segmentation_backbone
    if segmentation:
        recipe = dataclasses.replace(
            recipe, segmentation=dataclasses.replace(recipe.segmentation, **segmentation)
        )
    if args.data_time_budget_s is not None:
        recipe = dataclasses.replace(recipe, data_time_budget_s=args.data_time_budget_s)
    if args.train_shards is not None:
        recipe = dataclasses.replace(
            recipe, train_data=dataclasses.replace(recipe.train_data, num_shards=args.train_shards)
        )
    overrides = {  # TrainConfig fields of each stage given on the command line
        "segmentation_training": dict(
            steps=args.segmentation_steps,
            max_seconds=args.segmentation_seconds,
            batch_size=args.segmentation_batch_size,
        ),
        "shape_training": dict(
            steps=args.shape_steps,
            max_seconds=args.shape_seconds,
            batch_size=args.shape_batch_size,
            coverage_weight=args.coverage_weight,
        ),
        "uncertainty_training": dict(
            steps=args.uncertainty_steps,
            max_seconds=args.uncertainty_seconds,
            batch_size=args.uncertainty_batch_size,
        ),
    }
    for field, changes in overrides.items():
        changes = {name: value for name, value in changes.items() if value is not None}
        if changes:
            recipe = dataclasses.replace(
                recipe, **{field: dataclasses.replace(getattr(recipe, field), **changes)}
            )
    return recipe


def main(args: Args) -> int:
    start = time.perf_counter()
    run_recipe(
        recipe_from_args(args),
        args.data_dir,
        args.out,
        workers=args.workers,
        parts=args.parts,
        resume=args.resume,
        fresh=args.fresh,
    )
    total = time.perf_counter() - start
    print(f"done ({', '.join(args.parts)}) in {total:.0f} s; checkpoints under {args.out}")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
