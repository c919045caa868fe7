"""k-NN PCA normals and padding helpers."""

import jax
import numpy as np

from gpp.geometry.cloud import estimate_normals, pad_cloud

NORMAL_TOLERANCE_DEG = 12.0  # 300 random points: PCA on uneven 12-point patches tilts a few degrees


def test_sphere_normals_point_outward():
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = (0.05 * directions + np.array([0.3, -0.1, 0.2])).astype(np.float32)
    padded, mask = pad_cloud(points, 320)
    normals = np.asarray(jax.jit(lambda p, m: estimate_normals(p, m, 12))(padded, mask))[:300]
    angle = np.degrees(np.arccos(np.clip(np.sum(normals * directions, axis=1), -1, 1)))
    assert np.all(angle < 90.0), "every normal points outward"
    assert np.percentile(angle, 95) < NORMAL_TOLERANCE_DEG, "accurate, padding ignored"


def test_pad_cloud_rejects_too_many_points():
    points = np.zeros((5, 3))
    padded, mask, extra = pad_cloud(points, 8, np.arange(5.0))
    assert padded.shape == (8, 3) and mask.sum() == 5 and extra[4] == 4.0 and extra[5] == 0.0
    try:
        pad_cloud(points, 4)
    except ValueError as error:
        assert "5 points" in str(error)
    else:
        raise AssertionError("padding to fewer rows must fail")
