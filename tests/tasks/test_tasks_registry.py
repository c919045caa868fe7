"""The task registry and the DESIGN.md numbers in each default config."""

import pytest

from gpp.errors import GppError
from gpp.tasks import get_task, task_names


def test_registry_names_and_scene_layouts() -> None:
    assert task_names() == ["canonical", "packing", "bottles", "blocks"]
    for name in task_names():
        task = get_task(name)
        config = task.default_config()
        assert task.name == config.name == config.scene == name
        assert set(config.to_dict()) >= {
            "segmentation_slots",
            "beta",
            "cone_half_angle_deg",
            "planner_iterations",
        }


def test_unknown_task_lists_valid_names() -> None:
    with pytest.raises(GppError, match="unknown task 'pack'.*blocks, bottles, canonical, packing"):
        get_task("pack")


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        (
            "canonical",
            dict(
                n_objects=5,
                segmentation_slots=6,
                segmentation_threshold=0.60,
                beta=0.006,
                cone_half_angle_deg=12.0,
                planner_iterations=20,
                grasps_per_iteration=500,
                temporary_places_per_iteration=3,
                mc_segmentation_threshold=0.75,
                max_cycles=1,
            ),
        ),
        (
            "packing",
            dict(
                n_objects=6,
                segmentation_slots=6,
                segmentation_threshold=0.60,
                beta=0.006,
                cone_half_angle_deg=12.0,
                planner_iterations=20,
                grasps_per_iteration=500,
                temporary_places_per_iteration=3,
                mc_segmentation_threshold=0.80,
            ),
        ),
        (
            "bottles",
            dict(
                n_objects=2,
                segmentation_slots=4,
                segmentation_threshold=0.75,
                beta=0.007,
                cone_half_angle_deg=12.0,
                planner_iterations=30,
                grasps_per_iteration=100,
                temporary_places_per_iteration=1,
                mc_segmentation_threshold=0.85,
                yaw_goals=30,
            ),
        ),
        (
            "blocks",
            dict(
                n_objects=5,
                segmentation_threshold=0.80,
                beta=0.005,
                cone_half_angle_deg=5.0,
                planner_iterations=30,
                grasps_per_iteration=100,
                temporary_places_per_iteration=1,
            ),
        ),
    ],
)
def test_default_configs_match_design(name: str, expected: dict) -> None:
    config = get_task(name).default_config()
    for field, value in expected.items():
        assert getattr(config, field) == value, field
