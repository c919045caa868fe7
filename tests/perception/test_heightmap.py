"""The height-map backbone of the segmenter (ours, SegmentationConfig.backbone = "heightmap"): batching, what
it reads, the config checks, checkpoints and a tiny training run."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import TINY_SEG, blob_scene

from gpp.errors import GppError
from gpp.perception.checkpoint import load_checkpoint, save_checkpoint
from gpp.perception.segmentation import SegmentationConfig, init_segmenter, segment, segment_logits
from gpp.perception.training import TrainConfig, train_segmenter

TINY_HM = dataclasses.replace(
    TINY_SEG, backbone="heightmap", grid_cells=16, cell_m=0.02, image_widths=(8, 16)
)


def test_heightmap_segmenter_shapes_and_batching(rng):
    params = init_segmenter(TINY_HM, seed=1)
    clouds = np.stack([blob_scene(rng, 128, 3)[0] for _ in range(3)])
    batched = jax.jit(jax.vmap(segment, in_axes=(None, 0)))(params, jnp.asarray(clouds))
    assert batched.probs.shape == (3, 128, TINY_HM.num_slots)
    assert np.all(np.isfinite(np.asarray(batched.probs)))
    for b in range(3):
        single = segment(params, jnp.asarray(clouds[b]))
        np.testing.assert_allclose(batched.probs[b], single.probs, atol=1e-5)


def test_heightmap_reads_the_heights_of_other_cells(rng):
    """A point's logits change when another cell's height changes (the U-Net's context), and points off the
    grid read its border instead of failing."""
    params = init_segmenter(TINY_HM, seed=2)
    cloud, _ = blob_scene(rng, 128, 3)
    far = np.argmax(np.linalg.norm(cloud[:, :2] - cloud[0, :2], axis=1))
    raised = cloud.copy()
    raised[far, 2] += 0.03
    base = np.asarray(segment_logits(params, jnp.asarray(cloud)))
    moved = np.asarray(segment_logits(params, jnp.asarray(raised)))
    assert not np.allclose(base[0], moved[0])
    wide = cloud.copy()
    wide[0, :2] += 1.0  # 1 m off: beyond the 0.32 m grid
    assert np.all(np.isfinite(np.asarray(segment_logits(params, jnp.asarray(wide)))))


def test_heightmap_config_checks():
    with pytest.raises(GppError, match="backbone.*dgcnn.*heightmap"):
        SegmentationConfig(backbone="unet")
    with pytest.raises(GppError, match="divisible"):
        SegmentationConfig(backbone="heightmap", grid_cells=90, image_widths=(8, 16, 32, 64))


def test_heightmap_checkpoint_round_trip_and_mismatch(tmp_path, rng):
    params = init_segmenter(TINY_HM, seed=3)
    save_checkpoint(tmp_path / "seg", params, dtype="float32")
    loaded = load_checkpoint(tmp_path / "seg")
    assert loaded.config == TINY_HM
    cloud = jnp.asarray(blob_scene(rng, 128, 2)[0])
    np.testing.assert_allclose(segment_logits(loaded, cloud), segment_logits(params, cloud), atol=1e-6)
    with pytest.raises(GppError):
        load_checkpoint(tmp_path / "seg", config=TINY_SEG)


def test_heightmap_training_lowers_the_loss(rng):
    scenes = [blob_scene(rng, TINY_HM.num_points, int(rng.integers(1, 4))) for _ in range(16)]
    points = np.stack([s[0] for s in scenes])
    ids = np.stack([s[1] for s in scenes])
    steps = TrainConfig(steps=60, batch_size=4, steps_per_call=20, warmup_steps=5, learning_rate=3e-3)
    _, history = train_segmenter(TINY_HM, steps, points, ids, progress=None)
    assert history["loss"][-1] < 0.8 * history["loss"][0]


def test_resuming_a_point_segmenter_as_a_heightmap_is_refused(tmp_path):
    """--resume with another backbone names the field (--fresh segmentation is the way to switch)."""
    from gpp.perception.recipes import _resumed

    save_checkpoint(tmp_path / "w" / "segmentation" / "default", init_segmenter(TINY_SEG), dtype="float32")
    with pytest.raises(GppError, match="backbone"):
        _resumed(tmp_path / "w", "segmentation", TINY_HM)


# ------------------------------------------------------------------ test-time symmetries (config.symmetries)


def _cells(cloud: np.ndarray, config: SegmentationConfig) -> np.ndarray:
    """(N, 2) height-map cell of each point, as HeightmapNet bins them."""
    from gpp.perception.segmentation import scene_features

    xy = np.asarray(scene_features(jnp.asarray(cloud), config))[:, 3:5] / (config.cell_m / 0.1)
    return np.floor(xy + config.grid_cells / 2).astype(int)


def test_grid_symmetries_map_height_map_cells_onto_cells(rng):
    from gpp.perception.segmentation import grid_symmetry

    cloud, _ = blob_scene(rng, 128, 3)
    g = TINY_HM.grid_cells
    i, j = _cells(cloud, TINY_HM).T
    turned = np.asarray(grid_symmetry(jnp.asarray(cloud), 1, False))
    np.testing.assert_array_equal(_cells(turned, TINY_HM), np.stack([g - 1 - j, i], axis=1))
    mirrored = np.asarray(grid_symmetry(jnp.asarray(cloud), 0, True))
    np.testing.assert_array_equal(_cells(mirrored, TINY_HM), np.stack([g - 1 - i, j], axis=1))
    np.testing.assert_allclose(np.asarray(grid_symmetry(jnp.asarray(cloud), 4, False)), cloud, atol=1e-6)
    np.testing.assert_allclose(turned[:, 2], cloud[:, 2])  # heights unchanged


def test_matched_average_undoes_slot_permutations(rng):
    """Views whose slots are permutations of the first view's average back to the first view exactly."""
    from gpp.perception.segmentation import matched_average

    k = 4
    logits = rng.normal(size=(64, k + 1)).astype(np.float32) * 3.0
    views = [logits]
    for _ in range(3):
        perm = rng.permutation(k)
        views.append(np.concatenate([logits[:, perm], logits[:, k:]], axis=1))
    averaged = np.asarray(matched_average(jnp.asarray(np.stack(views)), 0.7))
    single = np.asarray(matched_average(jnp.asarray(logits[None]), 0.7))
    np.testing.assert_allclose(averaged, single, atol=1e-6)
    np.testing.assert_allclose(single, np.asarray(jax.nn.softmax(logits / 0.7, axis=-1)), atol=1e-6)


def test_symmetries_batching_calibration_and_config(rng):
    from gpp.perception.evaluate import calibrate_segmenter, segmentation_report

    config = dataclasses.replace(TINY_HM, symmetries=8)
    params = init_segmenter(config, seed=3)
    clouds = np.stack([blob_scene(rng, 128, 3)[0] for _ in range(3)])
    ids = np.stack([blob_scene(np.random.default_rng(s), 128, 3)[1] for s in range(3)])
    batched = jax.jit(jax.vmap(segment, in_axes=(None, 0)))(params, jnp.asarray(clouds))
    for b in range(3):
        np.testing.assert_allclose(batched.probs[b], segment(params, jnp.asarray(clouds[b])).probs, atol=1e-5)
    # the average differs from one view, and the report scores what segment gives
    plain = segment(params.replace(config=TINY_HM), jnp.asarray(clouds[0]))
    assert np.abs(np.asarray(plain.probs) - np.asarray(batched.probs[0])).max() > 1e-4
    metrics, arrays = segmentation_report(params, clouds, ids)
    assert arrays["logits"].shape == (3, 8, 128, config.num_slots + 1)
    np.testing.assert_allclose(arrays["certainty"], np.asarray(batched.certainty).ravel(), atol=1e-5)
    calibrated = calibrate_segmenter(params, clouds, ids)
    assert 0.05 <= calibrated.config.temperature <= 20.0 and calibrated.config.symmetries == 8
    with pytest.raises(GppError, match="1, 4, 8"):
        dataclasses.replace(TINY_HM, symmetries=3)
