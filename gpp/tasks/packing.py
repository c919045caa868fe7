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
    """Packing task numbers (DESIGN.md / reference code unless noted; the rest are TaskConfig's defaults)."""

    name: str = "packing"
    scene: str = "packing"
    n_objects: int = 6  # reference code
    max_cycles: int = 6  # one perception-action cycle per object; reference code
    box_xy: tuple[float, float] = PACKING_BOX_XY  # m, world; reference code
    box_interior: tuple[float, float, float] = PACKING_BOX_INTERIOR  # m; reference code
    box_floor_z: float = TABLE_Z + PACKING_BOX_WALL  # m, inside floor: the bottom is one wall thick
    # Arrangement planner (ours where the paper is silent).
    heightmap_cell: float = 0.005  # m, heightmap resolution (the reference code's 5 mm collision cubes)
    wall_margin: float = 0.005  # m, clearance kept from the inner walls; reference code (collision cube size)
    wall_band: float = 0.002  # m, obstacle points this close to an inner wall are the wall, not contents
    candidates_per_object: int = 64  # placements sampled per object and call
    goals_per_object: int = 5  # best placements returned per object
    max_goals: int = 30  # goals returned in all
    lookahead: bool = True  # score by the greedy final height (reference code) instead of the next height
    rollout_samples: int = 8  # placements tried per remaining object in a lookahead rollout
    rollout_points: int = 256  # cloud points used in lookahead rollouts (subsampled for speed)
    filter_chunk: int = 8  # candidates passed to TaskState.goal_filter at a time, cheapest first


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


def inside_box_xy(points: np.ndarray, config: PackingConfig, inset: float = 0.0) -> np.ndarray:
    """(N,) whether each (N, 3) world point lies over the box interior shrunk by `inset` [m] (x, y only)."""
    lower, upper = box_bounds(config)
    xy = np.asarray(points)[..., :2]
    return np.all((xy > lower + inset) & (xy < upper - inset), axis=-1)


def heightmap(points: np.ndarray, config: PackingConfig) -> np.ndarray:
    """(nx, ny) height [m, world z] of the highest content over each cell of the box interior.

    points: (M, 3) world frame; only points over the interior (more than `wall_band` from the inner walls,
    whose own points would otherwise raise the border to the rim) and above the floor count. Empty cells are
    the floor. The map is dilated by one cell so that sparse clouds leave no holes to sink into.
    """
    nx, ny = _grid_shape(config)
    heights = np.full((nx, ny), config.box_floor_z)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    points = points[inside_box_xy(points, config, config.wall_band) & (points[:, 2] > config.box_floor_z)]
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


def facet_rotations(cloud: np.ndarray) -> np.ndarray:
    """(F, 3, 3) rotations turning each stable support facet of the cloud's hull down (-z)."""
    normals, _ = support_facets(cloud)
    return np.array([facet_down_rotation(n) for n in normals]).reshape(-1, 3, 3)


def _rotations(downs: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3, 3): a random one of the (F, 3, 3) facet-down rotations, then a random yaw (uniform random
    rotations when there is no facet)."""
    if len(downs) == 0:
        return np.array([np_random_rotation(rng) for _ in range(count)]).reshape(-1, 3, 3)
    chosen = downs[rng.integers(len(downs), size=count)]
    return yaw_rotation(rng.uniform(0.0, 2.0 * np.pi, count)) @ chosen


def sample_placements(
    cloud: np.ndarray,
    heights: np.ndarray,
    count: int,
    rng: np.random.Generator,
    config: PackingConfig,
    downs: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Random placements of one cloud into the box, lowered onto the heightmap.

    cloud: (N, 3) world frame [m]. heights: box heightmap (see `heightmap`).
    downs: (F, 3, 3) the cloud's facet-down rotations (`facet_rotations`), computed when None.
    Returns displacements (C, 4, 4) world-frame transforms taking the cloud to each placement, and tops (C,)
    the world z of each placed cloud's highest point; C <= count (orientations too wide for the box are
    dropped).
    """
    centroid = cloud.mean(axis=0)
    centred = cloud - centroid
    if downs is None:
        downs = facet_rotations(cloud)
    rotations = _rotations(downs, count, rng)
    rotated = centred @ rotations.transpose(0, 2, 1)  # (C, N, 3)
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


def _add_to_heightmaps(heights: np.ndarray, points: np.ndarray, config: PackingConfig) -> np.ndarray:
    """Batched `add_to_heightmap`: (B, nx, ny) heightmaps, (B, N, 3) world points added to each."""
    added = np.full_like(heights, -np.inf)
    ix, iy = _cells(points, config)
    batch = np.broadcast_to(np.arange(len(heights))[:, None], ix.shape)
    np.maximum.at(added, (batch, ix, iy), points[..., 2])
    return np.maximum(heights, maximum_filter(added, size=(1, 3, 3), mode="constant", cval=-np.inf))


def _greedy_final_heights(
    heights: np.ndarray,
    others: list[tuple[np.ndarray, np.ndarray]],
    rng: np.random.Generator,
    config: PackingConfig,
) -> np.ndarray:
    """(B,) world z of the top after placing `others` ((cloud, facet-down rotations) pairs, world) greedily
    into each of the (B, nx, ny) heightmaps: in one random order, each object at the lowest top of
    `rollout_samples` sampled placements (the reference code's random greedy packing)."""
    batch, samples = len(heights), config.rollout_samples
    tops = heights.reshape(batch, -1).max(axis=1)
    lower, upper = box_bounds(config)
    rows = np.arange(batch)
    owner = np.repeat(rows, samples)[:, None]
    for index in rng.permutation(len(others)):
        cloud, downs = others[index]
        centred = cloud - cloud.mean(axis=0)
        rotated = centred @ _rotations(downs, batch * samples, rng).transpose(0, 2, 1)  # (B*S, N, 3)
        low = lower + config.wall_margin - rotated[..., :2].min(axis=1)
        high = upper - config.wall_margin - rotated[..., :2].max(axis=1)
        fits = np.all(low <= high, axis=1)
        xy = rng.uniform(low, np.maximum(low, high))
        z = config.box_floor_z - rotated[..., 2].min(axis=1)
        placed = rotated + np.concatenate([xy, z[:, None]], axis=1)[:, None, :]
        ix, iy = _cells(placed, config)
        lift = np.max(heights[owner, ix, iy] - placed[..., 2], axis=1)
        candidate_tops = np.where(fits, placed[..., 2].max(axis=1) + lift, np.inf).reshape(batch, samples)
        best = np.argmin(candidate_tops, axis=1)
        best_tops = candidate_tops[rows, best]
        ok = np.isfinite(best_tops)
        if not np.any(ok):
            continue
        chosen = placed.reshape(batch, samples, -1, 3)[rows, best]
        chosen[..., 2] += lift.reshape(batch, samples)[rows, best][:, None]
        updated = _add_to_heightmaps(heights[ok], chosen[ok], config)
        heights = heights.copy()
        heights[ok] = updated
        tops = np.where(ok, np.maximum(tops, np.where(ok, best_tops, -np.inf)), tops)
    return tops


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
    state.goal_filter, if set, must accept a goal before it is returned (the issue's "kept only if some
    sampled grasp reaches them"); candidates are offered to it cheapest first, `filter_chunk` at a time.
    Returns up to config.max_goals goals (config.goals_per_object per object),
    cost = estimated packing height [cm] above the box floor.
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
    downs = {index: facet_rotations(clouds[index]) for index in unpacked}
    sparse = {}
    for index in unpacked:
        take = min(len(clouds[index]), config.rollout_points)
        sparse[index] = clouds[index][rng.choice(len(clouds[index]), size=take, replace=False)]

    goals: list[Goal] = []
    for index in unpacked:
        displacements, tops = sample_placements(
            clouds[index], heights, config.candidates_per_object, rng, config, downs[index]
        )
        if len(tops) == 0:
            continue
        finals = np.maximum(tops, current_top)
        if config.lookahead:
            others = [(sparse[other], downs[other]) for other in unpacked if other != index]
            moved = (
                sparse[index] @ displacements[:, :3, :3].transpose(0, 2, 1) + displacements[:, None, :3, 3]
            )
            after = _add_to_heightmaps(np.broadcast_to(heights, (len(tops), *heights.shape)), moved, config)
            finals = np.maximum(finals, _greedy_final_heights(after, others, rng, config))
        costs_cm = 100.0 * (finals - config.box_floor_z)
        frame = state.frame(index)
        order = np.lexsort((tops, costs_cm))
        if state.goal_filter is None:
            chosen = order[: config.goals_per_object]
        else:
            # Cheapest first, a chunk at a time, until enough pass: the filter (robot IK and collision for
            # every grasp) is the expensive part, and the best few placements usually suffice.
            picked: list[int] = []
            for start in range(0, len(order), config.filter_chunk):
                chunk = order[start : start + config.filter_chunk]
                picked += [int(k) for k in chunk[state.keep(index, displacements[chunk] @ frame)]]
                if len(picked) >= config.goals_per_object:
                    break
            chosen = picked[: config.goals_per_object]
        goals += [state.goal_from_displacement(index, displacements[k], costs_cm[k]) for k in chosen]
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
