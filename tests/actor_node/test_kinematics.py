"""Pinocchio IK reaches random reachable grasp-frame poses to 1 mm / 1 degree, fast, and
refuses unreachable ones with a reason."""

from __future__ import annotations

import math

import numpy as np
import pytest

from actor_node.kinematics import PandaKinematics, pose, top_down_rotation


@pytest.fixture(scope="module")
def kin() -> PandaKinematics:
    return PandaKinematics()


def test_fk_matches_the_home_pose(kin):
    T = kin.fk(kin.home)
    # panda_grasptarget at home, as PyBullet reports it for the same URDF.
    assert np.allclose(T.translation, [0.30702, 0.0, 0.48527], atol=1e-4)
    assert np.allclose(T.rotation @ [0, 0, 1], [0, 0, -1], atol=1e-3)


def test_ik_reaches_random_reachable_poses(kin):
    rng = np.random.default_rng(0)
    for _ in range(60):
        q = rng.uniform(kin.lower + 0.15, kin.upper - 0.15)
        target = kin.fk(q)
        res = kin.ik(target, seed=kin.home, rng=rng)
        assert res.success, res.message
        assert kin.within_limits(res.q)
        pos_err, rot_err = kin.pose_error(res.q, target)
        assert pos_err <= 1e-3 and math.degrees(rot_err) <= 1.0
    # Its speed is a figure of evaluate_actors (ik_ms_median), not a pass/fail check here.


def test_ik_reaches_top_down_grasps_over_the_workspace(kin):
    rng = np.random.default_rng(1)
    solved = 0
    for _ in range(40):
        p = [rng.uniform(0.3, 0.7), rng.uniform(-0.35, 0.35), rng.uniform(0.02, 0.3)]
        res = kin.ik(pose(p, top_down_rotation(rng.uniform(-math.pi / 2, math.pi / 2))),
                     seed=kin.home, rng=rng)
        solved += res.success
        if res.success:
            assert res.position_error <= 1e-3
    assert solved >= 38


@pytest.mark.parametrize("position", [[1.2, 0.0, 0.3], [0.0, 0.9, 0.9], [-0.2, 0.0, -0.8]])
def test_ik_refuses_unreachable_poses(kin, position):
    res = kin.ik(pose(position, top_down_rotation(0.0)), seed=kin.home)
    assert not res.success
    assert "unreachable" in res.message


def test_ik_refuses_a_pose_inside_the_reach_sphere_that_no_configuration_realises(kin):
    # Pointing down 1.15 m above the base: within the reach sphere around the shoulder,
    # but the wrist would have to be higher than the stretched arm reaches.
    res = kin.ik(pose([0.0, 0.0, 1.15], top_down_rotation(0.0)), seed=kin.home,
                 rng=np.random.default_rng(0))
    assert not res.success
    assert "no IK solution within the limits" in res.message
