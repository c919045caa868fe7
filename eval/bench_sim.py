"""Throughput of the simulator and the depth sensor, beside the references a user would pick instead.

Measures, at each batch size B: env-steps/s (MJX jit+vmap vs C MuJoCo one scene at a time vs
`mujoco.rollout` over all CPU threads), scenes settled/s (gpp.sim.scenes.make_scenes with each backend) and
clouds rendered/s (the batched JAX sensor vs trimesh/embree ray casting, one scene at a time). Prints a
table and writes JSON.

    python eval/bench_sim.py --out bench_sim.json          # GPU: B = 1, 16, 256, 4096
    python eval/bench_sim.py --quick --out /tmp/bench.json # CPU smoke run (small B, few steps)
"""

from __future__ import annotations

import dataclasses
import json
import platform
import time
from pathlib import Path

import jax
import mujoco
import numpy as np

import gpp  # noqa: F401  (sets XLA flags before jax initialises)
from gpp.machine import cpu_model
from gpp.objects import sample_objects
from gpp.sensor import camera as C
from gpp.sim import physics as P
from gpp.sim import scenes as S
from gpp.sim import world as W


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("bench_sim.json")
    """JSON output file."""
    quick: bool = False
    """CPU smoke run: batches 1 and 16, 20 measured steps, MJX settling skipped."""
    task: str = "packing"
    """Scene layout."""
    split: str = "test1"
    """Object split the scene's objects are drawn from."""
    seed: int = 0
    collision_shape: str = "hull"
    """Collision geometry: hull (one simplified hull per object, the MJX fast path) or parts."""
    max_hull_vertices: int = 32
    """Vertices per collision hull."""
    iterations: int = 6
    """Solver iterations (Newton)."""
    steps: int = 200
    """Measured physics steps per scene (quick: 20)."""
    batches: tuple[int, ...] = ()
    """Batch sizes (default: 1 16 256, plus 4096 on a GPU; quick: 1 16)."""
    reference_cap: int = 32
    """At most this many scenes for the one-at-a-time references (their rate is per scene anyway)."""
    mjx_settle: bool | None = None
    """Measure MJX settling (default: only on a GPU)."""
    anchor: bool = False
    """The issue's anchor instead of the task scene: 6 convex 12-sided cylinders dropped into the packing box,
    every pair colliding (box walls included); env-steps/s only."""
    mjx_variants: tuple[str, ...] = ()
    """MJX settings to sweep at each batch after the main rows, each "v=16,i=4,l=6,p=-1,c=-1" (hull
    vertices, solver iterations, line-search iterations, max_geom_pairs, max_contact_points; the main
    contact cap is auto, `gpp.sim.world.auto_contact_cap`, and c=-1 keeps every contact slot; omitted keys
    keep the main settings): MJX env-steps/s only, with the final object positions' distance from the main
    settings' after the same steps from the same drop states, so a faster setting that changes the physics
    shows it."""


def _timed(fn, repeat: int = 1) -> float:
    """Best wall time [s] of fn() over `repeat` runs (fn must block until done)."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _drop_states(world: W.World, objects, batch: int, config: S.SceneConfig, seed: int) -> np.ndarray:
    states = []
    for index in range(batch):
        pending = S._Pending(
            index,
            seed,
            objects,
            world.fixtures,
            world,
            np.random.default_rng([seed, index]),
            np.zeros(0),
            np.zeros(0),
        )
        S._restart(pending, config)
        states.append(pending.qpos)
    return np.stack(states)


def _anchor_objects() -> tuple:
    """Six convex 12-sided cylinders (r 3 cm, h 8 cm): the issue's measured anchor scene."""
    import trimesh

    from gpp.objects.model import ObjectModel

    objects = []
    for index in range(6):
        mesh = trimesh.creation.cylinder(radius=0.03, height=0.08, sections=12)
        mesh.apply_translation([0.0, 0.0, 0.04])
        objects.append(ObjectModel(f"cylinder_{index}", "cylinder", mesh, convex_parts=(mesh,)))
    return tuple(objects)


def _anchor_states(world: W.World, batch: int, seed: int) -> np.ndarray:
    """Cylinders stacked at random x-y over the box floor, 1 cm apart, random orientations."""
    from scipy.spatial.transform import Rotation

    from gpp import frames

    rng = np.random.default_rng(seed)
    (cx, cy), (ix, iy, _), wall = frames.PACKING_BOX_XY, frames.PACKING_BOX_INTERIOR, frames.PACKING_BOX_WALL
    states = []
    for _ in range(batch):
        poses = np.tile(np.eye(4), (world.n_objects, 1, 1))
        for k in range(world.n_objects):
            poses[k, :3, :3] = Rotation.random(random_state=rng).as_matrix()
            poses[k, 0, 3] = cx + rng.uniform(-ix / 2 + 0.06, ix / 2 - 0.06)
            poses[k, 1, 3] = cy + rng.uniform(-iy / 2 + 0.06, iy / 2 - 0.06)
            poses[k, 2, 3] = frames.TABLE_Z + wall + 0.06 + 0.1 * k
        states.append(world.qpos_from_poses(poses))
    return np.stack(states)


def bench_steps(world: W.World, qpos: np.ndarray, steps: int, cap: int, on_gpu: bool, batch: int) -> dict:
    """env-steps/s of the three simulators from the same drop states (B, nq).

    The C references run at least 400 steps so that per-call set-up does not dominate their rate.
    """
    model, nv = world.model, world.model.nv
    qvel = np.zeros((batch, nv))
    row: dict = {"batch": batch}
    c_steps = max(steps, 400)
    # C MuJoCo, one scene at a time on one thread (rollout's C loop: no Python per step)
    n_single = min(batch, cap)
    single = P.PhysicsConfig("mujoco", n_threads=1)
    seconds = _timed(
        lambda: [
            P.simulate(model, qpos[i : i + 1], qvel[i : i + 1], c_steps, single) for i in range(n_single)
        ]
    )
    row["mujoco_one_scene"] = n_single * c_steps / seconds
    # mujoco.rollout over all CPU threads
    threads = P.cpu_threads()
    pooled = P.PhysicsConfig("mujoco", n_threads=threads)
    P.simulate(model, qpos[: min(batch, threads)], qvel[: min(batch, threads)], 2, pooled)  # start the pool
    row["rollout_threads"] = threads
    # rollout's rate is per scene-step once every thread has work: 32 scenes a thread measure it, so a
    # 4096-scene batch does not spend a minute on the reference
    n_pooled = min(batch, max(cap, 32 * threads))
    row["rollout_scenes"] = n_pooled
    row["rollout_all_threads"] = (
        n_pooled
        * c_steps
        / _timed(lambda: P.simulate(model, qpos[:n_pooled], qvel[:n_pooled], c_steps, pooled))
    )
    # MJX: compile once, then time
    mjx_config = P.PhysicsConfig("mjx")
    start = time.perf_counter()
    P.simulate(model, qpos, qvel, steps, mjx_config)
    row["mjx_compile_s"] = time.perf_counter() - start
    row["mjx"] = (
        batch * steps / _timed(lambda: P.simulate(model, qpos, qvel, steps, mjx_config), 2 if on_gpu else 1)
    )
    row["mjx_vs_one_scene"] = row["mjx"] / row["mujoco_one_scene"]
    row["mjx_vs_rollout"] = row["mjx"] / row["rollout_all_threads"]
    return row


VARIANT_KEYS = {
    "v": "max_hull_vertices",
    "i": "iterations",
    "l": "ls_iterations",
    "p": "max_geom_pairs",
    "c": "max_contact_points",
}


def parse_variant(text: str) -> dict[str, int]:
    """'v=8,i=4' -> {"max_hull_vertices": 8, "iterations": 4}; unknown keys or values raise ValueError."""
    fields = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        key, _, value = part.partition("=")
        if key not in VARIANT_KEYS or not value.lstrip("-").isdigit():
            raise ValueError(
                f"bad MJX variant part {part!r} in {text!r}: use k=int with k in {list(VARIANT_KEYS)}"
            )
        fields[VARIANT_KEYS[key]] = int(value)
    return fields


def _object_positions(world: W.World, qpos: np.ndarray) -> np.ndarray:
    """(B, n_objects, 3) free-joint positions of the objects."""
    return np.stack([qpos[:, a : a + 3] for a in world.object_qpos_adr], axis=1)


def bench_variants(
    world: W.World,
    objects,
    config: S.SceneConfig,
    variants,
    qpos: np.ndarray,
    steps: int,
    on_gpu: bool,
    main: dict,
) -> list[dict]:
    """MJX env-steps/s for each variant of the world settings, with what it does to the physics after the same
    steps from the same drop states: the fraction of scenes whose state went non-finite, the fastest object's
    speed at the end (m/s; near 0 once settled), and how far (mm) the objects end from where the main settings
    put them (median and 95th percentile; falling objects are chaotic, so any change moves some a lot). A
    "main, drops 1 um" row gives that chaos's floor: the main settings from drop positions moved by 1 um (a
    variant moving the objects about as much changes nothing but rounding).
    main: the main settings' `bench_steps` row (its MJX function is compiled)."""
    batch = len(qpos)
    mjx_config = P.PhysicsConfig("mjx")
    qvel = np.zeros((batch, world.model.nv))
    base_state = P.simulate(world.model, qpos, qvel, steps, mjx_config)
    base = _object_positions(world, base_state[0])
    base_finite = np.isfinite(base_state[0]).all(axis=1) & np.isfinite(base_state[1]).all(axis=1)
    nudged = qpos.copy()
    noise = np.random.default_rng(1).normal(0.0, 1e-6, (batch, len(world.object_qpos_adr), 3))
    for index, adr in enumerate(world.object_qpos_adr):
        nudged[:, adr : adr + 3] += noise[:, index]
    rows = []
    floor = "main, drops 1 um"
    for text in ("", floor, *variants):  # "": the main settings, measured by bench_steps
        fields = parse_variant("" if text == floor else text)
        world_config = dataclasses.replace(config.world_config(), **fields)
        row = {
            "batch": batch,
            "variant": text or "main",
            **{k: getattr(world_config, k) for k in VARIANT_KEYS.values()},
        }
        if text == floor:
            variant, final = world, P.simulate(world.model, nudged, qvel, steps, mjx_config)
            row["mjx_compile_s"], row["mjx"] = main["mjx_compile_s"], main["mjx"]
        elif text:
            variant = W.build_world(objects, world.fixtures, world_config)
            start = time.perf_counter()
            final = P.simulate(variant.model, qpos, qvel, steps, mjx_config)
            row["mjx_compile_s"] = time.perf_counter() - start
            repeats = 2 if on_gpu else 1
            row["mjx"] = (
                batch
                * steps
                / _timed(lambda m=variant.model: P.simulate(m, qpos, qvel, steps, mjx_config), repeats)
            )
        else:
            variant, final = world, base_state
            row["mjx_compile_s"], row["mjx"] = main["mjx_compile_s"], main["mjx"]
        row["vs_main"] = row["mjx"] / main["mjx"]
        finite = np.isfinite(final[0]).all(axis=1) & np.isfinite(final[1]).all(axis=1)
        row["nonfinite_scenes"] = float(1 - finite.mean())
        speeds = np.stack([final[1][:, a : a + 3] for a in variant.object_qvel_adr], axis=1)
        row["max_speed_m_s"] = (
            float(np.linalg.norm(speeds[finite], axis=-1).max()) if finite.any() else np.nan
        )
        # over the scenes finite in both runs (a scene that blew up in the main run has no reference poses)
        both = finite & base_finite
        moved = 1000 * np.linalg.norm(_object_positions(variant, final[0]) - base, axis=-1)[both]
        row["moved_median_mm"] = float(np.median(moved)) if moved.size else np.nan
        row["moved_p95_mm"] = float(np.percentile(moved, 95)) if moved.size else np.nan
        rows.append(row)
        print(_table("MJX variants", rows[-1:], list(rows[-1])), flush=True)
    return rows


def bench_settle(objects, args: Args, config: S.SceneConfig, batch: int, mjx: bool) -> tuple[dict, list]:
    row: dict = {"batch": batch}
    group = dataclasses.replace(config, scenes_per_object_set=batch)
    # the C reference settles at most 4 scenes a thread (its rate is per scene); the sensor tiles them
    n_c = min(batch, max(args.reference_cap, 4 * P.cpu_threads()))
    c_config = dataclasses.replace(group, physics=P.PhysicsConfig("mujoco"), scenes_per_object_set=n_c)
    start = time.perf_counter()
    scenes = S.make_scenes(args.task, list(objects), n_c, args.seed + 1, c_config)
    row["mujoco_rollout"] = n_c / (time.perf_counter() - start)
    row["mujoco_scenes"] = n_c
    if mjx:
        j_config = dataclasses.replace(group, physics=P.PhysicsConfig("mjx"))
        # the timed call repeats the compiling call's seed: a seed draws the scenes' object order, and each
        # order is its own MJX model (its own ~50 s compilation), so another seed would time a compilation.
        # The compiling call stops after its first chunk (one drop, no rest possible in one check): the
        # jitted rollout is cached by the model's structure, so the timed call reuses it without the compiling
        # call settling every scene too
        warm = dataclasses.replace(j_config, max_settle_s=j_config.chunk_s, max_attempts=1)
        try:
            S.make_scenes(args.task, list(objects), batch, args.seed + 2, warm)
        except S.SettleError:
            pass
        start = time.perf_counter()
        S.make_scenes(args.task, list(objects), batch, args.seed + 2, j_config)
        row["mjx"] = batch / (time.perf_counter() - start)
        row["mjx_vs_rollout"] = row["mjx"] / row["mujoco_rollout"]
    return row, scenes


def bench_sensor(scenes: list, batch: int, cap: int) -> dict:
    tiled = [scenes[i % len(scenes)] for i in range(batch)]
    tiled = [dataclasses.replace(s, seed=i) for i, s in enumerate(tiled)]
    row: dict = {"batch": batch}
    raster = C.CameraConfig(backend="jax")
    start = time.perf_counter()
    C.render_clouds(tiled, raster)
    row["jax_compile_s"] = time.perf_counter() - start
    row["jax_raster"] = batch / _timed(lambda: C.render_clouds(tiled, raster))
    n_ref = min(batch, cap)
    row["embree_one_scene"] = n_ref / _timed(lambda: C.reference_clouds(tiled[:n_ref]))
    row["jax_vs_embree"] = row["jax_raster"] / row["embree_one_scene"]
    if batch == 1:
        brute = C.CameraConfig(backend="jax", method="bruteforce")
        C.render_clouds(tiled, brute)
        row["jax_bruteforce"] = 1.0 / _timed(lambda: C.render_clouds(tiled, brute))
        row["raster_vs_bruteforce"] = row["jax_raster"] / row["jax_bruteforce"]
    return row


def _table(title: str, rows: list[dict], columns: list[str]) -> str:
    lines = [title, "  ".join(f"{c:>20}" for c in columns)]
    for row in rows:
        cells = []
        for c in columns:
            value = row.get(c, "")
            cells.append(f"{value:>20.4g}" if isinstance(value, float) else f"{value!s:>20}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def main(args: Args) -> None:
    on_gpu = jax.default_backend() in ("gpu", "cuda", "rocm")
    batches = args.batches or ((1, 16) if args.quick else ((1, 16, 256, 4096) if on_gpu else (1, 16, 256)))
    steps = 20 if args.quick and args.steps == 200 else args.steps
    mjx_settle = on_gpu if args.mjx_settle is None else args.mjx_settle
    layout = W.task_layout(args.task)
    source = {"bottle": "bottles", "block": "blocks"}.get(layout.object_kind, args.split)
    objects = tuple(
        sample_objects(source, layout.n_objects, np.random.default_rng(args.seed), seed=args.seed)
    )
    world_config = W.WorldConfig(
        collision_shape=args.collision_shape,
        max_hull_vertices=args.max_hull_vertices,
        iterations=args.iterations,
    )
    config = S.SceneConfig(world=world_config)
    fixtures = layout.sample_fixtures(np.random.default_rng(args.seed))
    if args.anchor:
        objects, fixtures = _anchor_objects(), W.packing_box_fixtures()
        config = dataclasses.replace(config, filter_far_fixtures=False)
    world = W.build_world(objects, fixtures, config.world_config())
    P.import_mjx()  # keeps its "Failed to import warp" banner off stdout
    from mujoco.mjx._src.collision_driver import geom_pairs  # pair count for the record

    setup = {
        "device": str(jax.devices()[0]),
        "jax_backend": jax.default_backend(),
        "cpu_threads": P.cpu_threads(),
        "platform": platform.platform(),
        "processor": cpu_model(),
        "mujoco": mujoco.__version__,
        "task": args.task,
        "objects": [o.name for o in objects],
        "collision_shape": args.collision_shape,
        "max_hull_vertices": args.max_hull_vertices,
        "iterations": args.iterations,
        "timestep": world_config.timestep,
        "ngeom": world.model.ngeom,
        "collision_pairs": sum(1 for _ in geom_pairs(world.model)),
        "mjx_contact_cap": W.contact_cap(world.model),
        "measured_steps": steps,
    }
    print(json.dumps(setup, indent=1))
    for text in args.mjx_variants:  # a typo fails here, not after the main rows
        parse_variant(text)
    step_rows, settle_rows, sensor_rows, variant_rows = [], [], [], []
    settled: list = []

    def write() -> None:  # after every batch, so a run cut short keeps the batches it finished
        result = {
            "setup": setup,
            "env_steps_per_s": step_rows,
            "scenes_settled_per_s": settle_rows,
            "clouds_rendered_per_s": sensor_rows,
            "mjx_variants": variant_rows,
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1))

    for batch in batches:
        if args.anchor:
            qpos = _anchor_states(world, batch, args.seed)
        else:
            qpos = _drop_states(world, objects, batch, config, args.seed)
        step_rows.append(bench_steps(world, qpos, steps, args.reference_cap, on_gpu, batch))
        print(_table("env-steps/s", step_rows[-1:], list(step_rows[-1])), flush=True)
        write()
        if args.mjx_variants:
            variant_rows += bench_variants(
                world, objects, config, args.mjx_variants, qpos, steps, on_gpu, step_rows[-1]
            )
            write()
        if args.anchor:
            continue
        row, scenes = bench_settle(objects, args, config, batch, mjx_settle)
        settle_rows.append(row)
        settled = scenes if len(scenes) > len(settled) else settled
        print(_table("scenes settled/s", settle_rows[-1:], list(settle_rows[-1])), flush=True)
        write()
        sensor_rows.append(bench_sensor(settled, batch, args.reference_cap))
        print(_table("clouds rendered/s", sensor_rows[-1:], list(sensor_rows[-1])), flush=True)
        write()
    print()
    print(_table("env-steps/s", step_rows, list(step_rows[0])))
    if variant_rows:
        print(_table("MJX variants", variant_rows, list(variant_rows[0])))
    if settle_rows:
        print(_table("scenes settled/s", settle_rows, list(settle_rows[-1])))
        print(_table("clouds rendered/s", sensor_rows, list(sensor_rows[0])))
    write()
    print(f"wrote {args.out}")


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
