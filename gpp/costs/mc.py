"""MC cost (Section V-B): M shape samples of the object; g = #antipodal / M, p = #stable / M.

A shape sample (a) resamples the segmentation of uncertain points and (b) moves every completed point by
an offset ~ N(0, sigma_i^2) along a uniformly random direction, sigma_i = beta / (sqrt(2) erfinv(Ubar_i))
(Eq. 11), Ubar clipped >= 1e-3. The reference code reruns the completion network on each resampled
segmentation; here a completed point is dropped from the sample when its nearest segmented point is
resampled to another object (probability 1 - U_i for points with U_i below the threshold), so that all
M samples come from one batched call. Sample normals: the nominal normal turned by the rotation between
the nominal and the sample's local PCA plane (exact at zero noise).

The grasp kernel gathers, once per grasp, the C nominal points nearest the closing region and the K
candidates nearest each finger, and tests only those across the M samples (G x M tests in one batch).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax.scipy.special import erfinv

from gpp.costs.inputs import ObjectCloud, Uncertainties
from gpp.geometry.antipodal import (
    DEFAULT_ANTIPODAL,
    AntipodalConfig,
    columns_in_region,
    cone_pairs,
    hand_columns,
)
from gpp.geometry.cloud import knn_indices, orient_like
from gpp.geometry.placements import centroid_inside, stable_resting

_FAR = 1.0e3


@dataclasses.dataclass(frozen=True)
class MCConfig:
    """MC cost parameters."""

    n_samples: int = 50  # M; reference code
    beta: float = 0.006  # m; completion tolerance (packing/canonical 0.006, bottles 0.007, blocks 0.005)
    segmentation_threshold: float = (
        0.80  # resample points with U below this (packing 0.80, canonical 0.75, bottles 0.85)
    )
    completion_prob_floor: float = 1e-3  # Ubar clipped from below before Eq. 11; reference code
    normal_neighbours: int = 16  # k of the PCA normal of each sample
    neighbour_radius_factor: float = (
        3.0  # sample neighbours farther than this x nominal k-NN radius are ignored
    )
    candidates: int = 64  # C nominal points per grasp tested across the samples
    pool: int = 16  # K contact candidates per finger tested on every sample
    pool_preselect: int = 32  # nearest points per finger ranked on the nominal cloud to choose the pool
    place_tolerance: float = 0.004  # m, contact tolerance of the stability test; reference code
    place_candidates: int = 256  # lowest nominal points per placement tested across the samples


DEFAULT_MC = MCConfig()


class ShapeSamples(NamedTuple):
    """M shape samples of one object: points, normals (M, N, 3) float32 [m]; mask (M, N) bool."""

    points: jnp.ndarray
    normals: jnp.ndarray
    mask: jnp.ndarray


class SampleColumns(NamedTuple):
    """Shape samples laid out by point (`sample_columns`): per coordinate an (N, M) array, so that gathering
    a point's row reads its M samples from contiguous memory. points, normals: 3 x (N, M) float32; mask:
    (N, M) bool."""

    points: tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]
    normals: tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]
    mask: jnp.ndarray


def sample_columns(samples: ShapeSamples) -> SampleColumns:
    """`SampleColumns` of (M, N, 3) samples. Inside a jitted kernel XLA makes these transposes free by giving
    the gathers a transposed layout, and the gathers then read every sample of a point from a different cache
    line; computed once per object in a call of their own (whose outputs are laid out row by row), they made
    `mc_grasp_counts` 1.5x faster on the CPU (500 grasps, M = 50: 41.5 -> 27.5 ms; ours, the same counts)."""
    return SampleColumns(
        tuple(samples.points[..., j].T for j in range(3)),
        tuple(samples.normals[..., j].T for j in range(3)),
        samples.mask.T,
    )


def completion_sigma(completion_prob: jnp.ndarray, beta: float, floor: float = 1e-3) -> jnp.ndarray:
    """Eq. 11: sigma_i [m] = beta / (sqrt(2) erfinv(Ubar_i)), Ubar clipped to [floor, 1] (Ubar = 1 -> 0)."""
    ubar = jnp.clip(completion_prob, floor, 1.0)
    return beta / (math.sqrt(2.0) * erfinv(ubar))


def _rotate_between(vector: jnp.ndarray, a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Apply to (N, 3) `vector` the minimal rotation taking unit a to unit b (rows; a . b > -1)."""
    v = jnp.cross(a, b)
    c = jnp.sum(a * b, axis=-1, keepdims=True)
    return vector * c + jnp.cross(v, vector) + v * jnp.sum(v * vector, axis=-1, keepdims=True) / (1.0 + c)


def _masked_covariance(points: jnp.ndarray, neighbours: jnp.ndarray, weight: jnp.ndarray) -> jnp.ndarray:
    """(N, 3) points, (N, k) neighbour indices, (N, k) 0/1 weights -> (N, 3, 3) neighbourhood covariances."""
    nbr = points[neighbours]
    w = weight[..., None]
    mean = jnp.sum(nbr * w, axis=1, keepdims=True) / jnp.maximum(jnp.sum(w, axis=1, keepdims=True), 1.0)
    centred = nbr - mean
    return jnp.einsum("nki,nkj->nij", centred * w, centred)


def _masked_pca_normal(points: jnp.ndarray, neighbours: jnp.ndarray, weight: jnp.ndarray) -> jnp.ndarray:
    """(N, 3) smallest-variance axes of the weighted neighbourhoods (exact, eigh)."""
    return jnp.linalg.eigh(_masked_covariance(points, neighbours, weight))[1][:, :, 0]


def sample_shapes(
    key: jax.Array, cloud: ObjectCloud, uncertainties: Uncertainties, config: MCConfig = DEFAULT_MC
) -> ShapeSamples:
    """Draw `config.n_samples` shape samples of one object (pure JAX; jit at the caller)."""
    n = cloud.points.shape[0]
    k = min(config.normal_neighbours, n)
    neighbours = knn_indices(cloud.points, cloud.mask, k)
    nbr_valid = cloud.mask[neighbours]
    nominal_pca = orient_like(
        _masked_pca_normal(cloud.points, neighbours, nbr_valid.astype(jnp.float32)), cloud.normals
    )
    spread = jnp.sqrt(jnp.sum((cloud.points[neighbours] - cloud.points[:, None, :]) ** 2, axis=-1))
    radius = config.neighbour_radius_factor * jnp.max(jnp.where(nbr_valid, spread, 0.0), axis=1) + 1e-6
    sigma = completion_sigma(uncertainties.completion, config.beta, config.completion_prob_floor)

    m = config.n_samples
    k_dir, k_len, k_seg = jax.random.split(key, 3)
    direction = jax.random.normal(k_dir, (m, n, 3))
    direction = direction / jnp.maximum(jnp.linalg.norm(direction, axis=-1, keepdims=True), 1e-12)
    offset = direction * (sigma * jax.random.normal(k_len, (m, n)))[..., None]
    points = cloud.points[None] + offset  # (M, N, 3)
    uncertain = uncertainties.segmentation < config.segmentation_threshold
    mask = cloud.mask[None] & (
        ~uncertain[None] | (jax.random.uniform(k_seg, (m, n)) < uncertainties.segmentation[None])
    )
    # neighbourhoods of the nominal cloud, gathered for all samples at once (an unbatched gather: fast on CPU)
    nbr = jnp.take(points, neighbours, axis=1)  # (M, N, k, 3)
    dist = jnp.sqrt(jnp.sum((nbr - points[:, :, None, :]) ** 2, axis=-1))
    weight = (jnp.take(mask, neighbours, axis=1) & (dist <= radius[None, :, None])).astype(jnp.float32)
    w = weight[..., None]
    mean = jnp.sum(nbr * w, axis=2, keepdims=True) / jnp.maximum(jnp.sum(w, axis=2, keepdims=True), 1.0)
    centred = nbr - mean
    # covariance entries and power iteration written out: batched 3x3 dot_generals are slow on XLA-CPU
    cx, cy, cz = (centred[..., j] for j in range(3))
    wx, wy, wz = cx * weight, cy * weight, cz * weight
    xx, yy, zz = jnp.sum(wx * cx, -1), jnp.sum(wy * cy, -1), jnp.sum(wz * cz, -1)
    xy, xz, yz = jnp.sum(wx * cy, -1), jnp.sum(wx * cz, -1), jnp.sum(wy * cz, -1)
    trace = xx + yy + zz
    start = jnp.broadcast_to(nominal_pca, (m, n, 3))
    vx, vy, vz = start[..., 0], start[..., 1], start[..., 2]
    for _ in range(8):  # power iteration on trace*I - C from the nominal normal (exact when C is unchanged)
        ux = (trace - xx) * vx - xy * vy - xz * vz
        uy = -xy * vx + (trace - yy) * vy - yz * vz
        uz = -xz * vx - yz * vy + (trace - zz) * vz
        norm = jnp.maximum(jnp.sqrt(ux * ux + uy * uy + uz * uz), 1e-30)
        vx, vy, vz = ux / norm, uy / norm, uz / norm
    start = start.reshape(m * n, 3)
    pca = orient_like(jnp.stack([vx, vy, vz], axis=-1).reshape(m * n, 3), start)
    normals = _rotate_between(jnp.broadcast_to(cloud.normals, (m, n, 3)).reshape(m * n, 3), start, pca)
    normals = (normals / jnp.maximum(jnp.linalg.norm(normals, axis=1, keepdims=True), 1e-12)).reshape(m, n, 3)
    return ShapeSamples(points, normals, mask)


def nominal_samples(cloud: ObjectCloud, n_samples: int) -> ShapeSamples:
    """M copies of the nominal cloud (what sampling with zero uncertainty yields)."""
    tile = lambda a: jnp.broadcast_to(a, (n_samples,) + a.shape)  # noqa: E731
    return ShapeSamples(tile(cloud.points), tile(cloud.normals), tile(cloud.mask))


def _box_distance(cols, half_extents) -> jnp.ndarray:
    d = [jnp.maximum(jnp.abs(c) - h, 0.0) for c, h in zip(cols, half_extents, strict=False)]
    return d[0] * d[0] + d[1] * d[1] + d[2] * d[2]


def _rank_pools(
    pose, cloud: ObjectCloud, left_wide, right_wide, y_min, y_max, k: int, antipodal: AntipodalConfig
):
    """Choose the K pool points per finger out of the wider preselection: points in a nominal antipodal
    pair first (so zero noise reproduces the deterministic test exactly), then by their best cone margin.
    Returns (K,), (K,) indices into the cloud."""
    lp = hand_columns(pose, jnp.take(cloud.points, left_wide, axis=0, mode="clip"))
    ln = hand_columns(pose, jnp.take(cloud.normals, left_wide, axis=0, mode="clip"), translate=False)
    rp = hand_columns(pose, jnp.take(cloud.points, right_wide, axis=0, mode="clip"))
    rn = hand_columns(pose, jnp.take(cloud.normals, right_wide, axis=0, mode="clip"), translate=False)
    lm = jnp.take(cloud.mask, left_wide, mode="clip") & columns_in_region(lp, antipodal.half_extents)
    rm = jnp.take(cloud.mask, right_wide, mode="clip") & columns_in_region(rp, antipodal.half_extents)
    left_contact = lm & (lp[1] <= y_min + antipodal.contact_width)
    right_contact = rm & (rp[1] >= y_max - antipodal.contact_width)
    d = [a[:, None] - b[None, :] for a, b in zip(lp, rp, strict=False)]
    length = jnp.maximum(jnp.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 1e-9)
    cos_l = (d[0] * ln[0][:, None] + d[1] * ln[1][:, None] + d[2] * ln[2][:, None]) / length
    cos_r = -(d[0] * rn[0][None, :] + d[1] * rn[1][None, :] + d[2] * rn[2][None, :]) / length
    margin = jnp.minimum(cos_l, cos_r)
    passing = left_contact[:, None] & right_contact[None, :] & (margin >= antipodal.cos_theta)
    score = jnp.where(passing, 2.0 + margin, margin)
    left_key = jnp.where(lm, jnp.max(score, axis=1), -_FAR)
    right_key = jnp.where(rm, jnp.max(score, axis=0), -_FAR)
    left_pool = jnp.take(left_wide, jax.lax.top_k(left_key, k)[1], mode="clip")
    right_pool = jnp.take(right_wide, jax.lax.top_k(right_key, k)[1], mode="clip")
    return left_pool, right_pool


def mc_grasp_counts(
    cloud: ObjectCloud,
    samples: ShapeSamples,
    world_from_hand: jnp.ndarray,
    antipodal: AntipodalConfig = DEFAULT_ANTIPODAL,
    config: MCConfig = DEFAULT_MC,
    return_selection: bool = False,
    columns: SampleColumns | None = None,
) -> jnp.ndarray | tuple[jnp.ndarray, tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]]:
    """(G, 4, 4) grasps x M samples -> (G,) int32 number of samples on which each grasp is antipodal.

    return_selection: also return each grasp's nominal candidates (G, C) and finger pools (G, K), (G, K)
    (indices into the cloud; for tests). columns: `sample_columns(samples)` computed beforehand (the same
    counts, faster: see there); None: transposed here.
    """
    n = cloud.points.shape[0]
    c = min(config.candidates, n)
    k_wide = min(config.pool_preselect, c)
    k = min(config.pool, k_wide)

    def per_grasp(pose):
        cols = hand_columns(pose, cloud.points)
        # Candidates: the points near the region and near its extreme y planes, where contacts form (the
        # interior between the fingers cannot become a contact and would crowd a fixed-size set); the pool
        # of each finger is the K points nearest its contact plane.
        inside = cloud.mask & columns_in_region(cols, antipodal.half_extents)
        y_min = jnp.min(jnp.where(inside, cols[1], _FAR))
        y_max = jnp.max(jnp.where(inside, cols[1], -_FAR))
        box = jnp.sqrt(_box_distance(cols, antipodal.half_extents))
        to_left, to_right = jnp.abs(cols[1] - y_min), jnp.abs(y_max - cols[1])
        valid = cloud.mask & jnp.any(inside)
        cand = jax.lax.top_k(-jnp.where(valid, box + jnp.minimum(to_left, to_right), _FAR), c)[1]
        left_wide = jax.lax.top_k(-jnp.where(valid, box + to_left, _FAR), k_wide)[1]
        right_wide = jax.lax.top_k(-jnp.where(valid, box + to_right, _FAR), k_wide)[1]
        left_pool, right_pool = _rank_pools(pose, cloud, left_wide, right_wide, y_min, y_max, k, antipodal)

        # The samples' points of the candidates and pools as (K, M) rows (contiguous in M): every test
        # below runs along the M samples at once (~3x faster on the CPU than vmapping over samples).
        cand_x, cand_y, cand_z = (jnp.take(a, cand, axis=0, mode="clip") for a in points_t)
        cand_m = jnp.take(mask_t, cand, axis=0, mode="clip")
        ccols = hand_columns(pose, jnp.stack([cand_x, cand_y, cand_z], axis=-1))
        inside = cand_m & columns_in_region(ccols, antipodal.half_extents)
        y_min = jnp.min(jnp.where(inside, ccols[1], _FAR), axis=0)  # (M,)
        y_max = jnp.max(jnp.where(inside, ccols[1], -_FAR), axis=0)

        def side(idx):
            p = jnp.stack([jnp.take(a, idx, axis=0, mode="clip") for a in points_t], axis=-1)
            nn = jnp.stack([jnp.take(a, idx, axis=0, mode="clip") for a in normals_t], axis=-1)
            return (
                hand_columns(pose, p),
                hand_columns(pose, nn, translate=False),
                jnp.take(mask_t, idx, axis=0, mode="clip"),
            )

        ok = _pair_test_per_sample(side(left_pool), side(right_pool), y_min, y_max, antipodal)
        count = jnp.sum((ok & jnp.any(inside, axis=0)).astype(jnp.int32))
        return count, (cand, left_pool, right_pool)

    points_t, normals_t, mask_t = sample_columns(samples) if columns is None else columns  # (N, M) each
    counts, selection = jax.vmap(per_grasp)(world_from_hand)
    return (counts, selection) if return_selection else counts


def _pair_test_per_sample(left, right, y_min, y_max, antipodal: AntipodalConfig) -> jnp.ndarray:
    """`gpp.geometry.antipodal.contacts_and_pairs` (antipodal flag) for M samples at once.

    left, right: ((x, y, z), (nx, ny, nz), mask) hand-frame columns, each (K, M); y_min, y_max: (M,).
    The same expressions as the one-sample test, evaluated on (K, K, M) arrays -> (M,) bool.
    """
    (lx, ly, lz), (lnx, lny, lnz), lmask = left
    (rx, ry, rz), (rnx, rny, rnz), rmask = right
    left_ok = (
        lmask
        & columns_in_region((lx, ly, lz), antipodal.half_extents)
        & (ly <= y_min + antipodal.contact_width)
    )
    right_ok = (
        rmask
        & columns_in_region((rx, ry, rz), antipodal.half_extents)
        & (ry >= y_max - antipodal.contact_width)
    )
    ok, _, _, _ = cone_pairs(
        (lx, ly, lz, lnx, lny, lnz), (rx, ry, rz, rnx, rny, rnz), left_ok, right_ok, antipodal.cos_theta
    )
    return jnp.any(ok, axis=(0, 1))


def mc_place_counts(
    samples: ShapeSamples,
    placed_from_cloud: jnp.ndarray,
    config: MCConfig = DEFAULT_MC,
    cloud: ObjectCloud | None = None,
) -> jnp.ndarray:
    """(P, 4, 4) placements x M samples -> (P,) int32 number of samples resting stably there.

    With the nominal `cloud`, each placement first gathers the `config.place_candidates` nominal points
    lowest at that placement and tests only those across the samples (the centroid still uses every
    point); without it every sample point is tested (`stable_resting`).
    """
    if cloud is None:

        def per_place_dense(pose):
            stable = jax.vmap(lambda p, m: stable_resting(p, m, pose, config.place_tolerance))(
                samples.points, samples.mask
            )
            return jnp.sum(stable.astype(jnp.int32))

        return jax.vmap(per_place_dense)(placed_from_cloud)

    weight = samples.mask.astype(samples.points.dtype)
    centroids = jnp.sum(samples.points * weight[..., None], axis=1) / jnp.maximum(
        jnp.sum(weight, axis=1, keepdims=True), 1.0
    )  # (M, 3)
    c = min(config.place_candidates, cloud.points.shape[0])

    def per_place(pose):
        r, t = pose[:3, :3], pose[:3, 3]
        z = cloud.points @ r[2] + t[2]
        cand = jax.lax.top_k(-jnp.where(cloud.mask, z, _FAR), c)[1]
        points = jnp.take(samples.points, cand, axis=1, mode="clip")
        mask = jnp.take(samples.mask, cand, axis=1, mode="clip")
        centre_xy = centroids @ r[:2].T + t[:2]  # (M, 2)
        stable = jax.vmap(lambda p, m, cxy: _stable_at(p, m, cxy, pose, config.place_tolerance))(
            points, mask, centre_xy
        )
        return jnp.sum(stable.astype(jnp.int32))

    return jax.vmap(per_place)(placed_from_cloud)


def _stable_at(points, mask, centre_xy, pose, tolerance):
    """`stable_resting` on gathered low points with a given placed centroid (x, y)."""
    r, t = pose[:3, :3], pose[:3, 3]
    px, py, pz = points[:, 0], points[:, 1], points[:, 2]
    x = px * r[0, 0] + py * r[0, 1] + pz * r[0, 2] + t[0]
    y = px * r[1, 0] + py * r[1, 1] + pz * r[1, 2] + t[1]
    z = px * r[2, 0] + py * r[2, 1] + pz * r[2, 2] + t[2]
    z_min = jnp.min(jnp.where(mask, z, jnp.inf))
    contact = mask & (z <= z_min + tolerance)
    return centroid_inside(x - centre_xy[0], y - centre_xy[1], contact)


def laplace_probability(count: jnp.ndarray, n_samples: int) -> jnp.ndarray:
    """(1 + count) / (1 + M): the reference code's estimate, whose cost 0.5 log((1 + M) / (1 + count))."""
    return (1.0 + count.astype(jnp.float32)) / (1.0 + n_samples)
