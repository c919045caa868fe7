"""Plain NumPy reference of the robot kernels, one pose / configuration / pair at a time.

Written independently of the JAX kernels (per-joint DH matrix products, explicit loops over IK branches,
capsules and boxes) for the tests and for the benchmark's per-pair loop. Host code, float64.
"""

from __future__ import annotations

import math

import numpy as np

from gpp.robot import collision as jc
from gpp.robot.kinematics import (
    FLANGE_FROM_HAND,
    HAND_FROM_FLANGE,
    JOINT_LOWER,
    JOINT_UPPER,
    UR5_A,
    UR5_ALPHA,
    UR5_D,
)


def _rot_z(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    return out


def _rot_x(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    out = np.eye(4)
    out[1:3, 1:3] = [[c, -s], [s, c]]
    return out


def _trans(x: float, y: float, z: float) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def np_link(i: int, theta: float) -> np.ndarray:
    """Joint i's DH transform as the product Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    return _rot_z(theta) @ _trans(0, 0, UR5_D[i]) @ _trans(UR5_A[i], 0, 0) @ _rot_x(UR5_ALPHA[i])


def np_link_frames(q: np.ndarray) -> np.ndarray:
    """(6,) [rad] -> (7,4,4) world_from_frame_i, i = 0..6."""
    out = [np.eye(4)]
    for i in range(6):
        out.append(out[-1] @ np_link(i, float(q[i])))
    return np.stack(out)


def np_fk(q: np.ndarray) -> np.ndarray:
    """(6,) [rad] -> (4,4) world_from_flange."""
    return np_link_frames(q)[-1]


def np_ik(world_from_flange: np.ndarray) -> list[np.ndarray]:
    """All IK solutions (6,) [rad] of one flange pose whose FK reproduces it to 1e-6 (float64)."""
    t = np.asarray(world_from_flange, np.float64)
    d1, _, _, d4, d5, d6 = UR5_D
    a2, a3 = UR5_A[1], UR5_A[2]
    out: list[np.ndarray] = []
    p05 = t[:3, 3] - d6 * t[:3, 2]
    r = math.hypot(p05[0], p05[1])
    if r < d4:
        return out
    for sign1 in (1.0, -1.0):
        q1 = math.atan2(p05[1], p05[0]) + sign1 * math.acos(d4 / r) + math.pi / 2
        s1, c1 = math.sin(q1), math.cos(q1)
        c5 = (t[0, 3] * s1 - t[1, 3] * c1 - d4) / d6
        if abs(c5) > 1.0 + 1e-12:
            continue
        for sign5 in (1.0, -1.0):
            q5 = sign5 * math.acos(min(1.0, max(-1.0, c5)))
            s5 = math.sin(q5)
            if abs(s5) < 1e-12:
                q6 = 0.0
            else:
                q6 = math.atan2((-t[0, 1] * s1 + t[1, 1] * c1) / s5, (t[0, 0] * s1 - t[1, 0] * c1) / s5)
            t14 = np.linalg.inv(np_link(0, q1)) @ t @ np.linalg.inv(np_link(4, q5) @ np_link(5, q6))
            p13 = t14 @ np.array([0.0, -d4, 0.0, 1.0])
            c3 = (p13[0] ** 2 + p13[1] ** 2 - a2 * a2 - a3 * a3) / (2 * a2 * a3)
            if abs(c3) > 1.0 + 1e-12:
                continue
            for sign3 in (1.0, -1.0):
                q3 = sign3 * math.acos(min(1.0, max(-1.0, c3)))
                norm = math.hypot(p13[0], p13[1])
                q2 = -math.atan2(p13[1], -p13[0]) + math.asin(max(-1.0, min(1.0, a3 * math.sin(q3) / norm)))
                t34 = np.linalg.inv(np_link(1, q2) @ np_link(2, q3)) @ t14
                q4 = math.atan2(t34[1, 0], t34[0, 0])
                q = np.angle(np.exp(1j * np.array([q1, q2, q3, q4, q5, q6])))
                if np.max(np.abs(np_fk(q) - t)) < 1e-6:
                    out.append(q)
    return out


# ----------------------------------------------------------------------------------------------- collision


def _point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((points - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _segment_box_distance(a: np.ndarray, b: np.ndarray, box: np.ndarray, samples: int = 2001) -> float:
    t = np.linspace(0.0, 1.0, samples)[:, None]
    p = a + t * (b - a)
    return float(np.min(np.linalg.norm(np.maximum(np.maximum(box[0] - p, p - box[1]), 0.0), axis=1)))


def _segment_segment_distance(p1, q1, p2, q2, samples: int = 2001) -> float:
    """Sample the first segment densely; each sample's exact distance to the second segment."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    return float(np.min(_point_segment_distance(p1 + s * (q1 - p1), p2, q2)))


def _obb_overlaps_aabb(
    world_from_hand: np.ndarray, box_hand: np.ndarray, aabb: np.ndarray, margin: float
) -> bool:
    """Separating axis theorem, written out: the 3 + 3 face normals and 9 edge cross products."""
    rot = world_from_hand[:3, :3]
    centre = world_from_hand[:3, :3] @ box_hand.mean(axis=0) + world_from_hand[:3, 3]
    half = (box_hand[1] - box_hand[0]) / 2
    a_centre, a_half = aabb.mean(axis=0), (aabb[1] - aabb[0]) / 2 + margin
    world_axes = list(np.eye(3))
    box_axes = [rot[:, k] for k in range(3)]
    axes = world_axes + box_axes + [np.cross(u, v) for u in world_axes for v in box_axes]
    for axis in axes:
        norm = np.linalg.norm(axis)
        if norm < 1e-6:
            continue
        axis = axis / norm
        r_a = np.sum(np.abs(axis) * a_half)
        r_b = sum(abs(axis @ box_axes[k]) * half[k] for k in range(3))
        if abs(axis @ (centre - a_centre)) > r_a + r_b:
            return False
    return True


def np_collision_free(
    q: np.ndarray,
    obstacles: np.ndarray,
    config: jc.CollisionConfig = jc.DEFAULT_COLLISION,
    attached_hand: np.ndarray | None = None,
) -> bool:
    """Plain reference of `collision.config_collision_free` for one configuration (6,) [rad]."""
    link_frames = np_link_frames(q)
    world_from_hand = link_frames[-1] @ FLANGE_FROM_HAND
    obstacles = np.asarray(obstacles, np.float64)
    segments = {}
    for capsule in jc.ARM_CAPSULES:
        f = link_frames[capsule.frame]
        segments[capsule.name] = (
            f[:3, :3] @ np.array(capsule.start) + f[:3, 3],
            f[:3, :3] @ np.array(capsule.end) + f[:3, 3],
        )
    box_aabbs = jc.packing_box_aabbs() if config.packing_box else np.zeros((0, 2, 3))
    for capsule in jc.ARM_CAPSULES:
        if capsule.name == "base":
            continue
        a, b = segments[capsule.name]
        if np.min(_point_segment_distance(obstacles, a, b)) <= capsule.radius + config.point_margin:
            return False
        if min(a[2], b[2]) - capsule.radius < config.table_z + config.table_margin:
            return False
        for aabb in box_aabbs:
            if _segment_box_distance(a, b, aabb) <= capsule.radius + config.fixture_margin:
                return False
    local = (obstacles - world_from_hand[:3, 3]) @ world_from_hand[:3, :3]
    for box in jc.GRIPPER_BOXES:
        if np.any(
            np.all((local >= box[0] - config.point_margin) & (local <= box[1] + config.point_margin), axis=1)
        ):
            return False
        corners = np.array(
            [[box[i, 0], box[j, 1], box[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)]
        )
        if (
            np.min((corners @ world_from_hand[:3, :3].T + world_from_hand[:3, 3])[:, 2])
            < config.table_z + config.table_margin
        ):
            return False
        for aabb in box_aabbs:
            if _obb_overlaps_aabb(world_from_hand, box, aabb, config.fixture_margin):
                return False
    if config.self_collision:
        g_start, g_end, g_radius = jc._GRIPPER_CAPSULE
        gripper = (
            world_from_hand[:3, :3] @ np.array(g_start) + world_from_hand[:3, 3],
            world_from_hand[:3, :3] @ np.array(g_end) + world_from_hand[:3, 3],
        )
        names = [c.name for c in jc.ARM_CAPSULES]
        for i, j in jc._SELF_PAIRS:
            seg_b, r_b = (
                (gripper, g_radius) if j == "gripper" else (segments[names[j]], jc.ARM_CAPSULES[j].radius)
            )
            d = _segment_segment_distance(*segments[names[i]], *seg_b)
            if d <= jc.ARM_CAPSULES[i].radius + r_b + config.self_margin:
                return False
    if attached_hand is not None:
        held = np.asarray(attached_hand) @ world_from_hand[:3, :3].T + world_from_hand[:3, 3]
        if held[:, 2].min() < config.table_z - config.attached_table_tolerance:
            return False
        for p in held:
            if np.min(np.linalg.norm(obstacles - p, axis=1)) <= config.attached_clearance:
                return False
            if any(np.all((p > aabb[0]) & (p < aabb[1])) for aabb in box_aabbs):
                return False
    return True


def np_feasibility_pair(
    world_from_hand: np.ndarray,
    obstacles: np.ndarray,
    q_reference: np.ndarray,
    config: jc.CollisionConfig = jc.DEFAULT_COLLISION,
) -> tuple[bool, np.ndarray | None]:
    """Reference of one feasibility-matrix entry: (feasible, chosen q (6,) or None)."""
    world_from_hand = np.asarray(world_from_hand, np.float64)
    if world_from_hand[2, 3] <= config.table_z:
        return False, None
    local = (np.asarray(obstacles, np.float64) - world_from_hand[:3, 3]) @ world_from_hand[:3, :3]
    if np.any(np.all(np.abs(local) <= np.asarray(jc.CLOSING_REGION[1]), axis=1)):
        return False, None
    if config.packing_box and any(
        _obb_overlaps_aabb(world_from_hand, jc.CLOSING_REGION, aabb, 0.0) for aabb in jc.packing_box_aabbs()
    ):
        return False, None
    lower, upper = np.array(JOINT_LOWER), np.array(JOINT_UPPER)
    best, best_distance = None, math.inf
    for q in np_ik(world_from_hand @ HAND_FROM_FLANGE):
        shifted = q.copy()
        for j in range(6):  # the 2pi-equivalent of each joint nearest the reference, inside the limits
            options = [q[j] + 2 * math.pi * k for k in (-2, -1, 0, 1, 2)]
            options = [v for v in options if lower[j] <= v <= upper[j]]
            if options:
                shifted[j] = min(options, key=lambda v: abs(v - q_reference[j]))
        if np.any(shifted < lower) or np.any(shifted > upper):
            continue
        if not np_collision_free(shifted, obstacles, config):
            continue
        distance = float(np.sum((shifted - q_reference) ** 2))
        if distance < best_distance:
            best, best_distance = shifted, distance
    return best is not None, best
