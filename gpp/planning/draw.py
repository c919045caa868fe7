"""Pictures of regrasp plans: the object's cloud at each step's placement with the gripper's boxes (PNG)."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from gpp.frames import TABLE_Z
from gpp.geometry.gripper import DEFAULT_GRIPPER, GripperConfig
from gpp.planning.regrasp import RegraspPlan
from gpp.transforms import np_apply

_BOX_EDGES = [
    (a, b)
    for a, b in itertools.combinations(range(8), 2)
    if bin(a ^ b).count("1") == 1  # corners differing in one coordinate
]


def box_corners(box: np.ndarray, world_from_hand: np.ndarray) -> np.ndarray:
    """(2, 3) [min, max] hand-frame box -> (8, 3) world corners; corner i takes max along axis k iff bit k."""
    lo, hi = np.asarray(box[0]), np.asarray(box[1])
    corners = np.array([[hi[k] if (i >> k) & 1 else lo[k] for k in range(3)] for i in range(8)])
    return np_apply(world_from_hand, corners)


def draw_plan(
    plan: RegraspPlan,
    cloud_obj: np.ndarray,
    path: str | Path,
    gripper: GripperConfig = DEFAULT_GRIPPER,
    max_points: int = 600,
) -> Path:
    """Write a PNG with one 3-D panel per plan step: the cloud at that step's placement and the hand boxes.

    cloud_obj: (N, 3) the object's cloud in its planning frame [m] (`ObjectToPlan.in_object_frame().points`).
    Returns the path written. A plan with no steps gets a single panel saying why.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    points = np.asarray(cloud_obj, dtype=np.float64)
    if len(points) > max_points:
        points = points[np.linspace(0, len(points) - 1, max_points).astype(int)]
    n_panels = max(1, plan.n_steps)
    fig = plt.figure(figsize=(3.2 * n_panels, 3.4))
    if not plan.steps:
        ax = fig.add_subplot(1, 1, 1)
        ax.axis("off")
        ax.text(0.5, 0.5, f"no plan found:\n{plan.reason}", ha="center", va="center", wrap=True)
    boxes = gripper.collision_boxes()
    for i, step in enumerate(plan.steps):
        ax = fig.add_subplot(1, n_panels, i + 1, projection="3d")
        world = np_apply(step.world_from_obj, points)
        ax.scatter(world[:, 0], world[:, 1], world[:, 2], s=1.0, c=world[:, 2], cmap="viridis")
        for box, colour in zip(boxes, ("tab:red", "tab:red", "tab:gray"), strict=True):
            corners = box_corners(box, step.world_from_hand)
            for a, b in _BOX_EDGES:
                ax.plot(*zip(corners[a], corners[b], strict=True), color=colour, linewidth=0.8)
        centre = world.mean(axis=0)
        half = max(0.08, float(np.ptp(world, axis=0).max()))
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(TABLE_Z, TABLE_Z + 2 * half)
        xx, yy = np.meshgrid(
            np.linspace(centre[0] - half, centre[0] + half, 2),
            np.linspace(centre[1] - half, centre[1] + half, 2),
        )
        ax.plot_surface(xx, yy, np.full_like(xx, TABLE_Z), alpha=0.15, color="tan")
        ax.set_box_aspect((1, 1, 1))
        ax.set_title(f"{i + 1}. {step.kind} ({step.placement})", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
    cost = f"cost {plan.cost:.3f}" if plan.found else "no plan"
    fig.suptitle(f"regrasp plan: {plan.n_steps} steps, {cost}", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
