"""The space other objects hide from the camera (actor_node.occlusion)."""

import numpy as np

from actor_node.collision import Box
from actor_node.occlusion import Shadows, box_samples
from rearrange_common import config


def _wall(centre, half, step=0.002) -> np.ndarray:
    """Points filling an axis-aligned box's camera-facing face (the camera looks from +x)."""
    cy, cz = np.arange(-half[1], half[1], step), np.arange(-half[2], half[2], step)
    yy, zz = np.meshgrid(cy, cz)
    x = np.full(yy.size, centre[0] + half[0])
    return np.column_stack([x, centre[1] + yy.ravel(), centre[2] + zz.ravel()])


def _on_ray(point_near, distance_behind) -> np.ndarray:
    """A point ``distance_behind`` farther from the camera than ``point_near``, on its ray."""
    eye = np.asarray(config.cell().camera.translation, dtype=float)
    ray = np.asarray(point_near, dtype=float) - eye
    return point_near + ray / np.linalg.norm(ray) * distance_behind


def test_a_point_behind_another_object_is_hidden_and_one_in_front_or_beside_is_not():
    occluder = _wall(np.array([0.45, 0.0, 0.1]), np.array([0.01, 0.04, 0.1]))
    shadows = Shadows([occluder])
    face = np.array([0.46, 0.0, 0.1])  # on the occluder's visible face
    behind = _on_ray(face, 0.05)
    in_front = _on_ray(face, -0.05)
    beside = np.array([0.40, 0.15, 0.05])  # 11 cm to the side of the occluder's edge
    hidden = shadows.hidden(np.array([behind, in_front, beside, face]))
    assert hidden.tolist() == [True, False, False, False]
    named = Shadows({"bottle": occluder, "far_box": occluder + [-0.3, 0.5, 0.0]})
    assert named.casters(np.array([behind, in_front, behind])) == ["bottle"]
    assert named.casters(np.array([in_front, beside])) == []


def test_no_occluders_hide_nothing_and_points_behind_the_camera_are_not_hidden():
    assert not Shadows([]).hidden(np.array([[0.4, 0.0, 0.05], [0.4, 0.1, 0.0]])).any()
    occluder = _wall(np.array([0.45, 0.0, 0.1]), np.array([0.01, 0.04, 0.1]))
    behind_camera = np.array([[2.0, 0.0, 1.2]])
    assert not Shadows([occluder]).hidden(behind_camera).any()


def test_box_samples_fill_the_box_in_the_base_frame():
    pose = np.eye(4)
    pose[:3, 3] = [0.5, 0.1, 0.2]
    box = Box("finger", np.eye(4), np.array([0.01, 0.02, 0.03]))
    pts = box_samples([box], pose)
    assert pts.shape == (3 * 3 * 6, 3)
    np.testing.assert_allclose(pts.min(axis=0), [0.49, 0.08, 0.17])
    np.testing.assert_allclose(pts.max(axis=0), [0.51, 0.12, 0.23])
