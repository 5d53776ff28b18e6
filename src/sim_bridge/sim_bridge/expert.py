"""The expert planner: A* over rearrangement sequences (paper Sec. IV-E).

A state says where each object is: at its start, at its goal, or in one of its buffer spots
(free spots it may be moved to because it occupies another object's goal). A move takes one
object to its goal, allowed only while no other object occupies that goal (the paper's
infinite cost for a blocked goal, decided with FCL), or takes an occupant to a buffer spot.
Moves cost what the action costs (push 1, pick-place 3, an ungraspable object without a
direct path 3), and a move's action follows the expert rule (push if not graspable or a
direct path exists).

A buffer spot is usable only while nothing stands on it (another object's start, goal or
buffer spot it overlaps) and blocks the goals it overlaps while used; spots that overlap
nothing are preferred. Goals never block each other (they coexisted in the goal image) and
starts neither. The heuristic, each misplaced object's cheapest way to its goal on its own,
is admissible and consistent, so A* returns an optimal sequence over these moves. With
``path_obstacles: constraints_and_objects`` a path is direct only if it also misses the other
objects where they stand, which makes costs state-dependent; the search is the same.

Labels for the learned coordinator: ``select`` is 1 for every object whose move starts some
optimal sequence (all ties, found by searching on from each successor of the start state) and
``push`` is the action label of every object (its action to its goal from where it stands).
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from rearrange_common import config
from sim_bridge import expert_actions as ea
from sim_bridge import objects as ob
from sim_bridge.scenes import SceneLayout, scene_layout
from sim_bridge.tasks import Task

# Bumped whenever a change to the planner's code (not its settings) changes labels, so that
# ``relabel_dataset`` replans the groups labelled before it. 2: a buffer spot must clear the
# goal as the occupied object would arrive there, and Minkowski sums of quarter-turned
# footprints are no longer shifted (2026-12-17). 3: a direct push is swept to the goal in the
# orientation the push leaves the object in, not the task's goal yaw (2026-12-17). 4: the
# labels also hold each object's least plan cost when it moves first, ``first_cost``, the
# plans themselves unchanged (2026-12-25).
PLANNER_REVISION = 4
START, GOAL, BUFFER = 0, 1, 2  # locations; buffer spot b of an object is BUFFER + b
INF = float("inf")
State = tuple[int, ...]
Leg = tuple[int, int]


def location_name(loc: int) -> str:
    return ("start", "goal")[loc] if loc < BUFFER else f"buffer_{loc - BUFFER}"


@dataclass(frozen=True)
class Move:
    """One step: object index, destination (GOAL or a buffer), its action and cost."""

    obj: int
    dest: int
    action: str
    cost: float


@dataclass
class Problem:
    """The combinatorial core of a task, independent of how its geometry was computed.

    Object i has ``n_buffers[i]`` buffer spots (locations BUFFER + b). For each of its legs
    (START, GOAL), (START, BUFFER + b), (BUFFER + b, GOAL): ``direct[i][leg]`` says whether a
    straight push is clear of the constraints, ``feasible[i][leg]`` whether the leg is
    possible at all (an ungraspable object cannot change level). ``occ[i][loc]`` is a
    bitmask of the goals object i occupies at loc (its start or a buffer).
    ``conflicts[i][b][loc]`` is a bitmask of the objects whose placement at loc overlaps
    buffer b: the spot is usable only while none of them stands there. ``hits[i][leg][loc]``:
    the objects that, standing at loc, lie across i's straight path (only with objects as
    path obstacles). ``initial`` marks objects already within tau of their goals.
    """

    n: int
    graspable: list[bool]
    direct: list[dict[Leg, bool]]
    feasible: list[dict[Leg, bool]]
    occ: list[dict[int, int]]
    costs: config.Costs
    n_buffers: list[int] = field(default_factory=list)
    conflicts: list[list[dict[int, int]]] = field(default_factory=list)
    hits: list[dict[Leg, dict[int, int]]] = field(default_factory=list)
    initial: State | None = None

    def __post_init__(self) -> None:
        self.n_buffers = self.n_buffers or [0] * self.n
        self.conflicts = self.conflicts or [[{} for _ in range(b)] for b in self.n_buffers]
        self._static: dict[tuple[int, int, int], tuple[float, str, bool]] = {}
        self._bounds: dict[tuple[int, int], float] = {}

    def start_state(self) -> State:
        return self.initial if self.initial is not None else (START,) * self.n

    def leg(self, i: int, src: int, dst: int, state: State | None) -> tuple[float, str, bool]:
        """(cost, action, direct) of object i's leg src -> dst in ``state`` (None: for the
        lower bound, ignoring other objects on the path)."""
        if state is None or not self.hits:
            key = (i, src, dst)
            if key not in self._static:
                self._static[key] = self._evaluate(i, src, dst, None)
            return self._static[key]
        return self._evaluate(i, src, dst, state)

    def _evaluate(self, i: int, src: int, dst: int, state: State | None
                  ) -> tuple[float, str, bool]:
        if not self.feasible[i].get((src, dst), False):
            return INF, ea.PUSH, False
        direct = self.direct[i][(src, dst)]
        if direct and state is not None and self.hits:
            where = self._where(state)
            direct = not any(mask & where.get(loc, 0)
                             for loc, mask in self.hits[i][(src, dst)].items())
        g = self.graspable[i]
        return ea.move_cost(g, direct, self.costs), ea.action_of(g, direct), direct

    @staticmethod
    def _where(state: State) -> dict[int, int]:
        """Location -> bitmask of the objects there."""
        where: dict[int, int] = {}
        for k, loc in enumerate(state):
            where[loc] = where.get(loc, 0) | 1 << k
        return where

    def blocked(self, state: State) -> int:
        """Bitmask of the goals occupied by some object at its start or in a buffer."""
        mask = 0
        for j, loc in enumerate(state):
            if loc != GOAL:
                mask |= self.occ[j].get(loc, 0)
        return mask

    def moves(self, state: State) -> Iterator[Move]:
        """Every legal move in ``state``: goal moves first, then buffer moves of occupants."""
        blocked = self.blocked(state)
        where = self._where(state)
        pending = ~where.get(GOAL, 0)
        for i, loc in enumerate(state):
            if loc != GOAL and not blocked >> i & 1:
                cost, action, _ = self.leg(i, loc, GOAL, state)
                if cost < INF:
                    yield Move(i, GOAL, action, cost)
        for i, loc in enumerate(state):
            if loc != START or not self.occ[i].get(START, 0) & pending:
                continue
            for b in range(self.n_buffers[i]):
                spot = BUFFER + b
                if any(mask & where.get(at, 0) for at, mask in self.conflicts[i][b].items()):
                    continue
                cost, action, _ = self.leg(i, START, spot, state)
                if cost < INF:
                    yield Move(i, spot, action, cost)

    def object_bound(self, i: int, loc: int) -> float:
        """Cheapest cost for object i alone to reach its goal from loc (memoised)."""
        key = (i, loc)
        if key not in self._bounds:
            best = 0.0 if loc == GOAL else self.leg(i, loc, GOAL, None)[0]
            if loc == START:
                for b in range(self.n_buffers[i]):
                    best = min(best, self.leg(i, START, BUFFER + b, None)[0]
                               + self.leg(i, BUFFER + b, GOAL, None)[0])
            self._bounds[key] = best
        return self._bounds[key]

    def heuristic(self, state: State) -> float:
        return sum(self.object_bound(i, loc) for i, loc in enumerate(state))

    @staticmethod
    def apply(state: State, move: Move) -> State:
        return state[:move.obj] + (move.dest,) + state[move.obj + 1:]


@dataclass
class SearchResult:
    cost: float
    moves: list[Move]
    expanded: int


def astar(problem: Problem, start: State | None = None, max_expansions: int | None = None
          ) -> SearchResult:
    """Optimal move sequence from ``start`` to every object at its goal (cost inf if none)."""
    limit = max_expansions or config.expert().planner.max_expansions
    s0 = start if start is not None else problem.start_state()
    goal = (GOAL,) * problem.n
    tie = itertools.count()
    h0 = problem.heuristic(s0)
    frontier = [(h0, 0.0, next(tie), s0)]
    best_g: dict[State, float] = {s0: 0.0}
    parent: dict[State, tuple[State, Move]] = {}
    expanded = 0
    while frontier and h0 < INF:
        _, g, _, state = heapq.heappop(frontier)
        if g > best_g.get(state, INF):
            continue
        if state == goal:
            path = []
            while state in parent:
                state, move = parent[state]
                path.append(move)
            return SearchResult(g, path[::-1], expanded)
        expanded += 1
        if expanded > limit:
            break
        h_state = problem.heuristic(state)
        for move in problem.moves(state):
            nxt = problem.apply(state, move)
            g_next = g + move.cost
            if g_next < best_g.get(nxt, INF) - 1e-9:
                h = h_state - problem.object_bound(move.obj, state[move.obj]) \
                    + problem.object_bound(move.obj, move.dest)
                if h == INF:
                    continue
                best_g[nxt] = g_next
                parent[nxt] = (state, move)
                heapq.heappush(frontier, (g_next + h, g_next, next(tie), nxt))
    return SearchResult(INF, [], expanded)


def exhaustive(problem: Problem, start: State | None = None) -> float:
    """The least total cost over every legal move sequence, by plain enumeration (tests).

    No pruning and no memory: each object moves at most twice (start -> buffer -> goal), so
    sequences are finite and small instances are enumerated in full.
    """
    state = start if start is not None else problem.start_state()
    if all(loc == GOAL for loc in state):
        return 0.0
    best = INF
    for move in problem.moves(state):
        best = min(best, move.cost + exhaustive(problem, problem.apply(state, move)))
    return best


def first_move_costs(problem: Problem) -> tuple[list[tuple[Move, float]], int]:
    """Every legal first move with the least total cost of a sequence that starts with it
    (inf where none finishes), and the nodes that took."""
    s0, out, expanded = problem.start_state(), [], 0
    for move in problem.moves(s0):
        rest = astar(problem, problem.apply(s0, move))
        expanded += rest.expanded
        out.append((move, move.cost + rest.cost))
    return out, expanded


def optimal_moves(costs: list[tuple[Move, float]], total: float) -> list[Move]:
    """The moves of ``first_move_costs``' answer that start an optimal sequence."""
    return [m for m, c in costs if abs(c - total) < 1e-6]


def optimal_first_moves(problem: Problem, total: float) -> tuple[list[Move], int]:
    """Every first move that starts an optimal sequence, and the nodes that took."""
    costs, expanded = first_move_costs(problem)
    return optimal_moves(costs, total), expanded


def object_first_costs(problem: Problem, costs: list[tuple[Move, float]]) -> list[float]:
    """Per object, the least total cost of a plan whose first move is one of its moves
    (inf for an object at its goal or with no first move that finishes): a graded
    target beside the 0/1 optimal-first label."""
    best = [INF] * problem.n
    for move, cost in costs:
        best[move.obj] = min(best[move.obj], cost)
    return best


# --- from a task to a problem --------------------------------------------------------------

@dataclass
class Built:
    """A Problem with the geometry behind it (placements, buffers) for reporting targets."""

    problem: Problem
    starts: list[ea.Placement]
    goals: list[ea.Placement]
    buffers: list[list[ea.Buffer]]
    specs: list[ob.ObjectSpec]

    def placement(self, obj: int, loc: int) -> ea.Placement:
        if loc == START:
            return self.starts[obj]
        if loc == GOAL:
            return self.goals[obj]
        return self.buffers[obj][loc - BUFFER].placement

    def push_ends(self, obj: int, src: int, dst: int) -> tuple[ea.Placement, ea.Placement]:
        """The ends of a straight push of ``obj`` from ``src`` to ``dst``: at the goal the
        object keeps the orientation it is pushed in (``pushed_to``), not the task's goal yaw,
        so the swept footprint is the one the push actor sweeps (buffer spots already keep
        the start orientation)."""
        a, b = self.placement(obj, src), self.placement(obj, dst)
        return (a, ea.pushed_to(self.specs[obj], a, b)) if dst == GOAL else (a, b)


def build_problem(task: Task, geometry: ea.SceneGeometry | None = None,
                  costs: config.Costs | None = None) -> Built:
    """Geometry of a task: graspability, direct paths, occupied goals, buffer spots."""
    geometry = geometry or ea.SceneGeometry(scene_layout(task.scene, task.scene_params))
    cfg, costs = geometry.cfg, costs or config.task().costs
    objs = task.objects
    n = len(objs)
    starts = [geometry.placement(o.spec, o.start, o.start_surface) for o in objs]
    goals = [geometry.placement(o.spec, o.goal, o.goal_surface) for o in objs]
    grasp = [geometry.graspable(o.spec, s) for o, s in zip(objs, starts, strict=True)]
    initial = tuple(GOAL if np.linalg.norm(np.subtract(o.start[:3], o.goal[:3])) <= task.tau
                    else START for o in objs)
    # A goal is taken where the object cannot stand there as the actors would leave it (in
    # every orientation they may: the push actor's and the pick-place actor's goal tests).
    arrive = [ea.arrivals(o.spec, starts[k], goals[k], grasp[k])
              if cfg.goal_orientation == "as_moved" else [goals[k]]
              for k, o in enumerate(objs)]
    occ: list[dict[int, int]] = [{} for _ in range(n)]
    for j in range(n):
        occ[j][START] = sum(1 << k for k in range(n) if k != j and initial[k] != GOAL
                            and all(ea.occupies(starts[j], a, cfg.block_clearance)
                                    for a in arrive[k]))
    buffers: list[list[ea.Buffer]] = [[] for _ in range(n)]
    for j in range(n):
        if occ[j][START] and initial[j] == START:
            others = [((k, START), starts[k]) for k in range(n) if k != j]
            # a goal as occupancy sees it: taken only where every arrival is (before, the
            # task's goal yaw alone let a spot pass that still took the goal as the actors
            # leave it, and the expert moved an occupant "aside" onto its own start forever)
            others += [((k, GOAL), tuple(arrive[k])) for k in range(n)
                       if k != j and initial[k] == START]
            others += [((k, BUFFER + b), buf.placement) for k in range(j)
                       for b, buf in enumerate(buffers[k])]
            avoid = frozenset((k, GOAL) for k in range(n) if occ[j][START] >> k & 1)
            buffers[j] = ea.find_buffers(starts[j], goals[j], others, geometry, grasp[j], costs,
                                         avoid)
    conflicts: list[list[dict[int, int]]] = [[{} for _ in b] for b in buffers]
    for j in range(n):
        for b, buf in enumerate(buffers[j]):
            for k, loc in buf.overlaps:
                conflicts[j][b][loc] = conflicts[j][b].get(loc, 0) | 1 << k
                if loc >= BUFFER:  # the other buffer conflicts with this one too
                    mine = conflicts[k][loc - BUFFER]
                    mine[BUFFER + b] = mine.get(BUFFER + b, 0) | 1 << j
            occ[j][BUFFER + b] = conflicts[j][b].get(GOAL, 0)
    built = Built(Problem(n, grasp, [], [], occ, costs), starts, goals, buffers,
                  [o.spec for o in objs])
    pr = built.problem
    pr.n_buffers = [len(b) for b in buffers]
    pr.conflicts = conflicts
    for j in range(n):
        legs = [(START, GOAL)] + [leg for b in range(len(buffers[j]))
                                  for leg in ((START, BUFFER + b), (BUFFER + b, GOAL))]
        ends = {leg: built.push_ends(j, *leg) for leg in legs}
        pr.direct.append({leg: geometry.direct_path(a, b) for leg, (a, b) in ends.items()})
        pr.feasible.append({leg: ea.feasible_move(grasp[j], a, b)
                            for leg, (a, b) in ends.items()})
    if cfg.path_obstacles == "constraints_and_objects":
        pr.hits = [_path_hits(j, built, geometry) for j in range(n)]
    pr.initial = initial
    return built


def _path_hits(j: int, built: Built, geometry: ea.SceneGeometry) -> dict[Leg, dict[int, int]]:
    """For each of object j's direct legs: which objects, at which location, lie across it."""
    pr = built.problem
    spots = [(k, loc) for k in range(pr.n) if k != j
             for loc in (START, GOAL, *range(BUFFER, BUFFER + pr.n_buffers[k]))]
    out: dict[Leg, dict[int, int]] = {}
    for (src, dst), is_direct in pr.direct[j].items():
        out[(src, dst)] = {}
        if not is_direct:
            continue
        others = [built.placement(k, loc) for k, loc in spots]
        for idx in geometry.path_hits(*built.push_ends(j, src, dst), others):
            k, loc = spots[idx]
            out[(src, dst)][loc] = out[(src, dst)].get(loc, 0) | 1 << k
    return out


# --- the planner's answer ------------------------------------------------------------------

@dataclass
class ExpertPlan:
    """What the expert CLI reports per task, and the labels the dataset stores."""

    ids: list[str]
    cost: float
    lower_bound: float
    expanded: int
    plan_ms: float
    search_ms: float
    steps: list[dict]
    first_objects: list[str]
    select: list[int]
    push: list[int]
    graspable: list[bool]
    direct: list[bool]
    at_goal: list[bool]
    blocked_goals: list[str]
    first_to_buffer: list[str]
    occupants: list[str]
    first_cost: list[float]  # per object: least plan cost moving it first (inf: none; ties off)

    @property
    def feasible(self) -> bool:
        return self.cost < INF

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["cost"] = None if self.cost == INF else self.cost
        out["lower_bound"] = None if self.lower_bound == INF else self.lower_bound
        out["feasible"] = self.feasible
        out["first_cost"] = [None if c == INF else c for c in self.first_cost]
        out["plan_ms"], out["search_ms"] = round(self.plan_ms, 3), round(self.search_ms, 3)
        return out


def _target(built: Built, move: Move) -> list[float]:
    pl = built.placement(move.obj, move.dest)
    return [round(float(v), 4) for v in (*pl.xy, pl.z)]


def plan_task(task: Task, geometry: ea.SceneGeometry | None = None,
              layout: SceneLayout | None = None) -> ExpertPlan:
    """Plan a task optimally and label it; ``geometry`` (or ``layout``) may be shared."""
    t0 = time.perf_counter()
    if geometry is None:
        geometry = ea.SceneGeometry(layout or scene_layout(task.scene, task.scene_params))
    built = build_problem(task, geometry)
    pr = built.problem
    t1 = time.perf_counter()
    result = astar(pr)
    expanded = result.expanded
    first: list[Move] = result.moves[:1]
    first_cost = [INF] * pr.n
    if geometry.cfg.enumerate_ties and result.cost < INF:
        costs, more = first_move_costs(pr)
        first = optimal_moves(costs, result.cost)
        first_cost = object_first_costs(pr, costs)
        expanded += more
    t2 = time.perf_counter()
    ids = [o.id for o in task.objects]
    s0 = pr.start_state()
    steps = [{"object": ids[m.obj], "action": m.action, "to": location_name(m.dest),
              "target": _target(built, m), "cost": m.cost} for m in result.moves]
    first_ids = sorted({ids[m.obj] for m in first}, key=ids.index)
    labels = [pr.leg(i, s0[i], GOAL, s0) if s0[i] != GOAL else (0.0, ea.PUSH, True)
              for i in range(pr.n)]
    blocked = pr.blocked(s0)
    return ExpertPlan(
        ids=ids, cost=result.cost, lower_bound=pr.heuristic(s0), expanded=expanded,
        plan_ms=(t2 - t0) * 1e3, search_ms=(t2 - t1) * 1e3, steps=steps,
        first_objects=first_ids, select=[int(i in first_ids) for i in ids],
        push=[int(lab[1] == ea.PUSH) for lab in labels], graspable=list(pr.graspable),
        direct=[bool(lab[2]) for lab in labels], at_goal=[loc == GOAL for loc in s0],
        blocked_goals=[ids[k] for k in range(pr.n) if blocked >> k & 1 and s0[k] != GOAL],
        first_to_buffer=sorted({ids[m.obj] for m in first if m.dest >= BUFFER}, key=ids.index),
        occupants=[ids[j] for j in range(pr.n) if pr.occ[j].get(START, 0)],
        first_cost=first_cost)
