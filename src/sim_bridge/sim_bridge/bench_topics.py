"""Benchmark: the camera topic rate the sim_bridge node delivers to a subscriber on localhost.

Starts the node as its own process (as `ros2 run sim_bridge sim_bridge` would), subscribes to
the colour, depth and camera_info topics with sensor-data QoS, and reports received frames per
second and how many colour frames have a depth frame with the same stamp.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image

from rearrange_common import config


def _node_executable() -> str:
    from ament_index_python.packages import get_package_prefix

    return str(Path(get_package_prefix("sim_bridge")) / "lib" / "sim_bridge" / "sim_bridge")


def _when_done(event: threading.Event):
    """A goal-response callback that sets ``event`` once the goal's result arrives."""
    return lambda f: f.result().get_result_async().add_done_callback(lambda _: event.set())


def _swing_arm(node: Node, names, robot, stop: threading.Event) -> None:
    """Keep the arm moving (joint 1 back and forth) so every frame must be rendered anew."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    from rearrange_common.action_client import SafeActionClient
    from rearrange_interfaces.action import FollowJointTrajectory

    client = SafeActionClient(node, FollowJointTrajectory, names.trajectory_action)
    if not client.wait_for_server(timeout_sec=20.0):
        raise RuntimeError("no trajectory action server")
    home = list(robot.home)  # the node starts the arm at home
    start, target = home[0], home[0] + 0.3
    while not stop.is_set():
        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = list(robot.joint_names)
        for k in range(1, 21):
            s = k / 20
            q = list(home)
            q[0] = start + (target - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)
            t = 2.0 * s
            goal.trajectory.points.append(JointTrajectoryPoint(
                positions=q, time_from_start=Duration(sec=int(t), nanosec=int(t % 1 * 1e9))))
        client.send_goal_async(goal).add_done_callback(_when_done(done := threading.Event()))
        done.wait(timeout=10.0)
        start, target = target, 2 * home[0] - target


def bench_topic_rate(seconds: float = 10.0, warmup: float = 30.0,
                     real_time_factor: float = 1.0, moving: bool = False,
                     renderer: str | None = None) -> dict:
    """Frames per second received on each camera topic over ``seconds``; with ``moving``,
    the arm swings all the time so no frame can reuse the previous render."""
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    names = config.cell().ros
    renderer = renderer or config.sim().render.bridge_renderer
    proc = subprocess.Popen([_node_executable(), "--ros-args",
                             "-p", f"real_time_factor:={real_time_factor}",
                             "-p", f"renderer:={renderer}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node("bench_topic_rate", context=ctx)
    stamps: dict[str, list[tuple[float, tuple[int, int]]]] = {"color": [], "depth": [], "info": []}

    def recorder(key: str):
        return lambda msg: stamps[key].append(
            (time.monotonic(), (msg.header.stamp.sec, msg.header.stamp.nanosec)))

    node.create_subscription(Image, names.color_topic, recorder("color"), qos_profile_sensor_data)
    node.create_subscription(Image, names.depth_topic, recorder("depth"), qos_profile_sensor_data)
    node.create_subscription(CameraInfo, names.camera_info_topic, recorder("info"),
                             qos_profile_sensor_data)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + warmup
        while not stamps["color"] and time.monotonic() < deadline:
            time.sleep(0.05)
        if not stamps["color"]:
            raise RuntimeError(f"no camera frame within {warmup} s of starting the node")
        stop = threading.Event()
        swinger = None
        if moving:
            swinger = threading.Thread(target=_swing_arm, args=(node, names, config.cell().robot,
                                                                stop), daemon=True)
            swinger.start()
            time.sleep(2.0)
        t0 = time.monotonic()
        time.sleep(seconds)
        t1 = time.monotonic()
        stop.set()
        if swinger is not None:
            swinger.join(timeout=15)
    finally:
        executor.shutdown()
        spinner.join(timeout=10)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    window = {k: [s for t, s in v if t0 <= t <= t1] for k, v in stamps.items()}
    depth_stamps = set(window["depth"])
    paired = sum(1 for s in window["color"] if s in depth_stamps)
    return {
        "seconds": round(t1 - t0, 2),
        "color_hz": round(len(window["color"]) / (t1 - t0), 2),
        "depth_hz": round(len(window["depth"]) / (t1 - t0), 2),
        "camera_info_hz": round(len(window["info"]) / (t1 - t0), 2),
        "color_frames_with_same_stamp_depth": round(paired / max(1, len(window["color"])), 3),
        "configured_hz": config.cell().camera.rate_hz,
        "arm_moving": moving,
        "renderer": renderer,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--renderers", default="tiny,egl",
                        help="comma-separated PyBullet renderers to measure")
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args(argv)
    result = {}
    for renderer in args.renderers.split(","):
        for moving in (False, True):
            key = f"{renderer}_{'arm_moving' if moving else 'static'}"
            result[key] = bench_topic_rate(args.seconds, moving=moving, renderer=renderer)
    print(json.dumps(result, indent=2))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
