"""Tiny seeded configs shared by the perception tests."""

import numpy as np
import pytest

import gpp  # noqa: F401
from gpp.perception.completion import CompletionConfig
from gpp.perception.segmentation import SegmentationConfig

TINY_SEG = SegmentationConfig(
    num_slots=4,
    num_points=128,
    k_neighbours=8,
    edge_widths=(16,),
    edge2_width=16,
    global_width=32,
    head_widths=(32,),
)
TINY_COMP = CompletionConfig(
    num_points_in=64,
    num_points_out=64,
    encoder_widths1=(16, 32),
    encoder_widths2=(32, 64),
    decoder_widths=(64,),
    uncertainty_widths=(64,),
)


def blob_scene(rng: np.random.Generator, n_points: int, n_objects: int) -> tuple[np.ndarray, np.ndarray]:
    """points (n_points, 3) world [m] of n_objects separated Gaussian blobs on the table, ids (n_points,)."""
    centres = np.stack(
        [np.linspace(0.32, 0.46, n_objects), rng.uniform(-0.1, 0.1, n_objects), np.full(n_objects, -0.05)],
        axis=1,
    )
    ids = rng.integers(0, n_objects, n_points)
    points = centres[ids] + rng.normal(0, 0.01, (n_points, 3))
    return points.astype(np.float32), ids


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
