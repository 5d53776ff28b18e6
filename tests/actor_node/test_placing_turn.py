"""Placing at the goal's yaw: the footprint centre the actor places by is the same spot on an
asymmetric object (a mug: towards its handle) only at the same yaw, so pick-place turns the
object to the goal's footprint; a symmetric one is turned no more than its symmetry needs.
And the actor aims at the goal summarised as it summarises the object it moves."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from actor_node import pointcloud as pc
from actor_node.executor import Decision, aim_at_goal
from actor_node.motion import Motion
from actor_node.pick_place import PickPlace
from actor_node.trajectories import PlanningError
from rearrange_common import config
from tests.actor_node.test_clutter import _dense_box, _scenes

GRASP = config.actors().grasp
STEP = GRASP.turn_step_deg


def _turns(est, goal):
    return pc.matching_turns(est, goal, STEP, GRASP.turn_tolerance, GRASP.turn_max_shift)


def _turned(points: np.ndarray, centre, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    out = points.copy()
    out[:, :2] = points[:, :2] @ np.array([[c, s], [-s, c]]) + centre
    return out


def _can(radius=0.032, height=0.085, step=0.003) -> np.ndarray:
    """Top and side samples of an upright cylinder about the origin."""
    top = [[x, y, height] for x in np.arange(-radius, radius, step)
           for y in np.arange(-radius, radius, step) if x * x + y * y <= radius ** 2]
    side = [[radius * math.cos(a), radius * math.sin(a), z]
            for a in np.arange(0.0, 2 * math.pi, step / radius)
            for z in np.arange(0.0, height, step)]
    return np.array(top + side)


def _mug(centre, yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(points, body centre) of the cell's mug (config/objects.yaml: a 3.2 cm radius, the
    handle 1.2 cm thick reaching 2.8 cm out on +x), turned by ``yaw``."""
    handle = _dense_box((0.032 + 0.014, 0.0), (0.028, 0.012, 0.04), step=0.003) \
        + [0.0, 0.0, 0.025]
    pts = _turned(np.concatenate([_can(), handle]), centre, yaw)
    return pts, np.asarray(centre, dtype=float)


def _angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def test_a_mug_turns_to_its_goals_yaw_and_lands_on_its_goal():
    now, body_now = _mug((0.45, 0.10), 0.3)
    goal, body_goal = _mug((0.55, -0.15), 2.2)
    est, goal_est = pc.estimate(now), pc.estimate(goal)
    turns = _turns(est, goal)
    first, shift = turns[0]
    assert abs(_angle(first - 1.9)) <= math.radians(STEP)
    assert len(turns) == 4  # a quarter turn apart
    assert np.allclose(np.cos(4.0 * (np.array([t for t, _ in turns]) - first)), 1.0)

    def landed(turn: float, shift=(0.0, 0.0)) -> float:  # the body, where the footprint
        c, s = math.cos(turn), math.sin(turn)             # centre is set on the goal's
        body = goal_est.xy + shift + np.array([[c, -s], [s, c]]) @ (body_now - est.xy)
        return float(np.linalg.norm(body - body_goal))

    assert landed(0.0) > 0.01  # unturned, the handle's offset points elsewhere
    assert landed(first, shift) < 0.004


def test_a_can_is_not_turned_and_a_box_at_most_a_quarter_turn():
    can = _turned(_can(), (0.45, 0.1), 0.0)
    assert _turns(pc.estimate(can), _turned(_can(), (0.5, -0.1), 1.0))[0][0] == 0.0
    box = _dense_box((0.0, 0.0), (0.10, 0.05, 0.08))
    turns = [t for t, _ in _turns(pc.estimate(_turned(box, (0.45, 0.1), 0.0)),
                                  _turned(box, (0.5, -0.1), 2.5))]
    assert abs(turns[0]) <= math.pi / 2
    assert abs(_angle(turns[0] - (2.5 - math.pi))) <= math.radians(STEP)
    assert abs(abs(_angle(turns[1] - turns[0])) - math.pi) < 1e-6  # then the half turn


def test_the_actor_aims_at_the_goal_summarised_like_the_object_keeping_the_offset():
    goal = _dense_box((0.50, 0.10), (0.06, 0.04, 0.08))
    reported = np.array([0.505, 0.10, 0.04])  # the coordinator's location, 5 mm off
    aside = reported + [0.0, 0.08, 0.0]  # a spot beside the goal
    d = Decision("pick_place", aside, goal + [0.0, -0.2, 0.0], goal, reported)
    aim, moved = aim_at_goal(d)
    assert np.allclose(aim[:2], [0.50, 0.18], atol=1e-3)
    assert np.allclose(moved - goal, [0.0, 0.08, 0.0])
    bare = Decision("pick_place", aside, goal + [0.0, -0.2, 0.0])
    assert aim_at_goal(bare)[0] is not None and np.allclose(aim_at_goal(bare)[0], aside)


@pytest.mark.parametrize("goal_yaw", [2.2])
def test_pick_place_plans_the_mug_at_its_goals_yaw(goal_yaw):
    now, _ = _mug((0.45, 0.15), 0.3)
    goal, _ = _mug((0.50, -0.15), goal_yaw)
    arm, support, others = _scenes({})
    pp = PickPlace(Motion())
    assert pp.place_turns(pc.estimate(now), goal)[0][0] == 0.0  # off by default
    pp.cfg = dataclasses.replace(pp.cfg, match_goal_yaw=True)
    q = np.asarray(config.sim().arm.park, dtype=float)
    plan = pp.plan(now, pc.estimate(goal).centre, arm, q, np.random.default_rng(0), "random",
                   support, others, goal_points=goal)
    first = pp.place_turns(pc.estimate(now), goal)[0][0]
    assert abs(_angle(first - (goal_yaw - 0.3))) <= math.radians(STEP)
    assert plan.turn == pytest.approx(first) or \
        abs(abs(_angle(plan.turn - first)) - math.pi / 2) < 1e-6  # a quarter where IK refused


def test_an_unturned_mug_is_set_down_by_its_area_centre_near_its_goal():
    """Without the turn a mug keeps its start yaw; put down by its footprint rectangle's
    centre, its body lands up to twice that centre's offset from the body away; by the
    area centre (``grasp.place_reference: area``, not the shipped setting) closer: 1.1
    against 2.1 cm on this mug seen whole."""
    pick = PickPlace(Motion())
    pick.cfg = dataclasses.replace(pick.cfg, place_reference="area")
    now, _ = _mug((0.45, 0.10), 0.3)
    goal, body_goal = _mug((0.50, -0.12), 0.3 + math.pi)
    est = pc.estimate(now)
    rect_turns = ((0.0, np.zeros(2)),)
    by_area = pick.referenced(rect_turns, est, goal)
    target = pc.estimate(goal).xy

    def body_after(turns):
        # the object moved so that its rectangle centre lands on the target + shift
        shift = target + turns[0][1] - est.xy
        return np.asarray((0.45, 0.10)) + shift

    err_rect = np.linalg.norm(body_after(rect_turns) - body_goal[:2])
    err_area = np.linalg.norm(body_after(by_area) - body_goal[:2])
    assert err_rect > 0.015, err_rect  # the case is real: the handle pulls the rectangle
    assert err_area < 0.6 * err_rect, (err_area, err_rect)  # 1.1 against 2.1 cm
    rect_pick = PickPlace(Motion())
    rect_pick.cfg = dataclasses.replace(pick.cfg, place_reference="rectangle")
    assert np.allclose(rect_pick.referenced(rect_turns, est, goal)[0][1], 0.0)


def _handle_blocks(centre, yaws, reach=0.06) -> dict[str, np.ndarray]:
    """Small blocks where a mug's handle would stand, turned by each of ``yaws``."""
    return {f"block_{k}": _dense_box((centre[0] + reach * math.cos(a),
                                      centre[1] + reach * math.sin(a)), (0.015, 0.015, 0.05))
            for k, a in enumerate(yaws)}


def test_the_goals_yaw_is_the_last_turn_tried_and_plans_where_the_others_are_taken():
    """With ``match_goal_yaw`` off, the quarter turns come first and the goal's own yaw
    last (``grasp.goal_yaw_last_resort``): with blocks where each quarter turn would put the
    handle (a mug beside a wall, novel), only the goal's yaw sets it down."""
    start, goal_yaw = 0.3, 0.3 + math.pi / 4
    now, _ = _mug((0.45, 0.15), start)
    goal, _ = _mug((0.50, -0.15), goal_yaw)
    pp = PickPlace(Motion())
    turns = pp.place_turns(pc.estimate(now), goal)
    assert [t for t, _ in turns[:4]] == [0.0, math.pi / 2, -math.pi / 2, math.pi]
    assert abs(_angle(turns[-1][0] - math.pi / 4)) <= math.radians(STEP)
    assert len(pp.place_turns(pc.estimate(now), goal)) == 5
    off = dataclasses.replace(pp.cfg, goal_yaw_last_resort=False)
    pp_off = PickPlace(Motion())
    pp_off.cfg = off
    assert len(pp_off.place_turns(pc.estimate(now), goal)) == 4
    arm, support, others = _scenes(_handle_blocks(
        (0.50, -0.15), [start + k * math.pi / 2 for k in range(4)]))
    q = np.asarray(config.sim().arm.park, dtype=float)
    target = pc.estimate(goal).centre
    plan = pp.plan(now, target, arm, q, np.random.default_rng(0), "random", support, others,
                   goal_points=goal)
    assert abs(_angle(plan.turn - math.pi / 4)) <= math.radians(STEP)
    with pytest.raises(PlanningError):  # the case is real: no quarter turn fits
        pp_off.plan(now, target, arm, q, np.random.default_rng(0), "random", support, others,
                    goal_points=goal)


def test_the_goal_yaw_fit_is_made_only_when_the_turns_before_it_are_used_up(monkeypatch):
    from actor_node import place_turns as turns_module

    calls = []
    real = pc.best_turn

    def counted(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(turns_module.pc, "best_turn", counted)
    now, _ = _mug((0.45, 0.15), 0.3)
    goal, _ = _mug((0.50, -0.15), 0.3 + math.pi / 4)
    turns = PickPlace(Motion()).place_turns(pc.estimate(now), goal)
    first = next(iter(turns))
    assert first[0] == 0.0 and not calls  # a plan whose first turn fits pays nothing
    assert len(list(turns)) == 5 and len(list(turns)) == 5 and len(calls) == 1  # then kept


def test_the_goal_yaw_fit_is_kept_for_the_same_points_and_given_out_as_a_copy():
    """A refused pick-place is often asked again in the same step, on the same points: the
    fit (0.7 s) is made once; a caller changing the shift it got changes nothing kept."""
    now, _ = _mug((0.45, 0.15), 0.3)
    goal, _ = _mug((0.50, -0.15), 0.3 + math.pi / 4)
    est = pc.estimate(now)
    hits = pc._BEST_TURNS.hits
    yaw, shift = pc.best_turn(est, goal, 5.0, 0.03)
    shift += 1.0
    again, kept = pc.best_turn(pc.estimate(now.copy()), goal.copy(), 5.0, 0.03)
    assert pc._BEST_TURNS.hits == hits + 1
    assert again == yaw and np.all(np.abs(kept) < 0.03)
    pc.best_turn(est, goal + [0.0, 0.0, 0.001], 5.0, 0.03)
    assert pc._BEST_TURNS.hits == hits + 1  # another goal view: fitted anew
