"""Evaluation of the SP networks on the datasets of each split: accuracy, precision at the paper's
thresholds, AUROC, ECE with reliability diagrams, and the comparison with the paper's PCN numbers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from gpp.perception.calibration import plot_reliability
from gpp.perception.success import SuccessParams, label_key, network_inputs
from gpp.perception.success_training import gate, probabilities, success_logits, success_scores

# Precision thresholds of the paper's supplement: 0.95 on Test-1, 0.90 on Test-2 (train: as Test-1).
THRESHOLDS = {"train": 0.95, "val": 0.95, "test1": 0.95, "test2": 0.90}
# Supplement, PCN success predictors: accuracy and precision at the threshold above.
PAPER = {
    ("grasp", "test1"): {"accuracy": 0.77, "precision_at_threshold": 0.97},
    ("grasp", "test2"): {"accuracy": 0.59, "precision_at_threshold": 0.65},
    ("place", "test1"): {"accuracy": 0.78, "precision_at_threshold": 0.94},
    ("place", "test2"): {"accuracy": 0.65, "precision_at_threshold": 0.85},
}


def predict_dataset(params: SuccessParams, data: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(probabilities (S,), labels (S,) bool) of the SP network's kind on an SP dataset dict; the labels
    are what the network predicts (`label_key`: the judge's, or the antipodal part alone)."""
    labels = np.asarray(data[label_key(params.config)], bool)
    if len(labels) == 0:
        return np.zeros(0, np.float32), labels
    inputs = network_inputs(data, params.config)
    logits = success_logits(params, inputs)
    return probabilities(logits, params.config.temperature, gate(params, inputs)), labels


def oracle_scores(data: dict[str, np.ndarray], labels: np.ndarray) -> dict:
    """The object-only oracle of a grasp dataset: the predictor that says "success" exactly for the grasps
    that are antipodal on the true shape and whose hand does not touch the grasped object (ours).

    That is everything of the grasp judge the grasp network's input (the object's own points in the closing
    region) can show; the judge's other failures (another object in the hand or against it) are not in
    it. So its precision on `labels` is about as high as a predictor of that input can be expected to reach
    at any threshold (on the antipodal label it is 1). {"oracle_precision", "oracle_n"}; NaN and 0 when the
    dataset does not store grasp_hits_own (shards written before it was) or the oracle selects nothing."""
    if "grasp_hits_own" not in data or len(labels) == 0:
        return {"oracle_precision": float("nan"), "oracle_n": 0}
    selected = np.asarray(data["grasp_antipodal"], bool) & ~np.asarray(data["grasp_hits_own"], bool)
    precision = float(np.asarray(labels, bool)[selected].mean()) if selected.any() else float("nan")
    return {"oracle_precision": precision, "oracle_n": int(selected.sum())}


def evaluate(
    models: dict[str, SuccessParams],
    datasets: dict[str, dict[str, np.ndarray]],
    out_dir: str | Path | None = None,
) -> dict:
    """Scores of each model ("grasp", "place") on each named dataset (split name -> SP dataset dict).

    Writes report.json, table.md and reliability_<kind>.png into out_dir when given. Returns
    {"scores": {kind: {split: success_scores}}, "paper": ..., "table": markdown}.
    """
    scores: dict[str, dict[str, dict]] = {}
    curves: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
    for kind, params in models.items():
        scores[kind], curves[kind] = {}, {}
        for split, data in datasets.items():
            probability, labels = predict_dataset(params, data)
            scores[kind][split] = success_scores(probability, labels, THRESHOLDS.get(split, 0.95))
            if kind == "grasp":
                scores[kind][split].update(oracle_scores(data, labels))
            curves[kind][split] = (probability, labels)
    table = results_table(scores)
    report = {
        "scores": scores,
        "paper": {f"{k}/{s}": v for (k, s), v in PAPER.items()},
        "temperature": {kind: params.config.temperature for kind, params in models.items()},
        "table": table,
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.json").write_text(json.dumps(_jsonable(report), indent=2) + "\n")
        (out / "table.md").write_text(table + "\n")
        for kind, by_split in curves.items():
            plot_reliability(
                {s: c for s, c in by_split.items() if len(c[1])},
                out / f"reliability_{kind}.png",
                f"SP {kind} network: P(success) reliability",
            )
    return report


def _fmt(value: float) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.3f}"


def results_table(scores: dict[str, dict[str, dict]]) -> str:
    """Markdown table: per network and split, n, positive rate, accuracy, precision at the threshold,
    AUROC, ECE, the largest predicted probability, the paper's accuracy / precision where it reports
    them, and for grasp networks the object-only oracle's precision [its count] (`oracle_scores`; "-"
    where the data do not store what it needs)."""
    lines = [
        "| network | split | n | positive rate | accuracy (paper) | precision@t (paper) | t | AUROC | ECE "
        "| max P | oracle precision |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for kind, by_split in scores.items():
        for split, s in by_split.items():
            paper = PAPER.get((kind, split), {})
            acc = _fmt(s["accuracy"]) + (f" ({paper['accuracy']:.2f})" if paper else "")
            prec = (
                _fmt(s["precision_at_threshold"])
                + f" [{s['predicted_at_threshold']}]"
                + (f" ({paper['precision_at_threshold']:.2f})" if paper else "")
            )
            lines.append(
                f"| {kind} | {split} | {s['n']} | {_fmt(s['positive_rate'])} | {acc} | {prec} | "
                f"{s['threshold']:.2f} | {_fmt(s['auroc'])} | {_fmt(s['ece'])} | "
                f"{_fmt(s['max_probability'])} | {_oracle(s)} |"
            )
    return "\n".join(lines)


def _oracle(s: dict) -> str:
    if not s.get("oracle_n"):
        return "-"
    return f"{_fmt(s['oracle_precision'])} [{s['oracle_n']}]"


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value
