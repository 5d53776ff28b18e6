"""Where and how a push can go (paper Sec. IV-D), before the arm moves: the path check, the
pusher modes, the push height and the pusher's start behind the object.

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
``pushing.Push`` runs the push on these plans.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene
from actor_node.footprints import footprint_grid, goal_aims
from actor_node.motion import Motion, se3
from actor_node.occlusion import Shadows, finger_samples
from actor_node.robot_collision import link_boxes
from actor_node.trajectories import PlanningError
from rearrange_common import config
from rearrange_common.refusals import GOAL_OCCUPIED, HIDDEN, PATH_BLOCKED_BY_OBJECT

MODES = ((False, False), (True, False), (False, True), (True, True))
"""Pusher modes (flip, turn) in order of preference: the closed fingers' wide face forward
(hand x along the push), the same turned by pi, then the narrow face forward (hand y along
the push), whose hand is 7 cm instead of 21 cm wide across the path: for pushes along walls.
Where the palm would touch the object (a tall one), the wide-face modes pitched by
``push.tall_pitch_deg`` come first (``PushPlanner.modes``)."""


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


def unit_2d(v: np.ndarray) -> np.ndarray:
    """``v`` over its length; x where it has none (an object already on its target)."""
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.array([1.0, 0.0])


class PushPlanner:
    """The checks and poses of a push: what ``Push`` asks before and between its pushes."""

    def __init__(self, motion: Motion | None = None) -> None:
        self.motion = motion or Motion()
        self.cfg = self.motion.cfg.push
        self.grasp_cfg = self.motion.cfg.grasp
        self.step_tol = self.motion.cfg.collision.support_step
        self._object_scene: tuple[pc.ObjectEstimate, ConstraintScene] | None = None
        # The space the other objects hide from the camera, for the push being planned
        # (``Push.run`` sets it): a start whose fingers come down there may land on a part
        # of the object the camera did not see, as a grasp's may (``occlusion``).
        self.shadows: Shadows | None = None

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
        ``path_problem``; ``arm``: everything the arm must miss.

        The straight aims and the detours search pusher poses on budgets of their own
        (``push.max_pose_searches``, ``push.max_detour_searches``): where the pusher
        cannot come down behind the object (a neighbour stands there), every aim around the
        goal fails alike, and on one budget they left the detours, which come at the object
        from other sides, no search. A direction whose start fits no mode rules out,
        unsearched, the other aims and the first legs within ``push.same_start_deg`` of it:
        the start depends on the direction alone."""
        target = np.asarray(target, dtype=float)[:2]
        why, searches, occupied, occupant = None, 0, True, None
        blocked: list[np.ndarray] = []  # directions whose pusher start fits no mode
        same = math.cos(math.radians(self.cfg.same_start_deg))

        def start_ruled_out(to: np.ndarray) -> bool:
            return any(float(unit_2d(to - est.xy) @ b) > same for b in blocked)

        def pose_search(frm: pc.ObjectEstimate, to: np.ndarray) -> str | None:
            mode, reason, at_start = self._choose_mode(frm, to, arm, rng, q_seed)
            if mode is None and at_start and frm is est:
                blocked.append(unit_2d(to - est.xy))
            return None if mode is not None else reason

        # the goal, else a free spot within grasp.goal_slack of it
        for aim in goal_aims(target, self.grasp_cfg.goal_slack):
            problem = self.path_problem(est, aim, support, others)
            at_occupant = problem is not None and problem.startswith(GOAL_OCCUPIED)
            occupied &= at_occupant
            occupant = occupant or (problem if at_occupant else None)
            if problem is None and searches < self.cfg.max_pose_searches \
                    and not start_ruled_out(aim):
                searches += 1
                reason = pose_search(est, aim)
                if reason is None:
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
        searches = 0
        for via in self.detour_points(est, target):
            if not (ws.x[0] <= via[0] <= ws.x[1] and ws.y[0] <= via[1] <= ws.y[1]):
                continue
            if start_ruled_out(via):
                continue
            there = pc.moved(est, via - est.xy)
            if self.path_problem(est, via, support, others) is not None \
                    or self.path_problem(there, target, support, others) is not None:
                continue
            if searches >= self.cfg.max_detour_searches:
                break
            searches += 1
            if pose_search(est, via) is not None or pose_search(there, target) is not None:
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
        mode, why, _ = self._choose_mode(est, target, scene, rng, q_seed)
        return mode, why

    def _choose_mode(self, est: pc.ObjectEstimate, target: np.ndarray,
                     scene: ConstraintScene, rng: np.random.Generator, q_seed=None
                     ) -> tuple[tuple[bool, bool, float] | None, str, bool]:
        """``choose_mode`` and whether every mode failed at the path's start."""
        reasons, at_start = [], True
        for mode, why, where in self._mode_checks(est, target, scene, rng, q_seed):
            if why is None:
                return mode, "", False
            reasons.append(why)
            at_start &= where == "start"
        return None, "; ".join(dict.fromkeys(reasons)), at_start

    def fitting_modes(self, est: pc.ObjectEstimate, target: np.ndarray,
                      scene: ConstraintScene, rng: np.random.Generator, q_seed=None):
        """(mode, None) for each pusher mode, in order, that reaches the path's start,
        middle and end without touching a constraint, (mode, why not) for the others."""
        for mode, why, _ in self._mode_checks(est, target, scene, rng, q_seed):
            yield mode, why

    def _mode_checks(self, est: pc.ObjectEstimate, target: np.ndarray,
                     scene: ConstraintScene, rng: np.random.Generator, q_seed=None):
        """``fitting_modes`` with where each mode failed: "start", "middle", "end" or None."""
        d = unit_2d(target - est.xy)
        z = self.push_height(est, d)
        for mode in self.modes(est, d):
            try:
                start, _ = self.start_pose(est, d, mode, rng, q_seed)
            except PlanningError as err:
                yield mode, str(err), "start"
                continue
            back = est.xy - start
            why, where = None, None
            q = q_seed
            for what, xy in (("start", est.xy - back), ("middle", (est.xy + target) / 2 - back),
                             ("end", target - back)):
                res = self.motion.kin.ik(se3(pusher_pose(xy, z, d, *mode)), seed=q, rng=rng)
                if not res.success:
                    why = f"unreachable at the path's {what} {np.round(xy, 3).tolist()}"
                    where = what
                    break
                hit = self.motion.collision.collision(scene, res.q, 0.0)
                if hit:
                    why, where = f"{hit} at the path's {what}", what
                    break
                q = res.q
            yield mode, why, where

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
                hidden = self.hidden_start(pusher_pose(xy, z, d, *mode))
                if hidden is None:
                    return xy, res.q
                why = hidden
                continue
            why = f"{hit} at the push start"
        raise PlanningError(f"no push start within {c.max_start_back} m behind the object "
                            f"({why})")

    def hidden_start(self, pose: np.ndarray) -> str | None:
        """Why the closed fingers at a push start (grasp-frame ``pose``) come down where
        other objects hide the space from the camera, more of their volume than
        ``occlusion.max_hidden_fingers`` (``refusals.HIDDEN``, naming them), or None; always
        None unless ``occlusion.push_starts``."""
        occl = self.motion.cfg.occlusion
        cap = occl.max_hidden_fingers
        if self.shadows is None or cap >= 1.0 or not occl.push_starts:
            return None
        points = finger_samples(self.motion.collision, 0.0, pose)  # closed, as it pushes
        share = self.shadows.share_hidden(points)
        if share <= cap:
            return None
        casters = ", ".join(self.shadows.casters(points)) or "another object"
        return (f"{HIDDEN}: {share:.2f} of the fingers at the push start lie where the "
                f"camera's view hits {casters} first")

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
