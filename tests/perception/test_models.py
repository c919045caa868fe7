"""Shapes, batching and invariances of the segmentation and completion networks and their losses."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
from conftest import TINY_COMP, TINY_SEG, blob_scene
from scipy.spatial import cKDTree

from gpp.perception.completion import chamfer_distance, complete, init_completer, mirrored_baseline
from gpp.perception.pointnet import PCNEncoder
from gpp.perception.segmentation import assignment_loss, init_segmenter, segment, segment_logits

TOL = 1e-5


def test_segment_shapes_and_batching(rng):
    params = init_segmenter(TINY_SEG, seed=1)
    clouds = np.stack([blob_scene(rng, 128, 3)[0] for _ in range(3)])
    batched = jax.jit(jax.vmap(segment, in_axes=(None, 0)))(params, jnp.asarray(clouds))
    assert batched.probs.shape == (3, 128, TINY_SEG.num_slots)
    assert batched.labels.shape == (3, 128) and batched.certainty.shape == (3, 128)
    for b in range(3):
        single = segment(params, jnp.asarray(clouds[b]))
        np.testing.assert_allclose(batched.probs[b], single.probs, atol=TOL)
        np.testing.assert_array_equal(batched.labels[b], single.labels)
    probs = np.asarray(batched.probs)
    assert np.all(probs.sum(-1) <= 1 + 1e-6)
    np.testing.assert_allclose(batched.certainty, probs.max(-1), atol=1e-7)
    below = np.asarray(batched.certainty) < TINY_SEG.threshold
    assert np.all(np.asarray(batched.labels)[below] == -1)
    assert np.all(np.asarray(batched.labels)[~below] == probs.argmax(-1)[~below])


def test_complete_shapes_batching_and_translation(rng):
    params = init_completer(TINY_COMP, seed=2)
    segments = rng.normal(0, 0.03, (4, 64, 3)).astype(np.float32) + np.array([0.4, 0.0, -0.05], np.float32)
    batched = jax.jit(jax.vmap(complete, in_axes=(None, 0)))(params, jnp.asarray(segments))
    assert batched.points.shape == (4, TINY_COMP.num_points_out, 3)
    assert batched.certainty.shape == (4, TINY_COMP.num_points_out)
    for b in range(4):
        single = complete(params, jnp.asarray(segments[b]))
        np.testing.assert_allclose(batched.points[b], single.points, atol=TOL)
        np.testing.assert_allclose(batched.certainty[b], single.certainty, atol=TOL)
    # x, y are centred on the partial cloud's mean: a horizontal shift of the input shifts the output.
    shift = np.array([0.05, -0.03, 0.0], np.float32)
    moved = complete(params, jnp.asarray(segments[0] + shift))
    np.testing.assert_allclose(moved.points, np.asarray(batched.points[0]) + shift, atol=1e-5)
    np.testing.assert_allclose(moved.certainty, batched.certainty[0], atol=1e-5)


def test_pcn_encoder_is_permutation_invariant(rng):
    from flax import nnx

    encoder = PCNEncoder(rngs=nnx.Rngs(0))
    points = jnp.asarray(rng.normal(size=(50, 3)).astype(np.float32))
    assert encoder(points).shape == (1024,)
    np.testing.assert_allclose(encoder(points), encoder(points[::-1]), atol=1e-5)


def test_assignment_loss_invariant_to_relabelling(rng):
    params = init_segmenter(TINY_SEG, seed=3)
    points, ids = blob_scene(rng, 128, 3)
    ids = np.where(rng.uniform(size=128) < 0.1, -1, ids)
    logits = segment_logits(params, jnp.asarray(points))
    base = float(assignment_loss(logits, jnp.asarray(ids)))
    for perm in itertools.permutations(range(3)):
        relabelled = np.where(ids >= 0, np.asarray(perm)[np.clip(ids, 0, None)], -1)
        assert abs(float(assignment_loss(logits, jnp.asarray(relabelled))) - base) < 1e-5
    # Moving the objects to slots 1..3 (leaving slot 0 free) does not change the loss either.
    shifted = np.where(ids >= 0, ids + 1, -1)
    assert abs(float(assignment_loss(logits, jnp.asarray(shifted))) - base) < 1e-5


def test_assignment_loss_prefers_the_right_partition(rng):
    _, ids = blob_scene(rng, 128, 3)
    k = TINY_SEG.num_slots
    good = np.full((128, k + 1), -5.0, np.float32)
    good[np.arange(128), np.asarray([2, 0, 3])[ids]] = 5.0  # any slot order
    bad = np.full((128, k + 1), -5.0, np.float32)
    bad[np.arange(128), rng.integers(0, k, 128)] = 5.0
    assert float(assignment_loss(jnp.asarray(good), jnp.asarray(ids))) < 0.05
    assert float(assignment_loss(jnp.asarray(bad), jnp.asarray(ids))) > 1.0


def test_chamfer_matches_numpy_reference(rng):
    a = rng.normal(size=(40, 3)).astype(np.float32)
    b = rng.normal(size=(70, 3)).astype(np.float32)
    expected = 0.5 * (cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())
    assert abs(float(chamfer_distance(jnp.asarray(a), jnp.asarray(b))) - expected) < 1e-4


def test_mirrored_baseline_reflects_through_the_centre(rng):
    partial = rng.normal(size=(30, 3))
    out = mirrored_baseline(partial, 60, rng)
    assert out.shape == (60, 3)
    centre = partial[:, :2].mean(0)
    mirror = partial.copy()
    mirror[:, :2] = 2 * centre - mirror[:, :2]
    assert cKDTree(np.concatenate([partial, mirror])).query(out)[0].max() < 1e-9
