"""Which object of a cycle of taken goals the loop sets aside.

Each object of a cycle stands on the next one's goal, so no move to a goal undoes it: one
of them must go aside first. The policy chose one of them; ``recovery.carry_out`` set aside
whichever object the actor refused last, whatever room there was for it. On a crowded table
that was often a wide object that can only be pushed, with no clear spot within the push's
radius, pushed onto the very goal it was to free (tabletop-7, seed 0: a flat cracker box on
a bowl's goal, the box's goal under a standing cracker box, that box's goal under the bowl;
the flat box went 5 cm aside, still on the bowl's goal, and the bowl then went aside at a
pick-place's cost and never came back). Any member of the cycle opens it; the cheapest to
set aside and bring back goes: a clear spot (``free_space``'s: off every goal and every
other object) before one that covers a goal for a while, pushed (a push there and back)
before carried (a pick-place each way), and for an object only a push brings back, a spot
that push can return from.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coordinator_node.corridors import push_only_width, waiting_corridors, waiting_goals
from coordinator_node.free_space import aside_candidates, aside_spots
from coordinator_node.loop_types import PICK_PLACE, PUSH, Scene, StepDecision
from rearrange_common import refusals


def waiting_cycle(waiting: dict[int, int], start: int, first_occupant: int) -> list[int]:
    """The goal indices of the cycle of waits that ``start`` closes, ``start`` first: it
    waits for ``first_occupant``, which waits for the next (``waiting``: goal index ->
    the occupant's), back to ``start``; [] where the chain ends or loops elsewhere."""
    cycle, g = [start], first_occupant
    while g != start:
        if g in cycle or g not in waiting:
            return []
        cycle.append(g)
        g = waiting[g]
    return cycle


def graspable_at_start(log: tuple[list, list, object], chosen: StepDecision,
                       object_id: str) -> bool:
    """Whether no pick-place of ``object_id`` was refused for want of any grasp
    (``refusals.NO_GRASP``) in the step of ``chosen``: nothing has moved in it since, so such
    a refusal still holds."""
    return not any(d.object_id == object_id and d.step == chosen.step
                   and refusals.ungraspable_here(r.message)
                   for d, r in zip(log[0], log[1], strict=True))


def _cannot_grasp(scene: Scene, k: int, chosen: StepDecision,
                  log: tuple[list, list, object]) -> bool:
    """Object ``k`` is too wide for the gripper, or the actor found no grasp for it in this
    step (the scene has not changed since)."""
    return scene.objects[k].width > push_only_width() or \
        not graspable_at_start(log, chosen, scene.objects[k].id)


def aside_cost(scene: Scene, goal: Scene, corr: np.ndarray, k: int, waiting: dict[int, int],
               refused: Sequence[np.ndarray], graspable: bool, costs) -> tuple[float, str]:
    """(the cost of setting object ``k`` aside and bringing it back, the action that takes
    it there): a pushed spot costs two pushes, a carried one two pick-places; a spot that
    covers a goal for a while (``free_space``'s crowded spots) ``costs.pick_place`` more, as
    the object on that goal waits. An object that can come back only by a push counts only
    spots from which that push crosses no other goal (``free_space.aside_spots``'
    ``returns``). (inf, "") where there is no such spot."""
    corridors = waiting_corridors(scene, goal, corr, k, waiting)
    keep_free = waiting_goals(goal, int(corr[k]), waiting)
    pushed_back = not graspable or scene.objects[k].width > push_only_width()
    home = goal.objects[int(corr[k])] if pushed_back else None
    ways = [(False, PUSH, 2.0 * costs.push)]
    if graspable:
        ways.append((True, PICK_PLACE, 2.0 * costs.pick_place))
    candidates = {}  # the grid's gaps (the costly part), once per level: clear and crowded
    for which, extra in (("clear", 0.0), ("crowded", costs.pick_place)):
        for carried, action, cost in ways:
            if carried not in candidates:
                candidates[carried] = aside_candidates(scene, goal, k, corridors, carried)
            if aside_spots(scene, goal, k, corridors, any_level=carried, which=which,
                           refused=refused, keep_free=keep_free,
                           candidates=candidates[carried], home=home,
                           returns="free" if pushed_back else "any"):
                return cost + extra, action
    return float("inf"), ""


def cycle_member_aside(scene: Scene, goal: Scene, corr: np.ndarray, index: int,
                       occupant: int | None, waiting: dict[int, int],
                       refused_aside: dict[int, list[np.ndarray]], chosen: StepDecision,
                       log: tuple[list, list, object], costs) -> StepDecision | None:
    """The decision that sets aside another member of the cycle of taken goals that object
    ``index`` closes (it waits for ``occupant``, a goal index), where that one has a clear
    spot and ``index`` has none, or only a dearer one; None where ``index`` should go (no
    cycle, or no member better placed). The decision's target is the member's goal and its
    action the way to its spot; ``recovery.set_aside`` finds the spot."""
    if occupant is None:
        return None
    mine = int(corr[index])
    cycle = waiting_cycle(waiting, mine, occupant)
    if len(cycle) < 2:
        return None
    where = {int(g): k for k, g in enumerate(corr) if g >= 0}
    best, best_cost, best_action = index, None, ""
    for g in cycle:
        k = where.get(g)
        if k is None:
            continue
        cost, action = aside_cost(scene, goal, corr, k, waiting, refused_aside.get(g, []),
                                  not _cannot_grasp(scene, k, chosen, log), costs)
        if best_cost is None or cost < best_cost:
            best, best_cost, best_action = k, cost, action
    if best == index or best_cost is None or not np.isfinite(best_cost):
        return None
    member = scene.objects[best]
    return StepDecision(chosen.step, member.id, best_action, chosen.p_o, chosen.p_a,
                        np.asarray(goal.objects[corr[best]].z, dtype=float))
