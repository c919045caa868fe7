"""Run simulated pick-and-place episodes (the paper's main experiment) and print the summary table.

Example: gpp eval --task canonical --cost sp --split test1 --episodes 200 --seed 0 --out runs/canonical
Results go to OUT/results/<task>_<split>_<cost>_<perception>.jsonl (one JSON line per step and episode,
resumable: rerun the same command to continue), the summary to OUT/summary.md, .csv and .png.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from gpp.errors import GppError


@dataclasses.dataclass(frozen=True)
class Args:
    out: Path
    """Output folder (created; results/ inside it is resumed)."""
    task: str = "canonical"
    """Task: canonical, packing, bottles or blocks."""
    cost: str = "step"
    """Regrasp cost(s), comma-separated: none, step, gq, mc, mc+gq, cu, sp."""
    perception: str = "gt"
    """Perception mode(s), comma-separated: gt, gt-seg, full, gt-seg-no-comp."""
    split: str = "test1"
    """Object split (train, test1, test2); bottles and blocks use their own task sets."""
    objects: Path | None = None
    """Folder of OBJ/STL/PLY meshes to draw objects from instead of a split."""
    episodes: int = 200
    """Episodes per configuration (episodes already in the results are skipped)."""
    seed: int = 0
    """Run seed: episode i is seeded from (seed, i)."""
    batch: int = 4
    """Episodes stepped in lockstep."""
    workers: int | None = None
    """Regrasp-planner threads (default: min(batch, CPU cores))."""
    png: bool = False
    """Write a picture of each cycle's regrasp plan to OUT/png/<config>/."""
    iterations: int | None = None
    """Algorithm 1 iterations (default: the task's reference value, 20 or 30)."""
    grasps: int | None = None
    """Grasps sampled per iteration (default: 500 or 100)."""
    places: int | None = None
    """Temporary places sampled per iteration (default: 3 or 1)."""
    cycles: int | None = None
    """Perception-action cycles per episode (default: the task's budget)."""
    no_motion: bool = False
    """Skip OMPL motion planning of the plans' segments."""
    execution: str = "plan"
    """plan: execute every pick-and-place of a plan before re-sensing; first: only the first (MPC)."""
    backend: str = "auto"
    """Physics backend: auto (mjx on GPU, C MuJoCo on CPU), mjx or mujoco."""
    obstacle_min_certainty: float = 0.0
    """Leave other objects' completed points with completion certainty below this out of the planner's
    obstacles (ours; 0: every point is an obstacle, the reference rule)."""
    sp_dtype: str = "auto"
    """Compute dtype of the sp cost's networks: auto (bfloat16 on a CPU with bfloat16 units such as AMX,
    float32 elsewhere, which GPUs compute in TF32), float32, or bfloat16 (products in bfloat16 with float32
    accumulation: several times faster on CPUs with AMX, probabilities within about 1e-3)."""
    sp_weights: str = "default"
    """The sp cost's networks: a shipped weight set, default (the reference widths), narrow (ours: a PCN
    encoder at a quarter of the widths, 16x fewer operations per grasp point; the fast choice on a CPU) or
    narrow_hm (the narrow widths trained on the height-map segmenter's perception), narrow_free (the narrow
    widths trained on the shipped perception, the grasp network on the planner's obstacle-free grasps), or a
    folder of one's own as train/sp_train.py writes it (OUT/weights: sp_grasp/ and/or sp_place/; a network it
    lacks is the shipped default's)."""
    segmenter_weights: str = "default"
    """Segmentation network of --perception full: a shipped set (default: the height-map segmenter; dgcnn:
    the point network that perceived the committed docs/results columns) or a checkpoint folder."""
    completer_weights: str = "default"
    """Completion network of --perception full and gt-seg: the shipped set (default) or a checkpoint folder.
    Results files name both networks by the digest of their config and parameters, so other weights never
    resume or mix with these episodes."""
    merge_observed: bool = False
    """Merge each completion with its observed segment (ours: a farthest-point sample of the network's and
    the sensed points, with the calibration kept in the completer's metadata;
    CompletionConfig.merge_observed). Keyed in the results when set."""
    shard: str | None = None
    """I/N: run only the episodes e with e % N == I, into results/<name>.shard-I-of-N.jsonl, so that N
    processes or machines share one column; a later run without --shard merges the shard files it finds
    in results/ (and runs what they lack). Episodes already in results/<name>.jsonl or in the shard files
    of another N are skipped, so a column can continue with another N."""


def parse_shard(text: str | None) -> tuple[int, int] | None:
    """'I/N' -> (I, N) with 0 <= I < N; None passes through; anything else raises GppError."""
    if text is None:
        return None
    parts = str(text).split("/")
    try:
        index, count = (int(p) for p in parts)
    except ValueError:
        raise GppError(f"--shard must be I/N (e.g. 0/4), got {text!r}") from None
    if count < 1 or not 0 <= index < count:
        raise GppError(f"--shard I/N needs N >= 1 and 0 <= I < N, got {text!r}")
    return index, count


def _names(text: str, what: str) -> list[str]:
    names = [part.strip() for part in str(text).split(",") if part.strip()]
    if not names:
        raise GppError(f"--{what} needs at least one name")
    return list(dict.fromkeys(names))


def _label(config, many_costs: bool, many_modes: bool) -> str:
    from gpp.evaluation.paper_tables import COST_LABELS

    parts = []
    if many_costs or not many_modes:
        parts.append(COST_LABELS.get(config.cost, config.cost))
    if many_modes:
        parts.append(config.perception.replace("_", "-"))
    return " / ".join(parts)


def run(args: Args) -> int:
    from gpp.evaluation.episodes import EpisodeConfig, RunOptions, load_perception, load_sp, run_episodes
    from gpp.evaluation.metrics import compare, metric_samples, plan_outcomes, summarize
    from gpp.evaluation.report import summary_markdown, write_report
    from gpp.evaluation.results import ResultsLog
    from gpp.sim.physics import resolve_backend
    from gpp.tasks import get_task

    get_task(args.task)  # unknown task -> GppError listing the valid ones
    resolve_backend(args.backend)
    if args.episodes < 1:
        raise GppError(f"--episodes must be >= 1, got {args.episodes}")
    shard = parse_shard(args.shard)
    if args.objects is not None and not Path(args.objects).is_dir():
        raise GppError(f"--objects {str(args.objects)!r} is not a folder")
    configs = [
        EpisodeConfig(
            task=args.task,
            cost=cost,
            perception=mode,
            split=args.split,
            objects_dir=None if args.objects is None else str(args.objects),
            iterations=args.iterations,
            grasps_per_iteration=args.grasps,
            temporary_places_per_iteration=args.places,
            max_cycles=args.cycles,
            motion_planning=not args.no_motion,
            execution=args.execution,
            obstacle_min_certainty=args.obstacle_min_certainty,
            sp_dtype=args.sp_dtype,
            sp_weights=args.sp_weights,
            segmenter_weights=args.segmenter_weights,
            completer_weights=args.completer_weights,
            merge_observed=args.merge_observed,
        )
        for cost in _names(args.cost, "cost")
        for mode in _names(args.perception, "perception")
    ]
    for config in configs:  # missing weights fail before anything runs
        load_sp(config)
        load_perception(config)
    many_costs = len({c.cost for c in configs}) > 1
    many_modes = len({c.perception for c in configs}) > 1
    out = Path(args.out)
    samples, summaries, labels, outcomes = {}, {}, {}, {}
    for config in configs:
        split = "objects" if config.objects_dir is not None else config.split
        name = f"{config.task}_{split}_{config.cost}_{config.perception}".replace("+", "-")
        path = out / "results" / f"{name}.jsonl"
        key = config.results_config(args.seed)
        only = None
        if shard is not None:
            path = out / "results" / f"{name}.shard-{shard[0]}-of-{shard[1]}.jsonl"
            # episodes already in the merged file or in other shard files (an earlier run with another shard
            # count) are skipped, so a column can be re-split over a different number of processes; the
            # files are only read here (a sibling shard of this run writes its own, disjoint episodes)
            others = [out / "results" / f"{name}.jsonl", *path.parent.glob(f"{name}.shard-*-of-*.jsonl")]
            others = [p for p in others if p != path and p.exists()]
            done = set().union(*(ResultsLog(p).done_episodes(key) for p in others))
            only = [e for e in range(args.episodes) if e % shard[1] == shard[0] and e not in done]
        else:
            parts = sorted(path.parent.glob(f"{name}.shard-*-of-*.jsonl"))
            main_log = ResultsLog(path) if parts else None  # read the main file only when there is a shard
            for part in parts:
                merged = main_log.merge(part)
                if merged:
                    print(f"merged {merged} episodes from {part}")
        options = RunOptions(
            batch=args.batch,
            workers=args.workers,
            png_dir=str(out / "png" / name) if args.png else None,
            physics_backend=args.backend,
            show_progress=True,
        )
        run_episodes(
            episodes=args.episodes,
            seed=args.seed,
            results_path=path,
            config=config,
            options=options,
            only=only,
        )
        log = ResultsLog(path)
        episodes = [e for e in log.episodes(key) if e["episode"] < args.episodes]
        done = {e["episode"] for e in episodes}
        steps = [s for s in log.steps(key) if s["episode"] in done]
        label = _label(config, many_costs, many_modes)
        labels[label] = config
        samples[label] = metric_samples(episodes, steps)
        summaries[label] = summarize(samples[label])
        outcomes[label] = plan_outcomes(steps)
    baselines = [k for k, c in labels.items() if c.cost in ("none", "step", "gq")]
    treatments = [k for k, c in labels.items() if c.cost in ("mc", "mc+gq", "cu", "sp")]
    pairs = [(t, b) for t in treatments for b in baselines if labels[t].perception == labels[b].perception]
    comparisons = compare(samples, pairs)
    title = f"{args.task}, {args.objects or args.split}, {args.episodes} episodes, seed {args.seed}"
    files = write_report(
        out, summaries, name="summary", title=title, comparisons=comparisons, outcomes=outcomes
    )
    print(summary_markdown(summaries))
    print("wrote " + ", ".join(str(p) for p in files.values()))
    return 0
