"""The one yaw rotation every module uses turns counter-clockwise seen from above."""

import math

import numpy as np

from rearrange_common import rotations


def test_a_quarter_turn_takes_x_to_y_in_the_plane_and_about_z():
    assert np.allclose(rotations.planar(math.pi / 2) @ [1.0, 0.0], [0.0, 1.0])
    assert np.allclose(rotations.about_z(math.pi / 2) @ [1.0, 0.0, 0.5], [0.0, 1.0, 0.5])


def test_turns_compose_and_invert():
    a, b = 0.7, -2.1
    assert np.allclose(rotations.planar(a) @ rotations.planar(b), rotations.planar(a + b))
    assert np.allclose(rotations.about_z(a).T, rotations.about_z(-a))
    assert np.isclose(np.linalg.det(rotations.about_z(b)), 1.0)
