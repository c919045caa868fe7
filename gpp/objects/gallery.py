"""Gallery pictures of object sets: a grid of small shaded renders (matplotlib, Agg), one per object."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from gpp.objects.model import ObjectModel

_LIGHT = np.array([0.4, -0.5, 0.8]) / np.linalg.norm([0.4, -0.5, 0.8])


def face_shades(normals: np.ndarray, base_rgb: np.ndarray) -> np.ndarray:
    """(F, 4) RGBA per face: Lambert shading of (F, 3) unit normals under a fixed light, with ambient 0.35."""
    intensity = 0.35 + 0.65 * np.clip(normals @ _LIGHT, 0.0, 1.0)
    rgb = np.clip(base_rgb[None, :] * intensity[:, None], 0.0, 1.0)
    return np.concatenate([rgb, np.ones((len(rgb), 1))], axis=1)


def save_gallery(
    objects: Sequence[ObjectModel],
    path: str | Path,
    columns: int = 10,
    tile_inches: float = 1.6,
    progress: Callable[[], None] | None = None,
) -> Path:
    """Write a PNG grid of the objects, each drawn at its own scale, titled with its name and longest extent.

    progress: called once per object drawn (for a progress bar).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    if not objects:
        raise ValueError("no objects to draw")
    columns = max(1, min(columns, len(objects)))
    rows = math.ceil(len(objects) / columns)
    fig = plt.figure(figsize=(columns * tile_inches, rows * tile_inches * 1.05), dpi=100)
    palette = plt.get_cmap("tab10")
    categories = sorted({o.category for o in objects})
    elevation, azimuth = np.radians(22.0), np.radians(-60.0)
    eye = np.array(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)]
    )
    for k, obj in enumerate(objects):
        ax = fig.add_subplot(rows, columns, k + 1, projection="3d")
        mesh = obj.mesh
        colour = np.asarray(palette(categories.index(obj.category) % 10)[:3])
        # back-face culling: matplotlib's painter's algorithm mis-sorts long triangles of hidden inner walls
        front = mesh.face_normals @ eye > 0.0
        triangles = mesh.vertices[mesh.faces[front]]
        shades = face_shades(mesh.face_normals[front], colour)
        ax.add_collection3d(
            Poly3DCollection(triangles, facecolors=shades, edgecolors=shades, linewidths=0.15)
        )
        lo, hi = mesh.bounds
        centre, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(centre[2] - half, centre[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=np.degrees(elevation), azim=np.degrees(azimuth))
        ax.set_axis_off()
        ax.set_title(f"{obj.name}\n{obj.extent * 100:.1f} cm", fontsize=6, pad=-4)
        if progress is not None:
            progress()
    height = rows * tile_inches * 1.05
    fig.subplots_adjust(left=0, right=1, bottom=0, top=1.0 - 0.25 / height, wspace=0, hspace=0.15)
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
