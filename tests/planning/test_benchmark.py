"""The planner benchmark's sp row: the shipped networks inside the planner, and its plain reference loop."""

import jax
import numpy as np
import pytest

import gpp  # noqa: F401
from gpp.errors import GppError
from gpp.planning.benchmark import (
    benchmark_object,
    components_for,
    profile_plan,
    run_benchmark,
    sp_for_benchmark,
)
from gpp.planning.regrasp import PlannerConfig


@pytest.fixture(scope="module")
def shipped_sp():
    return sp_for_benchmark("shipped")


def test_reference_loop_scores_like_the_batched_scorer(shipped_sp):
    obj = benchmark_object("mug", 1000, 0)
    cloud = obj.in_object_frame()
    fast = components_for("sp", False, 8, False, shipped_sp)
    slow = components_for("sp", True, 8, False, shipped_sp)
    key = jax.random.key(0)
    poses, ok = fast.sample_grasps(key, cloud, 24)
    poses = np.asarray(poses, np.float64)[np.asarray(ok, bool)]
    places, place_ok = fast.sample_places(key, cloud, 3)
    places = np.asarray(places, np.float64)[np.asarray(place_ok, bool)]
    assert len(poses) >= 5 and len(places) >= 1
    fast_g, fast_p = fast.score(key, cloud, poses, places)
    slow_g, slow_p = slow.score(key, cloud, poses, places)
    np.testing.assert_allclose(np.asarray(fast_g), slow_g, atol=1e-4)
    np.testing.assert_allclose(np.asarray(fast_p), slow_p, atol=1e-4)
    # the trained networks, not the stand-ins: their costs differ
    standin_g, _ = components_for("sp", False, 8, False).score(key, cloud, poses, places)
    assert not np.allclose(np.asarray(standin_g), np.asarray(fast_g), atol=1e-3)


def test_sp_benchmark_plans_alike_with_both_scorers(shipped_sp):
    config = PlannerConfig(iterations=2, grasps_per_iteration=40, temporary_places_per_iteration=1)
    (row,) = run_benchmark(
        [benchmark_object("car", 1000, 0)], config, mc_samples=8, costs=["sp"], sp=shipped_sp
    )
    assert row["same_plan_costs"] and row["jitted"][0]["iterations"] >= 1


def test_sp_models_are_named_and_missing_weights_explained(tmp_path, monkeypatch):
    with pytest.raises(GppError, match="narrow, shipped, standin"):
        sp_for_benchmark("trained")
    assert sp_for_benchmark("standin") is None
    import gpp.perception.success as success

    monkeypatch.setattr(success, "WEIGHTS_DIR", tmp_path)
    for name in ("shipped", "narrow"):
        with pytest.raises(GppError, match="--sp standin"):
            sp_for_benchmark(name)


def test_profile_names_the_sampler_and_the_search():
    config = PlannerConfig(iterations=2, grasps_per_iteration=40, temporary_places_per_iteration=1)
    text = profile_plan(benchmark_object("bottle", 1000, 0), "step", config, mc_samples=8, top=60)
    assert text.startswith("cost step: PlanDiagnostics(")
    # the draws ran on the profiled thread (pipeline off), so the sampler appears beside the planner
    assert "plan_regrasp" in text and "sample_grasp_rounds" in text
