"""ECE, AUROC and the post-hoc calibration fits against hand-computed references."""

import dataclasses

import numpy as np
import pytest
from conftest import TINY_COMP

from gpp.perception.calibration import (
    auroc,
    expected_calibration_error,
    fit_platt,
    fit_temperature,
    plot_reliability,
    segmentation_certainty,
)


def test_ece_of_calibrated_and_overconfident_predictions(rng):
    confidence = rng.uniform(0, 1, 200_000)
    correct = rng.uniform(0, 1, confidence.size) < confidence
    assert expected_calibration_error(confidence, correct) < 0.01
    overconfident = np.clip(confidence + 0.2, 0, 1)
    assert expected_calibration_error(overconfident, correct) > 0.15
    # One bin by hand: confidence 0.9 everywhere, 60 % correct -> ECE 0.3.
    assert abs(expected_calibration_error(np.full(10, 0.9), np.arange(10) < 6) - 0.3) < 1e-12


def test_auroc_matches_pair_counting(rng):
    score = rng.normal(size=300).round(1)  # ties on purpose
    positive = rng.uniform(size=300) < 0.4
    pos, neg = score[positive], score[~positive]
    pairs = (pos[:, None] > neg[None, :]).mean() + 0.5 * (pos[:, None] == neg[None, :]).mean()
    assert abs(auroc(score, positive) - pairs) < 1e-12
    assert np.isnan(auroc(score, np.ones(300, bool)))


def test_temperature_fit_recovers_calibration(rng):
    n, k = 20_000, 4
    true_logits = rng.normal(0, 2.0, (n, k + 1))
    probs = np.exp(true_logits) / np.exp(true_logits).sum(1, keepdims=True)
    labels = np.array([rng.choice(k + 1, p=p) for p in probs])
    correct = labels == probs[:, :k].argmax(1)
    sharpened = 3.0 * true_logits  # an overconfident network
    before = expected_calibration_error(segmentation_certainty(sharpened, 1.0), correct)
    temperature = fit_temperature(sharpened, correct)
    after = expected_calibration_error(segmentation_certainty(sharpened, temperature), correct)
    assert 2.0 < temperature < 4.5
    assert after < 0.02 < before


def test_platt_fit_recovers_scale_and_bias(rng):
    logits = rng.normal(0, 2, 50_000)
    labels = rng.uniform(size=logits.size) < 1 / (1 + np.exp(-(0.5 * logits - 1.0)))
    scale, bias = fit_platt(logits, labels)
    assert abs(scale - 0.5) < 0.05 and abs(bias + 1.0) < 0.05


def test_reliability_diagram_is_written(tmp_path, rng):
    confidence = rng.uniform(size=1000)
    plot_reliability({"a": (confidence, confidence > 0.5)}, tmp_path / "r.png", "test")
    assert (tmp_path / "r.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_calibrated_merge_gives_observed_points_their_within_beta_rate(rng):
    """calibrate_completer fits Platt scaling on the network's own points and, with merge_observed, the
    observed points' certainty as the fraction of the kept observed points within beta."""
    from gpp.perception.completion import init_completer
    from gpp.perception.evaluate import calibrate_completer, completion_report

    config = dataclasses.replace(TINY_COMP, beta=0.004)
    params = init_completer(dataclasses.replace(config, merge_observed=True), seed=3)
    partial = rng.normal(0, 0.02, (6, 64, 3)).astype(np.float32) + np.float32([0.4, 0.0, -0.05])
    # ground truth: half of each segment's points moved 3 cm off, so half of the observed points are wrong
    gt = np.concatenate([partial[:, :32], partial[:, 32:] + np.float32([0.03, 0, 0])], axis=1)
    calibrated = calibrate_completer(params, partial, gt)
    raw = calibrate_completer(params.replace(config=config), partial, gt)
    assert (calibrated.config.calibration_scale, calibrated.config.calibration_bias) == (
        raw.config.calibration_scale,
        raw.config.calibration_bias,
    )
    metrics, arrays = completion_report(calibrated, partial, gt, baseline=False)
    observed = arrays["observed"].ravel()
    assert observed.any()
    expected = arrays["correct"][observed].mean()
    assert 0.2 < expected < 0.8
    assert calibrated.config.observed_certainty == pytest.approx(expected)
    assert metrics["observed_within_beta"] == pytest.approx(expected)
    assert raw.config.observed_certainty == 1.0  # untouched without the merge
