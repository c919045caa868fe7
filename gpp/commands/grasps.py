"""Sample antipodal grasps on a mesh's ground-truth cloud and write them as JSON (optionally a PNG).

Writes {"grasps": [{"pose": 4x4 mesh-frame hand pose (hand y = closing direction, z = -approach),
"antipodal": bool (re-checked on the ground-truth cloud), "gq": float (Eq. 8 probability)}], ...}.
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
    n: int = 500
    """Number of grasps to sample."""
    seed: int = 0
    """Seed of the sampler."""
    out: Path = Path("grasps.json")
    """Output JSON file."""
    png: bool = False
    """Also draw the cloud with the grasps to OUT with suffix .png."""
    cone_half_angle_deg: float = 12.0
    """Friction cone half-angle [deg] (12 reference, 5 for blocks)."""
    score: tuple[str, ...] = ()
    """Extra per-grasp scores: sp (the shipped SP grasp network's probability, field "sp")."""
    raw: bool = False
    """Keep the sampler's candidates that fail the antipodal re-check too (their "antipodal" false)."""


def run(args: Args) -> int:
    if args.n <= 0:
        raise GppError(f"--n must be positive, got {args.n}")
    if not 0.0 <= args.cone_half_angle_deg < 90.0:
        raise GppError(f"--cone-half-angle-deg must be in [0, 90), got {args.cone_half_angle_deg}")
    if any(name != "sp" for name in args.score):
        from gpp.errors import unknown_name

        raise unknown_name("score", next(n for n in args.score if n != "sp"), ["sp"])
    import jax

    from gpp.costs.gq import GQConfig, gq_probability
    from gpp.geometry.antipodal import AntipodalConfig, antipodal_batch
    from gpp.geometry.cloud import pad_cloud
    from gpp.geometry.grasps import GraspSamplerConfig, sample_grasps
    from gpp.geometry.mesh_io import load_mesh_arg
    from gpp.sensor.ground_truth import ground_truth_cloud

    start = time.perf_counter()
    obj = load_mesh_arg(args.mesh)
    points, normals = ground_truth_cloud(obj)
    antipodal = AntipodalConfig(cone_half_angle_deg=args.cone_half_angle_deg)
    samples = sample_grasps(points, normals, args.n, args.seed, GraspSamplerConfig(antipodal=antipodal))
    poses = samples.world_from_hand
    if args.raw:  # the candidates before the re-check (gpp.perception.success.raw_grasp_candidates)
        from gpp.perception.success import raw_grasp_candidates

        poses = raw_grasp_candidates(points, normals, args.n, args.seed)
    if len(poses):
        p, mask, nrm = pad_cloud(points, len(points), normals)
        result = jax.jit(lambda x: antipodal_batch(p, nrm, mask, x, antipodal))(poses.astype(np.float32))
        gq = np.asarray(gq_probability(result, GQConfig(cone_half_angle_deg=args.cone_half_angle_deg)))
        flags = np.asarray(result.antipodal)
    else:
        gq, flags = np.zeros(0), np.zeros(0, bool)
    grasps = [
        {"pose": pose.tolist(), "antipodal": bool(a), "gq": float(g)}
        for pose, a, g in zip(poses, flags, gq, strict=True)
    ]
    if "sp" in args.score:
        from gpp.perception.success import score_cloud_grasps

        for grasp, p_sp in zip(grasps, score_cloud_grasps(points, poses, seed=args.seed), strict=True):
            grasp["sp"] = float(p_sp)
    record = {
        "mesh": str(args.mesh),
        "seed": args.seed,
        "frame": "mesh model frame, bottom centre at the origin, metres",
        "cloud_points": int(len(points)),
        "candidates_tested": int(samples.candidates_tested),
        "grasps": grasps,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1))
    mean_gq = float(gq.mean()) if len(gq) else 0.0
    print(
        f"{len(grasps)} grasps ({int(flags.sum())} antipodal, mean GQ {mean_gq:.3f}) "
        f"on {len(points)} ground-truth points, {samples.candidates_tested} candidates, "
        f"{time.perf_counter() - start:.1f} s -> {args.out}"
    )
    if len(grasps) < args.n:
        print(f"note: the cloud admitted only {len(grasps)} of {args.n} grasps")
    if args.png:
        from gpp.geometry.drawing import draw_grasps

        path = args.out.with_suffix(".png")
        draw_grasps(points, poses, gq, path)
        print(f"picture -> {path}")
    return 0
