"""Search over the regrasp graph (Section V of the paper): a true A* with a consistent heuristic.

Host NumPy / plain Python. The graph's rows are grasps and its columns placements
[start, temporary..., goals...]; a plan is a sequence of cells (grasp, column) alternating pick and place.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
from collections.abc import Callable, Iterable
from typing import Literal, NamedTuple

import numpy as np

from gpp.errors import GppError

MAX_DEPTH = 6  # picks + places, two regrasps at most; reference code
NO_GRASP = -1  # grasp index of the start state (gripper empty, nothing grasped yet)

Heuristic = Literal["relaxed", "steps", "zero"]
HEURISTICS: tuple[str, ...] = ("relaxed", "steps", "zero")

Cell = tuple[int, int]  # (grasp row, placement column)
# A motion segment between two consecutive plan steps, each a cell; the segment into the first pick starts
# at START_CELL (the arm's current configuration).
Segment = tuple[Cell, Cell]
START_CELL: Cell = (NO_GRASP, 0)


@dataclasses.dataclass(frozen=True)
class RegraspGraph:
    """The regrasp graph with its additive costs (the reference code's cell semantics).

    feasible: (G, C) bool; columns are [start (0), temporary (1..T), goals (T+1..T+K)]. An entry is True iff
        the grasp has a collision-free IK solution at that placement. Padded rows/columns are simply False.
    grasp_cost: (G,) float >= 0, the grasp term added on every move that uses the grasp (pick and place),
        i.e. 0.5 * w2 * -log g in Eq. 6 (each grasp enters twice, hence the presets' 0.5 factors).
    place_cost: (C,) float >= 0, the placement term added on every move at that column (place and pick), i.e.
        0.5 * w3 * -log p for temporary places; 0 for the start and the goals in Eq. 6.
    goal_cost: (K,) finite float, w4 * c of each goal, added once when the plan ends there.
    step_cost: w1 >= 0, added per pick and per place.
    n_temporary: T.

    Move costs: pick g at column c = step + grasp_cost[g] + place_cost[c]; place g at column c = step +
    grasp_cost[g] + place_cost[c] (+ goal_cost[k] if c is goal k). A two-step plan therefore costs
    2 step + 2 grasp_cost + goal_cost, and the sum over a plan equals Eq. 6.
    """

    feasible: np.ndarray
    grasp_cost: np.ndarray
    place_cost: np.ndarray
    goal_cost: np.ndarray
    step_cost: float
    n_temporary: int

    def __post_init__(self) -> None:
        feasible = np.asarray(self.feasible, dtype=bool)
        if feasible.ndim != 2:
            raise GppError(f"feasible must be (G, C), got shape {feasible.shape}")
        n_grasps, n_columns = feasible.shape
        n_goals = n_columns - 1 - self.n_temporary
        grasp_cost = np.asarray(self.grasp_cost, dtype=np.float64).reshape(-1)
        place_cost = np.asarray(self.place_cost, dtype=np.float64).reshape(-1)
        goal_cost = np.asarray(self.goal_cost, dtype=np.float64).reshape(-1)
        if self.n_temporary < 0 or n_goals < 1:
            raise GppError(f"{n_columns} columns cannot hold start + {self.n_temporary} temporary + >=1 goal")
        shapes = (grasp_cost.shape, place_cost.shape, goal_cost.shape)
        if shapes != ((n_grasps,), (n_columns,), (n_goals,)):
            raise GppError(
                f"cost shapes {grasp_cost.shape}, {place_cost.shape}, {goal_cost.shape} do not match "
                f"G={n_grasps}, C={n_columns}, K={n_goals}"
            )
        for name, values in (("grasp_cost", grasp_cost), ("place_cost", place_cost)):
            if not np.all(np.isfinite(values)) or np.any(values < 0):
                raise GppError(f"{name} must be finite and >= 0 (negated log-probabilities)")
        if not np.all(np.isfinite(goal_cost)) or not np.isfinite(self.step_cost) or self.step_cost < 0:
            raise GppError("goal_cost must be finite and step_cost finite and >= 0")
        object.__setattr__(self, "feasible", feasible)
        object.__setattr__(self, "grasp_cost", grasp_cost)
        object.__setattr__(self, "place_cost", place_cost)
        object.__setattr__(self, "goal_cost", goal_cost)
        object.__setattr__(self, "step_cost", float(self.step_cost))

    @property
    def n_grasps(self) -> int:
        return int(self.feasible.shape[0])

    @property
    def n_columns(self) -> int:
        return int(self.feasible.shape[1])

    @property
    def n_goals(self) -> int:
        return self.n_columns - 1 - self.n_temporary

    def is_temporary(self, column: int) -> bool:
        return 1 <= column <= self.n_temporary

    def is_goal(self, column: int) -> bool:
        return column > self.n_temporary

    def terminal_cost(self, column: int) -> float:
        """goal_cost of a goal column, 0 otherwise."""
        return float(self.goal_cost[column - 1 - self.n_temporary]) if self.is_goal(column) else 0.0

    def move_cost(self, grasp: int, column: int) -> float:
        """Cost of one pick or place with `grasp` at `column` (goal term included for goal columns)."""
        return self.step_cost + self.grasp_cost[grasp] + self.place_cost[column] + self.terminal_cost(column)

    def lower_bound(self, grasp_mask: np.ndarray | None = None) -> float:
        """DESIGN.md's early-stop bound: 2 step + 2 min grasp cost + min goal term.

        The minimum is over the grasps in `grasp_mask` (G,) bool (default: those feasible somewhere, which
        excludes padding rows); no plan over those grasps can cost less.
        """
        used = self.feasible.any(axis=1) if grasp_mask is None else np.asarray(grasp_mask, dtype=bool)
        min_grasp = float(self.grasp_cost[used].min()) if used.any() else 0.0
        goal_terms = self.place_cost[1 + self.n_temporary :] + self.goal_cost
        return 2.0 * self.step_cost + 2.0 * min_grasp + float(goal_terms.min())


class State(NamedTuple):
    """A search state: the last plan step's cell and the number of steps so far.

    depth even: the gripper is empty and the object rests at `column`, placed there with `grasp`
    (NO_GRASP at the start). depth odd: the object is held with `grasp`, picked from `column`.
    """

    depth: int
    grasp: int
    column: int

    @property
    def cell(self) -> Cell:
        return (self.grasp, self.column)


START_STATE = State(0, NO_GRASP, 0)


@dataclasses.dataclass(frozen=True)
class SearchResult:
    """Outcome of one search.

    found: a plan exists. cells: the plan's steps as (grasp, column), odd positions picks, even places
    (1-based), i.e. cells[0] is the first pick. cost: its total cost (inf when not found). expanded: states
    expanded (popped and not stale). generated: states pushed.
    """

    found: bool
    cells: tuple[Cell, ...]
    cost: float
    expanded: int
    generated: int

    @property
    def n_steps(self) -> int:
        return len(self.cells)


def successors(
    graph: RegraspGraph,
    state: State,
    forbidden: frozenset[Segment] | set[Segment] = frozenset(),
    max_depth: int = MAX_DEPTH,
) -> list[tuple[State, float]]:
    """All (next state, move cost) pairs of `state`, in index order (plain Python; the reference semantics).

    Rules: from an empty gripper at the start or a temporary place, pick with a grasp feasible there (at a
    temporary place a different grasp than the one that placed it: a regrasp); while holding, place at a
    temporary place other than the one picked from, or at a goal, where the grasp is feasible; a goal ends
    the plan; depth <= max_depth, and a temporary place needs room for another pick and place.
    """
    out: list[tuple[State, float]] = []
    if state.depth % 2 == 0:
        if graph.is_goal(state.column) or state.depth + 2 > max_depth:
            return out
        for grasp in np.flatnonzero(graph.feasible[:, state.column]).tolist():
            if grasp == state.grasp or (state.cell, (grasp, state.column)) in forbidden:
                continue
            out.append((State(state.depth + 1, grasp, state.column), graph.move_cost(grasp, state.column)))
        return out
    allow_temporary = state.depth + 1 + 2 <= max_depth
    for column in np.flatnonzero(graph.feasible[state.grasp]).tolist():
        if column == 0 or column == state.column:
            continue
        if graph.is_temporary(column) and not allow_temporary:
            continue
        if (state.cell, (state.grasp, column)) in forbidden:
            continue
        out.append((State(state.depth + 1, state.grasp, column), graph.move_cost(state.grasp, column)))
    return out


def is_goal_state(graph: RegraspGraph, state: State) -> bool:
    return state.depth > 0 and state.depth % 2 == 0 and graph.is_goal(state.column)


# ------------------------------------------------------------------------------------------- heuristics


@dataclasses.dataclass(frozen=True)
class HeuristicTable:
    """Cost-to-go lower bounds, indexed by depth.

    holding[d]: (G,) for odd d, the bound for holding each grasp; empty[d]: (C,) for even d, the bound for an
    empty gripper with the object at each column (0 at goals).
    """

    holding: dict[int, np.ndarray]
    empty: dict[int, np.ndarray]

    def __call__(self, state: State) -> float:
        if state.depth % 2:
            return float(self.holding[state.depth][state.grasp])
        return float(self.empty[state.depth][state.column])


def heuristic_table(
    graph: RegraspGraph,
    kind: Heuristic = "relaxed",
    max_depth: int = MAX_DEPTH,
    minimum: Callable[[np.ndarray, np.ndarray, int], np.ndarray] | None = None,
) -> HeuristicTable:
    """Consistent, admissible heuristics for the regrasp search.

    minimum: the relaxed pass's masked minimum (None: the early-exit `masked_min`; `masked_min_reference`
    is the plain one, for benchmarks).

    "relaxed": the exact cost-to-go in an abstraction that forgets where a held object came from and which
        grasp placed it (so the no-immediate-undo rules and forbidden motion segments are dropped). Every real
        edge maps to an abstract edge of equal cost, hence h(s) <= c(s, s') + h(s') and h(goal) = 0.
        Computed by a backward pass over the <= 6 depth layers, O(G * C) NumPy per layer.
    "steps": the remaining-steps bound of the brief: holding g -> step + grasp_cost[g] + min goal term;
        empty at a non-goal column c -> 2 step + 2 min grasp cost + place_cost[c] + min goal term.
    "zero": h = 0 (uniform-cost search).
    """
    if kind not in HEURISTICS:
        raise GppError(f"unknown heuristic {kind!r}; valid heuristics: {', '.join(HEURISTICS)}")
    n_grasps, n_columns = graph.feasible.shape
    goal_columns = np.arange(1 + graph.n_temporary, n_columns)
    goal_terms = graph.place_cost[goal_columns] + graph.goal_cost
    holding: dict[int, np.ndarray] = {}
    empty: dict[int, np.ndarray] = {}
    top = max_depth if max_depth % 2 == 0 else max_depth - 1
    if kind == "zero":
        for depth in range(0, top + 1):
            if depth % 2:
                holding[depth] = np.zeros(n_grasps)
            else:
                empty[depth] = np.zeros(n_columns)
        return HeuristicTable(holding, empty)
    if kind == "steps":
        used = graph.feasible.any(axis=1)
        min_grasp = float(graph.grasp_cost[used].min()) if used.any() else 0.0
        min_goal = float(goal_terms.min())
        hold = graph.step_cost + graph.grasp_cost + min_goal
        rest = 2.0 * graph.step_cost + 2.0 * min_grasp + graph.place_cost + min_goal
        rest[goal_columns] = 0.0
        for depth in range(0, top + 1):
            if depth % 2:
                holding[depth] = hold
            else:
                empty[depth] = rest
        return HeuristicTable(holding, empty)
    minimum = masked_min if minimum is None else minimum
    # "relaxed": backward dynamic programming over depth layers. A move's cost is separable,
    # step + grasp_cost[g] + place_cost[c], so each layer is a masked minimum of a vector over the
    # feasible entries of every row (or column): found as the first feasible entry in the vector's sorted
    # order, which `masked_min` reaches after a few rows or columns on the planner's graphs.
    inf = np.inf
    grasp_term = graph.step_cost + graph.grasp_cost  # (G,)
    temporary = np.zeros(n_columns, dtype=bool)
    temporary[1 : 1 + graph.n_temporary] = True
    non_goal = np.ones(n_columns, dtype=bool)
    non_goal[goal_columns] = False
    for depth in range(top, -1, -1):
        if depth % 2 == 0:
            arrive = np.full(n_columns, inf)
            arrive[goal_columns] = 0.0
            if depth + 2 <= max_depth:
                # empty at c: pick g feasible at c, then holding g at depth + 1
                best = graph.place_cost + minimum(graph.feasible, grasp_term + holding[depth + 1], axis=0)
                arrive[non_goal] = best[non_goal]
            empty[depth] = arrive
        else:
            target = np.full(n_columns, inf)
            target[goal_columns] = graph.goal_cost + 0.0
            if depth + 3 <= max_depth:
                target[temporary] = empty[depth + 1][temporary]
            holding[depth] = grasp_term + minimum(graph.feasible, graph.place_cost + target, axis=1)
    return HeuristicTable(holding, empty)


def masked_min(mask: np.ndarray, values: np.ndarray, axis: int) -> np.ndarray:
    """min of `values` over the True entries of each row (axis=1: values (C,), -> (G,)) or each column
    (axis=0: values (G,), -> (C,)) of the (G, C) bool `mask`; inf where none.

    Both walk `values` in ascending order and stop once every row (column) has met a True entry, which in
    the planner's optimistic graphs (most entries candidates, 10-90 % True) is after one or a few steps:
    axis=1, on a mask at least `_WALK_DENSITY` True, walks the first `_FIRST_COLUMNS` columns one at a time
    over the rows still open (then one gather of the rest; a sparser mask is gathered whole, sorted by
    value, as before); axis=0 takes the `_FIRST_ROWS` smallest values first (a partition, not a sort) and
    sorts the rest only for the columns they leave open. Same values as the minimum of
    `np.where(mask, values, inf)` (tested); fourteenth session."""
    n_rows, n_cols = mask.shape
    if axis == 1:
        out = np.full(n_rows, np.inf)
        rows = np.arange(n_rows)
        order = np.argsort(values, kind="stable")
        if np.count_nonzero(mask) < _WALK_DENSITY * mask.size:  # sparse (never empty): one whole gather
            ordered = mask[:, order]
            hit = ordered.argmax(axis=1)
            found = ordered[rows, hit]
            return np.where(found, values[order][hit], np.inf)
        for step, column in enumerate(order):
            if not rows.size or values[column] == np.inf:
                return out
            if step == _FIRST_COLUMNS:  # a sparse mask: the rows still open by one gather of the rest
                ordered = mask[np.ix_(rows, order[step:])]
                hit = ordered.argmax(axis=1)
                found = ordered[np.arange(rows.size), hit]
                out[rows] = np.where(found, values[order[step:]][hit], np.inf)
                return out
            hit = mask[rows, column]
            out[rows[hit]] = values[column]
            rows = rows[~hit]
        return out
    out = np.full(n_cols, np.inf)
    if n_rows == 0 or n_cols == 0:
        return out
    k = min(n_rows, _FIRST_ROWS)
    first = np.argpartition(values, k - 1)[:k] if k < n_rows else np.arange(n_rows)
    block = np.where(mask[first], values[first][:, None], np.inf).min(axis=0)  # (C,)
    out[:] = block
    open_columns = np.flatnonzero(block == np.inf)
    if open_columns.size and k < n_rows:
        # the columns left open that have a True entry at all (the planner's graphs hold the columns of
        # later iterations' temporary places, still all False): sort every row by value (those of the first
        # block cannot hit them) and take each column's first True row
        sub = mask[:, open_columns]
        live = sub.any(axis=0)
        if not live.any():
            return out
        open_columns, sub = open_columns[live], sub[:, live]
        order = np.argsort(values, kind="stable")
        ordered = sub[order]
        hit = ordered.argmax(axis=0)
        found = ordered[hit, np.arange(open_columns.size)]
        out[open_columns] = np.where(found, values[order][hit], np.inf)
    return out


def masked_min_reference(mask: np.ndarray, values: np.ndarray, axis: int) -> np.ndarray:
    """`masked_min` the plain way: the minimum of `np.where(mask, values, inf)` along `axis`."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape[axis] == 0:
        return np.full(mask.shape[1 - axis], np.inf)
    spread = values[None, :] if axis == 1 else values[:, None]
    return np.where(mask, spread, np.inf).min(axis=axis)


_FIRST_ROWS = 64  # rows of the smallest values that `masked_min(axis=0)` tries before sorting
_FIRST_COLUMNS = 4  # columns that `masked_min(axis=1)` walks one at a time before one gather of the rest
_WALK_DENSITY = 0.5  # below this fraction of True entries `masked_min(axis=1)` gathers instead of walking


# ------------------------------------------------------------------------------------------------ search


def astar(
    graph: RegraspGraph,
    forbidden: Iterable[Segment] = (),
    heuristic: Heuristic | HeuristicTable = "relaxed",
    max_depth: int = MAX_DEPTH,
) -> SearchResult:
    """Optimal plan by A* (closed set), with sorted successor blocks instead of one heap push per successor.

    forbidden: motion segments (cell -> next cell) known to have no motion plan; they are excluded.
    heuristic: a name of `heuristic_table` or a precomputed table (reuse it when only `forbidden` changed).
    Ties on f are broken toward deeper states, then generation order, so results are deterministic.

    Expanding a state computes all its successors' f = g + h at once (NumPy) and sorts them (stable); the
    heap holds one entry per expanded state, keyed by its best remaining successor, and a successor is only
    turned into a state when it reaches the top. The heap therefore pops successors in exactly the order of
    an A* that pushes every successor (`astar_eager`, the same keys (f, -depth, generation order)), but an
    expansion costs one sort instead of up to G Python heap pushes (the start state has a successor per
    grasp: 10,000 at the reference size). Successors that an eager A* would not push because their state
    was already reached as cheaply are popped here after that earlier entry and skipped as closed, so the
    expanded states, the plan and its cost are the same (tested on random graphs).
    `generated` counts the successors computed.
    """
    forbidden_from: dict[Cell, list[Cell]] = {}
    for a, b in forbidden:
        forbidden_from.setdefault(a, []).append(b)
    if isinstance(heuristic, HeuristicTable):
        table = heuristic
    else:
        table = heuristic_table(graph, heuristic, max_depth)
    h0 = table(START_STATE)
    if not np.isfinite(h0):
        return SearchResult(False, (), float("inf"), 0, 1)
    closed: set[State] = set()
    parent: dict[State, State] = {}
    # heap entries: (f, -depth, generation index, block); a block is one expanded state's sorted successors
    heap: list[tuple[float, int, int, _Block]] = [(h0, 0, 0, _Block.start())]
    next_index = 1
    expanded = 0
    generated = 1
    while heap:
        _f, _neg_depth, _index, block = heap[0]
        state, g_state = block.current()
        if block.advance():
            heapq.heapreplace(heap, block.key())
        else:
            heapq.heappop(heap)
        if state in closed:
            continue  # reached before at no higher cost (an eager A* would not have pushed it again)
        if block.parent is not None:
            parent[state] = block.parent
        if is_goal_state(graph, state):
            return SearchResult(True, _path(parent, state), g_state, expanded, generated)
        closed.add(state)
        expanded += 1
        child = _expand(
            graph, table, state, g_state, forbidden_from.get(state.cell, ()), max_depth, next_index
        )
        if child is not None:
            next_index += child.size
            generated += child.size
            heapq.heappush(heap, child.key())
    return SearchResult(False, (), float("inf"), expanded, generated)


class _Block:
    """The successors of one expanded state, sorted by (f, generation index); `position` is the next one."""

    __slots__ = ("parent", "depth", "grasps", "columns", "g", "f", "index", "position", "size")

    def __init__(self, parent, depth, grasps, columns, g, f, index) -> None:
        self.parent, self.depth = parent, depth
        self.grasps, self.columns, self.g, self.f, self.index = grasps, columns, g, f, index
        self.position, self.size = 0, len(f)

    @classmethod
    def start(cls) -> _Block:
        return cls(None, 0, [NO_GRASP], [0], [0.0], [0.0], [0])

    def key(self) -> tuple[float, int, int, _Block]:
        k = self.position
        return (self.f[k], -self.depth, self.index[k], self)

    def current(self) -> tuple[State, float]:
        k = self.position
        return State(self.depth, self.grasps[k], self.columns[k]), self.g[k]

    def advance(self) -> bool:
        self.position += 1
        return self.position < self.size


def _expand(
    graph: RegraspGraph,
    table: HeuristicTable,
    state: State,
    g_state: float,
    forbidden_next: Iterable[Cell],
    max_depth: int,
    first_index: int,
) -> _Block | None:
    """The successors of `state` (the moves of `successors`, same costs) as a sorted block, or None."""
    depth = state.depth + 1
    if state.depth % 2 == 0:
        if graph.is_goal(state.column) or state.depth + 2 > max_depth:
            return None
        grasps = np.flatnonzero(graph.feasible[:, state.column])
        keep = grasps != state.grasp
        for grasp, column in forbidden_next:
            if column == state.column:
                keep &= grasps != grasp
        grasps = grasps[keep]
        cost = graph.step_cost + graph.grasp_cost[grasps] + graph.place_cost[state.column]
        h = table.holding[depth][grasps]
        columns = np.full(len(grasps), state.column)
    else:
        columns = np.flatnonzero(graph.feasible[state.grasp])
        keep = (columns != 0) & (columns != state.column)
        if not state.depth + 3 <= max_depth:
            keep &= columns > graph.n_temporary
        for grasp, column in forbidden_next:
            if grasp == state.grasp:
                keep &= columns != column
        columns = columns[keep]
        cost = graph.step_cost + graph.grasp_cost[state.grasp] + graph.place_cost[columns]
        goal_index = columns - 1 - graph.n_temporary
        cost = cost + np.where(goal_index >= 0, graph.goal_cost[np.maximum(goal_index, 0)], 0.0)
        h = table.empty[depth][columns]
        grasps = np.full(len(columns), state.grasp)
    g = g_state + cost
    f = g + h
    finite = np.isfinite(h)
    if not finite.all():
        grasps, columns, g, f = grasps[finite], columns[finite], g[finite], f[finite]
        index = first_index + np.flatnonzero(finite)
    else:
        index = first_index + np.arange(len(f))
    if len(f) == 0:
        return None
    order = np.argsort(f, kind="stable")
    return _Block(
        state,
        depth,
        grasps[order].tolist(),
        columns[order].tolist(),
        g[order].tolist(),
        f[order].tolist(),
        index[order].tolist(),
    )


def astar_eager(
    graph: RegraspGraph,
    forbidden: Iterable[Segment] = (),
    heuristic: Heuristic | HeuristicTable = "relaxed",
    max_depth: int = MAX_DEPTH,
) -> SearchResult:
    """Reference A* (closed set, lazy deletion of stale heap entries) that pushes every successor; `astar`
    pops in the same order without the per-successor pushes. Same arguments and result."""
    forbidden = frozenset(forbidden)
    if isinstance(heuristic, HeuristicTable):
        table = heuristic
    else:
        table = heuristic_table(graph, heuristic, max_depth)
    h0 = table(START_STATE)
    counter = itertools.count()
    best_g: dict[State, float] = {START_STATE: 0.0}
    parent: dict[State, State] = {}
    closed: set[State] = set()
    heap: list[tuple[float, int, int, State]] = []
    if np.isfinite(h0):
        heap.append((h0, 0, next(counter), START_STATE))
    expanded = 0
    generated = 1
    while heap:
        _f, _neg_depth, _tie, state = heapq.heappop(heap)
        if state in closed:
            continue  # stale entry (lazy deletion)
        g_state = best_g[state]
        if is_goal_state(graph, state):
            return SearchResult(True, _path(parent, state), g_state, expanded, generated)
        closed.add(state)
        expanded += 1
        for nxt, cost in _successors_fast(graph, state, forbidden, max_depth):
            if nxt in closed:
                continue
            g_next = g_state + cost
            if g_next < best_g.get(nxt, np.inf):
                h_next = table(nxt)
                if not np.isfinite(h_next):
                    continue
                best_g[nxt] = g_next
                parent[nxt] = state
                heapq.heappush(heap, (g_next + h_next, -nxt.depth, next(counter), nxt))
                generated += 1
    return SearchResult(False, (), float("inf"), expanded, generated)


def first_plan(
    graph: RegraspGraph, forbidden: Iterable[Segment] = (), max_depth: int = MAX_DEPTH
) -> SearchResult:
    """The "none" cost: the first plan found by depth-first search in sample order.

    Picks try grasps in row order; places try the goals first, then temporary places, each in column order
    (so a grasp that reaches a goal directly gives a two-step plan, and a regrasp happens only when the first
    feasible grasp cannot reach any goal, as a planner without a cost would behave). Visited states are not
    revisited. cost is the plan's cost under the graph's costs.
    """
    forbidden = frozenset(forbidden)
    visited: set[State] = set()
    expanded = 0
    generated = 1
    stack: list[tuple[State, tuple[Cell, ...], float]] = [(START_STATE, (), 0.0)]
    while stack:
        state, cells, cost = stack.pop()
        if is_goal_state(graph, state):
            return SearchResult(True, cells, cost, expanded, generated)
        if state in visited:
            continue
        visited.add(state)
        expanded += 1
        children = successors(graph, state, forbidden, max_depth)
        if state.depth % 2:
            children.sort(key=lambda sc: (not graph.is_goal(sc[0].column), sc[0].column))
        for nxt, move in reversed(children):
            if nxt not in visited:
                stack.append((nxt, cells + (nxt.cell,), cost + move))
                generated += 1
    return SearchResult(False, (), float("inf"), expanded, generated)


def exhaustive(
    graph: RegraspGraph, forbidden: Iterable[Segment] = (), max_depth: int = MAX_DEPTH
) -> SearchResult:
    """Reference: enumerate every path of <= max_depth steps (no closed set, no heuristic); the cheapest wins.

    Exponential; for tests on small graphs only. expanded counts the states visited.
    """
    forbidden = frozenset(forbidden)
    best_cost = float("inf")
    best_cells: tuple[Cell, ...] = ()
    visited = 0

    def walk(state: State, cells: tuple[Cell, ...], cost: float) -> None:
        nonlocal best_cost, best_cells, visited
        visited += 1
        if is_goal_state(graph, state):
            if cost < best_cost:
                best_cost, best_cells = cost, cells
            return
        for nxt, move in successors(graph, state, forbidden, max_depth):
            walk(nxt, cells + (nxt.cell,), cost + move)

    walk(START_STATE, (), 0.0)
    return SearchResult(np.isfinite(best_cost), best_cells, best_cost, visited, visited)


def plan_cost(graph: RegraspGraph, cells: Iterable[Cell]) -> float:
    """Cost of a plan given as its cells (validates nothing; for reporting and tests)."""
    return float(sum(graph.move_cost(g, c) for g, c in cells))


def plan_segments(cells: Iterable[Cell]) -> list[Segment]:
    """The motion segments of a plan: START_CELL -> first pick, then between consecutive steps."""
    cells = list(cells)
    return list(zip([START_CELL, *cells[:-1]], cells, strict=True))


def _path(parent: dict[State, State], state: State) -> tuple[Cell, ...]:
    cells: list[Cell] = []
    while state != START_STATE:
        cells.append(state.cell)
        state = parent[state]
    return tuple(reversed(cells))


def _successors_fast(
    graph: RegraspGraph, state: State, forbidden: frozenset[Segment], max_depth: int
) -> Iterable[tuple[State, float]]:
    """`successors` with the move costs vectorised (same states, same order, same costs)."""
    if state.depth % 2 == 0:
        if graph.is_goal(state.column) or state.depth + 2 > max_depth:
            return ()
        grasps = np.flatnonzero(graph.feasible[:, state.column])
        costs = graph.step_cost + graph.grasp_cost[grasps] + graph.place_cost[state.column]
        out = []
        for grasp, cost in zip(grasps.tolist(), costs.tolist(), strict=True):
            if grasp == state.grasp:
                continue
            if forbidden and (state.cell, (grasp, state.column)) in forbidden:
                continue
            out.append((State(state.depth + 1, grasp, state.column), cost))
        return out
    columns = np.flatnonzero(graph.feasible[state.grasp])
    allow_temporary = state.depth + 3 <= max_depth
    keep = (columns != 0) & (columns != state.column)
    if not allow_temporary:
        keep &= columns > graph.n_temporary
    columns = columns[keep]
    costs = graph.step_cost + graph.grasp_cost[state.grasp] + graph.place_cost[columns]
    goal_index = columns - 1 - graph.n_temporary
    costs = costs + np.where(goal_index >= 0, graph.goal_cost[np.maximum(goal_index, 0)], 0.0)
    out = []
    for column, cost in zip(columns.tolist(), costs.tolist(), strict=True):
        if forbidden and (state.cell, (state.grasp, column)) in forbidden:
            continue
        out.append((State(state.depth + 1, state.grasp, column), cost))
    return out
