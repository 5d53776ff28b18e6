"""The actor node: executes one coordinator decision as Panda motion, over the robot actions.

ExecuteDecision goals carry the decision, the observation it was taken on (with the object's,
the other objects' and the constraints' points: the last two are obstacles alike) and the
matched goal object. The work is actor_node.executor's
``Actor``; this file provides its ``Robot`` over the FollowJointTrajectory / Grasp / Move
actions (sim_bridge here, a relay to franka_ros2 on the real cell) and its closed-loop
``Observe`` over perception's Observation topic, and reports phase and progress as feedback.
Every action call has a timeout; a cancelled goal stops the arm (the trajectory action is
cancelled, which holds the arm where it is).
"""

from __future__ import annotations

import threading
import time
import traceback

import numpy as np
from builtin_interfaces.msg import Duration
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectoryPoint

from actor_node.executor import Actor, Decision, return_to
from actor_node.trajectories import PlanningError
from rearrange_common import config
from rearrange_common.action_client import SafeActionClient
from rearrange_common.node_main import spin_node
from rearrange_interfaces.action import ExecuteDecision, FollowJointTrajectory, Grasp, Move
from rearrange_interfaces.msg import GraspEpsilon, Observation


def points_of(msg) -> np.ndarray:
    return np.asarray(msg.points, dtype=np.float64).reshape(-1, 3)


def _duration(t: float) -> Duration:
    return Duration(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)) % 1_000_000_000)


class RosRobot:
    """The executors' Robot over the contract's robot actions, with timeouts."""

    def __init__(self, node: ActorNode) -> None:
        self.node = node
        names = config.cell().ros
        group = node.io_group
        self.trajectory = SafeActionClient(node, FollowJointTrajectory, names.trajectory_action,
                                       callback_group=group)
        self.grasp_client = SafeActionClient(node, Grasp, names.grasp_action, callback_group=group)
        self.move_client = SafeActionClient(node, Move, names.move_action, callback_group=group)
        self.joint_names = list(config.cell().robot.joint_names)
        self.names = {id(self.trajectory): names.trajectory_action,
                      id(self.grasp_client): names.grasp_action,
                      id(self.move_client): names.move_action}

    def joint_positions(self) -> np.ndarray:
        return self.node.joint_positions()

    def gripper_width(self) -> float:
        return self.node.finger_width()

    def _run(self, client: ActionClient, goal, timeout: float):
        name = self.names[id(client)]
        if not client.wait_for_server(timeout_sec=min(timeout, 5.0)):
            raise RuntimeError(f"{name} is not available")
        handle = self.node.wait_future(client.send_goal_async(goal), 5.0)
        if handle is None or not handle.accepted:
            raise RuntimeError(f"{name} did not accept the goal")
        self.node.active_goal = handle
        try:
            result = self.node.wait_future(handle.get_result_async(), timeout)
        finally:
            self.node.active_goal = None
        if result is None:
            handle.cancel_goal_async()
            raise RuntimeError(f"{name} did not finish within {timeout:.0f} s")
        return result.result

    def execute(self, times, q, qd, qdd) -> tuple[bool, str]:
        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = self.joint_names
        for t, p, v, a in zip(times, q, qd, qdd, strict=True):
            goal.trajectory.points.append(JointTrajectoryPoint(
                positions=[float(x) for x in p], velocities=[float(x) for x in v],
                accelerations=[float(x) for x in a], time_from_start=_duration(float(t))))
        timeout = float(times[-1]) / max(1e-3, self.node.real_time_factor) + 30.0
        result = self._run(self.trajectory, goal, timeout)
        return result.error_code == 0, result.error_string

    def gripper_move(self, width: float, speed: float) -> tuple[bool, float]:
        result = self._run(self.move_client, Move.Goal(width=float(width), speed=float(speed)),
                           30.0)
        return result.success, self.node.finger_width()

    def gripper_grasp(self, width: float, speed: float, force: float, epsilon_inner: float,
                      epsilon_outer: float) -> tuple[bool, float]:
        goal = Grasp.Goal(width=float(width), speed=float(speed), force=float(force),
                          epsilon=GraspEpsilon(inner=float(epsilon_inner),
                                               outer=float(epsilon_outer)))
        result = self._run(self.grasp_client, goal, 30.0)
        return result.success, self.node.finger_width()


class ActorNode(Node):
    def __init__(self) -> None:
        super().__init__("actor")
        names = config.cell().ros
        self.declare_parameter("real_time_factor", 1.0)
        self.declare_parameter("observation_timeout_s", 5.0)
        self.declare_parameter("grasp_policy", "gsp")
        self.real_time_factor = float(self.get_parameter("real_time_factor").value)
        # How long joint_positions waits for a fresh /joint_states (published at 50 Hz).
        self.fresh_state_s = config.actors().node.fresh_state_s
        self.io_group = ReentrantCallbackGroup()
        self.core = Actor()
        self.robot = RosRobot(self)
        self.observe_q = np.asarray(config.sim().arm.park, dtype=float)
        self.active_goal = None
        self._state_lock = threading.Condition()
        self._joints: JointState | None = None
        self._joints_at = 0.0  # time.monotonic() when the last /joint_states arrived
        self._latest_obs: tuple[float, Observation] | None = None
        self._busy = threading.Lock()
        self.create_subscription(JointState, names.joint_states_topic, self._on_joints, 10,
                                 callback_group=self.io_group)
        self.create_subscription(Observation, names.observation_topic, self._on_observation, 5,
                                 callback_group=self.io_group)
        ActionServer(self, ExecuteDecision, names.execute_decision_action, self.execute,
                     goal_callback=self._accept, cancel_callback=lambda _: CancelResponse.ACCEPT,
                     callback_group=ReentrantCallbackGroup())
        self.get_logger().info(f"actor ready on {names.execute_decision_action}")

    # ---- state ------------------------------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        with self._state_lock:
            self._joints, self._joints_at = msg, time.monotonic()
            self._state_lock.notify_all()

    def _on_observation(self, msg: Observation) -> None:
        with self._state_lock:
            self._latest_obs = (time.time(), msg)
            self._state_lock.notify_all()

    def _wait_state(self, ready, timeout: float):
        deadline = time.monotonic() + timeout
        with self._state_lock:
            while not ready():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._state_lock.wait(remaining)
        return True

    def joint_positions(self) -> np.ndarray:
        """The arm's state from a /joint_states message that arrived after this call (the
        latest one if none comes within ``node.fresh_state_s``): every trajectory starts from
        it, and the robot refuses one that starts off its state (the demo's lift after grasping
        the mustard bottle was refused 0.063 rad off at joint 2, planned from an older one)."""
        if not self._wait_state(lambda: self._joints is not None, 5.0):
            raise RuntimeError("no /joint_states within 5 s")
        asked = time.monotonic()
        self._wait_state(lambda: self._joints_at > asked, self.fresh_state_s)
        js = self._joints
        order = [list(js.name).index(n) for n in self.robot.joint_names]
        return np.array([js.position[i] for i in order])

    def finger_width(self) -> float:
        if not self._wait_state(lambda: self._joints is not None, 5.0):
            raise RuntimeError("no /joint_states within 5 s")
        js = self._joints
        fingers = config.cell().robot.finger_joint_names
        return float(sum(js.position[list(js.name).index(n)] for n in fingers))

    def wait_future(self, future, timeout: float):
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        return future.result() if done.wait(timeout) else None

    def observer(self, reference: np.ndarray):
        """Closed-loop observation: the points of the object in the next fresh observation
        whose match features are nearest ``reference`` (perception ids are per frame)."""
        timeout = float(self.get_parameter("observation_timeout_s").value)

        def observe() -> np.ndarray:
            after = time.time()
            if not self._wait_state(lambda: self._latest_obs is not None
                                    and self._latest_obs[0] > after, timeout):
                return np.zeros((0, 3))
            objs = self._latest_obs[1].objects
            if not objs:
                return np.zeros((0, 3))
            dist = [np.linalg.norm(np.asarray(o.match_features) - reference) for o in objs]
            return points_of(objs[int(np.argmin(dist))])

        return observe

    def _return_to_observation_pose(self, constraints: np.ndarray,
                                    others: dict[str, np.ndarray]) -> None:
        """End every decision with the arm out of the camera's view, so the next observation
        sees only the objects (the coordinator re-observes right after), along a way the
        decision's scene leaves free (``executor.return_to``); where there is none the arm
        stays and the node says why."""
        try:
            why = return_to(self.core.motion, self.robot, self.observe_q, constraints, others)
        except (RuntimeError, PlanningError) as err:
            why = str(err)
        if why is not None:
            self.get_logger().warn(f"could not return to the observation pose: {why}")

    # ---- the action -------------------------------------------------------------------------
    def _accept(self, _goal) -> GoalResponse:
        return GoalResponse.REJECT if self._busy.locked() else GoalResponse.ACCEPT

    def execute(self, goal_handle):
        req = goal_handle.request
        result = ExecuteDecision.Result()
        with self._busy:
            objects = {o.id: o for o in req.observation.objects}
            obj = objects.get(req.decision.object_id)
            if obj is None:
                goal_handle.abort()
                result.message = f"refused: object {req.decision.object_id!r} is not in the " \
                                 f"observation ({sorted(objects)})"
                return result
            t = req.decision.target
            g = req.goal.centroid
            has_goal = len(req.goal.points) > 0
            decision = Decision(req.decision.action, np.array([t.x, t.y, t.z]), points_of(obj),
                                points_of(req.goal) if has_goal else None,
                                np.array([g.x, g.y, g.z]) if has_goal else None)
            # The other objects are obstacles to the arm as much as the constraints are; given
            # apart, the actor also knows a push blocked or a goal occupied by one of them.
            constraints = np.concatenate(
                [np.zeros((0, 3))] + [points_of(c) for c in req.observation.constraints])
            others = {o.id: points_of(o) for o in req.observation.objects if o.id != obj.id}
            if req.dry_run:
                why = self.core.validate(decision)
                result.success = why is None
                result.message = "dry run: decision valid, nothing sent" if why is None \
                    else f"refused: {why}"
                (goal_handle.succeed if result.success else goal_handle.abort)()
                return result

            def progress(phase: str, fraction: float) -> None:
                goal_handle.publish_feedback(
                    ExecuteDecision.Feedback(phase=phase, progress=float(fraction)))

            try:
                out = self.core.execute(
                    decision, self.robot, constraints,
                    observe=self.observer(np.asarray(obj.match_features)),
                    progress=progress, should_cancel=lambda: goal_handle.is_cancel_requested,
                    policy=str(self.get_parameter("grasp_policy").value),
                    object_points=others)
            except RuntimeError as err:  # a robot action timed out or vanished
                out = None
                result.message = f"failed: {err}"
            except Exception as err:  # a bug: answer it (and leave the arm safe), do not hang
                self.get_logger().error(f"decision failed: {traceback.format_exc()}")
                out = None
                result.message = f"failed: internal error in the actor: " \
                                 f"{type(err).__name__}: {err}"
            if not goal_handle.is_cancel_requested:
                self._return_to_observation_pose(constraints, others)
            if out is not None:
                result.success, result.message = out.success, out.message
                result.planning_seconds = float(out.planning_seconds)
                result.execution_seconds = float(out.execution_seconds)
                result.detour = out.detour
            if goal_handle.is_cancel_requested:
                goal_handle.canceled()
            elif result.success:
                goal_handle.succeed()
            else:
                goal_handle.abort()
            return result


def main(args: list[str] | None = None) -> None:
    spin_node(ActorNode, "actor", 6, args)


if __name__ == "__main__":
    main()
