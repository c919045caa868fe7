"""Bin packing: put 6 objects into the box (interior 0.30 x 0.30 x 0.15 m at gpp.frames.PACKING_BOX_XY) while
keeping the packing height low; goal cost = estimated packing height in cm (paper Sec. VI-B).

The arrangement planner samples placements of each completed cloud: a random stable support facet of its
convex hull turned down, a random yaw and a random x, y inside the box, then lowers it onto a heightmap of
what is already in the box. Each placement is scored by the packing height it leads to: with `lookahead` (the
reference code's scheme) the other unpacked objects are then placed greedily and the final height counts;
without it, the height right after this placement. The best few goals per object are returned, cheapest
first, so that the regrasp planner can fall back to another goal or object.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.ndimage import maximum_filter

from gpp.frames import PACKING_BOX_INTERIOR, PACKING_BOX_WALL, PACKING_BOX_XY, TABLE_Z
from gpp.tasks.base import (
    EpisodeTruth,
    Goal,
    Task,
    TaskConfig,
    TaskState,
    check_clouds,
    check_obstacles,
    sort_goals,
)
from gpp.tasks.placement import facet_down_rotation, support_facets, yaw_rotation
from gpp.transforms import np_random_rotation


@dataclasses.dataclass(frozen=True)
class PackingConfig(TaskConfig):
    """Packing task numbers (DESIGN.md / reference code unless noted)."""

    name: str = "packing"
    scene: str = "packing"
    n_objects: int = 6  # reference code
    object_set: str = "test1"
    segmentation_slots: int = 6  # reference code
    segmentation_threshold: float = 0.60  # reference code
    mc_segmentation_threshold: float = 0.80  # reference code (packing)
    beta: float = 0.006  # m; reference code
    cone_half_angle_deg: float = 12.0  # reference code
    planner_iterations: int = 20  # reference code
    grasps_per_iteration: int = 500  # reference code
    temporary_places_per_iteration: int = 3  # reference code
    max_cycles: int = 6  # one perception-action cycle per object; reference code
    box_xy: tuple[float, float] = PACKING_BOX_XY  # m, world; reference code
    box_interior: tuple[float, float, float] = PACKING_BOX_INTERIOR  # m; reference code
    box_floor_z: float = TABLE_Z + PACKING_BOX_WALL  # m, inside floor: the bottom is one wall thick
    # Arrangement planner (ours where the paper is silent).
    heightmap_cell: float = 0.005  # m, heightmap resolution (the reference code's 5 mm collision cubes)
    wall_margin: float = 0.005  # m, clearance kept from the inner walls; reference code (collision cube size)
    candidates_per_object: int = 64  # placements sampled per object and call
    goals_per_object: int = 5  # best placements returned per object
    max_goals: int = 30  # goals returned in all
    lookahead: bool = True  # score by the greedy final height (reference code) instead of the next height
    rollout_samples: int = 8  # placements tried per remaining object in a lookahead rollout
    rollout_points: int = 256  # cloud points used in lookahead rollouts (subsampled for speed)


def default_config() -> PackingConfig:
    """The reference configuration of the packing task."""
    return PackingConfig()


# ------------------------------------------------------------------------------------------- box, heightmap


def box_bounds(config: PackingConfig) -> tuple[np.ndarray, np.ndarray]:
    """(2,) lower and (2,) upper x, y corners of the box interior, world frame [m]."""
    centre = np.asarray(config.box_xy, dtype=np.float64)
    half = 0.5 * np.asarray(config.box_interior[:2], dtype=np.float64)
    return centre - half, centre + half


def _grid_shape(config: PackingConfig) -> tuple[int, int]:
    nx = int(np.ceil(config.box_interior[0] / config.heightmap_cell - 1e-9))
    ny = int(np.ceil(config.box_interior[1] / config.heightmap_cell - 1e-9))
    return nx, ny


def _cells(points_xy: np.ndarray, config: PackingConfig) -> tuple[np.ndarray, np.ndarray]:
    lower, _ = box_bounds(config)
    nx, ny = _grid_shape(config)
    ix = np.clip(np.floor((points_xy[..., 0] - lower[0]) / config.heightmap_cell).astype(np.int64), 0, nx - 1)
    iy = np.clip(np.floor((points_xy[..., 1] - lower[1]) / config.heightmap_cell).astype(np.int64), 0, ny - 1)
    return ix, iy


def inside_box_xy(points: np.ndarray, config: PackingConfig) -> np.ndarray:
    """(N,) whether each (N, 3) world point lies over the box interior (x, y only)."""
    lower, upper = box_bounds(config)
    xy = np.asarray(points)[..., :2]
    return np.all((xy > lower) & (xy < upper), axis=-1)


def heightmap(points: np.ndarray, config: PackingConfig) -> np.ndarray:
    """(nx, ny) height [m, world z] of the highest content over each cell of the box interior.

    points: (M, 3) world frame; only points over the interior and above the floor count. Empty cells are the
    floor. The map is dilated by one cell so that sparse clouds leave no holes to sink into.
    """
    nx, ny = _grid_shape(config)
    heights = np.full((nx, ny), config.box_floor_z)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    points = points[inside_box_xy(points, config) & (points[:, 2] > config.box_floor_z)]
    return add_to_heightmap(heights, points, config)


def add_to_heightmap(heights: np.ndarray, points: np.ndarray, config: PackingConfig) -> np.ndarray:
    """New heightmap with the (M, 3) world points added (dilated by one cell), the input left unchanged."""
    if len(points) == 0:
        return heights.copy()
    added = np.full_like(heights, -np.inf)
    ix, iy = _cells(points, config)
    np.maximum.at(added, (ix, iy), points[:, 2])
    return np.maximum(heights, maximum_filter(added, size=3, mode="constant", cval=-np.inf))


def lowering_offsets(heights: np.ndarray, points: np.ndarray, config: PackingConfig) -> np.ndarray:
    """(C,) z shift that lowers each candidate (C, N, 3) until it touches the heightmap (or the floor)."""
    ix, iy = _cells(points, config)
    return np.max(heights[ix, iy] - points[..., 2], axis=-1)


# ----------------------------------------------------------------------------------------- placement sampling


def _rotations(normals: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3, 3) rotations turning a random one of the (F, 3) facet normals down, then a random yaw
    (uniform random rotations when there is no facet)."""
    out = np.empty((count, 3, 3))
    for k in range(count):
        if len(normals):
            down = facet_down_rotation(normals[rng.integers(len(normals))])
            out[k] = yaw_rotation(rng.uniform(0.0, 2.0 * np.pi)) @ down
        else:
            out[k] = np_random_rotation(rng)
    return out


def sample_placements(
    cloud: np.ndarray,
    heights: np.ndarray,
    count: int,
    rng: np.random.Generator,
    config: PackingConfig,
    facet_normals: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Random placements of one cloud into the box, lowered onto the heightmap.

    cloud: (N, 3) world frame [m]. heights: box heightmap (see `heightmap`).
    facet_normals: (F, 3) the cloud's stable support facets (`support_facets`), computed when None.
    Returns displacements (C, 4, 4) world-frame transforms taking the cloud to each placement, and tops (C,)
    the world z of each placed cloud's highest point; C <= count (orientations too wide for the box are
    dropped).
    """
    centroid = cloud.mean(axis=0)
    centred = cloud - centroid
    if facet_normals is None:
        facet_normals, _ = support_facets(cloud)
    rotations = _rotations(facet_normals, count, rng)
    rotated = np.einsum("cij,nj->cni", rotations, centred)  # (C, N, 3)
    lower, upper = box_bounds(config)
    low = lower + config.wall_margin - rotated[..., :2].min(axis=1)
    high = upper - config.wall_margin - rotated[..., :2].max(axis=1)
    fits = np.all(low <= high, axis=1)
    if not np.any(fits):
        return np.zeros((0, 4, 4)), np.zeros(0)
    rotations, rotated, low, high = rotations[fits], rotated[fits], low[fits], high[fits]
    xy = rng.uniform(low, high)
    z = config.box_floor_z - rotated[..., 2].min(axis=1)
    translations = np.concatenate([xy, z[:, None]], axis=1)
    placed = rotated + translations[:, None, :]
    translations[:, 2] += lowering_offsets(heights, placed, config)
    tops = (rotated[..., 2].max(axis=1)) + translations[:, 2]
    displacements = np.tile(np.eye(4), (len(rotations), 1, 1))
    displacements[:, :3, :3] = rotations
    displacements[:, :3, 3] = translations - np.einsum("cij,j->ci", rotations, centroid)
    return displacements, tops


def _apply(displacement: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ displacement[:3, :3].T + displacement[:3, 3]


def _greedy_final_height(
    heights: np.ndarray,
    others: list[tuple[np.ndarray, np.ndarray]],
    rng: np.random.Generator,
    config: PackingConfig,
) -> float:
    """World z of the top after placing `others` ((cloud, facet normals) pairs, world) greedily in random
    order, each at the lowest-top of a few sampled placements."""
    top = float(heights.max())
    for index in rng.permutation(len(others)):
        cloud, normals = others[index]
        displacements, tops = sample_placements(cloud, heights, config.rollout_samples, rng, config, normals)
        if len(tops) == 0:
            continue
        best = int(np.argmin(tops))
        heights = add_to_heightmap(heights, _apply(displacements[best], cloud), config)
        top = max(top, float(tops[best]))
    return top


def plan_goals(
    completed_clouds: Sequence[np.ndarray],
    obstacles: np.ndarray | None,
    state: TaskState,
    rng: np.random.Generator,
    config: PackingConfig | None = None,
) -> list[Goal]:
    """Goal placements in the box for the completed clouds not yet in it, cheapest first.

    completed_clouds: n clouds (N_i, 3), world frame [m]; clouds whose mean lies over the box interior count
        as packed already: they get no goal and join the contents.
    obstacles: (M, 3) world points; those over the box interior form the contents the goals are lowered onto.
    Returns up to config.max_goals goals (config.goals_per_object per object), cost = estimated packing height
    [cm] above the box floor.
    """
    config = config or default_config()
    clouds = check_clouds(completed_clouds)
    contents = [check_obstacles(obstacles)]
    unpacked = []
    for index, cloud in enumerate(clouds):
        if inside_box_xy(cloud.mean(axis=0), config):
            contents.append(cloud)
        else:
            unpacked.append(index)
    heights = heightmap(np.concatenate(contents), config)
    current_top = float(heights.max())
    normals = {index: support_facets(clouds[index])[0] for index in unpacked}
    sparse = {}
    for index in unpacked:
        take = min(len(clouds[index]), config.rollout_points)
        sparse[index] = clouds[index][rng.choice(len(clouds[index]), size=take, replace=False)]

    goals: list[Goal] = []
    for index in unpacked:
        displacements, tops = sample_placements(
            clouds[index], heights, config.candidates_per_object, rng, config, normals[index]
        )
        if len(tops) == 0:
            continue
        finals = np.maximum(tops, current_top)
        if config.lookahead:
            others = [(sparse[other], normals[other]) for other in unpacked if other != index]
            for k, displacement in enumerate(displacements):
                after = add_to_heightmap(heights, _apply(displacement, sparse[index]), config)
                finals[k] = max(finals[k], _greedy_final_height(after, others, rng, config))
        costs_cm = 100.0 * (finals - config.box_floor_z)
        order = np.lexsort((tops, costs_cm))[: config.goals_per_object]
        frame = state.frame(index)
        goals += [Goal(displacements[k] @ frame, float(costs_cm[k]), index) for k in order]
    return sort_goals(goals)[: config.max_goals]


# ---------------------------------------------------------------------------------------------------- judges


def objects_in_box(truth: EpisodeTruth, config: PackingConfig | None = None) -> np.ndarray:
    """(n,) whether each ground-truth object is packed: its points' mean over the interior, resting on or
    above the floor (lowest point at most 1 cm below it) and its lowest point below the box's rim."""
    config = config or default_config()
    rim_z = config.box_floor_z + config.box_interior[2]
    packed = []
    for index in range(len(truth.world_from_model)):
        points = truth.world_points(index)
        lowest = float(points[:, 2].min())
        over = bool(inside_box_xy(points.mean(axis=0), config))
        packed.append(over and config.box_floor_z - 0.01 <= lowest < rim_z)
    return np.asarray(packed, dtype=bool)


def packing_height(truth: EpisodeTruth, config: PackingConfig | None = None) -> float:
    """Packing height [m]: the highest point of the packed objects above the box floor (0 when none)."""
    config = config or default_config()
    packed = objects_in_box(truth, config)
    if not np.any(packed):
        return 0.0
    top = max(float(truth.world_points(i)[:, 2].max()) for i in np.flatnonzero(packed))
    return top - config.box_floor_z


def judge(truth: EpisodeTruth, config: PackingConfig | None = None) -> dict[str, Any]:
    """Packed objects and packing height on the ground truth; task success iff every object is packed."""
    config = config or default_config()
    packed = objects_in_box(truth, config)
    return {
        "task_success": bool(len(packed) > 0 and np.all(packed)),
        "n_in_box": int(packed.sum()),
        "in_box": [bool(p) for p in packed],
        "packing_height_m": packing_height(truth, config),
    }


TASK = Task(name="packing", default_config=default_config, plan_goals=plan_goals, judge=judge)
