"""record_regression [--name NAME ...] [--out DIR] [--weights PT]: rewrite the regression bags.

Each case runs a short task in the simulated cell through the whole node graph (sim_bridge,
perception, actor, coordinator) and writes a small rosbag2 MCAP bag (zstd-compressed) to
``DIR/<name>/`` holding only what a replay needs and a reader can check:

- the camera frames (colour rgb8, aligned depth 16UC1, camera_info) of the empty cell that
  perception's background model was taken from, and of every frame a decision was taken on
  (the coordinator stamps each decision with its frame's stamp), on the camera topics;
- the goal image pair on ``/regression/goal/{color,depth,camera_info}``;
- /joint_states at 2 Hz and every /coordinator/decision.

``regression.json`` beside the bag says what made it (task, weights and their digest, the
actor's outcome per step, the reply) so the replay test (tests/coordinator_node/
test_bag_replay.py) can feed the same frames and outcomes back and compare decisions. With no
``--name`` every case of ``CASES`` is rewritten: one command after the weights change.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections import OrderedDict
from dataclasses import asdict, dataclass
from pathlib import Path

from action_msgs.msg import GoalStatus, GoalStatusArray
from rcl_interfaces.msg import Log
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from sensor_msgs.msg import CameraInfo, Image, JointState

from coordinator_node.bags import read_bag, typestore
from rearrange_common import config
from rearrange_interfaces.msg import Decision

GOAL_TOPICS = {"color": "/regression/goal/color", "depth": "/regression/goal/depth",
               "info": "/regression/goal/camera_info"}
SIDECAR = "regression.json"
ROOT = Path(os.environ.get("REARRANGE_ROOT", Path(__file__).resolve().parents[3])).resolve()
DEFAULT_OUT = ROOT / "tests" / "data" / "bags"
JOINT_STATES_PERIOD_S = 0.5


@dataclass(frozen=True)
class RegressionCase:
    """One shipped bag: a sampled task (test objects) and how many decisions to record."""

    name: str
    scene: str
    objects: int
    seed: int
    steps: int


CASES = (
    RegressionCase("tabletop_3", "tabletop", 3, 11, 3),
    RegressionCase("shelf_3", "shelf", 3, 12, 2),
)


def header_stamp_ns(raw: bytes) -> int:
    """The header stamp of a serialized message whose first field is std_msgs/Header, read
    from the CDR bytes (4-byte encapsulation, then int32 sec, uint32 nanosec), so 1.5 MB
    frames need not be deserialized just to be paired."""
    endian = "<" if raw[1] == 1 else ">"
    sec, nsec = struct.unpack_from(f"{endian}iI", raw, 4)
    return sec * 1_000_000_000 + nsec


def file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def camera_topics() -> dict[str, str]:
    names = config.cell().ros
    return {"color": names.color_topic, "depth": names.depth_topic,
            "info": names.camera_info_topic}


# ---- reading a shipped bag -------------------------------------------------------------------
@dataclass
class RegressionBag:
    """A shipped regression bag, grouped for replay: frames are {color, depth, info} raw CDR
    keyed by their header stamp (ns)."""

    path: Path
    meta: dict
    goal: dict[str, bytes]
    frames: dict[int, dict[str, bytes]]
    decisions: list[Decision]

    @property
    def background(self) -> list[dict[str, bytes]]:
        return [self.frames[s] for s in self.meta["background_stamps_ns"]]

    def decision_frame(self, k: int) -> dict[str, bytes]:
        d = self.decisions[k]
        return self.frames[d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec]


def load_bag(path: Path) -> RegressionBag:
    meta = json.loads((path / SIDECAR).read_text())
    cams = {v: k for k, v in camera_topics().items()}
    goals = {v: k for k, v in GOAL_TOPICS.items()}
    goal: dict[str, bytes] = {}
    frames: dict[int, dict[str, bytes]] = {}
    decisions: list[Decision] = []
    decision_topic = config.cell().ros.decision_topic
    for topic, _, _, raw in read_bag(path):
        if topic in cams:
            frames.setdefault(header_stamp_ns(raw), {})[cams[topic]] = raw
        elif topic in goals:
            goal[goals[topic]] = raw
        elif topic == decision_topic:
            decisions.append(deserialize_message(raw, Decision))
    return RegressionBag(path, meta, goal, frames, decisions)


def shipped_bags(folder: Path = DEFAULT_OUT) -> list[Path]:
    return sorted(p.parent for p in folder.glob(f"*/{SIDECAR}"))


# ---- recording -------------------------------------------------------------------------------
class FrameRecorder:
    """Keeps the last camera frames in memory and writes to the bag only the ones asked for
    (background, goal, the frame of each decision): a full 640x480 stream is 20 MB/s."""

    def __init__(self, node: Node, path: Path, keep: int = 90) -> None:
        self.node = node
        self.writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.FILE, CompressionFormat.ZSTD)
        self.writer.open()
        store = typestore()
        names = config.cell().ros
        self.cams = camera_topics()
        types = {"color": Image, "depth": Image, "info": CameraInfo}
        ros_type = {Image: "sensor_msgs/msg/Image", CameraInfo: "sensor_msgs/msg/CameraInfo"}
        self.conn = {key: self.writer.add_connection(topic, ros_type[types[key]],
                                                     typestore=store)
                     for key, topic in self.cams.items()}
        self.goal_conn = {key: self.writer.add_connection(topic, ros_type[types[key]],
                                                          typestore=store)
                          for key, topic in GOAL_TOPICS.items()}
        self.joint_conn = self.writer.add_connection(names.joint_states_topic,
                                                     "sensor_msgs/msg/JointState",
                                                     typestore=store)
        self.decision_conn = self.writer.add_connection(
            names.decision_topic, "rearrange_interfaces/msg/Decision", typestore=store)
        self._lock = threading.Lock()
        self._frames: OrderedDict[int, dict[str, bytes]] = OrderedDict()
        self._keep = keep
        self._written: set[int] = set()
        self._last_joint = 0.0
        self._open = True
        self.decisions: list[Decision] = []
        self.missing: list[int] = []
        self.statuses: dict[bytes, tuple[float, int]] = {}
        # the actor's message per decision, in order, from /rosout (a refused push and its
        # pick-place share a step number)
        self.actor_messages: list[str] = []
        node.create_subscription(Log, "/rosout", self._rosout, 100)
        for key, topic in self.cams.items():
            node.create_subscription(types[key], topic, self._camera(key),
                                     qos_profile_sensor_data, raw=True)
        node.create_subscription(JointState, names.joint_states_topic, self._joint, 10,
                                 raw=True)
        node.create_subscription(Decision, names.decision_topic, self._decision, 10, raw=True)
        node.create_subscription(GoalStatusArray,
                                 f"{names.execute_decision_action}/_action/status",
                                 self._status, 10)

    def _now(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def _camera(self, key: str):
        def keep(raw: bytes) -> None:
            stamp = header_stamp_ns(raw)
            with self._lock:
                self._frames.setdefault(stamp, {})[key] = raw
                while len(self._frames) > self._keep:
                    self._frames.popitem(last=False)
        return keep

    def _joint(self, raw: bytes) -> None:
        with self._lock:
            now = time.monotonic()
            if self._open and now - self._last_joint >= JOINT_STATES_PERIOD_S:
                self._last_joint = now
                self.writer.write(self.joint_conn, self._now(), raw)

    def _decision(self, raw: bytes) -> None:
        msg = deserialize_message(raw, Decision)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self._lock:
            if not self._open:
                return
            frame = self._frames.get(stamp)
            if frame is None or len(frame) < 3:
                self.missing.append(int(msg.step))
            elif stamp not in self._written:
                self._write_frame(self.conn, frame)
                self._written.add(stamp)
            self.writer.write(self.decision_conn, self._now(), raw)
            self.decisions.append(msg)

    def _status(self, msg: GoalStatusArray) -> None:
        with self._lock:
            for s in msg.status_list:
                accepted = s.goal_info.stamp.sec + s.goal_info.stamp.nanosec * 1e-9
                self.statuses[bytes(s.goal_info.goal_id.uuid)] = (accepted, int(s.status))

    def _write_frame(self, conns: dict, frame: dict[str, bytes]) -> None:
        for key in ("info", "depth", "color"):  # colour last: perception pairs on arrival
            self.writer.write(conns[key], self._now(), frame[key])

    def latest_frames(self, count: int, after_ns: int, timeout: float = 10.0
                      ) -> list[tuple[int, dict[str, bytes]]]:
        """The newest ``count`` complete frames stamped after ``after_ns``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                done = [(s, dict(f)) for s, f in self._frames.items()
                        if s > after_ns and len(f) == 3]
            if len(done) >= count:
                return done[-count:]
            time.sleep(0.05)
        raise RuntimeError(f"fewer than {count} camera frames within {timeout:.0f} s")

    def write_background(self, frames: list[tuple[int, dict[str, bytes]]]) -> list[int]:
        with self._lock:
            for stamp, frame in frames:
                self._write_frame(self.conn, frame)
                self._written.add(stamp)
        return [s for s, _ in frames]

    def write_goal(self, frame: dict[str, bytes]) -> None:
        with self._lock:
            self._write_frame(self.goal_conn, frame)

    _OUTCOME = re.compile(r"^step (\d+): the actor (?:succeeded|failed)(?:: (.*))?$", re.S)

    def _rosout(self, msg: Log) -> None:
        """The coordinator logs each actor outcome with its message (the action's status
        topic carries no message, and the episode loop acts on it: a refused push)."""
        if msg.name != "coordinator":
            return
        m = self._OUTCOME.match(msg.msg)
        if m:
            with self._lock:
                self.actor_messages.append(m.group(2) or "")

    def actor_outcomes(self) -> list[bool | None]:
        """Per decision, in order: the actor's outcome (True succeeded, False aborted or
        cancelled, None never finished), from the action's status topic."""
        with self._lock:
            final = sorted(self.statuses.values())
        done = {GoalStatus.STATUS_SUCCEEDED: True, GoalStatus.STATUS_ABORTED: False,
                GoalStatus.STATUS_CANCELED: False}
        return [done.get(status) for _, status in final]

    def close(self) -> None:
        with self._lock:
            self._open = False
            self.writer.close()


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=10, check=False)
        return out.stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return ""


def record_case(case: RegressionCase, out: Path, weights: Path | None, arch: str,
                log_dir: Path) -> dict:
    """Bring the graph up, run ``case`` for ``case.steps`` decisions, write its bag."""
    from std_srvs.srv import Trigger

    from coordinator_node.bringup import graph_nodes, running_graph
    from coordinator_node.demo import Probe
    from coordinator_node.policy import weights_path
    from coordinator_node.rearrange_client import call_rearrange
    from rearrange_interfaces.srv import Rearrange
    from sim_bridge.sampler import sample_task

    t0 = time.monotonic()
    weights_file = (weights if weights else weights_path(arch)).resolve()
    if not weights_file.is_file():
        raise FileNotFoundError(f"no {arch} weights at {weights_file}")
    task = sample_task(case.scene, case.objects, "test", seed=case.seed)
    work = Path(tempfile.mkdtemp(prefix=f"regression_{case.name}_"))
    task_file = work / "task.json"
    task.save(task_file)
    coordinator = [f"arch:={arch}"] + ([f"weights:={weights_file}"] if weights else [])
    specs = graph_nodes(coordinator_params=tuple(coordinator))
    bag_tmp = work / case.name  # rosbag2 names its storage file after the folder
    print(f"[record_regression] {case.name}: {case.scene}, {case.objects} test objects, seed "
          f"{case.seed}, {case.steps} decisions, {arch} weights {weights_file}")
    with running_graph(specs, log_dir / case.name):
        probe = Probe()
        try:
            recorder = FrameRecorder(probe.node, bag_tmp)
            probe.load(task_file, "empty")
            since = probe.node.get_clock().now().nanoseconds
            reply = probe.call(Trigger, probe.names.capture_background_service,
                               Trigger.Request())
            if not reply.success:
                raise RuntimeError(f"empty-scene capture failed: {reply.message}")
            background = recorder.write_background(
                recorder.latest_frames(config.perception().background.captures, since))
            probe.load(task_file, "goal")
            since = probe.node.get_clock().now().nanoseconds
            (_, goal), = recorder.latest_frames(1, since)
            recorder.write_goal(goal)
            probe.load(task_file, "start")
            request = Rearrange.Request(max_steps=case.steps)
            request.goal_color = deserialize_message(goal["color"], Image)
            request.goal_depth = deserialize_message(goal["depth"], Image)
            request.goal_camera_info = deserialize_message(goal["info"], CameraInfo)
            answer = call_rearrange(request, config.coordinator().node.episode_timeout_s)
            time.sleep(1.0)  # the last status and decision messages
            outcomes = recorder.actor_outcomes()
            recorder.close()
        finally:
            probe.close()
    if recorder.missing:
        raise RuntimeError(f"{case.name}: no frame kept for the decisions of steps "
                           f"{recorder.missing}; nothing written")
    if not recorder.decisions:
        raise RuntimeError(f"{case.name}: the coordinator took no decision ({answer.message})")
    decisions = [{"step": int(d.step), "object": d.object_id, "action": d.action,
                  "p_o": round(float(d.p_o), 4), "p_a": round(float(d.p_a), 4),
                  "frame_stamp_ns": d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec,
                  "actor_success": outcomes[k] if k < len(outcomes) else None,
                  "actor_message": recorder.actor_messages[k]
                  if k < len(recorder.actor_messages) else None}
                 for k, d in enumerate(recorder.decisions)]
    rel = weights_file
    meta = {
        "case": asdict(case), "arch": arch,
        "weights": "shipped" if weights is None else str(
            rel.relative_to(ROOT) if rel.is_relative_to(ROOT) else rel),
        "weights_sha256": file_digest(weights_file),
        "background_stamps_ns": background, "decisions": decisions,
        "reply": {"success": bool(answer.success), "message": answer.message,
                  "steps": int(answer.steps)},
        "task": json.loads(task.to_json()), "commit": git_commit(),
        "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        "command": "record_regression" + (f" --weights {weights}" if weights else ""),
    }
    (bag_tmp / SIDECAR).write_text(json.dumps(meta, indent=2) + "\n")
    target = out / case.name
    if target.exists():
        shutil.rmtree(target)
    out.mkdir(parents=True, exist_ok=True)
    shutil.move(str(bag_tmp), str(target))
    shutil.rmtree(work, ignore_errors=True)
    size = sum(f.stat().st_size for f in target.iterdir())
    summary = {"name": case.name, "bag": str(target), "bytes": size,
               "decisions": [(d["object"], d["action"], d["actor_success"]) for d in decisions],
               "reply": meta["reply"]["message"], "wall_s": round(time.monotonic() - t0, 1)}
    print(f"[record_regression] {case.name}: {len(decisions)} decisions "
          f"{summary['decisions']}, {size / 1e6:.2f} MB in {summary['wall_s']} s -> {target}")
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--name", action="append", choices=[c.name for c in CASES],
                        help="record only this case (repeatable); default: every case")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--arch", default="hetgnn")
    parser.add_argument("--weights", type=Path, default=None,
                        help="weights file (default: the shipped ones of --arch)")
    parser.add_argument("--log-dir", type=Path, default=Path("out/record_regression"))
    parser.add_argument("--json", type=Path, default=None, help="write the summary here")
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cases = [c for c in CASES if not args.name or c.name in args.name]
    summaries = []
    try:
        for case in cases:
            summaries.append(record_case(case, args.out, args.weights, args.arch,
                                         args.log_dir))
    except (RuntimeError, TimeoutError, FileNotFoundError) as err:
        print(f"[record_regression] failed: {err}", file=sys.stderr)
        return 1
    total = sum(s["bytes"] for s in summaries)
    print(f"[record_regression] {len(summaries)} bags, {total / 1e6:.2f} MB in {args.out}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summaries, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
