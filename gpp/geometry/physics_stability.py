"""The physics stability judge: release the object at the placement in the simulator, simulate about 1 s,
stable iff it moved less than 5 mm and turned less than 5 degrees.

Batched over placements and objects: every (object, placement) pair is one scene of a single-object world
(all such worlds have the same state size, so C MuJoCo rolls them out together; MJX batches the
placements of one object).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from gpp import frames
from gpp.objects.model import ObjectModel
from gpp.sim.physics import PhysicsConfig, resolve_backend, simulate
from gpp.sim.world import WorldConfig, build_world


@dataclasses.dataclass(frozen=True)
class PhysicsStabilityConfig:
    """Physics judge settings."""

    duration: float = 1.0  # s simulated after release; issue 3
    max_translation: float = 0.005  # m; issue 3
    max_rotation_deg: float = 5.0  # issue 3
    release_height: float = 0.0005  # m above the placement, so the release starts without penetration
    physics: PhysicsConfig = PhysicsConfig()
    world: WorldConfig = WorldConfig()


DEFAULT_PHYSICS_STABILITY = PhysicsStabilityConfig()


@dataclasses.dataclass(frozen=True)
class PhysicsJudgement:
    """stable (P,) bool; translation (P,) [m] and rotation (P,) [rad] of the object from release to the end;
    final_world_from_obj (P, 4, 4) in the caller's frame."""

    stable: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    final_world_from_obj: np.ndarray


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    relative = np.einsum("...ji,...jk->...ik", a, b)
    cos = (np.trace(relative, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def judge_placements_physics(
    objects: Sequence[ObjectModel],
    world_from_obj: Sequence[np.ndarray],
    table_z: float = frames.TABLE_Z,
    config: PhysicsStabilityConfig = DEFAULT_PHYSICS_STABILITY,
) -> list[PhysicsJudgement]:
    """Judge placements of several objects in one batched simulation.

    objects: the ObjectModels (mesh in model frame); world_from_obj[i]: (P_i, 4, 4) placements of object
    i in a frame whose table top is at z = table_z [m] (they are moved onto the simulator's table).
    Returns one PhysicsJudgement per object.
    """
    if len(objects) != len(world_from_obj):
        raise ValueError(f"{len(objects)} objects but {len(world_from_obj)} placement arrays")
    shift = np.eye(4)
    shift[2, 3] = frames.TABLE_Z - table_z + config.release_height
    models, qpos, starts, counts = [], [], [], []
    worlds = []
    for obj, poses in zip(objects, world_from_obj, strict=True):
        poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
        world = build_world([obj], (), config.world)
        worlds.append(world)
        released = shift @ poses
        starts.append(released)
        counts.append(len(poses))
        for pose in released:
            models.append(world.model)
            qpos.append(world.qpos_from_poses(pose[None]))
    if not models:
        return []
    qpos_arr = np.stack(qpos)
    qvel = np.zeros((len(qpos_arr), worlds[0].model.nv))
    n_steps = max(1, int(round(config.duration / config.world.timestep)))
    physics = config.physics
    if len(worlds) == 1 or resolve_backend(physics.backend) == "mujoco":
        same_model = len(worlds) == 1
        final_qpos, _ = simulate(models[0] if same_model else models, qpos_arr, qvel, n_steps, physics)
    else:  # MJX batches scenes of one model: one call per object
        parts, row = [], 0
        for world, count in zip(worlds, counts, strict=True):
            parts.append(
                simulate(world.model, qpos_arr[row : row + count], qvel[row : row + count], n_steps, physics)[
                    0
                ]
            )
            row += count
        final_qpos = np.concatenate(parts)
    out, row = [], 0
    for world, released, count in zip(worlds, starts, counts, strict=True):
        final = world.poses_from_qpos(final_qpos[row : row + count])[:, 0]
        row += count
        translation = np.linalg.norm(final[:, :3, 3] - released[:, :3, 3], axis=1)
        rotation = _rotation_angle(released[:, :3, :3], final[:, :3, :3])
        stable = (translation < config.max_translation) & (rotation < np.radians(config.max_rotation_deg))
        back = np.linalg.inv(shift) @ final
        out.append(PhysicsJudgement(stable, translation, rotation, back))
    return out


def is_stable_physics(
    obj: ObjectModel,
    world_from_obj: np.ndarray,
    table_z: float = frames.TABLE_Z,
    config: PhysicsStabilityConfig = DEFAULT_PHYSICS_STABILITY,
) -> np.ndarray:
    """(P, 4, 4) placements of one object -> (P,) bool stable under physics."""
    return judge_placements_physics([obj], [world_from_obj], table_z, config)[0].stable
