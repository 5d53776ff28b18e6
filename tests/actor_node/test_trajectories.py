"""Every generated trajectory respects the official position, velocity, acceleration and
jerk limits, sample by sample, and a too fast one is caught."""

from __future__ import annotations

import numpy as np
import pytest

from actor_node.kinematics import PandaKinematics, pose, top_down_rotation
from actor_node.trajectories import PlanningError, TrajectoryGenerator
from rearrange_common import config
from rearrange_common.limits import check_trajectory

ROBOT = config.cell().robot


@pytest.fixture(scope="module")
def gen() -> TrajectoryGenerator:
    return TrajectoryGenerator(PandaKinematics())


def _assert_within_limits(traj) -> None:
    """Independent sample-by-sample check (with finite-difference jerk) plus the shared one."""
    lo, hi = np.array(ROBOT.position_lower), np.array(ROBOT.position_upper)
    tol = 1e-6
    assert np.all(traj.q >= lo - tol) and np.all(traj.q <= hi + tol)
    assert np.all(np.abs(traj.qd) <= np.array(ROBOT.velocity) * (1 + tol))
    assert np.all(np.abs(traj.qdd) <= np.array(ROBOT.acceleration) * (1 + tol))
    jerk = np.diff(traj.qdd, axis=0) / np.diff(traj.times)[:, None]
    assert np.all(np.abs(jerk) <= np.array(ROBOT.jerk) * (1 + tol))
    assert check_trajectory(traj.times, traj.q, traj.qd, traj.qdd, robot=ROBOT, jerk=True) == []
    assert np.allclose(traj.qd[[0, -1]], 0.0) and np.allclose(traj.qdd[[0, -1]], 0.0)


def test_random_joint_moves_respect_every_limit(gen):
    rng = np.random.default_rng(0)
    lo, hi = np.array(ROBOT.position_lower), np.array(ROBOT.position_upper)
    gen.timings.clear()
    for _ in range(40):
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        traj = gen.joint_move(a, b)
        _assert_within_limits(traj)
        assert np.allclose(traj.q[0], a) and np.allclose(traj.q[-1], b)
    assert np.median(gen.timings) <= 2e-3 * 3  # generous here: CI machines are shared


def test_waypoints_and_cartesian_lines_respect_every_limit(gen):
    rng = np.random.default_rng(1)
    q0 = np.array(ROBOT.home)
    start = gen.kin.fk(q0)
    target = pose(start.translation + [0.1, -0.1, -0.25], top_down_rotation(0.3))
    wps = gen.line_waypoints(q0, target, rng)
    traj = gen.through([q0, *wps, q0], minimum_durations=[None] * len(wps) + [3.0])
    _assert_within_limits(traj)
    # The grasp frame stays near the straight line on the way out.
    a, b = start.translation, target.translation
    out = traj.q[: int(np.searchsorted(traj.times, traj.labels[len(wps)][0]))]
    for q in out[:: max(1, len(out) // 25)]:
        p = gen.kin.fk(q).translation
        u = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        assert np.linalg.norm(p - (a + u * (b - a))) <= gen.cfg.cartesian_tolerance + 1e-3


def test_limits_are_scaled_by_speed_scaling(gen):
    lo = np.array(ROBOT.position_lower) + 0.1
    hi = np.array(ROBOT.position_upper) - 0.1
    traj = gen.joint_move(lo, hi)
    assert np.abs(traj.qd).max(axis=0).max() <= max(ROBOT.velocity) * ROBOT.speed_scaling + 1e-9


def test_a_too_fast_trajectory_is_caught(gen):
    traj = gen.joint_move(np.array(ROBOT.home), np.array(ROBOT.home) + 0.5)
    fast = traj.times / 3.0  # the same path in a third of the time
    assert check_trajectory(fast, traj.q, traj.qd * 3, traj.qdd * 9, robot=ROBOT, jerk=True)


def test_out_of_limit_waypoints_are_refused(gen):
    bad = np.array(ROBOT.home)
    bad[3] = 0.5  # joint 4 must stay below -0.0698
    with pytest.raises(PlanningError, match="outside the official position limits"):
        gen.joint_move(np.array(ROBOT.home), bad)


def test_a_waypoint_repeated_with_a_minimum_duration_is_a_hold(gen):
    # A carry whose turn needs no joint motion still has its minimum duration (from the
    # carry caps): that was an empty reduction, and a crashed benchmark episode.
    q = np.asarray(ROBOT.home, dtype=float)
    q2 = q + 0.1
    traj = gen.through([q, q, q2], [0.5, None], ["hold", "move"])
    assert np.allclose(traj.q[0], q) and np.allclose(traj.q[-1], q2)
    held = traj.times <= 0.5 - 1e-9
    assert held.sum() >= 2 and np.allclose(traj.q[held], q) and np.allclose(traj.qd[held], 0.0)
    assert not check_trajectory(traj.times, traj.q, traj.qd, traj.qdd,
                                robot=ROBOT, jerk=True)
