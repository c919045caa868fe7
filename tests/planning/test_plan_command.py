"""`gpp plan`: input errors, "no plan" results as JSON with exit code 0, and (slow) real regrasp plans."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from gpp.commands.plan import Args, parse_pose, run
from gpp.errors import GppError


@pytest.fixture(scope="module")
def flat_box(tmp_path_factory) -> Path:
    # 0.06 x 0.10 x 0.03 m: too wide across y for the 0.085 m gripper, so lying flat every grasp closes
    # across the x faces; standing on an x face it needs a grasp across z: a regrasp on a y face.
    path = tmp_path_factory.mktemp("mesh") / "flat_box.obj"
    trimesh.creation.box((0.06, 0.10, 0.03)).export(path)
    return path


def test_parse_pose_accepts_spaces_and_commas_and_rejects_garbage():
    pose = parse_pose("0.4, 0 -0.08 1 0 0 0", "start")
    np.testing.assert_allclose(pose, np.array([[1, 0, 0, 0.4], [0, 1, 0, 0], [0, 0, 1, -0.08], [0, 0, 0, 1]]))
    with pytest.raises(GppError, match="--start"):
        parse_pose("0.4 0 -0.08 1 0 0", "start")
    with pytest.raises(GppError, match="--goal"):
        parse_pose("a b c d e f g", "goal")
    with pytest.raises(GppError, match="--goal"):
        parse_pose("0 0 0 0 0 0 0", "goal")  # zero quaternion


def test_missing_mesh_and_unknown_cost_are_user_errors(tmp_path, flat_box):
    with pytest.raises(GppError, match="does not exist"):
        run(Args(mesh=tmp_path / "nope.obj", start="0.4 0 -0.08 1 0 0 0", goal="-0.39 0 -0.08 1 0 0 0"))
    with pytest.raises(GppError, match="valid costs"):
        run(Args(mesh=flat_box, start="0.4 0 -0.08 1 0 0 0", goal="-0.39 0 -0.08 1 0 0 0", cost="cheap"))


def test_start_in_the_table_is_no_plan_with_exit_code_zero(tmp_path, flat_box):
    out = tmp_path / "plan.json"
    code = run(
        Args(mesh=flat_box, start="0.4 0 -0.15 1 0 0 0", goal="-0.39 0 -0.08 1 0 0 0", out=out, png=True)
    )
    assert code == 0
    record = json.loads(out.read_text())
    assert record["found"] is False and record["steps"] == [] and record["cost"] is None
    assert "start" in record["reason"] and "table" in record["reason"]
    assert out.with_suffix(".png").stat().st_size > 0


@pytest.mark.slow
def test_unreachable_goal_is_no_plan(tmp_path, flat_box):
    out = tmp_path / "plan.json"
    args = Args(
        mesh=flat_box, start="0.4 0 -0.08 1 0 0 0", goal="2.0 0 -0.08 1 0 0 0", out=out,
        iterations=2, grasps=100, motion=False, points=1024,
    )  # fmt: skip
    assert run(args) == 0
    record = json.loads(out.read_text())
    assert record["found"] is False and "goal" in record["reason"]
    assert record["diagnostics"]["iterations"] == [2]


@pytest.mark.slow
def test_standing_the_flat_box_on_an_end_needs_a_regrasp(tmp_path, flat_box):
    out = tmp_path / "plan.json"
    # goal: rotated -90 deg about y, so the box's -x face is down; its lowest point on the table
    goal = "-0.39 0 -0.05 0.70710678 0 -0.70710678 0"
    args = Args(
        mesh=flat_box, start="0.40 0.0 -0.08 1 0 0 0", goal=goal, out=out, png=True,
        iterations=8, grasps=200, places=3, motion=False, points=1024, seed=0,
    )  # fmt: skip
    assert run(args) == 0
    record = json.loads(out.read_text())
    assert record["found"], record.get("reason")
    assert [s["kind"] for s in record["steps"]] == ["grasp", "place", "grasp", "place"]
    assert [s["placement"] for s in record["steps"]] == ["start", "temporary", "temporary", "goal"]
    assert record["cost"] == pytest.approx(4.0)
    temporary = np.array(record["steps"][1]["object_pose"])
    assert abs(temporary[2, 1]) > 0.99  # the temporary place rests the box on a y face
    assert out.with_suffix(".png").stat().st_size > 0


def test_the_sp_cost_plans_with_the_shipped_success_networks(tmp_path, flat_box):
    """`gpp plan --cost sp` loads the shipped SP networks (a weight set it does not know is a user error
    naming the sets) and prices the plan's grasp with them: a 2-step plan whose grasp term is > 0."""
    with pytest.raises(GppError, match="valid SP weight sets"):
        run(Args(mesh=flat_box, start="0.4 0 -0.08 1 0 0 0", goal="-0.39 0 -0.08 1 0 0 0", cost="sp",
                 sp_weights="wide"))  # fmt: skip
    with pytest.raises(GppError, match="valid SP compute dtypes"):
        run(Args(mesh=flat_box, start="0.4 0 -0.08 1 0 0 0", goal="-0.39 0 -0.08 1 0 0 0", cost="sp",
                 sp_dtype="float16"))  # fmt: skip
    out = tmp_path / "plan.json"
    args = Args(
        mesh=flat_box, start="0.4 0 -0.08 1 0 0 0", goal="-0.39 0.05 -0.08 1 0 0 0", out=out, cost="sp",
        iterations=2, grasps=50, places=1, motion=False, points=1024,
    )  # fmt: skip
    assert run(args) == 0
    record = json.loads(out.read_text())
    assert record["found"], record.get("reason")
    assert record["cost_preset"] == "sp" and len(record["steps"]) == 2
    assert record["cost_terms"]["grasp"] > 0.0
