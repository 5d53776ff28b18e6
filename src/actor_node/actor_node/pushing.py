"""Push (paper Sec. IV-D): fingers closed, a straight path from the object to its goal checked
against the constraints, short segments between waypoints, and a simple model-predictive
loop on the MSE between the object's voxels and its goal.

The path check refuses what a push cannot do, with the reason: the object's footprint swept
to the goal must stay on one level (no step up onto a shelf, no drop over its edge: the
height map under it changes by more than ``collision.support_step``) and must not cut a
wall or bin side (the footprint's convex hull swept to the goal, an FCL prism above the
support, against the constraints); the goal must be within ``push.max_distance_from_base``
(facts: a wide box flipped beyond it). When the other objects are told apart from the
constraints (``others``), the height checks see the constraints alone and the swept
footprint is checked against the objects on its own, so the reason names what is in the way.
A straight path that is blocked is not the end: a two-leg path through a via point beside it
(``push.detour_along`` x ``push.detour_side``, shortest first) whose legs both pass the same
checks and fit a pusher pose is pushed leg by leg, each leg re-planned from a fresh view.

The loop (settings from shared/reference/pybullet-panda-facts.md): the pusher stands
``start_gap`` behind the object's points along the push (further, in ``start_step`` steps,
until no link at the push height touches them: the palm and link 7 behind a tall object),
at mid-height, high enough for the palm to clear a short object, or as low as the
fingertips allow where the palm touches anyway (less tipping), hand x along the push; each
segment is ``segment_length`` at ``speed``. After each one the object is re-observed, the
arm's own points dropped, and the push's first full view fitted to what is seen
(``pointcloud.track``: the arm hides part of it); the next direction is the candidate (the
goal direction turned by each of ``mpc_angles_deg``) whose predicted result - the object's
points moved with the pusher - has the least voxel MSE to the goal. When the object has
slid off the pusher line by more than ``reposition_angle_deg`` the push ends: the arm
leaves the view, the object is looked at afresh and the next push comes down behind it
again; pushes repeat until the object is within ``goal_tolerance`` or the budget is spent.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene, link_boxes
from actor_node.motion import Motion, Progress, Step, se3, translate
from actor_node.pick_place import ActionResult, footprint_grid, goal_aims, support_under
from actor_node.robot import Observe, Robot
from actor_node.trajectories import PlanningError
from rearrange_common import config, rotations
from rearrange_common.refusals import GOAL_OCCUPIED, PATH_BLOCKED_BY_OBJECT

MODES = ((False, False), (True, False), (False, True), (True, True))
"""Pusher modes (flip, turn) in order of preference: the closed fingers' wide face forward
(hand x along the push), the same turned by pi, then the narrow face forward (hand y along
the push), whose hand is 7 cm instead of 21 cm wide across the path: for pushes along walls.
Where the palm would touch the object (a tall one), the wide-face modes pitched by
``push.tall_pitch_deg`` come first (``Push.modes``)."""


WALL_PROBLEMS = ("path blocked: ", "path crosses a height discontinuity")
"""How ``path_problem`` begins where a constraint, not another object, stops a push."""


def pusher_pose(xy: np.ndarray, z: float, direction: np.ndarray, flip: bool = False,
                turn: bool = False, pitch: float = 0.0) -> np.ndarray:
    """Grasp-frame pose pointing down with hand x (``turn``: hand y) along the push;
    ``flip`` turns the hand by pi (the closed fingers are symmetric); ``pitch`` (rad, hand x
    along the push only) tips the approach axis forward so that the fingertips lead and the
    palm, 2 cm thicker than the fingers along the push, stays behind them."""
    d = np.array([direction[0], direction[1], 0.0])
    d /= np.linalg.norm(d)
    zaxis = np.array([0.0, 0.0, -1.0])
    if pitch and not turn:
        zaxis = math.cos(pitch) * zaxis + math.sin(pitch) * d
    forward = -d if flip else d
    if turn:
        y = forward
        x = np.cross(y, zaxis)
    else:
        y = np.cross(zaxis, forward)
        y /= np.linalg.norm(y)
        x = np.cross(y, zaxis)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, zaxis
    T[:3, 3] = [xy[0], xy[1], z]
    return T


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.array([1.0, 0.0])


class NoApproach(PlanningError):
    """No pusher pose behind the object plans, found before the arm moves: where this stops
    the first push, the push is refused (nothing moved, the coordinator may try another
    object or spot in the same step) instead of failed."""


class Push:
    """Plans and runs push decisions on a ``Robot`` with a closed-loop observation."""

    def __init__(self, motion: Motion | None = None, observe_q=None) -> None:
        self.motion = motion or Motion()
        self.cfg = self.motion.cfg.push
        self.grasp_cfg = self.motion.cfg.grasp
        self.step_tol = self.motion.cfg.collision.support_step
        self.observe_q = np.asarray(observe_q if observe_q is not None
                                    else config.sim().arm.park, dtype=float)
        self._object_scene: tuple[pc.ObjectEstimate, ConstraintScene] | None = None

    # ---- checks -----------------------------------------------------------------------------
    def path_problem(self, est: pc.ObjectEstimate, target: np.ndarray,
                     scene: ConstraintScene, others: ConstraintScene | None = None
                     ) -> str | None:
        """Why the straight push from the object to ``target`` is not possible, or None.
        ``scene``: the constraints (and the other objects, unless ``others`` has them)."""
        target = np.asarray(target, dtype=float)[:2]
        if np.linalg.norm(target) > self.cfg.max_distance_from_base:
            return (f"goal {np.round(target, 3).tolist()} is {np.linalg.norm(target):.2f} m "
                    f"from the base, beyond the {self.cfg.max_distance_from_base} m a push "
                    "keeps objects upright")
        start = est.xy
        length = float(np.linalg.norm(target - start))
        z0 = est.bottom
        offsets = self.footprint(est)
        for s in np.linspace(0.0, 1.0, max(2, int(length / 0.01) + 1)):
            xy = start + s * (target - start)
            under = xy + offsets
            h = scene.heights(under)
            seen = np.isfinite(h)
            if not seen.any():  # under the object itself, or hidden: nothing to judge
                continue
            h = np.where(seen, h, z0)
            if h.max() > z0 + self.step_tol:
                k = int(np.argmax(h))
                return (f"path blocked: the footprint meets a constraint {100 * (h[k] - z0):.1f}"
                        f" cm above its support at {np.round(under[k], 3)}"
                        f" (a step up, wall or edge)")
            if h.min() < z0 - self.step_tol:
                k = int(np.argmin(h))
                return (f"path crosses a height discontinuity: the support drops "
                        f"{100 * (z0 - h[k]):.1f} cm at {np.round(under[k], 3)} (a shelf edge)")
        swept = self.swept(est, target)
        hit = scene.collide_prism("swept footprint", swept, z0 + self.step_tol, est.top + 0.01)
        if hit:
            return f"path blocked: {hit}"
        if others is not None:
            hit = self.goal_footprint_hit(est, target, others)
            if hit:  # worded as pick-place words it: no action can take the object there now
                return f"{GOAL_OCCUPIED}: {hit}"
            hit = others.collide_prism("swept footprint", swept, z0 + self.step_tol,
                                       est.top + 0.01)
            if hit:
                return f"{PATH_BLOCKED_BY_OBJECT}: {hit}"
        return None

    def goal_footprint_hit(self, est: pc.ObjectEstimate, target: np.ndarray,
                           others: ConstraintScene) -> str | None:
        """'the footprint at the goal hits <object>' where the object pushed to ``target``
        (unturned: a push does not turn it) meets another object, else None."""
        return others.collide_prism("the footprint at the goal", est.points[:, :2] + (
            np.asarray(target, dtype=float)[:2] - est.xy), est.bottom + self.step_tol, est.top)

    def route(self, est: pc.ObjectEstimate, target: np.ndarray, support: ConstraintScene,
              others: ConstraintScene | None, arm: ConstraintScene,
              rng: np.random.Generator, q_seed=None) -> tuple[list[np.ndarray] | None, str]:
        """The push's legs: ([target], "") when the straight push is possible, else
        ([via, target], "") for the shortest detour that is (see the module doc), else
        (None, why the straight one is not). ``support`` and ``others`` as in
        ``path_problem``; ``arm``: everything the arm must miss."""
        target = np.asarray(target, dtype=float)[:2]
        why, searches, occupied, occupant = None, 0, True, None
        # the goal, else a free spot within grasp.goal_slack of it
        for aim in goal_aims(target, self.grasp_cfg.goal_slack):
            problem = self.path_problem(est, aim, support, others)
            at_occupant = problem is not None and problem.startswith(GOAL_OCCUPIED)
            occupied &= at_occupant
            occupant = occupant or (problem if at_occupant else None)
            if problem is None and searches < self.cfg.max_pose_searches:
                searches += 1
                mode, reason = self.choose_mode(est, aim, arm, rng, q_seed)
                if mode is not None:
                    return [aim], ""
                problem = f"no pusher pose fits: {reason}"
            why = why or problem
        # A goal squeezed between a wall and another object (the aims towards the wall meet
        # it, those away from it the object) frees up only when the object moves: name it.
        # Not over another object in the push's way, which the loop moves aside instead.
        if occupant and why and why.startswith(WALL_PROBLEMS):
            why = occupant
        if occupied or np.linalg.norm(target) > self.cfg.max_distance_from_base:
            return None, why  # no detour leads to an occupied or too distant goal
        ws = config.cell().workspace
        for via in self.detour_points(est, target):
            if not (ws.x[0] <= via[0] <= ws.x[1] and ws.y[0] <= via[1] <= ws.y[1]):
                continue
            there = pc.moved(est, via - est.xy)
            if self.path_problem(est, via, support, others) is not None \
                    or self.path_problem(there, target, support, others) is not None:
                continue
            if searches >= self.cfg.max_pose_searches:
                break
            searches += 1
            if self.choose_mode(est, via, arm, rng, q_seed)[0] is None \
                    or self.choose_mode(there, target, arm, rng, q_seed)[0] is None:
                continue
            return [via, target], ""
        return None, f"{why}; no two-leg detour around it either"

    def detour_points(self, est: pc.ObjectEstimate, target: np.ndarray) -> list[np.ndarray]:
        """Via points beside the straight path, the shortest two-leg path first."""
        start = est.xy
        along = np.asarray(target, dtype=float)[:2] - start
        length = float(np.linalg.norm(along))
        if length < 1e-6:
            return []
        side = np.array([-along[1], along[0]]) / length
        vias = [start + a * along + sign * s * side for a in self.cfg.detour_along
                for s in self.cfg.detour_side for sign in (1.0, -1.0)]
        return sorted(vias, key=lambda v: float(np.linalg.norm(v - start)
                                                + np.linalg.norm(target[:2] - v)))

    def swept(self, est: pc.ObjectEstimate, target: np.ndarray) -> np.ndarray:
        """The footprint's outline swept from the object to ``target`` (the convex hull of
        both, as the expert sweeps it), grown by ``push.path_clearance``: (N, 2) points. A
        box along the path would reach past a footprint turned to it by up to its corners
        (3 cm for a tray pushed at 8 degrees to its side) into a wall it never meets."""
        outline = est.xy + self.footprint(est)
        moved = outline + (np.asarray(target, dtype=float)[:2] - est.xy)
        pts = np.concatenate([outline, moved])
        r = self.cfg.path_clearance
        if r > 0.0:
            a = np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)
            ring = r / math.cos(math.pi / 8) * np.column_stack([np.cos(a), np.sin(a)])
            pts = (pts[:, None, :] + ring[None]).reshape(-1, 2)
        return pts

    @staticmethod
    def footprint(est: pc.ObjectEstimate) -> np.ndarray:
        """Offsets from the object's centre to points of its footprint: the rectangle's grid
        kept inside the convex outline of its points, plus that outline (a round object's
        rectangle reaches 41 % further on the diagonals, over edges it never crosses)."""
        xy = est.points[:, :2]
        grid = footprint_grid(est, est.xy, 7)
        try:
            hull = ConvexHull(xy)
        except (QhullError, ValueError):
            return grid - est.xy
        eq = hull.equations  # a x + b y + c <= 0 inside
        inside = np.all(grid @ eq[:, :2].T + eq[:, 2] <= 1e-9, axis=1)
        return np.concatenate([grid[inside], xy[hull.vertices]]) - est.xy

    def choose_mode(self, est: pc.ObjectEstimate, target: np.ndarray,
                    scene: ConstraintScene, rng: np.random.Generator, q_seed=None
                    ) -> tuple[tuple[bool, bool, float] | None, str]:
        """The first pusher mode that reaches the path's start, middle and end without
        touching a constraint: (mode, "") or (None, why not)."""
        reasons = []
        for mode, why in self.fitting_modes(est, target, scene, rng, q_seed):
            if why is None:
                return mode, ""
            reasons.append(why)
        return None, "; ".join(dict.fromkeys(reasons))

    def fitting_modes(self, est: pc.ObjectEstimate, target: np.ndarray,
                      scene: ConstraintScene, rng: np.random.Generator, q_seed=None):
        """(mode, None) for each pusher mode, in order, that reaches the path's start,
        middle and end without touching a constraint, (mode, why not) for the others."""
        d = _unit(target - est.xy)
        z = self.push_height(est, d)
        for mode in self.modes(est, d):
            try:
                start, _ = self.start_pose(est, d, mode, rng, q_seed)
            except PlanningError as err:
                yield mode, str(err)
                continue
            back = est.xy - start
            why = None
            q = q_seed
            for what, xy in (("start", est.xy - back), ("middle", (est.xy + target) / 2 - back),
                             ("end", target - back)):
                res = self.motion.kin.ik(se3(pusher_pose(xy, z, d, *mode)), seed=q, rng=rng)
                if not res.success:
                    why = f"unreachable at the path's {what} {np.round(xy, 3).tolist()}"
                    break
                hit = self.motion.collision.collision(scene, res.q, 0.0)
                if hit:
                    why = f"{hit} at the path's {what}"
                    break
                q = res.q
            yield mode, why

    def modes(self, est: pc.ObjectEstimate, direction: np.ndarray
              ) -> list[tuple[bool, bool, float]]:
        """Pusher modes (flip, turn, pitch) to try, in order: where the palm would touch
        the object at the push height, the wide-face modes pitched so that the fingertips
        lead come first (the palm's contact, 5 cm up, tips a box across its narrow side:
        friction x contact height against its half depth, facts), at
        ``push.tall_pitch_deg``, then at each of ``push.tall_pitch_alternatives_deg`` (near
        the base, a 35-degree hand low behind the object needs joint 4 beyond its limit
        where a 30-degree one does not), then the upright ones unless they would tip it
        (``push.tip_friction``)."""
        plain = [(*m, 0.0) for m in MODES]
        z = self.push_height(est, direction)
        palm = z + self.grasp_cfg.palm_above_target
        if self.cfg.tall_pitch_deg <= 0.0 or est.top <= palm:
            return plain
        pitches = dict.fromkeys([self.cfg.tall_pitch_deg, *self.cfg.tall_pitch_alternatives_deg])
        pitched = [(*m, math.radians(p)) for p in pitches if p > 0.0 for m in MODES
                   if not m[1]]
        # Upright, the hand's body pushes a tall object over its face, from the palm up to
        # the hand's top or the object's: an object narrower than friction x that band's
        # middle tips over (the demo's sugar box, 3.8 cm deep, fell when a narrow-face push
        # was all that fitted beside its neighbour, the 5.5 cm deep mustard bottle when
        # pushed towards the base); it is picked instead.
        hand = 2.0 * float(link_boxes()["panda_hand"][1][2])
        contact = (palm + min(est.top, palm + hand)) / 2.0
        if self.cfg.tip_friction * (contact - est.bottom) > est.half[1]:
            return pitched
        return pitched + plain

    def push_height(self, est: pc.ObjectEstimate, direction: np.ndarray) -> float:
        """Grasp-frame height: mid-height, fingertips above the support, and, where it does
        not push an object above its tipping height, high enough for the palm to clear it.
        Where the palm would touch the object at mid-height anyway (a tall object), as low
        as the fingertips allow: the palm then pushes too, and the lower the whole contact,
        the less the push tips the object (friction x contact height against its half
        depth, facts)."""
        g, c = self.grasp_cfg, self.cfg
        z_lo = est.bottom + g.finger_below_target + c.min_tip_clearance
        z = max(z_lo, est.centre[2])
        z_palm = est.top + c.palm_clearance - g.palm_above_target
        if z_palm > z and z_palm - est.bottom <= max(est.extent_along(direction),
                                                     est.height / 2.0) \
                and z_palm - g.finger_below_target < est.top - 0.008:
            return z_palm
        if est.top > z + g.palm_above_target:
            return z_lo
        return z

    def start_pose(self, est: pc.ObjectEstimate, d: np.ndarray,
                   mode: tuple = (False, False),
                   rng: np.random.Generator | None = None, q_seed=None,
                   beyond: float = -math.inf) -> tuple[np.ndarray, np.ndarray]:
        """Where the pusher (grasp frame) starts, and the arm there: (xy, q); only starts
        more than ``beyond`` behind the object's centre (a retry when the descent to the
        nearer one touched the object).

        Behind the object by the start gap beyond its points' extent along the push and the
        pusher's own half thickness (wider when turned); then, in ``start_step`` steps up
        to ``max_start_back`` further, until no part of the arm at the push height touches
        the object's points (on a tall object the palm and link 7, wider than the fingers,
        are level with it and must come down behind it too; they then push first)."""
        c = self.cfg
        rng = rng if rng is not None else np.random.default_rng(0)
        half = c.pusher_half_width if mode[1] else c.pusher_half_thickness
        back = est.extent_along(d) + c.start_gap + half
        z = self.push_height(est, d)
        obj = self.object_scene(est)
        why = "no IK solution"
        for extra in np.arange(0.0, c.max_start_back + 1e-9, c.start_step):
            if back + extra <= beyond:
                continue
            xy = est.xy - d * (back + extra)
            res = self.motion.kin.ik(se3(pusher_pose(xy, z, d, *mode)), seed=q_seed, rng=rng)
            if not res.success:
                why = f"unreachable behind the object at {np.round(xy, 3).tolist()}"
                continue
            hit = self.motion.collision.collision(obj, res.q, 0.0)
            if hit is None:
                return xy, res.q
            why = f"{hit} at the push start"
        raise PlanningError(f"no push start within {c.max_start_back} m behind the object "
                            f"({why})")

    # ---- execution --------------------------------------------------------------------------
    def run(self, robot: Robot, observe: Observe, target: np.ndarray, scene: ConstraintScene,
            rng: np.random.Generator, goal_points: np.ndarray | None = None,
            progress: Progress | None = None, should_cancel=None,
            points: np.ndarray | None = None, support: ConstraintScene | None = None,
            others: ConstraintScene | None = None) -> ActionResult:
        """Push the observed object to ``target`` (x, y[, z]); closed loop on ``observe``.

        ``points`` is the decision's view of the object (else a first ``observe()``);
        ``goal_points`` the goal object's points for the MSE (else the current points moved
        to the target). ``scene`` is everything the arm must miss; ``support`` (the
        constraints alone, default ``scene``) and ``others`` (the other objects, when told
        apart) are what the path is checked against. Refuses, with the reason, a push it
        finds no straight or two-leg path for.
        """
        t0 = time.perf_counter()
        target = np.asarray(target, dtype=float)[:2]
        support = support if support is not None else scene
        if progress:
            progress("planning", 0.0)
        try:
            est = self.estimate(points if points is not None else observe(), support)
        except ValueError as err:
            return ActionResult(False, f"refused: {err}", "planning")
        legs, why = self.route(est, target, support, others, scene, rng,
                               robot.joint_positions())
        if legs is None:
            return ActionResult(False, f"refused: {why}", "planning",
                                time.perf_counter() - t0)
        planning = time.perf_counter() - t0
        n_full = len(est.points)
        goal = None if goal_points is None else pc.clean(goal_points)
        segments, pushes, message, done_legs = 0, 0, "", 0
        exec_t0 = time.perf_counter()
        while legs:
            leg, final = legs[0], len(legs) == 1
            tolerance = self.cfg.goal_tolerance if final else self.cfg.via_tolerance
            stop = False
            while pushes < self.cfg.max_pushes and segments < self.cfg.max_segments:
                if np.linalg.norm(leg - est.xy) <= tolerance:
                    break
                if should_cancel is not None and should_cancel():
                    return ActionResult(False, "canceled", "push", planning,
                                        time.perf_counter() - exec_t0)
                pushes += 1
                try:
                    aimed = None if goal is None or not final else \
                        goal + np.append(leg - target, 0.0)  # the aim may be off the goal
                    used, est = self._one_push(robot, observe, est, leg, aimed, scene, rng,
                                               n_full, self.cfg.max_segments - segments,
                                               progress)
                except NoApproach as err:
                    if pushes == 1 and done_legs == 0:  # the arm has not moved yet
                        return ActionResult(False, f"refused: {err}", "planning",
                                            time.perf_counter() - t0)
                    message = f"push {pushes}: {err}"
                    self._leave(robot, scene, rng, est)
                    stop = True
                    break
                except PlanningError as err:
                    message = f"push {pushes}: {err}"
                    self._leave(robot, scene, rng, est)
                    stop = True
                    break
                segments += used
                ok = self._leave(robot, scene, rng, est)
                if not ok:
                    message = "could not return to the observation pose"
                    stop = True
                    break
                try:
                    est = self.estimate(self._look(robot, observe), support)
                    n_full = len(est.points)
                except ValueError as err:
                    message = f"object lost from view: {err}"
                    stop = True
                    break
            done_legs += 1
            if stop or final or done_legs >= self.cfg.max_legs:
                break
            # The next leg from where the object is now (it need not be on the via point).
            legs, why = self.route(est, target, support, others, scene, rng,
                                   robot.joint_positions())
            if legs is None:
                message = f"after the detour's first leg: {why}"
        error = float(np.linalg.norm(target - est.xy))
        details = {"pushes": pushes, "segments": segments, "legs": done_legs,
                   "final_error_estimate": error}
        exec_s = time.perf_counter() - exec_t0
        if error <= config.task().success.tau_m:
            return ActionResult(True, f"pushed to within {error * 1000:.0f} mm", "done",
                                planning, exec_s, details)
        return ActionResult(False, message or f"budget spent {error * 1000:.0f} mm from the "
                            "goal", "push", planning, exec_s, details)

    def _look(self, robot: Robot, observe: Observe) -> np.ndarray:
        """A fresh view of the object without the arm's own points (see
        ``RobotCollisionModel.inside``): with the hand on the object, its pixels may come
        back as part of the object and would move its estimate onto the arm."""
        pts = np.asarray(observe(), dtype=float).reshape(-1, 3)
        if len(pts) == 0:
            return pts
        arm = self.motion.collision.inside(pts, robot.joint_positions(), robot.gripper_width(),
                                           self.cfg.self_filter_margin)
        return pts[~arm]

    def estimate(self, points: np.ndarray, scene: ConstraintScene) -> pc.ObjectEstimate:
        """The object from its points, its bottom on the support found next to it."""
        strays = self.motion.cfg.points
        raw = pc.estimate(points, settings=strays)
        return pc.estimate(points, bottom=support_under(scene, raw), settings=strays)

    def _one_push(self, robot: Robot, observe: Observe, est: pc.ObjectEstimate,
                  target: np.ndarray, goal: np.ndarray | None, scene: ConstraintScene,
                  rng: np.random.Generator, n_full: int, budget: int,
                  progress: Progress | None) -> tuple[int, pc.ObjectEstimate]:
        """Approach behind the object and push segment by segment; (segments, estimate)."""
        m, c = self.motion, self.cfg
        d = _unit(target - est.xy)
        z = self.push_height(est, d)
        mode, plan = self._plan_approach(robot, est, target, scene, rng)
        q, hand = self._run_approach(robot, plan)
        model, used = est, 0
        total = max(1e-6, float(np.linalg.norm(target - est.xy)))
        while used < budget:
            err = target - est.xy
            dist = float(np.linalg.norm(err))
            if dist <= c.goal_tolerance:
                break
            d_goal = _unit(err)
            contact = est.xy - hand[:2, 3]
            angle = abs(math.degrees(math.atan2(np.cross(_unit(contact), d_goal),
                                                float(_unit(contact) @ d_goal))))
            if angle > c.reposition_angle_deg:
                break  # re-position: the next push starts behind it again, from a full view
            step = min(c.segment_length, dist)
            # The MPC's ranking of the corrections; the first one that plans is taken. The
            # hand keeps the push's yaw (a turning 21 cm hand would sweep into walls).
            last: PlanningError | None = None
            for direction in self._mpc(est, target, goal, d_goal, step):
                nxt = pusher_pose(hand[:2, 3] + direction * step, z, d, *mode)
                try:
                    wps = m.line(q, nxt, rng, "push segment")
                    m.clear(scene, [q, *wps], 0.0, "push segment")
                    break
                except PlanningError as err:
                    last = err
            else:
                raise last
            ok, msg = m.move(robot, wps, c.speed, "push")
            if not ok:
                raise PlanningError(f"segment {used + 1}: {msg}")
            used += 1
            q, hand = np.asarray(robot.joint_positions(), dtype=float), nxt
            if progress:
                progress("push", min(1.0, 1.0 - dist / total))
            est = self._track(robot, observe, model, pc.moved(est, direction * step), n_full)
        return used, est

    def _track(self, robot: Robot, observe: Observe, model: pc.ObjectEstimate,
               predicted: pc.ObjectEstimate, n_full: int) -> pc.ObjectEstimate:
        """The object after a segment: the push's first full view fitted to a fresh partial
        one (``pointcloud.track``), or the prediction where the arm hides too much of it or
        the fit is poor."""
        c = self.cfg
        seen = self._look(robot, observe)
        if len(seen) < c.min_visible_fraction * n_full:
            return predicted
        try:
            fit, residual = pc.track(model, seen, predicted.xy - model.xy, c.track_iterations,
                                     c.track_gate, c.track_voxel)
        except ValueError:
            return predicted
        return fit if residual <= c.track_max_residual else predicted

    def _plan_approach(self, robot: Robot, est: pc.ObjectEstimate, target: np.ndarray,
                       scene: ConstraintScene, rng: np.random.Generator):
        """(mode, approach plan) for the first fitting pusher mode whose approach plans
        (the way down to a pitched hand's start may be out of reach where an upright
        one's is not); PlanningError with the reasons if none."""
        d = _unit(target - est.xy)
        z = self.push_height(est, d)
        reasons = []
        q_now = np.asarray(robot.joint_positions(), dtype=float)
        for mode, why in self.fitting_modes(est, target, scene, rng, q_now):
            if why is None:
                try:
                    return mode, self._approach(q_now, est, d, z, scene, rng, mode)
                except PlanningError as err:
                    why = str(err)
            reasons.append(why)
        raise NoApproach("no pusher pose fits: " + "; ".join(dict.fromkeys(reasons)))

    def _run_approach(self, robot: Robot, plan) -> tuple[np.ndarray, np.ndarray]:
        """Close the fingers, go above the pusher start, descend to it; (q, pusher pose).
        Fingers that stop short of closing hold something: an object that came away with
        the hand from its place (a banana; every later push then stopped here, for six
        steps). They open wide to let it go, and the push fails, the scene changed."""
        q_high, down, T_low = plan
        shut = self.motion.execute(robot, [Step("gripper_move", "approach", width=0.0)])
        if not shut.success:
            g = self.motion.gripper
            robot.gripper_move(g.max_width, g.speed)
            raise PlanningError(f"{shut.message}: something was still in the hand; opened "
                                "to let it go")
        steps = [Step("move", "approach", [q_high]),
                 Step("move", "approach", down, speed=self.grasp_cfg.approach_speed)]
        res = self.motion.execute(robot, steps)
        if not res.success:
            raise PlanningError(res.message)
        return np.asarray(robot.joint_positions(), dtype=float), T_low

    def _approach(self, q_now: np.ndarray, est: pc.ObjectEstimate, d: np.ndarray, z: float,
                  scene: ConstraintScene, rng: np.random.Generator, mode: tuple
                  ) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
        """The way above the pusher start and down to it: (q above, descent, pusher pose)."""
        m = self.motion
        high = est.top + self.cfg.lift + self.grasp_cfg.finger_below_target
        beyond, touched = -math.inf, None
        while True:  # further back while the arm's descent would touch the object
            try:
                start, _ = self.start_pose(est, d, mode, rng, q_now, beyond)
            except PlanningError:
                if touched is None:
                    raise
                raise touched from None
            T_low = pusher_pose(start, z, d, *mode)
            plan, last, touches = None, None, False
            for lift in (high - z, 0.5 * (high - z), 0.03):  # lower if the arm cannot reach
                try:
                    T_high = translate(T_low, [0.0, 0.0, max(0.0, lift)])
                    q_high = m.ik(T_high, q_now, rng, "above the push start")
                    down = m.line(q_high, T_low, rng, "descent to the push start")
                    m.clear(scene, [q_now, q_high, *down], 0.0, "approach to the push")
                except PlanningError as err:
                    last = err
                    continue
                try:
                    m.clear(self.object_scene(est), [q_high, *down], 0.0,
                            "descent onto the object")
                except PlanningError as err:
                    last, touches = err, True
                    continue
                plan = q_high, down
                break
            if plan is not None:
                break
            if not touches:
                raise last
            touched = last
            beyond = float(np.linalg.norm(est.xy - start)) + self.cfg.start_step / 2.0
        return (*plan, T_low)

    def object_scene(self, est: pc.ObjectEstimate) -> ConstraintScene:
        """The pushed object's points as small cubes: the descent must miss it (its points
        only: the arm may stand right behind it, which a footprint box would forbid).
        Kept for the last estimate: every pusher mode's start search asks for it, and its
        thousand FCL boxes cost more to build than the checks that use them."""
        if self._object_scene is not None and self._object_scene[0] is est:
            return self._object_scene[1]
        pts = pc.clean(est.points, 0.004)
        scene = ConstraintScene.from_cubes(pts[pts[:, 2] > est.bottom + 0.003], 0.001)
        self._object_scene = (est, scene)
        return scene

    def _mpc(self, est: pc.ObjectEstimate, target: np.ndarray, goal: np.ndarray | None,
             d_goal: np.ndarray, step: float) -> list[np.ndarray]:
        """Push directions (the goal direction turned by each of ``mpc_angles_deg``), best
        first by the voxel MSE between the predicted object - its points moved one segment
        with the pusher - and the goal (the goal object's points, or the current points
        moved to the target)."""
        centre = np.append(target, est.centre[2])
        goal_pts = goal if goal is not None else est.points + (centre - est.centre)
        goal_vox = pc.world_voxels(goal_pts, centre, self.cfg.voxel)
        scored = []
        for a in self.cfg.mpc_angles_deg:
            d = rotations.planar(math.radians(a)) @ d_goal
            moved = est.points + np.append(d * step, 0.0)
            cost = float(np.mean((pc.world_voxels(moved, centre, self.cfg.voxel)
                                  - goal_vox) ** 2))
            scored.append((cost, abs(a), tuple(d)))
        return [np.array(d) for _, _, d in sorted(scored)]

    def _leave(self, robot: Robot, scene: ConstraintScene, rng: np.random.Generator,
               est: pc.ObjectEstimate) -> bool:
        """Back away from the object and up, then return to the observation pose (so the
        camera sees the object)."""
        m = self.motion
        q = np.asarray(robot.joint_positions(), dtype=float)
        T = m.pose(q)
        try:
            away = -_unit(est.xy - T[:2, 3]) * self.cfg.backoff
            back = translate(T, [away[0], away[1], self.cfg.lift])
            w = m.line(q, back, rng, "leave")
            m.clear(scene, [q, *w], 0.0, "leave")
            ok, _ = m.move(robot, w, self.grasp_cfg.approach_speed, "leave")
            if not ok:
                return False
            q = np.asarray(robot.joint_positions(), dtype=float)
            m.clear(scene, [q, self.observe_q], 0.0, "return to observe")
            ok, _ = m.move(robot, [self.observe_q], None, "return")
            return ok
        except PlanningError:
            return False
