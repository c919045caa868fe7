"""The grasp-reachability goal filter: fake feasibility (fast) and the real UR5 test (slow)."""

import numpy as np
import pytest

from gpp.tasks.reachability import _bucket, _pad, grasp_reachability_filter


def test_filter_any_grasp_and_missing_objects() -> None:
    hands = {0: np.tile(np.eye(4), (2, 1, 1))}
    table = np.array([[True, False, False], [False, False, True]])
    keep = grasp_reachability_filter(hands, lambda h, p: table[: len(h), : len(p)])
    assert keep(0, np.tile(np.eye(4), (3, 1, 1))).tolist() == [True, False, True]
    assert keep(1, np.tile(np.eye(4), (3, 1, 1))).tolist() == [False, False, False]  # no grasps: nothing
    assert keep(0, np.zeros((0, 4, 4))).shape == (0,)


def test_buckets_and_padding() -> None:
    assert [_bucket(n) for n in (0, 1, 8, 9, 50, 64, 65)] == [8, 8, 8, 16, 64, 64, 128]
    poses = np.stack([np.eye(4) * (k + 1) for k in range(3)])
    padded = _pad(poses, 8)
    assert padded.shape == (8, 4, 4) and np.array_equal(padded[:3], poses) and np.all(padded[3:] == poses[0])


@pytest.mark.slow
def test_robot_feasibility_matches_the_matrix() -> None:
    import jax.numpy as jnp

    from gpp.robot import HOME_Q, feasibility_matrix, make_obstacles
    from gpp.tasks.placement import rigid, rotation_between
    from gpp.tasks.reachability import robot_feasibility

    rng = np.random.default_rng(0)
    down = rotation_between([0, 0, 1], [0, 0, -1])  # hand z = -approach: approach from above
    hands = np.stack([rigid(down, [0.0, 0.0, z]) for z in (0.02, 0.03, 0.05)])
    poses = np.stack(
        [rigid(np.eye(3), [x, y, -0.06]) for x, y in rng.uniform([-0.5, -0.3], [0.6, 0.3], (5, 2))]
    )
    obstacles = rng.uniform([0.3, -0.2, -0.08], [0.5, 0.2, 0.0], (200, 3))
    got = robot_feasibility(obstacles)(hands, poses)
    expected, _ = feasibility_matrix(
        jnp.asarray(hands, jnp.float32),
        jnp.asarray(poses, jnp.float32),
        jnp.asarray(make_obstacles([obstacles])),
        jnp.asarray(HOME_Q, jnp.float32),
    )
    assert got.shape == (3, 5)
    np.testing.assert_array_equal(got, np.asarray(expected))
