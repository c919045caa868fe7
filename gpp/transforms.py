"""Rigid transforms shared by every module: 4x4 homogeneous matrices, quaternions (w, x, y, z).

Names follow `a_from_b`: `world_from_obj @ obj_from_hand` maps hand coordinates to the world.
Functions prefixed `np_` are host NumPy; the others are pure jax.numpy and vmap/jit cleanly.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def quat_to_matrix(quat_wxyz: jnp.ndarray) -> jnp.ndarray:
    """(4,) unit quaternion (w, x, y, z) -> (3, 3) rotation matrix. Normalises the input."""
    q = quat_wxyz / jnp.linalg.norm(quat_wxyz)
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose(rotation: jnp.ndarray, translation: jnp.ndarray) -> jnp.ndarray:
    """(3,3) rotation and (3,) translation [m] -> (4,4) homogeneous transform."""
    top = jnp.concatenate([rotation, translation[:, None]], axis=1)
    return jnp.concatenate([top, jnp.array([[0.0, 0.0, 0.0, 1.0]], dtype=top.dtype)], axis=0)


def invert(a_from_b: jnp.ndarray) -> jnp.ndarray:
    """(4,4) rigid transform -> its inverse b_from_a."""
    r, t = a_from_b[:3, :3], a_from_b[:3, 3]
    return pose(r.T, -r.T @ t)


def apply(a_from_b: jnp.ndarray, points_b: jnp.ndarray) -> jnp.ndarray:
    """Map (N,3) points from frame b to frame a."""
    return points_b @ a_from_b[:3, :3].T + a_from_b[:3, 3]


def rotate(a_from_b: jnp.ndarray, vectors_b: jnp.ndarray) -> jnp.ndarray:
    """Rotate (N,3) direction vectors (normals) from frame b to frame a."""
    return vectors_b @ a_from_b[:3, :3].T


def axis_angle_to_matrix(axis: jnp.ndarray, angle_rad: jnp.ndarray) -> jnp.ndarray:
    """Rodrigues: unit (3,) axis and angle [rad] -> (3,3) rotation."""
    axis = axis / jnp.linalg.norm(axis)
    k = jnp.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return jnp.eye(3) + jnp.sin(angle_rad) * k + (1.0 - jnp.cos(angle_rad)) * (k @ k)


# ----------------------------------------------------------------------------------------------- host


def np_quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """Host version of `quat_to_matrix`: (4,) (w, x, y, z) -> (3,3) float64."""
    w, x, y, z = np.asarray(quat_wxyz, dtype=np.float64) / np.linalg.norm(quat_wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def np_matrix_to_quat(rotation: np.ndarray) -> np.ndarray:
    """(3,3) rotation -> (4,) unit quaternion (w, x, y, z) with w >= 0 (Shepperd's method)."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array([0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.empty(4)
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def np_pose(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Host (3,3), (3,) -> (4,4) float64."""
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


def np_pose_from_xyz_quat(values: list[float] | np.ndarray) -> np.ndarray:
    """ "x y z qw qx qy qz" (7 numbers, metres) -> (4,4), as the CLI's --pose/--start/--goal take it."""
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if values.shape != (7,) or not np.all(np.isfinite(values)) or np.linalg.norm(values[3:]) < 1e-9:
        raise ValueError(
            f"a pose is 7 finite numbers 'x y z qw qx qy qz' with a non-zero quaternion, got {values}"
        )
    return np_pose(np_quat_to_matrix(values[3:]), values[:3])


def np_invert(a_from_b: np.ndarray) -> np.ndarray:
    """Host inverse of a rigid (4,4) transform."""
    r, t = a_from_b[:3, :3], a_from_b[:3, 3]
    return np_pose(r.T, -r.T @ t)


def np_apply(a_from_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Host: map (N,3) points from frame b to frame a."""
    return points_b @ a_from_b[:3, :3].T + a_from_b[:3, 3]


def np_random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly random (3,3) rotation (Shoemake's quaternion method)."""
    u1, u2, u3 = rng.random(3)
    q = np.array(
        [
            np.sqrt(u1) * np.cos(2 * np.pi * u3),
            np.sqrt(1 - u1) * np.sin(2 * np.pi * u2),
            np.sqrt(1 - u1) * np.cos(2 * np.pi * u2),
            np.sqrt(u1) * np.sin(2 * np.pi * u3),
        ]
    )
    return np_quat_to_matrix(q)
