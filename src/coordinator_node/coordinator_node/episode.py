"""The closed loop of the paper's Algorithm 1, one implementation for the node and the benchmark.

Segment the goal once; then, until every matched object is within tau of its goal (as
perceived, with ``decision.stop_margin_m`` to spare for perception's error) or 2N steps
have passed: observe, match current to goal objects, build the graph,
decide (object = argmax p_o, push if p_a > 0.5), send the decision to the actor, re-observe.
Where the observations come from and where decisions go is a ``Cell``: the in-process
simulator for the benchmark, the ROS graph (perception topics, actor action) for the node.
Objects already within that tolerance are not offered to the policy: they never block
another goal (goals do not overlap), so moving them can only cost. An object whose action
the actor refused or failed is not offered again until another action succeeds (the policy
is deterministic: it would repeat the same decision), nor one whose action the actor called
done that left it unplaced and less than ``decision.min_progress_m`` closer (after such a
push, its next push decision tries the pick-place first); objects are known across frames by
their matched goal, since perception's ids are per frame. A push the actor refuses (its path
is blocked by another object or a constraint, or no pusher pose fits) is followed at once by
a pick-place of the same object, within the same planning step (the coordinator chose the
object; the actor found the action that can move it), also where the push found the goal
occupied by another object (a pick-place may set the object down turned, and fit). An object
whose goal the actor finds occupied for the action it tried last is withheld until the
object the actor named as the occupant has been moved (the policy would otherwise choose it
again after any other success, for another refused step). An occupant the actor refuses for
its own goal, for whatever reason, is moved aside to a free spot in the same step
(``free_space``; the next spot if the actor refuses one), so that the goals it blocks free
up. Where every action on an object is refused and a refusal names another object in its
way (a push's swept footprint, the pusher's links), that object goes first if it is not yet
placed; if it is placed (a deadlock: the policy sees no paths), it is set aside off the
first object's corridor in the same step and waits for it, then returns to its goal (only
while two steps are left for that). An
object that counts as placed but covers the goal of the object refused for it is set down
on its own goal once more (once), in the same step. An object seen within tau but not the
margin, which an action got no closer, counts as placed (as near as the actors set it) until
something knocks it out of tau.
A refusal moves nothing, so the scene the policy saw still holds: the policy chooses
again in the same step among the objects not yet refused in it (its next-best object), until
the arm acts or every object has been refused.
Planning cost is the paper's "number of actions taken" (push 1, pick-place 3): an action the
actor refused before moving costs nothing (``refused`` counts them). The 2N limit counts
planning steps: a step ends when the arm acts (whatever came of it) or when the actor has
refused every object offered in it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment

from coordinator_node.corridors import (
    corridor,
    path_first,
    push_only_width,
    waiting_corridors,
    waiting_goals,
)
from coordinator_node.free_space import aside_candidates, aside_spots
from rearrange_common import config, refusals

PUSH, PICK_PLACE = "push", "pick_place"


class EpisodeError(RuntimeError):
    """The episode cannot start or go on; the message says why (for the /rearrange reply)."""


@dataclass(frozen=True)
class SceneObject:
    """One perceived object: what the graph and the matcher need."""

    id: str
    code: np.ndarray  # (12,) shape code E_phi(V)
    z: np.ndarray  # (3,) location in the robot base frame
    match: np.ndarray  # (10,) Siamese embedding
    pixels: int = 0
    width: float = 0.0  # least horizontal width of the visible footprint (m); 0 = unknown
    outline: np.ndarray | None = None  # (K, 2) convex outline seen from above; None = unknown
    bottom: float | None = None  # height of its lowest visible points; None = unknown
    top_outline: np.ndarray | None = None  # (K, 2) outline of its top (footprint.top_outline)


@dataclass(frozen=True)
class Scene:
    """One perceived frame: objects and constraints (constraint = (code, z)), and the
    constraints' points (N, 3), where given: the levels an object set aside stays on."""

    objects: list[SceneObject]
    constraints: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    stamp: float = 0.0
    constraint_points: np.ndarray | None = None


@dataclass(frozen=True)
class StepDecision:
    step: int
    object_id: str
    action: str  # PUSH | PICK_PLACE
    p_o: float
    p_a: float
    target: np.ndarray  # goal location z of the object


@dataclass(frozen=True)
class ActResult:
    success: bool
    message: str = ""


class Cell(Protocol):
    def observe(self) -> Scene: ...

    def execute(self, decision: StepDecision, scene: Scene, goal: SceneObject) -> ActResult: ...


class Policy(Protocol):
    def choose(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> tuple[int, bool, float, float]:
        """(current index, push?, p_o, p_a).

        A policy may also define ``target_for(scene, goal, correspondence, index)`` returning
        where the chosen object is to go (a buffer spot, say), or None for its matched goal;
        the loop calls it right after ``choose``. Without it the target is the matched goal.
        """
        ...


@dataclass
class EpisodeResult:
    success: bool
    message: str
    steps: int
    planning_cost: float
    decisions: list[StepDecision]
    object_ids: list[str]
    final_errors: list[float]
    decision_seconds: list[float] = field(default_factory=list)
    wall_seconds: float = 0.0
    outcomes: list[ActResult] = field(default_factory=list)  # the actor's answer per decision
    refused: int = 0  # decisions the actor refused before moving (no cost)


@dataclass
class _Waits:
    """What the loop remembers about objects that wait for others, by goal index (objects
    are known across frames by their matched goal: perception's ids are per frame)."""

    waiting: dict[int, int] = field(default_factory=dict)  # refused as occupied -> occupant
    yielding: dict[int, int] = field(default_factory=dict)  # set aside -> whose push it cleared
    short_pushes: set[int] = field(default_factory=set)  # a push "done" left unplaced, no closer
    replaced: set[int] = field(default_factory=set)  # placed occupants set down once more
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


def match_objects(current: Sequence[SceneObject], goal: Sequence[SceneObject]) -> np.ndarray:
    """Goal index of each current object: L2 distance of the match features (paper Sec.
    IV-A), made one-to-one with the Hungarian assignment; -1 where there is no goal left."""
    if not current or not goal:
        return -np.ones(len(current), dtype=np.int64)
    a = np.stack([o.match for o in current])
    b = np.stack([o.match for o in goal])
    cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    corr = -np.ones(len(current), dtype=np.int64)
    corr[rows] = cols
    return corr


def perceived_errors(scene: Scene, goal: Scene, corr: np.ndarray) -> np.ndarray:
    """Distance of each current object's location to its matched goal (inf if unmatched)."""
    errors = np.full(len(scene.objects), np.inf)
    for i, j in enumerate(corr):
        if j >= 0:
            errors[i] = float(np.linalg.norm(scene.objects[i].z - goal.objects[j].z))
    return errors


def infeasible_moves(scene: Scene, goal: Scene, corr: np.ndarray, max_grasp_width: float,
                     level_step: float) -> list[str]:
    """Why the goal cannot be reached, one reason per object (empty if nothing is seen).

    The one infeasibility the perceived scene shows for certain: an object too wide for the
    gripper (its least footprint width above ``max_grasp_width``) whose goal is on another
    level (its height changes by more than ``level_step``). It cannot be picked, and a push
    cannot lift it onto a shelf or down from one, so every step spent on it is wasted; the
    expert (sim_bridge.expert) rules such tasks out the same way. Objects of unknown width
    (0) are never declared infeasible.
    """
    reasons = []
    for i, j in enumerate(corr):
        if j < 0:
            continue
        obj, target = scene.objects[i], goal.objects[int(j)]
        dz = float(target.z[2] - obj.z[2])
        if obj.width > max_grasp_width and abs(dz) > level_step:
            reasons.append(f"{obj.id} is {obj.width * 100:.1f} cm wide, more than the gripper "
                           f"grasps ({max_grasp_width * 100:.1f} cm), and its goal is "
                           f"{abs(dz) * 100:.0f} cm {'higher' if dz > 0 else 'lower'}, on "
                           "another level: it can be neither picked nor pushed there")
    return reasons


def _act(cell: Cell, chosen: StepDecision, scene: Scene, target: SceneObject,
         log: tuple[list, list, Callable | None], costs, pick_first: bool = False,
         pick: bool = True) -> tuple[ActResult, float]:
    """Execute one choice: the actor sees what the policy cannot (a push path blocked by
    another object or a wall, a goal its footprint does not fit unturned), so a refused push
    is followed by a pick-place of the same object, in the same step; ``pick_first`` (a
    push of this object already ended short of its goal) tries the pick-place first and
    the push if that is refused; ``pick`` False: a push alone (the object is known to be
    ungraspable where it stands). Returns the last answer and the cost of what the arm did."""
    decisions, outcomes, on_decision = log
    cost = 0.0
    order = ((PICK_PLACE, PUSH) if pick_first else (PUSH, PICK_PLACE)) \
        if chosen.action == PUSH else (PICK_PLACE,)
    if not pick and chosen.action == PUSH:
        order = (PUSH,)
    for action in order:
        decision = replace(chosen, action=action)
        decisions.append(decision)
        if on_decision is not None:
            on_decision(decision)
        result = cell.execute(decision, scene, target)
        outcomes.append(result)
        acted = result.success or not refusals.is_refusal(result.message)
        if acted:  # the arm moved: the action counts, whatever came of it
            cost += costs.push if action == PUSH else costs.pick_place
        if acted:
            break
    return result, cost


def _offer(candidates: np.ndarray, corr: np.ndarray, waiting: dict[int, int],
           failed_goals: set[int]) -> np.ndarray | None:
    """The objects offered to the policy among ``candidates``: those not waiting for an
    occupant and not refused since the last success, where any are left; None if none is."""
    if not candidates.any():
        return None
    free = candidates & ~np.isin(corr, list(waiting))
    if free.any():
        candidates = free
    retry = candidates & ~np.isin(corr, list(failed_goals))
    return retry if retry.any() else candidates


def _no_progress(acted: tuple[int, float], errors: np.ndarray, corr: np.ndarray,
                 placed: float, min_progress: float) -> bool:
    """Whether the object of the last action (its goal index, its error before) is still
    not placed and came less than ``min_progress`` closer (False where it is not seen)."""
    k = np.flatnonzero(corr == acted[0])
    return bool(len(k)) and errors[k[0]] >= placed and errors[k[0]] > acted[1] - min_progress


def _occupant_goal(result: ActResult, scene: Scene, corr: np.ndarray) -> int | None:
    """The goal index of the object a goal-occupied refusal names, or None."""
    if result.success or not refusals.goal_occupied(result.message):
        return None
    named = refusals.occupant(result.message)
    k = next((k for k, o in enumerate(scene.objects) if o.id == named), None)
    return int(corr[k]) if k is not None and corr[k] >= 0 else None


def _set_aside(cell: Cell, chosen: StepDecision, scene: Scene, goal: Scene,
               corr: np.ndarray, index: int, log, costs, keep_clear: list[np.ndarray],
               tried: list[np.ndarray], keep_free: Sequence[np.ndarray] = (),
               cover_corridors: bool = True) -> tuple[ActResult | None, float]:
    """Move object ``index`` to the first free spot the actor accepts (a refusal moves
    nothing, so the next is tried in the same step): spots on its own level first (pushed,
    else carried, as ``_act`` does), then, carried, spots on any level (a bowl on the
    pantry's upper board had no free spot there, and the table was free); clear spots
    first, then spots that cover a goal, both off the corridors in ``keep_clear``, then
    spots on them; within each, spots on ``keep_free`` (the goals of those waiting for it,
    and of the object on its own goal) last. ``tried``: the spots refused for it since the
    arm last moved, skipped, with those refused now added. ``cover_corridors`` False: never
    on ``keep_clear`` (an object in the way of a push, whose corridor is what it moves off).
    An object that can come back only by a push (no grasp fits it) gets spots with a clear
    push back to its goal first (``aside_spots``' ``home``). Returns (the last answer, or
    None where there was no spot, and the cost)."""
    result, cost = None, 0.0
    target = goal.objects[corr[index]]
    passes = [(chosen.action, chosen.action == PICK_PLACE)]
    if chosen.action != PICK_PLACE:
        passes.append((PICK_PLACE, True))
    # Clear spots first, pushed or carried, then spots covering a goal, and only then spots
    # on the corridors of the pushes that wait for it: a tray pushed aside onto a flat box's
    # goal and the box then onto a plate's, each waiting for the next, moved aside four times
    # (tabletop-6); a bowl set aside on a flat box's corridor (bins: the only table left)
    # blocked it, was set aside again on its goal, then on its path, for eight steps.
    kinds = ((False, "clear"), (False, "crowded"), (True, "crowded"))
    passes = [(a, level, cover, which) for cover, which in kinds[:3 if cover_corridors else 2]
              for a, level in passes]
    me = scene.objects[index].id  # nothing moved in this step: its refusals in it still hold
    graspable = not any(d.object_id == me and d.step == chosen.step
                        and refusals.ungraspable_here(r.message)
                        for d, r in zip(log[0], log[1], strict=True))  # refusals.NO_GRASP
    candidates: dict[tuple[bool, bool], tuple] = {}  # the grid's gaps, once per level and cover
    for action, any_level, cover, which in passes:
        if action == PICK_PLACE and not graspable or cover and not keep_clear:
            continue
        if (any_level, cover) not in candidates:
            candidates[any_level, cover] = aside_candidates(scene, goal, index, keep_clear,
                                                            any_level, cover)
        pushed_back = not graspable or scene.objects[index].width > push_only_width()
        for spot in aside_spots(scene, goal, index, keep_clear, any_level, cover, tried, which,
                                keep_free, candidates[any_level, cover],
                                home=target if pushed_back else None):
            if any(np.allclose(spot[:2], t[:2]) for t in tried):
                continue
            tried.append(spot)
            first = len(log[1])
            result, spent = _act(cell, replace(chosen, object_id=me, action=action,
                                               target=spot),
                                 scene, target, log, costs, pick=graspable)
            cost += spent
            if result.success or not refusals.is_refusal(result.message):
                return result, cost
            graspable &= not any(refusals.ungraspable_here(r.message) for r in log[1][first:])
            if action == PICK_PLACE and not graspable:
                break
    return result, cost


def _step(cell: Cell, policy: Policy, scene: Scene, goal: Scene, corr: np.ndarray,
          index: int, push: bool, p_o: float, p_a: float, step: int,
          log: tuple[list, list, Callable | None], costs, waits: _Waits,
          movable: np.ndarray, steps_left: int = 1 << 30) -> tuple[ActResult, float, int]:
    """Carry out the policy's choice of ``index``: to its target (the matched goal, or where
    ``policy.target_for`` sends it), and, in the same step, aside to a free spot where it
    stands on a goal another object waits for and cannot reach its own, or, where it can
    reach its goal by no action because a placed object stands in its push's way, that
    object aside, off its corridor (``waits.yielding`` records it). Where a placed object
    covers its goal, that one is set down on its own goal once more (``waits.replaced``).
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
    result, cost = _act(cell, chosen, scene, target, log, costs,
                        int(corr[index]) in waits.short_pushes)
    if result.success or not refusals.is_refusal(result.message):
        return result, cost, index
    if int(corr[index]) in waits.waiting.values():
        # It stands on another's goal (a refusal named it) and cannot reach its own:
        # taken (a cycle that moves to the goals never undo), or out of the actor's
        # reach from here (no pusher pose, no grasp that clears its goal's neighbours).
        # Either way the goals it blocks free up only if it moves aside, in this step,
        # off the corridors of the pushes that wait for it. Its spot keeps off their goals,
        # and off the goal of the object on its own goal, where it can: set down there, it
        # makes a swap that costs one more move aside (tabletop-6: a tray refused for its
        # goal, taken by a flat box, was pushed aside onto the box's goal).
        occupant = _occupant_goal(result, scene, corr)
        keep_free = waiting_goals(goal, int(corr[index]), waits.waiting)
        if occupant is not None and goal.objects[occupant].outline is not None:
            keep_free.append(goal.objects[occupant].outline)
        moved, spent = _set_aside(cell, chosen, scene, goal, corr, index, log, costs,
                                  waiting_corridors(scene, goal, corr, index, waits.waiting),
                                  waits.refused_aside.setdefault(int(corr[index]), []),
                                  keep_free)
        cost += spent
        if moved is not None and (moved.success or not refusals.is_refusal(moved.message)):
            return moved, cost, index
        result = moved or result  # every spot refused too: is an object in the way?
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
        again, spent = _act(cell, StepDecision(step, scene.objects[k].id, PUSH, p_o, p_a,
                                               np.asarray(home.z, dtype=float)),
                            scene, home, log, costs)
        cost += spent
        if again.success or not refusals.is_refusal(again.message):
            return again, cost, k
    named = [where[n] for r in log[1][first:] for n in refusals.named_objects(r.message, where)]
    blocker = next((b for b in named if b != index and corr[b] >= 0), None)
    if blocker is None or not np.allclose(aim, target.z):
        return result, cost, index
    mine, theirs = int(corr[index]), int(corr[blocker])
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
    moved, spent = _set_aside(cell, replace(chosen, action=PUSH), scene, goal, corr,
                              blocker, log, costs, corridor(obj, target.z),
                              waits.refused_aside.setdefault(theirs, []),
                              [target.outline] if target.outline is not None else [],
                              cover_corridors=False)
    if moved is None or not moved.success and refusals.is_refusal(moved.message):
        return result, cost + spent, index
    waits.yielding[theirs] = mine
    waits.cleared.add((theirs, mine))
    return moved, cost + spent, blocker


def run_episode(goal: Scene, cell: Cell, policy: Policy, max_steps: int = 0,
                on_decision: Callable[[StepDecision], None] | None = None,
                should_stop: Callable[[], bool] | None = None,
                task_cfg: config.TaskConfig | None = None,
                observe_retries: int = 2, timeout_s: float = 0.0) -> EpisodeResult:
    """Rearrange until the perceived scene matches ``goal`` or the step budget runs out;
    ``timeout_s`` (0: none) ends it as failed between two actions once it has run longer."""
    task_cfg = task_cfg or config.task()
    tau, costs = task_cfg.success.tau_m, task_cfg.costs
    placed = tau - config.coordinator().decision.stop_margin_m  # as perceived
    start = time.monotonic()
    n = len(goal.objects)
    if n == 0:
        raise EpisodeError("the goal image shows no objects")
    limit = max_steps if max_steps > 0 else task_cfg.step_limit(n)
    decisions: list[StepDecision] = []
    times: list[float] = []
    outcomes: list[ActResult] = []
    cost = 0.0
    failed_goals: set[int] = set()  # goal indices whose last attempt failed
    acted: tuple[int, float] | None = None  # the last action's goal index and error before it
    min_progress = config.coordinator().decision.min_progress_m
    waits = _Waits()

    steps = 0  # planning steps: each ends when the arm acts or every object was refused
    timeout = f"timed out: the episode ran longer than {timeout_s:.0f} s"

    def timed_out() -> bool:
        return timeout_s > 0.0 and time.monotonic() - start > timeout_s

    def finish(success: bool, message: str, scene: Scene, corr: np.ndarray) -> EpisodeResult:
        errors = perceived_errors(scene, goal, corr)
        refused = sum(not r.success and refusals.is_refusal(r.message) for r in outcomes)
        return EpisodeResult(success, message, steps, cost, decisions,
                             [o.id for o in scene.objects], [float(e) for e in errors], times,
                             time.monotonic() - start, outcomes, refused)

    while True:
        scene = cell.observe()
        for _ in range(observe_retries):  # one flickering segmentation is not a failure
            if len(scene.objects) == n:
                break
            scene = cell.observe()
        corr = match_objects(scene.objects, goal.objects)
        disagree = (f"the scene shows {len(scene.objects)} objects but the goal {n}: the goal "
                    "and the scene disagree")
        # Before the first action a count mismatch means a wrong goal; later it is usually
        # two objects pushed into touching, seen as one, which acting on the matched
        # objects can undo: go on with those, but never declare success on it.
        if len(scene.objects) != n and steps == 0:
            return finish(False, disagree, scene, corr)
        errors = perceived_errors(scene, goal, corr)
        if acted is not None and _no_progress(acted, errors, corr, placed, min_progress):
            failed_goals.add(acted[0])  # "done" but not placed: it would be chosen again
            if decisions[-1].action == PUSH:
                waits.short_pushes.add(acted[0])  # next time, the pick-place first
            waits.settled.add(acted[0])
        acted = None
        # Within tau but not the margin, and an action got it no closer: as near as the
        # actors set it (each retry cost a pick-place for a few millimetres). It is not
        # moved again, and counts as placed, until something knocks it out of tau.
        settled = np.isin(corr, list(waits.settled)) & (errors < tau)
        waits.settled = {int(g) for g in corr[settled]}
        if len(scene.objects) == n and ((errors < placed) | settled).all():
            near_only = settled & (errors >= placed)
            near = f"; {int(near_only.sum())} as near as the actors set them" \
                if near_only.any() else ""
            return finish(True, f"every object within {tau * 100:.0f} cm of its goal after "
                          f"{steps} steps{near}", scene, corr)
        if steps >= limit:
            break
        if should_stop is not None and should_stop():
            return finish(False, "episode cancelled", scene, corr)
        if timed_out():
            return finish(False, timeout, scene, corr)
        movable = (errors >= placed) & (corr >= 0) & ~settled
        if not movable.any():
            return finish(False, disagree, scene, corr)
        steps += 1
        tried = np.zeros(len(scene.objects), dtype=bool)  # refused in this step
        while True:
            offered = _offer(movable & ~tried, corr, waits.held(), failed_goals)
            if offered is None:  # every object refused in this step: the step is spent
                break
            t0 = time.perf_counter()
            index, push, p_o, p_a = policy.choose(scene, goal, corr, offered)
            first = path_first(scene, goal, corr, index, offered)
            if first is not None:  # too wide to grasp: pushed, whatever the policy's p_a
                index, _, p_o, p_a = policy.choose(scene, goal, corr,
                                                   np.arange(len(offered)) == first)
                push = True
            times.append(time.perf_counter() - t0)
            result, spent, about = _step(cell, policy, scene, goal, corr, index, push, p_o,
                                         p_a, steps - 1, (decisions, outcomes, on_decision),
                                         costs, waits, movable, limit - steps)
            cost += spent
            if not result.success and result.message.startswith("fatal:"):
                return finish(False, result.message, scene, corr)
            me = int(corr[about])
            if result.success:
                failed_goals.clear()
                waits.moved(me)
            else:
                failed_goals.add(me)
            occupant = _occupant_goal(result, scene, corr)
            if occupant is not None:
                waits.waiting[me] = occupant
            if result.success or not refusals.is_refusal(result.message):
                waits.refused_aside.clear()  # the scene changed
                if np.allclose(decisions[-1].target, goal.objects[me].z):  # not aside
                    acted = (me, float(errors[about]))
                break  # the arm acted: the scene changed, observe it again
            tried[index] = True  # nothing moved: the policy's next choice, same step
            if should_stop is not None and should_stop():
                return finish(False, "episode cancelled", scene, corr)
            if timed_out():
                return finish(False, timeout, scene, corr)
    budget = f"{limit} steps = 2N" if max_steps <= 0 else f"{limit} steps, as asked"
    return finish(False, f"step limit reached ({budget}) with objects still away from their "
                  "goals", scene, corr)
