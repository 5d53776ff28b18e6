"""The coordinator node: /rearrange with a goal image, the closed loop over the ROS graph.

It asks perception for the goal's observation (ObserveGoal), then runs the shared episode loop
(coordinator_node.episode) with a Cell whose observations are perception's Observation
messages and whose actions go to the actor's ExecuteDecision action, publishing every decision
on /coordinator/decision. Every wait has a timeout; a failure is an answer with a message.
/rearrange runs in its own callback group on a multi-threaded executor, so the long call never
blocks the clients and subscriptions it depends on.

Goals the cell must not or cannot work on are refused before anything moves: an object of the
goal image outside the workspace, or an ungraspable object whose goal is on another level
(checked on the first observation, when current and goal objects are matched). A decision's
header carries the stamp of the camera frame it was taken on (the ROS convention for derived
data), so a recorded decision names its frame and a bag replay can feed the same one.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from geometry_msgs.msg import Point
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node

from coordinator_node.corridors import push_only_width
from coordinator_node.episode import (
    ActResult,
    EpisodeError,
    Scene,
    SceneObject,
    StepDecision,
    infeasible_moves,
    match_objects,
    run_episode,
)
from coordinator_node.footprint import seen_from_above, stacked_points
from coordinator_node.goal_input import (
    GoalInputError,
    goal_outside_workspace,
    goal_request_images,
)
from coordinator_node.policy import LearnedPolicy
from rearrange_common import config
from rearrange_common.action_client import SafeActionClient
from rearrange_common.node_main import spin_node
from rearrange_common.schema import ConfigError
from rearrange_interfaces.action import ExecuteDecision
from rearrange_interfaces.msg import Decision, ObjectObservation, Observation
from rearrange_interfaces.srv import ObserveGoal, Rearrange


def scene_from_msg(msg: Observation) -> Scene:
    def vec(p) -> np.ndarray:
        return np.array([p.x, p.y, p.z], dtype=float)

    objects = [SceneObject(o.id, np.asarray(o.shape_code, dtype=np.float32), vec(o.centroid),
                           np.asarray(o.match_features, dtype=np.float32), int(o.pixel_count),
                           **seen_from_above(o.points))
               for o in msg.objects]
    constraints = [(np.asarray(c.shape_code, dtype=np.float32), vec(c.centroid))
                   for c in msg.constraints]
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    return Scene(objects, constraints, stamp,
                 stacked_points(c.points for c in msg.constraints))


def decision_msg(d: StepDecision, stamp=None) -> Decision:
    msg = Decision(step=d.step, object_id=d.object_id, action=d.action, p_o=float(d.p_o),
                   p_a=float(d.p_a), target=Point(x=float(d.target[0]), y=float(d.target[1]),
                                                  z=float(d.target[2])))
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


class RosCell:
    """The episode loop's Cell over ROS: fresh perception observations in, actor actions out."""

    def __init__(self, node: CoordinatorNode, goal: Scene) -> None:
        self.node = node
        self.goal = goal
        self.after = 0.0  # only observations stamped after this wall time count
        self.checked = False  # the goal's feasibility is checked on the first observation

    def observe(self) -> Scene:
        timeout = self.node.timeouts["observation_timeout_s"]
        got = self.node.wait_observation(self.after, timeout)
        if got is None:
            raise EpisodeError(f"no observation from perception within {timeout:g} s "
                               "(camera or perception down?)")
        # A retry (the loop re-observes after a flickering segmentation) must see a newer
        # frame, not the same message again.
        self.after, msg = got
        self.node.last_observation = msg
        scene = scene_from_msg(msg)
        if not self.checked and len(scene.objects) == len(self.goal.objects):
            self.checked = True
            reasons = infeasible_moves(scene, self.goal, match_objects(scene.objects,
                                                                       self.goal.objects),
                                       self.node.max_grasp_width, self.node.level_step)
            if reasons:
                raise EpisodeError("infeasible goal: " + "; ".join(reasons))
        return scene

    def execute(self, decision: StepDecision, scene: Scene, goal: SceneObject) -> ActResult:
        result = self.node.execute(decision, goal)
        self.after = time.time()
        # rclpy fixes a call site's severity on its first call: one site per severity.
        said = f": {result.message}" if result.message else ""
        if result.success:
            self.node.get_logger().info(f"step {decision.step}: the actor succeeded{said}")
        else:
            self.node.get_logger().warn(f"step {decision.step}: the actor failed{said}")
        return result


class CoordinatorNode(Node):
    def __init__(self) -> None:
        super().__init__("coordinator")
        self.cfg = config.coordinator()
        names = config.cell().ros
        self.declare_parameter("arch", "hetgnn")
        self.declare_parameter("weights", "")
        self.declare_parameter("actor_timeout_s", self.cfg.node.actor_timeout_s)
        self.declare_parameter("observation_timeout_s", self.cfg.node.observation_timeout_s)
        self.declare_parameter("goal_timeout_s", self.cfg.node.goal_timeout_s)
        # A perceived location is within ~1 cm of the truth; a goal further outside is refused.
        self.declare_parameter("workspace_margin_m", 0.03)
        # Height change of an object's goal that means another level (shelf boards, pantry
        # levels and bin floors differ by >= 5 cm; perceived heights by ~1 cm).
        self.declare_parameter("level_step_m", 0.03)
        # How often a running decision checks that the actor is still on the graph.
        self.declare_parameter("actor_check_s", 0.5)
        arch = self.get_parameter("arch").value
        weights = self.get_parameter("weights").value or None
        try:
            self.policy = LearnedPolicy(arch, weights, self.cfg)
        except RuntimeError as err:  # torch: the saved tensors do not fit the configured net
            first = str(err).strip().splitlines()[0]
            raise ConfigError(f"the {arch} weights ({weights or 'shipped'}) do not fit the "
                              f"network of config/coordinator.yaml ({first}): retrain them or "
                              "pass -p weights:=PATH") from None
        self.timeouts = {k: float(self.get_parameter(k).value) for k in (
            "actor_timeout_s", "observation_timeout_s", "goal_timeout_s")}
        self.workspace_margin = float(self.get_parameter("workspace_margin_m").value)
        self.level_step = float(self.get_parameter("level_step_m").value)
        self.actor_check_s = float(self.get_parameter("actor_check_s").value)
        # objects.is_graspable's limit, plus the error of a perceived width (~1 cm): only an
        # object that is certainly too wide makes a goal infeasible.
        self.declare_parameter("grasp_width_tolerance_m",
                               config.coordinator().decision.grasp_width_tolerance_m)
        self.max_grasp_width = push_only_width(
            float(self.get_parameter("grasp_width_tolerance_m").value))
        self.base_frame = config.cell().robot.base_frame
        self._obs_lock = threading.Condition()
        self._latest: tuple[float, Observation] | None = None
        self.last_observation: Observation | None = None
        self.goal_observation: Observation | None = None  # the last goal image, perceived
        self._busy = threading.Lock()

        io_group = ReentrantCallbackGroup()
        self.create_subscription(Observation, names.observation_topic, self._on_observation, 5,
                                 callback_group=io_group)
        self.decision_pub = self.create_publisher(Decision, names.decision_topic, 10)
        self.goal_client = self.create_client(ObserveGoal, names.observe_goal_service,
                                              callback_group=io_group)
        self.actor = SafeActionClient(self, ExecuteDecision, names.execute_decision_action,
                                  callback_group=io_group)
        self.create_service(Rearrange, names.rearrange_service, self.rearrange,
                            callback_group=MutuallyExclusiveCallbackGroup())
        if self.policy.warning:
            self.get_logger().warn(self.policy.warning)
        self.get_logger().info(f"coordinator ready: {names.rearrange_service} with {arch} "
                               f"({self.policy.card.get('weights', 'weights loaded')})")

    # ---- plumbing with timeouts -------------------------------------------------------------
    def _on_observation(self, msg: Observation) -> None:
        with self._obs_lock:
            self._latest = (time.time(), msg)
            self._obs_lock.notify_all()

    def wait_observation(self, after: float, timeout: float
                         ) -> tuple[float, Observation] | None:
        """The latest observation received after wall time ``after``, with its receive time;
        None if none arrives within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        with self._obs_lock:
            while self._latest is None or self._latest[0] <= after:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._obs_lock.wait(remaining)
            return self._latest

    def _wait(self, future, timeout: float):
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        return future.result() if done.wait(timeout) else None

    def observe_goal(self, request: Rearrange.Request) -> Scene:
        color, depth, info = goal_request_images(request)
        timeout = self.timeouts["goal_timeout_s"]
        if not self.goal_client.wait_for_service(timeout_sec=timeout):
            raise EpisodeError(f"perception's goal service is not available within {timeout} s")
        reply = self._wait(self.goal_client.call_async(
            ObserveGoal.Request(color=color, depth=depth, camera_info=info)), timeout)
        if reply is None:
            raise EpisodeError(f"perception did not answer the goal request within {timeout} s")
        if not reply.success:
            raise EpisodeError(f"goal image rejected: {reply.message}")
        goal = scene_from_msg(reply.observation)
        self.goal_observation = reply.observation
        outside = goal_outside_workspace({o.id: o.z for o in goal.objects},
                                         self.workspace_margin)
        if outside:
            raise EpisodeError("goal outside the workspace: " + "; ".join(outside))
        return goal

    def decision_header(self, msg: Decision) -> Decision:
        """Stamp ``msg`` with the camera frame it was decided on, in the target's frame."""
        if self.last_observation is not None:
            msg.header.stamp = self.last_observation.header.stamp
        msg.header.frame_id = self.base_frame
        return msg

    def _wait_result(self, future, timeout: float) -> tuple[object | None, str]:
        """The actor's result, or None and why: its timeout ran out, or the actor left the
        graph (a crashed actor never answers; waiting the whole timeout would hide it)."""
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        deadline = time.monotonic() + timeout
        while not done.wait(min(self.actor_check_s, max(0.0, deadline - time.monotonic()))):
            if time.monotonic() >= deadline:
                return None, f"fatal: the actor did not finish within {timeout:g} s"
            if not self.actor.server_is_ready():
                return None, "fatal: the actor went away while executing the decision"
        return future.result(), ""

    def execute(self, decision: StepDecision, goal: SceneObject) -> ActResult:
        timeout = self.timeouts["actor_timeout_s"]
        if not self.actor.wait_for_server(timeout_sec=min(timeout, 5.0)):
            return ActResult(False, "fatal: the actor is not available")
        goal_msg = ExecuteDecision.Goal()
        goal_msg.decision = self.decision_header(decision_msg(decision, None))
        if self.last_observation is not None:
            goal_msg.observation = self.last_observation
        # The matched goal object as perception saw it: the actor places and pushes to its
        # points, summarised as it summarises the object it moves, plus the target's offset.
        seen = next((o for o in getattr(self.goal_observation, "objects", [])
                     if o.id == goal.id), None)
        goal_msg.goal = seen if seen is not None else \
            ObjectObservation(id=goal.id, centroid=goal_msg.decision.target)
        handle = self._wait(self.actor.send_goal_async(goal_msg), 5.0)
        if handle is None or not handle.accepted:
            return ActResult(False, "fatal: the actor did not accept the decision")
        result, why = self._wait_result(handle.get_result_async(), timeout)
        if result is None:
            handle.cancel_goal_async()
            return ActResult(False, why)
        return ActResult(result.result.success, result.result.message, result.result.detour)

    # ---- /rearrange -------------------------------------------------------------------------
    def rearrange(self, request: Rearrange.Request, response: Rearrange.Response):
        if not self._busy.acquire(blocking=False):
            response.success, response.message = False, "busy: another rearrangement is running"
            return response
        try:
            goal = self.observe_goal(request)
            cell = RosCell(self, goal)
            cell.after = time.time()

            def publish(d: StepDecision) -> None:
                msg = self.decision_header(decision_msg(d, None))
                self.decision_pub.publish(msg)
                response.decisions.append(msg)
                self.get_logger().info(f"step {d.step}: {d.action} {d.object_id} "
                                       f"(p_o {d.p_o:.2f}, p_a {d.p_a:.2f})")

            result = run_episode(goal, cell, self.policy, int(request.max_steps), publish)
            response.success, response.message = result.success, result.message
            response.steps, response.planning_cost = result.steps, float(result.planning_cost)
            response.object_ids = result.object_ids
            response.final_errors = [float(e) if np.isfinite(e) else -1.0
                                     for e in result.final_errors]
        except (EpisodeError, GoalInputError) as err:
            response.success, response.message = False, str(err)
        except Exception as err:  # a bug must answer, not hang the caller
            self.get_logger().error(f"rearrange failed: {err!r}")
            response.success, response.message = False, f"internal error: {err!r}"
        finally:
            self._busy.release()
        return response


def main(args: list[str] | None = None) -> None:
    spin_node(CoordinatorNode, "coordinator", 4, args)


if __name__ == "__main__":
    main()

