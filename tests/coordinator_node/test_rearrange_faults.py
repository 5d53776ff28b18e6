"""/rearrange against bad input and faults on a running graph (DESIGN.md, Standards: "bad input
gets a clear error and leaves the cell safe ... a dead actor or camera (timeouts, never a
hang)").

One graph per module: sim_bridge, perception and the coordinator as processes, the coordinator
with an untrained seeded network (graph_helpers.init_weights) and short timeouts; the actor is
absent until the case that kills it. Every bad request must be answered with success false and
a message naming the problem within 5 s, and afterwards a valid request is still accepted and
its first decision published on /coordinator/decision. The cases run in file order: the last
two kill the actor and then the camera (sim_bridge). The messages are printed at the end
(`pytest -s`).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from action_msgs.msg import GoalStatus, GoalStatusArray
from rclpy.action import ActionClient
from sensor_msgs.msg import Image, JointState

from coordinator_node.bad_requests import bad_requests, goal_request
from coordinator_node.bringup import graph_nodes, running_graph
from coordinator_node.demo import Probe
from coordinator_node.episode import Scene, SceneObject, infeasible_moves
from coordinator_node.footprint import footprint_width
from coordinator_node.goal_input import goal_outside_workspace
from rearrange_common import config
from rearrange_interfaces.action import ExecuteDecision
from rearrange_interfaces.msg import Decision
from rearrange_interfaces.srv import Rearrange
from tests.coordinator_node.graph_helpers import (
    box,
    call_async,
    init_weights,
    wait_for,
    write_task,
)
from tests.node_process import running

NAMES = config.cell().ros
ANSWER_S = 5.0  # every bad request is answered this fast
TIMEOUTS = {"goal_timeout_s": 4.0, "observation_timeout_s": 4.0, "actor_timeout_s": 10.0}
MESSAGES: dict[str, str] = {}

RED, GREEN = (0.85, 0.15, 0.12), (0.15, 0.65, 0.2)
# Two graspable boxes that trade sides of the table.
VALID = [box("red_box", (0.05, 0.05, 0.05), RED, (0.62, -0.15, 0.025), (0.45, 0.15, 0.025)),
         box("green_box", (0.04, 0.06, 0.05), GREEN, (0.55, 0.18, 0.025), (0.66, -0.10, 0.025))]
# The same boxes, the green one's goal beside the workspace (y 0.46 > 0.40): on the table and
# seen by the camera (perception looks 12 cm beyond the workspace), but not the Panda's.
OUTSIDE = [VALID[0], {**VALID[1], "goal": [0.50, 0.46, 0.025, 0.0, 0.0, 0.0, 1.0]}]
# A 12 x 10 cm box (the gripper opens 8 cm) to be moved from the table onto the shelf board
# (z 0.08): no grasp holds it and no push lifts it.
INFEASIBLE = [box("wide_box", (0.12, 0.10, 0.05), (0.2, 0.3, 0.8), (0.64, 0.0, 0.025),
                  (0.35, 0.0, 0.105), "table", "shelf")]


class Cell:
    """The running graph, the test's probe node and the goal images it captured."""

    def __init__(self, graph, probe: Probe, tasks: dict[str, Path]) -> None:
        self.graph, self.probe, self.tasks = graph, probe, tasks
        self.decisions: list[Decision] = []
        self.actor_status: dict[bytes, int] = {}
        probe.node.create_subscription(Decision, NAMES.decision_topic,
                                       self.decisions.append, 10)
        probe.node.create_subscription(
            GoalStatusArray, f"{NAMES.execute_decision_action}/_action/status",
            lambda m: self.actor_status.update(
                {bytes(s.goal_info.goal_id.uuid): s.status for s in m.status_list}), 10)
        # The probe's own client of the actor, for the dry run that shows it is up. It lives
        # as long as the probe: destroying an action client while the probe's executor spins
        # can kill the executor thread (rclpy adds the freed client to its next wait set:
        # "action client pointer is invalid"), and the probe then hears nothing more.
        self.actor_client = ActionClient(probe.node, ExecuteDecision,
                                         NAMES.execute_decision_action)
        self.goals: dict[str, tuple[Image, Image]] = {}
        self.arm_speed = float("inf")  # the fastest arm joint in the latest joint state (rad/s)
        arm = list(config.cell().robot.joint_names)

        def joints(msg: JointState) -> None:
            speeds = dict(zip(msg.name, msg.velocity, strict=False))
            if all(n in speeds for n in arm):
                self.arm_speed = max(abs(speeds[n]) for n in arm)

        probe.node.create_subscription(JointState, NAMES.joint_states_topic, joints, 10)

    def load(self, task: str, state: str) -> None:
        self.probe.load(self.tasks[task], state)

    def capture_background(self, task: str) -> None:
        self.probe.capture_background(self.tasks[task])

    def frame(self) -> tuple[Image, Image]:
        return self.probe.frame_messages()

    def rearrange(self, request: Rearrange.Request, timeout: float
                  ) -> tuple[Rearrange.Response, float]:
        """The reply and how long it took; fails the test if there is none in ``timeout``."""
        done, future, t0 = call_async(self.probe.node, Rearrange, NAMES.rearrange_service,
                                      request)
        assert done.wait(timeout), f"no answer from /rearrange within {timeout:.0f} s"
        return future.result(), time.monotonic() - t0

    def actor_on_graph(self) -> bool:
        """Whether any node serves the actor's action. Only a server counts: the names of
        get_service_names_and_types include the coordinator's own action client."""
        return self.probe.node.count_services(
            f"{NAMES.execute_decision_action}/_action/send_goal") > 0

    def process(self, executable: str):
        return next(p for spec, p in self.graph.procs if spec.executable == executable)


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rearrange_faults")
    weights = init_weights(tmp / "hetgnn_init.pt")
    tasks = {"valid": write_task(tmp, "valid", "tabletop", VALID),
             "one": write_task(tmp, "one", "tabletop", VALID[:1]),
             "outside": write_task(tmp, "outside", "tabletop", OUTSIDE),
             "infeasible": write_task(tmp, "infeasible", "shelf", INFEASIBLE)}
    sim, perception, _, coordinator = graph_nodes(
        sim_params=("camera_rate_hz:=6.0",),
        coordinator_params=(f"weights:={weights}",
                            *(f"{k}:={v}" for k, v in TIMEOUTS.items())))
    with running_graph([sim, perception, coordinator], tmp / "logs", ready_timeout_s=120.0,
                       echo=lambda _: None) as g:
        probe = Probe()
        c = None
        try:
            c = Cell(g, probe, tasks)
            c.capture_background("valid")
            c.load("valid", "goal")
            c.goals["valid"] = c.frame()
            c.load("outside", "goal")
            c.goals["outside"] = c.frame()
            c.load("valid", "empty")
            c.goals["empty"] = c.frame()
            c.load("valid", "start")
            yield c
        finally:
            probe.close()  # the executor stops first, then the client can go
            if c is not None:
                c.actor_client.destroy()
    print("\n/rearrange fault cases and their messages:")
    for case, message in MESSAGES.items():
        print(f"  {case}: {message}")


# ---- the checks behind the refusals, without the graph ---------------------------------------
def test_footprint_width_of_a_rotated_box_is_its_short_side():
    rng = np.random.default_rng(0)
    local = rng.uniform([-0.10, -0.02, 0.0], [0.10, 0.02, 0.05], (800, 3))
    c, s_ = np.cos(np.pi / 4), np.sin(np.pi / 4)
    rotated = local @ np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]]).T
    assert footprint_width(rotated.astype(np.float32).ravel()) == pytest.approx(0.04, abs=0.003)
    assert footprint_width([]) == 0.0


def test_infeasible_only_for_wide_objects_changing_level():
    def obj(oid, z, width):
        return SceneObject(oid, np.zeros(12), np.asarray(z, float), np.zeros(10), 100, width)

    goal = Scene([obj("g0", (0.35, 0.0, 0.105), 0.0), obj("g1", (0.6, 0.2, 0.025), 0.0)])
    corr = np.array([0, 1])
    wide_up = Scene([obj("a", (0.6, 0.0, 0.025), 0.10), obj("b", (0.5, 0.2, 0.025), 0.10)])
    reasons = infeasible_moves(wide_up, goal, corr, 0.068, 0.03)
    assert len(reasons) == 1 and reasons[0].startswith("a is 10.0 cm wide")
    narrow = Scene([obj("a", (0.6, 0.0, 0.025), 0.05), obj("b", (0.5, 0.2, 0.025), 0.05)])
    assert infeasible_moves(narrow, goal, corr, 0.068, 0.03) == []


def test_goal_outside_workspace_names_axis_and_reach():
    ws = config.cell().workspace
    inside = {"a": np.array([0.5, 0.0, 0.02])}
    assert goal_outside_workspace(inside, 0.03, ws) == []
    out = goal_outside_workspace({"b": np.array([0.5, 0.46, 0.02]),
                                  "c": np.array([0.79, 0.39, 0.02])}, 0.03, ws)
    assert len(out) == 2 and "y 0.460 m not in" in out[0] and "beyond the reach" in out[1]


# ---- against the running graph ---------------------------------------------------------------
def assert_refused(cell: Cell, case: str, request: Rearrange.Request, *expected: str) -> None:
    reply, seconds = cell.rearrange(request, ANSWER_S + 5.0)
    MESSAGES[case] = f"{reply.message} ({seconds:.1f} s)"
    assert not reply.success
    for part in expected:
        assert part in reply.message, reply.message
    assert seconds < ANSWER_S, f"{case}: answered after {seconds:.1f} s"
    assert reply.steps == 0 and not reply.decisions


CAMERA = config.cell().camera
BAD = bad_requests(CAMERA.width, CAMERA.height)


@pytest.mark.parametrize("bad", BAD, ids=[b.name for b in BAD])
def test_bad_goal_images_are_refused(cell, bad):
    assert_refused(cell, bad.name, bad.make(*cell.goals["valid"]), *bad.expected)


def test_goal_of_the_empty_scene(cell):
    assert_refused(cell, "empty_scene_goal", goal_request(*cell.goals["empty"]),
                   "no objects found in the goal image")


def test_goal_with_more_objects_than_the_scene(cell):
    cell.load("one", "start")
    try:
        reply, seconds = cell.rearrange(goal_request(*cell.goals["valid"]), ANSWER_S + 5.0)
    finally:
        cell.load("valid", "start")
    MESSAGES["more_objects_than_scene"] = f"{reply.message} ({seconds:.1f} s)"
    assert not reply.success and seconds < ANSWER_S
    assert "the scene shows 1 objects but the goal 2" in reply.message
    assert reply.steps == 0


def test_goal_outside_the_workspace(cell):
    assert_refused(cell, "goal_outside_workspace", goal_request(*cell.goals["outside"]),
                   "goal outside the workspace", "y 0.46")


def test_infeasible_goal(cell):
    """The shelf needs its own empty-scene model; the tabletop's is restored afterwards."""
    try:
        cell.capture_background("infeasible")
        cell.load("infeasible", "goal")
        goal = cell.frame()
        cell.load("infeasible", "start")
        assert_refused(cell, "infeasible_goal", goal_request(*goal), "infeasible goal",
                       "more than the gripper grasps", "higher, on another level")
    finally:
        cell.capture_background("valid")
        cell.load("valid", "start")


def test_still_serves_a_valid_request_without_an_actor(cell):
    """After every refusal: a valid goal is perceived, its first decision is published, and
    with no actor on the graph the episode ends with that said, not with a hang."""
    assert not cell.actor_on_graph(), "an actor action server is on this module's graph " \
        "before the actor was started: a node another test left behind?"
    cell.decisions.clear()
    reply, seconds = cell.rearrange(goal_request(*cell.goals["valid"]), 20.0)
    MESSAGES["valid_request_no_actor"] = f"{reply.message} ({seconds:.1f} s)"
    assert wait_for(lambda: len(cell.decisions) >= 1, 2.0), "no decision published"
    first = cell.decisions[0]
    assert first.step == 0 and first.action in (Decision.ACTION_PUSH,
                                                Decision.ACTION_PICK_PLACE)
    assert [(d.object_id, d.action) for d in reply.decisions] == [(first.object_id,
                                                                  first.action)]
    assert not reply.success and reply.message == "fatal: the actor is not available"


def actor_answers(cell: Cell, timeout: float) -> bool:
    """Whether the actor answers a dry run: its action shows on the graph as soon as the node
    exists, but goals are only served once it has loaded its models and spins."""
    client = cell.actor_client
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not client.wait_for_server(timeout_sec=1.0):
            continue
        goal = ExecuteDecision.Goal(dry_run=True)
        goal.decision.object_id = "none"
        sent = client.send_goal_async(goal)
        if wait_for(sent.done, 2.0) and sent.result().accepted:
            result = sent.result().get_result_async()
            return wait_for(result.done, 10.0)
    return False


def test_actor_killed_during_a_decision(cell, tmp_path):
    """The real actor starts executing the first decision and is killed (SIGKILL): the
    episode must end with a fatal message within the actor timeout, not wait forever."""
    cell.decisions.clear()
    cell.actor_status.clear()
    with running("actor_node", "actor", log=tmp_path / "actor.log") as actor:
        assert actor_answers(cell, 90.0), "the actor did not come up"
        cell.actor_status.clear()
        done, future, _ = call_async(cell.probe.node, Rearrange, NAMES.rearrange_service,
                                     goal_request(*cell.goals["valid"]))
        wait_for(lambda: done.is_set() or GoalStatus.STATUS_EXECUTING in
                 cell.actor_status.values(), 30.0)
        assert not done.is_set(), f"the episode ended first: {future.result().message}"
        assert GoalStatus.STATUS_EXECUTING in cell.actor_status.values(), \
            "the actor never executed a decision"
        os.killpg(actor.pid, signal.SIGKILL)
        killed = time.monotonic()
        sent = len(cell.decisions)  # a refused decision before it (no motion) is no failure
        assert done.wait(TIMEOUTS["actor_timeout_s"] + 5.0), "/rearrange hung on a dead actor"
    reply, after_kill = future.result(), time.monotonic() - killed
    MESSAGES["actor_killed"] = f"{reply.message} ({after_kill:.1f} s after the kill)"
    assert not reply.success and reply.message.startswith("fatal: the actor")
    # Nothing after the first decision the dead actor does not answer: the one it died on,
    # or, where it had just refused one (no motion), the next, sent as it died.
    assert sent >= 1 and len(reply.decisions) in (sent, sent + 1)
    assert after_kill < TIMEOUTS["actor_timeout_s"] + 1.0
    # The failed episode leaves the robot stopped: the arm comes to rest (the segment it was
    # sent finishes or is cancelled) and stays there, with nothing commanding it any more.
    assert wait_for(lambda: cell.arm_speed < 0.01, 20.0), \
        f"the arm still moves at {cell.arm_speed:.3f} rad/s after the failed episode"
    time.sleep(2.0)
    assert cell.arm_speed < 0.01, f"the arm moved again ({cell.arm_speed:.3f} rad/s)"


def test_camera_stopped(cell):
    """sim_bridge (the camera) is killed: the goal is still perceived (it comes with the
    request), but no observation of the cell follows, and the answer says so in time."""
    sim = cell.process("sim_bridge")
    os.killpg(sim.pid, signal.SIGKILL)
    sim.wait(timeout=10)
    time.sleep(1.0)  # a frame perception was still working on is not a live camera
    reply, seconds = cell.rearrange(goal_request(*cell.goals["valid"]),
                                    TIMEOUTS["observation_timeout_s"] + 10.0)
    MESSAGES["camera_stopped"] = f"{reply.message} ({seconds:.1f} s)"
    assert not reply.success and "no observation from perception within 4 s" in reply.message
    # the goal image is perceived first (up to goal_timeout_s; the answer once came 3.4 s
    # past the observation timeout in CI), then the observation waited for: an answer after
    # both, not a hang
    assert seconds < TIMEOUTS["goal_timeout_s"] + TIMEOUTS["observation_timeout_s"] + 2.0
