"""goal_visibility: a goal the goal image mostly hides is named; a farther one, or one whose
top shows whole (a tall bottle behind a box), is not."""

import numpy as np
import pytest

from coordinator_node.goal_visibility import (
    apparent_area,
    hidden_goals,
    hidden_note,
    largest_views,
    top_area,
)
from coordinator_node.loop_types import Scene, SceneObject
from rearrange_common import config


def _square(centre, side: float) -> np.ndarray:
    c = np.asarray(centre, float)[:2]
    return c + side / 2 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)


def _obj(oid: str, xyz, pixels: int, top_side: float | None = None) -> SceneObject:
    top = None if top_side is None else _square(xyz, top_side)
    return SceneObject(oid, np.zeros(12), np.asarray(xyz, float), np.zeros(10), pixels=pixels,
                       top_outline=top)


def _camera() -> np.ndarray:
    return np.asarray(config.cell().camera.translation, float)


def test_apparent_area_scales_with_the_squared_distance_and_the_top_is_measured():
    cam = _camera()
    near = cam + np.array([0.0, 0.0, -0.5])
    far = cam + np.array([0.0, 0.0, -1.0])
    assert apparent_area(4000, near, cam) == apparent_area(1000, far, cam)
    assert top_area(_obj("a", [0.5, 0.0, 0.02], 10, 0.1)) == pytest.approx(0.01, rel=1e-5)
    assert top_area(_obj("a", [0.5, 0.0, 0.02], 10)) == 0.0


def test_a_mostly_hidden_goal_is_named_and_a_farther_one_is_not():
    cam = _camera()
    here = [0.45, 0.0, 0.02]
    # farther from the camera by twice the distance: a quarter of the pixels, same area
    there = cam + 2.0 * (np.asarray([0.5, 0.1, 0.02]) - cam)
    scene = Scene([_obj("object_0", here, 2400, 0.08), _obj("object_1", [0.5, 0.1, 0.02], 2000)])
    goal = Scene([_obj("object_0", [0.48, 0.1, 0.02], 175, 0.02),
                  _obj("object_1", there, 500)])
    views: dict = {}
    largest_views(views, scene, np.array([0, 1]))
    lines = hidden_goals(goal, views, 0.35, 0.5)
    assert len(lines) == 1 and lines[0].startswith("object_0's goal shows 7 %")
    assert "goal image hides most of an object" in hidden_note(lines)
    assert hidden_note([]) == ""


def test_a_hidden_goal_whose_top_shows_whole_is_not_named():
    scene = Scene([_obj("object_0", [0.45, 0.0, 0.08], 3000, 0.03)])  # a bottle's cap
    goal = Scene([_obj("object_0", [0.5, 0.1, 0.08], 300, 0.03)])
    views: dict = {}
    largest_views(views, scene, np.array([0]))
    assert hidden_goals(goal, views, 0.35, 0.5) == []
    goal = Scene([_obj("object_0", [0.5, 0.1, 0.08], 300, 0.01)])  # a ninth of the top
    assert len(hidden_goals(goal, views, 0.35, 0.5)) == 1


def test_the_largest_view_counts_and_unmatched_or_uncounted_objects_are_skipped():
    goal = Scene([_obj("object_0", [0.45, 0.0, 0.02], 800), _obj("object_1", [0.5, 0.1, 0.02], 0)])
    views: dict = {}
    hidden = Scene([_obj("a", [0.45, 0.0, 0.02], 900), _obj("b", [0.5, 0.1, 0.02], 10)])
    largest_views(views, hidden, np.array([0, 1]))
    assert hidden_goals(goal, views, 0.35, 0.5) == []  # 800 of 900: seen well
    full = Scene([_obj("a", [0.45, 0.0, 0.02], 3000), _obj("b", [0.5, 0.1, 0.02], 10)])
    largest_views(views, full, np.array([0, -1]))
    assert [s.split("'")[0] for s in hidden_goals(goal, views, 0.35, 0.5)] == ["object_0"]
    largest_views(views, hidden, np.array([0, 1]))  # a smaller view later changes nothing
    assert len(hidden_goals(goal, views, 0.35, 0.5)) == 1
