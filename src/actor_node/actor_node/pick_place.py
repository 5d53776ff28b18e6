"""Pick-place (paper Sec. IV-D): grasp candidates on the object's shape-completed points,
ranked by the GSP, the best reachable collision-free one executed, the grasp verified from the
gripper width, the object placed at its goal on the support surface found there, released.

The lift and the rise to the carry height are straight up and are checked twice: the hand
against everything (a finger brushing a neighbour is a real collision), the carried object's
padded box against everything except the solids it already overlaps where it stands (in a
cluster those are the estimate's padding meeting a neighbour a centimetre away, and a
vertical lift only slides along them; anything over the object would have hidden its top).
When the other objects are told apart from the constraints (``others``), the support at the
goal comes from the constraints alone and a goal footprint that meets another object is
refused: the object would otherwise be set down on top of it.

Placement turns the object about the vertical through its footprint centre by the turns of
``place_turns`` in order (the quarter turns; an elongated object's long side along its goal's
first; the goal's own yaw last), each where IK or a collision refused the one before; the
hand keeps its grasp otherwise, so the object is carried upright and set down
with its bottom ``release_height`` above the goal support, whose height comes from the
constraint height map (shelf board, bin floor, table). The object's location is the
footprint-rectangle centre of ``pointcloud.estimate``: the goal must be summarised the same
way (see that module; ``executor.aim_at_goal`` does it from the goal's points).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from actor_node import grasping
from actor_node import pointcloud as pc
from actor_node.action_result import ActionResult
from actor_node.collision import Box, ConstraintScene, box_corners, swept_box_hits
from actor_node.footprints import goal_aims, support_under
from actor_node.gsp import GraspStabilityPredictor
from actor_node.motion import Motion, Progress, Step, translate
from actor_node.occlusion import Shadows, finger_samples
from actor_node.place_goal import PlaceGoal, with_owned_columns
from actor_node.place_turns import UNMATCHED_TURNS, Turns, any_turn
from actor_node.robot import Robot
from actor_node.trajectories import PlanningError
from rearrange_common import config, rotations
from rearrange_common.refusals import HIDDEN, NO_GRASP

_BACK = np.array([0.0, 0.0, -1.0])
"""The way in, seen from the grasp frame: the hand comes down its z from the pre-grasp."""

@dataclass
class PickPlacePlan:
    candidate: grasping.GraspCandidate
    steps: list[Step]
    estimate: pc.ObjectEstimate
    place_support: float
    planning_seconds: float
    tried: int  # candidates tried before this one planned
    ranked: int  # candidates ranked
    turn: float = 0.0  # rad about the vertical, from the start yaw to the placed one
    hidden_fingers: float | None = None  # share of its finger volume other objects hide
    target_hidden: float | None = None  # share of the object's own points they hide


def solid_centre(completed: np.ndarray, voxel: float = 0.005) -> np.ndarray:
    """The centroid of the completed points' occupied voxels: an estimate of the centre of
    mass that weighs a mug's handle by the room it takes, not by how densely the camera
    sampled it (on one-object tasks 2.8 mm from a mug's true centre of mass, median, where
    the footprint rectangle's centre is 8.2 mm off)."""
    cells = np.unique(np.floor(np.asarray(completed, dtype=float) / voxel), axis=0)
    return (cells.mean(axis=0) + 0.5) * voxel


class PickPlace(PlaceGoal):
    """Plans and runs pick-place decisions; ``policy`` 'gsp' ranks candidates by the GSP,
    'random' takes them in random order (the evaluation's baseline)."""

    def __init__(self, motion: Motion | None = None,
                 gsp: GraspStabilityPredictor | None = None,
                 observe_q=None) -> None:
        self.motion = motion or Motion()
        self.cfg = self.motion.cfg.grasp
        self.gsp = gsp
        self.grip = config.cell().gripper
        self.observe_q = np.asarray(observe_q if observe_q is not None
                                    else config.sim().arm.park, dtype=float)
        self.max_plan_tries = self.cfg.candidates  # ranked candidates tried before refusing
        # the object's completed points and their 1 mm cubes, for one estimate at a time
        self._obstacle_cache: tuple[pc.ObjectEstimate | None, np.ndarray | None,
                                    ConstraintScene | None] = (None, None, None)

    # ---- ranking ----------------------------------------------------------------------------
    def candidates(self, est: pc.ObjectEstimate, rng: np.random.Generator,
                   scene: ConstraintScene | None = None
                   ) -> tuple[list[grasping.GraspCandidate], np.ndarray]:
        """Sampled candidates and the completed points they were sampled on; with ``scene``
        (what the arm must miss), only candidates whose open hand also misses it on the way
        in from the pre-grasp."""
        completed = pc.complete(est, self.cfg.completion)
        return grasping.sample_candidates(est, completed, rng, settings=self.cfg,
                                          keep=self._hand_passes(est, scene)), completed

    def opening(self, width: float) -> float:
        """How far the fingers open for an object ``width`` across."""
        return min(self.grip.usable_width, width + 2.0 * self.cfg.open_margin)

    def _hand_passes(self, est: pc.ObjectEstimate, scene: ConstraintScene | None = None
                     ) -> Callable[[np.ndarray, float], bool]:
        """Whether the open hand comes in along the approach without touching the object
        (the check ``pick_steps`` makes after IK, on the same points) or, with ``scene``,
        anything else (each hand box swept from the pre-grasp is the hull of its corners at
        both ends): sampling draws until it has candidates that pass, instead of ranking ones
        the planner must refuse. In a bin or beside tall neighbours most top-down candidates
        put the palm into a wall or a neighbour; sampling on finds the ones that fit."""
        points = self._obstacle_points(est)
        collision = self.motion.collision
        travel = self.cfg.approach_distance
        grow = self.cfg.way_in_margin  # the joint path strays a little from the line

        def passes(T: np.ndarray, width: float) -> bool:
            local = (points - T[:3, 3]) @ T[:3, :3]
            hand = [Box(b.name, b.pose, b.half + grow)
                    for b in collision.hand_in_grasp_frame(self.opening(width))]
            if any(swept_box_hits(local, box, _BACK, travel).any() for box in hand):
                return False
            if scene is None:
                return True
            back = T[:3, :3] @ _BACK * travel
            for box in hand:
                corners = box_corners(T @ box.pose, box.half)
                if scene.collide_hull(box.name, np.concatenate([corners, corners + back])):
                    return False
            return True
        return passes

    def rank(self, cands: list[grasping.GraspCandidate], est: pc.ObjectEstimate,
             completed: np.ndarray, policy: str, rng: np.random.Generator
             ) -> list[grasping.GraspCandidate]:
        if policy == "random":
            order = rng.permutation(len(cands))
            return [cands[i] for i in order]
        if policy != "gsp":
            raise ValueError(f"policy {policy!r} is not 'gsp' or 'random'")
        if self.gsp is None:
            raise RuntimeError("policy 'gsp' needs GSP weights (GraspStabilityPredictor)")
        g = self.gsp.cfg
        grids = np.stack([grasping.gsp_input(c.pose, est.points, completed, g.grid, g.extent)
                          for c in cands]) if cands else np.zeros((0,))
        scores = self.gsp.score(grids)
        scored = [c.with_score(s) for c, s in zip(cands, scores, strict=True)]
        mass_centre = solid_centre(completed) \
            if self.cfg.rank_lever_penalty > 0 and len(completed) else None
        return sorted(scored, key=lambda c: -self.rank_value(c, est, mass_centre))

    def rank_value(self, cand: grasping.GraspCandidate, est: pc.ObjectEstimate,
                   mass_centre: np.ndarray | None = None) -> float:
        """The GSP's probability less a prior for how the object sits in the hand: the GSP
        saturates (many candidates score > 0.99) and its label tolerates a 2 cm slide, while
        a tilted or off-centre grasp turns the object in the hand as the fingers close, so
        the placement misses by as much; among near-equal scores, the upright and centred
        grasp wins (``grasp.rank_tilt_penalty``, ``grasp.rank_centre_penalty``); with
        ``grasp.rank_lever_penalty``, also the one whose closing line passes nearest
        ``mass_centre`` (``solid_centre``)."""
        cfg = self.cfg
        tilt = cand.tilt / max(math.radians(cfg.max_tilt_deg), 1e-9)
        offset = float(np.linalg.norm(cand.position[:2] - est.xy)) \
            / max(float(np.hypot(*est.half)), 1e-9)
        value = cand.score - cfg.rank_tilt_penalty * tilt \
            - cfg.rank_centre_penalty * min(offset, 1.0)
        if cfg.rank_lever_penalty > 0 and mass_centre is not None:
            # Gravity's lever about the closing line: the pads hold the object against
            # turning about that line only by friction, and a mug held a centimetre or two
            # off its centre of mass swings on it through the lift and the carry
            # (scripts/experiments/carry_stages.py: 24 mm, 31 degrees at the set-down).
            lever = grasping.lever_about_closing(cand.pose, mass_centre)
            value -= cfg.rank_lever_penalty * min(lever / max(float(np.hypot(*est.half)),
                                                              1e-9), 1.0)
        return value

    # ---- planning ---------------------------------------------------------------------------
    def plan(self, points: np.ndarray, target: np.ndarray, scene: ConstraintScene,
             q_now: np.ndarray, rng: np.random.Generator, policy: str = "gsp",
             support: ConstraintScene | None = None, others: ConstraintScene | None = None,
             goal_points: np.ndarray | None = None, shadows: Shadows | None = None
             ) -> PickPlacePlan:
        """The best candidate that plans end to end, or PlanningError with the reasons.

        ``scene`` is everything the arm and the carried object must miss; ``support`` (the
        constraints alone, default ``scene``) gives the support heights; ``others`` (the
        other objects, when told apart) are checked against the goal footprint;
        ``goal_points`` (the goal object's) give the turn to its yaw (``place_turns``);
        ``shadows``: the space the other objects hide from the camera (``occlusion``), where
        the object may go on unseen: the plan reports how much of its fingers' volume lies
        there, and with ``occlusion.rank_hidden_fingers_last`` the candidates whose fingers
        enter it are tried after the others."""
        t0 = time.perf_counter()
        support = support if support is not None else scene
        strays = self.motion.cfg.points
        raw = pc.estimate(points, settings=strays)
        est = pc.estimate(points, bottom=support_under(support, raw), settings=strays)
        target = np.asarray(target, dtype=float)
        place_support = self.place_support(support, est, target)
        turns = self.referenced(self.place_turns(est, goal_points), est, goal_points)
        if others is not None:  # only turns whose footprint meets no other object
            others = with_owned_columns(others, scene)  # as the descent will see them
            footprint = grasping.footprint_outline(est)
            fits, why = self.free_turns(est, target, place_support, others, footprint, turns)
            if not any_turn(fits):  # taken: a free spot within grasp.goal_slack of it
                for aim in goal_aims(target, self.cfg.goal_slack)[1:]:
                    fits = self.free_turns(est, aim, place_support, others, footprint, turns)[0]
                    if any_turn(fits):
                        target = aim
                        break
                else:
                    raise PlanningError(why)
            turns = fits
        cands, completed = self.candidates(est, rng, scene)
        if not cands:
            if self.candidates(est, rng)[0]:
                raise PlanningError(f"{NO_GRASP} whose open hand clears the "
                                    "constraints and the other objects on the way in")
            raise PlanningError(f"{NO_GRASP} fits the gripper (object too wide or "
                                "too flat)")
        ranked = self.rank(cands, est, completed, policy, rng)
        floor = self.cfg.min_gsp_score if policy == "gsp" else 0.0
        if floor > 0:
            kept = [c for c in ranked if c.score >= floor]
            if not kept:
                raise PlanningError(f"{NO_GRASP} the GSP scores {floor:g} or more (best "
                                    f"{max(c.score for c in ranked):.3f} of {len(ranked)})")
            ranked = kept
        hidden = self.hidden_fingers(ranked, shadows)
        occl = self.motion.cfg.occlusion
        if hidden is not None and occl.rank_hidden_fingers_last:
            order = sorted(range(len(ranked)), key=lambda k: hidden[k] > 0)  # stable
            ranked, hidden = [ranked[k] for k in order], hidden[order]
        if hidden is not None and occl.max_hidden_fingers < 1.0:
            seen = [k for k in range(len(ranked)) if hidden[k] <= occl.max_hidden_fingers]
            if not seen:
                casters = shadows.casters(self.finger_points(ranked[0]))
                raise PlanningError(
                    f"{HIDDEN}: every grasp candidate puts more than "
                    f"{occl.max_hidden_fingers:g} of its fingers where the camera's view "
                    f"hits {', '.join(casters) or 'another object'} first (least hidden "
                    f"{hidden.min():.2f} of {len(ranked)})")
            ranked, hidden = [ranked[k] for k in seen], hidden[seen]
        target_hidden = shadows.share_hidden(est.points) \
            if shadows is not None and len(est.points) else None
        reasons: dict[str, int] = {}
        examples: dict[str, str] = {}
        for k, cand in enumerate(ranked[: self.max_plan_tries]):
            try:
                steps, turn = self.plan_candidate(cand, est, target, place_support, scene,
                                                  q_now, rng, turns)
            except PlanningError as err:
                key = str(err).split(":")[0]
                reasons[key] = reasons.get(key, 0) + 1
                examples.setdefault(key, str(err))
                continue
            return PickPlacePlan(cand, steps, est, place_support, time.perf_counter() - t0,
                                 k, len(ranked), turn,
                                 None if hidden is None else float(hidden[k]), target_hidden)
        order = sorted(reasons.items(), key=lambda x: -x[1])
        summary = ", ".join(f"{n} x {r}" for r, n in order)
        raise PlanningError(f"no reachable collision-free grasp among the "
                            f"{min(len(ranked), self.max_plan_tries)} best candidates "
                            f"({summary}; first {examples[order[0][0]]})")

    def hidden_fingers(self, cands: list[grasping.GraspCandidate],
                       shadows: Shadows | None) -> np.ndarray | None:
        """Per candidate, the share of its fingers' volume at the grasp (``finger_points``)
        that ``shadows`` hides; None without shadows."""
        if shadows is None:
            return None
        return np.array([shadows.share_hidden(self.finger_points(c)) for c in cands])

    def finger_points(self, cand: grasping.GraspCandidate) -> np.ndarray:
        """Points through the open fingers at the grasp (``occlusion.finger_samples``)."""
        return finger_samples(self.motion.collision, self.opening(cand.width), cand.pose)

    def plan_candidate(self, cand: grasping.GraspCandidate, est: pc.ObjectEstimate,
                       target: np.ndarray, place_support: float, scene: ConstraintScene,
                       q_now: np.ndarray, rng: np.random.Generator,
                       turns: Turns = UNMATCHED_TURNS
                       ) -> tuple[list[Step], float]:
        """All waypoints of one candidate, IK-solved and collision-checked, and the turn
        it places the object in."""
        last: PlanningError | None = None
        for variant in (cand, cand.flipped()):
            try:
                return self._plan_variant(variant, est, target, place_support, scene, q_now,
                                          rng, turns)
            except PlanningError as err:
                last = err
        raise last

    def pick_steps(self, cand: grasping.GraspCandidate, scene: ConstraintScene,
                   q_now: np.ndarray, rng: np.random.Generator, est: pc.ObjectEstimate
                   ) -> tuple[list[Step], np.ndarray, np.ndarray, float]:
        """Approach, grasp, verify, lift: (steps, q after lift, lift pose, opening)."""
        m, cfg = self.motion, self.cfg
        opening = self.opening(cand.width)
        T_grasp = cand.pose
        T_pre = translate(T_grasp, -cand.approach * cfg.approach_distance)
        q_pre = m.ik(T_pre, q_now, rng, "pre-grasp")
        approach = m.line(q_pre, T_grasp, rng, "approach")
        q_grasp = approach[-1]
        m.clear(scene, [q_pre, *approach], opening, "approach")
        # Nothing may touch the object on the way in: the open fingers pass beside it.
        hit = m.collision.path_collision(self._obstacle(est), [q_pre, *approach], opening)
        if hit:
            raise PlanningError(f"approach: the hand would hit the object ({hit})")
        start = self._reach(q_now, q_pre, T_pre, scene, rng, max(opening, 0.0))
        T_lift = translate(T_grasp, [0.0, 0.0, cfg.lift_height])
        lift = m.line(q_grasp, T_lift, rng, "lift")
        self.clear_rise(scene, [q_grasp, *lift], cand, est, "lift")
        steps = [Step("gripper_move", "approach", width=opening),
                 Step("move", "approach", start),
                 Step("move", "grasp", approach, speed=cfg.approach_speed),
                 Step("grasp", "grasp", width=cand.width,
                      epsilon_inner=max(0.0, cand.width - cfg.min_held_width),
                      epsilon_outer=cfg.grasp_epsilon),
                 Step("move", "lift", lift, speed=cfg.approach_speed),
                 Step("check_held", "lift", width=cfg.min_held_width)]
        return steps, lift[-1], T_lift, opening

    def clear_rise(self, scene: ConstraintScene, qs: list[np.ndarray],
                   cand: grasping.GraspCandidate, est: pc.ObjectEstimate, what: str) -> None:
        """PlanningError if a straight-up path of the held object hits something: the hand
        against every solid, the object's box against those it does not already overlap at
        the grasp (see the module doc)."""
        m = self.motion
        m.clear(scene, qs, cand.width, what)
        held = grasping.object_prism_in_grasp(cand.pose, est)
        beside = scene.overlapped(replace(held, pose=cand.pose @ held.pose))
        m.collision.attach(held)
        try:
            m.clear(scene.without(beside) if beside else scene, qs, cand.width, what)
        finally:
            m.collision.attach(None)

    def _obstacle(self, est: pc.ObjectEstimate) -> ConstraintScene:
        """The object to grasp as 1 mm cubes on its completed points, thinned to 4 mm
        (cached per object): only the robot's padding keeps the fingers off it."""
        if self._obstacle_cache[2] is None or self._obstacle_cache[0] is not est:
            points = self._obstacle_points(est)
            self._obstacle_cache = (est, points, ConstraintScene.from_cubes(points, 0.001))
        return self._obstacle_cache[2]

    def _obstacle_points(self, est: pc.ObjectEstimate) -> np.ndarray:
        """The completed points of ``_obstacle``, thinned to 4 mm, off the support (cached
        with it: sampling's way-in test and the planner's check use the same points)."""
        if self._obstacle_cache[0] is est:
            return self._obstacle_cache[1]
        completed = pc.clean(pc.complete(est, self.cfg.completion), 0.004)
        points = completed[completed[:, 2] > est.bottom + 0.003]  # not the support
        self._obstacle_cache = (est, points, None)
        return points

    def _reach(self, q_now: np.ndarray, q_pre: np.ndarray, T_pre: np.ndarray,
               scene: ConstraintScene, rng: np.random.Generator, width: float
               ) -> list[np.ndarray]:
        """Joint path from the current state to the pre-grasp: direct, else via a pose high
        above the pre-grasp."""
        m = self.motion
        if not m.collision.path_collision(scene, [q_now, q_pre], width):
            return [q_pre]
        seen = scene.known_heights(T_pre[:2, 3][None], scene.table_height)
        high_z = max(T_pre[2, 3], float(seen[0]) + 0.25, 0.35)
        T_high = translate(T_pre, [0.0, 0.0, high_z - T_pre[2, 3]])
        q_high = m.ik(T_high, q_pre, rng, "pre-grasp high")
        m.clear(scene, [q_now, q_high, q_pre], width, "reach pre-grasp")
        return [q_high, q_pre]

    def _plan_variant(self, cand: grasping.GraspCandidate, est: pc.ObjectEstimate,
                      target: np.ndarray, place_support: float, scene: ConstraintScene,
                      q_now: np.ndarray, rng: np.random.Generator,
                      turns: Turns) -> tuple[list[Step], float]:
        m, cfg = self.motion, self.cfg
        steps, q_lift, T_lift, opening = self.pick_steps(cand, scene, q_now, rng, est)
        T_grasp = cand.pose
        below = T_grasp[2, 3] - est.bottom  # grasp frame above the object's bottom
        # Carry high enough to clear every constraint between here and the goal.
        path = np.linspace(T_grasp[:2, 3], target[:2], 12)
        reach = float(np.hypot(*est.half)) + cfg.transfer_clearance
        ring = np.concatenate([path + reach * np.array([np.cos(a), np.sin(a)])
                               for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)] + [path])
        clear_z = float(scene.known_heights(ring, scene.table_height).max()) + below \
            + cfg.transfer_clearance
        carry_z = max(T_lift[2, 3], clear_z)
        # Straight up to the carry height, checked like the lift (a taller neighbour beside
        # the object is still level with it after the lift).
        rise: list[np.ndarray] = []
        if carry_z > T_lift[2, 3] + 1e-3:
            rise = m.line(q_lift, translate(T_lift, [0.0, 0.0, carry_z - T_lift[2, 3]]), rng,
                          "carry height")
            self.clear_rise(scene, [q_lift, *rise], cand, est, "carry height")
        q_top = rise[-1] if rise else q_lift
        obj_bottom = np.array([est.xy[0], est.xy[1], est.bottom])
        goal_bottom = np.array([target[0], target[1], place_support + cfg.release_height])
        m.collision.attach(grasping.object_prism_in_grasp(T_grasp, est))
        try:
            last: PlanningError | None = None
            for turn, shift in turns:
                try:
                    place = self._place_path(T_grasp, obj_bottom,
                                             goal_bottom + [shift[0], shift[1], 0.0], turn,
                                             carry_z, q_top, scene, rng, cand.width)
                    break
                except PlanningError as err:
                    last = err
            else:
                raise last
        finally:
            m.collision.attach(None)
        transfer, descent, T_place = place
        T_retreat = translate(T_place, -T_place[:3, 2] * cfg.retreat_distance)
        retreat = m.line(descent[-1], T_retreat, rng, "retreat")
        m.clear(scene, [descent[-1], *retreat], opening, "retreat")
        q_obs = self.observe_q
        home = [q_obs] if not m.collision.path_collision(scene, [retreat[-1], q_obs],
                                                         opening) else None
        if home is None:
            T_high = translate(T_retreat, [0.0, 0.0, max(0.0, carry_z + 0.1 - T_retreat[2, 3])])
            q_high = m.ik(T_high, retreat[-1], rng, "retreat high")
            m.clear(scene, [retreat[-1], q_high, q_obs], opening, "return to observe")
            home = [q_high, q_obs]
        steps += [Step("move", "transfer", [*rise, *transfer], speed=cfg.carry_speed,
                       turn_rate=cfg.carry_turn_rate),
                  Step("check_held", "transfer", width=cfg.min_held_width),
                  Step("move", "place", descent, speed=cfg.approach_speed, guarded=True),
                  Step("gripper_move", "release", width=opening),
                  Step("move", "retreat", retreat, speed=cfg.approach_speed),
                  Step("move", "retreat", home)]
        return steps, turn

    def _place_path(self, T_grasp: np.ndarray, obj_bottom: np.ndarray,
                    goal_bottom: np.ndarray, yaw: float, carry_z: float, q_top: np.ndarray,
                    scene: ConstraintScene, rng: np.random.Generator, width: float):
        """(transfer waypoints to above the goal, descent waypoints, place pose) for one
        turn ``yaw``, from ``q_top`` (the object held at the carry height over its start)."""
        m = self.motion
        Rz = rotations.about_z(yaw)
        T_place = np.eye(4)
        T_place[:3, :3] = Rz @ T_grasp[:3, :3]
        T_place[:3, 3] = goal_bottom + Rz @ (T_grasp[:3, 3] - obj_bottom)
        T_above = translate(T_place, [0.0, 0.0, carry_z - T_place[2, 3]])
        q_above = m.ik(T_above, q_top, rng, "above the goal")
        transfer = [q_above]
        if m.collision.path_collision(scene, [q_top, q_above], width):
            # One joint-space swing sags and sweeps wide over a long carry (across a shelf
            # full of objects, near the base): carry level instead, on the straight line.
            transfer = m.line(q_top, T_above, rng, "transfer")
            m.clear(scene, [q_top, *transfer], width, "transfer")
            q_above = transfer[-1]
        descent = m.line(q_above, T_place, rng, "place")
        m.clear(scene, [q_above, *descent], width, "place")
        return transfer, descent, T_place

    # ---- execution --------------------------------------------------------------------------
    def run(self, robot: Robot, points: np.ndarray, target: np.ndarray,
            scene: ConstraintScene, rng: np.random.Generator, policy: str = "gsp",
            progress: Progress | None = None, should_cancel=None,
            support: ConstraintScene | None = None, others: ConstraintScene | None = None,
            goal_points: np.ndarray | None = None, shadows: Shadows | None = None
            ) -> ActionResult:
        """Plan and execute one pick-place; a failed grasp or a lost object is reported.
        ``support``, ``others``, ``goal_points`` and ``shadows``: see ``plan``."""
        if progress:
            progress("planning", 0.0)
        t0 = time.perf_counter()
        try:
            plan = self.plan(points, target, scene, robot.joint_positions(), rng, policy,
                             support, others, goal_points, shadows)
        except (PlanningError, ValueError) as err:
            return ActionResult(False, f"refused: {err}", "planning",
                                time.perf_counter() - t0)
        planning = time.perf_counter() - t0
        res = self.motion.execute(robot, plan.steps, progress, should_cancel)
        details = {"candidate_score": plan.candidate.score, "candidates": plan.ranked,
                   "candidate_rank": plan.tried, "grasp_width": plan.candidate.width,
                   "tilt_deg": math.degrees(plan.candidate.tilt),
                   "place_support": plan.place_support, "held_width": res.held_width,
                   "place_turn_deg": math.degrees(plan.turn),
                   "hidden_fingers": plan.hidden_fingers, "target_hidden": plan.target_hidden}
        if not res.success:
            self.recover(robot, scene, rng)
            return ActionResult(False, res.message, res.phase, planning, res.wall_seconds,
                                details)
        return ActionResult(True, "placed", "done", planning, res.wall_seconds, details)

    def recover(self, robot: Robot, scene: ConstraintScene, rng: np.random.Generator) -> None:
        """After a failure: back off upwards, open, return to the observation pose, each
        only if it plans collision-free (otherwise stay: safer than a blind move)."""
        m = self.motion
        q = np.asarray(robot.joint_positions(), dtype=float)
        width = robot.gripper_width()
        T = m.pose(q)
        try:
            up = m.line(q, translate(T, [0.0, 0.0, 0.08]), rng, "recover")
            m.clear(scene, [q, *up], width, "recover")
            m.move(robot, up, self.cfg.approach_speed, "recover")
            q = np.asarray(robot.joint_positions(), dtype=float)
            if m.collision.collision(scene, q, self.grip.usable_width) is None:
                robot.gripper_move(self.grip.usable_width, self.grip.speed)
                width = robot.gripper_width()
            m.clear(scene, [q, self.observe_q], width, "recover")
            m.move(robot, [self.observe_q], None, "recover")
        except PlanningError:
            pass
