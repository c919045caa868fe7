"""Algorithm 1 on a fake box world whose feasible grasps are known exactly (see _planning_fakes)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _planning_fakes import (
    box_object,
    make_components,
    make_preset_components,
    on_side_at,
    straight_motion,
    upright_at,
    upside_down_at,
)

from gpp.errors import GppError
from gpp.frames import CANONICAL_GOAL_XY
from gpp.planning.regrasp import MotionResult, PlannerConfig, plan_regrasp

SMALL = PlannerConfig(iterations=4, grasps_per_iteration=40, temporary_places_per_iteration=3)


def test_flip_needs_a_regrasp_on_a_side_face():
    box = box_object()
    goal = (upside_down_at(*CANONICAL_GOAL_XY), 0.0, 0)
    plan = plan_regrasp(
        [box], [goal], np.zeros((0, 3)), make_components(motion=straight_motion), SMALL, key=0
    )
    assert plan.found, plan.reason
    assert plan.n_steps == 4
    assert [s.kind for s in plan.steps] == ["grasp", "place", "grasp", "place"]
    assert [s.placement for s in plan.steps] == ["start", "temporary", "temporary", "goal"]
    assert plan.cost == pytest.approx(4.0)  # step cost only
    assert plan.cost_terms["step"] == pytest.approx(4.0)
    # the temporary place rests the box on a y face: its z axis is horizontal
    assert abs(plan.steps[1].world_from_obj[2, 2]) < 1e-9
    for step in plan.steps:  # every hand pose is the placement composed with a grasp approaching from above
        assert step.world_from_hand[2, 2] >= 0.5
        np.testing.assert_allclose(step.world_from_hand[:3, 3], step.q[:3], atol=1e-6)
    assert plan.steps[0].grasp_index == plan.steps[1].grasp_index != plan.steps[2].grasp_index
    assert plan.steps[3].world_from_obj == pytest.approx(goal[0])
    # a 4-step plan is above the early-stop bound (2 steps): every iteration runs
    assert plan.diagnostics.iterations == (SMALL.iterations,)
    assert plan.diagnostics.grasps_sampled == SMALL.iterations * SMALL.grasps_per_iteration
    assert plan.diagnostics.places_sampled == SMALL.iterations * SMALL.temporary_places_per_iteration
    assert plan.diagnostics.motion_queries == 4


def test_direct_goal_stops_after_the_first_iteration():
    plan = plan_regrasp(
        [box_object()], [(upright_at(*CANONICAL_GOAL_XY), 0.0, 0)], np.zeros((0, 3)), make_components(), SMALL
    )
    assert plan.found and plan.n_steps == 2
    assert plan.diagnostics.iterations == (1,)
    assert plan.cost == pytest.approx(2.0)


def test_unreachable_goal_gives_no_plan_within_the_budget():
    plan = plan_regrasp(
        [box_object()], [(upright_at(3.0, 0.0), 0.0, 0)], np.zeros((0, 3)), make_components(), SMALL
    )
    assert not plan.found
    assert "goal" in plan.reason
    assert plan.diagnostics.iterations == (SMALL.iterations,)
    assert plan.to_json()["found"] is False and "reason" in plan.to_json()


def test_motion_failures_forbid_segments_and_the_search_resumes():
    failed_targets: list[tuple] = []

    def picky_motion(q_from, q_to, obstacles, held):
        # refuse the first three distinct places at the goal, then accept anything
        at_goal = q_to[0] < 0
        key = tuple(np.round(q_to, 6))
        if held is not None and at_goal and len(failed_targets) < 3 and key not in failed_targets:
            failed_targets.append(key)
            return MotionResult(False, np.zeros((0, 6)))
        return MotionResult(True, np.stack([q_from, q_to]))

    goal = (upright_at(*CANONICAL_GOAL_XY), 0.0, 0)
    plan = plan_regrasp([box_object()], [goal], np.zeros((0, 3)), make_components(motion=picky_motion), SMALL)
    assert plan.found
    assert plan.diagnostics.forbidden_segments == 3
    assert tuple(np.round(plan.steps[-1].q, 6)) not in failed_targets
    assert plan.n_steps == 2  # other direct grasps exist
    for step in plan.steps:
        assert step.path.shape == (2, 6)


def test_the_cheapest_object_wins_and_impossible_objects_are_skipped():
    boxes = [box_object(0.35, -0.1, seed=1), box_object(0.40, 0.1, seed=2), box_object(0.45, 0.0, seed=3)]
    goals = [
        (upright_at(3.0, 0.0), 0.0, 0),  # unreachable
        (upright_at(*CANONICAL_GOAL_XY), 5.0, 1),  # reachable, expensive task cost
        (upright_at(-0.3, 0.2), 1.0, 2),  # reachable, cheaper
    ]
    plan = plan_regrasp(boxes, goals, np.zeros((0, 3)), make_components(), SMALL, key=3)
    assert plan.found
    assert plan.object_index == 2 and plan.goal_index == 2
    assert plan.cost == pytest.approx(2.0 + 1.0)
    assert plan.cost_terms["goal"] == pytest.approx(1.0)
    assert len(plan.diagnostics.iterations) == 3


def test_grasp_cost_prefers_regrasps_over_a_poor_direct_grasp():
    # Lying on a side face at the goal, only grasps with theta in [30, 60] deg work at both start and goal;
    # make exactly those poor (p = 0.05). The step cost takes one of them (2 steps); an uncertainty cost with
    # step weight 1e-3 regrasps through temporary places to use good grasps only.
    def prob(theta):
        return np.where((np.cos(theta) > 0.4) & (np.sin(theta) > 0.4), 0.05, 0.99)

    goal = (on_side_at(*CANONICAL_GOAL_XY), 0.0, 0)
    config = PlannerConfig(iterations=6, grasps_per_iteration=60, temporary_places_per_iteration=3)
    step_plan = plan_regrasp([box_object()], [goal], np.zeros((0, 3)), make_components("step"), config)
    mc_plan = plan_regrasp(
        [box_object()], [goal], np.zeros((0, 3)), make_components("mc", grasp_prob=prob, step=1e-3), config
    )
    assert step_plan.found and step_plan.n_steps == 2
    assert mc_plan.found and mc_plan.n_steps > 2
    assert mc_plan.cost_terms["grasp"] < 0.5 * -np.log(0.05)
    assert mc_plan.cost < 2e-3 + -np.log(0.05)  # cheaper than any direct plan under its own cost


def test_none_cost_returns_the_first_plan_after_one_iteration():
    goal = (upside_down_at(*CANONICAL_GOAL_XY), 0.0, 0)
    plan = plan_regrasp(
        [box_object()], [goal], np.zeros((0, 3)), make_components("none", step=0.0, task=0.0), SMALL
    )
    assert plan.found and plan.n_steps in (4, 6)  # a flip needs a regrasp; the first plan may take two
    assert plan.diagnostics.iterations == (1,)


def test_seeded_runs_are_deterministic():
    goal = (upside_down_at(*CANONICAL_GOAL_XY), 0.0, 0)
    plans = [
        plan_regrasp([box_object()], [goal], np.zeros((0, 3)), make_components(), SMALL, key=7)
        for _ in range(2)
    ]
    assert [s.grasp_index for s in plans[0].steps] == [s.grasp_index for s in plans[1].steps]
    np.testing.assert_array_equal(plans[0].steps[1].world_from_hand, plans[1].steps[1].world_from_hand)


def test_bad_inputs_are_rejected():
    with pytest.raises(GppError, match="out of range"):
        plan_regrasp([box_object()], [(np.eye(4), 0.0, 3)], np.zeros((0, 3)), make_components(), SMALL)
    with pytest.raises(GppError, match="iterations"):
        PlannerConfig(iterations=0)
    with pytest.raises(GppError, match="unknown task"):
        PlannerConfig.for_task("juggling")
    assert PlannerConfig.for_task("bottles").grasps_per_iteration == 100


@pytest.mark.parametrize("cost", ["step", "mc", "none"])
def test_lazy_feasibility_gives_the_plans_of_the_eager_graph(cost):
    def prob(theta):
        return np.where(
            (np.cos(theta) > 0.4) & (np.sin(theta) > 0.4), 0.05, 0.2 + 0.79 * np.abs(np.sin(theta))
        )

    goals = [
        upside_down_at(*CANONICAL_GOAL_XY),
        on_side_at(*CANONICAL_GOAL_XY),
        upright_at(-0.3, 0.2),
        upright_at(3.0, 0.0),
    ]
    step = {"step": 1.0, "mc": 1e-3, "none": 0.0}[cost]
    components = make_components(cost, grasp_prob=prob if cost == "mc" else None, step=step)
    for seed, goal in enumerate(goals):
        plans = {}
        for mode in ("lazy", "eager"):
            config = dataclasses.replace(SMALL, feasibility=mode, feasibility_batch=16)
            plans[mode] = plan_regrasp(
                [box_object()], [(goal, 0.0, 0)], np.zeros((0, 3)), components, config, key=seed
            )
        lazy, eager = plans["lazy"], plans["eager"]
        assert lazy.found == eager.found
        assert lazy.diagnostics.iterations == eager.diagnostics.iterations
        assert lazy.diagnostics.entries_checked <= eager.diagnostics.entries_checked
        if eager.found:
            assert lazy.cost == pytest.approx(eager.cost, abs=1e-9)
            if cost == "none":  # the first plan in search order is the same plan
                assert [s.grasp_index for s in lazy.steps] == [s.grasp_index for s in eager.steps]
                assert [s.column_index for s in lazy.steps] == [s.column_index for s in eager.steps]


def test_each_cost_preset_picks_the_plan_its_estimates_favour():
    # Goal on a side face: direct plans must use theta in [30, 60] deg. Estimators disagree about those:
    # GQ and SP call them poor, MC and CU call them good; CU also distrusts every temporary place.
    direct = lambda theta: (np.cos(theta) > 0.4) & (np.sin(theta) > 0.4)  # noqa: E731
    grasp_probs = {
        "gq": lambda t: np.where(direct(t), 0.05, 0.95),
        "sp": lambda t: np.where(direct(t), 0.05, 0.95),
        "mc": lambda t: np.where(direct(t), 0.99, 0.9),
        "cu": lambda t: np.where(direct(t), 0.99, 0.9),
    }
    place_probs = {
        "mc": lambda poses: np.full(len(poses), 0.95),
        "cu": lambda poses: np.full(len(poses), 0.01),
        "sp": lambda poses: np.full(len(poses), 0.95),
    }
    goal = (on_side_at(*CANONICAL_GOAL_XY), 0.0, 0)
    config = PlannerConfig(iterations=6, grasps_per_iteration=60, temporary_places_per_iteration=3)
    steps = {}
    for name in ("none", "step", "gq", "mc", "mc+gq", "cu", "sp"):
        components = make_preset_components(name, grasp_probs, place_probs)
        plan = plan_regrasp([box_object()], [goal], np.zeros((0, 3)), components, config, key=1)
        assert plan.found, name
        steps[name] = plan.n_steps
        if name == "none":
            assert plan.diagnostics.iterations == (1,)
    assert steps["step"] == 2  # shortest
    assert steps["mc"] == 2 and steps["cu"] == 2  # direct grasps look good to them (CU: places look bad)
    assert steps["gq"] > 2 and steps["sp"] > 2  # they regrasp to avoid the poor direct grasps
    assert steps["mc+gq"] > 2  # the GQ term dominates the sum


def test_lazy_feasibility_calls_have_one_static_shape():
    shapes = []
    base = make_components()

    def recording(obj_from_hand, world_from_obj, obstacles):
        shapes.append((obj_from_hand.shape, world_from_obj.shape))
        return base.feasibility(obj_from_hand, world_from_obj, obstacles)

    components = dataclasses.replace(base, feasibility=recording)
    config = dataclasses.replace(SMALL, feasibility_batch=24)
    for goal in (upside_down_at(*CANONICAL_GOAL_XY), upright_at(3.0, 0.0)):
        plan_regrasp([box_object()], [(goal, 0.0, 0)], np.zeros((0, 3)), components, config, key=2)
    assert len(shapes) > 2
    assert set(shapes) == {((24, 4, 4), (1, 4, 4))}


def test_the_pipeline_gives_the_plans_of_the_sequential_loop():
    # Several objects (one that stops early, one that never plans) and a sampler whose draws depend on how
    # often it was called for the same cloud, as the real sampler's acceptance memory does: the pipeline must
    # keep each object's draws in iteration order and give exactly the sequential loop's plans.
    def prob(theta):
        return 0.2 + 0.79 * np.abs(np.sin(theta))

    def stateful(components):
        calls: dict[int, int] = {}
        base = components.sample_grasps

        def sample_grasps(key, cloud, n):
            calls[id(cloud.points)] = calls.get(id(cloud.points), 0) + 1
            poses, valid = base(key, cloud, n)
            return poses, valid & (np.arange(n) % (1 + calls[id(cloud.points)] % 3) == 0)

        return dataclasses.replace(components, sample_grasps=sample_grasps), calls

    boxes = [box_object(0.35, -0.1, seed=1), box_object(0.40, 0.1, seed=2), box_object(0.45, 0.0, seed=3)]
    goals = [
        (upright_at(3.0, 0.0), 0.0, 0),
        (on_side_at(*CANONICAL_GOAL_XY), 0.0, 1),
        (upright_at(-0.3, 0.2), 1.0, 2),
    ]
    config = dataclasses.replace(SMALL, iterations=6, grasps_per_iteration=24)
    runs = {"sequential": (False, 1), "depth 1": (True, 1), "depth 2": (True, 2)}
    for cost in ("mc", "step"):
        plans, calls = {}, {}
        for name, (pipeline, depth) in runs.items():
            components, calls[name] = stateful(make_components(cost, grasp_prob=prob, step=1e-3))
            plans[name] = plan_regrasp(
                boxes,
                goals,
                np.zeros((0, 3)),
                components,
                dataclasses.replace(config, pipeline=pipeline, pipeline_depth=depth),
                key=5,
            )
        sequential = plans["sequential"]
        assert sequential.found
        for name, (_, depth) in runs.items():
            pipelined = plans[name]
            assert pipelined.found
            assert pipelined.cost == sequential.cost
            assert pipelined.object_index == sequential.object_index
            assert pipelined.diagnostics.iterations == sequential.diagnostics.iterations
            assert [s.grasp_index for s in pipelined.steps] == [s.grasp_index for s in sequential.steps]
            assert [s.column_index for s in pipelined.steps] == [s.column_index for s in sequential.steps]
            for a, b in zip(pipelined.steps, sequential.steps, strict=True):
                np.testing.assert_array_equal(a.world_from_hand, b.world_from_hand)
            # the pipeline may draw up to `depth` iterations ahead for an object that then stopped, never
            # more (the objects' first calls come in object order in every run)
            extra = np.array(list(calls[name].values())) - np.array(list(calls["sequential"].values()))
            assert set(extra.tolist()) <= set(range(depth + 1))
    with pytest.raises(GppError, match="pipeline_depth"):
        dataclasses.replace(config, pipeline_depth=0)


def test_uncertain_completed_points_can_be_left_out_of_the_obstacles():
    from gpp.planning.regrasp import ObjectToPlan, _obstacles_for

    cloud = np.arange(24, dtype=np.float32).reshape(8, 3)
    certainty = np.array([1.0, 0.9, 0.6, 0.5, 0.4, 0.1, 1.0, 0.0])
    others = [
        ObjectToPlan(cloud, np.ones_like(cloud), certainty),
        ObjectToPlan(cloud + 100, np.ones_like(cloud), certainty),
    ]
    table = np.zeros((2, 3))
    everything = _obstacles_for(others, 0, table, exclude=True)
    assert len(everything) == 2 + 8  # the table and the other object, every point (the reference rule)
    kept = _obstacles_for(others, 0, table, exclude=True, min_certainty=0.5)
    np.testing.assert_array_equal(kept[2:], cloud[certainty >= 0.5] + 100)
    assert len(kept) == 2 + 5
    with pytest.raises(GppError, match="obstacle_min_certainty"):
        PlannerConfig(obstacle_min_certainty=-0.1)
