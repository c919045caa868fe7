"""Ground-truth grasp judge: one object, antipodal, no collision, arm mask."""

import numpy as np

from gpp.geometry.judges import judge_grasps

from .geometry_shapes import box_cloud, pose_from_axes


def _shifted(cloud, offset):
    points, normals = cloud
    return points + np.asarray(offset, np.float32), normals


def test_grasp_judge_cases():
    table_z = -0.2
    box = box_cloud(n=500)
    across = pose_from_axes([0, 0, 1], [1, 0, 0], [0, 0, 0])  # across the 6 cm faces
    edge = pose_from_axes([0, 0, 1], [1, 1, 0], [0, 0, 0])
    judged = judge_grasps([box], np.stack([across, edge]), table_z=table_z)
    assert judged.success.tolist() == [True, False]
    assert judged.objects_in_hand.tolist() == [1, 1]
    assert judged.antipodal.tolist() == [True, False]
    # a second object inside the closing region (between the fingers, beside the first): two in hand
    small = box_cloud(extents=(0.01, 0.01, 0.01), n=200)
    two = judge_grasps([box, _shifted(small, [0.0, 0.03, 0.0])], across[None], table_z=table_z)
    assert int(two.objects_in_hand[0]) == 2 and not bool(two.success[0])
    # a second object under a finger: collision
    hit = judge_grasps([box, _shifted(small, [0.046, 0.0, 0.0])], across[None], table_z=table_z)
    assert bool(hit.hand_collision[0]) and not bool(hit.success[0])
    assert np.asarray(hit.object_contact).tolist() == [[False, True]]  # the second object is touched
    # the table above the lowest finger edge (5 mm below the hand origin here)
    low = judge_grasps([box], across[None], table_z=-0.003)
    assert bool(low.hand_collision[0]) and not bool(low.success[0])
    assert not bool(low.object_contact[0, 0])  # the table is no object
    # arm in collision according to the robot module
    arm = judge_grasps([box], across[None], arm_ok=np.array([False]), table_z=table_z)
    assert not bool(arm.success[0]) and bool(arm.antipodal[0])
    # no object in hand
    far = across.copy()
    far[:3, 3] = [0.5, 0, 0]
    none = judge_grasps([box], far[None], table_z=table_z)
    assert int(none.objects_in_hand[0]) == 0 and int(none.object_index[0]) == -1 and not bool(none.success[0])
