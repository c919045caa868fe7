"""Recipes of the SP networks: data (train, a held-out val of the train split for calibration, test1,
test2), the two networks' sizes and schedules, and the run that generates, trains, calibrates, saves and
evaluates. "tiny" is the CPU configuration of the tests; "full" is the GPU job (train/sp_gpu_job.sh);
"narrow" is the full recipe with networks at a quarter of the widths (the shipped narrow weight set); "cpu" is
the smaller fallback trained on a CPU."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

from gpp.errors import GppError, unknown_name
from gpp.perception.checkpoint import weights_digest
from gpp.perception.success import (
    KINDS,
    SP_WEIGHT_SETS,
    SuccessConfig,
    check_kinds,
    label_key,
    load_success,
    network_inputs,
    read_success_config,
    save_success,
    sp_weight_paths,
)
from gpp.perception.success_data import (
    SPDataConfig,
    check_grasp_samples,
    generate_sp_datasets,
    load_sp_dataset,
)
from gpp.perception.success_eval import evaluate
from gpp.perception.success_training import calibrate, train_success
from gpp.perception.training import TrainConfig

SPLITS = ("train", "val", "test1", "test2")


@dataclasses.dataclass(frozen=True)
class SPRecipe:
    """One SP training run. shards: per dataset (train, val, test1, test2) the number of shards."""

    name: str
    task: str = "packing"
    shards: tuple[int, int, int, int] = (320, 32, 64, 64)
    scenes_per_shard: int = 1
    grasps_per_object: int = 32
    places_per_object: int = 4
    perception: str = "full"
    completer: str = ""  # checkpoint directories; "" = the shipped weights
    segmenter: str = ""
    data_budget_s: float | None = None  # stop starting shards after this long (datasets cut evenly)
    grasp_model: SuccessConfig = SuccessConfig.for_kind("grasp")
    place_model: SuccessConfig = SuccessConfig.for_kind("place")
    grasp_train: TrainConfig = TrainConfig(steps=6000, batch_size=128, learning_rate=1e-3, warmup_steps=200)
    place_train: TrainConfig = TrainConfig(steps=4000, batch_size=64, learning_rate=1e-3, warmup_steps=200)
    # keep the parameters with the lowest val BCE, measured every 5 calls (the fifth session's full run
    # without it: grasp training loss 0.10 against val AUROC 0.75, an overfit net that needed T = 2.75)
    early_stopping: bool = True
    seed: int = 0
    # what the grasp network learns to predict (`gpp.perception.success.LABELS`): "judge", the simulator's
    # grasp judge (the SP issue's label), or "antipodal", the antipodal part alone (the paper's G_i)
    grasp_label: str = "judge"
    # ours: which grasps of the datasets the grasp network is trained, calibrated and scored on
    # (success_data.GRASP_SAMPLES): "all", or "obstacle_free" (those the planner's hand test lets through)
    grasp_samples: str = "all"
    # both networks also read each input point's completion certainty (`SuccessConfig.certainty_input`, ours)
    certainty_input: bool = False
    # ours: augment training with the mirror x -> -x too (success_training.train_success's `mirror`)
    mirror_augment: bool = False
    # ours: fine-tune trained networks instead of starting at random: a shipped set of SP_WEIGHT_SETS or a
    # folder (success.sp_weight_paths); their architecture replaces the recipe's, and the starting weights
    # are validated too, so they are kept when no step improves on them ("" = random start)
    init_weights: str = ""

    def data_config(self, split: str) -> SPDataConfig:
        """The SPDataConfig of one of SPLITS (val: the train objects in other scenes)."""
        if split not in SPLITS:
            raise unknown_name("SP dataset", split, SPLITS)
        index = SPLITS.index(split)
        return SPDataConfig(
            split="train" if split == "val" else split,
            task=self.task,
            num_shards=self.shards[index],
            scenes_per_shard=self.scenes_per_shard,
            grasps_per_object=self.grasps_per_object,
            places_per_object=self.places_per_object,
            perception=self.perception,
            completer=self.completer,
            segmenter=self.segmenter,
            seed=self.seed + 1000 * index,
        )


def _tiny() -> SPRecipe:
    small = {"encoder_widths1": (16, 32), "encoder_widths2": (32, 64), "head_widths": (64,)}
    return SPRecipe(
        name="tiny",
        shards=(2, 1, 1, 1),
        scenes_per_shard=1,
        grasps_per_object=16,
        places_per_object=2,
        grasp_model=SuccessConfig.for_kind("grasp", **small),
        place_model=SuccessConfig.for_kind("place", **small),
        grasp_train=TrainConfig(
            steps=40, batch_size=16, steps_per_call=20, learning_rate=3e-3, warmup_steps=1
        ),
        place_train=TrainConfig(
            steps=40, batch_size=8, steps_per_call=20, learning_rate=3e-3, warmup_steps=1
        ),
    )


def _full() -> SPRecipe:
    return SPRecipe(name="full")


# The "narrow" networks (ours, not the reference code's): the PCN encoder at a quarter of the reference widths
# and a 256-wide head. The grasp network costs about 16x fewer multiply-adds per grasp (51 k instead of 819 k
# per input point, almost all in the encoder's second MLP), which is what the sp cost's planning time on a
# CPU is made of (docs/planning.md); with ~16 k training grasps it also has far fewer parameters to overfit.
NARROW_WIDTHS = {"encoder_widths1": (32, 64), "encoder_widths2": (128, 256), "head_widths": (256, 256)}


def _narrow() -> SPRecipe:
    """The full recipe's data and training with the NARROW_WIDTHS networks: `eval/gpu_session.sh` with
    SP_RECIPE=narrow, or the CPU (`train/sp_train.py --recipe narrow --workers 2`, about 53 min on 2
    cores; the shipped assets/weights/sp_*/narrow)."""
    return SPRecipe(
        name="narrow",
        grasp_model=SuccessConfig.for_kind("grasp", **NARROW_WIDTHS),
        place_model=SuccessConfig.for_kind("place", **NARROW_WIDTHS),
    )


def _finetune() -> SPRecipe:
    """Fine-tune the shipped reference-width set on new SP data (the data recipe of `full`): what a CPU can
    do when the perception weights change and no GPU is at hand (31 minutes on 2 cores for both networks on
    8,304 grasps and 3,344 places, twenty-sixth session). Small
    learning rate, short schedules, validation every 250 steps (from step 0)."""
    return SPRecipe(
        name="finetune",
        init_weights="default",
        grasp_train=TrainConfig(
            steps=1500, batch_size=128, steps_per_call=50, learning_rate=1e-4, warmup_steps=50
        ),
        place_train=TrainConfig(
            steps=750, batch_size=32, steps_per_call=50, learning_rate=1e-4, warmup_steps=50
        ),
    )


def _cpu() -> SPRecipe:
    """The fallback when no GPU call is possible: fewer scenes and narrower networks, one CPU process."""
    narrow = {"encoder_widths1": (64, 128), "encoder_widths2": (256, 256), "head_widths": (256, 256)}
    return SPRecipe(
        name="cpu",
        shards=(64, 8, 12, 12),
        scenes_per_shard=1,
        grasp_model=SuccessConfig.for_kind("grasp", **narrow),
        place_model=SuccessConfig.for_kind("place", **narrow),
        grasp_train=TrainConfig(
            steps=2000, batch_size=32, steps_per_call=100, learning_rate=1e-3, warmup_steps=100
        ),
        place_train=TrainConfig(
            steps=800, batch_size=16, steps_per_call=100, learning_rate=1e-3, warmup_steps=50
        ),
    )


RECIPES = {"tiny": _tiny, "full": _full, "narrow": _narrow, "cpu": _cpu, "finetune": _finetune}


def get_recipe(name: str, **overrides) -> SPRecipe:
    """A named recipe with field overrides (unknown name -> GppError listing the valid ones)."""
    if name not in RECIPES:
        raise unknown_name("SP recipe", name, list(RECIPES))
    return dataclasses.replace(RECIPES[name](), **overrides)


def run_sp_recipe(
    recipe: SPRecipe,
    data_dir: str | Path,
    out_dir: str | Path,
    workers: int = 1,
    progress: bool = True,
    train_seconds: float | None = None,
    networks: tuple[str, ...] = KINDS,
) -> dict:
    """Generate (or resume) the four datasets under data_dir, train the networks (grasp, place, or those
    named in `networks`) on train, calibrate them on val, write out_dir/weights/sp_{grasp,place}/default/ and
    out_dir/eval/ (report.json, table.md, reliability PNGs). train_seconds: time budget of each network's
    training. Returns the report."""
    check_kinds(networks)
    # checked before the data: an unknown name or label fails here, not after an hour of generation
    check_grasp_samples(recipe.grasp_samples)
    grasp_model = dataclasses.replace(
        recipe.grasp_model, label=recipe.grasp_label, certainty_input=recipe.certainty_input
    )
    place_model = dataclasses.replace(recipe.place_model, certainty_input=recipe.certainty_input)
    start = time.perf_counter()
    data_dir, out_dir = Path(data_dir), Path(out_dir)
    jobs = [(data_dir / split, recipe.data_config(split)) for split in SPLITS]
    generate_sp_datasets(jobs, workers, progress, recipe.data_budget_s)
    data_seconds = time.perf_counter() - start
    datasets = {
        split: load_sp_dataset(data_dir / split, partial=True, grasp_samples=recipe.grasp_samples)
        for split in SPLITS
    }
    counts = {s: {k: int(len(d[f"{k}_label"])) for k in ("grasp", "place")} for s, d in datasets.items()}
    if progress:
        print(f"SP data ({data_seconds:.0f} s): {counts}")
    models, training = {}, {}
    for kind, model_config, train_config in (
        ("grasp", grasp_model, recipe.grasp_train),
        ("place", place_model, recipe.place_train),
    ):
        if kind not in networks:
            continue
        init, init_record = None, None
        if recipe.init_weights:
            init_path = sp_weight_paths(recipe.task, recipe.init_weights)[kind]
            init = load_success(init_path, kind)
            _, start_metadata = read_success_config(init_path)
            init_record = {
                "weights": recipe.init_weights,
                # a shipped set is named (its absolute path is this machine's); a folder is kept as given
                "path": None if recipe.init_weights in SP_WEIGHT_SETS else str(init_path),
                "digest": weights_digest(init_path),
                "temperature": init.config.temperature,
                # the start's own training record (with its own init_weights, so the chain of stages back to
                # random weights stays in the checkpoint), less its per-step validation curve
                "metadata": {k: v for k, v in start_metadata.items() if k != "validation_bce"},
            }
            model_config = dataclasses.replace(
                init.config, label=model_config.label, certainty_input=model_config.certainty_input
            )
        key = label_key(model_config)
        inputs = network_inputs(datasets["train"], model_config)
        labels = datasets["train"][key]
        if len(labels) == 0 or len(datasets["val"][key]) == 0:
            raise GppError(
                f"no {kind} samples in {data_dir / 'train'} or {data_dir / 'val'}: generate more data"
            )
        # the place input size is the completion's output size
        model_config = dataclasses.replace(model_config, num_points=int(inputs.shape[1]))
        if train_seconds is not None:
            train_config = dataclasses.replace(train_config, max_seconds=train_seconds)
        val = (network_inputs(datasets["val"], model_config), datasets["val"][key])
        params, info = train_success(
            model_config,
            train_config,
            inputs,
            labels,
            progress=f"SP {kind}",
            init=init,
            validation=val if recipe.early_stopping else None,
            mirror=recipe.mirror_augment,
        )
        params = calibrate(params, *val)
        metadata = {
            "recipe": recipe.name,
            "task": recipe.task,
            "train_samples": counts["train"][kind],
            "val_samples": counts["val"][kind],
            "label": model_config.label,
            "grasp_samples": recipe.grasp_samples if kind == "grasp" else None,
            "train_positive_rate": float(labels.mean()),
            "steps": info["steps"],
            "selected_step": info.get("selected_step"),
            "validation_bce": info.get("validation"),
            "train_seconds": info["seconds"],
            "mirror_augment": recipe.mirror_augment,
            "init_weights": init_record,
            "final_loss": info["loss"][-1] if info["loss"] else None,
            "data": {s: dataclasses.asdict(recipe.data_config(s)) for s in SPLITS},
        }
        save_success(out_dir / "weights" / f"sp_{kind}" / "default", params, metadata)
        models[kind] = params
        training[kind] = {"loss": info["loss"], "seconds": info["seconds"], "steps": info["steps"]}
    report = evaluate(models, datasets, out_dir / "eval")
    report.update(counts=counts, training=training, data_seconds=data_seconds)
    report["seconds"] = time.perf_counter() - start
    (out_dir / "eval" / "run.json").write_text(
        json.dumps({k: report[k] for k in ("counts", "training", "data_seconds", "seconds")}, indent=2) + "\n"
    )
    return report


def recalibrate_sp_set(
    data_dir: str | Path,
    out_dir: str | Path,
    weights: str = "default",
    task: str = "packing",
    grasp_samples: str = "all",
) -> dict:
    """Refit the temperature of both networks of a shipped SP weight set (SP_WEIGHT_SETS) on the SP dataset
    in data_dir (held-out samples of the train split, e.g. a `val` split generated with newer perception
    weights: the label rates move with the perception, and with them the calibration), without retraining.
    Writes out_dir/sp_<kind>/<set> (the parameters unchanged; config.json's temperature refitted, the
    previous one and the data kept in its metadata under "recalibration"). grasp_samples: the grasps the grasp
    network is calibrated on (success_data.GRASP_SAMPLES). Returns {kind: that record}."""
    from gpp.perception.success import WEIGHT_DIRS, default_sp_weights

    data_dir, out_dir = Path(data_dir), Path(out_dir)
    dataset = load_sp_dataset(data_dir, grasp_samples=grasp_samples)
    source = json.loads((data_dir / "dataset.json").read_text())
    if source.get("split") != "train":
        raise GppError(
            f"{data_dir} holds {source.get('split')!r} samples: calibrate on held-out samples of the train "
            "split (e.g. the val split of eval/success_prediction.py --generate-shards), not on a test split"
        )
    records = {}
    for kind in KINDS:
        path = default_sp_weights(kind, task, weights)
        params = load_success(path, kind)
        _, metadata = read_success_config(path)
        labels = dataset[label_key(params.config)]
        if len(labels) == 0:
            raise GppError(f"no {kind} samples in {data_dir}: generate more data")
        refitted = calibrate(params, network_inputs(dataset, params.config), labels)
        record = {
            "data": source,
            "samples": int(len(labels)),
            "grasp_samples": grasp_samples if kind == "grasp" else None,
            "positive_rate": float(labels.mean()),
            "previous_temperature": params.config.temperature,
            "temperature": refitted.config.temperature,
        }
        metadata = {**metadata, "recalibration": record}
        save_success(out_dir / WEIGHT_DIRS[kind] / weights, refitted, metadata)
        records[kind] = record
    return records
