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
from gpp.planning.regrasp import PlannerConfig, score_row_buckets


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
    with pytest.raises(GppError, match="narrow, narrow_free, narrow_hm, shipped, standin"):
        sp_for_benchmark("trained")
    assert sp_for_benchmark("standin") is None
    import gpp.perception.success as success

    monkeypatch.setattr(success, "WEIGHTS_DIR", tmp_path)
    for name in ("shipped", "narrow"):
        with pytest.raises(GppError, match="--sp standin"):
            sp_for_benchmark(name)
    monkeypatch.undo()
    # a folder of one's own: its grasp network, the shipped place network
    config = success.SuccessConfig.for_kind(
        "grasp", encoder_widths1=(8, 16), encoder_widths2=(16, 32), head_widths=(32,)
    )
    success.save_success(tmp_path / "mine" / "sp_grasp" / "default", success.init_success(config, seed=1))
    models = sp_for_benchmark(str(tmp_path / "mine"))
    assert models.grasp_params.config == config
    assert models.place_params.config == success.load_success(success.default_sp_weights("place")).config
    with pytest.raises(GppError, match="valid SP weight sets"):
        sp_for_benchmark(str(tmp_path))  # a folder without SP networks


def test_profile_names_the_sampler_and_the_search():
    config = PlannerConfig(iterations=2, grasps_per_iteration=40, temporary_places_per_iteration=1)
    text = profile_plan(benchmark_object("bottle", 1000, 0), "step", config, mc_samples=8, top=60)
    assert text.startswith("cost step: PlanDiagnostics(")
    # the draws ran on the profiled thread (pipeline off), so the sampler appears beside the planner
    assert "plan_regrasp" in text and "sample_grasp_rounds" in text


@pytest.mark.parametrize("cost", ["gq", "mc", "mc+gq", "cu", "step"])
def test_scoring_fewer_rows_gives_their_costs_bit_for_bit(cost):
    """The planner scores only an iteration's valid grasps, in one of `score_row_buckets` shapes, with a
    scorer that says `rows_independent`: it must give a row the same cost whatever rows are beside it."""
    obj = benchmark_object("car", 1000, 1)
    cloud = obj.in_object_frame()
    components = components_for(cost, False, 8, False, None)
    assert components.score.rows_independent
    hands, _ = components.sample_grasps(jax.random.key(1), cloud, 120)
    places, _ = components.sample_places(jax.random.key(2), cloud, 3)
    key = jax.random.key(3)
    grasps, places_cost = components.score(key, cloud, np.asarray(hands), np.asarray(places))
    few, few_places = components.score(key, cloud, np.asarray(hands)[:15], np.asarray(places))
    assert np.array_equal(np.asarray(few), np.asarray(grasps)[:15])
    assert np.array_equal(np.asarray(few_places), np.asarray(places_cost))
    if cost != "step":
        assert len(set(np.asarray(grasps).round(6))) > 1  # the costs differ between grasps


def test_sp_scorer_is_scored_on_every_row():
    assert not components_for("sp", False, 8, False, sp_for_benchmark("narrow")).score.rows_independent


def test_score_row_buckets():
    assert score_row_buckets(500) == (63, 125, 250, 500)
    assert score_row_buckets(3) == (1, 2, 3)
    assert all(b >= 1 for b in score_row_buckets(1))


def test_benchmark_hands_over_its_rows_as_each_cost_finishes():
    """eval/bench_planner.py writes its JSON from on_row, so a run cut short keeps the finished costs."""
    config = PlannerConfig(iterations=1, grasps_per_iteration=20, temporary_places_per_iteration=1)
    seen = []
    rows = run_benchmark(
        [benchmark_object("box", 1000, 0)],
        config,
        mc_samples=4,
        costs=["none", "step"],
        reference=False,
        on_row=lambda so_far: seen.append([r["cost"] for r in so_far]),
    )
    assert seen == [["none"], ["none", "step"]]
    assert [r["cost"] for r in rows] == ["none", "step"]
