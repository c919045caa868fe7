"""Pictures of the arm: its collision capsules and gripper boxes, projected onto a matplotlib axis.

`draw_arm(ax, q, plane="xy")` draws on the 2-D top (x-y) or side (x-z) panels of the scene picture;
`plane="3d"` draws segment skeletons and box edges on a 3-D axis.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from gpp.robot.collision import ARM_CAPSULES, GRIPPER_BOXES
from gpp.robot.kinematics import FLANGE_FROM_HAND
from gpp.robot.reference import np_link_frames

_PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


def arm_geometry(q: np.ndarray) -> tuple[list[tuple[np.ndarray, np.ndarray, float]], np.ndarray]:
    """(6,) [rad] -> ([(start, end, radius) per capsule, world [m]], (4, 8, 3) gripper box corners)."""
    link_frames = np_link_frames(np.asarray(q, np.float64))
    capsules = []
    for c in ARM_CAPSULES:
        f = link_frames[c.frame]
        capsules.append((f[:3, :3] @ c.start + f[:3, 3], f[:3, :3] @ c.end + f[:3, 3], c.radius))
    world_from_hand = link_frames[-1] @ FLANGE_FROM_HAND
    corners = np.array(
        [[[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)] for b in GRIPPER_BOXES]
    )
    return capsules, corners @ world_from_hand[:3, :3].T + world_from_hand[:3, 3]


def _stadium(a: np.ndarray, b: np.ndarray, radius: float, n: int = 12) -> np.ndarray:
    """Outline (2n, 2) of a 2-D segment a-b swept by a disc (a capsule's orthographic projection)."""
    d = b - a
    angle = np.arctan2(d[1], d[0]) if np.linalg.norm(d) > 1e-9 else 0.0
    left = angle + np.pi / 2 + np.linspace(0.0, np.pi, n)
    right = angle - np.pi / 2 + np.linspace(0.0, np.pi, n)
    return np.concatenate(
        [
            a + radius * np.stack([np.cos(left), np.sin(left)], 1),
            b + radius * np.stack([np.cos(right), np.sin(right)], 1),
        ]
    )


def draw_arm(ax, q: np.ndarray, plane: str = "xy", color: str = "tab:gray", alpha: float = 0.45) -> None:
    """Draw the arm at configuration q (6,) [rad] on `ax`, world frame [m].

    plane: "xy" (top view), "xz" (side view), "yz", or "3d" (ax must be a 3-D axis).
    """
    from matplotlib.patches import Polygon

    capsules, boxes = arm_geometry(q)
    if plane == "3d":
        for start, end, _ in capsules:
            ax.plot(*np.stack([start, end]).T, color=color, linewidth=4, alpha=alpha + 0.3)
        edges = [
            (0, 1),
            (2, 3),
            (4, 5),
            (6, 7),
            (0, 2),
            (1, 3),
            (4, 6),
            (5, 7),
            (0, 4),
            (1, 5),
            (2, 6),
            (3, 7),
        ]
        for corners in boxes:
            for i, j in edges:
                ax.plot(*corners[[i, j]].T, color="black", linewidth=0.8)
        return
    if plane not in _PLANES:
        raise ValueError(f"unknown plane {plane!r}; valid planes: 3d, {', '.join(_PLANES)}")
    u, v = _PLANES[plane]
    for start, end, radius in capsules:
        outline = _stadium(start[[u, v]], end[[u, v]], radius)
        ax.add_patch(
            Polygon(outline, closed=True, facecolor=color, edgecolor="black", linewidth=0.5, alpha=alpha)
        )
    for corners in boxes:
        flat = corners[:, [u, v]]
        try:
            hull = flat[ConvexHull(flat).vertices]
        except Exception:  # a box seen edge-on projects to a segment
            hull = flat[[np.argmin(flat[:, 0]), np.argmax(flat[:, 0])]]
        ax.add_patch(
            Polygon(hull, closed=True, facecolor="black", edgecolor="black", linewidth=0.5, alpha=0.7)
        )
    ax.autoscale_view()
