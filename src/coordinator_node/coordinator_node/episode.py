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
again after any other success, for another refused step); where that last action is a
pick-place no grasp fits, the push before it names the occupant. An occupant the actor
refuses for its own goal, for whatever reason, is moved aside to a free spot in the same step
(``free_space``; the next spot if the actor refuses one), so that the goals it blocks free
up (in a cycle of taken goals, the member with a clear spot, ``cycles``); so is one
that was set down on its own goal and came to rest off it, where an object waits for it,
before it is set down there again (it waits for that object, then returns).
Where every action on an object is refused and a refusal names another object in its
way (a push's swept footprint, the pusher's links), that object goes first if it is not yet
placed (unless it waits for the first object: then the next one named goes first, placed or
not); if it is placed (a deadlock: the policy sees no paths), it is set aside off the
first object's corridor in the same step and waits for it, then returns to its goal (only
while two steps are left for that). An
object that counts as placed but covers the goal of the object refused for it is set down
on its own goal once more (once; a set-down the actor refused is tried again later), in
the same step. An object seen within tau but not the
margin, which an action got no closer, counts as placed (as near as the actors set it) until
something knocks it out of tau.
A refusal moves nothing, so the scene the policy saw still holds: the policy chooses
again in the same step among the objects not yet refused in it (its next-best object), until
the arm acts or every object has been refused. A policy that chooses an object it was not
offered spends the step without acting (nothing is sent): a step never spins on one object.
Planning cost is the paper's "number of actions taken" (push 1, pick-place 3, a push the actor
routed around an obstacle 3, as the paper's ungraspable object with no direct path and as the
expert's plans are charged): an action the actor refused before moving costs nothing
(``refused`` counts them). The 2N limit counts planning steps: a step ends when the arm acts
(whatever came of it) or when the actor has refused every object offered in it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from coordinator_node.corridors import path_first
from coordinator_node.goal_visibility import hidden_goals, hidden_note, largest_views
from coordinator_node.loop_types import (  # re-exported: the loop's types are imported from here
    PICK_PLACE,
    PUSH,
    ActResult,
    Cell,
    EpisodeError,
    EpisodeResult,
    Policy,
    Scene,
    SceneObject,
    StepDecision,
)
from coordinator_node.recovery import Waits, carry_out, occupant_named
from rearrange_common import config, refusals

__all__ = ["PICK_PLACE", "PUSH", "ActResult", "Cell", "EpisodeError", "EpisodeResult", "Policy",
           "Scene", "SceneObject", "StepDecision", "infeasible_moves", "match_objects",
           "perceived_errors", "run_episode"]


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
    waits = Waits()

    steps = 0  # planning steps: each ends when the arm acts or every object was refused
    timeout = f"timed out: the episode ran longer than {timeout_s:.0f} s"

    def timed_out() -> bool:
        return timeout_s > 0.0 and time.monotonic() - start > timeout_s

    views: dict[int, float] = {}  # goal index -> its object's largest view (goal_visibility)

    def finish(success: bool, message: str, scene: Scene, corr: np.ndarray) -> EpisodeResult:
        errors = perceived_errors(scene, goal, corr)
        message += hidden_note(hidden_goals(goal, views))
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
        largest_views(views, scene, corr)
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
        unplaced = {int(g) for g in corr[(errors >= placed) & (corr >= 0)]}
        if acted is not None and outcomes[-1].success and acted[0] in unplaced:
            waits.landed_off.add(acted[0])  # answered done, yet it came to rest off its goal
        waits.landed_off &= unplaced
        acted = None
        # Within tau but not the margin, and an action got it no closer: as near as the
        # actors set it (each retry cost a pick-place for a few millimetres). It is not
        # moved again, and counts as placed, until something knocks it out of tau.
        settled = np.isin(corr, list(waits.settled)) & (errors < tau)
        waits.settled = {int(g) for g in corr[settled]}
        # Success: every goal matched to an object placed on it. Segments matched to no goal
        # beside them are pieces of an object seen apart (a mug's handle once the mug is set
        # down turned: the scene had n objects before the first action).
        matched = corr >= 0
        if (len(set(corr[matched].tolist())) == n
                and ((errors < placed) | settled)[matched].all()):
            near_only = settled & (errors >= placed)
            near = f"; {int(near_only.sum())} as near as the actors set them" \
                if near_only.any() else ""
            extra = int((~matched).sum())
            pieces = (f"; {extra} more segment{'s' if extra > 1 else ''} seen, matched to no "
                      "goal") if extra else ""
            return finish(True, f"every object within {tau * 100:.0f} cm of its goal after "
                          f"{steps} steps{near}{pieces}", scene, corr)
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
            if not offered[index]:  # withheld or refused in this step: it would spin
                times.append(time.perf_counter() - t0)
                break
            first = path_first(scene, goal, corr, index, offered)
            if first is not None:  # too wide to grasp: pushed, whatever the policy's p_a
                index, _, p_o, p_a = policy.choose(scene, goal, corr,
                                                   np.arange(len(offered)) == first)
                push = True
            times.append(time.perf_counter() - t0)
            first_answer = len(outcomes)
            result, spent, about = carry_out(cell, policy, scene, goal, corr, index, push,
                                             p_o, p_a, steps - 1,
                                             (decisions, outcomes, on_decision), costs, waits,
                                             movable, limit - steps)
            cost += spent
            if not result.success and result.message.startswith("fatal:"):
                return finish(False, result.message, scene, corr)
            me = int(corr[about])
            if result.success:
                failed_goals.clear()
                waits.moved(me)
            else:
                failed_goals.add(me)
            occupant = None if result.success else occupant_named(
                (decisions, outcomes, None), first_answer, scene.objects[about].id,
                goal.objects[me].z, scene, corr)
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
