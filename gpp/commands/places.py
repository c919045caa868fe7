"""Sample stable temporary placements of a mesh and judge each geometrically and with physics (JSON).

Writes {"places": [{"pose": 4x4 world-from-mesh with the table top at z = 0, "stable_geometric": bool,
"stable_physics": bool, "moved_m": float, "turned_deg": float}], ...}.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from gpp.errors import GppError


@dataclasses.dataclass(frozen=True)
class Args:
    mesh: Path
    """Mesh file (OBJ, STL or PLY, metres); it is moved to the model frame (bottom centre at the origin)."""
    n: int = 50
    """Number of placements to sample."""
    seed: int = 0
    """Seed of the sampler."""
    out: Path = Path("places.json")
    """Output JSON file."""
    backend: str = "auto"
    """Physics backend of the physics judge: auto, mjx or mujoco."""
    png: bool = False
    """Also draw the placed clouds to OUT with suffix .png."""
    score: tuple[str, ...] = ()
    """Extra per-place scores: sp (the shipped SP place network's probability, field "sp")."""


def run(args: Args) -> int:
    if args.n <= 0:
        raise GppError(f"--n must be positive, got {args.n}")
    if any(name != "sp" for name in args.score):
        from gpp.errors import unknown_name

        raise unknown_name("score", next(n for n in args.score if n != "sp"), ["sp"])
    from gpp.geometry.mesh_io import load_mesh_arg
    from gpp.geometry.physics_stability import PhysicsStabilityConfig, judge_placements_physics
    from gpp.geometry.placements import is_stable_geometric, sample_temporary_places, support_facets
    from gpp.sensor.ground_truth import ground_truth_cloud
    from gpp.sim.physics import PhysicsConfig

    start = time.perf_counter()
    config = PhysicsStabilityConfig(physics=PhysicsConfig(backend=args.backend))
    obj = load_mesh_arg(args.mesh)
    points, _ = ground_truth_cloud(obj)
    facets = support_facets(points)
    places = sample_temporary_places(points, args.n, args.seed, xy=(0.0, 0.0), table_z=0.0, facets=facets)
    poses = places.placed_from_cloud
    geometric = [is_stable_geometric(points @ pose[:3, :3].T + pose[:3, 3], 0.0) for pose in poses]
    judged = judge_placements_physics([obj], [poses], table_z=0.0, config=config)[0] if len(poses) else None
    records = [
        {
            "pose": pose.tolist(),
            "stable_geometric": bool(geometric[i]),
            "stable_physics": bool(judged.stable[i]),
            "moved_m": float(judged.translation[i]),
            "turned_deg": float(np.degrees(judged.rotation[i])),
        }
        for i, pose in enumerate(poses)
    ]
    if "sp" in args.score:
        from gpp.perception.success import score_cloud_places

        for place, p_sp in zip(records, score_cloud_places(points, poses, seed=args.seed), strict=True):
            place["sp"] = float(p_sp)
    record = {
        "mesh": str(args.mesh),
        "seed": args.seed,
        "frame": "world-from-mesh, table top at z = 0, mesh model frame (bottom centre at the origin)",
        "support_facets": int(len(facets.normals)),
        "places": records,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    n_geo = sum(r["stable_geometric"] for r in records)
    n_phys = sum(r["stable_physics"] for r in records)
    print(
        f"{len(records)} placements on {len(facets.normals)} support facets: {n_geo} geometrically stable, "
        f"{n_phys} stable in physics, {time.perf_counter() - start:.1f} s -> {args.out}"
    )
    if args.png:
        from gpp.geometry.drawing import draw_places

        path = args.out.with_suffix(".png")
        draw_places(points, poses, [r["stable_physics"] for r in records], path)
        print(f"picture -> {path}")
    return 0
