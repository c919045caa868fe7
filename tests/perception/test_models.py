"""Shapes, batching and invariances of the segmentation and completion networks and their losses."""

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np
from conftest import TINY_COMP, TINY_SEG, blob_scene
from scipy.spatial import cKDTree

from gpp.perception.completion import chamfer_distance, complete, init_completer, mirrored_baseline
from gpp.perception.pointnet import PCNEncoder
from gpp.perception.segmentation import (
    assignment_loss,
    feature_width,
    init_segmenter,
    local_shape_features,
    segment,
    segment_logits,
)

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


def _outer(features: np.ndarray) -> np.ndarray:
    """(N, 3, 3) normal outer products from the first six local shape columns."""
    xx, yy, zz, xy, xz, yz = (features[:, i] for i in range(6))
    r = np.sqrt(2.0)
    return np.stack([[xx, xy / r, xz / r], [xy / r, yy, yz / r], [xz / r, yz / r, zz]]).transpose(2, 0, 1)


def test_local_shape_features_see_planes_creases_and_rotate_with_the_cloud(rng):
    # a table-like horizontal sheet meeting a vertical wall along the line x = 0
    floor = np.c_[rng.uniform(0.0, 0.06, 400), rng.uniform(0, 0.06, 400), np.zeros(400)]
    wall = np.c_[np.zeros(300), rng.uniform(0, 0.06, 300), rng.uniform(0.0, 0.05, 300)]
    points = np.concatenate([floor, wall]).astype(np.float32)
    features = np.asarray(local_shape_features(jnp.asarray(points), 12))
    assert features.shape == (700, 7)
    far_floor = (points[:, 0] > 0.02) & (points[:, 2] == 0)
    far_wall = (points[:, 0] == 0) & (points[:, 2] > 0.02)
    np.testing.assert_allclose(features[far_floor, 2], 1.0, atol=1e-3)  # n = +-z: zz = 1 whatever its sign
    np.testing.assert_allclose(features[far_wall, 0], 1.0, atol=1e-3)  # n = +-x
    assert np.max(features[far_floor | far_wall, 6]) < 0.01  # flat
    crease = np.linalg.norm(points[:, [0, 2]], axis=1) < 0.003
    assert np.median(features[crease, 6]) > 0.1  # where the two surfaces meet
    # rotating the cloud rotates each normal's outer product: R (n n^T) R^T
    angle = 0.7
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    turned = np.asarray(local_shape_features(jnp.asarray((points @ rot.T).astype(np.float32)), 12))
    flat = far_floor | far_wall
    np.testing.assert_allclose(_outer(turned)[flat], rot @ _outer(features)[flat] @ rot.T, atol=2e-3)
    np.testing.assert_allclose(turned[:, 6], features[:, 6], atol=2e-3)


def test_segmenter_with_local_shape_features(rng):
    config = dataclasses.replace(TINY_SEG, local_shape=True)
    assert feature_width(config) == 13 and feature_width(TINY_SEG) == 6
    params = init_segmenter(config, seed=1)
    clouds = np.stack([blob_scene(rng, 128, 3)[0] for _ in range(2)])
    batched = jax.jit(jax.vmap(segment, in_axes=(None, 0)))(params, jnp.asarray(clouds))
    for b in range(2):
        np.testing.assert_allclose(batched.probs[b], segment(params, jnp.asarray(clouds[b])).probs, atol=TOL)
    assert np.all(np.isfinite(np.asarray(batched.probs)))
    # the extra columns reach the network: zeroing the first layer's weights on them (rows 6-12 of x_i and
    # 19-25 of x_j - x_i) changes the output
    from flax import nnx

    pure = nnx.to_pure_dict(params.state)
    kernel = pure["edge1"]["mlp"]["layers"][0]["kernel"]
    assert kernel.shape[0] == 26
    pure["edge1"]["mlp"]["layers"][0]["kernel"] = kernel.at[np.r_[6:13, 19:26]].set(0.0)
    blind = jax.tree.map(lambda x: x, params.state)
    nnx.replace_by_pure_dict(blind, pure)
    cloud = jnp.asarray(clouds[0])
    assert not np.allclose(segment_logits(params, cloud), segment_logits(params.replace(state=blind), cloud))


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


def test_pcn_encoder_join_equals_the_concatenated_features(rng):
    """The encoder's second MLP takes the pooled feature once (SharedMLP.joined); it equals the reference's
    second MLP on [point feature, pooled feature] per point, in float32 and bfloat16, masked or not."""
    from flax import nnx

    from gpp.perception.pointnet import masked_max

    points = jnp.asarray(rng.normal(size=(50, 3)), jnp.float32)
    mask = jnp.asarray(rng.random(50) < 0.7)
    for dtype, tolerance in ((None, 1e-5), (jnp.bfloat16, 2e-2)):
        encoder = PCNEncoder(3, (16, 32), (64, 128), rngs=nnx.Rngs(0), dtype=dtype)
        for m in (None, mask):
            local = encoder.first(points)
            pooled = masked_max(local, m)
            joined = jnp.concatenate([local, jnp.broadcast_to(pooled, local.shape)], axis=-1)
            reference = masked_max(encoder.second(joined), m)
            scale = float(jnp.max(jnp.abs(reference)))
            np.testing.assert_allclose(encoder(points, m), reference, atol=tolerance * scale)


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


def _np_farthest(points: np.ndarray, n: int) -> list[int]:
    taken, nearest = [0], np.full(len(points), np.inf)
    for _ in range(n - 1):
        nearest = np.minimum(nearest, np.sum((points - points[taken[-1]]) ** 2, axis=1))
        taken.append(int(np.argmax(nearest)))
    return taken


def test_farthest_point_indices_match_numpy_and_batch(rng):
    from gpp.geometry.cloud import farthest_point_indices

    clouds = rng.normal(0, 0.05, (3, 200, 3)).astype(np.float32)
    clouds[1, 100:] = clouds[1, :100]  # duplicates
    batched = jax.jit(jax.vmap(lambda c: farthest_point_indices(c, 64)))(jnp.asarray(clouds))
    for b in range(3):
        assert list(np.asarray(batched[b])) == _np_farthest(clouds[b].astype(np.float64), 64)
    assert len(set(np.asarray(batched[1]).tolist())) == 64  # no point twice
    assert len(set(np.asarray(farthest_point_indices(jnp.asarray(clouds[1]), 100)).tolist())) == 100


def test_completion_merged_with_the_observed_segment(rng):
    raw_config = dataclasses.replace(TINY_COMP, calibration_scale=1.3, calibration_bias=-0.2)
    raw = init_completer(raw_config, seed=2)
    merged = raw.replace(config=dataclasses.replace(raw_config, merge_observed=True, observed_certainty=0.93))
    segments = rng.normal(0, 0.03, (4, 64, 3)).astype(np.float32) + np.array([0.4, 0.0, -0.05], np.float32)
    plain = complete(raw, jnp.asarray(segments[0]))
    assert not np.asarray(plain.observed).any()
    out = jax.jit(jax.vmap(complete, in_axes=(None, 0)))(merged, jnp.asarray(segments))
    assert out.points.shape == (4, TINY_COMP.num_points_out, 3) and out.observed.shape == (4, 64)
    for b in range(4):
        single = complete(merged, jnp.asarray(segments[b]))
        np.testing.assert_allclose(out.points[b], single.points, atol=TOL)
        net = complete(raw, jnp.asarray(segments[b]))
        union = np.concatenate([np.asarray(net.points), segments[b]])
        expected = _np_farthest(union.astype(np.float64), TINY_COMP.num_points_out)
        np.testing.assert_allclose(out.points[b], union[expected], atol=TOL)
        observed = np.asarray(out.observed[b])
        assert np.array_equal(observed, np.asarray(expected) >= TINY_COMP.num_points_out)
        assert 0 < observed.sum() < len(observed)  # both kinds of point are kept
        certainty = np.asarray(out.certainty[b])
        np.testing.assert_allclose(certainty[observed], 0.93, atol=1e-6)
        from_net = np.asarray(expected)[~observed]
        np.testing.assert_allclose(certainty[~observed], np.asarray(net.certainty)[from_net], atol=TOL)
        # an observed point's logit is the one that calibrates to its certainty
        logits = np.asarray(out.logits[b])[observed]
        np.testing.assert_allclose(1 / (1 + np.exp(-(1.3 * logits - 0.2))), 0.93, atol=1e-5)
