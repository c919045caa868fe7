"""PNG pictures of grasps and placements (matplotlib, Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gpp.geometry.collision import hand_corners
from gpp.geometry.gripper import DEFAULT_GRIPPER

_BOX_EDGES = [(0, 1), (2, 3), (4, 5), (6, 7), (0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7)]


def _axes3d(title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(7, 7), dpi=110)
    ax = fig.add_subplot(111, projection="3d")
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    return fig, ax, plt


def _equal(ax, points: np.ndarray) -> None:
    centre = points.mean(axis=0)
    half = float(np.max(points.max(axis=0) - points.min(axis=0))) / 2.0 + 1e-3
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def draw_grasps(
    points: np.ndarray, world_from_hand: np.ndarray, gq: np.ndarray, path: Path, max_grasps: int = 15
):
    """The cloud (grey) with up to `max_grasps` hands (finger/palm boxes) coloured by GQ (viridis)."""
    fig, ax, plt = _axes3d(f"{len(world_from_hand)} grasps (showing {min(len(world_from_hand), max_grasps)})")
    step = max(1, len(points) // 4000)
    ax.scatter(*points[::step].T, s=1, c="0.6")
    cmap = plt.get_cmap("viridis")
    corners = hand_corners(DEFAULT_GRIPPER).reshape(3, 8, 3)
    shown = []
    for pose, quality in list(zip(world_from_hand, gq, strict=True))[:max_grasps]:
        for box in corners:
            world = box @ pose[:3, :3].T + pose[:3, 3]
            shown.append(world)
            for a, b in _BOX_EDGES:
                ax.plot(*np.stack([world[a], world[b]]).T, color=cmap(float(quality)), linewidth=0.6)
    _equal(ax, np.concatenate([points] + shown) if shown else points)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def draw_places(
    points: np.ndarray, placed_from_cloud: np.ndarray, stable: Sequence[bool], path: Path, columns: int = 5
):
    """Up to 2 x `columns` placed clouds side by side (x-z view), green stable / red unstable."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(len(placed_from_cloud), 2 * columns)
    rows = max(1, (n + columns - 1) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(2.6 * columns, 2.6 * rows), dpi=110, squeeze=False)
    step = max(1, len(points) // 3000)
    for k, ax in enumerate(axes.ravel()):
        ax.axis("off")
        if k >= n:
            continue
        pose = placed_from_cloud[k]
        placed = points[::step] @ pose[:3, :3].T + pose[:3, 3]
        ax.scatter(placed[:, 0], placed[:, 2], s=0.5, c="tab:green" if stable[k] else "tab:red")
        ax.axhline(0.0, color="k", linewidth=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"place {k}: {'stable' if stable[k] else 'unstable'}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
