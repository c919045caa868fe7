"""Ground-truth judges the simulator scores executions with.

Grasp: succeeds iff exactly one ground-truth object intersects the closing region, the hand (finger and
palm boxes) touches no ground-truth cloud, obstacle point or the table, the arm is collision-free (an
optional mask from the robot module), and the grasp is antipodal on that object's ground-truth cloud.
Places: `gpp.geometry.placements.is_stable_geometric` and `gpp.geometry.physics_stability`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gpp import frames
from gpp.geometry.antipodal import AntipodalConfig, antipodal_test, columns_in_region, hand_columns
from gpp.geometry.cloud import pad_cloud
from gpp.geometry.collision import hand_below, hand_collides

# Ground-truth clouds are dense (2 mm voxels): a flat contact patch can hold ~200 points within 1 mm of
# the finger, so the judge keeps more contacts per finger than the planner's kernels (32).
JUDGE_ANTIPODAL = AntipodalConfig(max_contacts_per_side=96)


class GraspJudgement(NamedTuple):
    """Per grasp (leading axis G): success, objects_in_hand (int), object_index (int, -1 unless exactly
    one), antipodal (on that object), hand_collision (clouds, obstacles or table), arm_ok, object_contact
    (O,) bool: the hand touches each object's cloud (the clouds' part of hand_collision)."""

    success: jnp.ndarray
    objects_in_hand: jnp.ndarray
    object_index: jnp.ndarray
    antipodal: jnp.ndarray
    hand_collision: jnp.ndarray
    arm_ok: jnp.ndarray
    object_contact: jnp.ndarray


def judge_grasp(
    object_points: jnp.ndarray,
    object_normals: jnp.ndarray,
    object_mask: jnp.ndarray,
    obstacle_points: jnp.ndarray,
    obstacle_mask: jnp.ndarray,
    world_from_hand: jnp.ndarray,
    arm_ok: jnp.ndarray,
    table_z: float = frames.TABLE_Z,
    config: AntipodalConfig = JUDGE_ANTIPODAL,
) -> GraspJudgement:
    """Judge one grasp against the ground truth (pure JAX).

    object_points, object_normals: (O, N, 3) ground-truth clouds in the world frame [m], outward normals;
    object_mask: (O, N) bool; obstacle_points: (Q, 3) other scene points (box walls, ...) with mask (Q,);
    world_from_hand: (4, 4); arm_ok: bool (True when the robot's arm check is not available).
    """

    def in_hand(points, mask):
        return jnp.any(mask & columns_in_region(hand_columns(world_from_hand, points), config.half_extents))

    holding = jax.vmap(in_hand)(object_points, object_mask)
    count = jnp.sum(holding.astype(jnp.int32))
    index = jnp.where(count == 1, jnp.argmax(holding), -1)
    hits = jax.vmap(lambda p, m: hand_collides(p, m, world_from_hand, config.gripper))(
        object_points, object_mask
    )
    collision = (
        jnp.any(hits)
        | hand_collides(obstacle_points, obstacle_mask, world_from_hand, config.gripper)
        | hand_below(world_from_hand, table_z, config.gripper)
    )
    target = jnp.maximum(index, 0)
    antipodal = antipodal_test(
        object_points[target], object_normals[target], object_mask[target], world_from_hand, config
    ).antipodal & (count == 1)
    arm_ok = jnp.asarray(arm_ok, bool)
    success = (count == 1) & ~collision & antipodal & arm_ok
    return GraspJudgement(success, count, index, antipodal, collision, arm_ok, hits)


@functools.partial(jax.jit, static_argnames=("table_z", "config"))
def _judge_batch(points, normals, mask, obstacles, obstacle_mask, poses, arm_ok, table_z, config):
    return jax.vmap(
        lambda pose, ok: judge_grasp(
            points, normals, mask, obstacles, obstacle_mask, pose, ok, table_z, config
        )
    )(poses, arm_ok)


def judge_grasps(
    clouds: list[tuple[np.ndarray, np.ndarray]],
    world_from_hand: np.ndarray,
    obstacles: np.ndarray | None = None,
    arm_ok: np.ndarray | None = None,
    table_z: float = frames.TABLE_Z,
    config: AntipodalConfig = JUDGE_ANTIPODAL,
) -> GraspJudgement:
    """Host wrapper: pad the per-object (points (N_i, 3), normals (N_i, 3)) world-frame clouds and judge
    (G, 4, 4) grasps in one jitted batch. obstacles: (Q, 3) extra scene points; arm_ok: (G,) bool."""
    if not clouds:
        raise ValueError("judge_grasps needs at least one ground-truth object cloud")
    size = max(64, max(len(p) for p, _ in clouds))
    padded = [pad_cloud(p, size, np.asarray(n, np.float32)) for p, n in clouds]
    points = np.stack([p for p, _, _ in padded])
    mask = np.stack([m for _, m, _ in padded])
    normals = np.stack([n for _, _, n in padded])
    obstacles = np.zeros((0, 3), np.float32) if obstacles is None else np.asarray(obstacles, np.float32)
    obstacle_points, obstacle_mask = pad_cloud(obstacles, max(8, len(obstacles)))
    poses = np.asarray(world_from_hand, np.float32).reshape(-1, 4, 4)
    arm = np.ones(len(poses), bool) if arm_ok is None else np.asarray(arm_ok, bool).reshape(-1)
    if len(arm) != len(poses):
        raise ValueError(f"arm_ok has {len(arm)} entries for {len(poses)} grasps")
    return _judge_batch(
        points, normals, mask, obstacle_points, obstacle_mask, poses, arm, float(table_z), config
    )
