"""The push planner refuses a path through a shelf edge, in either direction and on the
height map built from constraint points as on the real cell, with the reason; it accepts
a path along one level."""

from __future__ import annotations

import numpy as np
import pytest

from actor_node.collision import ConstraintScene, yaw_box
from actor_node.pushing import Push
from sim_bridge import scenes


def _box_points(centre, size, z_bottom=0.0) -> np.ndarray:
    """Surface samples of an upright box standing at z_bottom (what a camera could see)."""
    x, y, z = size
    g = np.linspace(-0.5, 0.5, 9)
    top = np.array([[a * x, b * y, z] for a in g for b in g])
    sides = np.array([[a * x, s * y / 2, c * z] for a in g for s in (-1, 1) for c in g[4:] + 0.5]
                     + [[s * x / 2, a * y, c * z] for a in g for s in (-1, 1) for c in g[4:] + 0.5])
    return np.concatenate([top, sides]) + [centre[0], centre[1], z_bottom]


def _scene_points(layout) -> np.ndarray:
    """Constraint points: the top faces of the layout's boxes, sampled every 2.5 mm."""
    out = []
    for b in layout.boxes:
        hx, hy = b.half_extents[:2]
        xs = np.arange(-hx, hx, 0.0025)
        ys = np.arange(-hy, hy, 0.0025)
        gx, gy = np.meshgrid(xs, ys)
        out.append(np.column_stack([gx.ravel() + b.centre[0], gy.ravel() + b.centre[1],
                                    np.full(gx.size, b.top)]))
    return np.concatenate(out)


@pytest.fixture(scope="module")
def shelf():
    layout = scenes.scene_layout("shelf")  # board along the robot side, its front edge facing
    board = next(b for b in layout.boxes if b.kind == "board")
    return layout, board


@pytest.fixture(scope="module")
def push() -> Push:
    return Push()


@pytest.mark.parametrize("source", ["boxes", "points"])
def test_a_push_up_onto_the_shelf_is_refused(push, shelf, source):
    layout, board = shelf
    scene = ConstraintScene.from_scene_boxes(layout.boxes) if source == "boxes" \
        else ConstraintScene.from_points(_scene_points(layout))
    edge_x = board.centre[0] + board.half_extents[0]
    est = push.estimate(_box_points((edge_x + 0.08, 0.0), (0.04, 0.04, 0.04)), scene)
    why = push.path_problem(est, np.array([edge_x - 0.08, 0.0]), scene)
    assert why is not None and "path blocked" in why


@pytest.mark.parametrize("source", ["boxes", "points"])
def test_a_push_off_the_shelf_edge_is_refused(push, shelf, source):
    layout, board = shelf
    scene = ConstraintScene.from_scene_boxes(layout.boxes) if source == "boxes" \
        else ConstraintScene.from_points(_scene_points(layout))
    edge_x = board.centre[0] + board.half_extents[0]
    est = push.estimate(_box_points((edge_x - 0.08, 0.0), (0.04, 0.04, 0.04), board.top), scene)
    why = push.path_problem(est, np.array([edge_x + 0.1, 0.05]), scene)
    assert why is not None and "height discontinuity" in why


def test_a_push_along_one_level_is_accepted(push, shelf):
    layout, board = shelf
    scene = ConstraintScene.from_points(_scene_points(layout))
    edge_x = board.centre[0] + board.half_extents[0]
    est = push.estimate(_box_points((edge_x + 0.1, -0.15), (0.04, 0.04, 0.04)), scene)
    assert push.path_problem(est, np.array([edge_x + 0.12, 0.1]), scene) is None


def test_a_push_into_a_bin_wall_is_refused(push):
    layout = scenes.scene_layout("bins")
    scene = ConstraintScene.from_scene_boxes(layout.boxes)
    floor = next(b for b in layout.boxes if b.kind == "bin_floor")
    cx, cy = floor.centre[:2]
    est = push.estimate(_box_points((cx, cy), (0.04, 0.04, 0.04), floor.top), scene)
    why = push.path_problem(est, np.array([cx, cy + floor.half_extents[1] + 0.1]), scene)
    assert why is not None


def test_a_goal_beyond_the_safe_push_distance_is_refused(push):
    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    est = push.estimate(_box_points((0.5, 0.0), (0.04, 0.04, 0.04)), scene)
    why = push.path_problem(est, np.array([0.72, 0.0]), scene)
    assert why is not None and "beyond" in why


# ---- the descent behind a perceived object -------------------------------------------------

CAMERA_XY = np.array([1.15, 0.0])  # config/cell.yaml: the eye opposite the robot


def _perceived_box(centre, size) -> np.ndarray:
    """What the camera sees of an upright box on the table: its top and the sides that face
    the camera, nothing of the sides turned away (every 5 mm)."""
    hx, hy, h = np.asarray(size, dtype=float) / 2.0 * [1.0, 1.0, 2.0]
    s = 0.005
    gx, gy = np.arange(-hx, hx + 1e-9, s), np.arange(-hy, hy + 1e-9, s)
    gz = np.arange(0.0, h + 1e-9, s)
    parts = [np.array([[x, y, h] for x in gx for y in gy])]
    to_cam = CAMERA_XY - np.asarray(centre[:2])
    for axis, half, other in ((0, hx, gy), (1, hy, gx)):
        side = np.sign(to_cam[axis])
        face = [[0.0, 0.0, z] for z in gz for _ in other]
        face = np.array(face)
        face[:, axis] = side * half
        face[:, 1 - axis] = np.tile(other, len(gz))
        parts.append(face)
    return np.concatenate(parts) + [centre[0], centre[1], 0.0]


class _StillRobot:
    """A Robot whose arm goes where it is told and whose object never moves."""

    def __init__(self, q) -> None:
        self.q = np.asarray(q, dtype=float)
        self.finals: list[np.ndarray] = []

    def joint_positions(self):
        return self.q.copy()

    def gripper_width(self):
        return 0.0

    def execute(self, times, q, qd, qdd):
        self.q = np.asarray(q[-1], dtype=float)
        self.finals.append(self.q.copy())
        return True, "done"

    def gripper_move(self, width, speed):
        return True, 0.0

    def gripper_grasp(self, width, speed, force, epsilon_inner, epsilon_outer):
        return False, 0.0


@pytest.mark.parametrize("centre,size,target", [
    ((0.45, 0.25), (0.06, 0.16, 0.21), (0.45, 0.10)),   # a tall box along its long side
    ((0.50, -0.20), (0.06, 0.09, 0.12), (0.40, -0.20)),  # from the side the camera sees
    ((0.45, 0.10), (0.05, 0.05, 0.08), (0.55, 0.15)),   # from the hidden side
])
def test_the_pusher_comes_down_behind_a_perceived_box(centre, size, target):
    """Perceived points (top and camera-facing sides): the approach plans, ends with no
    part of the arm inside the true box, and the pusher stands behind the object by at
    least the start gap beyond the points' extent along the push."""
    import dataclasses

    from rearrange_common import config

    push = Push()
    push.cfg = dataclasses.replace(push.cfg, max_pushes=1, max_segments=1)
    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    pts = _perceived_box(centre, size)
    robot = _StillRobot(config.sim().arm.park)
    res = push.run(robot, lambda: pts, np.asarray(target), scene, np.random.default_rng(0),
                   points=pts)
    assert "descent onto the object" not in res.message
    assert "refused" not in res.message, res.message
    assert res.details.get("segments", 0) >= 1, res.message
    est = push.estimate(pts, scene)
    d = (np.asarray(target) - est.xy) / np.linalg.norm(np.asarray(target) - est.xy)
    true_box = ConstraintScene([yaw_box("box", (*centre, size[2] / 2), np.asarray(size) / 2)])
    approach = robot.finals[1]  # above the start, then down to it
    assert push.motion.collision.collision(true_box, approach, 0.0) is None
    behind = float((est.xy - push.motion.pose(approach)[:2, 3]) @ d)
    assert behind >= est.extent_along(d) + push.cfg.start_gap - 1e-6


def test_tracking_a_partly_hidden_box_finds_its_centre():
    """With the arm hiding half of it, the rectangle around the visible points is off by
    centimetres; fitting the push's first full view to them is not."""
    from actor_node import pointcloud as pc

    full = _perceived_box((0.5, 0.1), (0.06, 0.12, 0.08))
    model = pc.estimate(full)
    truth = pc.moved(model, np.array([0.02, -0.012]), np.radians(6.0))
    visible = truth.points[truth.points[:, 1] < truth.xy[1] - 0.01]  # the far half is hidden
    naive = pc.estimate(visible)
    fit, residual = pc.track(model, visible, np.array([0.015, 0.0]), 20, 0.02)
    assert np.linalg.norm(naive.xy - truth.xy) > 0.02
    assert np.linalg.norm(fit.xy - truth.xy) < 0.003
    assert residual < 0.003


def test_the_arm_is_cut_out_of_a_view_of_the_object(push):
    """Points on the hand standing behind a box are the arm's; the box's own stay."""
    from rearrange_common import config

    box = _perceived_box((0.5, 0.0), (0.05, 0.05, 0.06))
    est = push.estimate(box, ConstraintScene.from_scene_boxes(
        scenes.scene_layout("tabletop").boxes))
    _, q = push.start_pose(est, np.array([1.0, 0.0]), q_seed=config.sim().arm.park)
    hand = push.motion.pose(q)[:3, 3]
    on_hand = hand + np.random.default_rng(0).uniform(-0.008, 0.008, (50, 3))
    arm = push.motion.collision.inside(np.concatenate([box, on_hand]), q, 0.0,
                                       push.cfg.self_filter_margin)
    assert arm[len(box):].all() and not arm[:len(box)].any()


def test_a_push_whose_first_approach_does_not_plan_is_refused_and_moves_nothing(monkeypatch):
    """The path check passes, but no approach behind the object plans (the arm's way down
    meets a neighbour the path check does not see): nothing moved, so the answer is a
    refusal the coordinator can follow with another object or spot in the same step. Once
    a push has moved the arm, the same failure is a failed push."""
    import dataclasses

    from actor_node import pushing
    from rearrange_common import config, refusals

    push = Push()
    push.cfg = dataclasses.replace(push.cfg, max_pushes=2, max_segments=8)
    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    pts = _perceived_box((0.5, 0.0), (0.05, 0.05, 0.08))
    real = push._plan_approach
    calls = []

    def nothing_fits(*args, **kwargs):
        calls.append(1)
        raise pushing.NoApproach("no pusher pose fits: panda_hand hits object_0")

    monkeypatch.setattr(push, "_plan_approach", nothing_fits)
    robot = _StillRobot(config.sim().arm.park)
    res = push.run(robot, lambda: pts, np.array([0.6, 0.0]), scene,
                   np.random.default_rng(0), points=pts)
    assert refusals.is_refusal(res.message) and "no pusher pose fits" in res.message
    assert robot.finals == [] and calls == [1]

    def second_fails(*args, **kwargs):
        calls.append(2)
        if len(calls) > 2:
            raise pushing.NoApproach("no pusher pose fits: panda_hand hits object_0")
        return real(*args, **kwargs)

    monkeypatch.setattr(push, "_plan_approach", second_fails)
    robot = _StillRobot(config.sim().arm.park)
    res = push.run(robot, lambda: pts, np.array([0.6, 0.0]), scene,
                   np.random.default_rng(0), points=pts)
    assert robot.finals, "the first push moved the arm"
    assert not res.success and not refusals.is_refusal(res.message)
    assert res.message.startswith("push 2: no pusher pose fits"), res.message


def test_a_push_hemmed_in_mid_stroke_starts_again_from_behind(monkeypatch):
    """After its first segment, no correction of the first push plans (a soup can rolled
    towards a neighbour, and every way on met it): the push stops there and the next one
    approaches from behind the object again, instead of the whole push failing. A segment
    that no correction plans for right after the approach still fails the push."""
    import dataclasses

    from actor_node.trajectories import PlanningError
    from rearrange_common import config

    push = Push()
    push.cfg = dataclasses.replace(push.cfg, max_pushes=2, max_segments=6)
    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    pts = _perceived_box((0.5, 0.0), (0.05, 0.05, 0.08))
    real_clear, real_approach = push.motion.clear, push._run_approach
    pushes, segments = [], []

    def approach(robot, plan):
        pushes.append(1)
        return real_approach(robot, plan)

    def hemmed(scene_, qs, width, label):
        if label == "push segment" and len(pushes) == 1 and len(segments) >= hemmed.after:
            raise PlanningError("push segment: collision, panda_hand hits object_1 (test double)")
        if label == "push segment":
            segments.append(1)
        return real_clear(scene_, qs, width, label)

    monkeypatch.setattr(push, "_run_approach", approach)
    monkeypatch.setattr(push.motion, "clear", hemmed)
    hemmed.after = 1
    res = push.run(_StillRobot(config.sim().arm.park), lambda: pts, np.array([0.6, 0.0]),
                   scene, np.random.default_rng(0), points=pts)
    assert len(pushes) == 2 and "push segment" not in res.message, res.message
    assert res.details["pushes"] == 2 and res.details["segments"] > 1

    pushes.clear(), segments.clear()
    hemmed.after = 0
    res = push.run(_StillRobot(config.sim().arm.park), lambda: pts, np.array([0.6, 0.0]),
                   scene, np.random.default_rng(0), points=pts)
    assert len(pushes) == 1 and res.message.startswith("push 1: push segment: collision")


def test_the_arm_returns_to_observe_only_along_a_free_way(monkeypatch):
    """After a decision the actor node brings the arm back to the observation pose
    (``executor.return_to``): the joint move where the scene leaves it free, else a rise
    first; where neither is free the arm stays where it is and the answer says why (it
    was a joint move through whatever stood between)."""
    import math

    from actor_node.executor import return_to
    from actor_node.pushing import pusher_pose
    from actor_node.trajectories import PlanningError
    from rearrange_common import config

    push = Push()
    m = push.motion
    rng = np.random.default_rng(0)
    T = pusher_pose(np.array([0.45, 0.0]), 0.03, np.array([1.0, 0.0]),
                    pitch=math.radians(push.cfg.tall_pitch_deg))
    q = m.ik(T, config.sim().arm.park, rng, "pushing")
    table = np.array([[x, y, 0.0] for x in np.arange(0.25, 0.8, 0.01)
                      for y in np.arange(-0.4, 0.4, 0.01)])
    home = np.asarray(config.sim().arm.park, dtype=float)

    robot = _StillRobot(q)
    assert return_to(m, robot, home, table) is None
    assert np.allclose(robot.finals[-1], home) and len(robot.finals) == 1

    real_clear = m.clear
    asked = []

    def only_after_rising(scene_, qs, width, label):
        asked.append(label)
        if label == "return":
            raise PlanningError("return: collision, panda_link5 hits a neighbour (test double)")
        return real_clear(scene_, qs, width, label)

    monkeypatch.setattr(m, "clear", only_after_rising)
    robot = _StillRobot(q)
    assert return_to(m, robot, home, table) is None
    assert np.allclose(robot.finals[-1], home) and asked == ["return", "rise, then return"]

    def never(scene_, qs, width, label):
        raise PlanningError(f"{label}: collision, panda_hand hits a neighbour (test double)")

    monkeypatch.setattr(m, "clear", never)
    robot = _StillRobot(q)
    why = return_to(m, robot, home, table)
    assert why is not None and "no collision-free way back" in why and robot.finals == []


def test_an_object_left_in_the_hand_is_let_go_before_a_push():
    """The fingers stop 75 mm apart as they close for a push: an object came away in the
    hand. The gripper opens wide to drop it, the push fails (the scene changed) instead of
    stopping there at every later push."""
    from rearrange_common import config, refusals

    class HoldingRobot(_StillRobot):
        def __init__(self, q):
            super().__init__(q)
            self.widths = []

        def gripper_move(self, width, speed):
            self.widths.append(width)
            return (False, 0.075) if width < 0.075 else (True, width)

    push = Push()
    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    pts = _perceived_box((0.5, 0.0), (0.05, 0.05, 0.08))
    robot = HoldingRobot(config.sim().arm.park)
    res = push.run(robot, lambda: pts, np.array([0.6, 0.0]), scene,
                   np.random.default_rng(0), points=pts)
    assert not res.success and not refusals.is_refusal(res.message)
    assert "still in the hand" in res.message
    assert robot.widths[:2] == [0.0, push.motion.gripper.max_width]


def test_the_way_back_to_observe_rises_over_a_tall_pushed_box():
    """After a push onto its goal, the arm stands behind a 21 cm box: backed away and
    lifted by ``push.lift`` only, the joint path back to the observation pose sweeps the
    hand through the box (it knocked a cracker box over, tabletop-5). The way back rises
    above it first and misses it."""
    import math

    from actor_node.motion import translate
    from actor_node.pushing import pusher_pose
    from rearrange_common import config

    push = Push()
    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    est = push.estimate(_perceived_box((0.53, 0.01), (0.06, 0.16, 0.21)), scene)
    d = np.array([1.0, 0.0])
    rng = np.random.default_rng(0)
    T = pusher_pose(np.array([0.53 - 0.042, 0.01]), push.push_height(est, d), d,
                    pitch=math.radians(push.cfg.tall_pitch_deg))
    q = push.motion.ik(T, config.sim().arm.park, rng, "pushing")
    box = push.object_scene(est)
    backed = push.motion.ik(translate(T, [-push.cfg.backoff, 0.0, push.cfg.lift]), q, rng, "up")
    assert push.motion.collision.path_collision(box, [backed, push.observe_q], 0.0)
    robot = _StillRobot(q)
    assert push._leave(robot, scene, rng, est) is None
    assert np.allclose(robot.finals[-1], push.observe_q) and len(robot.finals) == 3
    assert push.motion.pose(robot.finals[-2])[2, 3] > est.top
    assert push.motion.collision.path_collision(box, robot.finals[-2:], 0.0) is None


def test_where_rising_would_touch_a_neighbour_the_hand_backs_off_level(monkeypatch):
    """Shelf: rising behind a pushed bowl brought link 5 onto a taller neighbour, which
    ended the push, while the way back from 1.5 cm behind the bowl was clear. Where every
    rising retreat is refused, the hand backs off level and returns from there."""
    from actor_node.pushing import pusher_pose
    from actor_node.trajectories import PlanningError
    from rearrange_common import config

    push = Push()
    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    est = push.estimate(_perceived_box((0.50, 0.0), (0.06, 0.06, 0.08)), scene)
    d = np.array([1.0, 0.0])
    rng = np.random.default_rng(0)
    T = pusher_pose(np.array([0.50 - 0.06, 0.0]), push.push_height(est, d), d)
    q = push.motion.ik(T, config.sim().arm.park, rng, "pushing")
    real_clear = push.motion.clear

    def neighbour_above(scene_, qs, width, label):
        if label == "leave" and push.motion.pose(qs[-1])[2, 3] > T[2, 3] + 0.01:
            raise PlanningError("leave: collision, panda_link5 hits a neighbour (test double)")
        return real_clear(scene_, qs, width, label)

    monkeypatch.setattr(push.motion, "clear", neighbour_above)
    robot = _StillRobot(q)
    assert push._leave(robot, scene, rng, est) is None
    retreat = push.motion.pose(robot.finals[0])
    assert abs(retreat[2, 3] - T[2, 3]) < 0.005  # level
    assert np.isclose(np.linalg.norm(retreat[:2, 3] - T[:2, 3]), push.cfg.backoff, atol=0.003)
    assert np.allclose(robot.finals[-1], push.observe_q)


def test_a_push_past_its_time_budget_ends_as_a_failed_push_not_a_hang():
    """push.max_duration_s bounds one decision's wall time below the coordinator's actor
    timeout: no push starts past it (nothing moved: a failure, not a refusal, since the
    route was planned), and a push whose object never arrives (a still robot: the points
    never move) stops at the budget, long before its push and segment budgets."""
    import dataclasses

    from rearrange_common import config, refusals

    scene = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
    pts = _perceived_box((0.5, 0.0), (0.05, 0.05, 0.08))
    push = Push()
    push.cfg = dataclasses.replace(push.cfg, max_duration_s=0.0)
    robot = _StillRobot(config.sim().arm.park)
    res = push.run(robot, lambda: pts, np.array([0.6, 0.0]), scene,
                   np.random.default_rng(0), points=pts)
    assert not res.success and not refusals.is_refusal(res.message)
    assert res.message.startswith("time budget of 0 s spent"), res.message
    assert res.details["pushes"] == 0 and robot.finals == []

    push.cfg = dataclasses.replace(push.cfg, max_duration_s=3.0, max_pushes=1000,
                                   max_segments=100000)
    robot = _StillRobot(config.sim().arm.park)
    res = push.run(robot, lambda: pts, np.array([0.6, 0.0]), scene,
                   np.random.default_rng(0), points=pts)
    assert res.message.startswith("time budget of 3 s spent"), res.message
    assert "mm from the goal" in res.message
    assert 1 <= res.details["pushes"] < 1000 and res.details["segments"] >= 1


def test_a_push_start_whose_fingers_come_down_where_another_object_hides_is_not_taken():
    """occlusion.push_starts with max_hidden_fingers: pushed towards the robot, the box's
    pusher comes down between it and a tall box nearer the camera, in space that box hides
    (the rest of the pushed object may be there, unseen): the start moves back out of the
    shadow, and where
    ``push.max_start_back`` leaves none outside it, the push start is refused, naming the
    box; with the cap at 1, or push_starts off (the default), the first start is taken."""
    import dataclasses

    from actor_node.motion import Motion
    from actor_node.occlusion import Shadows
    from actor_node.trajectories import PlanningError
    from rearrange_common import config
    from rearrange_common.refusals import HIDDEN

    push = Push(Motion())
    box = _perceived_box((0.5, 0.0), (0.05, 0.05, 0.06))
    tall = _perceived_box((0.62, 0.0), (0.04, 0.12, 0.25))
    est = push.estimate(box, ConstraintScene.from_scene_boxes(
        scenes.scene_layout("tabletop").boxes))
    towards_robot, park = np.array([-1.0, 0.0]), config.sim().arm.park
    push.shadows = Shadows({"object_4": tall})
    push.motion.cfg = dataclasses.replace(push.motion.cfg, occlusion=dataclasses.replace(
        push.motion.cfg.occlusion, max_hidden_fingers=1.0, push_starts=True))
    start, _ = push.start_pose(est, towards_robot, q_seed=park)
    assert start[0] > 0.5
    push.motion.cfg = dataclasses.replace(push.motion.cfg, occlusion=dataclasses.replace(
        push.motion.cfg.occlusion, max_hidden_fingers=0.2, push_starts=False))
    assert np.allclose(push.start_pose(est, towards_robot, q_seed=park)[0], start)
    push.motion.cfg = dataclasses.replace(push.motion.cfg, occlusion=dataclasses.replace(
        push.motion.cfg.occlusion, push_starts=True))
    farther, _ = push.start_pose(est, towards_robot, q_seed=park)
    assert farther[0] > 0.64  # past the tall box's camera side: seen
    push.cfg = dataclasses.replace(push.cfg, max_start_back=0.05)
    with pytest.raises(PlanningError, match=f"{HIDDEN}.*hits object_4 first"):
        push.start_pose(est, towards_robot, q_seed=park)
    push.shadows = None
    assert np.allclose(push.start_pose(est, towards_robot, q_seed=park)[0], start)
