"""Regrasp-planning time per object for the seven costs, jitted batched scorer vs the NumPy reference
loops of `gpp.costs.reference` inside the same planner (the logic of eval/bench_planner.py).

The object is a generated instance whose ground-truth cloud (1024 points) stands in for a completed cloud,
with seeded synthetic per-point uncertainties; it starts in the workspace and goes to the canonical task's
goal (model-frame identity at gpp.frames.CANONICAL_GOAL_XY on the table).

The "sp" cost runs with the shipped success networks (`gpp.perception.success.sp_models`, what
`gpp eval --cost sp` uses) or with cheap stand-in predictors (`standin_sp`); its reference scorer is a loop
that encodes each grasp and place with NumPy and scores it alone (`np_network_sp`, one batch-1 network call
each) or the stand-ins' NumPy loop.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gpp.costs.mc import MCConfig
from gpp.costs.presets import preset_names
from gpp.costs.scoring import DEFAULT_COSTS, CostConfig
from gpp.costs.sp import SPModels
from gpp.errors import GppError, unknown_name
from gpp.frames import CANONICAL_GOAL_XY, TABLE_Z
from gpp.geometry.grasps import DEFAULT_GRASP_SAMPLER, GraspSamplerConfig, rejection_counts
from gpp.planning.astar import RegraspGraph, heuristic_table, masked_min_reference
from gpp.planning.components import ComponentOptions, default_components
from gpp.planning.regrasp import (
    Components,
    ObjectToPlan,
    PlannerConfig,
    RegraspPlan,
    plan_regrasp,
    score_row_buckets,
)
from gpp.transforms import np_apply, np_pose

SP_WEIGHT = 10.0  # stand-in SP predictors' sharpness


def standin_sp() -> SPModels:
    """Stand-in success predictors (until issue 7's trained networks): sigmoids of simple features of the
    paper's encodings (grasp: spread of the closing-region points across the fingers; place: mean height)."""
    return SPModels(
        lambda w, x: jax.nn.sigmoid(w * jnp.mean(x[..., 1] ** 2, axis=-1) * 100.0),
        SP_WEIGHT,
        lambda w, x: jax.nn.sigmoid(-w * jnp.mean(x[..., 2], axis=-1)),
        SP_WEIGHT,
    )


def _np_grasp_rows(
    points: np.ndarray, pose: np.ndarray, half: np.ndarray, certainty: np.ndarray | None = None
) -> np.ndarray:
    """(128, 3) a grasp's closing-region points in the hand frame: index order, repeated to 128 rows, or the
    even subset of rank floor(k * n / 128) when n > 128 are inside (zeros when the region is empty); with
    certainty (N,), a 4th column of the points' certainties: NumPy reference of gpp.costs.sp.grasp_input."""
    local = (points - pose[:3, 3]) @ pose[:3, :3]
    if certainty is not None:
        local = np.concatenate([local, np.asarray(certainty)[:, None]], axis=1)
    inside = local[np.all(np.abs(local[:, :3]) <= half, axis=1)]
    n = len(inside)
    if n == 0:
        return np.zeros((128, local.shape[1]))
    k = np.arange(128)
    return inside[k * n // 128 if n > 128 else k % n]


def _np_placed(points: np.ndarray, pose: np.ndarray, certainty: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) the cloud at a placement with its bottom centre at the origin (with certainty (N,): a 4th
    column of the points' certainties): NumPy reference of gpp.costs.sp.place_input."""
    placed = points @ pose[:3, :3].T + pose[:3, 3]
    placed = placed - [
        0.5 * (placed[:, 0].min() + placed[:, 0].max()),
        0.5 * (placed[:, 1].min() + placed[:, 1].max()),
        placed[:, 2].min(),
    ]
    return placed if certainty is None else np.concatenate([placed, np.asarray(certainty)[:, None]], axis=1)


def np_standin_sp(
    points: np.ndarray, poses: np.ndarray, placements: np.ndarray, half_extents: tuple[float, float, float]
) -> tuple[np.ndarray, np.ndarray]:
    """NumPy loop reference of `standin_sp` (grasp and place probabilities)."""
    half = np.asarray(half_extents)
    grasp = [
        1.0 / (1.0 + np.exp(-SP_WEIGHT * np.mean(_np_grasp_rows(points, pose, half)[:, 1] ** 2) * 100.0))
        for pose in poses
    ]
    place = [1.0 / (1.0 + np.exp(SP_WEIGHT * np.mean(_np_placed(points, pose)[:, 2]))) for pose in placements]
    return np.array(grasp), np.array(place)


def benchmark_object(category: str, index: int, seed: int, n_points: int = 1024) -> ObjectToPlan:
    """A generated object's ground-truth cloud as a completed cloud with synthetic uncertainties, resting
    upright in the workspace with a seeded yaw."""
    from gpp.objects.generators import generate
    from gpp.sensor.ground_truth import ground_truth_cloud

    obj = generate(category, index, seed)
    points, normals = ground_truth_cloud(obj)
    rng = np.random.default_rng([seed, index])
    keep = rng.choice(len(points), n_points, replace=len(points) < n_points)
    yaw = rng.uniform(0.0, 2.0 * np.pi)
    c, s = np.cos(yaw), np.sin(yaw)
    start = np_pose(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([0.39, 0.0, TABLE_Z]))
    completion = rng.beta(5.0, 1.5, n_points)  # mostly confident, a tail of doubtful points
    segmentation = np.clip(rng.beta(8.0, 1.2, n_points), 0.5, 1.0)
    return ObjectToPlan(
        np_apply(start, points[keep].astype(np.float64)),
        normals[keep].astype(np.float64) @ start[:3, :3].T,
        completion,
        segmentation,
        world_from_obj=start,
    )


def canonical_goal() -> np.ndarray:
    """(4, 4) the canonical task's goal: model-frame identity resting on the table at CANONICAL_GOAL_XY."""
    return np_pose(np.eye(3), np.array([*CANONICAL_GOAL_XY, TABLE_Z]))


def np_network_sp(
    models: SPModels,
    points: np.ndarray,
    poses: np.ndarray,
    placements: np.ndarray,
    half_extents: tuple[float, float, float],
    certainty: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Plain reference of the SP networks: each grasp's closing-region points (hand frame, `_np_grasp_rows`)
    and each place's cloud (bottom centre at the origin) encoded with NumPy, with the points' certainty (N,)
    as a 4th column for a predictor that reads it, and scored by its own batch-1 call of the jitted
    predictor. Returns grasp and place probabilities."""
    grasp_fn, place_fn = jax.jit(models.grasp), jax.jit(models.place)
    half = np.asarray(half_extents)
    grasp_column = certainty if models.grasp_certainty else None
    place_column = certainty if models.place_certainty else None
    grasp = [
        float(
            grasp_fn(
                models.grasp_params, _np_grasp_rows(points, pose, half, grasp_column)[None].astype(np.float32)
            )[0]
        )
        for pose in poses
    ]
    place = [
        float(
            place_fn(models.place_params, _np_placed(points, pose, place_column)[None].astype(np.float32))[0]
        )
        for pose in placements
    ]
    return np.array(grasp), np.array(place)


class _ReferenceSP:
    """Reference scorer for "sp": a NumPy-encoding loop over the grasps and places (the shipped networks
    scored one at a time, or the stand-ins' formulas), -0.5 log p per occurrence."""

    def __init__(self, cost_config: CostConfig, models: SPModels | None = None) -> None:
        self.config = cost_config
        self.models = models

    def __call__(self, key: Any, cloud: Any, obj_from_hand: np.ndarray, world_from_obj: np.ndarray):
        half = self.config.antipodal.half_extents
        points = cloud.points.astype(np.float64)
        if self.models is None:
            g, p = np_standin_sp(points, obj_from_hand, world_from_obj, half)
        else:
            certainty = np.asarray(cloud.uncertainty, np.float64)
            g, p = np_network_sp(self.models, points, obj_from_hand, world_from_obj, half, certainty)
        floor = self.config.probability_floor
        return -0.5 * np.log(np.clip(g, floor, 1.0)), -0.5 * np.log(np.clip(p, floor, 1.0))


def sp_for_benchmark(name: str, compute_dtype: str = "float32") -> SPModels | None:
    """The predictors of the "sp" row: "shipped" -> the trained networks under assets/weights (the default
    weight set), another name of SP_WEIGHT_SETS -> that shipped set, a folder of one's own (as `gpp
    eval --sp-weights DIR`: `gpp.perception.success.sp_weight_paths`), all computing in compute_dtype
    (GppError naming the missing file); "standin" -> None (`standin_sp`)."""
    from gpp.perception.success import SP_WEIGHT_SETS, sp_models

    # "shipped" names the default set; the other shipped sets go by their own names
    names = ("shipped", *(s for s in SP_WEIGHT_SETS if s != "default"), "standin")
    if name not in names and not Path(name).is_dir():
        raise unknown_name("SP predictor set", name, names + ("a folder of SP networks",))
    if name == "standin":
        return None
    weights = {"shipped": "default"}.get(name, name)
    try:
        return sp_models(compute_dtype=compute_dtype, weights=weights)
    except GppError as error:
        raise GppError(
            f"{error} (restore assets/weights, or time the stand-in predictors: --sp standin)"
        ) from error


def components_for(
    cost: str,
    reference: bool,
    mc_samples: int,
    motion: bool,
    sp: SPModels | None = None,
    grasp_sampler: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
) -> Components:
    """Real components for one cost; `reference` scores with the NumPy loops. sp: the "sp" cost's
    predictors (None: `standin_sp`); grasp_sampler: the sampler's config (e.g. the host pair pre-filter)."""
    cost_config = dataclasses.replace(DEFAULT_COSTS, mc=MCConfig(n_samples=mc_samples))
    options = ComponentOptions(
        cost_config=cost_config,
        grasp_sampler=grasp_sampler,
        reference_costs=reference,
        motion_planning=motion,
    )
    models = (sp or standin_sp()) if cost == "sp" else None
    components = default_components(cost, options, sp=models)
    if reference and cost == "sp":
        components = dataclasses.replace(components, score=_ReferenceSP(cost_config, sp))
    return components


def _row(plan: RegraspPlan) -> dict[str, Any]:
    d = plan.diagnostics
    return {
        "found": plan.found,
        "steps": plan.n_steps,
        "plan_cost": float(plan.cost) if plan.found else None,
        "iterations": d.iterations[0] if d.iterations else 0,
        "time_s": d.total_time_s,
        "per_iteration_s": d.total_time_s / max(1, d.iterations[0] if d.iterations else 1),
        "sampling_s": d.sampling_time_s,
        "scoring_s": d.scoring_time_s,
        "feasibility_s": d.feasibility_time_s,
        "host_s": d.host_time_s,
        "motion_s": d.motion_time_s,
        "entries_checked": d.entries_checked,
    }


def run_benchmark(
    objects: list[ObjectToPlan],
    config: PlannerConfig,
    mc_samples: int = 50,
    costs: list[str] | None = None,
    reference: bool = True,
    motion: bool = False,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    sp: SPModels | None = None,
    on_row: Callable[[list[dict[str, Any]]], None] | None = None,
    grasp_sampler: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
) -> list[dict[str, Any]]:
    """For each cost: plan every object with the jitted scorer (after one warm-up plan that compiles) and,
    if `reference`, with the NumPy reference scorer on the same seeds. One row per cost with per-object
    results, medians and the reference/jitted time ratio. sp: the "sp" cost's predictors (None: the
    stand-ins). on_row: called with the rows so far after each cost (e.g. to write them as they come).
    grasp_sampler: the grasp sampler's config of both planners."""
    goal = canonical_goal()
    rows = []
    for cost in costs or preset_names():
        if progress is not None:
            progress(cost)
        fast = components_for(cost, False, mc_samples, motion, sp, grasp_sampler)
        start = time.perf_counter()
        plan_regrasp([objects[0]], [(goal, 0.0, 0)], np.zeros((0, 3)), fast, config, key=seed + 10_000)
        warm_score_shapes(fast, objects[0], config)
        compile_s = time.perf_counter() - start
        jitted = [
            _row(plan_regrasp([o], [(goal, 0.0, 0)], np.zeros((0, 3)), fast, config, key=seed + i))
            for i, o in enumerate(objects)
        ]
        row: dict[str, Any] = {
            "cost": cost,
            "first_call_s": compile_s,
            "jitted": jitted,
            "median_s": float(np.median([r["time_s"] for r in jitted])),
            "per_iteration_median_s": float(np.median([r["per_iteration_s"] for r in jitted])),
        }
        if reference:
            slow = components_for(cost, True, mc_samples, motion, sp, grasp_sampler)
            ref = [
                _row(plan_regrasp([o], [(goal, 0.0, 0)], np.zeros((0, 3)), slow, config, key=seed + i))
                for i, o in enumerate(objects)
            ]
            row["reference"] = ref
            row["reference_median_s"] = float(np.median([r["time_s"] for r in ref]))
            row["reference_scoring_s"] = float(np.median([r["scoring_s"] for r in ref]))
            row["reference_per_iteration_median_s"] = float(np.median([r["per_iteration_s"] for r in ref]))
            row["ratio"] = row["reference_median_s"] / max(row["median_s"], 1e-12)
            # early stopping can end the two runs at different iterations: compare per iteration too
            row["per_iteration_ratio"] = row["reference_per_iteration_median_s"] / max(
                row["per_iteration_median_s"], 1e-12
            )
            row["scoring_ratio"] = row["reference_scoring_s"] / max(
                float(np.median([r["scoring_s"] for r in jitted])), 1e-12
            )
            row["same_plan_costs"] = all(
                a["found"] == b["found"] and (not a["found"] or abs(a["plan_cost"] - b["plan_cost"]) < 1e-3)
                for a, b in zip(jitted, ref, strict=True)
            )
        rows.append(row)
        if on_row is not None:
            on_row(rows)
    return rows


def warm_score_shapes(components: Components, obj: ObjectToPlan, config: PlannerConfig) -> None:
    """Compile the scorer for every row count the planner may call it with (`score_row_buckets`), so that
    an object whose iterations hit a shape the warm-up plan did not meet does not time a compilation."""
    cloud = obj.in_object_frame()
    places = np.tile(np.eye(4), (config.temporary_places_per_iteration, 1, 1))
    for size in score_row_buckets(config.grasps_per_iteration):
        hands = np.tile(np.eye(4), (size, 1, 1))
        jax.block_until_ready(components.score(jax.random.key(0), cloud, hands, places))


def planner_like_graph(
    rng: np.random.Generator, n_grasps: int, filled: int, density: float, n_temporary: int = 60
) -> RegraspGraph:
    """A regrasp graph shaped like the planner's optimistic graphs at the reference sizes: `n_temporary`
    temporary columns of which only the first `filled` were sampled so far (the rest all False), one goal,
    `density` True entries elsewhere, 5 % of the grasps feasible nowhere, grasp costs with ties."""
    feasible = rng.random((n_grasps, 1 + n_temporary + 1)) < density
    feasible[:, 1 + filled : 1 + n_temporary] = False
    feasible[rng.random(n_grasps) < 0.05] = False
    return RegraspGraph(
        feasible=feasible,
        grasp_cost=rng.choice([0.0, 0.5, 1.0, 2.0], n_grasps) + rng.uniform(0.0, 1e-3, n_grasps),
        place_cost=rng.uniform(0.0, 1.0, 2 + n_temporary),
        goal_cost=np.array([0.0]),
        step_cost=1e-3,
        n_temporary=n_temporary,
    )


# iterations 1, 10 and 19 of the car's mc+gq plan (500 grasps and 3 places per iteration; densities of the
# optimistic graph measured in the fourteenth session), and the mug's sparser graphs
HEURISTIC_CASES = ((500, 3, 0.08), (5000, 30, 0.47), (9500, 57, 0.90), (9000, 57, 0.14))


def heuristic_timing(repeats: int = 20, seed: int = 0) -> list[dict[str, Any]]:
    """A*'s relaxed heuristic table (`heuristic_table`) with the early-exit `masked_min` beside the same
    table with the plain `masked_min_reference`, on `planner_like_graph`s of `HEURISTIC_CASES`: per case
    the median seconds of each over `repeats` interleaved runs, the ratio, and whether the tables agree."""
    rng = np.random.default_rng(seed)
    rows = []
    for n_grasps, filled, density in HEURISTIC_CASES:
        graph = planner_like_graph(rng, n_grasps, filled, density)
        fast_s, plain_s = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            fast = heuristic_table(graph)
            fast_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            plain = heuristic_table(graph, minimum=masked_min_reference)
            plain_s.append(time.perf_counter() - start)
        same = all(np.array_equal(fast.holding[d], plain.holding[d]) for d in fast.holding) and all(
            np.array_equal(fast.empty[d], plain.empty[d]) for d in fast.empty
        )
        rows.append(
            {
                "grasps": n_grasps,
                "columns": int(graph.feasible.shape[1]),
                "density": float(graph.feasible.mean()),
                "fast_s": float(np.median(fast_s)),
                "reference_s": float(np.median(plain_s)),
                "ratio": float(np.median(plain_s) / max(np.median(fast_s), 1e-12)),
                "same": bool(same),
            }
        )
    return rows


def profile_plan(
    obj: ObjectToPlan,
    cost: str,
    config: PlannerConfig,
    mc_samples: int = 50,
    seed: int = 0,
    sp: SPModels | None = None,
    top: int = 40,
    grasp_sampler: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
) -> str:
    """cProfile of one plan of `obj` with `cost` (after a warm-up plan that compiles), the draws made on the
    calling thread (`pipeline` off, so the profile sees the sampler too): the `top` calls by cumulative
    time, then the `top // 2` by own time, as text, headed by the plan's diagnostics. For finding where an
    accelerator's per-iteration time goes (the host NumPy, the waits on the device, the search)."""
    import cProfile
    import io
    import pstats

    components = components_for(cost, False, mc_samples, False, sp, grasp_sampler)
    config = dataclasses.replace(config, pipeline=False)
    goal = canonical_goal()
    plan_regrasp([obj], [(goal, 0.0, 0)], np.zeros((0, 3)), components, config, key=seed + 10_000)
    profiler = cProfile.Profile()
    profiler.enable()
    plan = plan_regrasp([obj], [(goal, 0.0, 0)], np.zeros((0, 3)), components, config, key=seed)
    profiler.disable()
    text = io.StringIO()
    stats = pstats.Stats(profiler, stream=text)
    stats.sort_stats("cumulative").print_stats(top)
    # and by own time: what the host itself spends (NumPy, Python), apart from the calls it waits in
    stats.sort_stats("tottime").print_stats(top // 2)
    return f"cost {cost}: {plan.diagnostics}\n{text.getvalue()}"


def sampler_rejections(
    objects: list[ObjectToPlan], names: list[str], n_candidates: int = 8192, seed: int = 0
) -> list[dict[str, Any]]:
    """Per object: `gpp.geometry.grasps.rejection_counts` of the default sampler on its object-frame cloud,
    on all antipodal pairs and on the pairs left after dropping the blocked ones (what the sampler draws
    from), `n_candidates` candidates each."""
    rows = []
    for name, obj in zip(names, objects, strict=True):
        cloud = obj.in_object_frame()
        extent = cloud.points.max(axis=0) - cloud.points.min(axis=0)
        for prune in (False, True):
            counts = rejection_counts(
                cloud.points, cloud.normals, n_candidates, seed, DEFAULT_GRASP_SAMPLER, prune=prune
            )
            rows.append({"object": name, "extent_m": extent.tolist(), "pruned": prune, **counts})
    return rows
