"""Instance segmentation of a scene cloud into K object slots with per-point certainty (paper IV-A).

BoNet-style interface: a scene cloud (N, 3) -> an (N, K) matrix of per-point probabilities over K object
slots; label = argmax, U = row max, points with U below the task's threshold unlabeled. The network is a
light DGCNN (two edge convolutions over the k-NN graph, a global max-pooled feature) with K object slots
plus one background slot, trained through an exact optimal assignment between slots and ground-truth objects.
`SegmentationConfig.backbone = "heightmap"` (ours) replaces the point network by a 2D U-Net over a top-down
height map of the cloud (`HeightmapNet`), with the same interface, slots and loss.
"""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx, struct

from gpp.errors import GppError, unknown_name
from gpp.frames import TABLE_Z
from gpp.perception.pointnet import EdgeConv, SharedMLP, knn_indices

# Per-task number of slots and unlabeled threshold (DESIGN.md "Segmentation"; reference code).
TASK_SLOTS = {"packing": 6, "canonical": 6, "bottles": 4, "blocks": 6}
TASK_THRESHOLD = {"packing": 0.60, "canonical": 0.60, "bottles": 0.75, "blocks": 0.80}
BACKBONES = ("dgcnn", "heightmap")
SYMMETRIES = (1, 4, 8)  # SegmentationConfig.symmetries: none, quarter turns, quarter turns and mirror images
# (quarter turns, mirrored) of each symmetry of the square about the cloud's box centre, in the order used
_GRID_SYMMETRIES = tuple((turns, mirror) for mirror in (False, True) for turns in range(4))


@dataclasses.dataclass(frozen=True)
class SegmentationConfig:
    """Architecture and inference settings of the segmentation network (stored as config.json)."""

    num_slots: int = 6  # K: 6 packing/canonical, 4 bottles (reference code)
    num_points: int = 2048  # points resampled from the scene cloud (reference code)
    threshold: float = 0.60  # unlabeled below this row max: 0.60 packing/canonical, 0.75 bottles, 0.80 blocks
    k_neighbours: int = 16  # k-NN graph of the edge convolutions
    edge_widths: tuple[int, ...] = (64, 64)  # first edge convolution
    edge2_width: int = 64  # second edge convolution
    global_width: int = 512  # max-pooled scene feature
    head_widths: tuple[int, ...] = (256, 128)  # per-point head before the K+1 logits
    temperature: float = 1.0  # logit temperature, fitted on held-out data (calibration)
    task: str = "packing"
    # Ours, not the reference's: append local shape features of each point's k-NN neighbourhood to the input
    # (`local_shape_features`), so that the creases between touching objects are visible to the first layer.
    local_shape: bool = False
    # Ours, not the reference's: "dgcnn" (the edge-convolution network above) or "heightmap" (the cloud
    # rasterised into a top-down height map of grid_cells x grid_cells cells of cell_m, centred on the
    # cloud's bounding box; a 2D U-Net with image_widths channels per level; each point reads its cell's
    # feature and adds its own features in a per-point head of head_widths). The height map shows the height
    # steps and gaps between touching objects to a convolution (`HeightmapNet`).
    backbone: str = "dgcnn"
    grid_cells: int = 96  # heightmap: cells per side (96 x 4 mm = 0.38 m, the workspace and its margins)
    cell_m: float = 0.004  # heightmap: cell size [m]
    image_widths: tuple[int, ...] = (32, 64, 128, 256)  # heightmap: U-Net channels per level (halving)
    # Ours: test-time augmentation over the symmetries of the square grid about the cloud's box centre (1:
    # none, 4: quarter turns, 8: quarter turns and their mirror images). Each transformed cloud's slots are
    # matched to the untransformed cloud's by the exact assignment on soft overlaps and the probabilities
    # averaged (`segment_probabilities`); the temperature is fitted with the same averaging. The box's
    # turns and mirror images map the height map's cells onto cells, so no resampling is involved.
    symmetries: int = 1

    def __post_init__(self) -> None:
        if self.backbone not in BACKBONES:
            raise unknown_name("segmentation backbone", self.backbone, list(BACKBONES))
        if self.backbone == "heightmap" and self.grid_cells % 2 ** (len(self.image_widths) - 1):
            raise GppError(
                f"grid_cells ({self.grid_cells}) must be divisible by 2^{len(self.image_widths) - 1} "
                f"for a U-Net of {len(self.image_widths)} levels"
            )
        if self.symmetries not in SYMMETRIES:
            valid = [str(n) for n in SYMMETRIES]
            raise unknown_name("number of test-time symmetries", str(self.symmetries), valid)
        if not 1 <= self.num_slots <= 7:
            raise GppError(
                f"num_slots must be in 1..7 (exact assignment enumerates K! permutations), "
                f"got {self.num_slots}"
            )

    @classmethod
    def for_task(cls, task: str, **overrides) -> SegmentationConfig:
        """The reference code's K and threshold for a task name."""
        if task not in TASK_SLOTS:
            raise unknown_name("task", task, list(TASK_SLOTS))
        return cls(num_slots=TASK_SLOTS[task], threshold=TASK_THRESHOLD[task], task=task, **overrides)


def _conv(a: int, b: int, rngs: nnx.Rngs, strides: int = 1) -> nnx.Conv:
    return nnx.Conv(a, b, (3, 3), strides=strides, padding="SAME", rngs=rngs)


class HeightmapNet(nnx.Module):
    """features of one cloud (N, C) -> logits (N, K + 1) through a top-down height map (ours; backbone
    "heightmap").

    The points are binned by x, y (feature columns 3-4: metric, centred on the bounding box) into a square
    grid; each cell holds occupancy, the highest and the mean height of its points. A U-Net (two 3 x 3
    convolutions per level, stride-2 convolutions down, nearest upsampling and skip connections up) gives
    every cell a feature; a point takes its cell's feature, its own input features and its depth below the
    cell's top, and a per-point MLP gives the K + 1 logits. Points outside the grid read its border cells.
    """

    def __init__(self, config: SegmentationConfig, *, rngs: nnx.Rngs):
        self.cells = config.grid_cells
        self.cell = config.cell_m / 0.1  # in the features' 0.1 m units
        w = config.image_widths
        self.down = nnx.List(
            [
                nnx.List(
                    [
                        _conv(3 if i == 0 else w[i - 1], w[i], rngs, 1 if i == 0 else 2),
                        _conv(w[i], w[i], rngs),
                    ]
                )
                for i in range(len(w))
            ]
        )
        self.up = nnx.List(
            [
                nnx.List([_conv(w[i + 1] + w[i], w[i], rngs), _conv(w[i], w[i], rngs)])
                for i in range(len(w) - 1)
            ]
        )
        self.head = SharedMLP(
            (w[0] + feature_width(config) + 1, *config.head_widths, config.num_slots + 1),
            rngs=rngs,
            last_linear=True,
        )

    def __call__(self, features: jax.Array) -> jax.Array:
        g = self.cells
        xy = features[:, 3:5] / self.cell + g / 2
        ij = jnp.clip(jnp.floor(xy).astype(jnp.int32), 0, g - 1)
        flat = ij[:, 0] * g + ij[:, 1]
        z = features[:, 5]
        count = jnp.zeros(g * g).at[flat].add(1.0)
        top = jnp.full(g * g, -jnp.inf).at[flat].max(z)
        top = jnp.where(count > 0, top, 0.0)
        mean = jnp.zeros(g * g).at[flat].add(z) / jnp.maximum(count, 1.0)
        image = jnp.stack([(count > 0).astype(z.dtype), top, mean], axis=-1).reshape(g, g, 3)
        skips = []
        x = image
        for first, second in self.down:
            x = jax.nn.relu(second(jax.nn.relu(first(x))))
            skips.append(x)
        for (first, second), skip in zip(reversed(self.up), reversed(skips[:-1]), strict=True):
            x = jnp.repeat(jnp.repeat(x, 2, axis=0), 2, axis=1)
            x = jax.nn.relu(second(jax.nn.relu(first(jnp.concatenate([x, skip], axis=-1)))))
        cell_feature = x.reshape(g * g, -1)[flat]
        below_top = (top[flat] - z)[:, None]
        return self.head(jnp.concatenate([cell_feature, features, below_top], axis=-1))


class SegmentationNet(nnx.Module):
    """features of one cloud (N, C) (C = 6, 13 with local_shape) -> logits (N, K + 1); the last slot is
    background (table, box walls)."""

    def __init__(self, config: SegmentationConfig, *, rngs: nnx.Rngs):
        self.k_neighbours = config.k_neighbours
        self.edge1 = EdgeConv(feature_width(config), config.edge_widths, rngs=rngs)
        self.edge2 = EdgeConv(config.edge_widths[-1], (config.edge2_width,), rngs=rngs)
        local = config.edge_widths[-1] + config.edge2_width
        self.to_global = SharedMLP((local, config.global_width), rngs=rngs)
        self.head = SharedMLP(
            (local + config.global_width, *config.head_widths, config.num_slots + 1),
            rngs=rngs,
            last_linear=True,
        )

    def __call__(self, features: jax.Array) -> jax.Array:
        neighbours = knn_indices(features[:, 3:6], min(self.k_neighbours, features.shape[0]))
        e1 = self.edge1(features, neighbours)
        e2 = self.edge2(e1, neighbours)
        local = jnp.concatenate([e1, e2], axis=-1)
        pooled = jnp.max(self.to_global(local), axis=0)
        return self.head(
            jnp.concatenate([local, jnp.broadcast_to(pooled, (local.shape[0], pooled.shape[0]))], axis=-1)
        )


@struct.dataclass
class SegmenterParams:
    """A split segmentation network: the array state (pytree) plus its static graph and config."""

    state: nnx.State
    graphdef: nnx.GraphDef = struct.field(pytree_node=False)
    config: SegmentationConfig = struct.field(pytree_node=False)


class Segmentation(struct.PyTreeNode):
    """Result for one cloud of N points.

    probs: (N, K) float32, P(point belongs to slot k); rows sum to 1 - P(background).
    labels: (N,) int32, argmax slot, -1 where certainty < threshold (unlabeled).
    certainty: (N,) float32, U = row max of probs.
    """

    probs: jax.Array
    labels: jax.Array
    certainty: jax.Array


def init_segmenter(config: SegmentationConfig, seed: int = 0) -> SegmenterParams:
    """Fresh network parameters for config."""
    net = HeightmapNet if config.backbone == "heightmap" else SegmentationNet
    graphdef, state = nnx.split(net(config, rngs=nnx.Rngs(seed)))
    return SegmenterParams(state=state, graphdef=graphdef, config=config)


def feature_width(config: SegmentationConfig) -> int:
    """Number of input columns of the network for config."""
    return 6 + (LOCAL_SHAPE_WIDTH if config.local_shape else 0)


LOCAL_SHAPE_WIDTH = 7


def local_shape_features(cloud: jax.Array, k: int) -> jax.Array:
    """(N, 7) shape of each point's k-NN neighbourhood in a cloud (N, 3) [m] (ours; `local_shape`).

    Columns 0-5: the normal's outer product n n^T (xx, yy, zz, and the off-diagonals times sqrt 2), which does
    not depend on the sign of the normal, so no viewpoint is needed to orient it; column 6: the surface
    variation lambda_0 / (lambda_0 + lambda_1 + lambda_2) of the neighbourhood covariance, times 3 (0 on a
    plane, 1 for an isotropic blob), high on the creases where two touching objects meet.
    """
    k = min(k, cloud.shape[0])
    nbr = cloud[knn_indices(cloud, k)] / 0.01  # (N, k, 3) [cm]: well-scaled covariances in float32
    centred = nbr - jnp.mean(nbr, axis=1, keepdims=True)
    values, vectors = jnp.linalg.eigh(jnp.einsum("nki,nkj->nij", centred, centred) / k)
    n = vectors[:, :, 0]
    root2 = jnp.sqrt(2.0)
    outer = jnp.stack(
        [
            n[:, 0] ** 2,
            n[:, 1] ** 2,
            n[:, 2] ** 2,
            root2 * n[:, 0] * n[:, 1],
            root2 * n[:, 0] * n[:, 2],
            root2 * n[:, 1] * n[:, 2],
        ],
        axis=-1,
    )
    values = jnp.maximum(values, 0.0)
    variation = 3.0 * values[:, 0] / jnp.maximum(jnp.sum(values, axis=-1), 1e-12)
    return jnp.concatenate([outer, variation[:, None]], axis=-1)


def scene_features(cloud: jax.Array, config: SegmentationConfig | None = None) -> jax.Array:
    """Network input of one scene cloud (N, 3) world frame [m] -> (N, feature_width(config)).

    Columns 0-2: min-max normalised xyz in [0, 1] per axis (DESIGN.md); columns 3-5: metric xyz in units of
    0.1 m, x, y centred on the bounding box, z above the table (keeps the absolute scale and the k-NN metric);
    with config.local_shape, columns 6-12: `local_shape_features` over config.k_neighbours neighbours.
    """
    lo, hi = jnp.min(cloud, axis=0), jnp.max(cloud, axis=0)
    normalised = (cloud - lo) / jnp.maximum(hi - lo, 1e-6)
    centre = jnp.array([0.5, 0.5, 0.0]) * (lo + hi) + jnp.array([0.0, 0.0, TABLE_Z])
    columns = [normalised, (cloud - centre) / 0.1]
    if config is not None and config.local_shape:
        columns.append(local_shape_features(cloud, config.k_neighbours))
    return jnp.concatenate(columns, axis=-1)


def segment_logits(params: SegmenterParams, cloud: jax.Array) -> jax.Array:
    """Raw logits (N, K + 1) of one cloud (N, 3) world frame [m], before the temperature."""
    return nnx.merge(params.graphdef, params.state)(scene_features(cloud, params.config))


def grid_symmetry(cloud: jax.Array, turns: int, mirror: bool) -> jax.Array:
    """cloud (N, 3) mirrored in x (if mirror), then turned by turns quarter turns about z, both about the
    centre of its x, y bounding box (which stays put, so the height map's cells map onto cells)."""
    lo, hi = jnp.min(cloud[:, :2], axis=0), jnp.max(cloud[:, :2], axis=0)
    centre = 0.5 * (lo + hi)
    x, y = cloud[:, 0] - centre[0], cloud[:, 1] - centre[1]
    if mirror:
        x = -x
    for _ in range(turns % 4):
        x, y = -y, x
    return jnp.stack([x + centre[0], y + centre[1], cloud[:, 2]], axis=-1)


def symmetry_logits(params: SegmenterParams, cloud: jax.Array) -> jax.Array:
    """Raw logits (R, N, K + 1) of the cloud under each of its R = config.symmetries grid symmetries (the
    first is the identity)."""
    clouds = jnp.stack([grid_symmetry(cloud, t, m) for t, m in _GRID_SYMMETRIES[: params.config.symmetries]])
    return jax.vmap(segment_logits, in_axes=(None, 0))(params, clouds)


def matched_average(logits: jax.Array, temperature: jax.Array | float) -> jax.Array:
    """Probabilities (N, K + 1) from the logits (R, N, K + 1) of R views of one cloud: softmax(logits / T)
    of each, its K object slots permuted to best overlap the first view's (exact, over all K!
    assignments, by the summed inner products of the slots' point probabilities), then the mean over
    views. R = 1 is the plain softmax."""
    probs = jax.nn.softmax(logits / temperature, axis=-1)
    if probs.shape[0] == 1:
        return probs[0]
    k = probs.shape[-1] - 1
    perms = jnp.asarray(_permutations(k))  # (K!, K); row 0 is the identity

    def matched(view: jax.Array) -> jax.Array:
        overlap = probs[0, :, :k].T @ view[:, :k]  # (slot of view 0, slot of this view)
        best = perms[jnp.argmax(jnp.sum(overlap[jnp.arange(k)[None, :], perms], axis=-1))]
        return jnp.concatenate([view[:, best], view[:, k:]], axis=-1)

    return jnp.mean(jax.vmap(matched)(probs), axis=0)


def segment_probabilities(params: SegmenterParams, cloud: jax.Array) -> jax.Array:
    """Calibrated probabilities (N, K + 1) of one cloud over the K slots and background (with
    config.symmetries > 1: averaged over the cloud's grid symmetries, `matched_average`)."""
    return matched_average(symmetry_logits(params, cloud), params.config.temperature)


def segment(params: SegmenterParams, cloud: jax.Array) -> Segmentation:
    """Segment one scene cloud (N, 3) world frame [m] (N = config.num_points for the trained density).

    Pure in params and cloud: `jax.vmap(segment, in_axes=(None, 0))` segments a batch of scenes.
    """
    probs = segment_probabilities(params, cloud)[:, :-1]
    certainty = jnp.max(probs, axis=-1)
    labels = jnp.where(certainty >= params.config.threshold, jnp.argmax(probs, axis=-1), -1)
    return Segmentation(probs=probs, labels=labels.astype(jnp.int32), certainty=certainty)


def _permutations(num_slots: int) -> np.ndarray:
    """All assignments (K!, K): row p gives, for ground-truth object g, its slot perms[p, g]."""
    return np.array(list(itertools.permutations(range(num_slots))), dtype=np.int32)


def assignment_loss(logits: jax.Array, gt_ids: jax.Array, dice_weight: float = 1.0) -> jax.Array:
    """Loss of one scene under the optimal slot <-> object assignment (BoNet-style, exact).

    logits: (N, K + 1) raw network output; gt_ids: (N,) int, ground-truth object index in 0..K-1 or -1 for
    background. The assignment minimises, over all K! permutations, the summed per-object cost (mean
    cross-entropy of the object's points under the slot + 1 - soft Dice); it is held fixed for the gradient.
    Returns the mean point cross-entropy against the assigned targets + dice_weight * mean (1 - Dice) of the
    present objects. Invariant to relabelling the ground-truth objects.
    """
    num_slots = logits.shape[-1] - 1
    log_probs = jax.nn.log_softmax(logits, axis=-1)
    probs = jnp.exp(log_probs[:, :num_slots])
    onehot = (gt_ids[:, None] == jnp.arange(num_slots)[None, :]).astype(logits.dtype)  # (N, G)
    counts = jnp.sum(onehot, axis=0)
    present = counts > 0
    ce = -(log_probs[:, :num_slots].T @ onehot) / jnp.maximum(counts, 1.0)  # (slot, object)
    inter = probs.T @ onehot
    dice = 2.0 * inter / (jnp.sum(probs, axis=0)[:, None] + counts[None, :] + 1e-6)
    cost = jnp.where(present[None, :], ce + 1.0 - dice, 0.0)
    perms = jnp.asarray(_permutations(num_slots))
    totals = jnp.sum(cost[perms, jnp.arange(num_slots)[None, :]], axis=-1)
    slot_of_object = jax.lax.stop_gradient(perms[jnp.argmin(totals)])
    targets = jnp.where(gt_ids >= 0, slot_of_object[jnp.clip(gt_ids, 0)], num_slots)
    point_ce = -jnp.take_along_axis(log_probs, targets[:, None], axis=-1)[:, 0]
    matched_dice = dice[slot_of_object, jnp.arange(num_slots)]
    dice_loss = jnp.sum(jnp.where(present, 1.0 - matched_dice, 0.0)) / jnp.maximum(jnp.sum(present), 1)
    return jnp.mean(point_ce) + dice_weight * dice_loss


def resample_indices(n: int, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (num_points,) into n points: all points (in random order) padded by random repeats when
    n < num_points, else a random subset without repetition."""
    if n <= 0:
        raise GppError("cannot resample an empty cloud")
    if n >= num_points:
        return rng.choice(n, num_points, replace=False)
    return np.concatenate([rng.permutation(n), rng.integers(0, n, num_points - n)])


def segment_cloud(
    params: SegmenterParams, cloud: np.ndarray, seed: int = 0, segment_fn=None
) -> dict[str, np.ndarray]:
    """Host helper: segment a scene cloud of any size (n, 3) world frame [m].

    Resamples to config.num_points, segments, and gives every original point the result of its nearest
    resampled point. Returns numpy arrays probs (n, K), labels (n,), certainty (n,).
    segment_fn: an already jitted `segment` (default: jax.jit(segment)).
    """
    from scipy.spatial import cKDTree

    cloud = np.asarray(cloud, dtype=np.float32)
    if cloud.ndim != 2 or cloud.shape[1] != 3:
        raise GppError(f"scene cloud must have shape (n, 3), got {cloud.shape}")
    idx = resample_indices(len(cloud), params.config.num_points, np.random.default_rng(seed))
    out = (segment_fn or jax.jit(segment))(params, jnp.asarray(cloud[idx]))
    _, nearest = cKDTree(cloud[idx]).query(cloud)
    probs = np.asarray(out.probs)[nearest]
    certainty = probs.max(axis=1)
    labels = np.where(certainty >= params.config.threshold, probs.argmax(axis=1), -1).astype(np.int32)
    return {"probs": probs, "labels": labels, "certainty": certainty}
