"""The robot interface the actors drive, and its in-process implementation on SimWorld.

The executors (pick-place, push) only ever talk to a ``Robot``: joint positions in, a
sampled trajectory or a gripper command out, with franka's semantics (a Grasp succeeds when
the fingers stop within epsilon of the expected width). ``SimRobot`` runs it in the same
process on ``sim_bridge.world.SimWorld`` (benchmark, evaluation, data generation); the ROS
actor node implements the same protocol over the FollowJointTrajectory / Grasp / Move
actions, so the executors are the same code on the real cell.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

Observe = Callable[[], np.ndarray]
"""Closed-loop observation of the target object: its points (N, 3) in the base frame, e.g.
the back-projected depth of its mask in a fresh camera image (empty when not seen)."""


@runtime_checkable
class Robot(Protocol):
    """What an executor needs from the arm and the gripper (franka semantics)."""

    def joint_positions(self) -> np.ndarray:
        """The seven arm joint positions now, rad."""

    def gripper_width(self) -> float:
        """Opening between the fingers now, m."""

    def execute(self, times: np.ndarray, q: np.ndarray, qd: np.ndarray,
                qdd: np.ndarray) -> tuple[bool, str]:
        """Run a sampled joint trajectory to its end; (success, message)."""

    def gripper_move(self, width: float, speed: float) -> tuple[bool, float]:
        """franka Move: (success, final width)."""

    def gripper_grasp(self, width: float, speed: float, force: float, epsilon_inner: float,
                      epsilon_outer: float) -> tuple[bool, float]:
        """franka Grasp: (success = stopped within the epsilons, final width)."""


class SimRobot:
    """``Robot`` on a SimWorld, in-process.

    ``monitor`` (optional) is called at every physics step of a trajectory and after every
    gripper command, so the evaluation can record contacts between the robot and the
    constraint bodies during commanded motion. ``sim_seconds`` adds up the simulated time
    spent executing.
    """

    def __init__(self, world, monitor: Callable[[], None] | None = None) -> None:
        self.world = world
        self.monitor = monitor
        self.sim_seconds = 0.0

    def joint_positions(self) -> np.ndarray:
        return self.world.arm_positions()

    def gripper_width(self) -> float:
        return self.world.gripper_width()

    def execute(self, times, q, qd, qdd) -> tuple[bool, str]:
        t0 = self.world.sim_time
        if self.monitor is None:
            result = self.world.execute_trajectory(times, q, qd, qdd)
        else:
            result = self.world.execute_trajectory(
                times, q, qd, qdd, feedback=lambda *_: self.monitor(),
                feedback_period=self.world.dt)
        self.sim_seconds += self.world.sim_time - t0
        return result.success, result.message

    def gripper_move(self, width: float, speed: float) -> tuple[bool, float]:
        t0 = self.world.sim_time
        result = self.world.gripper_move(width, speed)
        self.sim_seconds += self.world.sim_time - t0
        if self.monitor:
            self.monitor()
        return result.success, result.width

    def gripper_grasp(self, width: float, speed: float, force: float, epsilon_inner: float,
                      epsilon_outer: float) -> tuple[bool, float]:
        t0 = self.world.sim_time
        result = self.world.gripper_grasp(width, speed, force, epsilon_inner, epsilon_outer)
        self.sim_seconds += self.world.sim_time - t0
        if self.monitor:
            self.monitor()
        return result.success, result.width
