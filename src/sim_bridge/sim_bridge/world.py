"""The simulated cell's hardware: one PyBullet world with the Franka Panda on a table plane.

This is what the sim_bridge node serves as the robot (FollowJointTrajectory, franka Grasp /
Move, joint states) and what data generation and the benchmark drive directly, so it behaves
like the real arm where the system can tell: it refuses any trajectory outside the official
limits without moving, tracks the time-parameterised reference with effort-limited motors and
reports tracking errors, and grasps with franka's width/epsilon semantics. Settings come from
``config.cell()`` and ``config.sim()``; the numbers behind them are in
shared/reference/pybullet-panda-facts.md.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p
import pybullet_data
from scipy.interpolate import CubicHermiteSpline

from rearrange_common import config
from rearrange_common.limits import check_trajectory
from sim_bridge import camera as camera_mod
from sim_bridge.objects import place_body

PANDA_URDF = "franka_panda/panda.urdf"
PLANE_URDF = "plane.urdf"
GRASP_LINK = "panda_grasptarget"

# control_msgs/FollowJointTrajectory error codes; CANCELED is ours (the node reports a
# canceled goal instead).
SUCCESSFUL = 0
INVALID_GOAL = -1
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5
CANCELED = -6


@dataclass(frozen=True)
class TrajectoryResult:
    """What FollowJointTrajectory's result carries, plus the tracking figures tests check."""

    success: bool
    error_code: int
    message: str
    final_error: float  # max |q - q_goal| over the arm joints at the end (or when refused), rad
    max_path_error: float = 0.0  # max |q - q_desired| while tracking, rad
    duration: float = 0.0  # simulated seconds spent


@dataclass(frozen=True)
class GripperResult:
    """What franka's Grasp / Move results carry (success, error text) plus the final width."""

    success: bool
    message: str
    width: float  # finger opening at the end, m


def _real(x) -> bool:
    """A finite real number (numpy scalars included, bools not)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x)


class SimWorld:
    """One PyBullet client with gravity, a floor at z = 0 and a fixed-base Panda at the origin."""

    def __init__(self, cell: config.CellConfig | None = None,
                 sim: config.SimConfig | None = None, gui: bool = False,
                 renderer: str | None = None) -> None:
        """``renderer`` (default sim.yaml render.renderer) must match the SimCamera's: "egl"
        loads its plugin here, before any body exists."""
        self.cell = cell or config.cell()
        self.sim = sim or config.sim()
        self.dt = self.sim.physics.time_step
        self.renderer = renderer or self.sim.render.renderer
        if gui and self.renderer != "tiny":
            raise ValueError("GUI mode renders camera images with renderer 'tiny' only")
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        self._steps = 0
        c = self.client
        if self.renderer == "egl":
            try:
                camera_mod.load_egl(c)
            except RuntimeError:
                p.disconnect(c)
                raise
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        p.setGravity(0.0, 0.0, self.sim.physics.gravity, physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=self.dt,
                                    numSolverIterations=self.sim.physics.solver_iterations,
                                    physicsClientId=c)
        fr = self.sim.friction
        self.plane = p.loadURDF(PLANE_URDF, [0.0, 0.0, self.cell.workspace.table_height],
                                physicsClientId=c)
        p.changeDynamics(self.plane, -1, lateralFriction=fr.floor_lateral,
                         spinningFriction=fr.spinning, rollingFriction=fr.floor_rolling,
                         physicsClientId=c)
        self.robot = p.loadURDF(PANDA_URDF, [0.0, 0.0, 0.0], useFixedBase=True,
                                flags=p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES, physicsClientId=c)
        self._index_joints()
        rb = self.cell.robot
        self.lower = np.array(rb.position_lower)
        self.upper = np.array(rb.position_upper)
        self.effort = np.array(rb.effort)
        # pybullet_data pads the limits beyond the official ones: clamp the physical stops.
        for j, lo, hi in zip(self.arm_joints, self.lower, self.upper, strict=True):
            p.changeDynamics(self.robot, j, jointLowerLimit=lo, jointUpperLimit=hi,
                             physicsClientId=c)
        for j in self.finger_joints:
            p.changeDynamics(self.robot, j, lateralFriction=fr.finger_lateral,
                             spinningFriction=fr.spinning, physicsClientId=c)
        # The URDF <mimic> is ignored: couple the fingers, or they drift when saturated.
        gear = p.createConstraint(self.robot, self.finger_joints[0], self.robot,
                                  self.finger_joints[1], p.JOINT_GEAR, [1, 0, 0], [0, 0, 0],
                                  [0, 0, 0], physicsClientId=c)
        p.changeConstraint(gear, gearRatio=-1, erp=self.sim.gripper.gear_erp,
                           maxForce=self.sim.gripper.gear_max_force, physicsClientId=c)
        self.home()

    def _index_joints(self) -> None:
        """Joint and link indices by the names in config, not by position in the URDF."""
        by_name, links = {}, {}
        for j in range(p.getNumJoints(self.robot, physicsClientId=self.client)):
            info = p.getJointInfo(self.robot, j, physicsClientId=self.client)
            by_name[info[1].decode()] = j
            links[info[12].decode()] = j
        rb = self.cell.robot
        self.joint_names = list(rb.joint_names) + list(rb.finger_joint_names)
        self.arm_joints = [by_name[n] for n in rb.joint_names]
        self.finger_joints = [by_name[n] for n in rb.finger_joint_names]
        self.grasp_link = links[GRASP_LINK]

    # ---- lifecycle ------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        """Simulated seconds since the world was made."""
        return self._steps * self.dt

    def step(self, n: int = 1) -> None:
        """Advance the physics by n fixed steps (motor targets stay as last commanded)."""
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self._steps += n

    def close(self) -> None:
        """Disconnect the client; safe to call twice."""
        if self.client >= 0 and p.isConnected(self.client):
            p.disconnect(self.client)
            camera_mod.forget_client(self.client)
        self.client = -1

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---- state ----------------------------------------------------------------------------
    def joint_state(self) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Names, positions and velocities of panda_joint1..7 and the two finger joints."""
        states = p.getJointStates(self.robot, self.arm_joints + self.finger_joints,
                                  physicsClientId=self.client)
        return (list(self.joint_names), np.array([s[0] for s in states]),
                np.array([s[1] for s in states]))

    def arm_positions(self) -> np.ndarray:
        """The seven arm joint positions, rad."""
        return self.joint_state()[1][:7]

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The official position limits the arm is clamped to (getJointInfo keeps the URDF's)."""
        return self.lower.copy(), self.upper.copy()

    def hand_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Position and quaternion (xyzw) of the grasp frame panda_grasptarget in panda_link0."""
        st = p.getLinkState(self.robot, self.grasp_link, computeForwardKinematics=True,
                            physicsClientId=self.client)
        return np.array(st[4]), np.array(st[5])

    def body_pose(self, body: int) -> tuple[np.ndarray, np.ndarray]:
        """Base pose of a body (PyBullet's base inertial frame; the link frame for primitives)."""
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return np.array(pos), np.array(quat)

    def set_body_pose(self, body: int, pos: Sequence[float],
                      quat: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> None:
        """Teleport a body and stop it."""
        place_body(self.client, body, pos, quat)

    # ---- teleports ------------------------------------------------------------------------
    def reset_arm(self, q7: Sequence[float], finger_width: float | None = None) -> None:
        """Teleport the arm (task loading), at rest, with the motors holding the new pose."""
        q = np.asarray(q7, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"reset_arm: expected 7 finite joint positions, got {q7!r}")
        if np.any(q < self.lower) or np.any(q > self.upper):
            raise ValueError(f"reset_arm: {np.round(q, 4).tolist()} outside the official limits")
        width = self.cell.gripper.max_width if finger_width is None else float(finger_width)
        if not math.isfinite(width):
            raise ValueError(f"reset_arm: finger width {finger_width!r} is not finite")
        half = min(max(width, 0.0), self.cell.gripper.max_width) / 2.0
        for j, qj in zip(self.arm_joints, q, strict=True):
            p.resetJointState(self.robot, j, qj, 0.0, physicsClientId=self.client)
        for j in self.finger_joints:
            p.resetJointState(self.robot, j, half, 0.0, physicsClientId=self.client)
        self._command_arm(q, np.zeros(7))
        self._command_fingers(half, self.cell.gripper.grasp_force)

    def home(self) -> None:
        """Teleport to config robot.home with the hand open."""
        self.reset_arm(self.cell.robot.home)

    @property
    def park_q(self) -> np.ndarray:
        """The observation pose (sim.yaml arm.park): no robot pixel over the workspace."""
        return np.array(self.sim.arm.park)

    def park(self, move: bool = False) -> TrajectoryResult | None:
        """Clear the camera's view before an observation: teleport, or with ``move`` drive."""
        if move:
            return self.move_to(self.park_q)
        self.reset_arm(self.park_q, self.gripper_width())
        return None

    # ---- motors ---------------------------------------------------------------------------
    def _command_arm(self, q: np.ndarray, qd: np.ndarray) -> None:
        """Effort-limited position targets: without forces PyBullet motors are unlimited."""
        arm = self.sim.arm
        p.setJointMotorControlArray(
            self.robot, self.arm_joints, p.POSITION_CONTROL, targetPositions=q.tolist(),
            targetVelocities=qd.tolist(), forces=self.effort.tolist(),
            positionGains=[arm.position_gain] * 7, velocityGains=[arm.velocity_gain] * 7,
            physicsClientId=self.client)

    def _command_fingers(self, half_width: float, force: float,
                         speed: float | None = None) -> None:
        """Both fingers to half the width each (the gear constraint keeps them symmetric)."""
        kw = {} if speed is None else {"maxVelocity": speed / 2.0}
        for j in self.finger_joints:
            p.setJointMotorControl2(self.robot, j, p.POSITION_CONTROL, targetPosition=half_width,
                                    force=force, physicsClientId=self.client, **kw)

    # ---- trajectories ---------------------------------------------------------------------
    def execute_trajectory(
        self, times, positions, velocities=None, accelerations=None,
        feedback: Callable[[float, np.ndarray, np.ndarray], None] | None = None,
        should_cancel: Callable[[], bool] | None = None,
        feedback_period: float | None = None,
    ) -> TrajectoryResult:
        """Track a sampled trajectory like FollowJointTrajectory; refuse it if unsafe.

        First the whole trajectory is checked against the official limits and must start at
        the current state; if not, nothing moves. Then the reference is interpolated at every
        physics step (cubic Hermite with the given velocities, else linear) and sent as
        effort-limited position targets with target velocities. A tracking error beyond the
        path tolerance (e.g. blocked by contact) or a cancel holds the arm where it is.
        """
        problems = check_trajectory(times, positions, velocities, accelerations,
                                    robot=self.cell.robot)
        arm = self.sim.arm
        if problems:
            shown = "; ".join(problems[:3])
            more = f" (+{len(problems) - 3} more)" if len(problems) > 3 else ""
            return TrajectoryResult(False, INVALID_GOAL,
                                    f"trajectory refused, outside the limits: {shown}{more}",
                                    self._distance_to_end(positions))
        t = np.asarray(times, dtype=float)
        q_ref = np.asarray(positions, dtype=float)
        q_now = self.arm_positions()
        offset = np.abs(q_ref[0] - q_now)
        if offset.max() > arm.start_tolerance_rad:
            j = int(offset.argmax())
            return TrajectoryResult(
                False, INVALID_GOAL,
                f"trajectory refused: it starts {offset[j]:.3f} rad from the current state at "
                f"{self.joint_names[j]} (tolerance {arm.start_tolerance_rad} rad)",
                float(offset.max()))
        q_des, qd_des = self._sample_reference(t, q_ref, velocities)
        every = max(1, round((feedback_period or arm.feedback_period_s) / self.dt))
        max_err = 0.0
        start = self.sim_time
        for k in range(len(q_des)):
            self._command_arm(q_des[k], qd_des[k])
            self.step()
            q = self.arm_positions()
            err = float(np.abs(q - q_des[k]).max())
            max_err = max(max_err, err)
            if feedback is not None and (k + 1) % every == 0:
                feedback((k + 1) * self.dt, q_des[k], q)
            if should_cancel is not None and should_cancel():
                self._command_arm(q, np.zeros(7))
                return TrajectoryResult(False, CANCELED, f"canceled at t = {(k + 1) * self.dt:.3f}"
                                        " s; holding", err, max_err, self.sim_time - start)
            if err > arm.path_tolerance_rad:
                self._command_arm(q, np.zeros(7))
                j = int(np.abs(q - q_des[k]).argmax())
                return TrajectoryResult(
                    False, PATH_TOLERANCE_VIOLATED,
                    f"tracking error {err:.3f} rad at {self.joint_names[j]} exceeds the path "
                    f"tolerance {arm.path_tolerance_rad} rad at t = {(k + 1) * self.dt:.3f} s; "
                    "holding", err, max_err, self.sim_time - start)
        goal = q_ref[-1]
        self._command_arm(goal, np.zeros(7))
        final = float(np.abs(self.arm_positions() - goal).max())
        for _ in range(round(arm.goal_time_s / self.dt)):
            if final <= arm.goal_tolerance_rad:
                break
            self.step()
            final = float(np.abs(self.arm_positions() - goal).max())
        if final > arm.goal_tolerance_rad:
            return TrajectoryResult(False, GOAL_TOLERANCE_VIOLATED,
                                    f"final error {final:.4f} rad exceeds the goal tolerance "
                                    f"{arm.goal_tolerance_rad} rad", final, max_err,
                                    self.sim_time - start)
        return TrajectoryResult(True, SUCCESSFUL, "trajectory executed", final, max_err,
                                self.sim_time - start)

    def _distance_to_end(self, positions) -> float:
        """max |q_now - q_last| of a refused trajectory (the arm stayed), NaN if unreadable."""
        try:
            last = np.asarray(positions, dtype=float)[-1]
            return float(np.abs(self.arm_positions() - last).max()) if last.shape == (7,) \
                else float("nan")
        except (TypeError, ValueError, IndexError):
            return float("nan")

    def _sample_reference(self, t: np.ndarray, q: np.ndarray,
                          v) -> tuple[np.ndarray, np.ndarray]:
        """The reference at every physics step until the last sample (held before the first)."""
        n = max(1, math.ceil(t[-1] / self.dt - 1e-9))
        ts = np.minimum(np.arange(1, n + 1) * self.dt, t[-1])
        if len(t) == 1:
            return np.repeat(q, n, axis=0), np.zeros((n, 7))
        inside = np.clip(ts, t[0], t[-1])
        if v is not None:
            spline = CubicHermiteSpline(t, q, np.asarray(v, dtype=float), axis=0)
            q_des, qd_des = spline(inside), spline(inside, 1)
        else:
            q_des = np.stack([np.interp(inside, t, q[:, j]) for j in range(7)], axis=1)
            seg = np.clip(np.searchsorted(t, inside, side="right") - 1, 0, len(t) - 2)
            qd_des = (q[seg + 1] - q[seg]) / (t[seg + 1] - t[seg])[:, None]
        qd_des[ts < t[0]] = 0.0
        return q_des, qd_des

    def move_to(self, q_goal: Sequence[float], scaling: float | None = None) -> TrajectoryResult:
        """Joint-space min-jerk move to ``q_goal`` within robot.speed_scaling of the limits.

        For the simulator's own moves (park, tests); the actor plans with Ruckig instead.
        """
        rb = self.cell.robot
        s = rb.speed_scaling if scaling is None else scaling
        q0 = self.arm_positions()
        d = np.abs(np.asarray(q_goal, dtype=float) - q0)
        # Peak velocity, acceleration and jerk of a min-jerk profile of amplitude d over T.
        T = max(np.max(1.875 * d / (s * np.array(rb.velocity))),
                np.max(np.sqrt(5.7735 * d / (s * np.array(rb.acceleration)))),
                np.max(np.cbrt(60.0 * d / (s * np.array(rb.jerk)))), self.dt)
        n = max(2, math.ceil(T / self.dt) + 1)
        ts = np.linspace(0.0, T, n)
        x = ts / T
        shape = 10 * x**3 - 15 * x**4 + 6 * x**5
        rate = (30 * x**2 - 60 * x**3 + 30 * x**4) / T
        dq = np.asarray(q_goal, dtype=float) - q0
        return self.execute_trajectory(ts, q0 + shape[:, None] * dq, rate[:, None] * dq)

    # ---- gripper --------------------------------------------------------------------------
    def gripper_width(self) -> float:
        """Opening between the fingers, m (the sum of the two finger joints)."""
        return float(sum(s[0] for s in p.getJointStates(self.robot, self.finger_joints,
                                                        physicsClientId=self.client)))

    def _gripper_input(self, width: float, speed: float,
                       force: float | None = None) -> str | None:
        """Why franka would refuse these gripper arguments, or None."""
        gmax = self.cell.gripper.max_width
        if not (_real(width) and 0.0 <= width <= gmax):
            return f"width {width!r} outside [0, {gmax}] m"
        if not (_real(speed) and speed > 0.0):
            return f"speed {speed!r} must be a positive number (m/s)"
        if force is not None and not (_real(force) and force > 0.0):
            return f"force {force!r} must be a positive number (N)"
        return None

    def _run_fingers(self, target_width: float, speed: float) -> float:
        """Step until the fingers reach the target or stop; return the final width."""
        g = self.sim.gripper
        budget = abs(self.gripper_width() - target_width) / speed + g.extra_time_s
        hold = max(1, round(self.sim.settle.hold_seconds / self.dt))
        still = 0
        for _ in range(max(1, round(budget / self.dt))):
            self.step()
            speeds = [abs(s[1]) for s in p.getJointStates(self.robot, self.finger_joints,
                                                          physicsClientId=self.client)]
            still = still + 1 if max(speeds) < g.stopped_speed_m_s else 0
            if still >= hold:
                break
        return self.gripper_width()

    def gripper_move(self, width: float, speed: float | None = None) -> GripperResult:
        """franka Move: drive the fingers to ``width`` at ``speed``; fails if blocked."""
        speed = self.cell.gripper.speed if speed is None else speed
        why = self._gripper_input(width, speed)
        if why:
            return GripperResult(False, f"move refused: {why}", self.gripper_width())
        self._command_fingers(width / 2.0, self.cell.gripper.grasp_force, speed)
        final = self._run_fingers(width, speed)
        tol = self.sim.gripper.move_tolerance_m
        if abs(final - width) > tol:
            return GripperResult(False, f"move stopped at {final:.4f} m, target {width:.4f} m "
                                        f"(blocked?)", final)
        return GripperResult(True, "moved", final)

    def gripper_grasp(self, width: float, speed: float | None = None, force: float | None = None,
                      epsilon_inner: float = 0.005, epsilon_outer: float = 0.005) -> GripperResult:
        """franka Grasp: close at ``speed`` squeezing with ``force``; success if the final
        width lies in [width - epsilon_inner, width + epsilon_outer]. The force is kept on."""
        gr = self.cell.gripper
        speed = gr.speed if speed is None else speed
        force = gr.grasp_force if force is None else force
        why = self._gripper_input(width, speed, force)
        if not why and not all(_real(e) and e >= 0.0 for e in (epsilon_inner, epsilon_outer)):
            why = f"epsilons ({epsilon_inner!r}, {epsilon_outer!r}) must be >= 0"
        if why:
            return GripperResult(False, f"grasp refused: {why}", self.gripper_width())
        self._command_fingers(0.0, force, speed)
        final = self._run_fingers(0.0, speed)
        if width - epsilon_inner <= final <= width + epsilon_outer:
            return GripperResult(True, f"grasped at {final:.4f} m", final)
        return GripperResult(False, f"grasp failed: width {final:.4f} m outside "
                                    f"[{width - epsilon_inner:.4f}, {width + epsilon_outer:.4f}]",
                             final)

    # ---- objects --------------------------------------------------------------------------
    def settle(self, bodies: Sequence[int], max_seconds: float | None = None,
               threshold: float | None = None) -> bool:
        """Step until every body is at rest (for settle.hold_seconds); False on time-out."""
        cfg = self.sim.settle
        max_seconds = cfg.max_seconds if max_seconds is None else max_seconds
        threshold = cfg.velocity_threshold if threshold is None else threshold
        bodies = list(bodies)
        if not bodies:
            return True
        hold = max(1, round(cfg.hold_seconds / self.dt))
        still = 0
        for _ in range(max(1, round(max_seconds / self.dt))):
            self.step()
            vels = [p.getBaseVelocity(b, physicsClientId=self.client) for b in bodies]
            at_rest = all(np.linalg.norm(lin) < threshold
                          and np.linalg.norm(ang) < cfg.angular_threshold for lin, ang in vels)
            still = still + 1 if at_rest else 0
            if still >= hold:
                return True
        return False
