"""The simulated Panda behaves like the real one where the system can tell.

Limits are enforced before anything moves, trajectories are tracked, the gripper follows
franka's Grasp/Move semantics, objects come to rest, and the park pose leaves the camera's
view of the workspace free.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from rearrange_common import config
from rearrange_common.limits import check_trajectory
from sim_bridge import world as world_mod
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld

ROBOT = config.cell().robot
TOP_DOWN = (1.0, 0.0, 0.0, 0.0)  # grasp frame z down, fingers closing along base y


@pytest.fixture
def world():
    with SimWorld() as w:
        yield w


def _cube(w: SimWorld, pos, half=0.02, mass=0.1) -> int:
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[half] * 3, physicsClientId=w.client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[half] * 3, physicsClientId=w.client)
    body = p.createMultiBody(mass, col, vis, pos, physicsClientId=w.client)
    p.changeDynamics(body, -1, lateralFriction=w.sim.friction.object_lateral,
                     spinningFriction=w.sim.friction.spinning, physicsClientId=w.client)
    return body


def _ik(w: SimWorld, pos, quat=TOP_DOWN) -> np.ndarray:
    """A 7-joint solution for the grasp frame (test helper; the actor uses Pinocchio)."""
    q = p.calculateInverseKinematics(w.robot, w.grasp_link, pos, quat, maxNumIterations=200,
                                     residualThreshold=1e-5, physicsClientId=w.client)
    return np.clip(np.array(q[:7]), w.lower, w.upper)


def _ramp(q0: np.ndarray, dq: np.ndarray, duration: float, n: int = 50):
    """A min-jerk move sampled at n points: times, positions, velocities, accelerations."""
    t = np.linspace(0.0, duration, n)
    x = (t / duration)[:, None]
    q = q0 + dq * (10 * x**3 - 15 * x**4 + 6 * x**5)
    v = dq * (30 * x**2 - 60 * x**3 + 30 * x**4) / duration
    a = dq * (60 * x - 180 * x**2 + 120 * x**3) / duration**2
    return t, q, v, a


def test_joint_state_names_and_home(world):
    names, q, v = world.joint_state()
    assert names == list(ROBOT.joint_names) + list(ROBOT.finger_joint_names)
    np.testing.assert_allclose(q[:7], ROBOT.home)
    assert q[7:].sum() == pytest.approx(config.cell().gripper.max_width)
    assert np.all(v == 0)


def test_panda_is_clamped_to_the_official_limits(world):
    lower, upper = world.joint_limits()
    np.testing.assert_allclose(lower, ROBOT.position_lower)
    np.testing.assert_allclose(upper, ROBOT.position_upper)
    # Drive the motors straight at the URDF's padded limits (no trajectory check here):
    # the physical stops are the official ones.
    urdf = [p.getJointInfo(world.robot, j, physicsClientId=world.client)[8:10]
            for j in world.arm_joints]
    target = np.array(ROBOT.home)
    target[3] = urdf[3][1]  # joint 4: URDF 0.0, official -0.0698
    target[5] = urdf[5][0]  # joint 6: URDF -0.0873, official -0.0175
    p.setJointMotorControlArray(world.robot, world.arm_joints, p.POSITION_CONTROL,
                                targetPositions=target.tolist(), forces=world.effort.tolist(),
                                physicsClientId=world.client)
    world.step(960)
    q = world.arm_positions()
    assert q[3] == pytest.approx(ROBOT.position_upper[3], abs=2e-3)
    assert q[5] == pytest.approx(ROBOT.position_lower[5], abs=2e-3)


def test_check_trajectory_reports_joint_sample_value_and_limit():
    t, q, v, a = _ramp(np.array(ROBOT.home), np.full(7, 0.3), 1.0)
    assert check_trajectory(t, q, v, a, robot=ROBOT, jerk=True) == []
    v_bad = v.copy()
    v_bad[20, 1] = 3.0
    msgs = check_trajectory(t, q, v_bad, a, robot=ROBOT)
    assert msgs and "panda_joint2" in msgs[0] and "sample 20" in msgs[0] and "2.175" in msgs[0]
    assert check_trajectory(t[::-1], q, robot=ROBOT)[0].startswith("times: not strictly")
    assert "shape" in check_trajectory(t, q[:, :6], robot=ROBOT)[0]
    q_nan = q.copy()
    q_nan[3, 3] = np.nan
    assert "non-finite" in check_trajectory(t, q_nan, robot=ROBOT)[0]


@pytest.mark.parametrize("kind", ["velocity", "position", "acceleration", "jump", "start"])
def test_unsafe_trajectory_is_refused_and_the_arm_does_not_move(world, kind):
    q0 = world.arm_positions()
    t, q, v, a = _ramp(q0, np.full(7, 0.2), 1.0)
    if kind == "velocity":
        v[25, 4] = 1.01 * ROBOT.velocity[4]
    elif kind == "position":
        t, q, v, a = _ramp(q0, np.zeros(7), 1.0)
        dq = np.zeros(7)
        dq[3] = ROBOT.position_upper[3] - q0[3] + 0.05  # elbow past its stop
        t, q, v, a = _ramp(q0, dq, 3.0)
    elif kind == "acceleration":
        a[10, 0] = 1.01 * ROBOT.acceleration[0]
    elif kind == "jump":  # positions only, implying 10 rad/s between two samples
        q[30:, 2] += 0.2
        v = a = None
    else:
        q = q + 0.1
    before, time_before = world.joint_state()[1], world.sim_time
    result = world.execute_trajectory(t, q, v, a)
    assert not result.success and result.error_code == world_mod.INVALID_GOAL
    assert "refused" in result.message
    assert world.sim_time == time_before
    np.testing.assert_array_equal(world.joint_state()[1], before)


def test_valid_trajectory_is_tracked_to_its_end(world):
    q0 = world.arm_positions()
    dq = np.array([0.4, 0.3, -0.3, 0.4, 0.5, -0.4, 0.6])
    t, q, v, a = _ramp(q0, dq, 1.2)
    seen = []
    result = world.execute_trajectory(t, q, v, a, feedback=lambda *f: seen.append(f))
    assert result.success and result.error_code == world_mod.SUCCESSFUL, result.message
    assert result.final_error < world.sim.arm.goal_tolerance_rad
    assert result.max_path_error < 0.02
    np.testing.assert_allclose(world.arm_positions(), q[-1], atol=world.sim.arm.goal_tolerance_rad)
    assert len(seen) >= 10 and seen[-1][0] == pytest.approx(1.2, abs=0.1)
    # Position-only samples (linear interpolation) work too.
    back = world.execute_trajectory(t, q[::-1].copy())
    assert back.success, back.message


def test_cancel_stops_and_holds(world):
    q0 = world.arm_positions()
    t, q, v, a = _ramp(q0, np.full(7, 0.4), 2.0)
    calls = []
    result = world.execute_trajectory(t, q, v, a, should_cancel=lambda: len(calls.append(1)
                                                                            or calls) > 120)
    assert result.error_code == world_mod.CANCELED and not result.success
    assert result.duration < 1.0
    held = world.arm_positions()
    world.step(240)
    assert np.abs(world.arm_positions() - held).max() < 0.05


def test_blocked_arm_aborts_on_path_tolerance(world):
    # Lower the hand through the floor: the contact blocks it, the error grows, it aborts.
    world.reset_arm(_ik(world, [0.5, 0.0, 0.05]))
    q0 = world.arm_positions()
    q1 = _ik(world, [0.5, 0.0, -0.25])
    world.reset_arm(q0)
    t, q, v, a = _ramp(q0, q1 - q0, 2.0)
    result = world.execute_trajectory(t, q, v, a)
    assert result.error_code == world_mod.PATH_TOLERANCE_VIOLATED, result.message
    assert world.hand_pose()[0][2] > -0.02


def test_gripper_move_and_invalid_input(world):
    for width in (0.02, 0.0, 0.06):
        res = world.gripper_move(width, 0.1)
        assert res.success, res.message
        assert res.width == pytest.approx(width, abs=world.sim.gripper.move_tolerance_m)
        assert world.gripper_width() == pytest.approx(res.width)
    for bad in (float("nan"), -0.01, 0.09):
        res = world.gripper_move(bad, 0.1)
        assert not res.success and "refused" in res.message
    assert not world.gripper_move(0.04, 0.0).success
    assert not world.gripper_grasp(0.04, 0.1, float("nan")).success
    assert not world.gripper_grasp(0.04, 0.1, 40.0, -0.01, 0.005).success


def test_grasp_cube_succeeds_and_lifts_and_grasp_on_nothing_fails(world):
    empty = world.gripper_grasp(0.04, 0.1, 40.0, 0.005, 0.005)
    assert not empty.success and empty.width < 0.005
    assert world.gripper_move(0.08, 0.1).success
    cube = _cube(world, [0.5, 0.0, 0.02])
    assert world.settle([cube])
    world.reset_arm(_ik(world, [0.5, 0.0, 0.02]))
    assert np.linalg.norm(world.hand_pose()[0] - [0.5, 0.0, 0.02]) < 0.005
    res = world.gripper_grasp(0.04, 0.1, 40.0, 0.005, 0.005)
    assert res.success, res.message
    lift = world.move_to(_ik(world, [0.5, 0.0, 0.15]))
    assert lift.success, lift.message
    assert world.body_pose(cube)[0][2] > 0.12


def test_cube_settles_and_then_stays_put(world):
    cube = _cube(world, [0.45, 0.1, 0.06])
    world.set_body_pose(cube, [0.45, 0.1, 0.06], p.getQuaternionFromEuler([0.3, 0.2, 0.1]))
    assert world.settle([cube])
    before = world.body_pose(cube)[0]
    world.step(round(1.0 / world.dt))
    assert np.linalg.norm(world.body_pose(cube)[0] - before) < 0.001
    assert world.settle([])


def test_park_keeps_the_arm_out_of_the_workspace_pixels(world):
    res = world.park(move=True)
    assert res.success, res.message
    np.testing.assert_allclose(world.arm_positions(), world.park_q, atol=0.01)
    ws = config.cell().workspace
    links = range(-1, p.getNumJoints(world.robot, physicsClientId=world.client))
    x_max = max(p.getAABB(world.robot, link, physicsClientId=world.client)[1][0]
                for link in links)
    assert x_max < ws.x[0], "every link behind the workspace: nothing in it can be hidden"
    camera = SimCamera()
    frame = camera.render(world.client)
    xs, ys = np.meshgrid(np.linspace(*ws.x, 56), np.linspace(*ws.y, 81))
    grid = np.c_[xs.ravel(), ys.ravel(), np.full(xs.size, ws.table_height)]
    uv = np.rint(camera.project(grid)).astype(int)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) \
        & (uv[:, 1] < camera.height)
    assert inside.mean() > 0.95
    hits = frame.mask[uv[inside, 1], uv[inside, 0]]
    assert not np.any(hits == world.robot)
    assert np.all(hits == world.plane)


def test_resting_objects_sleep_and_every_teleport_wakes_them(world, monkeypatch):
    """With sleeping on (sim.yaml physics.sleep_threshold, off by default), a sleeping
    object put in the air must still fall, and one dropped on it must land on it."""
    import dataclasses

    from sim_bridge import objects
    from sim_bridge.objects import ObjectSpec, spawn_object

    sim = config.sim()
    sleepy = dataclasses.replace(sim, physics=dataclasses.replace(sim.physics,
                                                                  sleep_threshold=1.0e-4))
    monkeypatch.setattr(objects.config, "sim", lambda: sleepy)

    spec = ObjectSpec.from_dict({"name": "box", "shape": "box", "dims": [0.04, 0.04, 0.04],
                                 "mass": 0.1, "color": [0.8, 0.2, 0.2, 1.0]})
    top = config.cell().workspace.table_height
    a = spawn_object(world.client, spec, [0.45, 0.0, top + 0.02])
    world.step(round(3.0 / world.dt))  # at rest for longer than Bullet's 2 s: asleep
    world.set_body_pose(a, [0.45, 0.0, top + 0.2])
    world.step(round(1.0 / world.dt))
    assert world.body_pose(a)[0][2] < top + 0.03, "a teleported sleeping object hovered"
    world.step(round(3.0 / world.dt))
    b = spawn_object(world.client, spec, [0.45, 0.0, top + 0.1])
    world.step(round(1.0 / world.dt))
    assert world.body_pose(b)[0][2] > top + 0.05, "a box dropped on a sleeping one fell through"

