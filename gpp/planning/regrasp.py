"""Algorithm 1 of the paper: regrasp planning over sampled grasps and temporary places, batched costs.

Each iteration samples grasps and temporary places on the accelerator, fills the new regrasp-graph entries
(feasibility, costs) in batched calls, then runs the host A* of `gpp.planning.astar`; the winning plan is
checked by the motion planner segment by segment, and a segment without a motion plan is forbidden and the
search resumes (Section IV-B).

Frames: an object's cloud arrives in the world frame with the frame `world_from_obj` it is expressed in
(identity by default); grasps are `obj_from_hand`, placements `world_from_obj`, hand poses
`world_from_hand = world_from_obj @ obj_from_hand`. All lengths in metres.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, Literal, NamedTuple, Protocol

import jax
import numpy as np

from gpp.errors import GppError
from gpp.planning import astar as search
from gpp.transforms import np_apply, np_invert

PlacementKind = Literal["start", "temporary", "goal"]
FEASIBILITY_MODES: tuple[str, ...] = ("lazy", "eager")


# ---------------------------------------------------------------------------------------------- inputs


@dataclasses.dataclass(frozen=True)
class ObjectToPlan:
    """One perceived object, as the regrasp planner consumes it.

    cloud: (N, 3) completed cloud, world frame [m] (N = 1024 from the completion network).
    normals: (N, 3) outward unit normals, world frame.
    uncertainty: (N,) Ubar, P(point within beta of the true surface) in [0, 1] (1 = certain).
    segmentation: (N,) P(point segmented correctly) of each completed point (CU, MC); None = certain.
    world_from_obj: (4, 4) the frame the object is planned in, at its current pose (default identity).
    """

    cloud: np.ndarray
    normals: np.ndarray
    uncertainty: np.ndarray
    segmentation: np.ndarray | None = None
    world_from_obj: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(4))

    def __post_init__(self) -> None:
        cloud = np.asarray(self.cloud, dtype=np.float32)
        normals = np.asarray(self.normals, dtype=np.float32)
        if cloud.ndim != 2 or cloud.shape[1] != 3 or cloud.shape[0] < 4 or not np.all(np.isfinite(cloud)):
            raise GppError(f"an object's cloud must be finite (N >= 4, 3), got shape {cloud.shape}")
        if normals.shape != cloud.shape:
            raise GppError(f"normals {normals.shape} must match the cloud {cloud.shape}")
        uncertainty = np.asarray(self.uncertainty, dtype=np.float32).reshape(-1)
        if uncertainty.shape != (cloud.shape[0],):
            raise GppError(f"uncertainty must be ({cloud.shape[0]},), got {uncertainty.shape}")
        segmentation = (
            np.ones(cloud.shape[0], np.float32)
            if self.segmentation is None
            else np.asarray(self.segmentation, dtype=np.float32).reshape(-1)
        )
        if segmentation.shape != (cloud.shape[0],):
            raise GppError(f"segmentation must be ({cloud.shape[0]},), got {segmentation.shape}")
        frame = np.asarray(self.world_from_obj, dtype=np.float64)
        if frame.shape != (4, 4):
            raise GppError(f"world_from_obj must be (4, 4), got {frame.shape}")
        for name, value in (("cloud", cloud), ("normals", normals), ("uncertainty", uncertainty)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "segmentation", segmentation)
        object.__setattr__(self, "world_from_obj", frame)

    def in_object_frame(self) -> ObjectFrameCloud:
        """The cloud and normals expressed in the object frame (what the samplers and scorers take)."""
        obj_from_world = np_invert(self.world_from_obj)
        points = np_apply(obj_from_world, self.cloud.astype(np.float64)).astype(np.float32)
        normals = (self.normals.astype(np.float64) @ obj_from_world[:3, :3].T).astype(np.float32)
        return ObjectFrameCloud(points, normals, self.uncertainty, self.segmentation)


class ObjectFrameCloud(NamedTuple):
    """An object cloud in its own frame: points (N, 3) [m], normals (N, 3), uncertainty, segmentation (N,)."""

    points: np.ndarray
    normals: np.ndarray
    uncertainty: np.ndarray
    segmentation: np.ndarray


class GoalLike(Protocol):
    """A goal placement (`gpp.tasks.base.Goal` fits): pose of the object's frame, task cost, object index."""

    world_from_obj: np.ndarray
    cost: float
    object_index: int


@dataclasses.dataclass(frozen=True)
class PlanGoal:
    """A goal placement: world_from_obj (4, 4) of object `object_index`'s frame, task cost c (Eq. 6)."""

    world_from_obj: np.ndarray
    cost: float
    object_index: int


# ------------------------------------------------------------------------------------------ components


class GraspSampler(Protocol):
    """(key, object cloud, n) -> obj_from_hand (n, 4, 4), valid (n,) bool. Static n; invalid rows ignored."""

    def __call__(self, key: jax.Array, cloud: ObjectFrameCloud, n: int) -> tuple[np.ndarray, np.ndarray]: ...


class PlaceSampler(Protocol):
    """(key, object cloud, n) -> world_from_obj (n, 4, 4) temporary placements, valid (n,) bool."""

    def __call__(self, key: jax.Array, cloud: ObjectFrameCloud, n: int) -> tuple[np.ndarray, np.ndarray]: ...


class Scorer(Protocol):
    """(key, cloud, obj_from_hand (G,4,4), world_from_obj (P,4,4)) -> grasp costs (G,), place costs (P,).

    Costs are the per-move terms of the regrasp graph (see `astar.RegraspGraph`): 0.5 * w * -log(prob),
    finite and >= 0. One batched call for all grasps and places of an iteration.
    """

    def __call__(
        self, key: jax.Array, cloud: ObjectFrameCloud, obj_from_hand: np.ndarray, world_from_obj: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]: ...


class Feasibility(Protocol):
    """(obj_from_hand (G,4,4), world_from_obj (P,4,4), obstacles (M,3) world) -> feasible (G,P), q (G,P,6)."""

    def __call__(
        self, obj_from_hand: np.ndarray, world_from_obj: np.ndarray, obstacles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]: ...


class MotionResult(NamedTuple):
    """found: a collision-free path exists; path: (n, 6) joint waypoints [rad] from start to end."""

    found: bool
    path: np.ndarray


class MotionPlanner(Protocol):
    """(q_from (6,), q_to (6,), obstacles (M,3) world, held (H,3) hand frame | None) -> MotionResult."""

    def __call__(
        self, q_from: np.ndarray, q_to: np.ndarray, obstacles: np.ndarray, held: np.ndarray | None
    ) -> MotionResult: ...


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """The parts of an Eq. 6 preset the search needs besides the scorer: w1 (step), w4 (task), search mode.

    first_plan: True for the "none" cost (return the first plan found, no optimisation).
    """

    name: str
    step: float
    task: float
    first_plan: bool = False


@dataclasses.dataclass(frozen=True)
class Components:
    """The planner's collaborators (real: `gpp.planning.components.default_components`; fakes in tests).

    Start and goal columns cost 0 (Eq. 6 sums over temporary places only); the scorer sees temporary places.
    """

    sample_grasps: GraspSampler
    sample_places: PlaceSampler
    score: Scorer
    feasibility: Feasibility
    plan_motion: MotionPlanner | None
    weights: CostWeights
    q_start: np.ndarray  # (6,) the arm's configuration when planning starts [rad]


# ---------------------------------------------------------------------------------------------- config


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Algorithm 1's settings; reference values from the authors' code (DESIGN.md)."""

    iterations: int = 20  # N; reference code: 20 packing/canonical, 30 bottles/blocks
    grasps_per_iteration: int = 500  # reference code: 500 packing/canonical, 100 bottles/blocks
    temporary_places_per_iteration: int = 3  # reference code: 3 packing/canonical, 1 bottles/blocks
    max_depth: int = 6  # picks + places (two regrasps); reference code
    heuristic: str = "relaxed"  # ours: see gpp.planning.astar.heuristic_table
    early_stop: bool = True  # stop when cost <= 2 step + 2 min grasp cost + min goal cost; reference code
    motion_planning: bool = True  # check the plan with the motion planner, Section IV-B
    max_motion_failures: int = 25  # forbidden segments before giving up on an object (ours)
    exclude_moved_object: bool = True  # the moved object is not its own obstacle (ours)
    # ours, off by default (DESIGN.md: every obstacle point counts): the other objects' points whose
    # completion certainty Ubar is below this are left out of the obstacles (sensed points have Ubar = 1)
    obstacle_min_certainty: float = 0.0
    # "lazy": check a regrasp-graph entry only when a candidate plan uses it (ours; same plans as "eager",
    # see docs/planning.md); "eager": fill every new entry each iteration, as Algorithm 1 is written.
    feasibility: str = "lazy"
    feasibility_batch: int = 256  # entries per batched feasibility call in lazy mode (static shape; ours)
    # ours: from the second iteration on, draw and score an object's next iteration in a worker thread while
    # the host searches the current graph (the draws use only the object's own keys and sampler state, so the
    # plans are the ones of the sequential loop, tested); a draw made for an object that then stops early is
    # discarded. False: the sequential loop.
    pipeline: bool = True
    # ours: how many iterations ahead the pipeline draws. 1: one worker samples and scores the next
    # iteration; 2 (default): sampling and scoring in a worker each, two iterations ahead, so that iteration
    # i + 2's sampling overlaps i + 1's scoring (same plans, tested; a draw more may be discarded when an
    # object stops early). On the 2-core CPU it takes the car's mc+gq plan from 2.1-2.6 s to 1.8-1.9 s
    # (docs/planning.md, twenty-seventh session).
    pipeline_depth: int = 2

    def __post_init__(self) -> None:
        for name in ("iterations", "grasps_per_iteration", "max_depth", "pipeline_depth"):
            if getattr(self, name) < 1:
                raise GppError(f"PlannerConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.temporary_places_per_iteration < 0:
            raise GppError("PlannerConfig.temporary_places_per_iteration must be >= 0")
        if self.feasibility not in FEASIBILITY_MODES:
            raise GppError(
                f"unknown feasibility mode {self.feasibility!r}; valid modes: {', '.join(FEASIBILITY_MODES)}"
            )
        if self.feasibility_batch < 1:
            raise GppError("PlannerConfig.feasibility_batch must be >= 1")
        if not 0.0 <= self.obstacle_min_certainty <= 1.0:
            raise GppError(
                f"PlannerConfig.obstacle_min_certainty must be in [0, 1], got {self.obstacle_min_certainty}"
            )
        if self.heuristic not in search.HEURISTICS:
            raise GppError(
                f"unknown heuristic {self.heuristic!r}; valid heuristics: {', '.join(search.HEURISTICS)}"
            )

    @classmethod
    def for_task(cls, task: str, **overrides: Any) -> PlannerConfig:
        """Reference (N, grasps, places): packing/canonical (20, 500, 3), bottles/blocks (30, 100, 1)."""
        table = {
            "packing": (20, 500, 3),
            "canonical": (20, 500, 3),
            "bottles": (30, 100, 1),
            "blocks": (30, 100, 1),
        }
        if task not in table:
            raise GppError(f"unknown task {task!r}; valid tasks: {', '.join(sorted(table))}")
        n, g, p = table[task]
        return cls(iterations=n, grasps_per_iteration=g, temporary_places_per_iteration=p, **overrides)


# --------------------------------------------------------------------------------------------- outputs


@dataclasses.dataclass(frozen=True)
class PlanStep:
    """One pick ("grasp") or place of a regrasp plan.

    world_from_hand: (4, 4) hand pose in the world. q: (6,) arm configuration [rad] at that pose.
    world_from_obj: (4, 4) the object's placement (picked from / placed at). placement: its kind.
    path: (n, 6) joint waypoints of the motion into this step from the previous one (the first from the
    arm's start configuration); (0, 6) when motion planning is off.
    grasp_index, column_index: the cell of the regrasp graph.
    """

    kind: Literal["grasp", "place"]
    world_from_hand: np.ndarray
    q: np.ndarray
    world_from_obj: np.ndarray
    placement: PlacementKind
    path: np.ndarray
    grasp_index: int
    column_index: int


@dataclasses.dataclass(frozen=True)
class PlanDiagnostics:
    """Counts and times of one `plan_regrasp` call (all objects together).

    accelerator_time_s: time in the batched sampling, scoring and feasibility calls (blocked until ready),
    the sum of sampling_time_s, scoring_time_s and feasibility_time_s.
    host_time_s: A* and bookkeeping. motion_time_s: motion planning. iterations: per planned object.
    feasible_entries: regrasp-graph entries known feasible; entries_checked: entries the feasibility test
    ran on (lazy mode checks only those candidate plans use); searches: A* / first-plan runs.
    """

    iterations: tuple[int, ...] = ()
    grasps_sampled: int = 0
    grasps_valid: int = 0
    places_sampled: int = 0
    places_valid: int = 0
    feasible_entries: int = 0
    entries_checked: int = 0
    feasibility_calls: int = 0
    expanded: int = 0
    searches: int = 0
    motion_queries: int = 0
    forbidden_segments: int = 0
    accelerator_time_s: float = 0.0
    sampling_time_s: float = 0.0
    scoring_time_s: float = 0.0
    feasibility_time_s: float = 0.0
    host_time_s: float = 0.0
    motion_time_s: float = 0.0
    total_time_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class RegraspPlan:
    """The planner's answer. found=False is a normal result with `reason`.

    steps: alternating grasp / place, ending with a place at a goal. cost: Eq. 6 value of the plan (inf when
    not found); cost_terms: its parts {"step", "grasp", "place", "goal"} (sum = cost).
    object_index: which object moves; goal_index: index into the goals given.
    """

    found: bool
    reason: str | None
    steps: tuple[PlanStep, ...]
    cost: float
    cost_terms: dict[str, float]
    object_index: int | None
    goal_index: int | None
    diagnostics: PlanDiagnostics

    @property
    def n_steps(self) -> int:
        return len(self.steps)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict: found, steps [{kind, pose 4x4, q [6], placement, path}], cost, diagnostics."""
        out: dict[str, Any] = {
            "found": self.found,
            "steps": [
                {
                    "kind": step.kind,
                    "pose": np.asarray(step.world_from_hand, dtype=float).tolist(),
                    "q": np.asarray(step.q, dtype=float).tolist(),
                    "placement": step.placement,
                    "object_pose": np.asarray(step.world_from_obj, dtype=float).tolist(),
                    "path": np.asarray(step.path, dtype=float).tolist(),
                }
                for step in self.steps
            ],
            "cost": float(self.cost) if self.found else None,
            "cost_terms": {k: float(v) for k, v in self.cost_terms.items()},
            "object_index": self.object_index,
            "goal_index": self.goal_index,
            "diagnostics": dataclasses.asdict(self.diagnostics),
        }
        if not self.found:
            out["reason"] = self.reason
        return out


# ------------------------------------------------------------------------------------- regrasp graph


@dataclasses.dataclass
class _ObjectGraph:
    """Mutable host bookkeeping of one object's padded regrasp graph (static final size).

    Columns: [start, T_max temporary, goals]; rows: G_max grasps. `candidate` marks the entries that exist
    (valid sampled grasp x valid sampled placement); `known` those the feasibility test has run on, with the
    answer in `feasible` and the configuration in `q`. The search sees candidates not yet known as feasible
    (an optimistic graph); lazy mode checks them when a plan uses them.
    """

    object_index: int
    cloud: ObjectFrameCloud
    obstacles: np.ndarray
    goal_indices: list[int]
    obj_from_hand: np.ndarray  # (G_max, 4, 4)
    grasp_valid: np.ndarray  # (G_max,) bool
    column_poses: np.ndarray  # (C, 4, 4) world_from_obj
    column_valid: np.ndarray  # (C,) bool
    candidate: np.ndarray  # (G_max, C) bool
    known: np.ndarray  # (G_max, C) bool
    feasible: np.ndarray  # (G_max, C) bool
    q: np.ndarray  # (G_max, C, 6) float32
    grasp_cost: np.ndarray  # (G_max,)
    place_cost: np.ndarray  # (C,)
    goal_cost: np.ndarray  # (K,) weighted task cost
    step_cost: float
    n_temporary: int  # T_max
    rows_used: int = 0
    temporary_used: int = 0
    iterations: int = 0
    forbidden: set = dataclasses.field(default_factory=set)
    result: search.SearchResult | None = None
    done: bool = False

    def graph(self) -> search.RegraspGraph:
        """The optimistic graph of the rows sampled so far (a prefix of the padded rows, indices unchanged):
        known entries as checked, unchecked candidates feasible."""
        rows = slice(0, self.rows_used)
        feasible = np.where(self.known[rows], self.feasible[rows], self.candidate[rows])
        return search.RegraspGraph(
            feasible=feasible,
            grasp_cost=self.grasp_cost[rows],
            place_cost=self.place_cost,
            goal_cost=self.goal_cost,
            step_cost=self.step_cost,
            n_temporary=self.n_temporary,
        )

    def placement_kind(self, column: int) -> PlacementKind:
        if column == 0:
            return "start"
        return "temporary" if column <= self.n_temporary else "goal"


class _Stats:
    """Times [s] and counters of one plan_regrasp call."""

    def __init__(self) -> None:
        self.accelerator = 0.0
        self.parts = dict(sampling=0.0, scoring=0.0, feasibility=0.0)
        self.host = 0.0
        self.motion = 0.0
        self.counts = dict(
            grasps_sampled=0,
            grasps_valid=0,
            places_sampled=0,
            places_valid=0,
            expanded=0,
            searches=0,
            entries_checked=0,
            feasibility_calls=0,
            motion_queries=0,
            forbidden_segments=0,
        )


def _blocked(fn: Callable, *args: Any) -> tuple[Any, float]:
    """fn(*args) waited for until ready, and the seconds it took."""
    start = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - start


def _timed(stats: _Stats, part: str, fn: Callable, *args: Any) -> Any:
    out, elapsed = _blocked(fn, *args)
    stats.accelerator += elapsed
    stats.parts[part] += elapsed
    return out


def _as_goals(goals: Sequence[GoalLike | tuple]) -> list[PlanGoal]:
    out = []
    for goal in goals:
        if isinstance(goal, tuple):
            pose, cost, index = goal
        else:
            pose, cost, index = goal.world_from_obj, goal.cost, goal.object_index
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise GppError(f"a goal pose must be a finite (4, 4) matrix, got shape {pose.shape}")
        if not np.isfinite(cost):
            raise GppError(f"a goal cost must be finite, got {cost}")
        out.append(PlanGoal(pose, float(cost), int(index)))
    return out


def _obstacles_for(
    objects: Sequence[ObjectToPlan],
    index: int,
    obstacles: np.ndarray,
    exclude: bool,
    min_certainty: float = 0.0,
) -> np.ndarray:
    """The obstacle points of object `index`: the scene's others plus the objects' clouds (not its own if
    `exclude`), without the points whose completion certainty is below `min_certainty`."""
    parts = [np.asarray(obstacles, dtype=np.float32).reshape(-1, 3)]
    parts += [
        o.cloud[o.uncertainty >= min_certainty] for i, o in enumerate(objects) if not (exclude and i == index)
    ]
    return np.concatenate(parts, axis=0)


# -------------------------------------------------------------------------------------------- planner


def host_key(key: jax.Array) -> jax.Array:
    """`key` on the host's CPU device (unchanged where JAX has no CPU backend, e.g. JAX_PLATFORMS=cuda).

    Ours, for speed: the planner splits and indexes its keys a few times per iteration and turns them into
    the host samplers' NumPy seeds; on an accelerator each of those is a device dispatch and each seed a
    transfer that waits for it (docs/planning.md, twenty-seventh session). Threefry gives the same bits on
    every backend, so the draws, and the plans, are unchanged. A scorer that passes a key into an accelerator
    computation must not hand it over committed to the CPU (`gpp.costs.scoring.uncommitted_key`).
    """
    try:
        cpu = jax.devices("cpu")[0]
    except RuntimeError:
        return key
    return jax.device_put(key, cpu)


@functools.partial(jax.jit, static_argnames=("n",))
def split_keys(key: jax.Array, n: int) -> tuple[jax.Array, ...]:
    """`jax.random.split(key, n)` as a tuple of n keys (the same keys), in one jitted call: the eager split
    and the indexing of its rows are a dispatch each (on the 2-core CPU a split takes 34 us eager, 14 us
    jitted)."""
    return tuple(jax.random.split(key, n))


def plan_regrasp(
    objects: Sequence[ObjectToPlan],
    goals: Sequence[GoalLike | tuple],
    obstacles: np.ndarray,
    components: Components,
    config: PlannerConfig = PlannerConfig(),
    key: jax.Array | int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> RegraspPlan:
    """Algorithm 1 for every object with a goal, then motion planning of the best plan (Section IV-B).

    objects: the perceived objects; goals: (world_from_obj (4,4), task cost c, object index) triples or
    `Goal`s; obstacles: (M, 3) world points besides the objects (may be empty). key: jax PRNG key or int seed.
    progress: called with (iteration, iterations) after each sampling iteration.
    Returns the cheapest plan whose every motion segment has a motion plan, or found=False with the reason.
    """
    wall = time.perf_counter()
    stats = _Stats()
    weights = components.weights
    goal_list = _as_goals(goals)
    key = host_key(jax.random.key(key) if isinstance(key, int) else key)
    if not objects:
        return _no_plan("no objects to plan for", _diagnostics([], stats, wall))
    bad = sorted({g.object_index for g in goal_list if not 0 <= g.object_index < len(objects)})
    if bad:
        raise GppError(f"goal object indices {bad} out of range for {len(objects)} objects")
    planned = sorted({g.object_index for g in goal_list})
    if not planned:
        return _no_plan("no goals", _diagnostics([], stats, wall))

    n_iter = config.iterations
    n_g, n_t = config.grasps_per_iteration, config.temporary_places_per_iteration
    g_max, t_max = n_iter * n_g, n_iter * n_t
    graphs: list[_ObjectGraph] = []
    for index in planned:
        obj = objects[index]
        goal_indices = [j for j, g in enumerate(goal_list) if g.object_index == index]
        n_columns = 1 + t_max + len(goal_indices)
        column_poses = np.tile(obj.world_from_obj, (n_columns, 1, 1))
        for k, j in enumerate(goal_indices):
            column_poses[1 + t_max + k] = goal_list[j].world_from_obj
        column_valid = np.zeros(n_columns, dtype=bool)
        column_valid[0] = True
        column_valid[1 + t_max :] = True
        graphs.append(
            _ObjectGraph(
                object_index=index,
                cloud=obj.in_object_frame(),
                obstacles=_obstacles_for(
                    objects, index, obstacles, config.exclude_moved_object, config.obstacle_min_certainty
                ),
                goal_indices=goal_indices,
                obj_from_hand=np.tile(np.eye(4), (g_max, 1, 1)),
                grasp_valid=np.zeros(g_max, dtype=bool),
                column_poses=column_poses,
                column_valid=column_valid,
                candidate=np.zeros((g_max, n_columns), dtype=bool),
                known=np.zeros((g_max, n_columns), dtype=bool),
                feasible=np.zeros((g_max, n_columns), dtype=bool),
                q=np.zeros((g_max, n_columns, 6), dtype=np.float32),
                grasp_cost=np.zeros(g_max),
                place_cost=np.zeros(n_columns),
                goal_cost=weights.task * np.array([goal_list[j].cost for j in goal_indices]),
                step_cost=weights.step,
                n_temporary=t_max,
            )
        )

    object_keys: list[jax.Array] = []  # per iteration: one key per object, split as the sequential loop did

    def keys_of(iteration: int) -> jax.Array:
        nonlocal key
        while len(object_keys) <= iteration:
            key, iteration_key = split_keys(key, 2)
            object_keys.append(split_keys(iteration_key, len(graphs)))
        return object_keys[iteration]

    # the pipeline's workers: one thread per stage, so each object's draws run in iteration order
    pipelined = config.pipeline and n_iter > 2
    worker = ThreadPoolExecutor(1, "gpp-draw") if pipelined else None
    scorer = ThreadPoolExecutor(1, "gpp-score") if pipelined and config.pipeline_depth > 1 else None
    # object position -> iteration -> (the future draw, its sampling future when the stages are apart)
    pending: dict[int, dict[int, tuple[Future, Future | None]]] = {p: {} for p in range(len(graphs))}

    def submit(og: _ObjectGraph, position: int, iteration: int) -> tuple[Future, Future | None]:
        key = keys_of(iteration)[position]
        if scorer is None:
            return worker.submit(_draw, og, key, components, config), None  # type: ignore[union-attr]
        sampled = worker.submit(_sample_draw, og, key, components, config)  # type: ignore[union-attr]
        return scorer.submit(lambda: _score_draw(og, sampled.result(), components, config)), sampled

    try:
        for iteration in range(n_iter):
            if all(og.done for og in graphs):
                break
            for position, og in enumerate(graphs):
                if og.done:
                    continue
                ahead = pending[position].pop(iteration, None)
                if ahead is not None:
                    draw = ahead[0].result()
                else:
                    draw = _draw(og, keys_of(iteration)[position], components, config)
                _grow(og, draw, components, config, stats)
                og.iterations = iteration + 1
                if worker is not None and iteration >= 1:
                    last = min(iteration + config.pipeline_depth, n_iter - 1)
                    for later in range(iteration + 1, last + 1):
                        if later not in pending[position]:
                            pending[position][later] = submit(og, position, later)
                result = _resolve(og, components, config, stats)
                og.result = result
                start = time.perf_counter()
                bound = og.graph().lower_bound(og.grasp_valid[: og.rows_used])
                if result.found and (
                    weights.first_plan or (config.early_stop and result.cost <= bound + 1e-9)
                ):
                    og.done = True
                stats.host += time.perf_counter() - start
            if progress is not None:
                progress(iteration + 1, n_iter)
    finally:
        for futures in pending.values():  # draws for objects that stopped: not used
            for draw_future, sampling_future in futures.values():
                draw_future.cancel()
                if sampling_future is not None:
                    sampling_future.cancel()
        for pool in (worker, scorer):
            if pool is not None:
                pool.shutdown(wait=True)

    # Best plan first; motion-plan it, forbidding failed segments and re-searching (Section IV-B).
    reason = "no regrasp plan within the iteration budget"
    order = sorted(
        (og for og in graphs if og.result is not None and og.result.found), key=lambda og: og.result.cost
    )
    chosen: tuple[_ObjectGraph, search.SearchResult, list[np.ndarray]] | None = None
    if not order:
        reason = _why_no_plan(graphs, stats) or reason
    for og in order:
        outcome = _motion_plan(og, components, config, stats)
        if outcome is not None:
            chosen = (og, *outcome)
            break
        reason = "no motion plan for any regrasp plan found"

    diagnostics = _diagnostics(graphs, stats, wall)
    if chosen is None:
        return _no_plan(reason, diagnostics)
    og, result, paths = chosen
    steps = []
    for position, ((grasp, column), path) in enumerate(zip(result.cells, paths, strict=True)):
        world_from_obj = og.column_poses[column]
        steps.append(
            PlanStep(
                kind="grasp" if position % 2 == 0 else "place",
                world_from_hand=world_from_obj @ og.obj_from_hand[grasp],
                q=og.q[grasp, column].astype(np.float64),
                world_from_obj=world_from_obj.copy(),
                placement=og.placement_kind(column),
                path=path,
                grasp_index=grasp,
                column_index=column,
            )
        )
    last_column = result.cells[-1][1]
    return RegraspPlan(
        found=True,
        reason=None,
        steps=tuple(steps),
        cost=float(result.cost),
        cost_terms=cost_terms(og.graph(), result.cells),
        object_index=og.object_index,
        goal_index=og.goal_indices[last_column - 1 - og.n_temporary],
        diagnostics=diagnostics,
    )


def cost_terms(graph: search.RegraspGraph, cells: Sequence[search.Cell]) -> dict[str, float]:
    """Eq. 6 parts of a plan: step (w1 m), grasp (w2 sum -log g), place (w3 sum -log p), goal (w4 c)."""
    return {
        "step": graph.step_cost * len(cells),
        "grasp": float(sum(graph.grasp_cost[g] for g, _ in cells)),
        "place": float(sum(graph.place_cost[c] for _, c in cells)),
        "goal": float(sum(graph.terminal_cost(c) for _, c in cells)),
    }


def _no_plan(reason: str, diagnostics: PlanDiagnostics) -> RegraspPlan:
    return RegraspPlan(False, reason, (), float("inf"), {}, None, None, diagnostics)


def _diagnostics(graphs: list[_ObjectGraph], stats: _Stats, wall: float) -> PlanDiagnostics:
    c = stats.counts
    return PlanDiagnostics(
        iterations=tuple(og.iterations for og in graphs),
        grasps_sampled=c["grasps_sampled"],
        grasps_valid=c["grasps_valid"],
        places_sampled=c["places_sampled"],
        places_valid=c["places_valid"],
        feasible_entries=int(sum((og.feasible & og.known).sum() for og in graphs)),
        entries_checked=c["entries_checked"],
        feasibility_calls=c["feasibility_calls"],
        expanded=c["expanded"],
        searches=c["searches"],
        motion_queries=c["motion_queries"],
        forbidden_segments=c["forbidden_segments"],
        accelerator_time_s=stats.accelerator,
        sampling_time_s=stats.parts["sampling"],
        scoring_time_s=stats.parts["scoring"],
        feasibility_time_s=stats.parts["feasibility"],
        host_time_s=stats.host,
        motion_time_s=stats.motion,
        total_time_s=time.perf_counter() - wall,
    )


def _why_no_plan(graphs: list[_ObjectGraph], stats: _Stats) -> str | None:
    if stats.counts["grasps_valid"] == 0:
        return "no regrasp plan: no valid grasp could be sampled"
    optimistic = [og.graph().feasible for og in graphs]
    if not any(f[:, 0].any() for f in optimistic):
        return "no regrasp plan: no grasp is reachable and collision-free at the start placement"
    if not any(f[:, 1 + og.n_temporary :].any() for f, og in zip(optimistic, graphs, strict=True)):
        return "no regrasp plan: no grasp is reachable and collision-free at any goal placement"
    return None


def _search_once(og: _ObjectGraph, components: Components, config: PlannerConfig) -> search.SearchResult:
    graph = og.graph()
    if components.weights.first_plan:
        return search.first_plan(graph, og.forbidden, config.max_depth)
    return search.astar(graph, og.forbidden, config.heuristic, config.max_depth)  # type: ignore[arg-type]


def _resolve(
    og: _ObjectGraph, components: Components, config: PlannerConfig, stats: _Stats
) -> search.SearchResult:
    """Search the optimistic graph; while the plan uses unchecked entries, check a batch of them and
    search again. Ends with a plan whose every entry is checked feasible, which is then the plan the search
    would return on the fully checked graph (optimal for A*, the first found for "none")."""
    while True:
        start = time.perf_counter()
        result = _search_once(og, components, config)
        stats.counts["expanded"] += result.expanded
        stats.counts["searches"] += 1
        unknown = [cell for cell in result.cells if not og.known[cell]]
        stats.host += time.perf_counter() - start
        if not result.found or not unknown:
            return result
        entries = _entry_batch(og, result.cells, unknown, config.feasibility_batch)
        _check_entries(og, entries, components, stats, config.feasibility_batch)


def _entry_batch(
    og: _ObjectGraph, plan: Sequence[search.Cell], unknown: list[search.Cell], size: int
) -> np.ndarray:
    """Up to `size` unchecked entries: the plan's, then its columns' cheapest grasps and its grasps' other
    placements, interleaved (what the next candidate plans most likely use). (B, 2) int (grasp, column)."""
    rows = og.rows_used
    open_entries = og.candidate[:rows] & ~og.known[:rows]
    queues: list[list[tuple[int, int]]] = [list(dict.fromkeys(unknown))]
    for column in dict.fromkeys(c for _, c in plan):
        grasps = np.flatnonzero(open_entries[:, column])
        grasps = grasps[np.argsort(og.grasp_cost[grasps], kind="stable")]
        queues.append([(int(g), column) for g in grasps[:size]])
    for grasp in dict.fromkeys(g for g, _ in plan):
        queues.append([(grasp, int(c)) for c in np.flatnonzero(open_entries[grasp])[:size]])
    chosen: dict[tuple[int, int], None] = {}
    depth = 0
    while len(chosen) < size and any(depth < len(q) for q in queues):
        for queue in queues:
            if depth < len(queue) and len(chosen) < size:
                chosen.setdefault(queue[depth])
        depth += 1
    return np.array(list(chosen), dtype=np.int64).reshape(-1, 2)


def _check_entries(
    og: _ObjectGraph, entries: np.ndarray, components: Components, stats: _Stats, size: int
) -> None:
    """Run the feasibility test on (B <= size, 2) entries as one call of exactly `size` hands (padding
    repeats the first), so the jitted test compiles once."""
    start = time.perf_counter()
    grasps, columns = entries[:, 0], entries[:, 1]
    padded = np.tile(og.column_poses[columns[0]] @ og.obj_from_hand[grasps[0]], (size, 1, 1))
    padded[: len(entries)] = og.column_poses[columns] @ og.obj_from_hand[grasps]
    stats.host += time.perf_counter() - start
    feasible, q = _timed(stats, "feasibility", components.feasibility, padded, np.eye(4)[None], og.obstacles)
    feasible = np.asarray(feasible, dtype=bool).reshape(size)[: len(entries)]
    q = np.asarray(q, dtype=np.float32).reshape(size, 6)[: len(entries)]
    og.feasible[grasps, columns] = feasible
    og.q[grasps, columns] = q
    og.known[grasps, columns] = True
    stats.counts["entries_checked"] += len(entries)
    stats.counts["feasibility_calls"] += 1


class _Draw(NamedTuple):
    """One iteration's new rows and columns for one object, sampled and scored (`_draw`)."""

    obj_from_hand: np.ndarray  # (n_g, 4, 4); identity where not valid
    grasp_ok: np.ndarray  # (n_g,) bool
    places: np.ndarray  # (n_t, 4, 4) world_from_obj; the start placement where not valid
    place_ok: np.ndarray  # (n_t,) bool
    grasp_cost: np.ndarray  # (n_g,)
    place_cost: np.ndarray  # (n_t,)
    sampling_s: float
    scoring_s: float


class _Sampled(NamedTuple):
    """One iteration's drawn rows and columns for one object, before scoring (`_sample_draw`)."""

    obj_from_hand: np.ndarray  # (n_g, 4, 4); identity where not valid
    grasp_ok: np.ndarray  # (n_g,) bool
    places: np.ndarray  # (n_t, 4, 4) world_from_obj; the start placement where not valid
    place_ok: np.ndarray  # (n_t,) bool
    score_key: jax.Array
    sampling_s: float


def _sample_draw(og: _ObjectGraph, key: jax.Array, components: Components, config: PlannerConfig) -> _Sampled:
    """Sample one iteration's grasps and temporary places (the first half of `_draw`)."""
    n_g, n_t = config.grasps_per_iteration, config.temporary_places_per_iteration
    grasp_key, place_key, score_key = split_keys(key, 3)
    (obj_from_hand, grasp_ok), sampling_s = _blocked(components.sample_grasps, grasp_key, og.cloud, n_g)
    grasp_ok = np.asarray(grasp_ok, dtype=bool).reshape(n_g)
    obj_from_hand = np.asarray(obj_from_hand, dtype=np.float64).reshape(n_g, 4, 4)
    obj_from_hand = np.where(grasp_ok[:, None, None], obj_from_hand, np.eye(4))
    places, place_ok = np.zeros((0, 4, 4)), np.zeros(0, dtype=bool)
    if n_t:
        (places, place_ok), place_s = _blocked(components.sample_places, place_key, og.cloud, n_t)
        sampling_s += place_s
        place_ok = np.asarray(place_ok, dtype=bool).reshape(n_t)
        places = np.asarray(places, dtype=np.float64).reshape(n_t, 4, 4)
        places = np.where(place_ok[:, None, None], places, og.column_poses[0])
    return _Sampled(obj_from_hand, grasp_ok, places, place_ok, score_key, sampling_s)


def _score_draw(og: _ObjectGraph, sampled: _Sampled, components: Components, config: PlannerConfig) -> _Draw:
    """Score one iteration's sampled grasps and places (one batched call; the second half of `_draw`)."""
    n_g = config.grasps_per_iteration
    # a scorer that says it scores rows independently (`rows_independent`: the same cost bit for bit whatever
    # rows are beside it) gets only the valid rows (ours), padded with identities to the smallest of
    # `score_row_buckets`: the sampler often returns fewer grasps than asked (a mug: 15 % of its rows), and
    # the invalid rows' costs are discarded anyway; other scorers get all n_g rows, as before
    compact = getattr(components.score, "rows_independent", False)
    valid = np.flatnonzero(sampled.grasp_ok) if compact else np.arange(n_g)
    size = next(b for b in score_row_buckets(n_g) if b >= len(valid))
    rows = np.tile(np.eye(4), (size, 1, 1))
    rows[: len(valid)] = sampled.obj_from_hand[valid]
    (row_cost, place_cost), scoring_s = _blocked(
        components.score, sampled.score_key, og.cloud, rows, sampled.places
    )
    grasp_cost = np.zeros(n_g)
    grasp_cost[valid] = np.asarray(row_cost, dtype=np.float64).reshape(size)[: len(valid)]
    return _Draw(
        sampled.obj_from_hand,
        sampled.grasp_ok,
        sampled.places,
        sampled.place_ok,
        grasp_cost,
        place_cost,
        sampled.sampling_s,
        scoring_s,
    )


def _draw(og: _ObjectGraph, key: jax.Array, components: Components, config: PlannerConfig) -> _Draw:
    """Sample and score one iteration's grasps and temporary places (one batched call each). Reads only the
    object's cloud and start placement, so it can run in the pipeline's workers while the host searches."""
    return _score_draw(og, _sample_draw(og, key, components, config), components, config)


def score_row_buckets(n: int) -> tuple[int, ...]:
    """The row counts the scorer is called with for `n` grasps per iteration: n/8, n/4, n/2 (rounded up) and
    n, so an iteration's valid grasps are scored in one of four compiled shapes."""
    return tuple(sorted({max(1, -(-n // d)) for d in (8, 4, 2)} | {n}))


def _grow(
    og: _ObjectGraph, draw: _Draw, components: Components, config: PlannerConfig, stats: _Stats
) -> None:
    """UpdateRegraspGraph: add one iteration's drawn rows and columns with their costs; eager mode also
    checks every new entry, lazy mode leaves them to `_resolve`."""
    n_g, n_t = config.grasps_per_iteration, config.temporary_places_per_iteration
    stats.parts["sampling"] += draw.sampling_s
    stats.parts["scoring"] += draw.scoring_s
    stats.accelerator += draw.sampling_s + draw.scoring_s
    start = time.perf_counter()
    r0, r1 = og.rows_used, og.rows_used + n_g
    c0, c1 = 1 + og.temporary_used, 1 + og.temporary_used + n_t
    og.obj_from_hand[r0:r1] = draw.obj_from_hand
    og.grasp_valid[r0:r1] = draw.grasp_ok
    stats.counts["grasps_sampled"] += n_g
    stats.counts["grasps_valid"] += int(draw.grasp_ok.sum())
    if n_t:
        og.column_poses[c0:c1] = draw.places
        og.column_valid[c0:c1] = draw.place_ok
        stats.counts["places_sampled"] += n_t
        stats.counts["places_valid"] += int(draw.place_ok.sum())
    og.grasp_cost[r0:r1] = np.where(draw.grasp_ok, _check_costs(draw.grasp_cost, n_g, "grasp"), 0.0)
    if n_t:
        og.place_cost[c0:c1] = np.where(
            og.column_valid[c0:c1], _check_costs(draw.place_cost, n_t, "place"), 0.0
        )
    og.rows_used, og.temporary_used = r1, og.temporary_used + n_t
    sampled_columns = og.column_valid.copy()
    sampled_columns[1 + og.temporary_used : 1 + og.n_temporary] = False
    og.candidate[: og.rows_used] = og.grasp_valid[: og.rows_used, None] & sampled_columns[None, :]
    stats.host += time.perf_counter() - start
    if config.feasibility == "eager":
        _check_new_entries(og, r0, r1, c0, c1, components, stats)


def _check_new_entries(
    og: _ObjectGraph, r0: int, r1: int, c0: int, c1: int, components: Components, stats: _Stats
) -> None:
    """Eager mode: (a) the new rows against every column (unsampled columns hold the start pose and are
    masked), (b) the older rows against the new columns: two static-shape product calls."""
    feasible, q = _timed(
        stats, "feasibility", components.feasibility, og.obj_from_hand[r0:r1], og.column_poses, og.obstacles
    )
    og.feasible[r0:r1] = np.asarray(feasible, dtype=bool) & og.candidate[r0:r1]
    og.q[r0:r1] = np.asarray(q, dtype=np.float32)
    og.known[r0:r1] = True
    stats.counts["entries_checked"] += int(og.candidate[r0:r1].sum())
    stats.counts["feasibility_calls"] += 1
    if c1 > c0 and r0 > 0:
        feasible, q = _timed(
            stats,
            "feasibility",
            components.feasibility,
            og.obj_from_hand,
            og.column_poses[c0:c1],
            og.obstacles,
        )
        og.feasible[:r0, c0:c1] = np.asarray(feasible, dtype=bool)[:r0] & og.candidate[:r0, c0:c1]
        og.q[:r0, c0:c1] = np.asarray(q, dtype=np.float32)[:r0]
        og.known[:r0, c0:c1] = True
        stats.counts["entries_checked"] += int(og.candidate[:r0, c0:c1].sum())
        stats.counts["feasibility_calls"] += 1


def _check_costs(values: Any, n: int, what: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64).reshape(n)
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ValueError(f"the scorer returned {what} costs that are not finite and >= 0")
    return values


def _motion_plan(
    og: _ObjectGraph, components: Components, config: PlannerConfig, stats: _Stats
) -> tuple[search.SearchResult, list[np.ndarray]] | None:
    """Motion-plan every segment of the object's plan in order; forbid failures and re-search.

    Returns (plan, per-step paths) or None when the object has no plan whose segments all have motions.
    """
    result = og.result
    assert result is not None
    if not config.motion_planning or components.plan_motion is None:
        return result, [np.zeros((0, 6)) for _ in result.cells]
    solved: dict[search.Segment, np.ndarray] = {}
    failures = 0
    while result.found:
        paths: list[np.ndarray] = []
        failed = None
        for segment in search.plan_segments(result.cells):
            if segment not in solved:
                (ga, ca), (gb, cb) = segment
                q_from = components.q_start if segment[0] == search.START_CELL else og.q[ga, ca]
                carrying = segment[0] != search.START_CELL and ga == gb  # pick -> place with the same grasp
                held = None
                if carrying:
                    hand_from_obj = np_invert(og.obj_from_hand[ga])
                    held = np_apply(hand_from_obj, og.cloud.points.astype(np.float64)).astype(np.float32)
                start = time.perf_counter()
                motion = components.plan_motion(
                    np.asarray(q_from, np.float64), np.asarray(og.q[gb, cb], np.float64), og.obstacles, held
                )
                stats.motion += time.perf_counter() - start
                stats.counts["motion_queries"] += 1
                if not motion.found:
                    failed = segment
                    break
                solved[segment] = np.asarray(motion.path, dtype=np.float64).reshape(-1, 6)
            paths.append(solved[segment])
        if failed is None:
            return result, paths
        og.forbidden.add(failed)
        stats.counts["forbidden_segments"] += 1
        failures += 1
        if failures > config.max_motion_failures:
            return None
        result = _resolve(og, components, config, stats)
    return None
