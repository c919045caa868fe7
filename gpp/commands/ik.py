"""Solve the UR5's analytic IK for one pose and print all 8 solutions with their validity.

Example: gpp ik --pose 0.39 0 0.22 1 0 0 0 --hand   (the home pose: gripper pointing straight down)
The pose is x y z [m] and a unit quaternion qw qx qy qz, world (UR5 base) frame; --hand means it is the
gripper centre (hand frame of DESIGN.md: z = -approach, so the identity points the gripper down),
otherwise the wrist flange (z = approach: 0 1 0 0 points it down). Angles print in degrees.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gpp.errors import GppError


@dataclasses.dataclass(frozen=True)
class Args:
    pose: tuple[float, float, float, float, float, float, float]
    """x y z qw qx qy qz: position [m] and unit quaternion, world frame."""
    hand: bool = False
    """The pose is the gripper centre (hand frame), not the flange."""
    packing_box: bool = False
    """Also check collisions with the packing box (the packing task's fixture)."""


def run(args: Args) -> int:
    import jax
    import jax.numpy as jnp
    from rich.console import Console
    from rich.table import Table

    from gpp.robot import collision_free, fk, fk_hand, ik, ik_hand, no_obstacles, within_limits
    from gpp.robot.collision import CollisionConfig
    from gpp.transforms import np_pose_from_xyz_quat

    try:
        pose = np_pose_from_xyz_quat(list(args.pose))
    except ValueError as error:
        raise GppError(str(error)) from error
    with jax.enable_x64(True):
        target = jnp.asarray(pose)
        solutions, valid = (ik_hand if args.hand else ik)(target)
        reached = (fk_hand if args.hand else fk)(solutions)
        error = np.abs(np.asarray(reached) - pose[None]).max(axis=(1, 2))
        limits = np.asarray(within_limits(solutions))
    solutions, valid = np.asarray(solutions), np.asarray(valid)
    free = np.asarray(
        collision_free(
            solutions.astype(np.float32), no_obstacles(), CollisionConfig(packing_box=args.packing_box)
        )
    )
    frame = "gripper centre" if args.hand else "flange"
    table = Table(title=f"UR5 IK solutions (deg), {frame} at {' '.join(f'{v:g}' for v in args.pose)}")
    table.add_column("#", justify="right")
    for j in range(6):
        table.add_column(f"q{j + 1}", justify="right")
    for name in ("valid", "limits", "free", "FK err [m]"):
        table.add_column(name, justify="right")
    for k in range(8):
        angles = [f"{np.degrees(v):.2f}" if valid[k] else "-" for v in solutions[k]]
        table.add_row(
            str(k),
            *angles,
            "yes" if valid[k] else "no",
            ("yes" if limits[k] else "no") if valid[k] else "-",
            ("yes" if free[k] else "no") if valid[k] else "-",
            f"{error[k]:.1e}" if valid[k] else "-",
        )
    console = Console(width=max(Console().width, 110))
    console.print(table)
    console.print(
        f"{int(valid.sum())} of 8 solutions valid; {int((valid & limits & free).sum())} within limits and "
        "collision-free against the table" + (" and the packing box" if args.packing_box else "") + "."
    )
    return 0
