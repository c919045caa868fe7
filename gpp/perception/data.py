"""Training and evaluation data of the perception networks: generators, sharded .npz files and loaders.

One generated scene gives several samples: its objects are removed one at a time (as the reference code
does), so the segmentation network sees 1..K objects; every visible object of every such view gives a
completion sample (partial view from the sensor, full ground-truth cloud in the world frame). Shards are
written atomically (temporary file + rename), so a stopped run resumes by skipping the shards that exist.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import multiprocessing
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from gpp.errors import GppError, unknown_name
from gpp.frames import TABLE_Z, WORKSPACE_X, WORKSPACE_Y

SOURCES = ("sim", "synthetic")
# Said when a spawn pool broke before any shard of the call was written: the usual cause is a script that
# calls the generator at import time, so that every spawned worker (it imports the main module again) fails.
SPAWN_HINT = (
    "the worker processes died before writing any shard (their traceback is printed above); with workers > 1 "
    "the workers are spawned and import the calling script again, so a script must call the generator under "
    '`if __name__ == "__main__":` (or pass workers=1)'
)
FORMAT_VERSION = 1
# Camera of DESIGN.md (reference code), for the synthetic source only; the simulator source uses gpp.sensor.
_IMAGE_SIZE, _FOCAL_PX, _PRINCIPAL_PX, _CAMERA_HEIGHT = 128, 220.0, 64.0, 0.70


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """What a dataset directory holds (stored as dataset.json; resuming requires the same config)."""

    source: str = "sim"  # "sim": gpp.sim scenes + gpp.sensor clouds; "synthetic": trimesh primitives (tests)
    split: str = "train"  # object split: train for training, test1 / test2 for evaluation
    task: str = "packing"  # scene layout passed to gpp.sim.scenes.make_scenes
    num_shards: int = 64
    scenes_per_shard: int = 16
    max_objects: int = 6  # objects per generated scene before removals (K of the task)
    num_points: int = 2048  # scene cloud resampled for segmentation (reference code)
    partial_points: int = 1024  # segment resampled for completion (reference code)
    gt_points: int = 4096  # ground-truth cloud resampled (labels "within beta" need a dense reference)
    min_segment_points: int = 40  # visible points below which an object gives no completion sample
    seed: int = 0

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise unknown_name("data source", self.source, SOURCES)
        if self.num_shards < 1 or self.scenes_per_shard < 1 or self.max_objects < 1:
            raise GppError("num_shards, scenes_per_shard and max_objects must be >= 1")


@dataclasses.dataclass(frozen=True)
class SceneView:
    """One sensed scene for the data generator.

    points: (n, 3) world [m]; ids: (n,) object index into objects or -1 (fixture/background);
    objects: per object (category, name, gt_world (G, 3) ground-truth surface points in the world frame [m],
    or None when the object has no ground-truth cloud).
    """

    points: np.ndarray
    ids: np.ndarray
    objects: tuple[tuple[str, str, np.ndarray], ...]


# ---------------------------------------------------------------------------------------------- sources


def _synthetic_views(config: DataConfig, rng: np.random.Generator) -> Iterator[list[SceneView]]:
    """Scenes of trimesh primitives resting on the table, sensed by a ray-cast copy of the camera model."""
    import trimesh

    while True:
        count = int(rng.integers(1, config.max_objects + 1))
        meshes, placed = [], []
        for _ in range(count * 20):
            if len(meshes) == count:
                break
            kind = ["box", "cylinder", "capsule"][int(rng.integers(3))]
            size = rng.uniform(0.03, 0.09, 3)
            if kind == "box":
                mesh = trimesh.creation.box(extents=size)
            elif kind == "cylinder":
                mesh = trimesh.creation.cylinder(radius=size[0] / 2, height=size[2], sections=24)
            else:
                mesh = trimesh.creation.capsule(radius=size[0] / 3, height=size[2], count=[12, 12])
                mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
            radius = 0.5 * float(np.linalg.norm(mesh.extents[:2]))
            xy = rng.uniform([WORKSPACE_X[0], WORKSPACE_Y[0]], [WORKSPACE_X[1], WORKSPACE_Y[1]])
            if any(np.linalg.norm(xy - q) < radius + r for q, r in placed):
                continue
            yaw = trimesh.transformations.rotation_matrix(rng.uniform(0, 2 * np.pi), [0, 0, 1])
            mesh.apply_transform(yaw)
            mesh.apply_translation([xy[0], xy[1], TABLE_Z - mesh.bounds[0, 2]])
            meshes.append(mesh)
            placed.append((xy, radius))
        objects = tuple(
            (
                "primitive",
                f"primitive_{i}",
                np.asarray(m.sample(config.gt_points, seed=int(rng.integers(2**31))), np.float32),
            )
            for i, m in enumerate(meshes)
        )
        views = []
        order = rng.permutation(len(meshes))
        for keep in range(len(meshes), 0, -1):
            present = np.sort(order[:keep])
            points, ids = _raycast([meshes[i] for i in present])
            views.append(SceneView(points, ids, tuple(objects[i] for i in present)))
        yield views


def _raycast(meshes: list) -> tuple[np.ndarray, np.ndarray]:
    """Depth camera of DESIGN.md over the workspace centre: world points (n, 3) and object ids (n,)."""
    import trimesh

    scene = trimesh.util.concatenate(meshes)
    owner = np.concatenate([np.full(len(m.faces), i) for i, m in enumerate(meshes)])
    u, v = np.meshgrid(np.arange(_IMAGE_SIZE) + 0.5, np.arange(_IMAGE_SIZE) + 0.5)
    directions = np.stack(
        [(u.ravel() - _PRINCIPAL_PX) / _FOCAL_PX, (v.ravel() - _PRINCIPAL_PX) / _FOCAL_PX, -np.ones(u.size)],
        axis=1,
    )
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    eye = np.array([np.mean(WORKSPACE_X), np.mean(WORKSPACE_Y), TABLE_Z + _CAMERA_HEIGHT])
    origins = np.broadcast_to(eye, directions.shape)
    locations, _, faces = scene.ray.intersects_location(origins, directions, multiple_hits=False)
    return locations.astype(np.float32), owner[faces].astype(np.int64)


def ground_truth_points(obj) -> np.ndarray:
    """Ground-truth surface points (G, 3) of an object, model frame [m]: gpp.sensor.ground_truth's cloud
    (views from 10 directions, 2 mm voxels) when available, else an even sampling of the mesh surface."""
    try:
        from gpp.sensor.ground_truth import ground_truth_cloud
    except ImportError:
        import trimesh

        points, _ = trimesh.sample.sample_surface_even(obj.mesh, 6000, seed=0)
        return np.asarray(points, np.float64)
    return np.asarray(ground_truth_cloud(obj)[0], np.float64)


_OBJECT_SETS: dict[str, list] = {}
_GT_POINTS: dict[str, np.ndarray] = {}


def _sim_views(config: DataConfig, rng: np.random.Generator) -> Iterator[list[SceneView]]:
    """Simulated scenes (gpp.sim, settled with physics) sensed by the depth camera, objects removed one at
    a time in random order. Only the first view (the workspace) is kept: the packing task's second view
    looks into the empty box. Rendering uses the sensor's trimesh/embree reference caster, the fastest on
    a CPU worker."""
    from gpp.objects.sets import load_object_set
    from gpp.sensor.camera import reference_clouds
    from gpp.sim.scenes import first_settled_scene

    if config.split not in _OBJECT_SETS:  # a pool worker makes many shards: generate each set once
        _OBJECT_SETS[config.split] = load_object_set(config.split)
    objects = _OBJECT_SETS[config.split]
    gt_cache = _GT_POINTS
    while True:
        # a scene that never came to rest: draw another one
        seeds = (int(rng.integers(2**31)) for _ in itertools.count())
        _, scene = first_settled_scene(config.task, objects, seeds)
        order = rng.permutation(len(scene.objects))
        subscenes = []
        for keep in range(len(scene.objects), 0, -1):
            present = np.sort(order[:keep])
            subscenes.append(
                dataclasses.replace(
                    scene,
                    objects=tuple(scene.objects[i] for i in present),
                    world_from_obj=scene.world_from_obj[present],
                )
            )
        views = []
        for sub, cloud in zip(subscenes, reference_clouds(subscenes), strict=True):
            first = np.asarray(cloud.view) == 0
            described = []
            for obj, pose in zip(sub.objects, sub.world_from_obj, strict=True):
                if obj.name not in gt_cache:
                    gt_cache[obj.name] = ground_truth_points(obj)
                model_points = gt_cache[obj.name]
                if len(model_points) == 0:  # no ground truth: segmentation sample only
                    described.append((obj.category, obj.name, None))
                    continue
                pick = rng.choice(
                    len(model_points), config.gt_points, replace=len(model_points) < config.gt_points
                )
                world = model_points[pick] @ pose[:3, :3].T + pose[:3, 3]
                described.append((obj.category, obj.name, world.astype(np.float32)))
            views.append(
                SceneView(
                    np.asarray(cloud.points, np.float32)[first],
                    np.asarray(cloud.ids, np.int64)[first],
                    tuple(described),
                )
            )
        yield views


_SOURCE_FNS: dict[str, Callable[[DataConfig, np.random.Generator], Iterator[list[SceneView]]]] = {
    "sim": _sim_views,
    "synthetic": _synthetic_views,
}


# ---------------------------------------------------------------------------------------------- shards


def _resample(n: int, m: int, rng: np.random.Generator) -> np.ndarray:
    return (
        rng.choice(n, m, replace=False)
        if n >= m
        else np.concatenate([rng.permutation(n), rng.integers(0, n, m - n)])
    )


def make_shard(config: DataConfig, index: int, attempt: int = 0) -> dict[str, np.ndarray]:
    """The arrays of shard index (deterministic from config.seed, index and attempt: a shard whose worker
    died, e.g. in an unstable simulation, is retried with the next attempt number).

    seg_points (S, num_points, 3) float32 world [m]; seg_ids (S, num_points) int8 (0..K-1, -1 background);
    seg_num_objects (S,); comp_partial (C, partial_points, 3), comp_gt (C, gt_points, 3) float32 world [m];
    comp_visible (C,) visible point count; comp_category, comp_name (C,) unicode.
    """
    rng = np.random.default_rng([config.seed, index, attempt, 7919])
    views = _SOURCE_FNS[config.source](config, rng)
    seg_points, seg_ids, seg_counts = [], [], []
    partial, gt, visible, category, name = [], [], [], [], []
    for _ in range(config.scenes_per_shard):
        for view in next(views):
            keep = view.ids >= -1
            if keep.sum() == 0:
                continue
            idx = _resample(len(view.points), config.num_points, rng)
            seg_points.append(view.points[idx])
            seg_ids.append(view.ids[idx].astype(np.int8))
            seg_counts.append(len(view.objects))
            for i, (cat, obj_name, gt_world) in enumerate(view.objects):
                mine = np.flatnonzero(view.ids == i)
                if len(mine) < config.min_segment_points or gt_world is None:
                    continue
                partial.append(view.points[mine[_resample(len(mine), config.partial_points, rng)]])
                gt.append(gt_world)
                visible.append(len(mine))
                category.append(cat)
                name.append(obj_name)
    empty3 = np.zeros((0, config.partial_points, 3), np.float32)
    return {
        "seg_points": np.asarray(seg_points, np.float32).reshape(-1, config.num_points, 3),
        "seg_ids": np.asarray(seg_ids, np.int8).reshape(-1, config.num_points),
        "seg_num_objects": np.asarray(seg_counts, np.int32),
        "comp_partial": np.asarray(partial, np.float32) if partial else empty3,
        "comp_gt": np.asarray(gt, np.float32).reshape(-1, config.gt_points, 3),
        "comp_visible": np.asarray(visible, np.int32),
        "comp_category": np.asarray(category, dtype="<U32"),
        "comp_name": np.asarray(name, dtype="<U64"),
    }


def _shard_path(directory: Path, index: int) -> Path:
    return directory / f"shard_{index:05d}.npz"


def _write_shard(args: tuple[DataConfig, str, int, int]) -> int:
    config, directory, index, attempt = args
    arrays = make_shard(config, index, attempt)
    final = _shard_path(Path(directory), index)
    temporary = final.with_name(f".{final.stem}.{os.getpid()}.tmp.npz")
    np.savez(temporary, **arrays)
    os.replace(temporary, final)
    return index


def _config_json(config: DataConfig) -> dict:
    return {"format_version": FORMAT_VERSION, **dataclasses.asdict(config)}


def generate_dataset(
    directory: str | Path,
    config: DataConfig,
    workers: int = 1,
    progress: bool = True,
    max_attempts: int = 4,
    time_budget_s: float | None = None,
) -> Path:
    """Write config.num_shards shards into directory; shards already there are kept (resumption).

    workers > 1 uses a spawn process pool (workers run JAX on the CPU so that they leave an accelerator to
    the trainer). A directory made with another config is refused. time_budget_s: stop starting shards after
    this many seconds (the running ones finish); load the result with load_dataset(..., partial=True).
    """
    deadline = None if time_budget_s is None else time.monotonic() + time_budget_s
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    check_manifest(directory, _config_json(config))
    todo = [i for i in range(config.num_shards) if not _shard_path(directory, i).exists()]
    attempts_file = directory / "attempts.json"
    attempts = (
        {int(k): v for k, v in json.loads(attempts_file.read_text()).items()}
        if attempts_file.exists()
        else {}
    )
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    columns = (TextColumn(f"shards {config.split}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    with Progress(*columns, disable=not progress) as bar:
        task = bar.add_task("", total=config.num_shards, completed=config.num_shards - len(todo))
        if workers <= 1:
            for index in todo:
                if deadline is not None and time.monotonic() > deadline:
                    break
                _write_shard((config, str(directory), index, attempts.get(index, 0)))
                bar.advance(task)
            return directory
        previous = os.environ.get("JAX_PLATFORMS")
        os.environ["JAX_PLATFORMS"] = "cpu"  # inherited by the spawned workers only
        missing_at_start = len(todo)
        try:
            while todo:
                todo = _run_pool(
                    config, directory, todo, attempts, workers, lambda: bar.advance(task), deadline
                )
                attempts_file.write_text(json.dumps(attempts) + "\n")
                if any(a > max_attempts for a in attempts.values()):
                    hint = "" if len(todo) < missing_at_start else f"; {SPAWN_HINT}"
                    raise GppError(
                        f"data generation in {directory} failed {max_attempts} times on a shard; "
                        f"attempts: {attempts}{hint}"
                    )
        finally:
            if previous is None:
                os.environ.pop("JAX_PLATFORMS", None)
            else:
                os.environ["JAX_PLATFORMS"] = previous
    return directory


def _run_pool(
    config: DataConfig,
    directory: Path,
    todo: list[int],
    attempts: dict[int, int],
    workers: int,
    advance: Callable[[], None],
    deadline: float | None = None,
) -> list[int]:
    """Run shards todo in a process pool; if a worker dies, the shards in flight get their next attempt.
    Returns the shards left to do (none once the deadline, time.monotonic(), has passed)."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = {
            pool.submit(_write_shard, (config, str(directory), i, attempts.get(i, 0))): i for i in todo
        }
        done: set[int] = set()
        try:
            for future in as_completed(futures):
                done.add(future.result())
                advance()
                if deadline is not None and time.monotonic() > deadline:
                    for pending in futures:
                        pending.cancel()
                    return []
        except BrokenProcessPool:
            left = [i for i in todo if i not in done and not _shard_path(directory, i).exists()]
            for i in left:
                attempts[i] = attempts.get(i, 0) + 1
            return left
    return []


def load_dataset(
    directory: str | Path, max_shards: int | None = None, partial: bool = False
) -> dict[str, np.ndarray]:
    """Concatenate the shards of a dataset directory (allow_pickle=False); errors name the missing file.

    partial: skip missing shards (a generation stopped by its time budget) instead of failing.
    """
    return read_shards(directory, max_shards, partial, what="perception dataset")


def check_manifest(directory: Path, wanted: dict, before_create: Callable[[], None] | None = None) -> None:
    """Shared manifest check of the sharded datasets: write `wanted` as directory/dataset.json when there is
    none (after `before_create`, e.g. a check that fails early), resume when it matches, and refuse any
    other stored config with a GppError naming the differing keys, except a larger num_shards.

    Growing a dataset (ours): a shard's samples depend on its config's seed and its index alone
    (`make_shard` here and in success_data), so the shards that exist are those a larger run makes, and the
    manifest takes the larger count. Fewer shards than stored is refused: loading would then miss the rest."""
    manifest = directory / "dataset.json"
    if not manifest.exists():
        if before_create is not None:
            before_create()
        manifest.write_text(json.dumps(wanted, indent=2) + "\n")
        return
    try:
        stored = json.loads(manifest.read_text())
    except (OSError, ValueError) as error:
        raise GppError(f"cannot read {manifest}: {error}") from error
    diff = sorted(k for k in set(wanted) | set(stored) if stored.get(k) != wanted.get(k))
    if diff == ["num_shards"] and isinstance(stored.get("num_shards"), int):
        if wanted["num_shards"] < stored["num_shards"]:
            raise GppError(
                f"{manifest} holds {stored['num_shards']} shards and {wanted['num_shards']} were asked for: "
                "ask for at least as many to resume or grow it (load fewer with max_shards)"
            )
        manifest.write_text(json.dumps(wanted, indent=2) + "\n")
    elif diff:
        raise GppError(
            f"{manifest} was written with another config (differs in {', '.join(diff)}); "
            "use a new directory or the same config to resume (only num_shards may grow)"
        )


def read_shards(
    directory: str | Path, max_shards: int | None, partial: bool, what: str
) -> dict[str, np.ndarray]:
    """Shared reader of sharded datasets (`dataset.json` + `shard_<i>.npz`); `what` names it in errors.

    A key that only some shards hold (a field added in a later version, in a dataset resumed across it) is
    left out: every returned array has a row for every shard read."""
    directory = Path(directory)
    manifest = directory / "dataset.json"
    if not manifest.is_file():
        raise GppError(f"{directory} is not a {what} directory (no {manifest})")
    config = json.loads(manifest.read_text())
    count = config["num_shards"] if max_shards is None else min(max_shards, config["num_shards"])
    parts: dict[str, list[np.ndarray]] = {}
    read = 0
    for index in range(count):
        path = _shard_path(directory, index)
        if not path.is_file():
            if partial:
                continue
            raise GppError(f"{what} shard missing: {path} (resume generation to complete it)")
        try:
            with np.load(path, allow_pickle=False) as shard:
                for key in shard.files:
                    parts.setdefault(key, []).append(shard[key])
        except (OSError, ValueError) as error:
            raise GppError(f"cannot read {what} shard {path}: {error}") from error
        read += 1
    if not parts:
        raise GppError(f"{what} {directory} has no shards yet (run the generator)")
    return {key: np.concatenate(values) for key, values in parts.items() if len(values) == read}
