"""A* over the regrasp graph: optimal vs exhaustive search, consistent heuristics, fewer expansions."""

from __future__ import annotations

import numpy as np
import pytest

from gpp.errors import GppError
from gpp.planning.astar import (
    START_STATE,
    RegraspGraph,
    State,
    astar,
    astar_eager,
    exhaustive,
    first_plan,
    heuristic_table,
    is_goal_state,
    masked_min,
    masked_min_reference,
    plan_cost,
    plan_segments,
    successors,
)
from gpp.planning.benchmark import planner_like_graph

N_GRAPHS = 300
COST_TOLERANCE = 1e-9  # float64 sums of < 10 terms


def random_graph(rng: np.random.Generator) -> RegraspGraph:
    n_grasps = int(rng.integers(1, 8))
    n_temporary = int(rng.integers(0, 5))
    n_goals = int(rng.integers(1, 3))
    n_columns = 1 + n_temporary + n_goals
    density = rng.uniform(0.2, 0.8)
    feasible = rng.random((n_grasps, n_columns)) < density
    place_cost = rng.uniform(0.0, 1.0, n_columns)
    if rng.random() < 0.5:
        place_cost[0] = 0.0
        place_cost[1 + n_temporary :] = 0.0
    goal_cost = rng.uniform(-0.5, 1.0, n_goals)
    return RegraspGraph(
        feasible=feasible,
        grasp_cost=rng.uniform(0.0, 1.0, n_grasps),
        place_cost=place_cost,
        goal_cost=goal_cost,
        step_cost=float(rng.choice([0.0, 1e-3, 0.3, 1.0])),
        n_temporary=n_temporary,
    )


def reachable_states(graph: RegraspGraph, forbidden=frozenset()) -> dict[State, list[tuple[State, float]]]:
    edges: dict[State, list[tuple[State, float]]] = {}
    frontier = [START_STATE]
    while frontier:
        state = frontier.pop()
        if state in edges:
            continue
        edges[state] = successors(graph, state, forbidden)
        frontier.extend(nxt for nxt, _ in edges[state])
    return edges


def assert_valid_plan(graph: RegraspGraph, cells, forbidden=frozenset()) -> None:
    state = START_STATE
    for cell in cells:
        options = {nxt.cell: nxt for nxt, _ in successors(graph, state, forbidden)}
        assert cell in options, f"{cell} is not a move from {state}"
        state = options[cell]
    assert is_goal_state(graph, state)


def test_astar_equals_exhaustive_on_random_graphs():
    rng = np.random.default_rng(0)
    n_found = 0
    for _ in range(N_GRAPHS):
        graph = random_graph(rng)
        reference = exhaustive(graph)
        for heuristic in ("relaxed", "steps", "zero"):
            result = astar(graph, heuristic=heuristic)
            assert result.found == reference.found
            if reference.found:
                assert result.cost == pytest.approx(reference.cost, abs=COST_TOLERANCE)
                assert plan_cost(graph, result.cells) == pytest.approx(result.cost, abs=COST_TOLERANCE)
                assert_valid_plan(graph, result.cells)
        n_found += reference.found
    assert n_found > N_GRAPHS // 3  # the generator makes enough solvable graphs to mean something


def tied_graph(rng: np.random.Generator) -> RegraspGraph:
    """A random graph with costs on a coarse grid, so that many plans and partial paths tie exactly."""
    graph = random_graph(rng)
    n_grasps, n_columns = graph.feasible.shape
    n_grasps = int(rng.integers(1, 40))
    feasible = rng.random((n_grasps, n_columns)) < rng.uniform(0.2, 0.8)
    return RegraspGraph(
        feasible=feasible,
        grasp_cost=rng.choice([0.0, 0.25, 0.5], n_grasps),
        place_cost=rng.choice([0.0, 0.5], n_columns),
        goal_cost=rng.choice([0.0, 0.5], graph.n_goals),
        step_cost=float(rng.choice([0.0, 1.0])),
        n_temporary=graph.n_temporary,
    )


def test_astar_pops_like_the_eager_astar():
    # Same plan (cells, not only cost), same expansions, also with exact ties and forbidden segments.
    rng = np.random.default_rng(6)
    n_found = 0
    for trial in range(N_GRAPHS):
        graph = random_graph(rng) if trial % 2 else tied_graph(rng)
        forbidden: set = set()
        for _round in range(3):
            for heuristic in ("relaxed", "steps", "zero"):
                fast = astar(graph, forbidden, heuristic)
                eager = astar_eager(graph, forbidden, heuristic)
                assert (fast.found, fast.cells, fast.expanded) == (eager.found, eager.cells, eager.expanded)
                assert fast.cost == eager.cost
            if not eager.found:
                break
            n_found += 1
            segments = plan_segments(eager.cells)
            forbidden.add(segments[int(rng.integers(len(segments)))])
    assert n_found > N_GRAPHS // 2


def dense_relaxed_table(graph: RegraspGraph, max_depth: int = 6):
    """The relaxed heuristic by dense (G, C) move-cost matrices, the direct form of its recursion."""
    n_grasps, n_columns = graph.feasible.shape
    goals = np.arange(1 + graph.n_temporary, n_columns)
    move = graph.step_cost + graph.grasp_cost[:, None] + graph.place_cost[None, :]
    move = np.where(graph.feasible, move, np.inf)
    holding, empty = {}, {}
    for depth in range(max_depth, -1, -1):
        if depth % 2 == 0:
            arrive = np.full(n_columns, np.inf)
            if depth + 2 <= max_depth:
                arrive = (move + holding[depth + 1][:, None]).min(axis=0, initial=np.inf)
            arrive[goals] = 0.0
            empty[depth] = arrive
        else:
            target = np.full(n_columns, np.inf)
            target[goals] = graph.goal_cost
            if depth + 3 <= max_depth:
                target[1 : 1 + graph.n_temporary] = empty[depth + 1][1 : 1 + graph.n_temporary]
            holding[depth] = (move + target[None, :]).min(axis=1, initial=np.inf)
    return holding, empty


def test_relaxed_heuristic_equals_its_dense_recursion():
    rng = np.random.default_rng(7)
    for trial in range(N_GRAPHS):
        graph = random_graph(rng) if trial % 2 else tied_graph(rng)
        table = heuristic_table(graph, "relaxed")
        holding, empty = dense_relaxed_table(graph)
        for depth, values in table.holding.items():
            np.testing.assert_allclose(values, holding[depth], rtol=0, atol=COST_TOLERANCE)
        for depth, values in table.empty.items():
            np.testing.assert_allclose(values, empty[depth], rtol=0, atol=COST_TOLERANCE)


def test_heuristics_are_consistent_and_zero_at_goals():
    rng = np.random.default_rng(1)
    for _ in range(N_GRAPHS):
        graph = random_graph(rng)
        for kind in ("relaxed", "steps"):
            table = heuristic_table(graph, kind)
            for state, edges in reachable_states(graph).items():
                if is_goal_state(graph, state):
                    assert table(state) == 0.0
                for nxt, cost in edges:
                    assert table(state) <= cost + table(nxt) + COST_TOLERANCE, (kind, state, nxt)


def test_relaxed_heuristic_is_exact_without_history_constraints():
    # On a graph where every grasp reaches the goal directly, the relaxed bound equals the optimum.
    graph = RegraspGraph(
        feasible=np.ones((3, 3), dtype=bool),
        grasp_cost=np.array([0.3, 0.1, 0.2]),
        place_cost=np.zeros(3),
        goal_cost=np.array([0.5]),
        step_cost=1.0,
        n_temporary=1,
    )
    assert heuristic_table(graph)(START_STATE) == pytest.approx(astar(graph).cost)
    assert astar(graph).cost == pytest.approx(2.0 + 0.2 + 0.5)
    assert astar(graph).cells == ((1, 0), (1, 2))


def test_astar_expands_no_more_than_uniform_cost_search():
    rng = np.random.default_rng(2)
    total_astar = total_ucs = 0
    for _ in range(N_GRAPHS):
        graph = random_graph(rng)
        ucs = astar(graph, heuristic="zero")
        for kind in ("relaxed", "steps"):
            result = astar(graph, heuristic=kind)
            assert result.expanded <= ucs.expanded, (kind, result.expanded, ucs.expanded)
        total_astar += astar(graph).expanded
        total_ucs += ucs.expanded
    assert total_astar < total_ucs  # and strictly fewer overall: the heuristic prunes


def test_forbidden_segments_resume_to_the_next_best_plan():
    rng = np.random.default_rng(3)
    n_checked = 0
    for _ in range(N_GRAPHS):
        graph = random_graph(rng)
        forbidden: set = set()
        result = astar(graph)
        for _round in range(3):
            if not result.found:
                break
            segments = plan_segments(result.cells)
            forbidden.add(segments[int(rng.integers(len(segments)))])
            table = heuristic_table(graph)  # the heuristic does not depend on forbidden segments
            result = astar(graph, forbidden=forbidden, heuristic=table)
            reference = exhaustive(graph, forbidden=forbidden)
            assert result.found == reference.found
            if result.found:
                assert result.cost == pytest.approx(reference.cost, abs=COST_TOLERANCE)
                assert not set(plan_segments(result.cells)) & forbidden
                assert_valid_plan(graph, result.cells, frozenset(forbidden))
                n_checked += 1
    assert n_checked > 50


def test_first_plan_finds_a_plan_iff_one_exists():
    rng = np.random.default_rng(4)
    for _ in range(N_GRAPHS):
        graph = random_graph(rng)
        result = first_plan(graph)
        assert result.found == exhaustive(graph).found
        if result.found:
            assert_valid_plan(graph, result.cells)
            assert result.cost == pytest.approx(plan_cost(graph, result.cells), abs=COST_TOLERANCE)


def test_first_plan_takes_the_first_grasp_even_if_a_cheaper_plan_exists():
    # grasp 0 cannot reach the goal: the first plan regrasps at the temporary place; A* goes direct with 1.
    feasible = np.array([[1, 1, 0], [1, 1, 1]], dtype=bool)
    graph = RegraspGraph(feasible, np.zeros(2), np.zeros(3), np.zeros(1), 1.0, n_temporary=1)
    assert first_plan(graph).cells == ((0, 0), (0, 1), (1, 1), (1, 2))
    assert astar(graph).cells == ((1, 0), (1, 2))


def test_goal_needing_a_regrasp_gives_four_steps():
    # grasps 0, 1 work at the start only, grasp 2 at the goal only; all work at the temporary place.
    feasible = np.array([[1, 1, 0], [1, 1, 0], [0, 1, 1]], dtype=bool)
    graph = RegraspGraph(feasible, np.array([0.1, 0.2, 0.3]), np.zeros(3), np.zeros(1), 1.0, n_temporary=1)
    result = astar(graph)
    assert result.n_steps == 4
    assert result.cells == ((0, 0), (0, 1), (2, 1), (2, 2))
    assert result.cost == pytest.approx(4.0 + 2 * 0.1 + 2 * 0.3)


def test_depth_limit_makes_three_regrasps_impossible():
    # a chain start -> t1 -> t2 -> t3 -> goal needs 8 steps: no plan within depth 6.
    feasible = np.zeros((4, 5), dtype=bool)
    feasible[0, [0, 1]] = feasible[1, [1, 2]] = feasible[2, [2, 3]] = feasible[3, [3, 4]] = True
    graph = RegraspGraph(feasible, np.zeros(4), np.zeros(5), np.zeros(1), 1.0, n_temporary=3)
    assert not astar(graph).found
    assert not exhaustive(graph).found
    assert astar(graph, max_depth=8).n_steps == 8


def test_lower_bound_is_a_lower_bound():
    rng = np.random.default_rng(5)
    for _ in range(100):
        graph = random_graph(rng)
        result = astar(graph)
        if result.found:
            assert graph.lower_bound() <= result.cost + COST_TOLERANCE


def test_bad_graphs_are_rejected():
    with pytest.raises(GppError, match="grasp_cost"):
        RegraspGraph(np.ones((2, 2), bool), np.array([-1.0, 0.0]), np.zeros(2), np.zeros(1), 1.0, 0)
    with pytest.raises(GppError, match="columns"):
        RegraspGraph(np.ones((2, 2), bool), np.zeros(2), np.zeros(2), np.zeros(1), 1.0, 1)
    with pytest.raises(GppError, match="heuristic"):
        graph = RegraspGraph(np.ones((1, 2), bool), np.zeros(1), np.zeros(2), np.zeros(1), 1.0, 0)
        heuristic_table(graph, "x")


def test_masked_min_equals_the_plain_minimum():
    rng = np.random.default_rng(11)
    for trial in range(2000):
        rows, cols = int(rng.integers(0, 300)), int(rng.integers(0, 70))
        mask = rng.random((rows, cols)) < rng.choice([0.01, 0.1, 0.4, 0.6, 0.95])
        if cols and trial % 3 == 0:
            mask[:, rng.integers(0, cols, max(1, cols // 2))] = False  # columns with no True entry
        if rows and trial % 5 == 0:
            mask[rng.integers(0, rows, max(1, rows // 3))] = False  # rows with no True entry
        for axis in (0, 1):
            n = cols if axis == 1 else rows
            values = rng.choice([0.0, 1.0, 2.5, np.inf], n) if trial % 2 else rng.normal(size=n)
            np.testing.assert_array_equal(
                masked_min(mask, values, axis), masked_min_reference(mask, values, axis)
            )


def test_relaxed_heuristic_is_the_same_with_the_plain_minimum_on_planner_sized_graphs():
    rng = np.random.default_rng(12)
    for n_grasps, filled, density in ((500, 3, 0.08), (2000, 12, 0.3), (3000, 30, 0.6), (4500, 57, 0.9)):
        graph = planner_like_graph(rng, n_grasps, filled, density)
        fast = heuristic_table(graph, "relaxed")
        plain = heuristic_table(graph, "relaxed", minimum=masked_min_reference)
        for depth in fast.holding:
            np.testing.assert_array_equal(fast.holding[depth], plain.holding[depth])
        for depth in fast.empty:
            np.testing.assert_array_equal(fast.empty[depth], plain.empty[depth])
        assert np.isfinite(fast.empty[0][0])  # the start column reaches the goal: the tables are not all inf
