"""Why bottles end up not upright on their coaster: the bottles task puts a bottle down by the axis and bottom
that `gpp.tasks.bottles.bottle_axis` finds on its planning cloud (principal axis, bottom = the end with the
larger cross-section). This measures that estimate against the truth on the start scenes of seeded bottles
episodes, before anything is executed:

    python eval/bottle_axes.py --episodes 25 --perception full --out runs/bottle_axes_full.json
    python eval/bottle_axes.py --episodes 25 --perception full --end-fraction 0 --out runs/axes_ref.json

Per bottle: the angle between the estimated and the true axis (bottom to top; above 90 deg = the ends are
swapped, the bottle would be put down on its neck), and where the true bottom would land if the upright goal
made from the estimate were executed exactly (the goal's rigid motion applied to the true bottle): its tilt
and its horizontal and vertical offset from the coaster centre. "Would pass the judge" applies the task
judge's criteria (tilt <= 20 deg, within the coaster radius, bottom within 2 cm of the coaster top) to that
landing, so the rest of the failures of an episode run come from execution (grasp slip, toppling at release).
Prints a table and writes JSON.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("bottle_axes.json")
    """Output JSON file."""
    episodes: int = 25
    """Scenes (the episodes' seeds 0..episodes-1 of run seed `seed`)."""
    perception: str = "full"
    """Perception mode whose planning clouds are measured (gt, gt-seg, full, gt-seg-no-comp)."""
    split: str = "test1"
    seed: int = 0
    end_fraction: float | None = None
    """`BottlesConfig.end_fraction` (None: the task's; 0: the reference code's 5 mm slabs)."""


def landed_pose(axis, bottom, true_pose, target):
    """(4, 4) world pose of the true bottle (model frame: origin at its bottom, z up its axis) after the
    upright goal made from the estimate (axis, bottom) onto `target` is executed exactly."""
    from gpp.tasks.bottles import upright_displacement

    return upright_displacement(axis, bottom, target, 0.0) @ true_pose


def landing(axis, bottom, true_pose, target):
    """Where the true bottle ends when the upright goal made from (axis, bottom) is executed exactly:
    (tilt [deg], horizontal offset [m], vertical offset [m]) of its true bottom from `target`."""
    return offsets(landed_pose(axis, bottom, true_pose, target), target)


def offsets(placed, target):
    """(tilt [deg], horizontal offset [m], vertical offset [m]) of a bottle's pose (4, 4) from `target`."""
    import numpy as np

    from gpp.tasks.bottles import tilt_deg

    offset = placed[:3, 3] - target
    return float(tilt_deg(placed[:3, 2])), float(np.linalg.norm(offset[:2])), float(offset[2])


def main(args: Args) -> None:
    import numpy as np
    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    import gpp  # noqa: F401  (XLA flags before jax initialises)
    from gpp.evaluation.episodes import EpisodeConfig, perceive_start, start_scene_runner
    from gpp.tasks.bottles import Coaster, bottle_axis, coasters_from_fixtures, default_config, is_on_coaster
    from gpp.transforms import np_apply

    task_config = default_config()
    if args.end_fraction is not None:
        task_config = dataclasses.replace(task_config, end_fraction=args.end_fraction)
    config = EpisodeConfig(
        task="bottles", perception=args.perception, split=args.split, motion_planning=False
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    runner = start_scene_runner(config, args.seed, args.out.with_suffix(".unused.jsonl"))
    rows = []
    for index in track(range(args.episodes), description="bottle axes"):
        ep, cycle = perceive_start(runner, index)
        centres, radii = coasters_from_fixtures(ep.scene.fixtures)
        target, radius = centres[0], float(radii[0])
        coaster = Coaster(top_centre=target, radius=radius)
        poses = ep.poses()
        for k, obj in enumerate(cycle.objects):
            j = cycle.gt_ids[k]
            if j < 0:
                continue
            true_axis = poses[j][:3, 2]
            for source, cloud in (
                ("planning cloud", np.asarray(obj.cloud, np.float64)),
                ("true surface", np_apply(poses[j], ep.gt_points[j])),
            ):
                axis, bottom = bottle_axis(cloud, task_config)
                angle = float(np.degrees(np.arccos(np.clip(axis @ true_axis, -1.0, 1.0))))
                placed = landed_pose(axis, bottom, poses[j], target)
                tilt, horizontal, vertical = offsets(placed, target)
                passes = is_on_coaster(placed[:3, 2], placed[:3, 3], coaster, task_config)  # the judge's test
                rows.append(
                    {
                        "episode": index,
                        "bottle": int(j),
                        "source": source,
                        "axis_error_deg": round(angle, 2),
                        "ends_swapped": angle > 90.0,
                        "landing_tilt_deg": round(tilt, 2),
                        "landing_horizontal_m": round(horizontal, 4),
                        "landing_vertical_m": round(vertical, 4),
                        "coaster_radius_m": round(radius, 4),
                        "would_pass_judge": bool(passes),
                    }
                )
    summary = {}
    for source in ("planning cloud", "true surface"):
        part = [r for r in rows if r["source"] == source]
        if not part:
            continue
        error = np.array([r["axis_error_deg"] for r in part])
        line_error = np.minimum(error, 180.0 - error)  # the axis as a line, whichever end is the bottom
        kept = [r for r in part if not r["ends_swapped"]]
        summary[source] = {
            "bottles": len(part),
            "ends_swapped": float(np.mean([r["ends_swapped"] for r in part])),
            "axis_error_deg_median": float(np.median(line_error)),
            "axis_error_deg_over_20": float(np.mean(line_error > 20.0)),
            "landing_horizontal_mm_median": 1e3 * float(np.median([r["landing_horizontal_m"] for r in kept]))
            if kept
            else None,
            "landing_vertical_mm_median": 1e3 * float(np.median([r["landing_vertical_m"] for r in kept]))
            if kept
            else None,
            "would_pass_judge": float(np.mean([r["would_pass_judge"] for r in part])),
        }
    table = Table(title=f"bottle axes, {args.perception} perception, {args.episodes} scenes")
    columns = (
        "axis from",
        "bottles",
        "ends swapped",
        "axis error (median deg)",
        "axis error > 20 deg",
        "landing offset xy (median mm)",
        "landing offset z (median mm)",
        "would pass the judge",
    )
    for column in columns:
        table.add_column(column, justify="right")
    for source, s in summary.items():
        table.add_row(
            source,
            str(s["bottles"]),
            f"{s['ends_swapped']:.2f}",
            f"{s['axis_error_deg_median']:.1f}",
            f"{s['axis_error_deg_over_20']:.2f}",
            "-" if s["landing_horizontal_mm_median"] is None else f"{s['landing_horizontal_mm_median']:.1f}",
            "-" if s["landing_vertical_mm_median"] is None else f"{s['landing_vertical_mm_median']:.1f}",
            f"{s['would_pass_judge']:.2f}",
        )
    Console(width=200).print(table)
    record = {
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(args).items()},
        "summary": summary,
        "bottles": rows,
    }
    args.out.write_text(json.dumps(record, indent=1))
    print(f"-> {args.out}")


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
