"""Joint-space motion planning for the UR5 between two configurations (the paper's 3-level planner).

First the straight joint-space line (checked densely), then OMPL RRTConnect, then RRT* (the paper uses
linear, Trajopt, RRT*). Every state and motion check goes through the batched JAX collision kernel: a
motion is interpolated on the host and checked in chunks of `segment_batch` states per call, so OMPL pays
one dispatch per chunk, not per state. No path within the budget is a normal result,
`MotionPlan(found=False, reason="no motion plan")`.

The budget is deterministic: each planner stops after a number of planner iterations (evaluations of
OMPL's termination condition, which the planners test once per iteration), not after a number of seconds,
the found path is shortcut greedily within a number of motion checks, and OMPL's seed generator is reset
from `MotionConfig.seed` at every query, so the same query with the same seed gives the same path on an
idle or a loaded machine. A wall-clock cap (`time_cap`) remains only as a safety net.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax.numpy as jnp
import numpy as np

from gpp.robot.collision import (
    ARM_CAPSULES,
    DEFAULT_COLLISION,
    GRIPPER_BOXES,
    CollisionConfig,
    _collision_free_flat,
)
from gpp.robot.kinematics import FLANGE_FROM_HAND, JOINT_LOWER, JOINT_UPPER, UR5_A, UR5_D

NO_MOTION_PLAN = "no motion plan"


@dataclasses.dataclass(frozen=True)
class MotionConfig:
    """Settings of `plan_motion`."""

    resolution: float = 0.05  # rad, largest joint step between two checked states of a motion
    sweep_step: float = 0.006  # m, largest displacement of any arm/gripper/held point between checked states
    swept_clearance: bool = False  # grow point clearances to cover motions between states (StateChecker)
    # Budgets in planner iterations (evaluations of OMPL's termination condition), deterministic. In the
    # benchmark scene solved RRTConnect queries needed a median of 25 iterations, 42 of 43 at most 163.
    rrt_connect_iterations: int = 400  # RRTConnect
    rrt_star_iterations: int = 100  # RRT* (runs only if RRTConnect found nothing; it rarely helps)
    shortcut_checks: int = 30  # motion checks of the greedy shortcutting of a found path (0: off)
    time_cap: float = 30.0  # s, safety net per planner call; the iteration budgets normally end it first
    segment_batch: int = 32  # states per collision-kernel call when checking a motion
    planner_range: float = 1.0  # rad, longest tree edge of RRTConnect / RRT* (OMPL's default is ~6 here)
    joint_velocity: tuple[float, ...] = (math.pi,) * 6  # rad/s, UR5 datasheet (180 deg/s every joint)
    seed: int = 0  # OMPL's seed, set again at every query (same query + same seed -> same path)

    def __post_init__(self) -> None:
        for name in ("rrt_connect_iterations", "rrt_star_iterations", "shortcut_checks"):
            if getattr(self, name) < 0:
                raise ValueError(f"MotionConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not self.time_cap > 0:
            raise ValueError(f"MotionConfig.time_cap must be > 0 s, got {self.time_cap}")
        if self.seed < 0:
            raise ValueError(f"MotionConfig.seed must be >= 0, got {self.seed}")


@dataclasses.dataclass(frozen=True)
class MotionPlan:
    """A joint-space path and its timing.

    waypoints: (K, 6) [rad], start first, goal last (K = 0 when not found); times: (K,) [s] at which the
    trajectory passes each waypoint (linear joint interpolation, every segment as fast as the slowest joint
    allows under the velocity limits). method: "straight", "rrt_connect" or "rrt_star" ("" when not found).
    iterations: budget spent per stage ({"rrt_connect": n, "rrt_star": n} planner iterations,
    "shortcut": motion checks).
    hit_time_cap: a stage was stopped by the wall-clock safety net (the result then depends on the load).
    """

    found: bool
    reason: str
    method: str
    waypoints: np.ndarray
    times: np.ndarray
    planning_time: float
    iterations: dict[str, int] = dataclasses.field(default_factory=dict)
    hit_time_cap: bool = False

    @property
    def duration(self) -> float:
        """Seconds from start to goal (0 when not found)."""
        return float(self.times[-1]) if len(self.times) else 0.0

    def sample(self, t: float | np.ndarray) -> np.ndarray:
        """Configuration(s) at time(s) t [s] -> (..., 6) [rad], clamped to [0, duration]."""
        if not self.found:
            raise ValueError("a motion plan that was not found has no trajectory")
        t = np.clip(np.asarray(t, np.float64), 0.0, self.duration)
        return np.stack([np.interp(t, self.times, self.waypoints[:, j]) for j in range(6)], axis=-1)

    def dense(self, dt: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
        """The trajectory sampled every dt seconds: (times (T,), q (T, 6))."""
        times = np.append(np.arange(0.0, self.duration, dt), self.duration)
        return times, self.sample(times)


def time_parametrise(waypoints: np.ndarray, joint_velocity: tuple[float, ...] | np.ndarray) -> np.ndarray:
    """(K, 6) waypoints [rad] -> (K,) times [s]: each segment takes max_j |dq_j| / v_j."""
    waypoints = np.asarray(waypoints, np.float64)
    if len(waypoints) == 0:
        return np.zeros(0)
    velocity = np.asarray(joint_velocity, np.float64)
    if velocity.shape != (6,) or np.any(velocity <= 0):
        raise ValueError(f"joint_velocity must be 6 positive numbers [rad/s], got {velocity}")
    durations = np.max(np.abs(np.diff(waypoints, axis=0)) / velocity, axis=1)
    return np.concatenate([[0.0], np.cumsum(durations)])


def interpolate(
    q_from: np.ndarray,
    q_to: np.ndarray,
    resolution: float,
    sweep_radii: np.ndarray | None = None,
    sweep_step: float = math.inf,
) -> np.ndarray:
    """States along the straight joint line, excluding q_from, including q_to: (n, 6).

    Steps are at most `resolution` rad on every joint and, given `sweep_radii` (6,) [m] (how far any
    geometry can be from each joint axis), move no point of the robot more than `sweep_step` metres.
    """
    q_from, q_to = np.asarray(q_from, np.float64), np.asarray(q_to, np.float64)
    delta = np.abs(q_to - q_from)
    n = np.max(delta) / resolution
    if sweep_radii is not None:
        n = max(n, float(delta @ sweep_radii) / sweep_step)
    n = max(1, int(math.ceil(n)))
    t = np.arange(1, n + 1)[:, None] / n
    return q_from + t * (q_to - q_from)


def motion_samples(
    q_from: np.ndarray,
    q_to: np.ndarray,
    resolution: float,
    sweep_radii: np.ndarray,
    sweep_step: float,
    min_step: float = 0.0005,
) -> tuple[np.ndarray, np.ndarray]:
    """States to check on the straight motion q_from -> q_to and the clearance each needs: ((n,6), (n,) m).

    With L = sum_j |dq_j| R_j (a bound on how far any robot point travels), states are spaced at most
    `sweep_step` apart in that measure, refined geometrically towards both ends down to `min_step`. A state
    whose neighbours are g1 and g2 away is checked with clearances grown by max(g1, g2) / 2: every
    configuration of the motion is within that distance of a checked state, so the motion is
    collision-free in continuous time, except within min_step / 2 (0.25 mm of robot travel) of either end,
    which the plain checks of the end states cover (contacts at the ends, e.g. fingers on the table, stay
    allowed). q_from is not returned (it was checked as a state); q_to is, with no growth.
    """
    q_from, q_to = np.asarray(q_from, np.float64), np.asarray(q_to, np.float64)
    delta = np.abs(q_to - q_from)
    length = float(delta @ sweep_radii)
    n = max(1, int(math.ceil(max(np.max(delta) / resolution, length / sweep_step))))
    u = np.arange(n + 1) / n
    refine = []
    step = 1.0 / n
    while step * length > min_step and step > 1e-9:
        step /= 2.0
        refine += [step, 1.0 - step]
    u = np.unique(np.clip(np.concatenate([u, refine]), 0.0, 1.0))
    gaps = np.diff(u)
    inflation = 0.5 * length * np.maximum(np.append(gaps, 0.0), np.insert(gaps, 0, 0.0))
    inflation[-1] = 0.0  # q_to itself: the plain state check (as q_from had)
    states = q_from + u[:, None] * (q_to - q_from)
    return states[1:], inflation[1:]


def sweep_radii(attached_hand: np.ndarray | None = None) -> np.ndarray:
    """(6,) [m]: for each joint, a bound on the distance from its axis to any geometry it moves.

    Joint j's axis passes through DH frame j-1's origin; a point attached to frame m >= j is at most
    sum_{k=j..m} |t_k| + |p_m| from it (t_k the DH translations, p_m the point in frame m, plus the capsule
    radius). A joint step dq then moves no point more than sum_j |dq_j| R_j (arc length).
    """
    link = np.hypot(np.asarray(UR5_D), np.asarray(UR5_A))  # |t_k|, k = 1..6 (index 0..5)
    points: list[tuple[int, float]] = [
        (c.frame, max(np.linalg.norm(c.start), np.linalg.norm(c.end)) + c.radius) for c in ARM_CAPSULES
    ]
    corners = GRIPPER_BOXES.reshape(-1, 3)
    hand_points = [corners] if attached_hand is None else [corners, np.asarray(attached_hand).reshape(-1, 3)]
    flange_points = np.concatenate(hand_points) @ FLANGE_FROM_HAND[:3, :3].T + FLANGE_FROM_HAND[:3, 3]
    points.append((6, float(np.max(np.linalg.norm(flange_points, axis=1)))))
    radii = np.zeros(6)
    for j in range(1, 7):  # joint j
        radii[j - 1] = max(
            (float(np.sum(link[j - 1 : m])) + extent for m, extent in points if m >= j), default=0.0
        )
    return radii


def _spread_order(n: int) -> np.ndarray:
    """Permutation of range(n) by the base-2 radical inverse (0, 1/2, 1/4, 3/4, ...) of the index."""
    index = np.arange(n)
    key, scale = np.zeros(n), 0.5
    while np.any(index):
        key += scale * (index & 1)
        index >>= 1
        scale /= 2
    return np.argsort(key, kind="stable")


class StateChecker:
    """Host-side wrapper of the batched collision kernel for one scene (obstacles, optional held object).

    `check(states (n,6))` runs the kernel on fixed-size chunks (one compile for single states, one for
    chunks of `batch`), so OMPL callbacks cost one dispatch per chunk. Motions are checked at the states
    of `motion_samples`: no robot point moves more than `sweep_step` (6 mm) between two of them, so between
    checked states a clearance shrinks by at most half of that. Self-collision clearances are grown to
    cover it (links never touch in continuous time); clearances to obstacle points are grown only with
    `swept_clearance=True` (then the full point margin holds everywhere, but configurations within a few
    mm of a cloud can get trapped); by default the 5 mm point margin absorbs the <= 3 mm, so the robot
    never touches an obstacle point. The table and box are checked at the states only (contacts there
    are grasps and places).
    """

    def __init__(
        self,
        obstacles: np.ndarray,
        config: CollisionConfig = DEFAULT_COLLISION,
        attached_hand: np.ndarray | None = None,
        batch: int = MotionConfig.segment_batch,
        resolution: float = MotionConfig.resolution,
        sweep_step: float = MotionConfig.sweep_step,
        swept_clearance: bool = MotionConfig.swept_clearance,
    ) -> None:
        self.obstacles = jnp.asarray(obstacles, jnp.float32)
        self.batch = int(batch)
        self.resolution, self.sweep_step = float(resolution), float(sweep_step)
        self.swept_clearance = bool(swept_clearance)
        self.attached = attached_hand
        self.lower, self.upper = np.asarray(JOINT_LOWER), np.asarray(JOINT_UPPER)
        self.config = config
        self.calls = 0
        self.states_checked = 0

    @property
    def attached(self) -> jnp.ndarray | None:
        """(M, 3) held-object points in the hand frame [m], or None. Setting it (same M: no recompile)
        also updates the sweep radii the motion checks use."""
        return self._attached

    @attached.setter
    def attached(self, attached_hand: np.ndarray | None) -> None:
        self._attached = None if attached_hand is None else jnp.asarray(attached_hand, jnp.float32)
        self.radii = sweep_radii(None if attached_hand is None else np.asarray(attached_hand))

    def _run(self, states: np.ndarray, inflation: np.ndarray | None, size: int, stop: bool) -> np.ndarray:
        states = np.asarray(states, np.float32).reshape(-1, 6)
        inflation = (
            np.zeros(len(states), np.float32) if inflation is None else np.asarray(inflation, np.float32)
        )
        # Links move relative to each other by at most twice the sweep bound; obstacle clearances grow
        # only in swept_clearance mode (otherwise the 5 mm point margin absorbs the <= 3 mm in between).
        self_inflation = 2.0 * inflation
        point_inflation = inflation if self.swept_clearance else np.zeros_like(inflation)
        out = np.zeros(len(states), bool)
        in_limits = np.all((states >= self.lower) & (states <= self.upper), axis=1)
        for start in range(0, len(states), size):
            chunk = states[start : start + size]
            extra, extra_self = point_inflation[start : start + size], self_inflation[start : start + size]
            pad = size - len(chunk)
            chunk = np.concatenate([chunk, np.repeat(chunk[:1], pad, axis=0)], axis=0)
            extra = np.concatenate([extra, np.repeat(extra[:1], pad)])
            extra_self = np.concatenate([extra_self, np.repeat(extra_self[:1], pad)])
            # The jitted kernel directly: the public wrapper's eager reshapes cost more than the check.
            result = np.asarray(
                _collision_free_flat(
                    chunk, extra, extra_self, self.obstacles, self.attached, self.config, size
                )
            )
            n = size - pad
            self.calls += 1
            self.states_checked += n
            out[start : start + n] = result[:n] & in_limits[start : start + n]
            if stop and not np.all(out[start : start + n]):
                break
        return out

    def warm_up(self) -> None:
        """Compile the single-state and the motion kernels now (a few seconds on CPU), not mid-planning."""
        q = np.zeros((1, 6))
        self._run(q, None, 1, False)
        self._run(np.repeat(q, self.batch, axis=0), None, self.batch, False)
        self.calls, self.states_checked = 0, 0

    def check(self, states: np.ndarray, stop_at_first_invalid: bool = True) -> np.ndarray:
        """(n, 6) [rad] -> (n,) bool: inside the joint limits and collision-free (plain clearances)."""
        states = np.asarray(states).reshape(-1, 6)
        return self._run(states, None, 1 if len(states) == 1 else self.batch, stop_at_first_invalid)

    def state_valid(self, q: np.ndarray) -> bool:
        return bool(self.check(np.asarray(q)[None])[0])

    def motion_states(self, q_from: np.ndarray, q_to: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The states `motion_valid` checks between two configurations and their clearance growth [m]."""
        return motion_samples(q_from, q_to, self.resolution, self.radii, self.sweep_step)

    def motion_valid(self, q_from: np.ndarray, q_to: np.ndarray) -> bool:
        """True iff the straight joint motion is collision-free throughout (see `motion_samples`)."""
        states, inflation = self.motion_states(q_from, q_to)
        # Check in radical-inverse order: the first chunk already spans the whole motion, so a motion
        # that collides anywhere is usually rejected after one kernel call.
        order = _spread_order(len(states))
        return bool(np.all(self._run(states[order], inflation[order], self.batch, True)))


class IterationBudget:
    """OMPL termination condition (a callable for `ob.PlannerTerminationCondition`): True after
    `iterations` evaluations (the planners evaluate it once per iteration), or, as a safety net only, once
    `time_cap` seconds have passed (`hit_time_cap` then records it)."""

    def __init__(self, iterations: int, time_cap: float) -> None:
        self.iterations = int(iterations)
        self.deadline = time.perf_counter() + float(time_cap)
        self.used = 0
        self.hit_time_cap = False

    def __call__(self) -> bool:
        if self.used >= self.iterations:
            return True
        self.used += 1
        if time.perf_counter() > self.deadline:
            self.hit_time_cap = True
            return True
        return False


def shortcut_path(waypoints: np.ndarray, motion_valid, max_checks: int) -> tuple[np.ndarray, int]:
    """Greedy shortcutting: from each kept waypoint jump to the farthest later one that a straight motion
    reaches (`motion_valid(q_a, q_b)`), trying the farthest first, within `max_checks` motion checks.

    (K, 6) -> ((K', 6) a subsequence with the same ends, checks used). Deterministic (no random choices),
    and the cost is bounded by the budget: OMPL's own simplifier spends ~200 motion checks (2-4 s on this
    CPU) even when told to stop after its first steps. The first waypoint's jump to the last is not tried
    (the straight start-goal motion was checked before the planners ran).
    """
    waypoints = np.asarray(waypoints, np.float64)
    kept, i, checks, last = [0], 0, 0, len(waypoints) - 1
    while i < last:
        jump = i + 1
        for j in range(last - 1 if i == 0 else last, i + 1, -1):
            if checks >= max_checks:
                break
            checks += 1
            if motion_valid(waypoints[i], waypoints[j]):
                jump = j
                break
        kept.append(jump)
        i = jump
    return waypoints[kept], checks


def seed_ompl(seed: int) -> None:
    """Reset OMPL's seed generator: every RNG OMPL creates afterwards (the planners' samplers, RRT*'s goal
    bias) is seeded from `seed` in creation order. OMPL logs an error when seeds were already
    handed out ("will not lead to deterministic sampling", true only for RNGs that already exist); the
    planners of a query are created after this call, so it is silenced."""
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(seed) + 1)  # OMPL rejects 0
    ou.setLogLevel(ou.LOG_ERROR)


def _ompl_setup(checker: StateChecker, seed: int):
    from ompl import base as ob

    seed_ompl(seed)
    space = ob.RealVectorStateSpace(6)
    bounds = ob.RealVectorBounds(6)
    for j in range(6):
        bounds.setLow(j, float(JOINT_LOWER[j]))
        bounds.setHigh(j, float(JOINT_UPPER[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def to_array(state) -> np.ndarray:
        return np.array([state[j] for j in range(6)])

    class ValidityChecker(ob.StateValidityChecker):
        def isValid(self, state) -> bool:  # noqa: N802 (OMPL's name)
            return checker.state_valid(to_array(state))

    class SegmentValidator(ob.MotionValidator):
        def checkMotion(self, s1, s2, *rest) -> bool:  # noqa: N802 (OMPL's name)
            return checker.motion_valid(to_array(s1), to_array(s2))

    validity, motion = ValidityChecker(si), SegmentValidator(si)
    si.setStateValidityChecker(validity)
    si.setMotionValidator(motion)
    si.setup()
    return space, si, to_array, (validity, motion)


def plan_motion(
    q_start: np.ndarray,
    q_goal: np.ndarray,
    obstacles: np.ndarray,
    config: MotionConfig = MotionConfig(),
    collision: CollisionConfig = DEFAULT_COLLISION,
    attached_hand: np.ndarray | None = None,
    checker: StateChecker | None = None,
) -> MotionPlan:
    """Plan a collision-free joint-space motion from q_start to q_goal (6,) [rad].

    obstacles: (N,3) world [m] (`make_obstacles`); attached_hand: optional (M,3) points of a held object in
    the hand frame (carried along and checked against the obstacles, table and box). Pass a `checker` to
    reuse its compiled kernels across queries in the same scene. Start or goal in collision give
    found=False with a reason naming which; no path within the iteration budgets gives "no motion plan".
    Deterministic: the same query, checker settings and `config.seed` give the same waypoints.
    """
    began = time.perf_counter()
    q_start = np.asarray(q_start, np.float64).reshape(6)
    q_goal = np.asarray(q_goal, np.float64).reshape(6)
    if checker is None:
        checker = StateChecker(
            obstacles,
            collision,
            attached_hand,
            config.segment_batch,
            config.resolution,
            config.sweep_step,
            config.swept_clearance,
        )
    empty = np.zeros((0, 6))

    def result(
        found: bool,
        reason: str,
        method: str,
        waypoints: np.ndarray,
        iterations: dict[str, int] | None = None,
        capped: bool = False,
    ) -> MotionPlan:
        times = time_parametrise(waypoints, config.joint_velocity) if found else np.zeros(0)
        return MotionPlan(
            found,
            reason,
            method,
            waypoints if found else empty,
            times,
            time.perf_counter() - began,
            dict(iterations or {}),
            capped,
        )

    if not checker.state_valid(q_start):
        return result(False, "start configuration in collision or outside the joint limits", "", empty)
    if not checker.state_valid(q_goal):
        return result(False, "goal configuration in collision or outside the joint limits", "", empty)
    if checker.motion_valid(q_start, q_goal):
        return result(True, "", "straight", np.stack([q_start, q_goal]))

    from ompl import base as ob
    from ompl import geometric as og

    space, si, to_array, _keep = _ompl_setup(checker, config.seed)
    iterations: dict[str, int] = {}
    capped = False
    for method, planner_cls, budget in (
        ("rrt_connect", og.RRTConnect, config.rrt_connect_iterations),
        ("rrt_star", og.RRTstar, config.rrt_star_iterations),
    ):
        if budget <= 0:
            continue
        setup = og.SimpleSetup(si)
        start, goal = space.allocState(), space.allocState()
        for j in range(6):
            start[j], goal[j] = float(q_start[j]), float(q_goal[j])
        setup.setStartAndGoalStates(start, goal)
        planner = planner_cls(si)
        planner.setRange(float(config.planner_range))
        setup.setPlanner(planner)
        stop = IterationBudget(budget, config.time_cap)
        setup.solve(ob.PlannerTerminationCondition(stop))
        iterations[method] = stop.used
        capped |= stop.hit_time_cap
        if setup.haveExactSolutionPath():
            path = setup.getSolutionPath()
            waypoints = np.stack([to_array(s) for s in path.getStates()])
            waypoints[0], waypoints[-1] = q_start, q_goal
            if config.shortcut_checks > 0:
                waypoints, iterations["shortcut"] = shortcut_path(
                    waypoints, checker.motion_valid, config.shortcut_checks
                )
            return result(True, "", method, waypoints, iterations, capped)
    del _keep
    return result(False, NO_MOTION_PLAN, "", empty, iterations, capped)
