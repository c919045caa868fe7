"""Evaluate the perception networks on the train, test1 and test2 object splits.

Generates (or reuses) simulated evaluation scenes per split, then reports segmentation mean IoU and found
fraction, completion Chamfer distance and within-beta fraction (beside the mirrored-partial baseline), ECE and
AUROC of both uncertainty outputs with reliability diagrams, and inference speed at batch 1 and 64 beside a
plain one-at-a-time loop. Prints a table, writes OUT/perception_eval.json and OUT/reliability_<split>.png.

  python eval/perception.py --out results/perception --shards 4
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import gpp  # noqa: F401  (process flags before jax)


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("results/perception")  # where the JSON and the PNGs go
    data_dir: Path = Path("data/perception_eval")  # evaluation shards (resumable cache)
    splits: tuple[str, ...] = ("train", "test1", "test2")
    task: str = "packing"  # scene layout and weights
    segmenter: str = "default"  # a shipped set (default: height map; dgcnn: the point network) or a folder
    completer: str = "default"  # the shipped set (default) or a checkpoint folder
    shards: int = 4  # evaluation shards per split
    scenes_per_shard: int = 8
    workers: int = 1  # data generation processes
    seed: int = 100  # evaluation scenes' seed (training used 0 and 1)
    speed: bool = True  # measure inference speed
    speed_only: bool = False  # skip the splits, only measure speed
    random_weights: bool = False  # speed of freshly initialised full-size networks (no checkpoint needed)
    max_segments: int = 2000  # cap on completion samples per split (CPU time)
    # override the segmenter's test-time grid symmetries (SegmentationConfig.symmetries): 1 takes the
    # checkpoint's one-view temperature (metadata "temperature_one_view"); another value than the
    # checkpoint's has no fitted temperature, so it is refused unless --speed-only
    symmetries: int | None = None
    # the completions merged with their observed segments, with the calibration kept in the completer's
    # metadata (gpp.perception.checkpoint.with_observed_merge; docs/perception.md, nineteenth session)
    merge_observed: bool = False


def _with_symmetries(segmenter, path: Path, args: Args):
    """The segmenter with args.symmetries test-time symmetries and the temperature fitted for them."""
    from gpp.errors import GppError
    from gpp.perception.checkpoint import read_config

    config = segmenter.config
    if args.symmetries == config.symmetries:
        return segmenter
    temperature = config.temperature
    if args.symmetries == 1 and not args.random_weights:
        temperature = read_config(path)[2].get("temperature_one_view")
    if temperature is None or (args.symmetries != 1 and not args.speed_only):
        raise GppError(
            f"{path} has no temperature fitted for {args.symmetries} symmetries (its own: "
            f"{config.symmetries}; one view: metadata temperature_one_view): use --speed-only, or fit one "
            "with gpp.perception.evaluate.calibrate_segmenter"
        )
    return segmenter.replace(
        config=dataclasses.replace(config, symmetries=args.symmetries, temperature=float(temperature))
    )


def main(args: Args) -> int:
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from gpp.perception.calibration import plot_reliability
    from gpp.perception.checkpoint import load_checkpoint, perception_weights
    from gpp.perception.data import DataConfig, generate_dataset, load_dataset
    from gpp.perception.evaluate import completion_report, inference_speed, segmentation_report

    segmenter_path = perception_weights("segmentation", args.segmenter, args.task)
    completer_path = perception_weights("completion", args.completer, args.task)
    if args.random_weights:
        from gpp.perception.completion import CompletionConfig, init_completer
        from gpp.perception.segmentation import SegmentationConfig, init_segmenter

        segmenter = init_segmenter(SegmentationConfig.for_task(args.task))
        completer = init_completer(CompletionConfig.for_task(args.task))
    else:
        segmenter = load_checkpoint(segmenter_path, "segmentation")
        completer = load_checkpoint(completer_path, "completion")
    if args.symmetries is not None:
        segmenter = _with_symmetries(segmenter, segmenter_path, args)
    if args.merge_observed:
        from gpp.perception.checkpoint import with_observed_merge

        completer = with_observed_merge(completer, completer_path)
    args.out.mkdir(parents=True, exist_ok=True)
    results: dict = {
        "segmenter": str(segmenter_path),
        "segmenter_symmetries": segmenter.config.symmetries,
        "completer": str(completer_path),
        "completer_merge_observed": completer.config.merge_observed,
        "splits": {},
    }
    for split in () if args.speed_only else args.splits:
        config = DataConfig(
            source="sim",
            split=split,
            task=args.task,
            num_shards=args.shards,
            scenes_per_shard=args.scenes_per_shard,
            max_objects=segmenter.config.num_slots,
            num_points=segmenter.config.num_points,
            partial_points=completer.config.num_points_in,
            seed=args.seed,
        )
        generate_dataset(args.data_dir / split, config, args.workers)
        data = load_dataset(args.data_dir / split)
        seg_metrics, seg_arrays = segmentation_report(segmenter, data["seg_points"], data["seg_ids"])
        keep = np.random.default_rng(0).permutation(len(data["comp_partial"]))[: args.max_segments]
        comp_metrics, comp_arrays = completion_report(
            completer, data["comp_partial"][keep], data["comp_gt"][keep]
        )
        categories = data["comp_category"][keep]
        comp_metrics["chamfer_mm_by_category"] = {
            str(c): 1000.0 * float(comp_arrays["chamfer"][categories == c].mean())
            for c in np.unique(categories)
        }
        plot_reliability(
            {
                "segmentation U": (seg_arrays["certainty"], seg_arrays["correct"]),
                "completion Ubar": (comp_arrays["certainty"], comp_arrays["correct"]),
            },
            args.out / f"reliability_{split}.png",
            f"reliability, {split} ({args.task})",
        )
        results["splits"][split] = {"segmentation": seg_metrics, "completion": comp_metrics}
    if args.speed:
        results["speed"] = inference_speed(segmenter, completer)
    (args.out / "perception_eval.json").write_text(json.dumps(results, indent=2) + "\n")

    console = Console(width=170)
    table = Table(title=f"perception ({args.task})")
    for column in (
        "split",
        "scenes",
        "mean IoU",
        "found",
        "seg ECE",
        "seg AUROC",
        "segments",
        "Chamfer mm",
        "baseline mm",
        "within beta",
        "comp ECE",
        "comp AUROC",
    ):
        table.add_column(column)
    for split, r in results["splits"].items():
        s, c = r["segmentation"], r["completion"]
        table.add_row(
            split,
            str(s["scenes"]),
            f"{s['mean_iou']:.3f}",
            f"{s['found_fraction']:.3f}",
            f"{s['ece']:.3f}",
            f"{s['auroc']:.3f}",
            str(c["segments"]),
            f"{c['chamfer_mm']:.2f}",
            f"{c['baseline_chamfer_mm']:.2f}",
            f"{c['within_beta']:.3f}",
            f"{c['ece']:.3f}",
            f"{c['auroc']:.3f}",
        )
    console.print(table)
    if args.speed:
        speed = Table(title="inference speed")
        for column in ("network", "batch", "per s", "loop per s", "ratio", "device"):
            speed.add_column(column)
        for row in results["speed"]:
            speed.add_row(
                row["network"],
                str(row["batch"]),
                f"{row['per_s']:.1f}",
                f"{row['reference_loop_per_s']:.1f}",
                f"{row['ratio']:.2f}",
                row["device"],
            )
        console.print(speed)
    print(f"wrote {args.out / 'perception_eval.json'}")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
