"""The planner's adapters of the real components (geometry sampler)."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import trimesh

from gpp.geometry.grasps import (
    DEFAULT_GRASP_SAMPLER,
    HandDraws,
    antipodal_pairs,
    draw_hands,
    sample_grasps,
    sample_in_rounds,
    sampler_pairs,
)
from gpp.planning.components import (
    GeometrySampler,
    _built_and_chunked,
    check_grasp_poses,
    prepare_cloud,
    sample_grasp_poses,
    sample_grasp_rounds,
)
from gpp.planning.regrasp import ObjectFrameCloud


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


def _cup():
    mesh = trimesh.creation.cylinder(radius=0.043, height=0.05, sections=64)  # wider than the opening
    points, faces = trimesh.sample.sample_surface_even(mesh, 500, seed=1)
    return points.astype(np.float32), mesh.face_normals[faces].astype(np.float32)


def test_early_stopping_check_keeps_the_same_grasps_over_several_rounds():
    points, normals = _cup()
    config = DEFAULT_GRASP_SAMPLER
    # unpruned pairs: most are blocked chords, so the acceptance is low and the sampler needs several rounds
    pairs = antipodal_pairs(points, normals, config.antipodal.cos_theta, config.antipodal.gripper.max_width)
    assert len(sampler_pairs(points, normals, np.random.default_rng(0), config)) < len(pairs)
    for acceptance in (None, 0.05, 0.9):
        reference = sample_grasps(points, normals, 60, np.random.default_rng(5), config, pairs=pairs)
        rounds = sample_grasp_rounds(
            prepare_cloud(points, normals, np.random.default_rng(0), config, pairs),
            60,
            np.random.default_rng(5),
            config,
            acceptance,
        )
        if acceptance is None:
            assert reference.candidates_tested > 312, "more than the first round: ceil(1.3 * 60 / 0.25)"
            assert reference.candidates_tested == rounds.tested
            np.testing.assert_allclose(rounds.poses, reference.world_from_hand, atol=1e-12)
        assert 0 < len(rounds.poses) <= 60


def test_planner_sampler_is_seeded_and_remembers_the_acceptance():
    points, normals = _cup()
    ones = np.ones(len(points), np.float32)
    cloud = ObjectFrameCloud(points, normals, ones, ones)
    first, second = GeometrySampler(), GeometrySampler()
    keys = jax.random.split(jax.random.key(0), 3)
    for key in keys:
        poses_a, valid_a = first.grasps(key, cloud, 30)
        poses_b, valid_b = second.grasps(key, cloud, 30)
        assert np.array_equal(poses_a, poses_b) and np.array_equal(valid_a, valid_b)
        assert valid_a.any()
    entry = first._prepared.get(cloud.points, dict)
    assert 0.0 < entry["acceptance"] < 0.5 and entry["found"] == 90


def test_planner_sampler_caps_the_calls_after_the_first_n_grasps():
    points, normals = _cup()
    ones = np.ones(len(points), np.float32)
    cloud = ObjectFrameCloud(points, normals, ones, ones)
    sampler = GeometrySampler(dataclasses.replace(DEFAULT_GRASP_SAMPLER, max_candidates_per_grasp=1.0))
    keys = jax.random.split(jax.random.key(1), 2)
    _, first = sampler.grasps(keys[0], cloud, 30)
    _, second = sampler.grasps(keys[1], cloud, 30)
    assert first.sum() == 30, "the first call is not capped"
    assert 0 < second.sum() < 30, "then at most 64 candidates (the floor): fewer than 30 pass"


def test_fused_and_two_stage_checks_keep_the_same_grasps():
    points, normals = _cup()
    config = DEFAULT_GRASP_SAMPLER
    prepared = prepare_cloud(points, normals, np.random.default_rng(0), config)
    two_stage = sample_grasp_rounds(prepared, 50, np.random.default_rng(2), config, fused=False)
    fused = sample_grasp_rounds(prepared, 50, np.random.default_rng(2), config, fused=True)
    assert len(two_stage.poses) == 50
    np.testing.assert_allclose(fused.poses, two_stage.poses, atol=1e-12)
    assert (fused.tested, fused.looked, fused.passed) == (
        two_stage.tested,
        two_stage.looked,
        two_stage.passed,
    )


def test_checks_that_build_the_hands_block_by_block_keep_the_very_same_grasps():
    """The planner's checks build each round's hands in blocks (`HandDraws`), dispatching one before
    building the next: the kept grasps, bit for bit, and the counts of checks given built poses."""
    points, normals = _cup()
    config = DEFAULT_GRASP_SAMPLER
    pairs = antipodal_pairs(points, normals, config.antipodal.cos_theta, config.antipodal.gripper.max_width)
    prepared = prepare_cloud(points, normals, np.random.default_rng(0), config, pairs)
    for fused in (False, True):

        def check(poses, needed, fused=fused):
            assert not isinstance(poses, HandDraws)
            args = (prepared.padded_points, prepared.padded_normals, prepared.mask)
            args += (np.stack(prepared.voxel_columns, axis=1), prepared.voxel_mask)  # the (V, 3) rows
            return check_grasp_poses(*args, poses, config.antipodal, needed, fused), None

        rng = np.random.default_rng(2)
        frames = prepared.frames
        built = sample_in_rounds(prepared.points, prepared.pairs, 150, rng, config, check, frames=frames)
        blocks = sample_grasp_rounds(prepared, 150, np.random.default_rng(2), config, fused=fused)
        assert built.tested > 1024, "rounds of several collision blocks"
        assert len(blocks.poses) == 150 and np.array_equal(blocks.poses, built.poses)
        assert (blocks.tested, blocks.looked, blocks.passed) == (built.tested, built.looked, built.passed)


def test_blocks_are_built_and_dispatched_in_order_with_the_poses_rounded_as_float32():
    points, normals = _cup()
    pairs = antipodal_pairs(points, normals, 0.9, 0.085)
    draws = draw_hands(points, pairs, 1000, np.random.default_rng(4), 0.0375)
    seen = []

    def fn(block):
        seen.append(np.array(block))
        return block[:, 0, 3] > 0.0

    answers, poses = _built_and_chunked(fn, draws, 64)
    want = draws.poses().astype(np.float32)
    assert len(seen) == 16 and all(s.shape == (64, 4, 4) for s in seen)
    assert np.array_equal(poses, want) and np.array_equal(answers, want[:, 0, 3] > 0.0)
    padding = np.broadcast_to(np.eye(4), (24, 4, 4))
    assert np.array_equal(seen[-1][1000 - 15 * 64 :], padding), "the last block is padded with identities"
