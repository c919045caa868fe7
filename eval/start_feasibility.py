"""Why plans are not found at the start placement: for the perceived objects of seeded canonical scenes,
sample grasps as the planner does and count which feasibility check rejects each at the object's current
pose, with three obstacle sets: everything the planner uses (the scene's fixtures and the other objects'
planning clouds), the fixtures alone, and the fixtures plus the other objects' true surfaces.

    python eval/start_feasibility.py --split test2 --episodes 6 --perception gt-seg --out runs/start_feas.json
    python eval/start_feasibility.py --split test2 --episodes 6 --perception gt --out runs/start_feas_gt.json

Prints a table (objects with at least one feasible grasp, and each check's count) and writes JSON.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path = Path("start_feasibility.json")
    """Output JSON file."""
    split: str = "test2"
    """Object split of the canonical scenes."""
    episodes: int = 6
    """Scenes (the episodes' seeds 0..episodes-1 of run seed `seed`)."""
    perception: str = "gt-seg"
    """Perception mode whose planning clouds are checked (gt, gt-seg, full, gt-seg-no-comp)."""
    grasps: int = 100
    """Grasps sampled per object, with the planner's sampler."""
    seed: int = 0


OBSTACLE_SETS = ("planner", "fixtures", "true neighbours")


def main(args: Args) -> None:
    import jax
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    import gpp  # noqa: F401  (XLA flags before jax initialises)
    from gpp.evaluation.episodes import EpisodeConfig, _components, perceive_start, start_scene_runner
    from gpp.planning.regrasp import _obstacles_for
    from gpp.robot.collision import make_obstacles
    from gpp.robot.feasibility import Infeasible, feasibility_matrix_detailed
    from gpp.robot.kinematics import HOME_Q
    from gpp.transforms import np_apply

    config = EpisodeConfig(
        task="canonical", perception=args.perception, split=args.split, motion_planning=False
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    runner = start_scene_runner(config, args.seed, args.out.with_suffix(".unused.jsonl"))
    sample_grasps = _components(config, None).sample_grasps
    counts = {name: Counter() for name in OBSTACLE_SETS}
    with_feasible = dict.fromkeys(OBSTACLE_SETS, 0)
    n_objects = 0
    for index in range(args.episodes):
        ep, cycle = perceive_start(runner, index)
        truth = [np_apply(pose, pts) for pose, pts in zip(ep.poses(), ep.gt_points, strict=True)]
        for k, obj in enumerate(cycle.objects):
            n_objects += 1
            hands, ok = sample_grasps(jax.random.key(1000 * index + k), obj.in_object_frame(), args.grasps)
            hands = np.asarray(hands)[np.asarray(ok)]
            if not len(hands):
                continue
            neighbours = [truth[j] for i, j in enumerate(cycle.gt_ids) if i != k and j >= 0]
            obstacle_sets = {
                "planner": _obstacles_for(cycle.objects, k, cycle.obstacles, True),
                "fixtures": cycle.obstacles,
                "true neighbours": np.concatenate([cycle.obstacles, *neighbours]),
            }
            for name, points in obstacle_sets.items():
                _, _, reasons = feasibility_matrix_detailed(
                    hands.astype(np.float32),
                    np.eye(4, dtype=np.float32)[None],
                    make_obstacles([points]),
                    HOME_Q,
                    config=runner.collision,
                )
                reasons = np.asarray(reasons).reshape(-1)
                counts[name].update(Infeasible(int(r)).name.lower() for r in reasons)
                with_feasible[name] += int((reasons == 0).any())
    table = Table(
        title=f"start-placement feasibility, canonical {args.split}, {args.perception}, {n_objects} objects"
    )
    checks = [c.name.lower() for c in Infeasible]
    for column in ("obstacles", "objects with a feasible grasp", *checks):
        table.add_column(column, justify="right")
    for name in OBSTACLE_SETS:
        table.add_row(name, f"{with_feasible[name]}/{n_objects}", *(str(counts[name][c]) for c in checks))
    Console(width=200).print(table)
    record = {
        "args": {k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(args).items()},
        "objects": n_objects,
        "objects_with_a_feasible_grasp": with_feasible,
        "checks": {name: dict(counts[name]) for name in OBSTACLE_SETS},
    }
    args.out.write_text(json.dumps(record, indent=1))
    print(f"-> {args.out}")


if __name__ == "__main__":
    from gpp.errors import run_script

    raise SystemExit(run_script(main, Args))
