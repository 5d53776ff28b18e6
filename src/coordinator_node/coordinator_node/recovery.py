"""What the episode loop does with one choice of the policy when the actor refuses it: the
pick-place after a refused push, the occupant moved aside, the placed object in the way set
aside off the corridor and brought back, the placed object set down once more (the rules
are described in ``episode``'s docstring). ``carry_out`` is the entry point; ``Waits`` is
what the loop remembers between steps."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from coordinator_node.corridors import (
    corridor,
    push_only_width,
    waiting_corridors,
    waiting_goals,
)
from coordinator_node.cycles import cycle_member_aside, graspable_at_start
from coordinator_node.free_space import aside_candidates, aside_spots
from coordinator_node.loop_types import (
    PICK_PLACE,
    PUSH,
    ActResult,
    Cell,
    Policy,
    Scene,
    SceneObject,
    StepDecision,
)
from rearrange_common import refusals


@dataclass
class Waits:
    """What the loop remembers about objects that wait for others, by goal index (objects
    are known across frames by their matched goal: perception's ids are per frame)."""

    waiting: dict[int, int] = field(default_factory=dict)  # refused as occupied -> occupant
    yielding: dict[int, int] = field(default_factory=dict)  # set aside -> whose push it cleared
    short_pushes: set[int] = field(default_factory=set)  # a push "done" left unplaced, no closer
    replaced: set[int] = field(default_factory=set)  # placed occupants set down once more
    landed_off: set[int] = field(default_factory=set)  # set down on its goal, came to rest off
    settled: set[int] = field(default_factory=set)  # within tau; an action got it no closer
    # Spots aside the actor refused for an object since the arm last moved: the scene is the
    # same, so they are not offered again (shelf: a plate and a flat box on each other's
    # goals were offered the same three refused spots in eight steps running).
    refused_aside: dict[int, list[np.ndarray]] = field(default_factory=dict)
    cleared: set[tuple[int, int]] = field(default_factory=set)  # (placed, for whom) set aside

    def held(self) -> dict[int, int]:
        """Every goal index that waits for another (not offered while others are free)."""
        return {**self.waiting, **self.yielding}

    def moved(self, me: int) -> None:
        """Object ``me`` acted: those waiting for it go free."""
        self.waiting = {g: o for g, o in self.waiting.items() if o != me}
        self.yielding = {g: o for g, o in self.yielding.items() if o != me}


def act(cell: Cell, chosen: StepDecision, scene: Scene, target: SceneObject,
        log: tuple[list, list, Callable | None], costs, pick_first: bool = False,
        pick: bool = True, push: bool = True) -> tuple[ActResult, float]:
    """Execute one choice: the actor sees what the policy cannot (a push path blocked by
    another object or a wall, a goal its footprint does not fit unturned), so a refused push
    is followed by a pick-place of the same object, in the same step; ``pick_first`` (a
    push of this object already ended short of its goal) tries the pick-place first and
    the push if that is refused; ``pick`` False: a push alone (the object is known to be
    ungraspable where it stands). A pick-place the policy chose and the actor refused for
    any reason but an occupied goal (which a push, never turning the object, finds too) is
    followed by a push (bins task 2: a flat box the policy called a pick-place, no grasp
    fitting it, was refused the same pick-place in six steps); ``push`` False: not (a spot
    carried to, on another level). Nor after a pick-place refused as partly hidden
    (``refusals.HIDDEN``): the pusher comes down beside the object as the fingers would, and
    a soup can seen as a sliver behind a bottle stopped the arm in the push's approach as
    in the grasp (tabletop-6, seed 2); ``carry_out`` moves the object named in the camera's
    way instead. Returns the last answer and the cost of what the arm did."""
    decisions, outcomes, on_decision = log
    cost = 0.0
    order = ((PICK_PLACE, PUSH) if pick_first else (PUSH, PICK_PLACE)) \
        if chosen.action == PUSH else ((PICK_PLACE, PUSH) if push else (PICK_PLACE,))
    if not pick and chosen.action == PUSH:
        order = (PUSH,)
    for action in order:
        if action == PUSH and chosen.action == PICK_PLACE and outcomes \
                and (refusals.goal_occupied(outcomes[-1].message)
                     or refusals.partly_hidden(outcomes[-1].message)):
            break
        decision = replace(chosen, action=action)
        decisions.append(decision)
        if on_decision is not None:
            on_decision(decision)
        result = cell.execute(decision, scene, target)
        outcomes.append(result)
        acted = result.success or not refusals.is_refusal(result.message)
        if acted:  # the arm moved: the action counts, whatever came of it
            cost += action_cost(action, result, costs)
        if acted:
            break
    return result, cost


def action_cost(action: str, result: ActResult, costs) -> float:
    """The paper's cost of an action the arm carried out: a push 1, a pick-place 3, and a
    push routed around an obstacle (``ActResult.detour``) what the paper charges an
    ungraspable object with no direct path, 3 (the expert's plans are charged the same)."""
    if action != PUSH:
        return costs.pick_place
    return costs.ungraspable_no_direct_path if result.detour else costs.push


def occupant_goal(result: ActResult, scene: Scene, corr: np.ndarray) -> int | None:
    """The goal index of the object a goal-occupied refusal names, or None."""
    if result.success or not refusals.goal_occupied(result.message):
        return None
    named = refusals.occupant(result.message)
    k = next((k for k, o in enumerate(scene.objects) if o.id == named), None)
    return int(corr[k]) if k is not None and corr[k] >= 0 else None


def occupant_named(log: tuple[list, list, Callable | None], first: int, object_id: str,
                   aim: np.ndarray, scene: Scene, corr: np.ndarray) -> int | None:
    """The goal index of the occupant that the last answer since ``first`` about
    ``object_id`` at ``aim`` names, or None. Where that answer is a pick-place no grasp fits
    for any target (``refusals.NO_GRASP``: the object can only be pushed), the push's answer
    before it stands: a flat box whose push found its goal occupied waited for nobody, and
    the bottle on its goal, refused for its own goal with the box in its way, waited for the
    box (pantry task 2: six steps to the limit). Not where the pick-place was refused for
    another reason (no reachable grasp there): tabletop-5 task 0's flat box then waited for
    the object its push named, and an episode that succeeded in 7 steps ran out of them."""
    answers = [r for d, r in zip(log[0][first:], log[1][first:], strict=True)
               if d.object_id == object_id and np.allclose(d.target, aim)]
    for r in reversed(answers):
        occupant = occupant_goal(r, scene, corr)
        if occupant is not None:
            return occupant
        if not refusals.ungraspable_here(r.message):
            return None
    return None


def set_aside(cell: Cell, chosen: StepDecision, scene: Scene, goal: Scene,
              corr: np.ndarray, index: int, log, costs, keep_clear: list[np.ndarray],
              tried: list[np.ndarray], keep_free: Sequence[np.ndarray] = (),
              cover_corridors: bool = True) -> tuple[ActResult | None, float]:
    """Move object ``index`` to the first free spot the actor accepts (a refusal moves
    nothing, so the next is tried in the same step): spots on its own level first (pushed,
    else carried, as ``act`` does), then, carried, spots on any level (a bowl on the
    pantry's upper board had no free spot there, and the table was free); where the policy
    chose a pick-place, carried spots first, then pushed ones on its level; clear spots
    first, then spots that cover a goal, both off the corridors in ``keep_clear``, then
    spots on them; within each, spots on ``keep_free`` (the goals of those waiting for it,
    and of the object on its own goal) last. ``tried``: the spots refused for it since the
    arm last moved, skipped, with those refused now added (a spot refused to one action in
    this call is still offered to the other). ``cover_corridors`` False: never
    on ``keep_clear`` (an object in the way of a push, whose corridor is what it moves off).
    An object that can come back only by a push (no grasp fits it) gets spots with a clear
    push back to its goal first (``aside_spots``' ``home``). Returns (the last answer, or
    None where there was no spot, and the cost)."""
    result, cost = None, 0.0
    target = goal.objects[corr[index]]
    # The policy's action first; then the other one: a pushed object may be carried to any
    # level, and a carried one that no grasp takes where it stands is pushed on its level
    # (shelf: a plate the policy called a pick-place, its goal and a flat box's each taken
    # by the other, was refused every carried spot for eight steps and never pushed aside).
    passes = [(chosen.action, chosen.action == PICK_PLACE)]
    passes.append((PICK_PLACE, True) if chosen.action != PICK_PLACE else (PUSH, False))
    # Clear spots first, pushed or carried, then spots covering a goal, and only then spots
    # on the corridors of the pushes that wait for it: a tray pushed aside onto a flat box's
    # goal and the box then onto a plate's, each waiting for the next, moved aside four times
    # (tabletop-6); a bowl set aside on a flat box's corridor (bins: the only table left)
    # blocked it, was set aside again on its goal, then on its path, for eight steps.
    # An object that comes back only by a push (``home`` below) takes a spot with a clear way
    # back over a clear spot without one: a goal it covers for a while only waits, a blocked
    # way back strands it (tabletop-5 seed 5: a flat box carried to a clear spot behind the
    # plate's goal, the plate pushed home, the box refused its push back for the last four
    # steps).
    me = scene.objects[index].id  # nothing moved in this step: its refusals in it still hold
    graspable = graspable_at_start(log, chosen, me)
    too_wide = scene.objects[index].width > push_only_width()
    pushed_back = not graspable or too_wide
    kinds = ((False, "clear", "any"), (False, "crowded", "any"), (True, "crowded", "any"))
    if pushed_back:
        kinds = ((False, "clear", "free"), (False, "crowded", "free"), (False, "clear", "blocked"),
                 (False, "crowded", "blocked"), (True, "crowded", "any"))
    passes = [(a, level, cover, which, returns) for cover, which, returns in kinds
              if cover_corridors or not cover for a, level in passes]
    candidates: dict[tuple[bool, bool], tuple] = {}  # the grid's gaps, once per level and cover
    earlier = list(tried)  # refused in the steps before, since the arm last moved
    asked: set[tuple[str, float, float]] = set()  # (action, spot) sent in this call
    for action, any_level, cover, which, returns in passes:
        if action == PICK_PLACE and not graspable or cover and not keep_clear:
            continue
        if (any_level, cover) not in candidates:
            candidates[any_level, cover] = aside_candidates(scene, goal, index, keep_clear,
                                                            any_level, cover)
        pushed_back = not graspable or too_wide  # graspable may have turned False since
        for spot in aside_spots(scene, goal, index, keep_clear, any_level, cover, tried, which,
                                keep_free, candidates[any_level, cover],
                                home=target if pushed_back else None,
                                returns=returns if pushed_back else "any"):
            if any(np.allclose(spot[:2], t[:2]) for t in earlier) \
                    or _asked(action, spot) in asked:
                continue
            tried.append(spot)
            first = len(log[1])
            result, spent = act(cell, replace(chosen, object_id=me, action=action,
                                              target=spot),
                                scene, target, log, costs,
                                pick=graspable and _asked(PICK_PLACE, spot) not in asked,
                                push=False)
            asked.update(_asked(d.action, d.target) for d in log[0][first:])
            cost += spent
            if result.success or not refusals.is_refusal(result.message):
                return result, cost
            graspable &= not any(refusals.ungraspable_here(r.message) for r in log[1][first:])
            if action == PICK_PLACE and not graspable:
                break
    return result, cost


def _asked(action: str, spot: np.ndarray) -> tuple[str, float, float]:
    """A spot aside and the action sent to it, as ``set_aside`` remembers them (mm)."""
    return action, round(float(spot[0]), 3), round(float(spot[1]), 3)


def carry_out(cell: Cell, policy: Policy, scene: Scene, goal: Scene, corr: np.ndarray,
              index: int, push: bool, p_o: float, p_a: float, step: int,
              log: tuple[list, list, Callable | None], costs, waits: Waits,
              movable: np.ndarray, steps_left: int = 1 << 30
              ) -> tuple[ActResult, float, int]:
    """Carry out the policy's choice of ``index``: to its target (the matched goal, or where
    ``policy.target_for`` sends it), and, in the same step, aside to a free spot where it
    stands on a goal another object waits for and cannot reach its own, or, where it can
    reach its goal by no action because a placed object stands in its push's way, that
    object aside, off its corridor (``waits.yielding`` records it). Where a placed object
    covers its goal, that one is set down on its own goal once more (``waits.replaced``;
    not counted where the actor refused it).
    ``steps_left``: the planning steps after this one (a placed object is set aside only
    with two left: one for the move it makes way for, one to come back). Returns (the last
    answer, the cost, the index of the object that answer is about)."""
    obj = scene.objects[index]
    target = goal.objects[corr[index]]
    aim = np.asarray(target.z, dtype=float)
    target_for = getattr(policy, "target_for", None)
    if target_for is not None:  # e.g. a baseline clearing an occupied goal to free space
        spot = target_for(scene, goal, corr, index)
        if spot is not None:
            aim = np.asarray(spot, dtype=float)
    chosen = StepDecision(step, obj.id, PUSH if push else PICK_PLACE, p_o, p_a, aim)
    first = len(log[1])
    mine = int(corr[index])
    # Set down on its own goal, it came to rest off it, on the goal of an object that waits
    # for it: aside first, then the other, then it (novel task 0: a mustard bottle was set
    # down on its goal six times running beside a cracker box knocked off its own, each
    # covering the other's goal).
    landed_off = mine in waits.landed_off and mine in waits.waiting.values() \
        and np.allclose(aim, target.z)
    result, cost = None, 0.0
    if not landed_off:
        result, cost = act(cell, chosen, scene, target, log, costs, mine in waits.short_pushes)
        if result.success or not refusals.is_refusal(result.message):
            return result, cost, index
    if mine in waits.waiting.values():
        # It stands on another's goal (a refusal named it) and cannot reach its own:
        # taken (a cycle that moves to the goals never undo), or out of the actor's
        # reach from here (no pusher pose, no grasp that clears its goal's neighbours).
        # Either way the goals it blocks free up only if it moves aside, in this step,
        # off the corridors of the pushes that wait for it. Its spot keeps off their goals,
        # and off the goal of the object on its own goal, where it can: set down there, it
        # makes a swap that costs one more move aside (tabletop-6: a tray refused for its
        # goal, taken by a flat box, was pushed aside onto the box's goal).
        occupant = occupant_named(log, first, obj.id, target.z, scene, corr)
        if not landed_off and occupant is not None:
            # In a cycle of taken goals, the member with room aside goes (``cycles``).
            waiting = {**waits.waiting, mine: occupant}
            other = cycle_member_aside(scene, goal, corr, index, occupant, waiting,
                                       waits.refused_aside, chosen, log, costs)
            if other is not None:
                k = next(k for k, o in enumerate(scene.objects) if o.id == other.object_id)
                moved, spent = set_aside(cell, other, scene, goal, corr, k, log, costs,
                                         waiting_corridors(scene, goal, corr, k, waiting),
                                         waits.refused_aside.setdefault(int(corr[k]), []),
                                         waiting_goals(goal, int(corr[k]), waiting))
                cost += spent
                if moved is not None and (moved.success
                                          or not refusals.is_refusal(moved.message)):
                    return moved, cost, k
        keep_free = waiting_goals(goal, int(corr[index]), waits.waiting)
        if occupant is not None and goal.objects[occupant].outline is not None:
            keep_free.append(goal.objects[occupant].outline)
        moved, spent = set_aside(cell, chosen, scene, goal, corr, index, log, costs,
                                 waiting_corridors(scene, goal, corr, index, waits.waiting),
                                 waits.refused_aside.setdefault(int(corr[index]), []),
                                 keep_free)
        cost += spent
        if moved is not None and (moved.success or not refusals.is_refusal(moved.message)):
            if landed_off:  # back only after the one it made way for: it would land off again
                waits.landed_off.discard(mine)
                waits.yielding[mine] = next(g for g, o in waits.waiting.items() if o == mine)
            return moved, cost, index
        result = moved or result  # every spot refused too: is an object in the way?
    if landed_off:  # no spot aside took the object that landed off: its goal once more
        result, spent = act(cell, chosen, scene, target, log, costs, mine in waits.short_pushes)
        cost += spent
        if result.success or not refusals.is_refusal(result.message):
            return result, cost, index
    where = {o.id: k for k, o in enumerate(scene.objects)}
    # The occupant any answer about this goal named, not only the last answer's: a push
    # refused as occupied is followed by a pick-place refused for another reason (no grasp
    # fits a flat box), and the mug placed 2 cm over the box's goal was never set down again.
    home = [r.message for d, r in zip(log[0][first:], log[1][first:], strict=True)
            if d.object_id == obj.id and np.allclose(d.target, target.z)]
    k = where.get(next((o for o in map(refusals.occupant, home) if o), None), -1)
    if k >= 0 and corr[k] >= 0 and not movable[k] and int(corr[k]) not in waits.replaced \
            and np.allclose(aim, target.z):
        # The object on this goal counts as placed (within tau, as perceived) and will not
        # be offered again, yet its footprint covers this goal (placed 1-1.5 cm off, beside
        # a goal close to its own): set it down on its own goal once more, as exactly as
        # the actors can.
        waits.replaced.add(int(corr[k]))
        home = goal.objects[corr[k]]
        again, spent = act(cell, StepDecision(step, scene.objects[k].id, PUSH, p_o, p_a,
                                              np.asarray(home.z, dtype=float)),
                           scene, home, log, costs)
        cost += spent
        if again.success or not refusals.is_refusal(again.message):
            return again, cost, k
        # Refused, it did not move: it may be set down once more when the scene has changed
        # (novel: a banana placed 2.4 cm off over a cracker box's goal was refused its own,
        # a bowl on it; the bowl went aside, and the box was refused for four steps more).
        waits.replaced.discard(int(corr[k]))
    named = [where[n] for r in log[1][first:] for n in refusals.named_objects(r.message, where)]
    in_way = [b for b in dict.fromkeys(named) if b != index and corr[b] >= 0]
    # One that waits for this object cannot go first: waiting for it is a deadlock
    # (tabletop-6: a tuna can on a flat box's goal, the box behind it in the way of its own
    # push and the can the box's occupant, each waited for the other for eight steps). Another
    # one named in the way goes first instead, placed or not (a soup can beside the tuna can,
    # in the pusher's way to every spot aside).
    free = [b for b in in_way if waits.waiting.get(int(corr[b])) != mine]
    blocker = next(iter(free or in_way), None)
    if blocker is None or not np.allclose(aim, target.z):
        return result, cost, index
    theirs = int(corr[blocker])
    if movable[blocker] and waits.yielding.get(theirs) != mine:
        waits.waiting[mine] = theirs  # it has a goal to go to first: this one waits for it
        return result, cost, index
    if not movable[blocker] and (theirs, mine) in waits.cleared:
        # Set aside for this object once and back on its goal since: the object was still
        # refused (a wall in its pusher's way, novel), and a sugar box went aside and back
        # three times. Not again.
        return result, cost, index
    if not movable[blocker] and steps_left < 2:
        # A placed object set aside needs a step for the move it makes way for and one to
        # come back: with fewer left it would only end away from its goal (a soup can set
        # aside in the pantry's last step but one, a sugar box in tabletop-7's last).
        return result, cost, index
    # Placed (or already set aside for this object, and still in the way), in the way of
    # every action on this object (no grasp fits, no detour): a deadlock the policy, which
    # sees no paths, cannot break. Set it aside off this object's corridor, never on it
    # (a plate set aside for a flat box's push landed on the box's goal); it waits for
    # this object, then goes back to its goal.
    moved, spent = set_aside(cell, replace(chosen, action=PUSH), scene, goal, corr,
                             blocker, log, costs, corridor(obj, target.z),
                             waits.refused_aside.setdefault(theirs, []),
                             [target.outline] if target.outline is not None else [],
                             cover_corridors=False)
    if moved is None or not moved.success and refusals.is_refusal(moved.message):
        return result, cost + spent, index
    waits.yielding[theirs] = mine
    waits.cleared.add((theirs, mine))
    return moved, cost + spent, blocker
