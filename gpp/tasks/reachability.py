"""Goal filters for TaskState.goal_filter: keep a candidate goal placement only if some grasp sampled on the
object reaches it (IK within limits, collision-free), as the reference packing planner does before scoring.

The grasps are sampled once per object and call (few, e.g. 50), in the object's frame; each candidate
goal pose then costs one column of the robot's G x P feasibility matrix.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

Feasibility = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (G,4,4) obj_from_hand, (P,4,4) -> (G,P) bool
GoalFilter = Callable[[int, np.ndarray], np.ndarray]


def grasp_reachability_filter(obj_from_hands: Mapping[int, np.ndarray], feasible: Feasibility) -> GoalFilter:
    """A goal filter keeping the poses where at least one of the object's grasps is feasible.

    obj_from_hands: object index -> (G, 4, 4) hand poses in that object's frame (the frame its goals are
    poses of); an object without grasps keeps no goal. feasible(obj_from_hand, world_from_obj) -> (G, P) bool.
    """

    def keep(index: int, world_from_obj: np.ndarray) -> np.ndarray:
        hands = np.asarray(obj_from_hands.get(index, np.zeros((0, 4, 4))), dtype=np.float64).reshape(-1, 4, 4)
        poses = np.asarray(world_from_obj, dtype=np.float64).reshape(-1, 4, 4)
        if len(hands) == 0 or len(poses) == 0:
            return np.zeros(len(poses), dtype=bool)
        return np.asarray(feasible(hands, poses), dtype=bool).reshape(len(hands), len(poses)).any(axis=0)

    return keep


def robot_feasibility(
    obstacles: Sequence[np.ndarray] | np.ndarray = (), q_reference: np.ndarray | None = None
) -> Feasibility:
    """The UR5's feasibility test (gpp.robot.feasibility_matrix) against obstacle clouds (world [m])."""
    import jax.numpy as jnp

    from gpp.robot import HOME_Q, feasibility_matrix, make_obstacles
    from gpp.robot.collision import FAR_AWAY

    cloud_list = [obstacles] if isinstance(obstacles, np.ndarray) else list(obstacles)
    voxels = make_obstacles(cloud_list)
    # Power-of-two obstacle counts too: scenes and cycles then share compiled kernels.
    padding = np.full((_bucket(len(voxels), 256) - len(voxels), 3), FAR_AWAY, np.float32)
    voxels = jnp.asarray(np.concatenate([voxels, padding]))
    reference = jnp.asarray(HOME_Q if q_reference is None else q_reference, dtype=jnp.float32)

    def feasible(obj_from_hand: np.ndarray, world_from_obj: np.ndarray) -> np.ndarray:
        # Pad both axes to power-of-two buckets so that the jitted matrix compiles for few shapes only.
        g, p = len(obj_from_hand), len(world_from_obj)
        hands = _pad(np.asarray(obj_from_hand, np.float32), _bucket(g))
        poses = _pad(np.asarray(world_from_obj, np.float32), _bucket(p))
        ok, _ = feasibility_matrix(jnp.asarray(hands), jnp.asarray(poses), voxels, reference)
        return np.asarray(ok)[:g, :p]

    return feasible


def _bucket(n: int, smallest: int = 8) -> int:
    """The power of two >= n (at least `smallest`)."""
    return max(smallest, 1 << max(0, int(n) - 1).bit_length())


def _pad(poses: np.ndarray, n: int) -> np.ndarray:
    """(k, 4, 4) -> (n, 4, 4), repeating the first pose (its results are cut off)."""
    return np.concatenate([poses, np.repeat(poses[:1], n - len(poses), axis=0)]) if n > len(poses) else poses


def sample_object_grasps(
    clouds: Sequence[np.ndarray],
    normals: Sequence[np.ndarray],
    frames: Sequence[np.ndarray],
    n: int,
    rng: np.random.Generator,
) -> dict[int, np.ndarray]:
    """Up to n antipodal grasps per object (gpp.geometry.grasps.sample_grasps), as obj_from_hand (G, 4, 4).

    clouds, normals: (N_i, 3) world frame; frames: (4, 4) world_from_obj of each object's planning frame.
    Drawn with the planner's sampler (`sample_grasp_rounds`): the same poses as `sample_grasps` for the
    same rng, without the contact indices and fixed-shape, so that a packing cycle does not recompile and
    re-run the contact search (31 of a 56 s CPU cycle before).
    """
    from gpp.planning.components import prepare_cloud, sample_grasp_rounds

    out = {}
    for index, (cloud, normal, frame) in enumerate(zip(clouds, normals, frames, strict=True)):
        prepared = prepare_cloud(np.asarray(cloud), np.asarray(normal), rng)
        world_from_hand = sample_grasp_rounds(prepared, n, rng).poses
        out[index] = np.linalg.inv(np.asarray(frame, dtype=np.float64)) @ world_from_hand
    return out
