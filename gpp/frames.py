"""Fixed frames and places of the workcell (DESIGN.md, "Numbers of the reference code").

The world frame is the UR5 base frame. Every module takes these from here so that one change moves
the whole workcell consistently.
"""

TABLE_Z = -0.08  # m, table top in the world (UR5 base) frame; reference code
WORKSPACE_X = (0.30, 0.48)  # m, where objects are dropped and the camera looks; reference code
WORKSPACE_Y = (-0.18, 0.18)  # m; reference code
TEMPORARY_PLACE_XY = (0.00, 0.40)  # m, where temporary places put the object's lowest point; reference code
PACKING_BOX_XY = (-0.40, 0.00)  # m, centre of the packing box; reference code
PACKING_BOX_INTERIOR = (0.30, 0.30, 0.15)  # m, interior x, y, z; reference code
PACKING_BOX_WALL = 0.01  # m; reference code
CANONICAL_GOAL_XY = (-0.39, 0.00)  # m, fixed goal of the canonical task; reference code
