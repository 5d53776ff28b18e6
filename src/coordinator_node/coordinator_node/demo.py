"""make demo: a full rearrangement in the simulated cell through the ROS node graph.

Brings up sim_bridge, perception, actor and coordinator as separate processes; samples a
task (5 test objects on the table by default); shows perception the empty cell; captures the
goal image from the camera topics; resets the cell to the start; records camera, camera info,
joint states and decisions to an MCAP bag; calls /rearrange through rearrange_client (each
decision is printed as it is published); ends with success, steps, planning cost, per-object
errors (perceived, and the simulator's ground truth) and writes before / goal / after PNGs.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_srvs.srv import Trigger

from coordinator_node.bags import BagRecorder
from coordinator_node.bringup import executable_path, graph_nodes, running_graph
from rearrange_common import config
from rearrange_common.ros_images import depth_to_metres, image_to_numpy, numpy_to_image
from rearrange_interfaces.msg import Decision
from rearrange_interfaces.srv import GetGroundTruth, LoadTask


class Probe:
    """The demo's own node: task loading, frame capture and bag recording."""

    def __init__(self) -> None:
        self.names = config.cell().ros
        self.ctx = Context()
        rclpy.init(context=self.ctx)
        self.node = Node("demo", context=self.ctx)
        self._frames: dict[str, Image] = {}
        self._lock = threading.Lock()
        for key, topic in (("color", self.names.color_topic), ("depth", self.names.depth_topic)):
            self.node.create_subscription(Image, topic, self._keeper(key),
                                          qos_profile_sensor_data)
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _keeper(self, key: str):
        def keep(msg: Image) -> None:
            with self._lock:
                self._frames[key] = msg
        return keep

    def call(self, srv_type, name: str, request, timeout: float = 60.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=10.0):
            raise RuntimeError(f"{name} is not available")
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            raise RuntimeError(f"{name} did not answer within {timeout:.0f} s")
        return future.result()

    def frame(self, after: float, timeout: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
        """The first colour + depth pair with one stamp, published after wall time ``after``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                c, d = self._frames.get("color"), self._frames.get("depth")
            if c and d and c.header.stamp == d.header.stamp and \
                    c.header.stamp.sec + c.header.stamp.nanosec * 1e-9 > after:
                return image_to_numpy(c, ("rgb8",)), depth_to_metres(d)
            time.sleep(0.05)
        raise RuntimeError(f"no camera frame within {timeout:.0f} s")

    def frame_messages(self, timeout: float = 10.0) -> tuple[Image, Image]:
        """The next frame as the D415 driver sends it: rgb8 and 16UC1 millimetres (a goal
        image pair for /rearrange)."""
        color, depth = self.frame(time.time(), timeout)
        return numpy_to_image(color, "rgb8"), numpy_to_image(
            np.round(depth * 1000).astype(np.uint16), "16UC1")

    def load(self, task_file: Path, state: str) -> None:
        reply = self.call(LoadTask, self.names.load_task_service,
                          LoadTask.Request(task_file=str(task_file), state=state))
        if not reply.success:
            raise RuntimeError(reply.message)
        time.sleep(0.3)

    def capture_background(self, task_file: Path) -> str:
        """Show perception the task's empty cell and have it build its empty-scene model;
        returns perception's message."""
        self.load(task_file, "empty")
        reply = self.call(Trigger, self.names.capture_background_service, Trigger.Request())
        if not reply.success:
            raise RuntimeError(f"empty-scene capture failed: {reply.message}")
        return reply.message

    def close(self) -> None:
        self.executor.shutdown()
        self.thread.join(timeout=10)
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def save_pngs(out: Path, name: str, color: np.ndarray, depth: np.ndarray) -> Path:
    cv2.imwrite(str(out / f"{name}.png"), cv2.cvtColor(color, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(out / f"{name}_depth.png"), np.round(depth * 1000).astype(np.uint16))
    return out / f"{name}.png"


def tilt_from_goal(task, truth) -> dict[str, float]:
    """Per object of the ground-truth answer, the angle (degrees) between its up axis now and
    in its goal pose: the paper's success reads positions only, and an object knocked onto
    its side within tau of its goal counts as placed."""
    from sim_bridge.tasks import up_turn_deg

    goals = {o.id: o.goal for o in task.objects}
    out = {}
    for name, pose in zip(truth.object_ids, truth.poses, strict=True):
        if name in goals:
            q = (pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w)
            out[name] = round(up_turn_deg(goals[name][3:], q), 1)
    return out


def run_demo(scene: str, objects: int, seed: int, out: Path, rtf: float) -> dict:
    from coordinator_node.benchmark_tasks import sample_achievable_task

    out.mkdir(parents=True, exist_ok=True)
    t_start = time.monotonic()
    task = sample_achievable_task(scene, objects, seed)  # as the benchmark poses them
    task_file = out / "task.json"
    task.save(task_file)
    print(f"[demo] task: {scene}, {objects} test objects, seed {seed} -> {task_file}")
    specs = graph_nodes(sim_params=(f"real_time_factor:={rtf}",),
                        actor_params=(f"real_time_factor:={rtf}",))
    summary: dict = {"scene": scene, "objects": objects, "seed": seed}
    with running_graph(specs, out / "logs"):
        probe = Probe()
        try:
            print(f"[demo] perception: {probe.capture_background(task_file)}")
            probe.load(task_file, "goal")
            goal = save_pngs(out, "goal", *probe.frame(time.time()))
            probe.load(task_file, "start")
            save_pngs(out, "before", *probe.frame(time.time()))
            print(f"[demo] goal image {goal}; the cell is reset to the start")
            if (out / "bag").exists():  # the previous run's: this folder is the demo's own
                shutil.rmtree(out / "bag")
            recorder = BagRecorder(probe.node, out / "bag", {
                probe.names.color_topic: Image, probe.names.depth_topic: Image,
                probe.names.camera_info_topic: CameraInfo,
                probe.names.joint_states_topic: JointState,
                probe.names.decision_topic: Decision})
            client = [executable_path("coordinator_node", "rearrange_client"),
                      "--goal-color", str(out / "goal.png"),
                      "--goal-depth", str(out / "goal_depth.png"),
                      "--json", str(out / "result.json")]
            code = subprocess.call(client, env=os.environ.copy())
            summary["bag_messages"] = recorder.close()
            save_pngs(out, "after", *probe.frame(time.time()))
            truth = probe.call(GetGroundTruth, probe.names.ground_truth_service,
                               GetGroundTruth.Request())
        finally:
            probe.close()
    result = json.loads((out / "result.json").read_text()) if (out / "result.json").is_file() \
        else {"success": False, "message": f"rearrange_client exited with {code}"}
    summary.update(result)
    summary["ground_truth"] = {"success": truth.task_success, "errors": dict(zip(
        truth.object_ids, [round(e, 4) for e in truth.errors], strict=True)),
        "tilted_deg": tilt_from_goal(task, truth)}
    summary["wall_seconds"] = round(time.monotonic() - t_start, 1)
    summary["pngs"] = {k: str(out / f"{k}.png") for k in ("before", "goal", "after")}
    summary["bag"] = str(out / "bag")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    gt = summary["ground_truth"]
    print(f"[demo] ground truth: {'success' if gt['success'] else 'FAILED'}; errors (cm): "
          + ", ".join(f"{k} {v * 100:.1f}" for k, v in gt["errors"].items()))
    limit = config.task().success.report_tilt_deg
    turned = {k: v for k, v in gt["tilted_deg"].items() if v > limit}
    if turned:  # success is the paper's (positions); a knocked-over object still shows here
        print(f"[demo] note: standing turned from its goal's upright by more than {limit:.0f} "
              "deg: " + ", ".join(f"{k} {v:.0f} deg" for k, v in turned.items()))
    print(f"[demo] {summary['wall_seconds']} s; before/goal/after PNGs and the bag in {out}")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="tabletop",
                        choices=["tabletop", "shelf", "bins", "pantry", "novel"])
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("out/demo"))
    parser.add_argument("--real-time-factor", type=float, default=1.0)
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    try:
        summary = run_demo(args.scene, args.objects, args.seed, args.out,
                           args.real_time_factor)
    except (RuntimeError, TimeoutError, FileNotFoundError) as err:
        print(f"[demo] failed: {err}", file=sys.stderr)
        return 1
    return 0 if summary.get("ground_truth", {}).get("success") else 1


if __name__ == "__main__":
    sys.exit(main())
