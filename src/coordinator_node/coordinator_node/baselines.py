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
  at the start and executed open loop (``plan_baseline``).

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

from coordinator_node.episode import PUSH, Scene
from rearrange_common import config
from sim_bridge import expert_actions as ea
from sim_bridge import geometry2d as g2
from sim_bridge import objects as ob
from sim_bridge.expert import plan_task
from sim_bridge.scenes import SceneLayout, scene_layout
from sim_bridge.tasks import Task, TaskObject

BASELINES = ("model", "plan", "expert")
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


def planner_cfg() -> config.ExpertPlanner:
    """The expert's planner settings, without the tie enumeration that only labels need
    (a baseline acts on one optimal sequence), no buffer spot beyond the actor's
    push.max_distance_from_base (it refuses a push further out), and none within tau of
    where the object stands (the push actor answers such a spot reached before it moves
    the object, and the re-planned expert sent a tuna can to the same spot 2 cm away in
    ten steps running)."""
    planner = config.expert().planner
    return dataclasses.replace(planner, enumerate_ties=False,
                               buffer_max_distance=config.actors().push.max_distance_from_base,
                               buffer_min_distance=config.task().success.tau_m)


class _TruthPolicy(BaselinePolicy):
    """Shared by Model and Expert: the true state and its mapping to the perceived objects."""

    def __init__(self, truth: GroundTruth, cfg: config.ExpertPlanner | None = None) -> None:
        super().__init__()
        self.truth = truth
        self._geometries = _GeometryCache(cfg or planner_cfg())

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

        # Only objects the loop offers: it withholds one the actor refused until the scene
        # changes, and insisting on it (bins: an object whose goal the actor found taken,
        # free by the meshes) spun one step through 632 refusals to the episode's timeout.
        away = [k for k in range(n) if _away(objs[k], now.tau)]
        pool = [k for k in away if offered(k)] or [k for k in range(n) if offered(k)] \
            or away or list(range(n))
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
        chosen = next((p for p in plans if offered(p[0])), None)
        # No drawn occupant is offered: the first target itself, to its goal (taken where
        # its plan names another mover)
        blocked = chosen is None and plans[0][0] != plans[0][1]
        mover, target_of = chosen or (plans[0][1], plans[0][1])
        i = int(current[mover])
        if mover == target_of:
            return self._to_goal(now, geometry, mover, i, int(goals[mover]), goal,
                                 f"{objs[mover].id}: its goal's occupant is not offered, to its "
                                 "goal" if blocked else f"{objs[mover].id}: goal free, to its goal")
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


def make_baseline(method: str, cell: Any, task: Task, seed: int) -> BaselinePolicy:
    """A fresh baseline policy for one episode of ``task`` in an InProcessCell (Plan keeps
    its sequence and Model its random stream per episode)."""
    if method == "expert":
        return ExpertPolicy(CellTruth(cell))
    if method == "model":
        return ModelPolicy(CellTruth(cell), seed)
    if method == "plan":
        from coordinator_node.plan_baseline import PlanPolicy  # it imports this module

        return PlanPolicy(CellMasks(cell), task.scene, task.scene_params, tau=task.tau)
    raise ValueError(f"method {method!r} is not a baseline (known: {', '.join(BASELINES)})")
