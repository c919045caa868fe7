"""Calibration of per-point certainties: expected calibration error, AUROC, reliability diagrams, and the
post-hoc fits (segmentation temperature, completion Platt scaling) applied to held-out data."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def expected_calibration_error(confidence: np.ndarray, correct: np.ndarray, num_bins: int = 15) -> float:
    """ECE: sum over equal-width confidence bins of (bin weight) * |accuracy - mean confidence|.

    confidence: (n,) in [0, 1]; correct: (n,) bool.
    """
    confidence = np.asarray(confidence, dtype=np.float64).ravel()
    correct = np.asarray(correct, dtype=np.float64).ravel()
    if len(confidence) == 0:
        return float("nan")
    bins = np.minimum((confidence * num_bins).astype(np.int64), num_bins - 1)
    conf_sum = np.bincount(bins, weights=confidence, minlength=num_bins)
    acc_sum = np.bincount(bins, weights=correct, minlength=num_bins)
    return float(np.sum(np.abs(acc_sum - conf_sum)) / len(confidence))


def reliability_curve(
    confidence: np.ndarray, correct: np.ndarray, num_bins: int = 15
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean confidence, accuracy, count) per equal-width bin, each (num_bins,); empty bins are NaN."""
    confidence = np.asarray(confidence, dtype=np.float64).ravel()
    correct = np.asarray(correct, dtype=np.float64).ravel()
    bins = np.minimum((confidence * num_bins).astype(np.int64), num_bins - 1)
    counts = np.bincount(bins, minlength=num_bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_conf = np.bincount(bins, weights=confidence, minlength=num_bins) / counts
        accuracy = np.bincount(bins, weights=correct, minlength=num_bins) / counts
    return mean_conf, accuracy, counts


def auroc(score: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve of score for predicting positive (Mann-Whitney U with tied ranks averaged);
    NaN when one class is absent."""
    from scipy.stats import rankdata

    score = np.asarray(score, dtype=np.float64).ravel()
    positive = np.asarray(positive, dtype=bool).ravel()
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(score)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def binary_nll(probability: np.ndarray, label: np.ndarray) -> float:
    """Mean binary cross-entropy of probability (n,) against label (n,) bool."""
    p = np.clip(np.asarray(probability, dtype=np.float64), 1e-7, 1 - 1e-7)
    y = np.asarray(label, dtype=np.float64)
    return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))


def segmentation_certainty(logits: np.ndarray, temperature: float) -> np.ndarray:
    """U = max over the K object slots of softmax(logits / T) over K + 1 slots; logits (..., K + 1)."""
    z = np.asarray(logits, dtype=np.float64) / temperature
    z = z - z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return (e[..., :-1].max(axis=-1) / e.sum(axis=-1)).astype(np.float32)


def fit_temperature(logits: np.ndarray, correct: np.ndarray) -> float:
    """Temperature T minimising the binary NLL of U_T (see segmentation_certainty) against correct.

    logits: (n, K + 1) held-out point logits; correct: (n,) bool. The argmax, hence correctness, does not
    depend on T. Golden-section search on log T in [log 0.05, log 20].
    """
    logits = np.asarray(logits, dtype=np.float64)
    correct = np.asarray(correct, dtype=bool)

    def loss(log_t: float) -> float:
        return binary_nll(segmentation_certainty(logits, float(np.exp(log_t))), correct)

    return float(np.exp(golden_section(loss, np.log(0.05), np.log(20.0))))


def fit_platt(logits: np.ndarray, label: np.ndarray, iterations: int = 200) -> tuple[float, float]:
    """(scale, bias) minimising the BCE of sigmoid(scale * logit + bias) against label (Newton's method)."""
    x = np.asarray(logits, dtype=np.float64).ravel()
    y = np.asarray(label, dtype=np.float64).ravel()
    w = np.array([1.0, 0.0])
    design = np.stack([x, np.ones_like(x)], axis=1)
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-(design @ w)))
        grad = design.T @ (p - y) / len(x)
        hess = (design * (p * (1 - p))[:, None]).T @ design / len(x) + 1e-9 * np.eye(2)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.max(np.abs(step)) < 1e-10:
            break
    return float(w[0]), float(w[1])


def golden_section(f, lo: float, hi: float, iterations: int = 60) -> float:
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def plot_reliability(
    curves: dict[str, tuple[np.ndarray, np.ndarray]], path: str | Path, title: str, num_bins: int = 15
) -> None:
    """Reliability diagram PNG: accuracy against confidence per bin for each named (confidence, correct)
    pair, with the ECE in the legend and the confidence histogram below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(5, 6), sharex=True, gridspec_kw={"height_ratios": [3, 1]}
    )
    top.plot([0, 1], [0, 1], "k--", lw=1, label="perfect calibration")
    for name, (confidence, correct) in curves.items():
        mean_conf, accuracy, counts = reliability_curve(confidence, correct, num_bins)
        ece = expected_calibration_error(confidence, correct, num_bins)
        ok = counts > 0
        top.plot(mean_conf[ok], accuracy[ok], "o-", label=f"{name} (ECE {ece:.3f})")
        bottom.hist(np.asarray(confidence).ravel(), bins=num_bins, range=(0, 1), histtype="step", label=name)
    top.set_ylabel("fraction correct")
    top.set_title(title)
    top.legend(fontsize=8)
    top.set_xlim(0, 1)
    top.set_ylim(0, 1)
    bottom.set_xlabel("predicted certainty")
    bottom.set_ylabel("points")
    bottom.set_yscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
