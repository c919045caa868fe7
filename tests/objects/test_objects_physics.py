"""Physics check of the canonical pose: each object, colliding with its convex parts, stays put on a table."""

import mujoco
import numpy as np
import pytest
import trimesh

from gpp.objects.generators import CATEGORIES, generate
from gpp.objects.model import ObjectModel
from gpp.objects.sets import members


def _fmt(values: np.ndarray) -> str:
    return " ".join(f"{v:.9g}" for v in np.ravel(values))


def settle_in_identity_pose(obj, seconds: float = 1.0) -> tuple[float, float]:
    """Drop the object from 2 mm in its identity pose onto a plane (C MuJoCo, convex parts as mesh geoms).

    Returns (rotation angle from identity [deg], horizontal drift [m]) after `seconds`.
    """
    assets = "".join(
        f'<mesh name="p{k}" vertex="{_fmt(p.vertices)}"/>' for k, p in enumerate(obj.convex_parts)
    )
    geoms = "".join(
        f'<geom type="mesh" mesh="p{k}" density="500" friction="0.8 0.01 0.001"/>'
        for k in range(len(obj.convex_parts))
    )
    xml = (
        f'<mujoco><option timestep="0.002"/><asset>{assets}</asset><worldbody>'
        f'<geom type="plane" size="1 1 0.1"/><body pos="0 0 0.002"><freejoint/>{geoms}</body>'
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    quat = data.qpos[3:7]
    angle = float(np.degrees(2.0 * np.arccos(min(1.0, abs(quat[0])))))
    return angle, float(np.linalg.norm(data.qpos[:2]))


@pytest.mark.parametrize("category", sorted(CATEGORIES))
def test_objects_rest_in_the_identity_pose(category):
    for index in (0, 1):
        obj = generate(category, index)
        angle, drift = settle_in_identity_pose(obj)
        assert angle < 1.0, (obj.name, angle)
        assert drift < 0.002, (obj.name, drift)


def test_an_unstable_object_does_not_pass():
    """The check can fail: a slab overhanging its narrow post (centre of mass outside the footprint) tips."""
    post = trimesh.creation.box([0.01, 0.01, 0.05])
    post.apply_translation([0.0, 0.0, 0.025])
    slab = trimesh.creation.box([0.08, 0.02, 0.01])
    slab.apply_translation([0.035, 0.0, 0.055])
    mesh = trimesh.boolean.union([post, slab], engine="manifold")
    obj = ObjectModel(name="overhang", category="custom", mesh=mesh, convex_parts=(post, slab))
    angle, _ = settle_in_identity_pose(obj, seconds=1.5)
    assert angle > 20.0


@pytest.mark.slow
def test_every_test_object_rests_in_the_identity_pose():
    for split in ("test1", "test2", "bottles", "coasters", "blocks"):
        for category, index in members(split):
            obj = generate(category, index)
            angle, drift = settle_in_identity_pose(obj)
            assert angle < 1.0 and drift < 0.002, (obj.name, angle, drift)
