"""Convex decompositions for MJX collision: the generator's own parts, or CoACD cached on disk by mesh hash.

MJX collides convex meshes only, so every object becomes a few convex hulls of <= 64 vertices each; the sensor
and the judges keep using the full mesh. CoACD takes seconds per object (DESIGN.md: 8.6 s for a 1,300-face
mug), so its results are cached as .npz (no pickle) under $GPP_CACHE/hulls or ~/.cache/gpp/hulls.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from gpp.objects.hulls import hull_mesh, simplify_hull_points
from gpp.objects.model import ObjectModel

CACHE_FORMAT = 1  # bump when the stored layout or the algorithm changes


@dataclasses.dataclass(frozen=True)
class DecompositionConfig:
    """CoACD settings (CoACD's own defaults unless noted)."""

    threshold: float = 0.05  # concavity threshold; CoACD default
    max_convex_hull: int = 16  # cap on the number of parts (MJX cost grows with geom pairs); ours
    preprocess_resolution: int = 50  # CoACD default
    resolution: int = 2000  # CoACD default
    mcts_iterations: int = 150  # CoACD default
    seed: int = 0

    def key(self) -> str:
        return (
            f"t{self.threshold:g}_h{self.max_convex_hull}_p{self.preprocess_resolution}_r{self.resolution}"
            f"_m{self.mcts_iterations}_s{self.seed}"
        )


def default_cache_dir() -> Path:
    """$GPP_CACHE/hulls if GPP_CACHE is set, else ~/.cache/gpp/hulls."""
    root = os.environ.get("GPP_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "gpp") / "hulls"


def _simplified(parts: list[np.ndarray], max_vertices: int) -> tuple[trimesh.Trimesh, ...]:
    out = []
    for points in parts:
        points = np.asarray(points, dtype=np.float64)
        if len(points) < 4 or np.linalg.matrix_rank(points - points.mean(axis=0), tol=1e-9) < 3:
            continue  # degenerate (flat) hull: contributes no volume
        out.append(hull_mesh(simplify_hull_points(points, max_vertices)))
    return tuple(out)


def _save(path: Path, parts: tuple[trimesh.Trimesh, ...]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    vertices = np.concatenate([p.vertices for p in parts]).astype(np.float64)
    counts = np.array([len(p.vertices) for p in parts], dtype=np.int64)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
    np.savez(tmp, vertices=vertices, counts=counts, format=np.int64(CACHE_FORMAT))
    os.replace(tmp, path)


def _load(path: Path) -> list[np.ndarray] | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            if int(data["format"]) != CACHE_FORMAT:
                return None
            return np.split(data["vertices"], np.cumsum(data["counts"])[:-1])
    except (OSError, KeyError, ValueError):
        return None


def coacd_parts(
    mesh: trimesh.Trimesh, config: DecompositionConfig = DecompositionConfig()
) -> list[np.ndarray]:
    """Run CoACD on a mesh; returns the vertex sets (M_k, 3) of its convex parts, not yet simplified."""
    import coacd

    coacd.set_log_level("error")
    result = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)),
        threshold=config.threshold,
        max_convex_hull=config.max_convex_hull,
        preprocess_resolution=config.preprocess_resolution,
        resolution=config.resolution,
        mcts_iterations=config.mcts_iterations,
        seed=config.seed,
    )
    return [np.asarray(vertices, dtype=np.float64) for vertices, _faces in result]


def merge_parts(parts: list[np.ndarray] | tuple[np.ndarray, ...], max_parts: int) -> list[np.ndarray]:
    """Greedily merge convex parts (vertex sets (M_k, 3)) until at most max_parts remain.

    Each step merges the pair whose joint hull adds the least volume over the two hulls (so neighbours merge
    first and cavities fill last). The union only grows: every merged hull contains both pieces.
    """
    if max_parts < 1:
        raise ValueError(f"max_parts must be >= 1, got {max_parts}")
    pieces = [np.asarray(p, dtype=np.float64)[ConvexHull(p).vertices] for p in parts]
    if len(pieces) <= max_parts:
        return pieces
    volumes = [ConvexHull(p).volume for p in pieces]

    def cost(i: int, j: int) -> tuple[float, np.ndarray]:
        joined = ConvexHull(np.concatenate([pieces[i], pieces[j]]))
        return joined.volume - volumes[i] - volumes[j], joined.points[joined.vertices]

    costs = {(i, j): cost(i, j) for i in range(len(pieces)) for j in range(i + 1, len(pieces))}
    alive = set(range(len(pieces)))
    while len(alive) > max_parts:
        (i, j), (_, merged) = min(costs.items(), key=lambda item: item[1][0])
        alive.discard(j)
        pieces[i], volumes[i] = merged, ConvexHull(merged).volume
        costs = {key: value for key, value in costs.items() if i not in key and j not in key}
        for k in alive - {i}:
            costs[(min(i, k), max(i, k))] = cost(min(i, k), max(i, k))
    return [pieces[k] for k in sorted(alive)]


def convex_parts(
    obj: ObjectModel,
    max_vertices: int = 64,
    cache_dir: str | Path | None = None,
    config: DecompositionConfig = DecompositionConfig(),
    max_parts: int | None = None,
) -> tuple[trimesh.Trimesh, ...]:
    """Convex pieces whose union approximates obj.mesh, each with <= max_vertices vertices, model frame [m].

    Uses obj.convex_parts when the generator filled them; otherwise CoACD, cached on disk by obj.mesh_hash
    (cache_dir, default `default_cache_dir()`). Each CoACD hull is reduced to max_vertices by farthest-point
    sampling of its vertices, since CoACD's max_ch_vertex is not a hard cap. max_parts: merge parts
    (`merge_parts`) down to this many, for simulators that pay per geom pair (MJX).
    """
    if max_parts is not None and obj.convex_parts is not None and len(obj.convex_parts) > max_parts:
        merged = merge_parts([p.vertices for p in obj.convex_parts], max_parts)
        return _simplified(merged, max_vertices)
    if obj.convex_parts is not None:
        if all(len(p.vertices) <= max_vertices for p in obj.convex_parts):
            return obj.convex_parts
        return _simplified([p.vertices for p in obj.convex_parts], max_vertices)
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = directory / f"{obj.mesh_hash}_{config.key()}.npz"
    raw = _load(path) if path.exists() else None
    if raw is None:
        raw = coacd_parts(obj.mesh, config)
        parts = _simplified(raw, 1 << 30)  # store the full CoACD hulls; the vertex budget is applied on load
        if parts:
            _save(path, parts)
        raw = [p.vertices for p in parts]
    if max_parts is not None and len(raw) > max_parts:
        raw = merge_parts(raw, max_parts)
    parts = _simplified(raw, max_vertices)
    if not parts:
        parts = (hull_mesh(simplify_hull_points(obj.mesh.vertices, max_vertices)),)
    return parts
