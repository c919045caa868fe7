"""Summary metrics of the paper's tables from episode and step records, and the paper's significance test.

Each metric is a sample (one value per plan, grasp, temporary place or episode, over its own denominator);
its summary is the mean and the standard error std(ddof=1)/sqrt(n), as the authors' MATLAB scripts compute
it (for a proportion this is sqrt(p(1-p)/(n-1))). Significance: one-sided, equal-variance, unpaired t-test
(the reference code's `ttest2(..., 'tail', ...)`), accepted at p <= 0.05.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

SIGNIFICANCE_LEVEL = 0.05  # paper Sec. VI-A


@dataclasses.dataclass(frozen=True)
class Metric:
    """A summary metric: name, table label, unit, and whether it is a proportion (bar chart, 0..1)."""

    name: str
    label: str
    unit: str = ""
    proportion: bool = False


METRICS: dict[str, Metric] = {
    m.name: m
    for m in (
        Metric("place_execution_success", "Place execution success", proportion=True),
        Metric("regrasp_plan_found", "Regrasp plan found", proportion=True),
        Metric("grasp_success", "Grasp success", proportion=True),
        Metric("grasp_antipodal", "Grasp antipodal", proportion=True),
        Metric("temp_place_stable_geometric", "Temporary place stable (geometric)", proportion=True),
        Metric("temp_place_stable_physics", "Temporary place stable (physics)", proportion=True),
        Metric("plan_length", "Plan length"),
        Metric("regrasp_planning_time_s", "Regrasp planning time", "s"),
        Metric("packing_height_5_cm", "Packing height of 5", "cm"),
        Metric("packing_height_6_cm", "Packing height of 6", "cm"),
        Metric("task_success", "Task success", proportion=True),
        Metric("order_correct", "Order correct", proportion=True),
        Metric("longest_end_up", "Longest end up", proportion=True),
        Metric("n_placed", "Objects placed per episode"),
        Metric("episode_time_s", "Episode wall time", "s"),
    )
}


@dataclasses.dataclass(frozen=True)
class Estimate:
    """Mean and standard error of a sample of n values (mean NaN when n == 0; se 0 when n == 1)."""

    mean: float
    se: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (None for NaN)."""
        return {
            "mean": None if math.isnan(self.mean) else self.mean,
            "se": None if math.isnan(self.se) else self.se,
            "n": self.n,
        }


def estimate(values: Sequence[float] | np.ndarray) -> Estimate:
    """Mean and standard error std(ddof=1)/sqrt(n) of a sample (the reference code's MATLAB std)."""
    x = np.asarray(values, dtype=np.float64).reshape(-1)
    if x.size == 0:
        return Estimate(math.nan, math.nan, 0)
    if x.size == 1:
        return Estimate(float(x[0]), 0.0, 1)
    return Estimate(float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size)), int(x.size))


def _flatten(records: Iterable[Mapping[str, Any]], field: str) -> list[float]:
    values: list[float] = []
    for record in records:
        items = record.get(field)
        if items is None:
            continue
        values += [float(v) for v in (items if isinstance(items, list) else [items]) if v is not None]
    return values


def metric_samples(
    episodes: Sequence[Mapping[str, Any]], steps: Sequence[Mapping[str, Any]]
) -> dict[str, np.ndarray]:
    """One sample per metric of METRICS from the records of one configuration.

    place_execution_success and plan_length: one value per plan found; regrasp_plan_found and
    regrasp_planning_time_s: per planning attempt (step); grasp_*: per grasp; temp_place_stable_*: per
    temporary place; packing_height_k_cm: per episode that ended with exactly k objects placed
    (100 * packing_height_m); task_success, n_placed, episode_time_s: per episode; order_correct and
    longest_end_up: per placed block.
    """
    found = [s for s in steps if s.get("plan_found")]
    samples = {
        "place_execution_success": [float(bool(s["place_executed"])) for s in found],
        "regrasp_plan_found": [float(bool(s["plan_found"])) for s in steps],
        "grasp_success": _flatten(steps, "grasp_success"),
        "grasp_antipodal": _flatten(steps, "grasp_antipodal"),
        "temp_place_stable_geometric": _flatten(steps, "temp_place_stable_geometric"),
        "temp_place_stable_physics": _flatten(steps, "temp_place_stable_physics"),
        "plan_length": [float(s["plan_length"]) for s in found if s.get("plan_length") is not None],
        "regrasp_planning_time_s": _flatten(steps, "planning_time_s"),
        "task_success": [
            float(bool(e["task_success"])) for e in episodes if e.get("task_success") is not None
        ],
        "order_correct": _flatten(episodes, "order_correct"),
        "longest_end_up": _flatten(episodes, "longest_end_up"),
        "n_placed": _flatten(episodes, "n_placed"),
        "episode_time_s": _flatten(episodes, "episode_time_s"),
    }
    for k in (5, 6):
        samples[f"packing_height_{k}_cm"] = [
            100.0 * float(e["packing_height_m"])
            for e in episodes
            if e.get("n_placed") == k and e.get("packing_height_m") is not None
        ]
    return {name: np.asarray(samples[name], dtype=np.float64) for name in METRICS}


EXECUTED = "executed"
NOT_EXECUTED = "not executed (no grasp failure)"


def plan_outcomes(steps: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """Why the plans found did not execute: the fraction of the plans found (steps with `plan_found`) per
    outcome, most frequent first. "executed" for a place executed; a grasp failure by its reason without
    the grasp's position in the plan ("grasp 2: hand collision" -> "hand collision"); NOT_EXECUTED for a
    plan that failed without a grasp failure (e.g. a place that did not hold). Empty without plans."""
    found = [s for s in steps if s.get("plan_found")]
    counts: dict[str, int] = {}
    for step in found:
        failure = step.get("failure")
        if failure:
            outcome = str(failure).split(": ", 1)[-1]
        else:
            outcome = EXECUTED if step.get("place_executed") else NOT_EXECUTED
        counts[outcome] = counts.get(outcome, 0) + 1
    return {k: v / len(found) for k, v in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))}


def summarize(samples: Mapping[str, np.ndarray]) -> dict[str, Estimate]:
    """Estimate of every metric sample."""
    return {name: estimate(values) for name, values in samples.items()}


def ttest_greater(treatment: Sequence[float] | np.ndarray, baseline: Sequence[float] | np.ndarray) -> float:
    """p-value of the one-sided, equal-variance, unpaired t-test that the treatment's mean is greater.

    NaN when either sample has fewer than 2 values or both have zero variance (the test is undefined).
    """
    t = np.asarray(treatment, dtype=np.float64).reshape(-1)
    b = np.asarray(baseline, dtype=np.float64).reshape(-1)
    if t.size < 2 or b.size < 2 or (np.ptp(t) == 0 and np.ptp(b) == 0):
        return math.nan
    with warnings.catch_warnings():
        # scipy warns of "catastrophic cancellation" when one sample is constant (e.g. all successes); the
        # pooled variance is still > 0 here, so the p-value is well defined (tested against the formula).
        warnings.filterwarnings("ignore", message="Precision loss occurred", category=RuntimeWarning)
        return float(stats.ttest_ind(t, b, equal_var=True, alternative="greater").pvalue)


def ttest_greater_by_hand(
    treatment: Sequence[float] | np.ndarray, baseline: Sequence[float] | np.ndarray
) -> float:
    """The same test written out: pooled variance, t statistic, upper tail of Student's t (a reference)."""
    t = np.asarray(treatment, dtype=np.float64).reshape(-1)
    b = np.asarray(baseline, dtype=np.float64).reshape(-1)
    n1, n2 = t.size, b.size
    pooled = ((n1 - 1) * t.var(ddof=1) + (n2 - 1) * b.var(ddof=1)) / (n1 + n2 - 2)
    statistic = (t.mean() - b.mean()) / math.sqrt(pooled * (1.0 / n1 + 1.0 / n2))
    return float(stats.t.sf(statistic, df=n1 + n2 - 2))


@dataclasses.dataclass(frozen=True)
class Comparison:
    """One significance test: is `treatment` greater than `baseline` on `metric`?"""

    treatment: str
    baseline: str
    metric: str
    p_value: float
    n_treatment: int
    n_baseline: int

    @property
    def significant(self) -> bool:
        """p <= 0.05 (the paper's criterion); False when the test is undefined."""
        return not math.isnan(self.p_value) and self.p_value <= SIGNIFICANCE_LEVEL

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {
            "treatment": self.treatment,
            "baseline": self.baseline,
            "metric": self.metric,
            "p_value": None if math.isnan(self.p_value) else self.p_value,
            "significant": self.significant,
            "n_treatment": self.n_treatment,
            "n_baseline": self.n_baseline,
        }


# Metrics the paper tests for "treatment outperforms baseline" (higher is better).
TESTED_METRICS = ("place_execution_success", "grasp_antipodal", "temp_place_stable_geometric")


def compare(
    samples: Mapping[str, Mapping[str, np.ndarray]],
    pairs: Iterable[tuple[str, str]],
    metrics: Sequence[str] = TESTED_METRICS,
) -> list[Comparison]:
    """t-tests for each (treatment, baseline) pair of configuration labels and each metric.

    samples: label -> metric name -> sample (from `metric_samples`). An unknown label raises KeyError.
    """
    out = []
    for treatment, baseline in pairs:
        for label in (treatment, baseline):
            if label not in samples:
                raise KeyError(f"no results for {label!r}; have: {', '.join(samples)}")
        for metric in metrics:
            t, b = samples[treatment][metric], samples[baseline][metric]
            out.append(Comparison(treatment, baseline, metric, ttest_greater(t, b), int(t.size), int(b.size)))
    return out
