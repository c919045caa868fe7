"""Summary reports: Markdown and CSV tables (metrics as rows, configurations as columns, as in the paper), a
PNG bar chart with standard-error bars, the t-tests, and an "ours vs paper" table with both side by side."""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from gpp.evaluation.metrics import (
    METRICS,
    Comparison,
    Estimate,
    compare,
    metric_samples,
    plan_outcomes,
    summarize,
)
from gpp.evaluation.paper_tables import EXPERIMENTS, Column, Experiment, PaperTable
from gpp.evaluation.results import load_results, matching

Summaries = Mapping[str, Mapping[str, Estimate]]  # configuration label -> metric name -> estimate


def _digits(metric: str) -> int:
    return 2 if metric.endswith("_cm") or metric.endswith("_s") else 3


def format_value(mean: float | None, se: float | None, digits: int = 3) -> str:
    """'0.929 ± 0.008'; '0.929' without an error; '-' without a mean."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "-"
    if se is None or (isinstance(se, float) and math.isnan(se)):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {se:.{digits}f}"


def format_estimate(estimate: Estimate | None, metric: str = "") -> str:
    """An estimate as the paper prints it ('-' when there are no samples)."""
    if estimate is None or estimate.n == 0:
        return "-"
    return format_value(estimate.mean, estimate.se, _digits(metric))


def _metric_label(metric: str) -> str:
    info = METRICS.get(metric)
    if info is None:
        return metric
    return f"{info.label} ({info.unit})" if info.unit else info.label


def _present_metrics(summaries: Summaries, metrics: Sequence[str] | None) -> list[str]:
    if metrics is not None:
        return list(metrics)
    return [m for m in METRICS if any(s.get(m) is not None and s[m].n > 0 for s in summaries.values())]


def _markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    escape = [[cell.replace("|", "\\|") for cell in row] for row in [header, *rows]]
    lines = ["| " + " | ".join(escape[0]) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in escape[1:]]
    return "\n".join(lines)


def summary_markdown(
    summaries: Summaries, metrics: Sequence[str] | None = None, episodes: Mapping[str, int] | None = None
) -> str:
    """Metrics as rows, configurations as columns, 'mean ± se' cells (the CSV has each sample size), and a
    first row of episode counts when given."""
    names = _present_metrics(summaries, metrics)
    labels = list(summaries)
    rows = [[_metric_label(m), *[format_estimate(summaries[c].get(m), m) for c in labels]] for m in names]
    if episodes is not None:
        rows.insert(0, ["Episodes", *[str(episodes.get(c, 0)) for c in labels]])
    return _markdown_table(["", *labels], rows)


def comparison_markdown(summaries: Summaries, paper: PaperTable, metrics: Sequence[str] | None = None) -> str:
    """'Ours vs paper': for each of the paper's columns, our value beside the paper's, for every metric the
    paper reports (plus any other given). Columns of ours are matched to the paper's by label."""
    names = list(metrics) if metrics is not None else list(paper.rows)
    header = [""]
    for column in paper.columns:
        header += [f"{column} (ours)", f"{column} (paper)"]
    rows = []
    for metric in names:
        row = [_metric_label(metric)]
        for column in paper.columns:
            ours = summaries.get(column, {}).get(metric)
            value = paper.value(column, metric)
            row += [
                format_estimate(ours, metric),
                "-" if value is None else format_value(*value, _digits(metric)),
            ]
        rows.append(row)
    return _markdown_table(header, rows)


def tests_markdown(comparisons: Sequence[Comparison]) -> str:
    """The t-tests: treatment > baseline, metric, p-value, significant at 0.05."""
    rows = []
    for c in comparisons:
        p = "-" if math.isnan(c.p_value) else f"{c.p_value:.3g}"
        rows.append(
            [f"{c.treatment} > {c.baseline}", _metric_label(c.metric), p, "yes" if c.significant else "no"]
        )
    return _markdown_table(["test (one-sided, unpaired)", "metric", "p", "p <= 0.05"], rows)


def outcomes_markdown(outcomes: Mapping[str, Mapping[str, float]]) -> str:
    """Per configuration (columns) the fraction of its plans found per outcome (rows, `plan_outcomes`)."""
    labels = [label for label, o in outcomes.items() if o]
    names: list[str] = []
    for label in labels:
        names += [name for name in outcomes[label] if name not in names]
    rows = [[name] + [f"{outcomes[label].get(name, 0.0):.3f}" for label in labels] for name in names]
    return _markdown_table(["outcome of the plans found", *labels], rows)


def write_csv(path: str | Path, summaries: Summaries, paper: PaperTable | None = None) -> Path:
    """Long-format CSV: configuration, metric, mean, se, n (and the paper's mean and se when given)."""
    path = Path(path)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(["configuration", "metric", "mean", "se", "n", "paper_mean", "paper_se"])
        for label, summary in summaries.items():
            for metric, e in summary.items():
                value = paper.value(label, metric) if paper is not None and label in paper.columns else None
                writer.writerow(
                    [
                        label,
                        metric,
                        "" if e.n == 0 else repr(e.mean),
                        "" if e.n == 0 else repr(e.se),
                        e.n,
                        "" if value is None else value[0],
                        "" if value is None or value[1] is None else value[1],
                    ]
                )
    return path


def write_bar_chart(
    path: str | Path,
    summaries: Summaries,
    title: str = "",
    paper: PaperTable | None = None,
    metrics: Sequence[str] | None = None,
) -> Path:
    """PNG: grouped bars of the proportion metrics per configuration, with standard-error bars; the paper's
    values as hatched bars beside ours when a paper table is given."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [m for m in _present_metrics(summaries, metrics) if METRICS.get(m) and METRICS[m].proportion]
    labels = list(summaries)
    series = [(label, False) for label in labels]
    if paper is not None:
        series = [item for label in labels for item in ((label, False), (label, True))]
    width = 0.8 / max(len(series), 1)
    figure, axes = plt.subplots(figsize=(min(16.0, 3.0 + 1.6 * len(names)), 4.5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    x = np.arange(len(names))
    for k, (label, is_paper) in enumerate(series):
        means, errors = [], []
        for metric in names:
            if is_paper:
                value = paper.value(label, metric) if label in paper.columns else None
                means.append(np.nan if value is None else value[0])
                errors.append(0.0 if value is None or value[1] is None else value[1])
            else:
                e = summaries[label].get(metric)
                means.append(np.nan if e is None or e.n == 0 else e.mean)
                errors.append(0.0 if e is None or e.n == 0 else e.se)
        colour = colours[labels.index(label) % len(colours)]
        axes.bar(
            x + (k - (len(series) - 1) / 2) * width,
            means,
            width,
            yerr=errors,
            capsize=2,
            color=colour,
            alpha=0.45 if is_paper else 0.9,
            hatch="//" if is_paper else None,
            label=f"{label} (paper)" if is_paper else label,
        )
    axes.set_xticks(x, [_metric_label(m) for m in names], rotation=20, ha="right", fontsize=8)
    axes.set_ylim(0.0, 1.05)
    axes.set_ylabel("rate (mean ± standard error)")
    axes.set_title(title, fontsize=10)
    axes.legend(fontsize=7, ncol=1 + len(series) // 16, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes.grid(axis="y", alpha=0.3)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return Path(path)


def write_report(
    out_dir: str | Path,
    summaries: Summaries,
    *,
    name: str = "summary",
    title: str = "",
    paper: PaperTable | None = None,
    comparisons: Sequence[Comparison] = (),
    notes: Sequence[str] = (),
    episodes: Mapping[str, int] | None = None,
    outcomes: Mapping[str, Mapping[str, float]] | None = None,
) -> dict[str, Path]:
    """Write `<name>.md` (summary, ours vs paper, why plans failed, t-tests), `<name>.csv` and `<name>.png`
    under out_dir.

    episodes: optional episode count per configuration label, shown as the tables' first row.
    outcomes: optional `plan_outcomes` per configuration label (a table of why the plans found failed)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = [f"# {title or name}", ""]
    parts += [*notes, ""] if notes else []
    parts += ["## Ours", "", summary_markdown(summaries, episodes=episodes), ""]
    if paper is not None:
        parts += [f"## Ours vs paper ({paper.source}; paper: {paper.episodes} episodes)", ""]
        parts += [comparison_markdown(summaries, paper), ""]
    if outcomes and any(outcomes.values()):
        parts += ["## Why the plans found did not execute (fraction of the plans found)", ""]
        parts += [outcomes_markdown(outcomes), ""]
    if comparisons:
        parts += [
            "## Significance (one-sided, equal-variance, unpaired t-test)",
            "",
            tests_markdown(comparisons),
            "",
        ]
    markdown = out / f"{name}.md"
    markdown.write_text("\n".join(parts), encoding="utf-8")
    return {
        "markdown": markdown,
        "csv": write_csv(out / f"{name}.csv", summaries, paper),
        "png": write_bar_chart(out / f"{name}.png", summaries, title or name, paper),
    }


def experiment_summaries(
    experiment: Experiment, episodes: Sequence[Mapping], steps: Sequence[Mapping]
) -> tuple[dict[str, dict[str, Estimate]], list[Comparison], dict[str, int], dict[str, dict[str, float]]]:
    """Our numbers for a paper table from results records: per column label, the summary of the records whose
    config matches the column (task, split, cost, perception; other fields such as the seed are pooled), the
    experiment's t-tests (only between columns that have results), the episode count per column, and the
    `plan_outcomes` per column."""
    summaries: dict[str, dict[str, Estimate]] = {}
    samples = {}
    counts = {}
    outcomes = {}
    for column in experiment.columns:
        column_episodes = matching(episodes, column.selector())
        column_steps = matching(steps, column.selector())
        counts[column.label] = len(column_episodes)
        samples[column.label] = metric_samples(column_episodes, column_steps)
        summaries[column.label] = summarize(samples[column.label])
        outcomes[column.label] = plan_outcomes(column_steps)
    pairs = [(t, b) for t, b in experiment.pairs if counts[t] > 0 and counts[b] > 0]
    return summaries, compare(samples, pairs, experiment.tested_metrics), counts, outcomes


def write_experiment_report(
    out_dir: str | Path, experiment: Experiment, episodes: Sequence[Mapping], steps: Sequence[Mapping]
) -> dict[str, Path]:
    """Write `<table id>.md/.csv/.png/.json` (ours beside the paper, t-tests) for one experiment."""
    summaries, comparisons, counts, outcomes = experiment_summaries(experiment, episodes, steps)
    table = experiment.table
    notes = [
        "Columns: "
        + "; ".join(
            f"{c.label} = task {c.task}, split {c.split}, cost {c.cost}, perception {c.perception}"
            for c in experiment.columns
        )
        + ".",
    ]
    paths = write_report(
        out_dir,
        summaries,
        name=table.id,
        title=table.title,
        paper=table,
        comparisons=comparisons,
        notes=notes,
        episodes=counts,
        outcomes=outcomes,
    )
    data = {
        "table": table.id,
        "title": table.title,
        "episodes": counts,
        "ours": {label: {m: e.to_dict() for m, e in s.items()} for label, s in summaries.items()},
        "paper": {m: dict(zip(table.columns, values, strict=True)) for m, values in table.rows.items()},
        "tests": [c.to_dict() for c in comparisons],
        "plan_outcomes": outcomes,
    }
    paths["json"] = Path(out_dir) / f"{table.id}.json"
    paths["json"].write_text(json.dumps(data, indent=1), encoding="utf-8")
    return paths


def column_results_path(results_dir: str | Path, column: Column) -> Path:
    """Where the runner writes one column's JSONL: one file per configuration, shared by every table that
    uses it (the packing ablation's "Percep (test-1)" is the packing cost table's "Step")."""
    name = f"{column.task}_{column.split}_{column.cost}_{column.perception}".replace("+", "-")
    return Path(results_dir) / f"{name}.jsonl"


def reproduce(
    table_ids: Sequence[str],
    out_dir: str | Path,
    *,
    runner: Callable[..., object] | None = None,
    episodes: int = 0,
    seed: int = 0,
    results: str | Path | None = None,
) -> dict[str, dict[str, Path]]:
    """Write ours-beside-the-paper reports for the given tables.

    With a runner (`gpp.evaluation.episodes.run_episodes`), first run `episodes` episodes of every column not
    yet done, calling `runner(task=, split=, cost=, perception=, episodes=, seed=, results_path=)`; results go
    to `out_dir/results/` (resumable). Then read the results (from `results` if given, a file or a folder of
    *.jsonl, else `out_dir/results/`) and write `out_dir/<table id>.{md,csv,png,json}`.
    """
    out = Path(out_dir)
    experiments = [EXPERIMENTS[table_id] for table_id in table_ids]
    if runner is not None:
        done: set[Path] = set()
        for experiment in experiments:
            for column in experiment.columns:
                path = column_results_path(out / "results", column)
                if path in done:
                    continue
                done.add(path)
                path.parent.mkdir(parents=True, exist_ok=True)
                runner(
                    task=column.task,
                    split=column.split,
                    cost=column.cost,
                    perception=column.perception,
                    episodes=episodes,
                    seed=seed,
                    results_path=path,
                )
    episode_records, step_records = load_results(results if results is not None else out / "results")
    return {e.table_id: write_experiment_report(out, e, episode_records, step_records) for e in experiments}
