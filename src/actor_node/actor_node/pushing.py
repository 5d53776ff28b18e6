"""Push (paper Sec. IV-D): fingers closed, a straight path from the object to its goal checked
against the constraints, short segments between waypoints, and a simple model-predictive
loop on the MSE between the object's voxels and its goal.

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
The plans (path check, pusher modes, start pose) are ``push_planning.PushPlanner``'s.
"""

from __future__ import annotations

import math
import time

import numpy as np

from actor_node import pointcloud as pc
from actor_node.action_result import ActionResult
from actor_node.collision import ConstraintScene
from actor_node.footprints import support_under
from actor_node.motion import Motion, Progress, Step, translate
from actor_node.occlusion import Shadows
from actor_node.push_planning import PushPlanner, pusher_pose, unit_2d
from actor_node.robot import Observe, Robot
from actor_node.trajectories import PlanningError
from rearrange_common import config, rotations


class NoApproach(PlanningError):
    """No pusher pose behind the object plans, found before the arm moves: where this stops
    the first push, the push is refused (nothing moved, the coordinator may try another
    object or spot in the same step) instead of failed."""


class Push(PushPlanner):
    """Plans and runs push decisions on a ``Robot`` with a closed-loop observation;
    ``observe_q``: the pose it returns to between pushes (default ``sim.arm.park``)."""

    def __init__(self, motion: Motion | None = None, observe_q=None) -> None:
        super().__init__(motion)
        self.observe_q = np.asarray(observe_q if observe_q is not None
                                    else config.sim().arm.park, dtype=float)

    # ---- execution --------------------------------------------------------------------------
    def run(self, robot: Robot, observe: Observe, target: np.ndarray, scene: ConstraintScene,
            rng: np.random.Generator, goal_points: np.ndarray | None = None,
            progress: Progress | None = None, should_cancel=None,
            points: np.ndarray | None = None, support: ConstraintScene | None = None,
            others: ConstraintScene | None = None, shadows: Shadows | None = None
            ) -> ActionResult:
        """``_run`` with ``shadows`` (the space the other objects hide from the camera,
        ``occlusion``) kept for its pusher starts (``PushPlanner.hidden_start``)."""
        self.shadows = shadows
        try:
            return self._run(robot, observe, target, scene, rng, goal_points, progress,
                             should_cancel, points, support, others)
        finally:
            self.shadows = None

    def _run(self, robot: Robot, observe: Observe, target: np.ndarray, scene: ConstraintScene,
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
        finds no straight or two-leg path for. A detour goes straight to the goal as soon
        as that fits; a leg whose next push finds no pusher pose after the object has moved
        is re-routed from where the object is, up to ``push.max_legs`` legs in all.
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
        detour = len(legs) > 1  # around an obstacle: the paper's cost of an indirect push
        n_full = len(est.points)
        goal = None if goal_points is None else pc.clean(goal_points)
        segments, pushes, message, done_legs = 0, 0, "", 0
        exec_t0 = time.perf_counter()
        deadline, out_of_time = t0 + self.cfg.max_duration_s, False
        while legs:
            leg, final = legs[0], len(legs) == 1
            tolerance = self.cfg.goal_tolerance if final else self.cfg.via_tolerance
            stop, replan, straight = False, False, False
            while pushes < self.cfg.max_pushes and segments < self.cfg.max_segments:
                if np.linalg.norm(leg - est.xy) <= tolerance:
                    break
                if should_cancel is not None and should_cancel():
                    return ActionResult(False, "canceled", "push", planning,
                                        time.perf_counter() - exec_t0)
                if time.perf_counter() >= deadline:
                    message = f"time budget of {self.cfg.max_duration_s:.0f} s spent"
                    out_of_time = True
                    stop = True
                    break
                pushes += 1
                try:
                    aimed = None if goal is None or not final else \
                        goal + np.append(leg - target, 0.0)  # the aim may be off the goal
                    used, est = self._one_push(robot, observe, est, leg, aimed, scene, rng,
                                               n_full, self.cfg.max_segments - segments,
                                               progress, deadline)
                except NoApproach as err:
                    if pushes == 1 and done_legs == 0:  # the arm has not moved yet
                        return ActionResult(False, f"refused: {err}", "planning",
                                            time.perf_counter() - t0)
                    # The object has moved: from where it is now another route may fit (the
                    # pusher came down beside a neighbour for the next push along a leg).
                    message = f"push {pushes}: {err}"
                    self._leave(robot, scene, rng, est)
                    replan = True
                    break
                except PlanningError as err:
                    message = f"push {pushes}: {err}"
                    self._leave(robot, scene, rng, est)
                    stop = True
                    break
                segments += used
                why_not = self._leave(robot, scene, rng, est)
                if why_not is not None:
                    message = f"could not return to the observation pose: {why_not}"
                    stop = True
                    break
                try:
                    est = self.estimate(self._look(robot, observe), support)
                    n_full = len(est.points)
                except ValueError as err:
                    message = f"object lost from view: {err}"
                    stop = True
                    break
                # A via point is only a way round: once the straight push to the goal fits
                # from where the object is, it goes there (reaching the via point exactly
                # took more pushes, each another pusher pose among the neighbours).
                if not final and self._straight_fits(est, target, support, others, scene,
                                                     rng, robot.joint_positions()):
                    straight = True
                    break
            done_legs += 1
            if stop or done_legs >= self.cfg.max_legs or (final and not replan):
                break
            if straight:
                legs = [target]
                continue
            # The next leg from where the object is now (it need not be on the via point).
            legs, why = self.route(est, target, support, others, scene, rng,
                                   robot.joint_positions())
            if legs is None:
                message = f"{message}; " if message else ""
                message += f"after leg {done_legs}: {why}"
            else:
                detour |= len(legs) > 1
        error = float(np.linalg.norm(target - est.xy))
        details = {"pushes": pushes, "segments": segments, "legs": done_legs,
                   "detour": detour, "final_error_estimate": error}
        exec_s = time.perf_counter() - exec_t0
        if error <= config.task().success.tau_m:
            return ActionResult(True, f"pushed to within {error * 1000:.0f} mm", "done",
                                planning, exec_s, details)
        if out_of_time:
            message += f" {error * 1000:.0f} mm from the goal"
        return ActionResult(False, message or f"budget spent {error * 1000:.0f} mm from the "
                            "goal", "push", planning, exec_s, details)

    def _straight_fits(self, est: pc.ObjectEstimate, target: np.ndarray,
                       support: ConstraintScene, others: ConstraintScene | None,
                       scene: ConstraintScene, rng: np.random.Generator, q_seed) -> bool:
        """Whether the straight push from the object to ``target`` passes the path checks
        and fits a pusher pose (one pose search)."""
        return self.path_problem(est, target, support, others) is None \
            and self.choose_mode(est, target, scene, rng, q_seed)[0] is not None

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
                  progress: Progress | None,
                  deadline: float = math.inf) -> tuple[int, pc.ObjectEstimate]:
        """Approach behind the object and push segment by segment, until ``budget`` segments
        or the ``deadline`` (perf_counter); (segments, estimate).
        A segment that no correction plans for ends the push once one has moved the object
        (the next push re-positions from a fresh view; a soup can rolled towards its
        neighbour and every correction met it, and the whole push failed); before that, the
        approach's pose cannot push and it raises."""
        m, c = self.motion, self.cfg
        d = unit_2d(target - est.xy)
        z = self.push_height(est, d)
        mode, plan = self._plan_approach(robot, est, target, scene, rng)
        q, hand = self._run_approach(robot, plan)
        model, used = est, 0
        total = max(1e-6, float(np.linalg.norm(target - est.xy)))
        while used < budget and time.perf_counter() < deadline:
            err = target - est.xy
            dist = float(np.linalg.norm(err))
            if dist <= c.goal_tolerance:
                break
            d_goal = unit_2d(err)
            contact = est.xy - hand[:2, 3]
            angle = abs(math.degrees(math.atan2(np.cross(unit_2d(contact), d_goal),
                                                float(unit_2d(contact) @ d_goal))))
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
                if used:  # hemmed in mid-stroke (a round object rolled towards a neighbour):
                    break  # the next push starts behind it again, as after a turn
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
        d = unit_2d(target - est.xy)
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
        high = self._above(est)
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

    def _above(self, est: pc.ObjectEstimate) -> float:
        """The grasp-frame height the hand comes down from and rises back to: its fingertips
        ``push.lift`` above the object's top."""
        return est.top + self.cfg.lift + self.grasp_cfg.finger_below_target

    def _leave(self, robot: Robot, scene: ConstraintScene, rng: np.random.Generator,
               est: pc.ObjectEstimate) -> str | None:
        """Back away from the object and up, then return to the observation pose (so the
        camera sees the object); None, or why the arm could not. The pushed object is not in
        ``scene`` (the pusher touches it), yet the way back must miss it where it stands
        now: where the joint path to the observation pose would sweep through it, the hand
        first rises above its top (``_above``, as high as the approach came in; tabletop-5:
        the arm swinging back to observe knocked over a 21 cm cracker box it had just pushed
        to within 2 cm of its goal). Where backing off and rising together would touch a
        neighbour, the hand backs off level, else only rises (shelf: rising behind a bowl
        brought link 5 onto a taller neighbour, which ended the push, while the way back
        from 1.5 cm behind the bowl was clear)."""
        m = self.motion
        q = np.asarray(robot.joint_positions(), dtype=float)
        T = m.pose(q)
        pushed = self.object_scene(est)
        away = -unit_2d(est.xy - T[:2, 3]) * self.cfg.backoff
        why = "no retreat"
        for offset in ([away[0], away[1], self.cfg.lift], [away[0], away[1], 0.0],
                       [0.0, 0.0, self.cfg.lift]):
            try:
                w = m.line(q, translate(T, offset), rng, "leave")
                m.clear(scene, [q, *w], 0.0, "leave")
                break
            except PlanningError as err:
                why = str(err)
        else:
            return why
        try:
            ok, why = m.move(robot, w, self.grasp_cfg.approach_speed, "leave")
            if not ok:
                return why or "the move away failed"
            q = np.asarray(robot.joint_positions(), dtype=float)
            if m.collision.path_collision(pushed, [q, self.observe_q], 0.0):
                T = m.pose(q)
                rise = self._above(est) - T[2, 3]
                if rise > 0.0:
                    w = m.line(q, translate(T, [0.0, 0.0, rise]), rng, "leave upwards")
                    m.clear(scene, [q, *w], 0.0, "leave upwards")
                    ok, why = m.move(robot, w, self.grasp_cfg.approach_speed, "leave")
                    if not ok:
                        return why or "the move up failed"
                    q = np.asarray(robot.joint_positions(), dtype=float)
            m.clear(scene, [q, self.observe_q], 0.0, "return to observe")
            m.clear(pushed, [q, self.observe_q], 0.0, "return past the pushed object")
            ok, why = m.move(robot, [self.observe_q], None, "return")
            return None if ok else why or "the move back failed"
        except PlanningError as err:
            return str(err)
