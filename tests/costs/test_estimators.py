"""GQ, CU and MC estimators against closed forms and the plain NumPy loops."""

import math

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import truncnorm

from gpp.costs import reference
from gpp.costs.gq import gq_probability, truncated_normal_cdf
from gpp.costs.inputs import certain, make_object_cloud
from gpp.costs.mc import MCConfig, completion_sigma, sample_shapes
from gpp.costs.scoring import score_grasps_and_places
from gpp.geometry.antipodal import antipodal_batch, antipodal_test

PROB_TOLERANCE = 1e-5  # float32 kernel vs float64 loop
MC_COUNT_TOLERANCE = 0.06  # mean |count difference| / M: the fast kernel tests gathered candidates only


def test_truncated_normal_cdf_matches_scipy():
    mu = np.array([0.0, 0.1, 0.5, 1.5, 3.0])
    sigma = 0.13
    want = truncnorm.cdf(0.2, (0 - mu) / sigma, (np.pi - mu) / sigma, loc=mu, scale=sigma)
    assert np.allclose(np.asarray(truncated_normal_cdf(0.2, mu, sigma)), want, atol=1e-6)


def test_gq_decreases_as_the_contact_angle_grows():
    def gq_at(tilt):
        points = jnp.array([[0, -0.02, 0], [0, 0.02, 0]] * 16, jnp.float32)
        left = jnp.stack([0.0, -jnp.cos(tilt), jnp.sin(tilt)])
        right = jnp.stack([0.0, jnp.cos(tilt), jnp.sin(tilt)])
        normals = jnp.tile(jnp.stack([left, right]), (16, 1))
        return gq_probability(antipodal_test(points, normals, jnp.ones(32, bool), jnp.eye(4)))

    probs = np.asarray(jax.jit(jax.vmap(gq_at))(jnp.radians(jnp.array([0.0, 4, 8, 12, 16, 24]))))
    assert np.all(np.diff(probs) < 0), probs
    assert abs(probs[0] - 0.893**2) < 0.01 and probs[-1] < 0.05  # F(12 deg; 0, 0.13) = 0.893 per contact


def test_gq_and_cu_match_numpy_loop(scene):
    for name in ("gq", "cu"):
        got = score_grasps_and_places(
            name,
            scene["cloud"],
            scene["unc"],
            scene["grasps"],
            scene["places"].placed_from_cloud,
            scene["places"].support_triangles,
        )
        want = reference.np_score(
            name,
            scene["points"],
            scene["normals"],
            scene["completion"],
            scene["segmentation"],
            scene["grasps"],
            scene["places"].placed_from_cloud,
            scene["places"].support_triangles,
        )
        assert np.allclose(np.asarray(got.grasp_probs), want[2], atol=PROB_TOLERANCE), name
        assert np.allclose(np.asarray(got.place_probs), want[3], atol=PROB_TOLERANCE), name
        assert np.allclose(np.asarray(got.grasp_costs), want[0], atol=1e-3), name


def test_cu_of_a_fully_certain_cloud_is_one(scene):
    cloud = scene["cloud"]
    got = score_grasps_and_places(
        "cu",
        cloud,
        certain(cloud.points.shape[0]),
        scene["grasps"],
        scene["places"].placed_from_cloud,
        scene["places"].support_triangles,
    )
    assert np.allclose(np.asarray(got.grasp_probs), 1.0) and np.allclose(np.asarray(got.place_probs), 1.0)
    assert np.allclose(np.asarray(got.grasp_costs), 0.0) and np.allclose(np.asarray(got.place_costs), 0.0)


def test_completion_sigma_is_eq_11():
    ubar = jnp.array([1.0, 0.9, 0.5, 1e-6])
    sigma = np.asarray(completion_sigma(ubar, 0.006, 1e-3))
    from scipy.special import erfinv

    want = 0.006 / (math.sqrt(2) * erfinv(np.array([1.0, 0.9, 0.5, 1e-3])))
    assert np.allclose(sigma, want, rtol=1e-4)
    assert sigma[0] == 0.0


def test_mc_with_zero_uncertainty_equals_the_deterministic_test(scene):
    cloud = scene["cloud"]
    n = cloud.points.shape[0]
    config = MCConfig(n_samples=8)
    from gpp.costs.scoring import CostConfig

    costs = CostConfig(mc=config)
    samples = jax.jit(lambda k: sample_shapes(k, cloud, certain(n), config))(jax.random.key(0))
    assert np.allclose(np.asarray(samples.points), np.asarray(cloud.points)[None])
    assert np.allclose(np.asarray(samples.normals), np.asarray(cloud.normals)[None], atol=1e-5)
    rng = np.random.default_rng(1)
    from gpp.transforms import np_pose, np_random_rotation

    poses = np.concatenate(
        [
            scene["grasps"],
            np.stack([np_pose(np_random_rotation(rng), rng.normal(0, 0.01, 3)) for _ in range(24)]),
        ]
    )
    got = score_grasps_and_places(
        "mc", cloud, certain(n), poses, scene["places"].placed_from_cloud, samples=samples, config=costs
    )
    deterministic = np.asarray(
        antipodal_batch(cloud.points, cloud.normals, cloud.mask, jnp.asarray(poses, jnp.float32)).antipodal
    )
    counts = np.round(np.asarray(got.grasp_probs) * (1 + 8) - 1).astype(int)
    assert np.array_equal(counts, np.where(deterministic, 8, 0))
    assert 0 < deterministic.sum() < len(poses)
    assert np.allclose(np.asarray(got.place_probs), 1.0), "sampled temporary places are stable on every copy"


def test_mc_matches_numpy_loop_on_noisy_samples(scene):
    cloud, unc = scene["cloud"], scene["unc"]
    config = MCConfig(n_samples=10)
    from gpp.costs.scoring import CostConfig

    costs = CostConfig(mc=config)
    samples = jax.jit(lambda k: sample_shapes(k, cloud, unc, config))(jax.random.key(3))
    got = score_grasps_and_places(
        "mc", cloud, unc, scene["grasps"], scene["places"].placed_from_cloud, samples=samples, config=costs
    )
    arrays = tuple(np.asarray(a) for a in samples)
    want_grasp = reference.np_mc_grasp_counts(*arrays, scene["grasps"], costs)
    got_grasp = np.round(np.asarray(got.grasp_probs) * 11 - 1)
    assert np.mean(np.abs(got_grasp - want_grasp)) / 10 <= MC_COUNT_TOLERANCE
    assert 0 < want_grasp.sum() < 10 * len(scene["grasps"]), "noise must make some samples fail"
    want_place = reference.np_mc_place_counts(arrays[0], arrays[2], scene["places"].placed_from_cloud, costs)
    got_place = np.round(np.asarray(got.place_probs) * 11 - 1)
    assert np.all(got_place >= want_place), "the JAX stability test is implied by the hull test"
    assert np.mean(got_place - want_place) / 10 <= 0.25


def test_shape_samples_follow_eq_11_and_drop_uncertain_points():
    n = 512
    points = np.random.default_rng(0).normal(size=(n, 3)).astype(np.float32)
    normals = points / np.linalg.norm(points, axis=1, keepdims=True)
    completion = np.full(n, 0.5, np.float32)
    segmentation = np.where(np.arange(n) < n // 2, 0.5, 0.95).astype(np.float32)
    cloud, unc = make_object_cloud(points, normals, completion, segmentation)
    config = MCConfig(n_samples=40, segmentation_threshold=0.8)
    samples = jax.jit(lambda k: sample_shapes(k, cloud, unc, config))(jax.random.key(0))
    offsets = np.linalg.norm(np.asarray(samples.points) - points[None], axis=-1)
    sigma = float(completion_sigma(jnp.array(0.5), config.beta))
    # |offset| = sigma |z| with z ~ N(0, 1): mean sigma sqrt(2 / pi)
    assert abs(offsets.mean() / (sigma * math.sqrt(2 / math.pi)) - 1.0) < 0.05
    kept = np.asarray(samples.mask)
    assert abs(kept[:, : n // 2].mean() - 0.5) < 0.05, "U = 0.5 < threshold: kept half the time"
    assert kept[:, n // 2 :].all(), "U above the threshold: never resampled"
