"""Evaluate the SP success networks: accuracy (train, test1, test2), precision at the paper's thresholds
(0.95 test1, 0.90 test2), AUROC, ECE with reliability diagrams, and a table against the paper's numbers.

Examples:
  python eval/success_prediction.py --data-dir data/sp --out runs/sp_eval          # shipped weights
  python eval/success_prediction.py --weights runs/sp/weights --data-dir data/sp --generate-shards 4 4 4 4
  python eval/success_prediction.py --weights runs/sp20_antipodal/weights --networks grasp \
      --grasp-label judge --data-dir data/sp20   # an antipodal-trained grasp network on the judge's labels
The datasets are SP datasets (gpp.perception.success_data) under DATA_DIR/{train,val,test1,test2}; with
--generate-shards missing ones are generated (or resumed) with the full pipeline first.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

import gpp  # noqa: F401  (process flags before jax)
from gpp.errors import GppError
from gpp.perception.checkpoint import WEIGHTS_DIR
from gpp.perception.success import (
    check_kinds,
    load_success,
    network_inputs,
    predict,
    resolve_compute_dtype,
    with_compute_dtype,
)
from gpp.perception.success_data import (
    check_grasp_samples,
    generate_sp_datasets,
    load_sp_dataset,
)
from gpp.perception.success_eval import evaluate
from gpp.perception.success_recipes import SPLITS, get_recipe


@dataclasses.dataclass(frozen=True)
class Args:
    data_dir: Path = Path("data/sp")  # SP datasets DATA_DIR/{train,val,test1,test2}
    weights: Path = WEIGHTS_DIR  # WEIGHTS/sp_grasp/default and WEIGHTS/sp_place/default
    out: Path = Path("runs/sp_eval")  # report.json, table.md, reliability_{grasp,place}.png, speed.json
    generate_shards: tuple[int, int, int, int] | None = None  # generate missing datasets: shards per split
    workers: int = 1
    max_train_samples: int = 20000  # evaluate train accuracy on at most this many samples (seeded subset)
    networks: tuple[str, ...] = ("grasp", "place")  # the networks to score (e.g. only grasp)
    # score the grasp network against this label instead of its own (config.label): judge (the simulator's
    # grasp judge) or antipodal (the antipodal part alone), e.g. an antipodal-trained network on the judge's
    grasp_label: str | None = None
    # score the grasp network on these grasps of each dataset: all, or obstacle_free (those the planner's hand
    # test at the object's pose lets through, `gpp.perception.success_data.GRASP_SAMPLES`)
    grasp_samples: str = "all"
    # compute dtype of the networks (auto, float32, bfloat16): "auto" scores them as the planner's sp cost
    # does by default (bfloat16 on a CPU with bfloat16 units, `resolve_compute_dtype`)
    compute_dtype: str = "float32"


def _speed(params, inputs: np.ndarray, repeats: int = 3) -> dict:
    """Batched jitted inference vs a plain loop of one-sample jitted calls, same inputs (seconds/sample)."""
    import jax
    import jax.numpy as jnp

    from gpp.perception.success import success_probability

    batch = jnp.asarray(inputs, jnp.float32)
    fast = jax.jit(predict)
    one = jax.jit(success_probability)
    fast(params, batch).block_until_ready()
    one(params, batch[0]).block_until_ready()
    start = time.perf_counter()
    for _ in range(repeats):
        fast(params, batch).block_until_ready()
    batched = (time.perf_counter() - start) / repeats / len(inputs)
    start = time.perf_counter()
    for x in batch:
        one(params, x).block_until_ready()
    loop = (time.perf_counter() - start) / len(inputs)
    return {
        "batch": len(inputs),
        "batched_s_per_sample": batched,
        "loop_s_per_sample": loop,
        "ratio": loop / batched,
    }


def main(args: Args) -> int:
    if args.generate_shards is not None:
        recipe = get_recipe("full", shards=args.generate_shards)
        generate_sp_datasets([(args.data_dir / s, recipe.data_config(s)) for s in SPLITS], args.workers)
    check_kinds(args.networks)
    check_grasp_samples(args.grasp_samples)
    dtype = resolve_compute_dtype(args.compute_dtype)  # unknown names -> GppError naming the choices
    models = {k: load_success(args.weights / f"sp_{k}" / "default", k) for k in args.networks}
    models = {k: with_compute_dtype(params, dtype) for k, params in models.items()}
    if args.grasp_label is not None and "grasp" in models:
        grasp = models["grasp"]
        models["grasp"] = grasp.replace(config=dataclasses.replace(grasp.config, label=args.grasp_label))
    datasets = {}
    for split in ("train", "test1", "test2"):
        try:
            datasets[split] = load_sp_dataset(
                args.data_dir / split, partial=True, grasp_samples=args.grasp_samples
            )
        except GppError as error:
            print(f"skipping {split}: {error}")
    if not datasets:
        raise GppError(f"no SP datasets under {args.data_dir} (pass --generate-shards to make them)")
    if "train" in datasets:
        rng = np.random.default_rng(0)
        for kind in models:
            n = len(datasets["train"][f"{kind}_label"])
            if n > args.max_train_samples:
                keep = np.sort(rng.choice(n, args.max_train_samples, replace=False))
                for key in [k for k in datasets["train"] if k.startswith(kind)]:
                    datasets["train"][key] = datasets["train"][key][keep]
    report = evaluate(models, datasets, args.out)
    print(report["table"])
    speed = {}
    for kind, params in models.items():
        sample = next(
            (network_inputs(d, params.config)[:64] for d in datasets.values() if len(d[f"{kind}_inputs"])),
            None,
        )
        if sample is not None and len(sample):
            speed[kind] = _speed(params, sample)
            s = speed[kind]
            print(
                f"{kind}: batched {1e6 * s['batched_s_per_sample']:.1f} us/sample, one-by-one loop "
                f"{1e6 * s['loop_s_per_sample']:.1f} us/sample, ratio {s['ratio']:.1f}x"
            )
    (args.out / "speed.json").write_text(json.dumps(speed, indent=2) + "\n")
    plots = ", ".join(f"reliability_{kind}.png" for kind in models)
    print(f"wrote {args.out}/report.json, table.md, {plots}")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
