"""The perception node: camera topics in, Observation messages out; goal images on request.

Subscribes to the realsense2_camera colour, aligned depth and camera_info topics with
sensor-data QoS and pairs them by stamp (exact, or within ``sync_tolerance_s``; message_filters
is not installable here). The newest complete triple is perceived on a worker thread (older
ones are dropped: perception takes ~0.1 s) and published as rearrange_interfaces/Observation.
Serves ObserveGoal for a given goal frame, and the std_srvs/Trigger service
/perception/capture_background that takes the next frames as the empty-cell model (the
constraints come from it). All the work is in perception_node.pipeline; this file converts
messages.
"""

from __future__ import annotations

import array
import threading
from collections import deque

import numpy as np
from geometry_msgs.msg import Point, Vector3
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from perception_node.frames import CameraModel, PerceptionError
from perception_node.pipeline import Observation as CoreObservation
from perception_node.pipeline import Perception
from rearrange_common import config
from rearrange_common.node_main import spin_node, unless_shut_down
from rearrange_common.ros_images import ImageError, depth_to_metres, image_to_numpy
from rearrange_interfaces.msg import ConstraintObservation, ObjectObservation, Observation
from rearrange_interfaces.srv import ObserveGoal


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _flat(points: np.ndarray, max_points: int = 4000) -> array.array:
    """x y z of up to ``max_points`` points (every k-th) as a float32 array for the message."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    if len(pts) > max_points:
        pts = pts[:: int(np.ceil(len(pts) / max_points))]
    return array.array("f", pts.tobytes())


def observation_msg(obs: CoreObservation, header) -> Observation:
    msg = Observation()
    msg.header = header
    msg.latency_ms = float(obs.latency_ms)
    for o in obs.objects:
        msg.objects.append(ObjectObservation(
            id=o.id, centroid=Point(x=float(o.centroid[0]), y=float(o.centroid[1]),
                                    z=float(o.centroid[2])),
            extents=Vector3(x=float(o.extents[0]), y=float(o.extents[1]),
                            z=float(o.extents[2])),
            shape_code=[float(v) for v in o.shape_code],
            match_features=[float(v) for v in o.match_features], pixel_count=o.pixel_count,
            points=_flat(o.points)))
    for c in obs.constraints:
        msg.constraints.append(ConstraintObservation(
            id=c.id, kind=c.kind, centroid=Point(x=float(c.centroid[0]), y=float(c.centroid[1]),
                                                 z=float(c.centroid[2])),
            extents=Vector3(x=float(c.extents[0]), y=float(c.extents[1]),
                            z=float(c.extents[2])),
            shape_code=[float(v) for v in c.shape_code], points=_flat(c.points)))
    return msg


def frame_arrays(color_msg: Image, depth_msg: Image) -> tuple[np.ndarray, np.ndarray]:
    """rgb8/bgr8 colour and 16UC1/32FC1 depth as arrays; raises ImageError with the reason."""
    color = image_to_numpy(color_msg, allowed=("rgb8", "bgr8"))
    depth = depth_to_metres(depth_msg)
    if color.shape[:2] != depth.shape:
        raise ImageError(f"colour is {color.shape[1]}x{color.shape[0]} but depth is "
                         f"{depth.shape[1]}x{depth.shape[0]}")
    return color, depth


class PerceptionNode(Node):
    def __init__(self) -> None:
        super().__init__("perception")
        names = config.cell().ros
        self.declare_parameter("sync_tolerance_s", 0.02)
        self.declare_parameter("background_frames", 3)
        self.declare_parameter("publish_observations", True)
        self.tolerance = float(self.get_parameter("sync_tolerance_s").value)
        self.core = Perception()
        # The worker, the goal service and the background capture all use the core; a frame
        # perceived while the background is being replaced would mix the two models.
        self._core_lock = threading.Lock()
        self._lock = threading.Condition()
        self._colors: deque[Image] = deque(maxlen=5)
        self._depths: deque[Image] = deque(maxlen=5)
        self._info: CameraInfo | None = None
        self._pending: tuple[Image, Image, CameraInfo] | None = None
        self._background_wanted = 0
        self._background_depths: list[np.ndarray] = []
        self._background_done = threading.Event()
        self._closed = threading.Event()

        sensors = ReentrantCallbackGroup()
        self.create_subscription(Image, names.color_topic, self._on_color,
                                 qos_profile_sensor_data, callback_group=sensors)
        self.create_subscription(Image, names.depth_topic, self._on_depth,
                                 qos_profile_sensor_data, callback_group=sensors)
        self.create_subscription(CameraInfo, names.camera_info_topic, self._on_info,
                                 qos_profile_sensor_data, callback_group=sensors)
        self.obs_pub = self.create_publisher(Observation, names.observation_topic, 5)
        self.create_service(ObserveGoal, names.observe_goal_service, self.observe_goal,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(Trigger, names.capture_background_service, self.capture_background,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._worker = threading.Thread(target=self._work, daemon=True)
        self._worker.start()
        self.get_logger().info("perception ready")

    # ---- synchronisation --------------------------------------------------------------------
    def _on_info(self, msg: CameraInfo) -> None:
        self._info = msg

    def _on_color(self, msg: Image) -> None:
        with self._lock:
            self._colors.append(msg)
            self._pair()

    def _on_depth(self, msg: Image) -> None:
        with self._lock:
            self._depths.append(msg)
            self._pair()

    def _pair(self) -> None:
        """Newest colour/depth pair within the stamp tolerance becomes the pending frame."""
        if self._info is None:
            return
        for c in reversed(self._colors):
            for d in reversed(self._depths):
                if abs(_stamp_s(c) - _stamp_s(d)) <= self.tolerance:
                    self._pending = (c, d, self._info)
                    self._colors.clear()
                    self._depths.clear()
                    self._lock.notify_all()
                    return

    def _work(self) -> None:
        while not self._closed.is_set():
            with self._lock:
                while self._pending is None and not self._closed.is_set():
                    self._lock.wait(0.5)
                frame, self._pending = self._pending, None
            if frame is None:
                continue
            try:
                with unless_shut_down(self):
                    self._process(*frame)
            except (ImageError, PerceptionError) as err:
                self.get_logger().warn(f"frame dropped: {err}", throttle_duration_sec=5.0)

    def _process(self, color_msg: Image, depth_msg: Image, info: CameraInfo) -> None:
        color, depth = frame_arrays(color_msg, depth_msg)
        if self._background_wanted > 0:
            self._background_depths.append(depth)
            self._background_wanted -= 1
            if self._background_wanted == 0:
                self._background_done.set()
            return
        if not self.get_parameter("publish_observations").value:
            return
        with self._core_lock:
            obs = self.core.observe(color, depth, info)
        self.obs_pub.publish(observation_msg(obs, color_msg.header))

    # ---- services ---------------------------------------------------------------------------
    def observe_goal(self, request: ObserveGoal.Request, response: ObserveGoal.Response):
        try:
            color, depth = frame_arrays(request.color, request.depth)
            info = request.camera_info if request.camera_info.width else None
            with self._core_lock:
                obs = self.core.observe(color, depth, info)
            if not obs.objects:
                raise PerceptionError("no objects found in the goal image")
            response.observation = observation_msg(obs, request.color.header)
            response.success = True
            response.message = f"{len(obs.objects)} objects, {len(obs.constraints)} constraints"
        except (ImageError, PerceptionError) as err:
            response.success, response.message = False, str(err)
        return response

    def capture_background(self, _request, response):
        frames = int(self.get_parameter("background_frames").value)
        self._background_depths = []
        self._background_done.clear()
        self._background_wanted = frames
        if not self._background_done.wait(timeout=10.0):
            self._background_wanted = 0
            response.success, response.message = False, "no camera frames within 10 s"
            return response
        try:
            camera = CameraModel.from_camera_info(self._info)
            with self._core_lock:
                self.core.camera = camera
                self.core.set_background(self._background_depths)
        except PerceptionError as err:
            response.success, response.message = False, f"background rejected: {err}"
            return response
        kinds = [c.kind for c in self.core._constraints]
        response.success = True
        response.message = f"empty-scene model from {frames} frames: {len(kinds)} constraints " \
                           f"({', '.join(kinds)})"
        return response

    def destroy_node(self) -> None:
        self._closed.set()
        with self._lock:
            self._lock.notify_all()
        self._worker.join(timeout=5)
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    spin_node(PerceptionNode, "perception", 4, args)


if __name__ == "__main__":
    main()
