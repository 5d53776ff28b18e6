"""The paper's non-learned baselines (Sec. V-A) as policies of the shared episode loop.

Every baseline decides inside the same closed loop as the learned coordinators (observe ->
match -> decide -> the actors execute -> re-observe), so the differences in the benchmark come
from the decisions alone. Each decision names a perceived current object, push or
pick-place, and a target; the loop asks for the target through ``target_for`` because a
baseline may send an object to free space instead of its goal.

- ``ExpertPolicy`` (Expert, the upper bound): full state and meshes. Every step it plans
  from the simulator's true state with the A* expert (sim_bridge.expert.plan_task) and takes
  the plan's first move that the loop still offers.
- ``ModelPolicy`` (Model): ground-truth ids and meshes, no planner. It picks a random object
  not yet at its goal; if another object occupies that goal it pushes the occupant to a
  random collision-free spot on the same surface, else it moves the object to its goal with
  the expert's action selection (push if not graspable or a direct path exists).
- ``PlanPolicy`` (Plan): the expert's A* on the perceived scene instead of the meshes:
  every object is the box its perception points span (footprint = their minimum-area
  rectangle, height = top above the perceived support), the whole sequence is planned once
  at the start and executed open loop.

Ground truth reaches the Model and Expert policies only through ``GroundTruth`` (in the
benchmark: ``CellTruth`` over the in-process cell); the Plan policy sees only perception
output and the constraint layout, which is fixed and known for a cell.

Perceived and true frames differ (a perceived location is the centre of the voxel solid, a
true pose is the body origin), so a target computed on true geometry is carried over as a
displacement: perceived location now + (true target - true pose now). A goal target is the
perceived goal object nearest to the true goal position.
"""

from __future__ import annotations

import abc
import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

from coordinator_node.episode import PUSH, Scene
from rearrange_common import config
from sim_bridge import expert_actions as ea
from sim_bridge import geometry2d as g2
from sim_bridge import objects as ob
from sim_bridge.expert import plan_task
from sim_bridge.scenes import SceneLayout, scene_layout
from sim_bridge.tasks import Task, TaskObject

BASELINES = ("model", "plan", "expert")
# ObjectSpec insists on a colour and a mass for a box; the planner reads neither.
_PERCEIVED_COLOR = (0.5, 0.5, 0.5, 1.0)
_PERCEIVED_MASS = 1.0


# --- what the baselines may see ----------------------------------------------------------

class GroundTruth(Protocol):
    """Full state, for the baselines the paper gives it (Model, Expert)."""

    def task(self) -> Task: ...

    def poses(self) -> dict[str, tuple[float, ...]]: ...


class CellTruth:
    """Ground truth of an InProcessCell's loaded task, read when a decision is made (the task
    is loaded by run_sim_episode after the policy was made)."""

    def __init__(self, cell: Any) -> None:
        self.cell = cell

    def task(self) -> Task:
        return self.cell.loaded.task

    def poses(self) -> dict[str, tuple[float, ...]]:
        return self.cell.true_poses()


class PerceivedObject(Protocol):
    """What Plan reads of perception's ObjectObservation: the object's points and support."""

    points: np.ndarray
    centroid: np.ndarray
    support_z: float


class PerceivedMasks(Protocol):
    """Perception's per-object output behind the loop's Scenes, in the same order."""

    def current(self) -> Sequence[PerceivedObject]: ...

    def goal(self) -> Sequence[PerceivedObject]: ...


class CellMasks:
    """The last observation and the goal observation of an InProcessCell."""

    def __init__(self, cell: Any) -> None:
        self.cell = cell

    def current(self) -> Sequence[PerceivedObject]:
        return self.cell.last.objects

    def goal(self) -> Sequence[PerceivedObject]:
        return self.cell.goal_observation.objects


# --- geometry shared by the baselines ------------------------------------------------------

def surface_at(layout: SceneLayout, xy: Sequence[float], bottom: float, tol: float
               ) -> str | None:
    """The support surface an object with its centre at ``xy`` and its lowest point at
    ``bottom`` rests on: the closest in height within ``tol`` whose region (grown by the
    placement margin, which pushes may eat into) holds the centre outside its keep-outs.
    The closest, not the first, because a bin floor lies 1 cm above the table around it."""
    grow = config.scenes().common.surface_margin
    point = np.asarray(xy, dtype=float)[:2]
    best: tuple[float, str] | None = None
    for s in layout.surfaces:
        dz = abs(s.z - bottom)
        if dz > tol or not s.contains_point(point, grow):
            continue
        if any(g2.contains(hole, point[None])[0] for hole in s.holes):
            continue
        if best is None or dz < best[0]:
            best = (dz, s.name)
    return None if best is None else best[1]


def current_task(task: Task, poses: dict[str, Sequence[float]], layout: SceneLayout) -> Task:
    """The true state as a task to plan from: every object starts where it stands now, on
    the surface it rests on (None if it fell off every surface)."""
    tol = config.scenes().sampler.level_tolerance
    objects = []
    for o in task.objects:
        pose = tuple(float(v) for v in poses[o.id])
        bottom = pose[2] - ob.bottom_offset(o.spec, pose[3:7])
        objects.append(TaskObject(o.id, o.spec, pose, o.goal,
                                  surface_at(layout, pose[:2], bottom, tol), o.goal_surface))
    return Task(task.scene, task.scene_params, objects, task.tau, task.seed, task.version,
                dict(task.meta))


def nearest_assignment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Index into ``b`` of each point of ``a``: one-to-one, least total distance (a true
    object to the perceived object nearest its position); -1 where ``b`` ran out."""
    out = -np.ones(len(a), dtype=np.int64)
    if len(a) == 0 or len(b) == 0:
        return out
    cost = np.linalg.norm(np.asarray(a)[:, None, :3] - np.asarray(b)[None, :, :3], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    out[rows] = cols
    return out


def carried_target(perceived: np.ndarray, true_now: Sequence[float],
                   true_target: Sequence[float]) -> np.ndarray:
    """A target planned in the true frame, for an object perceived at ``perceived``: the same
    displacement from where it is seen (the orientation is kept, so the offset between the
    perceived location and the body origin is too)."""
    return np.asarray(perceived, dtype=float) + (np.asarray(true_target[:3], dtype=float)
                                                 - np.asarray(true_now[:3], dtype=float))


def free_spots(geometry: ea.SceneGeometry, moving: ea.Placement, surface: str,
               obstacles: Sequence[ea.Placement]) -> np.ndarray:
    """Grid spots (expert.yaml buffer_grid) of ``surface`` where ``moving``'s footprint fits
    on the surface, off its keep-outs and at least buffer_clearance from every obstacle at an
    overlapping height (exact in the plane, through Minkowski differences)."""
    if surface not in geometry.surfaces:
        return np.zeros((0, 2))
    s, pts = geometry.surfaces[surface], geometry.grid(surface)
    if len(pts) == 0:
        return np.zeros((0, 2))
    local = moving.polygon - moving.xy
    corners = (pts[:, None, :] + local[None]).reshape(-1, 2)
    keep = g2.contains(s.polygon, corners).reshape(len(pts), -1).all(axis=1)
    for hole in s.holes:
        keep &= ~g2.contains(ea.minkowski_offsets(hole, local, 0.0), pts)
    height, clr = moving.top - moving.bottom, geometry.cfg.buffer_clearance
    for o in obstacles:
        if o.bottom < s.z + height and o.top > s.z:
            keep &= ~g2.contains(ea.minkowski_offsets(o.polygon, local, clr), pts)
    return pts[keep]


def expert_push(geometry: ea.SceneGeometry, spec: ob.ObjectSpec, src: ea.Placement,
                dst: ea.Placement) -> bool:
    """The expert's action selection (paper Sec. IV-E): push if the object is not graspable
    or a direct pushing path exists, else pick-place."""
    return ea.action_of(geometry.graspable(spec, src),
                        geometry.direct_path(src, ea.pushed_to(spec, src, dst))) == PUSH


# --- the policies --------------------------------------------------------------------------

@dataclass(frozen=True)
class Choice:
    """One baseline decision: perceived current index, action, target (None: the matched
    goal) and why, for the episode record."""

    index: int
    push: bool
    target: np.ndarray | None
    note: str


class BaselinePolicy(abc.ABC):
    """Policy protocol of the episode loop around ``decide``: remembers the last choice so
    that ``target_for`` can hand its target to the loop, and keeps a history of choices."""

    name = "baseline"

    def __init__(self) -> None:
        self._last: Choice | None = None
        self.history: list[dict] = []

    @abc.abstractmethod
    def decide(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> Choice:
        """The next decision; ``movable`` marks the objects the loop offers."""

    def choose(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> tuple[int, bool, float, float]:
        choice = self.decide(scene, goal, correspondence, np.asarray(movable, dtype=bool))
        self._last = choice
        self.history.append({
            "object": scene.objects[choice.index].id, "push": choice.push, "note": choice.note,
            "target": None if choice.target is None
            else [round(float(v), 4) for v in choice.target]})
        return choice.index, choice.push, 1.0, 1.0 if choice.push else 0.0

    def target_for(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
                   index: int) -> np.ndarray | None:
        last = self._last
        if last is None or last.index != index:
            return None
        return last.target


class _GeometryCache:
    """One SceneGeometry per constraint layout (it memoises placements and grids)."""

    def __init__(self, cfg: config.ExpertPlanner) -> None:
        self.cfg = cfg
        self._key: str | None = None
        self._geometry: ea.SceneGeometry | None = None

    def get(self, scene: str, params: dict) -> ea.SceneGeometry:
        key = json.dumps([scene, params], sort_keys=True, default=str)
        if key != self._key or self._geometry is None:
            self._geometry = ea.SceneGeometry(scene_layout(scene, params), self.cfg)
            self._key = key
        return self._geometry


def _planner_cfg() -> config.ExpertPlanner:
    """The expert's planner settings, without the tie enumeration that only labels need
    (a baseline acts on one optimal sequence), and no buffer spot beyond the actor's
    push.max_distance_from_base (it refuses a push further out)."""
    planner = config.expert().planner
    return dataclasses.replace(planner, enumerate_ties=False,
                               buffer_max_distance=config.actors().push.max_distance_from_base)


class _TruthPolicy(BaselinePolicy):
    """Shared by Model and Expert: the true state and its mapping to the perceived objects."""

    def __init__(self, truth: GroundTruth, cfg: config.ExpertPlanner | None = None) -> None:
        super().__init__()
        self.truth = truth
        self._geometries = _GeometryCache(cfg or _planner_cfg())

    def _state(self, scene: Scene, goal: Scene
               ) -> tuple[Task, ea.SceneGeometry, np.ndarray, np.ndarray]:
        """(true state as a task, geometry, perceived current index of each true object,
        perceived goal index of each true object's goal)."""
        task = self.truth.task()
        geometry = self._geometries.get(task.scene, task.scene_params)
        now = current_task(task, self.truth.poses(), geometry.layout)
        current = nearest_assignment(np.array([o.start[:3] for o in now.objects]),
                                     np.array([o.z for o in scene.objects]))
        goals = nearest_assignment(np.array([o.goal[:3] for o in now.objects]),
                                   np.array([o.z for o in goal.objects]))
        return now, geometry, current, goals

    def _to_goal(self, now: Task, geometry: ea.SceneGeometry, k: int, i: int, g: int,
                 goal: Scene, note: str) -> Choice:
        """Object k (perceived i) to its goal (perceived goal g) by the expert's rule."""
        o = now.objects[k]
        src = geometry.placement(o.spec, o.start, o.start_surface)
        dst = geometry.placement(o.spec, o.goal, o.goal_surface)
        target = np.asarray(goal.objects[g].z, dtype=float) if g >= 0 else None
        return Choice(i, expert_push(geometry, o.spec, src, dst), target, note)


class ExpertPolicy(_TruthPolicy):
    """Expert: re-plans optimally from the true state every step (closed loop)."""

    name = "expert"

    def decide(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> Choice:
        now, geometry, current, goals = self._state(scene, goal)
        plan = plan_task(now, geometry)
        ids = [o.id for o in now.objects]
        # The plan's first move, unless the loop withholds that object (its last action
        # failed and nothing changed since): then the plan's next move on an offered object
        # whose goal is free now (a later move may count on the withheld one clearing it).
        for n, step in enumerate(plan.steps):
            k = ids.index(step["object"])
            i = int(current[k])
            if i < 0 or not movable[i]:
                continue
            if n > 0 and step["to"] == "goal" and _goal_taken(now, geometry, k):
                continue
            if step["to"] == "goal":
                target = np.asarray(goal.objects[goals[k]].z, dtype=float) \
                    if goals[k] >= 0 else None
            else:
                target = carried_target(scene.objects[i].z, now.objects[k].start,
                                        step["target"])
            return Choice(i, step["action"] == PUSH, target,
                          f"plan step {n} of {len(plan.steps)}: {step['object']} to "
                          f"{step['to']} (plan cost {plan.cost:g})")
        # No feasible plan (an object fell where it cannot be brought back from) or none of
        # its objects offered: the first misplaced offered object straight to its goal.
        k = _first_misplaced(now, current, movable)
        return self._to_goal(now, geometry, k, int(current[k]), int(goals[k]), goal,
                             f"no plan step offered (plan cost {plan.cost:g}): "
                             f"{ids[k]} straight to its goal")


def _goal_taken(now: Task, geometry: ea.SceneGeometry, k: int) -> bool:
    """Whether another object stands on object k's goal now (the expert's own test)."""
    o = now.objects[k]
    dst = geometry.placement(o.spec, o.goal, o.goal_surface)
    return any(ea.occupies(geometry.placement(other.spec, other.start, other.start_surface),
                           dst, geometry.cfg.block_clearance)
               for m, other in enumerate(now.objects) if m != k)


def _first_misplaced(now: Task, current: np.ndarray, movable: np.ndarray) -> int:
    """The first true object away from its goal that the loop offers (else the first
    offered one): a fallback when a baseline has nothing better."""
    offered = [k for k in range(len(now.objects)) if current[k] >= 0 and movable[current[k]]]
    away = [k for k in offered if _away(now.objects[k], now.tau)]
    return (away or offered or [0])[0]


def _away(o: TaskObject, tau: float) -> bool:
    return float(np.linalg.norm(np.subtract(o.start[:3], o.goal[:3]))) > tau


class ModelPolicy(_TruthPolicy):
    """Model: a random misplaced object; clear its goal first if another object occupies it."""

    name = "model"

    def __init__(self, truth: GroundTruth, seed: int = 0,
                 cfg: config.ExpertPlanner | None = None) -> None:
        super().__init__(truth, cfg)
        self.rng = np.random.default_rng(seed)

    def decide(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> Choice:
        now, geometry, current, goals = self._state(scene, goal)
        objs, n = now.objects, len(now.objects)
        here = [geometry.placement(o.spec, o.start, o.start_surface) for o in objs]
        there = [geometry.placement(o.spec, o.goal, o.goal_surface) for o in objs]

        def offered(k: int) -> bool:
            return bool(current[k] >= 0 and movable[current[k]])

        away = [k for k in range(n) if _away(objs[k], now.tau)]
        pool = [k for k in away if offered(k)] or away \
            or [k for k in range(n) if offered(k)] or list(range(n))
        clearance = geometry.cfg.block_clearance
        # One random target per step; the permutation only matters when the loop withholds
        # the object the first draw would move (its last action failed).
        plans = []
        for k in self.rng.permutation(pool):
            k = int(k)
            occupants = [j for j in range(n) if j != k
                         and ea.occupies(here[j], there[k], clearance)]
            if occupants:
                plans.append((next((j for j in occupants if offered(j)), occupants[0]), k))
            else:
                plans.append((k, k))
        mover, target_of = next((p for p in plans if offered(p[0])), plans[0])
        i = int(current[mover])
        if mover == target_of:
            return self._to_goal(now, geometry, mover, i, int(goals[mover]), goal,
                                 f"{objs[mover].id}: goal free, to its goal")
        spot = self._free_spot(geometry, mover, here, there[target_of])
        if spot is None:  # nowhere to put it: try its own goal instead
            return self._to_goal(now, geometry, mover, i, int(goals[mover]), goal,
                                 f"{objs[mover].id} occupies {objs[target_of].id}'s goal but "
                                 "has no free spot: to its own goal")
        pl, push = spot
        target = carried_target(scene.objects[i].z, objs[mover].start, pl.pose[:3])
        return Choice(i, push, target, f"{objs[mover].id} occupies {objs[target_of].id}'s "
                                       f"goal: to free space {np.round(pl.xy, 3).tolist()}")

    def _free_spot(self, geometry: ea.SceneGeometry, j: int, here: list[ea.Placement],
                   freed: ea.Placement) -> tuple[ea.Placement, bool] | None:
        """A random collision-free, reachable spot for object j on its own surface, clear of
        the other objects and of the goal it must free; one with a direct pushing path
        within the push actor's radius (actors.yaml push.max_distance_from_base: farther it
        refuses) if any of the first buffer_candidates examined has one (then push), else
        the first valid one, by the expert's rule."""
        push_radius = config.actors().push.max_distance_from_base
        src = here[j]
        spec = self.truth.task().objects[j].spec
        surface = src.surface if src.surface in geometry.surfaces else freed.surface
        if surface not in geometry.surfaces:
            return None
        pts = free_spots(geometry, src, surface,
                         [pl for m, pl in enumerate(here) if m != j] + [freed])
        s = geometry.surfaces[surface]
        fallback: ea.Placement | None = None
        examined = 0
        for m in self.rng.permutation(len(pts)):
            if examined >= geometry.cfg.buffer_candidates:
                break
            pl = ea.moved(src, pts[m], s)
            if not geometry.reachable(pl):
                continue
            if not geometry.convex[surface] and not s.contains_footprint(pl.polygon):
                continue
            examined += 1
            if np.linalg.norm(pl.xy) <= push_radius and geometry.direct_path(src, pl):
                return pl, True
            if fallback is None:
                fallback = pl
        if fallback is None:
            return None
        return fallback, ea.action_of(geometry.graspable(spec, src), False) == PUSH


# --- Plan: A* on the perceived scene, open loop --------------------------------------------

@dataclass(frozen=True)
class PerceivedBox:
    """An object as Plan sees it: the box its points span, standing on its support."""

    xy: np.ndarray
    yaw: float  # of the long side
    length: float
    width: float
    bottom: float
    height: float


def perceived_box(points: np.ndarray, support_z: float, min_size: float) -> PerceivedBox:
    """The minimum-area rectangle (OpenCV) of the points in the table plane, from the
    support up to the highest point; no side below ``min_size`` (one voxel: finer is below
    what perception resolves)."""
    import cv2

    pts = np.asarray(points, dtype=float)
    (cx, cy), (a, b), angle = cv2.minAreaRect(pts[:, :2].astype(np.float32))
    yaw = float(np.radians(angle))
    if b > a:
        a, b, yaw = b, a, yaw + np.pi / 2
    height = float(pts[:, 2].max()) - float(support_z)
    return PerceivedBox(np.array([cx, cy], dtype=float), yaw, max(float(a), min_size),
                        max(float(b), min_size), float(support_z), max(height, min_size))


def _box_pose(box: PerceivedBox) -> tuple[float, ...]:
    quat = Rotation.from_euler("z", box.yaw).as_quat()
    return (float(box.xy[0]), float(box.xy[1]), box.bottom + box.height / 2,
            *(float(q) for q in quat))


def perceived_task(current: Sequence[PerceivedObject], goal: Sequence[PerceivedObject],
                   correspondence: np.ndarray, layout: SceneLayout, tau: float
                   ) -> tuple[Task, list[int]]:
    """The task Plan plans: one box per matched object (id ``goal_j``), sized by the larger
    of its start and goal views (either may be partly occluded), at the perceived poses and
    on the surfaces under the perceived supports; with the goal index of each task object."""
    g = config.perception().geometry
    voxel = g.object_grid_side_m / g.grid
    tol = g.support_tolerance_m
    objects, goal_index = [], []
    for i, j in enumerate(correspondence):
        if j < 0:
            continue
        a = perceived_box(current[i].points, current[i].support_z, voxel)
        b = perceived_box(goal[j].points, goal[j].support_z, voxel)
        dims = (max(a.length, b.length), max(a.width, b.width), max(a.height, b.height))
        spec = ob.ObjectSpec(f"goal_{j}", "box", dims=dims, color=_PERCEIVED_COLOR,
                             mass=_PERCEIVED_MASS)
        a = dataclasses.replace(a, height=dims[2])
        b = dataclasses.replace(b, height=dims[2])
        objects.append(TaskObject(f"goal_{j}", spec, _box_pose(a), _box_pose(b),
                                  surface_at(layout, a.xy, a.bottom, tol),
                                  surface_at(layout, b.xy, b.bottom, tol)))
        goal_index.append(int(j))
    return Task(layout.name, layout.params, objects, tau), goal_index


@dataclass(frozen=True)
class PlannedStep:
    """One move of Plan's sequence: the object (by its matched goal), action, target (None:
    its goal) and the location name the planner gave it."""

    goal_index: int
    push: bool
    target: np.ndarray | None
    to: str


class PlanPolicy(BaselinePolicy):
    """Plan: the expert's A* once, on boxes from the perception masks; then open loop.

    The planned moves are executed in order, an object known by its matched goal. A move
    whose object the loop does not offer (it is within tau of its goal already, or its last
    action failed) is passed over, never re-planned. When the sequence is spent and objects
    are still away, they are sent straight to their goals in turn (the plan's order,
    round robin, so one refused object does not take every remaining step) with the action
    the plan gave each one's last goal move (no new search): what an open-loop executor can
    do without a planner.
    """

    name = "plan"

    def __init__(self, masks: PerceivedMasks, scene: str, scene_params: dict,
                 cfg: config.ExpertPlanner | None = None, tau: float | None = None) -> None:
        super().__init__()
        self.masks = masks
        self.layout = scene_layout(scene, scene_params)
        self.cfg = cfg or _planner_cfg()
        self.tau = tau or config.task().success.tau_m
        self.steps: list[PlannedStep] | None = None
        self.finish: dict[int, bool] = {}  # goal index -> push? for the moves after the plan
        self.plan_cost: float | None = None
        self.plan_ms = 0.0
        self._next = 0
        self._turn = -1  # position in the plan's goal order of the last object sent after it

    def make_plan(self, scene: Scene, correspondence: np.ndarray) -> None:
        """Plan the whole sequence from the first observation (and the goal's)."""
        current, goal = self.masks.current(), self.masks.goal()
        task, goal_index = perceived_task(current, goal, correspondence, self.layout, self.tau)
        plan = plan_task(task, ea.SceneGeometry(self.layout, self.cfg))
        self.plan_cost, self.plan_ms = plan.cost, plan.plan_ms
        index = {oid: k for k, oid in enumerate(plan.ids)}
        where = {int(j): i for i, j in enumerate(correspondence) if j >= 0}
        self.steps, self.finish = [], {}
        for step in plan.steps:
            k = index[step["object"]]
            j, push = goal_index[k], step["action"] == PUSH
            target = None
            if step["to"] == "goal":
                self.finish[j] = push
            else:
                target = carried_target(scene.objects[where[j]].z, task.objects[k].start,
                                        step["target"])
            self.steps.append(PlannedStep(j, push, target, step["to"]))
        for k in range(len(plan.ids)):  # unplanned (at its goal, or no plan): direct action
            self.finish.setdefault(goal_index[k], bool(plan.push[k]))

    def decide(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> Choice:
        if self.steps is None:
            self.make_plan(scene, correspondence)
        assert self.steps is not None
        where = {int(j): i for i, j in enumerate(correspondence) if j >= 0}
        while self._next < len(self.steps):
            step = self.steps[self._next]
            self._next += 1
            i = where.get(step.goal_index)
            if i is not None and movable[i]:
                return Choice(i, step.push, step.target,
                              f"plan step {self._next - 1} of {len(self.steps)}: to "
                              f"{step.to} (plan cost {self.plan_cost:g})")
        order = list(self.finish)  # goal indices in the plan's order
        n = len(order)
        for step in range(1, n + 1):
            turn = (self._turn + step) % n
            i = where.get(order[turn])
            if i is not None and movable[i]:
                self._turn = turn
                return Choice(i, self.finish[order[turn]], None,
                              "plan spent: straight to its goal")
        i = int(np.flatnonzero(movable)[0]) if movable.any() else 0
        return Choice(i, True, None, "plan spent, object unplanned: pushed to its goal")


def make_baseline(method: str, cell: Any, task: Task, seed: int) -> BaselinePolicy:
    """A fresh baseline policy for one episode of ``task`` in an InProcessCell (Plan keeps
    its sequence and Model its random stream per episode)."""
    if method == "expert":
        return ExpertPolicy(CellTruth(cell))
    if method == "model":
        return ModelPolicy(CellTruth(cell), seed)
    if method == "plan":
        return PlanPolicy(CellMasks(cell), task.scene, task.scene_params, tau=task.tau)
    raise ValueError(f"method {method!r} is not a baseline (known: {', '.join(BASELINES)})")
