"""Where a pick-place sets its object down, checked before any grasp is planned: the support
height at the goal, the turns the object may be placed in (``place_turns``), the shift that
puts its area centre where the goal's is, and which of those turns leave its carried
outline clear of every other object (``free_turns``; none: the goal is occupied, and the
refusal names the occupant, so the coordinator can move it first). ``pick_place.PickPlace``
inherits these; the coordinator's goal-occupancy test asks ``goal_problem`` directly.
"""

from __future__ import annotations

import numpy as np

from actor_node import grasping
from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene
from actor_node.footprints import footprint_grid
from actor_node.place_turns import UNMATCHED_TURNS, Turns, TurnsThenLast, any_turn, place_turns
from rearrange_common import rotations
from rearrange_common.refusals import GOAL_OCCUPIED


def with_owned_columns(others: ConstraintScene, scene: ConstraintScene) -> ConstraintScene:
    """``others`` (each other object's own height map) with the columns of the arm's
    ``scene`` that another object's points top (``executor._owned_columns`` names them
    "<object> column_i_j"). The descent is checked against ``scene``, whose map of the
    merged cloud is up to a cell wider at an object's rim (a cell with one of its points over
    the floor is a column there, and not in the object's own map, which needs
    ``heightmap_min_points``): bins, seed 1, a soup can's goal 9 mm from a tuna can passed
    the goal check 5 mm aside, and every candidate's descent then hit the can's rim, refused
    as "no reachable grasp" for the last five steps instead of naming the can, or aiming
    further aside, where the place planned."""
    owned = [b for b in scene.boxes if " column_" in b.name]
    return ConstraintScene([*others.boxes, *owned], others.table_height) if owned else others


class PlaceGoal:
    """The goal-side checks of a pick-place; needs ``self.cfg`` (actors.yaml ``grasp``) and
    ``self.motion`` (for its ``cfg.points``)."""

    def place_support(self, scene: ConstraintScene, est: pc.ObjectEstimate,
                      target: np.ndarray) -> float:
        """Support height at the goal: the median constraint top under the footprint."""
        for grow in (0.0, 0.02, 0.04):  # the footprint, else around it if it was not seen
            grown = pc.ObjectEstimate(est.centre, est.bottom, est.top, est.axes,
                                      est.half + grow, est.points)
            heights = scene.known_heights(footprint_grid(grown, target[:2], 7))
            if len(heights):
                return float(np.median(heights))
        return scene.table_height

    def place_turns(self, est: pc.ObjectEstimate, goal_points: np.ndarray | None
                    ) -> Turns:
        """``place_turns.place_turns`` with this actor's settings."""
        return place_turns(est, goal_points, self.cfg, self.motion.cfg.points)

    def referenced(self, turns: Turns, est: pc.ObjectEstimate,
                   goal_points: np.ndarray | None) -> Turns:
        """The turns' shifts for ``grasp.place_reference``: "rectangle" puts the footprint
        rectangle's centre on the target; "area" (given the goal's points) adds what puts the
        object's ``pointcloud.area_centre`` where the goal's is instead, each turn turning
        the object's own offset between the two centres."""
        if self.cfg.place_reference != "area" or goal_points is None or len(goal_points) < 5:
            return turns
        try:
            goal = pc.estimate(goal_points, settings=self.motion.cfg.points)
        except ValueError:
            return turns
        d_goal = pc.area_centre(goal.points) - goal.xy
        d_obj = pc.area_centre(est.points) - est.xy
        out = []
        for yaw, shift in turns:
            out.append((yaw, shift + d_goal - rotations.planar(yaw) @ d_obj))
        return tuple(out)

    def goal_problem(self, est: pc.ObjectEstimate, target: np.ndarray, place_support: float,
                     others: ConstraintScene, footprint: np.ndarray | None = None,
                     turns: Turns = UNMATCHED_TURNS) -> str | None:
        """Why the object cannot be set down at ``target``: in each of the ``turns``
        placing may take, the prism it is carried as (``grasping.carried_outline``,
        the geometry the place check tests) meets another object. None if one turn fits.
        Testing less here (the bare points) let goals pass that every candidate's descent
        then hit, refused as "no reachable grasp" instead of naming the occupant to move.
        ``footprint``: ``grasping.footprint_outline(est)``, where the caller tests many goals."""
        fits, why = self.free_turns(est, target, place_support, others, footprint, turns)
        return None if any_turn(fits) else why

    def free_turns(self, est: pc.ObjectEstimate, target: np.ndarray, place_support: float,
                   others: ConstraintScene, footprint: np.ndarray | None = None,
                   turns: Turns = UNMATCHED_TURNS) -> tuple[Turns, str | None]:
        """(the ``turns`` in which the object set down at ``target`` meets no other object,
        why the first one that does not fit does not, or None). The place may take only
        these: the carried prism leaves out its lowest ``CARRY_BOTTOM_GAP``, so its
        descent does not see a low neighbour (tabletop-6: a 21 cm box set down turned
        14 degrees, the turn that planned first, stood on a tray's rim and fell over,
        where the unturned footprint was free). A lazy last turn (``TurnsThenLast``) stays
        lazy: it is made, and tested, only when asked for."""
        lo = place_support + self.cfg.goal_clear_above  # a tray's floor is another object too
        hi = place_support + est.height + grasping.CARRY_PAD
        if footprint is None:
            footprint = grasping.footprint_outline(est)

        def hit(turn: tuple) -> str | None:
            outline = grasping.carried_outline(est, np.asarray(target)[:2] + turn[1], turn[0],
                                               outline=footprint)
            return others.collide_prism("the footprint at the goal", outline, lo, hi)

        lazy = isinstance(turns, TurnsThenLast)
        fits, why = [], None
        for turn in turns.turns if lazy else turns:
            h = hit(turn)
            if h is None:
                fits.append(turn)
            elif why is None:
                why = f"{GOAL_OCCUPIED}: {h}"
        if not lazy:
            return tuple(fits), why

        def last():
            extra = tuple(turns)[len(turns.turns):]
            return next((t for t in extra if hit(t) is None), None)

        return TurnsThenLast(tuple(fits), last), why or f"{GOAL_OCCUPIED}: the footprint " \
            "at the goal meets another object in every turn"
