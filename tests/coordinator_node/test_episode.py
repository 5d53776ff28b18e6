"""The episode loop stops at success and at 2N steps, reports steps, cost and decisions.

``DirectMoveCell`` is a test double: it "executes" a decision by moving the perceived object
straight to its target (no robot), or not at all when told to fail."""

import numpy as np
import pytest

from coordinator_node.corridors import push_only_width
from coordinator_node.episode import (
    PICK_PLACE,
    PUSH,
    ActResult,
    EpisodeError,
    Scene,
    SceneObject,
    match_objects,
    run_episode,
)


class DirectMoveCell:
    def __init__(self, objects, moves=True):
        self.objects = {o.id: o for o in objects}
        self.moves = moves
        self.executed = []

    def observe(self):
        return Scene(list(self.objects.values()))

    def execute(self, decision, scene, goal):
        self.executed.append(decision)
        if self.moves:
            o = self.objects[decision.object_id]
            self.objects[o.id] = SceneObject(o.id, o.code, np.asarray(decision.target), o.match)
        return ActResult(True)


class FirstMovable:
    """Picks the first movable object; pushes even-indexed ones."""

    def choose(self, scene, goal, corr, movable):
        i = int(np.flatnonzero(movable)[0])
        return i, i % 2 == 0, 1.0, 0.9 if i % 2 == 0 else 0.1


def _objects(rng, n, offset):
    return [SceneObject(f"o{i}", np.zeros(12), rng.uniform(0, 0.5, 3) + offset, np.eye(10)[i])
            for i in range(n)]


def test_stops_at_success_with_cost_and_decisions():
    rng = np.random.default_rng(0)
    goal = Scene(_objects(rng, 4, 0.0))
    start = [SceneObject(o.id, o.code, o.z + 0.2, o.match) for o in goal.objects[::-1]]
    cell = DirectMoveCell(start)
    seen = []
    result = run_episode(goal, cell, FirstMovable(), on_decision=seen.append)
    assert result.success and result.steps == 4 and len(seen) == 4
    assert result.planning_cost == sum(1 if d.action == PUSH else 3 for d in seen)
    assert {d.action for d in seen} == {PUSH, PICK_PLACE}
    assert max(result.final_errors) < 0.03


class DetourCell(DirectMoveCell):
    """Test double: moves objects directly and answers every push of ``around`` as pushed
    around an obstacle (through a via point)."""

    def __init__(self, objects, around):
        super().__init__(objects)
        self.around = around

    def execute(self, decision, scene, goal):
        result = super().execute(decision, scene, goal)
        return ActResult(result.success, result.message,
                         decision.action == PUSH and decision.object_id in self.around)


def test_a_push_around_an_obstacle_costs_as_the_papers_indirect_push():
    rng = np.random.default_rng(0)
    goal = Scene(_objects(rng, 4, 0.0))
    cell = DetourCell([SceneObject(o.id, o.code, o.z + 0.2, o.match) for o in goal.objects],
                      {"o0"})
    seen = []
    result = run_episode(goal, cell, FirstMovable(), on_decision=seen.append)
    assert result.success and [(d.object_id, d.action) for d in seen] == [
        ("o0", PUSH), ("o1", PICK_PLACE), ("o2", PUSH), ("o3", PICK_PLACE)]
    assert result.planning_cost == 3 + 3 + 1 + 3  # o0's push went around: 3, as the expert's


def test_stops_at_two_n_steps():
    rng = np.random.default_rng(1)
    goal = Scene(_objects(rng, 3, 0.0))
    cell = DirectMoveCell([SceneObject(o.id, o.code, o.z + 0.2, o.match) for o in goal.objects],
                          moves=False)
    result = run_episode(goal, cell, FirstMovable())
    assert not result.success and result.steps == 6 and "step limit" in result.message


def test_bad_goals_and_count_mismatch():
    rng = np.random.default_rng(2)
    with pytest.raises(EpisodeError, match="no objects"):
        run_episode(Scene([]), DirectMoveCell([]), FirstMovable())
    goal = Scene(_objects(rng, 3, 0.0))
    result = run_episode(goal, DirectMoveCell(_objects(rng, 2, 0.1)), FirstMovable())
    assert not result.success and "disagree" in result.message and result.steps == 0


def test_matching_is_one_to_one():
    rng = np.random.default_rng(3)
    goal = _objects(rng, 4, 0.0)
    same = [SceneObject(o.id, o.code, o.z, o.match * 0 + goal[0].match) for o in goal]
    corr = match_objects(same, goal)
    assert sorted(corr.tolist()) == [0, 1, 2, 3]
    perm = [2, 0, 3, 1]
    corr = match_objects([goal[i] for i in perm], goal)
    assert corr.tolist() == perm


class RefusingCell(DirectMoveCell):
    """Test double: refuses a decision with the message ``refusal(decision, executed)``
    returns (None: moves the object directly)."""

    def __init__(self, objects, refusal):
        super().__init__(objects)
        self.refusal = refusal

    def execute(self, decision, scene, goal):
        message = self.refusal(decision, self.executed)
        if message is not None:
            self.executed.append(decision)
            return ActResult(False, message)
        return super().execute(decision, scene, goal)


def _away(goal):
    return [SceneObject(o.id, o.code, o.z + 0.2, o.match) for o in goal.objects]


def test_a_refused_object_is_not_chosen_again_until_something_succeeds():
    rng = np.random.default_rng(4)
    goal = Scene(_objects(rng, 3, 0.0))
    # every action on o0 is refused
    cell = RefusingCell(_away(goal), lambda d, _: "refused: test double"
                        if d.object_id == "o0" else None)
    result = run_episode(goal, cell, FirstMovable())
    chosen = [(d.step, d.object_id, d.action) for d in result.decisions]
    # o0's refused push is followed by its pick-place (refused too); nothing moved, so the
    # policy's next choice, o1, is carried out in the same step; then o0 is offered again
    assert chosen[:6] == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place"),
                          (1, "o0", "push"), (1, "o0", "pick_place"), (1, "o2", "push")]
    # with only o0 left, each step in which it is refused is spent
    assert chosen[6:] == [(s, "o0", a) for s in range(2, 6) for a in ("push", "pick_place")]
    assert not result.success and result.steps == 6 and result.refused == 12


class Insisting:
    """Always chooses object 0, offered or not (as a baseline that ignores the mask)."""

    def choose(self, scene, goal, corr, movable):
        return 0, True, 1.0, 1.0


def test_a_choice_the_loop_did_not_offer_spends_the_step():
    """o0 is refused every time; a policy that picks it anyway must not spin in one step
    (the model baseline did, 632 refusals to the 600 s timeout): each step is spent after
    its refusals and the episode ends at 2N steps."""
    rng = np.random.default_rng(4)
    goal = Scene(_objects(rng, 3, 0.0))
    cell = RefusingCell(_away(goal), lambda d, _: "refused: test double"
                        if d.object_id == "o0" else None)
    result = run_episode(goal, cell, Insisting(), timeout_s=20.0)
    assert "step limit" in result.message and result.steps == 6
    # o0 is refused in step 0 (push, then pick-place) and withheld after that; every later
    # choice of it spends its step with nothing sent
    assert result.refused == 2 and [d.step for d in result.decisions] == [0, 0]


def test_a_step_goes_on_until_the_arm_acts():
    rng = np.random.default_rng(8)
    goal = Scene(_objects(rng, 4, 0.0))
    # o0, o1 and o2 cannot be moved before o3 has: each is refused, and o3 goes in step 0
    cell = RefusingCell(_away(goal), lambda d, done: (
        "refused: no reachable collision-free grasp (test double)"
        if d.object_id != "o3" and not any(e.object_id == "o3" for e in done
                                           if e.action == "pick_place") else None))
    result = run_episode(goal, cell, FirstMovable())
    assert result.success and result.steps == 4
    # o1's refused pick-place is followed by its push (refused too), as o0's push is by
    # its pick-place
    assert [(d.step, d.object_id, d.action) for d in result.decisions][:7] == [
        (0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place"),
        (0, "o1", "push"), (0, "o2", "push"), (0, "o2", "pick_place"), (0, "o3", "pick_place")]
    assert result.refused == 6 and result.planning_cost == 3 * 2 + 1 * 2


def test_a_refused_pick_place_is_followed_by_a_push_unless_the_goal_is_taken():
    rng = np.random.default_rng(8)
    goal = Scene(_objects(rng, 2, 0.0))
    # o1, which the policy picks and places, fits no grasp: its push moves it in the same
    # step (bins task 2: a flat box was refused the same pick-place in six steps)
    cell = RefusingCell(_away(goal), lambda d, _: "refused: no grasp candidate fits the "
                        "gripper (test double)" if d.object_id == "o1"
                        and d.action == "pick_place" else None)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success and result.steps == 2 and result.refused == 1
    assert [(d.step, d.object_id, d.action) for d in result.decisions] == [
        (0, "o0", "push"), (1, "o1", "pick_place"), (1, "o1", "push")]
    assert result.planning_cost == 1 + 1
    # refused because its goal is taken, it is not pushed: the push, which never turns the
    # object, would find the goal taken too
    cell = RefusingCell(_away(goal), lambda d, _: "refused: goal occupied by another "
                        "object: the footprint at the goal hits o9" if d.object_id == "o1"
                        else None)
    result = run_episode(goal, cell, FirstMovable(), max_steps=3)
    assert not result.success
    assert ("o1", "push") not in [(d.object_id, d.action) for d in result.decisions]


def test_a_refused_push_is_followed_by_a_pick_place_of_the_same_object():
    rng = np.random.default_rng(5)
    goal = Scene(_objects(rng, 2, 0.0))
    # every push is refused (a blocked path)
    cell = RefusingCell(_away(goal), lambda d, _: "refused: path blocked (test double)"
                        if d.action == "push" else None)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success
    assert [(d.step, d.object_id, d.action) for d in result.decisions] == [
        (0, "o0", "push"), (0, "o0", "pick_place"), (1, "o1", "pick_place")]
    assert result.planning_cost == 3 + 3  # the refused push moved nothing: no cost
    # the push and its pick-place are one planning step: the policy chose once
    assert result.refused == 1 and result.steps == 2
    assert [o.success for o in result.outcomes] == [False, True, True]


def test_a_push_refused_for_an_occupied_goal_is_followed_by_a_pick_place():
    rng = np.random.default_rng(6)
    goal = Scene(_objects(rng, 2, 0.0))
    # o0's unturned footprint does not fit its goal beside o1; set down turned, it does
    cell = RefusingCell(_away(goal), lambda d, done: (
        "refused: goal occupied by another object: the footprint at the goal hits o1"
        if d.object_id == "o0" and d.action == "push" else None))
    result = run_episode(goal, cell, FirstMovable())
    assert result.success
    assert [(d.step, d.object_id, d.action) for d in result.decisions] == [
        (0, "o0", "push"), (0, "o0", "pick_place"), (1, "o1", "pick_place")]
    assert result.refused == 1 and result.planning_cost == 3 + 3


def test_an_object_refused_for_an_occupied_goal_waits_for_its_occupant():
    rng = np.random.default_rng(7)
    goal = Scene(_objects(rng, 3, 0.0))
    # o0's goal is occupied by o2 until o2 has moved
    cell = RefusingCell(_away(goal), lambda d, done: (
        "refused: goal occupied by another object: the footprint at the goal hits o2"
        if d.object_id == "o0" and not any(e.object_id == "o2" for e in done) else None))
    result = run_episode(goal, cell, FirstMovable())
    assert result.success
    # o1's success does not bring o0 back before o2 has moved
    assert [(d.object_id, d.action) for d in result.decisions] == [
        ("o0", "push"), ("o0", "pick_place"), ("o1", "pick_place"), ("o2", "push"),
        ("o0", "push")]
    assert result.refused == 2


class MergingCell(DirectMoveCell):
    """Test double: after the first action, o1 and o2 are seen as one object for two
    observations (touching, segmented as one), then apart again."""

    def __init__(self, objects):
        super().__init__(objects)
        self.hidden_for = 0

    def execute(self, decision, scene, goal):
        if not self.executed:
            self.hidden_for = 2
        return super().execute(decision, scene, goal)

    def observe(self):
        objs = list(self.objects.values())
        if self.hidden_for > 0:
            self.hidden_for -= 1
            objs = [o for o in objs if o.id != "o2"]
        return Scene(objs)


def test_a_temporary_merge_does_not_end_the_episode():
    rng = np.random.default_rng(5)
    goal = Scene(_objects(rng, 4, 0.0))
    start = _away(goal)
    result = run_episode(goal, MergingCell(start), FirstMovable(), observe_retries=0)
    assert result.success, result.message
    assert result.steps == 4


class SplittingCell(DirectMoveCell):
    """Test double: once every object has been moved, o0 is also seen as a second, small
    segment (a mug's handle seen apart), matching no goal."""

    def observe(self):
        objs = list(self.objects.values())
        if len(self.executed) >= len(objs):
            o = self.objects["o0"]
            objs.append(SceneObject("o0_piece", o.code, o.z + 0.05, np.full(10, 0.1)))
        return Scene(objs)


def test_every_goal_placed_is_success_with_a_piece_seen_apart_but_not_with_one_unmatched():
    rng = np.random.default_rng(6)
    goal = Scene(_objects(rng, 4, 0.0))
    start = _away(goal)
    result = run_episode(goal, SplittingCell(start), FirstMovable(), observe_retries=0)
    assert result.success and result.steps == 4, result.message
    assert "1 more segment seen, matched to no goal" in result.message
    # merged for good (one goal has no object): never a success, however the rest stand
    cell = DirectMoveCell(start)
    cell.observe = lambda: Scene([o for o in cell.objects.values()
                                  if not (cell.executed and o.id == "o2")])
    result = run_episode(goal, cell, FirstMovable(), observe_retries=0)
    assert not result.success and len(cell.executed) >= 1, result.message


def test_the_occupant_is_read_from_the_refusal():
    from rearrange_common import refusals

    msg = ("refused: goal occupied by another object: the footprint at the goal hits "
           "object_3; no two-leg detour around it either")
    assert refusals.occupant(msg) == "object_3"
    assert refusals.occupant("refused: path blocked by another object: swept footprint hits "
                             "object_4") is None
    assert refusals.occupant("refused: goal occupied by another object") is None


def test_a_swap_is_undone_by_moving_an_occupant_aside():
    # o0 and o1 stand on each other's goals (a swap, as the sampler makes); o2 is elsewhere.
    goal = Scene([SceneObject("o0", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[0]),
                  SceneObject("o1", np.zeros(12), np.array([0.45, -0.10, 0.02]), np.eye(10)[1]),
                  SceneObject("o2", np.zeros(12), np.array([0.65, 0.25, 0.02]), np.eye(10)[2])])
    start = [SceneObject("o0", np.zeros(12), np.array([0.45, -0.10, 0.02]), np.eye(10)[0]),
             SceneObject("o1", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[1]),
             SceneObject("o2", np.zeros(12), np.array([0.65, 0.25, 0.02]), np.eye(10)[2])]

    def occupied(d, done):
        here = {o.id: o.z for o in cell.objects.values()}
        for other, z in here.items():
            if other != d.object_id and np.linalg.norm(z[:2] - d.target[:2]) < 0.05:
                return ("refused: goal occupied by another object: the footprint at the goal "
                        f"hits {other}")
        return None

    cell = RefusingCell(start, occupied)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    # o0 is refused, pushed and picked (o1 on its goal); o1 is refused (o0 on its goal)
    # and, standing on o0's goal itself, goes aside in the same step; then o0 and o1 go to
    # their goals
    assert moves[:3] == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place")]
    aside = result.decisions[3]
    assert aside.step == 0 and aside.object_id == "o1"
    others = [np.array([0.45, 0.10]), np.array([0.45, -0.10]), np.array([0.65, 0.25])]
    assert min(np.linalg.norm(aside.target[:2] - z) for z in others) >= 0.12
    assert result.steps == 3 and result.refused == 3


def _o1_on_o0s_goal():
    """(goal, start objects, o1's start): o1 stands on o0's goal, its own goal elsewhere."""
    goal = Scene([SceneObject("o0", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[0]),
                  SceneObject("o1", np.zeros(12), np.array([0.60, -0.20, 0.02]), np.eye(10)[1])])
    o1_start = np.array([0.45, 0.10, 0.02])
    start = [SceneObject("o0", np.zeros(12), np.array([0.45, -0.15, 0.02]), np.eye(10)[0]),
             SceneObject("o1", np.zeros(12), o1_start, np.eye(10)[1])]
    return goal, start, o1_start


O1_ON_THE_GOAL = "refused: goal occupied by another object: the footprint at the goal hits o1"
GRASP_REFUSED = "refused: no reachable collision-free grasp (test double)"
NO_GRASP_FITS = "refused: no grasp candidate fits the gripper (object too wide or too flat)"
O1_IN_THE_WAY = ("refused: path blocked by another object: swept footprint hits o1; no two-leg "
                 "detour around it either")


def _onto_o1(d, o1) -> bool:
    """Whether decision ``d`` sends o0 to where o1 (at ``o1``) stands."""
    return d.object_id == "o0" and np.linalg.norm(o1[:2] - d.target[:2]) < 0.05


def _o1_home_from_start(d, o1, goal, o1_start) -> bool:
    """Whether decision ``d`` sends o1, still at ``o1_start``, to its own goal."""
    at_goal = np.linalg.norm(d.target[:2] - goal.objects[1].z[:2]) < 1e-6
    return d.object_id == "o1" and at_goal and np.allclose(o1, o1_start)


def _o1_stuck(d, o1, goal, o1_start, home_refusal: str) -> str | None:
    """The refusal of a cell where o1 stands on o0's goal and cannot reach its own from its
    start (``home_refusal``), or None for any other decision."""
    if _onto_o1(d, o1):
        return O1_ON_THE_GOAL
    if _o1_home_from_start(d, o1, goal, o1_start):
        return home_refusal
    return None


def test_an_occupant_the_actor_cannot_take_to_its_goal_moves_aside():
    # o1 stands on o0's goal and, from where it stands, cannot reach its own goal (no pusher
    # pose between it and a neighbour, no grasp that clears its goal's neighbours): the
    # goal o0 waits for frees up only if o1 goes somewhere else first.
    goal, start, o1_start = _o1_on_o0s_goal()

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL
        if _o1_home_from_start(d, o1, goal, o1_start):
            return ("refused: no pusher pose fits (test double)" if d.action == "push"
                    else "refused: no reachable collision-free grasp (test double)")
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    # o0 waits for o1; o1, chosen next in the same step, is refused for its goal and goes
    # aside in that step; then o0 and o1 reach their goals
    assert moves == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place"),
                     (0, "o1", "push"), (0, "o1", "pick_place"), (1, "o0", "push"),
                     (2, "o1", "pick_place")]
    aside = result.decisions[4].target[:2]
    assert min(np.linalg.norm(aside - g.z[:2]) for g in goal.objects) >= 0.12
    assert result.refused == 4 and result.planning_cost == 3 + 1 + 3


def test_an_occupant_named_by_a_push_is_waited_for_after_its_pick_place_is_refused():
    # o0's push finds its goal occupied by o1; its pick-place is refused for another
    # reason (no grasp fits a flat box), which names nobody. o0 still waits for o1, and o1,
    # which cannot reach its own goal from there, goes aside in the same step (pantry task
    # 2: the flat box waited for nobody, the bottle on its goal waited for the box).
    goal, start, o1_start = _o1_on_o0s_goal()

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL if d.action == "push" else NO_GRASP_FITS
        if _o1_home_from_start(d, o1, goal, o1_start):
            return GRASP_REFUSED
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    assert moves == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place"),
                     (0, "o1", "push"), (0, "o1", "pick_place"), (1, "o0", "push"),
                     (2, "o1", "pick_place")]
    assert np.linalg.norm(result.decisions[4].target[:2] - o1_start[:2]) >= 0.12


class LandingOffCell(RefusingCell):
    """Test double: o0 set down on its goal while o1 is not on its own comes to rest at
    ``LANDING``, off its goal and on o1's (a neighbour knocked off its goal covers part of
    o0's); o1 is refused for its goal while o0 stands within 5 cm of it."""

    LANDING = np.array([0.45, 0.13, 0.02])

    def __init__(self, objects, goal):
        super().__init__(objects, self.occupied)
        self.goal = goal

    def occupied(self, d, done):
        o0 = self.objects["o0"].z
        to_goal = np.linalg.norm(d.target[:2] - self.goal.objects[1].z[:2]) < 1e-6
        if d.object_id == "o1" and to_goal and np.linalg.norm(o0[:2] - d.target[:2]) < 0.05:
            return "refused: goal occupied by another object: the footprint at the goal hits o0"
        return None

    def execute(self, decision, scene, goal):
        result = super().execute(decision, scene, goal)
        o0_home = np.linalg.norm(decision.target[:2] - self.goal.objects[0].z[:2]) < 1e-6
        o1_home = np.linalg.norm(self.objects["o1"].z[:2] - self.goal.objects[1].z[:2]) < 0.01
        if decision.object_id == "o0" and o0_home and not o1_home:
            o = self.objects["o0"]
            self.objects["o0"] = SceneObject("o0", o.code, self.LANDING.copy(), o.match)
        return result


def _o0_landing_off():
    """(goal, LandingOffCell): o0's goal 7 cm beside o1's, both objects away from them."""
    goal = Scene([SceneObject("o0", np.zeros(12), np.array([0.45, 0.17, 0.02]), np.eye(10)[0]),
                  SceneObject("o1", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[1])])
    start = [SceneObject("o0", np.zeros(12), np.array([0.65, -0.20, 0.02]), np.eye(10)[0]),
             SceneObject("o1", np.zeros(12), np.array([0.45, -0.15, 0.02]), np.eye(10)[1])]
    return goal, LandingOffCell(start, goal)


def test_an_occupant_that_came_to_rest_off_its_goal_goes_aside_for_the_object_waiting():
    # o0 is set down on its goal twice and comes to rest 4 cm off it, on o1's goal, each
    # time; o1 waits for it. Set down a third time it would land there again (novel task 0:
    # a mustard bottle six times beside a cracker box knocked off its goal): it goes aside,
    # o1 goes to its goal, and o0 then lands on its own.
    goal, cell = _o0_landing_off()
    result = run_episode(goal, cell, FirstMovable(), max_steps=6)
    assert result.success, result.message
    moves = [(d.step, d.object_id) for d in result.decisions]
    # steps 0 and 1: o0 lands off; step 2: o1 refused, o0 aside; then o1, then o0
    assert moves == [(0, "o0"), (1, "o0"), (2, "o1"), (2, "o0"), (3, "o1"), (4, "o0")]
    assert np.linalg.norm(result.decisions[3].target[:2] - goal.objects[1].z[:2]) >= 0.12
    assert result.steps == 5


def test_an_occupant_that_came_to_rest_off_its_goal_with_no_spot_aside_is_set_down_again():
    # as above, but the actor refuses every spot aside for o0: in the step o1 is refused,
    # o0 is set down on its own goal once more (lands off again) instead of nothing
    goal, cell = _o0_landing_off()
    landing = cell.refusal

    def refuse(d, done):
        home = np.linalg.norm(d.target[:2] - goal.objects[0].z[:2]) < 1e-6
        if d.object_id == "o0" and not home:
            return "refused: no pusher pose fits (test double)"
        return landing(d, done)

    cell.refusal = refuse
    result = run_episode(goal, cell, FirstMovable(), max_steps=3)
    steps = [(d.step, d.object_id, bool(np.linalg.norm(d.target[:2] - goal.objects[0].z[:2])
                                         < 1e-6)) for d in result.decisions]
    # step 2: o1 refused, o0's spots aside refused, then o0 to its own goal
    assert steps[-1] == (2, "o0", True) and result.outcomes[-1].success
    assert any(s == 2 and o == "o0" and not home for s, o, home in steps)


def test_an_object_seen_just_inside_tau_is_still_placed():
    # o0 is seen 2.8 cm from its goal: inside tau, but not by the loop's margin for
    # perception's error; it is moved once more, o1 (on its goal) is left alone
    goal = Scene([SceneObject("o0", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[0]),
                  SceneObject("o1", np.zeros(12), np.array([0.45, -0.10, 0.02]), np.eye(10)[1])])
    start = [SceneObject("o0", np.zeros(12), np.array([0.45, 0.128, 0.02]), np.eye(10)[0]),
             SceneObject("o1", np.zeros(12), np.array([0.45, -0.10, 0.02]), np.eye(10)[1])]
    result = run_episode(goal, DirectMoveCell(start), FirstMovable())
    assert result.success and result.steps == 1
    assert [d.object_id for d in result.decisions] == ["o0"]


def test_an_aside_spot_the_actor_finds_taken_is_followed_by_the_next():
    # As test_an_occupant_the_actor_cannot_take_to_its_goal_moves_aside, but the actor,
    # which checks footprints where the loop sees only
    # centroids, finds the first spot aside taken too (a wide object's footprint): the next
    # spot is offered in the same step.
    goal, start, o1_start = _o1_on_o0s_goal()
    refused_spots = []

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        stuck = _o1_stuck(d, o1, goal, o1_start, GRASP_REFUSED)
        if stuck:
            return stuck
        if d.object_id == "o1" and np.allclose(o1, o1_start):
            if not refused_spots:
                refused_spots.append(np.asarray(d.target))
                return "refused: goal occupied by another object: the footprint at the goal hits o0"
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    assert moves[:6] == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place"),
                         (0, "o1", "push"), (0, "o1", "pick_place"), (0, "o1", "pick_place")]
    first, second = result.decisions[4].target, result.decisions[5].target
    assert np.allclose(first, refused_spots[0]) and not np.allclose(first, second)
    assert np.allclose(cell.objects["o1"].z, goal.objects[1].z)
    assert result.refused == 5  # o0's push and pick-place, o1's own goal (carried and
    # pushed), its first spot


class StuckCell(DirectMoveCell):
    """Test double: the actor calls every action done, but ``stuck`` never moves (a push
    that ends "within 26 mm" of a goal the loop wants within 25)."""

    def __init__(self, objects, stuck):
        super().__init__(objects)
        self.stuck = stuck

    def execute(self, decision, scene, goal):
        if decision.object_id == self.stuck:
            self.executed.append(decision)
            return ActResult(True, "pushed to within 26 mm")
        return super().execute(decision, scene, goal)


def test_an_action_done_without_progress_lets_the_others_go_first():
    rng = np.random.default_rng(8)
    goal = Scene(_objects(rng, 3, 0.0))
    cell = StuckCell(_away(goal), "o0")
    result = run_episode(goal, cell, FirstMovable())
    chosen = [d.object_id for d in result.decisions]
    # o0 comes first (the policy's choice), then waits for another success each time
    assert chosen[:4] == ["o0", "o1", "o0", "o2"] and set(chosen[4:]) == {"o0"}
    assert not result.success and result.steps == 6
    errors = dict(zip(result.object_ids, result.final_errors, strict=True))
    assert errors["o1"] < 0.03 and errors["o2"] < 0.03


def test_after_a_push_done_short_of_its_goal_the_pick_place_comes_first():
    rng = np.random.default_rng(9)
    goal = Scene(_objects(rng, 2, 0.0))

    class ShortPushes(DirectMoveCell):  # a push of o0 ends short; its pick-place does not
        def execute(self, decision, scene, goal):
            if decision.object_id == "o0" and decision.action == PUSH:
                self.executed.append(decision)
                return ActResult(True, "pushed to within 26 mm")
            return super().execute(decision, scene, goal)

    result = run_episode(goal, ShortPushes(_away(goal)), FirstMovable())
    chosen = [(d.step, d.object_id, d.action) for d in result.decisions]
    assert chosen == [(0, "o0", PUSH), (1, "o1", PICK_PLACE), (2, "o0", PICK_PLACE)]
    assert result.success and result.planning_cost == 1 + 3 + 3


def _moves(result) -> list[tuple[int, str, str]]:
    """Every decision the loop sent, in order: (step, object, action)."""
    return [(d.step, d.object_id, d.action) for d in result.decisions]


def _acted(result) -> list[tuple[int, str]]:
    """The decisions the arm carried out with success, in order: (step, object)."""
    return [(d.step, d.object_id)
            for d, r in zip(result.decisions, result.outcomes, strict=True) if r.success]


def _square(centre, half=0.02):
    c = np.asarray(centre, dtype=float)[:2]
    return c + half * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)


class OutlineCell(RefusingCell):
    """RefusingCell whose objects keep a 4 cm square outline where they are moved."""

    def execute(self, decision, scene, goal):
        result = super().execute(decision, scene, goal)
        o = self.objects[decision.object_id]
        self.objects[o.id] = SceneObject(o.id, o.code, o.z, o.match, 0, 0.04, _square(o.z))
        return result


def _boxed(name, k, xy):
    """Object ``name`` (match feature k) at ``xy`` on the table, 4 cm wide, with its
    outline."""
    return SceneObject(name, np.zeros(12), np.array([*xy, 0.02]), np.eye(10)[k], 0, 0.04,
                       _square(xy))


def _o1_placed_on_o0s_path():
    """(goal, start): o0 to be pushed 30 cm along y; o1 already on its goal, half way."""
    goal = Scene([_boxed("o0", 0, (0.45, 0.15)), _boxed("o1", 1, (0.45, 0.0))])
    return goal, [_boxed("o0", 0, (0.45, -0.15)), goal.objects[1]]


def _o0_blocked_by_o1(d, o1) -> str | None:
    """The refusal of a cell where no grasp fits o0 and o1, standing at ``o1``, blocks o0's
    push along y while on its path (x 0.45 +- 6 cm, |y| < 15 cm), or None."""
    if d.object_id == "o0" and d.action == PICK_PLACE:
        return NO_GRASP_FITS
    if d.object_id == "o0" and abs(o1[0] - 0.45) < 0.06 and abs(o1[1]) < 0.15:
        return O1_IN_THE_WAY
    return None


def test_a_placed_object_in_the_way_of_a_push_only_object_is_set_aside_and_returns():
    # o0 can only be pushed (no grasp fits it); o1 already stands on its goal, on o0's
    # straight path, and no detour exists. The policy, which sees no paths, would offer o0
    # over and over: the loop sets o1 aside off o0's corridor, pushes o0, brings o1 back.
    goal, start = _o1_placed_on_o0s_path()

    def refuse(d, done):
        return _o0_blocked_by_o1(d, cell.objects["o1"].z)

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    assert moves == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "push"),
                     (1, "o0", "push"), (2, "o1", "pick_place")]
    aside = result.decisions[2].target[:2]
    assert abs(aside[0] - 0.45) >= 0.06 or abs(aside[1]) >= 0.15  # off o0's corridor
    assert result.steps == 3 and result.planning_cost == 1 + 1 + 3 and result.refused == 2


@pytest.mark.parametrize("max_steps", [2, 3])
def test_a_placed_object_is_set_aside_only_with_steps_left_to_bring_it_back(max_steps):
    # as above; with 2 steps, o1 set aside in the first would be left away at the end: it
    # stays on its goal (o0 stays refused); with 3 it goes aside, o0 goes, o1 comes back
    goal, start = _o1_placed_on_o0s_path()

    def refuse(d, done):
        return _o0_blocked_by_o1(d, cell.objects["o1"].z)

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable(), max_steps=max_steps)
    moved_o1 = [d for d in cell.executed if d.object_id == "o1"]
    assert result.success == (max_steps == 3), result.message
    if max_steps == 2:
        assert not moved_o1 and np.allclose(cell.objects["o1"].z, goal.objects[1].z)
    else:
        assert len(moved_o1) == 2


def test_a_placed_object_in_the_way_is_never_set_aside_on_the_pushs_corridor(monkeypatch):
    # As above, but the only spot aside for o1 lies on o0's corridor (its goal): the passes
    # that may cover a corridor are not asked for o1, so nothing moves (a plate set aside
    # for a flat box's push landed on the box's goal, tabletop-5). Three steps: a placed
    # object is set aside only with two more left to bring it back
    import coordinator_node.recovery as recovery

    goal, start = _o1_placed_on_o0s_path()
    asked = []

    def fake_spots(scene, goal_scene, index, keep_clear=(), any_level=False, cover=True,
                   refused=(), which="all", keep_free=(), candidates=None, home=None,
                   returns="any"):
        asked.append((scene.objects[index].id, cover))
        return [np.array([0.45, 0.15, 0.02])] if cover else []

    monkeypatch.setattr(recovery, "aside_spots", fake_spots)

    def refuse(d, done):
        if d.object_id == "o0" and d.action == PICK_PLACE:
            return NO_GRASP_FITS
        if d.object_id == "o0":
            return O1_IN_THE_WAY
        return None

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable(), max_steps=3)
    assert not result.success
    assert asked and all(who == "o1" and not cover for who, cover in asked)
    assert not any(d.object_id == "o1" for d in cell.executed)


def test_an_unplaced_object_in_the_way_that_cannot_reach_its_goal_moves_aside():
    # As above, but o1 is not placed yet, and from where it stands it cannot reach its own
    # goal either: it is treated as an occupant of o0's path and goes aside, off o0's
    # corridor, in the same step; then o0 is pushed and o1 goes to its goal.
    goal = Scene([_boxed("o0", 0, (0.45, 0.15)), _boxed("o1", 1, (0.65, 0.0))])
    start = [_boxed("o0", 0, (0.45, -0.15)), _boxed("o1", 1, (0.45, 0.0))]
    o1_start = start[1].z

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if d.object_id == "o0" and d.action == PICK_PLACE:
            return NO_GRASP_FITS
        if d.object_id == "o0" and abs(o1[0] - 0.45) < 0.06 and abs(o1[1]) < 0.15:
            return "refused: path blocked by another object: swept footprint hits o1"
        if _o1_home_from_start(d, o1, goal, o1_start):
            return "refused: no reachable collision-free grasp (test double)"
        return None

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    assert moves == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place"),
                     (0, "o1", "push"), (0, "o1", "pick_place"), (1, "o0", "push"),
                     (2, "o1", "pick_place")]
    aside = result.decisions[4].target[:2]
    assert abs(aside[0] - 0.45) >= 0.06 or abs(aside[1]) >= 0.15  # off o0's corridor


def test_the_objects_a_refusal_names_as_hit_are_read_from_it():
    from rearrange_common import refusals

    ids = ["object_0", "object_1", "object_2"]
    msg = ("refused: no pusher pose fits: panda_hand hits object_2 at the path's start; "
           "panda_link5 hits column_3_4 at the path's end; panda_hand hits object_2 at the "
           "path's end; no two-leg detour around it either")
    assert refusals.named_objects(msg, ids) == ["object_2"]
    assert refusals.named_objects(
        "refused: path blocked by another object: swept footprint hits object_1", ids) == \
        ["object_1"]
    assert refusals.named_objects("refused: goal occupied by another object: the footprint "
                                  "at the goal hits object_1", ids) == []
    assert refusals.named_objects("placed", ids) == []


class AlwaysPush(FirstMovable):
    def choose(self, scene, goal, corr, movable):
        i = int(np.flatnonzero(movable)[0])
        return i, True, 1.0, 0.9


def test_an_occupant_boxed_in_by_a_placed_object_gets_it_out_of_the_way():
    # o1 stands on o0's goal and can only be pushed; placed o2 blocks every push of it, to
    # its goal and to every spot aside: o2 goes aside (step 0), o1 home, o0 home, o2 back.
    goal = Scene([_boxed("o0", 0, (0.45, 0.10)), _boxed("o1", 1, (0.60, -0.20)),
                  _boxed("o2", 2, (0.45, -0.05))])
    start = [_boxed("o0", 0, (0.30, 0.25)), _boxed("o1", 1, (0.45, 0.10)), goal.objects[2]]

    def refuse(d, done):
        o1, o2 = cell.objects["o1"].z, cell.objects["o2"].z
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL
        if d.object_id == "o1" and d.action == PICK_PLACE:
            return NO_GRASP_FITS
        if d.object_id == "o1" and np.linalg.norm(o2[:2] - goal.objects[2].z[:2]) < 0.02:
            return "refused: path blocked by another object: swept footprint hits o2"
        return None

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, AlwaysPush())
    assert result.success, result.message
    acted = _acted(result)
    assert acted == [(0, "o2"), (1, "o1"), (2, "o0"), (3, "o2")]
    aside = next(d for d in result.decisions if d.object_id == "o2").target
    assert np.linalg.norm(aside[:2] - goal.objects[2].z[:2]) > 0.05


def test_an_occupant_that_waits_for_the_object_in_its_way_moves_a_third_one_first():
    # o0 and o1 can only be pushed; o1 stands on o0's goal, and o0 stands behind o1, in the
    # way of o1's push home; o1 is in the pusher's way to every spot aside for o0, and
    # placed o2 in its way to every spot aside for o1.
    # o0 waits for o1 (its goal is taken): waiting for o0 in turn would deadlock both to the
    # step limit (tabletop-6). o2 goes aside instead; then o1 aside, o0 home, o1 home, o2 back.
    goal = Scene([_boxed("o0", 0, (0.45, 0.10)), _boxed("o1", 1, (0.60, 0.10)),
                  _boxed("o2", 2, (0.45, -0.10))])
    start = [_boxed("o0", 0, (0.30, 0.10)), _boxed("o1", 1, (0.45, 0.10)), goal.objects[2]]

    def refuse(d, done):
        o0, o1, o2 = (cell.objects[k].z for k in ("o0", "o1", "o2"))
        if d.action == PICK_PLACE and d.object_id in ("o0", "o1"):
            return NO_GRASP_FITS
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL
        if d.object_id == "o0" and np.linalg.norm(o1[:2] - start[1].z[:2]) < 0.02:
            return "refused: no pusher pose fits: panda_hand hits o1 column_3_3 at the path's start"
        if d.object_id != "o1":
            return None
        home = np.allclose(d.target[:2], goal.objects[1].z[:2])
        if home and np.linalg.norm(o0[:2] - start[0].z[:2]) < 0.02:
            return ("refused: no pusher pose fits: panda_hand hits o0 column_1_1 at the path's "
                    "start; no two-leg detour around it either")
        if not home and np.linalg.norm(o2[:2] - goal.objects[2].z[:2]) < 0.02:
            return "refused: no pusher pose fits: panda_hand hits o2 column_2_2 at the path's start"
        return None

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, AlwaysPush())
    assert result.success, result.message
    acted = [(d.step, d.object_id, d.target is not None and np.allclose(
        d.target[:2], goal.objects[int(d.object_id[1])].z[:2]))
        for d, r in zip(result.decisions, result.outcomes, strict=True) if r.success]
    assert acted == [(0, "o2", False), (1, "o1", False), (2, "o0", True), (3, "o1", True),
                     (4, "o2", True)]


def test_an_object_set_aside_that_is_still_in_the_way_is_set_aside_again():
    # o1, set aside for o0's push, still blocks it (the pusher's arm meets it there): it is
    # moved aside once more, not waited for (it waits for o0 itself: that would deadlock).
    goal, start = _o1_placed_on_o0s_path()

    def refuse(d, done):
        o1_moves = sum(e.object_id == "o1" for e in cell.executed)
        if d.object_id == "o0" and d.action == PICK_PLACE:
            return NO_GRASP_FITS
        if d.object_id == "o0" and o1_moves < 2:
            return ("refused: no pusher pose fits: panda_link5 hits o1 column_3_4 at the path's "
                    "start; no two-leg detour around it either")
        return None

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    acted = _acted(result)
    assert acted == [(0, "o1"), (1, "o1"), (2, "o0"), (3, "o1")]


@pytest.mark.parametrize("picked", ["occupied", "no grasp"])
def test_a_placed_object_that_covers_another_goal_is_set_down_once_more(picked):
    # o1 counts as placed (1.5 cm off its goal, inside tau less the margin) but its
    # footprint covers o0's goal, which is close to its own: it is set down on its own goal
    # again, as exactly as the actor can, and o0 follows. Also where o0's pick-place is
    # refused for another reason after its push was refused as occupied (a flat box).
    goal = Scene([SceneObject("o0", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[0]),
                  SceneObject("o1", np.zeros(12), np.array([0.45, 0.0, 0.02]), np.eye(10)[1])])
    start = [SceneObject("o0", np.zeros(12), np.array([0.60, 0.25, 0.02]), np.eye(10)[0]),
             SceneObject("o1", np.zeros(12), np.array([0.45, 0.015, 0.02]), np.eye(10)[1])]

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if d.object_id == "o0" and np.linalg.norm(o1[:2] - goal.objects[1].z[:2]) > 0.005:
            if d.action == "pick_place" and picked == "no grasp":
                return "refused: no grasp candidate fits the gripper (test double)"
            return "refused: goal occupied by another object: the footprint at the goal hits o1"
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    assert moves == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "push"),
                     (1, "o0", "push")]
    assert result.planning_cost == 2


def test_a_placed_object_refused_its_own_goal_is_set_down_once_more_after_the_scene_changed():
    # o1 counts as placed but covers o0's goal; set down on its own goal again, it is refused
    # while o2 stands beside that goal (and no spot aside takes it). Once o2 has gone to its
    # goal, o1 is set down once more and o0 follows (novel: a banana over a cracker box's
    # goal was refused its own with a bowl beside it, and never tried again after the bowl
    # went aside; the box was refused for four steps to the limit)
    goal = Scene([SceneObject("o0", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[0]),
                  SceneObject("o1", np.zeros(12), np.array([0.45, 0.0, 0.02]), np.eye(10)[1]),
                  SceneObject("o2", np.zeros(12), np.array([0.65, -0.25, 0.02]), np.eye(10)[2])])
    o2_start = np.array([0.45, -0.06, 0.02])
    start = [SceneObject("o0", np.zeros(12), np.array([0.60, 0.25, 0.02]), np.eye(10)[0]),
             SceneObject("o1", np.zeros(12), np.array([0.45, 0.015, 0.02]), np.eye(10)[1]),
             SceneObject("o2", np.zeros(12), o2_start, np.eye(10)[2])]

    def refuse(d, done):
        o1, o2 = cell.objects["o1"].z, cell.objects["o2"].z
        if d.object_id == "o0" and np.linalg.norm(o1[:2] - goal.objects[1].z[:2]) > 0.005:
            return "refused: goal occupied by another object: the footprint at the goal hits o1"
        if d.object_id == "o1" and not np.allclose(d.target, goal.objects[1].z):
            return "refused: no pusher pose fits (test double)"
        if d.object_id == "o1" and np.allclose(o2, o2_start):
            return "refused: goal occupied by another object: the footprint at the goal hits o2"
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    acted = _acted(result)
    assert acted == [(0, "o2"), (1, "o1"), (2, "o0")]


def test_an_object_inside_tau_that_an_action_gets_no_closer_counts_as_placed():
    # o0 is seen 2.7 cm from its goal: inside tau, outside the loop's margin. The actor's
    # action on it changes nothing: it is not chosen again (each retry cost a pick-place
    # for millimetres), and the episode ends in success once the others are placed.
    goal = Scene([SceneObject("o0", np.zeros(12), np.array([0.45, 0.10, 0.02]), np.eye(10)[0]),
                  SceneObject("o1", np.zeros(12), np.array([0.45, -0.10, 0.02]), np.eye(10)[1])])
    start = [SceneObject("o0", np.zeros(12), np.array([0.45, 0.127, 0.02]), np.eye(10)[0]),
             SceneObject("o1", np.zeros(12), np.array([0.60, -0.25, 0.02]), np.eye(10)[1])]
    result = run_episode(goal, StuckCell(start, "o0"), FirstMovable())
    assert result.success and "1 as near as the actors set them" in result.message
    assert [d.object_id for d in result.decisions] == ["o0", "o1"]
    # out of tau it is still moved as many times as the steps allow
    start[0] = SceneObject("o0", np.zeros(12), np.array([0.45, 0.14, 0.02]), np.eye(10)[0])
    result = run_episode(goal, StuckCell(start, "o0"), FirstMovable())
    assert not result.success and [d.object_id for d in result.decisions].count("o0") == 3


class SlowCell(DirectMoveCell):
    """Test double: every action takes 50 ms and changes nothing."""

    def execute(self, decision, scene, goal):
        import time

        time.sleep(0.05)
        self.executed.append(decision)
        return ActResult(False, "push 1: the object slipped (test double)")


def test_an_episode_that_runs_too_long_ends_as_failed():
    rng = np.random.default_rng(9)
    goal = Scene(_objects(rng, 3, 0.0))
    result = run_episode(goal, SlowCell(_away(goal)), FirstMovable(), timeout_s=0.12)
    assert not result.success and result.message.startswith("timed out")
    assert 1 <= result.steps < 6  # stopped between two actions, before the 2N limit


class PedestalCell(RefusingCell):
    """RefusingCell on a table with an 8 cm pedestal (12 cm square) at (0.45, 0.10), whose
    objects keep a 4 cm square outline and their bottom where they are moved."""

    def __init__(self, objects, refusal):
        super().__init__(objects, refusal)
        x, y = np.meshgrid(np.arange(0.25, 0.80, 0.008), np.arange(-0.45, 0.45, 0.008))
        xy = np.column_stack([x.ravel(), y.ravel()])
        up = np.all(np.abs(xy - [0.45, 0.10]) < 0.06, axis=1)
        self.points = np.column_stack([xy, np.where(up, 0.08, 0.0)])

    def observe(self):
        return Scene(list(self.objects.values()), constraint_points=self.points)

    def execute(self, decision, scene, goal):
        result = super().execute(decision, scene, goal)
        o = self.objects[decision.object_id]
        self.objects[o.id] = _on_level(o.id, int(np.argmax(o.match)), o.z)
        return result


def _on_level(name, k, z):
    z = np.asarray(z, dtype=float)
    return SceneObject(name, np.zeros(12), z, np.eye(10)[k], 0, 0.04, _square(z),
                       float(z[2]) - 0.015, _square(z))


def test_an_occupant_with_no_spot_on_its_level_is_carried_to_another():
    # o1 stands on the pedestal, on o0's goal, and cannot reach its own goal from there: no
    # spot aside is on the pedestal (pushed off it, it would fall), so it is carried down
    # to the table, and o0 takes the pedestal.
    goal = Scene([_on_level("o0", 0, (0.45, 0.10, 0.10)), _on_level("o1", 1, (0.60, -0.20, 0.02))])
    o1_start = np.array([0.45, 0.10, 0.10])
    start = [_on_level("o0", 0, (0.45, -0.15, 0.02)), _on_level("o1", 1, o1_start)]

    def refuse(d, done):
        return _o1_stuck(d, cell.objects["o1"].z, goal, o1_start,
                         "refused: no pusher pose fits (test double)")

    cell = PedestalCell(start, refuse)
    result = run_episode(goal, cell, AlwaysPush())
    assert result.success, result.message
    aside = next(d for d in result.decisions if d.object_id == "o1"
                 and not np.allclose(d.target, goal.objects[1].z))
    assert aside.action == PICK_PLACE and aside.step == 0
    assert np.max(np.abs(aside.target[:2] - [0.45, 0.10])) > 0.06 + 0.02  # off the pedestal
    assert abs(aside.target[2] - 0.02) < 0.005  # at the table's height


def test_an_object_no_grasp_fits_is_not_carried_to_the_other_spots_aside():
    # o1 stands on o0's goal and cannot reach its own; no grasp of it fits where it stands,
    # which holds for every target: after that refusal its spots aside are only pushed to
    # (the first push is refused, the second is done), and no carried pass follows
    goal, start, o1_start = _o1_on_o0s_goal()
    pushes = []

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL
        if d.object_id == "o1" and np.allclose(o1, o1_start):
            if d.action == "pick_place":
                return "refused: no grasp candidate fits the gripper (test double)"
            pushes.append(d.target)
            if _o1_home_from_start(d, o1, goal, o1_start) or len(pushes) < 3:
                return "refused: no pusher pose fits (test double)"
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, AlwaysPush())
    assert result.success, result.message
    step0 = [(d.object_id, d.action) for d in result.decisions if d.step == 0]
    # o0 refused twice; o1 to its goal, push and pick refused; the first spot, push refused
    # (the pick-place is not tried again); the second spot pushed
    assert step0 == [("o0", "push"), ("o0", "pick_place"), ("o1", "push"),
                     ("o1", "pick_place"), ("o1", "push"), ("o1", "push")]


def test_an_occupant_chosen_for_a_pick_place_that_no_grasp_takes_is_pushed_aside():
    # o1 stands on o0's goal; the policy calls a pick-place for it, and no grasp takes it
    # where it stands (an open hand meets its neighbours), for any target; nor does a push
    # reach its goal. It is pushed aside, on its level, in the same step (shelf: a plate
    # the policy called a pick-place was refused every carried spot, never pushed aside)
    goal, start, o1_start = _o1_on_o0s_goal()
    no_open_hand = ("refused: no grasp candidate whose open hand clears the constraints and "
                    "the other objects on the way in (test double)")

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL
        if d.object_id == "o1" and np.allclose(o1, o1_start):
            if d.action == PICK_PLACE:
                return no_open_hand
            if _o1_home_from_start(d, o1, goal, o1_start):
                return "refused: no pusher pose fits (test double)"
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    moves = _moves(result)
    assert moves == [(0, "o0", "push"), (0, "o0", "pick_place"), (0, "o1", "pick_place"),
                     (0, "o1", "push"), (0, "o1", "push"), (1, "o0", "push"),
                     (2, "o1", "pick_place")]
    aside = result.decisions[4].target[:2]
    assert min(np.linalg.norm(aside - g.z[:2]) for g in goal.objects) >= 0.12


def test_spots_off_the_corridors_on_any_level_come_before_spots_on_them(monkeypatch):
    # o1 stands on o0's goal and cannot reach its own; o0 waits for it. The spots aside are
    # asked for in passes: clear ones pushed, then carried; then those covering a goal,
    # pushed, then carried, off o0's corridor; then both on it
    import coordinator_node.recovery as recovery

    goal, start, o1_start = _o1_on_o0s_goal()
    goal = Scene([_boxed(o.id, k, o.z[:2]) for k, o in enumerate(goal.objects)])
    start = [_boxed(o.id, k, o.z[:2]) for k, o in enumerate(start)]  # outlines: a corridor
    asked = []
    order = [(False, False, "clear"), (True, False, "clear"), (False, False, "crowded"),
             (True, False, "crowded"), (False, True, "crowded"), (True, True, "crowded")]
    spot = {key: (0.30 + 0.02 * k, 0.30) for k, key in enumerate(order)}

    def fake_spots(scene, goal_scene, index, keep_clear=(), any_level=False, cover=True,
                   refused=(), which="all", keep_free=(), candidates=None, home=None,
                   returns="any"):
        asked.append((any_level, cover, which, len(keep_clear)))
        return [np.array([*spot[(any_level, cover, which)], 0.02])]

    monkeypatch.setattr(recovery, "aside_spots", fake_spots)

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL
        if d.object_id == "o1" and np.allclose(o1, o1_start):
            return "refused: no pusher pose fits (test double)" if d.action == "push" \
                else "refused: no reachable collision-free grasp (test double)"
        return None

    cell = OutlineCell(start, refuse)
    run_episode(goal, cell, AlwaysPush(), max_steps=1)
    assert asked[:6] == [(*key, 1) for key in order]
    tried = [tuple(np.round(d.target[:2], 2)) for d in cell.executed
             if d.object_id == "o1" and not np.allclose(d.target, goal.objects[1].z)]
    # each pushed spot is tried pushed, then carried (the push refused); carried spots carried
    expected = []
    for key in order:
        xy = tuple(np.round(spot[key], 2))
        expected += [xy] if key[0] else [xy, xy]
    assert tried == expected


def test_an_object_only_a_push_brings_back_takes_a_spot_it_can_return_from_first(monkeypatch):
    # as above, but no grasp fits o1: a spot from which its push home crosses no other goal
    # comes first, also one covering a goal (that goal's object only waits) before a clear
    # spot without one (from there it would be stranded: tabletop-5 seed 5)
    import coordinator_node.recovery as recovery

    goal, start, o1_start = _o1_on_o0s_goal()
    goal = Scene([_boxed(o.id, k, o.z[:2]) for k, o in enumerate(goal.objects)])
    start = [_boxed(o.id, k, o.z[:2]) for k, o in enumerate(start)]
    asked = []

    def fake_spots(scene, goal_scene, index, keep_clear=(), any_level=False, cover=True,
                   refused=(), which="all", keep_free=(), candidates=None, home=None,
                   returns="any"):
        asked.append((any_level, cover, which, returns, home is not None))
        return [np.array([0.30 + 0.02 * len(asked), 0.30, 0.02])]

    monkeypatch.setattr(recovery, "aside_spots", fake_spots)

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if _onto_o1(d, o1):
            return O1_ON_THE_GOAL
        if d.object_id == "o1" and d.action == PICK_PLACE:
            return NO_GRASP_FITS
        if d.object_id == "o1" and np.allclose(o1, o1_start):
            return "refused: no pusher pose fits (test double)"
        return None

    cell = OutlineCell(start, refuse)
    run_episode(goal, cell, AlwaysPush(), max_steps=1)
    assert asked[:5] == [(False, False, "clear", "free", True),
                         (False, False, "crowded", "free", True),
                         (False, False, "clear", "blocked", True),
                         (False, False, "crowded", "blocked", True),
                         (False, True, "crowded", "any", True)]


def test_a_step_after_one_in_which_every_spot_was_refused_offers_new_spots():
    # o1 stands on o0's goal and cannot reach its own; in the first step the actor refuses
    # every spot aside offered (a neighbour in the pusher's way): nothing moved, so the
    # second step offers other spots, a ring step from the refused ones, not the same again
    from coordinator_node.free_space import _ring_step
    from rearrange_common import config

    goal, start, o1_start = _o1_on_o0s_goal()
    refused = []

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        stuck = _o1_stuck(d, o1, goal, o1_start, GRASP_REFUSED)
        if stuck:
            return stuck
        if d.object_id == "o1" and np.allclose(o1, o1_start) and d.step == 0:
            refused.append(np.asarray(d.target))
            return "refused: no pusher pose fits (test double)"
        return None

    cell = RefusingCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert result.success, result.message
    aside = [d for d in result.decisions if d.step == 1 and d.object_id == "o1"
             and not np.allclose(d.target, goal.objects[1].z)]
    assert refused and aside
    step = _ring_step(config.coordinator().free_space)
    assert min(np.linalg.norm(aside[0].target[:2] - r[:2]) for r in refused) >= step - 1e-9


def test_a_placed_object_set_aside_once_for_an_object_still_refused_is_not_set_aside_again():
    # As above, but o0 is refused for another reason too (a wall behind it where its pusher
    # would stand) until the episode ends: o1 goes aside once, comes back to its goal, and
    # is not set aside for o0 again
    goal, start = _o1_placed_on_o0s_path()

    def refuse(d, done):
        hit = _o0_blocked_by_o1(d, cell.objects["o1"].z)
        if hit is None and d.object_id == "o0":
            return "refused: no pusher pose fits: panda_hand hits column_3_7 at the path's start"
        return hit

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, FirstMovable())
    assert not result.success
    o1_moves = [d for d, r in zip(result.decisions, result.outcomes, strict=True)
                if d.object_id == "o1" and r.success]
    aside = [d for d in o1_moves if not np.allclose(d.target, goal.objects[1].z)]
    assert len(aside) == 1 and len(o1_moves) == 2  # aside once, back once


class LastMovable(FirstMovable):
    """Picks the last movable object; pushes it."""

    def choose(self, scene, goal, corr, movable):
        return int(np.flatnonzero(movable)[-1]), True, 1.0, 0.9


@pytest.mark.parametrize("width", [0.16, 0.04])
def test_a_push_only_object_goes_before_an_object_whose_goal_is_on_its_path(width):
    # o0 can only be pushed where it is wider than the gripper takes; o1's goal lies on its
    # straight path. The policy picks o1 first; placed there, o1 would block o0's only way
    # (a plate across a flat box's path, tabletop-5). A push-only o0 goes first; a
    # graspable one, which a pick-place can carry over o1, does not.
    def wide(name, k, xy):
        return SceneObject(name, np.zeros(12), np.array([*xy, 0.02]), np.eye(10)[k], 0, width,
                           _square(xy, width / 2))

    goal = Scene([wide("o0", 0, (0.45, 0.15)), _boxed("o1", 1, (0.45, 0.0))])
    start = [wide("o0", 0, (0.45, -0.15)), _boxed("o1", 1, (0.30, 0.25))]
    cell = RefusingCell(start, lambda d, done: None)
    result = run_episode(goal, cell, LastMovable())
    assert result.success, result.message
    first = "o0" if width > push_only_width() else "o1"
    assert [d.object_id for d in result.decisions] == [first, "o1" if first == "o0" else "o0"]


def test_an_occupant_set_aside_keeps_off_the_goal_of_the_object_on_its_own_goal(monkeypatch):
    # o1 stands on o0's goal (o0 waits for it); o1's own goal is taken by o2. Set aside on
    # o2's goal, o1 would make o2 wait for it in turn: that goal is kept free, as o0's is
    import coordinator_node.recovery as recovery

    goal = Scene([_boxed("o0", 0, (0.45, 0.10)), _boxed("o1", 1, (0.60, -0.20)),
                  _boxed("o2", 2, (0.35, 0.25))])
    start = [_boxed("o0", 0, (0.45, -0.10)), _boxed("o1", 1, (0.45, 0.10)),
             _boxed("o2", 2, (0.60, -0.20))]
    kept = []

    def fake_spots(scene, goal_scene, index, keep_clear=(), any_level=False, cover=True,
                   refused=(), which="all", keep_free=(), candidates=None, home=None,
                   returns="any"):
        kept.append([np.asarray(o) for o in keep_free])
        return [np.array([0.30, -0.30, 0.02])]

    monkeypatch.setattr(recovery, "aside_spots", fake_spots)

    def refuse(d, done):
        here = {o.id: o.z for o in cell.objects.values()}
        for other, z in here.items():
            if other != d.object_id and np.linalg.norm(z[:2] - d.target[:2]) < 0.05:
                return ("refused: goal occupied by another object: the footprint at the goal "
                        f"hits {other}")
        return None

    cell = OutlineCell(start, refuse)
    run_episode(goal, cell, FirstMovable(), max_steps=1)
    aside = [d for d in cell.executed if d.object_id == "o1"
             and not np.allclose(d.target, goal.objects[1].z)]
    assert aside and np.allclose(aside[0].target[:2], (0.30, -0.30))
    assert kept and len(kept[0]) == 2
    assert any(np.allclose(o, goal.objects[0].outline) for o in kept[0])  # o0 waits for o1
    assert any(np.allclose(o, goal.objects[2].outline) for o in kept[0])  # o2 is on o1's goal


class FirstMovablePicked(FirstMovable):
    """Picks and places the first movable object."""

    def choose(self, scene, goal, corr, movable):
        i = int(np.flatnonzero(movable)[0])
        return i, False, 1.0, 0.1


def test_an_object_refused_as_hidden_behind_a_placed_one_is_not_pushed_and_that_one_moves():
    # o1 stands on its goal, between the camera and o0: every grasp of o0 would put a finger
    # where o1 hides it (refusals.HIDDEN). o0 is not pushed (the pusher would come down
    # there too); o1 goes aside, off o0's corridor, o0 is picked, o1 comes back.
    goal, start = _o1_placed_on_o0s_path()

    def refuse(d, done):
        o1 = cell.objects["o1"].z
        if d.object_id == "o0" and d.action == PICK_PLACE and np.allclose(o1, [0.45, 0.0, 0.02]):
            return ("refused: partly hidden from the camera: every grasp candidate puts more "
                    "than 0.2 of its fingers where the camera's view hits o1 first")
        return None

    cell = OutlineCell(start, refuse)
    result = run_episode(goal, cell, FirstMovablePicked())
    assert result.success, result.message
    moves = _moves(result)
    assert (0, "o0", "push") not in moves
    assert moves[:2] == [(0, "o0", "pick_place"), (0, "o1", "push")]
    assert moves[2:] == [(1, "o0", "pick_place"), (2, "o1", "pick_place")]
