"""Training loops of the segmentation and completion networks (optax; jit applied to many steps at once).

Datasets live on the device; every jitted call runs `steps_per_call` optimiser steps with `lax.scan`, drawing
minibatches and augmentations (random yaw about the vertical, which gravity and the overhead camera leave
nearly invariant) inside the scan, so the host only shows progress.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import nnx, struct

from gpp.errors import GppError
from gpp.perception.completion import (
    CompleterParams,
    CompletionConfig,
    chamfer_distance,
    complete_raw,
    init_completer,
    within_beta,
)
from gpp.perception.segmentation import (
    SegmentationConfig,
    SegmenterParams,
    assignment_loss,
    init_segmenter,
    segment_logits,
)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimiser schedule of one training stage."""

    steps: int = 4000
    batch_size: int = 32
    steps_per_call: int = 100  # optimiser steps per jitted call (lax.scan)
    learning_rate: float = 1e-3
    warmup_steps: int = 100
    weight_decay: float = 0.0
    seed: int = 0
    max_seconds: float | None = None  # stop early (between calls) once training took this long
    # completer shape stage only: weight of the Chamfer loss's coverage half (true surface -> completion)
    # against its accuracy half (completion -> true surface); 1 = the symmetric Chamfer distance (DESIGN.md).
    # Ours: the shipped completer's test1 error is mostly uncovered true surface of tall objects; a
    # decoder-only CPU fine-tune found 2 no better than 1 (docs/perception.md, twenty-first session)
    coverage_weight: float = 1.0

    def __post_init__(self):
        if not (self.coverage_weight >= 0.0 and np.isfinite(self.coverage_weight)):
            raise GppError(f"coverage_weight must be a finite number >= 0, got {self.coverage_weight}")
        if self.batch_size < 1:
            raise GppError(f"batch_size must be at least 1, got {self.batch_size}")


@struct.dataclass
class TrainState:
    """Everything that changes during training: network state, optimiser state, PRNG key, step count."""

    state: nnx.State
    opt_state: optax.OptState
    key: jax.Array
    step: jax.Array


def make_optimizer(config: TrainConfig) -> optax.GradientTransformation:
    """Adam direction with gradient clipping at norm 1 (and decoupled weight decay); the learning rate is
    applied outside (see learning_rate), so that the schedule can follow wall-clock progress."""
    parts = [optax.clip_by_global_norm(1.0), optax.scale_by_adam()]
    if config.weight_decay:
        parts.append(optax.add_decayed_weights(config.weight_decay))
    return optax.chain(*parts)


def learning_rate(config: TrainConfig, steps_done: int, seconds: float) -> float:
    """Linear warm-up over warmup_steps, then cosine decay to 1 % of the peak over the run's progress,
    progress = max(steps_done / steps, seconds / max_seconds): a run with a time budget still anneals."""
    progress = steps_done / max(config.steps, 1)
    if config.max_seconds:
        progress = max(progress, seconds / config.max_seconds)
    warm = min(1.0, (steps_done + 1) / max(config.warmup_steps, 1))
    cosine = 0.5 * (1.0 + np.cos(np.pi * min(progress, 1.0)))
    return float(config.learning_rate * warm * (0.01 + 0.99 * cosine))


def _frozen(
    tx: optax.GradientTransformation, state: nnx.State, trainable: Callable[[tuple], bool]
) -> optax.GradientTransformation:
    """tx applied to the leaves whose path satisfies trainable; the others stay fixed."""
    labels = jax.tree_util.tree_map_with_path(
        lambda path, _: (
            "train" if trainable(tuple(getattr(k, "key", getattr(k, "name", k)) for k in path)) else "freeze"
        ),
        state,
    )
    return optax.multi_transform({"train": tx, "freeze": optax.set_to_zero()}, labels)


def random_yaw(points: jax.Array, centre: jax.Array, key: jax.Array) -> jax.Array:
    """points (..., 3) rotated by a uniform random angle about the vertical axis through centre (3,)."""
    angle = jax.random.uniform(key, (), minval=-jnp.pi, maxval=jnp.pi)
    c, s = jnp.cos(angle), jnp.sin(angle)
    rotation = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], points.dtype)
    return (points - centre) @ rotation.T + centre


def _augment_scene(points: jax.Array, key: jax.Array) -> jax.Array:
    k1, k2 = jax.random.split(key)
    centre = jnp.concatenate([jnp.mean(points[:, :2], axis=0), jnp.zeros(1, points.dtype)])
    return random_yaw(points, centre, k1) + 0.001 * jax.random.normal(k2, points.shape, points.dtype)


def _augment_object(partial_cloud: jax.Array, gt: jax.Array, key: jax.Array) -> tuple[jax.Array, jax.Array]:
    centre = jnp.concatenate([jnp.mean(partial_cloud[:, :2], axis=0), jnp.zeros(1, partial_cloud.dtype)])
    return random_yaw(partial_cloud, centre, key), random_yaw(gt, centre, key)


def conv_unroll(model_config: SegmentationConfig) -> bool:
    """Whether the trainer unrolls its steps for this segmenter: the height-map backbone on the CPU.

    XLA:CPU runs the U-Net's convolutions about 35x slower inside a loop than in straight-line code (measured
    on the 2-core development CPU, batch 8, image widths 16-128: 10.9 s against 0.31 s per step), so there
    the steps of a call are unrolled; other backends and the point backbone keep the loop (its matrix
    products lose nothing in it: 0.42 against 0.35 s per step)."""
    return model_config.backbone == "heightmap" and jax.default_backend() == "cpu"


def _fit(
    train_state: TrainState,
    loss_fn: Callable,
    tx: optax.GradientTransformation,
    arrays: tuple,
    augment: Callable,
    config: TrainConfig,
    progress: str | None,
    validate: Callable | None = None,
    validate_every: int = 10,
    unroll: bool = False,
    validate_initial: bool = False,
) -> tuple[TrainState, list[float]]:
    """Run config.steps optimiser steps of loss_fn(state, *batch) over the device arrays (leading axis =
    sample), config.steps_per_call at a time (fewer when config.max_seconds runs out first). Returns the
    final state and the mean loss of every call.

    With validate (TrainState -> float, lower is better), it is called every validate_every calls and after
    the last, and the state with the lowest value is returned instead of the final one (early stopping by
    model selection; the schedule still runs to the end). validate_initial: the starting state is a
    candidate too (fine-tuning from trained weights: if no step improves on it, it is kept).

    unroll: unroll each call's steps instead of looping over them (`lax.scan(unroll=...)`), for networks with
    convolutions on the CPU, where XLA runs a convolution inside a loop 30-40x slower (`conv_unroll`)."""
    num_samples = arrays[0].shape[0]

    @partial(jax.jit, static_argnums=2)
    def run(ts: TrainState, data: tuple, length: int, rate: jax.Array) -> tuple[TrainState, jax.Array]:
        def one_step(ts: TrainState, _):
            key, pick, aug = jax.random.split(ts.key, 3)
            idx = jax.random.randint(pick, (config.batch_size,), 0, num_samples)
            batch = augment(tuple(a[idx] for a in data), jax.random.split(aug, config.batch_size))
            loss, grads = jax.value_and_grad(loss_fn)(ts.state, *batch)
            updates, opt_state = tx.update(grads, ts.opt_state, ts.state)
            updates = jax.tree.map(lambda u: -rate * u, updates)
            return TrainState(optax.apply_updates(ts.state, updates), opt_state, key, ts.step + 1), loss

        ts, losses = jax.lax.scan(one_step, ts, None, length=length, unroll=length if unroll else 1)
        return ts, jnp.mean(losses)

    data = tuple(jnp.asarray(a) for a in arrays)
    history: list[float] = []
    calls = [config.steps_per_call] * (config.steps // config.steps_per_call)
    if config.steps % config.steps_per_call:
        calls.append(config.steps % config.steps_per_call)
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} steps"),
        TextColumn("loss {task.fields[loss]:.4f}"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
    )
    best: tuple[float, TrainState] | None = None
    checked_step = -1

    def check(ts: TrainState) -> None:
        nonlocal best, checked_step
        value = float(validate(ts))
        checked_step = int(ts.step)
        if best is None or value < best[0]:
            best = (value, ts)

    if validate is not None and validate_initial:
        check(train_state)
    with Progress(*columns, disable=progress is None) as bar:
        task = bar.add_task(progress or "", total=config.steps, loss=float("nan"))
        start = time.perf_counter()
        done = 0
        for index, length in enumerate(calls):
            elapsed = time.perf_counter() - start
            if config.max_seconds is not None and elapsed > config.max_seconds:
                break
            rate = jnp.float32(learning_rate(config, done, elapsed))
            train_state, loss = run(train_state, data, length, rate)
            done += length
            history.append(float(loss))
            bar.update(task, advance=length, loss=history[-1])
            if validate is not None and (index + 1) % max(validate_every, 1) == 0:
                check(train_state)
    if validate is not None:
        if checked_step != int(train_state.step):
            check(train_state)
        train_state = best[1]
    return train_state, history


def train_segmenter(
    model_config: SegmentationConfig,
    config: TrainConfig,
    points: np.ndarray,
    ids: np.ndarray,
    init: SegmenterParams | None = None,
    progress: str | None = "segmentation",
) -> tuple[SegmenterParams, dict]:
    """Train the segmentation network on scenes points (S, N, 3) world [m] with gt ids (S, N) int
    (object index 0..K-1, -1 background). Returns the params and {"loss": per-call means, "seconds"}."""
    if int(ids.max(initial=-1)) >= model_config.num_slots:
        raise GppError(
            f"scenes hold up to {int(ids.max()) + 1} objects but the network has "
            f"{model_config.num_slots} slots"
        )
    params = init or init_segmenter(model_config, config.seed)
    graphdef = params.graphdef

    def loss_fn(state, batch_points, batch_ids):
        p = SegmenterParams(state=state, graphdef=graphdef, config=model_config)
        logits = jax.vmap(segment_logits, in_axes=(None, 0))(p, batch_points)
        return jnp.mean(jax.vmap(assignment_loss)(logits, batch_ids))

    def augment(batch, keys):
        return jax.vmap(_augment_scene)(batch[0], keys), batch[1]

    tx = make_optimizer(config)
    ts = TrainState(
        params.state, tx.init(params.state), jax.random.key(config.seed), jnp.zeros((), jnp.int32)
    )
    start = time.perf_counter()
    ts, history = _fit(
        ts,
        loss_fn,
        tx,
        (points.astype(np.float32), ids.astype(np.int32)),
        augment,
        config,
        progress,
        unroll=conv_unroll(model_config),
    )
    return params.replace(state=ts.state), {
        "loss": history,
        "seconds": time.perf_counter() - start,
        "steps": int(ts.step),
    }


def _is_uncertainty(path: tuple) -> bool:
    return "uncertainty" in path


def train_completer(
    model_config: CompletionConfig,
    config: TrainConfig,
    partial_clouds: np.ndarray,
    gt_clouds: np.ndarray,
    stage: str,
    init: CompleterParams | None = None,
    progress: str | None = "completion",
    input_points: int | None = None,
) -> tuple[CompleterParams, dict]:
    """One training stage of the completion network on partial clouds (S, n, 3) and ground-truth clouds
    (S, G, 3), world [m].

    stage "shape": encoder + decoder on the symmetric Chamfer distance, uncertainty head frozen.
    stage "uncertainty": the uncertainty head on BCE against "nearest ground-truth point <= beta" for the
    (fixed) predicted points, encoder and decoder frozen.
    input_points: train on this many of each partial cloud's points (a random subset per step), e.g. on a
    CPU; the encoder's max pool makes the network accept any number of points at inference.
    """
    if stage not in ("shape", "uncertainty"):
        raise ValueError(f"unknown stage {stage!r}; valid stages: shape, uncertainty")
    params = init or init_completer(model_config, config.seed)
    graphdef = params.graphdef

    def loss_fn(state, batch_partial, batch_gt):
        p = CompleterParams(state=state, graphdef=graphdef, config=model_config)
        points, logits = jax.vmap(complete_raw, in_axes=(None, 0))(p, batch_partial)
        if stage == "shape":
            weight = config.coverage_weight
            return jnp.mean(jax.vmap(chamfer_distance, in_axes=(0, 0, None))(points, batch_gt, weight))
        labels = jax.vmap(within_beta, in_axes=(0, 0, None))(
            jax.lax.stop_gradient(points), batch_gt, model_config.beta
        )
        return jnp.mean(optax.sigmoid_binary_cross_entropy(logits, labels.astype(logits.dtype)))

    def augment(batch, keys):
        partial_batch, gt_batch = jax.vmap(_augment_object)(batch[0], batch[1], keys)
        if input_points is not None:  # a random subset per sample: cheaper steps, same surfaces
            order = jax.vmap(lambda k: jax.random.permutation(k, partial_batch.shape[1]))(keys)
            partial_batch = jnp.take_along_axis(partial_batch, order[:, :input_points, None], axis=1)
        return partial_batch, gt_batch

    trainable = _is_uncertainty if stage == "uncertainty" else (lambda path: not _is_uncertainty(path))
    tx = _frozen(make_optimizer(config), params.state, trainable)
    ts = TrainState(
        params.state, tx.init(params.state), jax.random.key(config.seed), jnp.zeros((), jnp.int32)
    )
    start = time.perf_counter()
    ts, history = _fit(
        ts,
        loss_fn,
        tx,
        (partial_clouds.astype(np.float32), gt_clouds.astype(np.float32)),
        augment,
        config,
        progress and f"{progress} ({stage})",
    )
    return params.replace(state=ts.state), {
        "loss": history,
        "seconds": time.perf_counter() - start,
        "steps": int(ts.step),
    }


def batched_apply(fn: Callable, params, inputs: np.ndarray, batch_size: int = 64) -> list:
    """Apply jitted fn(params, batch) over inputs (S, ...) in fixed-size batches (the last one padded);
    returns the host outputs per batch trimmed to S, as a list of pytrees of numpy arrays."""
    outputs = []
    total = inputs.shape[0]
    for start in range(0, total, batch_size):
        chunk = inputs[start : start + batch_size]
        pad = batch_size - len(chunk)
        if pad:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], pad, axis=0)])
        out = jax.tree.map(np.asarray, fn(params, jnp.asarray(chunk)))
        outputs.append(jax.tree.map(lambda x, n=batch_size - pad: x[:n], out))
    return outputs
