"""Tiny training runs lower the losses; the uncertainty stage leaves the shape network untouched."""

import dataclasses

import jax
import numpy as np
import pytest
from conftest import TINY_COMP, TINY_SEG, blob_scene

from gpp.errors import GppError
from gpp.perception.completion import chamfer_distance
from gpp.perception.training import TrainConfig, learning_rate, train_completer, train_segmenter

STEPS = TrainConfig(steps=60, batch_size=4, steps_per_call=20, warmup_steps=5, learning_rate=3e-3)


def test_segmentation_training_lowers_the_loss(rng):
    scenes = [blob_scene(rng, TINY_SEG.num_points, int(rng.integers(1, 4))) for _ in range(16)]
    points = np.stack([s[0] for s in scenes])
    ids = np.stack([s[1] for s in scenes])
    _, history = train_segmenter(TINY_SEG, STEPS, points, ids, progress=None)
    assert history["steps"] == 60
    assert history["loss"][-1] < 0.8 * history["loss"][0]


def _spheres(rng, count, n_partial, n_gt):
    partial, gt = [], []
    for _ in range(count):
        centre = np.array([rng.uniform(0.32, 0.46), rng.uniform(-0.1, 0.1), -0.08 + 0.04])
        d = rng.normal(size=(n_gt, 3))
        surface = centre + 0.04 * d / np.linalg.norm(d, axis=1, keepdims=True)
        gt.append(surface)
        top = surface[surface[:, 2] > centre[2]]
        partial.append(top[rng.choice(len(top), n_partial)])
    return np.asarray(partial, np.float32), np.asarray(gt, np.float32)


def test_completion_stages(rng):
    partial, gt = _spheres(rng, 16, TINY_COMP.num_points_in, 256)
    shaped, history = train_completer(TINY_COMP, STEPS, partial, gt, "shape", progress=None)
    assert history["loss"][-1] < 0.8 * history["loss"][0]
    tuned, history = train_completer(TINY_COMP, STEPS, partial, gt, "uncertainty", init=shaped, progress=None)
    assert history["loss"][-1] < history["loss"][0]
    for name in ("encoder", "decoder"):
        for a, b in zip(jax.tree.leaves(shaped.state[name]), jax.tree.leaves(tuned.state[name]), strict=True):
            np.testing.assert_array_equal(a, b)
    changed = [
        not np.array_equal(a, b)
        for a, b in zip(
            jax.tree.leaves(shaped.state["uncertainty"]),
            jax.tree.leaves(tuned.state["uncertainty"]),
            strict=True,
        )
    ]
    assert all(changed)


def test_learning_rate_schedule_follows_steps_or_time():
    config = TrainConfig(steps=1000, warmup_steps=100, learning_rate=1.0, max_seconds=10.0)
    assert learning_rate(config, 0, 0.0) < 0.02
    assert abs(learning_rate(config, 100, 0.0) - (0.01 + 0.99 * 0.5 * (1 + np.cos(np.pi * 0.1)))) < 1e-6
    # Halfway in time but early in steps: the time budget sets the progress.
    assert abs(learning_rate(config, 200, 5.0) - (0.01 + 0.99 * 0.5)) < 1e-6
    assert abs(learning_rate(config, 1000, 0.0) - 0.01) < 1e-9


def test_training_resumes_from_the_shipped_layout(tmp_path):
    """`--resume` accepts a weights folder as shipped (<kind>/default) as well as one an earlier run wrote."""
    from gpp.perception.checkpoint import save_checkpoint
    from gpp.perception.recipes import _resumed
    from gpp.perception.segmentation import init_segmenter

    params = init_segmenter(TINY_SEG, seed=3)
    save_checkpoint(tmp_path / "shipped" / "segmentation" / "default", params, dtype="float32")
    resumed = _resumed(tmp_path / "shipped", "segmentation", TINY_SEG)
    for a, b in zip(jax.tree.leaves(params.state), jax.tree.leaves(resumed.state), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    save_checkpoint(tmp_path / "run" / "segmentation" / TINY_SEG.task, params, dtype="float32")
    assert _resumed(tmp_path / "run", "segmentation", TINY_SEG) is not None


def test_resuming_across_a_changed_input_is_refused(tmp_path):
    """A segmenter trained without the local shape inputs cannot continue with them (another first layer)."""
    import dataclasses

    import pytest

    from gpp.errors import GppError
    from gpp.perception.checkpoint import save_checkpoint
    from gpp.perception.recipes import _resumed
    from gpp.perception.segmentation import init_segmenter

    save_checkpoint(tmp_path / "w" / "segmentation" / "default", init_segmenter(TINY_SEG), dtype="float32")
    with pytest.raises(GppError, match="local_shape"):
        _resumed(tmp_path / "w", "segmentation", dataclasses.replace(TINY_SEG, local_shape=True))


def test_recipe_job_resumes_one_network_and_starts_the_other_fresh(tmp_path):
    """The tiny recipe end to end (data, both networks, checkpoints), then continued with a segmenter whose
    input changed: refused unless that network is named in `fresh`."""
    import dataclasses

    import pytest

    from gpp.errors import GppError
    from gpp.perception.checkpoint import read_config
    from gpp.perception.recipes import get_recipe, run_recipe

    recipe = get_recipe("tiny")
    quiet = {"progress": False, "log": lambda *_: None}
    run_recipe(recipe, tmp_path / "data", tmp_path / "first", **quiet)
    for kind in ("segmentation", "completion"):
        assert (tmp_path / "first" / kind / "packing" / "params.msgpack").is_file()
    changed = dataclasses.replace(
        recipe, segmentation=dataclasses.replace(recipe.segmentation, local_shape=True)
    )
    with pytest.raises(GppError, match="local_shape"):
        run_recipe(
            changed,
            tmp_path / "data",
            tmp_path / "second",
            parts=("segmentation",),
            resume=tmp_path / "first",
            **quiet,
        )
    with pytest.raises(GppError, match="network"):
        run_recipe(changed, tmp_path / "data", tmp_path / "second", fresh=("segmenter",), **quiet)
    report = run_recipe(
        changed,
        tmp_path / "data",
        tmp_path / "second",
        parts=("segmentation",),
        resume=tmp_path / "first",
        fresh=("segmentation",),
        **quiet,
    )
    assert report["steps"]["segmentation"] == recipe.segmentation_training.steps
    _, config, metadata = read_config(tmp_path / "second" / "segmentation" / "packing")
    assert config.local_shape
    assert "resumed_from" not in metadata  # started fresh
    assert metadata["training"]["steps_run"] == recipe.segmentation_training.steps
    # a resumed network keeps the chain of its stages: the source's digest and training metadata
    from gpp.perception.checkpoint import weights_digest

    first = tmp_path / "first" / "completion" / "packing"
    report = run_recipe(
        recipe, tmp_path / "data", tmp_path / "third", parts=("completion",), resume=first.parents[1], **quiet
    )
    _, _, before = read_config(first)
    _, _, after = read_config(tmp_path / "third" / "completion" / "packing")
    assert [s["steps_run"] for s in after["training"]] == [
        report["steps"]["completion_shape"],
        report["steps"]["completion_uncertainty"],
    ]
    assert after["resumed_from"] == {
        "digest": weights_digest(first),
        "training": before["training"],
        "validation": before["validation"],
    }


def test_coverage_weight_weighs_the_backward_half(rng):
    """chamfer_distance(a, b, w) = (forward + w backward) / (1 + w) against a NumPy reference; w = 1 is the
    symmetric distance of every metric."""
    a, b = rng.normal(size=(40, 3)).astype(np.float32), rng.normal(size=(70, 3)).astype(np.float32)
    d = np.linalg.norm(a[:, None] - b[None], axis=-1)
    forward, backward = d.min(axis=1).mean(), d.min(axis=0).mean()
    np.testing.assert_allclose(chamfer_distance(a, b), 0.5 * (forward + backward), rtol=1e-5)
    np.testing.assert_allclose(chamfer_distance(a, b, 1.0), chamfer_distance(a, b), rtol=1e-7)
    np.testing.assert_allclose(chamfer_distance(a, b, 3.0), (forward + 3 * backward) / 4, rtol=1e-5)
    with pytest.raises(GppError, match="coverage_weight"):
        TrainConfig(coverage_weight=-1.0)
    with pytest.raises(GppError, match="batch_size"):
        TrainConfig(batch_size=0)


def test_coverage_weight_changes_the_shape_training(rng):
    partial, gt = _spheres(rng, 8, TINY_COMP.num_points_in, 256)
    config = TrainConfig(steps=20, batch_size=4, steps_per_call=20, warmup_steps=5, learning_rate=3e-3)
    plain, _ = train_completer(TINY_COMP, config, partial, gt, "shape", progress=None)
    weighted, _ = train_completer(
        TINY_COMP, dataclasses.replace(config, coverage_weight=3.0), partial, gt, "shape", progress=None
    )
    differs = [
        not np.array_equal(x, y)
        for x, y in zip(jax.tree.leaves(plain.state), jax.tree.leaves(weighted.state), strict=True)
    ]
    assert any(differs)
