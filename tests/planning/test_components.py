"""The planner's adapters of the real components (geometry sampler)."""

from __future__ import annotations

import numpy as np
import trimesh

from gpp.geometry.grasps import DEFAULT_GRASP_SAMPLER, antipodal_pairs, sample_grasps
from gpp.planning.components import sample_grasp_poses


def test_fast_grasp_sampler_draws_the_geometry_samplers_grasps():
    mesh = trimesh.creation.box((0.05, 0.06, 0.04))
    points, faces = trimesh.sample.sample_surface_even(mesh, 300, seed=0)
    normals = mesh.face_normals[faces]
    config = DEFAULT_GRASP_SAMPLER
    pairs = antipodal_pairs(points, normals, config.antipodal.cos_theta, config.antipodal.gripper.max_width)
    reference = sample_grasps(points, normals, 40, np.random.default_rng(3), config, pairs=pairs)
    ours = sample_grasp_poses(points, normals, 40, np.random.default_rng(3), pairs, config)
    assert len(reference.world_from_hand) == 40
    np.testing.assert_allclose(ours, reference.world_from_hand, atol=1e-12)
