"""Panda kinematics with Pinocchio: forward kinematics of the grasp frame and damped-least-
squares inverse kinematics.

The model is pybullet_data's ``franka_panda/panda.urdf`` (the one the simulator runs), with
the finger joints locked and the arm's position limits clamped to the official ones of
``config.cell().robot``: the URDF pads them, and an IK solution the real controller would
reject is worse than none. IK seeds from the current joint state first so consecutive
waypoints stay on one branch, then from home and from seeded random configurations, and
refuses a pose it cannot reach with a message saying why (out of reach, or the best error).
"""

from __future__ import annotations

import functools
import math
import os
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pybullet_data
from scipy.linalg.lapack import dposv

from rearrange_common import config

PANDA_URDF = "franka_panda/panda.urdf"
SHOULDER_HEIGHT = 0.333
"""Height of joint 2 (the shoulder) above panda_link0: reach is measured from there."""


@dataclass(frozen=True)
class IKResult:
    """Outcome of one IK query: ``q`` is the best configuration found even on failure."""

    success: bool
    q: np.ndarray
    position_error: float  # m
    orientation_error: float  # rad
    iterations: int
    seconds: float
    message: str


def pose(position, rotation) -> pin.SE3:
    """An SE3 from a position (3,) and a 3x3 rotation matrix."""
    return pin.SE3(np.asarray(rotation, dtype=float), np.asarray(position, dtype=float))


class PandaKinematics:
    """FK/IK of the Panda arm (7 joints) for one frame, ``kinematics.grasp_frame`` by default."""

    def __init__(self, robot: config.Robot | None = None,
                 settings: config.ActorKinematics | None = None,
                 urdf: str | None = None) -> None:
        self.robot = robot or config.cell().robot
        self.cfg = settings or config.actors().kinematics
        path = urdf or os.path.join(pybullet_data.getDataPath(), PANDA_URDF)
        full = pin.buildModelFromUrdf(path)
        names = list(self.robot.joint_names)
        locked = [full.getJointId(n) for n in self.robot.finger_joint_names]
        self.model = pin.buildReducedModel(full, locked, pin.neutral(full))
        if [self.model.names[i] for i in range(1, self.model.njoints)] != names:
            raise RuntimeError(f"{path}: reduced model joints {list(self.model.names)[1:]} "
                               f"differ from config robot.joint_names {names}")
        self.lower = np.array(self.robot.position_lower, dtype=float)
        self.upper = np.array(self.robot.position_upper, dtype=float)
        self.model.lowerPositionLimit = self.lower.copy()
        self.model.upperPositionLimit = self.upper.copy()
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(self.cfg.grasp_frame)
        if self.frame_id >= self.model.nframes:
            raise RuntimeError(f"{path}: no frame {self.cfg.grasp_frame!r}")
        self.home = np.array(self.robot.home, dtype=float)
        margin = self.cfg.joint_margin_rad
        self._lo, self._hi = self.lower + margin, self.upper - margin
        self.timings: list[float] = []  # wall seconds of every ik() call (speed figures)

    # ---- forward kinematics -----------------------------------------------------------------
    def fk(self, q, frame: str | int | None = None) -> pin.SE3:
        """Pose of the grasp frame (or ``frame``) in panda_link0 at joint positions ``q``."""
        fid = self._frame(frame)
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, self.data, fid).copy()

    def fk_many(self, qs, frame: str | int | None = None) -> np.ndarray:
        """(N, 4, 4) homogeneous poses of one frame along a path of configurations."""
        fid = self._frame(frame)
        out = np.empty((len(qs), 4, 4))
        for i, q in enumerate(qs):
            pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
            out[i] = pin.updateFramePlacement(self.model, self.data, fid).homogeneous
        return out

    def frame_placements(self, q) -> list[pin.SE3]:
        """Placements of every model frame at ``q`` (for the collision model)."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf

    def _frame(self, frame: str | int | None) -> int:
        if frame is None:
            return self.frame_id
        return frame if isinstance(frame, int) else self.model.getFrameId(frame)

    # ---- inverse kinematics -----------------------------------------------------------------
    def within_limits(self, q) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.lower) and np.all(q <= self.upper))

    def reachable(self, position) -> str | None:
        """Why a grasp-frame position is obviously out of reach, or None."""
        pos = np.asarray(position, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            return f"target position {position!r} is not 3 finite numbers"
        dist = float(np.linalg.norm(pos - [0.0, 0.0, SHOULDER_HEIGHT]))
        if dist > self.cfg.reach_m:
            return (f"target {np.round(pos, 3).tolist()} is {dist:.3f} m from the shoulder, "
                    f"beyond the reach of {self.cfg.reach_m} m")
        return None

    def ik(self, target: pin.SE3, seed=None, rng: np.random.Generator | None = None,
           restarts: int | None = None) -> IKResult:
        """See ``_ik``; records the wall time in ``timings``."""
        result = self._ik(target, seed, rng, restarts)
        self.timings.append(result.seconds)
        return result

    def _ik(self, target: pin.SE3, seed, rng: np.random.Generator | None,
            restarts: int | None) -> IKResult:
        """Joint positions putting the grasp frame at ``target``, seeded from ``seed``.

        Damped least squares on the frame's local 6-D error (log map), with each iterate
        clamped into the official limits less ``joint_margin_rad`` (so the solver slides
        along a limit instead of leaving it). Restarts: the seed, home, then random
        configurations drawn from ``rng`` (seeded: deterministic).
        """
        start = time.perf_counter()
        why = self.reachable(target.translation)
        if why:
            return IKResult(False, np.asarray(seed if seed is not None else self.home, float),
                            math.inf, math.inf, 0, time.perf_counter() - start,
                            f"unreachable: {why}")
        rng = rng if rng is not None else np.random.default_rng(0)
        seeds = [np.clip(np.asarray(seed, dtype=float), self._lo, self._hi)] \
            if seed is not None else []
        seeds.append(self.home.copy())
        best: tuple[float, np.ndarray, float, float] | None = None
        total = 0
        for k in range(restarts or self.cfg.restarts):
            q0 = seeds[k] if k < len(seeds) else rng.uniform(self._lo, self._hi)
            q, pos_err, rot_err, its = self._solve(target, q0)
            total += its
            score = pos_err + 0.1 * rot_err
            if best is None or score < best[0]:
                best = (score, q, pos_err, rot_err)
            if self._converged(pos_err, rot_err):
                return IKResult(True, q, pos_err, rot_err, total, time.perf_counter() - start,
                                "solved")
        _, q, pos_err, rot_err = best
        return IKResult(False, q, pos_err, rot_err, total, time.perf_counter() - start,
                        f"unreachable: no IK solution within the limits (best error "
                        f"{pos_err * 1000:.1f} mm, {math.degrees(rot_err):.1f} deg)")

    def _converged(self, pos_err: float, rot_err: float) -> bool:
        return (pos_err <= self.cfg.position_tolerance
                and rot_err <= math.radians(self.cfg.orientation_tolerance_deg))

    def _solve(self, target: pin.SE3, q0: np.ndarray) -> tuple[np.ndarray, float, float, int]:
        """One DLS run from ``q0``: (q, position error, orientation error, iterations).

        Stops early when the error has not fallen to ``stall_ratio`` of what it was
        ``stall_window`` iterations before (the arm pressed against a limit, or a pose out
        of reach): a converging run shrinks it far faster, and a stalled one would spend all
        ``max_iterations`` of every restart (most of the cost of a refused pose)."""
        model, data, fid = self.model, self.data, self.frame_id
        lam, step, window = self.cfg.damping, self.cfg.step, self.cfg.stall_window
        lo, hi = self._lo, self._hi
        q = q0.copy()
        pos_err = rot_err = math.inf
        history: list[float] = []
        for it in range(1, self.cfg.max_iterations + 1):
            pin.forwardKinematics(model, data, q)
            current = pin.updateFramePlacement(model, data, fid)
            delta = current.actInv(target)  # target in the current frame
            err = pin.log6(delta).vector
            dp = target.translation - current.translation
            pos_err = math.sqrt(float(dp @ dp))
            rot_err = math.sqrt(float(err[3:] @ err[3:]))
            if self._converged(pos_err, rot_err):
                return q, pos_err, rot_err, it
            score = pos_err + 0.1 * rot_err
            history.append(score)
            if it > window and score > self.cfg.stall_ratio * history[-1 - window]:
                return q, pos_err, rot_err, it
            J = pin.Jlog6(delta) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            # Damping grows with the squared error (Sugihara's rule): Gauss-Newton near the
            # solution, a gradient-like step far from it.
            damp = lam + 0.5 * float(err @ err)
            q_new = q + step * (J.T @ _spd_solve(J @ J.T, damp, err))
            blocked = (q_new < lo) | (q_new > hi)
            if blocked.any():  # active set: joints at a limit drop out, the rest compensate
                J[:, blocked] = 0.0
                q_new = q + step * (J.T @ _spd_solve(J @ J.T, damp, err))
            q = np.minimum(np.maximum(q_new, lo), hi)
        return q, pos_err, rot_err, self.cfg.max_iterations

    def pose_error(self, q, target: pin.SE3) -> tuple[float, float]:
        """(position m, orientation rad) error of the grasp frame at ``q`` from ``target``."""
        current = self.fk(q)
        rot = float(np.linalg.norm(pin.log3(current.rotation.T @ target.rotation)))
        return float(np.linalg.norm(current.translation - target.translation)), rot


def _spd_solve(jjt: np.ndarray, damp: float, rhs: np.ndarray) -> np.ndarray:
    """(J J^T + damp I)^-1 rhs by LAPACK's Cholesky solver: the matrix is symmetric
    positive definite, and ``dposv`` costs a fifth of ``np.linalg.solve``'s call overhead
    on a 6x6 system (IK runs thousands of them per decision)."""
    jjt.flat[:: jjt.shape[0] + 1] += damp  # the diagonal (np.diag_indices_from: 70 us)
    _, x, info = dposv(jjt, rhs)
    if info != 0:  # cannot happen for damp > 0; fall back rather than return garbage
        return np.linalg.solve(jjt, rhs)
    return x


@functools.cache
def default_kinematics() -> PandaKinematics:
    """One shared model per process (building it parses the URDF: ~10 ms)."""
    return PandaKinematics()


def top_down_rotation(yaw: float, tilt: float = 0.0, tilt_axis: float = 0.0) -> np.ndarray:
    """Grasp-frame rotation: z (approach) down, y (the fingers' closing axis) at angle ``yaw``
    in the table plane, then tilted by ``tilt`` rad about the horizontal axis at angle
    ``tilt_axis``.

    The Panda's home orientation of panda_grasptarget is yaw = -pi/2 (x along +x).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    base = np.array([[-s, c, 0.0], [c, s, 0.0], [0.0, 0.0, -1.0]])
    if tilt == 0.0:
        return base
    axis = np.array([math.cos(tilt_axis), math.sin(tilt_axis), 0.0])
    return pin.exp3(axis * tilt) @ base
