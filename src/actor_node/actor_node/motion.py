"""Shared motion machinery of the actors: IK, straight Cartesian lines, collision-checked
joint paths, and executing a planned sequence of steps on a ``Robot``.

A plan is a list of ``Step``s (joint waypoints to move through, a gripper command, a check of
the gripper width) made and collision-checked before anything moves. At execution every
motion step is turned into a Ruckig trajectory from the robot's *actual* joint state (the
simulator or the real arm ends each motion within its goal tolerance, not exactly on the
plan), limit-checked, and sent; the first failure stops the sequence and is reported with
the phase it happened in.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from actor_node.collision import ConstraintScene
from actor_node.kinematics import PandaKinematics, default_kinematics
from actor_node.robot import Robot
from actor_node.robot_collision import RobotCollisionModel
from actor_node.trajectories import PlanningError, TrajectoryGenerator
from rearrange_common import config

Progress = Callable[[str, float], None]
"""Feedback for the action server: (phase, progress 0..1)."""


@dataclass
class Step:
    """One step of a plan. kind: move | gripper_move | grasp | check_held."""

    kind: str
    phase: str
    waypoints: list[np.ndarray] = field(default_factory=list)
    speed: float | None = None  # Cartesian m/s cap over the step (None: time-optimal)
    turn_rate: float | None = None  # rad/s cap on the grasp frame's rotation (None: none)
    width: float = 0.0
    epsilon_inner: float = 0.0
    epsilon_outer: float = 0.0
    guarded: bool = False  # a move that may stop early on contact (setting an object down)


@dataclass
class StepsResult:
    success: bool
    message: str
    phase: str
    wall_seconds: float
    held_width: float | None = None


def segment_duration(a: pin.SE3, b: pin.SE3, speed: float | None,
                     turn_rate: float | None) -> float:
    """The least time from grasp frame ``a`` to ``b`` at ``speed`` (m/s) and ``turn_rate``
    (rad/s), either None for no cap."""
    t = 0.0
    if speed:
        t = float(np.linalg.norm(b.translation - a.translation)) / speed
    if turn_rate:
        angle = float(np.linalg.norm(pin.log3(a.rotation.T @ b.rotation)))
        t = max(t, angle / turn_rate)
    return t


def translate(T: np.ndarray, offset: Sequence[float]) -> np.ndarray:
    """A 4x4 pose moved by a base-frame offset."""
    out = np.array(T, dtype=float)
    out[:3, 3] += np.asarray(offset, dtype=float)
    return out


def se3(T: np.ndarray) -> pin.SE3:
    return pin.SE3(np.asarray(T)[:3, :3].copy(), np.asarray(T)[:3, 3].copy())


class Motion:
    """IK + Ruckig + FCL for the actors, sharing one kinematic model."""

    def __init__(self, kinematics: PandaKinematics | None = None,
                 actors: config.ActorsConfig | None = None) -> None:
        self.cfg = actors or config.actors()
        self.kin = kinematics or default_kinematics()
        self.traj = TrajectoryGenerator(self.kin, settings=self.cfg.trajectory)
        self.collision = RobotCollisionModel(self.kin, self.cfg.collision, self.cfg.grasp)
        self.gripper = config.cell().gripper

    # ---- planning ---------------------------------------------------------------------------
    def ik(self, T: np.ndarray, seed, rng: np.random.Generator, what: str) -> np.ndarray:
        """Joint positions for a 4x4 grasp-frame pose, or PlanningError naming ``what``."""
        res = self.kin.ik(se3(T), seed=seed, rng=rng)
        if not res.success:
            raise PlanningError(f"{what}: {res.message}")
        return res.q

    def line(self, q0: np.ndarray, T1: np.ndarray, rng: np.random.Generator,
             what: str) -> list[np.ndarray]:
        """Waypoints of a straight grasp-frame line from ``q0`` to the pose ``T1``."""
        try:
            return self.traj.line_waypoints(q0, se3(T1), rng)
        except PlanningError as err:
            raise PlanningError(f"{what}: {err}") from None

    def clear(self, scene: ConstraintScene, qs: Sequence[np.ndarray], width: float,
              what: str) -> None:
        """PlanningError if the joint path through ``qs`` hits a constraint."""
        hit = self.collision.path_collision(scene, qs, width)
        if hit:
            raise PlanningError(f"{what}: collision, {hit}")

    def pose(self, q) -> np.ndarray:
        return self.kin.fk(q).homogeneous

    # ---- execution --------------------------------------------------------------------------
    def execute(self, robot: Robot, steps: Sequence[Step], progress: Progress | None = None,
                should_cancel: Callable[[], bool] | None = None) -> StepsResult:
        """Run the steps in order; stop at the first failure (or a cancel)."""
        t0 = time.perf_counter()
        held = None
        for k, step in enumerate(steps):
            if should_cancel is not None and should_cancel():
                return StepsResult(False, f"canceled before {step.phase}", step.phase,
                                   time.perf_counter() - t0, held)
            if progress is not None:
                progress(step.phase, k / max(1, len(steps)))
            ok, msg, width = self._run_step(robot, step)
            if width is not None:
                held = width
            if not ok:
                return StepsResult(False, f"{step.phase}: {msg}", step.phase,
                                   time.perf_counter() - t0, held)
        if progress is not None:
            progress("done", 1.0)
        return StepsResult(True, "done", "done", time.perf_counter() - t0, held)

    def _run_step(self, robot: Robot, step: Step) -> tuple[bool, str, float | None]:
        g = self.gripper
        if step.kind == "move":
            ok, msg = self.move(robot, step.waypoints, step.speed, step.phase, step.turn_rate)
            if not ok and step.guarded and "refused" not in msg:
                # Blocked on the way down: the object already stands on its support.
                return True, f"stopped on contact ({msg})", None
            return ok, msg, None
        if step.kind == "gripper_move":
            ok, width = robot.gripper_move(float(np.clip(step.width, 0.0, g.max_width)),
                                           g.speed)
            return ok, f"gripper stopped at {width * 1000:.1f} mm", None
        if step.kind == "grasp":
            ok, width = robot.gripper_grasp(step.width, g.speed, g.grasp_force,
                                            step.epsilon_inner, step.epsilon_outer)
            if ok:
                return True, "grasped", width
            return False, (f"grasp failed: the fingers closed to {width * 1000:.1f} mm, "
                           f"expected {step.width * 1000:.1f} mm"), width
        if step.kind == "check_held":
            width = robot.gripper_width()
            if width > step.width:
                return True, "held", width
            return False, (f"object lost: the fingers closed to {width * 1000:.1f} mm "
                           f"(at most {step.width * 1000:.1f} mm means nothing is held)"), width
        raise ValueError(f"unknown step kind {step.kind!r}")

    def move(self, robot: Robot, waypoints: Sequence[np.ndarray], speed: float | None,
             label: str, turn_rate: float | None = None) -> tuple[bool, str]:
        """Ruckig through ``waypoints`` from the actual joint state; limit-checked, sent.
        ``speed`` (m/s) and ``turn_rate`` (rad/s) cap the grasp frame's mean translation and
        rotation over each segment by stretching its duration."""
        q_now = np.asarray(robot.joint_positions(), dtype=float)
        wps = [q_now] + [np.asarray(w, dtype=float) for w in waypoints]
        durations = None
        if speed or turn_rate:
            poses = [self.kin.fk(q) for q in wps]
            durations = [segment_duration(a, b, speed, turn_rate)
                         for a, b in zip(poses[:-1], poses[1:], strict=True)]
        try:
            traj = self.traj.through(wps, durations, [label] * (len(wps) - 1))
        except PlanningError as err:
            return False, str(err)
        problems = self.traj.check(traj)
        if problems:  # the generator checks too: this is the last gate before sending
            return False, "refused to send: " + "; ".join(problems[:3])
        return robot.execute(traj.times, traj.q, traj.qd, traj.qdd)
