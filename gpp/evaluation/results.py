"""Episode results as JSON lines: one record per perception-action step and one per finished episode, each
appended (flush + fsync) as soon as it is known, so that a killed run loses at most the episode in progress.

Every record names its configuration (a JSON dict; `config_key` is its canonical string) and episode index.
An episode counts as done once its episode record is in the file; the step records of an attempt that never
finished (killed) are ignored, because each attempt tags its records with its own attempt id. A truncated last
line (a kill during a write) is dropped with a warning, and cut off before anything new is appended; any other
malformed line is an error naming the file and line.
"""

from __future__ import annotations

import json
import math
import os
import uuid
import warnings
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gpp.errors import GppError

STEP_FIELDS = (
    "plan_found",  # bool: the regrasp planner returned a plan
    "plan_length",  # int | None: picks + places of the plan
    "planning_time_s",  # float: regrasp planning wall time [s]
    "place_executed",  # bool: the plan was executed with no grasp failure (the object reached its goal)
    "grasp_success",  # list[bool]: per attempted grasp (one object in the hand, arm free, antipodal)
    "grasp_antipodal",  # list[bool]: per grasp checked for antipodality on the ground truth
    "temp_place_stable_geometric",  # list[bool]: per temporary place, geometric judge
    "temp_place_stable_physics",  # list[bool]: per temporary place, physics judge
)
EPISODE_FIELDS = (
    "n_placed",  # int: objects placed at a goal by executed plans during the episode
    "task_success",  # bool | None: the task judge's verdict on the settled ground truth
)


def config_key(config: Mapping[str, Any]) -> str:
    """Canonical string of a configuration dict (sorted keys, no spaces): the key results are grouped by."""
    return json.dumps(to_json(config), sort_keys=True, separators=(",", ":"))


def to_json(value: Any) -> Any:
    """JSON-ready copy: NumPy scalars and arrays to Python, tuples to lists, non-finite floats to None."""
    if isinstance(value, Mapping):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_json(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot store a {type(value).__name__} in a results file")


def step_record(config: Mapping[str, Any], episode: int, step: int, **fields: Any) -> dict[str, Any]:
    """A per-step record; `fields` must hold every name in STEP_FIELDS and may add more (JSON-ready)."""
    missing = [name for name in STEP_FIELDS if name not in fields]
    if missing:
        raise ValueError(f"step record misses fields: {', '.join(missing)}")
    return {
        "kind": "step",
        "config": to_json(config),
        "episode": int(episode),
        "step": int(step),
        **to_json(fields),
    }


def episode_record(config: Mapping[str, Any], episode: int, **fields: Any) -> dict[str, Any]:
    """A per-episode record; `fields` must hold every name in EPISODE_FIELDS and may add more (JSON-ready)."""
    missing = [name for name in EPISODE_FIELDS if name not in fields]
    if missing:
        raise ValueError(f"episode record misses fields: {', '.join(missing)}")
    return {"kind": "episode", "config": to_json(config), "episode": int(episode), **to_json(fields)}


def _check_record(record: Any, where: str) -> dict[str, Any]:
    if not isinstance(record, dict):
        raise GppError(f"{where}: a record must be a JSON object, got {type(record).__name__}")
    kind = record.get("kind")
    if kind not in ("step", "episode"):
        raise GppError(f"{where}: record kind must be 'step' or 'episode', got {kind!r}")
    required = ("config", "episode", "attempt") + (
        STEP_FIELDS + ("step",) if kind == "step" else EPISODE_FIELDS
    )
    missing = [name for name in required if name not in record]
    if missing:
        raise GppError(f"{where}: {kind} record misses fields: {', '.join(missing)}")
    if not isinstance(record["config"], dict) or not isinstance(record["episode"], int):
        raise GppError(f"{where}: 'config' must be an object and 'episode' an integer")
    return record


def read_records(path: str | Path) -> tuple[list[dict[str, Any]], int]:
    """All records of a results file, and the byte length of its well-formed part.

    A last line without its newline that does not parse is a truncated write: it is dropped with a warning
    (the returned length excludes it). Any other line that is not a valid record raises GppError.
    """
    path = Path(path)
    if not path.exists():
        return [], 0
    data = path.read_bytes()
    records: list[dict[str, Any]] = []
    offset = 0
    lines = data.split(b"\n")
    for number, line in enumerate(lines, start=1):
        is_last = number == len(lines)
        end = offset + len(line) + (0 if is_last else 1)
        if not line.strip():
            offset = end
            continue
        try:
            record = json.loads(line)
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            if is_last:
                warnings.warn(
                    f"{path}: dropping a truncated last line ({len(line)} bytes) from an interrupted write",
                    RuntimeWarning,
                    stacklevel=2,
                )
                return records, offset
            raise GppError(
                f"{path}:{number}: not a JSON line ({error.msg}); the results file is corrupt"
            ) from None
        records.append(_check_record(record, f"{path}:{number}"))
        offset = end
    return records, offset


def complete_records(records: Iterable[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(episodes, steps) of finished attempts only: the first episode record of each (config, episode), and
    the step records of that same attempt, in file order."""
    records = list(records)
    episodes: dict[tuple[str, int], dict[str, Any]] = {}
    for record in records:
        if record["kind"] == "episode":
            key = (config_key(record["config"]), record["episode"])
            if key in episodes:
                warnings.warn(
                    f"episode {key[1]} of {key[0]} is recorded twice; keeping the first", stacklevel=2
                )
                continue
            episodes[key] = record
    attempts = {key: record["attempt"] for key, record in episodes.items()}
    steps = [
        record
        for record in records
        if record["kind"] == "step"
        and attempts.get((config_key(record["config"]), record["episode"])) == record["attempt"]
    ]
    return list(episodes.values()), steps


class ResultsLog:
    """An append-only results file with resumption.

    log = ResultsLog(path); if not log.is_done(config, i): attempt = log.new_attempt(); log.append_step(...);
    ...; log.append_episode(...). `episodes()` and `steps()` return finished attempts only.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._records, self._valid_bytes = read_records(self.path)
        self._repaired = False
        self._done: dict[str, set[int]] = {}  # config key -> finished episodes (an index: resumption is O(1))
        for record in self._records:
            self._index(record)

    def _index(self, record: dict[str, Any]) -> None:
        if record["kind"] == "episode":
            self._done.setdefault(config_key(record["config"]), set()).add(record["episode"])

    def _repair_tail(self) -> None:
        """Cut a truncated last line off and make the file end with a newline, before the first append."""
        if self._repaired:
            return
        self._repaired = True
        if not self.path.exists():
            self.path.parent.mkdir(parents=True, exist_ok=True)
            return
        size = self.path.stat().st_size
        with open(self.path, "r+b") as handle:
            if size > self._valid_bytes:
                handle.truncate(self._valid_bytes)
            handle.seek(0, os.SEEK_END)
            if handle.tell() > 0:
                handle.seek(-1, os.SEEK_END)
                if handle.read(1) != b"\n":
                    handle.write(b"\n")
            handle.flush()
            os.fsync(handle.fileno())

    def _append(self, record: dict[str, Any]) -> None:
        self._repair_tail()
        line = json.dumps(record, sort_keys=True, allow_nan=False) + "\n"
        with open(self.path, "a", encoding="utf-8") as handle:
            handle.write(line)
            handle.flush()
            os.fsync(handle.fileno())
        self._records.append(record)
        self._index(record)

    @staticmethod
    def new_attempt() -> str:
        """A fresh attempt id: tag every record of one run of one episode with it."""
        return uuid.uuid4().hex

    def append_step(self, record: dict[str, Any], attempt: str) -> None:
        """Append a step record (from `step_record`) of the given attempt."""
        self._append(_check_record({**record, "attempt": attempt}, "step record"))

    def append_episode(self, record: dict[str, Any], attempt: str) -> None:
        """Append the episode record (from `episode_record`) that finishes the given attempt."""
        self._append(_check_record({**record, "attempt": attempt}, "episode record"))

    def merge(self, other: str | Path) -> int:
        """Append the finished attempts of another results file (e.g. a shard written by another process or
        machine) whose (configuration, episode) is not finished here; returns how many episodes were added.
        Records keep their attempt ids; a malformed file raises GppError before anything is appended."""
        episodes, steps = complete_records(read_records(other)[0])
        new = [r for r in episodes if not self.is_done(r["config"], r["episode"])]
        wanted = {(config_key(r["config"]), r["episode"], r["attempt"]) for r in new}
        for record in steps:
            if (config_key(record["config"]), record["episode"], record["attempt"]) in wanted:
                self._append(record)
        for record in new:
            self._append(record)
        return len(new)

    def done_episodes(self, config: Mapping[str, Any]) -> set[int]:
        """Indices of the episodes of `config` that are finished in the file."""
        return set(self._done.get(config_key(config), set()))

    def is_done(self, config: Mapping[str, Any], episode: int) -> bool:
        """Whether episode `episode` of `config` is finished in the file (skip it when resuming)."""
        return episode in self._done.get(config_key(config), ())

    def episodes(self, config: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
        """Episode records of finished attempts (of one config, or all)."""
        return _select(complete_records(self._records)[0], config)

    def steps(self, config: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
        """Step records of finished attempts (of one config, or all)."""
        return _select(complete_records(self._records)[1], config)

    def configs(self) -> list[dict[str, Any]]:
        """The distinct configurations with at least one finished episode, in order of first appearance."""
        seen: dict[str, dict[str, Any]] = {}
        for record in complete_records(self._records)[0]:
            seen.setdefault(config_key(record["config"]), record["config"])
        return list(seen.values())


def _select(records: list[dict[str, Any]], config: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    if config is None:
        return records
    key = config_key(config)
    return [r for r in records if config_key(r["config"]) == key]


def results_files(path: str | Path) -> Iterator[Path]:
    """The results files under `path`: the file itself, or every *.jsonl below a folder (sorted)."""
    path = Path(path)
    if path.is_file():
        yield path
    elif path.is_dir():
        yield from sorted(path.rglob("*.jsonl"))
    else:
        raise GppError(f"no results file or folder at {path}")


def load_results(path: str | Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(episodes, steps) of finished attempts from a results file or every *.jsonl under a folder."""
    episodes: list[dict[str, Any]] = []
    steps: list[dict[str, Any]] = []
    files = list(results_files(path))
    if not files:
        raise GppError(f"no *.jsonl results files under {path}")
    for file in files:
        file_episodes, file_steps = complete_records(read_records(file)[0])
        episodes += file_episodes
        steps += file_steps
    return episodes, steps


def matching(records: Iterable[dict[str, Any]], selector: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Records whose config holds every key/value of `selector` (e.g. {"task": "canonical", "cost": "sp"})."""
    wanted = to_json(selector)
    return [r for r in records if all(r["config"].get(k) == v for k, v in wanted.items())]
