"""Shape completion of one segmented object with per-point P(within beta of the surface) (paper IV-A).

The PCN variant of DESIGN.md: PCN encoder -> FC decoder 1024 -> 1024 -> 1024 x 3 points, and a second
decoder 1024 -> 1024 -> 1024 logits for the uncertainty. Input frame: x, y centred on the partial cloud's
mean, z measured from the table top; outputs are returned in the world frame.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx, struct

from gpp.errors import GppError, unknown_name
from gpp.frames import TABLE_Z
from gpp.geometry.cloud import farthest_point_indices
from gpp.perception.pointnet import PCNEncoder, SharedMLP

# "nearest ground-truth point <= beta" per task [m] (DESIGN.md "Completion"; reference code).
TASK_BETA = {"packing": 0.006, "canonical": 0.006, "bottles": 0.007, "blocks": 0.005}
_OUTPUT_UNIT = 0.1  # m per decoder output unit: keeps the initial outputs on the scale of objects


@dataclasses.dataclass(frozen=True)
class CompletionConfig:
    """Architecture and calibration of the completion network (stored as config.json)."""

    num_points_in: int = 1024  # reference code
    num_points_out: int = 1024  # reference code
    encoder_widths1: tuple[int, int] = (128, 256)  # reference code
    encoder_widths2: tuple[int, int] = (512, 1024)  # reference code
    decoder_widths: tuple[int, ...] = (1024, 1024)  # FC 1024 -> 1024 -> 1024 x 3 (reference code)
    uncertainty_widths: tuple[int, ...] = (1024, 1024)  # FC 1024 -> 1024 -> 1024 logits (reference code)
    beta: float = 0.006  # m: 0.006 packing/canonical, 0.007 bottles, 0.005 blocks (reference code)
    calibration_scale: float = 1.0  # certainty = sigmoid(scale * logit + bias), fitted on held-out data
    calibration_bias: float = 0.0
    task: str = "packing"
    # Ours, an inference setting: the completion is a farthest-point sample of num_points_out points of the
    # union of the network's points and the observed segment (the sensed points lie on the surface; PoinTr
    # and others likewise join the input to the prediction). Observed points get the certainty
    # observed_certainty, fitted on held-out data (the fraction of kept observed points within beta).
    merge_observed: bool = False
    observed_certainty: float = 1.0

    @classmethod
    def for_task(cls, task: str, **overrides) -> CompletionConfig:
        """The reference code's beta for a task name."""
        if task not in TASK_BETA:
            raise unknown_name("task", task, list(TASK_BETA))
        return cls(beta=TASK_BETA[task], task=task, **overrides)


class CompletionNet(nnx.Module):
    """Normalised partial cloud (n, 3) -> (points (M, 3) normalised frame [m], logits (M,))."""

    def __init__(self, config: CompletionConfig, *, rngs: nnx.Rngs):
        self.num_out = config.num_points_out
        self.encoder = PCNEncoder(3, config.encoder_widths1, config.encoder_widths2, rngs=rngs)
        feature = config.encoder_widths2[-1]
        self.decoder = SharedMLP(
            (feature, *config.decoder_widths, 3 * config.num_points_out), rngs=rngs, last_linear=True
        )
        self.uncertainty = SharedMLP(
            (feature, *config.uncertainty_widths, config.num_points_out), rngs=rngs, last_linear=True
        )

    def __call__(self, partial: jax.Array) -> tuple[jax.Array, jax.Array]:
        feature = self.encoder(partial / _OUTPUT_UNIT)
        points = self.decoder(feature).reshape(self.num_out, 3) * _OUTPUT_UNIT
        return points, self.uncertainty(feature)


@struct.dataclass
class CompleterParams:
    """A split completion network: the array state (pytree) plus its static graph and config."""

    state: nnx.State
    graphdef: nnx.GraphDef = struct.field(pytree_node=False)
    config: CompletionConfig = struct.field(pytree_node=False)


class Completion(struct.PyTreeNode):
    """Result for one segment.

    points: (M, 3) float32, completed cloud, world frame [m].
    certainty: (M,) float32, calibrated P(point within beta of the true surface).
    logits: (M,) float32, raw uncertainty-head logits (before calibration; for an observed point, the logit
        that calibrates to observed_certainty).
    observed: (M,) bool, the point is a point of the observed segment (config.merge_observed), not the
        network's.
    """

    points: jax.Array
    certainty: jax.Array
    logits: jax.Array
    observed: jax.Array


def init_completer(config: CompletionConfig, seed: int = 0) -> CompleterParams:
    """Fresh network parameters for config."""
    graphdef, state = nnx.split(CompletionNet(config, rngs=nnx.Rngs(seed)))
    return CompleterParams(state=state, graphdef=graphdef, config=config)


def input_origin(partial: jax.Array) -> jax.Array:
    """Origin (3,) of the network frame for a partial cloud (n, 3) world [m]: x, y mean, z = table top."""
    return jnp.concatenate([jnp.mean(partial[:, :2], axis=0), jnp.array([TABLE_Z], partial.dtype)])


def complete_raw(params: CompleterParams, partial: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(points (M, 3) world [m], raw logits (M,)) of one partial cloud (n, 3) world [m]."""
    origin = input_origin(partial)
    points, logits = nnx.merge(params.graphdef, params.state)(partial - origin)
    return points + origin, logits


def complete(params: CompleterParams, segment_cloud: jax.Array) -> Completion:
    """Complete one segment (n, 3) world frame [m] (n = config.num_points_in for the trained density).

    Pure in params and cloud: `jax.vmap(complete, in_axes=(None, 0))` completes a batch of segments.
    """
    config = params.config
    points, logits = complete_raw(params, segment_cloud)
    certainty = jax.nn.sigmoid(config.calibration_scale * logits + config.calibration_bias)
    observed = jnp.zeros(points.shape[0], bool)
    if config.merge_observed:
        sensed = jnp.asarray(segment_cloud, points.dtype)
        n = sensed.shape[0]
        c = jnp.clip(config.observed_certainty, 1e-6, 1.0 - 1e-6)
        sensed_logit = (jnp.log(c) - jnp.log1p(-c) - config.calibration_bias) / config.calibration_scale
        points = jnp.concatenate([points, sensed])
        certainty = jnp.concatenate([certainty, jnp.full(n, config.observed_certainty, certainty.dtype)])
        logits = jnp.concatenate([logits, jnp.full(n, sensed_logit, logits.dtype)])
        observed = jnp.concatenate([observed, jnp.ones(n, bool)])
        keep = farthest_point_indices(points, config.num_points_out)
        points, certainty, logits, observed = points[keep], certainty[keep], logits[keep], observed[keep]
    return Completion(points=points, certainty=certainty, logits=logits, observed=observed)


def pairwise_sq_dist(a: jax.Array, b: jax.Array) -> jax.Array:
    """Squared distances (n, m) between a: (n, 3) and b: (m, 3)."""
    return jnp.maximum(jnp.sum(a * a, -1)[:, None] + jnp.sum(b * b, -1)[None, :] - 2.0 * a @ b.T, 0.0)


def nearest_distance(a: jax.Array, b: jax.Array) -> jax.Array:
    """Distance (n,) [m] from each point of a: (n, 3) to its nearest point of b: (m, 3)."""
    return jnp.sqrt(jnp.min(pairwise_sq_dist(a, b), axis=1) + 1e-12)


def chamfer_distance(a: jax.Array, b: jax.Array, coverage_weight: float = 1.0) -> jax.Array:
    """Symmetric Chamfer distance [m]: mean of the two directed mean nearest-neighbour distances.

    coverage_weight (ours, a training option): the weight of the backward half (b -> a; with a the completion
    and b the ground truth, how well the completion covers the true surface) against the forward half;
    (forward + w backward) / (1 + w), so 1 is the symmetric distance of DESIGN.md and of every metric."""
    d2 = pairwise_sq_dist(a, b)
    forward = jnp.mean(jnp.sqrt(jnp.min(d2, axis=1) + 1e-12))
    backward = jnp.mean(jnp.sqrt(jnp.min(d2, axis=0) + 1e-12))
    return (forward + coverage_weight * backward) / (1.0 + coverage_weight)


def within_beta(points: jax.Array, gt_points: jax.Array, beta: float) -> jax.Array:
    """(M,) bool: the uncertainty head's target, nearest ground-truth point within beta [m]."""
    return nearest_distance(points, gt_points) <= beta


def mirrored_baseline(partial: np.ndarray, num_points: int, rng: np.random.Generator) -> np.ndarray:
    """The trivial completion (num_points, 3) world [m]: the partial cloud plus its mirror image through the
    vertical axis at the partial cloud's x, y mean (point reflection in x, y), resampled to num_points."""
    partial = np.asarray(partial, dtype=np.float64)
    if len(partial) == 0:
        raise GppError("cannot complete an empty segment")
    centre = partial[:, :2].mean(axis=0)
    mirror = partial.copy()
    mirror[:, :2] = 2.0 * centre - mirror[:, :2]
    both = np.concatenate([partial, mirror])
    return both[rng.choice(len(both), num_points, replace=len(both) < num_points)]
