"""Benchmark the seven regrasp costs: jitted batched scorer vs the plain NumPy reference loop.

One completed-like cloud (1024 points of a generated object, 1 mm noise, k-NN PCA normals, random
uncertainties), G grasps, P places, M shape samples (reference sizes 500 / 60 / 50). Prints a table and
writes JSON. Also measures the MC antipodal kernel's throughput at a larger batch (--throughput-grasps x
--throughput-samples) and the normal-orientation error of the reference centroid rule per category.

    python eval/bench_costs.py --out bench_costs.json            # CPU, reference sizes
    python eval/bench_costs.py --quick --out /tmp/bench.json      # smoke run
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("bench_costs.json")
    """JSON output file."""
    grasps: int = 500
    """G grasps per object (reference: 500 per iteration)."""
    places: int = 60
    """P temporary places per object."""
    samples: int = 50
    """M shape samples (reference: 50)."""
    points: int = 1024
    """Points of the completed cloud."""
    category: str = "mug"
    """Object category of the cloud."""
    repeats: int = 5
    """Timed repeats of each jitted call (the median is reported)."""
    throughput_grasps: int = 4000
    """Grasps of the MC throughput measurement (0: skip)."""
    throughput_samples: int = 50
    """Samples of the MC throughput measurement."""
    reference_fraction: float = 1.0
    """Time the NumPy loop on this fraction of the grasps/places and scale up (1: all)."""
    normals: bool = True
    """Also measure the centroid orientation error of k-NN PCA normals per category."""
    quick: bool = False
    """Small sizes for a smoke run."""
    seed: int = 0


def _median_time(fn, repeats: int) -> float:
    import jax

    jax.block_until_ready(fn())  # compile
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def _cloud(category: str, n: int, seed: int):
    import jax.numpy as jnp
    import trimesh

    from gpp.geometry.cloud import estimate_normals
    from gpp.objects.generators import generate

    obj = generate(category, 1000, seed)
    points, _ = trimesh.sample.sample_surface(obj.mesh, n, seed=seed)
    rng = np.random.default_rng(seed)
    points = (points + rng.normal(0.0, 0.001, points.shape)).astype(np.float32)
    normals = np.asarray(estimate_normals(jnp.asarray(points), jnp.ones(n, bool), 16))
    completion = rng.beta(5.0, 1.5, n).astype(np.float32)  # mostly confident, a tail of doubtful points
    segmentation = np.clip(rng.beta(8.0, 1.2, n), 0.5, 1.0).astype(np.float32)
    return obj, points, normals, completion, segmentation


def _normal_orientation_table(seed: int) -> list[dict]:
    import jax.numpy as jnp
    import trimesh

    from gpp.geometry.cloud import estimate_normals
    from gpp.objects.generators import CATEGORIES, generate

    rows = []
    rng = np.random.default_rng(seed)
    for category in [
        "box",
        "bottle",
        "car",
        "boat",
        "dinosaur",
        "mug",
        "wine_glass",
        "airplane",
        "bowl",
        "stapler",
    ]:
        if category not in CATEGORIES:
            continue
        flipped, angle = [], []
        for index in range(3):
            obj = generate(category, index, seed)
            points, faces = trimesh.sample.sample_surface(obj.mesh, 1024, seed=index)
            truth = obj.mesh.face_normals[faces]
            noisy = (points + rng.normal(0, 0.001, points.shape)).astype(np.float32)
            est = np.asarray(estimate_normals(jnp.asarray(noisy), jnp.ones(1024, bool), 16))
            dots = np.sum(est * truth, axis=1)
            flipped.append(np.mean(dots < 0))
            angle.append(np.degrees(np.median(np.arccos(np.clip(np.abs(dots), 0, 1)))))
        rows.append(
            {
                "category": category,
                "flipped": float(np.mean(flipped)),
                "median_axis_error_deg": float(np.mean(angle)),
            }
        )
    return rows


def main(args: Args) -> None:
    import jax
    import jax.numpy as jnp
    from rich.console import Console
    from rich.progress import Progress
    from rich.table import Table

    import gpp  # noqa: F401  (XLA flags)
    from gpp.costs import reference
    from gpp.costs.inputs import make_object_cloud
    from gpp.costs.mc import MCConfig, mc_grasp_counts, sample_shapes
    from gpp.costs.scoring import CostConfig, score_grasps_and_places
    from gpp.costs.sp import SPModels
    from gpp.geometry.grasps import GraspSamplerConfig, sample_grasps
    from gpp.geometry.placements import sample_temporary_places
    from gpp.geometry.reference import np_antipodal
    from gpp.machine import machine_record

    if args.quick:
        args = dataclasses.replace(
            args,
            grasps=60,
            places=8,
            samples=8,
            repeats=2,
            throughput_grasps=500,
            throughput_samples=8,
            normals=False,
        )
    console = Console()
    obj, points, normals, completion, segmentation = _cloud(args.category, args.points, args.seed)
    # the shipped sampler grows the finger boxes by half a 5 mm voxel, which admits only a few grasps on
    # this mug (2 of 500 asked for: it is 86 mm across, wider than the 85 mm opening, so its pairs are
    # chords whose contacts lie within 2.5 mm of the open fingers); cost throughput needs G grasps on one
    # cloud, so the bench samples without the margin
    sampler = GraspSamplerConfig(collision_margin=0.0)
    grasps = sample_grasps(points, normals, args.grasps, args.seed, sampler).world_from_hand
    if len(grasps) < args.grasps:
        raise SystemExit(f"the cloud admitted only {len(grasps)} grasps")
    places = sample_temporary_places(points, args.places, args.seed)
    cloud, unc = make_object_cloud(points, normals, completion, segmentation)
    config = CostConfig(mc=MCConfig(n_samples=args.samples))
    key = jax.random.key(args.seed)
    samples = jax.jit(lambda k: sample_shapes(k, cloud, unc, config.mc))(key)
    np_samples = tuple(np.asarray(a) for a in samples)
    sp = SPModels(
        lambda w, x: jax.nn.sigmoid(w * jnp.mean(x[..., 1] ** 2, axis=-1)),
        10.0,
        lambda w, x: jax.nn.sigmoid(-w * jnp.mean(x[..., 2], axis=-1)),
        10.0,
    )

    def np_sp(poses, placements):
        from gpp.geometry.antipodal import DEFAULT_ANTIPODAL

        half = np.asarray(DEFAULT_ANTIPODAL.half_extents)
        g = []
        for pose in poses:
            x = (points - pose[:3, 3]) @ pose[:3, :3]
            inside = x[np.all(np.abs(x) <= half, axis=1)]
            rows = inside[np.arange(128) % max(len(inside), 1)] if len(inside) else np.zeros((128, 3))
            g.append(1 / (1 + np.exp(-10.0 * np.mean(rows[:, 1] ** 2))))
        p = []
        for pose in placements:
            placed = points @ pose[:3, :3].T + pose[:3, 3]
            placed -= [
                (placed[:, 0].min() + placed[:, 0].max()) / 2,
                (placed[:, 1].min() + placed[:, 1].max()) / 2,
                placed[:, 2].min(),
            ]
            p.append(1 / (1 + np.exp(10.0 * np.mean(placed[:, 2]))))
        return np.array(g), np.array(p)

    n_ref_g = max(1, int(round(args.grasps * args.reference_fraction)))
    n_ref_p = max(1, int(round(args.places * args.reference_fraction)))
    scale_g, scale_p = args.grasps / n_ref_g, args.places / n_ref_p
    rows = []
    names = ["none", "step", "gq", "cu", "mc", "mc+gq", "sp"]
    with Progress(console=console, transient=True) as progress:
        task = progress.add_task("costs", total=len(names))
        for name in names:
            fn = lambda name=name: score_grasps_and_places(  # noqa: E731
                name,
                cloud,
                unc,
                grasps,
                places.placed_from_cloud,
                places.support_triangles,
                key=key,
                config=config,
                sp=sp,
            )
            jit_s = _median_time(fn, args.repeats)
            start = time.perf_counter()
            if name in ("none", "step"):
                ref_s = time.perf_counter() - start  # nothing to compute
            elif name == "sp":
                np_sp(grasps[:n_ref_g], places.placed_from_cloud[:n_ref_p])
                ref_s = (time.perf_counter() - start) * scale_g
            else:
                # the loop draws no samples itself: give it the same ones (its time excludes sampling)
                t0 = time.perf_counter()
                if "gq" in name or "cu" in name:
                    reference.np_score(
                        "gq" if "gq" in name else "cu",
                        points,
                        normals,
                        completion,
                        segmentation,
                        grasps[:n_ref_g],
                        places.placed_from_cloud[:n_ref_p],
                        places.support_triangles[:n_ref_p],
                        np_samples,
                        config,
                    )
                t_gq = (time.perf_counter() - t0) * scale_g
                t_mc_g = t_mc_p = 0.0
                if "mc" in name:
                    t0 = time.perf_counter()
                    reference.np_mc_grasp_counts(*np_samples, grasps[:n_ref_g], config)
                    t_mc_g = (time.perf_counter() - t0) * scale_g
                    t0 = time.perf_counter()
                    reference.np_mc_place_counts(
                        np_samples[0], np_samples[2], places.placed_from_cloud[:n_ref_p], config
                    )
                    t_mc_p = (time.perf_counter() - t0) * scale_p
                ref_s = t_gq + t_mc_g + t_mc_p
            rows.append(
                {
                    "cost": name,
                    "jit_s": jit_s,
                    "reference_s": ref_s,
                    "ratio": ref_s / jit_s if ref_s > 0 else None,
                }
            )
            progress.advance(task)

    # grasp-sample antipodal tests per second: the MC kernel alone vs the NumPy loop
    test_rows = []
    mc_fn = jax.jit(lambda s, p: mc_grasp_counts(cloud, s, p, config.antipodal, config.mc))
    poses = jnp.asarray(grasps, jnp.float32)
    t = _median_time(lambda: mc_fn(samples, poses), args.repeats)
    test_rows.append(
        {
            "kernel": f"MC gathered-candidate kernel, G={args.grasps} x M={args.samples}",
            "tests_per_s": args.grasps * args.samples / t,
        }
    )
    from gpp.geometry.antipodal import antipodal_over_samples

    dense_fn = jax.jit(lambda s, p: antipodal_over_samples(s.points, s.normals, s.mask, p, config.antipodal))
    t = _median_time(lambda: dense_fn(samples, poses), max(1, args.repeats // 2))
    test_rows.append(
        {"kernel": "dense kernel (all N points per test)", "tests_per_s": args.grasps * args.samples / t}
    )
    if args.throughput_grasps > 0:
        big_cfg = MCConfig(n_samples=args.throughput_samples)
        big_samples = jax.jit(lambda k: sample_shapes(k, cloud, unc, big_cfg))(key)
        reps = int(np.ceil(args.throughput_grasps / len(grasps)))
        big = jnp.asarray(np.tile(grasps, (reps, 1, 1))[: args.throughput_grasps], jnp.float32)
        big_fn = jax.jit(lambda s, p: mc_grasp_counts(cloud, s, p, config.antipodal, big_cfg))
        t = _median_time(lambda: big_fn(big_samples, big), max(1, args.repeats // 2))
        test_rows.append(
            {
                "kernel": f"MC kernel, G={args.throughput_grasps} x M={args.throughput_samples}",
                "tests_per_s": args.throughput_grasps * args.throughput_samples / t,
            }
        )
    n_loop = min(400, args.grasps * args.samples)
    start = time.perf_counter()
    for i in range(n_loop):
        m = i % args.samples
        mask = np_samples[2][m]
        np_antipodal(
            np_samples[0][m][mask], np_samples[1][m][mask], grasps[i % len(grasps)], config.antipodal
        )
    loop_rate = n_loop / (time.perf_counter() - start)
    test_rows.append(
        {"kernel": "NumPy reference loop (one test per Python iteration)", "tests_per_s": loop_rate}
    )
    for row in test_rows:
        row["ratio_vs_loop"] = row["tests_per_s"] / loop_rate

    title = f"costs per object: {args.points}-point {args.category}, G={args.grasps}, P={args.places}"
    table = Table(title=f"{title}, M={args.samples} ({jax.default_backend()})")
    for column in ("cost", "jitted [s]", "NumPy loop [s]", "ratio"):
        table.add_column(column, justify="right")
    for row in rows:
        table.add_row(
            row["cost"],
            f"{row['jit_s']:.4f}",
            f"{row['reference_s']:.3f}",
            "-" if row["ratio"] is None else f"{row['ratio']:.0f}x",
        )
    console.print(table)
    tests = Table(title="grasp-sample antipodal tests per second")
    for column in ("kernel", "tests/s", "vs loop"):
        tests.add_column(column, justify="right")
    for row in test_rows:
        tests.add_row(row["kernel"], f"{row['tests_per_s']:.3g}", f"{row['ratio_vs_loop']:.0f}x")
    console.print(tests)
    normal_rows = _normal_orientation_table(args.seed) if args.normals else []
    if normal_rows:
        nt = Table(title="k-NN PCA normals (k=16, 1024 points, 1 mm noise), oriented away from the centroid")
        for column in ("category", "flipped fraction", "median axis error [deg]"):
            nt.add_column(column, justify="right")
        for row in normal_rows:
            nt.add_row(row["category"], f"{row['flipped']:.3f}", f"{row['median_axis_error_deg']:.1f}")
        console.print(nt)
    record = {
        "machine": machine_record(),
        "sizes": {
            "points": args.points,
            "grasps": args.grasps,
            "places": args.places,
            "samples": args.samples,
        },
        "costs": rows,
        "antipodal_tests": test_rows,
        "normals": normal_rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    console.print(f"-> {args.out}")


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
