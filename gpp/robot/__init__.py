"""The UR5 arm with its parallel-jaw gripper: kinematics, collision, regrasp feasibility, motion planning.

`fk`, `ik`, `fk_hand`, `ik_hand` are pure JAX kernels vmapped over leading axes; `feasibility_matrix` fills
the regrasp graph's G x P matrix in one jitted call; `plan_motion` (OMPL) connects two configurations.
"""

from gpp.robot.collision import CollisionConfig, collision_free, make_obstacles, no_obstacles
from gpp.robot.feasibility import Infeasible, feasibility_matrix, feasibility_matrix_detailed
from gpp.robot.kinematics import (
    FLANGE_FROM_HAND,
    HAND_FROM_FLANGE,
    HOME_Q,
    JOINT_LOWER,
    JOINT_UPPER,
    fk,
    fk_hand,
    ik,
    ik_hand,
    within_limits,
)

_LAZY = {
    "plan_motion": "gpp.robot.motion",
    "MotionPlan": "gpp.robot.motion",
    "MotionConfig": "gpp.robot.motion",
}


def __getattr__(name: str):
    # The motion planner imports OMPL; load it only when asked for.
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gpp.robot' has no attribute {name!r}")


__all__ = [
    "FLANGE_FROM_HAND",
    "HAND_FROM_FLANGE",
    "HOME_Q",
    "JOINT_LOWER",
    "JOINT_UPPER",
    "CollisionConfig",
    "Infeasible",
    "MotionConfig",
    "MotionPlan",
    "collision_free",
    "feasibility_matrix",
    "feasibility_matrix_detailed",
    "fk",
    "fk_hand",
    "ik",
    "ik_hand",
    "make_obstacles",
    "no_obstacles",
    "plan_motion",
    "within_limits",
]
