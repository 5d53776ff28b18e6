"""The shipped matching network separates different objects and joins views of one.

Two everyday test objects (never seen in training) are rendered alone on the table in two
poses each; the embedding of one object's two views must be closer than either is to the
other object, and the Hungarian correspondence must be one-to-one.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from perception_node.frames import CameraModel
from perception_node.geometry import backproject, to_base
from perception_node.matching import correspondence, make_crop
from perception_node.pipeline import load_matcher
from perception_node.segmentation import filter_depth
from rearrange_common import config
from sim_bridge import objects as ob
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld

POSES = [((0.45, 0.15), 0.3), ((0.62, -0.18), 2.0)]


@pytest.fixture(scope="module")
def crops():
    m = config.perception().matching
    world = SimWorld(renderer="tiny")
    world.park()
    cam = SimCamera(renderer="tiny", seed=1)
    camera = CameraModel.from_camera_info(cam.camera_info())
    specs = {s.name: s for s in ob.test_objects()}
    out = {}
    for name in ("soup_can", "mustard_bottle", "bowl"):
        spec = specs[name]
        body = ob.spawn_object(world.client, spec, (5, 5, 1))
        for k, ((x, y), yaw) in enumerate(POSES):
            quat = p.getQuaternionFromEuler((0, 0, yaw))
            world.set_body_pose(body, (x, y, ob.bottom_offset(spec, quat) + 1e-4), quat)
            f = cam.render(world.client, noise=True)
            depth = filter_depth(f.depth, 5)
            mask = (f.mask == body) & (depth > 0)
            pts = to_base(backproject(depth, camera, mask)[0], camera)
            out[name, k] = make_crop(f.color, depth, mask, pts, camera.fx, m.crop,
                                     m.crop_margin, m.depth_range_m)
        p.removeBody(body, physicsClientId=world.client)
    world.close()
    return out


def test_views_join_and_objects_separate(crops):
    net = load_matcher()
    names = ["soup_can", "mustard_bottle", "bowl"]
    a = net.embed([crops[n, 0] for n in names])
    b = net.embed([crops[n, 1] for n in names])
    assert a.shape == (3, 10)
    dist = np.linalg.norm(a[:, None] - b[None], axis=-1)
    print(np.round(dist, 3))
    for i in range(3):
        same = dist[i, i]
        others = np.delete(dist[i], i)
        assert same < others.min(), (names[i], dist[i])
    assert [(r, c) for r, c, _ in correspondence(a, b)] == [(0, 0), (1, 1), (2, 2)]


def test_correspondence_is_one_to_one():
    current = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0]])
    goal = np.array([[0.05, 0.0], [0.06, 0.0], [4.0, 4.0]])
    # Greedy nearest-neighbour would give goals 0 and 1 the same current object.
    pairs = correspondence(current, goal)
    assert sorted(c for _, c, _ in pairs) == [0, 1, 2]
    assert sorted(r for r, _, _ in pairs) == [0, 1, 2]
    assert correspondence(np.zeros((0, 10)), np.zeros((3, 10))) == []
