"""The sim_bridge node: the simulated Panda and D415 behind the real cell's ROS contract.

It publishes the realsense2_camera topics (colour rgb8, aligned depth 16UC1 mm, camera_info,
one stamp and frame for all three) and /joint_states, serves the robot actions that mirror
control_msgs/FollowJointTrajectory and franka_msgs Grasp / Move, and, for evaluation only,
loads task files and reports ground truth. All work is done by sim_bridge.cell.SimCell; this
file only converts messages.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from rearrange_common import config
from rearrange_common.node_main import spin_node, unless_shut_down
from rearrange_common.ros_images import camera_info_msg, numpy_to_image
from rearrange_interfaces.action import FollowJointTrajectory, Grasp, Move
from rearrange_interfaces.srv import GetGroundTruth, LoadTask
from sim_bridge.cell import SimCell

INVALID_JOINTS = FollowJointTrajectory.Result.INVALID_JOINTS
INVALID_GOAL = FollowJointTrajectory.Result.INVALID_GOAL


def trajectory_arrays(traj, arm_names: list[str], current: np.ndarray):
    """JointTrajectory -> (times, q, qd or None, qdd or None) in the arm's joint order.

    Like ros2_control's trajectory controller, a trajectory whose first point is later than
    t = 0 starts from the current state. Raises ValueError with the reason otherwise.
    """
    names = list(traj.joint_names)
    if sorted(names) != sorted(arm_names):
        raise ValueError(f"joint_names must be the 7 arm joints {arm_names}, got {names}")
    if not traj.points:
        raise ValueError("trajectory has no points")
    order = [names.index(n) for n in arm_names]
    times, q, qd, qdd = [], [], [], []
    for i, pt in enumerate(traj.points):
        if len(pt.positions) != 7:
            raise ValueError(f"point {i} has {len(pt.positions)} positions, expected 7")
        for field, values in (("velocities", pt.velocities), ("accelerations", pt.accelerations)):
            if len(values) not in (0, 7):
                raise ValueError(f"point {i} has {len(values)} {field}, expected 0 or 7")
        times.append(pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9)
        q.append([pt.positions[j] for j in order])
        qd.append([pt.velocities[j] for j in order] if len(pt.velocities) else None)
        qdd.append([pt.accelerations[j] for j in order] if len(pt.accelerations) else None)
    if times[0] > 0:
        times.insert(0, 0.0)
        q.insert(0, list(current))
        qd.insert(0, [0.0] * 7)
        qdd.insert(0, [0.0] * 7)
    have_v = all(v is not None for v in qd[1:]) if len(qd) > 1 else False
    have_a = all(a is not None for a in qdd[1:]) if len(qdd) > 1 else False
    qd = [v if v is not None else [0.0] * 7 for v in qd]
    qdd = [a if a is not None else [0.0] * 7 for a in qdd]
    return (np.array(times), np.array(q), np.array(qd) if have_v else None,
            np.array(qdd) if have_a else None)


class SimBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__("sim_bridge")
        self.cfg = config.cell()
        names = self.cfg.ros
        self.declare_parameter("real_time_factor", 1.0)
        self.declare_parameter("camera_rate_hz", self.cfg.camera.rate_hz)
        self.declare_parameter("joint_states_rate_hz", names.joint_states_rate_hz)
        self.declare_parameter("depth_noise", self.cfg.camera.noise.enabled)
        self.declare_parameter("gui", False)
        self.declare_parameter("renderer", config.sim().render.bridge_renderer)  # tiny | egl
        self.declare_parameter("seed", 0)
        self.declare_parameter("task_file", "")
        self.declare_parameter("task_state", "start")
        param = lambda name: self.get_parameter(name).value  # noqa: E731
        self.sim = SimCell(real_time_factor=float(param("real_time_factor")),
                           gui=bool(param("gui")), noise=bool(param("depth_noise")),
                           seed=int(param("seed")), renderer=str(param("renderer")))
        self.arm_names = list(self.cfg.robot.joint_names)
        self.frames_published = 0

        camera_group = MutuallyExclusiveCallbackGroup()
        state_group = MutuallyExclusiveCallbackGroup()
        action_group = ReentrantCallbackGroup()
        self.color_pub = self.create_publisher(Image, names.color_topic, 5)
        self.depth_pub = self.create_publisher(Image, names.depth_topic, 5)
        self.info_pub = self.create_publisher(CameraInfo, names.camera_info_topic, 5)
        self.joint_pub = self.create_publisher(JointState, names.joint_states_topic, 10)
        self.create_timer(1.0 / float(param("camera_rate_hz")), self.publish_camera,
                          callback_group=camera_group)
        self.create_timer(1.0 / float(param("joint_states_rate_hz")), self.publish_joint_states,
                          callback_group=state_group)
        ActionServer(self, FollowJointTrajectory, names.trajectory_action, self.follow_trajectory,
                     goal_callback=lambda _: GoalResponse.ACCEPT,
                     cancel_callback=lambda _: CancelResponse.ACCEPT, callback_group=action_group)
        ActionServer(self, Grasp, names.grasp_action, self.grasp, callback_group=action_group)
        ActionServer(self, Move, names.move_action, self.move, callback_group=action_group)
        self.create_service(LoadTask, names.load_task_service, self.load_task,
                            callback_group=action_group)
        self.create_service(GetGroundTruth, names.ground_truth_service, self.ground_truth,
                            callback_group=action_group)
        if param("task_file"):
            self.sim.load_task(self._read_task(param("task_file"), ""), param("task_state"))
        self.get_logger().info(
            f"sim_bridge ready: camera on {names.color_topic} at {param('camera_rate_hz')} Hz, "
            f"real-time factor {param('real_time_factor')}")

    def destroy_node(self) -> None:
        self.sim.close()
        super().destroy_node()

    # ---- publishers -----------------------------------------------------------------------
    def publish_camera(self) -> None:
        with unless_shut_down(self):
            frame = self.sim.render()
            stamp = self.get_clock().now().to_msg()
            frame_id = self.cfg.camera.frame_id
            depth_mm = self.sim.camera.depth_to_uint16_mm(frame.depth)
            self.color_pub.publish(numpy_to_image(frame.color, "rgb8", stamp, frame_id))
            self.depth_pub.publish(numpy_to_image(depth_mm, "16UC1", stamp, frame_id))
            self.info_pub.publish(camera_info_msg(self.sim.camera.camera_info(), stamp))
            self.frames_published += 1

    def publish_joint_states(self) -> None:
        with unless_shut_down(self):
            names, q, qd = self.sim.joint_state()
            msg = JointState()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.name = list(names)
            msg.position = [float(v) for v in q]
            msg.velocity = [float(v) for v in qd]
            self.joint_pub.publish(msg)

    # ---- robot actions --------------------------------------------------------------------
    def follow_trajectory(self, goal_handle):
        result = FollowJointTrajectory.Result()
        _, q_all, _ = self.sim.joint_state()
        try:
            times, q, qd, qdd = trajectory_arrays(goal_handle.request.trajectory,
                                                  self.arm_names, q_all[:7])
        except ValueError as err:
            result.error_code = INVALID_JOINTS if "joint_names" in str(err) else INVALID_GOAL
            result.error_string = str(err)
            goal_handle.abort()
            return result

        def feedback(t: float, desired: np.ndarray, actual: np.ndarray) -> None:
            fb = FollowJointTrajectory.Feedback()
            fb.header.stamp = self.get_clock().now().to_msg()
            fb.joint_names = self.arm_names
            fb.desired = JointTrajectoryPoint(positions=desired.tolist())
            fb.actual = JointTrajectoryPoint(positions=actual.tolist())
            fb.error = JointTrajectoryPoint(positions=(desired - actual).tolist())
            goal_handle.publish_feedback(fb)

        out = self.sim.execute_trajectory(times, q, qd, qdd, feedback=feedback,
                                          should_cancel=lambda: goal_handle.is_cancel_requested)
        result.error_code = out.error_code  # control_msgs codes, CANCELED = -6
        result.error_string = out.message
        if goal_handle.is_cancel_requested:
            goal_handle.canceled()
        elif out.success:
            goal_handle.succeed()
        else:
            goal_handle.abort()
        return result

    def _gripper_goal(self, goal_handle, action_type, run):
        before = Grasp.Feedback if action_type is Grasp else Move.Feedback
        goal_handle.publish_feedback(before(current_width=self.sim.gripper_width()))
        out = run()
        goal_handle.publish_feedback(before(current_width=out.width))
        (goal_handle.succeed if out.success else goal_handle.abort)()
        return action_type.Result(success=out.success, error="" if out.success else out.message)

    def grasp(self, goal_handle):
        g = goal_handle.request
        return self._gripper_goal(goal_handle, Grasp, lambda: self.sim.gripper_grasp(
            g.width, g.speed, g.force, g.epsilon.inner, g.epsilon.outer))

    def move(self, goal_handle):
        g = goal_handle.request
        return self._gripper_goal(goal_handle, Move, lambda: self.sim.gripper_move(g.width,
                                                                                   g.speed))

    # ---- evaluation-only services ---------------------------------------------------------
    @staticmethod
    def _read_task(task_file: str, task_json: str):
        from sim_bridge.tasks import Task

        if task_json:
            return Task.from_json(task_json)
        path = Path(task_file)
        if not path.is_file():
            raise ValueError(f"task file not found: {task_file}")
        data = json.loads(path.read_text())
        if isinstance(data, list):
            if len(data) != 1:
                raise ValueError(f"{task_file} holds {len(data)} tasks; give one task per file")
            data = data[0]
        return Task.from_json(json.dumps(data))

    def load_task(self, request, response):
        try:
            if not (request.task_file or request.task_json):
                raise ValueError("give task_file or task_json")
            task = self._read_task(request.task_file, request.task_json)
            response.object_ids = self.sim.load_task(task, request.state or "start")
            response.success = True
            response.message = f"loaded {len(response.object_ids)} objects in state " \
                               f"{request.state or 'start'}"
        except Exception as err:  # a bad task file must not take the cell down
            response.success = False
            response.message = f"load_task failed: {err}"
        return response

    def ground_truth(self, _request, response):
        from geometry_msgs.msg import Point, Pose

        try:
            truth = self.sim.ground_truth()
        except RuntimeError as err:
            response.success, response.message = False, str(err)
            return response
        response.success, response.message = True, "ground truth (evaluation only)"
        response.object_ids = truth.object_ids
        for pos, quat in zip(truth.positions, truth.orientations, strict=True):
            pose = Pose()
            pose.position.x, pose.position.y, pose.position.z = (float(v) for v in pos)
            (pose.orientation.x, pose.orientation.y, pose.orientation.z,
             pose.orientation.w) = (float(v) for v in quat)
            response.poses.append(pose)
        response.goals = [Point(x=float(g[0]), y=float(g[1]), z=float(g[2])) for g in truth.goals]
        response.errors = truth.errors
        response.task_success = truth.success
        return response


def main(args: list[str] | None = None) -> None:
    spin_node(SimBridgeNode, "sim_bridge", 4, args)


if __name__ == "__main__":
    main()
