"""Segment and complete the objects of a scene written by `gpp scene`, with both uncertainties.

Writes DIR2/object_<k>.npz per perceived object (segment points and U, completion points and Ubar, the
segmentation certainty at completed points, slot, ground-truth id), DIR2/object_<k>.png (observed segment,
completion coloured by Ubar as in the paper's Fig. 2, ground truth) and DIR2/perception.json (summary).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from gpp.errors import GppError


@dataclasses.dataclass(frozen=True)
class Args:
    scene: Path
    """Scene folder written by `gpp scene` (scene.json + cloud.npz), or its scene.json."""
    out: Path
    """Output folder (created)."""
    gt_segmentation: bool = False
    """Use the cloud's ground-truth ids instead of the segmentation network."""
    task: str | None = None
    """Task whose weights and thresholds to use (default: the scene's task)."""
    segmenter: str = "default"
    """Segmentation network: a shipped set (default: the height-map segmenter; dgcnn: the point network)
    or a checkpoint directory."""
    completer: str = "default"
    """Completion network: the shipped set (default) or a checkpoint directory."""
    seed: int = 0
    """Seed of the resampling to the networks' input sizes."""


def read_cloud(path: Path) -> dict[str, np.ndarray]:
    """points (N, 3), ids (N,) and view (N,) of a cloud.npz (no pickle); GppError naming the file."""
    if not path.is_file():
        raise GppError(f"no cloud file at {str(path)!r} (write it with `gpp scene`)")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as error:
        raise GppError(f"cannot read cloud file {str(path)!r}: {error}") from error
    for key in ("points", "ids"):
        if key not in arrays:
            raise GppError(f"{str(path)!r} lacks the array {key!r}; it has {sorted(arrays)}")
    points = arrays["points"]
    if points.ndim != 2 or points.shape[1] != 3:
        raise GppError(f"{str(path)!r}: points must have shape (N, 3), got {points.shape}")
    if arrays["ids"].shape != (len(points),):
        raise GppError(f"{str(path)!r}: ids must have shape ({len(points)},), got {arrays['ids'].shape}")
    view = arrays.get("view", np.zeros(len(points), np.int32))
    return {"points": points.astype(np.float32), "ids": arrays["ids"].astype(np.int64), "view": view}


def save_figure(obj, gt_points: np.ndarray | None, path: Path, title: str) -> None:
    """PNG of one object: observed segment, completion coloured by Ubar (viridis: yellow = certain) and the
    ground truth, each from above (x-y) and the side (x-z)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("observed segment", obj.segment_points, None),
        ("completion (Ubar)", obj.completion_points, obj.completion_certainty),
    ]
    if gt_points is not None:
        panels.append(("ground truth", gt_points, None))
    fig, axes = plt.subplots(
        2, len(panels), figsize=(3.8 * len(panels), 6.4), dpi=110, squeeze=False, layout="constrained"
    )
    lo = np.min([p.min(axis=0) for _, p, _ in panels], axis=0) - 0.005
    hi = np.max([p.max(axis=0) for _, p, _ in panels], axis=0) + 0.005
    scatter = None
    for col, (name, pts, colour) in enumerate(panels):
        for row, (a, b) in enumerate(((0, 1), (0, 2))):
            ax = axes[row, col]
            if colour is None:
                ax.scatter(pts[:, a], pts[:, b], s=1.5, c="0.35", linewidths=0)
            else:
                scatter = ax.scatter(
                    pts[:, a], pts[:, b], s=2.0, c=colour, cmap="viridis", vmin=0.0, vmax=1.0, linewidths=0
                )
            ax.set_xlim(lo[a], hi[a])
            ax.set_ylim(lo[b], hi[b])
            ax.set_aspect("equal")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]" if b == 1 else "z [m]")
            if row == 0:
                ax.set_title(name, fontsize=9)
    if scatter is not None:
        fig.colorbar(scatter, ax=axes[:, 1].tolist(), shrink=0.8, label="P(within beta)")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path)
    plt.close(fig)


def run(args: Args) -> int:
    from gpp.perception.checkpoint import load_checkpoint, perception_weights
    from gpp.perception.pipeline import perceive
    from gpp.perception.segmentation import TASK_THRESHOLD
    from gpp.sensor.ground_truth import ground_truth_cloud
    from gpp.sim.scenes import load_scene

    scene = load_scene(args.scene)
    folder = Path(args.scene) if Path(args.scene).is_dir() else Path(args.scene).parent  # or its scene.json
    cloud = read_cloud(folder / "cloud.npz")
    task = args.task or scene.task
    if task not in TASK_THRESHOLD:
        from gpp.errors import unknown_name

        raise unknown_name("task", task, list(TASK_THRESHOLD))
    first = cloud["view"] == 0  # the workspace view (packing adds one into the box, blocks one over the row)
    points, ids = cloud["points"][first], cloud["ids"][first]
    completer = load_checkpoint(perception_weights("completion", args.completer, task), "completion")
    segmenter = None
    if not args.gt_segmentation:
        segmenter = load_checkpoint(perception_weights("segmentation", args.segmenter, task), "segmentation")
        segmenter = segmenter.replace(
            config=dataclasses.replace(segmenter.config, threshold=TASK_THRESHOLD[task])
        )
    objects = perceive(points, completer, segmenter, ids, seed=args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = []
    for k, obj in enumerate(objects):
        np.savez_compressed(
            out / f"object_{k}.npz",
            segment_points=obj.segment_points,
            segment_certainty=obj.segment_certainty,
            completion_points=obj.completion_points,
            completion_certainty=obj.completion_certainty,
            completion_segmentation_certainty=obj.completion_segmentation_certainty,
            slot=np.int32(obj.slot),
            gt_id=np.int32(obj.gt_id),
        )
        gt_points, name = None, "unknown"
        if 0 <= obj.gt_id < len(scene.objects):
            model = scene.objects[obj.gt_id]
            pose = scene.world_from_obj[obj.gt_id]
            gt_points = np.asarray(ground_truth_cloud(model)[0]) @ pose[:3, :3].T + pose[:3, 3]
            name = model.name
        save_figure(
            obj,
            gt_points,
            out / f"object_{k}.png",
            f"object {k} (slot {obj.slot}, ground truth {name}): {len(obj.segment_points)} points, "
            f"mean Ubar {obj.completion_certainty.mean():.2f}",
        )
        summary.append(
            {
                "file": f"object_{k}.npz",
                "slot": obj.slot,
                "gt_id": obj.gt_id,
                "gt_name": name,
                "segment_points": len(obj.segment_points),
                "mean_segment_certainty": float(obj.segment_certainty.mean()),
                "mean_completion_certainty": float(obj.completion_certainty.mean()),
            }
        )
    (out / "perception.json").write_text(
        json.dumps(
            {
                "scene": str(args.scene),
                "task": task,
                "segmentation": "ground truth" if segmenter is None else "network",
                "objects": summary,
            },
            indent=2,
        )
        + "\n"
    )
    print(f"perceived {len(objects)} objects of {len(scene.objects)} in {args.scene}; wrote {out}")
    return 0
