"""JSONL results: append, resume (skip finished episodes), truncated last line, malformed files."""

import json
import warnings

import numpy as np
import pytest
from _fake_results import write_fake_episodes

from gpp.errors import GppError
from gpp.evaluation.results import (
    ResultsLog,
    config_key,
    episode_record,
    load_results,
    matching,
    read_records,
    step_record,
    to_json,
)

CONFIG = {"task": "canonical", "split": "test1", "cost": "sp", "perception": "full", "seed": 0}


def _step(episode: int, step: int = 0, ok: bool = True) -> dict:
    return step_record(
        CONFIG,
        episode,
        step,
        plan_found=True,
        plan_length=2,
        planning_time_s=1.0,
        place_executed=ok,
        grasp_success=[ok],
        grasp_antipodal=[ok],
        temp_place_stable_geometric=[],
        temp_place_stable_physics=[],
    )


def test_config_key_is_canonical_and_json_is_plain() -> None:
    assert config_key({"b": 1, "a": (1, 2)}) == config_key({"a": [1, 2], "b": 1}) == '{"a":[1,2],"b":1}'
    value = to_json(
        {"x": np.float32(0.5), "n": np.int64(3), "ok": np.bool_(True), "v": np.arange(2), "bad": np.nan}
    )
    assert value == {"x": 0.5, "n": 3, "ok": True, "v": [0, 1], "bad": None}
    with pytest.raises(TypeError):
        to_json({"x": object()})
    with pytest.raises(ValueError, match="plan_found"):
        step_record(CONFIG, 0, 0)


def test_append_and_resume(tmp_path) -> None:
    path = tmp_path / "results.jsonl"
    writer = write_fake_episodes(path, CONFIG, range(3), 0.5)
    assert writer.done_episodes(CONFIG) == {0, 1, 2}  # the writer's own index follows its appends
    log = ResultsLog(path)
    assert log.done_episodes(CONFIG) == {0, 1, 2}
    assert log.is_done(CONFIG, 1) and not log.is_done(CONFIG, 3)
    assert not log.is_done({**CONFIG, "cost": "step"}, 0)
    assert len(log.episodes(CONFIG)) == 3 and len(log.steps(CONFIG)) == 3
    assert log.configs() == [CONFIG]
    # Every line is one JSON object with its attempt id.
    lines = path.read_text().splitlines()
    assert len(lines) == 6 and all("attempt" in json.loads(line) for line in lines)


def test_killed_attempt_is_ignored_and_rerun(tmp_path) -> None:
    path = tmp_path / "results.jsonl"
    write_fake_episodes(path, CONFIG, range(2), 1.0)
    log = ResultsLog(path)
    dead = log.new_attempt()
    log.append_step(_step(2, ok=False), dead)  # killed before its episode record
    log = ResultsLog(path)
    assert log.done_episodes(CONFIG) == {0, 1}
    assert [s["episode"] for s in log.steps(CONFIG)] == [0, 1]
    attempt = log.new_attempt()
    log.append_step(_step(2, ok=True), attempt)
    log.append_episode(episode_record(CONFIG, 2, n_placed=1, task_success=True), attempt)
    steps = ResultsLog(path).steps(CONFIG)
    assert [(s["episode"], s["place_executed"]) for s in steps] == [(0, True), (1, True), (2, True)]


def test_truncated_last_line_dropped_with_warning_and_repaired(tmp_path) -> None:
    path = tmp_path / "results.jsonl"
    write_fake_episodes(path, CONFIG, range(2), 1.0)
    complete = path.read_bytes()
    path.write_bytes(complete + b'{"kind": "step", "config": {"task": "cano')  # a kill mid-write
    with pytest.warns(RuntimeWarning, match="truncated last line"):
        log = ResultsLog(path)
    assert log.done_episodes(CONFIG) == {0, 1}
    with pytest.warns(RuntimeWarning, match="truncated last line"):
        write_fake_episodes(path, CONFIG, range(2, 3), 1.0)  # appending cuts the fragment off first
    assert path.read_bytes().startswith(complete)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ResultsLog(path).done_episodes(CONFIG) == {0, 1, 2}


def test_missing_final_newline_is_kept(tmp_path) -> None:
    path = tmp_path / "results.jsonl"
    write_fake_episodes(path, CONFIG, range(1), 1.0)
    path.write_bytes(path.read_bytes().rstrip(b"\n"))
    write_fake_episodes(path, CONFIG, range(1, 2), 1.0)
    assert ResultsLog(path).done_episodes(CONFIG) == {0, 1}


def test_malformed_files_are_clear_errors(tmp_path) -> None:
    path = tmp_path / "results.jsonl"
    write_fake_episodes(path, CONFIG, range(2), 1.0)
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], "not json", *lines[1:]]) + "\n")
    with pytest.raises(GppError, match=r"results.jsonl:2: not a JSON line"):
        ResultsLog(path)
    path.write_text(json.dumps({"kind": "step", "config": CONFIG, "episode": 0}) + "\n")
    with pytest.raises(GppError, match="misses fields"):
        read_records(path)
    path.write_text(json.dumps([1, 2]) + "\n")
    with pytest.raises(GppError, match="JSON object"):
        read_records(path)
    with pytest.raises(GppError, match="no results file"):
        load_results(tmp_path / "nowhere")


def test_load_folder_and_match(tmp_path) -> None:
    write_fake_episodes(tmp_path / "a.jsonl", CONFIG, range(3), 1.0)
    other = {**CONFIG, "cost": "step"}
    write_fake_episodes(tmp_path / "sub" / "b.jsonl", other, range(2), 0.0)
    episodes, steps = load_results(tmp_path)
    assert len(episodes) == 5 and len(steps) == 5
    assert len(matching(episodes, {"cost": "step"})) == 2
    assert len(matching(steps, {"task": "canonical", "cost": "sp"})) == 3


def _fake_run(path, episodes: int, kill_at: int | None = None) -> None:
    """A seeded stand-in for the episode runner: 2 steps per episode; raises mid-episode `kill_at`."""
    log = ResultsLog(path)
    for episode in range(episodes):
        if log.is_done(CONFIG, episode):
            continue
        rng = np.random.default_rng([7, episode])
        attempt = log.new_attempt()
        placed = 0
        for step in range(2):
            ok = bool(rng.random() < 0.7)
            placed += ok
            log.append_step(_step(episode, step, ok), attempt)
            if episode == kill_at and step == 0:
                raise KeyboardInterrupt  # killed between two records
        log.append_episode(
            episode_record(CONFIG, episode, n_placed=placed, task_success=placed == 2), attempt
        )


def _content(path) -> list[dict]:
    log = ResultsLog(path)
    records = sorted(log.steps(CONFIG) + log.episodes(CONFIG), key=lambda r: (r["episode"], r["kind"]))
    return [{k: v for k, v in r.items() if k != "attempt"} for r in records]


def test_killed_run_resumes_to_the_uninterrupted_result(tmp_path) -> None:
    _fake_run(tmp_path / "straight.jsonl", 6)
    with pytest.raises(KeyboardInterrupt):
        _fake_run(tmp_path / "killed.jsonl", 6, kill_at=3)
    with open(tmp_path / "killed.jsonl", "ab") as handle:
        handle.write(b'{"kind": "episode", "conf')  # and a torn write on top
    with pytest.warns(RuntimeWarning, match="truncated"):
        assert len(ResultsLog(tmp_path / "killed.jsonl").episodes(CONFIG)) == 3
    with pytest.warns(RuntimeWarning, match="truncated"):
        _fake_run(tmp_path / "killed.jsonl", 6)
    assert _content(tmp_path / "killed.jsonl") == _content(tmp_path / "straight.jsonl")
