"""Collision kernels against the plain NumPy reference, and hand-made cases that must collide."""

import jax.numpy as jnp
import numpy as np

from gpp.robot import HOME_Q, collision_free, make_obstacles, no_obstacles
from gpp.robot.collision import CollisionConfig, closing_region_empty, packing_box_aabbs
from gpp.robot.kinematics import fk_hand, ik_hand
from gpp.robot.reference import np_collision_free

N_CONFIGS = 96


def _configs(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-np.pi, np.pi, (N_CONFIGS, 6)).astype(np.float32)


def test_batched_kernel_matches_numpy_reference():
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.6, -0.5, -0.08], [0.6, 0.5, 0.3], (25, 3))
    obstacles = make_obstacles([points], voxel_size=0.005)
    q = _configs(1)
    ours = np.asarray(collision_free(q, obstacles, batch_size=32))
    reference = np.array([np_collision_free(x, obstacles) for x in q])
    np.testing.assert_array_equal(ours, reference)
    assert 0.1 < ours.mean() < 0.9  # both outcomes occur


def test_home_is_free_and_points_on_links_collide():
    q = np.tile(np.asarray(HOME_Q, np.float32), (N_CONFIGS, 1))
    assert np.asarray(collision_free(q, no_obstacles())).all()
    hand = np.asarray(fk_hand(jnp.asarray(HOME_Q, jnp.float32)))
    in_palm = hand[:3, :3] @ np.array([0.0, 0.0, 0.04]) + hand[:3, 3]
    in_finger = hand[:3, :3] @ np.array([0.0, 0.045, 0.0]) + hand[:3, 3]
    between_fingers = hand[:3, 3]  # closing region: not a collision, but not empty either
    for point, free in ((in_palm, False), (in_finger, False), (between_fingers, True)):
        obstacles = make_obstacles([point[None]])
        assert bool(np.asarray(collision_free(q, obstacles))[0]) is free
    assert not bool(
        closing_region_empty(jnp.asarray(hand), jnp.asarray(make_obstacles([between_fingers[None]])))
    )
    assert bool(closing_region_empty(jnp.asarray(hand), jnp.asarray(make_obstacles([in_palm[None]]))))


def test_table_box_and_self_collision():
    q = np.tile(np.asarray(HOME_Q, np.float32), (N_CONFIGS, 1))
    q[1, 1] += 0.9  # shoulder down: the gripper goes through the table
    q[2, 2] = np.pi  # elbow folded: wrist 1 through the upper arm
    wall = np.eye(4)  # hand pointing down onto the packing box's +x wall (x in [-0.25, -0.24], top 0.08)
    wall[:3, 3] = (-0.245, 0.0, 0.05)
    solutions, valid = ik_hand(jnp.asarray(wall, jnp.float32))
    q[3] = np.asarray(solutions)[np.argmax(np.asarray(valid))]
    free = np.asarray(collision_free(q, no_obstacles()))
    assert free[0] and not free[1] and not free[2] and not free[3]
    no_table = np.asarray(
        collision_free(q, no_obstacles(), CollisionConfig(table_z=-10.0, self_collision=False))
    )
    assert no_table[1] and no_table[2] and not no_table[3]
    no_box = np.asarray(collision_free(q, no_obstacles(), CollisionConfig(packing_box=False, table_z=-10.0)))
    assert no_box[3] and not no_box[2]
    for i in range(4):
        assert np_collision_free(q[i], no_obstacles()) == free[i]


def test_packing_box_matches_the_simulator_fixtures():
    from gpp.sim.world import packing_box_fixtures

    ours = packing_box_aabbs()
    theirs = np.array([[np.subtract(f.pos, f.size), np.add(f.pos, f.size)] for f in packing_box_fixtures()])
    for box in theirs:  # every fixture box is covered by ours (ours split the walls without overlap)
        assert any(
            np.all(o[0] <= box[0] + 1e-9) and np.all(o[1] >= box[1] - 1e-9) for o in ours
        ) or np.isclose(
            np.prod(box[1] - box[0]),
            sum(np.prod(np.clip(np.minimum(o[1], box[1]) - np.maximum(o[0], box[0]), 0, None)) for o in ours),
        )


def test_attached_object_is_carried():
    q = np.tile(np.asarray(HOME_Q, np.float32), (N_CONFIGS, 1))
    held = np.array([[0.0, 0.0, -0.10], [0.0, 0.0, -0.20]])  # a 10 cm stick below the fingers, hand frame
    hand = np.asarray(fk_hand(jnp.asarray(HOME_Q, jnp.float32)))
    tip = hand[:3, :3] @ held[1] + hand[:3, 3]
    obstacles = make_obstacles([tip[None] + [0.0, 0.0, -0.001]])
    assert np.asarray(collision_free(q, obstacles)).all()  # without the object: free
    assert not np.asarray(collision_free(q, obstacles, attached_hand=held)).any()
    assert np_collision_free(q[0], obstacles, attached_hand=held) is False
