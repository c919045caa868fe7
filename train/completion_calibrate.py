"""Refit the completer's calibration (Platt scaling of the uncertainty head and, with the observed merge, the
observed points' certainty) on the recipe's held-out validation scenes, without retraining; optionally switch
the merge with the observed segment (CompletionConfig.merge_observed) on or off.

Example (the nineteenth session's shipped completer):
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
    merge_observed: bool | None = None  # set CompletionConfig.merge_observed (default: keep the checkpoint's)
    task: str = "packing"
    # write the checkpoint as it was before its last recalibration (the settings kept in its metadata under
    # "recalibration"; no data needed): e.g. the completer that perceived the committed docs/results columns
    restore_previous: bool = False


def _restore_previous(params, path: Path, args: Args) -> int:
    from gpp.errors import GppError
    from gpp.perception.checkpoint import read_config, save_checkpoint, weights_digest

    _, _, metadata = read_config(path)
    if "recalibration" not in metadata:
        raise GppError(f"{path / 'config.json'} records no earlier calibration (no metadata 'recalibration')")
    metadata = dict(metadata)
    previous = metadata.pop("recalibration")["previous"]
    if args.out is None:
        raise GppError("--restore-previous needs --out (the folder to write the earlier checkpoint to)")
    params = params.replace(config=dataclasses.replace(params.config, **previous))
    save_checkpoint(args.out, params, metadata)
    print(f"wrote {args.out} (digest {weights_digest(args.out)}): {previous}")
    return 0


def main(args: Args) -> int:
    from gpp.perception.checkpoint import load_checkpoint, perception_weights, read_config, save_checkpoint
    from gpp.perception.data import generate_dataset, load_dataset
    from gpp.perception.evaluate import calibrate_completer, completion_report
    from gpp.perception.recipes import get_recipe

    path = perception_weights("completion", args.weights, args.task)
    params = load_checkpoint(path, "completion")
    if args.restore_previous:
        return _restore_previous(params, path, args)
    before = params.config  # as stored, before --merge-observed
    if args.merge_observed is not None:
        params = params.replace(config=dataclasses.replace(params.config, merge_observed=args.merge_observed))
    data_config = get_recipe(args.recipe).validation_data
    generate_dataset(args.data_dir, data_config, args.workers)
    data = load_dataset(args.data_dir)
    params = calibrate_completer(params, data["comp_partial"], data["comp_gt"])
    metrics, _ = completion_report(params, data["comp_partial"], data["comp_gt"])
    _, _, metadata = read_config(path)
    fields = ("calibration_scale", "calibration_bias", "merge_observed", "observed_certainty")
    metadata = {
        **metadata,
        "recalibration": {
            "data": dataclasses.asdict(data_config),
            "segments": int(len(data["comp_partial"])),
            "previous": {name: getattr(before, name) for name in fields},
            "validation": metrics,
        },
    }
    out = args.out or path
    save_checkpoint(out, params, metadata)
    c = params.config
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
