"""Synthetic episode/step records for the evaluation tests (seeded, no simulation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gpp.evaluation.results import ResultsLog, episode_record, step_record


def write_fake_episodes(
    path: Path, config: dict, episodes: range, success_rate: float, seed: int = 0, steps_per_episode: int = 1
) -> ResultsLog:
    """Append episodes whose grasps succeed with `success_rate` (plans always found, length 2 or 4)."""
    log = ResultsLog(path)
    for episode in episodes:
        rng = np.random.default_rng([seed, episode])
        attempt = log.new_attempt()
        placed = 0
        for step in range(steps_per_episode):
            ok = bool(rng.random() < success_rate)
            length = int(rng.choice([2, 4]))
            temp = [bool(rng.random() < 0.8)] if length == 4 else []
            record = step_record(
                config,
                episode,
                step,
                plan_found=True,
                plan_length=length,
                planning_time_s=float(rng.uniform(0.5, 1.5)),
                place_executed=ok,
                grasp_success=[ok],
                grasp_antipodal=[ok],
                temp_place_stable_geometric=temp,
                temp_place_stable_physics=temp,
                failure=None
                if ok
                else ("grasp 1: hand collision" if episode % 2 else "grasp 2: not antipodal"),
            )
            log.append_step(record, attempt)
            placed += ok
        log.append_episode(
            episode_record(
                config,
                episode,
                n_placed=placed,
                task_success=placed == steps_per_episode,
                packing_height_m=0.1,
                episode_time_s=2.0,
            ),
            attempt,
        )
    return log
