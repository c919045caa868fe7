"""Metrics: means and standard errors over their own denominators; the one-sided unpaired t-test."""

import math

import numpy as np
import pytest
from scipy import stats

from gpp.evaluation.metrics import (
    EXECUTED,
    METRICS,
    NOT_EXECUTED,
    compare,
    estimate,
    metric_samples,
    plan_outcomes,
    summarize,
    ttest_greater,
    ttest_greater_by_hand,
)


def test_estimate_matches_the_reference_code() -> None:
    # The paper prints 0.500 +- 0.500 for two temporary places, one stable: MATLAB's std (ddof=1) / sqrt(n).
    e = estimate([1.0, 0.0])
    assert (e.mean, e.se, e.n) == (0.5, 0.5, 2)
    x = np.array([1, 1, 0, 1, 1, 1, 0, 1, 1, 1], dtype=float)
    p = x.mean()
    assert estimate(x).se == pytest.approx(math.sqrt(p * (1 - p) / (len(x) - 1)))
    assert estimate([3.0]).se == 0.0 and math.isnan(estimate([]).mean) and estimate([]).n == 0


def _step(found, executed, length, grasps, temps, time):
    return {
        "plan_found": found,
        "place_executed": executed,
        "plan_length": length,
        "planning_time_s": time,
        "grasp_success": grasps,
        "grasp_antipodal": grasps,
        "temp_place_stable_geometric": temps,
        "temp_place_stable_physics": [not t for t in temps],
    }


def test_metric_samples_use_their_own_denominators() -> None:
    steps = [
        _step(True, True, 2, [True], [], 1.0),
        _step(True, False, 4, [True, False], [True], 2.0),
        _step(False, False, None, [], [], 3.0),
        _step(True, True, 4, [True, True], [False], 4.0),
    ]
    episodes = [
        {"n_placed": 5, "task_success": False, "packing_height_m": 0.12, "episode_time_s": 10.0},
        {"n_placed": 6, "task_success": True, "packing_height_m": 0.14, "episode_time_s": 12.0},
        {
            "n_placed": 5,
            "task_success": None,
            "packing_height_m": 0.10,
            "order_correct": [True, False],
            "longest_end_up": [True, True],
        },
    ]
    samples = metric_samples(episodes, steps)
    assert set(samples) == set(METRICS)
    summary = summarize(samples)
    assert (
        summary["place_execution_success"].mean == pytest.approx(2 / 3)
        and summary["place_execution_success"].n == 3
    )
    assert summary["regrasp_plan_found"].mean == 0.75 and summary["regrasp_plan_found"].n == 4
    assert summary["grasp_antipodal"].mean == pytest.approx(4 / 5) and summary["grasp_antipodal"].n == 5
    assert summary["temp_place_stable_geometric"].mean == 0.5 and summary["temp_place_stable_physics"].n == 2
    assert summary["plan_length"].mean == pytest.approx(10 / 3)
    assert summary["regrasp_planning_time_s"].mean == 2.5
    assert (
        summary["packing_height_5_cm"].mean == pytest.approx(11.0) and summary["packing_height_5_cm"].n == 2
    )
    assert summary["packing_height_6_cm"].mean == pytest.approx(14.0)
    assert summary["task_success"].n == 2 and summary["task_success"].mean == 0.5
    assert summary["order_correct"].mean == 0.5 and summary["longest_end_up"].mean == 1.0


def test_ttest_against_scipy_and_by_hand() -> None:
    treatment = np.array([1, 1, 1, 0], dtype=float)
    baseline = np.array([0, 0, 1, 0], dtype=float)
    # By hand: means 0.75 and 0.25, both variances 0.25, pooled 0.25,
    # t = 0.5 / sqrt(0.25 * (1/4 + 1/4)) = sqrt(2), 6 degrees of freedom;
    # Student's t upper tail at sqrt(2) with 6 dof is 0.10353.
    assert ttest_greater(treatment, baseline) == pytest.approx(0.10353, abs=5e-5)
    assert ttest_greater_by_hand(treatment, baseline) == pytest.approx(0.10353, abs=5e-5)
    rng = np.random.default_rng(0)
    for _ in range(20):
        t = (rng.random(rng.integers(5, 300)) < rng.uniform(0.3, 0.9)).astype(float)
        b = (rng.random(rng.integers(5, 300)) < rng.uniform(0.3, 0.9)).astype(float)
        expected = stats.ttest_ind(t, b, equal_var=True, alternative="greater").pvalue
        assert ttest_greater(t, b) == pytest.approx(expected, rel=1e-10)
        assert ttest_greater_by_hand(t, b) == pytest.approx(expected, rel=1e-10)
    assert ttest_greater(baseline, treatment) == pytest.approx(1 - 0.10353, abs=5e-5)  # one-sided
    assert math.isnan(ttest_greater([1.0], [0.0, 1.0]))
    assert math.isnan(ttest_greater([1.0, 1.0], [1.0, 1.0]))


def test_compare_pairs() -> None:
    rng = np.random.default_rng(1)
    good = {"place_execution_success": (rng.random(400) < 0.9).astype(float)}
    bad = {"place_execution_success": (rng.random(400) < 0.7).astype(float)}
    (better,) = compare({"SP": good, "Step": bad}, [("SP", "Step")], ["place_execution_success"])
    assert better.significant and better.p_value < 1e-6 and better.n_treatment == 400
    (worse,) = compare({"SP": good, "Step": bad}, [("Step", "SP")], ["place_execution_success"])
    assert not worse.significant and worse.to_dict()["significant"] is False
    with pytest.raises(KeyError, match="MC"):
        compare({"SP": good}, [("MC", "SP")], ["place_execution_success"])


def test_plan_outcomes_count_each_found_plan_once():
    steps = [
        {"plan_found": True, "place_executed": True, "failure": None},
        {"plan_found": True, "place_executed": False, "failure": "grasp 1: hand collision"},
        {"plan_found": True, "place_executed": False, "failure": "grasp 2: hand collision"},
        {"plan_found": True, "place_executed": False, "failure": None},
        {"plan_found": False, "place_executed": False, "failure": None},  # no plan: not an outcome
    ]
    outcomes = plan_outcomes(steps)
    assert list(outcomes) == ["hand collision", EXECUTED, NOT_EXECUTED]  # most frequent first, then by name
    assert outcomes == {"hand collision": 0.5, NOT_EXECUTED: 0.25, EXECUTED: 0.25}
    assert plan_outcomes([{"plan_found": False}]) == {}
