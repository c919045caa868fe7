"""Refit the temperatures of a shipped SP weight set on held-out samples of the current perception, without
retraining (gpp.perception.success_recipes.recalibrate_sp_set).

The SP datasets come from the full pipeline, so new perception weights move the label rates and with them
the networks' calibration. Example (the eighteenth session's height-map perception):
  python eval/success_prediction.py --data-dir data/sp_hm --generate-shards 1 32 64 64 --workers 2
  python train/sp_calibrate.py --data-dir data/sp_hm/val --out assets/weights     # in place
Results of the sp cost are keyed by the networks' digests, so episodes of the old temperatures never mix with
the new ones.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gpp  # noqa: F401  (process flags before jax)
from gpp.perception.checkpoint import WEIGHTS_DIR


@dataclasses.dataclass(frozen=True)
class Args:
    data_dir: Path = Path("data/sp/val")  # an SP dataset of held-out train-split scenes
    out: Path = WEIGHTS_DIR  # writes OUT/sp_grasp/<set> and OUT/sp_place/<set>
    weights: str = "default"  # the SP weight set to refit (gpp.perception.success.SP_WEIGHT_SETS)
    task: str = "packing"
    # the grasps the grasp network is calibrated on: all, or obstacle_free (those the planner's hand test at
    # the object's pose lets through: the grasps the sp cost compares; data generated since it is stored)
    grasp_samples: str = "all"


def main(args: Args) -> int:
    from gpp.perception.success_recipes import recalibrate_sp_set

    records = recalibrate_sp_set(args.data_dir, args.out, args.weights, args.task, args.grasp_samples)
    for kind, record in records.items():
        print(
            f"{kind}: T {record['previous_temperature']:.3f} -> {record['temperature']:.3f} on "
            f"{record['samples']} samples ({100 * record['positive_rate']:.1f} % positive)"
        )
    print(f"written under {args.out}")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
