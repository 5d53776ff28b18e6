"""The actors in clutter (the demo's tabletop: a tight cluster of tall objects, goals on each
other's start spots): a stray pixel does not stretch an object, a lift beside a neighbour a
centimetre away plans, another object in the way is gone around, a goal another object
stands on is refused (not built on), and a tall narrow box is not pushed upright."""

from __future__ import annotations

import numpy as np
import pytest

from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene
from actor_node.executor import scenes_for
from actor_node.motion import Motion
from actor_node.pick_place import PickPlace
from actor_node.pushing import Push
from actor_node.trajectories import PlanningError
from rearrange_common import config
from tests.actor_node.filter_agreement import agreement


def _dense_box(centre, size, yaw=0.0, step=0.004) -> np.ndarray:
    """Top and side samples every ``step`` of an upright box on the table (as perception's
    thinned points are dense)."""
    hx, hy, h = size[0] / 2.0, size[1] / 2.0, size[2]
    gx, gy = np.arange(-hx, hx + 1e-9, step), np.arange(-hy, hy + 1e-9, step)
    gz = np.arange(0.0, h + 1e-9, step)
    parts = [np.array([[x, y, h] for x in gx for y in gy])]
    parts += [np.array([[s * hx, y, z] for y in gy for z in gz]) for s in (-1, 1)]
    parts += [np.array([[x, s * hy, z] for x in gx for z in gz]) for s in (-1, 1)]
    pts = np.concatenate(parts)
    c, s = np.cos(yaw), np.sin(yaw)
    pts[:, :2] = pts[:, :2] @ np.array([[c, s], [-s, c]])
    return pts + [centre[0], centre[1], 0.0]


def _table() -> np.ndarray:
    g = np.arange(0.2, 0.8, 0.01)
    x, y = np.meshgrid(g, g - 0.5)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def _scenes(objects: dict[str, np.ndarray]):
    """(arm scene, support scene, others) as ``Actor.execute`` builds them."""
    return scenes_for(_table(), objects)


@pytest.fixture(scope="module")
def push() -> Push:
    return Push(Motion())


def test_a_stray_point_does_not_stretch_the_footprint():
    box = _dense_box((0.5, 0.3), (0.085, 0.055, 0.14))
    stray = np.array([[0.5 - 0.11, 0.3, 0.06]])  # a mixed-depth pixel 7 cm off its side
    est = pc.estimate(np.concatenate([box, stray]))
    assert np.allclose(est.half, [0.0425, 0.0275], atol=0.003)
    assert np.allclose(est.xy, [0.5, 0.3], atol=0.003)


def test_a_piece_of_wall_in_the_mask_does_not_move_the_footprint():
    box = _dense_box((0.38, -0.31), (0.16, 0.06, 0.21))
    wall = _dense_box((0.20, -0.42), (0.04, 0.01, 0.06))[:40]  # 6 cm behind it, 2 % of it
    est = pc.estimate(np.concatenate([box, wall]))
    assert np.allclose(est.xy, [0.38, -0.31], atol=0.003)
    kept, detached = pc.split_detached(np.concatenate([box, wall]))
    assert len(detached) == 40 and len(kept) == len(box)
    # an object seen in two halves around an occluder keeps both
    left = _dense_box((0.5, 0.25), (0.04, 0.06, 0.1))
    right = _dense_box((0.5, 0.35), (0.04, 0.06, 0.1))
    kept, detached = pc.split_detached(np.concatenate([left, right]))
    assert len(detached) == 0


def test_mixed_depth_pixels_of_another_object_are_no_obstacle(push):
    # Three silhouette pixels 3 cm up, 8 cm off a bottle (tabletop-7): neither an object
    # nor a constraint column in the push's way.
    bottle = _dense_box((0.58, 0.12), (0.06, 0.06, 0.20))
    flying = np.array([[0.523, 0.174, 0.032], [0.526, 0.171, 0.030], [0.520, 0.176, 0.031]])
    arm, support, others = _scenes({"bottle": np.concatenate([bottle, flying])})
    est = push.estimate(_dense_box((0.45, 0.17), (0.05, 0.05, 0.04)), support)
    assert push.path_problem(est, np.array([0.60, 0.20]), support, others) is None
    assert (np.nan_to_num(support.heights(flying[:, :2]), nan=0.0) < 0.005).all()  # table


def test_a_piece_seen_apart_from_its_object_stays_the_objects_unless_it_lies_on_a_wall():
    # A mug's handle seen 2.5 cm out from its body, 7 cm up (bins): no constraint near it,
    # so it is the mug's (an object in the way), not a 7 cm wall column on the table.
    body = _dense_box((0.31, -0.09), (0.08, 0.08, 0.085))
    handle = np.array([[0.375 + dx, -0.09 + dy, 0.068] for dx in (0.0, 0.002)
                       for dy in np.arange(-0.01, 0.011, 0.002)])
    _, support, others = _scenes({"mug": np.concatenate([body, handle])})
    assert (np.nan_to_num(support.heights(handle[:, :2]), nan=0.0) < 0.005).all()
    assert (others.heights(handle[:, :2]) > 0.06).all()
    # The same piece beside a wall's points is what the mask bled onto: a constraint.
    wall = np.array([[0.385, -0.10 + dy, z] for dy in np.arange(0.0, 0.021, 0.008)
                     for z in np.arange(0.0, 0.075, 0.008)])
    _, support, others = scenes_for(np.concatenate([_table(), wall]),
                                    {"mug": np.concatenate([body, handle])})
    assert (support.heights(handle[:, :2]) > 0.06).all()
    assert pc.bled_onto(handle, wall).all() and not pc.bled_onto(body, wall).any()


def test_the_arm_scene_names_the_object_under_a_column():
    # the arm's refusals name the object in its way, not an anonymous column
    arm, _, _ = _scenes({"object_4": _dense_box((0.45, 0.0), (0.06, 0.06, 0.10))})
    raised = [b.name for b in arm.boxes if b.pose[2, 3] + b.half[2] > 0.005]
    assert raised and all(n.startswith("object_4 column_") for n in raised)
    assert len(set(raised)) == len(raised)  # still unique: without() drops by name


def test_the_same_observation_reuses_its_height_maps_and_a_moved_object_does_not():
    """A refused decision moves nothing: the next one in the step comes with the same
    points, and gets the maps built for them (the same objects); any moved point, a new
    map, equal to one built from nothing."""
    from actor_node import executor

    bottle = _dense_box((0.45, -0.10), (0.06, 0.06, 0.20))
    can = _dense_box((0.40, 0.12), (0.06, 0.06, 0.10))
    first = _scenes({"bottle": bottle, "can": can})
    again = _scenes({"bottle": bottle.copy(), "can": can.copy()})
    assert all(a is b for a, b in zip(first, again, strict=True))
    moved = _scenes({"bottle": bottle + [0.0, 0.02, 0.0], "can": can})
    assert moved[0] is not first[0]
    executor._SCENES.clear()
    executor._OBJECT_PARTS.clear()
    fresh = _scenes({"bottle": bottle + [0.0, 0.02, 0.0], "can": can})
    for cached, built in zip(moved, fresh, strict=True):
        assert [b.name for b in cached.boxes] == [b.name for b in built.boxes]
        assert all(np.allclose(x.pose, y.pose) and np.allclose(x.half, y.half)
                   for x, y in zip(cached.boxes, built.boxes, strict=True))
    # another set of objects (one left out: the object being moved) is another scene
    alone = _scenes({"bottle": bottle})
    assert {b.name.split()[0] for b in alone[2].boxes} == {"bottle"}


def test_a_push_onto_another_objects_spot_is_refused_as_occupied(push):
    arm, support, others = _scenes({"bottle": _dense_box((0.45, -0.10), (0.06, 0.06, 0.20))})
    est = push.estimate(_dense_box((0.45, 0.10), (0.05, 0.05, 0.08)), support)
    why = push.path_problem(est, np.array([0.45, -0.10]), support, others)
    assert why is not None and why.startswith("goal occupied by another object: ")
    assert "bottle" in why
    legs, why = push.route(est, np.array([0.45, -0.10]), support, others, arm,
                           np.random.default_rng(0))
    assert legs is None and "goal occupied" in why


def test_a_goal_squeezed_between_a_wall_and_an_object_names_the_object(push):
    # novel: a flat box's goal 1 cm from a bin wall; the aims away from the wall meet a
    # box standing beside the goal. The wall cannot move, the box can: name the box.
    wall = np.array([[x, y, z] for x in np.arange(0.50, 0.52, 0.004)
                     for y in np.arange(-0.36, -0.04, 0.004) for z in (0.0, 0.035, 0.07)])
    arm, support, others = scenes_for(np.concatenate([_table(), wall]), {
        "cracker_box": _dense_box((0.27, -0.10), (0.06, 0.06, 0.21))})
    est = push.estimate(_dense_box((0.37, -0.27), (0.20, 0.16, 0.06)), support)
    target = np.array([0.395, -0.10])
    assert not push.path_problem(est, target, support, others).startswith("goal occupied")
    legs, why = push.route(est, target, support, others, arm, np.random.default_rng(0))
    assert legs is None and why.startswith("goal occupied by another object: ")
    assert "cracker_box" in why


def test_a_push_blocked_by_another_object_goes_around_it(push):
    target = np.array([0.45, -0.12])
    arm, support, others = _scenes({"can": _dense_box((0.45, 0.0), (0.06, 0.06, 0.10))})
    est = push.estimate(_dense_box((0.45, 0.12), (0.05, 0.05, 0.06)), support)
    why = push.path_problem(est, target, support, others)
    assert why == "path blocked by another object: swept footprint hits can"
    legs, why = push.route(est, target, support, others, arm, np.random.default_rng(0),
                           config.sim().arm.park)
    assert legs is not None and len(legs) == 2, why
    via = legs[0]
    assert push.path_problem(est, via, support, others) is None
    assert push.path_problem(pc.moved(est, via - est.xy), target, support, others) is None


def test_a_push_whose_pusher_cannot_come_down_behind_the_object_starts_from_the_side(push):
    """A box 5 cm behind the object leaves the pusher no room for any mode, whatever aim
    around the goal: the straight aims rule their direction out, and the detours, on a
    budget of their own, push the object aside first, from where the pusher fits."""
    arm, support, others = _scenes({"box": _dense_box((0.48, 0.155), (0.06, 0.06, 0.08))})
    est = push.estimate(_dense_box((0.45, 0.05), (0.05, 0.05, 0.06)), support)
    target = np.array([0.45, -0.15])
    park = config.sim().arm.park
    assert push.path_problem(est, target, support, others) is None
    mode, why = push.choose_mode(est, target, arm, np.random.default_rng(0), park)
    assert mode is None and "box" in why and "at the path's start" in why
    legs, why = push.route(est, target, support, others, arm, np.random.default_rng(0), park)
    assert legs is not None and len(legs) == 2, why
    first, straight = legs[0] - est.xy, target - est.xy
    cos = first @ straight / np.linalg.norm(first) / np.linalg.norm(straight)
    assert cos < np.cos(np.radians(config.actors().push.same_start_deg))  # another side
    there = pc.moved(est, legs[0] - est.xy)
    assert push.choose_mode(there, target, arm, np.random.default_rng(0), park)[0] is not None


def test_a_detour_goes_straight_to_the_goal_once_that_fits(monkeypatch):
    """The box behind the object sends its push round a via point beside it; the object
    stops halfway there (3 cm short: not reached), where the pusher already fits behind it
    for the straight push, so the next push goes to the goal, not on to the via point."""
    push = Push(Motion())
    target = np.array([0.45, -0.15])
    arm, support, others = _scenes({"box": _dense_box((0.48, 0.155), (0.06, 0.06, 0.08))})
    seen = {"points": _dense_box((0.45, 0.05), (0.05, 0.05, 0.06))}
    legs, _ = push.route(push.estimate(seen["points"], support), target, support, others,
                         arm, np.random.default_rng(0), config.sim().arm.park)
    assert len(legs) == 2
    aims = []

    def scripted_push(robot, observe, est, leg, *args):
        """Moves the object halfway to the leg's end; the goal itself, all the way."""
        aims.append(np.asarray(leg, dtype=float))
        share = 1.0 if np.allclose(leg, target) else 0.5
        seen["points"] = seen["points"] + np.append(share * (leg - est.xy), 0.0)
        return 3, pc.estimate(seen["points"])

    monkeypatch.setattr(push, "_one_push", scripted_push)
    monkeypatch.setattr(push, "_leave", lambda *args: None)
    monkeypatch.setattr(push, "_look", lambda robot, observe: observe())
    robot = type("Arm", (), {"joint_positions": lambda self: config.sim().arm.park})()
    res = push.run(robot, lambda: seen["points"], target, arm, np.random.default_rng(0),
                   points=seen["points"], support=support, others=others)
    assert len(aims) == 2 and np.allclose(aims[0], legs[0])
    assert np.allclose(aims[1], target), "the second push still went for the via point"
    assert res.success and res.details["detour"] and res.details["legs"] == 2


def test_a_goal_overlapped_by_a_few_millimetres_is_aimed_beside(push):
    """The goal's footprint meets a neighbour by 3 mm: a spot within grasp.goal_slack
    is free."""
    target = np.array([0.50, 0.10])
    arm, support, others = _scenes({"box": _dense_box((0.50, 0.10 + 0.025 + 0.03 - 0.003),
                                                      (0.06, 0.06, 0.10))})
    est = push.estimate(_dense_box((0.50, -0.05), (0.05, 0.05, 0.06)), support)
    assert push.path_problem(est, target, support, others) is not None
    legs, why = push.route(est, target, support, others, arm, np.random.default_rng(0),
                           config.sim().arm.park)
    assert legs is not None and len(legs) == 1, why
    off = float(np.linalg.norm(legs[0] - target))
    assert 0.0 < off <= max(config.actors().grasp.goal_slack) + 1e-9


def test_a_tall_narrow_box_is_not_pushed_upright(push):
    """The sugar box (9 x 3.8 x 17.5 cm): upright, the hand's body pushes it 5-15 cm up and
    it tips over its 1.9 cm half depth; only the pitched modes (fingertips leading) are
    offered. A 12 cm wide box of the same height may be pushed upright too."""
    est = push.estimate(_dense_box((0.45, 0.1), (0.09, 0.038, 0.175)),
                        ConstraintScene.from_points(_table()))
    modes = push.modes(est, np.array([0.0, -1.0]))
    assert modes and all(pitch > 0.0 for *_, pitch in modes)
    wide = push.estimate(_dense_box((0.45, 0.1), (0.12, 0.12, 0.175)),
                         ConstraintScene.from_points(_table()))
    assert any(pitch == 0.0 for *_, pitch in push.modes(wide, np.array([0.0, -1.0])))


def test_pick_place_lifts_from_beside_a_close_neighbour_and_refuses_an_occupied_goal():
    """A box 4 mm from a taller neighbour: its padded box overlaps the neighbour's columns
    where it stands, which no longer refuses the lift; a goal the neighbour stands on is
    refused with the reason instead of being built on."""
    box = _dense_box((0.40, 0.20), (0.05, 0.04, 0.12))
    neighbour = _dense_box((0.40 + 0.025 + 0.004 + 0.03, 0.20), (0.06, 0.06, 0.20))
    arm, support, others = _scenes({"bottle": neighbour})
    pp = PickPlace(Motion())
    q = np.asarray(config.sim().arm.park, dtype=float)
    plan = pp.plan(box, np.array([0.40, -0.10, 0.0]), arm, q, np.random.default_rng(0),
                   "random", support, others)
    assert plan.steps
    occupied = "goal occupied by another object: the footprint at the goal hits bottle"
    with pytest.raises(PlanningError, match=occupied):
        pp.plan(box, np.array([0.465, 0.20, 0.0]), arm, q, np.random.default_rng(0),
                "random", support, others)


def test_a_goal_the_carried_box_cannot_reach_names_the_neighbour_and_is_aimed_beside():
    """A goal whose bare outline misses a neighbour by 3 mm, less than the carried box's pad:
    every candidate's descent would hit the neighbour, so the goal reads as occupied by it
    (the loop then moves the neighbour first), and plan() sets the object down beside."""
    box = _dense_box((0.40, 0.20), (0.05, 0.05, 0.10))
    goal = np.array([0.45, -0.10, 0.0])
    neighbour = _dense_box((goal[0] + 0.025 + 0.003 + 0.03, goal[1]), (0.06, 0.06, 0.20))
    arm, support, others = _scenes({"bottle": neighbour})
    pp = PickPlace(Motion())
    est = pc.estimate(box)
    why = pp.goal_problem(est, goal, 0.0, others)
    assert why is not None and "hits bottle" in why
    assert pp.goal_problem(est, goal - [0.015, 0.0, 0.0], 0.0, others) is None
    q = np.asarray(config.sim().arm.park, dtype=float)
    plan = pp.plan(box, goal, arm, q, np.random.default_rng(0), "random", support, others)
    assert plan.steps


def test_sampling_keeps_candidates_whose_hand_misses_the_neighbours_too():
    """With the scene given, the pre-filter (each hand box swept from the pre-grasp, as the
    hull of its corners, against the scene's columns) agrees with the FCL check the planner
    makes after IK: beside a tall neighbour 2.5 cm away (the hand is 20 cm along its closing
    axis: most candidates put it into the neighbour) it lets few through that the check
    refuses (the links above the hand are not swept) and loses few that it accepts."""
    from actor_node import grasping

    box = _dense_box((0.45, 0.05), (0.05, 0.05, 0.08))
    neighbour = _dense_box((0.45, 0.05 + 0.025 + 0.025 + 0.03), (0.06, 0.06, 0.20))
    arm, _, _ = _scenes({"bottle": neighbour})
    pick = PickPlace(Motion())
    est = pc.estimate(box, bottom=0.0)
    completed = pc.complete(est, pick.cfg.completion)
    rng = np.random.default_rng(0)
    unfiltered = grasping.sample_candidates(est, completed, rng, n=60, settings=pick.cfg,
                                            keep=pick._hand_passes(est))
    checked, rejected, let_through, lost = agreement(pick, unfiltered,
                                                     pick._hand_passes(est, arm), arm, rng)
    assert checked >= 30 and rejected >= 5, (checked, rejected)  # the case is real
    assert let_through <= 0.1 * checked and lost <= 0.15 * checked, (let_through, lost, checked)


def test_a_swept_hull_meets_a_column_only_where_it_reaches_it():
    wall = _dense_box((0.50, 0.0), (0.02, 0.20, 0.15))
    scene = ConstraintScene.from_points(np.concatenate([_table(), wall]))
    cube = np.array([[x, y, z] for x in (0, 0.03) for y in (0, 0.03) for z in (0, 0.03)])
    above = cube + [0.40, -0.015, 0.05]
    assert scene.collide_hull("cube", np.concatenate([above, above + [0.05, 0, 0]])) is None
    hit = scene.collide_hull("cube", np.concatenate([above, above + [0.09, 0, 0]]))
    assert hit is not None and hit.startswith("cube hits column")


def _dense_cylinder(centre, radius, height, step=0.004) -> np.ndarray:
    """Top disc and side samples every ``step`` of an upright cylinder on the table."""
    r = np.arange(0.0, radius + 1e-9, step)
    top = [[centre[0] + rr * np.cos(a), centre[1] + rr * np.sin(a), height] for rr in r
           for a in np.linspace(0.0, 2 * np.pi, max(6, int(2 * np.pi * rr / step)),
                                endpoint=False)]
    a = np.linspace(0.0, 2 * np.pi, int(2 * np.pi * radius / step), endpoint=False)
    side = [[centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), z] for t in a
            for z in np.arange(0.0, height + 1e-9, step)]
    return np.array(top + side)


def test_a_round_objects_goal_beside_a_diagonal_neighbour_is_free():
    """A bowl's goal 1 cm from a neighbour off its diagonal: the bowl carried as its
    outline fits there; the footprint rectangle it was carried as before reached 3 cm past
    its rim at the corners, into the neighbour, and called the goal occupied."""
    from actor_node import grasping

    goal = np.array([0.45, -0.10, 0.0])
    bowl = _dense_cylinder((0.40, 0.20), 0.08, 0.05)
    gap = 0.01
    corner = goal[:2] + (0.08 + gap) / np.sqrt(2.0)  # the neighbour's near corner
    neighbour = _dense_box(corner + 0.03, (0.06, 0.06, 0.12))
    _, _, others = _scenes({"bottle": neighbour})
    pp = PickPlace(Motion())
    est = pc.estimate(bowl)
    assert pp.goal_problem(est, goal, 0.0, others) is None
    outline = grasping.footprint_outline(est)
    radii = np.linalg.norm(outline, axis=1)
    assert radii.max() <= 0.08 + grasping.CARRY_PAD + 0.002 and radii.min() >= 0.08
    # the rectangle's corner reaches into the neighbour
    rect = (np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * (est.half + grasping.CARRY_PAD)
            ) @ est.axes.T + goal[:2]
    lo, hi = grasping.CARRY_BOTTOM_GAP, est.height + grasping.CARRY_PAD
    assert others.collide_prism("rectangle", rect, lo, hi) is not None
    # moved 2 cm closer, the outline meets it too
    closer = goal[:2] + 0.02 / np.sqrt(2.0)
    assert pp.goal_problem(est, np.array([*closer, 0.0]), 0.0, others) is not None


def test_a_goal_on_a_trays_floor_is_occupied():
    """A soup can's goal inside a tray that has not gone to its own goal yet: between the
    walls there is room for the can, but it would stand on the tray's 8 mm floor (the
    carry's 1.2 cm bottom gap let this through, and both left the table when the tray was
    moved). The goal is taken by the tray; beside the tray it is free."""
    goal = np.array([0.45, -0.10, 0.0])
    can = _dense_cylinder((0.40, 0.20), 0.033, 0.10)
    floor = _dense_box((goal[0], goal[1]), (0.20, 0.14, 0.008))
    walls = np.concatenate([_dense_box((goal[0], goal[1] + s * 0.066), (0.20, 0.008, 0.03))
                            for s in (-1, 1)])
    _, _, others = _scenes({"tray": np.concatenate([floor, walls])})
    pp = PickPlace(Motion())
    est = pc.estimate(can)
    why = pp.goal_problem(est, goal, 0.0, others)
    assert why is not None and "hits tray" in why
    assert pp.goal_problem(est, goal + [0.0, 0.15, 0.0], 0.0, others) is None


def test_a_sparse_cloud_keeps_its_pieces():
    from sim_bridge import objects as ob

    plate = next(s for s in ob.choose_objects("test", 12, np.random.default_rng(0))
                 if s.name == "plate")
    pts = ob.world_points(plate, (0, 0, 0, 1))  # mesh vertices: rim and base 1.5 cm apart
    kept, detached = pc.split_detached(pts)
    assert len(detached) == 0 and len(kept) == len(pts)


def test_a_thinned_constraint_cloud_still_shows_its_supports():
    # perception thins constraint clouds to one point per 8 mm voxel: the table and a board
    # must still be known supports (before, every cell of them was unknown and an object's
    # bottom fell back on its lowest seen point)
    g = np.arange(0.2, 0.6, 0.008)
    x, y = np.meshgrid(g, g - 0.2)
    table = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    board = table[table[:, 0] < 0.3] + [0.0, 0.0, 0.08]
    scene = ConstraintScene.from_points(np.concatenate([table[table[:, 0] >= 0.3], board]))
    probe = np.array([[0.25, 0.0], [0.45, 0.0], [0.45, 0.1]])
    near = np.array([np.nanmax(scene.heights(probe[k] + np.array([[dx, dy] for dx in
                     (-0.005, 0.0, 0.005) for dy in (-0.005, 0.0, 0.005)])))
                     for k in range(len(probe))])
    assert np.allclose(near, [0.08, 0.0, 0.0], atol=1e-6)
    est = pc.estimate(_dense_box((0.45, 0.0), (0.06, 0.06, 0.10)) + [0, 0, 0.006])
    from actor_node.footprints import support_under

    assert abs(support_under(scene, est)) < 0.002  # the table, not the lowest seen point


def test_an_elongated_object_is_placed_along_its_goal_a_squat_one_unturned():
    # A standing cracker box placed unturned 77 deg off its goal's yaw covered the bottle's
    # goal beside it (pantry): it is turned to lie along its goal, within a quarter turn.
    pick = PickPlace(Motion())
    box = pc.estimate(_dense_box((0.40, -0.30), (0.16, 0.06, 0.21), yaw=np.radians(32)))
    goal = _dense_box((0.36, -0.10), (0.16, 0.06, 0.21), yaw=np.radians(135))
    turns = pick.place_turns(box, goal)
    assert abs(np.degrees(turns[0][0]) - 103 + 180) < 3  # -77 deg, not +103
    assert abs(abs(np.degrees(turns[0][0] - turns[1][0])) - 180) < 1e-6  # then the half turn
    assert len({round(float(np.degrees(t)) % 360) for t, _ in turns}) == len(turns)
    can = pc.estimate(_dense_box((0.40, -0.30), (0.066, 0.066, 0.10)))
    assert [t for t, _ in pick.place_turns(can, _dense_box((0.3, 0.1), (0.066, 0.066, 0.1)))] \
        == [0.0, np.pi / 2, -np.pi / 2, np.pi]


def test_the_place_takes_only_the_turns_whose_footprint_is_free():
    """A 16 x 6 cm box set down beside a low plate rim (1 cm: below the carried prism's
    left-out bottom, so no descent check sees it): unturned it clears the rim, turned a
    quarter it would stand on it. The goal is free, and only the unturned ways remain; a
    lazy last turn stays unmade while an eager one fits."""
    from actor_node.place_turns import TurnsThenLast, any_turn

    box = _dense_box((0.40, 0.20), (0.16, 0.06, 0.21))
    goal = np.array([0.45, -0.10, 0.0])
    rim = _dense_box((goal[0], goal[1] + 0.03 + 0.01 + 0.02), (0.10, 0.04, 0.01))
    _, _, others = _scenes({"plate": rim})
    pp = PickPlace(Motion())
    est = pc.estimate(box)
    turns = ((0.0, np.zeros(2)), (np.pi / 2, np.zeros(2)), (np.pi, np.zeros(2)))
    fits, why = pp.free_turns(est, goal, 0.0, others, turns=turns)
    assert [t[0] for t in fits] == [0.0, np.pi] and "hits plate" in why
    assert pp.goal_problem(est, goal, 0.0, others, turns=turns) is None
    made = []
    lazy = TurnsThenLast(turns[:1], lambda: made.append(1) or turns[1])
    fits, _ = pp.free_turns(est, goal, 0.0, others, turns=lazy)
    assert any_turn(fits) and made == []
    assert [t[0] for t in fits] == [0.0] and made == [1]  # made when asked, and it hits


def test_a_gsp_floor_refuses_grasps_the_gsp_rates_poorly_as_ungraspable_here():
    """grasp.min_gsp_score: a box every candidate of which the GSP scores below the floor is
    refused with the ungraspable answer (the loop pushes it instead) naming the best score;
    with the floor at 0 (the default) the same candidates plan."""
    import dataclasses

    from actor_node.gsp import GraspStabilityPredictor, model_path
    from rearrange_common.refusals import ungraspable_here

    box = _dense_box((0.40, 0.20), (0.05, 0.04, 0.12))
    arm, support, others = _scenes({})
    pp = PickPlace(Motion(), GraspStabilityPredictor.load(str(model_path())))
    pp.gsp.score = lambda grids: np.full(len(grids), 0.04)  # a GSP that rates every grasp low
    q = np.asarray(config.sim().arm.park, dtype=float)
    goal = np.array([0.40, -0.10, 0.0])
    assert pp.plan(box, goal, arm, q, np.random.default_rng(0), "gsp", support, others).steps
    pp.cfg = dataclasses.replace(pp.cfg, min_gsp_score=0.1)
    with pytest.raises(PlanningError, match=r"scores 0.1 or more \(best 0.040 of") as err:
        pp.plan(box, goal, arm, q, np.random.default_rng(0), "gsp", support, others)
    assert ungraspable_here(f"refused: {err.value}")
    assert pp.plan(box, goal, arm, q, np.random.default_rng(0), "random", support, others).steps


def test_a_grasp_whose_fingers_come_down_behind_another_object_is_refused_naming_it():
    """occlusion.max_hidden_fingers: an object seen only in part over a nearer one (a soup can
    behind a bottle, seen as a sliver) is refused with the hidden answer naming the object in
    the camera's way, as no grasp keeps its fingers where the camera saw; with the cap at 1
    (off) the same candidates plan, and an object with nothing in front of it plans with the
    cap on."""
    import dataclasses

    from actor_node.gsp import GraspStabilityPredictor, model_path
    from actor_node.occlusion import Shadows
    from rearrange_common.refusals import HIDDEN, named_objects

    sliver = _dense_box((0.40, 0.20), (0.026, 0.06, 0.10))
    bottle = _dense_box((0.475, 0.20), (0.05, 0.10, 0.16))  # nearer the camera (x 1.15)
    arm, support, others = _scenes({"object_1": bottle})
    pp = PickPlace(Motion(), GraspStabilityPredictor.load(str(model_path())))
    q = np.asarray(config.sim().arm.park, dtype=float)
    goal = np.array([0.40, -0.10, 0.0])
    shadows = Shadows({"object_1": bottle})

    def cap(value):
        pp.motion.cfg = dataclasses.replace(pp.motion.cfg, occlusion=dataclasses.replace(
            pp.motion.cfg.occlusion, max_hidden_fingers=value))

    cap(1.0)
    plan = pp.plan(sliver, goal, arm, q, np.random.default_rng(0), "gsp", support, others,
                   shadows=shadows)
    assert plan.hidden_fingers > 0.2
    cap(0.2)
    with pytest.raises(PlanningError, match=HIDDEN) as err:
        pp.plan(sliver, goal, arm, q, np.random.default_rng(0), "gsp", support, others,
                shadows=shadows)
    assert named_objects(f"refused: {err.value}", ["object_1", "object_2"]) == ["object_1"]
    alone = pp.plan(sliver, goal, *_scenes({})[:1], q, np.random.default_rng(0), "gsp",
                    shadows=Shadows({}))
    assert alone.hidden_fingers == 0.0 and alone.steps


def test_the_goal_check_sees_a_neighbour_as_the_descent_does():
    """The descent is checked against the arm's map of the merged cloud, which can be up to
    a cell wider at an object's rim than the object's own map (bins, seed 1: a soup can's
    goal beside a tuna can). Here the arm scene's can is 6 mm wider than ``others``' can,
    and ``others``' can is 4 mm from the goal: the goal check must test the arm scene's
    columns the can's points top, so that the place is aimed where the descent clears the
    can (before: aimed 5 mm aside, where only ``others`` was free, and every candidate's
    descent hit the can: "no reachable grasp")."""
    from actor_node.place_goal import with_owned_columns

    soup = _dense_cylinder((0.42, 0.18), 0.033, 0.10)
    goal = np.array([0.50, -0.12, 0.0])
    towards = np.array([0.4, 0.9]) / np.linalg.norm([0.4, 0.9])
    can_at = goal[:2] + towards * (0.033 + 0.043 + 0.004)
    arm, support, _ = _scenes({"tuna_can": _dense_cylinder(can_at, 0.049, 0.033)})
    _, _, others = _scenes({"tuna_can": _dense_cylinder(can_at, 0.043, 0.033)})
    seen = with_owned_columns(others, arm)
    assert len(seen.boxes) > len(others.boxes)
    assert all(b.name.startswith("tuna_can") for b in seen.boxes)
    pp = PickPlace(Motion())
    est = pc.estimate(soup)
    why = pp.goal_problem(est, goal, 0.0, others)
    assert why is not None and "hits tuna_can" in why  # the pad reaches the can
    assert pp.goal_problem(est, goal - [*towards * 0.005, 0.0], 0.0, others) is None
    assert pp.goal_problem(est, goal - [*towards * 0.005, 0.0], 0.0, seen) is not None
    q = np.asarray(config.sim().arm.park, dtype=float)
    plan = pp.plan(soup, goal, arm, q, np.random.default_rng(0), "random", support, others)
    assert plan.steps
