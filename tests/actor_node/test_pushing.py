"""The push planner refuses a path through a shelf edge, in either direction and on the
height map built from constraint points as on the real cell, with the reason; it accepts
a path along one level."""

from __future__ import annotations

import numpy as np
import pytest

from actor_node.collision import ConstraintScene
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
