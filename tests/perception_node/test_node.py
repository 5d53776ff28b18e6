"""The perception node on localhost: published D415 frames in, Observation messages out.

The node runs as its own process (as `ros2 run perception_node perception` would start it);
this test publishes the rendered frames of a bins scene on the contract's camera topics with
sensor-data QoS, has the node take the empty cell as its background, and checks the
observation of the start frame, and that the goal service refuses a wrong encoding.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from rearrange_common import config
from rearrange_common.ros_images import camera_info_msg, numpy_to_image
from rearrange_interfaces.msg import Observation
from rearrange_interfaces.srv import ObserveGoal
from sim_bridge.camera import SimCamera
from tests.node_process import running
from tests.ros_fixtures import ros_nodes

NAMES = config.cell().ros


class FramePublisher:
    """Publishes one colour/depth pair (same stamp) and camera_info at a few Hz, like the
    camera driver; which depth is sent can be switched (empty cell, then the scene)."""

    def __init__(self, node, info: dict, color: np.ndarray, depth_m: np.ndarray) -> None:
        self.node, self.info = node, info
        qos = qos_profile_sensor_data
        self.pubs = (node.create_publisher(Image, NAMES.color_topic, qos),
                     node.create_publisher(Image, NAMES.depth_topic, qos),
                     node.create_publisher(CameraInfo, NAMES.camera_info_topic, qos))
        self.set_frame(color, depth_m)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def set_frame(self, color: np.ndarray, depth_m: np.ndarray) -> None:
        self.frame = (color, SimCamera.depth_to_uint16_mm(depth_m))

    def _run(self) -> None:
        while not self._stop.is_set():
            stamp = self.node.get_clock().now().to_msg()
            color, depth = self.frame
            self.pubs[2].publish(camera_info_msg(self.info, stamp))
            self.pubs[0].publish(numpy_to_image(color, "rgb8", stamp, "camera_color_optical_frame"))
            self.pubs[1].publish(numpy_to_image(depth, "16UC1", stamp,
                                                "camera_color_optical_frame"))
            time.sleep(0.2)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def _call(node, srv_type, name: str, request, timeout: float = 60.0):
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=60.0), f"{name} not available"
    future = client.call_async(request)
    deadline = time.monotonic() + timeout
    while not future.done() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert future.done(), f"{name}: no answer within {timeout} s"
    return future.result()


@pytest.fixture(scope="module")
def perception_process(tmp_path_factory):
    log = tmp_path_factory.mktemp("perception") / "perception.log"
    with running("perception_node", "perception", log=log) as proc:
        yield proc, log


def test_published_frame_becomes_an_observation(bins_scene, perception_process):
    proc, log = perception_process
    info = bins_scene.sim_camera.camera_info()
    frame = bins_scene.frame
    with ros_nodes("perception_test") as (node,):
        got: list[Observation] = []
        node.create_subscription(Observation, NAMES.observation_topic, got.append, 5)
        publisher = FramePublisher(node, info, frame.color, bins_scene.empty[0])
        try:
            reply = _call(node, Trigger, NAMES.capture_background_service, Trigger.Request())
            assert reply.success, f"{reply.message}\n{log.read_text()}"
            assert "constraints" in reply.message
            publisher.set_frame(frame.color, frame.depth)
            switched = node.get_clock().now().nanoseconds * 1e-9

            def fresh() -> list[Observation]:  # observations of frames sent after the switch
                return [o for o in got if o.header.stamp.sec + o.header.stamp.nanosec * 1e-9
                        > switched]

            deadline = time.monotonic() + 60.0
            while time.monotonic() < deadline and not fresh():
                time.sleep(0.1)
            assert proc.poll() is None, log.read_text()
            assert fresh(), f"no observation of the scene; node log:\n{log.read_text()}"
            obs = fresh()[0]
            assert len(obs.objects) == len(bins_scene.task.objects)
            assert len(obs.constraints) >= 1
            for o in obs.objects:
                assert len(o.shape_code) == 12 and len(o.match_features) == 10
                assert len(o.points) % 3 == 0 and len(o.points) > 0
                assert np.isfinite([o.centroid.x, o.centroid.y, o.centroid.z]).all()

            bad = ObserveGoal.Request()
            bad.color = numpy_to_image(frame.color[..., 0].copy(), "mono8")
            bad.depth = numpy_to_image(SimCamera.depth_to_uint16_mm(frame.depth), "16UC1")
            answer = _call(node, ObserveGoal, NAMES.observe_goal_service, bad)
            assert not answer.success
            assert "mono8" in answer.message, answer.message

            good = ObserveGoal.Request()
            good.color = numpy_to_image(frame.color, "rgb8")
            good.depth = numpy_to_image(SimCamera.depth_to_uint16_mm(frame.depth), "16UC1")
            answer = _call(node, ObserveGoal, NAMES.observe_goal_service, good)
            assert answer.success, answer.message
            assert len(answer.observation.objects) == len(bins_scene.task.objects)
        finally:
            publisher.stop()
