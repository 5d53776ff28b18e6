"""The paper's Plan baseline (Sec. V-A): the expert's A* on the perceived scene instead of
the meshes, planned once at the start and executed open loop.

Every object is the box its perception points span (footprint = their minimum-area
rectangle, height = top above the perceived support). Plan sees only perception output
(``baselines.PerceivedMasks``) and the constraint layout, which is fixed and known for a
cell; the other baselines and the shared policy interface are in ``baselines``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from coordinator_node.baselines import (
    BaselinePolicy,
    Choice,
    PerceivedMasks,
    PerceivedObject,
    carried_target,
    planner_cfg,
    surface_at,
)
from coordinator_node.episode import PUSH, Scene
from rearrange_common import config
from sim_bridge import expert_actions as ea
from sim_bridge import objects as ob
from sim_bridge.expert import plan_task
from sim_bridge.scenes import SceneLayout, scene_layout
from sim_bridge.tasks import Task, TaskObject

# ObjectSpec insists on a colour and a mass for a box; the planner reads neither.
_PERCEIVED_COLOR = (0.5, 0.5, 0.5, 1.0)
_PERCEIVED_MASS = 1.0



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
        self.cfg = cfg or planner_cfg()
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
