"""Generate SP data with the full pipeline, train + calibrate the grasp and place success networks, evaluate.

Examples:
  python train/sp_train.py --recipe tiny --perception gt_segmentation --completer /tmp/tiny_completer \
      --data-dir /tmp/spdata --out /tmp/sp                                        # CPU smoke run
  python train/sp_train.py --recipe full --workers 16 --data-budget-s 240 --out $OUT   # GPU job
Weights land in OUT/weights/sp_grasp/default and OUT/weights/sp_place/default; evaluation in OUT/eval.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gpp  # noqa: F401  (process flags before jax)
from gpp.perception.success_recipes import SPRecipe, get_recipe, run_sp_recipe


@dataclasses.dataclass(frozen=True)
class Args:
    recipe: str = "tiny"  # tiny (CPU test), full (GPU), narrow, cpu or finetune (the shipped set, CPU)
    data_dir: Path = Path("data/sp")  # shards of train/val/test1/test2; an interrupted run resumes here
    out: Path = Path("runs/sp")  # OUT/weights/sp_{grasp,place}/default and OUT/eval
    workers: int = 1  # data generation processes
    perception: str | None = None  # override: full (segmentation + completion nets) or gt_segmentation
    completer: str | None = None  # override the completion checkpoint (default: shipped weights)
    segmenter: str | None = None  # override the segmentation checkpoint (default: shipped weights)
    data_budget_s: float | None = None  # stop starting data shards after this long
    train_seconds: float | None = None  # time budget of each network's training
    shards: tuple[int, int, int, int] | None = None  # override shards of train, val, test1, test2
    # override the samples drawn per perceived object (recipe: 32 grasps, 4 places); more grasps per scene
    # is the cheap way to more grasp samples (the scene's settling and perception dominate a shard's time)
    grasps_per_object: int | None = None
    places_per_object: int | None = None
    grasp_steps: int | None = None
    place_steps: int | None = None
    # what the grasp network predicts: judge (the simulator's grasp judge) or antipodal (the paper's G_i)
    grasp_label: str | None = None
    # ours: the grasps trained, calibrated and scored on: all, or obstacle_free (those the planner's hand test
    # at the object's pose lets through: the grasps its sp cost compares; data generated since it is stored)
    grasp_samples: str | None = None
    networks: tuple[str, ...] = ("grasp", "place")  # the networks to train (e.g. only grasp)
    # ours: the networks also read each input point's completion certainty (data generated since it is stored)
    certainty_input: bool = False
    # ours: augment training with the mirror x -> -x beside the turn (grasps) or yaw (places)
    mirror_augment: bool = False
    # ours: fine-tune these networks instead of a random start (a shipped SP weight set or a folder)
    init_weights: str | None = None


def recipe_from_args(args: Args) -> SPRecipe:
    """The recipe named by args with its command-line overrides."""
    overrides = {
        k: v
        for k, v in (
            ("perception", args.perception),
            ("completer", args.completer),
            ("segmenter", args.segmenter),
            ("data_budget_s", args.data_budget_s),
            ("shards", args.shards),
            ("grasps_per_object", args.grasps_per_object),
            ("places_per_object", args.places_per_object),
            ("grasp_label", args.grasp_label),
            ("grasp_samples", args.grasp_samples),
            ("certainty_input", args.certainty_input or None),
            ("mirror_augment", args.mirror_augment or None),
            ("init_weights", args.init_weights),
        )
        if v is not None
    }
    recipe = get_recipe(args.recipe, **overrides)
    if args.grasp_steps is not None:
        recipe = dataclasses.replace(
            recipe, grasp_train=dataclasses.replace(recipe.grasp_train, steps=args.grasp_steps)
        )
    if args.place_steps is not None:
        recipe = dataclasses.replace(
            recipe, place_train=dataclasses.replace(recipe.place_train, steps=args.place_steps)
        )
    return recipe


def main(args: Args) -> int:
    recipe = recipe_from_args(args)
    report = run_sp_recipe(
        recipe,
        args.data_dir,
        args.out,
        args.workers,
        train_seconds=args.train_seconds,
        networks=args.networks,
    )
    print(report["table"])
    print(f"done in {report['seconds']:.0f} s; weights under {args.out / 'weights'}")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
