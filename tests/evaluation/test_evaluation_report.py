"""Paper tables as data, the report writers, and eval/reproduce.py --from-results."""

import csv
import json
from pathlib import Path

import pytest
from _eval_scripts import load_eval_script
from _fake_results import write_fake_episodes

from gpp.errors import GppError
from gpp.evaluation.metrics import compare, metric_samples, summarize
from gpp.evaluation.paper_tables import EXPERIMENTS, PAPER_TABLES, PERCEPTION_MODES, resolve_tables
from gpp.evaluation.report import column_results_path, comparison_markdown, reproduce, write_report
from gpp.evaluation.results import load_results


def test_paper_tables_and_experiments_agree() -> None:
    assert PAPER_TABLES["canonical_costs_test1"].value("SP", "place_execution_success") == (0.913, 0.006)
    assert PAPER_TABLES["packing_ablation_test1"].value("GT seg, no comp", "packing_height_5_cm") is None
    assert PAPER_TABLES["blocks_ablation"].value("GT seg & comp", "order_correct") == (0.911, None)
    assert set(EXPERIMENTS) == set(PAPER_TABLES)
    for experiment in EXPERIMENTS.values():
        labels = [c.label for c in experiment.columns]
        assert labels == list(experiment.table.columns)
        assert all(c.perception in PERCEPTION_MODES for c in experiment.columns)
        assert all(t in labels and b in labels for t, b in experiment.pairs)
    with pytest.raises(GppError, match="unknown column"):
        PAPER_TABLES["canonical_costs_test1"].value("XYZ", "plan_length")


def test_resolve_tables() -> None:
    assert resolve_tables("3") == ["canonical_costs_test1", "canonical_costs_test2"]
    assert resolve_tables("bottles,3,canonical_costs_test1") == [
        "bottles_ablation",
        "bottles_costs",
        "canonical_costs_test1",
        "canonical_costs_test2",
    ]
    assert len(resolve_tables("all")) == len(PAPER_TABLES)
    with pytest.raises(GppError, match="unknown table '7'.*blocks"):
        resolve_tables("7")


def _summaries(tmp_path: Path) -> dict:
    config = {"task": "canonical", "split": "test1", "perception": "full", "seed": 0}
    write_fake_episodes(tmp_path / "r.jsonl", {**config, "cost": "sp"}, range(40), 0.9)
    write_fake_episodes(tmp_path / "r.jsonl", {**config, "cost": "step"}, range(40), 0.6)
    episodes, steps = load_results(tmp_path / "r.jsonl")
    samples = {
        label: metric_samples(
            [e for e in episodes if e["config"]["cost"] == cost],
            [s for s in steps if s["config"]["cost"] == cost],
        )
        for label, cost in (("SP", "sp"), ("Step", "step"))
    }
    return samples


def test_write_report_files(tmp_path: Path) -> None:
    samples = _summaries(tmp_path)
    summaries = {label: summarize(s) for label, s in samples.items()}
    paper = PAPER_TABLES["canonical_costs_test1"]
    tests = compare(samples, [("SP", "Step")])
    paths = write_report(
        tmp_path / "out", summaries, name="canon", title="Canonical", paper=paper, comparisons=tests
    )
    text = paths["markdown"].read_text()
    sp = summaries["SP"]["place_execution_success"]
    assert f"{sp.mean:.3f} ± {sp.se:.3f}" in text
    assert "0.913 ± 0.006" in text and "0.777 ± 0.009" in text  # the paper's SP and Step
    assert "SP > Step" in text
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(paths["csv"].open()))
    row = next(r for r in rows if r["configuration"] == "SP" and r["metric"] == "place_execution_success")
    assert float(row["mean"]) == pytest.approx(sp.mean) and float(row["paper_mean"]) == 0.913
    side_by_side = comparison_markdown(summaries, paper)
    assert "| SP (ours) | SP (paper) |" in side_by_side
    assert "No cost (ours)" in side_by_side and "| - | 0.727 ± 0.010 |" in side_by_side


def _load_reproduce():
    return load_eval_script("reproduce")


def test_reproduce_from_results(tmp_path: Path, capsys) -> None:
    results = tmp_path / "results"
    for column in EXPERIMENTS["canonical_costs_test1"].columns:
        rate = 0.9 if column.cost == "sp" else 0.6
        write_fake_episodes(
            column_results_path(results, column), {**column.selector(), "seed": 0}, range(30), rate
        )
    script = _load_reproduce()
    code = script.main(
        script.Args(table="canonical_costs_test1", out=tmp_path / "tables", from_results=results)
    )
    assert code == 0
    data = json.loads((tmp_path / "tables" / "canonical_costs_test1.json").read_text())
    assert data["episodes"]["SP"] == 30
    assert data["ours"]["SP"]["place_execution_success"]["n"] == 30
    assert data["paper"]["place_execution_success"]["SP"] == [0.913, 0.006]
    assert any(t["treatment"] == "SP" and t["baseline"] == "Step" for t in data["tests"])
    assert "SP (ours)" in capsys.readouterr().out
    for suffix in ("md", "csv", "png"):
        assert (tmp_path / "tables" / f"canonical_costs_test1.{suffix}").exists()
    # why the plans failed: every found plan is counted once, the plan's grasp position dropped
    outcomes = data["plan_outcomes"]["SP"]
    assert set(outcomes) <= {"executed", "hand collision", "not antipodal"}
    assert sum(outcomes.values()) == pytest.approx(1.0)
    assert outcomes["executed"] == pytest.approx(data["ours"]["SP"]["place_execution_success"]["mean"])
    markdown = (tmp_path / "tables" / "canonical_costs_test1.md").read_text()
    assert "Why the plans found did not execute" in markdown and "| hand collision |" in markdown


def test_reproduce_without_runner_says_so(tmp_path: Path, capsys, monkeypatch) -> None:
    script = _load_reproduce()
    monkeypatch.setattr(script, "_runner", lambda: None)
    assert script.main(script.Args(table="3", out=tmp_path)) == 2
    assert "episode runner is not installed" in capsys.readouterr().err
    assert script.main(script.Args(table="nope", out=tmp_path, from_results=tmp_path)) == 1
    assert "unknown table" in capsys.readouterr().err


def test_reproduce_runs_each_configuration_once(tmp_path: Path) -> None:
    calls = []

    def runner(*, task, split, cost, perception, episodes, seed, results_path):
        calls.append((task, split, cost, perception))
        config = {"task": task, "split": split, "cost": cost, "perception": perception, "seed": seed}
        write_fake_episodes(results_path, config, range(episodes), 0.8)

    # The ablation's "Percep (test-1)" and the cost table's "Step" are the same configuration.
    paths = reproduce(["packing_ablation_test1", "packing_costs_test1"], tmp_path, runner=runner, episodes=3)
    assert len(calls) == len(set(calls)) == 6 + 7 - 1
    assert set(paths) == {"packing_ablation_test1", "packing_costs_test1"}
    data = json.loads(paths["packing_costs_test1"]["json"].read_text())
    assert data["episodes"]["Step"] == 3
