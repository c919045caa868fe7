"""MJCF of the UR5 and its gripper for the simulator: capsules and boxes of `gpp.robot.collision`.

`robot_mjcf()` returns (assets, bodies) snippets for `gpp.sim.world.build_world(extra_assets=...,
extra_bodies=...)`; `standalone_xml()` wraps them in a model of their own. Body k carries joint k (hinge
about its z axis, qpos = the DH joint angle) and the geometry of DH frame k; the site "<prefix>flange" is
the flange frame of `fk` and "<prefix>hand" the gripper centre of `fk_hand`.
"""

from __future__ import annotations

import numpy as np

from gpp.robot.collision import ARM_CAPSULES, GRIPPER_BOXES
from gpp.robot.kinematics import FLANGE_FROM_HAND, HOME_Q, JOINT_LOWER, JOINT_UPPER, UR5_A, UR5_ALPHA, UR5_D
from gpp.transforms import np_matrix_to_quat

ROBOT_CONTYPE, ROBOT_CONAFFINITY = 4, 1  # collide with objects (ct 1), not with fixtures or itself

# Link masses [kg] of the UR5 URDF (shoulder .. wrist 3) and of a 2F-85 gripper.
_LINK_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
_GRIPPER_MASS = 0.9


def _fixed_part(i: int) -> np.ndarray:
    """Tz(d_i) Tx(a_i) Rx(alpha_i): DH frame i in body i+1's frame after its joint rotation."""
    c, s = np.cos(UR5_ALPHA[i]), np.sin(UR5_ALPHA[i])
    out = np.eye(4)
    out[:3, :3] = [[1, 0, 0], [0, c, -s], [0, s, c]]
    out[:3, 3] = (UR5_A[i], 0.0, UR5_D[i])
    return out


def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


def _pose_attrs(pose: np.ndarray) -> str:
    return f'pos="{_fmt(pose[:3, 3])}" quat="{_fmt(np_matrix_to_quat(pose[:3, :3]))}"'


def robot_mjcf(
    prefix: str = "ur5_", contype: int = ROBOT_CONTYPE, conaffinity: int = ROBOT_CONAFFINITY, group: int = 2
) -> tuple[str, str]:
    """(assets, bodies) MJCF snippets of the arm and gripper at the world origin.

    Bodies carry explicit inertials (worlds may compile with inertiafromgeom="false") and gravcomp="1",
    joints have damping, so the arm holds its pose without actuators; the simulator sets qpos directly
    (joint names "<prefix>joint1".."6") or adds position actuators from `robot_actuators_mjcf`.
    """
    material = f"{prefix}grey"
    assets = f'<material name="{material}" rgba="0.55 0.58 0.62 1"/>'
    geom_attrs = f'contype="{contype}" conaffinity="{conaffinity}" group="{group}" material="{material}"'

    def capsules_in(frame: int, frame_in_body: np.ndarray) -> str:
        out = []
        for c in ARM_CAPSULES:
            if c.frame != frame:
                continue
            ends = np.array([c.start, c.end]) @ frame_in_body[:3, :3].T + frame_in_body[:3, 3]
            out.append(
                f'<geom name="{prefix}{c.name}" type="capsule" fromto="{_fmt(ends)}" size="{c.radius}" '
                f"{geom_attrs}/>"
            )
        return "".join(out)

    xml = [f'<body name="{prefix}base" pos="0 0 0">', capsules_in(0, np.eye(4))]
    for k in range(6):
        parent_fixed = np.eye(4) if k == 0 else _fixed_part(k - 1)
        fixed = _fixed_part(k)
        mass = _LINK_MASS[k]
        com = 0.5 * fixed[:3, 3]
        xml.append(
            f'<body name="{prefix}link{k + 1}" {_pose_attrs(parent_fixed)} gravcomp="1">'
            f'<inertial pos="{_fmt(com)}" mass="{mass}" diaginertia="{_fmt([0.01 * mass] * 3)}"/>'
            f'<joint name="{prefix}joint{k + 1}" type="hinge" axis="0 0 1" '
            f'range="{JOINT_LOWER[k]:.9g} {JOINT_UPPER[k]:.9g}" damping="5" armature="0.01"/>'
            + capsules_in(k + 1, fixed)
        )
    flange = _fixed_part(5)
    hand = flange @ FLANGE_FROM_HAND
    xml.append(f'<site name="{prefix}flange" {_pose_attrs(flange)} size="0.005"/>')
    xml.append(
        f'<body name="{prefix}gripper" {_pose_attrs(hand)} gravcomp="1">'
        f'<inertial pos="0 0 0.08" mass="{_GRIPPER_MASS}" diaginertia="0.002 0.002 0.001"/>'
        f'<site name="{prefix}hand" pos="0 0 0" size="0.005"/>'
    )
    for name, box in zip(("finger_left", "finger_right", "palm", "body"), GRIPPER_BOXES, strict=True):
        centre, half = box.mean(axis=0), (box[1] - box[0]) / 2
        xml.append(
            f'<geom name="{prefix}{name}" type="box" pos="{_fmt(centre)}" size="{_fmt(half)}" {geom_attrs}/>'
        )
    xml.append("</body>" * 8)
    return assets, "".join(xml)


def robot_actuators_mjcf(prefix: str = "ur5_", kp: float = 2000.0) -> str:
    """`<actuator>` block of position servos on the six joints (for a world that drives the arm)."""
    servos = "".join(
        f'<position name="{prefix}servo{k}" joint="{prefix}joint{k}" kp="{kp}" kv="{0.1 * kp}" '
        f'ctrlrange="{JOINT_LOWER[k - 1]:.9g} {JOINT_UPPER[k - 1]:.9g}"/>'
        for k in range(1, 7)
    )
    return f"<actuator>{servos}</actuator>"


def standalone_xml(prefix: str = "ur5_", q: tuple[float, ...] = HOME_Q) -> str:
    """A complete MJCF model: table plane at TABLE_Z, the arm at configuration q (qpos0), its servos."""
    from gpp.frames import TABLE_Z

    assets, bodies = robot_mjcf(prefix)
    return (
        '<mujoco model="ur5_gripper"><compiler angle="radian" inertiafromgeom="false" autolimits="true"/>'
        f"<asset>{assets}</asset><worldbody>"
        f'<geom name="table" type="plane" size="1 1 0.01" pos="0 0 {TABLE_Z}" material="{prefix}grey"/>'
        f"{bodies}</worldbody>{robot_actuators_mjcf(prefix)}"
        f'<keyframe><key name="home" qpos="{_fmt(q)}"/></keyframe></mujoco>'
    )
