"""The project's own interfaces cross DDS on localhost: a service carrying a full
640x480 rgb8 + 16UC1 image pair, and an action with feedback."""

import hashlib
import threading
import time

import numpy as np
from rclpy.action import ActionClient, ActionServer
from sensor_msgs.msg import Image

from rearrange_interfaces.action import ExecuteDecision
from rearrange_interfaces.msg import Decision
from rearrange_interfaces.srv import Rearrange
from tests.ros_fixtures import ros_nodes

W, H = 640, 480


def _image(array: np.ndarray, encoding: str) -> Image:
    msg = Image()
    msg.height, msg.width = array.shape[:2]
    msg.encoding = encoding
    msg.step = array.strides[0]
    msg.data = array.tobytes()
    return msg


def _digest(msg: Image) -> str:
    return f"{msg.encoding}:{msg.width}x{msg.height}:{hashlib.sha256(bytes(msg.data)).hexdigest()}"


def test_service_round_trips_an_rgbd_pair():
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.integers(0, 3000, (H, W), dtype=np.uint16)

    def handle(request, response):
        response.success = True
        response.message = _digest(request.goal_color) + "|" + _digest(request.goal_depth)
        response.steps = request.max_steps
        return response

    with ros_nodes("roundtrip_server", "roundtrip_client") as (server, client_node):
        server.create_service(Rearrange, "/test_rearrange", handle)
        client = client_node.create_client(Rearrange, "/test_rearrange")
        assert client.wait_for_service(timeout_sec=10.0), "service never appeared on localhost"
        request = Rearrange.Request()
        request.goal_color = _image(color, "rgb8")
        request.goal_depth = _image(depth, "16UC1")
        request.max_steps = 7
        future = client.call_async(request)
        deadline = time.monotonic() + 10.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert future.done(), "no response within 10 s"
        response = future.result()
    assert response.success and response.steps == 7
    assert response.message == _digest(request.goal_color) + "|" + _digest(request.goal_depth)
    assert request.goal_color.step == W * 3 and request.goal_depth.step == W * 2


def test_action_round_trips_with_feedback():
    phases = ["planning", "approach", "push"]

    def execute(goal_handle):
        for i, phase in enumerate(phases):
            feedback = ExecuteDecision.Feedback(phase=phase, progress=(i + 1) / len(phases))
            goal_handle.publish_feedback(feedback)
            time.sleep(0.05)
        goal_handle.succeed()
        decision = goal_handle.request.decision
        message = f"{decision.action} {decision.object_id}"
        return ExecuteDecision.Result(success=True, message=message)

    seen: list[str] = []
    done = threading.Event()
    with ros_nodes("action_server", "action_client") as (server, client_node):
        ActionServer(server, ExecuteDecision, "/test_execute", execute)
        client = ActionClient(client_node, ExecuteDecision, "/test_execute")
        assert client.wait_for_server(timeout_sec=10.0), "action server never appeared"
        goal = ExecuteDecision.Goal()
        goal.decision.object_id = "obj_3"
        goal.decision.action = Decision.ACTION_PUSH
        send = client.send_goal_async(
            goal, feedback_callback=lambda fb: seen.append(fb.feedback.phase))
        results = []

        def on_accepted(future):
            handle = future.result()
            assert handle.accepted
            handle.get_result_async().add_done_callback(
                lambda f: (results.append(f.result().result), done.set()))

        send.add_done_callback(on_accepted)
        assert done.wait(timeout=10.0), "no action result within 10 s"
    assert results[0].success and results[0].message == "push obj_3"
    assert seen == phases
