"""The antipodal grasp test of DESIGN.md, as a JAX kernel for one grasp on one cloud (vmapped in wrappers).

Cloud into the hand frame, keep the points in the closing region, contacts are the points within
`contact_width` of the smallest and of the largest y; antipodal iff some left/right contact pair (l, r) has
(l - r)/|l - r| . n_l >= cos(theta) and -(l - r)/|l - r| . n_r >= cos(theta) with outward normals.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from gpp.geometry.gripper import DEFAULT_GRIPPER, GripperConfig

_FAR = 1.0e3  # m, sentinel coordinate for points outside the closing region


@dataclasses.dataclass(frozen=True)
class AntipodalConfig:
    """Antipodal test parameters."""

    cone_half_angle_deg: float = 12.0  # friction cone half-angle; reference code (5.0 for blocks)
    contact_width: float = 0.001  # m, contacts lie within this of the extreme y; DESIGN.md
    max_contacts_per_side: int = 32  # contacts kept per finger (the ones nearest the finger); fixed shapes
    gripper: GripperConfig = DEFAULT_GRIPPER

    def __post_init__(self) -> None:
        if not 0.0 <= self.cone_half_angle_deg < 90.0:
            raise ValueError(f"cone_half_angle_deg must be in [0, 90), got {self.cone_half_angle_deg}")

    @property
    def cos_theta(self) -> float:
        return math.cos(math.radians(self.cone_half_angle_deg))

    @property
    def half_extents(self) -> tuple[float, float, float]:
        return self.gripper.closing_half_extents


DEFAULT_ANTIPODAL = AntipodalConfig()
BLOCKS_ANTIPODAL = AntipodalConfig(cone_half_angle_deg=5.0)  # reference code, blocks task


class AntipodalResult(NamedTuple):
    """Outcome of one antipodal test. Leading axes appear when vmapped.

    antipodal: bool, the test passed.
    has_contacts: bool, at least one point in the closing region.
    left, right: int32 indices (into the tested cloud) of the extreme contacts (smallest / largest y in the
        hand frame): the reference code's contact pair, used by the GQ and CU costs.
    cos_left, cos_right: cosines between the outward normal and the outward line of the extreme pair
        ((l - r)/|l - r| . n_l and (r - l)/|r - l| . n_r); -1 when there is no distinct pair.
    """

    antipodal: jnp.ndarray
    has_contacts: jnp.ndarray
    left: jnp.ndarray
    right: jnp.ndarray
    cos_left: jnp.ndarray
    cos_right: jnp.ndarray


def in_closing_region(points_hand: jnp.ndarray, half_extents: tuple[float, float, float]) -> jnp.ndarray:
    """(N, 3) points in the hand frame -> (N,) bool, inside the closed box of the closing region."""
    return jnp.all(jnp.abs(points_hand) <= jnp.asarray(half_extents, points_hand.dtype), axis=-1)


def hand_columns(world_from_hand: jnp.ndarray, points: jnp.ndarray, translate: bool = True):
    """(N, 3) -> three (N,) hand-frame coordinate columns (x, y, z). points may also be given as its three
    (N,) coordinate columns (a tuple): a caller that tests one cloud against many hands lays them out once,
    and each hand then reads contiguous columns instead of every third float (the same numbers).

    Written column by column on purpose: XLA on the CPU runs this ~10x faster than a batched (N,3)@(3,3)
    matmul inside vmap (measured, docs/geometry_costs.md).
    """
    r = world_from_hand[:3, :3]
    px, py, pz = points if isinstance(points, tuple) else (points[..., 0], points[..., 1], points[..., 2])
    if translate:
        t = world_from_hand[:3, 3]
        px, py, pz = px - t[0], py - t[1], pz - t[2]
    return tuple(px * r[0, j] + py * r[1, j] + pz * r[2, j] for j in range(3))


def columns_in_region(cols, half_extents) -> jnp.ndarray:
    """Hand-frame columns (x, y, z), each (...,), -> bool (...,): inside the closed box of half extents."""
    hx, hy, hz = half_extents
    x, y, z = cols
    return (jnp.abs(x) <= hx) & (jnp.abs(y) <= hy) & (jnp.abs(z) <= hz)


_inside = columns_in_region  # old private name, still imported by gpp.evaluation.episodes


def closing_region_rows(
    cols, mask: jnp.ndarray, half_extents: tuple[float, float, float], num_points: int
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """The cloud rows that make a grasp's fixed-size input (the SP grasp network's), and their count.

    cols: hand-frame columns (x, y, z), each (N,); mask: (N,) bool valid rows. Returns rows (num_points,)
    int32 and count () int32, the valid points inside the closed closing region. count <= num_points: every
    inside point, in index order, repeated cyclically (rows 0..count-1 hold each once, which lets a
    max-pool network run on the first count rows alone); count > num_points: an even subset, the inside
    point of rank floor(k * count / num_points) for row k. count == 0: row 0 (callers zero the input).
    The SP data (`gpp.perception.success.grasp_encoding`) and the planner's SP cost
    (`gpp.costs.sp.grasp_input_and_count`) both take their rows from here, through `closing_region_input`,
    so that a network scores at planning time the same points it was trained on.
    """
    inside = mask & columns_in_region(cols, half_extents)
    count = jnp.sum(inside.astype(jnp.int32))
    order = jnp.nonzero(inside, size=inside.shape[0], fill_value=0)[0]
    k = jnp.arange(num_points)
    size = jnp.maximum(count, 1)
    rank = jnp.where(count > num_points, (k * size) // num_points, k % size)
    return order[rank].astype(jnp.int32), count


def closing_region_input(
    world_from_hand: jnp.ndarray,
    points: jnp.ndarray,
    mask: jnp.ndarray,
    half_extents: tuple[float, float, float],
    num_points: int,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """A grasp's fixed-size input: (num_points, 3) hand-frame points of `closing_region_rows` (zeros when
    the region is empty), the () int32 inside count, and the (num_points,) cloud rows (to gather per-point
    values beside them). The one encoding of the SP data (`gpp.perception.success.grasp_encoding`) and of
    the planner's SP cost (`gpp.costs.sp.grasp_input_and_count`)."""
    cols = hand_columns(world_from_hand, points)
    rows, count = closing_region_rows(cols, mask, half_extents, num_points)
    hand = jnp.stack([c[rows] for c in cols], axis=-1)
    return jnp.where(count > 0, hand, 0.0), count, rows


def cone_pairs(left, right, left_ok, right_ok, cos_theta: float):
    """Every left/right contact pair's antipodal test.

    left/right: tuples (px, py, pz, nx, ny, nz) of (K, ...) hand-frame columns (trailing axes, e.g. M shape
    samples, broadcast); left_ok/right_ok: (K, ...) bool. Returns (ok (K, K, ...) bool, length2, dot_l,
    dot_r): the pair is a contact on both sides and the line between them lies in both friction cones.
    The cone tests are evaluated without square roots or divisions (d . n >= c |d| as d . n >= 0 and
    (d . n)^2 >= c^2 |d|^2, valid for c >= 0), which halves the time of this, the hottest loop.
    """
    lx, ly, lz, lnx, lny, lnz = left
    rx, ry, rz, rnx, rny, rnz = right
    dx, dy, dz = lx[:, None] - rx[None, :], ly[:, None] - ry[None, :], lz[:, None] - rz[None, :]
    length2 = dx * dx + dy * dy + dz * dz
    dot_l = dx * lnx[:, None] + dy * lny[:, None] + dz * lnz[:, None]
    dot_r = -(dx * rnx[None, :] + dy * rny[None, :] + dz * rnz[None, :])
    c2 = cos_theta * cos_theta * length2
    ok = (
        left_ok[:, None]
        & right_ok[None, :]
        & (length2 > 0.0)
        & (dot_l >= 0.0)
        & (dot_r >= 0.0)
        & (dot_l * dot_l >= c2)
        & (dot_r * dot_r >= c2)
    )
    return ok, length2, dot_l, dot_r


def _pair_test(left, right, left_ok, right_ok, cos_theta: float):
    """left/right: tuples (px, py, pz, nx, ny, nz) of (K,) columns -> (any antipodal pair, cos_l, cos_r of
    the first pair)."""
    ok, length2, dot_l, dot_r = cone_pairs(left, right, left_ok, right_ok, cos_theta)
    first_length = jnp.sqrt(length2[0, 0])
    first = first_length > 0.0
    safe = jnp.where(first, first_length, 1.0)
    return (
        jnp.any(ok),
        jnp.where(first, dot_l[0, 0] / safe, -1.0),
        jnp.where(first, dot_r[0, 0] / safe, -1.0),
    )


def _gather_columns(world_from_hand, points, normals, mask, idx):
    """Gather rows `idx` of the (unbatched) cloud and map them into the hand frame.

    Gathering from the raw cloud and transforming again is ~25x faster on the CPU than gathering from
    arrays computed inside vmap (XLA's batched gather); measured, docs/geometry_costs.md.
    """
    p = jnp.take(points, idx, axis=0, mode="clip")
    n = jnp.take(normals, idx, axis=0, mode="clip")
    m = jnp.take(mask, idx, axis=0, mode="clip")
    return hand_columns(world_from_hand, p), hand_columns(world_from_hand, n, translate=False), m


def contacts_and_pairs(left, right, y_min, y_max, config: AntipodalConfig):
    """Pair test on gathered contact pools.

    left, right: ((x, y, z), (nx, ny, nz), mask) hand-frame columns (K,) of the candidate contacts of each
    finger; y_min, y_max: extremes of the in-region points. Returns (antipodal, cos_l, cos_r of the first
    pool entries).
    """
    (lcols, lncols, lmask), (rcols, rncols, rmask) = left, right
    left_ok = (
        lmask & columns_in_region(lcols, config.half_extents) & (lcols[1] <= y_min + config.contact_width)
    )
    right_ok = (
        rmask & columns_in_region(rcols, config.half_extents) & (rcols[1] >= y_max - config.contact_width)
    )
    return _pair_test(lcols + lncols, rcols + rncols, left_ok, right_ok, config.cos_theta)


def antipodal_test(
    points: jnp.ndarray,
    normals: jnp.ndarray,
    mask: jnp.ndarray,
    world_from_hand: jnp.ndarray,
    config: AntipodalConfig = DEFAULT_ANTIPODAL,
) -> AntipodalResult:
    """Antipodal test of one grasp on one cloud.

    points, normals: (N, 3) float32 in the cloud's frame ("world") [m], outward unit normals;
    mask: (N,) bool; world_from_hand: (4, 4) hand pose in that frame. At most
    `config.max_contacts_per_side` contacts per finger (those nearest the finger) enter the pair test.
    """
    k = min(config.max_contacts_per_side, points.shape[0])
    cols = hand_columns(world_from_hand, points)
    inside = mask & columns_in_region(cols, config.half_extents)
    y = cols[1]
    # Extremes by reduction: reading top_k's values instead makes XLA-CPU 10x slower here (measured).
    y_min = jnp.min(jnp.where(inside, y, _FAR))
    y_max = jnp.max(jnp.where(inside, y, -_FAR))
    left_idx = jax.lax.top_k(-jnp.where(inside, y, _FAR), k)[1]
    right_idx = jax.lax.top_k(jnp.where(inside, y, -_FAR), k)[1]
    left = _gather_columns(world_from_hand, points, normals, mask, left_idx)
    right = _gather_columns(world_from_hand, points, normals, mask, right_idx)
    antipodal, cos_l, cos_r = contacts_and_pairs(left, right, y_min, y_max, config)
    has = jnp.any(inside)
    return AntipodalResult(
        antipodal=antipodal & has,
        has_contacts=has,
        left=left_idx[0].astype(jnp.int32),
        right=right_idx[0].astype(jnp.int32),
        cos_left=jnp.where(has, cos_l, -1.0),
        cos_right=jnp.where(has, cos_r, -1.0),
    )


def antipodal_batch(
    points: jnp.ndarray,
    normals: jnp.ndarray,
    mask: jnp.ndarray,
    world_from_hand: jnp.ndarray,
    config: AntipodalConfig = DEFAULT_ANTIPODAL,
) -> AntipodalResult:
    """`antipodal_test` over (G, 4, 4) grasps on one (N, 3) cloud -> fields with leading axis G."""
    return jax.vmap(lambda pose: antipodal_test(points, normals, mask, pose, config))(world_from_hand)


def antipodal_over_samples(
    points: jnp.ndarray,
    normals: jnp.ndarray,
    mask: jnp.ndarray,
    world_from_hand: jnp.ndarray,
    config: AntipodalConfig = DEFAULT_ANTIPODAL,
) -> jnp.ndarray:
    """Dense reference layout: (M, N, 3) shape samples x (G, 4, 4) grasps -> (G, M) bool antipodal.

    Every test touches all N points; `gpp.costs.mc` uses a gathered-candidate kernel that is much faster.
    """
    per_sample = jax.vmap(lambda p, n, m: antipodal_batch(p, n, m, world_from_hand, config).antipodal)
    return per_sample(points, normals, mask).T
