"""Named training recipes (data, model and optimiser configs) and the job that runs one end to end:
generate data, train the segmenter, calibrate it, train the completer's two stages, calibrate, save."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from gpp.errors import unknown_name
from gpp.perception.checkpoint import load_checkpoint, read_config, save_checkpoint, weights_digest
from gpp.perception.completion import CompletionConfig
from gpp.perception.data import DataConfig, generate_dataset, load_dataset
from gpp.perception.evaluate import (
    calibrate_completer,
    calibrate_segmenter,
    completion_report,
    segmentation_report,
)
from gpp.perception.segmentation import SegmentationConfig
from gpp.perception.training import TrainConfig, train_completer, train_segmenter


@dataclasses.dataclass(frozen=True)
class Recipe:
    """Everything one training job needs. Validation data come from the train split with another seed."""

    name: str
    segmentation: SegmentationConfig
    completion: CompletionConfig
    train_data: DataConfig
    validation_data: DataConfig
    segmentation_training: TrainConfig
    shape_training: TrainConfig
    uncertainty_training: TrainConfig
    data_time_budget_s: float | None = None  # stop generating training shards after this long
    completion_input_points: int | None = None  # train the completer on random subsets of this size


def _tiny() -> Recipe:
    data = DataConfig(
        source="synthetic",
        split="train",
        num_shards=2,
        scenes_per_shard=3,
        max_objects=3,
        num_points=256,
        partial_points=128,
        gt_points=256,
        min_segment_points=20,
    )
    return Recipe(
        name="tiny",
        segmentation=SegmentationConfig(
            num_slots=6,
            num_points=256,
            k_neighbours=8,
            edge_widths=(16,),
            edge2_width=16,
            global_width=32,
            head_widths=(32,),
        ),
        completion=CompletionConfig(
            num_points_in=128,
            num_points_out=128,
            encoder_widths1=(16, 32),
            encoder_widths2=(32, 64),
            decoder_widths=(64,),
            uncertainty_widths=(64,),
        ),
        train_data=data,
        validation_data=dataclasses.replace(data, num_shards=1, seed=1),
        segmentation_training=TrainConfig(steps=40, batch_size=4, steps_per_call=20, warmup_steps=5),
        shape_training=TrainConfig(steps=40, batch_size=4, steps_per_call=20, warmup_steps=5),
        uncertainty_training=TrainConfig(steps=20, batch_size=4, steps_per_call=20, warmup_steps=5),
    )


def _full() -> Recipe:
    """The shipped models: one GPU job of under 10 minutes (time budgets below, steps as upper bounds)."""
    data = DataConfig(source="sim", split="train", task="packing", num_shards=256, scenes_per_shard=8)
    return Recipe(
        name="full",
        # the height map (ours) with its 8 grid symmetries at test time: test1 IoU 0.897, against 0.848 with
        # one view and 0.716 for the DGCNN (docs/perception.md, eighteenth session); --segmentation-backbone
        # dgcnn trains the reference's point network instead
        segmentation=SegmentationConfig.for_task("packing", backbone="heightmap", symmetries=8),
        completion=CompletionConfig.for_task("packing"),
        train_data=data,
        validation_data=dataclasses.replace(data, num_shards=16, seed=1),
        segmentation_training=TrainConfig(steps=12000, batch_size=32, steps_per_call=100, max_seconds=105.0),
        shape_training=TrainConfig(steps=16000, batch_size=32, steps_per_call=100, max_seconds=95.0),
        uncertainty_training=TrainConfig(steps=6000, batch_size=32, steps_per_call=100, max_seconds=30.0),
        data_time_budget_s=110.0,
    )


def _cpu() -> Recipe:
    """Fallback for a 2-core CPU (about 45 minutes): a narrower segmenter, the reference completer trained
    on 512-point subsets, fewer scenes."""
    data = DataConfig(source="sim", split="train", task="packing", num_shards=128, scenes_per_shard=4)
    return Recipe(
        name="cpu",
        segmentation=SegmentationConfig.for_task(
            "packing",
            edge_widths=(32, 32),
            edge2_width=32,
            global_width=256,
            head_widths=(128, 64),
            backbone="heightmap",  # as the full recipe; the DGCNN widths above: --segmentation-backbone dgcnn
            symmetries=8,
            image_widths=(16, 32, 64, 128),
        ),
        completion=CompletionConfig.for_task("packing"),
        train_data=data,
        validation_data=dataclasses.replace(data, num_shards=6, seed=1),
        segmentation_training=TrainConfig(
            steps=5000,
            batch_size=8,
            steps_per_call=25,
            learning_rate=2e-3,
            warmup_steps=20,
            max_seconds=1080.0,
        ),
        shape_training=TrainConfig(
            steps=5000, batch_size=16, steps_per_call=25, warmup_steps=20, max_seconds=960.0
        ),
        uncertainty_training=TrainConfig(
            steps=2000, batch_size=16, steps_per_call=25, warmup_steps=20, max_seconds=240.0
        ),
        data_time_budget_s=480.0,
        completion_input_points=512,
    )


RECIPES = {"tiny": _tiny, "full": _full, "cpu": _cpu}


def get_recipe(name: str, **overrides) -> Recipe:
    """The recipe called name with top-level fields replaced by overrides."""
    if name not in RECIPES:
        raise unknown_name("recipe", name, list(RECIPES))
    return dataclasses.replace(RECIPES[name](), **overrides)


PARTS = ("data", "segmentation", "completion")


def run_recipe(
    recipe: Recipe,
    data_dir: str | Path,
    out_dir: str | Path,
    workers: int = 1,
    progress: bool = True,
    log=print,
    parts: tuple[str, ...] = PARTS,
    resume: str | Path | None = None,
    fresh: tuple[str, ...] = (),
) -> dict:
    """Generate (or resume) the data, train and calibrate both networks, write checkpoints under
    out_dir/segmentation/<task> and out_dir/completion/<task> plus out_dir/training_<name>[_part].json.
    parts: a subset of PARTS, e.g. ("data",) first and then the two networks in parallel processes.
    resume: a weights directory (as out_dir) whose checkpoints initialise the networks (continued training).
    fresh: networks ("segmentation", "completion") that start from random weights even with resume, e.g. a
    segmenter whose input changed beside a completer that continues.
    Returns the report (timings, loss histories, validation metrics)."""
    for part in parts:
        if part not in PARTS:
            raise unknown_name("part", part, PARTS)
    for network in fresh:
        if network not in PARTS[1:]:
            raise unknown_name("network", network, PARTS[1:])
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    suffix = "" if tuple(parts) == PARTS else "_" + "_".join(parts)
    report: dict = {"recipe": recipe.name, "parts": list(parts), "timings_s": {}}
    start = time.perf_counter()
    if "data" in parts:
        generate_dataset(data_dir / "validation", recipe.validation_data, workers, progress)
        generate_dataset(
            data_dir / "train", recipe.train_data, workers, progress, time_budget_s=recipe.data_time_budget_s
        )
    report["timings_s"]["data"] = time.perf_counter() - start
    if parts == ("data",):
        return report
    train, val = load_dataset(data_dir / "train", partial=True), load_dataset(data_dir / "validation")
    # Calibration and validation need no more than a few thousand segments (host-side nearest neighbours).
    keep = np.random.default_rng(0).permutation(len(val["comp_partial"]))[:1500]
    val = {k: (v[keep] if k.startswith("comp_") else v) for k, v in val.items()}
    report["samples"] = {
        "train_scenes": len(train["seg_points"]),
        "train_segments": len(train["comp_partial"]),
        "validation_scenes": len(val["seg_points"]),
        "validation_segments": len(val["comp_partial"]),
    }
    log(f"data: {report['samples']} in {report['timings_s']['data']:.0f} s")
    bar = "training" if progress else None

    metadata = {
        "recipe": recipe.name,
        "train_data": dataclasses.asdict(recipe.train_data),
        "samples": report["samples"],
    }
    report["steps"] = {}
    if "segmentation" in parts:
        seg, history = train_segmenter(
            recipe.segmentation,
            recipe.segmentation_training,
            train["seg_points"],
            train["seg_ids"],
            init=None if "segmentation" in fresh else _resumed(resume, "segmentation", recipe.segmentation),
            progress=bar and "segmentation",
        )
        report["timings_s"]["segmentation"] = history["seconds"]
        report["steps"]["segmentation"] = history["steps"]
        report["segmentation_loss"] = history["loss"]
        seg = calibrate_segmenter(seg, val["seg_points"], val["seg_ids"])
        report["segmentation_validation"], _ = segmentation_report(seg, val["seg_points"], val["seg_ids"])
        log(f"segmentation: {history['seconds']:.0f} s, validation {report['segmentation_validation']}")
        # Saved at once, so that a job stopped during completion training keeps the segmenter.
        save_checkpoint(
            out_dir / "segmentation" / recipe.segmentation.task,
            seg,
            {
                **metadata,
                "training": _stage(recipe.segmentation_training, history),
                "validation": report["segmentation_validation"],
                **_provenance(
                    None if "segmentation" in fresh else resume, "segmentation", recipe.segmentation
                ),
            },
        )
        _write_report(out_dir, recipe, report, suffix)

    if "completion" in parts:
        comp, history = train_completer(
            recipe.completion,
            recipe.shape_training,
            train["comp_partial"],
            train["comp_gt"],
            "shape",
            init=None if "completion" in fresh else _resumed(resume, "completion", recipe.completion),
            progress=bar and "completion",
            input_points=recipe.completion_input_points,
        )
        report["timings_s"]["completion_shape"] = history["seconds"]
        report["steps"]["completion_shape"] = history["steps"]
        report["completion_shape_loss"] = history["loss"]
        shape_stage = _stage(recipe.shape_training, history)
        comp, history = train_completer(
            recipe.completion,
            recipe.uncertainty_training,
            train["comp_partial"],
            train["comp_gt"],
            "uncertainty",
            init=comp,
            progress=bar and "completion",
            input_points=recipe.completion_input_points,
        )
        report["timings_s"]["completion_uncertainty"] = history["seconds"]
        report["steps"]["completion_uncertainty"] = history["steps"]
        report["completion_uncertainty_loss"] = history["loss"]
        comp = calibrate_completer(comp, val["comp_partial"], val["comp_gt"])
        report["completion_validation"], _ = completion_report(comp, val["comp_partial"], val["comp_gt"])
        log(f"completion: validation {report['completion_validation']}")

        save_checkpoint(
            out_dir / "completion" / recipe.completion.task,
            comp,
            {
                **metadata,
                "training": [shape_stage, _stage(recipe.uncertainty_training, history)],
                "validation": report["completion_validation"],
                **_provenance(None if "completion" in fresh else resume, "completion", recipe.completion),
            },
        )
    report["timings_s"]["total"] = time.perf_counter() - start
    _write_report(out_dir, recipe, report, suffix)
    return report


def _resumed_dir(resume: str | Path, kind: str, config) -> Path:
    # a weights directory as out_dir writes it (<kind>/<task>), or as shipped (<kind>/default)
    task_dir, shipped = Path(resume) / kind / config.task, Path(resume) / kind / "default"
    if not (task_dir / "config.json").is_file() and (shipped / "config.json").is_file():
        return shipped
    return task_dir


def _resumed(resume: str | Path | None, kind: str, config):
    if resume is None:
        return None
    params = load_checkpoint(_resumed_dir(resume, kind, config), kind, config=config)
    return params.replace(config=config)


def _stage(training: TrainConfig, history: dict) -> dict:
    """A training stage as the checkpoint's metadata records it: the configured limits (`steps` is the
    cap) and what ran (`steps_run`, `seconds_run`: a stage stopped by max_seconds runs fewer steps)."""
    return {
        **dataclasses.asdict(training),
        "steps_run": int(history["steps"]),
        "seconds_run": float(history["seconds"]),
    }


def _provenance(resume: str | Path | None, kind: str, config) -> dict:
    """{"resumed_from": ...} for a network initialised from a checkpoint: its digest and its own training
    metadata (with its own "resumed_from", so the chain of stages back to random weights stays in the
    checkpoint); {} for a network trained from random weights."""
    if resume is None:
        return {}
    source = _resumed_dir(resume, kind, config)
    _, _, metadata = read_config(source)
    kept = {k: metadata[k] for k in ("training", "validation", "resumed_from") if k in metadata}
    return {"resumed_from": {"digest": weights_digest(source), **kept}}


def _write_report(out_dir: Path, recipe: Recipe, report: dict, suffix: str) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / f"training_{recipe.name}{suffix}.json").write_text(
        json.dumps(report, indent=2, default=_jsonable) + "\n"
    )


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON serialisable: {type(value)}")
