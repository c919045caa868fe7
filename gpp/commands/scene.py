"""Drop and settle a task's objects with physics, sense them with the depth camera, write scene + cloud + PNG.

Writes DIR/scene.json (objects, meshes in DIR/meshes, 4x4 world poses, camera), DIR/cloud.npz (points (N,3)
world frame, ids (N,) object index or -1 for fixtures, normals (N,3), view (N,)) and DIR/scene.png (the
cloud coloured by object id, top and side views). With --batch B, B scenes go to DIR/scene_000 ... .
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from gpp.errors import GppError


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path
    """Output folder (created)."""
    task: str = "packing"
    """Scene layout: canonical, packing, bottles or blocks."""
    seed: int = 0
    """Seed of object sampling, drop poses and sensor noise."""
    split: str = "test1"
    """Object split (train, test1, test2) or task set; bottles and blocks use their own task sets."""
    objects: Path | None = None
    """Folder of OBJ/STL/PLY meshes to draw objects from instead of a split."""
    batch: int = 1
    """Number of scenes settled at once; B > 1 writes B subfolders."""
    backend: str = "auto"
    """Physics backend: auto (mjx on GPU, C MuJoCo on CPU), mjx or mujoco."""
    sensor: str = "auto"
    """Sensor backend: auto (JAX on GPU, embree on CPU), jax or embree."""
    depth_noise: float = 0.0
    """Gaussian depth noise [m] (0: exact sensor)."""
    dropout: float = 0.0
    """Probability that a pixel returns no point."""
    robot: bool = False
    """Draw the UR5 and gripper (at its home configuration) in the scene picture."""


def save_cloud(cloud, path: Path) -> None:
    """cloud.npz with points, ids, normals and view (plain arrays, no pickle)."""
    np.savez_compressed(path, points=cloud.points, ids=cloud.ids, normals=cloud.normals, view=cloud.view)


def save_picture(scene, cloud, path: Path, robot_q: np.ndarray | None = None) -> None:
    """PNG of the cloud coloured by object id: top view (x-y) and side view (x-z), world frame.

    robot_q: (6,) UR5 configuration [rad] to draw the arm at, or None for no arm.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = plt.get_cmap("tab10")(np.arange(10))
    rgb = np.where(
        (cloud.ids < 0)[:, None], np.array([[0.6, 0.6, 0.6, 1.0]]), colours[np.maximum(cloud.ids, 0) % 10]
    )
    n_views = int(cloud.view.max()) + 1 if len(cloud.view) else 1
    panels = [(k, 1, f"view {k}, top (x-y)") for k in range(n_views)] + [(0, 2, "view 0, side (x-z)")]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5), dpi=110)
    for ax, (view, b, name) in zip(axes, panels, strict=True):
        pick = np.flatnonzero(cloud.view == view)
        depth = cloud.points[pick, 2] if b == 1 else -cloud.points[pick, 1]
        pick = pick[np.argsort(depth)]  # draw points nearer the viewer last
        ax.scatter(cloud.points[pick, 0], cloud.points[pick, b], c=rgb[pick], s=2.0, linewidths=0)
        if robot_q is not None:
            from gpp.robot.draw import draw_arm

            draw_arm(ax, robot_q, plane="xy" if b == 1 else "xz")
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]" if b == 1 else "z [m]")
        ax.set_title(name)
    handles = [
        plt.Line2D([], [], marker="o", ls="", color=colours[i % 10], label=f"{i}: {o.name}")
        for i, o in enumerate(scene.objects)
    ]
    handles.append(plt.Line2D([], [], marker="o", ls="", color=(0.6, 0.6, 0.6), label="-1: fixtures"))
    axes[-1].legend(handles=handles, fontsize=7, loc="upper right")
    fig.suptitle(f"{scene.task} scene (seed {scene.seed}), {len(cloud.points)} points")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run(args: Args) -> int:
    from gpp.sensor.camera import CameraConfig, NoiseConfig, camera_json, render_clouds
    from gpp.sim.physics import PhysicsConfig
    from gpp.sim.scenes import SceneConfig, make_scenes, save_scene
    from gpp.sim.world import task_layout

    task_layout(args.task)  # fail early on an unknown task
    if args.batch < 1:
        raise GppError(f"--batch must be >= 1, got {args.batch}")
    if args.objects is not None and not Path(args.objects).is_dir():
        raise GppError(f"--objects {str(args.objects)!r} is not a folder")
    config = SceneConfig(physics=PhysicsConfig(backend=args.backend))
    camera = CameraConfig(
        backend=args.sensor,
        noise=NoiseConfig(depth_sigma=args.depth_noise, dropout=args.dropout),
        noise_seed=args.seed,
    )
    source = args.objects if args.objects is not None else args.split
    scenes = make_scenes(args.task, source, args.batch, args.seed, config, show_progress=True)
    clouds = render_clouds(scenes, camera)
    robot_q = None
    if args.robot:
        from gpp.robot.kinematics import HOME_Q

        robot_q = np.asarray(HOME_Q, dtype=np.float64)
    for index, (scene, cloud) in enumerate(zip(scenes, clouds, strict=True)):
        folder = Path(args.out) if args.batch == 1 else Path(args.out) / f"scene_{index:03d}"
        save_scene(scene, folder, camera_json(scene.task, camera))
        save_cloud(cloud, folder / "cloud.npz")
        save_picture(scene, cloud, folder / "scene.png", robot_q=robot_q)
        counts = ", ".join(f"{o.name}: {int((cloud.ids == i).sum())}" for i, o in enumerate(scene.objects))
        print(f"{folder}: {len(cloud.points)} points ({counts}; fixtures: {int((cloud.ids < 0).sum())})")
    return 0
