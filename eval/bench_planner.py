"""Benchmark regrasp planning (Algorithm 1) per object for the seven costs: the planner with the jitted
batched scorer beside the same planner scoring with the NumPy reference loops, with the ratio.

Reference sample counts: 500 grasps and 3 temporary places per iteration, 20 iterations, M = 50 MC
samples, the canonical task's goal. Prints a table and writes JSON.

    python eval/bench_planner.py --out bench_planner.json          # CPU, reference sizes
    python eval/bench_planner.py --quick --out /tmp/bench_planner.json
    python eval/bench_planner.py --out bench_planner_gpu.json   # on the GPU machine (JAX_PLATFORMS unset:
                                                                 # the planner's keys stay on the CPU backend)
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("bench_planner.json")
    """Output JSON file."""
    objects: int = 3
    """Objects timed per cost (generated instances, categories cycled)."""
    categories: tuple[str, ...] = ("mug", "car", "bottle")
    """Generated categories the objects are drawn from."""
    iterations: int = 20
    """Algorithm 1 iterations N (reference 20)."""
    grasps: int = 500
    """Grasps per iteration (reference 500)."""
    places: int = 3
    """Temporary places per iteration (reference 3)."""
    samples: int = 50
    """MC shape samples M (reference 50)."""
    costs: tuple[str, ...] = ("none", "step", "gq", "mc", "mc+gq", "cu", "sp")
    """Cost presets to time."""
    reference: bool = True
    """Also time the planner with the NumPy reference scorer (--no-reference to skip)."""
    motion: bool = False
    """Include motion planning of the final plan (off: regrasp planning time only)."""
    feasibility: str = "lazy"
    """Feasibility mode of the planner: lazy or eager."""
    pipeline: bool = True
    """Draw the next iteration while the host searches (PlannerConfig.pipeline; --no-pipeline: sequential)."""
    pipeline_depth: int = 2
    """Iterations the pipeline draws ahead (PlannerConfig.pipeline_depth; 2: sampling and scoring in a worker
    thread each)."""
    seed: int = 0
    quick: bool = False
    """Small sizes for a smoke run (1 object, 3 iterations, 100 grasps, M = 8)."""
    rejections: int = 8192
    """Candidates per object for the table of which check rejects the sampler's candidates (0: skip)."""
    sp: str = "shipped"
    """Predictors of the sp cost: shipped (the trained networks under assets/weights, as `gpp eval --cost
    sp` uses), narrow, narrow_hm or narrow_free (those shipped weight sets, `gpp eval --sp-weights
    narrow`), a folder of one's own (as `gpp eval --sp-weights DIR`) or standin (cheap sigmoid stand-ins,
    the benchmark's sp before the networks shipped)."""
    sp_dtype: str = "auto"
    """Compute dtype of the shipped SP networks: auto (what `gpp eval` uses: bfloat16 on a CPU with
    bfloat16 units, else float32), float32 or bfloat16 (float32 accumulation)."""
    early_stop: bool = True
    """Algorithm 1's early stop (off: every object runs all iterations, the worst case per object)."""
    heuristic_repeats: int = 20
    """Runs per case of the heuristic-table timing (A*'s relaxed heuristic with the early-exit masked
    minimum beside the plain one, on planner-shaped graphs; 0: skip)."""
    pair_prefilter: str = "device"
    """The grasp sampler's antipodal pair pre-filter: device (jitted float32) or host (the float64 NumPy
    reference); both give the same pairs, so the same plans."""
    profile_object: int = -1
    """Also profile one plan per cost of this object (index into the objects; -1: none) with cProfile, draws
    on the main thread, and write the most expensive calls to <out>.profile.txt."""


def main(args: Args) -> None:
    import jax
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    import gpp  # noqa: F401  (XLA flags before jax initialises)
    from gpp.geometry.grasps import DEFAULT_GRASP_SAMPLER
    from gpp.machine import machine_record
    from gpp.perception.success import resolve_compute_dtype
    from gpp.planning.benchmark import (
        benchmark_object,
        heuristic_timing,
        profile_plan,
        run_benchmark,
        sampler_rejections,
        sp_for_benchmark,
    )
    from gpp.planning.regrasp import PlannerConfig

    if args.quick:
        args = dataclasses.replace(args, objects=1, iterations=3, grasps=100, samples=8)
    if args.profile_object >= args.objects:
        raise SystemExit(f"error: --profile-object {args.profile_object}: there are {args.objects} objects")
    console = Console(width=220)
    try:
        grasp_sampler = dataclasses.replace(DEFAULT_GRASP_SAMPLER, pair_prefilter=args.pair_prefilter)
    except ValueError as error:
        raise SystemExit(f"error: --pair-prefilter: {error}") from None
    sp = sp_for_benchmark(args.sp, args.sp_dtype) if "sp" in args.costs else None
    sp_dtype = resolve_compute_dtype(args.sp_dtype)  # what "auto" means on this machine
    objects = [
        benchmark_object(args.categories[i % len(args.categories)], 1000 + i, args.seed)
        for i in range(args.objects)
    ]
    config = PlannerConfig(
        iterations=args.iterations,
        grasps_per_iteration=args.grasps,
        temporary_places_per_iteration=args.places,
        motion_planning=args.motion,
        feasibility=args.feasibility,
        pipeline=args.pipeline,
        pipeline_depth=args.pipeline_depth,
        early_stop=args.early_stop,
    )
    names = [args.categories[i % len(args.categories)] for i in range(args.objects)]
    rejections = []
    if args.rejections > 0:
        with console.status("counting the sampler's rejections"):
            rejections = sampler_rejections(objects, names, args.rejections, args.seed)
        print_rejections(console, rejections)
    heuristic = []
    if args.heuristic_repeats > 0:
        with console.status("timing the heuristic tables"):
            heuristic = heuristic_timing(args.heuristic_repeats, args.seed)
        print_heuristic(console, heuristic)
    began = time.perf_counter()

    def record_of(rows: list[dict], finished: bool) -> dict:
        return {
            "benchmark": "regrasp planning per object",
            **machine_record(),
            "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(args).items()},
            "sp_compute_dtype": sp_dtype,
            "wall_s": time.perf_counter() - began,
            "finished": finished,  # False: a run cut short wrote the costs it had finished
            "rows": rows,
            "sampler_rejections": rejections,
            "heuristic_tables": heuristic,
        }

    def write(rows: list[dict], finished: bool = False) -> None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record_of(rows, finished), indent=1))
        if not finished:  # a line per cost as it finishes (the table follows at the end)
            times = " ".join(f"{r['time_s']:.2f}" for r in rows[-1]["jitted"])
            console.print(f"{rows[-1]['cost']}: {times} s per object, median {rows[-1]['median_s']:.2f} s")

    with console.status("planning") as status:
        rows = run_benchmark(
            objects,
            config,
            mc_samples=args.samples,
            costs=list(args.costs),
            reference=args.reference,
            motion=args.motion,
            seed=args.seed,
            progress=lambda cost: status.update(f"planning with cost {cost!r}"),
            sp=sp,
            on_row=write,
            grasp_sampler=grasp_sampler,
        )
    table = Table(title=f"regrasp planning per object ({jax.default_backend()}, {args.objects} objects)")
    for column in (
        "cost",
        "found",
        "steps",
        "iter",
        "jitted [s]",
        "per iter",
        "sample",
        "score",
        "feas",
        "host",
        "NumPy-ref [s]",
        "per iter",
        "ratio",
        "per-iter ratio",
        "score ratio",
        "same costs",
    ):
        table.add_column(column, justify="right")
    for row in rows:
        jitted = row["jitted"]

        def median(key, rs=jitted):
            return float(np.median([r[key] for r in rs]))

        table.add_row(
            (f"sp ({args.sp}, {sp_dtype})" if args.sp != "standin" else "sp (standin)")
            if row["cost"] == "sp"
            else row["cost"],
            f"{sum(r['found'] for r in jitted)}/{len(jitted)}",
            f"{median('steps'):.0f}",
            f"{median('iterations'):.0f}",
            f"{row['median_s']:.2f}",
            f"{row['per_iteration_median_s']:.2f}",
            f"{median('sampling_s'):.2f}",
            f"{median('scoring_s'):.3f}",
            f"{median('feasibility_s'):.2f}",
            f"{median('host_s'):.3f}",
            f"{row['reference_median_s']:.2f}" if "reference" in row else "-",
            f"{row['reference_per_iteration_median_s']:.2f}" if "reference" in row else "-",
            f"{row['ratio']:.1f}x" if "reference" in row else "-",
            f"{row['per_iteration_ratio']:.1f}x" if "reference" in row else "-",
            f"{row['scoring_ratio']:.0f}x" if "reference" in row else "-",
            str(row.get("same_plan_costs", "-")),
        )
    console.print(table)
    write(rows, finished=True)
    console.print(f"-> {args.out}")
    if args.profile_object >= 0:
        obj = objects[args.profile_object]
        with console.status("profiling"):
            texts = [
                profile_plan(
                    obj,
                    cost,
                    config,
                    args.samples,
                    args.seed + args.profile_object,
                    sp,
                    grasp_sampler=grasp_sampler,
                )
                for cost in args.costs
            ]
        path = args.out.with_suffix(".profile.txt")
        path.write_text(f"object {names[args.profile_object]} ({jax.default_backend()})\n" + "\n".join(texts))
        console.print(f"-> {path}")


def print_heuristic(console, rows) -> None:
    """A*'s relaxed heuristic table per planner-shaped graph: early-exit masked minimum vs the plain one."""
    from rich.table import Table

    table = Table(title="A* heuristic table (relaxed), median per table: early-exit vs plain masked minimum")
    for column in ("grasps", "columns", "density", "early-exit [ms]", "plain [ms]", "ratio", "same"):
        table.add_column(column, justify="right")
    for row in rows:
        table.add_row(
            str(row["grasps"]),
            str(row["columns"]),
            f"{row['density']:.2f}",
            f"{1e3 * row['fast_s']:.2f}",
            f"{1e3 * row['reference_s']:.2f}",
            f"{row['ratio']:.1f}x",
            str(row["same"]),
        )
    console.print(table)


def print_rejections(console, rows) -> None:
    """The sampler's per-check rejection table (fractions of the candidates; hits are not exclusive)."""
    from rich.table import Table

    table = Table(
        title="grasp sampler: which check rejects the candidates (fractions; margin = 2.5 mm boxes)"
    )
    for column in (
        "object",
        "extent [mm]",
        "pairs",
        "not antipodal",
        "left finger",
        "right finger",
        "palm",
        "fingers only",
        "left finger (margin 0)",
        "palm (margin 0)",
        "accepted",
        "accepted (margin 0)",
    ):
        table.add_column(column, justify="right")
    for row in rows:
        n = row["candidates"]

        def f(key, row=row, n=n):
            return f"{row.get(key, 0.0) / n:.4f}"

        table.add_row(
            row["object"],
            " x ".join(f"{1000 * e:.0f}" for e in row["extent_m"]),
            f"{row['pairs']:.0f}" + (" pruned" if row["pruned"] else " all"),
            f("not_antipodal"),
            f("hits_left"),
            f("hits_right"),
            f("hits_palm"),
            f("fingers_only_rejected"),
            f("hits_left_margin0"),
            f("hits_palm_margin0"),
            f("accepted"),
            f("accepted_margin0"),
        )
    console.print(table)


if (
    __name__ == "__main__"
):  # a GppError (e.g. the shipped SP networks are missing) is a message, not a traceback
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
