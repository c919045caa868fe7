"""The regrasp graph's feasibility test: can the arm hold grasp g with the object at placement p?

DESIGN.md: an entry is feasible iff the hand is above the table, UR5 analytic IK has a solution within
joint limits, no obstacle point is in the closing region, and one IK solution is collision-free; we choose
the collision-free solution nearest (joint-space Euclidean, after moving every joint to its 2pi-equivalent
nearest the reference) to the home or the previous configuration. `feasibility_matrix` fills the whole
G x P matrix in one jitted call.
"""

from __future__ import annotations

import enum
import math
from functools import partial

import jax
import jax.numpy as jnp

from gpp.robot.collision import (
    DEFAULT_COLLISION,
    CollisionConfig,
    arm_collision_free,
    closing_region_empty,
    hand_collision_free,
    pad_to_multiple,
)
from gpp.robot.kinematics import HAND_FROM_FLANGE, ik_single, nearest_equivalent, within_limits


class Infeasible(enum.IntEnum):
    """Why an entry is infeasible: the first test of DESIGN.md's list that fails (FEASIBLE = 0)."""

    FEASIBLE = 0
    HAND_BELOW_TABLE = 1
    NO_IK_IN_LIMITS = 2
    CLOSING_REGION_OCCUPIED = 3
    ALL_IK_IN_COLLISION = 4


def feasibility_single(
    world_from_hand: jnp.ndarray,
    obstacles: jnp.ndarray,
    q_reference: jnp.ndarray,
    config: CollisionConfig = DEFAULT_COLLISION,
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """One hand pose -> (feasible bool, q (6,) [rad], reason int32 `Infeasible`).

    world_from_hand: (4,4) grasp at the placement, world frame [m]; obstacles: (N,3) world [m] (the other
    objects, not the grasped one; `make_obstacles`); q_reference: (6,) [rad]. q is the chosen collision-free
    IK solution, zeros where infeasible.
    """
    dtype = world_from_hand.dtype
    q_reference = q_reference.astype(dtype)
    above, solutions, candidate, region_ok, hand_ok = _hand_stage(
        world_from_hand, obstacles, q_reference, config
    )
    arm_ok = jax.vmap(lambda q: arm_collision_free(q, obstacles, config))(solutions)
    free = candidate & arm_ok & hand_ok & region_ok & above
    distance = jnp.where(free, jnp.sum((solutions - q_reference[None, :]) ** 2, axis=1), jnp.inf)
    best = jnp.argmin(distance)
    feasible = jnp.any(free)
    q = jnp.where(feasible, solutions[best], jnp.zeros(6, dtype))
    reason = jnp.where(
        ~above,
        Infeasible.HAND_BELOW_TABLE,
        jnp.where(
            ~jnp.any(candidate),
            Infeasible.NO_IK_IN_LIMITS,
            jnp.where(~region_ok, Infeasible.CLOSING_REGION_OCCUPIED, jnp.where(feasible, 0, 4)),
        ),
    ).astype(jnp.int32)
    return feasible, q, reason


def _hand_stage(world_from_hand, obstacles, q_reference, config):
    """Everything of `feasibility_single` but the per-solution arm check: (above, solutions (8,6), candidate
    (8,), region_ok, hand_ok)."""
    dtype = world_from_hand.dtype
    above = world_from_hand[2, 3] > config.table_z
    solutions, valid = ik_single(world_from_hand @ jnp.asarray(HAND_FROM_FLANGE, dtype))
    solutions = nearest_equivalent(solutions, q_reference[None, :])
    candidate = valid & within_limits(solutions)
    region_ok = closing_region_empty(world_from_hand, obstacles, config)
    hand_ok = hand_collision_free(world_from_hand, obstacles, config)
    return above, solutions, candidate, region_ok, hand_ok


@partial(jax.jit, static_argnames=("config", "batch_size", "arm_check_fractions"))
def feasibility_matrix_detailed(
    obj_from_hand: jnp.ndarray,
    world_from_obj: jnp.ndarray,
    obstacles: jnp.ndarray,
    q_reference: jnp.ndarray,
    config: CollisionConfig = DEFAULT_COLLISION,
    batch_size: int = 32,
    arm_check_fractions: tuple[float, ...] = (1 / 64, 1 / 16, 1 / 4),
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """`feasibility_matrix` plus (G, P) int32 reasons (`Infeasible`).

    Two stages inside the one jitted call: IK, limits, closing region and the hand's collisions for every
    pair; then the arm's collisions only for the IK solutions still in the running, gathered into the
    smallest static-size buffer of `arm_check_fractions` x 8GP entries that holds them all (when none
    does, every solution is checked: the same result at the cost of the one-stage kernel).
    """
    obj_from_hand = jnp.asarray(obj_from_hand, jnp.float32)
    world_from_obj = jnp.asarray(world_from_obj, jnp.float32)
    obstacles = jnp.asarray(obstacles, jnp.float32)
    g, p = obj_from_hand.shape[0], world_from_obj.shape[0]
    n = g * p
    q_reference = jnp.broadcast_to(jnp.asarray(q_reference, jnp.float32), (g, p, 6)).reshape(n, 6)
    world_from_hand = jnp.einsum("pij,gjk->gpik", world_from_obj, obj_from_hand).reshape(n, 4, 4)
    batch = max(1, min(batch_size, n))
    hands, refs = pad_to_multiple(world_from_hand, batch), pad_to_multiple(q_reference, batch)
    above, solutions, candidate, region_ok, hand_ok = jax.lax.map(
        lambda args: _hand_stage(args[0], obstacles, args[1], config), (hands, refs), batch_size=batch
    )
    above, solutions, candidate = above[:n], solutions[:n], candidate[:n]
    region_ok, hand_ok, refs = region_ok[:n], hand_ok[:n], refs[:n]
    running = (candidate & (above & region_ok & hand_ok)[:, None]).reshape(n * 8)
    flat_q = solutions.reshape(n * 8, 6)
    arm_batch = 8 * batch

    def arm_checks(q):
        return jax.lax.map(lambda x: arm_collision_free(x, obstacles, config), q, batch_size=arm_batch)

    count = jnp.sum(running)

    def gathered(capacity):
        def run(_):
            index = jnp.nonzero(running, size=capacity, fill_value=0)[0]
            ok = arm_checks(flat_q[index]) & (jnp.arange(capacity) < count)
            return jnp.zeros(n * 8, bool).at[index].max(ok)

        return run

    def everything(_):
        return arm_checks(pad_to_multiple(flat_q, arm_batch))[: n * 8]

    # A ladder of buffer sizes, smallest first; the first that holds every running solution is used.
    capacities = sorted(
        {max(arm_batch, int(math.ceil(f * n * 8 / arm_batch)) * arm_batch) for f in arm_check_fractions}
    )
    capacities = [c for c in capacities if c < n * 8]

    def rung(capacity, fallback):
        return lambda _: jax.lax.cond(count <= capacity, gathered(capacity), fallback, None)

    branch = everything
    for capacity in reversed(capacities):
        branch = rung(capacity, branch)
    arm_ok = branch(None)
    free = (running & arm_ok).reshape(n, 8)
    distance = jnp.where(free, jnp.sum((solutions - refs[:, None, :]) ** 2, axis=2), jnp.inf)
    best = jnp.argmin(distance, axis=1)
    feasible = jnp.any(free, axis=1)
    q = jnp.where(feasible[:, None], jnp.take_along_axis(solutions, best[:, None, None], axis=1)[:, 0], 0.0)
    reason = jnp.where(
        ~above,
        Infeasible.HAND_BELOW_TABLE,
        jnp.where(
            ~jnp.any(candidate, axis=1),
            Infeasible.NO_IK_IN_LIMITS,
            jnp.where(~region_ok, Infeasible.CLOSING_REGION_OCCUPIED, jnp.where(feasible, 0, 4)),
        ),
    ).astype(jnp.int32)
    return feasible.reshape(g, p), q.reshape(g, p, 6), reason.reshape(g, p)


def feasibility_matrix(
    obj_from_hand: jnp.ndarray,
    world_from_obj: jnp.ndarray,
    obstacles: jnp.ndarray,
    q_reference: jnp.ndarray,
    config: CollisionConfig = DEFAULT_COLLISION,
    batch_size: int = 32,
    arm_check_fractions: tuple[float, ...] = (1 / 64, 1 / 16, 1 / 4),
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """The G x P feasibility matrix of the regrasp graph in one jitted call.

    obj_from_hand: (G,4,4) grasps in the object frame [m]; world_from_obj: (P,4,4) placements of the object;
    obstacles: (N,3) float32 world [m] from `make_obstacles` (everything but the grasped object);
    q_reference: (6,) or (G,P,6) [rad], the home or previous configuration. Returns feasible (G,P) bool and
    q (G,P,6) float32 [rad], the chosen collision-free IK solution (zeros where infeasible). Compiles once
    per (G, P, N) and config; `batch_size` pairs are checked at a time.
    """
    feasible, q, _ = feasibility_matrix_detailed(
        obj_from_hand,
        world_from_obj,
        obstacles,
        q_reference,
        config=config,
        batch_size=batch_size,
        arm_check_fractions=arm_check_fractions,
    )
    return feasible, q
