"""Training, temperature calibration and scoring of the SP networks (gpp.perception.success).

Training reuses the perception trainer (gpp.perception.training: Adam, warm-up + cosine schedule, one
jitted lax.scan per call); the loss is the mean BCE of the logits against the judges' labels.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax

from gpp.errors import GppError
from gpp.perception.calibration import (
    auroc,
    binary_nll,
    expected_calibration_error,
    golden_section,
)
from gpp.perception.success import (
    SuccessConfig,
    SuccessParams,
    _logits_jit,
    batched,
    distinct_rows,
    init_success,
    input_features,
    predict_logits,
)
from gpp.perception.training import TrainConfig, TrainState, _fit, make_optimizer


def _augment_grasp(points: jax.Array, key: jax.Array) -> jax.Array:
    """Half a turn about the approach axis (x, y -> -x, -y) swaps the fingers: same grasp outcome. Columns
    after x, y, z (the point's certainty) are kept."""
    flip = jax.random.bernoulli(key)
    turned = jnp.ones(points.shape[-1]).at[:2].set(-1.0)
    sign = jnp.where(flip, turned, jnp.ones(points.shape[-1]))
    return points * sign


def _augment_place(points: jax.Array, key: jax.Array) -> jax.Array:
    """A yaw about the vertical through the bottom centre leaves a placement's stability unchanged."""
    angle = jax.random.uniform(key, (), minval=-jnp.pi, maxval=jnp.pi)
    c, s = jnp.cos(angle), jnp.sin(angle)
    rotation = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], points.dtype)
    return points.at[:, :3].set(points[:, :3] @ rotation.T)  # the certainty column (if any) stays


Augment = Callable[[jax.Array, jax.Array], jax.Array]  # (points, key) -> points


def _mirrored(augment: Augment) -> Augment:
    """`augment` and, with probability 1/2, the mirror x -> -x (ours). Grasps: through the fingers'
    mid-plane; the hand, its closing region and the antipodal and collision tests are symmetric under it, so
    the mirrored object in the mirrored grasp has the same outcome (with the half turn: the group {1, turn,
    mirror x, mirror y}). Places: through a vertical plane; resting stability is mirror-symmetric."""

    def both(points: jax.Array, key: jax.Array) -> jax.Array:
        augment_key, mirror_key = jax.random.split(key)
        mirror = jnp.where(jax.random.bernoulli(mirror_key), -1.0, 1.0)
        return augment(points, augment_key).at[:, 0].multiply(mirror)

    return both


_mirror_grasp = _mirrored(_augment_grasp)
_mirror_place = _mirrored(_augment_place)


_AUGMENT = {
    ("grasp", False): _augment_grasp,
    ("grasp", True): _mirror_grasp,
    ("place", False): _augment_place,
    ("place", True): _mirror_place,
}


def train_success(
    model_config: SuccessConfig,
    config: TrainConfig,
    inputs: np.ndarray,
    labels: np.ndarray,
    init: SuccessParams | None = None,
    progress: str | None = "SP",
    validation: tuple[np.ndarray, np.ndarray] | None = None,
    validate_every: int = 5,
    mirror: bool = False,
) -> tuple[SuccessParams, dict]:
    """Train an SP network on inputs (S, N, F) (success.network_inputs: the grasp_encoding / place_encoding
    points, F = 3, with the certainty column when the config asks, F = 4) and labels (S,)
    bool with BCE. Returns the params and {"loss": per-call means, "seconds", "steps"}.

    validation (inputs, labels): held-out samples whose BCE (raw logits, before temperature scaling) is
    measured every validate_every calls; the parameters with the lowest one are returned (early stopping by
    model selection: on the skewed SP labels the grasp network overfits long before the schedule ends), and
    the info gains "validation" [(step, bce), ...] and "selected_step". With `init` (fine-tuning trained
    weights) the starting parameters are validated too, so they are kept if no step improves on them.

    mirror (ours): also augment with the mirror x -> -x (`_mirror_grasp`, `_mirror_place`), beside the
    label-keeping turn (grasps) or yaw (places) that is always applied."""
    inputs = np.asarray(inputs, np.float32)
    labels = np.asarray(labels, np.float32)
    features = input_features(model_config)
    if inputs.ndim != 3 or inputs.shape[1:] != (model_config.num_points, features):
        raise GppError(
            f"SP {model_config.kind} inputs must have shape (S, {model_config.num_points}, {features}), "
            f"got {inputs.shape}"
        )
    if len(labels) != len(inputs) or len(inputs) == 0:
        raise GppError(f"need one label per input and at least one sample, got {len(inputs)}/{len(labels)}")
    if init is not None:
        # everything but the calibration and inference settings must match the network being fine-tuned
        settings = {"temperature", "compute_dtype", "label", "min_points"}
        fields = [f.name for f in dataclasses.fields(model_config) if f.name not in settings]
        differ = [f for f in fields if getattr(init.config, f) != getattr(model_config, f)]
        if differ:
            raise GppError(
                f"the SP {model_config.kind} network to fine-tune differs from the config in {differ}: "
                + ", ".join(f"{f} {getattr(init.config, f)} vs {getattr(model_config, f)}" for f in differ)
            )
    # a fine-tuned network is the start's weights under model_config: its label, gate and dtype settings
    # are the ones trained for (the start's would otherwise come back with the new weights)
    if init is not None:
        params = init.replace(config=model_config)
    else:
        params = init_success(model_config, config.seed)
    graphdef = params.graphdef
    augment_one = _AUGMENT[(model_config.kind, bool(mirror))]

    def loss_fn(state, batch_inputs, batch_labels):
        p = SuccessParams(state=state, graphdef=graphdef, config=model_config)
        logits = predict_logits(p, batch_inputs)
        return jnp.mean(optax.sigmoid_binary_cross_entropy(logits, batch_labels))

    def augment(batch, keys):
        return jax.vmap(augment_one)(batch[0], keys), batch[1]

    tx = make_optimizer(config)
    ts = TrainState(
        params.state, tx.init(params.state), jax.random.key(config.seed), jnp.zeros((), jnp.int32)
    )
    validate = None
    checks: list[list] = []  # [step, val BCE] of every validation
    if validation is not None:
        val_inputs = np.asarray(validation[0], np.float32)
        val_labels = np.asarray(validation[1], bool)
        if len(val_inputs) == 0 or len(val_inputs) != len(val_labels):
            raise GppError(
                f"SP validation needs one label per input and at least one sample, "
                f"got {len(val_inputs)}/{len(val_labels)}"
            )

        def validate(train_state: TrainState) -> float:
            logits = success_logits(params.replace(state=train_state.state), val_inputs)
            checks.append([int(train_state.step), binary_nll(probabilities(logits, 1.0), val_labels)])
            return checks[-1][1]

    start = time.perf_counter()
    ts, history = _fit(
        ts,
        loss_fn,
        tx,
        (inputs, labels),
        augment,
        config,
        progress,
        validate,
        validate_every,
        validate_initial=init is not None,
    )
    info = {"loss": history, "seconds": time.perf_counter() - start, "steps": int(ts.step)}
    if validate is not None:
        info["validation"] = checks
        info["selected_step"] = int(ts.step)
        info["steps"] = checks[-1][0]  # steps run; the returned state is selected_step
    return params.replace(state=ts.state), info


def success_logits(params: SuccessParams, inputs: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """Host: raw logits (S,) of inputs (S, N, 3)."""
    return batched(_logits_jit, params, inputs, batch_size)


def gate(params: SuccessParams, inputs: np.ndarray) -> np.ndarray:
    """(S,) bool: inputs with at least config.min_points distinct points (others get probability 0)."""
    if params.config.min_points <= 0:
        return np.ones(len(inputs), bool)
    counts = np.asarray(jax.jit(jax.vmap(distinct_rows))(jnp.asarray(inputs, jnp.float32)))
    return counts >= params.config.min_points


def probabilities(logits: np.ndarray, temperature: float, gated: np.ndarray | None = None) -> np.ndarray:
    """sigmoid(logits / T), zero where gated is False."""
    p = 1.0 / (1.0 + np.exp(-np.asarray(logits, np.float64) / temperature))
    if gated is not None:
        p = np.where(gated, p, 0.0)
    return p.astype(np.float32)


def fit_temperature(logits: np.ndarray, labels: np.ndarray) -> float:
    """Temperature T minimising the BCE of sigmoid(logit / T) on held-out (logits, labels): golden-section
    search on log T in [log 0.05, log 20] (temperature scaling, Guo et al. 2017)."""
    logits = np.asarray(logits, np.float64)
    labels = np.asarray(labels, bool)
    if len(logits) == 0:
        raise GppError("temperature calibration needs held-out samples")
    return float(
        np.exp(golden_section(lambda t: binary_nll(probabilities(logits, np.exp(t)), labels), -3.0, 3.0))
    )


def calibrate(params: SuccessParams, inputs: np.ndarray, labels: np.ndarray) -> SuccessParams:
    """params with config.temperature fitted on held-out inputs (S, N, 3) / labels (S,) (inputs below
    config.min_points are left out: their probability is 0 whatever T)."""
    kept = gate(params, inputs)
    temperature = fit_temperature(success_logits(params, inputs[kept]), np.asarray(labels)[kept])
    return params.replace(config=dataclasses.replace(params.config, temperature=temperature))


def success_scores(probability: np.ndarray, labels: np.ndarray, threshold: float = 0.95) -> dict:
    """Accuracy at 0.5, precision/recall at `threshold`, AUROC, ECE (15 bins of P(success)), BCE, counts,
    and the largest predicted probability.

    precision_at_threshold is NaN when no sample reaches the threshold (the paper's supplement reports
    precision at 0.95 on Test-1 and 0.90 on Test-2); max_probability then says how far the predictions are
    from it."""
    probability = np.asarray(probability, np.float64)
    labels = np.asarray(labels, bool)
    predicted = probability >= threshold
    positives = int(labels.sum())
    return {
        "n": int(len(labels)),
        "positive_rate": float(labels.mean()) if len(labels) else float("nan"),
        "accuracy": float(np.mean((probability >= 0.5) == labels)) if len(labels) else float("nan"),
        "threshold": float(threshold),
        "precision_at_threshold": float(labels[predicted].mean()) if predicted.any() else float("nan"),
        "recall_at_threshold": float(labels[predicted].sum() / positives) if positives else float("nan"),
        "predicted_at_threshold": int(predicted.sum()),
        "auroc": auroc(probability, labels) if 0 < positives < len(labels) else float("nan"),
        "ece": expected_calibration_error(probability, labels) if len(labels) else float("nan"),
        "bce": binary_nll(probability, labels) if len(labels) else float("nan"),
        "max_probability": float(probability.max()) if len(labels) else float("nan"),
    }
