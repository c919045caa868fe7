"""The parallel-jaw gripper (Robotiq 2F-85 size) of DESIGN.md: hand frame, closing region, finger boxes.

Hand frame: y is the closing direction, z is minus the approach direction (the palm is at +z), origin at
the centre of the closing region. The wrist flange is `flange_offset` metres along +z from the origin.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class GripperConfig:
    """Gripper dimensions [m], hand frame."""

    closing_half_extents: tuple[float, float, float] = (0.005, 0.0425, 0.0375)  # x, y, z; reference code
    finger_thickness: float = 0.01  # along y, outside the closing region; reference code
    palm_thickness: float = 0.01  # slab above the closing region along +z; reference code
    flange_offset: float = 0.1275  # gripper centre to wrist flange along +z; reference code

    @property
    def max_width(self) -> float:
        """Largest opening between the fingers [m] (0.085 for the 2F-85)."""
        return 2.0 * self.closing_half_extents[1]

    def collision_boxes(self) -> np.ndarray:
        """(3, 2, 3) boxes [min corner, max corner] in the hand frame: left finger, right finger, palm.

        The fingers span the closing region's depth (z) and the finger height in x (the closing region's
        x extent doubled, 0.01 m); the palm slab covers both fingers' width just above the region.
        """
        hx, hy, hz = self.closing_half_extents
        t, p = self.finger_thickness, self.palm_thickness
        left = [[-hx, -hy - t, -hz], [hx, -hy, hz]]
        right = [[-hx, hy, -hz], [hx, hy + t, hz]]
        palm = [[-hx, -hy - t, hz], [hx, hy + t, hz + p]]
        return np.array([left, right, palm], dtype=np.float64)


DEFAULT_GRIPPER = GripperConfig()
