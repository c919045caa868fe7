"""Transforms: jax kernels against the host NumPy versions, and round trips."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gpp import transforms as tf


def test_quaternion_round_trip_and_jax_matches_numpy():
    rng = np.random.default_rng(0)
    for _ in range(50):
        r = tf.np_random_rotation(rng)
        np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)
        q = tf.np_matrix_to_quat(r)
        np.testing.assert_allclose(tf.np_quat_to_matrix(q), r, atol=1e-12)
        np.testing.assert_allclose(np.asarray(tf.quat_to_matrix(jnp.asarray(q))), r, atol=1e-5)


def test_invert_and_apply():
    rng = np.random.default_rng(1)
    a_from_b = tf.np_pose(tf.np_random_rotation(rng), rng.normal(size=3))
    points = rng.normal(size=(10, 3))
    back = tf.np_apply(tf.np_invert(a_from_b), tf.np_apply(a_from_b, points))
    np.testing.assert_allclose(back, points, atol=1e-12)
    jax_inv = jax.jit(tf.invert)(jnp.asarray(a_from_b, dtype=jnp.float32))
    np.testing.assert_allclose(np.asarray(jax_inv), tf.np_invert(a_from_b), atol=1e-5)


def test_pose_from_xyz_quat_rejects_bad_input():
    expected = tf.np_pose(np.eye(3), [1, 2, 3])
    np.testing.assert_allclose(tf.np_pose_from_xyz_quat([1, 2, 3, 1, 0, 0, 0]), expected)
    with pytest.raises(ValueError, match="7 finite numbers"):
        tf.np_pose_from_xyz_quat([1, 2, 3])
    with pytest.raises(ValueError, match="non-zero quaternion"):
        tf.np_pose_from_xyz_quat([0, 0, 0, 0, 0, 0, 0])
