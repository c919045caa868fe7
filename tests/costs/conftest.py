"""A small seeded object with grasps and places shared by the cost tests."""

import numpy as np
import pytest
import trimesh

from gpp.costs.inputs import make_object_cloud
from gpp.geometry.grasps import sample_grasps
from gpp.geometry.placements import sample_temporary_places


@pytest.fixture(scope="session")
def scene():
    mesh = trimesh.creation.box((0.06, 0.04, 0.10))
    points, faces = trimesh.sample.sample_surface(mesh, 256, seed=1)
    points = points.astype(np.float32)
    normals = mesh.face_normals[faces].astype(np.float32)
    rng = np.random.default_rng(0)
    completion = rng.uniform(0.4, 1.0, len(points)).astype(np.float32)
    segmentation = rng.uniform(0.5, 1.0, len(points)).astype(np.float32)
    grasps = sample_grasps(points, normals, 24, 0).world_from_hand
    places = sample_temporary_places(points, 6, 0)
    cloud, unc = make_object_cloud(points, normals, completion, segmentation)
    return dict(
        points=points,
        normals=normals,
        completion=completion,
        segmentation=segmentation,
        grasps=grasps,
        places=places,
        cloud=cloud,
        unc=unc,
    )
