"""Episodes per hour: a batch of episodes stepped in lockstep vs the plain reference, one episode at a time.

Both run the same seeded episodes (ground-truth perception, step cost, small planner sizes) after one
warm-up episode that pays the compilations; prints a table with the ratio and writes JSON.

  python eval/bench_episodes.py --episodes 8 --batch 4 --out runs/bench_episodes.json          # CPU
  python eval/bench_episodes.py --episodes 32 --batch 16 --grasps 500 --iterations 20 \\
      --out runs/bench_episodes_gpu.json                                                       # GPU
"""

from __future__ import annotations

import dataclasses
import json
import platform
import tempfile
import time
from pathlib import Path

import gpp  # noqa: F401  (process flags before jax)


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("runs/bench_episodes.json")  # JSON results
    task: str = "canonical"
    cost: str = "step"
    episodes: int = 8  # timed episodes per mode
    batch: int = 4  # lockstep batch of the fast mode
    workers: int | None = None  # planner threads of the fast mode (default: min(batch, cores))
    iterations: int = 4  # Algorithm 1 iterations
    grasps: int = 100  # grasps per iteration
    places: int = 1  # temporary places per iteration
    motion: bool = False  # include OMPL motion planning
    seed: int = 0


def _time_run(args: Args, batch: int, workers: int, path: Path, seed: int) -> tuple[float, list[dict]]:
    from gpp.evaluation.episodes import EpisodeConfig, RunOptions, run_episodes

    config = EpisodeConfig(
        task=args.task,
        cost=args.cost,
        perception="gt",
        iterations=args.iterations,
        grasps_per_iteration=args.grasps,
        temporary_places_per_iteration=args.places,
        motion_planning=args.motion,
    )
    start = time.perf_counter()
    records = run_episodes(
        episodes=args.episodes,
        seed=seed,
        results_path=path,
        config=config,
        options=RunOptions(batch=batch, workers=workers),
    )
    return time.perf_counter() - start, records


def main(args: Args) -> int:
    import jax
    from rich.console import Console
    from rich.table import Table

    from gpp.evaluation.episodes import EpisodeConfig, RunOptions, run_episodes
    from gpp.machine import cpu_model
    from gpp.sim.physics import cpu_threads

    workers = args.workers or min(args.batch, cpu_threads())
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        warm = EpisodeConfig(
            task=args.task,
            cost=args.cost,
            iterations=args.iterations,
            grasps_per_iteration=args.grasps,
            temporary_places_per_iteration=args.places,
            motion_planning=args.motion,
        )
        start = time.perf_counter()
        run_episodes(
            episodes=1,
            seed=args.seed + 1000,
            results_path=root / "warm.jsonl",
            config=warm,
            options=RunOptions(batch=1, workers=1),
        )
        warmup_s = time.perf_counter() - start
        rows = {}
        for name, batch, threads in (("reference (one at a time)", 1, 1), ("batched", args.batch, workers)):
            seconds, records = _time_run(args, batch, threads, root / f"{batch}.jsonl", args.seed)
            rows[name] = {
                "batch": batch,
                "workers": threads,
                "episodes": len(records),
                "seconds": seconds,
                "episodes_per_hour": 3600.0 * len(records) / seconds,
                "task_success": sum(bool(r["task_success"]) for r in records),
            }
    reference, batched = rows["reference (one at a time)"], rows["batched"]
    ratio = batched["episodes_per_hour"] / reference["episodes_per_hour"]
    table = Table(title=f"{args.task} episodes, GT perception, {args.cost} cost ({jax.default_backend()})")
    for column in ("mode", "batch", "workers", "episodes", "seconds", "episodes/hour", "task success"):
        table.add_column(column, justify="right")
    for name, row in rows.items():
        table.add_row(
            name,
            str(row["batch"]),
            str(row["workers"]),
            str(row["episodes"]),
            f"{row['seconds']:.1f}",
            f"{row['episodes_per_hour']:.0f}",
            str(row["task_success"]),
        )
    console = Console()
    console.print(table)
    console.print(f"batched / reference: {ratio:.2f}x (warm-up episode with compilation: {warmup_s:.1f} s)")
    result = {
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(args).items()},
        "device": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "machine": platform.platform(),
        "processor": cpu_model(),
        "cpu_threads": cpu_threads(),
        "warmup_s": warmup_s,
        "modes": rows,
        "ratio": ratio,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    console.print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args, __doc__))
