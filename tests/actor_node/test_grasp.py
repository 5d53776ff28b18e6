"""The shipped GSP ranks a centred grasp above an edge grasp on a box, and a full pick-place
of a 4 cm cube on the table ends within tau (in-process SimWorld, rendered observation)."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from actor_node import grasping
from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene
from actor_node.gsp import GraspStabilityPredictor, model_path
from actor_node.pick_place import PickPlace
from actor_node.robot import Robot, SimRobot
from actor_node.sim_observe import SimObserver
from rearrange_common import config
from sim_bridge import objects as ob
from sim_bridge import scenes
from sim_bridge.world import SimWorld
from tests.actor_node.filter_agreement import agreement


@pytest.fixture(scope="module")
def gsp() -> GraspStabilityPredictor:
    return GraspStabilityPredictor.load()


@pytest.fixture(scope="module")
def world():
    with SimWorld() as w:
        scenes.build_scene(w.client, "tabletop")
        p.resetBasePositionAndOrientation(w.plane, (0, 0, -0.04), (0, 0, 0, 1),
                                          physicsClientId=w.client)
        yield w


def _observe(world, spec, pos, yaw):
    quat = p.getQuaternionFromEuler((0.0, 0.0, yaw))
    body = ob.spawn_object(world.client, spec, (pos[0], pos[1], ob.bottom_offset(spec) + 1e-3),
                           quat)
    world.settle([body])
    world.park()
    obs = SimObserver(world)
    return body, obs.points(obs.frame(), [body])


def test_the_weights_are_shipped_small_and_documented():
    path = model_path()
    assert path.is_file() and path.stat().st_size < 5e6
    assert path.with_suffix(".json").is_file() and path.with_suffix(".md").is_file()


def test_gsp_ranks_a_centred_grasp_above_an_edge_grasp(world, gsp):
    spec = ob.ObjectSpec("box", "box", (0.12, 0.05, 0.06), color=(0.8, 0.2, 0.2, 1.0),
                         mass=0.25)
    body, pts = _observe(world, spec, (0.5, 0.0), 0.3)
    try:
        pick = PickPlace(gsp=gsp)
        est = pc.estimate(pts, bottom=0.0)
        completed = pc.complete(est, pick.cfg.completion)
        long_axis = np.append(est.axes[:, 0], 0.0)
        closing = np.append(est.axes[:, 1], 0.0)
        g = gsp.cfg

        def candidate(offset: float) -> np.ndarray:
            origin = np.append(est.xy, est.top - 0.015) + long_axis * offset
            return grasping.frame_from(np.array([0.0, 0.0, -1.0]), closing, origin)

        centred = candidate(0.0)
        edge = candidate(est.half[0] - 0.004)
        scores = gsp.score(np.stack([
            grasping.gsp_input(T, est.points, completed, g.grid, g.extent)
            for T in (centred, edge)]))
        assert scores[0] > scores[1], scores
    finally:
        p.removeBody(body, physicsClientId=world.client)


def test_pick_place_of_a_cube_on_the_table_ends_within_tau(world, gsp):
    spec = ob.ObjectSpec("cube", "box", (0.04, 0.04, 0.04), color=(0.2, 0.6, 0.9, 1.0),
                         mass=0.1)
    body, pts = _observe(world, spec, (0.5, 0.12), 0.5)
    try:
        table = ConstraintScene.from_scene_boxes(scenes.scene_layout("tabletop").boxes)
        robot = SimRobot(world)
        assert isinstance(robot, Robot)
        target = np.array([0.45, -0.15, 0.02])
        res = PickPlace(gsp=gsp).run(robot, pts, target, table, np.random.default_rng(0))
        assert res.success, res.message
        world.settle([body], max_seconds=1.0)
        pos = world.body_pose(body)[0]
        assert np.linalg.norm(pos[:2] - target[:2]) <= config.task().success.tau_m
        assert abs(pos[2] - 0.02) < 0.005
    finally:
        p.removeBody(body, physicsClientId=world.client)


def test_pick_place_refuses_an_object_too_wide_for_the_gripper(world, gsp):
    spec = ob.ObjectSpec("wide", "box", (0.12, 0.12, 0.05), color=(0.2, 0.9, 0.2, 1.0),
                         mass=0.3)
    body, pts = _observe(world, spec, (0.5, 0.0), 0.0)
    try:
        res = PickPlace(gsp=gsp).run(SimRobot(world), pts, np.array([0.45, 0.2, 0.025]),
                                     ConstraintScene.from_scene_boxes(
                                         scenes.scene_layout("tabletop").boxes),
                                     np.random.default_rng(0))
        assert not res.success and res.phase == "planning"
        assert "refused" in res.message
        assert math.isfinite(res.planning_seconds)
    finally:
        p.removeBody(body, physicsClientId=world.client)


def test_sampling_keeps_only_candidates_whose_hand_misses_the_object(world, gsp):
    """The pre-filter (the hand's boxes swept along the approach, against the object's
    points) agrees with the FCL check the planner makes after IK, and sampling with it keeps
    only candidates that pass."""
    spec = ob.ObjectSpec("tall_box", "box", (0.16, 0.06, 0.21), color=(0.8, 0.4, 0.3, 1.0),
                         mass=0.41)
    body, pts = _observe(world, spec, (0.5, 0.05), 0.4)
    try:
        pick = PickPlace(gsp=gsp)
        est = pc.estimate(pts, bottom=0.0)
        completed = pc.complete(est, pick.cfg.completion)
        rng = np.random.default_rng(0)
        unfiltered = grasping.sample_candidates(est, completed, rng, n=60, settings=pick.cfg)
        passes = pick._hand_passes(est)
        checked, rejected, let_through, lost = agreement(pick, unfiltered, passes,
                                                         pick._obstacle(est), rng)
        assert checked >= 30 and rejected >= 5, (checked, rejected)  # the case is real
        assert let_through == 0 and lost <= 0.15 * checked, (let_through, lost, checked)
        kept = grasping.sample_candidates(est, completed, np.random.default_rng(1), n=30,
                                          settings=pick.cfg, keep=passes)
        assert len(kept) == 30 and all(passes(c.pose, c.width) for c in kept)
    finally:
        p.removeBody(body, physicsClientId=world.client)
