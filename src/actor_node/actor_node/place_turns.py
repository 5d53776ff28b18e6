"""The turns about the vertical a pick-place tries at the place pose, in order (the hand keeps
its grasp otherwise): the quarter turns, an elongated object's long side along its goal's
first, the goal's own yaw last, or, with ``grasp.match_goal_yaw``, the goal's yaw first
(``pointcloud.matching_turns``). Each is (turn in rad, shift (2,) of the footprint centre
off the target)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from actor_node import pointcloud as pc
from rearrange_common import config

PLACE_YAWS = (0.0, math.pi / 2, -math.pi / 2, math.pi)
"""Turns about the vertical tried at the place pose, in order, when IK or collisions refuse
and the goal's points are not given (with them: ``place_turns``)."""

Turn = tuple[float, np.ndarray]
"""A way to place: (turn about the vertical in rad, shift (2,) of the footprint centre off
the target), ``pointcloud.matching_turns``."""

UNMATCHED_TURNS: tuple[Turn, ...] = tuple((t, np.zeros(2)) for t in PLACE_YAWS)


class TurnsThenLast:
    """``turns`` in order, then the one ``last()`` makes (or none), made only when asked for
    and then kept: the goal-yaw fit behind it costs 0.3-0.5 s a plan and is wanted only
    where every turn before it was refused."""

    def __init__(self, turns: tuple[Turn, ...], last: Callable[[], Turn | None]) -> None:
        self.turns, self._make, self._last = tuple(turns), last, None
        self._made = False

    def __iter__(self):
        yield from self.turns
        if not self._made:
            self._last, self._made = self._make(), True
        if self._last is not None:
            yield self._last

    def __len__(self) -> int:
        return sum(1 for _ in self)

    def __getitem__(self, k: int) -> Turn:
        return tuple(self)[k]


Turns = tuple[Turn, ...] | TurnsThenLast


def any_turn(turns: Turns) -> bool:
    """Whether ``turns`` holds one, making a lazy last turn only when no other is there."""
    if isinstance(turns, TurnsThenLast) and turns.turns:
        return True
    return len(turns) > 0


def _apart(yaw: float, turns, near: float) -> bool:
    """Whether ``yaw`` is at least ``near`` (rad) from every one of ``turns`` (rad), round
    the circle."""
    return all(abs(math.remainder(yaw - t, 2 * math.pi)) >= near for t in turns)


def _aspect(est: pc.ObjectEstimate) -> float:
    """How many times longer than wide the footprint rectangle is."""
    return float(est.half.max() / max(float(est.half.min()), 1e-9))


def _long_yaw(est: pc.ObjectEstimate) -> float:
    """Yaw (rad) of the footprint rectangle's long side."""
    k = int(np.argmax(est.half))
    return math.atan2(est.axes[1, k], est.axes[0, k])


def place_turns(est: pc.ObjectEstimate, goal_points: np.ndarray | None,
                cfg: config.ActorGrasp, points: config.ActorPoints) -> Turns:
    """The turns placing tries, in order: with ``grasp.match_goal_yaw``, to the goal's
    yaw first where its points are given (``pointcloud.matching_turns``, shifted onto
    the goal's footprint), else none, then the quarter turns; without it, an elongated
    object's long side along its goal's first (``aligned_turns``), and, with
    ``grasp.goal_yaw_last_resort``, the goal's yaw (``pointcloud.best_turn``) last."""
    if goal_points is None or len(goal_points) == 0:
        return UNMATCHED_TURNS
    if cfg.match_goal_yaw:
        try:
            return pc.matching_turns(est, goal_points, cfg.turn_step_deg,
                                     cfg.turn_tolerance, cfg.turn_max_shift)
        except ValueError:  # too few valid goal points to compare footprints
            return UNMATCHED_TURNS
    turns = aligned_turns(est, goal_points, cfg, points)
    if not cfg.goal_yaw_last_resort:
        return turns

    def goal_yaw() -> Turn | None:
        # Last, the goal's own yaw: a mug whose handle the quarter turns all put into
        # the wall beside its goal fits there only as it stood in the goal image.
        try:
            yaw, shift = pc.best_turn(est, goal_points, cfg.turn_step_deg,
                                      cfg.turn_max_shift)
        except ValueError:
            return None
        fresh = _apart(yaw, [t for t, _ in turns], math.radians(cfg.turn_step_deg))
        return (yaw, shift) if fresh else None

    return TurnsThenLast(turns, goal_yaw)


def aligned_turns(est: pc.ObjectEstimate, goal_points: np.ndarray, cfg: config.ActorGrasp,
                  points: config.ActorPoints) -> tuple[Turn, ...]:
    """The turns for an elongated object (``grasp.align_min_aspect``) whose goal is
    elongated too: the one that lays its footprint rectangle's long side along the
    goal's (within a quarter turn), then the half turn from it, then the quarter turns;
    otherwise the quarter turns alone. The rectangles alone, not the points' fit: a
    banana fitted to its goal's points turned 175 deg and landed 28 cm off."""
    need = cfg.align_min_aspect
    try:
        goal = pc.estimate(goal_points, settings=points)
    except ValueError:
        return UNMATCHED_TURNS
    if need <= 0.0 or min(_aspect(est), _aspect(goal)) < need:
        return UNMATCHED_TURNS
    turn = (_long_yaw(goal) - _long_yaw(est) + math.pi / 2) % math.pi - math.pi / 2
    back = turn - math.copysign(math.pi, turn) if abs(turn) > 1e-9 else math.pi
    firsts = [turn, back]
    near = math.radians(cfg.turn_step_deg)  # the same turn, as placing goes
    rest = [t for t in PLACE_YAWS if _apart(t, firsts, near)]
    return tuple((t, np.zeros(2)) for t in (*firsts, *rest))
