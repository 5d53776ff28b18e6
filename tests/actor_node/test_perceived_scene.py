"""Constraint height-map columns end where a wall's top was seen (not at the cell border);
the support under an object is the level it stands on, not a neighbouring bin floor; a
pitched pusher leads with the fingertips; the grasp ranking prefers the upright, centred grasp
among equal GSP scores."""

from __future__ import annotations

import math

import numpy as np
import pytest

from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene, yaw_box
from actor_node.footprints import support_under
from actor_node.grasping import GraspCandidate
from actor_node.motion import Motion
from actor_node.pick_place import PickPlace
from actor_node.pushing import Push, pusher_pose
from rearrange_common import config


def _top(x0, x1, y0, y1, z, step=0.0017):
    """A box top face sampled at about the camera's pixel spacing."""
    gx, gy = np.meshgrid(np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step))
    return np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)])


def test_a_column_ends_near_the_wall_edge_not_at_the_cell_border():
    cfg = config.actors().collision
    wall = _top(0.44, 0.5013, -0.1, 0.1, 0.07)
    edge = float(wall[:, 0].max())  # 1.2 mm into a 5 mm cell: the cell reaches 3.8 mm further
    floor = _top(edge + 0.0005, 0.56, -0.1, 0.1, 0.01)  # a bin floor beside it
    scene = ConstraintScene.from_points(np.concatenate([wall, floor]))
    reach = max(b.pose[0, 3] + b.half[0] for b in scene.boxes
                if b.name.startswith("column") and b.pose[2, 3] + b.half[2] > 0.05)
    assert edge <= reach <= edge + cfg.heightmap_edge_pad + 1e-9
    cell_border = math.ceil(edge / cfg.heightmap_cell) * cfg.heightmap_cell
    assert reach < cell_border - 0.0015


def test_the_support_is_the_level_nearest_the_object_bottom():
    # A round plate on the table whose footprint rectangle's corners reach a bin floor 1 cm up.
    table = _top(0.2, 0.5, -0.4, 0.0, 0.0, 0.004)
    bin_floor = _top(0.5, 0.7, -0.4, 0.0, 0.01, 0.004)
    scene = ConstraintScene.from_points(np.concatenate([table, bin_floor]))
    a = np.linspace(0, 2 * np.pi, 200)
    r = 0.098
    plate = np.column_stack([0.38 + r * np.cos(a), -0.2 + r * np.sin(a), np.full(a.size, 0.0015)])
    plate = np.concatenate([plate, plate * [1, 1, 0] + [0, 0, 0.03]])
    est = pc.estimate(plate)
    assert support_under(scene, est) == pytest.approx(0.0, abs=1e-6)


def test_a_pitched_pusher_leads_with_the_fingertips():
    d = np.array([0.6, -0.8])
    pitch = math.radians(config.actors().push.tall_pitch_deg)
    for flip in (False, True):
        T = pusher_pose(np.array([0.5, 0.0]), 0.03, d, flip, False, pitch)
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3)) and np.linalg.det(R) == pytest.approx(1.0)
        # The approach axis tips forward along the push, the closing axis stays across it.
        assert T[:2, 2] @ d == pytest.approx(math.sin(pitch))
        assert abs(T[:2, 1] @ d) < 1e-9
    upright = pusher_pose(np.array([0.5, 0.0]), 0.03, d, True, False, 0.0)
    assert np.allclose(upright[:3, 2], [0.0, 0.0, -1.0])


def test_tall_objects_try_the_pitched_pusher_first():
    push = Push(Motion())
    d = np.array([1.0, 0.0])
    tall = pc.estimate(_box(0.5, 0.0, (0.09, 0.04, 0.17)))
    low = pc.estimate(_box(0.5, 0.0, (0.05, 0.05, 0.04)))
    assert push.modes(tall, d)[0][2] > 0.0
    assert all(m[2] == 0.0 for m in push.modes(low, d))


def _box(x, y, size):
    sx, sy, sz = size
    g = np.linspace(-0.5, 0.5, 11)
    top = [[x + a * sx, y + b * sy, sz] for a in g for b in g]
    side = [[x + sx / 2, y + a * sy, c * sz] for a in g for c in g + 0.5]
    return np.array(top + side)


def test_equal_gsp_scores_rank_the_upright_centred_grasp_first():
    pp = PickPlace(Motion())
    est = pc.estimate(_box(0.5, 0.0, (0.05, 0.05, 0.08)))
    T_up = np.eye(4)
    T_up[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T_up[:3, 3] = [est.xy[0], est.xy[1], 0.06]
    T_tilt = T_up.copy()
    T_tilt[0, 3] += 0.02
    up = GraspCandidate(T_up, 0.05, 0.02, 0.0, 0.99)
    tilted = GraspCandidate(T_tilt, 0.05, 0.02, math.radians(35.0), 0.995)
    assert pp.rank_value(up, est) > pp.rank_value(tilted, est)


def test_the_lever_about_the_closing_line_is_the_offset_across_it():
    """Gravity's lever about the pads' line: a point along the closing axis has none, one
    beside it has its whole distance across, whatever the approach's tilt."""
    from actor_node.grasping import lever_about_closing

    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # top-down, closing along -y
    T[:3, 3] = [0.5, 0.0, 0.06]
    assert lever_about_closing(T, [0.5, 0.03, 0.0]) == pytest.approx(0.0)
    assert lever_about_closing(T, [0.52, -0.01, 0.3]) == pytest.approx(0.02)
    tilted = T.copy()
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    tilted[:3, :3] = T[:3, :3] @ np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    assert lever_about_closing(tilted, [0.52, 0.04, 0.0]) == pytest.approx(0.02)


def test_the_lever_penalty_prefers_the_grasp_over_the_centre_of_mass():
    """A handle on one side moves the solid's centre of mass off the footprint's centre:
    with ``rank_lever_penalty`` the grasp line over it wins at equal GSP scores; without,
    the one over the rectangle's centre (the penalty is off by default)."""
    import dataclasses

    from actor_node.pick_place import solid_centre

    def solid(x0, x1, y0, y1, z0, z1, step=0.004):
        g = np.mgrid[x0:x1:step, y0:y1:step, z0:z1:step]
        return g.reshape(3, -1).T

    body = solid(0.47, 0.53, -0.03, 0.03, 0.0, 0.08)
    handle = solid(0.53, 0.56, -0.006, 0.006, 0.02, 0.06)
    points = np.concatenate([body, handle])
    est = pc.estimate(points)
    centre = solid_centre(points)
    assert est.xy[0] - 0.5 > centre[0] - 0.5 > 0.002  # the handle shifts both, the box more
    pp = PickPlace(Motion())
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    over_mass, over_box = T.copy(), T.copy()
    over_mass[:3, 3] = [centre[0], 0.0, 0.07]
    over_box[:3, 3] = [est.xy[0], 0.0, 0.07]
    a = GraspCandidate(over_mass, 0.06, 0.02, 0.0, 0.99)
    b = GraspCandidate(over_box, 0.06, 0.02, 0.0, 0.99)
    assert pp.rank_value(b, est, centre) > pp.rank_value(a, est, centre)
    pp.cfg = dataclasses.replace(pp.cfg, rank_lever_penalty=0.2)
    assert pp.rank_value(a, est, centre) > pp.rank_value(b, est, centre)


def test_the_support_beside_a_bowl_with_a_hidden_foot_is_the_table():
    # A round bowl on the table next to a bin floor 1 cm up, its lowest seen point 7 mm up:
    # the footprint rectangle's corners would reach over the bin floor, its outline does not.
    table = _top(0.2, 0.468, -0.2, 0.4, 0.0, 0.004)
    bin_floor = _top(0.48, 0.7, -0.2, 0.4, 0.01, 0.004)
    scene = ConstraintScene.from_points(np.concatenate([table, bin_floor]))
    a = np.linspace(0, 2 * np.pi, 200)
    rim = np.column_stack([0.364 + 0.08 * np.cos(a), 0.1 + 0.08 * np.sin(a),
                           np.full(a.size, 0.055)])
    foot = np.column_stack([0.364 + 0.05 * np.cos(a), 0.1 + 0.05 * np.sin(a),
                            np.full(a.size, 0.007)])
    est = pc.estimate(np.concatenate([rim, foot]))
    assert support_under(scene, est) == pytest.approx(0.0, abs=1e-6)


def test_a_diagonal_push_beside_a_wall_is_not_refused_for_the_sweep_box_corners():
    # A 20 x 14 cm tray 2.5 cm in front of a wall, pushed at ~8 degrees to the wall: a box
    # along the path would reach 3 cm past the tray's corner into the wall.
    wall = ConstraintScene([yaw_box("wall", (0.40, 0.0, 0.04), (0.07, 0.47, 0.04))])
    tray = _box(0.565, -0.245, (0.14, 0.20, 0.03))
    push = Push(Motion())
    est = push.estimate(tray, wall)
    assert push.path_problem(est, np.array([0.59, -0.065]), wall) is None
    assert push.path_problem(est, np.array([0.50, -0.065]), wall) is not None
