"""Shared rendered scenes for the perception tests: rendered once per session (TinyRenderer,
D415 noise on), because a frame costs a quarter of a second."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p
import pytest

from perception_node.frames import CameraModel
from sim_bridge.camera import Frame, SimCamera
from sim_bridge.sampler import sample_task
from sim_bridge.tasks import Task, load_task
from sim_bridge.world import SimWorld


@dataclass
class Rendered:
    world: SimWorld
    sim_camera: SimCamera
    camera: CameraModel
    task: Task
    bodies: dict[str, int]
    empty: list[np.ndarray]  # empty-scene depth captures
    frame: Frame


@pytest.fixture(scope="session")
def bins_scene():
    """A 5-object test task in the bins scene: empty captures and the start frame."""
    world = SimWorld(renderer="tiny")
    world.park()
    cam = SimCamera(renderer="tiny", seed=3)
    task = sample_task("bins", 5, "test", seed=11)
    loaded = load_task(world, task, "start")
    poses = {b: p.getBasePositionAndOrientation(b, physicsClientId=world.client)
             for b in loaded.values()}
    for k, b in enumerate(loaded.values()):
        world.set_body_pose(b, (30.0 + 2 * k, 30.0, 3.0))
    empty = [cam.render(world.client, noise=True).depth for _ in range(3)]
    for b, (pos, quat) in poses.items():
        world.set_body_pose(b, pos, quat)
    frame = cam.render(world.client, noise=True)
    yield Rendered(world, cam, CameraModel.from_camera_info(cam.camera_info()), task,
                   dict(loaded), empty, frame)
    world.close()
