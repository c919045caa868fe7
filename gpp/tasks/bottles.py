"""Bottle arrangement: place 2 bottles upright onto 2 coasters (paper Sec. VI; from the authors' prior work).

The arrangement planner finds the coasters as the lowest segments (or, when the coasters are not among the
segmented clouds, as clusters of low obstacle points), finds each bottle's bottom from its principal axis and
the end with the larger cross-section, and proposes 30 upright goals with random yaw for every free bottle on
every free coaster, the coaster farthest from the robot base first (the reference code fills that one first so
that the placed bottle does not block the other). Success per DESIGN.md: centre within the coaster radius,
upright within 20 deg, bottom within 2 cm of the coaster top.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from gpp.frames import TABLE_Z
from gpp.tasks.base import (
    EpisodeTruth,
    Goal,
    Task,
    TaskConfig,
    TaskState,
    check_clouds,
    check_obstacles,
    filter_goals,
)
from gpp.tasks.placement import rotation_between, yaw_rotation
from gpp.transforms import np_pose


@dataclasses.dataclass(frozen=True)
class BottlesConfig(TaskConfig):
    """Bottles task numbers (DESIGN.md / reference code unless noted)."""

    name: str = "bottles"
    scene: str = "bottles"
    n_objects: int = 2  # bottles; the scene adds 2 coasters; reference code
    object_set: str = "bottles"
    segmentation_slots: int = 4  # 2 bottles + 2 coasters; reference code
    segmentation_threshold: float = 0.75  # reference code
    mc_segmentation_threshold: float = 0.85  # reference code (bottles)
    beta: float = 0.007  # m; reference code
    planner_iterations: int = 30  # reference code
    grasps_per_iteration: int = 100  # reference code
    temporary_places_per_iteration: int = 1  # reference code
    max_cycles: int = 2  # one cycle per bottle; reference code
    n_coasters: int = 2  # reference code
    yaw_goals: int = 30  # goal orientations per bottle and coaster; reference code
    coaster_max_height: float = 0.025  # m above the table: coasters are <= 0.020 tall, lying bottles >= 0.030
    end_slab: float = 0.005  # m, slab at each end of the axis whose cross-section is compared; reference code
    min_end_points: int = 3  # points an end slab must hold (the slab widens by end_slab until it does)
    # Ours: each end slab is at least this fraction of the bottle's length along its axis (0: the reference's
    # 5 mm slabs). On completed clouds a 5 mm slab holds a few noisy points; with a quarter of the length
    # the ends of well-aligned bottles were swapped 3-7 % of the time instead of 10-20 % (eval/bottle_axes.py,
    # 60 scenes x 2 seeds, gt-seg and full perception; no swap on true surfaces either way).
    end_fraction: float = 0.25
    coaster_cluster_radius: float = 0.01  # m, linking distance when clustering low obstacle points
    min_coaster_points: int = 20  # smallest obstacle cluster taken for a coaster
    # Judges (DESIGN.md).
    upright_tolerance_deg: float = 20.0
    bottom_tolerance: float = 0.02  # m, |bottle bottom - coaster top|


def default_config() -> BottlesConfig:
    """The reference configuration of the bottles task."""
    return BottlesConfig()


@dataclasses.dataclass(frozen=True)
class Coaster:
    """A coaster as perceived: top-face centre (3,) world [m] and radius [m]."""

    top_centre: np.ndarray
    radius: float


def coaster_from_points(points: np.ndarray) -> Coaster:
    """Coaster from its (N, 3) world points: centre of the x, y bounding box at the top, half its width."""
    points = np.asarray(points, dtype=np.float64)
    low, high = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    centre = np.array([*(0.5 * (low + high)), points[:, 2].max()])
    return Coaster(top_centre=centre, radius=float(0.25 * np.sum(high - low)))


def coasters_from_fixtures(fixtures: Sequence[Any]) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth coasters of a scene: (m, 3) top centres and (m,) radii [m] from its fixtures.

    fixtures: objects with `shape`, `size` and `pos` like gpp.sim.world.Fixture; cylinders named "coaster*"
    (size = radius, half height; pos = centre) are the coasters.
    """
    coasters = [f for f in fixtures if f.shape == "cylinder" and str(f.name).startswith("coaster")]
    centres = np.array([[f.pos[0], f.pos[1], f.pos[2] + f.size[1]] for f in coasters]).reshape(-1, 3)
    return centres, np.array([f.size[0] for f in coasters], dtype=np.float64)


def coasters_from_obstacles(obstacles: np.ndarray, config: BottlesConfig) -> list[Coaster]:
    """Coasters as clusters of obstacle points above the table whose top is below `coaster_max_height`
    (clusters of taller things, e.g. bottles among the obstacles, are not coasters), largest first."""
    points = check_obstacles(obstacles)
    points = points[points[:, 2] > TABLE_Z + 0.002]
    if len(points) < config.min_coaster_points:
        return []
    tree = cKDTree(points)
    graph = tree.sparse_distance_matrix(tree, config.coaster_cluster_radius, output_type="coo_matrix")
    count, labels = connected_components(graph, directed=False)
    sizes = np.bincount(labels, minlength=count)
    coasters = []
    for k in np.argsort(-sizes):
        cluster = points[labels == k]
        if (
            sizes[k] >= config.min_coaster_points
            and cluster[:, 2].max() < TABLE_Z + config.coaster_max_height
        ):
            coasters.append(coaster_from_points(cluster))
    return coasters


def split_bottles_and_coasters(
    clouds: Sequence[np.ndarray], obstacles: np.ndarray | None, config: BottlesConfig
) -> tuple[list[int], list[Coaster]]:
    """Indices of the clouds that are bottles, and the coasters.

    The n_coasters segments with the lowest tops are coasters when they are lower than coaster_max_height
    above the table (paper: "coasters are the lowest segments"); if fewer are found, the rest come from
    clusters of low obstacle points (e.g. with ground-truth segmentation, where coasters are fixtures).
    """
    tops = np.array([cloud[:, 2].max() for cloud in clouds]) if clouds else np.zeros(0)
    order = np.argsort(tops)
    coaster_indices = [
        int(i) for i in order[: config.n_coasters] if tops[i] < TABLE_Z + config.coaster_max_height
    ]
    coasters = [coaster_from_points(clouds[i]) for i in coaster_indices]
    if len(coasters) < config.n_coasters:
        for extra in coasters_from_obstacles(obstacles, config):
            if all(np.linalg.norm(extra.top_centre[:2] - c.top_centre[:2]) > c.radius for c in coasters):
                coasters.append(extra)
            if len(coasters) == config.n_coasters:
                break
    bottles = [i for i in range(len(clouds)) if i not in coaster_indices]
    return bottles, coasters


def bottle_axis(cloud: np.ndarray, config: BottlesConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Bottom-to-top unit axis (3,) of a bottle cloud and its bottom centre (3,), world frame [m].

    The axis is the principal direction of the points; the bottom is the end whose slab of points (within
    `end_slab` of the extreme, or `end_fraction` of the length if that is thicker, widened until it holds
    `min_end_points`) has the larger cross-section (area of the ellipse of its covariance, as the reference
    code), so a bottle is found both ways up.
    """
    config = config or default_config()
    cloud = np.asarray(cloud, dtype=np.float64)
    centre = cloud.mean(axis=0)
    values, vectors = np.linalg.eigh(np.cov((cloud - centre).T))
    axis = vectors[:, int(np.argmax(values))]
    along = (cloud - centre) @ axis
    radial = cloud - centre - along[:, None] * axis

    def end(mask_of_width: Any) -> np.ndarray:
        width = max(config.end_slab, config.end_fraction * float(along.max() - along.min()))
        while True:
            mask = mask_of_width(width)
            if mask.sum() >= config.min_end_points or width > along.max() - along.min():
                return mask
            width += config.end_slab

    top = end(lambda w: along >= along.max() - w)
    bottom = end(lambda w: along <= along.min() + w)

    def area(mask: np.ndarray) -> float:
        if mask.sum() < 3:
            return 0.0
        # 2-D covariance of the slab across the axis: the two largest eigenvalues of the 3-D one.
        eig = np.sort(np.linalg.eigvalsh(np.cov(radial[mask].T)))[-2:]
        return float(np.pi * np.sqrt(max(eig[0], 0.0) * max(eig[1], 0.0)))

    if area(top) > area(bottom):
        axis, along = -axis, -along
        top, bottom = bottom, top
    bottom_centre = centre + along.min() * axis + radial[bottom].mean(axis=0)
    return axis, bottom_centre


def upright_displacement(
    axis: np.ndarray, bottom: np.ndarray, target: np.ndarray, yaw_rad: float
) -> np.ndarray:
    """(4, 4) world transform turning `axis` to +z, yawing by `yaw_rad` and moving `bottom` onto `target`."""
    rotation = yaw_rotation(yaw_rad) @ rotation_between(axis, np.array([0.0, 0.0, 1.0]))
    return np_pose(rotation, np.asarray(target) - rotation @ np.asarray(bottom))


def tilt_deg(axis: np.ndarray) -> np.ndarray:
    """Angle [deg] between unit bottle axes (..., 3) (bottom to top) and the vertical: 0 upright, 180 upside
    down."""
    return np.degrees(np.arccos(np.clip(np.asarray(axis)[..., 2], -1.0, 1.0)))


def is_on_coaster(axis: np.ndarray, bottom: np.ndarray, coaster: Coaster, config: BottlesConfig) -> bool:
    """Whether a bottle (unit axis bottom to top, bottom centre; world) stands on a coaster by DESIGN.md's
    success criteria: the planner asks it of perceived bottles, the judge of the ground truth."""
    upright = tilt_deg(axis) <= config.upright_tolerance_deg
    centred = np.linalg.norm(bottom[:2] - coaster.top_centre[:2]) <= coaster.radius
    level = abs(bottom[2] - coaster.top_centre[2]) <= config.bottom_tolerance
    return bool(upright and centred and level)


def plan_goals(
    completed_clouds: Sequence[np.ndarray],
    obstacles: np.ndarray | None,
    state: TaskState,
    rng: np.random.Generator,
    config: BottlesConfig | None = None,
) -> list[Goal]:
    """Upright goals for every free bottle on every free coaster, 30 random yaws each, cost 0.

    completed_clouds: the segments (N_i, 3), world [m]: bottles and possibly coasters. obstacles: (M, 3) world
    points, searched for coasters when fewer than 2 are among the segments. Bottles already standing on a
    coaster and occupied coasters get no goals. Goals on the coaster farthest from the robot base come first.
    """
    config = config or default_config()
    clouds = check_clouds(completed_clouds)
    bottles, coasters = split_bottles_and_coasters(clouds, obstacles, config)
    axes = {i: bottle_axis(clouds[i], config) for i in bottles}
    occupied = set()
    free_bottles = []
    for i in bottles:
        standing = [
            j for j, c in enumerate(coasters) if j not in occupied and is_on_coaster(*axes[i], c, config)
        ]
        if standing:
            occupied.add(standing[0])
        else:
            free_bottles.append(i)
    free_coasters = [c for j, c in enumerate(coasters) if j not in occupied]
    free_coasters.sort(key=lambda c: -float(np.linalg.norm(c.top_centre[:2])))
    goals = []
    for coaster in free_coasters:
        for i in free_bottles:
            axis, bottom = axes[i]
            for yaw in rng.uniform(0.0, 2.0 * np.pi, config.yaw_goals):
                displacement = upright_displacement(axis, bottom, coaster.top_centre, float(yaw))
                goals.append(state.goal_from_displacement(i, displacement, 0.0))
    return filter_goals(goals, state)


def judge(truth: EpisodeTruth, config: BottlesConfig | None = None) -> dict[str, Any]:
    """Bottles correctly placed on the ground truth; task success iff every coaster holds one (DESIGN.md).

    A bottle (model frame: origin at its bottom centre, z up its axis) is on a coaster iff its origin's x, y
    is within the coaster radius of the coaster's centre, its z axis within 20 deg of vertical and its origin
    within 2 cm of the coaster top. Each coaster counts at most one bottle.

    Diagnostics per bottle (ours, for telling failures apart): `bottle_tilt_deg`, the angle between its axis
    and the vertical (180 = upside down), and `bottle_coaster_offset_m`, the horizontal distance of its bottom
    centre to the nearest coaster centre.
    """
    config = config or default_config()
    if truth.coaster_top_centres is None or truth.coaster_radii is None:
        raise ValueError("the bottles judge needs coaster_top_centres and coaster_radii")
    centres = np.asarray(truth.coaster_top_centres, dtype=np.float64).reshape(-1, 3)
    radii = np.asarray(truth.coaster_radii, dtype=np.float64).reshape(-1)
    coasters = [Coaster(top_centre=c, radius=float(r)) for c, r in zip(centres, radii, strict=True)]
    placed = np.zeros(len(truth.world_from_model), dtype=bool)
    used = np.zeros(len(coasters), dtype=bool)
    for i, pose in enumerate(truth.world_from_model):
        # The model frame's z axis is the bottle's axis and its origin the bottom centre.
        for j, coaster in enumerate(coasters):
            if not used[j] and is_on_coaster(pose[:3, 2], pose[:3, 3], coaster, config):
                placed[i] = used[j] = True
                break
    poses = np.asarray(truth.world_from_model, dtype=np.float64).reshape(-1, 4, 4)
    tilt = tilt_deg(poses[:, :3, 2])
    offsets = np.linalg.norm(poses[:, None, :2, 3] - centres[None, :, :2], axis=-1)  # (bottles, coasters)
    nearest = offsets.min(axis=1) if len(centres) else [None] * len(poses)
    return {
        "task_success": bool(len(centres) > 0 and used.all()),
        "n_placed_correctly": int(placed.sum()),
        "bottle_placed": [bool(p) for p in placed],
        "bottle_tilt_deg": [round(float(t), 2) for t in tilt],
        "bottle_coaster_offset_m": [None if d is None else round(float(d), 4) for d in nearest],
    }


TASK = Task(name="bottles", default_config=default_config, plan_goals=plan_goals, judge=judge)
