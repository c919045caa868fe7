"""The MC grasp kernel's sample-major layout gives exactly the counts of a test vmapped over samples."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gpp.costs.mc import MCConfig, mc_grasp_counts, sample_columns, sample_shapes
from gpp.costs.scoring import CostConfig, score_grasps_and_places
from gpp.geometry.antipodal import DEFAULT_ANTIPODAL, columns_in_region, contacts_and_pairs, hand_columns


def per_sample_counts(cloud, samples, poses, config: MCConfig) -> np.ndarray:
    """The same candidates and pools as `mc_grasp_counts`, each sample tested by its own
    `contacts_and_pairs` call (the layout the kernel had before it ran along the samples)."""
    antipodal = DEFAULT_ANTIPODAL
    selection = jax.jit(
        lambda p: mc_grasp_counts(cloud, samples, p, antipodal, config, return_selection=True)
    )
    cand, left_pool, right_pool = (np.asarray(a) for a in selection(poses)[1])
    points, normals, mask = (np.asarray(a) for a in samples)
    counts = []
    for pose, c, lp, rp in zip(np.asarray(poses), cand, left_pool, right_pool, strict=True):
        total = 0
        for m in range(points.shape[0]):
            ccols = hand_columns(pose, points[m, c])
            inside = mask[m, c] & columns_in_region(ccols, antipodal.half_extents)
            y_min = jnp.min(jnp.where(inside, ccols[1], 1e3))
            y_max = jnp.max(jnp.where(inside, ccols[1], -1e3))

            def side(idx, m=m, pose=pose):
                return (
                    hand_columns(pose, points[m, idx]),
                    hand_columns(pose, normals[m, idx], translate=False),
                    mask[m, idx],
                )

            ok = contacts_and_pairs(side(lp), side(rp), y_min, y_max, antipodal)[0] & jnp.any(inside)
            total += int(ok)
        counts.append(total)
    return np.array(counts)


def test_mc_counts_equal_the_per_sample_test(scene):
    config = MCConfig(n_samples=6)
    cloud, unc = scene["cloud"], scene["unc"]
    samples = jax.jit(lambda k: sample_shapes(k, cloud, unc, config))(jax.random.key(5))
    poses = jnp.asarray(scene["grasps"][:10], jnp.float32)
    got = np.asarray(jax.jit(lambda p: mc_grasp_counts(cloud, samples, p, DEFAULT_ANTIPODAL, config))(poses))
    want = per_sample_counts(cloud, samples, poses, config)
    np.testing.assert_array_equal(got, want)
    assert 0 < want.sum() < 6 * len(poses), "noise must make some samples fail and some pass"


def test_precomputed_sample_columns_give_the_same_counts_and_costs(scene):
    """`sample_columns` computed once per object (the planner's scorer) or transposed inside the kernel:
    the same MC grasp counts, and the same mc+gq costs from `score_grasps_and_places`, bit for bit."""
    config = MCConfig(n_samples=8)
    cloud, unc = scene["cloud"], scene["unc"]
    samples = jax.jit(lambda k: sample_shapes(k, cloud, unc, config))(jax.random.key(2))
    columns = jax.jit(sample_columns)(samples)
    assert columns.points[0].shape == columns.mask.shape == (cloud.points.shape[0], 8)
    np.testing.assert_array_equal(np.asarray(columns.normals[2]), np.asarray(samples.normals[..., 2]).T)
    poses = jnp.asarray(scene["grasps"], jnp.float32)
    counts = jax.jit(lambda p, c: mc_grasp_counts(cloud, samples, p, DEFAULT_ANTIPODAL, config, columns=c))
    inside = jax.jit(lambda p: mc_grasp_counts(cloud, samples, p, DEFAULT_ANTIPODAL, config))
    got, want = np.asarray(counts(poses, columns)), np.asarray(inside(poses))
    assert 0 < want.sum() < 8 * len(poses)
    np.testing.assert_array_equal(got, want)
    costs = CostConfig(mc=config)
    args = ("mc+gq", cloud, unc, poses, scene["places"].placed_from_cloud)
    plain = score_grasps_and_places(*args, config=costs, samples=samples)
    ours = score_grasps_and_places(*args, config=costs, samples=samples, sample_columns=columns)
    for a, b in zip(plain, ours, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
