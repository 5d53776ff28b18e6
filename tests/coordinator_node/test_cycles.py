"""The member of a cycle of taken goals that the loop sets aside (coordinator_node.cycles).

The episode test uses ``OutlineCell`` (test_episode's test double: it moves an object
straight to its target, or refuses): a goal counts as occupied while another object's
centre stands within 3 cm of it."""

import numpy as np

from coordinator_node import cycles
from coordinator_node.episode import PICK_PLACE, PUSH, Scene, StepDecision, run_episode
from rearrange_common import config
from tests.coordinator_node.test_episode import (
    NO_GRASP_FITS,
    FirstMovable,
    OutlineCell,
    _boxed,
)


def test_the_cycle_of_waits_that_an_object_closes():
    # 0 waits for 1, 1 for 2: 2 waiting for 0 closes the cycle 2 -> 0 -> 1 -> 2
    assert cycles.waiting_cycle({0: 1, 1: 2}, 2, 0) == [2, 0, 1]
    assert cycles.waiting_cycle({0: 1}, 1, 0) == [1, 0]  # a swap
    assert cycles.waiting_cycle({0: 1}, 2, 0) == []  # 1 waits for nobody: a chain
    assert cycles.waiting_cycle({0: 1, 1: 0}, 2, 0) == []  # a cycle 2 is not part of


def _three(names=("a", "b", "c")):
    goal = Scene([_boxed(n, k, (0.40 + 0.12 * k, 0.0)) for k, n in enumerate(names)])
    return goal, np.array([0, 1, 2])


def _member(monkeypatch, costs_by_goal):
    """cycle_member_aside over a scene whose objects' aside costs are ``costs_by_goal``."""
    goal, corr = _three()
    monkeypatch.setattr(cycles, "aside_cost", lambda scene, goal, corr, k, *a: costs_by_goal[k])
    chosen = StepDecision(0, "b", PUSH, 1.0, 0.9, goal.objects[1].z)
    return cycles.cycle_member_aside(goal, goal, corr, 1, 2, {2: 0, 0: 1}, {}, chosen,
                                     ([], [], None), config.task().costs)


def test_the_member_with_a_clear_spot_goes_aside_instead(monkeypatch):
    inf = (float("inf"), "")
    d = _member(monkeypatch, {0: inf, 1: inf, 2: (6.0, PICK_PLACE)})
    assert d is not None and d.object_id == "c" and d.action == PICK_PLACE
    assert np.allclose(d.target, [0.64, 0.0, 0.02])  # its goal: set_aside finds the spot
    d = _member(monkeypatch, {0: (2.0, PUSH), 1: inf, 2: (6.0, PICK_PLACE)})
    assert d.object_id == "a" and d.action == PUSH  # two pushes before two pick-places


def test_the_refused_object_goes_where_it_is_no_dearer_or_none_has_room(monkeypatch):
    inf = (float("inf"), "")
    assert _member(monkeypatch, {0: (6.0, PICK_PLACE), 1: (6.0, PICK_PLACE),
                                 2: (6.0, PICK_PLACE)}) is None
    assert _member(monkeypatch, {0: inf, 1: inf, 2: inf}) is None


def test_a_three_cycle_opens_at_the_member_with_room(monkeypatch):
    # a stands on c's goal, b on a's, c on b's: each waits for the next. The policy offers
    # a, c, then b; b (refused last, a waits for it) can only be pushed and has no clear
    # spot, c has one it is carried to: c goes aside, then b, a and c go home.
    goal = Scene([_boxed("a", 0, (0.40, 0.0)), _boxed("b", 1, (0.52, 0.0)),
                  _boxed("c", 2, (0.64, 0.0))])
    start = [_boxed("a", 0, (0.64, 0.0)), _boxed("b", 1, (0.40, 0.0)),
             _boxed("c", 2, (0.52, 0.0))]
    real = cycles.aside_cost
    monkeypatch.setattr(cycles, "aside_cost", lambda scene, goal, corr, k, *a: (
        (float("inf"), "") if scene.objects[k].id == "b" else real(scene, goal, corr, k, *a)))

    def refuse(d, done):
        if d.object_id == "b" and d.action == PICK_PLACE:
            return NO_GRASP_FITS
        for o in cell.objects.values():
            if o.id != d.object_id and np.linalg.norm(o.z[:2] - d.target[:2]) < 0.03:
                return ("refused: goal occupied by another object: the footprint at the "
                        f"goal hits {o.id}")
        return None

    class ACB(FirstMovable):
        def choose(self, scene, goal, corr, movable):
            i = next(k for n in ("a", "c", "b") for k, o in enumerate(scene.objects)
                     if o.id == n and movable[k])
            return i, True, 1.0, 0.9

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, ACB())
    assert result.success, result.message
    acted = [(d.step, d.object_id, d.action, np.allclose(
        d.target[:2], goal.objects["abc".index(d.object_id)].z[:2]))
        for d, r in zip(result.decisions, result.outcomes, strict=True) if r.success]
    assert acted[0][:2] == (0, "c") and not acted[0][3]  # aside: not b, which has no room
    assert [a[1] for a in acted[1:]] == ["b", "a", "c"] and all(a[3] for a in acted[1:])
