"""Time-optimal, jerk-limited joint trajectories with Ruckig, checked before they are sent.

Each segment between two waypoints is a straight line in joint space timed by Ruckig's
time-optimal, jerk-limited rest-to-rest profile of the path parameter, whose limits are the
official velocity, acceleration and jerk limits scaled by ``robot.speed_scaling`` and by each
joint's share of the motion: every joint follows the same normalised profile and the
tightest one runs at its limit. (Ruckig's own phase synchronisation of 7 DoFs did not keep
the segments straight, ~0.01 rad off the line.) A Cartesian segment that has to be straight
(approach, lift, place, push) is therefore made straight enough by IK at its end and, where
the joint-space line bends away from the Cartesian line by more than
``trajectory.cartesian_tolerance``, at intermediate poses. The sampled result is checked with
``rearrange_common.limits.check_trajectory`` (jerk included) before anything may send it: the
simulator and the real controller refuse a bad one, and a refused motion mid-task would leave
the cell in an unplanned state.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from ruckig import InputParameter, Result, Ruckig
from ruckig import Trajectory as RuckigTrajectory

from actor_node.kinematics import PandaKinematics
from rearrange_common import config
from rearrange_common.limits import check_trajectory


def _sample_profile(traj: RuckigTrajectory, times: np.ndarray) -> np.ndarray:
    """(N, 3) position, velocity and acceleration of a 1-DoF Ruckig trajectory at ``times``.

    Ruckig's profile is seven phases of constant jerk, each with its start state; this
    evaluates those cubics for every sample at once (what ``at_time`` does one call at a
    time; a Python loop over ``at_time`` was most of a trajectory's generation time).
    A profile with a braking pre-phase (not rest-to-rest) is sampled with ``at_time``."""
    prof = traj.profiles[0][0]
    if prof.brake.duration > 0.0:
        return np.array([[v[0] for v in traj.at_time(float(t))] for t in times])
    dur = np.asarray(prof.t, dtype=float)
    start = np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    k = np.clip(np.searchsorted(start, times, side="right") - 1, 0, len(dur) - 1)
    tau = times - start[k]
    j = np.asarray(prof.j, dtype=float)[k]
    a = np.asarray(prof.a, dtype=float)[:-1][k]
    v = np.asarray(prof.v, dtype=float)[:-1][k]
    p = np.asarray(prof.p, dtype=float)[:-1][k]
    return np.stack([p + tau * (v + tau * (a / 2.0 + tau * j / 6.0)),
                     v + tau * (a + tau * j / 2.0),
                     a + tau * j], axis=1)


def interpolate(T0: pin.SE3, T1: pin.SE3, s: float) -> pin.SE3:
    """Pose a fraction ``s`` along the straight line from T0 to T1, the rotation turning
    uniformly about a fixed axis (not the screw motion of SE3's exponential, whose
    translation curves when the rotation changes)."""
    rot = T0.rotation @ pin.exp3(s * pin.log3(T0.rotation.T @ T1.rotation))
    return pin.SE3(rot, (1.0 - s) * T0.translation + s * T1.translation)


class PlanningError(RuntimeError):
    """A motion could not be planned (IK, Ruckig or the limit check refused it)."""


@dataclass
class JointTrajectory:
    """A sampled 7-joint trajectory: times from 0 (s), positions, velocities, accelerations."""

    times: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    labels: list[tuple[float, str]] = field(default_factory=list)  # (start time, phase)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    @property
    def start(self) -> np.ndarray:
        return self.q[0]

    @property
    def end(self) -> np.ndarray:
        return self.q[-1]

    def __len__(self) -> int:
        return len(self.times)

    @staticmethod
    def concatenate(parts: Sequence[JointTrajectory]) -> JointTrajectory:
        """Join rest-to-rest parts end to start (the shared sample appears once)."""
        parts = [p for p in parts if p is not None]
        if not parts:
            raise ValueError("no trajectory parts to join")
        times, qs, qds, qdds, labels = [parts[0].times], [parts[0].q], [parts[0].qd], \
            [parts[0].qdd], list(parts[0].labels)
        offset = parts[0].duration
        for p in parts[1:]:
            if np.abs(p.q[0] - qs[-1][-1]).max() > 1e-9:
                raise ValueError("trajectory parts do not join: the next one starts "
                                 f"{np.abs(p.q[0] - qs[-1][-1]).max():.3g} rad away")
            times.append(p.times[1:] + offset)
            qs.append(p.q[1:])
            qds.append(p.qd[1:])
            qdds.append(p.qdd[1:])
            labels += [(t + offset, name) for t, name in p.labels]
            offset += p.duration
        return JointTrajectory(np.concatenate(times), np.concatenate(qs), np.concatenate(qds),
                               np.concatenate(qdds), labels)


class TrajectoryGenerator:
    """Ruckig rest-to-rest segments through joint or Cartesian waypoints, limit-checked.

    ``timings`` collects the wall seconds of every generation (Ruckig + sampling + check), for
    the speed figures of the evaluation.
    """

    def __init__(self, kinematics: PandaKinematics | None = None,
                 robot: config.Robot | None = None,
                 settings: config.ActorTrajectory | None = None) -> None:
        self.robot = robot or config.cell().robot
        self.cfg = settings or config.actors().trajectory
        self.kin = kinematics or PandaKinematics(self.robot)
        s = self.robot.speed_scaling
        self.vmax = np.array(self.robot.velocity) * s
        self.amax = np.array(self.robot.acceleration) * s
        self.jmax = np.array(self.robot.jerk) * s
        self._otg = Ruckig(1)
        self.timings: list[float] = []

    # ---- joint space ------------------------------------------------------------------------
    def joint_move(self, q_start, q_goal, minimum_duration: float | None = None,
                   label: str = "move") -> JointTrajectory:
        """Time-optimal rest-to-rest segment (phase-synchronised: a joint-space line)."""
        t0 = time.perf_counter()
        traj = self._segment(np.asarray(q_start, float), np.asarray(q_goal, float),
                             minimum_duration, label)
        self._check(traj)
        self.timings.append(time.perf_counter() - t0)
        return traj

    def through(self, waypoints: Sequence, minimum_durations: Sequence | None = None,
                labels: Sequence[str] | None = None) -> JointTrajectory:
        """Rest-to-rest segments through joint waypoints (the first is the start state)."""
        t0 = time.perf_counter()
        wps = [np.asarray(w, dtype=float) for w in waypoints]
        if len(wps) < 2:
            raise PlanningError("a trajectory needs a start and at least one waypoint")
        parts = []
        for i in range(1, len(wps)):
            md = None if minimum_durations is None else minimum_durations[i - 1]
            name = "move" if labels is None else labels[i - 1]
            parts.append(self._segment(wps[i - 1], wps[i], md, name))
        traj = JointTrajectory.concatenate(parts)
        self._check(traj)
        self.timings.append(time.perf_counter() - t0)
        return traj

    def _segment(self, q0: np.ndarray, q1: np.ndarray, minimum_duration: float | None,
                 label: str) -> JointTrajectory:
        for name, q in (("start", q0), ("goal", q1)):
            if q.shape != (7,) or not np.all(np.isfinite(q)):
                raise PlanningError(f"{label}: {name} {q!r} is not 7 finite joint positions")
            if not self.kin.within_limits(q):
                raise PlanningError(f"{label}: {name} {np.round(q, 4).tolist()} is outside "
                                    "the official position limits")
        dt = self.cfg.sample_period_s
        if np.abs(q1 - q0).max() < 1e-9:  # no joint moves: hold, for the minimum duration
            times = np.arange(0.0, max(dt, minimum_duration or 0.0) + dt / 2, dt)  # >= 2
            z = np.zeros((len(times), 7))
            return JointTrajectory(times, np.tile(q0, (len(times), 1)), z, z.copy(),
                                   [(0.0, label)])
        # A straight joint-space line, time-optimal under every joint's limits: Ruckig on
        # the path parameter s in [0, 1], whose limits are the tightest joint's, scaled by
        # that joint's share of the motion (q = q0 + s * dq, so dq_i * s' <= vmax_i, ...).
        dq = q1 - q0
        moving = np.abs(dq) > 1e-12
        span = np.abs(dq[moving])
        inp = InputParameter(1)
        inp.current_position = [0.0]
        inp.target_position = [1.0]
        inp.max_velocity = [float(np.min(self.vmax[moving] / span))]
        inp.max_acceleration = [float(np.min(self.amax[moving] / span))]
        inp.max_jerk = [float(np.min(self.jmax[moving] / span))]
        if minimum_duration:
            inp.minimum_duration = float(minimum_duration)
        out = RuckigTrajectory(1)
        result = self._otg.calculate(inp, out)
        if result not in (Result.Working, Result.Finished):
            raise PlanningError(f"{label}: Ruckig failed ({result})")
        duration = out.duration
        n = max(2, int(np.ceil(duration / dt - 1e-9)) + 1)
        times = np.minimum(np.arange(n) * dt, duration)
        times[-1] = duration
        if n > 2 and times[-1] - times[-2] < 1e-6:
            times = np.delete(times, -2)
        path = _sample_profile(out, times)  # s, s', s''
        q = q0 + path[:, :1] * dq
        qd = path[:, 1:2] * dq
        qdd = path[:, 2:3] * dq
        qd[0] = qdd[0] = qd[-1] = qdd[-1] = 0.0
        q[-1] = q1
        return JointTrajectory(times, q, qd, qdd, [(0.0, label)])

    def _check(self, traj: JointTrajectory) -> None:
        problems = check_trajectory(traj.times, traj.q, traj.qd, traj.qdd, robot=self.robot,
                                    jerk=True)
        if problems:
            raise PlanningError("trajectory outside the limits: " + "; ".join(problems[:3]))

    def check(self, traj: JointTrajectory) -> list[str]:
        """Every limit violation of ``traj`` (position, velocity, acceleration, jerk)."""
        return check_trajectory(traj.times, traj.q, traj.qd, traj.qdd, robot=self.robot,
                                jerk=True)

    # ---- Cartesian segments -----------------------------------------------------------------
    def line_waypoints(self, q_start, target: pin.SE3, rng: np.random.Generator | None = None,
                       ) -> list[np.ndarray]:
        """Joint waypoints after ``q_start`` whose joint-space lines keep the grasp frame
        within ``cartesian_tolerance`` of the straight line to ``target``.

        Raises PlanningError when an IK fails (the message says which pose).
        """
        q_start = np.asarray(q_start, dtype=float)
        start = self.kin.fk(q_start)
        goal = self._ik(target, q_start, rng, "line end")
        return self._refine(q_start, goal, start, target, rng, self.cfg.max_subdivisions)

    def _refine(self, q0: np.ndarray, q1: np.ndarray, T0: pin.SE3, T1: pin.SE3,
                rng: np.random.Generator | None, depth: int) -> list[np.ndarray]:
        if depth <= 0 or self._deviation(q0, q1, T0, T1) <= self.cfg.cartesian_tolerance:
            return [q1]
        mid = interpolate(T0, T1, 0.5)
        qm = self._ik(mid, q0, rng, "line midpoint")
        return (self._refine(q0, qm, T0, mid, rng, depth - 1)
                + self._refine(qm, q1, mid, T1, rng, depth - 1))

    def _deviation(self, q0: np.ndarray, q1: np.ndarray, T0: pin.SE3, T1: pin.SE3,
                   samples: int = 6) -> float:
        """Largest distance of the joint-line's grasp frame from the Cartesian segment."""
        a, b = T0.translation, T1.translation
        ab = b - a
        length2 = float(ab @ ab)
        worst = 0.0
        for s in np.linspace(0.0, 1.0, samples + 2)[1:-1]:
            p = self.kin.fk(q0 + s * (q1 - q0)).translation
            u = 0.0 if length2 < 1e-12 else float(np.clip((p - a) @ ab / length2, 0.0, 1.0))
            worst = max(worst, float(np.linalg.norm(p - (a + u * ab))))
        return worst

    def _ik(self, target: pin.SE3, seed: np.ndarray, rng, what: str) -> np.ndarray:
        res = self.kin.ik(target, seed=seed, rng=rng)
        if not res.success:
            raise PlanningError(f"{what} at {np.round(target.translation, 3).tolist()}: "
                                f"{res.message}")
        return res.q
