"""A small, exactly understood world for testing Algorithm 1 without the robot or the cost kernels.

A box in its model frame (origin at the bottom centre). Grasps close across the box's x faces (hand y = obj x)
and are rotated by theta about that axis, so the hand's z axis is (0, sin theta, cos theta) in the object
frame. "Feasible" means the palm points up in the world (hand z . world z >= 0.5, an approach from above)
and the hand is within reach of the base. Upright, only grasps with cos theta >= 0.5 work; upside down only
cos theta <= -0.5; on a y face, sin theta <= -0.5 or >= 0.5: a flip needs a regrasp on a y face.
"""

from __future__ import annotations

import numpy as np

from gpp.frames import TABLE_Z, TEMPORARY_PLACE_XY
from gpp.planning.regrasp import Components, CostWeights, MotionResult, ObjectFrameCloud, ObjectToPlan
from gpp.transforms import np_pose

HALF = np.array([0.03, 0.04, 0.05])  # box half extents [m]
REACH = 0.85  # m, horizontal reach of the fake arm


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def box_object(x: float = 0.40, y: float = 0.0, n: int = 256, seed: int = 0) -> ObjectToPlan:
    """An upright box resting on the table at (x, y), its cloud in the world frame, object frame attached."""
    rng = np.random.default_rng(seed)
    axis = rng.integers(0, 3, n)
    sign = rng.choice([-1.0, 1.0], n)
    local = rng.uniform(-1, 1, (n, 3)) * HALF
    local[np.arange(n), axis] = sign * HALF[axis]
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis] = sign
    world_from_obj = np_pose(np.eye(3), np.array([x, y, TABLE_Z]))
    points_obj = local + np.array([0, 0, HALF[2]])
    return ObjectToPlan(
        cloud=points_obj + world_from_obj[:3, 3],
        normals=normals,
        uncertainty=np.ones(n),
        world_from_obj=world_from_obj,
    )


def upright_at(x: float, y: float) -> np.ndarray:
    return np_pose(np.eye(3), np.array([x, y, TABLE_Z]))


def upside_down_at(x: float, y: float) -> np.ndarray:
    return np_pose(rot_x(np.pi), np.array([x, y, TABLE_Z + 2 * HALF[2]]))


def on_side_at(x: float, y: float) -> np.ndarray:
    """The box lying on its -y face (rotated +90 deg about x): grasps with sin theta >= 0.5 reach it."""
    rotation = rot_x(np.pi / 2)
    centre = np.array([x, y, TABLE_Z + HALF[1]])
    return np_pose(rotation, centre - rotation @ np.array([0, 0, HALF[2]]))


def grasp_pose(theta: float) -> np.ndarray:
    """obj_from_hand of the grasp across the x faces rotated by theta: hand y = obj x."""
    # columns: hand x, hand y, hand z in the object frame
    hand_y = np.array([1.0, 0.0, 0.0])
    hand_z = np.array([0.0, np.sin(theta), np.cos(theta)])
    hand_x = np.cross(hand_y, hand_z)
    return np_pose(np.stack([hand_x, hand_y, hand_z], axis=1), np.array([0.0, 0.0, HALF[2]]))


def face_down_places(rng: np.random.Generator, n: int) -> np.ndarray:
    """n temporary placements: a random face of the box down, random yaw, at TEMPORARY_PLACE_XY."""
    faces = [np.eye(3), rot_x(np.pi), rot_x(np.pi / 2), rot_x(-np.pi / 2)]
    heights = [HALF[2], HALF[2], HALF[1], HALF[1]]
    out = np.zeros((n, 4, 4))
    for i in range(n):
        k = int(rng.integers(len(faces)))
        yaw = rng.uniform(0, 2 * np.pi)
        c, s = np.cos(yaw), np.sin(yaw)
        rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        rotation = rz @ faces[k]
        # the box centre (0, 0, HALF_z) in the object frame goes to height TABLE_Z + heights[k]
        centre = np.array([*TEMPORARY_PLACE_XY, TABLE_Z + heights[k]])
        out[i] = np_pose(rotation, centre - rotation @ np.array([0, 0, HALF[2]]))
    return out


def fake_feasibility(obj_from_hand: np.ndarray, world_from_obj: np.ndarray, obstacles: np.ndarray):
    world_from_hand = world_from_obj[None] @ obj_from_hand[:, None]  # (G, P, 4, 4)
    up = world_from_hand[..., 2, 2] >= 0.5
    position = world_from_hand[..., :3, 3]
    reach = np.linalg.norm(position[..., :2], axis=-1) <= REACH
    above = position[..., 2] > TABLE_Z
    q = np.concatenate([position, world_from_hand[..., :3, 2]], axis=-1)  # a stand-in "configuration"
    return up & reach & above, q.astype(np.float32)


def make_components(
    cost: str = "step",
    grasp_prob=None,
    motion=None,
    step: float = 1.0,
    task: float = 1.0,
) -> Components:
    """Fake components. grasp_prob(theta (G,)) -> (G,) probabilities for the scorer; motion: a planner."""

    def sample_grasps(key, cloud: ObjectFrameCloud, n: int):
        rng = np.random.default_rng(np.asarray(key_data(key)))
        thetas = rng.uniform(0, 2 * np.pi, n)
        return np.stack([grasp_pose(t) for t in thetas]), np.ones(n, dtype=bool)

    def sample_places(key, cloud: ObjectFrameCloud, n: int):
        rng = np.random.default_rng(np.asarray(key_data(key)))
        return face_down_places(rng, n), np.ones(n, dtype=bool)

    def score(key, cloud, obj_from_hand, world_from_obj):
        theta = np.arctan2(obj_from_hand[:, 1, 2], obj_from_hand[:, 2, 2])
        grasp_cost = np.zeros(len(obj_from_hand))
        if grasp_prob is not None:
            grasp_cost = -0.5 * np.log(np.clip(grasp_prob(theta), 1e-6, 1.0))
        return grasp_cost, np.zeros(len(world_from_obj))

    return Components(
        sample_grasps=sample_grasps,
        sample_places=sample_places,
        score=score,
        feasibility=fake_feasibility,
        plan_motion=motion,
        weights=CostWeights(cost, step=step, task=task, first_plan=cost == "none"),
        q_start=np.zeros(6),
    )


def key_data(key) -> np.ndarray:
    import jax

    return np.asarray(jax.random.key_data(key)).astype(np.uint64)


def straight_motion(q_from, q_to, obstacles, held) -> MotionResult:
    return MotionResult(True, np.stack([q_from, q_to]))


def make_preset_components(preset_name: str, grasp_probs: dict, place_probs: dict, motion=None) -> Components:
    """Fake world scored like the real presets: per estimator e of the preset, a probability function of
    the grasp angle theta (grasp_probs[e]) or of the placement's rotation (place_probs[e]); the per-use cost
    is sum_e -0.5 * factor * log(p_e), as `gpp.costs.scoring` computes it."""
    from gpp.costs.presets import get_preset
    from gpp.planning.components import cost_weights

    preset = get_preset(preset_name)
    base = make_components(preset.name, motion=motion)

    def score(key, cloud, obj_from_hand, world_from_obj):
        theta = np.arctan2(obj_from_hand[:, 1, 2], obj_from_hand[:, 2, 2])
        grasp = np.zeros(len(obj_from_hand))
        for estimator in preset.grasp:
            grasp += -0.5 * preset.grasp_factor * np.log(np.clip(grasp_probs[estimator](theta), 1e-6, 1.0))
        place = np.zeros(len(world_from_obj))
        for estimator in preset.place:
            place += (
                -0.5
                * preset.place_factor
                * np.log(np.clip(place_probs[estimator](world_from_obj), 1e-6, 1.0))
            )
        return grasp, place

    import dataclasses

    return dataclasses.replace(base, score=score, weights=cost_weights(preset))
