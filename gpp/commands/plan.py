"""Plan a regrasp sequence moving one mesh from a start pose to a goal pose (Algorithm 1, JSON + PNG).

Example: gpp plan --mesh box.obj --start "0.39 0 -0.08 1 0 0 0" --goal "-0.39 0 -0.045 0.7071 0.7071 0 0"
--cost step --seed 0 --out plan.json --png. Poses are world_from_obj of the mesh's model frame (bottom
centre at the origin), world = UR5 base frame, table top at z = -0.08 m. Perception is ground truth (the
mesh's full ground-truth cloud, uncertainty 1). Writes {"found", "steps": [{"kind": "grasp"|"place",
"pose": 4x4 world_from_hand, "q": [6]}], "cost", "planning_time_s"} (+ "reason" when no plan is found).
"""

from __future__ import annotations

import dataclasses
import json
import re
import time
from pathlib import Path

import numpy as np

from gpp.errors import GppError

BELOW_TABLE_TOLERANCE = 0.002  # m, how far a start/goal placement may push the object into the table


@dataclasses.dataclass(frozen=True)
class Args:
    mesh: Path
    """Mesh file (OBJ, STL or PLY, metres); it is moved to the model frame (bottom centre at the origin)."""
    start: str
    """Start pose "x y z qw qx qy qz" of the model frame in the world [m]."""
    goal: str
    """Goal pose "x y z qw qx qy qz" of the model frame in the world [m]."""
    cost: str = "step"
    """Regrasp cost preset: none, step, gq, mc, mc+gq, cu, sp (the shipped success networks, --sp-weights)."""
    seed: int = 0
    """Seed of the grasp/place samplers and the MC shape samples."""
    out: Path = Path("plan.json")
    """Output JSON file."""
    png: bool = False
    """Also draw the regrasp sequence to OUT with suffix .png."""
    iterations: int = 20
    """Sampling iterations N (reference: 20 packing/canonical, 30 bottles/blocks)."""
    grasps: int = 500
    """Grasps sampled per iteration (reference: 500; 100 bottles/blocks)."""
    places: int = 3
    """Temporary places sampled per iteration (reference: 3; 1 bottles/blocks)."""
    points: int = 0
    """Use this many ground-truth points (seeded subsample); 0 = the full ground-truth cloud."""
    motion: bool = True
    """Motion-plan every segment of the plan (OMPL); --no-motion skips it."""
    packing_box: bool = False
    """The packing task's box is in the scene (collision checks include it)."""
    sp_weights: str = "default"
    """The sp cost's networks: a shipped weight set (default, narrow, narrow_hm, narrow_free) or a folder of
    one's own (as `gpp eval --sp-weights`)."""
    sp_dtype: str = "auto"
    """Compute dtype of the sp cost's networks: auto (bfloat16 on a CPU with bfloat16 units, else float32),
    float32 or bfloat16."""


def parse_pose(text: str, name: str) -> np.ndarray:
    """ "x y z qw qx qy qz" (spaces or commas) -> (4, 4) world_from_obj; malformed input -> GppError."""
    fields = [f for f in re.split(r"[\s,]+", text.strip()) if f]
    try:
        values = [float(f) for f in fields]
    except ValueError as error:
        raise GppError(f"--{name} must be 7 numbers 'x y z qw qx qy qz', got {text!r}") from error
    from gpp.transforms import np_pose_from_xyz_quat

    try:
        return np_pose_from_xyz_quat(values)
    except ValueError as error:
        raise GppError(f"--{name}: {error}") from error


def run(args: Args) -> int:
    if args.iterations < 1 or args.grasps < 1 or args.places < 0 or args.points < 0:
        raise GppError("--iterations and --grasps must be >= 1, --places and --points >= 0")
    start_pose = parse_pose(args.start, "start")
    goal_pose = parse_pose(args.goal, "goal")
    from gpp.costs.presets import get_preset

    preset = get_preset(args.cost)  # unknown names -> GppError listing the valid ones
    sp = None
    if preset.needs_sp:  # a missing weights file, unknown set or dtype -> GppError naming the choices
        from gpp.perception.success import sp_models

        sp = sp_models(compute_dtype=args.sp_dtype, weights=args.sp_weights)

    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    from gpp.frames import TABLE_Z
    from gpp.geometry.mesh_io import load_mesh_arg
    from gpp.planning.components import ComponentOptions, default_components
    from gpp.planning.regrasp import ObjectToPlan, PlannerConfig, RegraspPlan, plan_regrasp
    from gpp.sensor.ground_truth import ground_truth_cloud
    from gpp.transforms import np_apply

    began = time.perf_counter()
    obj = load_mesh_arg(args.mesh)
    points, normals = ground_truth_cloud(obj)
    if args.points and args.points < len(points):
        keep = np.sort(np.random.default_rng(args.seed).choice(len(points), args.points, replace=False))
        points, normals = points[keep], normals[keep]
    world_points = np_apply(start_pose, points.astype(np.float64))
    world_normals = normals.astype(np.float64) @ start_pose[:3, :3].T
    target = ObjectToPlan(world_points, world_normals, np.ones(len(points)), world_from_obj=start_pose)
    config = PlannerConfig(
        iterations=args.iterations,
        grasps_per_iteration=args.grasps,
        temporary_places_per_iteration=args.places,
        motion_planning=args.motion,
    )
    reason = None
    for name, pose in (("start", start_pose), ("goal", goal_pose)):
        lowest = float(np_apply(pose, points.astype(np.float64))[:, 2].min())
        if lowest < TABLE_Z - BELOW_TABLE_TOLERANCE:
            reason = f"no plan: the {name} placement puts the object {TABLE_Z - lowest:.3f} m into the table"
            break
    if reason is not None:
        plan = None
    else:
        components = default_components(
            preset, ComponentOptions(motion_planning=args.motion, packing_box=args.packing_box), sp=sp
        )
        columns = [TextColumn("regrasp planning"), BarColumn(), TextColumn("{task.completed}/{task.total}")]
        with Progress(*columns, TimeElapsedColumn(), TimeRemainingColumn(), transient=True) as progress:
            task = progress.add_task("plan", total=args.iterations)
            plan = plan_regrasp(
                [target],
                [(goal_pose, 0.0, 0)],
                np.zeros((0, 3)),
                components,
                config,
                key=args.seed,
                progress=lambda i, n: progress.update(task, completed=i),
            )
        reason = plan.reason
    elapsed = time.perf_counter() - began
    record = plan_record(plan, reason, elapsed)
    record.update(mesh=str(args.mesh), cost_preset=preset.name, seed=args.seed, start=start_pose.tolist())
    record["goal"] = goal_pose.tolist()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    if args.png:
        from gpp.planning.draw import draw_plan

        shown = (
            plan if plan is not None else RegraspPlan(False, reason, (), float("inf"), {}, None, None, None)
        )
        draw_plan(shown, points, args.out.with_suffix(".png"))
    if record["found"]:
        print(
            f"plan found: {len(record['steps'])} steps, cost {record['cost']:.4f}, "
            f"{elapsed:.1f} s -> {args.out}"
        )
    else:
        print(f"no plan found ({reason}), {elapsed:.1f} s -> {args.out}")
    return 0


def plan_record(plan, reason: str | None, planning_time_s: float) -> dict:
    """The JSON record of `gpp plan`: found, steps [{kind, pose, q, placement}], cost, planning_time_s."""
    if plan is None or not plan.found:
        record = {
            "found": False,
            "reason": reason,
            "steps": [],
            "cost": None,
            "planning_time_s": planning_time_s,
        }
        if plan is not None:
            record["diagnostics"] = plan.to_json()["diagnostics"]
        return record
    full = plan.to_json()
    return {
        "found": True,
        "steps": [
            {k: step[k] for k in ("kind", "pose", "q", "placement", "object_pose", "path")}
            for step in full["steps"]
        ],
        "cost": float(plan.cost),
        "cost_terms": full["cost_terms"],
        "planning_time_s": planning_time_s,
        "diagnostics": full["diagnostics"],
    }
