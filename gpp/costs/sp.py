"""SP cost slot: grasp / place success probabilities from learned predictors (issue 7 trains them).

A predictor is any callable `(params, inputs) -> probabilities`. The inputs are the paper's encodings
(DESIGN.md): a grasp is the 128 cloud points in its closing region in the hand frame; a place is the
object's cloud at the placement with its bottom centre at the origin.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from gpp.costs.inputs import ObjectCloud
from gpp.errors import GppError
from gpp.geometry.antipodal import closing_region_input
from gpp.geometry.gripper import DEFAULT_GRIPPER, GripperConfig

Predictor = Callable[[Any, jnp.ndarray], jnp.ndarray]

GRASP_INPUT_POINTS = 128  # DESIGN.md


@dataclasses.dataclass(frozen=True)
class SPModels:
    """The two success predictors and their parameters.

    grasp: (params, (G, 128, 3) hand-frame points) -> (G,) P(grasp succeeds).
    place: (params, (P, N, 3) placed points, bottom centre at the origin) -> (P,) P(place stable).
    With grasp_certainty / place_certainty the inputs have a 4th column: each row's completion certainty.
    """

    grasp: Predictor
    grasp_params: Any
    place: Predictor
    place_params: Any
    # True when the grasp predictor's output does not change when repeated input rows are dropped (a
    # max-pool encoder such as the shipped PCN networks): on the CPU it then runs on only as many rows as
    # the closing region has distinct points (CPU_GRASP_ROW_BUCKETS). Leave False for other predictors.
    grasp_ignores_repeats: bool = False
    # True when a predictor reads each input row's completion certainty (Ubar) as a 4th column (an SP network
    # with `SuccessConfig.certainty_input`, ours); the scorer then passes the cloud's certainties
    grasp_certainty: bool = False
    place_certainty: bool = False


def grasp_input(
    cloud: ObjectCloud, world_from_hand: jnp.ndarray, gripper: GripperConfig = DEFAULT_GRIPPER
) -> jnp.ndarray:
    """(128, 3) hand-frame points of the cloud inside the closing region of one grasp: every inside point
    in index order, repeated cyclically to fill 128 rows, or an even subset of 128 when more are inside
    (`closing_region_rows`, the SP training data's encoding); zeros when the region is empty."""
    return grasp_input_and_count(cloud, world_from_hand, gripper)[0]


def grasp_input_and_count(
    cloud: ObjectCloud,
    world_from_hand: jnp.ndarray,
    gripper: GripperConfig = DEFAULT_GRIPPER,
    certainty: jnp.ndarray | None = None,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """grasp_input and the () int32 number of cloud points inside the closing region. certainty: (N,)
    per-point completion certainty; given, the input gains it as a 4th column, (128, 4)."""
    picked, count, rows = closing_region_input(
        world_from_hand, cloud.points, cloud.mask, gripper.closing_half_extents, GRASP_INPUT_POINTS
    )
    if certainty is not None:
        picked = jnp.concatenate([picked, jnp.where(count > 0, certainty[rows], 0.0)[:, None]], axis=-1)
    return picked, count


def place_input(
    cloud: ObjectCloud, placed_from_cloud: jnp.ndarray, certainty: jnp.ndarray | None = None
) -> jnp.ndarray:
    """(N, 3) cloud at the placement with its bottom centre (x, y of the bounding-box centre, lowest z) at
    the origin; padding rows repeat the first valid point so max-pool encoders ignore them. certainty: (N,)
    per-point completion certainty; given, a 4th column (N, 4) (padding rows: the first valid point's)."""
    placed = cloud.points @ placed_from_cloud[:3, :3].T + placed_from_cloud[:3, 3]
    big = 1e3
    lo = jnp.min(jnp.where(cloud.mask[:, None], placed, big), axis=0)
    hi = jnp.max(jnp.where(cloud.mask[:, None], placed, -big), axis=0)
    origin = jnp.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2]])
    first = jnp.argmax(cloud.mask)
    out = jnp.where(cloud.mask[:, None], placed, placed[first]) - origin
    if certainty is None:
        return out
    return jnp.concatenate([out, jnp.where(cloud.mask, certainty, certainty[first])[:, None]], axis=-1)


# On the CPU the grasp network runs over the grasps in chunks of this many (`jax.lax.map`): a (G * 128, 1024)
# float32 activation of all 500 grasps at once leaves the caches; chunks of 50 were 1.4x (float32) to 2.9x
# (bfloat16) faster on the 2-core CPU (docs/planning.md). On accelerators the whole batch is one call.
CPU_GRASP_CHUNK = 50
# Row counts the grasp network runs on, on the CPU, for a predictor that ignores repeated rows (ours): a
# closing region with c inside points fills its 128 input rows by repeating them cyclically, so rows
# 0..min(c, 128)-1 already hold every distinct point, and a max-pool network gives the same output on them.
# The grasps are sorted by c, and each chunk of CPU_GRASP_CHUNK runs on the smallest bucket that holds its
# largest c (one `lax.switch` branch per bucket). The network's cost is linear in the rows.
CPU_GRASP_ROW_BUCKETS = (16, 32, 48, 64, 80, 96, 112, GRASP_INPUT_POINTS)


def _certainty_of(flag: bool, certainty: jnp.ndarray | None, kind: str) -> jnp.ndarray | None:
    if not flag:
        return None
    if certainty is None:
        raise GppError(f"this SP {kind} predictor reads the points' completion certainty: pass certainty=")
    return certainty


def sp_grasp_probability(
    models: SPModels,
    cloud: ObjectCloud,
    world_from_hand: jnp.ndarray,
    certainty: jnp.ndarray | None = None,
) -> jnp.ndarray:
    """(G, 4, 4) grasps -> (G,) predicted success probabilities. certainty: (N,) the cloud's completion
    certainty (Ubar), read by a predictor with models.grasp_certainty."""
    column = _certainty_of(models.grasp_certainty, certainty, "grasp")
    inputs, counts = jax.vmap(lambda pose: grasp_input_and_count(cloud, pose, certainty=column))(
        world_from_hand
    )
    n, n_rows = inputs.shape[:2]

    def run(chunk: jnp.ndarray) -> jnp.ndarray:
        return jnp.asarray(models.grasp(models.grasp_params, chunk)).reshape(-1)

    if jax.default_backend() != "cpu" or n <= CPU_GRASP_CHUNK:
        return run(inputs)
    pad = -n % CPU_GRASP_CHUNK
    if models.grasp_ignores_repeats:
        rows = jnp.minimum(counts, n_rows)
        buckets = tuple(b for b in CPU_GRASP_ROW_BUCKETS if b < n_rows) + (n_rows,)
    else:  # every grasp on all its rows: one bucket, and the stable sort keeps the grasps in order
        rows = jnp.full(n, n_rows)
        buckets = (n_rows,)
    # sorted by rows; the padding repeats the grasp with the fewest, so it never raises a chunk's bucket
    order = jnp.argsort(rows, stable=True)
    order = jnp.concatenate([order, jnp.full((pad,), order[0])])
    chunks = inputs[order].reshape(-1, CPU_GRASP_CHUNK, *inputs.shape[1:])
    need = jnp.max(rows[order].reshape(-1, CPU_GRASP_CHUNK), axis=1)
    which = jnp.searchsorted(jnp.asarray(buckets), need)
    branches = [lambda chunk, b=b: run(chunk[:, :b]) for b in buckets]
    out = jax.lax.map(lambda args: jax.lax.switch(args[0], branches, args[1]), (which, chunks))
    return jnp.zeros(n, out.dtype).at[order[:n]].set(out.reshape(-1)[:n])


def sp_place_probability(
    models: SPModels,
    cloud: ObjectCloud,
    placed_from_cloud: jnp.ndarray,
    certainty: jnp.ndarray | None = None,
) -> jnp.ndarray:
    """(P, 4, 4) placements -> (P,) predicted stability probabilities (certainty: as sp_grasp_probability)."""
    column = _certainty_of(models.place_certainty, certainty, "place")
    inputs = jax.vmap(lambda pose: place_input(cloud, pose, column))(placed_from_cloud)
    return jnp.asarray(models.place(models.place_params, inputs)).reshape(-1)
