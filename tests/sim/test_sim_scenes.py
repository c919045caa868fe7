"""Scenes: settled at rest over the workspace without interpenetration; deterministic; files round-trip."""

import json
import re

import numpy as np
import pytest
import trimesh

from gpp import frames
from gpp.errors import GppError
from gpp.sim import physics as P
from gpp.sim import scenes as S
from sim.helpers import primitive_pool, surface_samples


@pytest.fixture(scope="module")
def packing_scenes():
    return S.make_scenes("packing", primitive_pool(), 3, seed=7)


def _max_penetration(scene: S.Scene) -> float:
    """Deepest point of any object inside another object or below the table [m]."""
    worst = 0.0
    posed = scene.posed_meshes()
    for i, obj in enumerate(scene.objects):
        points = surface_samples(obj, scene.world_from_obj[i], 400, seed=i)
        worst = max(worst, float(frames.TABLE_Z - points[:, 2].min()))
        for j, other in enumerate(posed):
            if i != j:
                worst = max(worst, float(trimesh.proximity.signed_distance(other, points).max()))
    return worst


def test_settled_scenes_rest_inside_workspace_without_interpenetration(packing_scenes):
    assert len(packing_scenes) == 3
    for scene in packing_scenes:
        assert scene.task == "packing" and len(scene.objects) == 6 and len(scene.fixtures) == 5
        x, y = scene.world_from_obj[:, 0, 3], scene.world_from_obj[:, 1, 3]
        assert np.all((x >= frames.WORKSPACE_X[0]) & (x <= frames.WORKSPACE_X[1]))
        assert np.all((y >= frames.WORKSPACE_Y[0]) & (y <= frames.WORKSPACE_Y[1]))
        assert _max_penetration(scene) < 0.002
        # at rest: another half second of physics moves nothing
        world, qpos = S.scene_world(scene)
        q, v = P.simulate(
            world.model, qpos[None], np.zeros((1, world.model.nv)), 125, P.PhysicsConfig("mujoco")
        )
        moved = np.linalg.norm(world.poses_from_qpos(q)[0, :, :3, 3] - scene.world_from_obj[:, :3, 3], axis=1)
        assert moved.max() < 0.003
    assert not np.allclose(packing_scenes[0].world_from_obj, packing_scenes[1].world_from_obj)


def test_generated_household_objects_do_not_interpenetrate():
    for scene in S.make_scenes("canonical", "test1", 2, seed=11):
        assert len(scene.objects) == 5 and _max_penetration(scene) < 0.002


def test_deterministic_from_seed(packing_scenes):
    again = S.make_scenes("packing", primitive_pool(), 1, seed=7)[0]
    assert [o.name for o in again.objects] == [o.name for o in packing_scenes[0].objects]
    assert np.allclose(again.world_from_obj, packing_scenes[0].world_from_obj)


def test_a_scene_needing_more_drops_settles_and_a_hopeless_one_is_a_clear_error():
    # Which packing scenes need another drop (objects rolled off the workspace, a boat kept rocking) depends
    # on the CPU's floating point (MuJoCo's SIMD paths: test1 seed 123's scene 4 needed four drops on an
    # Intel Xeon and one on an AMD EPYC), so the test finds a batch of five where one scene needs more than
    # one (about every other seed on the AMD machine): with one drop it is an error naming the scene and
    # seed, with the default drops the whole batch settles (a cap of three drops used to fail the batch)
    failure = None
    for seed in range(100, 120):
        try:
            S.make_scenes("packing", "test1", 5, seed=seed, config=S.SceneConfig(max_attempts=1))
        except S.SettleError as error:
            failure = error
            break
    assert failure is not None, "no batch of five packing scenes needed a second drop in 20 seeds"
    assert re.search(rf"scene [0-4] .seed {seed}. did not come to rest in 1 drops", str(failure))
    scenes = S.make_scenes("packing", "test1", 5, seed=seed)
    assert len(scenes) == 5 and max(_max_penetration(scene) for scene in scenes) < 0.002
    # a drop can never rest within one check: a GppError (printed without a traceback) that is also the
    # RuntimeError the redrawing callers catch
    with pytest.raises(GppError, match="try another seed or more drops") as error:
        S.make_scenes("canonical", primitive_pool(), 1, seed=0, config=S.SceneConfig(max_settle_s=0.2))
    assert isinstance(error.value, RuntimeError)
    # the redrawing callers' helper: the first seed that settles within 3 drops, seeds drawn lazily
    seeds = iter([5, 6])
    seed, scene = S.first_settled_scene("canonical", primitive_pool(), seeds)
    assert seed == 5 and next(seeds) == 6 and len(scene.objects) == 5
    with pytest.raises(S.SettleError, match="in 3 drops"):
        S.first_settled_scene("canonical", primitive_pool(), [0, 1], S.SceneConfig(max_settle_s=0.2))


def test_the_batched_rest_checks_equal_the_per_scene_ones(packing_scenes):
    # _check_chunk computes moved distances, off-table flags and speeds for a whole batch at once; each row
    # must be bit for bit what the one-scene computation gives (the settled poses depend on it)
    world, qpos = S.scene_world(packing_scenes[0])
    rng = np.random.default_rng(0)
    before = qpos[None] + rng.normal(0, 0.05, (64, world.model.nq))
    after = before + rng.normal(0, 0.02, before.shape)
    after[5, world.object_qpos_adr[2]] = 9.0  # one object far off the table
    qvel = rng.normal(0, 0.1, (64, world.model.nv))
    batched = S._chunk_of(world, before, after, qvel, 0.0)
    assert batched.off[5, 2] and batched.off.sum() >= 1
    for i in range(64):
        single = S._chunk_of(world, before[i], after[i], qvel[i], 0.0)
        for a, b in zip(batched, single, strict=True):
            np.testing.assert_array_equal(a[i], b)


def test_a_scene_that_blew_up_is_dropped_again_at_once(packing_scenes):
    world, qpos = S.scene_world(packing_scenes[0])
    p = S._Pending(
        0, 0, packing_scenes[0].objects, (), world, np.random.default_rng(0), qpos, np.zeros(world.model.nv)
    )
    config = S.SceneConfig()
    blown = qpos.copy()
    blown[world.object_qpos_adr[1]] = np.nan
    still = np.zeros(world.model.nv)
    S._after_chunk(p, blown, still, config, S._chunk_of(world, qpos, blown, still, config.off_table_margin))
    assert p.attempt == 1 and not p.done and p.elapsed == 0.0  # restarted: fresh finite drop poses
    assert np.isfinite(p.qpos).all()


def test_generated_objects_and_coasters():
    (scene,) = S.make_scenes("bottles", "test1", 1, seed=1)
    assert [o.category for o in scene.objects] == ["task_bottle", "task_bottle"]
    assert [f.shape for f in scene.fixtures] == ["cylinder", "cylinder"]
    assert _max_penetration(scene) < 0.002


def test_save_load_round_trip(packing_scenes, tmp_path):
    scene = packing_scenes[0]
    S.save_scene(scene, tmp_path / "s")
    data = json.loads((tmp_path / "s" / "scene.json").read_text())
    assert data["camera"]["focal_px"] == 220.0 and len(data["camera"]["views"]) == 2
    loaded = S.load_scene(tmp_path / "s")
    assert loaded.task == "packing" and loaded.seed == scene.seed
    assert np.allclose(loaded.world_from_obj, scene.world_from_obj, atol=1e-12)
    for a, b in zip(loaded.objects, scene.objects, strict=True):
        assert a.name == b.name and a.category == b.category
        assert np.allclose(a.mesh.vertices, b.mesh.vertices, atol=1e-8)
        assert len(a.convex_parts) == len(b.convex_parts)
    assert [f.to_json() for f in loaded.fixtures] == [f.to_json() for f in scene.fixtures]


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: "{not json", "not valid JSON"),
        (lambda d: json.dumps({**d, "format": "other"}), "not a gpp scene file"),
        (lambda d: json.dumps({**d, "task": "stacking"}), "valid tasks"),
        (
            lambda d: json.dumps({**d, "objects": [{**d["objects"][0], "world_from_obj": [[1, 0], [0, 1]]}]}),
            "4x4",
        ),
        (
            lambda d: json.dumps({**d, "objects": [{**d["objects"][0], "mesh": "meshes/missing.obj"}]}),
            "does not exist",
        ),
        (
            lambda d: json.dumps(
                {**d, "objects": [{k: v for k, v in d["objects"][0].items() if k != "name"}]}
            ),
            "missing field 'name'",
        ),
    ],
)
def test_malformed_scene_files(packing_scenes, tmp_path, mutate, message):
    path = S.save_scene(packing_scenes[0], tmp_path / "s")
    path.write_text(mutate(json.loads(path.read_text())))
    with pytest.raises(GppError, match=message):
        S.load_scene(tmp_path / "s")
    with pytest.raises(GppError, match="no scene file"):
        S.load_scene(tmp_path / "nowhere")


def test_backend_dependent_defaults():
    mjx = S.SceneConfig(physics=P.PhysicsConfig("mjx"))
    cpu = S.SceneConfig(physics=P.PhysicsConfig("mujoco"))
    assert mjx.world_config().collision_shape == "hull" and cpu.world_config().collision_shape == "parts"
    assert mjx.group_size(8) == 8 and cpu.group_size(8) == 1
    region = cpu.world_config().fixture_region
    assert region[0] < frames.WORKSPACE_X[0] and region[1] > frames.WORKSPACE_X[1]
    # the packing box is outside the region: it gets no collisions while settling
    (scene,) = S.make_scenes("packing", primitive_pool(), 1, seed=0, config=cpu)
    world, _ = S.scene_world(scene, cpu.world_config())
    box = [g for g in range(world.model.ngeom) if world.model.geom_bodyid[g] == 0][1:]
    assert len(box) == 5 and not world.model.geom_contype[box].any()


@pytest.mark.slow
def test_mjx_backend_settles_scenes():
    config = S.SceneConfig(physics=P.PhysicsConfig("mjx"))
    scenes = S.make_scenes("canonical", primitive_pool()[:1] * 5, 2, seed=4, config=config)
    for scene in scenes:
        assert _max_penetration(scene) < 0.002
        z = scene.world_from_obj[:, 2, 3]
        assert np.all(z > frames.TABLE_Z - 0.002)


def test_drops_avoid_coasters():
    from gpp.sim.world import sample_coasters

    rng = np.random.default_rng(0)
    coasters = sample_coasters(rng, 2)
    obj = primitive_pool()[3]
    for _ in range(50):
        pose, _ = S._drop_pose(obj, rng, 0.0, coasters)
        centre = (obj.mesh.vertices @ pose[:3, :3].T + pose[:3, 3])[:, :2]
        centre = (centre.min(axis=0) + centre.max(axis=0)) / 2
        for c in coasters:
            assert np.hypot(centre[0] - c.pos[0], centre[1] - c.pos[1]) > c.size[0]
