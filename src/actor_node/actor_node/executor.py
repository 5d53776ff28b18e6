"""The actor's ROS-free core: execute one coordinator decision (object, action, target) on a
``Robot``, with progress feedback and cancel, refusing what it cannot do safely.

The ROS node wraps this: it turns the ExecuteDecision goal into the object's points, the
constraint points and the target, gives a ``Robot`` backed by the FollowJointTrajectory /
Grasp / Move actions and an ``Observe`` backed by the camera and perception, and reports the
``ActionResult``. Every input is checked first (a NaN target or an empty cloud is refused
with a message, before anything moves), the constraint cloud becomes the FCL height map, and
the action goes to the pick-place or the push executor.

The other objects are obstacles to the arm as much as the constraints are, but not the same
kind of thing to the object: a support, a step or a wall is a constraint, another object in
the way blocks a push or occupies a goal. Given apart (``object_points``), they are added to
the arm's height map and also kept in their own, for those checks; merged into
``constraint_points`` they are treated as constraints.

Where the decision carries the matched goal object (its points and the location the
coordinator has for it), the actor aims at the goal summarised as it summarises the object it
moves (``aim_at_goal``): perception's location is the centre of the voxel solid, the actor's
the centre of the footprint rectangle, and on a mug the two are a centimetre apart towards
different sides at different yaws. A target off the goal (a spot aside, a slack spot) keeps
its offset from it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from actor_node import pointcloud as pc
from actor_node.action_result import ActionResult
from actor_node.collision import Box, ConstraintScene
from actor_node.gsp import GraspStabilityPredictor
from actor_node.motion import Motion, Progress, translate
from actor_node.occlusion import Shadows
from actor_node.pick_place import PickPlace
from actor_node.pushing import Push
from actor_node.robot import Observe, Robot
from actor_node.trajectories import PlanningError
from rearrange_common import config
from rearrange_common.content_cache import ContentCache, content_key

ACTIONS = ("pick_place", "push")


@dataclass
class Decision:
    """What the coordinator decided, in the base frame."""

    action: str  # "pick_place" | "push"
    target: np.ndarray  # (3,) goal location of the object
    object_points: np.ndarray  # (N, 3) the object as perceived when deciding
    goal_points: np.ndarray | None = None  # (M, 3) the matched goal object, when available
    goal_centroid: np.ndarray | None = None  # (3,) its location as the coordinator has it


def scenes_for(constraint_points: np.ndarray,
               object_points: Mapping[str, np.ndarray] | Sequence[np.ndarray] | None = None
               ) -> tuple[ConstraintScene, ConstraintScene | None, ConstraintScene | None]:
    """(everything the arm must miss, the constraints alone, the other objects) as height
    maps; without ``object_points`` the last two are None (see the module doc). The other
    objects get one height map each, its columns named after the object (by id where given
    as a mapping), so that a refusal names the one in the way.

    The maps are kept for the same points (``content_cache``): a refused decision moves
    nothing, and the coordinator's next one in the same step comes with the same
    observation. They are shared: callers read them and never change them."""
    constraints = np.asarray(constraint_points, dtype=float).reshape(-1, 3)
    settings = _settings_key()
    if object_points is None:
        return _SCENES.get(content_key(settings, constraints),
                           lambda: (ConstraintScene.from_points(constraints), None, None))
    named = dict(object_points) if isinstance(object_points, Mapping) else \
        {f"object {k}": o for k, o in enumerate(object_points)}
    named = {k: np.asarray(o, dtype=float).reshape(-1, 3) for k, o in named.items()}
    walls = content_key(settings, constraints)
    keys = {k: content_key(walls, o) for k, o in named.items()}  # each cloud hashed once
    parts = {k: _OBJECT_PARTS.get(keys[k], lambda o=o: _object_parts(o, constraints))
             for k, o in named.items()}
    key = content_key(walls, *[x for k in named for x in (k, keys[k])])
    return _SCENES.get(key, lambda: _build_scenes(constraints, parts))


_SCENES: ContentCache[tuple] = ContentCache(8)
_OBJECT_PARTS: ContentCache[tuple] = ContentCache(64)


def _settings_key() -> bytes:
    """What the height maps depend on besides the points: the settings they are built with
    (a test or a tool may change them within one process)."""
    return content_key(config.actors().collision, config.actors().points,
                       config.cell().workspace.table_height)


def _object_parts(points: np.ndarray, constraints: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Box]]:
    """One other object's share of the maps: (its points without strays, the points it
    keeps, those that bled onto a constraint, its columns, unnamed)."""
    # Strays are mixed-depth pixels at a silhouette, nothing solid: three of them 3 cm up
    # between a bottle and a tray became a "constraint" column that refused every push of
    # the tray (tabletop-7). They are dropped, not turned into obstacles.
    solid = pc.drop_strays(points)
    # A piece detached from an object's points that lies on a constraint is what its mask
    # bled onto (a wall): it counts as a constraint, not as that object (which would
    # "occupy" goals by the wall). A piece with no constraint near it is the object's own.
    kept, detached = pc.split_detached(solid)
    on_wall = pc.bled_onto(detached, constraints)
    own = np.concatenate([kept, detached[~on_wall]])
    return solid, own, detached[on_wall], ConstraintScene.from_points(own, slab=False).boxes


def _build_scenes(constraints: np.ndarray, parts: Mapping[str, tuple]
                  ) -> tuple[ConstraintScene, ConstraintScene, ConstraintScene]:
    scene = _owned_columns(ConstraintScene.from_points(
        np.concatenate([constraints, *(p[0] for p in parts.values())])),
        {k: p[0] for k, p in parts.items()})
    support = ConstraintScene.from_points(
        np.concatenate([constraints, *(p[2] for p in parts.values())]))
    others = ConstraintScene([Box(name, b.pose, b.half) for name, p in parts.items()
                              for b in p[3]])
    return scene, support, others


def _owned_columns(scene: ConstraintScene, named: Mapping[str, np.ndarray],
                   band: float = 0.01) -> ConstraintScene:
    """``scene`` with each column whose top an object's points make (points inside its
    footprint within ``band`` of its top) named "<object> <column>": the arm's refusals
    then say which object is in the way ("panda_hand hits object_2 column_42_155"), and the
    coordinator can move it; columns stay unique, as ``without`` drops them by name."""
    columns = [b for b in scene.boxes if b.name.startswith("column")]
    if not columns or not named:
        return scene
    centre = np.array([b.pose[:3, 3] for b in columns])
    half = np.array([b.half for b in columns])
    top = centre[:, 2] + half[:, 2]
    counts = np.zeros((len(named), len(columns)), dtype=int)
    for k, pts in enumerate(named.values()):
        if not len(pts):
            continue
        lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
        near = np.flatnonzero(np.all(centre[:, :2] + half[:, :2] >= lo, axis=1)
                              & np.all(centre[:, :2] - half[:, :2] <= hi, axis=1))
        c, h = centre[near], half[near]
        inside = (np.abs(pts[None, :, 0] - c[:, None, 0]) <= h[:, None, 0]) \
            & (np.abs(pts[None, :, 1] - c[:, None, 1]) <= h[:, None, 1]) \
            & (pts[None, :, 2] >= top[near, None] - band)
        counts[k, near] = inside.sum(axis=1)
    owners = list(named)
    best = counts.argmax(axis=0)
    scene.rename({b.name: f"{owners[best[c]]} {b.name}" for c, b in enumerate(columns)
                  if counts[best[c], c] > 0})
    return scene


def aim_at_goal(decision: Decision, settings: config.ActorPoints | None = None
                ) -> tuple[np.ndarray, np.ndarray | None]:
    """(target, goal points) in the actor's terms: the goal object's footprint centre plus
    the target's offset from the goal's location as the coordinator has it, and the goal's
    points moved by that offset (where the object is to end up, for the push's MSE and the
    placing turn). Without the goal's location the target and points are taken as given."""
    target = np.asarray(decision.target, dtype=float)
    if decision.goal_points is None or len(decision.goal_points) == 0:
        return target, None
    goal = np.asarray(decision.goal_points, dtype=float)
    if decision.goal_centroid is None:
        return target, goal
    try:
        est = pc.estimate(goal, settings=settings)
    except ValueError:  # too few goal points to summarise: the target as given
        return target, None
    offset = target[:2] - np.asarray(decision.goal_centroid, dtype=float)[:2]
    aim = target.copy()
    aim[:2] = est.xy + offset
    moved = goal.copy()
    moved[:, :2] += offset
    return aim, moved


class Actor:
    """Runs decisions; one kinematic model, trajectory generator and GSP for all of them."""

    def __init__(self, gsp: GraspStabilityPredictor | None = None, load_gsp: bool = True,
                 observe_q=None) -> None:
        self.motion = Motion()
        if gsp is None and load_gsp:
            gsp = GraspStabilityPredictor.load()
        self.pick_place = PickPlace(self.motion, gsp, observe_q)
        self.push = Push(self.motion, observe_q)
        self.workspace = config.cell().workspace

    def validate(self, decision: Decision) -> str | None:
        """Why a decision cannot even be attempted, or None."""
        if decision.action not in ACTIONS:
            return f"unknown action {decision.action!r} (expected one of {list(ACTIONS)})"
        target = np.asarray(decision.target, dtype=float)
        if target.shape not in ((2,), (3,)) or not np.all(np.isfinite(target)):
            return f"target {decision.target!r} is not 2 or 3 finite numbers"
        ws = self.workspace
        if not (ws.x[0] <= target[0] <= ws.x[1] and ws.y[0] <= target[1] <= ws.y[1]):
            return (f"target {np.round(target, 3).tolist()} lies outside the workspace "
                    f"x {list(ws.x)}, y {list(ws.y)}")
        pts = np.asarray(decision.object_points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3:
            return f"object points have shape {pts.shape}, expected (N, 3)"
        if int(np.all(np.isfinite(pts), axis=1).sum()) < 20:
            return "fewer than 20 valid object points: the object is not seen"
        if decision.goal_points is not None:
            goal = np.asarray(decision.goal_points, dtype=float)
            if goal.ndim != 2 or goal.shape[1] != 3:
                return f"goal points have shape {goal.shape}, expected (M, 3)"
        if decision.goal_centroid is not None:
            c = np.asarray(decision.goal_centroid, dtype=float)
            if c.shape != (3,) or not np.all(np.isfinite(c)):
                return f"goal location {decision.goal_centroid!r} is not 3 finite numbers"
        return None

    def execute(self, decision: Decision, robot: Robot, constraint_points: np.ndarray,
                observe: Observe | None = None, rng: np.random.Generator | None = None,
                progress: Progress | None = None,
                should_cancel: Callable[[], bool] | None = None,
                policy: str = "gsp",
                object_points: Mapping[str, np.ndarray] | Sequence[np.ndarray] | None = None
                ) -> ActionResult:
        """Plan, check and run one decision; the result says what happened and where.
        ``object_points``: the other objects' points, one array each, by id where given as a
        mapping (the refusals name them; see the module doc)."""
        t0 = time.perf_counter()
        why = self.validate(decision)
        if why:
            return ActionResult(False, f"refused: {why}", "validation",
                                time.perf_counter() - t0)
        rng = rng if rng is not None else np.random.default_rng(0)
        scene, support, others = scenes_for(constraint_points, object_points)
        target, goal_points = aim_at_goal(decision, self.motion.cfg.points)
        pts = np.asarray(decision.object_points, dtype=float)
        shadows = None if object_points is None else Shadows(object_points)
        if decision.action == "pick_place":
            return self.pick_place.run(robot, pts, target, scene, rng, policy, progress,
                                       should_cancel, support, others, goal_points, shadows)
        if observe is None:
            return ActionResult(False, "refused: a push needs a closed-loop observation",
                                "validation")
        return self.push.run(robot, observe, target, scene, rng, goal_points,
                             progress, should_cancel, points=pts, support=support,
                             others=others, shadows=shadows)


def return_to(motion: Motion, robot: Robot, q_goal: np.ndarray, constraint_points: np.ndarray,
              object_points: Mapping[str, np.ndarray] | Sequence[np.ndarray] | None = None,
              lift: float | None = None, rng: np.random.Generator | None = None,
              tolerance: float = 0.02) -> str | None:
    """Bring the arm to ``q_goal`` (the observation pose) along a way the perceived scene
    leaves free: the joint move itself, else a straight rise by ``lift`` (``push.lift``)
    first. None when the arm is there (or within ``tolerance`` rad of it on every joint);
    else why not, and the arm has not moved: a joint move back after a failed action is a
    sweep through whatever stands between, and a robot is better stopped than driven
    through an object. The scene is the one the action was decided on (the object acted
    on left out; it may be in the hand)."""
    q = np.asarray(robot.joint_positions(), dtype=float)
    q_goal = np.asarray(q_goal, dtype=float)
    if np.abs(q - q_goal).max() < tolerance:
        return None
    scene, _, _ = scenes_for(constraint_points, object_points)
    width = float(robot.gripper_width())
    rise = config.actors().push.lift if lift is None else lift
    rng = rng if rng is not None else np.random.default_rng(0)
    reasons = []
    for label in ("return", "rise, then return"):
        try:
            up = [] if label == "return" else \
                motion.line(q, translate(motion.pose(q), [0.0, 0.0, rise]), rng, "rise")
            motion.clear(scene, [q, *up, q_goal], width, label)
        except PlanningError as err:
            reasons.append(str(err))
            continue
        ok, message = motion.move(robot, [*up, q_goal], None, label)
        return None if ok else f"{label}: {message}"
    return "no collision-free way back: " + "; ".join(reasons)
