"""rosbag2 MCAP bags of the cell: record topics as raw CDR with rosbags, read them, replay them.

rosbag2_py is not installable here; rosbags writes rosbag2 bags that `ros2 bag play` reads on
a real install. Recording subscribes with ``raw=True`` and stores the CDR bytes as received;
replay publishes those bytes again (Jazzy publishers accept serialized messages) at the
recorded pace, so a bag stands in for the live camera.
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

INTERFACES = Path(__file__).resolve().parents[2] / "rearrange_interfaces" / "msg"


def typestore():
    """The Jazzy message types plus this project's own messages."""
    store = get_typestore(Stores.ROS2_JAZZY)
    folder = INTERFACES
    if not folder.is_dir():
        from ament_index_python.packages import get_package_share_directory

        folder = Path(get_package_share_directory("rearrange_interfaces")) / "msg"
    types = {}
    for path in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(),
                                        f"rearrange_interfaces/msg/{path.stem}"))
    store.register(types)
    return store


def message_class(msgtype: str):
    """'sensor_msgs/msg/Image' -> sensor_msgs.msg.Image."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def ros_type_name(cls) -> str:
    module = cls.__module__.split(".")[0]
    return f"{module}/msg/{cls.__name__}"


class BagRecorder:
    """Record ``topics`` (name -> message class) from ``node`` into an MCAP bag at ``path``."""

    def __init__(self, node: Node, path: str | Path, topics: dict[str, type]) -> None:
        self.path = Path(path)
        self.writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        store = typestore()
        self._lock = threading.Lock()
        self.counts = dict.fromkeys(topics, 0)
        self._subs = []
        self._open = True
        for topic, cls in topics.items():
            conn = self.writer.add_connection(topic, ros_type_name(cls), typestore=store)
            qos = qos_profile_sensor_data if "camera" in topic else 10
            self._subs.append(node.create_subscription(
                cls, topic, self._writer_for(topic, conn, node), qos, raw=True))
        self.node = node

    def _writer_for(self, topic: str, conn, node: Node):
        def write(data: bytes) -> None:
            with self._lock:
                if self._open:
                    self.writer.write(conn, node.get_clock().now().nanoseconds, data)
                    self.counts[topic] += 1
        return write

    def close(self) -> dict[str, int]:
        """Stop recording and finish the bag. The subscriptions stay until the node goes
        (raw messages, dropped from now on): destroying one while another thread spins the
        node's executor crashes that executor in rclpy 7.1 (InvalidHandle), which in
        ``make demo`` took the camera away before the after-picture."""
        with self._lock:
            if self._open:
                self._open = False
                self.writer.close()
        return dict(self.counts)


def read_bag(path: str | Path, topics: list[str] | None = None
             ) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, timestamp ns, raw CDR) in recorded order."""
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            yield conn.topic, conn.msgtype, stamp, bytes(raw)


def deserialize(raw: bytes, msgtype: str):
    """Raw CDR -> the rclpy message object."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(raw, message_class(msgtype))


def replay(node: Node, path: str | Path, topics: list[str] | None = None, rate: float = 1.0,
           stop: threading.Event | None = None) -> int:
    """Publish a bag's messages at their recorded pace (``rate`` x); returns the count."""
    publishers: dict[str, object] = {}
    start_wall, start_bag, count = time.monotonic(), None, 0
    for topic, msgtype, stamp, raw in read_bag(path, topics):
        if stop is not None and stop.is_set():
            break
        if topic not in publishers:
            qos = qos_profile_sensor_data if "camera" in topic else 10
            publishers[topic] = node.create_publisher(message_class(msgtype), topic, qos)
        start_bag = stamp if start_bag is None else start_bag
        delay = start_wall + (stamp - start_bag) * 1e-9 / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        publishers[topic].publish(raw)
        count += 1
    return count
