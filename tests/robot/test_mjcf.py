"""The MJCF arm: it compiles alone and inside the simulator's world, and its sites agree with FK."""

import mujoco
import numpy as np

from gpp.robot.kinematics import FLANGE_FROM_HAND, HOME_Q
from gpp.robot.mjcf import robot_mjcf, standalone_xml
from gpp.robot.reference import np_fk


def _site_pose(model, data, name):
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    pose = np.eye(4)
    pose[:3, :3] = data.site_xmat[site].reshape(3, 3)
    pose[:3, 3] = data.site_xpos[site]
    return pose


def test_sites_match_fk_for_random_configurations():
    model = mujoco.MjModel.from_xml_string(standalone_xml())
    data = mujoco.MjData(model)
    assert model.nq == 6 and model.nu == 6
    for q in np.random.default_rng(0).uniform(-np.pi, np.pi, (50, 6)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        flange = np_fk(q)
        np.testing.assert_allclose(_site_pose(model, data, "ur5_flange"), flange, atol=1e-9)
        np.testing.assert_allclose(_site_pose(model, data, "ur5_hand"), flange @ FLANGE_FROM_HAND, atol=1e-9)


def test_servos_hold_home_under_gravity():
    model = mujoco.MjModel.from_xml_string(standalone_xml())
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:] = HOME_Q
    for _ in range(250):
        mujoco.mj_step(model, data)
    np.testing.assert_allclose(data.qpos, HOME_Q, atol=1e-3)


def test_arm_goes_into_the_simulator_world():
    from gpp.sim import world as sim_world

    assets, bodies = robot_mjcf()
    xml = sim_world.world_xml([], (), sim_world.WorldConfig(), assets, bodies)
    model = mujoco.MjModel.from_xml_string(xml)
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "ur5_hand") >= 0
    geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "ur5_palm")
    assert model.geom_contype[geom] == 4 and model.geom_conaffinity[geom] == 1
