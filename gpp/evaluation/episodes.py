"""Simulated episodes of the paper's perception-action loop (Sec. IV, VI), batched and resumable.

One cycle: sense the settled scene, perceive the objects (ground truth or networks), ask the task's
arrangement planner for goals, plan regrasps (Algorithm 1 + motion planning), execute the plan's
pick-and-places in the simulated world (grasps judged on the ground truth, the object carried rigidly with
the hand, released, physics settles the scene, temporary places judged geometrically and physically), then
re-sense and replan as in MPC until the task's cycle budget ends. A batch of episodes steps in lockstep:
sensing, physics and grasp judging are batched across episodes, the regrasp planners run in a thread pool.

Every episode is seeded from (seed, episode index) alone, so a resumed run reproduces an uninterrupted one;
results go to a `gpp.evaluation.results.ResultsLog` as JSON lines the moment they are known.
Frames: everything is in the world (UR5 base) frame [m]; perceived clouds are planned with identity frames.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import mujoco
import numpy as np

from gpp import frames
from gpp.errors import GppError, unknown_name
from gpp.evaluation.results import ResultsLog, episode_record, step_record
from gpp.planning.regrasp import ObjectToPlan, PlannerConfig, RegraspPlan, plan_regrasp
from gpp.sim.physics import PhysicsConfig, resolve_backend, simulate
from gpp.sim.scenes import Scene, SceneConfig, first_settled_scene
from gpp.sim.world import World, WorldConfig
from gpp.transforms import np_apply, np_invert

PERCEPTION_MODES = ("gt", "gt_seg", "full", "gt_seg_no_comp")  # names of gpp.evaluation.paper_tables
EXECUTION_MODES = ("plan", "first")
TASK_NAMES = ("canonical", "packing", "bottles", "blocks")
TASK_WEIGHTED = ("packing", "blocks")  # tasks whose goal costs differ: w4 = 1 ("step and task costs")


def perception_mode(name: str) -> str:
    """Canonical perception mode name ('gt-seg' and 'gt_seg' both work); unknown -> GppError."""
    key = str(name).strip().lower().replace("-", "_")
    if key not in PERCEPTION_MODES:
        raise unknown_name("perception mode", str(name), [m.replace("_", "-") for m in PERCEPTION_MODES])
    return key


# ---------------------------------------------------------------------------------------------- config


@dataclasses.dataclass(frozen=True)
class EpisodeConfig:
    """One evaluated configuration (a column of the paper's tables) and how its episodes run.

    Planner sizes left None take the task's reference values (gpp.tasks default_config()).
    execution: "plan" executes every pick-and-place of a plan (stopping at the first grasp failure) before
    re-sensing, so that place execution success is measured per plan as the paper defines it; "first"
    executes only the first pick-and-place and re-senses (pure MPC).
    """

    task: str = "canonical"
    cost: str = "step"
    perception: str = "gt"
    split: str = "test1"  # object split or task set; ignored when objects_dir is set
    objects_dir: str | None = None  # a folder of meshes instead of a split
    iterations: int | None = None  # Algorithm 1 iterations N (task default: 20 or 30)
    grasps_per_iteration: int | None = None  # task default: 500 or 100
    temporary_places_per_iteration: int | None = None  # task default: 3 or 1
    max_cycles: int | None = None  # perception-action cycles per episode (task default)
    motion_planning: bool = True  # OMPL motion planning of every plan segment (Sec. IV-B)
    execution: str = "plan"
    settle_s: float = 1.0  # s of physics after each release
    cloud_points: int = 1024  # points per perceived object handed to the planner (the completion size)
    min_segment_points: int = 20  # objects with fewer observed points are not perceived
    reachability_grasps: int = 50  # packing: grasps per object for the goal filter (0: no filter)
    task_weight: float | None = None  # w4 of Eq. 6; None: 1 for packing and blocks (paper Sec. VI-B), else 0
    # gt-seg / full: plan on the completion fused with the observation (gpp.perception.pipeline.
    # fuse_observation: sensed points where the sensor saw the surface, completed points where it saw
    # nothing, none where it saw empty space); False: the raw completion (measured worse, docs/episodes.md)
    fuse_observation: bool = True
    # m, the grasp sampler's hand boxes grown by this against its own object's cloud (GraspSamplerConfig:
    # half the 5 mm voxel, the reference code's cubes); 0 tests voxel centroids as points
    grasp_collision_margin: float = 0.0025
    # PlannerConfig.obstacle_min_certainty: other objects' completed points less certain than this are not
    # obstacles (ours; 0 = every point, DESIGN.md's rule)
    obstacle_min_certainty: float = 0.0
    # the "sp" cost's networks compute in this dtype (gpp.perception.success.SP_DTYPE_CHOICES; bfloat16:
    # bfloat16 products with float32 accumulation, several times faster on CPUs with AMX and on GPUs; "auto"
    # (since the twenty-eighth session): bfloat16 on a CPU with bfloat16 units, else float32,
    # `resolve_compute_dtype`). Keyed by the dtype it resolves to, and only for the sp cost
    sp_dtype: str = "auto"
    # the "sp" cost's networks: a shipped weight set (gpp.perception.success.SP_WEIGHT_SETS, described there:
    # "default", the reference widths, and narrow sets of ours) or a folder of one's own
    # (`sp_weight_paths`: sp_grasp/ and/or sp_place/ checkpoints; a network it lacks is the shipped one's).
    # Keyed by the networks' digests (sp_networks); a folder's path is not part of the key
    sp_weights: str = "default"
    # the perception networks that the mode runs (full: both, gt_seg: the completer): a shipped set of
    # gpp.perception.checkpoint.WEIGHT_SETS ("default"; the segmenter also "dgcnn") or a checkpoint folder.
    # Results keys name the networks by the digest of their config and parameters, not by this name
    # (results_config)
    segmenter_weights: str = "default"
    completer_weights: str = "default"
    # ours: the completions merged with their observed segments (checkpoint.with_observed_merge: the
    # calibration kept in the completer's metadata; docs/perception.md, nineteenth session)
    merge_observed: bool = False

    def __post_init__(self) -> None:
        if self.task not in TASK_NAMES:
            raise unknown_name("task", self.task, TASK_NAMES)
        from gpp.costs.presets import get_preset

        object.__setattr__(self, "cost", get_preset(self.cost).name)
        object.__setattr__(self, "perception", perception_mode(self.perception))
        if self.execution not in EXECUTION_MODES:
            raise unknown_name("execution mode", self.execution, EXECUTION_MODES)
        for name in ("iterations", "grasps_per_iteration", "max_cycles"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise GppError(f"{name} must be >= 1, got {value}")
        if self.temporary_places_per_iteration is not None and self.temporary_places_per_iteration < 0:
            raise GppError("temporary_places_per_iteration must be >= 0")
        if self.grasp_collision_margin < 0:
            raise GppError(f"grasp_collision_margin must be >= 0, got {self.grasp_collision_margin}")
        if not 0.0 <= self.obstacle_min_certainty <= 1.0:
            raise GppError(f"obstacle_min_certainty must be in [0, 1], got {self.obstacle_min_certainty}")
        from gpp.perception.success import SP_DTYPE_CHOICES, SP_WEIGHT_SETS, sp_weight_paths

        if self.sp_dtype not in SP_DTYPE_CHOICES:
            raise unknown_name("SP compute dtype", self.sp_dtype, SP_DTYPE_CHOICES)
        if self.sp_weights not in SP_WEIGHT_SETS:
            sp_weight_paths(self.task, self.sp_weights)  # a folder of one's own, or GppError naming the sets
        if self.cloud_points < 16:
            raise GppError(f"cloud_points must be >= 16, got {self.cloud_points}")

    @property
    def source(self) -> str:
        """What `make_scenes` draws objects from: the split name or the mesh folder."""
        return self.objects_dir if self.objects_dir is not None else self.split

    def results_config(self, seed: int) -> dict[str, Any]:
        """The JSON dict naming this configuration in results files (its key groups and resumes episodes)."""
        out = dataclasses.asdict(self)
        for name in _KEYED_ONLY_WHEN_SET:  # fields added later: older results files keep resuming
            if out[name] == _DEFAULTS[name]:
                out.pop(name)
        # the sp networks' dtype by what it computes in: "auto" on a CPU with bfloat16 units continues the
        # episodes of an explicit bfloat16 run, and float32 those of the float32 default before "auto"
        out.pop("sp_dtype")
        if self.cost == "sp":
            from gpp.perception.success import resolve_compute_dtype

            if (dtype := resolve_compute_dtype(self.sp_dtype)) != "float32":
                out["sp_dtype"] = dtype
        out["split"] = f"objects:{self.objects_dir}" if self.objects_dir is not None else self.split
        out.pop("objects_dir")
        # the networks by what they are: a new default set (or a folder retrained in place) starts its own
        # configuration instead of resuming episodes perceived with other weights
        out.pop("segmenter_weights")
        out.pop("completer_weights")
        from gpp.perception.checkpoint import weights_digest

        paths = self.perception_weight_paths()
        if paths:
            out["perception_weights"] = {kind: weights_digest(path) for kind, path in paths.items()}
        if self.cost == "sp":  # the sp cost's networks by digest too: a refitted temperature starts anew
            out["sp_networks"] = {kind: weights_digest(path) for kind, path in self.sp_weight_paths().items()}
            # and the grasp input the planner builds for them: since the twenty-third session an even subset
            # of a closing region with more than 128 points (the training data's), the first 128 before;
            # results made with the old input (no such key) are not resumed by, or mixed with, current runs
            out["sp_grasp_input"] = SP_GRASP_INPUT
        from gpp.perception.success import SP_WEIGHT_SETS

        if out.get("sp_weights") not in (None, *SP_WEIGHT_SETS):  # a folder: named by the digests above only
            out.pop("sp_weights")
        out["task_weight"] = self.goal_weight()
        out["seed"] = int(seed)
        return out

    def perception_weight_paths(self) -> dict[str, Path]:
        """Checkpoint folder of each perception network the mode runs ({} for gt and gt_seg_no_comp);
        GppError when a name is neither a shipped set nor a checkpoint folder."""
        from gpp.perception.checkpoint import perception_weights

        kinds = {"full": ("completion", "segmentation"), "gt_seg": ("completion",)}.get(self.perception, ())
        names = {"completion": self.completer_weights, "segmentation": self.segmenter_weights}
        return {kind: perception_weights(kind, names[kind], self.task) for kind in kinds}

    def sp_weight_paths(self) -> dict[str, Path]:
        """Checkpoint folder of each SP network ("grasp", "place") of sp_weights for this task."""
        from gpp.perception.success import sp_weight_paths

        return sp_weight_paths(self.task, self.sp_weights)

    def task_config(self) -> Any:
        from gpp.tasks import get_task

        return get_task(self.task).default_config()

    def planner_config(self) -> PlannerConfig:
        """Algorithm 1 settings: the task's reference sizes unless overridden."""
        tc = self.task_config()
        return PlannerConfig(
            iterations=self.iterations or tc.planner_iterations,
            grasps_per_iteration=self.grasps_per_iteration or tc.grasps_per_iteration,
            temporary_places_per_iteration=(
                tc.temporary_places_per_iteration
                if self.temporary_places_per_iteration is None
                else self.temporary_places_per_iteration
            ),
            motion_planning=self.motion_planning,
            obstacle_min_certainty=self.obstacle_min_certainty,
        )

    def cycles(self) -> int:
        return self.max_cycles or self.task_config().max_cycles

    def goal_weight(self) -> float:
        """w4: the weight of the goal's task cost (packing height in cm, block rank) in the regrasp cost."""
        if self.task_weight is not None:
            return float(self.task_weight)
        return 1.0 if self.task in TASK_WEIGHTED else 0.0


def episode_seed(seed: int, episode: int) -> int:
    """The seed of episode `episode` of a run seeded `seed` (independent of batching and resumption)."""
    return int(np.random.SeedSequence([int(seed), int(episode), 8]).generate_state(1, np.uint32)[0])


# ------------------------------------------------------------------------------------------ components


def _missing(path: Path, what: str) -> GppError:
    return GppError(f"{what} are not shipped yet: {path} is missing")


def load_perception(config: EpisodeConfig) -> tuple[Any, Any]:
    """(completer params | None, segmenter params | None) that the perception mode needs; GppError naming
    the missing file when the shipped weights are not there."""
    if config.perception in ("gt", "gt_seg_no_comp"):
        return None, None
    from gpp.perception.checkpoint import load_checkpoint
    from gpp.perception.segmentation import TASK_THRESHOLD

    loaded = {}
    paths = config.perception_weight_paths()
    for kind, path in paths.items():
        for name in ("config.json", "params.msgpack"):
            if not (path / name).is_file():
                raise _missing(
                    path / name,
                    f"the {kind} network weights that perception mode {config.perception!r} needs",
                )
        loaded[kind] = load_checkpoint(path, kind)
    if config.merge_observed and "completion" in loaded:
        from gpp.perception.checkpoint import with_observed_merge

        loaded["completion"] = with_observed_merge(loaded["completion"], paths["completion"])
    segmenter = loaded.get("segmentation")
    if segmenter is not None and config.task in TASK_THRESHOLD:
        segmenter = segmenter.replace(
            config=dataclasses.replace(segmenter.config, threshold=TASK_THRESHOLD[config.task])
        )
    return loaded["completion"], segmenter


def load_sp(config: EpisodeConfig) -> Any:
    """The SP success networks (gpp.perception.success.sp_models) for the "sp" cost, None for other costs;
    GppError naming the missing file when the shipped weights are not there."""
    if config.cost != "sp":
        return None
    from gpp.perception.success import sp_models

    for kind, path in config.sp_weight_paths().items():
        for name in ("config.json", "params.msgpack"):
            if not (path / name).is_file():
                raise _missing(path / name, f"the SP {kind} success network weights of the 'sp' cost")
    return sp_models(config.task, compute_dtype=config.sp_dtype, weights=config.sp_weights)


def task_cost_config(task_config: Any) -> Any:
    """The cost estimators' settings for a task (cone angle, beta, MC segmentation threshold)."""
    from gpp.costs.mc import MCConfig
    from gpp.costs.scoring import CostConfig
    from gpp.geometry.antipodal import AntipodalConfig

    antipodal = AntipodalConfig(cone_half_angle_deg=task_config.cone_half_angle_deg)
    mc = dataclasses.replace(
        MCConfig(), beta=task_config.beta, segmentation_threshold=task_config.mc_segmentation_threshold
    )
    return dataclasses.replace(CostConfig(), antipodal=antipodal, mc=mc)


# version of the planner's SP grasp input (`gpp.geometry.antipodal.closing_region_rows`), in sp results keys
SP_GRASP_INPUT = 2
# EpisodeConfig fields added after results files were first written: left out of the results key while at
# their default, so the keys (and resumption) of earlier runs are unchanged
_KEYED_ONLY_WHEN_SET = ("obstacle_min_certainty", "sp_weights", "merge_observed")  # sp_dtype: results_config
_DEFAULTS = {f.name: f.default for f in dataclasses.fields(EpisodeConfig)}

_MOTION_LOCK = threading.Lock()


def task_collision_config(task: str) -> Any:
    """The robot's collision settings for a task (the arm judge): the packing box only where it exists
    (its floor covers the canonical goal at (-0.39, 0)); the planner's components do the same
    (`ComponentOptions.for_task`)."""
    from gpp.robot.collision import CollisionConfig

    return CollisionConfig(packing_box=task == "packing")


def _components(config: EpisodeConfig, sp: Any) -> Any:
    """Fresh planner components for one episode (their caches are per episode); OMPL calls serialised."""
    from gpp.geometry.grasps import GraspSamplerConfig
    from gpp.planning.components import ComponentOptions, default_components

    cost_config = task_cost_config(config.task_config())
    options = ComponentOptions.for_task(
        config.task,
        cost_config=cost_config,
        grasp_sampler=GraspSamplerConfig(
            antipodal=cost_config.antipodal, collision_margin=config.grasp_collision_margin
        ),
        motion_planning=config.motion_planning,
        task_weight=config.goal_weight(),
    )
    components = default_components(config.cost, options, sp=sp)
    if components.plan_motion is not None:
        motion = components.plan_motion

        def locked(q_from, q_to, obstacles, held):
            with _MOTION_LOCK:
                return motion(q_from, q_to, obstacles, held)

        components = dataclasses.replace(components, plan_motion=locked)
    return components


# ----------------------------------------------------------------------------------------------- state


@dataclasses.dataclass
class _Episode:
    """Host bookkeeping of one running episode."""

    index: int
    seed: int
    scene: Scene
    world: World
    qpos: np.ndarray  # (nq,) current state of the simulated world
    gt_points: list[np.ndarray]  # per object (N_i, 3) ground-truth cloud, model frame
    gt_normals: list[np.ndarray]
    rng: np.random.Generator
    attempt: str
    started: float
    cycle: int = 0
    n_placed: int = 0
    done: bool = False
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def poses(self) -> np.ndarray:
        """(n, 4, 4) current ground-truth world_from_model."""
        return self.world.poses_from_qpos(self.qpos)

    def current_scene(self) -> Scene:
        return dataclasses.replace(self.scene, world_from_obj=self.poses())


@dataclasses.dataclass
class _Cycle:
    """One perception-action cycle of one episode: perceived objects, goals, plan, execution outcome."""

    objects: list[ObjectToPlan]
    gt_ids: list[int]  # ground-truth object each perceived object mostly is (-1 unknown)
    obstacles: np.ndarray  # (M, 3) world points that are not objects (fixtures, unsegmented)
    fixture_points: np.ndarray  # (F, 3) sensed fixture points (ground truth ids -1)
    goals: list[Any] = dataclasses.field(default_factory=list)
    plan: RegraspPlan | None = None
    planning_time_s: float = 0.0
    pair: int = 0  # next pick-and-place of the plan to execute
    executing: bool = False
    grasp_success: list[bool] = dataclasses.field(default_factory=list)
    grasp_antipodal: list[bool] = dataclasses.field(default_factory=list)
    grasp_objects: list[int] = dataclasses.field(default_factory=list)
    temp_geometric: list[bool] = dataclasses.field(default_factory=list)
    temp_physics: list[bool] = dataclasses.field(default_factory=list)
    reached_goal: bool = False
    failure: str | None = None


# ---------------------------------------------------------------------------------------------- runner


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a run is carried out (not part of the results' configuration).

    batch: episodes stepped in lockstep. workers: planner threads (None: min(batch, CPU cores)).
    png_dir: write each cycle's regrasp plan picture there. physics_backend: "auto" (C MuJoCo: each episode
    has its own model, so MJX would recompile per episode), "mjx" or "mujoco". sensor_backend:
    gpp.sensor.camera backend.
    """

    batch: int = 4
    workers: int | None = None
    png_dir: str | None = None
    physics_backend: str = "auto"
    sensor_backend: str = "auto"
    show_progress: bool = True

    def __post_init__(self) -> None:
        if self.batch < 1:
            raise GppError(f"batch must be >= 1, got {self.batch}")
        if self.workers is not None and self.workers < 1:
            raise GppError(f"workers must be >= 1, got {self.workers}")


EpisodeCallback = Callable[[dict[str, Any]], None]


def run_episodes(
    task: str = "canonical",
    split: str = "test1",
    cost: str = "step",
    perception: str = "gt",
    episodes: int = 10,
    seed: int = 0,
    results_path: str | Path = "runs/episodes.jsonl",
    *,
    config: EpisodeConfig | None = None,
    options: RunOptions = RunOptions(),
    on_episode: EpisodeCallback | None = None,
    only: Sequence[int] | None = None,
    **overrides: Any,
) -> list[dict[str, Any]]:
    """Run episodes 0..episodes-1 of one configuration, skipping those already in `results_path`.

    task, split, cost, perception: the configuration (the signature eval/reproduce.py calls); `config`
    replaces them all, `overrides` set other EpisodeConfig fields (e.g. grasps_per_iteration=50).
    Step and episode records are appended to the JSONL file as they finish; on_episode(record) is called
    after each episode record is written (an exception raised there stops the run, as a kill would).
    only: run just these episode indices (each < episodes). Returns the episode records of this
    configuration (all finished ones in the file, in episode order).
    """
    if config is None:
        config = EpisodeConfig(task=task, split=split, cost=cost, perception=perception, **overrides)
    elif overrides:
        config = dataclasses.replace(config, **overrides)
    if episodes < 0:
        raise GppError(f"episodes must be >= 0, got {episodes}")
    log = ResultsLog(results_path)
    key = config.results_config(seed)
    wanted = range(episodes) if only is None else sorted(set(int(e) for e in only))
    if only is not None and any(not 0 <= e < episodes for e in wanted):
        raise GppError(f"episode indices {list(wanted)} must lie in [0, {episodes})")
    todo = [e for e in wanted if not log.is_done(key, e)]
    runner = _Runner(config, seed, options, log, on_episode, key) if todo else None
    progress = _Progress(options.show_progress, len(wanted), config)
    wanted_set = set(wanted)
    for record in log.episodes(key):  # a resumed run counts the episodes it skips in its success rates
        if record["episode"] in wanted_set:
            progress.count(record)
    try:
        with progress:
            for start in range(0, len(todo), options.batch):
                assert runner is not None
                for record in runner.run_batch(todo[start : start + options.batch]):
                    progress.advance(record)
    finally:
        if runner is not None:
            runner.close()
    return sorted(log.episodes(key), key=lambda r: r["episode"])


class _Progress:
    """A rich progress bar: episodes done, task / place success so far, ETA (no-op when hidden)."""

    def __init__(self, show: bool, total: int, config: EpisodeConfig) -> None:
        self.show, self.total, self.done = show, total, 0
        self.successes, self.plans, self.executed = 0, 0, 0
        self.label = f"{config.task} {config.cost} {config.perception.replace('_', '-')}"
        self._progress = None

    def __enter__(self) -> _Progress:
        if self.show:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._progress = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[stats]}"),
                TimeElapsedColumn(),
                TextColumn("ETA"),
                TimeRemainingColumn(),
            )
            self._progress.__enter__()
            self._task = self._progress.add_task(self.label, total=self.total, completed=self.done, stats="")
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._progress is not None:
            self._progress.__exit__(*exc)

    def count(self, record: dict[str, Any]) -> None:
        self.done += 1
        self.successes += bool(record.get("task_success"))
        self.plans += int(record.get("n_plans", 0))
        self.executed += int(record.get("n_executed", 0))

    def advance(self, record: dict[str, Any]) -> None:
        self.count(record)
        if self._progress is not None:
            place = f"{self.executed / self.plans:.2f}" if self.plans else "-"
            stats = f"task success {self.successes}/{self.done}, place exec {place}"
            self._progress.update(self._task, completed=self.done, stats=stats)


class _Runner:
    """Runs batches of episodes of one configuration in lockstep."""

    def __init__(
        self,
        config: EpisodeConfig,
        seed: int,
        options: RunOptions,
        log: ResultsLog,
        on_episode: EpisodeCallback | None,
        key: dict[str, Any] | None = None,
    ) -> None:
        """key: config.results_config(seed) when the caller has it (it hashes the perception weights)."""
        from gpp.sensor.camera import CameraConfig
        from gpp.tasks import get_task

        self.config, self.seed, self.options, self.log = config, seed, options, log
        self.on_episode = on_episode
        self.key = key if key is not None else config.results_config(seed)
        self.task = get_task(config.task)
        self.task_config = self.task.default_config()
        self.planner = config.planner_config()
        self.sp = load_sp(config)
        self.completer, self.segmenter = load_perception(config)
        self.camera = CameraConfig(backend=options.sensor_backend)
        from gpp.sensor.camera import camera_views

        self.world_from_camera = camera_views(config.task, self.camera)[0].world_from_camera  # view 0
        # "auto" is C MuJoCo here, GPU or not: every episode builds its own world (its own meshes), so MJX,
        # which batches one shared model, would recompile for each episode (about 50 s on an H100) and judge
        # one scene at a time. Sensor, networks and cost scoring still run on the accelerator.
        physics_backend = "mujoco" if options.physics_backend == "auto" else options.physics_backend
        self.physics = PhysicsConfig(backend=physics_backend)
        self.scene_config = SceneConfig(physics=self.physics)
        self.world_config = WorldConfig()
        workers = options.workers or min(options.batch, max(1, _cpu_count()))
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=workers) if workers > 1 else None
        self.cost_config = task_cost_config(self.task_config)
        # The judge: the task's cone on the dense ground truth with the judge's contact budget
        # (gpp.geometry.judges.JUDGE_ANTIPODAL, 96 per finger: DESIGN.md tests every contact pair, and a flat
        # patch of a 2 mm cloud holds ~200 points within 1 mm), not the planner kernels' 32.
        from gpp.geometry.judges import JUDGE_ANTIPODAL

        self.judge_antipodal = dataclasses.replace(
            self.cost_config.antipodal, max_contacts_per_side=JUDGE_ANTIPODAL.max_contacts_per_side
        )
        self.collision = task_collision_config(config.task)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True)

    def _map(self, fn: Callable, items: Sequence) -> list:
        if self.pool is None or len(items) <= 1:
            return [fn(item) for item in items]
        return list(self.pool.map(fn, items))

    # ------------------------------------------------------------------------------------------ episodes

    def _start(self, index: int) -> _Episode:
        from gpp.sensor.ground_truth import ground_truth_cloud
        from gpp.sim.scenes import scene_world

        # a drop that never comes to rest: another scene, deterministically (three seeds)
        seeds = [episode_seed(self.seed, index)] + [episode_seed(self.seed * 1000 + a, index) for a in (1, 2)]
        seed, scene = first_settled_scene(self.config.task, self.config.source, seeds, self.scene_config)
        world, qpos = scene_world(scene, self.world_config)
        clouds = [ground_truth_cloud(obj) for obj in scene.objects]
        return _Episode(
            index=index,
            seed=seed,
            scene=scene,
            world=world,
            qpos=qpos,
            gt_points=[np.asarray(p, np.float64) for p, _ in clouds],
            gt_normals=[np.asarray(n, np.float64) for _, n in clouds],
            rng=np.random.default_rng([seed, 1]),
            attempt=ResultsLog.new_attempt(),
            started=time.perf_counter(),
        )

    def run_batch(self, indices: Sequence[int]) -> list[dict[str, Any]]:
        """Run the episodes `indices` to their end in lockstep; returns their episode records."""
        episodes = [self._start(i) for i in indices]
        records = []
        while True:
            active = [ep for ep in episodes if not ep.done]
            if not active:
                break
            cycles = self._sense_and_perceive(active)
            self._arrange(active, cycles)
            self._plan(active, cycles)
            self._execute(active, cycles)
            for ep, cycle in zip(active, cycles, strict=True):
                self._finish_cycle(ep, cycle)
                if ep.done:
                    records.append(self._finish_episode(ep))
        return records

    # ------------------------------------------------------------------------------------ sense, perceive

    def _sense_and_perceive(self, active: Sequence[_Episode]) -> list[_Cycle]:
        from gpp.sensor.camera import render_clouds

        clouds = render_clouds([ep.current_scene() for ep in active], self.camera)
        return [self._perceive(ep, cloud) for ep, cloud in zip(active, clouds, strict=True)]

    def _resample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        size = self.config.cloud_points
        return np.sort(rng.choice(n, size, replace=n < size))

    def _perceive(self, ep: _Episode, cloud: Any) -> _Cycle:
        mode = self.config.perception
        rng = np.random.default_rng([ep.seed, 2, ep.cycle])
        fixture = cloud.ids < 0
        fixture_points = cloud.points[fixture].astype(np.float64)
        obstacles = [fixture_points]
        objects, gt_ids = [], []
        poses = ep.poses()
        if mode in ("gt", "gt_seg_no_comp"):
            for j in range(len(ep.scene.objects)):
                mine = np.flatnonzero(cloud.ids == j)
                if len(mine) < self.config.min_segment_points:
                    continue
                if mode == "gt":
                    pick = self._resample(rng, len(ep.gt_points[j]))
                    points = np_apply(poses[j], ep.gt_points[j][pick])
                    normals = ep.gt_normals[j][pick] @ poses[j][:3, :3].T
                else:
                    pick = mine[self._resample(rng, len(mine))]
                    points, normals = cloud.points[pick], cloud.normals[pick]
                ones = np.ones(len(points), np.float32)
                objects.append(ObjectToPlan(points, normals, ones, ones))
                gt_ids.append(j)
        else:
            from gpp.perception.pipeline import perceive

            first = cloud.view == 0  # the workspace view; the other (packing box, blocks row) is obstacles
            obstacles.append(cloud.points[~first & ~fixture].astype(np.float64))
            perceived = perceive(
                cloud.points[first],
                self.completer,
                self.segmenter,
                cloud.ids[first],
                self.config.min_segment_points,
                seed=int(rng.integers(2**31)),
            )
            depth = None
            if self.config.fuse_observation and perceived:
                from gpp.perception.pipeline import depth_image

                depth = depth_image(cloud.points[first], self.world_from_camera, self.camera)
            for obj in perceived:
                objects.append(self._planning_object(obj, depth, rng))
                gt_ids.append(int(obj.gt_id))
        return _Cycle(objects, gt_ids, np.concatenate(obstacles).reshape(-1, 3), fixture_points)

    def _planning_object(self, obj: Any, depth: np.ndarray | None, rng: np.random.Generator) -> ObjectToPlan:
        """The planner's cloud of one perceived object: fused with the observation (depth given) or the raw
        completion resampled to cloud_points; completion normals the reference code's way
        (`gpp.geometry.normals.visibility_normals`)."""
        from gpp.geometry.normals import visibility_normals

        completed = np.asarray(obj.completion_points, np.float64)
        normals = visibility_normals(completed)
        if depth is not None:
            from gpp.perception.pipeline import fuse_observation

            fused = fuse_observation(
                obj, normals, depth, self.world_from_camera, self.camera, self.config.cloud_points, rng
            )
            return ObjectToPlan(
                fused.points, fused.normals, fused.completion_certainty, fused.segmentation_certainty
            )
        pick = self._resample(rng, len(completed))
        return ObjectToPlan(
            completed[pick],
            normals[pick],
            np.asarray(obj.completion_certainty)[pick],
            np.asarray(obj.completion_segmentation_certainty)[pick],
        )

    # -------------------------------------------------------------------------------------------- arrange

    def _arrange(self, active: Sequence[_Episode], cycles: Sequence[_Cycle]) -> None:
        from gpp.tasks.base import TaskState

        for ep, cycle in zip(active, cycles, strict=True):
            if not cycle.objects:
                continue
            centroids = np.stack([p.mean(axis=0) for p in ep.gt_points])
            goal_filter = None
            if self.config.task == "packing" and self.config.reachability_grasps > 0:
                goal_filter = self._reachability(ep, cycle)
            state = TaskState(
                gt_world_from_model=ep.poses(), gt_model_centroids=centroids, goal_filter=goal_filter
            )
            rng = np.random.default_rng([ep.seed, 3, ep.cycle])
            clouds = [o.cloud.astype(np.float64) for o in cycle.objects]
            goals = self.task.plan_goals(clouds, cycle.obstacles, state, rng, self.task_config)
            cycle.goals = pad_goals(goals, getattr(self.task_config, "goals_per_object", GOAL_BUCKET))

    def _reachability(self, ep: _Episode, cycle: _Cycle) -> Callable:
        from gpp.tasks.reachability import grasp_reachability_filter, robot_feasibility, sample_object_grasps

        rng = np.random.default_rng([ep.seed, 4, ep.cycle])
        hands = sample_object_grasps(
            [o.cloud for o in cycle.objects],
            [o.normals for o in cycle.objects],
            [np.eye(4)] * len(cycle.objects),
            self.config.reachability_grasps,
            rng,
        )
        return grasp_reachability_filter(hands, robot_feasibility([cycle.obstacles]))

    # ----------------------------------------------------------------------------------------------- plan

    def _plan(self, active: Sequence[_Episode], cycles: Sequence[_Cycle]) -> None:
        jobs = [(ep, cycle) for ep, cycle in zip(active, cycles, strict=True) if cycle.goals]

        def one(job: tuple[_Episode, _Cycle]) -> tuple[RegraspPlan, float]:
            ep, cycle = job
            start = time.perf_counter()
            plan = plan_regrasp(
                cycle.objects,
                cycle.goals,
                cycle.obstacles,
                _components(self.config, self.sp),
                self.planner,
                key=jax.random.key(int(np.random.default_rng([ep.seed, 5, ep.cycle]).integers(2**31))),
            )
            return plan, time.perf_counter() - start

        for (ep, cycle), (plan, seconds) in zip(jobs, self._map(one, jobs), strict=True):
            cycle.plan, cycle.planning_time_s = plan, seconds
            cycle.executing = plan.found
            if self.options.png_dir is not None:
                self._draw(ep, cycle)

    def _draw(self, ep: _Episode, cycle: _Cycle) -> None:
        from gpp.planning.draw import draw_plan

        plan = cycle.plan
        assert plan is not None
        index = plan.object_index if plan.object_index is not None else 0
        path = Path(self.options.png_dir) / f"episode_{ep.index:05d}_cycle_{ep.cycle}.png"
        draw_plan(plan, cycle.objects[index].in_object_frame().points, path)

    # -------------------------------------------------------------------------------------------- execute

    def _execute(self, active: Sequence[_Episode], cycles: Sequence[_Cycle]) -> None:
        """Execute the plans' pick-and-places in lockstep: judge grasps, carry, release, settle, judge."""
        while True:
            pending = [(ep, c) for ep, c in zip(active, cycles, strict=True) if c.executing]
            if not pending:
                return
            released: list[tuple[_Episode, _Cycle, int, bool]] = []
            for ep, cycle in pending:
                outcome = self._pick_and_place(ep, cycle)
                if outcome is not None:
                    released.append((ep, cycle, *outcome))
            temporary = [(ep, c, j) for ep, c, j, temp in released if temp]
            if temporary:
                self._judge_temporary(temporary)
            self._settle([ep for ep, _, _, _ in released])
            for ep, cycle, _, temp in released:
                if not temp:
                    cycle.reached_goal = True
                    ep.n_placed += 1
                cycle.pair += 1
                plan = cycle.plan
                assert plan is not None
                if cycle.reached_goal or 2 * cycle.pair >= plan.n_steps or self.config.execution == "first":
                    cycle.executing = False

    def _pick_and_place(self, ep: _Episode, cycle: _Cycle) -> tuple[int, bool] | None:
        """Judge the next grasp; on success move the object to its release pose. Returns (object, temporary)
        or None after a grasp failure (execution of this plan stops)."""
        plan = cycle.plan
        assert plan is not None
        pick, place = plan.steps[2 * cycle.pair], plan.steps[2 * cycle.pair + 1]
        poses = ep.poses()
        clouds = [
            (np_apply(pose, pts), nrm @ pose[:3, :3].T)
            for pose, pts, nrm in zip(poses, ep.gt_points, ep.gt_normals, strict=True)
        ]
        arm_ok = self._arm_ok(pick.q, clouds, cycle.fixture_points, pick.world_from_hand)
        judgement = _judge_grasp(
            clouds, pick.world_from_hand, cycle.fixture_points, arm_ok, self.judge_antipodal
        )
        success = bool(np.asarray(judgement.success)[0])
        cycle.grasp_success.append(success)
        cycle.grasp_antipodal.append(bool(np.asarray(judgement.antipodal)[0]))
        target = int(np.asarray(judgement.object_index)[0])
        cycle.grasp_objects.append(target)
        if not success:
            count = int(np.asarray(judgement.objects_in_hand)[0])
            cycle.failure = (
                f"grasp {cycle.pair + 1}: {count} objects in the hand"
                if count != 1
                else "grasp {}: {}".format(
                    cycle.pair + 1,
                    "hand collision"
                    if bool(np.asarray(judgement.hand_collision)[0])
                    else ("arm collision" if not arm_ok else "not antipodal"),
                )
            )
            cycle.executing = False
            return None
        hand_from_obj = np_invert(pick.world_from_hand) @ poses[target]
        new_pose = _lift_clear(ep.world, ep.qpos, target, place.world_from_hand @ hand_from_obj)
        poses[target] = new_pose
        ep.qpos = ep.world.qpos_from_poses(poses, ep.qpos)
        return target, place.placement == "temporary"

    def _arm_ok(
        self,
        q: np.ndarray,
        clouds: list[tuple[np.ndarray, np.ndarray]],
        fixtures: np.ndarray,
        hand: np.ndarray,
    ) -> bool:
        """The arm (shoulder..wrist links) clear of the objects except the grasped one, fixtures, table."""
        from gpp.robot.collision import make_obstacles

        half = np.asarray(self.cost_config.antipodal.half_extents)
        hand_from_world = np_invert(np.asarray(hand, np.float64))
        others = [
            pts
            for pts, _ in clouds
            if not np.any(np.all(np.abs(np_apply(hand_from_world, pts)) <= half, axis=1))
        ]
        obstacles = make_obstacles([fixtures, *others])
        return bool(_ARM_FREE(np.asarray(q, np.float32), obstacles, self.collision))

    def _judge_temporary(self, temporary: Sequence[tuple[_Episode, _Cycle, int]]) -> None:
        from gpp.geometry.physics_stability import PhysicsStabilityConfig, judge_placements_physics
        from gpp.geometry.placements import is_stable_geometric

        physics = PhysicsStabilityConfig(physics=self.physics)
        models, poses = [], []
        for ep, cycle, j in temporary:
            pose = ep.poses()[j]
            cycle.temp_geometric.append(
                bool(is_stable_geometric(np_apply(pose, ep.gt_points[j]), table_z=frames.TABLE_Z))
            )
            models.append(ep.scene.objects[j])
            poses.append(pose[None])
        judgements = judge_placements_physics(models, poses, frames.TABLE_Z, physics)
        for (_, cycle, _), judgement in zip(temporary, judgements, strict=True):
            cycle.temp_physics.append(bool(judgement.stable[0]))

    def _settle(self, episodes: Sequence[_Episode]) -> None:
        """Simulate settle_s of physics in every given episode's world (C MuJoCo batched across episodes,
        grouped by state size; MJX one episode at a time, since it batches one shared model)."""
        if not episodes:
            return
        n_steps = max(1, round(self.config.settle_s / self.world_config.timestep))
        groups: dict[Any, list[_Episode]] = {}
        mjx = resolve_backend(self.physics.backend) == "mjx"
        for ep in episodes:
            key = id(ep.world.model) if mjx else (ep.world.model.nq, ep.world.model.nv)
            groups.setdefault(key, []).append(ep)
        for group in groups.values():
            models = [ep.world.model for ep in group]
            qpos = np.stack([ep.qpos for ep in group])
            qvel = np.zeros((len(group), models[0].nv))
            final, _ = simulate(models[0] if len(models) == 1 else models, qpos, qvel, n_steps, self.physics)
            for ep, q in zip(group, final, strict=True):
                ep.qpos = q

    # ------------------------------------------------------------------------------------------- records

    def _finish_cycle(self, ep: _Episode, cycle: _Cycle) -> None:
        plan = cycle.plan
        planned = cycle.plan is not None
        if cycle.objects and (planned or not self._task_complete(ep)):
            found = bool(plan is not None and plan.found)
            reason = "no goals" if plan is None else plan.reason
            record = step_record(
                self.key,
                ep.index,
                ep.cycle,
                plan_found=found,
                plan_length=plan.n_steps if found else None,
                planning_time_s=cycle.planning_time_s,
                place_executed=found
                and all(cycle.grasp_success)
                and (cycle.reached_goal or (self.config.execution == "first" and bool(cycle.grasp_success))),
                grasp_success=cycle.grasp_success,
                grasp_antipodal=cycle.grasp_antipodal,
                temp_place_stable_geometric=cycle.temp_geometric,
                temp_place_stable_physics=cycle.temp_physics,
                reason=reason,
                failure=cycle.failure,
                n_objects_perceived=len(cycle.objects),
                n_goals=len(cycle.goals),
                cost=plan.cost if found else None,
                cost_terms=plan.cost_terms if found else {},
                planned_object_gt=cycle.gt_ids[plan.object_index] if found else None,
                grasped_objects=cycle.grasp_objects,
                diagnostics=dataclasses.asdict(plan.diagnostics) if plan is not None else None,
            )
            self.log.append_step(record, ep.attempt)
            ep.extra["n_plans"] = ep.extra.get("n_plans", 0) + int(found)
            ep.extra["n_executed"] = ep.extra.get("n_executed", 0) + int(record["place_executed"])
        ep.cycle += 1
        if (
            ep.cycle >= self.config.cycles()
            or not cycle.objects
            or not cycle.goals
            or self._task_complete(ep)
        ):
            ep.done = True

    def _task_complete(self, ep: _Episode) -> bool:
        """Whether nothing is left to do (canonical: one attempt; others: the judge says success)."""
        if self.config.task == "canonical":
            return False
        return bool(self._judge(ep).get("task_success"))

    def _truth(self, ep: _Episode) -> Any:
        from gpp.tasks import EpisodeTruth
        from gpp.tasks.bottles import coasters_from_fixtures

        centres, radii = (None, None)
        if self.config.task == "bottles":
            centres, radii = coasters_from_fixtures(ep.scene.fixtures)
        points = [np.asarray(obj.mesh.vertices, np.float64) for obj in ep.scene.objects]
        return EpisodeTruth(points, ep.poses(), centres, radii)

    def _judge(self, ep: _Episode) -> dict[str, Any]:
        return self.task.judge(self._truth(ep), self.task_config)

    def _finish_episode(self, ep: _Episode) -> dict[str, Any]:
        verdict = self._judge(ep)
        fields = {k: v for k, v in verdict.items() if k not in ("task_success",)}
        record = episode_record(
            self.key,
            ep.index,
            n_placed=ep.n_placed,
            task_success=bool(verdict["task_success"]),
            n_cycles=ep.cycle,
            n_plans=ep.extra.get("n_plans", 0),
            n_executed=ep.extra.get("n_executed", 0),
            episode_time_s=time.perf_counter() - ep.started,
            episode_seed=ep.seed,
            objects=[obj.name for obj in ep.scene.objects],
            **fields,
        )
        self.log.append_episode(record, ep.attempt)
        if self.on_episode is not None:
            self.on_episode(record)
        return record


# ------------------------------------------------------------------------------------------- helpers


def _cpu_count() -> int:
    from gpp.sim.physics import cpu_threads

    return cpu_threads()


def _arm_free(q: jax.Array, obstacles: jax.Array, config: Any) -> jax.Array:
    from gpp.robot.collision import arm_collision_free

    return arm_collision_free(q, obstacles, config)


_ARM_FREE = jax.jit(_arm_free, static_argnames=("config",))


def _normals_kernel(points: jax.Array) -> jax.Array:
    from gpp.geometry.cloud import estimate_normals

    return estimate_normals(points, jax.numpy.ones(points.shape[0], bool))


_NORMALS = jax.jit(_normals_kernel)


def _completion_normals(points: np.ndarray) -> np.ndarray:
    """(N, 3) outward normals of a completed cloud (k-NN PCA oriented away from its centroid)."""
    return np.asarray(_NORMALS(np.asarray(points, np.float32)), np.float64)


GOAL_BUCKET = 8  # goals per object are padded to a multiple of this (packing: goals_per_object)


def pad_goals(goals: Sequence[Any], multiple: int) -> list[Any]:
    """Goals with each object's goals repeated cyclically up to a multiple of `multiple`.

    The regrasp graph has one column per goal, so objects with the same padded goal count share the
    feasibility kernel's compilation; a repeated goal has the same pose and cost, so plans do not change.
    """
    out = list(goals)
    for index in dict.fromkeys(g.object_index for g in goals):
        mine = [g for g in goals if g.object_index == index]
        extra = -len(mine) % max(1, multiple)
        out += [mine[k % len(mine)] for k in range(extra)]
    return out


def _bucket(n: int, multiple: int) -> int:
    return max(multiple, int(math.ceil(n / multiple)) * multiple)


def _judge_grasp(
    clouds: Sequence[tuple[np.ndarray, np.ndarray]],
    world_from_hand: np.ndarray,
    obstacles: np.ndarray,
    arm_ok: bool,
    config: Any,
) -> Any:
    """`gpp.geometry.judges.judge_grasps` of one grasp, with the clouds padded to bucketed sizes so that
    episodes with different ground-truth cloud sizes share one compilation (the public wrapper pads to the
    largest cloud, which recompiles for nearly every scene)."""
    from gpp.geometry.cloud import pad_cloud
    from gpp.geometry.judges import _judge_batch

    size = _bucket(max(len(p) for p, _ in clouds), 1024)
    padded = [pad_cloud(np.asarray(p, np.float32), size, np.asarray(n, np.float32)) for p, n in clouds]
    points = np.stack([p for p, _, _ in padded])
    mask = np.stack([m for _, m, _ in padded])
    normals = np.stack([n for _, _, n in padded])
    obstacles = np.asarray(obstacles, np.float32).reshape(-1, 3)
    obstacle_points, obstacle_mask = pad_cloud(obstacles, _bucket(len(obstacles), 512))
    judgement = _judge_batch(
        points,
        normals,
        mask,
        obstacle_points,
        obstacle_mask,
        np.asarray(world_from_hand, np.float32).reshape(1, 4, 4),
        np.array([arm_ok]),
        float(frames.TABLE_Z),
        config,
    )
    return jax.tree.map(np.asarray, judgement)


_RELEASE_CLEARANCE = 0.0005  # m, gap under a released object so physics starts without penetration
_LIFT_STEP = 0.002  # m
_MAX_LIFT = 0.10  # m


def _lift_clear(world: World, qpos: np.ndarray, index: int, world_from_obj: np.ndarray) -> np.ndarray:
    """The release pose: the planned pose raised until object `index` penetrates nothing by more than 1 mm
    (the table, fixtures, other objects). A perceived shape that is too small would otherwise be released
    inside the table or another object and thrown by the contact solver; the hand stops at first contact.
    """
    pose = np.array(world_from_obj, dtype=np.float64)
    model = world.model
    data = mujoco.MjData(model)
    body = world.object_body_ids[index]
    poses = world.poses_from_qpos(qpos)
    for _ in range(int(_MAX_LIFT / _LIFT_STEP) + 1):
        poses[index] = pose
        data.qpos[:] = world.qpos_from_poses(poses, qpos)
        mujoco.mj_forward(model, data)
        deepest = 0.0
        for k in range(data.ncon):
            contact = data.contact[k]
            bodies = (model.geom_bodyid[contact.geom1], model.geom_bodyid[contact.geom2])
            if body in bodies:
                deepest = min(deepest, float(contact.dist))
        if deepest > -0.001:
            break
        pose[2, 3] += max(_LIFT_STEP, -deepest)
    pose[2, 3] += _RELEASE_CLEARANCE
    return pose


def start_scene_runner(config: EpisodeConfig, seed: int, scratch: str | Path) -> _Runner:
    """A runner for diagnostics that look at the start scenes of seeded episodes without running them
    (eval/start_feasibility.py, eval/bottle_axes.py, eval/grasp_failures.py): one episode at a time, no
    progress bar; its results log (`scratch`, a JSON-lines path) is never written by those scripts."""
    options = RunOptions(batch=1, workers=1, show_progress=False)
    return _Runner(config, seed, options, ResultsLog(Path(scratch)), None)


def perceive_start(runner: _Runner, index: int) -> tuple[_Episode, _Cycle]:
    """Episode `index` of `runner` at its start scene, and the first cycle's perception of it (objects,
    their ground-truth ids, obstacles), as the episode would see it."""
    from gpp.sensor.camera import render_clouds

    ep = runner._start(index)
    return ep, runner._perceive(ep, render_clouds([ep.current_scene()], runner.camera)[0])


__all__ = [
    "EXECUTION_MODES",
    "PERCEPTION_MODES",
    "EpisodeConfig",
    "RunOptions",
    "episode_seed",
    "load_perception",
    "load_sp",
    "perceive_start",
    "perception_mode",
    "run_episodes",
    "start_scene_runner",
]
