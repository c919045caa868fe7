"""The grasp sampler of DESIGN.md: antipodal point pairs -> hand poses -> re-check -> collision reject.

Pre-filter point pairs that pass the cone test and fit the gripper (distance < 0.085 m); per sample pick a
pair, centre the hand at its midpoint with y along the pair, rotate U(0, 2 pi) about y, offset
U(-0.0375, 0.0375) along z; keep samples that are antipodal on the cloud and whose finger/palm boxes miss
the cloud voxelised at 5 mm. As in the reference code (GeomPickPlace `CheckHandObjectCollision`, which adds a
5 mm cube at every voxel as the obstacle and checks its floating Robotiq 2F-85 at its default joint values,
i.e. fully open), a voxel is a volume, not a point: the sampler's finger and palm boxes are grown by half a
voxel (`SamplerGripper`), so a hand is rejected when it comes within 2.5 mm of a voxel centroid, and the
fingers are checked at the full 85 mm opening.

Ours, for speed (same distribution of accepted grasps): pairs that no roll and no offset can make
collision-free are dropped once per cloud (`blocked_pairs`, an exact test); rounds are sized from the
measured acceptance (which callers may carry over from earlier calls on the same cloud); a caller may cap
a call's candidates (the planner does once an object has one iteration's worth of grasps). Pose maths
and bookkeeping are host NumPy; the checks run as jitted, vmapped batches.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gpp.geometry.antipodal import DEFAULT_ANTIPODAL, AntipodalConfig, antipodal_test
from gpp.geometry.cloud import pad_cloud, voxel_downsample
from gpp.geometry.collision import hand_collides
from gpp.geometry.gripper import GripperConfig

PAIR_PREFILTERS = ("device", "host")  # where `antipodal_pairs` runs its conservative pre-filter


def _check_prefilter(name: str) -> None:
    """ValueError naming the valid choices unless `name` is one of PAIR_PREFILTERS."""
    if name not in PAIR_PREFILTERS:
        raise ValueError(f"unknown pair_prefilter {name!r}; valid choices: {', '.join(PAIR_PREFILTERS)}")


@dataclasses.dataclass(frozen=True)
class SamplerGripper(GripperConfig):
    """The gripper as the grasp sampler's collision check sees it: finger and palm boxes grown by
    `collision_margin` [m] on every side (closing region unchanged, so the antipodal test is unchanged).

    Growing the boxes by half the collision voxel is the same test as the reference code's (a cube of the
    voxel size around every voxel centroid against the hand), for cubes aligned with the hand frame.
    """

    collision_margin: float = 0.0

    def collision_boxes(self) -> np.ndarray:
        boxes = super().collision_boxes().copy()
        boxes[:, 0] -= self.collision_margin
        boxes[:, 1] += self.collision_margin
        return boxes


@dataclasses.dataclass(frozen=True)
class GraspSamplerConfig:
    """Grasp sampler parameters.

    `antipodal.gripper` is replaced by a `SamplerGripper` with `collision_margin` on construction, so that
    every user of `antipodal.gripper` for the sampler's own collision check (here and in
    `gpp.planning.components`) sees the same voxel-cube collision model.
    """

    antipodal: AntipodalConfig = DEFAULT_ANTIPODAL
    collision_voxel: float = 0.005  # m, voxel grid of the hand-collision check; reference code
    collision_margin: float = 0.0025  # m, boxes grown by half a voxel: voxels are 5 mm cubes; reference code
    max_pair_points: int = 2048  # pair pre-filter on at most this many points (random subset), O(N^2)
    initial_acceptance: float = 0.25  # assumed fraction of candidates kept, before one round measures it
    max_batch: int = 16384  # candidate poses checked per round at most
    max_rounds: int = 8  # give up after this many rounds (returns fewer grasps)
    # The planner's later calls on an object (once it has n grasps from earlier ones) test at most this
    # many candidates per grasp asked for (500 -> 16,000: one full round) instead of up to
    # max_rounds * max_batch (131,072): an object whose acceptance is below ~1/32 then adds fewer than n
    # grasps per iteration. (The reference code tests n candidates per iteration and keeps the
    # survivors.) Ours; `sample_grasps` and first calls are not capped.
    max_candidates_per_grasp: float = 32.0
    prune_blocked_pairs: bool = True  # drop pairs that cannot give a collision-free hand (exact); ours
    pair_prefilter: str = "device"  # `antipodal_pairs`' pre-filter: "device" or "host" (same pairs); ours

    def __post_init__(self) -> None:
        if self.collision_margin < 0.0:
            raise ValueError(f"collision_margin must be >= 0, got {self.collision_margin}")
        if self.max_candidates_per_grasp <= 0.0:
            raise ValueError(f"max_candidates_per_grasp must be > 0, got {self.max_candidates_per_grasp}")
        _check_prefilter(self.pair_prefilter)
        gripper = self.antipodal.gripper
        base = {f.name: getattr(gripper, f.name) for f in dataclasses.fields(GripperConfig)}
        wanted = SamplerGripper(**base, collision_margin=self.collision_margin)
        if gripper != wanted or type(gripper) is not SamplerGripper:
            object.__setattr__(self, "antipodal", dataclasses.replace(self.antipodal, gripper=wanted))


DEFAULT_GRASP_SAMPLER = GraspSamplerConfig()


@dataclasses.dataclass(frozen=True)
class GraspSamples:
    """Sampled grasps on one cloud.

    world_from_hand: (G, 4, 4) float64 hand poses in the cloud's frame.
    contacts: (G, 2) int indices into the cloud of the left / right extreme contacts.
    candidates_tested: how many candidate poses were checked to find them.
    """

    world_from_hand: np.ndarray
    contacts: np.ndarray
    candidates_tested: int


_PREFILTER_ENTRIES = 1 << 22  # pair entries per device pre-filter call (4 M: 16 MB per float32 plane)


@functools.partial(jax.jit, static_argnames=("cone",))
def _device_prefilter(rows, row_normals, row_ok, points, normals, ok, c2, w2, margin, margin2, cone: bool):
    """(R, N) bool, the conservative pre-filter of `antipodal_pairs` for rows (R, 3) against points (N, 3)
    (normals beside them, ok/row_ok: real entries), in float32 on the accelerator. Each entry is three
    products summed elementwise, not a matrix product, so no reduced-precision dot (e.g. TF32) is used."""

    def dots(a, b):  # (R, 3), (N, 3) -> (R, N) a_r . b_n
        return a[:, None, 0] * b[None, :, 0] + a[:, None, 1] * b[None, :, 1] + a[:, None, 2] * b[None, :, 2]

    squared = jnp.sum(points * points, axis=-1)
    row_squared = jnp.sum(rows * rows, axis=-1)
    d_i = jnp.sum(rows * row_normals, axis=-1)[:, None] - dots(row_normals, points)  # (p_i - p_j) . n_i
    d_j = jnp.sum(points * normals, axis=-1)[None, :] - dots(rows, normals)  # (p_j - p_i) . n_j
    length2 = row_squared[:, None] + squared[None, :] - 2.0 * dots(rows, points)
    keep = (length2 < w2 + margin2) & row_ok[:, None] & ok[None, :]
    if cone:
        keep &= (d_i > -margin) & (d_j > -margin)
        bar = c2 * length2 - margin2  # cos >= c >= 0 needs d >= 0 and d^2 >= c^2 |p_i - p_j|^2
        keep &= (d_i * jnp.abs(d_i) >= bar) & (d_j * jnp.abs(d_j) >= bar)
    return keep


def _candidates_device(points: np.ndarray, normals: np.ndarray, cos_theta: float, max_width: float):
    """(i, j) int arrays, row-major: the pairs that pass the float32 device pre-filter. The cloud is centred
    (in float64) before rounding to float32; with s its extent (at least max_width), the margins, 1e-4 s for
    the projections d and 1e-4 s^2 for the squared quantities, are over 40x their float32 rounding (input
    rounding 6e-8 s, each product-sum ~4e-7 s or s^2), so every pair of the exact test passes (extra pairs
    only cost exact-test time)."""
    n = len(points)
    centred = points - points.mean(axis=0)
    scale = max(float(np.max(np.abs(centred))), max_width, 1e-3)
    size = max(64, 1 << int(np.ceil(np.log2(n))))
    padded = np.zeros((size, 3), np.float32)
    padded_normals = np.zeros((size, 3), np.float32)
    padded[:n], padded_normals[:n] = centred, normals
    ok = np.arange(size) < n
    block = max(1, min(size, _PREFILTER_ENTRIES // size))
    args = (cos_theta * cos_theta, max_width * max_width, 1e-4 * scale, 1e-4 * scale * scale)
    args = tuple(np.float32(a) for a in args)
    rows, cols = [], []
    for start in range(0, n, block):  # size and block are powers of two: every block is full
        mask = _device_prefilter(
            padded[start : start + block],
            padded_normals[start : start + block],
            ok[start : start + block],
            padded,
            padded_normals,
            ok,
            *args,
            cone=cos_theta >= 0.0,
        )
        i, j = np.nonzero(np.asarray(mask))  # padded entries are never kept (ok, row_ok)
        rows.append(i + start)
        cols.append(j)
    return np.concatenate(rows), np.concatenate(cols)


def _candidates_host(points: np.ndarray, normals: np.ndarray, cos_theta: float, max_width: float, chunk: int):
    """(i, j) int arrays, row-major: the pairs that pass the float64 host pre-filter (three matrix products
    per chunk of rows, each compared with a margin far above their rounding error)."""
    squared = np.einsum("nk,nk->n", points, points)
    own = np.einsum("nk,nk->n", points, normals)  # p_i . n_i
    scale = max(float(np.max(np.abs(points))), 1.0)
    # the products' rounding is ~1e-15 scale^2; the margin only lets more pairs through to the exact test
    margin = 1e-9 * scale * scale
    c2 = cos_theta * cos_theta
    rows, cols = [], []
    for start in range(0, len(points), chunk):
        p_i, n_i = points[start : start + chunk], normals[start : start + chunk]
        d_i = own[start : start + chunk, None] - n_i @ points.T  # (p_i - p_j) . n_i
        d_j = own[None, :] - p_i @ normals.T  # (p_j - p_i) . n_j
        length2 = squared[start : start + chunk, None] + squared[None, :] - 2.0 * (p_i @ points.T)
        keep = length2 < max_width * max_width + margin
        if cos_theta >= 0.0:  # cos >= c >= 0 needs d >= 0 and d^2 >= c^2 |p_i - p_j|^2
            keep &= (d_i > -margin) & (d_j > -margin)
            keep &= (d_i * np.abs(d_i) >= c2 * length2 - margin) & (
                d_j * np.abs(d_j) >= c2 * length2 - margin
            )
        i, j = np.nonzero(keep)
        rows.append(i + start)
        cols.append(j)
    return np.concatenate(rows), np.concatenate(cols)


def antipodal_pairs(
    points: np.ndarray,
    normals: np.ndarray,
    cos_theta: float,
    max_width: float,
    chunk: int = 256,
    prefilter: str = "device",
) -> np.ndarray:
    """(P, 2) int pairs (i, j) with (p_i - p_j)/|.| . n_i >= cos_theta, -(...) . n_j >= cos_theta and
    |p_i - p_j| < max_width, in row-major order. Both orders appear, as in the reference code.

    Ours, for speed (the very same pairs, tested against the direct N x N test): a conservative pre-filter,
    then the direct test, with the direct test's own float64 expressions, on the few pairs that pass it
    (1-5 % at the default cone). prefilter: "device" (default) runs it as one jitted float32 call per 4 M
    entries (`_candidates_device`); "host" as three float64 NumPy matrix products per `chunk` rows (the
    reference; 3.7x faster than the direct test on the benchmark objects). Both give the same pairs (tested);
    on the idle 2-core CPU the device pre-filter takes 6 ms against the host's 30 ms for 1,024 points.
    """
    _check_prefilter(prefilter)
    points = np.asarray(points, np.float64)
    normals = np.asarray(normals, np.float64)
    if not len(points):
        return np.zeros((0, 2), np.int64)
    if prefilter == "device":
        i, j = _candidates_device(points, normals, cos_theta, max_width)
    else:
        i, j = _candidates_host(points, normals, cos_theta, max_width, chunk)
    line = points[i] - points[j]  # from j to i
    length = np.linalg.norm(line, axis=-1)
    safe = np.where(length > 0, length, 1.0)
    cos_i = np.einsum("pk,pk->p", line, normals[i]) / safe
    cos_j = -np.einsum("pk,pk->p", line, normals[j]) / safe
    ok = (length > 0) & (length < max_width) & (cos_i >= cos_theta) & (cos_j >= cos_theta)
    return np.stack([i[ok], j[ok]], axis=1).astype(np.int64)


def blocked_pairs(
    points: np.ndarray,
    pairs: np.ndarray,
    voxels: np.ndarray,
    gripper: GripperConfig,
    half_depth: float,
) -> np.ndarray:
    """Host: (P,) bool, True for the pairs on which every hand the sampler can draw hits a voxel centroid.

    A hand on pair (a, b) has y along b - a and its origin at the midpoint m moved by an offset o,
    |o| <= half_depth, along its z axis, which rolls freely about y. A centroid c has hand coordinates
    y = (c - m) . y (fixed by the pair), and x, z with |x| <= r, |z| <= r + |o|, where r is c's distance
    from the pair's line. So if some collision box spans y and contains |x| <= r and |z| <= r + half_depth
    (a finger box with r <= its x half-width and r + half_depth <= its z half-height), every roll and
    offset collides: the pair can never give a collision-free grasp, and dropping it changes nothing but
    the number of candidates wasted (the accepted grasps keep their distribution). On a mug as wide as
    the opening (86 mm; its pairs are 80-85 mm chords whose contacts lie within 2.5 mm of the open
    fingers) this drops 93 % of the pairs, on the benchmark's car and bottle 0-2 %.

    points: (N, 3) [m]; pairs: (P, 2) int; voxels: (V, 3) centroids [m], same frame;
    gripper: the sampler's (grown) boxes; half_depth: the largest |offset| drawn [m].
    """
    from scipy.spatial import cKDTree

    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    blocked = np.zeros(len(pairs), bool)
    boxes = []
    for lo, hi in gripper.collision_boxes():
        # largest distance from the pair's line that is inside the box for every roll and offset
        radius = min(-lo[0], hi[0], -lo[2] - half_depth, hi[2] - half_depth) - 1e-6  # 1 um: float32 safety
        if radius > 0.0:
            boxes.append((lo[1] + 1e-6, hi[1] - 1e-6, radius))
    if not boxes or not len(pairs) or not len(voxels):
        return blocked
    points = np.asarray(points, np.float64)
    voxels = np.asarray(voxels, np.float64)
    a, b = points[pairs[:, 0]], points[pairs[:, 1]]
    axis = b - a
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    mid = 0.5 * (a + b)
    tree = cKDTree(voxels)
    for y_lo, y_hi, radius in boxes:
        # candidates: centroids within the ball around the middle of the box's stretch of the pair's line
        centre = mid + 0.5 * (y_lo + y_hi) * axis
        ball = float(np.hypot(0.5 * (y_hi - y_lo), radius))
        near = cKDTree(centre).sparse_distance_matrix(tree, ball, output_type="ndarray")
        if not len(near):
            continue
        owner = near["i"].astype(np.int64)
        rel = voxels[near["j"]] - mid[owner]
        y = np.einsum("ck,ck->c", rel, axis[owner])
        r2 = np.einsum("ck,ck->c", rel, rel) - y * y
        hit = (y >= y_lo) & (y <= y_hi) & (r2 <= radius * radius)
        blocked[owner[hit]] = True
    return blocked


def sampler_pairs(
    points: np.ndarray,
    normals: np.ndarray,
    rng: np.random.Generator,
    config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
    voxels: np.ndarray | None = None,
) -> np.ndarray:
    """Host: the (P, 2) int pairs the sampler draws from: `antipodal_pairs` on at most
    `config.max_pair_points` points (a random subset from rng beyond that), less the `blocked_pairs`
    (if `config.prune_blocked_pairs`). voxels: the collision voxels (default: `points` voxelised at
    `config.collision_voxel`)."""
    points = np.asarray(points, np.float32)
    normals = np.asarray(normals, np.float32)
    subset = np.arange(len(points))
    if len(points) > config.max_pair_points:
        subset = np.sort(rng.choice(len(points), config.max_pair_points, replace=False))
    pairs = antipodal_pairs(
        points[subset],
        normals[subset],
        config.antipodal.cos_theta,
        config.antipodal.gripper.max_width,
        prefilter=config.pair_prefilter,
    )
    pairs = subset[pairs]
    if config.prune_blocked_pairs and len(pairs):
        if voxels is None:
            voxels = voxel_downsample(points, config.collision_voxel)
        half_depth = config.antipodal.half_extents[2]
        pairs = pairs[~blocked_pairs(points, pairs, voxels, config.antipodal.gripper, half_depth)]
    return pairs


class PairFrames(NamedTuple):
    """The hand frames of point pairs before their roll and offset (`pair_frames`), (P, 3) float64 each:
    the pair's midpoint, its closing axis y (first point to second) and the unrolled x0, z0 axes."""

    mid: np.ndarray
    y: np.ndarray
    x0: np.ndarray
    z0: np.ndarray


def pair_frames(points: np.ndarray, pairs: np.ndarray) -> PairFrames:
    """Host: (P, 2) pairs -> their `PairFrames`. The per-pair half of `hand_poses_from_pairs`: a sampler
    that draws many hands on the same pairs computes it once per cloud (ours, for speed; elementwise maths,
    so gathering rows of it gives the very numbers computing it per hand gives)."""
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    a, b = points[pairs[:, 0]].astype(np.float64), points[pairs[:, 1]].astype(np.float64)
    y = b - a
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    helper = np.where(np.abs(y[:, 2:3]) < 0.9, np.array([[0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 0.0]]))
    z0 = helper - np.sum(helper * y, axis=1, keepdims=True) * y
    z0 /= np.linalg.norm(z0, axis=1, keepdims=True)
    return PairFrames(0.5 * (a + b), y, np.cross(y, z0), z0)


def hands_from_frames(
    frames: PairFrames, index: np.ndarray | slice, angles: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """Host: the (B,) pairs `index` of `frames` (a slice: those rows, no copy), (B,) angles [rad] about y,
    (B,) offsets [m] along z -> (B, 4, 4) world_from_hand (see `hand_poses_from_pairs`)."""
    return _hands(frames, index, np.cos(angles), np.sin(angles), offsets, np.zeros((len(offsets), 4, 4)))


def _hands(
    frames: PairFrames,
    index: np.ndarray | slice,
    c: np.ndarray,
    s: np.ndarray,
    offsets: np.ndarray,
    out: np.ndarray,
) -> np.ndarray:
    """`hands_from_frames` from the angles' cosines c and sines s (B,), written into out (B, 4, 4), computed
    in float64 (a float32 out receives them rounded as `astype(np.float32)` rounds them)."""
    y, x0, z0 = frames.y[index], frames.x0[index], frames.z0[index]
    c, s = c[:, None], s[:, None]
    # rotating about y by angle t: x -> c x - s z, z -> s x + c z
    z = s * x0 + c * z0
    out[:, :3, 0] = c * x0 - s * z0
    out[:, :3, 1] = y
    out[:, :3, 2] = z
    out[:, :3, 3] = frames.mid[index] + offsets[:, None] * z
    out[:, 3, :3] = 0.0
    out[:, 3, 3] = 1.0
    return out


class HandDraws(NamedTuple):
    """One round's random hands before their poses are built (`draw_hands`): the drawn rows of
    `frames` (B,) int, the rolls' cosines and sines (B,) and the offsets (B,) [m]. `poses(rows)` builds any
    of them, with the numbers of building them all (elementwise float64 maths on the rows, the cosines and
    sines computed once for the round), so that a check can build and dispatch its candidates block by
    block while the device checks the previous block, and the sampler builds only the kept ones."""

    frames: PairFrames
    index: np.ndarray
    cos: np.ndarray
    sin: np.ndarray
    offsets: np.ndarray

    def __len__(self) -> int:
        return len(self.index)

    def poses(self, rows: np.ndarray | slice = slice(None), out: np.ndarray | None = None) -> np.ndarray:
        """(B', 4, 4) world_from_hand of the draws `rows` (float64; or written into `out`)."""
        offsets = self.offsets[rows]
        out = np.zeros((len(offsets), 4, 4)) if out is None else out
        return _hands(self.frames, self.index[rows], self.cos[rows], self.sin[rows], offsets, out)


def hand_poses_from_pairs(
    points: np.ndarray, pairs: np.ndarray, angles: np.ndarray, offsets: np.ndarray
) -> np.ndarray:
    """Host: (B, 2) pairs, (B,) angles [rad] about y, (B,) offsets [m] along z -> (B, 4, 4) world_from_hand.

    y runs from the pair's first point to its second (first point on the left finger), the origin is
    the midpoint moved by `offset` along the rotated z axis.
    """
    return hands_from_frames(pair_frames(points, pairs), slice(None), angles, offsets)


def draw_hands(
    points: np.ndarray,
    pairs: np.ndarray,
    batch: int,
    rng: np.random.Generator,
    half_depth: float,
    frames: PairFrames | None = None,
) -> HandDraws:
    """The sampler's random hands on pairs drawn uniformly from `pairs` (P, 2), each rolled U(0, 2 pi) about
    its closing axis and offset U(-half_depth, half_depth) [m] along its z axis, as `HandDraws`: `.poses()`
    builds their (batch, 4, 4) world_from_hand. frames: `pair_frames(points, pairs)` if the caller keeps them
    (the same poses, without recomputing each drawn pair's frame)."""
    index = rng.integers(0, len(pairs), batch)
    angles = rng.uniform(0.0, 2.0 * np.pi, batch)
    offsets = rng.uniform(-half_depth, half_depth, batch)
    if frames is None:
        frames, index = pair_frames(points, pairs[index]), np.arange(batch)
    return HandDraws(frames, index, np.cos(angles), np.sin(angles), offsets)


@functools.partial(jax.jit, static_argnames=("config",))
def _check(points, normals, mask, voxels, voxel_mask, poses, config: AntipodalConfig):
    def one(pose):
        result = antipodal_test(points, normals, mask, pose, config)
        collides = hand_collides(voxels, voxel_mask, pose, config.gripper)
        return result.antipodal & ~collides, result.left, result.right

    return jax.vmap(one)(poses)


def _bucket(n: int) -> int:
    return max(64, 1 << int(np.ceil(np.log2(max(n, 1)))))


def check_grasps(
    points: np.ndarray,
    normals: np.ndarray,
    world_from_hand: np.ndarray,
    config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
) -> tuple[np.ndarray, np.ndarray]:
    """Host wrapper: (B, 4, 4) poses -> ((B,) bool antipodal and collision-free, (B, 2) contact indices)."""
    n = len(points)
    padded_points, mask, padded_normals = pad_cloud(points, _bucket(n), np.asarray(normals, np.float32))
    voxels = voxel_downsample(points, config.collision_voxel)
    padded_voxels, voxel_mask = pad_cloud(voxels, _bucket(len(voxels)))
    batch = len(world_from_hand)
    size = _bucket(batch)
    poses = np.tile(np.eye(4, dtype=np.float32), (size, 1, 1))
    poses[:batch] = world_from_hand
    ok, left, right = _check(
        padded_points, padded_normals, mask, padded_voxels, voxel_mask, poses, config.antipodal
    )
    return np.asarray(ok)[:batch], np.stack([np.asarray(left), np.asarray(right)], axis=1)[:batch]


def sample_grasps(
    points: np.ndarray,
    normals: np.ndarray,
    n: int,
    rng: np.random.Generator | int,
    config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
    pairs: np.ndarray | None = None,
) -> GraspSamples:
    """Sample up to `n` antipodal, collision-free grasps on one cloud.

    points, normals: (N, 3) [m], outward unit normals, any frame (poses come back in it); rng: numpy
    Generator or seed; pairs: precomputed `sampler_pairs` (reused across planner iterations).
    Returns fewer than n grasps when the cloud admits few (after `config.max_rounds` rounds).
    """
    rng = np.random.default_rng(rng)
    points = np.asarray(points, np.float32)
    normals = np.asarray(normals, np.float32)
    if pairs is None:
        pairs = sampler_pairs(points, normals, rng, config)
    empty = GraspSamples(np.zeros((0, 4, 4)), np.zeros((0, 2), np.int64), 0)
    if n <= 0 or len(pairs) == 0:
        return empty
    rounds = sample_in_rounds(
        points, pairs, n, rng, config, lambda poses, _: check_grasps(points, normals, poses, config)
    )
    if not len(rounds.poses):
        return GraspSamples(empty.world_from_hand, empty.contacts, rounds.tested)
    return GraspSamples(rounds.poses, rounds.data.astype(np.int64), rounds.tested)


class SampledRounds(NamedTuple):
    """What `sample_in_rounds` returns: poses (<= n, 4, 4) kept, in candidate order; data: their per-pose
    check data (or None); tested: candidates drawn and checked; looked, passed: the candidates that the
    acceptance is measured on and how many of them passed (see `sample_in_rounds`)."""

    poses: np.ndarray
    data: np.ndarray | None
    tested: int
    looked: int
    passed: int

    @property
    def acceptance(self) -> float | None:
        """Measured fraction of candidates accepted (None if nothing was checked)."""
        return self.passed / self.looked if self.looked else None


def sample_in_rounds(
    points: np.ndarray,
    pairs: np.ndarray,
    n: int,
    rng: np.random.Generator,
    config: GraspSamplerConfig,
    check: Callable[[np.ndarray, int], tuple[np.ndarray, np.ndarray | None]],
    acceptance: float | None = None,
    max_candidates: int | None = None,
    frames: PairFrames | None = None,
    check_draws: bool = False,
) -> SampledRounds:
    """The sampler's rounds: draw hands on random `pairs` (a random roll about the closing axis and depth
    each) and keep, in candidate order, those that `check(poses (B, 4, 4), needed) -> (ok (B,) bool,
    per-pose data (B, ...) or None)` accepts, until n are kept, `max_candidates` candidates are drawn
    (None: no cap) or `config.max_rounds` rounds are done.

    `check` must answer every candidate up to its `needed`-th accepted one (later ones may be left False:
    they are never kept), so a check may stop early. Each round is sized from the acceptance measured so
    far in this call (before the first round: `acceptance`, e.g. measured by an earlier call on the same
    cloud, else `config.initial_acceptance`); the measurement counts candidates only up to the last one
    kept in a round that was filled, so it does not depend on how far a check looked beyond that.
    The random draws depend only on rng, pairs, n, `acceptance` and the check's answers up to there, so
    samplers with different checks that agree draw the same hands. frames: `pair_frames(points, pairs)`,
    kept by a caller that samples the same pairs again (same hands, less host work per round).
    check_draws: `check` receives the round's `HandDraws` instead of its poses and builds them itself (in
    blocks, each dispatched before the next is built: `gpp.planning.components.check_grasp_poses`); only
    the kept hands are then built here. The same hands either way.
    """
    half_depth = config.antipodal.half_extents[2]
    budget = config.max_rounds * config.max_batch if max_candidates is None else max(64, int(max_candidates))
    prior = config.initial_acceptance if acceptance is None else float(acceptance)
    kept_poses, kept_data = [], []
    drawn = looked = passed = kept = 0
    for _ in range(config.max_rounds):
        missing = n - kept
        if missing <= 0 or drawn >= budget:
            break
        rate = passed / looked if looked else prior
        batch = int(np.clip(np.ceil(1.3 * missing / max(rate, 1e-3)), 64, config.max_batch))
        batch = min(batch, budget - drawn)
        draws = draw_hands(points, pairs, batch, rng, half_depth, frames)
        poses = None if check_draws else draws.poses()
        ok, data = check(draws if check_draws else poses, missing)
        keep = np.flatnonzero(np.asarray(ok, bool))[:missing]
        drawn += batch
        looked += int(keep[-1]) + 1 if len(keep) == missing else batch
        passed += len(keep)
        kept_poses.append(draws.poses(keep) if poses is None else poses[keep])
        if data is not None:
            kept_data.append(np.asarray(data)[keep])
        kept += len(keep)
    poses = np.concatenate(kept_poses) if kept_poses else np.zeros((0, 4, 4))
    return SampledRounds(poses, np.concatenate(kept_data) if kept_data else None, drawn, looked, passed)


@functools.partial(jax.jit, static_argnames=("config",))
def antipodal_ok(points, normals, mask, poses, config: AntipodalConfig):
    """(B,) bool: the antipodal test alone on (B, 4, 4) poses over a padded cloud (mask marks real points),
    without the contact indices, which the planner does not use and which cost ~10x the test itself."""
    return jax.vmap(lambda pose: antipodal_test(points, normals, mask, pose, config).antipodal)(poses)


def rejection_counts(
    points: np.ndarray,
    normals: np.ndarray,
    n_candidates: int,
    rng: np.random.Generator | int,
    config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
    prune: bool = False,
    chunk: int = 512,
) -> dict[str, float]:
    """Why the sampler rejects candidates on one cloud: draw `n_candidates` hands as the sampler does (on
    `sampler_pairs`, pruned only if `prune`) and count, over all of them, how many fail the antipodal
    re-check and how many hit the collision voxels with each box (left finger, right finger, palm), with
    the sampler's grown boxes and with the bare ones (margin 0); plus how many pass both checks
    (`accepted`, margin as configured; `accepted_margin0`). Counts of hits are not exclusive.

    points, normals: (N, 3) [m]. Returns {name: count} with "candidates" and "pairs" (pairs drawn from).
    """
    rng = np.random.default_rng(rng)
    points = np.asarray(points, np.float32)
    normals = np.asarray(normals, np.float32)
    pairs = sampler_pairs(points, normals, rng, dataclasses.replace(config, prune_blocked_pairs=prune))
    out = {"pairs": float(len(pairs)), "candidates": float(n_candidates)}
    if not len(pairs) or n_candidates <= 0:
        return out
    poses = draw_hands(points, pairs, n_candidates, rng, config.antipodal.half_extents[2]).poses()
    padded_points, mask, padded_normals = pad_cloud(points, _bucket(len(points)), normals)
    antipodal = np.zeros(n_candidates, bool)
    for start in range(0, n_candidates, chunk):
        block = np.tile(np.eye(4, dtype=np.float32), (chunk, 1, 1))
        part = poses[start : start + chunk]
        block[: len(part)] = part
        ok = antipodal_ok(padded_points, padded_normals, mask, block, config.antipodal)
        antipodal[start : start + len(part)] = np.asarray(ok)[: len(part)]
    voxels = voxel_downsample(points, config.collision_voxel).astype(np.float64)
    grown = config.antipodal.gripper.collision_boxes()
    bare = GripperConfig.collision_boxes(config.antipodal.gripper)
    hits = {
        f"{name}{suffix}": np.zeros(n_candidates, bool)
        for name in ("left", "right", "palm")
        for suffix in ("", "_margin0")
    }
    for start in range(0, n_candidates, chunk):
        part = poses[start : start + chunk]
        local = np.einsum("bvk,bkj->bvj", voxels[None, :, :] - part[:, None, :3, 3], part[:, :3, :3])
        for boxes, suffix in ((grown, ""), (bare, "_margin0")):
            for (lo, hi), name in zip(boxes, ("left", "right", "palm"), strict=True):
                inside = np.all((local >= lo) & (local <= hi), axis=-1).any(axis=1)
                hits[f"{name}{suffix}"][start : start + len(part)] = inside
    collides = hits["left"] | hits["right"] | hits["palm"]
    collides0 = hits["left_margin0"] | hits["right_margin0"] | hits["palm_margin0"]
    out["not_antipodal"] = float((~antipodal).sum())
    out.update({f"hits_{k}": float(v.sum()) for k, v in hits.items()})
    out["fingers_only_rejected"] = float((antipodal & (hits["left"] | hits["right"]) & ~hits["palm"]).sum())
    out["accepted"] = float((antipodal & ~collides).sum())
    out["accepted_margin0"] = float((antipodal & ~collides0).sum())
    return out
