"""The sim_bridge node over DDS on localhost: camera topics a subscriber receives with matching
stamps and frames, joint states, and trajectories through its FollowJointTrajectory action."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from rclpy.action import ActionClient
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from rearrange_common import config
from rearrange_common.ros_images import depth_to_metres, image_to_numpy
from rearrange_interfaces.action import FollowJointTrajectory, Move
from tests.node_process import running
from tests.ros_fixtures import ros_nodes

CELL = config.cell()


def wait_for(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


def send_goal(client: ActionClient, goal, timeout: float = 30.0):
    done, box = threading.Event(), {}

    def accepted(future):
        handle = future.result()
        box["accepted"] = handle.accepted
        if not handle.accepted:
            done.set()
            return
        handle.get_result_async().add_done_callback(
            lambda f: (box.update(result=f.result().result, status=f.result().status),
                       done.set()))

    client.send_goal_async(goal).add_done_callback(accepted)
    assert done.wait(timeout), "no action result in time"
    return box


@pytest.fixture(scope="module")
def bridge(tmp_path_factory):
    log = tmp_path_factory.mktemp("sim_bridge") / "sim_bridge.log"
    with running("sim_bridge", "sim_bridge", "-p", "real_time_factor:=1.0", log=log) as proc:
        with ros_nodes("sim_bridge_test") as (node,):
            got: dict[str, list] = {"color": [], "depth": [], "info": [], "joints": []}
            names = CELL.ros
            node.create_subscription(Image, names.color_topic, got["color"].append,
                                     qos_profile_sensor_data)
            node.create_subscription(Image, names.depth_topic, got["depth"].append,
                                     qos_profile_sensor_data)
            node.create_subscription(CameraInfo, names.camera_info_topic, got["info"].append,
                                     qos_profile_sensor_data)
            node.create_subscription(JointState, names.joint_states_topic, got["joints"].append,
                                     10)
            ok = wait_for(lambda: all(len(v) >= 3 for v in got.values())
                          or proc.poll() is not None, 60.0) and proc.poll() is None
            assert ok, f"topics not received; node log:\n{log.read_text()}"
            yield node, got, proc


def test_camera_topics_match(bridge):
    _, got, _ = bridge
    color, depth, info = got["color"][-2], got["depth"], got["info"]
    match = [d for d in depth if d.header.stamp == color.header.stamp]
    assert match, "no depth frame with the colour frame's stamp"
    assert any(i.header.stamp == color.header.stamp for i in info)
    for msg in (color, match[0], info[-1]):
        assert msg.header.frame_id == CELL.camera.frame_id
    rgb = image_to_numpy(color, allowed=("rgb8",))
    metres = depth_to_metres(match[0])
    assert rgb.shape == (CELL.camera.height, CELL.camera.width, 3)
    assert match[0].encoding == "16UC1" and metres.shape == rgb.shape[:2]
    valid = metres[metres > 0]
    assert valid.size > 0.9 * metres.size and 0.5 < np.median(valid) < 2.0
    k = np.array(info[-1].k).reshape(3, 3)
    assert (k[0, 0], k[1, 1], k[0, 2], k[1, 2]) == (CELL.camera.fx, CELL.camera.fy,
                                                    CELL.camera.cx, CELL.camera.cy)


def test_joint_states(bridge):
    _, got, _ = bridge
    msg = got["joints"][-1]
    assert list(msg.name) == list(CELL.robot.joint_names) + list(CELL.robot.finger_joint_names)
    assert len(msg.position) == 9 and all(np.isfinite(msg.position))


def _trajectory(start: np.ndarray, delta: np.ndarray,
                duration: float) -> FollowJointTrajectory.Goal:
    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = list(CELL.robot.joint_names)
    for s in np.linspace(0.0, 1.0, 11)[1:]:
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # min-jerk profile: zero end velocities
        t = s * duration
        goal.trajectory.points.append(JointTrajectoryPoint(
            positions=(start + blend * delta).tolist(),
            time_from_start=Duration(sec=int(t), nanosec=int((t % 1) * 1e9))))
    return goal


def test_trajectory_action_executes_and_refuses(bridge):
    node, got, _ = bridge
    client = ActionClient(node, FollowJointTrajectory, CELL.ros.trajectory_action)
    assert client.wait_for_server(timeout_sec=20.0)
    start = np.array(got["joints"][-1].position[:7])
    delta = np.array([0.2, 0.0, 0.0, 0.1, 0.0, -0.1, 0.0])
    box = send_goal(client, _trajectory(start, delta, 2.0))
    assert box["accepted"] and box["result"].error_code == 0, box["result"].error_string
    n = len(got["joints"])
    assert wait_for(lambda: len(got["joints"]) > n + 2, 5.0)
    reached = np.array(got["joints"][-1].position[:7])
    assert np.abs(reached - (start + delta)).max() < 0.01

    # 1.5 rad on joint 1 in 0.2 s needs ~11 rad/s: over the 2.175 rad/s limit -> refused.
    box = send_goal(client, _trajectory(reached, np.array([1.5, 0, 0, 0, 0, 0, 0]), 0.2))
    assert box["result"].error_code == FollowJointTrajectory.Result.INVALID_GOAL
    assert "limit" in box["result"].error_string
    time.sleep(0.2)
    after = np.array(got["joints"][-1].position[:7])
    assert np.abs(after - reached).max() < 1e-3, "a refused trajectory moved the arm"


def test_gripper_move_action(bridge):
    node, got, _ = bridge
    client = ActionClient(node, Move, CELL.ros.move_action)
    assert client.wait_for_server(timeout_sec=20.0)
    box = send_goal(client, Move.Goal(width=0.04, speed=0.1))
    assert box["result"].success, box["result"].error
    assert wait_for(lambda: abs(sum(got["joints"][-1].position[7:]) - 0.04) < 0.003, 5.0)
    box = send_goal(client, Move.Goal(width=0.5, speed=0.1))
    assert not box["result"].success and box["result"].error


def _call(node, srv_type, name: str, request, timeout: float = 60.0):
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=20.0), f"{name} not available"
    future = client.call_async(request)
    assert wait_for(future.done, timeout), f"{name} did not answer in {timeout} s"
    return future.result()


def test_load_task_and_ground_truth(bridge, tmp_path):
    from rearrange_interfaces.srv import GetGroundTruth, LoadTask
    from sim_bridge.sampler import sample_task

    node, got, _ = bridge
    task = sample_task("tabletop", 3, "test", seed=3)
    path = tmp_path / "task.json"
    task.save(path)
    reply = _call(node, LoadTask, CELL.ros.load_task_service,
                  LoadTask.Request(task_file=str(path), state="goal"))
    assert reply.success, reply.message
    assert sorted(reply.object_ids) == sorted(o.id for o in task.objects)
    truth = _call(node, GetGroundTruth, CELL.ros.ground_truth_service, GetGroundTruth.Request())
    assert truth.success and truth.task_success and max(truth.errors) < 0.03

    reply = _call(node, LoadTask, CELL.ros.load_task_service,
                  LoadTask.Request(task_json=task.to_json(), state="start"))
    assert reply.success, reply.message
    truth = _call(node, GetGroundTruth, CELL.ros.ground_truth_service, GetGroundTruth.Request())
    assert not truth.task_success and max(truth.errors) > 0.03
    n = len(got["color"])
    assert wait_for(lambda: len(got["color"]) > n + 2, 5.0), "camera stopped after a task load"

    bad = _call(node, LoadTask, CELL.ros.load_task_service,
                LoadTask.Request(task_file=str(tmp_path / "missing.json"), state="start"))
    assert not bad.success and "not found" in bad.message
    bad = _call(node, LoadTask, CELL.ros.load_task_service,
                LoadTask.Request(task_json='{"version": 1}', state="start"))
    assert not bad.success and bad.message
