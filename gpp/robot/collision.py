"""Collision model of the UR5 and its gripper, and batched checks against clouds, table and packing box.

The arm is a chain of capsules tight around the UR5 links (in DH link frames), the gripper is boxes in
the hand frame (the two fingers and the palm of `gpp.geometry.gripper` plus the 2F-85 body up to the
flange). Obstacles are voxelised point clouds in the world frame, padded to a fixed size with points far
away so that one compiled kernel serves any cloud up to that size. Every check is a pure JAX kernel for one
configuration; `collision_free` vmaps it.
"""

from __future__ import annotations

import dataclasses
import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from gpp import frames
from gpp.geometry.cloud import voxel_downsample
from gpp.geometry.gripper import DEFAULT_GRIPPER
from gpp.robot.kinematics import FLANGE_FROM_HAND, UR5_A, UR5_D, link_frames_single

FAR_AWAY = 1.0e3  # m, where padding points of an obstacle cloud sit (never near the arm)


@dataclasses.dataclass(frozen=True)
class Capsule:
    """A segment swept by a sphere: endpoints [m] in DH frame `frame` (0 = base, 6 = flange)."""

    name: str
    frame: int
    start: tuple[float, float, float]
    end: tuple[float, float, float]
    radius: float


_D1, _, _, _D4, _D5, _D6 = UR5_D
_A2, _A3 = -UR5_A[1], -UR5_A[2]  # 0.425, 0.39225 (link lengths, positive)
_SHOULDER_OFFSET = 0.13585  # m, upper arm plane along the shoulder axis (UR5 URDF shoulder_lift origin)
_ELBOW_OFFSET = 0.01615  # m, forearm plane: 0.13585 - 0.1197 (UR5 URDF elbow origin); + 0.093 = d4

# In DH frames 1-3 the z axis is the shoulder / elbow / wrist-1 axis and the links lie in planes z = const;
# the link from joint i to joint i+1 runs along -x of frame i from x = |a_i| to 0. Radii are those of the
# UR5's housings (size-3 joints ~0.12 m across, size-1 wrist joints ~0.09 m, tubes 0.09 / 0.08 m).
ARM_CAPSULES: tuple[Capsule, ...] = (
    Capsule("base", 0, (0.0, 0.0, 0.0), (0.0, 0.0, _D1), 0.075),
    Capsule("shoulder", 1, (0.0, 0.0, -0.02), (0.0, 0.0, _SHOULDER_OFFSET), 0.06),
    Capsule("upper_arm", 2, (_A2, 0.0, _SHOULDER_OFFSET), (0.0, 0.0, _SHOULDER_OFFSET), 0.054),
    Capsule("elbow", 2, (0.0, 0.0, _ELBOW_OFFSET), (0.0, 0.0, _SHOULDER_OFFSET), 0.05),
    Capsule("forearm", 3, (_A3, 0.0, _ELBOW_OFFSET), (0.0, 0.0, _ELBOW_OFFSET), 0.04),
    Capsule("wrist_1", 3, (0.0, 0.0, _ELBOW_OFFSET), (0.0, 0.0, _D4), 0.045),
    Capsule("wrist_2", 4, (0.0, 0.0, 0.0), (0.0, 0.0, _D5), 0.045),
    Capsule("wrist_3", 5, (0.0, 0.0, 0.0), (0.0, 0.0, _D6 - 0.04), 0.04),
)
CAPSULE_INDEX = {c.name: i for i, c in enumerate(ARM_CAPSULES)}
# Capsules that move with the joints and are checked against the environment; the base never moves and
# the workcell keeps the table and fixtures away from it. wrist_3 is symmetric about the flange axis, so
# it depends on the flange pose only ("hand part" below), not on q6.
_ARM_ENV = tuple(
    CAPSULE_INDEX[n] for n in ("shoulder", "upper_arm", "elbow", "forearm", "wrist_1", "wrist_2")
)
_WRIST_3 = CAPSULE_INDEX["wrist_3"]

# The gripper body: the Robotiq 2F-85 housing and coupling between the palm slab and the flange, hand frame
# [min corner, max corner] m. (Not in gpp.geometry.gripper, which describes the closing region only.)
_HX, _HY, _HZ = DEFAULT_GRIPPER.closing_half_extents
_PALM_TOP = _HZ + DEFAULT_GRIPPER.palm_thickness
GRIPPER_BODY_BOX = np.array([[-0.03, -0.045, _PALM_TOP], [0.03, 0.045, DEFAULT_GRIPPER.flange_offset]])
GRIPPER_BOXES = np.concatenate([DEFAULT_GRIPPER.collision_boxes(), GRIPPER_BODY_BOX[None]], axis=0)
"""(4, 2, 3) gripper collision boxes, hand frame [m]: left finger, right finger, palm, body."""
CLOSING_REGION = np.array([[-_HX, -_HY, -_HZ], [_HX, _HY, _HZ]])
"""(2, 3) closing region [min, max], hand frame [m]."""

# For self-collision the gripper is one capsule along the hand z axis covering fingers, palm and body.
_GRIPPER_CAPSULE = ((0.0, 0.0, -_HZ + 0.01), (0.0, 0.0, DEFAULT_GRIPPER.flange_offset - 0.03), 0.055)
_SELF_PAIRS = tuple(
    (CAPSULE_INDEX[a], b if b == "gripper" else CAPSULE_INDEX[b])
    for a, others in (
        ("base", ("forearm", "wrist_1", "wrist_2", "wrist_3", "gripper")),
        ("shoulder", ("forearm", "wrist_1", "wrist_2", "wrist_3", "gripper")),
        ("upper_arm", ("wrist_1", "wrist_2", "wrist_3", "gripper")),
        ("elbow", ("wrist_2", "wrist_3", "gripper")),
        ("forearm", ("wrist_3", "gripper")),
    )
    for b in others
)


def packing_box_aabbs() -> np.ndarray:
    """(5, 2, 3) floor and walls of the packing box [min, max], world frame [m] (as `gpp.sim.world`)."""
    (cx, cy), (ix, iy, iz), wall = frames.PACKING_BOX_XY, frames.PACKING_BOX_INTERIOR, frames.PACKING_BOX_WALL
    z0, top = frames.TABLE_Z, frames.TABLE_Z + wall + iz
    ox, oy = ix / 2 + wall, iy / 2 + wall
    return np.array(
        [
            [[cx - ox, cy - oy, z0], [cx + ox, cy + oy, z0 + wall]],
            [[cx - ox, cy - oy, z0 + wall], [cx - ix / 2, cy + oy, top]],
            [[cx + ix / 2, cy - oy, z0 + wall], [cx + ox, cy + oy, top]],
            [[cx - ix / 2, cy - oy, z0 + wall], [cx + ix / 2, cy - iy / 2, top]],
            [[cx - ix / 2, cy + iy / 2, z0 + wall], [cx + ix / 2, cy + oy, top]],
        ]
    )


@dataclasses.dataclass(frozen=True)
class CollisionConfig:
    """What the collision checks test and with which clearances [m]. Hashable: pass it as a static arg."""

    table_z: float = frames.TABLE_Z  # m, table top; reference code
    packing_box: bool = True  # check the packing box fixture (present in the packing task)
    self_collision: bool = True  # non-adjacent arm links and the gripper against each other
    point_margin: float = 0.005  # m, clearance to obstacle points (half the 1 cm voxel of `make_obstacles`)
    table_margin: float = 0.0  # m, clearance above the table top (fingers may touch it)
    fixture_margin: float = 0.0  # m, clearance to the packing box walls and floor
    self_margin: float = 0.0  # m, clearance between non-adjacent links
    attached_clearance: float = 0.003  # m, held-object points to obstacle points
    attached_table_tolerance: float = (
        0.005  # m, held-object points may sink this far (places touch the table)
    )


DEFAULT_COLLISION = CollisionConfig()


# ----------------------------------------------------------------------------------------------- obstacles


def make_obstacles(
    clouds: list[np.ndarray] | np.ndarray, voxel_size: float = 0.01, pad_multiple: int = 256
) -> np.ndarray:
    """Host: obstacle clouds (world frame [m]) -> (N, 3) float32 voxelised points, padded far away.

    The clouds are merged and voxelised (centroid per occupied voxel); N is rounded up to a multiple of
    `pad_multiple` so that kernels compiled for one scene serve the next without recompiling. Padding points
    sit at FAR_AWAY and never collide.
    """
    if isinstance(clouds, np.ndarray):
        clouds = [clouds]
    parts = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in clouds]
    merged = np.concatenate(parts, axis=0) if parts else np.zeros((0, 3))
    if not np.all(np.isfinite(merged)):
        raise ValueError("obstacle clouds contain non-finite coordinates")
    points = voxel_downsample(merged, voxel_size) if len(merged) else merged.astype(np.float32)
    n = max(pad_multiple, int(math.ceil(len(points) / pad_multiple)) * pad_multiple)
    out = np.full((n, 3), FAR_AWAY, np.float32)
    out[: len(points)] = points
    return out


def no_obstacles(n: int = 256) -> np.ndarray:
    """(n, 3) padding-only obstacle array: nothing but the table (and box) to collide with."""
    return np.full((n, 3), FAR_AWAY, np.float32)


# ----------------------------------------------------------------------------------------------- geometry


def _capsule_arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    frames_idx = np.array([c.frame for c in ARM_CAPSULES])
    ends = np.array([[c.start, c.end] for c in ARM_CAPSULES])
    radii = np.array([c.radius for c in ARM_CAPSULES])
    return frames_idx, ends, radii


_CAPSULE_FRAMES, _CAPSULE_ENDS, CAPSULE_RADII = _capsule_arrays()


def arm_segments(q: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(6,) joint angles -> (capsule segments (C, 2, 3) world frame [m], world_from_hand (4, 4))."""
    link_frames = link_frames_single(q)
    per_capsule = link_frames[_CAPSULE_FRAMES]  # (C, 4, 4)
    ends = jnp.asarray(_CAPSULE_ENDS, q.dtype)
    segments = jnp.einsum("cij,ckj->cki", per_capsule[:, :3, :3], ends) + per_capsule[:, None, :3, 3]
    world_from_hand = link_frames[-1] @ jnp.asarray(FLANGE_FROM_HAND, q.dtype)
    return segments, world_from_hand


def _point_segment_sq(points: jnp.ndarray, a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Squared distances (N,) from points (N,3) to segment a-b."""
    ab = b - a
    t = jnp.clip(((points - a) @ ab) / jnp.maximum(ab @ ab, 1e-12), 0.0, 1.0)
    closest = a + t[:, None] * ab
    return jnp.sum((points - closest) ** 2, axis=1)


def capsules_clear_of_points(
    segments: jnp.ndarray, radii: jnp.ndarray, points: jnp.ndarray, margin: float
) -> jnp.ndarray:
    """True iff every point (N,3) is farther than radius + margin from every capsule (C,2,3), (C,).

    Written as two (N,3) x (3,C) products plus elementwise work on (N,C), so that batches of configurations
    become one matrix product against the shared cloud: with u = p - a, s = u . ab, t = clip(s / |ab|^2),
    |p - (a + t ab)|^2 = |u|^2 - 2 t s + t^2 |ab|^2.
    """
    a = segments[:, 0]
    ab = segments[:, 1] - a
    length_sq = jnp.maximum(jnp.sum(ab * ab, axis=1), 1e-12)
    s = points @ ab.T - jnp.sum(a * ab, axis=1)  # (N, C)
    u_sq = jnp.sum(points * points, axis=1)[:, None] - 2.0 * points @ a.T + jnp.sum(a * a, axis=1)
    t = jnp.clip(s / length_sq, 0.0, 1.0)
    d_sq = u_sq - 2.0 * t * s + t * t * length_sq
    return jnp.all(d_sq > (radii + margin) ** 2)


def _points_in_boxes(points_local: jnp.ndarray, boxes: jnp.ndarray, margin: float) -> jnp.ndarray:
    """(N,3) points in the boxes' frame, (B,2,3) boxes -> bool, any point inside any box grown by margin."""
    inside = (points_local[None] >= boxes[:, None, 0] - margin) & (
        points_local[None] <= boxes[:, None, 1] + margin
    )
    return jnp.any(jnp.all(inside, axis=-1))


def _segment_aabb_distance(a: jnp.ndarray, b: jnp.ndarray, box: jnp.ndarray) -> jnp.ndarray:
    """Exact distance [m] from segment a-b to an axis-aligned box (2,3).

    Along the segment p(t) = a + t (b - a) the squared distance is a sum over axes of (p_i - bound_i)^2 for
    the axes where p is outside the slab: piecewise quadratic with breaks where p_i crosses a slab face.
    Between consecutive breaks the active axes are fixed, so the minimum of each piece is its quadratic's
    vertex clipped to the piece; the overall minimum is the least of these.
    """
    d = b - a
    safe = jnp.where(jnp.abs(d) > 1e-12, d, 1e-12)
    crossings = jnp.clip(jnp.concatenate([(box[0] - a) / safe, (box[1] - a) / safe]), 0.0, 1.0)
    breaks = jnp.sort(jnp.concatenate([jnp.zeros(1, a.dtype), crossings, jnp.ones(1, a.dtype)]))  # (8,)
    lo, hi = breaks[:-1], breaks[1:]
    mid = a[None] + (0.5 * (lo + hi))[:, None] * d[None]  # (7, 3) one point inside each piece
    below, above = mid < box[0], mid > box[1]
    bound = jnp.where(below, box[0], jnp.where(above, box[1], 0.0))
    active = below | above
    # minimise sum_active (a_i + t d_i - bound_i)^2 over t in [lo, hi]
    offset = jnp.where(active, a[None] - bound, 0.0)
    slope = jnp.where(active, d[None], 0.0)
    vertex = -jnp.sum(offset * slope, axis=1) / jnp.maximum(jnp.sum(slope * slope, axis=1), 1e-12)
    t = jnp.clip(vertex, lo, hi)
    p = a[None] + t[:, None] * d[None]
    gap = jnp.maximum(jnp.maximum(box[0] - p, p - box[1]), 0.0)
    return jnp.sqrt(jnp.min(jnp.sum(gap * gap, axis=1)))


def _obb_aabb_overlap(world_from_box: jnp.ndarray, half: jnp.ndarray, box: jnp.ndarray, margin: float):
    """Separating-axis test: oriented box (centre frame (4,4), half extents (3,)) vs AABB (2,3) grown by
    margin -> True iff they overlap."""
    rot, centre = world_from_box[:3, :3], world_from_box[:3, 3]
    aabb_centre, aabb_half = 0.5 * (box[0] + box[1]), 0.5 * (box[1] - box[0]) + margin
    axes = jnp.concatenate(
        [
            jnp.eye(3, dtype=rot.dtype),
            rot.T,
            jnp.cross(jnp.eye(3, dtype=rot.dtype)[:, None, :], rot.T[None, :, :]).reshape(9, 3),
        ]
    )
    norms = jnp.linalg.norm(axes, axis=1)
    axes = axes / jnp.maximum(norms, 1e-9)[:, None]
    delta = jnp.abs(axes @ (centre - aabb_centre))
    radius_aabb = jnp.abs(axes) @ aabb_half
    radius_obb = jnp.abs(axes @ rot) @ half
    separated = (delta > radius_aabb + radius_obb) & (norms > 1e-6)
    return ~jnp.any(separated)


def _box_frames(world_from_hand: jnp.ndarray, boxes: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Hand-frame boxes (B,2,3) -> (B,4,4) world_from_box-centre frames, (B,3) half extents."""
    centres = 0.5 * (boxes[:, 0] + boxes[:, 1])
    half = 0.5 * (boxes[:, 1] - boxes[:, 0])
    world_centres = centres @ world_from_hand[:3, :3].T + world_from_hand[:3, 3]
    frames_ = jnp.tile(world_from_hand[None], (boxes.shape[0], 1, 1))
    frames_ = frames_.at[:, :3, 3].set(world_centres)
    return frames_, half


def _segment_segment_sq(p1, q1, p2, q2):
    """Squared distance between segments p1-q1 and p2-q2 (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    c, b = d1 @ r, d1 @ d2
    denom = a * e - b * b
    s = jnp.where(denom > 1e-12, jnp.clip((b * f - c * e) / jnp.maximum(denom, 1e-12), 0.0, 1.0), 0.0)
    t = (b * s + f) / jnp.maximum(e, 1e-12)
    s = jnp.where(
        t < 0.0,
        jnp.clip(-c / jnp.maximum(a, 1e-12), 0.0, 1.0),
        jnp.where(t > 1.0, jnp.clip((b - c) / jnp.maximum(a, 1e-12), 0.0, 1.0), s),
    )
    t = jnp.clip(t, 0.0, 1.0)
    diff = (p1 + d1 * s) - (p2 + d2 * t)
    return diff @ diff


# ----------------------------------------------------------------------------------------------- checks


def hand_collision_free(
    world_from_hand: jnp.ndarray,
    obstacles: jnp.ndarray,
    config: CollisionConfig = DEFAULT_COLLISION,
    attached_hand: jnp.ndarray | None = None,
    inflation: jnp.ndarray | float = 0.0,
) -> jnp.ndarray:
    """The parts that depend on the flange pose only: gripper boxes, wrist-3 capsule, held object.

    world_from_hand: (4,4); obstacles: (N,3) world [m]; attached_hand: optional (M,3) held-object points in
    the hand frame; inflation: extra clearance [m] to obstacle points (motion checks; not to table/box).
    Returns a bool scalar: True iff none of them hits an obstacle point, the table or the packing box.
    """
    dtype = world_from_hand.dtype
    boxes = jnp.asarray(GRIPPER_BOXES, dtype)
    hand_from_world_r = world_from_hand[:3, :3].T
    local = (obstacles - world_from_hand[:3, 3]) @ hand_from_world_r.T
    ok = ~_points_in_boxes(local, boxes, (config.point_margin + inflation))
    # Table: every box corner above the table.
    corner_points = jnp.stack(
        [
            jnp.stack([boxes[:, i, 0], boxes[:, j, 1], boxes[:, k, 2]], -1)
            for i in (0, 1)
            for j in (0, 1)
            for k in (0, 1)
        ],
        axis=1,
    ).reshape(-1, 3)
    corner_world = corner_points @ world_from_hand[:3, :3].T + world_from_hand[:3, 3]
    ok &= jnp.min(corner_world[:, 2]) >= config.table_z + config.table_margin
    # Wrist 3: from the flange back along the flange axis.
    flange = world_from_hand @ jnp.asarray(np.linalg.inv(FLANGE_FROM_HAND), dtype)
    wrist3 = ARM_CAPSULES[_WRIST_3]
    ends = jnp.asarray(np.array([wrist3.start, wrist3.end]) - np.array([0.0, 0.0, UR5_D[5]]), dtype)
    segment = ends @ flange[:3, :3].T + flange[:3, 3]
    ok &= capsules_clear_of_points(
        segment[None], jnp.asarray([wrist3.radius], dtype), obstacles, (config.point_margin + inflation)
    )
    ok &= jnp.min(segment[:, 2]) - wrist3.radius >= config.table_z + config.table_margin
    if config.packing_box:
        aabbs = jnp.asarray(packing_box_aabbs(), dtype)
        box_frames, half = _box_frames(world_from_hand, boxes)
        overlaps = jax.vmap(
            lambda f, h: jax.vmap(lambda b: _obb_aabb_overlap(f, h, b, config.fixture_margin))(aabbs)
        )(box_frames, half)
        ok &= ~jnp.any(overlaps)
        wrist_distance = jax.vmap(lambda b: _segment_aabb_distance(segment[0], segment[1], b))(aabbs)
        ok &= jnp.all(wrist_distance > wrist3.radius + config.fixture_margin)
    if attached_hand is not None:
        held = attached_hand @ world_from_hand[:3, :3].T + world_from_hand[:3, 3]
        ok &= jnp.min(held[:, 2]) >= config.table_z - config.attached_table_tolerance
        d2 = jnp.sum(held**2, 1)[:, None] + jnp.sum(obstacles**2, 1)[None, :] - 2.0 * held @ obstacles.T
        ok &= jnp.min(d2) > (config.attached_clearance + inflation) ** 2
        if config.packing_box:
            inside = (held[None] > jnp.asarray(packing_box_aabbs()[:, None, 0], dtype)) & (
                held[None] < jnp.asarray(packing_box_aabbs()[:, None, 1], dtype)
            )
            ok &= ~jnp.any(jnp.all(inside, axis=-1))
    return ok


def arm_collision_free(
    q: jnp.ndarray,
    obstacles: jnp.ndarray,
    config: CollisionConfig = DEFAULT_COLLISION,
    inflation: jnp.ndarray | float = 0.0,
    self_inflation: jnp.ndarray | float = 0.0,
) -> jnp.ndarray:
    """The parts that depend on the joint angles: links shoulder..wrist-2 and self-collision. Bool scalar.

    inflation / self_inflation [m]: extra clearance to obstacle points / between links (motion checks)."""
    segments, world_from_hand = arm_segments(q)
    radii = jnp.asarray(CAPSULE_RADII, q.dtype)
    env = jnp.asarray(_ARM_ENV)
    ok = capsules_clear_of_points(segments[env], radii[env], obstacles, config.point_margin + inflation)
    lowest = jnp.minimum(segments[env, 0, 2], segments[env, 1, 2]) - radii[env]
    ok &= jnp.all(lowest >= config.table_z + config.table_margin)
    if config.packing_box:
        aabbs = jnp.asarray(packing_box_aabbs(), q.dtype)
        distances = jax.vmap(lambda s: jax.vmap(lambda b: _segment_aabb_distance(s[0], s[1], b))(aabbs))(
            segments[env]
        )
        ok &= jnp.all(distances > radii[env][:, None] + config.fixture_margin)
    if config.self_collision:
        g_start, g_end, g_radius = _GRIPPER_CAPSULE
        g = (
            jnp.asarray(np.array([g_start, g_end]), q.dtype) @ world_from_hand[:3, :3].T
            + world_from_hand[:3, 3]
        )
        # Pair table: the gripper capsule is appended as index C of an extended capsule list.
        all_segments = jnp.concatenate([segments, g[None]], axis=0)
        all_radii = jnp.concatenate([radii, jnp.asarray([g_radius], q.dtype)])
        first = jnp.asarray([i for i, _ in _SELF_PAIRS])
        second = jnp.asarray([len(ARM_CAPSULES) if j == "gripper" else j for _, j in _SELF_PAIRS])
        d2 = jax.vmap(lambda a, b: _segment_segment_sq(a[0], a[1], b[0], b[1]))(
            all_segments[first], all_segments[second]
        )
        ok &= jnp.all(d2 > (all_radii[first] + all_radii[second] + config.self_margin + self_inflation) ** 2)
    return ok


def config_collision_free(
    q: jnp.ndarray,
    obstacles: jnp.ndarray,
    config: CollisionConfig = DEFAULT_COLLISION,
    attached_hand: jnp.ndarray | None = None,
    inflation: jnp.ndarray | float = 0.0,
    self_inflation: jnp.ndarray | float = 0.0,
) -> jnp.ndarray:
    """One configuration (6,) [rad] against obstacles (N,3) world [m], table, box, itself -> bool scalar.

    inflation [m] grows the clearances to obstacle points, self_inflation those between links; motion
    checks use them to cover the robot's displacement between two checked states. The table and the
    packing box, where grasps and places make contact, are checked without.
    """
    _, world_from_hand = arm_segments(q)
    return arm_collision_free(q, obstacles, config, inflation, self_inflation) & hand_collision_free(
        world_from_hand, obstacles, config, attached_hand, inflation
    )


def collision_free(
    q: jnp.ndarray,
    obstacles: jnp.ndarray,
    config: CollisionConfig = DEFAULT_COLLISION,
    attached_hand: jnp.ndarray | None = None,
    batch_size: int = 64,
    inflation: jnp.ndarray | None = None,
    self_inflation: jnp.ndarray | None = None,
) -> jnp.ndarray:
    """Batched: q (..., 6) [rad] -> (...,) bool collision-free. obstacles (N,3) world [m] shared by all.

    inflation, self_inflation: optional (...,) extra clearances per configuration [m] (see
    `config_collision_free`).
    Configurations are checked `batch_size` at a time (lax.map) so that the (batch, N, capsules) work
    arrays stay small whatever the number of configurations. Jitted once per shape and config.
    """
    q = jnp.asarray(q)
    if not jnp.issubdtype(q.dtype, jnp.floating):
        q = q.astype(jnp.float32)
    flat = q.reshape(-1, 6)
    n = flat.shape[0]
    batch = max(1, min(batch_size, n))
    extra = jnp.zeros(n, q.dtype) if inflation is None else jnp.asarray(inflation, q.dtype).reshape(n)
    extra_self = (
        jnp.zeros(n, q.dtype) if self_inflation is None else jnp.asarray(self_inflation, q.dtype).reshape(n)
    )
    obstacles = jnp.asarray(obstacles, q.dtype)
    attached = None if attached_hand is None else jnp.asarray(attached_hand, q.dtype)
    out = _collision_free_flat(
        pad_to_multiple(flat, batch),
        pad_to_multiple(extra, batch),
        pad_to_multiple(extra_self, batch),
        obstacles,
        attached,
        config,
        batch,
    )
    return out[:n].reshape(q.shape[:-1])


@partial(jax.jit, static_argnames=("config", "batch_size"))
def _collision_free_flat(q, inflation, self_inflation, obstacles, attached, config, batch_size):
    def check(args):
        return config_collision_free(args[0], obstacles, config, attached, args[1], args[2])

    return jax.lax.map(check, (q, inflation, self_inflation), batch_size=batch_size)


def pad_to_multiple(rows: jnp.ndarray, multiple: int) -> jnp.ndarray:
    """Repeat the first row of (n, ...) until n is a multiple of `multiple` (lax.map then compiles once)."""
    n = rows.shape[0]
    extra = (-n) % multiple
    if extra == 0:
        return rows
    return jnp.concatenate([rows, jnp.repeat(rows[:1], extra, axis=0)], axis=0)


def closing_region_empty(
    world_from_hand: jnp.ndarray, obstacles: jnp.ndarray, config: CollisionConfig = DEFAULT_COLLISION
):
    """True iff no obstacle point (N,3) and no packing-box wall lies in the closing region (DESIGN.md)."""
    dtype = world_from_hand.dtype
    region = jnp.asarray(CLOSING_REGION, dtype)
    local = (obstacles - world_from_hand[:3, 3]) @ world_from_hand[:3, :3]
    ok = ~_points_in_boxes(local, region[None], 0.0)
    if config.packing_box:
        box_frames, half = _box_frames(world_from_hand, region[None])
        aabbs = jnp.asarray(packing_box_aabbs(), dtype)
        ok &= ~jnp.any(jax.vmap(lambda b: _obb_aabb_overlap(box_frames[0], half[0], b, 0.0))(aabbs))
    return ok
