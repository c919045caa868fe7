"""Fixtures of the geometry tests."""

import pytest

from .geometry_shapes import box_cloud


@pytest.fixture(scope="session")
def box():
    return box_cloud()
