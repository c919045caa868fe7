"""The real collaborators of Algorithm 1: the geometry samplers, the batched cost scorer, the UR5's
feasibility matrix and motion planner, adapted to the Protocols of `gpp.planning.regrasp`.

Per-object work that does not change across iterations (antipodal point pairs, support facets, the padded
cloud, MC shape samples, voxelised obstacles, collision checkers) is computed once and cached on the
adapter, keyed by the identity of the object's arrays.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import numpy as np

from gpp.costs.inputs import make_object_cloud
from gpp.costs.mc import sample_columns, sample_shapes
from gpp.costs.presets import CostPreset, get_preset
from gpp.costs.scoring import DEFAULT_COSTS, CostConfig, score_grasps_and_places, uncommitted_key
from gpp.geometry.antipodal import AntipodalConfig, antipodal_test
from gpp.geometry.cloud import pad_cloud, voxel_downsample
from gpp.geometry.collision import hand_collides
from gpp.geometry.grasps import (
    DEFAULT_GRASP_SAMPLER,
    GraspSamplerConfig,
    HandDraws,
    PairFrames,
    SampledRounds,
    antipodal_ok,
    pair_frames,
    sample_in_rounds,
    sampler_pairs,
)
from gpp.geometry.placements import placements_from_poses, sample_temporary_places, support_facets
from gpp.planning.regrasp import Components, CostWeights, MotionResult, ObjectFrameCloud
from gpp.robot.collision import CollisionConfig, make_obstacles
from gpp.robot.feasibility import feasibility_matrix
from gpp.robot.kinematics import HOME_Q

_KEY_DATA = jax.jit(jax.random.key_data)  # one fast-path call instead of an eager unwrap


def _seed(key: jax.Array) -> np.ndarray:
    """A numpy seed from a jax key (the host samplers take np Generators)."""
    return np.asarray(_KEY_DATA(key)).astype(np.uint64).reshape(-1)


class _IdentityCache:
    """A cache keyed by the identity of an array; holds the array so that its id cannot be reused."""

    def __init__(self) -> None:
        self._items: dict[int, tuple[Any, Any]] = {}

    def get(self, array: Any, make: Any) -> Any:
        hit = self._items.get(id(array))
        if hit is None or hit[0] is not array:
            hit = (array, make())
            self._items[id(array)] = hit
        return hit[1]


NO_PACKING_BOX = CollisionConfig(packing_box=False)  # canonical, bottles, blocks scenes
_SAMPLE_SHAPES = jax.jit(sample_shapes, static_argnames=("config",))
_SAMPLE_COLUMNS = jax.jit(sample_columns)  # a call of its own: its outputs are laid out row by row


COLLISION_CHUNK = 1024  # candidate poses per hand-collision call (one compiled shape)
ANTIPODAL_CHUNK = 256  # collision-free candidates per antipodal call (one compiled shape)
FUSED_CHUNK = 4096  # candidate poses per fused collision + antipodal call (accelerators)


def fused_checks_by_default() -> bool:
    """True on accelerators: test every candidate in one fused call per chunk (few launches and host
    syncs); on the CPU two stages (collision, then antipodal on the survivors only) do less arithmetic."""
    return jax.default_backend() != "cpu"


@functools.partial(jax.jit, static_argnames=("gripper",))
def _hand_hits(voxels, voxel_mask, poses, gripper):
    """(B,) the finger/palm boxes hit the voxelised cloud (`gpp.geometry.collision.hand_collides`)."""
    return jax.vmap(lambda pose: hand_collides(voxels, voxel_mask, pose, gripper))(poses)


@functools.partial(jax.jit, static_argnames=("config",))
def _fused_ok(points, normals, mask, voxels, voxel_mask, poses, config: AntipodalConfig):
    """(B,) antipodal and collision-free, both tests on every pose in one call."""

    def one(pose):
        free = ~hand_collides(voxels, voxel_mask, pose, config.gripper)
        return free & antipodal_test(points, normals, mask, pose, config).antipodal

    return jax.vmap(one)(poses)


def _bucket(n: int) -> int:
    return max(64, 1 << int(np.ceil(np.log2(max(n, 1)))))


def _chunked(fn: Any, poses: np.ndarray, chunk: int, *args: Any) -> np.ndarray:
    """fn(*args, poses) over (B, 4, 4) float32 poses in calls of exactly `chunk` poses (the last padded
    with identities), so that the jitted fn compiles once. -> (B,) bool. Every chunk is dispatched before
    the first answer is read, so an accelerator runs them back to back with one wait instead of one per
    chunk."""
    return _in_blocks(fn, len(poses), chunk, lambda rows, out: np.copyto(out, poses[rows]), *args)[0]


def _built_and_chunked(fn: Any, draws: HandDraws, chunk: int, *args: Any) -> tuple[np.ndarray, np.ndarray]:
    """`_chunked` on the poses of `draws`, each block built (float32) just before it is dispatched, so that
    an accelerator checks one block while the host builds the next (ours: the mug's 20-iteration plans
    spent a third of their sampling building hands before the first call). -> ((B,) bool answers,
    (B, 4, 4) float32 poses, the same numbers as `draws.poses()` rounded)."""
    return _in_blocks(fn, len(draws), chunk, lambda rows, out: draws.poses(rows, out=out), *args)


def _in_blocks(fn: Any, n: int, chunk: int, fill: Any, *args: Any) -> tuple[np.ndarray, np.ndarray]:
    """fn(*args, block) over n poses in blocks of exactly `chunk` (the last padded with identities), each
    block's rows written by `fill(rows slice, out (rows, 4, 4) float32)` just before it is dispatched; the
    answers are read after every block is dispatched. -> ((n,) bool, (n, 4, 4) float32 poses)."""
    poses = np.empty((-(-n // chunk) * chunk, 4, 4), np.float32)
    poses[n:] = np.eye(4, dtype=np.float32)
    out = []
    for start in range(0, n, chunk):
        stop = min(start + chunk, n)
        fill(slice(start, stop), poses[start:stop])
        out.append(fn(*args, poses[start : start + chunk]))
    answers = np.concatenate([np.asarray(o) for o in out])[:n] if out else np.zeros(0, bool)
    return answers, poses[:n]


def check_grasp_poses(
    padded_points: np.ndarray,
    padded_normals: np.ndarray,
    mask: np.ndarray,
    padded_voxels: np.ndarray | tuple[jax.Array, jax.Array, jax.Array],
    voxel_mask: np.ndarray,
    poses: np.ndarray | HandDraws,
    config: AntipodalConfig,
    needed: int | None = None,
    fused: bool = False,
) -> np.ndarray:
    """(B, 4, 4) candidate hand poses -> (B,) bool antipodal and collision-free, the check of
    `gpp.geometry.grasps.check_grasps` in two stages: the hand-collision test (about 10x cheaper) on every
    candidate, then the antipodal test on the collision-free ones in candidate order, stopping once
    `needed` have passed (later candidates are answered False; None: test all). Same answers as testing
    both on every candidate up to the `needed`-th accepted one; fixed chunk shapes, so each kernel
    compiles once. fused: both tests on every candidate in calls of `FUSED_CHUNK` (accelerators). poses may
    be a round's `HandDraws`: its poses are then built block by block, each block dispatched before the next
    is built (the same answers). padded_voxels: (V, 3), or `PreparedCloud.voxel_columns` (same answers)."""
    if fused:
        fn = functools.partial(_fused_ok, config=config)
        args = (padded_points, padded_normals, mask, padded_voxels, voxel_mask)
        if isinstance(poses, HandDraws):
            return _built_and_chunked(fn, poses, FUSED_CHUNK, *args)[0]
        return _chunked(fn, np.asarray(poses, np.float32), FUSED_CHUNK, *args)
    hits = functools.partial(_hand_hits, gripper=config.gripper)
    if isinstance(poses, HandDraws):
        collides, poses = _built_and_chunked(hits, poses, COLLISION_CHUNK, padded_voxels, voxel_mask)
    else:
        poses = np.asarray(poses, np.float32)
        collides = _chunked(hits, poses, COLLISION_CHUNK, padded_voxels, voxel_mask)
    free = ~collides
    ok = np.zeros(len(poses), bool)
    survivors = np.flatnonzero(free)
    antipodal = functools.partial(antipodal_ok, config=config)
    found = 0
    for start in range(0, len(survivors), ANTIPODAL_CHUNK):
        if needed is not None and found >= needed:
            break
        block = survivors[start : start + ANTIPODAL_CHUNK]
        ok[block] = _chunked(antipodal, poses[block], ANTIPODAL_CHUNK, padded_points, padded_normals, mask)
        found += int(ok[block].sum())
    return ok


class PreparedCloud(NamedTuple):
    """A cloud as the planner's grasp sampler uses it, built once per object (`prepare_cloud`): the points
    and normals (N, 3) float32, their padded copies and mask, the padded 5 mm collision voxels and mask,
    the sampler's point pairs (P, 2) and their hand frames (`pair_frames`). The padded arrays are jax arrays
    on the default device, put there once, so that the per-round checks do not transfer them again; the
    padded voxels are kept as their three (V,) coordinate columns, which the collision checks read
    (`hand_columns`: 1.3x faster than the (V, 3) rows on the CPU, the same answers)."""

    points: np.ndarray
    normals: np.ndarray
    padded_points: jax.Array
    padded_normals: jax.Array
    mask: jax.Array
    voxel_columns: tuple[jax.Array, jax.Array, jax.Array]
    voxel_mask: jax.Array
    pairs: np.ndarray
    frames: PairFrames


def prepare_cloud(
    points: np.ndarray,
    normals: np.ndarray,
    rng: np.random.Generator,
    config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
    pairs: np.ndarray | None = None,
) -> PreparedCloud:
    """(N, 3) points and normals -> `PreparedCloud`; pairs: `sampler_pairs` (computed from rng if None)."""
    points = np.asarray(points, np.float32)
    normals = np.asarray(normals, np.float32)
    padded_points, mask, padded_normals = pad_cloud(points, _bucket(len(points)), normals)
    voxels = voxel_downsample(points, config.collision_voxel)
    padded_voxels, voxel_mask = pad_cloud(voxels, _bucket(len(voxels)))
    if pairs is None:
        pairs = sampler_pairs(points, normals, rng, config, voxels=voxels)
    pairs = np.asarray(pairs)
    columns = tuple(np.ascontiguousarray(padded_voxels[:, j]) for j in range(3))
    on_device = jax.device_put((padded_points, padded_normals, mask, columns, voxel_mask))
    return PreparedCloud(points, normals, *on_device, pairs, pair_frames(points, pairs))


def sample_grasp_rounds(
    prepared: PreparedCloud,
    n: int,
    rng: np.random.Generator,
    config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
    acceptance: float | None = None,
    fused: bool | None = None,
    max_candidates: int | None = None,
) -> SampledRounds:
    """`gpp.geometry.grasps.sample_grasps` without contacts: the same rounds and random draws, so the same
    (<= n, 4, 4) hand poses for the same rng, pairs and `acceptance` (tested), checked by
    `check_grasp_poses` (collision first, fixed shapes): about 40x faster per round than the geometry
    sampler here. acceptance: the prior for sizing the first round, max_candidates: the call's cap (see
    `sample_in_rounds`); fused: `check_grasp_poses`'s mode (None: `fused_checks_by_default()`); both
    modes keep the same grasps."""
    fused = fused_checks_by_default() if fused is None else fused
    if n <= 0 or len(prepared.pairs) == 0:
        return SampledRounds(np.zeros((0, 4, 4)), None, 0, 0, 0)
    return sample_in_rounds(
        prepared.points,
        prepared.pairs,
        n,
        rng,
        config,
        lambda poses, needed: (
            check_grasp_poses(
                prepared.padded_points,
                prepared.padded_normals,
                prepared.mask,
                prepared.voxel_columns,
                prepared.voxel_mask,
                poses,
                config.antipodal,
                needed,
                fused,
            ),
            None,
        ),
        acceptance=acceptance,
        max_candidates=max_candidates,
        frames=prepared.frames,
        check_draws=True,
    )


def sample_grasp_poses(
    points: np.ndarray,
    normals: np.ndarray,
    n: int,
    rng: np.random.Generator,
    pairs: np.ndarray,
    config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER,
    acceptance: float | None = None,
) -> np.ndarray:
    """(<= n, 4, 4) poses of `sample_grasp_rounds` on a cloud with precomputed `sampler_pairs`."""
    return sample_grasp_rounds(
        prepare_cloud(points, normals, rng, config, pairs), n, rng, config, acceptance
    ).poses


class GeometrySampler:
    """Grasp and temporary-place samplers of `gpp.geometry` with per-object caches.

    Grasps: the sampler of `gpp.geometry.grasps` (`sample_grasp_rounds`; the padded cloud, voxels and
    point pairs prepared once per object), with each call's first round sized from the acceptance that
    the previous call on the same object measured, and, once the object has n grasps from earlier calls,
    at most `config.max_candidates_per_grasp * n` candidates per call (the first grasps decide whether a
    plan exists; later ones only refine its cost); fewer than n found are padded with invalid rows so
    shapes stay static. Places: `sample_temporary_places` with the support facets computed once per object.
    The caches are keyed by the identity of the object's point array (the planner makes one per plan), so
    a plan's draws depend only on its seed.
    """

    def __init__(self, config: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER) -> None:
        self.config = config
        self._prepared = _IdentityCache()
        self._facets = _IdentityCache()

    def grasps(self, key: jax.Array, cloud: ObjectFrameCloud, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(key, cloud, n) -> obj_from_hand (n, 4, 4), valid (n,)."""
        rng = np.random.default_rng(_seed(key))
        entry = self._prepared.get(
            cloud.points, lambda: {"cloud": prepare_cloud(cloud.points, cloud.normals, rng, self.config)}
        )
        found_before = entry.get("found", 0)
        cap = None
        if found_before >= n:
            cap = int(np.ceil(self.config.max_candidates_per_grasp * n))
        rounds = sample_grasp_rounds(
            entry["cloud"], n, rng, self.config, entry.get("acceptance"), max_candidates=cap
        )
        if rounds.acceptance is not None:
            entry["acceptance"] = rounds.acceptance
        entry["found"] = found_before + len(rounds.poses)
        found = rounds.poses
        poses = np.tile(np.eye(4), (n, 1, 1))
        valid = np.zeros(n, dtype=bool)
        k = min(n, len(found))
        poses[:k] = found[:k]
        valid[:k] = True
        return poses, valid

    def places(self, key: jax.Array, cloud: ObjectFrameCloud, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(key, cloud, n) -> world_from_obj (n, 4, 4) temporary placements, valid (n,)."""
        facets = self._facets.get(cloud.points, lambda: support_facets(cloud.points))
        rng = np.random.default_rng(_seed(key))
        placements = sample_temporary_places(cloud.points, n, rng, facets=facets)
        poses = np.tile(np.eye(4), (n, 1, 1))
        valid = np.zeros(n, dtype=bool)
        k = min(n, len(placements))
        poses[:k] = placements.placed_from_cloud[:k]
        valid[:k] = True
        return poses, valid


class BatchedScorer:
    """`gpp.costs.scoring.score_grasps_and_places` for one preset: one jitted call per iteration.

    MC shape samples are drawn once per object (from the first key it sees) and reused by every
    iteration, so costs of different iterations compare the same shape samples. `reference=True` evaluates
    the costs with the costs helper's NumPy reference loops instead (for benchmarks).
    """

    def __init__(
        self,
        preset: str | CostPreset,
        config: CostConfig = DEFAULT_COSTS,
        sp: Any = None,
        reference: bool = False,
    ) -> None:
        self.preset = get_preset(preset)
        self.config = config
        self.sp = sp
        self.reference = reference
        # a row's cost does not depend on the other rows scored with it (tested bit for bit for gq, mc, mc+gq,
        # cu), so the planner may score only an iteration's valid grasps; not sp, whose grasp network runs the
        # grasps in chunks sorted by their closing-region sizes, which moves costs in the last bit
        self.rows_independent = not self.preset.needs_sp
        self._inputs_cache = _IdentityCache()

    def _make_inputs(self, key: jax.Array, cloud: ObjectFrameCloud):
        padded, uncertainties = make_object_cloud(
            cloud.points, cloud.normals, cloud.uncertainty, cloud.segmentation
        )
        samples = columns = None
        if self.preset.needs_samples:
            samples = _SAMPLE_SHAPES(uncommitted_key(key), padded, uncertainties, config=self.config.mc)
            columns = _SAMPLE_COLUMNS(samples)
        return (padded, uncertainties), samples, columns

    def _inputs(self, key: jax.Array, cloud: ObjectFrameCloud):
        return self._inputs_cache.get(cloud.points, lambda: self._make_inputs(key, cloud))

    def __call__(
        self, key: jax.Array, cloud: ObjectFrameCloud, obj_from_hand: np.ndarray, world_from_obj: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.preset.name == "none" or (not self.preset.grasp and not self.preset.place):
            return np.zeros(len(obj_from_hand)), np.zeros(len(world_from_obj))
        (padded, uncertainties), samples, columns = self._inputs(key, cloud)
        triangles = None
        if "cu" in self.preset.place and len(world_from_obj):
            triangles = placements_from_poses(cloud.points, world_from_obj).support_triangles
            triangles = np.where(
                triangles < 0, 0, triangles
            )  # padding placements: any triangle, masked later
        if self.reference:
            from gpp.costs.reference import np_score

            sample_arrays = None
            if samples is not None:
                sample_arrays = tuple(np.asarray(a) for a in samples)
            grasp_costs, place_costs, _, _ = np_score(
                self.preset,
                cloud.points,
                cloud.normals,
                cloud.uncertainty,
                cloud.segmentation,
                obj_from_hand,
                world_from_obj,
                triangles,
                sample_arrays,
                self.config,
            )
            return np.asarray(grasp_costs), np.asarray(place_costs)
        scores = score_grasps_and_places(
            self.preset,
            padded,
            uncertainties,
            obj_from_hand,
            world_from_obj,
            triangles,
            key=key,
            config=self.config,
            samples=samples,
            sample_columns=columns,
            sp=self.sp,
        )
        return np.asarray(scores.grasp_costs), np.asarray(scores.place_costs)


class RobotFeasibility:
    """`gpp.robot.feasibility_matrix` with obstacle clouds voxelised once (`make_obstacles`)."""

    def __init__(
        self,
        q_reference: np.ndarray | tuple[float, ...] = HOME_Q,
        collision: CollisionConfig = NO_PACKING_BOX,
    ) -> None:
        self.q_reference = np.asarray(q_reference, np.float32)
        self.collision = collision
        self._obstacles = _IdentityCache()

    def obstacles(self, points: np.ndarray) -> np.ndarray:
        """(M, 3) world points -> the voxelised, padded obstacle array of `make_obstacles` (cached)."""
        return self._obstacles.get(
            points, lambda: make_obstacles([np.asarray(points, np.float64).reshape(-1, 3)])
        )

    def __call__(
        self, obj_from_hand: np.ndarray, world_from_obj: np.ndarray, obstacles: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        feasible, q = feasibility_matrix(
            np.asarray(obj_from_hand, np.float32),
            np.asarray(world_from_obj, np.float32),
            self.obstacles(obstacles),
            self.q_reference,
            config=self.collision,
        )
        return np.asarray(feasible), np.asarray(q)


class RobotMotion:
    """`gpp.robot.motion.plan_motion`, reusing one collision checker per scene and per held-object size."""

    def __init__(self, feasibility: RobotFeasibility, config: Any = None) -> None:
        from gpp.robot.motion import MotionConfig

        self.feasibility = feasibility
        self.config = MotionConfig() if config is None else config
        self._checkers = _IdentityCache()

    def __call__(
        self, q_from: np.ndarray, q_to: np.ndarray, obstacles: np.ndarray, held: np.ndarray | None
    ) -> MotionResult:
        import jax.numpy as jnp

        from gpp.robot.motion import StateChecker, plan_motion

        voxelised = self.feasibility.obstacles(obstacles)
        per_scene = self._checkers.get(obstacles, dict)
        slot = -1 if held is None else len(held)
        checker = per_scene.get(slot)
        if checker is None:
            checker = StateChecker(
                voxelised, self.feasibility.collision, attached_hand=held, batch=self.config.segment_batch
            )
            per_scene[slot] = checker
        elif held is not None:
            checker.attached = jnp.asarray(held, jnp.float32)  # same shape: the compiled kernel is reused
        plan = plan_motion(
            q_from,
            q_to,
            voxelised,
            self.config,
            self.feasibility.collision,
            attached_hand=held,
            checker=checker,
        )
        return MotionResult(bool(plan.found), np.asarray(plan.waypoints))


@dataclasses.dataclass(frozen=True)
class ComponentOptions:
    """Options of `default_components`.

    task_weight: w4 of Eq. 6 (None: the preset's, 0 in the reference code's cost comparisons).
    reference_costs: score with the NumPy reference loops (benchmarks).
    motion_planning: include the OMPL motion planner (the planner config can still switch it off).
    packing_box: the packing task's box is in the scene (arm, hand and closing region are checked against it).
    """

    cost_config: CostConfig = DEFAULT_COSTS
    grasp_sampler: GraspSamplerConfig = DEFAULT_GRASP_SAMPLER
    task_weight: float | None = None
    reference_costs: bool = False
    motion_planning: bool = True
    q_start: tuple[float, ...] = HOME_Q  # the arm's configuration when planning starts [rad]
    packing_box: bool = False  # True for the packing task only (gpp.sim.world layouts)

    @classmethod
    def for_task(cls, task: str, **overrides: Any) -> ComponentOptions:
        """Options of a task's scene: the packing box is present in "packing" only."""
        return cls(packing_box=task == "packing", **overrides)


def cost_weights(cost: str | CostPreset, task_weight: float | None = None) -> CostWeights:
    """The search-side part of a preset: w1, w4 (the preset's unless `task_weight`), and whether it is
    the "none" cost (first plan found)."""
    preset = get_preset(cost)
    task = preset.task if task_weight is None else float(task_weight)
    return CostWeights(preset.name, step=preset.step, task=task, first_plan=preset.name == "none")


def default_components(
    cost: str | CostPreset, options: ComponentOptions = ComponentOptions(), sp: Any = None
) -> Components:
    """The real components for a cost preset (name in `gpp.costs.presets.PRESETS`; unknown -> GppError).

    sp: `gpp.costs.sp.SPModels` for the "sp" cost.
    """
    preset = get_preset(cost)
    sampler = GeometrySampler(options.grasp_sampler)
    collision = dataclasses.replace(NO_PACKING_BOX, packing_box=options.packing_box)
    feasibility = RobotFeasibility(np.asarray(options.q_start), collision)
    return Components(
        sample_grasps=sampler.grasps,
        sample_places=sampler.places,
        score=BatchedScorer(preset, options.cost_config, sp, options.reference_costs),
        feasibility=feasibility,
        plan_motion=RobotMotion(feasibility) if options.motion_planning else None,
        weights=cost_weights(preset, options.task_weight),
        q_start=np.asarray(options.q_start, np.float64),
    )
