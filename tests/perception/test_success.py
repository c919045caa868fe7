"""SP networks: encodings vs NumPy references, batched == unbatched, the min-points gate, a tiny training run,
temperature calibration, checkpoints and their errors, scores."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import nnx

from gpp.errors import GppError
from gpp.geometry.gripper import DEFAULT_GRIPPER
from gpp.perception.success import (
    MIN_GRASP_POINTS,
    SuccessConfig,
    default_sp_weights,
    distinct_rows,
    grasp_encoding,
    init_success,
    load_grasp_predictor,
    load_success,
    place_encoding,
    predict,
    save_success,
    success_probability,
)
from gpp.perception.success_training import fit_temperature, success_scores, train_success
from gpp.transforms import np_random_rotation

SMALL = {"encoder_widths1": (8, 16), "encoder_widths2": (16, 32), "head_widths": (32,)}
TOL = 1e-5  # m, float32 transforms of points within 0.2 m


def _hand_pose(rng: np.random.Generator, centre: np.ndarray) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np_random_rotation(rng)
    pose[:3, 3] = centre
    return pose


def _np_grasp_encoding(points, mask, world_from_hand, num_points=128):
    hand = (points - world_from_hand[:3, 3]) @ world_from_hand[:3, :3]
    half = np.asarray(DEFAULT_GRIPPER.closing_half_extents)
    inside = np.flatnonzero(mask & np.all(np.abs(hand) <= half, axis=1))
    if len(inside) == 0:
        return np.zeros((num_points, 3)), 0
    n = len(inside)
    # all inside points repeated cyclically, or an even subset when more than num_points are inside
    ranks = [k * n // num_points if n > num_points else k % n for k in range(num_points)]
    return hand[inside[ranks]], n


@pytest.mark.parametrize("n_points,spread", [(400, 0.03), (3000, 0.02), (300, 0.3)])
def test_grasp_encoding_matches_numpy(n_points, spread):
    rng = np.random.default_rng(n_points)
    points = rng.normal(0, spread, (n_points, 3)) + np.array([0.4, 0.0, 0.0])
    mask = rng.random(n_points) > 0.1
    for _ in range(3):
        pose = _hand_pose(rng, np.array([0.4, 0.0, 0.0]) + rng.normal(0, 0.005, 3))
        got, count = grasp_encoding(
            jnp.asarray(points, jnp.float32), jnp.asarray(mask), jnp.asarray(pose, jnp.float32)
        )
        want, want_count = _np_grasp_encoding(points, mask, pose)
        assert int(count) == want_count
        np.testing.assert_allclose(np.asarray(got), want, atol=TOL)
        assert np.all(np.abs(np.asarray(got)) <= np.asarray(DEFAULT_GRIPPER.closing_half_extents) + TOL)


def test_the_planner_scores_the_points_the_grasp_network_was_trained_on():
    # the SP data (grasp_encoding) and the planner's sp cost (grasp_input_and_count) take the same rows,
    # with fewer and with more inside points than the network's 128 (an even subset then, not the first 128)
    from gpp.costs.inputs import ObjectCloud
    from gpp.costs.sp import grasp_input_and_count

    rng = np.random.default_rng(7)
    seen = set()
    for n_points, spread in [(400, 0.03), (3000, 0.01), (3000, 0.02)]:
        points = rng.normal(0, spread, (n_points, 3)) + np.array([0.4, 0.0, 0.0])
        mask = rng.random(n_points) > 0.1
        cloud = ObjectCloud(
            jnp.asarray(points, jnp.float32), jnp.zeros((n_points, 3), jnp.float32), jnp.asarray(mask)
        )
        for _ in range(3):
            pose = jnp.asarray(_hand_pose(rng, np.array([0.4, 0.0, 0.0])), jnp.float32)
            trained, count = grasp_encoding(cloud.points, cloud.mask, pose)
            planned, planned_count = grasp_input_and_count(cloud, pose)
            assert int(count) == int(planned_count)
            np.testing.assert_allclose(np.asarray(planned), np.asarray(trained), atol=TOL)
            seen.add(bool(int(count) > 128))
    assert seen == {False, True}, "both regimes covered"


def test_grasp_encoding_empty_region_is_zero():
    points = jnp.asarray(np.random.default_rng(0).normal(0, 0.01, (64, 3)) + 1.0, jnp.float32)
    got, count = grasp_encoding(points, jnp.ones(64, bool), jnp.eye(4))
    assert int(count) == 0
    assert np.all(np.asarray(got) == 0.0)


def test_place_encoding_bottom_centre_matches_numpy():
    rng = np.random.default_rng(1)
    points = rng.uniform([-0.03, -0.05, 0.0], [0.03, 0.05, 0.12], (256, 3)) + np.array([0.4, 0.1, -0.08])
    mask = np.ones(256, bool)
    mask[200:] = False
    points[200:] = 5.0  # padding far away must not move the bottom centre
    pose = _hand_pose(rng, np.array([0.0, 0.4, -0.02]))
    got = np.asarray(
        place_encoding(jnp.asarray(points, jnp.float32), jnp.asarray(mask), jnp.asarray(pose, jnp.float32))
    )
    placed = points[:200] @ pose[:3, :3].T + pose[:3, 3]
    lo, hi = placed.min(0), placed.max(0)
    origin = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    np.testing.assert_allclose(got[:200], placed - origin, atol=TOL)
    np.testing.assert_allclose(got[200:], np.broadcast_to(placed[0] - origin, (56, 3)), atol=TOL)
    assert abs(got[:200, 2].min()) < TOL  # the lowest valid point sits at z = 0


def test_distinct_rows_and_min_points_gate():
    rng = np.random.default_rng(2)
    base = rng.normal(0, 0.01, (5, 3)).astype(np.float32)
    few = np.asarray(jnp.asarray(base)[(jnp.arange(128) * 5) // 128])
    assert int(distinct_rows(jnp.asarray(few))) == 5
    many = rng.normal(0, 0.01, (128, 3)).astype(np.float32)
    assert int(distinct_rows(jnp.asarray(many))) == len(np.unique(many, axis=0))
    params = init_success(SuccessConfig.for_kind("grasp", **SMALL))
    assert params.config.min_points == MIN_GRASP_POINTS
    assert float(success_probability(params, jnp.asarray(few))) == 0.0
    assert 0.0 < float(success_probability(params, jnp.asarray(many))) < 1.0


def test_batched_equals_unbatched():
    params = init_success(SuccessConfig.for_kind("place", num_points=64, **SMALL), seed=3)
    inputs = jnp.asarray(np.random.default_rng(3).normal(0, 0.03, (5, 64, 3)), jnp.float32)
    batched = np.asarray(jax.jit(predict)(params, inputs))
    single = np.array([float(success_probability(params, x)) for x in inputs])
    np.testing.assert_allclose(batched, single, rtol=1e-5, atol=1e-6)
    assert batched.shape == (5,)


def _np_logits(params, inputs: np.ndarray) -> np.ndarray:
    """NumPy float64 reference of SuccessNet, one cloud at a time, as the paper's PCN reads: every layer a
    dense layer with its bias, the pooled feature concatenated to every point, then a max pool."""
    weights = nnx.to_pure_dict(params.state)

    def mlp(layers, x, last_linear=True):
        for i in range(len(layers)):
            x = x @ np.asarray(layers[i]["kernel"], np.float64) + np.asarray(layers[i]["bias"], np.float64)
            if i < len(layers) - 1 or not last_linear:
                x = np.maximum(x, 0.0)
        return x

    out = []
    for cloud in np.asarray(inputs, np.float64):
        local = mlp(weights["encoder"]["first"]["layers"], cloud / params.config.input_unit)
        joined = np.concatenate([local, np.broadcast_to(local.max(axis=0), local.shape)], axis=1)
        feature = mlp(weights["encoder"]["second"]["layers"], joined).max(axis=0)
        out.append(mlp(weights["head"]["layers"], feature)[0])
    return np.array(out)


@pytest.mark.parametrize("kind", ["grasp", "place"])
def test_batched_network_matches_the_numpy_pcn_per_cloud(kind):
    """The network runs a batch of clouds as one product per layer over all their points, the pooled
    feature's share of the join once per cloud, the last bias after the max pool: the same logits as the
    plain per-cloud PCN (float32 against float64), and the same in bfloat16 to its rounding."""
    from gpp.perception.success import predict_logits, with_compute_dtype

    params = init_success(SuccessConfig.for_kind(kind, num_points=48, **SMALL), seed=5)
    inputs = np.random.default_rng(5).normal(0, 0.03, (7, 48, 3)).astype(np.float32)
    reference = _np_logits(params, inputs)
    np.testing.assert_allclose(jax.jit(predict_logits)(params, inputs), reference, rtol=1e-5, atol=1e-5)
    fast = with_compute_dtype(params, "bfloat16")
    approx = np.asarray(jax.jit(predict_logits)(fast, inputs))
    assert not np.array_equal(approx, np.asarray(predict_logits(params, inputs)))
    np.testing.assert_allclose(approx, reference, atol=0.02 * np.abs(reference).max())


def test_auto_compute_dtype_is_bfloat16_only_on_a_cpu_with_bfloat16_units(tmp_path):
    from gpp.perception import success

    amx, plain = tmp_path / "amx", tmp_path / "plain"
    amx.write_text("processor\t: 0\nflags\t\t: fpu sse avx2 avx512f amx_bf16 amx_tile\n")
    plain.write_text("processor\t: 0\nflags\t\t: fpu sse avx2 avx512f avx512bw\n")
    assert success.cpu_has_bf16_units(amx) and not success.cpu_has_bf16_units(plain)
    assert not success.cpu_has_bf16_units(tmp_path / "missing")
    for cpuinfo, cpu_dtype in ((amx, "bfloat16"), (plain, "float32")):
        assert success.resolve_compute_dtype("auto", "cpu", cpuinfo) == cpu_dtype
        assert success.resolve_compute_dtype("auto", "gpu", cpuinfo) == "float32"  # TF32 by XLA's default
    assert success.resolve_compute_dtype("float32", backend="cpu") == "float32"
    assert success.resolve_compute_dtype("bfloat16", backend="gpu") == "bfloat16"
    with pytest.raises(GppError, match="auto, bfloat16, float32"):
        success.resolve_compute_dtype("float16")


def test_bfloat16_compute_keeps_the_parameters_and_the_predictions():
    from gpp.perception.success import with_compute_dtype

    params = init_success(SuccessConfig.for_kind("grasp", **SMALL), seed=4)
    fast = with_compute_dtype(params, "bfloat16")
    assert fast.config.compute_dtype == "bfloat16" and fast.state is params.state
    inputs = jnp.asarray(np.random.default_rng(4).normal(0, 0.02, (6, 128, 3)), jnp.float32)
    exact, approx = np.asarray(jax.jit(predict)(params, inputs)), np.asarray(jax.jit(predict)(fast, inputs))
    assert not np.array_equal(exact, approx)  # the products did run in bfloat16
    np.testing.assert_allclose(approx, exact, atol=0.02)
    np.testing.assert_allclose(
        jax.jit(predict)(with_compute_dtype(fast, "float32"), inputs), exact, atol=1e-6
    )
    with pytest.raises(GppError, match="bfloat16, float32"):
        with_compute_dtype(params, "float16")


def _encoder_weights(params) -> int:
    """Per-point multiply-adds of the PCN encoder: the sizes of its shared MLPs' kernels."""
    leaves = jax.tree.leaves_with_path(nnx.to_pure_dict(params.state)["encoder"])
    return sum(int(np.size(x)) for path, x in leaves if path[-1].key == "kernel")


def test_narrow_recipe_cuts_the_grasp_encoder_16x():
    from gpp.perception.success_recipes import get_recipe

    full, narrow = get_recipe("full"), get_recipe("narrow")
    assert narrow.shards == full.shards and narrow.grasp_train == full.grasp_train  # same data and schedule
    big, small = init_success(full.grasp_model), init_success(narrow.grasp_model, seed=1)
    ratio = _encoder_weights(big) / _encoder_weights(small)
    assert 15 < ratio < 17, ratio
    inputs = jnp.asarray(np.random.default_rng(5).normal(0, 0.02, (4, 128, 3)), jnp.float32)
    probs = np.asarray(jax.jit(predict)(small, inputs))
    assert probs.shape == (4,) and np.all((probs >= 0) & (probs <= 1))
    assert small.config.min_points == MIN_GRASP_POINTS  # the grasp kind's gate is kept
    assert default_sp_weights("grasp", weights="narrow").parts[-2:] == ("sp_grasp", "narrow")
    with pytest.raises(GppError, match="valid SP weight sets: default, narrow"):
        default_sp_weights("grasp", weights="wide")


def _toy_grasps(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Inputs whose label is whether the points span the closing width (an easy, learnable rule)."""
    labels = rng.random(n) < 0.5
    width = np.where(labels, 0.035, 0.008)
    points = rng.normal(0, 1.0, (n, 128, 3)) * np.array([0.002, 1.0, 0.01])
    points[:, :, 1] = rng.uniform(-1, 1, (n, 128)) * width[:, None]
    return points.astype(np.float32), labels


def test_tiny_training_lowers_the_loss():
    from gpp.perception.training import TrainConfig

    inputs, labels = _toy_grasps(np.random.default_rng(4), 96)
    config = SuccessConfig.for_kind("grasp", **SMALL)
    train = TrainConfig(steps=60, batch_size=16, steps_per_call=20, learning_rate=3e-3, warmup_steps=1)
    params, info = train_success(config, train, inputs, labels, progress=None)
    assert info["steps"] == 60 and len(info["loss"]) == 3
    assert info["loss"][-1] < 0.8 * info["loss"][0]
    p = np.asarray(predict(params, jnp.asarray(inputs)))
    assert np.mean((p > 0.5) == labels) > 0.8


def test_early_stopping_returns_the_state_with_the_lowest_validation_bce():
    from gpp.perception.calibration import binary_nll
    from gpp.perception.success_training import probabilities, success_logits
    from gpp.perception.training import TrainConfig

    rng = np.random.default_rng(5)
    inputs, labels = _toy_grasps(rng, 64)
    # validation labels unrelated to the inputs: training on the real rule makes validation worse, so the
    # selected state is not simply the last one
    val_inputs, _ = _toy_grasps(rng, 48)
    val_labels = rng.random(48) < 0.5
    config = SuccessConfig.for_kind("grasp", **SMALL)
    train = TrainConfig(steps=80, batch_size=16, steps_per_call=10, learning_rate=3e-3, warmup_steps=1)
    params, info = train_success(
        config, train, inputs, labels, progress=None, validation=(val_inputs, val_labels), validate_every=1
    )
    steps = [step for step, _ in info["validation"]]
    values = [value for _, value in info["validation"]]
    assert steps == list(range(10, 81, 10)) and info["steps"] == 80
    assert info["selected_step"] == steps[int(np.argmin(values))]
    bce = binary_nll(probabilities(success_logits(params, val_inputs), 1.0), val_labels)
    assert bce == pytest.approx(min(values), rel=1e-4)
    with pytest.raises(GppError, match="validation"):
        empty = (val_inputs[:0], val_labels[:0])
        train_success(config, train, inputs, labels, progress=None, validation=empty)


def test_fit_temperature_recovers_a_known_temperature():
    rng = np.random.default_rng(5)
    true_logit = rng.normal(0, 2.0, 20000)
    labels = rng.random(20000) < 1 / (1 + np.exp(-true_logit))
    assert fit_temperature(3.0 * true_logit, labels) == pytest.approx(3.0, rel=0.08)


def test_success_scores_on_known_predictions():
    p = np.array([0.99, 0.97, 0.96, 0.2, 0.6, 0.1])
    y = np.array([True, True, False, False, True, False])
    s = success_scores(p, y, 0.95)
    assert s["accuracy"] == pytest.approx(5 / 6)
    assert s["precision_at_threshold"] == pytest.approx(2 / 3)
    assert s["predicted_at_threshold"] == 3
    assert s["auroc"] == pytest.approx(8 / 9)
    assert s["max_probability"] == pytest.approx(0.99)
    below = success_scores(p * 0.9, y, 0.95)  # nothing reaches 0.95: precision undefined, max P says why
    assert np.isnan(below["precision_at_threshold"]) and below["predicted_at_threshold"] == 0
    assert below["max_probability"] == pytest.approx(0.891)


def test_checkpoint_round_trip_and_errors(tmp_path):
    config = dataclasses.replace(SuccessConfig.for_kind("grasp", **SMALL), temperature=1.7)
    params = init_success(config, seed=6)
    save_success(tmp_path / "g", params, {"note": "test"})
    fn, loaded = load_grasp_predictor(tmp_path / "g")
    assert loaded.config == config
    x = jnp.asarray(np.random.default_rng(6).normal(0, 0.01, (3, 128, 3)), jnp.float32)
    np.testing.assert_allclose(np.asarray(fn(x)), np.asarray(predict(params, x)), rtol=1e-6)
    with pytest.raises(GppError, match="config.json"):
        load_success(tmp_path / "missing")
    with pytest.raises(GppError, match="expected place"):
        load_success(tmp_path / "g", "place")
    other = init_success(
        SuccessConfig.for_kind("grasp", encoder_widths1=(8, 8), encoder_widths2=(16, 32), head_widths=(32,))
    )
    save_success(tmp_path / "bad", other)
    (tmp_path / "bad" / "config.json").write_text((tmp_path / "g" / "config.json").read_text())
    with pytest.raises(GppError, match="params.msgpack"):
        load_success(tmp_path / "bad")
    (tmp_path / "g" / "params.msgpack").unlink()
    with pytest.raises(GppError, match="params.msgpack"):
        load_success(tmp_path / "g")


def test_recalibrating_a_weight_set_refits_only_the_temperatures(tmp_path, monkeypatch):
    import json

    import gpp.perception.success as success
    from gpp.perception.checkpoint import weights_digest
    from gpp.perception.success_recipes import recalibrate_sp_set
    from gpp.perception.success_training import gate, success_logits

    rng = np.random.default_rng(3)
    shipped = tmp_path / "weights"
    for kind, n_points in (("grasp", 128), ("place", 64)):
        config = SuccessConfig.for_kind(kind, num_points=n_points, **SMALL)
        save_success(shipped / f"sp_{kind}" / "default", init_success(config, seed=1), {"recipe": "test"})
    data = tmp_path / "val"
    data.mkdir()
    arrays = {}
    for kind, n_points, n in (("grasp", 128, 40), ("place", 64, 24)):
        arrays[f"{kind}_inputs"] = rng.normal(0, 0.02, (n, n_points, 3)).astype(np.float32)
        arrays[f"{kind}_label"] = rng.random(n) < 0.3
    np.savez(data / "shard_00000.npz", **arrays)
    (data / "dataset.json").write_text(json.dumps({"split": "train", "num_shards": 1}))
    monkeypatch.setattr(success, "WEIGHTS_DIR", shipped)
    before = {k: weights_digest(success.default_sp_weights(k)) for k in ("grasp", "place")}
    out = tmp_path / "out"
    records = recalibrate_sp_set(data, out)
    for kind in ("grasp", "place"):
        old = success.load_success(shipped / f"sp_{kind}" / "default")
        new = success.load_success(out / f"sp_{kind}" / "default")
        inputs, labels = arrays[f"{kind}_inputs"], arrays[f"{kind}_label"]
        kept = gate(old, inputs)
        expected = fit_temperature(success_logits(old, inputs[kept]), labels[kept])
        assert new.config.temperature == pytest.approx(expected) == records[kind]["temperature"]
        assert dataclasses.replace(new.config, temperature=old.config.temperature) == old.config
        old_bytes = (shipped / f"sp_{kind}" / "default" / "params.msgpack").read_bytes()
        assert (out / f"sp_{kind}" / "default" / "params.msgpack").read_bytes() == old_bytes
        _, metadata = success.read_success_config(out / f"sp_{kind}" / "default")
        assert metadata["recipe"] == "test"
        assert metadata["recalibration"]["previous_temperature"] == old.config.temperature
        assert metadata["recalibration"]["samples"] == len(labels)
        assert weights_digest(out / f"sp_{kind}" / "default") != before[kind]
    # calibrated on the obstacle-free grasps only (the place network on all its samples as before)
    with pytest.raises(GppError, match="no grasp_obstacle_free"):
        recalibrate_sp_set(data, out, grasp_samples="obstacle_free")
    free = rng.random(40) < 0.5
    np.savez(data / "shard_00000.npz", **arrays, grasp_obstacle_free=free)
    records = recalibrate_sp_set(data, tmp_path / "free", grasp_samples="obstacle_free")
    old = success.load_success(shipped / "sp_grasp" / "default")
    inputs, labels = arrays["grasp_inputs"][free], arrays["grasp_label"][free]
    kept = gate(old, inputs)
    expected = fit_temperature(success_logits(old, inputs[kept]), labels[kept])
    assert records["grasp"]["temperature"] == pytest.approx(expected)
    assert records["grasp"]["samples"] == int(free.sum())
    assert records["grasp"]["grasp_samples"] == "obstacle_free"
    assert records["place"]["samples"] == 24
    (data / "dataset.json").write_text(json.dumps({"split": "test1", "num_shards": 1}))
    with pytest.raises(GppError, match="held-out samples of the train"):
        recalibrate_sp_set(data, out)


def test_label_choices_and_their_dataset_fields():
    from gpp.perception.success import label_key

    assert label_key(SuccessConfig.for_kind("grasp")) == "grasp_label"
    assert label_key(SuccessConfig.for_kind("grasp", label="antipodal")) == "grasp_antipodal"
    assert label_key(SuccessConfig.for_kind("place")) == "place_label"
    with pytest.raises(GppError, match="judge"):
        SuccessConfig.for_kind("place", label="antipodal")
    with pytest.raises(GppError, match="antipodal"):
        SuccessConfig.for_kind("grasp", label="stable")


def _fake_sp_split(directory, config, rng, n_grasp=48, n_place=12):
    """An SP dataset directory with the manifest `generate_sp_datasets` expects and random samples whose
    antipodal flags differ from the judge's labels."""
    import json

    from gpp.perception.success_data import _config_json

    directory.mkdir(parents=True)
    (directory / "dataset.json").write_text(json.dumps(_config_json(config)))
    for index in range(config.num_shards):
        antipodal = rng.random(n_grasp) < 0.6
        np.savez(
            directory / f"shard_{index:05d}.npz",
            grasp_inputs=rng.normal(0, 0.02, (n_grasp, 128, 3)).astype(np.float32),
            grasp_label=antipodal & (rng.random(n_grasp) < 0.3),
            grasp_antipodal=antipodal,
            grasp_obstacle_free=rng.random(n_grasp) < 0.5,
            place_inputs=rng.normal(0, 0.05, (n_place, 64, 3)).astype(np.float32),
            place_label=rng.random(n_place) < 0.4,
        )


def test_a_grasp_network_of_the_antipodal_label_trains_and_scores_on_it(tmp_path):
    from gpp.perception.success import read_success_config
    from gpp.perception.success_data import load_sp_dataset
    from gpp.perception.success_recipes import SPLITS, get_recipe, run_sp_recipe

    recipe = get_recipe("tiny", grasp_label="antipodal")
    rng = np.random.default_rng(4)
    for split in SPLITS:
        _fake_sp_split(tmp_path / "data" / split, recipe.data_config(split), rng)
    report = run_sp_recipe(recipe, tmp_path / "data", tmp_path / "out", progress=False, networks=("grasp",))
    grasp_dir = tmp_path / "out" / "weights" / "sp_grasp" / "default"
    config, metadata = read_success_config(grasp_dir)
    train = load_sp_dataset(tmp_path / "data" / "train")
    assert config.label == metadata["label"] == "antipodal"
    assert metadata["train_positive_rate"] == pytest.approx(train["grasp_antipodal"].mean())
    assert not (tmp_path / "out" / "weights" / "sp_place").exists()
    assert set(report["scores"]) == {"grasp"}
    test1 = load_sp_dataset(tmp_path / "data" / "test1")
    scored = report["scores"]["grasp"]["test1"]
    assert scored["positive_rate"] == pytest.approx(test1["grasp_antipodal"].mean())
    assert test1["grasp_antipodal"].mean() != pytest.approx(test1["grasp_label"].mean())
    with pytest.raises(GppError, match="valid"):
        run_sp_recipe(recipe, tmp_path / "data", tmp_path / "out", progress=False, networks=("hand",))
    with pytest.raises(GppError, match="antipodal, judge"):  # before any data is read or generated
        run_sp_recipe(get_recipe("tiny", grasp_label="stable"), tmp_path / "none", tmp_path / "out")
    assert not (tmp_path / "none").exists()


def test_a_grasp_network_of_the_obstacle_free_grasps_trains_and_scores_on_them(tmp_path):
    from gpp.perception.success import read_success_config
    from gpp.perception.success_data import load_sp_dataset
    from gpp.perception.success_recipes import SPLITS, get_recipe, run_sp_recipe

    recipe = get_recipe("tiny", grasp_samples="obstacle_free")
    rng = np.random.default_rng(5)
    for split in SPLITS:
        _fake_sp_split(tmp_path / "data" / split, recipe.data_config(split), rng)
    report = run_sp_recipe(recipe, tmp_path / "data", tmp_path / "out", progress=False)
    _, metadata = read_success_config(tmp_path / "out" / "weights" / "sp_grasp" / "default")
    train = load_sp_dataset(tmp_path / "data" / "train")
    free = train["grasp_obstacle_free"]
    assert metadata["grasp_samples"] == "obstacle_free"
    assert metadata["train_samples"] == int(free.sum()) < len(free)
    assert metadata["train_positive_rate"] == pytest.approx(train["grasp_label"][free].mean())
    test1 = load_sp_dataset(tmp_path / "data" / "test1")
    assert report["scores"]["grasp"]["test1"]["n"] == int(test1["grasp_obstacle_free"].sum())
    assert report["scores"]["place"]["test1"]["n"] == len(test1["place_label"])  # places: every sample
    with pytest.raises(GppError, match="all, obstacle_free"):  # before any data is read or generated
        run_sp_recipe(get_recipe("tiny", grasp_samples="kept"), tmp_path / "none", tmp_path / "out")
    assert not (tmp_path / "none").exists()


def test_the_label_field_leaves_the_digest_of_judge_networks_alone(tmp_path):
    import json

    from gpp.perception.checkpoint import weights_digest

    config = SuccessConfig.for_kind("grasp", **SMALL)
    path = save_success(tmp_path / "g", init_success(config, seed=2))
    with_field = weights_digest(path)
    document = json.loads((path / "config.json").read_text())
    assert document["config"].pop("label") == "judge"
    (path / "config.json").write_text(json.dumps(document))
    assert weights_digest(path) == with_field
    antipodal = dataclasses.replace(config, label="antipodal")
    assert weights_digest(save_success(tmp_path / "a", init_success(antipodal, seed=2))) != with_field


def test_a_network_with_the_certainty_column_learns_from_it(tmp_path):
    import json

    from gpp.perception.checkpoint import weights_digest
    from gpp.perception.success import network_inputs
    from gpp.perception.success_training import _augment_grasp, _augment_place
    from gpp.perception.training import TrainConfig

    rng = np.random.default_rng(5)
    n = 128
    # the points say nothing; the label is whether the closing region's points were sensed (certainty 1)
    labels = rng.random(n) < 0.5
    dataset = {
        "grasp_inputs": rng.normal(0, 0.02, (n, 128, 3)).astype(np.float32),
        "grasp_certainty": np.where(labels[:, None], 1.0, rng.uniform(0.2, 0.6, (n, 128))).astype(np.float32),
    }
    config = SuccessConfig.for_kind("grasp", certainty_input=True, **SMALL)
    inputs = network_inputs(dataset, config)
    assert inputs.shape == (n, 128, 4)
    np.testing.assert_array_equal(inputs[..., 3], dataset["grasp_certainty"])
    np.testing.assert_array_equal(
        network_inputs(dataset, SuccessConfig.for_kind("grasp")), dataset["grasp_inputs"]
    )
    with pytest.raises(GppError, match="grasp_certainty"):
        network_inputs({"grasp_inputs": dataset["grasp_inputs"]}, config)
    with pytest.raises(GppError, match=r"\(S, 128, 4\)"):
        train_success(config, TrainConfig(steps=1), dataset["grasp_inputs"], labels, progress=None)
    key = jax.random.key(0)
    for augment in (_augment_grasp, _augment_place):
        turned = np.asarray(augment(jnp.asarray(inputs[0]), key))
        np.testing.assert_array_equal(turned[:, 3], inputs[0, :, 3])
    train = TrainConfig(steps=80, batch_size=16, steps_per_call=20, learning_rate=3e-3, warmup_steps=1)
    params, _ = train_success(config, train, inputs, labels, progress=None)
    p = np.asarray(predict(params, jnp.asarray(inputs)))
    assert np.mean((p > 0.5) == labels) > 0.9
    # the CLI's scorers (gpp grasps / places --score sp) give a known cloud certainty 1
    from gpp.perception.success import score_cloud_grasps, score_cloud_places

    cloud = rng.normal(0, 0.02, (600, 3)) + np.array([0.4, 0.0, 0.0])
    poses = np.stack([_hand_pose(rng, np.array([0.4, 0.0, 0.0])) for _ in range(3)])
    assert score_cloud_grasps(cloud, poses, params).shape == (3,)
    place = init_success(SuccessConfig.for_kind("place", certainty_input=True, **SMALL), seed=1)
    assert np.all(np.isfinite(score_cloud_places(cloud, np.tile(np.eye(4), (2, 1, 1)), place)))
    # the column is stored in the checkpoint, and a network without it keeps its digest
    path = save_success(tmp_path / "c", params)
    assert load_success(path, "grasp").config.certainty_input
    plain = save_success(tmp_path / "p", init_success(SuccessConfig.for_kind("grasp", **SMALL), seed=2))
    before = weights_digest(plain)
    document = json.loads((plain / "config.json").read_text())
    assert document["config"].pop("certainty_input") is False
    (plain / "config.json").write_text(json.dumps(document))
    assert weights_digest(plain) == before


def test_the_mirror_augmentation_reaches_all_four_symmetries_and_keeps_extra_columns():
    from gpp.perception.success_training import _AUGMENT, _mirror_grasp, _mirror_place

    rng = np.random.default_rng(3)
    points = jnp.asarray(rng.normal(0, 0.02, (128, 4)).astype(np.float32))
    seen = set()
    for i in range(64):
        out = np.asarray(_mirror_grasp(points, jax.random.key(i)))
        np.testing.assert_array_equal(out[:, 2:], np.asarray(points[:, 2:]))  # z and certainty kept
        signs = np.sign(out[:, :2] / np.asarray(points[:, :2]))
        assert np.all(signs == signs[0])  # one sign pattern for the whole cloud
        seen.add(tuple(signs[0].astype(int)))
    assert seen == {(1, 1), (-1, -1), (-1, 1), (1, -1)}
    # the place mirror: a yaw, then maybe x -> -x; heights and certainty kept, radii kept
    mirrored = set()
    for i in range(32):
        out = np.asarray(_mirror_place(points, jax.random.key(i)))
        np.testing.assert_allclose(out[:, 2:], np.asarray(points[:, 2:]), atol=1e-7)
        np.testing.assert_allclose(
            np.linalg.norm(out[:, :2], axis=1), np.linalg.norm(np.asarray(points[:, :2]), axis=1), atol=1e-6
        )
        # a mirror flips the orientation of the x-y plane: the sign of the cross product of two rows
        a, b = np.asarray(points[:2, :2])
        c, d = out[:2, :2]
        mirrored.add(bool(np.sign(a[0] * b[1] - a[1] * b[0]) != np.sign(c[0] * d[1] - c[1] * d[0])))
    assert mirrored == {True, False}
    assert set(_AUGMENT) == {("grasp", False), ("grasp", True), ("place", False), ("place", True)}
    labels = rng.random(32) < 0.5
    config = SuccessConfig.for_kind("grasp", **SMALL)
    from gpp.perception.training import TrainConfig

    train = TrainConfig(steps=4, batch_size=8, steps_per_call=2, learning_rate=1e-3, warmup_steps=1)
    inputs = rng.normal(0, 0.02, (32, 128, 3)).astype(np.float32)
    _, info = train_success(config, train, inputs, labels, progress=None, mirror=True)
    assert info["steps"] == 4


def test_fine_tuning_starts_from_the_given_weights_and_keeps_them_when_no_step_helps(tmp_path):
    from gpp.perception.checkpoint import weights_digest
    from gpp.perception.success import read_success_config
    from gpp.perception.success_recipes import SPLITS, get_recipe, run_sp_recipe
    from gpp.perception.training import TrainConfig

    rng = np.random.default_rng(9)
    config = SuccessConfig.for_kind("grasp", **SMALL)
    inputs = rng.normal(0, 0.02, (48, 128, 3)).astype(np.float32)
    labels = rng.random(48) < 0.4
    train = TrainConfig(steps=40, batch_size=8, steps_per_call=10, learning_rate=3e-3, warmup_steps=1)
    trained, _ = train_success(config, train, inputs, labels, progress=None)
    # a zero learning rate changes nothing, so the starting weights are the selected ones (step 0)
    frozen = dataclasses.replace(train, learning_rate=0.0)
    kept, info = train_success(
        config, frozen, inputs, labels, init=trained, progress=None, validation=(inputs[:16], labels[:16])
    )
    assert info["selected_step"] == 0 and info["validation"][0][0] == 0
    for a, b in zip(
        jax.tree.leaves(nnx.to_pure_dict(kept.state)),
        jax.tree.leaves(nnx.to_pure_dict(trained.state)),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # the network comes back under the config it was tuned for: a new label sticks (the start's came back)
    relabelled, _ = train_success(
        dataclasses.replace(config, label="antipodal"), frozen, inputs, labels, init=trained, progress=None
    )
    assert relabelled.config.label == "antipodal" and trained.config.label == "judge"
    wider = SuccessConfig.for_kind("grasp", **{**SMALL, "head_widths": (64,)})
    with pytest.raises(GppError, match="head_widths"):
        train_success(wider, frozen, inputs, labels, init=trained, progress=None)
    # the recipe: a folder of weights (train/sp_train.py's OUT/weights) as the start, recorded in the metadata
    recipe = get_recipe("tiny")
    for split in SPLITS:
        _fake_sp_split(tmp_path / "data" / split, recipe.data_config(split), rng)
    run_sp_recipe(recipe, tmp_path / "data", tmp_path / "first", progress=False, networks=("grasp",))
    start = tmp_path / "first" / "weights"
    tuned = dataclasses.replace(recipe, init_weights=str(start), grasp_label="antipodal")
    run_sp_recipe(tuned, tmp_path / "data", tmp_path / "second", progress=False, networks=("grasp",))
    saved, metadata = read_success_config(tmp_path / "second" / "weights" / "sp_grasp" / "default")
    assert saved.label == "antipodal" and metadata["label"] == "antipodal"  # a judge start, tuned to G_i
    record = metadata["init_weights"]
    assert record["weights"] == str(start)
    assert record["digest"] == weights_digest(start / "sp_grasp" / "default")
    assert record["metadata"]["recipe"] == "tiny" and "validation_bce" not in record["metadata"]
    assert metadata["validation_bce"][0][0] == 0  # the starting weights were validated


def test_results_table_shows_the_largest_probability_where_precision_is_undefined():
    from gpp.perception.success_eval import results_table

    y = np.array([True, False, False, True])
    scores = {"grasp": {"test1": success_scores(np.array([0.8, 0.3, 0.1, 0.6]), y, 0.95)}}
    row = results_table(scores).splitlines()[2]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[:2] == ["grasp", "test1"]
    assert cells[5] == "- [0] (0.97)"  # no prediction at 0.95; the paper's precision beside it
    assert cells[-2] == "0.800" and cells[-1] == "-"  # max P; no oracle without grasp_hits_own
    assert len(cells) == len(results_table(scores).splitlines()[0].strip("|").split("|"))


def test_the_object_only_oracle_selects_antipodal_grasps_clear_of_their_object():
    from gpp.perception.success_eval import oracle_scores, results_table

    antipodal = np.array([True, True, True, False, True])
    hits_own = np.array([False, True, False, False, False])
    judge = np.array([True, False, False, False, True])  # the third: another object against the hand
    data = {"grasp_antipodal": antipodal, "grasp_hits_own": hits_own}
    assert oracle_scores(data, judge) == {"oracle_precision": 2 / 3, "oracle_n": 3}
    assert oracle_scores(data, antipodal)["oracle_precision"] == 1.0  # exact on the antipodal label
    older = {"grasp_antipodal": antipodal}  # shards written before grasp_hits_own was stored
    assert oracle_scores(older, judge)["oracle_n"] == 0
    row = {**success_scores(np.full(5, 0.5), judge, 0.95), **oracle_scores(data, judge)}
    scores = {"grasp": {"test1": row}}
    assert results_table(scores).splitlines()[2].rstrip("|").split("|")[-1].strip() == "0.667 [3]"
    scores["grasp"]["test1"].update(oracle_scores(older, judge))
    assert results_table(scores).splitlines()[2].rstrip("|").split("|")[-1].strip() == "-"
