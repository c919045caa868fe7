"""One tiny end-to-end episode of packing, bottles and blocks (ground-truth perception, step cost, two
cycles, no motion planning). Slow on a CPU (compilations of the robot kernels): run with `-m slow`."""

from __future__ import annotations

import pytest

from gpp.evaluation import episodes as ep
from gpp.evaluation.results import ResultsLog

TINY = dict(
    iterations=2,
    grasps_per_iteration=50,
    temporary_places_per_iteration=1,
    motion_planning=False,
    max_cycles=2,
)
JUDGE_FIELDS = {
    "packing": ("packing_height_m", "n_in_box", "in_box"),
    "bottles": ("n_placed_correctly", "bottle_placed"),
    "blocks": ("n_in_row", "order_correct", "longest_end_up"),
}


@pytest.mark.slow
@pytest.mark.parametrize("task", ["packing", "bottles", "blocks"])
def test_one_tiny_episode_per_task(task, tmp_path):
    path = tmp_path / f"{task}.jsonl"
    (episode,) = ep.run_episodes(task, "test1", "step", "gt", episodes=1, seed=0, results_path=path, **TINY)
    steps = ResultsLog(path).steps()
    assert 1 <= episode["n_cycles"] <= 2
    assert len(steps) <= episode["n_cycles"]
    for field in JUDGE_FIELDS[task]:
        assert field in episode
    assert episode["n_placed"] == sum(bool(s["place_executed"]) for s in steps)
    for step in steps:
        assert step["n_objects_perceived"] >= 1
        if step["place_executed"]:
            assert step["plan_found"] and all(step["grasp_success"])
        if step["plan_found"] and task == "packing":
            # w4 = 1: the goal's packing height [cm] enters the plan's cost.
            assert step["cost_terms"]["goal"] > 0
            assert step["cost"] == pytest.approx(step["plan_length"] + step["cost_terms"]["goal"])
    if task == "packing":
        assert 0.0 <= episode["packing_height_m"] <= 0.3
        assert episode["n_in_box"] == sum(episode["in_box"])
    if task == "bottles":
        assert len(episode["bottle_placed"]) == 2
