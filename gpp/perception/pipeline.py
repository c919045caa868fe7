"""Perception of one sensed scene: segmentation into objects, then completion of every segment, with the
per-point uncertainties the planners consume (paper Section IV-A)."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from gpp.errors import GppError
from gpp.frames import TABLE_Z
from gpp.geometry.cloud import knn_indices, pad_cloud, pca_normals
from gpp.perception.completion import CompleterParams, complete
from gpp.perception.segmentation import SegmenterParams, resample_indices, segment, segment_cloud
from gpp.sensor.camera import CameraConfig, pixel_rays
from gpp.transforms import np_apply, np_invert

_segment_jit = jax.jit(segment)
_complete_batch = jax.jit(jax.vmap(complete, in_axes=(None, 0)))


@dataclasses.dataclass(frozen=True)
class PerceivedObject:
    """One segmented and completed object, world frame [m].

    slot: segmentation slot (or ground-truth id with ground-truth segmentation).
    segment_points (n, 3), segment_certainty (n,): the segment C_i and U_i.
    completion_points (M, 3), completion_certainty (M,): the completion Cbar_i and Ubar_i.
    completion_segmentation_certainty (M,): U of the nearest segment point of each completed point (the
        paper's heuristic for P(V_i) at completed points).
    gt_id: the ground-truth object most of the segment's points belong to, -1 if unknown / background.
    """

    slot: int
    segment_points: np.ndarray
    segment_certainty: np.ndarray
    completion_points: np.ndarray
    completion_certainty: np.ndarray
    completion_segmentation_certainty: np.ndarray
    gt_id: int


def perceive(
    points: np.ndarray,
    completer: CompleterParams,
    segmenter: SegmenterParams | None = None,
    gt_ids: np.ndarray | None = None,
    min_segment_points: int = 20,
    seed: int = 0,
) -> list[PerceivedObject]:
    """Segment (or use gt_ids when segmenter is None) and complete a scene cloud points (N, 3) world [m].

    gt_ids (N,): ground-truth object ids (-1 fixtures); required without a segmenter, else used only to
    name each segment's majority object. Segments with fewer than min_segment_points points are dropped.
    """
    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise GppError(f"scene cloud must be a non-empty (N, 3) array, got shape {points.shape}")
    if gt_ids is not None:
        gt_ids = np.asarray(gt_ids).astype(np.int64)
        if gt_ids.shape != (len(points),):
            raise GppError(f"ids must have shape ({len(points)},), got {gt_ids.shape}")
    if segmenter is None:
        if gt_ids is None:
            raise GppError("ground-truth segmentation needs the cloud's ids")
        labels, certainty = gt_ids, np.ones(len(points), np.float32)
    else:
        out = segment_cloud(segmenter, points, seed, _segment_jit)
        labels, certainty = out["labels"], out["certainty"]
    slots = [s for s in np.unique(labels[labels >= 0]) if np.sum(labels == s) >= min_segment_points]
    if not slots:
        return []
    rng = np.random.default_rng(seed)
    n_in = completer.config.num_points_in
    batch = np.zeros((len(slots), n_in, 3), np.float32)
    members = []
    for k, s in enumerate(slots):
        mine = np.flatnonzero(labels == s)
        members.append(mine)
        batch[k] = points[mine[resample_indices(len(mine), n_in, rng)]]
    # Pad the batch to a multiple of 8 so that scenes with different object counts share compilations.
    padded = int(np.ceil(len(slots) / 8) * 8)
    batch_padded = np.concatenate([batch, np.repeat(batch[:1], padded - len(slots), axis=0)])
    completion = jax.tree.map(np.asarray, _complete_batch(completer, jnp.asarray(batch_padded)))
    result = []
    for k, (s, mine) in enumerate(zip(slots, members, strict=True)):
        comp_points = completion.points[k]
        _, nearest = cKDTree(points[mine]).query(comp_points)
        gt_id = -1
        if gt_ids is not None:
            values, counts = np.unique(gt_ids[mine], return_counts=True)
            gt_id = int(values[np.argmax(counts)])
        result.append(
            PerceivedObject(
                slot=int(s),
                segment_points=points[mine],
                segment_certainty=certainty[mine].astype(np.float32),
                completion_points=comp_points,
                completion_certainty=completion.certainty[k],
                completion_segmentation_certainty=certainty[mine][nearest].astype(np.float32),
                gt_id=gt_id,
            )
        )
    return result


# ------------------------------------------------------------------------------- completion + observation


@dataclasses.dataclass(frozen=True)
class FusionConfig:
    """How the observed points and the completion are combined into the cloud the planner samples on.

    Measured on canonical test1 scenes with the shipped completion (eval/grasp_failures.py,
    docs/perception.md): grasps sampled on the raw completion are almost never antipodal on the true shape,
    those sampled on the observed points mostly are, so observed geometry is kept wherever it exists.
    """

    free_space_margin: float = 0.004  # m along the ray: a completed point this far in front of the
    # observed surface (of its pixel and every neighbour within window_px) is in seen-empty space
    window_px: int = 1  # half size of the pixel window of the free-space test (1: 3 x 3), conservative
    observed_radius: float = 0.004  # m: completed points within this of an observed point are replaced
    # by observed points (the sensor saw that surface; ~ the completion's beta of 6 mm, less than it)
    normal_neighbours: int = 16  # k of the k-NN PCA normals of the observed points (as for completions)


DEFAULT_FUSION = FusionConfig()


class PlanningCloud(NamedTuple):
    """One object's cloud for the planner, world frame [m], N rows.

    points, normals (N, 3): outward unit normals. completion_certainty, segmentation_certainty (N,): Ubar
    (1 for observed points) and U. observed (N,) bool: the row is a sensed point, not a completed one.
    """

    points: np.ndarray
    normals: np.ndarray
    completion_certainty: np.ndarray
    segmentation_certainty: np.ndarray
    observed: np.ndarray


def depth_image(
    points: np.ndarray, world_from_camera: np.ndarray, camera: CameraConfig, table_z: float = TABLE_Z
) -> np.ndarray:
    """(H, W) depth [m] along the optical axis of the nearest sensed surface per pixel.

    points: (n, 3) world [m], every point the view sensed (objects and fixtures; points on pixel rays, as
    `gpp.sensor.camera` returns them). Pixels with no point saw the table (whose points the sensor removes
    by its height threshold), so they get the depth of the table plane along their ray (inf if none).
    """
    camera_from_world = np_invert(np.asarray(world_from_camera, np.float64))
    rays = pixel_rays(camera)  # (H*W, 3) camera frame, z = 1
    rays_world = rays @ np.asarray(world_from_camera, np.float64)[:3, :3].T
    origin_z = float(world_from_camera[2, 3])
    with np.errstate(divide="ignore", invalid="ignore"):
        table_depth = (table_z - origin_z) / rays_world[:, 2]
    table_depth = np.where(np.isfinite(table_depth) & (table_depth > 0), table_depth, np.inf)
    depth = table_depth.reshape(camera.height, camera.width).copy()
    if len(points):
        local = np_apply(camera_from_world, np.asarray(points, np.float64))
        u, v, ok = _project(local, camera)
        np.minimum.at(depth, (v[ok], u[ok]), local[ok, 2])
    return depth


def _project(local: np.ndarray, camera: CameraConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera-frame points (n, 3) -> integer pixel (u, v) and a mask of those in front of and inside it."""
    z = local[:, 2]
    front = z > 1e-6
    safe = np.where(front, z, 1.0)
    u = np.floor(camera.focal_px * local[:, 0] / safe + camera.principal_px[0]).astype(np.int64)
    v = np.floor(camera.focal_px * local[:, 1] / safe + camera.principal_px[1]).astype(np.int64)
    ok = front & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    return np.clip(u, 0, camera.width - 1), np.clip(v, 0, camera.height - 1), ok


def in_seen_free_space(
    points: np.ndarray,
    depth: np.ndarray,
    world_from_camera: np.ndarray,
    camera: CameraConfig,
    config: FusionConfig = DEFAULT_FUSION,
) -> np.ndarray:
    """(n,) bool: the point lies in space the view saw to be empty, i.e. more than free_space_margin in
    front of the nearest observed surface of its pixel and of every pixel within window_px of it.

    points (n, 3) world [m]; depth: `depth_image` of the view. Points outside the image are never carved.
    """
    local = np_apply(np_invert(np.asarray(world_from_camera, np.float64)), np.asarray(points, np.float64))
    u, v, ok = _project(local, camera)
    w = config.window_px
    padded = np.pad(depth, w, mode="edge")
    nearest = np.full(len(points), np.inf)
    for du in range(-w, w + 1):
        for dv in range(-w, w + 1):
            nearest = np.minimum(nearest, padded[v + w + dv, u + w + du])
    return ok & (local[:, 2] < nearest - config.free_space_margin)


def observed_normals(
    points: np.ndarray, viewpoint: np.ndarray, k: int = DEFAULT_FUSION.normal_neighbours
) -> np.ndarray:
    """(n, 3) unit normals of sensed points (n, 3) world [m]: k-NN PCA, oriented towards the viewpoint (3,)
    that saw them (a single view sees only surfaces facing it; DESIGN.md orients ground-truth normals the
    same way)."""
    points = np.asarray(points, np.float32)
    n = len(points)
    size = max(1024, 1 << int(np.ceil(np.log2(max(n, 1)))))  # bucketed: one compilation per size class
    padded, mask = pad_cloud(points, size)
    normals = np.asarray(_OBSERVED_NORMALS(padded, mask, min(k, n)))[:n].astype(np.float64)
    towards = np.asarray(viewpoint, np.float64)[None, :] - points
    flip = np.sum(normals * towards, axis=1) < 0.0
    normals[flip] *= -1.0
    return normals


def _observed_normals_kernel(points: jax.Array, mask: jax.Array, k: int) -> jax.Array:
    return pca_normals(points, knn_indices(points, mask, k))


_OBSERVED_NORMALS = jax.jit(_observed_normals_kernel, static_argnames=("k",))


def _kept_completion(
    obj: PerceivedObject,
    depth: np.ndarray,
    world_from_camera: np.ndarray,
    camera: CameraConfig,
    config: FusionConfig,
) -> np.ndarray:
    """(M,) bool: the completed points `fuse_observation` keeps (not in seen-empty space, not within
    config.observed_radius of a sensed point)."""
    completed = np.asarray(obj.completion_points, np.float64)
    carved = in_seen_free_space(completed, depth, world_from_camera, camera, config)
    near, _ = cKDTree(np.asarray(obj.segment_points, np.float64)).query(
        completed, distance_upper_bound=config.observed_radius
    )
    return ~carved & ~np.isfinite(near)


def fused_support(
    obj: PerceivedObject,
    depth: np.ndarray,
    world_from_camera: np.ndarray,
    camera: CameraConfig,
    config: FusionConfig = DEFAULT_FUSION,
) -> np.ndarray:
    """(K, 3) world [m]: every point `fuse_observation` draws its cloud from (the kept completion and all the
    sensed points), without its random draws: a deterministic stand-in for an object's planning cloud where
    only the space it occupies matters (obstacles, voxelised at 1 cm)."""
    keep = _kept_completion(obj, depth, world_from_camera, camera, config)
    completed = np.asarray(obj.completion_points, np.float64)
    return np.concatenate([completed[keep], np.asarray(obj.segment_points, np.float64).reshape(-1, 3)])


def fuse_observation(
    obj: PerceivedObject,
    completion_normals: np.ndarray,
    depth: np.ndarray,
    world_from_camera: np.ndarray,
    camera: CameraConfig,
    n_points: int,
    rng: np.random.Generator,
    config: FusionConfig = DEFAULT_FUSION,
) -> PlanningCloud:
    """The planner's cloud of one perceived object: the completion where the sensor saw nothing, the sensed
    points where it saw the surface, nothing where it saw empty space.

    obj: a `perceive` result (segment and completion, world frame); completion_normals (M, 3): outward
    normals of obj.completion_points; depth: `depth_image` of the view the segment came from. Completed
    points in seen-empty space (`in_seen_free_space`) are dropped, and so are completed points within
    config.observed_radius of a sensed point, whose place is taken by as many sensed points (drawn at
    random; normals by `observed_normals`, Ubar = 1, U of the segment), so that the cloud keeps the
    completion's density. Returns n_points rows (resampled as the episodes resample completions).
    """
    completed = np.asarray(obj.completion_points, np.float64)
    sensed = np.asarray(obj.segment_points, np.float64)
    keep = _kept_completion(obj, depth, world_from_camera, camera, config)
    n_sensed = min(len(sensed), max(0, len(completed) - int(keep.sum())))
    pick = np.sort(rng.choice(len(sensed), n_sensed, replace=False))
    viewpoint = np.asarray(world_from_camera, np.float64)[:3, 3]
    sensed_normals = observed_normals(sensed, viewpoint, config.normal_neighbours)[pick]
    points = np.concatenate([completed[keep], sensed[pick]])
    normals = np.concatenate([np.asarray(completion_normals, np.float64)[keep], sensed_normals])
    completion_certainty = np.concatenate(
        [np.asarray(obj.completion_certainty, np.float64)[keep], np.ones(n_sensed)]
    )
    segmentation_certainty = np.concatenate(
        [
            np.asarray(obj.completion_segmentation_certainty, np.float64)[keep],
            np.asarray(obj.segment_certainty, np.float64)[pick],
        ]
    )
    observed = np.concatenate([np.zeros(int(keep.sum()), bool), np.ones(n_sensed, bool)])
    rows = np.sort(rng.choice(len(points), n_points, replace=len(points) < n_points))
    return PlanningCloud(
        points[rows], normals[rows], completion_certainty[rows], segmentation_certainty[rows], observed[rows]
    )
