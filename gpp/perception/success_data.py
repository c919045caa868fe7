"""Training data of the SP networks, made by the full pipeline (not ground truth) and labelled by the judges.

scene (gpp.sim) -> depth cloud (gpp.sensor) -> segmentation -> completion -> grasps sampled on the
completion (gpp.geometry.grasps) and temporary places sampled on it (gpp.geometry.placements) -> labels:
grasp = the simulator's ground-truth grasp judge (gpp.geometry.judges); place = the physics stability judge
(gpp.geometry.physics_stability), with the geometric judge's label stored too. Every object contributes at
most a fixed number of grasps and places (per-object balance; label frequencies stay natural so that the
trained probabilities can be calibrated by a temperature). Shards are atomic .npz files: resumable.
"""

from __future__ import annotations

import dataclasses
import functools
import multiprocessing
import os
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from gpp import frames
from gpp.errors import GppError, unknown_name
from gpp.geometry.antipodal import closing_region_input
from gpp.geometry.grasps import GraspSamplerConfig
from gpp.geometry.gripper import DEFAULT_GRIPPER
from gpp.perception.data import check_manifest
from gpp.perception.success import GRASP_POINTS, place_encoding
from gpp.robot.collision import CollisionConfig, closing_region_empty, hand_collision_free, make_obstacles

PERCEPTION_MODES = ("full", "gt_segmentation")
FORMAT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class SPDataConfig:
    """What an SP dataset directory holds (dataset.json; resuming requires the same config)."""

    split: str = "train"  # object split: train for training, test1 / test2 for evaluation
    task: str = "packing"  # scene layout (gpp.sim.scenes.make_scenes)
    num_shards: int = 64
    scenes_per_shard: int = 4
    grasps_per_object: int = 32  # sampled on the completion (antipodal + collision-free there)
    places_per_object: int = 4  # temporary places sampled on the completion
    perception: str = "full"  # "full": segmentation + completion nets; "gt_segmentation": true segments
    min_segment_points: int = 20  # segments below this are not completed (gpp.perception.pipeline)
    completer: str = ""  # checkpoint directory; "" = the shipped weights of the task
    segmenter: str = ""
    # The cloud grasps and places are sampled on (and the networks read): the completion fused with the
    # observation, with the reference code's completion normals, exactly as the episodes hand it to the
    # planner (gpp.perception.pipeline.fuse_observation, gpp.geometry.normals.visibility_normals), so the
    # predictors are trained on what they score at planning time; False: the raw completion with k-NN PCA
    # normals (the first SP datasets).
    fuse_observation: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if self.perception not in PERCEPTION_MODES:
            raise unknown_name("perception mode", self.perception, PERCEPTION_MODES)
        if min(self.num_shards, self.scenes_per_shard) < 1:
            raise GppError("num_shards and scenes_per_shard must be >= 1")
        if min(self.grasps_per_object, self.places_per_object) < 0:
            raise GppError("grasps_per_object and places_per_object must be >= 0")


# ------------------------------------------------------------------------------------------- kernels


@jax.jit
def _grasp_inputs(
    points: jax.Array, certainty: jax.Array, poses: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Per pose: the grasp encoding (128, 3), its count, and the completion certainty of its rows (128,)."""
    mask = jnp.ones(points.shape[0], bool)

    def one(pose: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        inputs, count, rows = closing_region_input(
            pose, points, mask, DEFAULT_GRIPPER.closing_half_extents, GRASP_POINTS
        )
        return inputs, count, jnp.where(count > 0, certainty[rows], 0.0)

    return jax.vmap(one)(poses)


@jax.jit
def _place_inputs(points: jax.Array, poses: jax.Array) -> jax.Array:
    mask = jnp.ones(points.shape[0], bool)
    return jax.vmap(lambda pose: place_encoding(points, mask, pose))(poses)


@jax.jit
def _normals(points: jax.Array) -> jax.Array:
    from gpp.geometry.cloud import estimate_normals

    return estimate_normals(points, jnp.ones(points.shape[0], bool))


_OVERSAMPLE = 3  # grasps sampled per grasp kept (many sampled hands reach below the table)
# Few, smaller sampler rounds: blobby completions admit many pairs but accept few hands, and the default
# 8 rounds of up to 16384 candidates cost tens of seconds per object on a CPU worker.
_SAMPLER = GraspSamplerConfig(max_rounds=3, max_batch=4096)


def _planning_cloud(
    obj: Any,
    depth: np.ndarray | None,
    world_from_camera: np.ndarray | None,
    camera: Any,
    n_points: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 3) float32 points and outward normals of one perceived object, world frame [m], and (n,) their
    completion certainty (Ubar; 1 for sensed points): fused with the observation as the episodes do (depth
    given), else the raw completion with k-NN PCA normals."""
    completed = np.asarray(obj.completion_points, np.float32)
    if depth is None:
        certainty = np.asarray(obj.completion_certainty, np.float32)
        return completed, np.asarray(_normals(completed), np.float32), certainty
    from gpp.geometry.normals import visibility_normals
    from gpp.perception.pipeline import fuse_observation

    normals = visibility_normals(np.asarray(completed, np.float64))
    fused = fuse_observation(obj, normals, depth, world_from_camera, camera, n_points, rng)
    return (
        np.asarray(fused.points, np.float32),
        np.asarray(fused.normals, np.float32),
        np.asarray(fused.completion_certainty, np.float32),
    )


@jax.jit
def _below_table(poses: jax.Array) -> jax.Array:
    from gpp.geometry.collision import hand_below

    return jax.vmap(lambda pose: hand_below(pose, frames.TABLE_Z))(poses)


@functools.partial(jax.jit, static_argnames="config")
def _hands_clear(poses: jax.Array, obstacles: jax.Array, config: CollisionConfig) -> jax.Array:
    """(G,) the planner's hand test of each pose (`gpp.robot.feasibility`'s closing region and hand checks,
    without IK and the arm): no obstacle point in the closing region, the gripper clear of obstacles,
    table and packing box."""

    def one(pose: jax.Array) -> jax.Array:
        return closing_region_empty(pose, obstacles, config) & hand_collision_free(pose, obstacles, config)

    return jax.vmap(one)(poses)


def _pad_poses(poses: np.ndarray, size: int) -> np.ndarray:
    out = np.tile(np.eye(4, dtype=np.float32), (size, 1, 1))
    out[: len(poses)] = poses
    return out


# -------------------------------------------------------------------------------------------- samples


def _empty(num_place_points: int) -> dict[str, np.ndarray]:
    return {
        "grasp_inputs": np.zeros((0, GRASP_POINTS, 3), np.float32),
        "grasp_count": np.zeros(0, np.int32),
        "grasp_certainty": np.zeros((0, GRASP_POINTS), np.float32),
        "grasp_label": np.zeros(0, bool),
        "grasp_antipodal": np.zeros(0, bool),
        "grasp_hits_own": np.zeros(0, bool),
        "grasp_obstacle_free": np.zeros(0, bool),
        "grasp_object": np.zeros(0, "<U64"),
        "grasp_category": np.zeros(0, "<U32"),
        "place_inputs": np.zeros((0, num_place_points, 3), np.float32),
        "place_certainty": np.zeros((0, num_place_points), np.float32),
        "place_label": np.zeros(0, bool),
        "place_geometric": np.zeros(0, bool),
        "place_object": np.zeros(0, "<U64"),
        "place_category": np.zeros(0, "<U32"),
    }


def scene_samples(
    scene: Any,
    completer: Any,
    segmenter: Any,
    config: SPDataConfig,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:
    """Labelled SP samples of one settled scene (gpp.sim.scenes.Scene).

    grasp_inputs (G, 128, 3) hand frame [m] (success.grasp_encoding of the completed cloud); grasp_count
    (G,) completed points in the closing region (grasps with the hand below the table are not kept: the
    planner never executes them); grasp_certainty (G, 128) the completion certainty (Ubar, 1 for sensed
    points) of each input row, zeros for an empty region (ours: what an uncertainty-aware network could read
    beside the points; the paper's networks read the points alone); grasp_label (G,) the ground-truth grasp
    judge (exactly one object in the hand, no hand collision with objects / fixtures / table, antipodal on
    the true shape; the arm is not checked: that is the planner's feasibility test); grasp_antipodal (G,);
    grasp_hits_own (G,) the hand touches the grasped object's own true shape (ours, stored since the
    thirty-first session: with grasp_antipodal it is everything of the judge that the grasp input can show,
    `gpp.perception.success_eval.oracle_scores`); grasp_obstacle_free (G,) the hand passes the planner's
    own test at the object's current pose against what the planner sees as obstacles (the fixtures' and
    other views' points and the other perceived objects' clouds: `_hands_clear`), i.e. the grasp is one the
    planner could score (ours, stored since the thirty-second session).
    place_inputs (P, 1024, 3) (success.place_encoding); place_certainty (P, 1024) Ubar of each row;
    place_label (P,) physics judge; place_geometric (P,) geometric judge on the true cloud. *_object,
    *_category: the object's name and category.
    """
    from gpp.geometry.grasps import sample_grasps
    from gpp.geometry.judges import judge_grasps
    from gpp.geometry.physics_stability import judge_placements_physics
    from gpp.geometry.placements import is_stable_geometric, sample_temporary_places
    from gpp.perception.pipeline import fused_support, perceive
    from gpp.sensor.camera import reference_clouds
    from gpp.sensor.ground_truth import ground_truth_cloud
    from gpp.transforms import np_apply

    cloud = reference_clouds([scene])[0]
    first = np.asarray(cloud.view) == 0  # the workspace view (packing's second view looks into the box)
    fixture_points = np.asarray(cloud.points, np.float64)[np.asarray(cloud.ids) < 0]
    perceived = perceive(
        np.asarray(cloud.points, np.float32)[first],
        completer,
        segmenter,
        np.asarray(cloud.ids)[first],
        config.min_segment_points,
        seed=int(rng.integers(2**31)),
    )
    n_place = completer.config.num_points_out
    out = {k: [v] for k, v in _empty(n_place).items()}
    gt = [ground_truth_cloud(obj) for obj in scene.objects]
    poses = np.asarray(scene.world_from_obj, np.float64)
    gt_world = [
        (np_apply(pose, np.asarray(p, np.float64)), np.asarray(n, np.float64) @ pose[:3, :3].T)
        for pose, (p, n) in zip(poses, gt, strict=True)
    ]
    # Repeat a point up to a size bucket, so that the judge compiles once per bucket, not per scene
    # (a duplicated point changes no judgement).
    bucket = 1024 * int(np.ceil(max(len(p) for p, _ in gt_world) / 1024))
    judged_ids = [j for j, (p, _) in enumerate(gt_world) if len(p)]  # the object of each judge cloud
    judge_clouds = [
        (
            np.concatenate([p, np.repeat(p[:1], bucket - len(p), 0)]),
            np.concatenate([n, np.repeat(n[:1], bucket - len(n), 0)]),
        )
        for p, n in (gt_world[j] for j in judged_ids)
    ]
    fixture_bucket = 512 * int(np.ceil(max(len(fixture_points), 1) / 512))
    fixtures = np.concatenate(
        [
            fixture_points,
            np.repeat(
                fixture_points[:1] if len(fixture_points) else np.full((1, 3), 9.0),
                fixture_bucket - len(fixture_points),
                0,
            ),
        ]
    )
    place_jobs: list[tuple[int, np.ndarray, np.ndarray]] = []
    depth = camera = world_from_camera = None
    if config.fuse_observation and perceived:
        from gpp.perception.pipeline import depth_image
        from gpp.sensor.camera import CameraConfig, camera_views

        camera = CameraConfig()
        world_from_camera = camera_views(scene.task, camera)[0].world_from_camera  # the workspace view
        depth = depth_image(np.asarray(cloud.points, np.float64)[first], world_from_camera, camera)
    # What the planner's feasibility test sees besides the grasped object (gpp.evaluation.episodes): the
    # fixtures' points, the other views' points, and every other perceived object's cloud (here the points
    # its planning cloud is drawn from, without the draws, so that the samples' random stream is unchanged).
    others = [fixture_points, np.asarray(cloud.points, np.float64)[~first & (np.asarray(cloud.ids) >= 0)]]
    supports = [
        fused_support(o, depth, world_from_camera, camera) if depth is not None else o.completion_points
        for o in perceived
    ]
    hand_config = CollisionConfig(packing_box=scene.task == "packing")
    for index, obj in enumerate(perceived):
        if obj.gt_id < 0 or len(gt[obj.gt_id][0]) == 0:
            continue
        model = scene.objects[obj.gt_id]
        points, normals, certainty = _planning_cloud(obj, depth, world_from_camera, camera, n_place, rng)
        if config.grasps_per_object > 0:
            # Only grasps the planner could execute: its feasibility test rejects hands below the table
            # (the arm/IK tests are the planner's, not perception's). Oversample, keep the first n.
            size = config.grasps_per_object
            sampled = sample_grasps(points, normals, _OVERSAMPLE * size, rng, _SAMPLER).world_from_hand
            above = ~np.asarray(_below_table(_pad_poses(sampled, _OVERSAMPLE * size)))[: len(sampled)]
            hands = sampled[above][:size]
            g = len(hands)
            if g:
                # fixed shapes (poses padded with identities, judged and dropped): one compilation
                padded = _pad_poses(hands, size)
                judgement = judge_grasps(judge_clouds, padded, fixtures)
                inputs, count, row_certainty = _grasp_inputs(points, certainty, padded)
                own = np.asarray(judgement.object_contact)[:g, judged_ids.index(obj.gt_id)]
                obstacles = make_obstacles(others + [c for j, c in enumerate(supports) if j != index])
                clear = np.asarray(_hands_clear(padded, obstacles, hand_config))[:g]
                out["grasp_inputs"].append(np.asarray(inputs)[:g])
                out["grasp_count"].append(np.asarray(count, np.int32)[:g])
                out["grasp_certainty"].append(np.asarray(row_certainty, np.float32)[:g])
                out["grasp_label"].append(np.asarray(judgement.success, bool)[:g])
                out["grasp_antipodal"].append(np.asarray(judgement.antipodal, bool)[:g])
                out["grasp_hits_own"].append(own.astype(bool))
                out["grasp_obstacle_free"].append(clear.astype(bool))
                out["grasp_object"].append(np.full(g, model.name, "<U64"))
                out["grasp_category"].append(np.full(g, model.category, "<U32"))
        if config.places_per_object > 0:
            places = sample_temporary_places(points, config.places_per_object, rng)
            if len(places):
                place_jobs.append((obj.gt_id, points, certainty, places.placed_from_cloud))
    if place_jobs:
        models, world_poses, geometric = [], [], []
        for gt_id, _points, _certainty, placed_from_cloud in place_jobs:
            true_points = gt_world[gt_id][0]
            rows, labels = [], []
            for placed_from_current in placed_from_cloud:
                pose = placed_from_current @ poses[gt_id]
                # The true object is set down on the table at the placement's orientation (raised out of
                # it or lowered onto it): the label is whether that resting pose is stable, not whether
                # the completion's bottom was at the true height (a release a few mm high just drops).
                low = np_apply(pose, np.asarray(gt[gt_id][0], np.float64))[:, 2].min()
                pose[2, 3] += frames.TABLE_Z - low
                rows.append(pose)
                placed = np_apply(placed_from_current, true_points)
                placed[:, 2] += frames.TABLE_Z - low
                labels.append(bool(is_stable_geometric(placed, table_z=frames.TABLE_Z)))
            models.append(scene.objects[gt_id])
            world_poses.append(np.stack(rows))
            geometric.append(np.asarray(labels, bool))
        judgements = judge_placements_physics(models, world_poses, frames.TABLE_Z)
        size = config.places_per_object
        for (gt_id, points, certainty, placed_from_cloud), judgement, geo in zip(
            place_jobs, judgements, geometric, strict=True
        ):
            p = len(placed_from_cloud)
            inputs = _place_inputs(points, _pad_poses(placed_from_cloud, size))
            out["place_inputs"].append(np.asarray(inputs)[:p])
            out["place_certainty"].append(np.tile(certainty, (p, 1)))  # place_encoding keeps the row order
            out["place_label"].append(np.asarray(judgement.stable, bool))
            out["place_geometric"].append(geo)
            out["place_object"].append(np.full(p, scene.objects[gt_id].name, "<U64"))
            out["place_category"].append(np.full(p, scene.objects[gt_id].category, "<U32"))
    return {k: np.concatenate(v) for k, v in out.items()}


# --------------------------------------------------------------------------------------------- shards

_PERCEPTION: dict[tuple[str, str, str, str], tuple[Any, Any]] = {}


def load_perception_models(config: SPDataConfig) -> tuple[Any, Any]:
    """(completer, segmenter | None) of the config (shipped weights when its paths are empty); cached per
    process. GppError naming the file when weights are missing."""
    key = (config.perception, config.task, config.completer, config.segmenter)
    if key not in _PERCEPTION:
        from gpp.perception.checkpoint import default_weights, load_checkpoint
        from gpp.perception.segmentation import TASK_THRESHOLD

        completer = load_checkpoint(
            config.completer or default_weights("completion", config.task), "completion"
        )
        segmenter = None
        if config.perception == "full":
            segmenter = load_checkpoint(
                config.segmenter or default_weights("segmentation", config.task), "segmentation"
            )
            if not config.segmenter and config.task in TASK_THRESHOLD:
                segmenter = segmenter.replace(
                    config=dataclasses.replace(segmenter.config, threshold=TASK_THRESHOLD[config.task])
                )
        _PERCEPTION[key] = (completer, segmenter)
    return _PERCEPTION[key]


def make_shard(config: SPDataConfig, index: int, attempt: int = 0) -> dict[str, np.ndarray]:
    """The samples of shard index: config.scenes_per_shard scenes, deterministic from (seed, index,
    attempt); a shard whose scene never settled is retried with the next scene seed."""
    from gpp.sim.scenes import first_settled_scene

    completer, segmenter = load_perception_models(config)
    rng = np.random.default_rng([config.seed, index, attempt, 4099])
    parts = []
    for _ in range(config.scenes_per_shard):
        seeds = (int(rng.integers(2**31)) for _try in range(4))  # a scene that never came to rest: another
        try:
            _, scene = first_settled_scene(config.task, config.split, seeds)
        except RuntimeError:
            raise GppError(f"shard {index}: no scene settled in 4 tries") from None
        parts.append(scene_samples(scene, completer, segmenter, config, rng))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _shard_path(directory: Path, index: int) -> Path:
    return directory / f"shard_{index:05d}.npz"


def _write_shard(args: tuple[SPDataConfig, str, int, int]) -> tuple[int, int, int]:
    config, directory, index, attempt = args
    arrays = make_shard(config, index, attempt)
    final = _shard_path(Path(directory), index)
    temporary = final.with_name(f".{final.stem}.{os.getpid()}.tmp.npz")
    np.savez(temporary, **arrays)
    os.replace(temporary, final)
    return index, len(arrays["grasp_label"]), len(arrays["place_label"])


def _config_json(config: SPDataConfig) -> dict:
    return {"format_version": FORMAT_VERSION, **dataclasses.asdict(config)}


def _check_manifest(directory: Path, config: SPDataConfig) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    # a new directory loads the perception weights first: a missing file fails here, naming it
    check_manifest(directory, _config_json(config), before_create=lambda: load_perception_models(config))


def generate_sp_datasets(
    jobs: list[tuple[str | Path, SPDataConfig]],
    workers: int = 1,
    progress: bool = True,
    time_budget_s: float | None = None,
) -> list[Path]:
    """Write the shards of several datasets (directory, config) in one process pool, keeping shards that
    exist (resumption). Shards of the datasets interleave in proportion to their sizes, so a time budget
    cuts every dataset by about the same fraction (load them with partial=True).

    workers > 1: a spawn process pool running JAX on the CPU (the accelerator stays free for training).
    time_budget_s: start no shard after this many seconds. A directory made with another config is refused.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    deadline = None if time_budget_s is None else time.monotonic() + time_budget_s
    directories = [Path(d) for d, _ in jobs]
    for directory, (_, config) in zip(directories, jobs, strict=True):
        _check_manifest(directory, config)
    queue: list[tuple[float, SPDataConfig, Path, int]] = []
    total = 0
    for directory, (_, config) in zip(directories, jobs, strict=True):
        total += config.num_shards
        for i in range(config.num_shards):
            if not _shard_path(directory, i).exists():
                queue.append(((i + 0.5) / config.num_shards, config, directory, i))
    queue.sort(key=lambda job: job[0])
    columns = (
        TextColumn("SP data " + "/".join(c.split for _, c in jobs)),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("grasps {task.fields[grasps]} places {task.fields[places]}"),
        TimeRemainingColumn(),
    )
    totals = [0, 0]
    with Progress(*columns, disable=not progress) as bar:
        task = bar.add_task("", total=total, completed=total - len(queue), grasps=0, places=0)

        def advance(result: tuple[int, int, int]) -> None:
            totals[0] += result[1]
            totals[1] += result[2]
            bar.update(task, advance=1, grasps=totals[0], places=totals[1])

        if workers <= 1:
            for _, config, directory, index in queue:
                if deadline is not None and time.monotonic() > deadline:
                    break
                advance(_write_shard((config, str(directory), index, 0)))
            return directories
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        from gpp.perception.data import SPAWN_HINT

        written = 0
        previous = os.environ.get("JAX_PLATFORMS")
        os.environ["JAX_PLATFORMS"] = "cpu"  # inherited by the spawned workers only
        try:
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(workers, mp_context=context) as pool:
                futures = [pool.submit(_write_shard, (c, str(d), i, 0)) for _, c, d, i in queue]
                for future in as_completed(futures):
                    try:
                        advance(future.result())
                        written += 1
                    except BrokenProcessPool as error:  # every shard left fails with it: stop here
                        if not written:
                            raise GppError(f"SP data generation failed: {SPAWN_HINT}") from error
                        # as a failed shard: the shards written are kept, the rest left missing
                        print(
                            f"SP data: a worker process died ({error}) after {written} shards; the "
                            f"{len(queue) - written} left are missing (run again to resume)"
                        )
                        break
                    except Exception as error:  # a failed shard is left missing; the others are kept
                        print(f"SP data shard failed: {error!r}")
                    if deadline is not None and time.monotonic() > deadline:
                        for pending in futures:
                            pending.cancel()
                        break
        finally:
            if previous is None:
                os.environ.pop("JAX_PLATFORMS", None)
            else:
                os.environ["JAX_PLATFORMS"] = previous
    return directories


def generate_sp_dataset(
    directory: str | Path,
    config: SPDataConfig,
    workers: int = 1,
    progress: bool = True,
    time_budget_s: float | None = None,
) -> Path:
    """One dataset: see generate_sp_datasets."""
    return generate_sp_datasets([(directory, config)], workers, progress, time_budget_s)[0]


def load_sp_dataset(
    directory: str | Path, max_shards: int | None = None, partial: bool = False, grasp_samples: str = "all"
) -> dict[str, np.ndarray]:
    """Concatenated shards of an SP dataset directory (allow_pickle=False); errors name the missing file.
    partial: skip missing shards (a generation stopped by its time budget). Optional fields that not every
    shard holds (grasp_hits_own: shards written before it was stored) are left out. grasp_samples: the
    grasps kept (GRASP_SAMPLES, `select_grasp_samples`)."""
    from gpp.perception.data import read_shards

    data = read_shards(directory, max_shards, partial, what="SP dataset")
    return select_grasp_samples(data, grasp_samples, str(directory))


# Which of a dataset's grasps the networks are trained, calibrated and scored on (ours): "all" of them, or
# "obstacle_free", those the planner's own test at the object's current pose lets through
# (grasp_obstacle_free: the samples of the planner's sp cost, which only compares feasible grasps).
GRASP_SAMPLES = ("all", "obstacle_free")


def check_grasp_samples(samples: str) -> None:
    """GppError naming the choices unless `samples` is one of GRASP_SAMPLES."""
    if samples not in GRASP_SAMPLES:
        raise unknown_name("SP grasp samples", samples, GRASP_SAMPLES)


def select_grasp_samples(data: dict[str, np.ndarray], samples: str, where: str = "the dataset") -> dict:
    """The dataset with only the grasps of `samples` (GRASP_SAMPLES) kept in its grasp_* fields (the place
    fields unchanged). GppError naming the choices for an unknown name, and naming `where` when its shards
    were written before grasp_obstacle_free was stored."""
    check_grasp_samples(samples)
    if samples == "all":
        return data
    if "grasp_obstacle_free" not in data:
        raise GppError(
            f"{where} has no grasp_obstacle_free field (shards written before the thirty-second session, or "
            "a mix): generate it again to select the obstacle-free grasps, or use grasp samples 'all'"
        )
    keep = np.asarray(data["grasp_obstacle_free"], bool)
    return {k: (v[keep] if k.startswith("grasp_") else v) for k, v in data.items()}
