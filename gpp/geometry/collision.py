"""Hand-versus-cloud collision: the finger and palm boxes of `gpp.geometry.gripper` against points.

The reference code checks sampled grasps against the object's cloud on a 5 mm voxel grid; the scene judge
checks the hand against every ground-truth cloud and the table.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gpp.geometry.antipodal import hand_columns
from gpp.geometry.gripper import DEFAULT_GRIPPER, GripperConfig


def hand_collides(
    points: jnp.ndarray,
    mask: jnp.ndarray,
    world_from_hand: jnp.ndarray,
    gripper: GripperConfig = DEFAULT_GRIPPER,
) -> jnp.ndarray:
    """True iff a valid point lies inside a finger box or the palm box (closed boxes).

    points: (N, 3) float32 [m] in the frame of world_from_hand (4, 4), or its three (N,) columns (a tuple,
    `hand_columns`); mask: (N,) bool.
    """
    x, y, z = hand_columns(world_from_hand, points)
    hit = jnp.zeros(x.shape, bool)
    for lo, hi in gripper.collision_boxes():
        hit = hit | ((x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]) & (z >= lo[2]) & (z <= hi[2]))
    return jnp.any(hit & mask)


def hand_collides_batch(
    points: jnp.ndarray,
    mask: jnp.ndarray,
    world_from_hand: jnp.ndarray,
    gripper: GripperConfig = DEFAULT_GRIPPER,
) -> jnp.ndarray:
    """(G, 4, 4) hand poses against one (N, 3) cloud -> (G,) bool."""
    return jax.vmap(lambda pose: hand_collides(points, mask, pose, gripper))(world_from_hand)


def hand_corners(gripper: GripperConfig = DEFAULT_GRIPPER) -> np.ndarray:
    """(24, 3) corners of the three collision boxes in the hand frame [m]."""
    corners = []
    for lo, hi in gripper.collision_boxes():
        for i in range(8):
            corners.append([hi[0] if i & 1 else lo[0], hi[1] if i & 2 else lo[1], hi[2] if i & 4 else lo[2]])
    return np.asarray(corners, np.float32)


def hand_below(
    world_from_hand: jnp.ndarray, table_z: float, gripper: GripperConfig = DEFAULT_GRIPPER
) -> jnp.ndarray:
    """True iff a corner of the finger/palm boxes is below the plane z = table_z [m] (world frame)."""
    corners = jnp.asarray(hand_corners(gripper))
    z = corners @ world_from_hand[2, :3] + world_from_hand[2, 3]
    return jnp.any(z < table_z)
