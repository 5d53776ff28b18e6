"""A carried object is held by friction alone: the transfer's speed and turn caps stretch the
move (a full-speed carry slid a mustard bottle 2.4 cm in the fingers), and the pick-place plan
asks for them on its transfer."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from actor_node.motion import Motion, segment_duration
from rearrange_common import config


class RecordingRobot:
    """Takes any trajectory at once and keeps it (a test double of the Robot protocol)."""

    def __init__(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=float)
        self.times = None

    def joint_positions(self) -> np.ndarray:
        return self.q

    def execute(self, times, q, qd, qdd):
        self.times, self.q = np.asarray(times), np.asarray(q)[-1]
        return True, "executed"


def test_segment_duration_is_set_by_the_slower_of_the_two_caps():
    a = pin.SE3(np.eye(3), np.zeros(3))
    b = pin.SE3(pin.exp3(np.array([0.0, 0.0, 1.0])), np.array([0.3, 0.0, 0.0]))
    assert np.isclose(segment_duration(a, b, 0.15, None), 2.0)
    assert np.isclose(segment_duration(a, b, None, 0.25), 4.0)
    assert np.isclose(segment_duration(a, b, 0.15, 0.25), 4.0)
    assert segment_duration(a, b, None, None) == 0.0


def test_a_capped_carry_is_no_faster_than_its_caps():
    m = Motion()
    q0 = np.asarray(config.sim().arm.park, dtype=float)
    q1 = q0 + np.array([0.6, 0.1, 0.0, -0.1, 0.0, 0.1, 1.2])
    fast, slow = RecordingRobot(q0), RecordingRobot(q0)
    assert m.move(fast, [q1], None, "carry")[0]
    speed, rate = 0.15, 0.5
    assert m.move(slow, [q1], speed, "carry", turn_rate=rate)[0]
    a, b = m.kin.fk(q0), m.kin.fk(q1)
    least = max(np.linalg.norm(b.translation - a.translation) / speed,
                np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)) / rate)
    assert slow.times[-1] >= least - 1e-6
    assert fast.times[-1] < least  # the case is real: uncapped it would go faster
    assert np.allclose(slow.q, q1, atol=1e-6)


def test_the_pick_place_transfer_asks_for_the_carry_caps():
    from actor_node import pointcloud as pc
    from actor_node.collision import ConstraintScene
    from actor_node.pick_place import PickPlace

    rng = np.random.default_rng(0)
    side = np.linspace(-0.02, 0.02, 9)
    xx, yy, zz = np.meshgrid(side, side, np.linspace(0.0, 0.04, 9))
    cube = np.stack([xx.ravel() + 0.5, yy.ravel(), zz.ravel() + 0.0], axis=1)
    shell = cube[(np.abs(cube[:, 0] - 0.5) > 0.019) | (np.abs(cube[:, 1]) > 0.019)
                 | (cube[:, 2] > 0.039)]
    scene = ConstraintScene.from_points(np.zeros((0, 3)))
    pick = PickPlace()
    target = pc.estimate(shell + [0.0, 0.15, 0.0], bottom=0.0).centre
    plan = pick.plan(shell, target, scene, np.asarray(config.sim().arm.park), rng, "random")
    transfer = [s for s in plan.steps if s.kind == "move" and s.phase == "transfer"]
    assert transfer and all(s.speed == pick.cfg.carry_speed
                            and s.turn_rate == pick.cfg.carry_turn_rate for s in transfer)
