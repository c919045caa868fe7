"""Eq. 6 presets, the scorer's contract (finite costs, errors) and the SP slot."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gpp.costs.presets import PRESETS, get_preset, preset_names
from gpp.costs.scoring import score_grasps_and_places, uncommitted_key
from gpp.costs.sp import GRASP_INPUT_POINTS, SPModels, grasp_input, place_input
from gpp.errors import GppError
from gpp.geometry.gripper import DEFAULT_GRIPPER
from gpp.planning.regrasp import host_key


def test_preset_registry_and_weights():
    assert preset_names() == ["none", "step", "gq", "mc", "mc+gq", "cu", "sp"]
    assert get_preset("MC").step == 1e-3 and get_preset("mc").grasp == ("mc",)
    assert get_preset("step").step == 1.0 and get_preset("gq").grasp == ("gq",)
    assert get_preset("mc+gq").grasp == ("mc", "gq")
    assert all(p.task == 0.0 for p in PRESETS.values())
    with pytest.raises(GppError) as error:
        get_preset("bogus")
    assert "bogus" in str(error.value) and "mc+gq" in str(error.value) and "none" in str(error.value)


def test_every_preset_gives_finite_costs(scene):
    sp = SPModels(
        lambda p, x: jax.nn.sigmoid(p * jnp.mean(x[..., 1], axis=-1)),
        3.0,
        lambda p, x: jnp.zeros(x.shape[0]),
        None,
    )
    args = (
        scene["cloud"],
        scene["unc"],
        scene["grasps"],
        scene["places"].placed_from_cloud,
        scene["places"].support_triangles,
    )
    for name in preset_names():
        scores = score_grasps_and_places(name, *args, key=0, sp=sp)
        for array, size in zip(scores, (24, 6, 24, 6), strict=True):
            assert array.shape == (size,)
            assert np.all(np.isfinite(np.asarray(array))), name
        if name in ("none", "step"):
            assert np.all(np.asarray(scores.grasp_costs) == 0.0)
    sp_scores = score_grasps_and_places("sp", *args, sp=sp)
    # place predictor returns probability 0: clipped to the floor, cost 0.5 * -log(1e-6)
    assert np.allclose(np.asarray(sp_scores.place_costs), -0.5 * np.log(1e-6), rtol=1e-5)


def test_mc_cost_is_half_log_of_laplace_counts(scene):
    scores = score_grasps_and_places(
        "mc", scene["cloud"], scene["unc"], scene["grasps"], scene["places"].placed_from_cloud, key=1
    )
    counts = np.asarray(scores.grasp_probs) * 51 - 1
    assert np.allclose(np.asarray(scores.grasp_costs), 0.5 * np.log(51 / (1 + counts)), atol=1e-5)
    both = score_grasps_and_places(
        "mc+gq", scene["cloud"], scene["unc"], scene["grasps"], scene["places"].placed_from_cloud, key=1
    )
    gq = score_grasps_and_places(
        "gq", scene["cloud"], scene["unc"], scene["grasps"], scene["places"].placed_from_cloud
    )
    assert np.allclose(
        np.asarray(both.grasp_costs), np.asarray(scores.grasp_costs) + np.asarray(gq.grasp_costs), atol=1e-4
    )
    # each estimator of a combined preset gives the very probabilities it gives alone (the scorer keeps XLA
    # from fusing them into one another on the CPU: the same numbers, bit for bit)
    np.testing.assert_array_equal(
        np.asarray(both.grasp_probs), np.asarray(scores.grasp_probs) * np.asarray(gq.grasp_probs)
    )
    np.testing.assert_array_equal(np.asarray(both.place_probs), np.asarray(scores.place_probs))


def test_a_committed_key_scores_as_its_uncommitted_copy_and_inputs_may_be_host_or_device(scene):
    """The planner's keys live on the CPU (`host_key`): the scorer rebuilds such a key uncommitted, with the
    same bits, so the MC samples are the same; NumPy float64 and jax float32 inputs give the same costs."""
    args = (scene["cloud"], scene["unc"])
    grasps, places = scene["grasps"], scene["places"].placed_from_cloud
    committed = host_key(jax.random.key(5))
    assert committed.committed
    copy = uncommitted_key(committed)
    assert not copy.committed
    assert np.array_equal(jax.random.key_data(copy), jax.random.key_data(jax.random.key(5)))
    assert uncommitted_key(copy) is copy
    want = score_grasps_and_places("mc", *args, grasps, places, key=jax.random.key(5))
    got = score_grasps_and_places(
        "mc", *args, np.asarray(grasps, np.float64), np.asarray(places), key=committed
    )
    np.testing.assert_array_equal(np.asarray(got.grasp_costs), np.asarray(want.grasp_costs))
    np.testing.assert_array_equal(np.asarray(got.place_costs), np.asarray(want.place_costs))
    on_device = score_grasps_and_places("mc", *args, jnp.asarray(grasps), jnp.asarray(places), key=5)
    np.testing.assert_array_equal(np.asarray(on_device.grasp_costs), np.asarray(want.grasp_costs))


def test_scorer_input_errors(scene):
    args = (scene["cloud"], scene["unc"], scene["grasps"], scene["places"].placed_from_cloud)
    with pytest.raises(GppError, match="support_triangles"):
        score_grasps_and_places("cu", *args)
    with pytest.raises(GppError, match="key"):
        score_grasps_and_places("mc", *args)
    with pytest.raises(GppError, match="sp"):
        score_grasps_and_places("sp", *args)
    with pytest.raises(GppError, match="valid costs"):
        score_grasps_and_places("nope", *args)


def test_sp_grasp_input_is_the_closing_region_in_the_hand_frame(scene):
    sp = SPModels(
        lambda params, inputs: jnp.full(inputs.shape[0], params),
        0.25,
        lambda p, x: jnp.ones(x.shape[0]),
        None,
    )
    scores = score_grasps_and_places(
        "sp", scene["cloud"], scene["unc"], scene["grasps"][:3], scene["places"].placed_from_cloud, sp=sp
    )
    assert np.allclose(np.asarray(scores.grasp_probs), 0.25)
    inputs = np.asarray(
        jax.vmap(lambda pose: grasp_input(scene["cloud"], pose))(
            jnp.asarray(scene["grasps"][:3], jnp.float32)
        )
    )
    assert inputs.shape == (3, GRASP_INPUT_POINTS, 3)
    assert np.all(np.abs(inputs) <= np.array([0.005, 0.0425, 0.0375]) + 1e-6)
    assert len(np.unique(inputs[0], axis=0)) > 5, "real points, not padding"
    placed = np.asarray(
        place_input(scene["cloud"], jnp.asarray(scene["places"].placed_from_cloud[0], jnp.float32))
    )
    assert abs(placed[:, 2].min()) < 1e-6 and np.allclose(
        (placed.min(0) + placed.max(0))[:2] / 2, 0.0, atol=1e-6
    )


def test_sp_grasp_chunks_on_the_cpu_give_the_batched_probabilities(scene, monkeypatch):
    import gpp.costs.sp as sp_module

    # a predictor that depends on every input row, so that a chunk boundary or padding error shows
    def predictor(w, x):
        return jax.nn.sigmoid(w * jnp.sum(x[..., 1] ** 2 + x[..., 2], axis=-1))

    models = SPModels(predictor, 1.0, None, None)
    poses = jnp.asarray(np.concatenate([scene["grasps"]] * 2)[:43], jnp.float32)
    whole = np.asarray(sp_module.sp_grasp_probability(models, scene["cloud"], poses))
    monkeypatch.setattr(sp_module, "CPU_GRASP_CHUNK", 10)  # 43 grasps: 4 chunks + 7 of padding
    chunked = np.asarray(sp_module.sp_grasp_probability(models, scene["cloud"], poses))
    assert chunked.shape == (43,) and len(np.unique(np.round(whole, 6))) > 5
    np.testing.assert_allclose(chunked, whole, rtol=1e-6)


def test_sp_grasp_row_buckets_on_the_cpu_give_the_full_row_probabilities(scene, monkeypatch):
    import dataclasses

    import gpp.costs.sp as sp_module
    from gpp.costs.sp import grasp_input_and_count
    from gpp.perception.success import sp_models

    poses = jnp.asarray(np.concatenate([scene["grasps"]] * 3)[:67], jnp.float32)
    counts = np.asarray(jax.vmap(lambda pose: grasp_input_and_count(scene["cloud"], pose))(poses)[1])
    assert counts.min() < 48 and len(np.unique(np.minimum(counts, 128) // 16)) >= 2, "several buckets used"
    monkeypatch.setattr(sp_module, "CPU_GRASP_CHUNK", 8)  # 9 chunks: each runs on its own bucket

    # a max-pool predictor ignores repeated rows: buckets == all 128 rows
    def max_pool(w, x):
        return jax.nn.sigmoid(w * jnp.max(x[..., 1] + 2.0 * x[..., 2], axis=-1))

    full = SPModels(max_pool, 30.0, None, None)
    bucketed = dataclasses.replace(full, grasp_ignores_repeats=True)
    want = np.asarray(sp_module.sp_grasp_probability(full, scene["cloud"], poses))
    got = np.asarray(sp_module.sp_grasp_probability(bucketed, scene["cloud"], poses))
    assert len(np.unique(np.round(want, 5))) > 5
    np.testing.assert_allclose(got, want, rtol=1e-6)
    # the shipped PCN grasp network too (it sets grasp_ignores_repeats)
    shipped = sp_models()
    assert shipped.grasp_ignores_repeats
    want = np.asarray(
        sp_module.sp_grasp_probability(
            dataclasses.replace(shipped, grasp_ignores_repeats=False), scene["cloud"], poses
        )
    )
    got = np.asarray(sp_module.sp_grasp_probability(shipped, scene["cloud"], poses))
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)


def test_the_scorer_passes_the_predictors_flags(scene, monkeypatch):
    import dataclasses

    import gpp.costs.sp as sp_module
    from gpp.planning.benchmark import _np_grasp_rows, _np_placed

    cloud, unc = scene["cloud"], scene["unc"]
    poses = np.concatenate([scene["grasps"]] * 3)[:67]
    places = scene["places"].placed_from_cloud
    monkeypatch.setattr(sp_module, "CPU_GRASP_CHUNK", 8)

    def mean_row(w, x):  # depends on every row, repeated or not: the row buckets change it
        return jax.nn.sigmoid(w * jnp.mean(x[..., 1] + 2.0 * x[..., 2], axis=-1))

    plain = SPModels(mean_row, 30.0, lambda w, x: jnp.ones(x.shape[0]), None)
    bucketed = dataclasses.replace(plain, grasp_ignores_repeats=True)
    scores = [
        np.asarray(score_grasps_and_places("sp", cloud, unc, poses, places, sp=m).grasp_probs)
        for m in (plain, bucketed)
    ]
    if jax.default_backend() == "cpu":  # the buckets are a CPU path: the scorer must take it when told
        assert np.abs(scores[0] - scores[1]).max() > 1e-4

    # predictors that read the certainty column get the cloud's completion certainty (Ubar) per row
    def mean_certainty(w, x):
        assert x.shape[-1] == 4
        return jnp.mean(x[..., 3], axis=-1)

    reading = SPModels(mean_certainty, None, mean_certainty, None, grasp_certainty=True, place_certainty=True)
    got = score_grasps_and_places("sp", cloud, unc, poses[:5], places, sp=reading)
    n = int(np.asarray(cloud.mask).sum())
    points, certainty = np.asarray(cloud.points, np.float64)[:n], np.asarray(unc.completion)[:n]
    half = np.asarray(DEFAULT_GRIPPER.closing_half_extents)
    want_grasp = [_np_grasp_rows(points, pose, half, certainty)[:, 3].mean() for pose in poses[:5]]
    want_place = [_np_placed(points, pose, certainty)[:, 3].mean() for pose in places]
    np.testing.assert_allclose(np.asarray(got.grasp_probs), want_grasp, atol=1e-6)
    assert len(np.unique(np.round(want_grasp, 4))) > 1
    np.testing.assert_allclose(np.asarray(got.place_probs)[: len(places)], want_place, atol=1e-5)
    with pytest.raises(GppError, match="certainty"):
        sp_module.sp_grasp_probability(reading, cloud, jnp.asarray(poses[:2], jnp.float32))


def test_a_folder_of_certainty_networks_scores_through_sp_models(scene, tmp_path):
    # a set trained with --certainty-input (here: a grasp network; the place network is the shipped one) is
    # loaded with its flag, and the scorer hands it the cloud's Ubar: other certainties, other probabilities
    from gpp.perception.success import SuccessConfig, init_success, save_success, sp_models

    small = {"encoder_widths1": (8, 16), "encoder_widths2": (16, 32), "head_widths": (32,)}
    config = SuccessConfig.for_kind("grasp", certainty_input=True, **small)
    save_success(tmp_path / "sp_grasp" / "default", init_success(config, seed=3))
    models = sp_models(weights=str(tmp_path))
    assert models.grasp_certainty and not models.place_certainty
    args = (scene["grasps"][:8], scene["places"].placed_from_cloud)
    first = score_grasps_and_places("sp", scene["cloud"], scene["unc"], *args, sp=models)
    halved = scene["unc"]._replace(completion=scene["unc"].completion * 0.5)
    second = score_grasps_and_places("sp", scene["cloud"], halved, *args, sp=models)
    assert np.all(np.isfinite(np.asarray(first.grasp_costs)))
    assert not np.allclose(np.asarray(first.grasp_probs), np.asarray(second.grasp_probs))
    np.testing.assert_allclose(np.asarray(first.place_probs), np.asarray(second.place_probs))
