"""Refit the completer's calibration on the recipe's held-out validation scenes, without retraining.

Without --merge-observed: the Platt scaling of the uncertainty head is refitted in the checkpoint's config
(the earlier values kept in its metadata under "recalibration"). With --merge-observed True: the calibration
of the completion merged with the observed segment (CompletionConfig.merge_observed: Platt scaling on the
network's points, then the observed points' certainty) is fitted and recorded in the checkpoint's metadata
under "observed_merge", the config left as it is (so the network's digest, and the results keyed by it, stay);
`gpp eval --merge-observed`, `eval/perception.py --merge-observed` and `load_completer(merge_observed=True)`
apply it. --apply writes the merged config itself instead.

Example (the nineteenth session's record in the shipped completer):
  python train/completion_calibrate.py --merge-observed True --workers 2     # in place of the shipped one
The validation data (the recipe's `validation_data`: train-split scenes of another seed) are generated into
--data-dir first, or resumed there.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gpp  # noqa: F401  (process flags before jax)


@dataclasses.dataclass(frozen=True)
class Args:
    weights: str = "default"  # the shipped completer set (default) or a checkpoint folder
    out: Path | None = None  # the recalibrated checkpoint's folder (default: in place of --weights)
    data_dir: Path = Path("data/perception_val")  # the recipe's validation shards (generated if missing)
    recipe: str = "full"  # whose validation_data (gpp.perception.recipes.RECIPES)
    workers: int = 1  # data generation processes
    merge_observed: bool = False  # fit the calibration of the completion merged with the observed segment
    apply: bool = False  # with --merge-observed: write the merged config instead of recording it in metadata
    task: str = "packing"


def main(args: Args) -> int:
    from gpp.perception.checkpoint import load_checkpoint, perception_weights, read_config, save_checkpoint
    from gpp.perception.data import generate_dataset, load_dataset
    from gpp.perception.evaluate import calibrate_completer, completion_report
    from gpp.perception.recipes import get_recipe

    path = perception_weights("completion", args.weights, args.task)
    stored = load_checkpoint(path, "completion")
    params = stored
    if args.merge_observed:
        params = params.replace(config=dataclasses.replace(params.config, merge_observed=True))
    data_config = get_recipe(args.recipe).validation_data
    generate_dataset(args.data_dir, data_config, args.workers)
    data = load_dataset(args.data_dir)
    params = calibrate_completer(params, data["comp_partial"], data["comp_gt"])
    metrics, _ = completion_report(params, data["comp_partial"], data["comp_gt"])
    _, _, metadata = read_config(path)
    c = params.config
    fields = ("calibration_scale", "calibration_bias", "observed_certainty")
    record = {
        **({name: getattr(c, name) for name in fields} if args.merge_observed and not args.apply else {}),
        "data": dataclasses.asdict(data_config),
        "segments": int(len(data["comp_partial"])),
        "validation": metrics,
    }
    if args.merge_observed and not args.apply:
        metadata = {**metadata, "observed_merge": record}
        params = stored  # the config stays
    else:
        previous = {name: getattr(stored.config, name) for name in (*fields, "merge_observed")}
        metadata = {**metadata, "recalibration": {**record, "previous": previous}}
    out = args.out or path
    save_checkpoint(out, params, metadata)
    m = metrics
    print(
        f"scale {c.calibration_scale:.4f}, bias {c.calibration_bias:.4f}, merge_observed {c.merge_observed}, "
        f"observed certainty {c.observed_certainty:.4f}; validation ({m['segments']} segments): Chamfer "
        f"{m['chamfer_mm']:.2f} mm, within beta {m['within_beta']:.3f}, ECE {m['ece']:.3f}, AUROC "
        f"{m['auroc']:.3f}; written to {out}"
    )
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
