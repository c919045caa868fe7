"""Evaluation and post-hoc calibration of the perception networks on generated datasets (host loops over
jitted batched inference)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from gpp.perception.calibration import (
    auroc,
    binary_nll,
    expected_calibration_error,
    fit_platt,
    fit_temperature,
    golden_section,
)
from gpp.perception.completion import CompleterParams, Completion, complete, mirrored_baseline
from gpp.perception.metrics import completion_scores, score_segmentation
from gpp.perception.segmentation import SegmenterParams, matched_average, symmetry_logits
from gpp.perception.training import batched_apply

_symmetry_logits_batch = jax.jit(jax.vmap(symmetry_logits, in_axes=(None, 0)))
_matched_average_batch = jax.jit(jax.vmap(matched_average, in_axes=(0, None)))
_complete_batch = jax.jit(jax.vmap(complete, in_axes=(None, 0)))


def segmentation_logits(params: SegmenterParams, points: np.ndarray, batch_size: int = 64) -> np.ndarray:
    """Raw logits (S, R, N, K + 1) of scene clouds points (S, N, 3) world [m] under each of their R =
    config.symmetries grid symmetries (R = 1: the clouds as they are)."""
    return np.concatenate(batched_apply(_symmetry_logits_batch, params, points, batch_size))


def segmentation_probabilities(logits: np.ndarray, temperature: float, batch_size: int = 64) -> np.ndarray:
    """Probabilities (S, N, K + 1) from logits (S, R, N, K + 1) (or (S, N, K + 1), one view) at temperature
    (`gpp.perception.segmentation.matched_average`: slots of the R views matched, then averaged)."""
    stack = logits if logits.ndim == 4 else logits[:, None]
    parts = []
    for start in range(0, len(stack), batch_size):
        parts.append(np.asarray(_matched_average_batch(stack[start : start + batch_size], temperature)))
    return np.concatenate(parts) if parts else np.zeros((0, *stack.shape[2:]), np.float32)


def _scores(probs: np.ndarray, threshold: float, gt_ids: np.ndarray):
    """(certainty, labels, per-object IoU, per-point correctness) of probabilities (S, N, K + 1)."""
    probs = probs[..., :-1]
    certainty = probs.max(-1)
    labels = np.where(certainty >= threshold, probs.argmax(-1), -1)
    ious, correct = [], []
    for s in range(len(probs)):
        score = score_segmentation(probs[s], labels[s], gt_ids[s])
        ious.append(score.iou)
        correct.append(score.point_correct)
    iou = np.concatenate(ious) if ious else np.zeros(0)
    correct_all = np.concatenate(correct) if correct else np.zeros(0, bool)
    return certainty, labels, iou, correct_all


def segmentation_report(
    params: SegmenterParams, points: np.ndarray, gt_ids: np.ndarray, logits: np.ndarray | None = None
) -> tuple[dict, dict]:
    """Metrics of the segmenter on scenes points (S, N, 3) with gt ids (S, N), through the probabilities that
    `segment` gives (with config.symmetries > 1, averaged over the clouds' grid symmetries).

    Returns (metrics, arrays): metrics has mean_iou (over ground-truth objects, Hungarian-matched; unmatched
    objects count 0), found_fraction (objects with IoU >= 0.5), ece and auroc of U for predicting that the
    point's argmax slot is its object's matched slot, point_accuracy, counts; arrays has certainty and
    correct (all points), logits (S, R, N, K + 1; `segmentation_logits`).
    """
    if logits is None:
        logits = segmentation_logits(params, points)
    probs = segmentation_probabilities(logits, params.config.temperature)
    certainty, labels, iou, correct_all = _scores(probs, params.config.threshold, gt_ids)
    metrics = {
        "scenes": len(points),
        "objects": len(iou),
        "mean_iou": float(iou.mean()) if len(iou) else float("nan"),
        "found_fraction": float((iou >= 0.5).mean()) if len(iou) else float("nan"),
        "point_accuracy": float(correct_all.mean()) if len(correct_all) else float("nan"),
        "ece": expected_calibration_error(certainty.ravel(), correct_all),
        "auroc": auroc(certainty.ravel(), correct_all),
        "unlabeled_fraction": float((labels < 0).mean()) if labels.size else float("nan"),
    }
    return metrics, {"certainty": certainty.ravel(), "correct": correct_all, "logits": logits}


def calibrate_segmenter(params: SegmenterParams, points: np.ndarray, gt_ids: np.ndarray) -> SegmenterParams:
    """Fit the logit temperature on held-out scenes (binary NLL of U against correctness). With one view
    the argmax, hence correctness, does not depend on T (`fit_temperature`); with config.symmetries > 1
    the matched average does, so each T of the golden-section search on log T in [log 0.05, log 20]
    scores the averaged probabilities anew."""
    logits = segmentation_logits(params, points)
    if logits.shape[1] == 1:
        _, _, _, correct = _scores(segmentation_probabilities(logits, 1.0), params.config.threshold, gt_ids)
        temperature = fit_temperature(logits.reshape(-1, logits.shape[-1]), correct)
    else:

        def loss(log_t: float) -> float:
            probs = segmentation_probabilities(logits, float(np.exp(log_t)))
            certainty, _, _, correct = _scores(probs, params.config.threshold, gt_ids)
            return binary_nll(certainty.ravel(), correct)

        temperature = float(np.exp(golden_section(loss, np.log(0.05), np.log(20.0), iterations=30)))
    return params.replace(config=dataclasses.replace(params.config, temperature=temperature))


def completion_outputs(params: CompleterParams, partial: np.ndarray, batch_size: int = 64) -> Completion:
    """The completions (`complete`: points (C, M, 3) world [m], certainty, logits, observed (C, M)) of
    partial clouds (C, n, 3) world [m], as NumPy arrays."""
    outs = batched_apply(_complete_batch, params, partial, batch_size)
    return jax.tree.map(lambda *parts: np.concatenate([np.asarray(p) for p in parts]), *outs)


def completion_report(
    params: CompleterParams,
    partial: np.ndarray,
    gt: np.ndarray,
    baseline_seed: int = 0,
    baseline: bool = True,
) -> tuple[dict, dict]:
    """Metrics of the completer on partial clouds (C, n, 3) against ground-truth clouds (C, G, 3).

    metrics: chamfer_mm (mean over segments of the symmetric Chamfer distance), within_beta (fraction of
    completed points within beta of the ground truth), ece / auroc of the calibrated certainty for predicting
    within-beta, and the mirrored-partial baseline's chamfer_mm and within_beta.
    """
    out = completion_outputs(params, partial)
    points, logits, certainty, cfg = out.points, out.logits, out.certainty, params.config
    rng = np.random.default_rng(baseline_seed)
    chamfer, within, base_chamfer, base_within = [], [], [], []
    for c in range(len(partial)):
        score = completion_scores(points[c], gt[c], cfg.beta)
        chamfer.append(score["chamfer"])
        within.append(score["within_beta"])
        if baseline:
            base = completion_scores(mirrored_baseline(partial[c], cfg.num_points_out, rng), gt[c], cfg.beta)
            base_chamfer.append(base["chamfer"])
            base_within.append(base["within_beta"].mean())
    within_all = np.concatenate(within) if within else np.zeros(0, bool)
    metrics = {
        "segments": len(partial),
        "chamfer_mm": 1000.0 * float(np.mean(chamfer)) if chamfer else float("nan"),
        "within_beta": float(within_all.mean()) if len(within_all) else float("nan"),
        "ece": expected_calibration_error(certainty.ravel(), within_all),
        "auroc": auroc(certainty.ravel(), within_all),
        "baseline_chamfer_mm": 1000.0 * float(np.mean(base_chamfer)) if base_chamfer else float("nan"),
        "baseline_within_beta": float(np.mean(base_within)) if base_within else float("nan"),
    }
    arrays = {
        "certainty": certainty.ravel(),
        "correct": within_all,
        "logits": logits,
        "points": points,
        "observed": out.observed,
        "chamfer": np.asarray(chamfer),
    }
    if cfg.merge_observed:
        observed = out.observed.ravel()
        metrics["observed_fraction"] = float(observed.mean())
        kept = within_all[observed]
        metrics["observed_within_beta"] = float(kept.mean()) if len(kept) else float("nan")
    return metrics, arrays


def calibrate_completer(params: CompleterParams, partial: np.ndarray, gt: np.ndarray) -> CompleterParams:
    """Fit Platt scaling (scale, bias) of the uncertainty logits on held-out segments (on the network's own
    points), then, with config.merge_observed, the observed points' certainty: the fraction of the observed
    points kept in the completions that lie within beta of the ground truth (its maximum-likelihood value)."""
    config = params.config
    raw = params.replace(config=dataclasses.replace(config, merge_observed=False))
    _, arrays = completion_report(raw, partial, gt, baseline=False)
    scale, bias = fit_platt(arrays["logits"].ravel(), arrays["correct"])
    config = dataclasses.replace(config, calibration_scale=scale, calibration_bias=bias)
    if config.merge_observed:
        _, merged = completion_report(params.replace(config=config), partial, gt, baseline=False)
        observed = merged["observed"].ravel()
        if observed.any():
            fraction = float(merged["correct"][observed].mean())
            config = dataclasses.replace(config, observed_certainty=float(np.clip(fraction, 1e-3, 1 - 1e-3)))
    return params.replace(config=config)


def inference_speed(
    segmenter: SegmenterParams,
    completer: CompleterParams,
    batch_sizes: tuple[int, ...] = (1, 64),
    repeats: int = 5,
    seed: int = 0,
) -> list[dict]:
    """Throughput of jitted batched inference (scenes segmented/s, segments completed/s) at each batch
    size, beside the plain reference: the same number of inputs as batch-1 calls in a Python loop.
    Inputs are random clouds of the networks' input sizes (speed does not depend on the values)."""
    import time

    import jax.numpy as jnp

    from gpp.perception.segmentation import segment

    rng = np.random.default_rng(seed)
    rows = []
    for name, fn, params, n_points in (
        ("segmentation (scenes/s)", segment, segmenter, segmenter.config.num_points),
        ("completion (segments/s)", complete, completer, completer.config.num_points_in),
    ):
        batched = jax.jit(jax.vmap(fn, in_axes=(None, 0)))
        single = jax.jit(fn)
        for batch in batch_sizes:
            inputs = jnp.asarray(rng.uniform(-0.1, 0.1, (batch, n_points, 3)).astype(np.float32))
            jax.block_until_ready(batched(params, inputs))
            jax.block_until_ready(single(params, inputs[0]))
            start = time.perf_counter()
            for _ in range(repeats):
                jax.block_until_ready(batched(params, inputs))
            fast = batch * repeats / (time.perf_counter() - start)
            start = time.perf_counter()
            for _ in range(repeats):
                for b in range(batch):
                    jax.block_until_ready(single(params, inputs[b]))
            plain = batch * repeats / (time.perf_counter() - start)
            rows.append(
                {
                    "network": name,
                    "batch": batch,
                    "per_s": fast,
                    "reference_loop_per_s": plain,
                    "ratio": fast / plain,
                    "device": jax.devices()[0].device_kind,
                }
            )
    return rows
