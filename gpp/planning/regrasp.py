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
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal, NamedTuple, Protocol

import jax
import numpy as np

from gpp.errors import GppError
from gpp.planning import astar as search
from gpp.transforms import np_apply, np_invert

PlacementKind = Literal["start", "temporary", "goal"]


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

    def __post_init__(self) -> None:
        for name in ("iterations", "grasps_per_iteration", "max_depth"):
            if getattr(self, name) < 1:
                raise GppError(f"PlannerConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.temporary_places_per_iteration < 0:
            raise GppError("PlannerConfig.temporary_places_per_iteration must be >= 0")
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

    accelerator_time_s: time in the batched sampling, scoring and feasibility calls (blocked until ready).
    host_time_s: A* and bookkeeping. motion_time_s: motion planning. iterations: per planned object.
    """

    iterations: tuple[int, ...] = ()
    grasps_sampled: int = 0
    grasps_valid: int = 0
    places_sampled: int = 0
    places_valid: int = 0
    feasible_entries: int = 0
    expanded: int = 0
    searches: int = 0
    motion_queries: int = 0
    forbidden_segments: int = 0
    accelerator_time_s: float = 0.0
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

    Columns: [start, T_max temporary, goals]; rows: G_max grasps. Unsampled/invalid rows and columns stay
    infeasible, so the padded graph is exactly the graph of the samples drawn so far.
    """

    object_index: int
    cloud: ObjectFrameCloud
    obstacles: np.ndarray
    goal_indices: list[int]
    obj_from_hand: np.ndarray  # (G_max, 4, 4)
    grasp_valid: np.ndarray  # (G_max,) bool
    column_poses: np.ndarray  # (C, 4, 4) world_from_obj
    column_valid: np.ndarray  # (C,) bool
    feasible: np.ndarray  # (G_max, C) bool
    q: np.ndarray  # (G_max, C, 6) float32
    grasp_cost: np.ndarray  # (G_max,)
    place_cost: np.ndarray  # (C,)
    goal_cost: np.ndarray  # (K,) weighted task cost
    n_temporary: int  # T_max
    rows_used: int = 0
    temporary_used: int = 0
    iterations: int = 0
    forbidden: set = dataclasses.field(default_factory=set)
    result: search.SearchResult | None = None
    done: bool = False

    def graph(self) -> search.RegraspGraph:
        """The graph of the rows sampled so far (a prefix of the padded rows: row indices are unchanged)."""
        rows = slice(0, self.rows_used)
        return search.RegraspGraph(
            feasible=self.feasible[rows],
            grasp_cost=self.grasp_cost[rows],
            place_cost=self.place_cost,
            goal_cost=self.goal_cost,
            step_cost=0.0,  # replaced by the caller
            n_temporary=self.n_temporary,
        )

    def placement_kind(self, column: int) -> PlacementKind:
        if column == 0:
            return "start"
        return "temporary" if column <= self.n_temporary else "goal"


class _Timer:
    def __init__(self) -> None:
        self.accelerator = 0.0
        self.host = 0.0
        self.motion = 0.0


def _timed(timer: _Timer, field: str, fn: Callable, *args: Any) -> Any:
    start = time.perf_counter()
    out = fn(*args)
    out = jax.block_until_ready(out)
    setattr(timer, field, getattr(timer, field) + time.perf_counter() - start)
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
    objects: Sequence[ObjectToPlan], index: int, obstacles: np.ndarray, exclude: bool
) -> np.ndarray:
    parts = [np.asarray(obstacles, dtype=np.float32).reshape(-1, 3)]
    parts += [o.cloud for i, o in enumerate(objects) if not (exclude and i == index)]
    return np.concatenate(parts, axis=0)


# -------------------------------------------------------------------------------------------- planner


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
    timer = _Timer()
    weights = components.weights
    goal_list = _as_goals(goals)
    if isinstance(key, int):
        key = jax.random.key(key)
    if not objects:
        return _no_plan("no objects to plan for", PlanDiagnostics(total_time_s=time.perf_counter() - wall))
    bad = sorted({g.object_index for g in goal_list if not 0 <= g.object_index < len(objects)})
    if bad:
        raise GppError(f"goal object indices {bad} out of range for {len(objects)} objects")
    planned = sorted({g.object_index for g in goal_list})
    if not planned:
        return _no_plan("no goals", PlanDiagnostics(total_time_s=time.perf_counter() - wall))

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
                obstacles=_obstacles_for(objects, index, obstacles, config.exclude_moved_object),
                goal_indices=goal_indices,
                obj_from_hand=np.tile(np.eye(4), (g_max, 1, 1)),
                grasp_valid=np.zeros(g_max, dtype=bool),
                column_poses=column_poses,
                column_valid=column_valid,
                feasible=np.zeros((g_max, n_columns), dtype=bool),
                q=np.zeros((g_max, n_columns, 6), dtype=np.float32),
                grasp_cost=np.zeros(g_max),
                place_cost=np.zeros(n_columns),
                goal_cost=weights.task * np.array([goal_list[j].cost for j in goal_indices]),
                n_temporary=t_max,
            )
        )

    counts = dict(grasps_sampled=0, grasps_valid=0, places_sampled=0, places_valid=0, expanded=0, searches=0)
    for iteration in range(n_iter):
        key, iteration_key = jax.random.split(key)
        active = [og for og in graphs if not og.done]
        if not active:
            break
        object_keys = jax.random.split(iteration_key, len(graphs))
        for og, object_key in zip(graphs, object_keys, strict=True):
            if og.done:
                continue
            _grow(og, object_key, components, n_g, n_t, timer, counts)
            og.iterations = iteration + 1
            start = time.perf_counter()
            graph = dataclasses.replace(og.graph(), step_cost=weights.step)
            result = _search(graph, og.forbidden, weights, config)
            counts["expanded"] += result.expanded
            counts["searches"] += 1
            og.result = result
            if result.found and (
                weights.first_plan
                or (
                    config.early_stop
                    and result.cost <= graph.lower_bound(og.grasp_valid[: og.rows_used]) + 1e-9
                )
            ):
                og.done = True
            timer.host += time.perf_counter() - start
        if progress is not None:
            progress(iteration + 1, n_iter)

    # Best plan first; motion-plan it, forbidding failed segments and re-searching (Section IV-B).
    motion_stats = dict(queries=0, forbidden=0)
    reason = "no regrasp plan within the iteration budget"
    order = sorted(
        (og for og in graphs if og.result is not None and og.result.found), key=lambda og: og.result.cost
    )
    chosen: tuple[_ObjectGraph, search.SearchResult, list[np.ndarray]] | None = None
    if not order:
        if counts["grasps_valid"] == 0:
            reason = "no regrasp plan: no valid grasp could be sampled"
        elif not any(og.feasible[:, 0].any() for og in graphs):
            reason = "no regrasp plan: no grasp is reachable and collision-free at the start placement"
        elif not any(og.feasible[:, 1 + og.n_temporary :].any() for og in graphs):
            reason = "no regrasp plan: no grasp is reachable and collision-free at any goal placement"
    for og in order:
        outcome = _motion_plan(og, components, config, weights, timer, motion_stats, counts)
        if outcome is not None:
            chosen = (og, *outcome)
            break
        reason = "no motion plan for any regrasp plan found"

    diagnostics = PlanDiagnostics(
        iterations=tuple(og.iterations for og in graphs),
        grasps_sampled=counts["grasps_sampled"],
        grasps_valid=counts["grasps_valid"],
        places_sampled=counts["places_sampled"],
        places_valid=counts["places_valid"],
        feasible_entries=int(sum(og.feasible.sum() for og in graphs)),
        expanded=counts["expanded"],
        searches=counts["searches"],
        motion_queries=motion_stats["queries"],
        forbidden_segments=motion_stats["forbidden"],
        accelerator_time_s=timer.accelerator,
        host_time_s=timer.host,
        motion_time_s=timer.motion,
        total_time_s=time.perf_counter() - wall,
    )
    if chosen is None:
        return _no_plan(reason, diagnostics)
    og, result, paths = chosen
    graph = dataclasses.replace(og.graph(), step_cost=weights.step)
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
        cost_terms=cost_terms(graph, result.cells),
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


def _search(
    graph: search.RegraspGraph, forbidden: set, weights: CostWeights, config: PlannerConfig
) -> search.SearchResult:
    if weights.first_plan:
        return search.first_plan(graph, forbidden, config.max_depth)
    return search.astar(graph, forbidden, config.heuristic, config.max_depth)  # type: ignore[arg-type]


def _grow(
    og: _ObjectGraph,
    key: jax.Array,
    components: Components,
    n_g: int,
    n_t: int,
    timer: _Timer,
    counts: dict[str, int],
) -> None:
    """UpdateRegraspGraph: sample, score and check feasibility of one iteration's new rows and columns."""
    grasp_key, place_key, score_key = jax.random.split(key, 3)
    obj_from_hand, grasp_ok = _timed(timer, "accelerator", components.sample_grasps, grasp_key, og.cloud, n_g)
    start = time.perf_counter()
    obj_from_hand = np.asarray(obj_from_hand, dtype=np.float64).reshape(n_g, 4, 4)
    grasp_ok = np.asarray(grasp_ok, dtype=bool).reshape(n_g)
    r0, r1 = og.rows_used, og.rows_used + n_g
    c0, c1 = 1 + og.temporary_used, 1 + og.temporary_used + n_t
    og.obj_from_hand[r0:r1] = np.where(grasp_ok[:, None, None], obj_from_hand, np.eye(4))
    og.grasp_valid[r0:r1] = grasp_ok
    counts["grasps_sampled"] += n_g
    counts["grasps_valid"] += int(grasp_ok.sum())
    timer.host += time.perf_counter() - start
    if n_t:
        places, place_ok = _timed(timer, "accelerator", components.sample_places, place_key, og.cloud, n_t)
        places = np.asarray(places, dtype=np.float64).reshape(n_t, 4, 4)
        place_ok = np.asarray(place_ok, dtype=bool).reshape(n_t)
        og.column_poses[c0:c1] = np.where(place_ok[:, None, None], places, og.column_poses[0])
        og.column_valid[c0:c1] = place_ok
        counts["places_sampled"] += n_t
        counts["places_valid"] += int(place_ok.sum())
    grasp_cost, place_cost = _timed(
        timer,
        "accelerator",
        components.score,
        score_key,
        og.cloud,
        og.obj_from_hand[r0:r1],
        og.column_poses[c0:c1],
    )
    start = time.perf_counter()
    og.grasp_cost[r0:r1] = np.where(grasp_ok, _check_costs(grasp_cost, n_g, "grasp"), 0.0)
    if n_t:
        og.place_cost[c0:c1] = np.where(og.column_valid[c0:c1], _check_costs(place_cost, n_t, "place"), 0.0)
    timer.host += time.perf_counter() - start
    # (a) the new rows against every column (unsampled columns hold the start pose and are masked), and
    # (b) every row against the new columns (rows not yet sampled are masked): two static-shape calls.
    feasible_rows, q_rows = _timed(
        timer, "accelerator", components.feasibility, og.obj_from_hand[r0:r1], og.column_poses, og.obstacles
    )
    start = time.perf_counter()
    feasible_rows = np.asarray(feasible_rows, dtype=bool) & grasp_ok[:, None] & og.column_valid[None, :]
    og.feasible[r0:r1] = feasible_rows
    og.q[r0:r1] = np.asarray(q_rows, dtype=np.float32)
    timer.host += time.perf_counter() - start
    if n_t and r0 > 0:
        feasible_cols, q_cols = _timed(
            timer,
            "accelerator",
            components.feasibility,
            og.obj_from_hand,
            og.column_poses[c0:c1],
            og.obstacles,
        )
        start = time.perf_counter()
        older = np.zeros(len(og.grasp_valid), dtype=bool)
        older[:r0] = og.grasp_valid[:r0]
        mask = np.asarray(feasible_cols, dtype=bool) & older[:, None] & og.column_valid[None, c0:c1]
        og.feasible[:r0, c0:c1] = mask[:r0]
        og.q[:r0, c0:c1] = np.asarray(q_cols, dtype=np.float32)[:r0]
        timer.host += time.perf_counter() - start
    og.rows_used, og.temporary_used = r1, og.temporary_used + n_t


def _check_costs(values: Any, n: int, what: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64).reshape(n)
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ValueError(f"the scorer returned {what} costs that are not finite and >= 0")
    return values


def _motion_plan(
    og: _ObjectGraph,
    components: Components,
    config: PlannerConfig,
    weights: CostWeights,
    timer: _Timer,
    stats: dict[str, int],
    counts: dict[str, int],
) -> tuple[search.SearchResult, list[np.ndarray]] | None:
    """Motion-plan every segment of the object's plan in order; forbid failures and re-search.

    Returns (plan, per-step paths) or None when the object has no plan whose segments all have motions.
    """
    result = og.result
    assert result is not None
    if not config.motion_planning or components.plan_motion is None:
        return result, [np.zeros((0, 6)) for _ in result.cells]
    graph = dataclasses.replace(og.graph(), step_cost=weights.step)
    table = None if weights.first_plan else search.heuristic_table(graph, config.heuristic, config.max_depth)
    solved: dict[search.Segment, np.ndarray] = {}
    failures = 0
    while result.found:
        paths: list[np.ndarray] = []
        failed = None
        for segment in search.plan_segments(result.cells):
            if segment not in solved:
                (ga, ca), (gb, cb) = segment
                q_from = components.q_start if segment[0] == search.START_CELL else og.q[ga, ca]
                q_to = og.q[gb, cb]
                carrying = segment[0] != search.START_CELL and ga == gb  # pick -> place with the same grasp
                held = None
                if carrying:
                    hand_from_obj = np_invert(og.obj_from_hand[ga])
                    held = np_apply(hand_from_obj, og.cloud.points.astype(np.float64)).astype(np.float32)
                start = time.perf_counter()
                motion = components.plan_motion(
                    np.asarray(q_from, np.float64), np.asarray(q_to, np.float64), og.obstacles, held
                )
                timer.motion += time.perf_counter() - start
                stats["queries"] += 1
                if not motion.found:
                    failed = segment
                    break
                solved[segment] = np.asarray(motion.path, dtype=np.float64).reshape(-1, 6)
            paths.append(solved[segment])
        if failed is None:
            return result, paths
        og.forbidden.add(failed)
        stats["forbidden"] += 1
        failures += 1
        if failures > config.max_motion_failures:
            return None
        start = time.perf_counter()
        if weights.first_plan:
            result = search.first_plan(graph, og.forbidden, config.max_depth)
        else:
            result = search.astar(graph, og.forbidden, table, config.max_depth)
        counts["expanded"] += result.expanded
        counts["searches"] += 1
        timer.host += time.perf_counter() - start
    return None
