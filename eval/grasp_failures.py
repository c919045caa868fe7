"""Why grasps chosen on perceived clouds fail on the true shape: sample grasps the way the regrasp planner
does on several cloud variants of the same seeded scenes and judge every one against the ground truth.

For each canonical scene (the episodes' seeds), each object with ground-truth segmentation, and each cloud
variant (the raw learned completion as the episodes used it, the completion fused with the observation,
the observed points alone, the ground truth, and oracle-repaired completions that isolate one error each),
grasps are drawn with `gpp.geometry.grasps.sample_grasps` (the planner's sampler config), kept if feasible
for the UR5 at the object's current pose (`gpp.planning.components.RobotFeasibility`, the other objects'
clouds as obstacles), and judged with the simulator's grasp judge (`gpp.geometry.judges`, arm check off).
Each failure is attributed to the first reason in the judge's order; "first direct" is the planner's
choice with the step cost (the first sampled grasp feasible at the start and at the goal), one per object.
Cloud geometry against the truth is reported beside it (within beta, normal errors, centroid offset).

    python eval/grasp_failures.py --episodes 8 --grasps 200 --out runs/grasp_failures
    python eval/grasp_failures.py --variants completion,fused --episodes 4 --out /tmp/gf

Writes OUT/grasp_failures.json (per object and variant, plus totals) and OUT/grasp_failures.png.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

VARIANTS = (
    "completion",  # the learned completion, k-NN PCA normals away from the centroid (episodes before the fix)
    "completion-visibility",  # the learned completion, the reference code's visibility-oriented normals
    "fused",  # fuse_observation with visibility normals: the episodes' gt-seg / full cloud after the fix
    "carved",  # the completion without the points in seen-empty space, nothing added
    "observed",  # the observed points only, the sensor's normals (gt-seg-no-comp)
    "observed-pca",  # the observed points only, normals estimated as the fusion does
    "oracle-normals",  # completion points, each with the normal of its nearest true point
    "oracle-shift",  # the completion translated so that its centroid is the true centroid
    "gt",  # the ground-truth cloud (gt perception)
)
REASONS = (
    "success",
    "objects in hand != 1",
    "hand hits own object (finger)",
    "hand hits own object (palm)",
    "hand hits other object",
    "hand hits table/fixture",
    "not antipodal",
)


@dataclasses.dataclass(frozen=True)
class Args:
    """Grasp failure analysis on canonical scenes with ground-truth segmentation."""

    out: str = "runs/grasp_failures"  # output folder
    episodes: int = 6  # scenes: episode indices 0..episodes-1 of a run seeded `seed`
    seed: int = 0  # the episodes' run seed (the scenes of `gpp eval --seed`)
    split: str = "test1"
    grasps: int = 200  # grasps sampled per object and variant
    variants: str = ",".join(VARIANTS)  # comma-separated subset of the variants
    beta: float = 0.006  # m, "within beta" of the cloud geometry table (canonical beta)
    collision_margin: float = (
        0.0025  # m, the sampler's hand boxes grown by this (0: voxel centroids as points)
    )


# ------------------------------------------------------------------------------------------- variants


def _completion_variants(names, obj, truth_points, truth_normals, fused_inputs, rng_seed):
    """{variant: (points (N,3), normals (N,3), observed (N,) bool: the row is a sensed point)} world [m]."""
    from gpp.evaluation.episodes import _completion_normals
    from gpp.geometry.normals import visibility_normals
    from gpp.perception.pipeline import fuse_observation, in_seen_free_space, observed_normals

    depth, world_from_camera, camera, sensor_normals, n_points = fused_inputs
    completed = np.asarray(obj.completion_points, np.float64)
    none = np.zeros(len(completed), bool)
    out = {}
    for name in names:
        rng = np.random.default_rng([rng_seed, VARIANTS.index(name)])
        if name == "completion":
            out[name] = (completed, _completion_normals(completed), none)
        elif name == "completion-visibility":
            out[name] = (completed, visibility_normals(completed), none)
        elif name == "fused":
            cloud = fuse_observation(
                obj, visibility_normals(completed), depth, world_from_camera, camera, n_points, rng
            )
            out[name] = (cloud.points, cloud.normals, cloud.observed)
        elif name == "carved":
            keep = completed[~in_seen_free_space(completed, depth, world_from_camera, camera)]
            rows = np.sort(rng.choice(len(keep), n_points, replace=len(keep) < n_points))
            out[name] = (keep[rows], _completion_normals(keep[rows]), np.zeros(n_points, bool))
        elif name in ("observed", "observed-pca"):
            sensed = np.asarray(obj.segment_points, np.float64)
            rows = np.sort(rng.choice(len(sensed), n_points, replace=len(sensed) < n_points))
            if name == "observed":
                normals = sensor_normals[rows]
            else:
                normals = observed_normals(sensed, world_from_camera[:3, 3])[rows]
            out[name] = (sensed[rows], normals, np.ones(n_points, bool))
        elif name == "oracle-normals":
            _, nearest = cKDTree(truth_points).query(completed)
            out[name] = (completed, truth_normals[nearest], none)
        elif name == "oracle-shift":
            shifted = completed + (truth_points.mean(axis=0) - completed.mean(axis=0))
            out[name] = (shifted, _completion_normals(shifted), none)
        elif name == "gt":
            rows = np.sort(rng.choice(len(truth_points), n_points, replace=len(truth_points) < n_points))
            out[name] = (truth_points[rows], truth_normals[rows], np.zeros(n_points, bool))
    return out


def _geometry(points, normals, truth_points, truth_normals, beta):
    """Cloud vs truth: within beta, normal angle to the nearest true point's normal, centroid offset."""
    distance, nearest = cKDTree(truth_points).query(points)
    cosine = np.sum(normals * truth_normals[nearest], axis=1)
    offset = points.mean(axis=0) - truth_points.mean(axis=0)
    return {
        "within_beta": float(np.mean(distance <= beta)),
        "mean_distance_mm": float(1000 * distance.mean()),
        "normal_error_deg_median": float(np.degrees(np.median(np.arccos(np.clip(np.abs(cosine), 0, 1))))),
        "normals_flipped": float(np.mean(cosine < 0)),
        "centroid_offset_mm": (1000 * offset).round(2).tolist(),
    }


# ---------------------------------------------------------------------------------------------- judge


@jax.jit
def _collision_parts(points, mask, poses, target):
    """(G,) own-finger, own-palm, other-object hits of the hand boxes against the ground-truth clouds."""
    from gpp.geometry.antipodal import hand_columns
    from gpp.geometry.gripper import DEFAULT_GRIPPER

    boxes = DEFAULT_GRIPPER.collision_boxes()

    def box_hits(pose, cloud, valid):
        x, y, z = hand_columns(pose, cloud)
        hits = []
        for lo, hi in boxes:
            inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2])
            hits.append(jnp.any(inside & valid))
        return jnp.stack(hits)  # left finger, right finger, palm

    def one(pose):
        hits = jax.vmap(lambda c, m: box_hits(pose, c, m))(points, mask)  # (O, 3)
        own = hits[target]
        others = jnp.any(jnp.any(hits, axis=1) & (jnp.arange(points.shape[0]) != target))
        return own[0] | own[1], own[2], others

    return jax.vmap(one)(poses)


def _judge(clouds, fixture_points, hands, target, antipodal_config):
    """Judge (G, 4, 4) grasps; returns (G,) reason index into REASONS (first failing in judge order)."""
    from gpp import frames
    from gpp.geometry.cloud import pad_cloud
    from gpp.geometry.judges import _judge_batch

    size = int(np.ceil(max(len(p) for p, _ in clouds) / 1024) * 1024)
    padded = [pad_cloud(np.asarray(p, np.float32), size, np.asarray(n, np.float32)) for p, n in clouds]
    points = np.stack([p for p, _, _ in padded])
    mask = np.stack([m for _, m, _ in padded])
    normals = np.stack([n for _, _, n in padded])
    fixtures = np.asarray(fixture_points, np.float32).reshape(-1, 3)
    obstacle_points, obstacle_mask = pad_cloud(fixtures, max(512, int(np.ceil(len(fixtures) / 512)) * 512))
    poses = np.asarray(hands, np.float32)
    judged = jax.tree.map(
        np.asarray,
        _judge_batch(
            points,
            normals,
            mask,
            obstacle_points,
            obstacle_mask,
            poses,
            np.ones(len(poses), bool),
            float(frames.TABLE_Z),
            antipodal_config,
        ),
    )
    finger, palm, others = map(np.asarray, _collision_parts(points, mask, poses, target))
    reason = np.full(len(poses), REASONS.index("not antipodal"))
    reason[judged.hand_collision & ~finger & ~palm & ~others] = REASONS.index("hand hits table/fixture")
    reason[judged.hand_collision & others] = REASONS.index("hand hits other object")
    reason[judged.hand_collision & palm] = REASONS.index("hand hits own object (palm)")
    reason[judged.hand_collision & finger] = REASONS.index("hand hits own object (finger)")
    reason[judged.objects_in_hand != 1] = REASONS.index("objects in hand != 1")
    reason[judged.success] = REASONS.index("success")
    return reason, judged


# ------------------------------------------------------------------------------------------------ run


def analyse(args: Args) -> dict:
    """Run the analysis; returns the JSON-ready results."""
    from rich.progress import Progress

    from gpp.errors import GppError
    from gpp.evaluation.episodes import EpisodeConfig, _Cycle, start_scene_runner
    from gpp.geometry.grasps import GraspSamplerConfig, sample_grasps
    from gpp.perception.pipeline import depth_image, perceive
    from gpp.planning.components import RobotFeasibility
    from gpp.planning.regrasp import ObjectToPlan, _obstacles_for
    from gpp.sensor.camera import camera_views, render_clouds

    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    bad = [v for v in names if v not in VARIANTS]
    if bad or not names:
        raise GppError(f"unknown variant(s) {bad}; valid: {', '.join(VARIANTS)}")
    config = EpisodeConfig(task="canonical", perception="gt_seg", split=args.split, motion_planning=False)
    runner = start_scene_runner(config, args.seed, Path(args.out) / "unused.jsonl")
    sampler = GraspSamplerConfig(
        antipodal=runner.cost_config.antipodal, collision_margin=args.collision_margin
    )
    feasibility = RobotFeasibility(collision=runner.collision)
    world_from_camera = camera_views("canonical", runner.camera)[0].world_from_camera
    objects_out = []
    with Progress() as progress:
        bar = progress.add_task("scenes", total=args.episodes)
        for index in range(args.episodes):
            ep = runner._start(index)
            poses = ep.poses()
            truth = [
                (pts @ pose[:3, :3].T + pose[:3, 3], nrm @ pose[:3, :3].T)
                for pose, pts, nrm in zip(poses, ep.gt_points, ep.gt_normals, strict=True)
            ]
            cloud = render_clouds([ep.current_scene()], runner.camera)[0]
            first = cloud.view == 0
            fixture_points = cloud.points[cloud.ids < 0]
            depth = depth_image(cloud.points[first], world_from_camera, runner.camera)
            perceived = perceive(
                cloud.points[first],
                runner.completer,
                None,
                cloud.ids[first],
                config.min_segment_points,
                seed=index,
            )
            sensor_normals = {
                obj.gt_id: cloud.normals[first][cloud.ids[first] == obj.gt_id] for obj in perceived
            }
            clouds_by_variant = {}
            for obj in perceived:
                truth_points, truth_normals = truth[obj.gt_id]
                inputs = (
                    depth,
                    world_from_camera,
                    runner.camera,
                    sensor_normals[obj.gt_id],
                    config.cloud_points,
                )
                clouds_by_variant[obj.gt_id] = _completion_variants(
                    names, obj, truth_points, truth_normals, inputs, [ep.seed, obj.gt_id]
                )
            for name in names:
                planned = [
                    ObjectToPlan(*clouds_by_variant[o.gt_id][name], np.ones(config.cloud_points))
                    for o in perceived
                ]
                cycle = _Cycle(planned, [o.gt_id for o in perceived], fixture_points, fixture_points)
                runner._arrange([ep], [cycle])
                for k, obj in enumerate(perceived):
                    points, normals, observed = clouds_by_variant[obj.gt_id][name]
                    rng = np.random.default_rng([ep.seed, obj.gt_id, 11])
                    samples = sample_grasps(points, normals, args.grasps, rng, sampler)
                    found = samples.world_from_hand
                    sensed_contacts = (
                        observed[samples.contacts].sum(axis=1) if len(found) else np.zeros(0, int)
                    )
                    hands = np.tile(np.eye(4), (args.grasps, 1, 1))
                    hands[: len(found)] = found
                    goals = [g.world_from_obj for g in cycle.goals if g.object_index == k][:1]
                    columns = np.stack([np.eye(4), *goals]) if goals else np.eye(4)[None]
                    obstacles = _obstacles_for(planned, k, fixture_points, True)
                    feasible = np.asarray(feasibility(hands, columns, obstacles)[0])[: len(found)]
                    start_ok = feasible[:, 0]
                    direct = start_ok & feasible[:, -1] if goals else np.zeros(len(found), bool)
                    reason, _ = _judge(truth, fixture_points, hands, obj.gt_id, runner.judge_antipodal)
                    reason = reason[: len(found)]
                    first_direct = int(reason[np.argmax(direct)]) if direct.any() else None
                    objects_out.append(
                        {
                            "episode": index,
                            "object": ep.scene.objects[obj.gt_id].name,
                            "variant": name,
                            "observed_points": len(obj.segment_points),
                            "sampled": len(found),
                            "feasible_start": int(start_ok.sum()),
                            "feasible_direct": int(direct.sum()),
                            "reasons_start": np.bincount(reason[start_ok], minlength=len(REASONS)).tolist(),
                            "reasons_direct": np.bincount(reason[direct], minlength=len(REASONS)).tolist(),
                            "first_direct": first_direct,
                            # start-feasible grasps by how many of their extreme contacts are sensed
                            "sensed_contacts_start": np.bincount(
                                sensed_contacts[start_ok], minlength=3
                            ).tolist(),
                            "sensed_contacts_success": np.bincount(
                                sensed_contacts[start_ok & (reason == 0)], minlength=3
                            ).tolist(),
                            "geometry": _geometry(points, normals, *truth[obj.gt_id], args.beta),
                        }
                    )
            progress.advance(bar)
    return {
        "args": dataclasses.asdict(args),
        "reasons": list(REASONS),
        "objects": objects_out,
        "totals": totals(objects_out, names),
    }


def totals(rows: list[dict], names: list[str]) -> dict:
    """Per variant: pooled reason fractions of start-feasible grasps, per-object mean success, the first
    direct grasp's success over objects, and mean geometry."""
    out = {}
    for name in names:
        mine = [r for r in rows if r["variant"] == name]
        pooled = np.sum([r["reasons_start"] for r in mine], axis=0) if mine else np.zeros(len(REASONS))
        per_object = [r["reasons_start"][0] / r["feasible_start"] for r in mine if r["feasible_start"]]
        first = [r["first_direct"] for r in mine if r["first_direct"] is not None]
        geometry = {
            key: float(np.mean([r["geometry"][key] for r in mine]))
            for key in ("within_beta", "mean_distance_mm", "normal_error_deg_median", "normals_flipped")
        }
        geometry["centroid_offset_mm"] = np.mean(
            [r["geometry"]["centroid_offset_mm"] for r in mine], 0
        ).tolist()
        sensed = np.sum([r["sensed_contacts_start"] for r in mine], axis=0) if mine else np.zeros(3)
        sensed_ok = np.sum([r["sensed_contacts_success"] for r in mine], axis=0) if mine else np.zeros(3)
        out[name] = {
            "sensed_contacts": {
                "grasps": np.asarray(sensed).tolist(),
                "successes": np.asarray(sensed_ok).tolist(),
            },
            "objects": len(mine),
            "sampled": int(sum(r["sampled"] for r in mine)),
            "feasible_start": int(pooled.sum()),
            "reason_fractions": (pooled / max(pooled.sum(), 1)).round(4).tolist(),
            "success_per_object": float(np.mean(per_object)) if per_object else None,
            "objects_with_direct_grasp": len(first),
            "first_direct_success": float(np.mean([f == 0 for f in first])) if first else None,
            "geometry": geometry,
        }
    return out


SHORT = ("success", "count!=1", "finger", "palm", "other obj", "table", "not antip")


def format_table(result: dict) -> str:
    """The totals as a plain-text table: reason fractions of start-feasible grasps, per-object success, the
    first direct grasp's success (objects with one), cloud geometry vs the truth."""
    head = f"{'variant':<22}{'obj':>4}{'feas':>6}" + "".join(f"{c:>10}" for c in SHORT)
    head += f"{'succ/obj':>10}{'1st direct':>13}{'in beta':>9}{'n err':>7}{'flip':>7}"
    lines = [
        "start-feasible sampled grasps judged on the ground truth: fraction by first failing test",
        head,
    ]
    for name, t in result["totals"].items():
        g = t["geometry"]
        per_object = "-" if t["success_per_object"] is None else f"{t['success_per_object']:.3f}"
        first = "-" if t["first_direct_success"] is None else f"{t['first_direct_success']:.2f}"
        first += f" ({t['objects_with_direct_grasp']})"
        row = f"{name:<22}{t['objects']:>4}{t['feasible_start']:>6}"
        row += "".join(f"{f:>10.3f}" for f in t["reason_fractions"])
        row += f"{per_object:>10}{first:>13}{g['within_beta']:>9.3f}{g['normal_error_deg_median']:>7.1f}"
        row += f"{g['normals_flipped']:>7.3f}"
        lines.append(row)
    lines.append("by sensed extreme contacts (0 / 1 / 2 of the pair are sensed points): successes / grasps")
    for name, t in result["totals"].items():
        pairs = zip(t["sensed_contacts"]["successes"], t["sensed_contacts"]["grasps"], strict=True)
        lines.append(f"{name:<22}" + "".join(f"{int(s):>8d} / {int(g):<6d}" for s, g in pairs))
    return "\n".join(lines)


def _plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(result["totals"])
    fractions = np.array([result["totals"][n]["reason_fractions"] for n in names])
    fig, ax = plt.subplots(figsize=(11, 0.5 * len(names) + 2))
    left = np.zeros(len(names))
    colours = plt.cm.tab10(np.arange(len(REASONS)))
    for k, reason in enumerate(REASONS):
        ax.barh(names, fractions[:, k], left=left, color=colours[k], label=reason)
        left += fractions[:, k]
    ax.invert_yaxis()
    ax.set_xlabel("fraction of start-feasible sampled grasps (ground-truth judge, first failing test)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Grasps sampled on each cloud variant, canonical scenes, gt segmentation")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(args: Args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    result = analyse(args)
    result["seconds"] = time.perf_counter() - start
    (out / "grasp_failures.json").write_text(json.dumps(result, indent=1))
    _plot(result, out / "grasp_failures.png")
    print(format_table(result))
    print(f"wrote {out / 'grasp_failures.json'} and {out / 'grasp_failures.png'} ({result['seconds']:.0f} s)")
    return 0


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
