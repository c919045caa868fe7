"""Joint-space motion planning for the UR5 between two configurations (the paper's 3-level planner).

First the straight joint-space line (checked densely), then OMPL RRTConnect, then RRT* with a time limit
(the paper uses linear, Trajopt, RRT*). Every state and motion check goes through the batched JAX
collision kernel: a motion is interpolated on the host and checked in chunks of `segment_batch` states per
call, so OMPL pays one dispatch per chunk, not per state. No path within the limits is a normal result,
`MotionPlan(found=False, reason="no motion plan")`.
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
    collision_free,
)
from gpp.robot.kinematics import FLANGE_FROM_HAND, JOINT_LOWER, JOINT_UPPER, UR5_A, UR5_D

NO_MOTION_PLAN = "no motion plan"


@dataclasses.dataclass(frozen=True)
class MotionConfig:
    """Settings of `plan_motion`."""

    resolution: float = 0.05  # rad, largest joint step between two checked states of a motion
    sweep_step: float = 0.006  # m, largest displacement of any arm/gripper/held point between checked states
    rrt_connect_time: float = 2.0  # s, time limit of RRTConnect
    rrt_star_time: float = 2.0  # s, time limit of RRT* (runs only if RRTConnect found nothing)
    simplify_time: float = 0.5  # s, OMPL path shortcutting after RRTConnect / RRT* (0: off)
    segment_batch: int = 32  # states per collision-kernel call when checking a motion
    planner_range: float = 1.0  # rad, longest tree edge of RRTConnect / RRT* (OMPL's default is ~6 here)
    joint_velocity: tuple[float, ...] = (math.pi,) * 6  # rad/s, UR5 datasheet (180 deg/s every joint)
    seed: int = 0  # OMPL's global seed; OMPL honours it only before its first sampler exists


@dataclasses.dataclass(frozen=True)
class MotionPlan:
    """A joint-space path and its timing.

    waypoints: (K, 6) [rad], start first, goal last (K = 0 when not found); times: (K,) [s] at which the
    trajectory passes each waypoint (linear joint interpolation, every segment as fast as the slowest joint
    allows under the velocity limits). method: "straight", "rrt_connect" or "rrt_star" ("" when not found).
    """

    found: bool
    reason: str
    method: str
    waypoints: np.ndarray
    times: np.ndarray
    planning_time: float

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
    chunks of `batch`), so OMPL callbacks cost one dispatch per chunk. Motions are checked at states no
    further apart than `sweep_step` metres for any point of the robot, with every clearance grown by half
    of it: a motion that passes is collision-free in continuous time, not only at its samples.
    """

    def __init__(
        self,
        obstacles: np.ndarray,
        config: CollisionConfig = DEFAULT_COLLISION,
        attached_hand: np.ndarray | None = None,
        batch: int = MotionConfig.segment_batch,
        resolution: float = MotionConfig.resolution,
        sweep_step: float = MotionConfig.sweep_step,
    ) -> None:
        self.obstacles = jnp.asarray(obstacles, jnp.float32)
        self.batch = int(batch)
        self.resolution, self.sweep_step = float(resolution), float(sweep_step)
        self.attached = attached_hand
        self.lower, self.upper = np.asarray(JOINT_LOWER), np.asarray(JOINT_UPPER)
        half = 0.5 * self.sweep_step
        self.config = config
        self.swept_config = dataclasses.replace(
            config,
            point_margin=config.point_margin + half,
            table_margin=config.table_margin + half,
            fixture_margin=config.fixture_margin + half,
            self_margin=config.self_margin + 2.0 * half,
            attached_clearance=config.attached_clearance + half,
            attached_table_tolerance=config.attached_table_tolerance - half,
        )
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

    def _run(self, states: np.ndarray, config: CollisionConfig, size: int, stop: bool) -> np.ndarray:
        states = np.asarray(states, np.float32).reshape(-1, 6)
        out = np.zeros(len(states), bool)
        in_limits = np.all((states >= self.lower) & (states <= self.upper), axis=1)
        for start in range(0, len(states), size):
            chunk = states[start : start + size]
            padded = np.concatenate([chunk, np.repeat(chunk[:1], size - len(chunk), axis=0)], axis=0)
            result = np.asarray(
                collision_free(padded, self.obstacles, config, self.attached, batch_size=size)
            )
            self.calls += 1
            self.states_checked += len(chunk)
            out[start : start + len(chunk)] = result[: len(chunk)] & in_limits[start : start + len(chunk)]
            if stop and not np.all(out[start : start + len(chunk)]):
                break
        return out

    def warm_up(self) -> None:
        """Compile the single-state and the motion kernels now (a few seconds on CPU), not mid-planning."""
        q = np.zeros((1, 6))
        self._run(q, self.config, 1, False)
        self._run(np.repeat(q, self.batch, axis=0), self.swept_config, self.batch, False)
        self.calls, self.states_checked = 0, 0

    def check(self, states: np.ndarray, stop_at_first_invalid: bool = True) -> np.ndarray:
        """(n, 6) [rad] -> (n,) bool: inside the joint limits and collision-free (plain clearances)."""
        states = np.asarray(states).reshape(-1, 6)
        return self._run(states, self.config, 1 if len(states) == 1 else self.batch, stop_at_first_invalid)

    def state_valid(self, q: np.ndarray) -> bool:
        return bool(self.check(np.asarray(q)[None])[0])

    def motion_states(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        """The states `motion_valid` checks between two configurations (q_from excluded)."""
        return interpolate(q_from, q_to, self.resolution, self.radii, self.sweep_step)

    def motion_valid(self, q_from: np.ndarray, q_to: np.ndarray) -> bool:
        """True iff the straight joint motion is collision-free throughout (swept clearances)."""
        states = self.motion_states(q_from, q_to)
        # Check in radical-inverse order: the first chunk already spans the whole motion, so a motion
        # that collides anywhere is usually rejected after one kernel call.
        states = states[_spread_order(len(states))]
        return bool(np.all(self._run(states, self.swept_config, self.batch, True)))


def _ompl_setup(checker: StateChecker, seed: int):
    from ompl import base as ob
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_ERROR)
    if not _SEEDED:
        ou.RNG.setSeed(seed)
        _SEEDED.append(seed)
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


_SEEDED: list[int] = []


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
    found=False with a reason naming which; no path within the time limits gives "no motion plan".
    """
    began = time.perf_counter()
    q_start = np.asarray(q_start, np.float64).reshape(6)
    q_goal = np.asarray(q_goal, np.float64).reshape(6)
    if checker is None:
        checker = StateChecker(
            obstacles, collision, attached_hand, config.segment_batch, config.resolution, config.sweep_step
        )
    empty = np.zeros((0, 6))

    def result(found: bool, reason: str, method: str, waypoints: np.ndarray) -> MotionPlan:
        times = time_parametrise(waypoints, config.joint_velocity) if found else np.zeros(0)
        return MotionPlan(
            found, reason, method, waypoints if found else empty, times, time.perf_counter() - began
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
    for method, planner_cls, limit in (
        ("rrt_connect", og.RRTConnect, config.rrt_connect_time),
        ("rrt_star", og.RRTstar, config.rrt_star_time),
    ):
        if limit <= 0:
            continue
        setup = og.SimpleSetup(si)
        start, goal = space.allocState(), space.allocState()
        for j in range(6):
            start[j], goal[j] = float(q_start[j]), float(q_goal[j])
        setup.setStartAndGoalStates(start, goal)
        planner = planner_cls(si)
        planner.setRange(float(config.planner_range))
        setup.setPlanner(planner)
        setup.solve(float(limit))
        if setup.haveExactSolutionPath():
            if config.simplify_time > 0:
                setup.simplifySolution(float(config.simplify_time))
            path = setup.getSolutionPath()
            waypoints = np.stack([to_array(s) for s in path.getStates()])
            waypoints[0], waypoints[-1] = q_start, q_goal
            return result(True, "", method, waypoints)
    del _keep, ob
    return result(False, NO_MOTION_PLAN, "", empty)
