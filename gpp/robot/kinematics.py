"""UR5 kinematics: forward kinematics and the analytic inverse (all 8 solutions) as pure JAX kernels.

The world frame is the UR5 base frame (DESIGN.md). The kernels are written for one pose or one
configuration; `fk`, `ik`, `fk_hand`, `ik_hand` vmap them over any leading batch axes. They follow the
dtype of their input, so under `jax.experimental.enable_x64` they run in float64.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from gpp.geometry.gripper import DEFAULT_GRIPPER

# Standard (distal) DH parameters of the UR5 as Universal Robots publishes them [m, rad]; joint i's link
# transform is Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
UR5_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
UR5_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
UR5_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

# Joint limits [rad]. The manufacturer allows +-2pi on every joint. We keep that, except the elbow
# (joint 3), which we limit to +-pi: beyond +-pi the forearm folds through the upper arm, and every elbow
# angle has an equivalent in [-pi, pi] (the analytic IK returns the elbow in that range anyway).
JOINT_LOWER = (-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi)
JOINT_UPPER = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)

# Home configuration [rad]: the gripper centre 0.30 m above the table over the workspace centre
# (x 0.39, y 0, z 0.22), approach straight down, closing direction along world y; elbow up, upper arm
# leaning slightly back, wrist 1 between base and hand (the usual UR "over the table" posture). It is
# the IK solution of that pose with q5 = -pi/2; tests check it is collision-free and away from the
# wrist singularity (|sin q5| = 1).
HOME_Q = (2.857863, -1.822904, 2.004670, -1.752562, -1.570796, -1.854526)


def _dh(theta: jnp.ndarray, d: float, a: float, alpha: float) -> jnp.ndarray:
    """One standard-DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha) -> (4,4), theta's dtype."""
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    zero, one = jnp.zeros_like(theta), jnp.ones_like(theta)
    return jnp.stack(
        [
            jnp.stack([ct, -st * ca, st * sa, a * ct]),
            jnp.stack([st, ct * ca, -ct * sa, a * st]),
            jnp.stack([zero, sa * one, ca * one, d * one]),
            jnp.stack([zero, zero, zero, one]),
        ]
    )


def _mm(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """(4,4) @ (4,4) as a broadcast sum: under vmap on CPU this is ~3x faster than batched dot ops."""
    return jnp.sum(a[:, :, None] * b[None, :, :], axis=1)


def link_frames_single(q: jnp.ndarray) -> jnp.ndarray:
    """(6,) joint angles [rad] -> (7, 4, 4) world_from_frame_i for DH frames 0..6 (6 = flange)."""
    frames = [jnp.eye(4, dtype=q.dtype)]
    for i in range(6):
        frames.append(_mm(frames[-1], _dh(q[i], UR5_D[i], UR5_A[i], UR5_ALPHA[i])))
    return jnp.stack(frames)


def fk_single(q: jnp.ndarray) -> jnp.ndarray:
    """(6,) joint angles [rad] -> (4,4) world_from_flange."""
    return link_frames_single(q)[-1]


def _flange_from_hand_np(flange_offset: float) -> np.ndarray:
    # Hand z is minus the approach direction and the flange's z is the approach direction (the tool
    # axis), so the hand is the flange turned half a turn about its x axis and moved `flange_offset` along
    # the approach: flange x = hand x, flange y = -hand y, flange z = -hand z.
    out = np.diag([1.0, -1.0, -1.0, 1.0])
    out[2, 3] = flange_offset
    return out


FLANGE_FROM_HAND = _flange_from_hand_np(DEFAULT_GRIPPER.flange_offset)
"""(4,4) float64: the gripper centre (hand frame) in the flange frame.

rotation diag(1, -1, -1) (half a turn about flange x: hand y = -flange y is the closing direction, hand z
= -flange z = -approach), translation (0, 0, 0.1275) m along the flange's z (the approach axis)."""
HAND_FROM_FLANGE = np.linalg.inv(FLANGE_FROM_HAND)


def _wrap(angle: jnp.ndarray) -> jnp.ndarray:
    """Angles [rad] -> (-pi, pi]."""
    return jnp.arctan2(jnp.sin(angle), jnp.cos(angle))


def ik_single(world_from_flange: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Analytic UR5 IK for one (4,4) flange pose -> ((8,6) joint angles [rad] in (-pi, pi], (8,) valid).

    Solution k has shoulder branch k // 4, wrist branch (k // 2) % 2 and elbow branch k % 2 (Hawkins,
    "Analytic inverse kinematics for the Universal Robots UR-5/UR-10 arms", 2013). A solution is valid when
    its branch exists (the pose is reachable on it) and its FK reproduces the pose; validity ignores joint
    limits (see `within_limits`). At the wrist singularity (q5 = 0) joint 6 is set to 0.
    """
    t = world_from_flange
    dtype = t.dtype
    d1, _, _, d4, d5, d6 = UR5_D
    a2, a3 = UR5_A[1], UR5_A[2]
    eps = jnp.asarray(1e-9 if dtype == jnp.float64 else 1e-5, dtype)

    # Shoulder: the wrist centre (frame 5 origin) seen from above fixes q1 up to the d4 offset.
    p05 = t[:3, 3] - d6 * t[:3, 2]
    radius = jnp.hypot(p05[0], p05[1])
    ratio1 = d4 / jnp.maximum(radius, eps)
    ok1 = ratio1 <= 1.0
    phi = jnp.arccos(jnp.clip(ratio1, -1.0, 1.0))
    psi = jnp.arctan2(p05[1], p05[0])
    q1s = jnp.stack([psi + phi + math.pi / 2, psi - phi + math.pi / 2])

    # The three binary branches are vmapped (not unrolled) to keep the compiled program small.
    def shoulder_branch(q1):
        s1, c1 = jnp.sin(q1), jnp.cos(q1)
        # Wrist 2: the flange position along the shoulder axis.
        ratio5 = (t[0, 3] * s1 - t[1, 3] * c1 - d4) / d6
        ok5 = jnp.abs(ratio5) <= 1.0 + eps
        q5a = jnp.arccos(jnp.clip(ratio5, -1.0, 1.0))

        def wrist_branch(q5):
            s5 = jnp.sin(q5)
            # Wrist 3 from the flange axes in the shoulder-rotated frame; undefined at s5 = 0.
            x, y = t[:3, 0], t[:3, 1]
            num = -y[0] * s1 + y[1] * c1
            den = x[0] * s1 - x[1] * c1
            singular = jnp.abs(s5) < eps
            q6 = jnp.where(singular, 0.0, jnp.arctan2(num * jnp.sign(s5), den * jnp.sign(s5)))
            # The planar 3-link chain (joints 2, 3, 4) from frame 1 to frame 4.
            t01 = _dh(q1, d1, 0.0, UR5_ALPHA[0])
            t45 = _dh(q5, d5, 0.0, UR5_ALPHA[4])
            t56 = _dh(q6, d6, 0.0, UR5_ALPHA[5])
            t14 = _mm(_mm(_inv(t01), t), _inv(_mm(t45, t56)))
            p13 = -d4 * t14[:3, 1] + t14[:3, 3]
            n13 = jnp.sum(p13[:2] ** 2)
            cos3 = (n13 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
            ok3 = jnp.abs(cos3) <= 1.0 + eps
            q3a = jnp.arccos(jnp.clip(cos3, -1.0, 1.0))

            def elbow_branch(q3):
                norm13 = jnp.sqrt(jnp.maximum(n13, eps * eps))
                q2 = -jnp.arctan2(p13[1], -p13[0]) + jnp.arcsin(
                    jnp.clip(a3 * jnp.sin(q3) / norm13, -1.0, 1.0)
                )
                t12 = _dh(q2, 0.0, a2, UR5_ALPHA[1])
                t23 = _dh(q3, 0.0, a3, UR5_ALPHA[2])
                t34 = _mm(_inv(_mm(t12, t23)), t14)
                q4 = jnp.arctan2(t34[1, 0], t34[0, 0])
                return jnp.stack([q1, q2, q3, q4, q5, q6])

            return jax.vmap(elbow_branch)(jnp.stack([q3a, -q3a])), jnp.stack([ok3, ok3])

        sols, ok = jax.vmap(wrist_branch)(jnp.stack([q5a, -q5a]))
        return sols.reshape(4, 6), (ok & ok5).reshape(4)

    sols, oks = jax.vmap(shoulder_branch)(q1s)
    solutions = _wrap(sols.reshape(8, 6))
    branch_ok = (oks.reshape(8) & ok1) & jnp.all(jnp.isfinite(solutions), axis=1)
    # Numerical guard near branch limits (clipped acos): keep only solutions whose FK matches.
    position_tol = 1e-7 if dtype == jnp.float64 else 2e-4
    rotation_tol = 1e-7 if dtype == jnp.float64 else 2e-3
    reached = jax.vmap(fk_single)(solutions)
    pos_err = jnp.max(jnp.abs(reached[:, :3, 3] - t[None, :3, 3]), axis=1)
    rot_err = jnp.max(jnp.abs(reached[:, :3, :3] - t[None, :3, :3]), axis=(1, 2))
    valid = branch_ok & (pos_err <= position_tol) & (rot_err <= rotation_tol)
    return jnp.where(valid[:, None], solutions, 0.0), valid


def _inv(a_from_b: jnp.ndarray) -> jnp.ndarray:
    r, p = a_from_b[:3, :3], a_from_b[:3, 3]
    top = jnp.concatenate([r.T, -jnp.sum(r * p[:, None], axis=0)[:, None]], axis=1)
    return jnp.concatenate([top, jnp.array([[0.0, 0.0, 0.0, 1.0]], dtype=a_from_b.dtype)], axis=0)


def _batched(kernel, core_ndim: int):
    """vmap `kernel` over every leading axis beyond its `core_ndim` trailing ones."""

    def wrapped(x):
        x = jnp.asarray(x)
        if not jnp.issubdtype(x.dtype, jnp.floating):
            x = x.astype(jnp.float32)
        fn = kernel
        for _ in range(x.ndim - core_ndim):
            fn = jax.vmap(fn)
        return fn(x)

    wrapped.__doc__ = kernel.__doc__
    return wrapped


@jax.jit
def fk(q: jnp.ndarray) -> jnp.ndarray:
    """Joint angles (..., 6) [rad] -> world_from_flange (..., 4, 4)."""
    return _batched(fk_single, 1)(q)


@jax.jit
def ik(world_from_flange: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """world_from_flange (..., 4, 4) -> (solutions (..., 8, 6) [rad] in (-pi, pi], valid (..., 8) bool)."""
    return _batched(ik_single, 2)(world_from_flange)


@jax.jit
def fk_hand(q: jnp.ndarray) -> jnp.ndarray:
    """Joint angles (..., 6) [rad] -> world_from_hand (..., 4, 4) (gripper centre, DESIGN.md hand frame)."""
    flange = fk(q)
    return flange @ jnp.asarray(FLANGE_FROM_HAND, flange.dtype)


@jax.jit
def ik_hand(world_from_hand: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """world_from_hand (..., 4, 4) -> (solutions (..., 8, 6) [rad], valid (..., 8)) for the gripper centre."""
    world_from_hand = jnp.asarray(world_from_hand)
    if not jnp.issubdtype(world_from_hand.dtype, jnp.floating):
        world_from_hand = world_from_hand.astype(jnp.float32)
    return ik(world_from_hand @ jnp.asarray(HAND_FROM_FLANGE, world_from_hand.dtype))


def within_limits(q: jnp.ndarray) -> jnp.ndarray:
    """(..., 6) joint angles [rad] -> (...,) bool, inside [JOINT_LOWER, JOINT_UPPER]."""
    lower = jnp.asarray(JOINT_LOWER, q.dtype)
    upper = jnp.asarray(JOINT_UPPER, q.dtype)
    return jnp.all((q >= lower) & (q <= upper), axis=-1)


def nearest_equivalent(q: jnp.ndarray, q_reference: jnp.ndarray) -> jnp.ndarray:
    """Shift each joint of q (..., 6) by a multiple of 2pi to be nearest q_reference, inside the limits.

    Joints whose limits span 2pi or more (all but the elbow here) have equivalent angles q + 2pi k that
    reach the same pose; choosing the one closest to the reference gives the shortest joint motion. When
    the nearest equivalent leaves the limits the next one inside is used (always exists for +-2pi).
    """
    lower = jnp.asarray(JOINT_LOWER, q.dtype)
    upper = jnp.asarray(JOINT_UPPER, q.dtype)
    two_pi = 2.0 * math.pi
    candidates = q[..., None] + two_pi * jnp.asarray([-2.0, -1.0, 0.0, 1.0, 2.0], q.dtype)
    inside = (candidates >= lower[..., None]) & (candidates <= upper[..., None])
    cost = jnp.where(inside, jnp.abs(candidates - q_reference[..., None]), jnp.inf)
    best = jnp.argmin(cost, axis=-1)
    chosen = jnp.take_along_axis(candidates, best[..., None], axis=-1)[..., 0]
    return jnp.where(jnp.any(inside, axis=-1), chosen, q)
