"""Random settled scenes of a task: objects dropped over the workspace and simulated until they rest.

`make_scenes` samples objects and fixtures per scene, drops the objects at random orientations and
staggered heights, simulates all scenes at once (physics backend from the config) and re-drops objects that
left the table region, until every object is at rest. `save_scene` / `load_scene` exchange scenes as a
folder with `scene.json` and the meshes as OBJ files beside it (no pickle).
"""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from gpp import frames
from gpp.errors import GppError
from gpp.objects.model import ObjectModel
from gpp.sim.physics import PhysicsConfig, resolve_backend, simulate
from gpp.sim.world import Fixture, World, WorldConfig, build_world, task_layout

SCENE_FORMAT = "gpp-scene"
SCENE_VERSION = 1


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """One settled scene.

    task: layout name (gpp.sim.world.TASK_LAYOUTS). objects: the n objects, model frame meshes.
    world_from_obj: (n, 4, 4) float64 rest poses [m], world frame. seed: the scene's seed.
    fixtures: static bodies with their world poses (packing box, coasters).
    """

    task: str
    objects: tuple[ObjectModel, ...]
    world_from_obj: np.ndarray
    seed: int
    fixtures: tuple[Fixture, ...] = ()

    def __post_init__(self) -> None:
        poses = np.asarray(self.world_from_obj, dtype=np.float64)
        if poses.shape != (len(self.objects), 4, 4):
            raise GppError(f"world_from_obj has shape {poses.shape}, expected ({len(self.objects)}, 4, 4)")
        object.__setattr__(self, "world_from_obj", poses)

    def posed_meshes(self) -> list[trimesh.Trimesh]:
        """Full meshes of the objects in the world frame."""
        pairs = zip(self.objects, self.world_from_obj, strict=True)
        return [obj.mesh.copy().apply_transform(pose) for obj, pose in pairs]


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """How scenes are dropped and settled.

    chunk_s: simulated time between rest checks [s]. max_settle_s: a scene not at rest by then is dropped
    again from scratch (up to max_attempts). rest_*: an object is at rest when its speeds are below these
    and it moved less than rest_displacement over the last chunk. off_table_margin: an object whose centre
    ends farther than this outside the workspace (or below the table) is re-dropped.
    scenes_per_object_set: consecutive scenes sharing one object sample (and fixtures). MJX batches the
    scenes of one model and compiles once per model, so None means 1 with C MuJoCo and all scenes of the
    call with MJX.
    """

    physics: PhysicsConfig = PhysicsConfig()
    world: WorldConfig = WorldConfig()
    chunk_s: float = 0.4
    max_settle_s: float = 8.0
    # Drops per scene before giving up (each from the scene's own random stream, so a scene that settles in
    # fewer is the same whatever this is). 10, not the 3 of the first sessions: 4 of 192 packing scenes
    # needed 4-6 (none of 96 canonical ones), which made a batch of 96 fail more often than not.
    max_attempts: int = 10
    rest_linear_speed: float = 0.01  # m/s
    rest_angular_speed: float = 0.1  # rad/s
    rest_displacement: float = 0.002  # m over one chunk
    drop_gap: float = 0.01  # m between the staggered objects (and above the table)
    off_table_margin: float = 0.0  # m: centres must stay over the workspace the camera sees
    max_redrops: int = 6  # per object and attempt
    scenes_per_object_set: int | None = None
    filter_far_fixtures: bool = True  # fixtures farther than 0.1 m from the workspace get no collisions

    def world_config(self) -> WorldConfig:
        """The world settings used for settling: far fixtures filtered when asked, collision shape resolved
        for the backend ("auto": hull with MJX, parts with C MuJoCo)."""
        world = self.world
        if world.collision_shape == "auto":
            shape = "hull" if resolve_backend(self.physics.backend) == "mjx" else "parts"
            world = dataclasses.replace(world, collision_shape=shape)
        if self.filter_far_fixtures and world.fixture_region is None:
            (x0, x1), (y0, y1), margin = frames.WORKSPACE_X, frames.WORKSPACE_Y, 0.1
            world = dataclasses.replace(
                world, fixture_region=(x0 - margin, x1 + margin, y0 - margin, y1 + margin)
            )
        return world

    def group_size(self, n_scenes: int) -> int:
        """Scenes per object sample (see scenes_per_object_set)."""
        if self.scenes_per_object_set is not None:
            return max(1, self.scenes_per_object_set)
        return n_scenes if resolve_backend(self.physics.backend) == "mjx" else 1


# ----------------------------------------------------------------------------------------------- objects


def _object_source(
    objects_or_split: str | Path | Sequence[ObjectModel], kind: str, seed: int
) -> str | list[ObjectModel]:
    """A set name for gpp.objects.sample_objects, or a list of ObjectModels to draw from."""
    from gpp.objects import SPLITS, load_object_set

    if isinstance(objects_or_split, Path) or (
        isinstance(objects_or_split, str)
        and objects_or_split not in SPLITS
        and Path(objects_or_split).is_dir()
    ):
        return list(load_object_set(objects_dir=objects_or_split, seed=seed))
    if isinstance(objects_or_split, str):
        if kind != "split" and objects_or_split in SPLITS:  # bottles / blocks use their task sets
            return {"bottle": "bottles", "block": "blocks"}[kind]
        return objects_or_split
    pool = list(objects_or_split)
    if not pool:
        raise GppError("the object list is empty")
    return pool


def _sample_objects(
    source: str | list[ObjectModel], n: int, rng: np.random.Generator, seed: int
) -> tuple[ObjectModel, ...]:
    """n objects, distinct when the source has enough (a list smaller than n is drawn with replacement)."""
    if isinstance(source, str):
        from gpp.objects import sample_objects

        return tuple(sample_objects(source, n, rng, seed=seed))
    picks = rng.choice(len(source), size=n, replace=len(source) < n)
    return tuple(source[int(i)] for i in picks)


# ----------------------------------------------------------------------------------------------- drops


def _drop_pose(
    obj: ObjectModel, rng: np.random.Generator, bottom_z: float, fixtures: Sequence[Fixture] = ()
) -> tuple[np.ndarray, float]:
    """Random orientation, xy over the workspace, lowest point at bottom_z. Returns (pose, height).

    The footprint's centre avoids the coasters among `fixtures` (so that no bottle starts on a coaster)
    when a free spot is found in 100 tries.
    """
    rotation = Rotation.random(random_state=rng).as_matrix()
    vertices = obj.mesh.vertices @ rotation.T
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre_xy = (lo[:2] + hi[:2]) / 2.0
    half_xy = (hi[:2] - lo[:2]) / 2.0
    coasters = [f for f in fixtures if f.shape == "cylinder"]
    for _ in range(100):
        target = []
        for axis, (a, b) in enumerate((frames.WORKSPACE_X, frames.WORKSPACE_Y)):
            inset = min(half_xy[axis], (b - a) / 2.0 - 1e-3)
            target.append(rng.uniform(a + inset, b - inset))
        clear = min(half_xy) + 0.005
        if all(np.hypot(target[0] - c.pos[0], target[1] - c.pos[1]) > c.size[0] + clear for c in coasters):
            break
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:2, 3] = np.asarray(target) - centre_xy
    pose[2, 3] = bottom_z - lo[2]
    return pose, float(hi[2] - lo[2])


def _drop_floor(fixtures: Sequence[Fixture], gap: float) -> float:
    """Lowest drop height [m]: `gap` above the table or above the tallest coaster."""
    tops = [f.pos[2] + f.size[-1] for f in fixtures if f.shape == "cylinder"]
    return max([frames.TABLE_Z, *tops]) + gap


def _stacked_drops(
    objects: Sequence[ObjectModel],
    rng: np.random.Generator,
    floor_z: float,
    gap: float,
    fixtures: Sequence[Fixture] = (),
) -> np.ndarray:
    """(n,4,4) drop poses, objects stacked in random order with `gap` between them, the lowest at floor_z."""
    poses = np.zeros((len(objects), 4, 4))
    z = floor_z
    for index in rng.permutation(len(objects)):
        poses[index], height = _drop_pose(objects[index], rng, z, fixtures)
        z += height + gap
    return poses


def _off_table_at(poses: np.ndarray, margin: float) -> np.ndarray:
    """(..., n, 4, 4) object poses -> (..., n) bool: object centre outside the workspace by more than margin,
    or below the table."""
    x, y, z = poses[..., 0, 3], poses[..., 1, 3], poses[..., 2, 3]
    return (
        (x < frames.WORKSPACE_X[0] - margin)
        | (x > frames.WORKSPACE_X[1] + margin)
        | (y < frames.WORKSPACE_Y[0] - margin)
        | (y > frames.WORKSPACE_Y[1] + margin)
        | (z < frames.TABLE_Z - 0.02)
    )


def _top_z(scene_objects: Sequence[ObjectModel], poses: np.ndarray) -> float:
    return max(
        float((obj.mesh.vertices @ p[:3, :3].T + p[:3, 3])[:, 2].max())
        for obj, p in zip(scene_objects, poses, strict=True)
    )


@dataclasses.dataclass
class _Pending:
    """Host bookkeeping of one scene being settled."""

    index: int
    seed: int
    objects: tuple[ObjectModel, ...]
    fixtures: tuple[Fixture, ...]
    world: World
    rng: np.random.Generator
    qpos: np.ndarray
    qvel: np.ndarray
    elapsed: float = 0.0
    attempt: int = 0
    redrops: int = 0
    done: bool = False


def _restart(p: _Pending, config: SceneConfig) -> None:
    floor = _drop_floor(p.fixtures, config.drop_gap)
    poses = _stacked_drops(p.objects, p.rng, floor, config.drop_gap, p.fixtures)
    p.qpos = p.world.qpos_from_poses(poses)
    p.qvel = np.zeros(p.world.model.nv)
    p.elapsed, p.redrops = 0.0, 0


def _settle(pending: list[_Pending], config: SceneConfig, progress=None, task_id=None) -> None:
    backend = resolve_backend(config.physics.backend)
    steps = max(1, round(config.chunk_s / config.world.timestep))
    while True:
        active = [p for p in pending if not p.done]
        if not active:
            return
        if backend == "mjx":  # one compiled batch per shared model; run whole groups to keep shapes fixed
            groups: dict[int, list[_Pending]] = {}
            for p in pending:
                groups.setdefault(id(p.world.model), []).append(p)
            runs = [g for g in groups.values() if any(not p.done for p in g)]
        else:
            runs = [active]
        for run in runs:
            models = [p.world.model for p in run]
            shared = all(m is models[0] for m in models)
            qpos, qvel = simulate(
                models[0] if shared else models,
                np.stack([p.qpos for p in run]),
                np.stack([p.qvel for p in run]),
                steps,
                config.physics,
            )
            _check_chunk(run, qpos, qvel, config)
        if progress is not None:
            progress.update(task_id, completed=sum(p.done for p in pending))


class _Chunk(NamedTuple):
    """What one chunk did to one scene's objects, each (n,): moved [m], off the table, speeds."""

    moved: np.ndarray
    off: np.ndarray
    lin: np.ndarray
    ang: np.ndarray


def _chunk_of(world: World, before: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, margin: float) -> _Chunk:
    """`_Chunk` of scenes sharing one object layout: before, qpos (..., nq), qvel (..., nv) -> (..., n)
    each (the same arithmetic per element whatever the batch: batched and per-scene checks agree bit for
    bit)."""
    poses = world.poses_from_qpos(qpos)
    moved = np.linalg.norm(poses[..., :3, 3] - world.poses_from_qpos(before)[..., :3, 3], axis=-1)
    lin, ang = world.object_speeds(qvel)
    return _Chunk(moved, _off_table_at(poses, margin), lin, ang)


def _check_chunk(run: list[_Pending], qpos: np.ndarray, qvel: np.ndarray, config: SceneConfig) -> None:
    """`_after_chunk` for every scene of a run not done yet, the per-object checks computed for all scenes of
    one object layout at once (a batch of 4,096 scenes took about 1 s of host time per chunk one by one)."""
    layouts: dict[tuple, list[int]] = {}
    for i, p in enumerate(run):
        if not p.done:
            layouts.setdefault((p.world.object_qpos_adr, p.world.object_qvel_adr), []).append(i)
    for rows in layouts.values():
        world = run[rows[0]].world
        before = np.stack([run[i].qpos for i in rows])
        chunk = _chunk_of(world, before, qpos[rows], qvel[rows], config.off_table_margin)
        for k, i in enumerate(rows):
            _after_chunk(run[i], qpos[i], qvel[i], config, _Chunk(*(a[k] for a in chunk)))


def _after_chunk(p: _Pending, qpos: np.ndarray, qvel: np.ndarray, config: SceneConfig, chunk: _Chunk) -> None:
    world = p.world
    moved, off = chunk.moved, chunk.off
    p.qpos, p.qvel = qpos, qvel
    p.elapsed += config.chunk_s
    if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
        # the scene blew up (MJX with small hulls: about 0.5 % of packing drops): it can never rest or leave
        # the table (NaN compares false), so drop it again now instead of after max_settle_s (the same new
        # attempt from the same random stream, sooner)
        _new_attempt(p, config)
        return
    if off.any():
        p.redrops += int(off.sum())
        if p.redrops > config.max_redrops * len(p.objects):
            _new_attempt(p, config)
            return
        poses = world.poses_from_qpos(qpos)
        stay = [i for i in range(len(p.objects)) if not off[i]]
        z = _drop_floor(p.fixtures, 0.0)
        if stay:
            z = max(z, _top_z([p.objects[i] for i in stay], poses[stay]))
        for i in np.flatnonzero(off):
            poses[i], height = _drop_pose(p.objects[i], p.rng, z + config.drop_gap, p.fixtures)
            z += height + config.drop_gap
            adr_v = world.object_qvel_adr[i]
            p.qvel[adr_v : adr_v + 6] = 0.0
        p.qpos = world.qpos_from_poses(poses, qpos)
        return
    lin, ang = chunk.lin, chunk.ang
    if (
        (lin < config.rest_linear_speed).all()
        and (ang < config.rest_angular_speed).all()
        and (moved < config.rest_displacement).all()
    ):
        p.done = True
    elif p.elapsed >= config.max_settle_s:
        _new_attempt(p, config)


class SettleError(GppError, RuntimeError):
    """A scene whose drops never came to rest (a GppError, so the CLI prints it without a traceback; a
    RuntimeError for the callers that catch it and draw another seed)."""


# Drops per seed for the callers that draw another seed when a scene never comes to rest (the episodes, the
# perception and SP data, through `first_settled_scene`): their scenes, and so the committed results and
# datasets, were made with 3.
REDRAW_AFTER_ATTEMPTS = 3


def _new_attempt(p: _Pending, config: SceneConfig) -> None:
    p.attempt += 1
    if p.attempt >= config.max_attempts:
        raise SettleError(
            f"scene {p.index} (seed {p.seed}) did not come to rest in {config.max_attempts} drops of "
            f"{config.max_settle_s} s; objects: {', '.join(o.name for o in p.objects)}; try another seed "
            "or more drops (SceneConfig.max_attempts)"
        )
    _restart(p, config)


def make_scenes(
    task: str,
    objects_or_split: str | Path | Sequence[ObjectModel],
    n_scenes: int,
    seed: int,
    config: SceneConfig = SceneConfig(),
    show_progress: bool = False,
) -> list[Scene]:
    """n_scenes settled scenes of `task`, deterministic from `seed`.

    objects_or_split: a list of ObjectModels to sample from, a split or task-set name of gpp.objects
    ("train", "test1", "test2", "bottles", ...; the bottles and blocks tasks replace a split by their own
    task set) or a folder of meshes. Scene i uses the random stream
    (seed, i // group) for its objects and fixtures (group: SceneConfig.group_size) and (seed, i) for its
    drop poses.
    """
    layout = task_layout(task)
    if n_scenes <= 0:
        raise GppError(f"n_scenes must be positive, got {n_scenes}")
    source = _object_source(objects_or_split, layout.object_kind, seed)
    group = config.group_size(n_scenes)
    pending: list[_Pending] = []
    worlds: dict[int, tuple[tuple[ObjectModel, ...], tuple[Fixture, ...], World]] = {}
    for index in range(n_scenes):
        if index // group not in worlds:
            set_rng = np.random.default_rng([seed, index // group, 1])
            objects = _sample_objects(source, layout.n_objects, set_rng, seed)
            fixtures = layout.sample_fixtures(set_rng)
            world = build_world(objects, fixtures, config.world_config())
            worlds[index // group] = (objects, fixtures, world)
        objects, fixtures, world = worlds[index // group]
        p = _Pending(
            index,
            seed,
            objects,
            fixtures,
            world,
            np.random.default_rng([seed, index, 2]),
            np.zeros(0),
            np.zeros(0),
        )
        _restart(p, config)
        pending.append(p)
    if show_progress:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        columns = (TextColumn("settling"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
        with Progress(*columns, transient=True) as progress:
            task_id = progress.add_task("settle", total=n_scenes)
            _settle(pending, config, progress, task_id)
    else:
        _settle(pending, config)
    return [
        Scene(task, p.objects, p.world.poses_from_qpos(p.qpos), seed * 1_000_003 + p.index, p.fixtures)
        for p in pending
    ]


def first_settled_scene(
    task: str,
    objects_or_split: str | Path | Sequence[ObjectModel],
    seeds: Iterable[int],
    config: SceneConfig = SceneConfig(),
) -> tuple[int, Scene]:
    """(seed, scene) of the first of `seeds` whose scene comes to rest within REDRAW_AFTER_ATTEMPTS drops
    (seeds are drawn lazily, one per failed scene); the last seed's SettleError when every one fails."""
    config = dataclasses.replace(config, max_attempts=REDRAW_AFTER_ATTEMPTS)
    error: RuntimeError | None = None
    for seed in seeds:
        try:
            return seed, make_scenes(task, objects_or_split, 1, seed, config)[0]
        except RuntimeError as failure:  # the drops never came to rest: the next seed
            error = failure
    raise error if error is not None else GppError("first_settled_scene needs at least one seed")


def scene_world(scene: Scene, config: WorldConfig | None = None) -> tuple[World, np.ndarray]:
    """The MuJoCo world of a scene and the qpos (nq,) that puts its objects at their rest poses."""
    world = build_world(scene.objects, scene.fixtures, config or WorldConfig())
    return world, world.qpos_from_poses(scene.world_from_obj)


# ----------------------------------------------------------------------------------------------- files


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "object"


def save_scene(scene: Scene, directory: str | Path, camera: dict | None = None) -> Path:
    """Write DIR/scene.json and DIR/meshes/<name>.obj (+ convex parts); returns the scene.json path.

    camera: the sensor's parameters to record (default: gpp.sensor.camera.camera_json(scene.task)).
    """
    directory = Path(directory)
    (directory / "meshes").mkdir(parents=True, exist_ok=True)
    if camera is None:
        from gpp.sensor.camera import camera_json

        camera = camera_json(scene.task)
    entries = []
    used: set[str] = set()
    for index, (obj, pose) in enumerate(zip(scene.objects, scene.world_from_obj, strict=True)):
        stem = _safe(obj.name)
        if stem in used:
            stem = f"{stem}_{index}"
        used.add(stem)
        mesh_path = f"meshes/{stem}.obj"
        obj.mesh.export(directory / mesh_path, file_type="obj", digits=9)
        parts = []
        for k, part in enumerate(obj.convex_parts or ()):
            part_path = f"meshes/{stem}_part{k}.obj"
            part.export(directory / part_path, file_type="obj", digits=9)
            parts.append(part_path)
        entries.append(
            {
                "name": obj.name,
                "category": obj.category,
                "mesh": mesh_path,
                "convex_parts": parts,
                "world_from_obj": np.asarray(pose).tolist(),
            }
        )
    data = {
        "format": SCENE_FORMAT,
        "version": SCENE_VERSION,
        "task": scene.task,
        "seed": int(scene.seed),
        "table_z": frames.TABLE_Z,
        "objects": entries,
        "fixtures": [f.to_json() for f in scene.fixtures],
        "camera": camera,
    }
    path = directory / "scene.json"
    path.write_text(json.dumps(data, indent=1))
    return path


def _load_mesh(path: Path, what: str) -> trimesh.Trimesh:
    if not path.is_file():
        raise GppError(f"{what}: mesh file {str(path)!r} does not exist")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as error:  # trimesh raises many types on bad files
        raise GppError(f"{what}: cannot read mesh {str(path)!r}: {error}") from error
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise GppError(f"{what}: mesh {str(path)!r} has no triangles")
    return mesh


def _pose(value, what: str) -> np.ndarray:
    try:
        pose = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise GppError(f"{what}: world_from_obj is not a 4x4 array of numbers") from error
    if pose.shape != (4, 4) or not np.isfinite(pose).all():
        raise GppError(f"{what}: world_from_obj must be a finite 4x4 matrix, got shape {pose.shape}")
    rot = pose[:3, :3]
    if not np.allclose(rot @ rot.T, np.eye(3), atol=1e-5) or not np.allclose(pose[3], [0, 0, 0, 1]):
        raise GppError(f"{what}: world_from_obj is not a rigid transform")
    return pose


def load_scene(directory: str | Path) -> Scene:
    """Read a folder written by `save_scene` (a scene.json path works too). Malformed files -> GppError."""
    path = Path(directory)
    if path.is_dir():
        path = path / "scene.json"
    if not path.is_file():
        raise GppError(f"no scene file at {str(path)!r}")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise GppError(f"{str(path)!r} is not valid JSON: {error}") from error
    if not isinstance(data, dict) or data.get("format") != SCENE_FORMAT:
        raise GppError(f'{str(path)!r} is not a gpp scene file (missing "format": "{SCENE_FORMAT}")')
    if data.get("version") != SCENE_VERSION:
        raise GppError(
            f"{str(path)!r}: unsupported scene version {data.get('version')!r}; expected {SCENE_VERSION}"
        )
    for key, kind in (("task", str), ("objects", list), ("seed", int)):
        if not isinstance(data.get(key), kind):
            raise GppError(f"{str(path)!r}: field {key!r} missing or not a {kind.__name__}")
    task_layout(data["task"])
    objects, poses = [], []
    for index, entry in enumerate(data["objects"]):
        what = f"{str(path)!r}, object {index}"
        if not isinstance(entry, dict):
            raise GppError(f"{what}: expected an object entry, got {type(entry).__name__}")
        for key in ("name", "category", "mesh", "world_from_obj"):
            if key not in entry:
                raise GppError(f"{what}: missing field {key!r}")
        mesh = _load_mesh(path.parent / str(entry["mesh"]), what)
        parts = tuple(_load_mesh(path.parent / str(p), what) for p in entry.get("convex_parts") or ())
        objects.append(
            ObjectModel(
                str(entry["name"]),
                str(entry["category"]),
                mesh,
                source=str(path.parent / str(entry["mesh"])),
                convex_parts=parts or None,
            )
        )
        poses.append(_pose(entry["world_from_obj"], what))
    if not objects:
        raise GppError(f"{str(path)!r}: the scene has no objects")
    fixtures = tuple(Fixture.from_json(f) for f in data.get("fixtures") or ())
    return Scene(data["task"], tuple(objects), np.stack(poses), int(data["seed"]), fixtures)
