"""Benchmark the robot kernels: IK solves/s, the G x P feasibility matrix, and motion-planning time.

Each measurement runs the jitted batched JAX kernel beside the plain NumPy reference (`gpp.robot.reference`,
one pose / pair at a time) in the same run and prints the ratio. The scene: 6 box-shaped objects in the
workspace (one grasped, 5 obstacle clouds of surface points, voxelised at 1 cm), the packing box, G grasps
of the grasped object and P placements (its start pose, 3 temporary places, the rest goals in the box).
Motion planning: median over random pairs of feasible configurations of that scene (OMPL on the CPU).

    python eval/bench_robot.py --out bench_robot.json            # reference sizes (G 500, P 24, 50 queries)
    python eval/bench_robot.py --quick --out /tmp/bench.json     # smoke run
    nice -n 10 python eval/bench_robot.py --motion-only --out bench_motion.json   # the 50 motion queries only
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("bench_robot.json")
    """JSON output file."""
    grasps: int = 500
    """G grasps (reference: 500 per iteration)."""
    places: int = 24
    """P placements (start, 3 temporary, goals)."""
    ik_poses: int = 65536
    """Poses of the batched IK measurement."""
    reference_ik_poses: int = 300
    """Poses solved by the NumPy IK loop."""
    reference_pairs: int = 120
    """Grasp-place pairs run through the NumPy feasibility loop (its time is scaled to G x P)."""
    motion_queries: int = 50
    """Random motion-planning queries (the median time is reported)."""
    repeats: int = 3
    """Timed repeats of each jitted call (median)."""
    repeat_queries: int = 5
    """Motion queries planned a second time (same seed) to check that they give the same waypoints."""
    motion_only: bool = False
    """Skip the IK and feasibility measurements (and their NumPy references): motion planning only."""
    quick: bool = False
    """Small sizes for a smoke run."""
    seed: int = 0


def _box_surface(centre, half, spacing=0.005) -> np.ndarray:
    axes = [np.arange(-h, h + 1e-9, spacing) for h in half]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    keep = np.any(np.isclose(np.abs(grid), half, atol=spacing / 2), axis=1)
    return grid[keep] + np.asarray(centre)


def _box_interior(centre, half, spacing=0.02) -> np.ndarray:
    axes = [np.arange(-h + spacing / 2, h, spacing) for h in half]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3) + np.asarray(centre)


def make_scene(rng: np.random.Generator, n_grasps: int, n_places: int):
    """6 boxes on the table in the workspace; grasps of box 0 and its placements. Returns a dict."""
    from gpp import frames
    from gpp.transforms import np_pose

    centres, halves = [], []
    while len(centres) < 6:
        half = rng.uniform([0.02, 0.02, 0.025], [0.04, 0.04, 0.06])
        xy = rng.uniform(
            [frames.WORKSPACE_X[0], frames.WORKSPACE_Y[0]], [frames.WORKSPACE_X[1], frames.WORKSPACE_Y[1]]
        )
        if all(np.linalg.norm(xy - c[:2]) > 0.09 for c in centres):
            centres.append(np.array([xy[0], xy[1], frames.TABLE_Z + half[2]]))
            halves.append(half)
    # Surface points every 5 mm plus an interior fill every 2 cm: clouds of solid objects (a completed
    # shape), so no finger can sit inside a hollow box of surface points.
    clouds = [
        np.concatenate([_box_surface(c, h), _box_interior(c, h)])
        for c, h in zip(centres[1:], halves[1:], strict=True)
    ]
    # Grasps of box 0 (object frame: centre of its bottom face): approach from above or the side.
    grasps = []
    for _ in range(n_grasps):
        approach = np.array([*rng.normal(0.0, 0.6, 2), -1.0])  # mostly from above (side grasps of low
        # objects put a finger or the gripper body into the table)
        z = -approach / np.linalg.norm(approach)  # hand z = -approach
        y = np.cross(z, rng.normal(size=3))
        y /= np.linalg.norm(y)
        rotation = np.stack([np.cross(y, z), y, z], axis=1)
        offset = np.array([0.0, 0.0, halves[0][2]]) + rng.uniform(-0.015, 0.015, 3)
        grasps.append(np_pose(rotation, offset))
    start = np_pose(np.eye(3), centres[0] - [0.0, 0.0, halves[0][2]])
    places = [start]
    for k in range(n_places - 1):
        yaw = rng.uniform(0, 2 * np.pi)
        rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        if k < 3:
            xy = np.array(frames.TEMPORARY_PLACE_XY)
            z = frames.TABLE_Z
        else:
            xy = np.array(frames.PACKING_BOX_XY) + rng.uniform(-0.09, 0.09, 2)
            z = frames.TABLE_Z + frames.PACKING_BOX_WALL
        places.append(np_pose(rz, [xy[0], xy[1], z]))
    return {"grasps": np.stack(grasps), "places": np.stack(places), "clouds": clouds}


def _median_time(fn, repeats: int) -> tuple[float, float]:
    import jax

    start = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return float(np.median(times)), first


def bench_ik(args: Args, rng: np.random.Generator) -> dict:
    import jax.numpy as jnp

    from gpp.robot import fk, ik
    from gpp.robot.reference import np_fk, np_ik

    q = rng.uniform(-np.pi, np.pi, (args.ik_poses, 6)).astype(np.float32)
    poses = jnp.asarray(fk(q))
    batched, compile_s = _median_time(lambda: ik(poses), args.repeats)
    poses_np = [np_fk(x) for x in q[: args.reference_ik_poses].astype(np.float64)]
    start = time.perf_counter()
    for pose in poses_np:
        np_ik(pose)
    reference = (time.perf_counter() - start) / len(poses_np)
    return {
        "poses": args.ik_poses,
        "batched_s": batched,
        "batched_solves_per_s": args.ik_poses / batched,
        "first_call_s": compile_s,
        "reference_poses": len(poses_np),
        "reference_solves_per_s": 1.0 / reference,
        "speedup": (args.ik_poses / batched) * reference,
    }


def bench_feasibility(
    args: Args, scene: dict, rng: np.random.Generator
) -> tuple[dict, np.ndarray, np.ndarray]:
    import jax.numpy as jnp

    from gpp.robot import HOME_Q, feasibility_matrix, make_obstacles
    from gpp.robot.reference import np_feasibility_pair

    obstacles = make_obstacles(scene["clouds"], voxel_size=0.01)
    n_points = int(np.sum(obstacles[:, 0] < 100.0))
    grasps = jnp.asarray(scene["grasps"], jnp.float32)
    places = jnp.asarray(scene["places"], jnp.float32)
    reference_q = jnp.asarray(HOME_Q, jnp.float32)
    obstacles_j = jnp.asarray(obstacles)
    batched, first = _median_time(
        lambda: feasibility_matrix(grasps, places, obstacles_j, reference_q), args.repeats
    )
    feasible, q = (np.asarray(a) for a in feasibility_matrix(grasps, places, obstacles_j, reference_q))
    g, p = len(scene["grasps"]), len(scene["places"])
    pairs = rng.choice(g * p, size=min(args.reference_pairs, g * p), replace=False)
    agree = 0
    start = time.perf_counter()
    for index in pairs:
        gi, pi = divmod(int(index), p)
        ok, _ = np_feasibility_pair(scene["places"][pi] @ scene["grasps"][gi], obstacles, np.asarray(HOME_Q))
        agree += int(ok == feasible[gi, pi])
    per_pair = (time.perf_counter() - start) / len(pairs)
    return (
        {
            "grasps": g,
            "places": p,
            "obstacle_points": n_points,
            "obstacle_array": int(len(obstacles)),
            "batched_s": batched,
            "first_call_s": first,
            "feasible_fraction": float(feasible.mean()),
            "reference_pairs": int(len(pairs)),
            "reference_s_per_pair": per_pair,
            "reference_s_extrapolated": per_pair * g * p,
            "speedup": per_pair * g * p / batched,
            "reference_agreement": agree / len(pairs),
        },
        feasible,
        q,
    )


def motion_inputs(scene: dict) -> tuple[None, np.ndarray, np.ndarray]:
    """The feasibility matrix of the scene (batched kernel only), for `--motion-only`."""
    import jax.numpy as jnp

    from gpp.robot import HOME_Q, feasibility_matrix, make_obstacles

    obstacles = make_obstacles(scene["clouds"], voxel_size=0.01)
    feasible, q = feasibility_matrix(
        jnp.asarray(scene["grasps"], jnp.float32),
        jnp.asarray(scene["places"], jnp.float32),
        jnp.asarray(obstacles),
        jnp.asarray(HOME_Q, jnp.float32),
    )
    return None, np.asarray(feasible), np.asarray(q)


def bench_motion(
    args: Args, scene: dict, feasible: np.ndarray, q: np.ndarray, rng: np.random.Generator
) -> dict:
    from rich.progress import Progress

    from gpp.robot import HOME_Q, make_obstacles
    from gpp.robot.motion import MotionConfig, StateChecker, plan_motion

    obstacles = make_obstacles(scene["clouds"], voxel_size=0.01)
    config = MotionConfig()
    checker = StateChecker(obstacles, batch=config.segment_batch)
    start = time.perf_counter()
    checker.warm_up()
    warm = time.perf_counter() - start
    candidates = np.concatenate([q[feasible], np.asarray(HOME_Q)[None]])
    times, methods, found, iterations, capped, queries, plans = [], [], [], [], [], [], []
    with Progress() as progress:
        task = progress.add_task("motion queries", total=args.motion_queries)
        for _ in range(args.motion_queries):
            i, j = rng.choice(len(candidates), size=2, replace=False)
            plan = plan_motion(candidates[i], candidates[j], None, config, checker=checker)
            times.append(plan.planning_time)
            methods.append(plan.method or "none")
            found.append(plan.found)
            iterations.append(plan.iterations)
            capped.append(plan.hit_time_cap)
            queries.append((i, j))
            plans.append(plan)
            progress.advance(task)
    # Determinism: the first queries again (after all the others), same seed -> same waypoints.
    repeated = [
        np.array_equal(
            plan_motion(candidates[i], candidates[j], None, config, checker=checker).waypoints, p.waypoints
        )
        for (i, j), p in list(zip(queries, plans, strict=True))[: args.repeat_queries]
    ]
    rrt = [it["rrt_connect"] for it, m in zip(iterations, methods, strict=True) if m == "rrt_connect"]
    return {
        "queries": args.motion_queries,
        "median_s": float(np.median(times)),
        "mean_s": float(np.mean(times)),
        "max_s": float(np.max(times)),
        "times_s": [float(t) for t in times],
        "found_rate": float(np.mean(found)),
        "methods": {m: methods.count(m) for m in sorted(set(methods))},
        "iterations": iterations,
        "rrt_connect_iterations_of_solved": {
            "median": float(np.median(rrt)) if rrt else None,
            "max": int(np.max(rrt)) if rrt else None,
        },
        "hit_time_cap": int(np.sum(capped)),
        "repeated_queries": len(repeated),
        "repeated_identical": int(np.sum(repeated)),
        "compile_s": warm,
        "rrt_connect_iterations_budget": config.rrt_connect_iterations,
        "rrt_star_iterations_budget": config.rrt_star_iterations,
        "shortcut_checks_budget": config.shortcut_checks,
        "time_cap_s": config.time_cap,
        "seed": config.seed,
    }


def main(args: Args) -> int:
    import jax
    from rich.console import Console
    from rich.table import Table

    import gpp  # noqa: F401  (XLA flags)
    from gpp.machine import cpu_model

    if args.quick:
        args = dataclasses.replace(
            args,
            grasps=50,
            places=6,
            ik_poses=4096,
            reference_ik_poses=50,
            reference_pairs=20,
            motion_queries=5,
            repeats=2,
        )
    rng = np.random.default_rng(args.seed)
    scene = make_scene(rng, args.grasps, args.places)
    console = Console()
    if args.motion_only:
        ik_result, (feasibility_result, feasible, q) = None, motion_inputs(scene)
    else:
        console.print("IK ...")
        ik_result = bench_ik(args, rng)
        console.print("feasibility matrix ...")
        feasibility_result, feasible, q = bench_feasibility(args, scene, rng)
    console.print("motion planning ...")
    motion_result = bench_motion(args, scene, feasible, q, rng)

    device = jax.devices()[0]
    table = Table(
        title=f"gpp robot benchmark on {device.platform} ({device.device_kind}), {os.cpu_count()} CPUs"
    )
    for name in ("measurement", "batched JAX", "NumPy reference", "ratio"):
        table.add_column(name, justify="right")
    if ik_result is not None:
        table.add_row(
            f"IK solves/s ({ik_result['poses']} poses)",
            f"{ik_result['batched_solves_per_s']:,.0f}",
            f"{ik_result['reference_solves_per_s']:,.0f}",
            f"{ik_result['speedup']:,.0f}x",
        )
    f = feasibility_result
    if f is not None:
        table.add_row(
            f"feasibility {f['grasps']}x{f['places']}, {f['obstacle_points']} pts [s]",
            f"{f['batched_s']:.3f}",
            f"{f['reference_s_extrapolated']:.1f} (from {f['reference_pairs']} pairs)",
            f"{f['speedup']:,.0f}x",
        )
    m = motion_result
    table.add_row(
        f"motion plan median of {m['queries']} [s]",
        f"{m['median_s']:.3f} (max {m['max_s']:.2f})",
        "-",
        "-",
    )
    console.print(table)
    if f is not None:
        console.print(
            f"feasible fraction {f['feasible_fraction']:.3f}; reference agreement "
            f"{f['reference_agreement']:.3f}; first feasibility call (compile) {f['first_call_s']:.1f} s"
        )
    console.print(
        f"motion found rate {m['found_rate']:.2f}, methods {m['methods']}, budgets RRTConnect "
        f"{m['rrt_connect_iterations_budget']} / RRT* {m['rrt_star_iterations_budget']} iterations, "
        f"RRTConnect iterations of solved queries {m['rrt_connect_iterations_of_solved']}, "
        f"time cap hit {m['hit_time_cap']}x; same seed -> same waypoints in "
        f"{m['repeated_identical']}/{m['repeated_queries']} repeated queries"
    )
    result = {
        "device": {
            "platform": device.platform,
            "kind": device.device_kind,
            "cpus": os.cpu_count(),
            "machine": platform.machine(),
            "processor": cpu_model(),
            "python": platform.python_version(),
        },
        "args": {k: str(v) for k, v in dataclasses.asdict(args).items()},
        "ik": ik_result,
        "feasibility": feasibility_result,
        "motion": motion_result,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    console.print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
