"""World builder: task registry, fixtures, collision filtering, inertia, robot hook."""

import mujoco
import numpy as np
import pytest

from gpp import frames
from gpp.errors import GppError
from gpp.sim import world as W
from sim.helpers import box_object, primitive_pool


def _collides(model: mujoco.MjModel, g1: int, g2: int) -> bool:
    return bool(
        (model.geom_contype[g1] & model.geom_conaffinity[g2])
        or (model.geom_contype[g2] & model.geom_conaffinity[g1])
    )


def test_unknown_task_lists_valid_ones():
    with pytest.raises(GppError, match="valid tasks: blocks, bottles, canonical, packing"):
        W.task_layout("stacking")


def test_layout_object_counts():
    assert {name: W.task_layout(name).n_objects for name in W.TASK_LAYOUTS} == {
        "canonical": 5,
        "packing": 6,
        "bottles": 2,
        "blocks": 5,
    }


def test_packing_box_interior_and_walls():
    fixtures = {f.name: f for f in W.packing_box_fixtures()}
    lo_x = fixtures["box_wall_xneg"].pos[0] + fixtures["box_wall_xneg"].size[0]
    hi_x = fixtures["box_wall_xpos"].pos[0] - fixtures["box_wall_xpos"].size[0]
    lo_y = fixtures["box_wall_yneg"].pos[1] + fixtures["box_wall_yneg"].size[1]
    hi_y = fixtures["box_wall_ypos"].pos[1] - fixtures["box_wall_ypos"].size[1]
    floor_top = fixtures["box_floor"].pos[2] + fixtures["box_floor"].size[2]
    wall_top = fixtures["box_wall_xneg"].pos[2] + fixtures["box_wall_xneg"].size[2]
    assert np.allclose([hi_x - lo_x, hi_y - lo_y, wall_top - floor_top], frames.PACKING_BOX_INTERIOR)
    assert np.allclose([(lo_x + hi_x) / 2, (lo_y + hi_y) / 2], frames.PACKING_BOX_XY)
    assert np.isclose(2 * fixtures["box_wall_xneg"].size[0], frames.PACKING_BOX_WALL)


def test_coasters_in_workspace_without_overlap():
    coasters = W.sample_coasters(np.random.default_rng(3), 2)
    (a, b) = coasters
    assert np.hypot(a.pos[0] - b.pos[0], a.pos[1] - b.pos[1]) > a.size[0] + b.size[0]
    for c in coasters:
        assert 0.04 <= c.size[0] <= 0.06 and 0.0025 <= c.size[1] <= 0.01
        assert np.isclose(c.pos[2] - c.size[1], frames.TABLE_Z)


def test_collision_filtering_and_inertia():
    objects = primitive_pool()[:3]
    world = W.build_world(objects, W.packing_box_fixtures())
    model = world.model
    fixture_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0]
    object_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    assert len(fixture_geoms) == 6  # table + floor + 4 walls
    for i in fixture_geoms:
        for j in fixture_geoms:
            if i < j:
                assert not _collides(model, i, j)
    for i in object_geoms:
        assert all(_collides(model, i, j) for j in fixture_geoms)
        assert all(
            _collides(model, i, j) for j in object_geoms if model.geom_bodyid[j] != model.geom_bodyid[i]
        )
    assert model.nmat >= 1  # mjx.ray needs a material
    # box_a 5x4x3 cm at 400 kg/m^3; centre of mass at half height in the model frame
    body = world.object_body_ids[0]
    assert np.isclose(model.body_mass[body], 400.0 * 0.05 * 0.04 * 0.03, rtol=1e-6)
    assert np.allclose(model.body_ipos[body], [0.0, 0.0, 0.015], atol=1e-9)
    expected = (
        400.0
        * 0.05
        * 0.04
        * 0.03
        / 12.0
        * np.array([0.04**2 + 0.03**2, 0.05**2 + 0.03**2, 0.05**2 + 0.04**2])
    )
    assert np.allclose(np.sort(model.body_inertia[body]), np.sort(expected), rtol=1e-5)


def test_pose_round_trip_and_extra_bodies():
    extra = (
        '<body name="robot_base" pos="0 0 0.2">'
        '<geom type="sphere" size="0.02" contype="4" conaffinity="1"/></body>'
    )
    world = W.build_world([box_object("b", (0.04, 0.04, 0.04))], extra_bodies=extra)
    assert mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, "robot_base") >= 0
    pose = np.eye(4)
    angle = 0.7
    pose[:3, :3] = [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    pose[:3, 3] = [0.4, 0.1, -0.05]
    qpos = world.qpos_from_poses(pose[None])
    assert np.allclose(world.poses_from_qpos(qpos)[0], pose, atol=1e-12)


def test_bad_fixture_and_empty_world():
    with pytest.raises(GppError, match="valid shapes"):
        W.Fixture("f", "sphere", (0.1,), (0.0, 0.0, 0.0))
    with pytest.raises(GppError, match="at least one object"):
        W.build_world([])


def test_mjx_contact_cap_auto_explicit_and_off():
    objects = [box_object(f"b{i}", (0.04, 0.03, 0.02)) for i in range(3)]
    box = W.packing_box_fixtures()
    far = W.WorldConfig(fixture_region=(0.2, 0.6, -0.3, 0.3))  # the settling region: the box does not collide
    assert W.WorldConfig().max_contact_points == 0  # auto by default
    assert W.contact_cap(W.build_world(objects, box, far).model) == 3 * W.CONTACTS_PER_OBJECT
    # a colliding fixture or a robot: contact counts not measured, so no cap
    assert W.contact_cap(W.build_world(objects, box, W.WorldConfig()).model) == -1
    assert W.auto_contact_cap(3, (), W.WorldConfig(), extra_geoms=True) == -1
    assert W.contact_cap(W.build_world(objects, (), W.WorldConfig(max_contact_points=-1)).model) == -1
    assert W.contact_cap(W.build_world(objects, (), W.WorldConfig(max_contact_points=20)).model) == 20
    with pytest.raises(GppError, match="must be -1"):
        W.WorldConfig(max_contact_points=-2)
