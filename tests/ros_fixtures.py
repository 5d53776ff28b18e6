"""rclpy fixtures that start and stop cleanly (the Jazzy pattern: own Context, executor thread)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node


@contextmanager
def ros_nodes(*names: str) -> Iterator[list[Node]]:
    """Nodes in a private context, spun by a MultiThreadedExecutor on a background thread."""
    ctx = Context()
    rclpy.init(context=ctx)
    nodes = [Node(name, context=ctx) for name in names]
    executor = MultiThreadedExecutor(num_threads=4, context=ctx)
    for node in nodes:
        executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        yield nodes
    finally:
        executor.shutdown()
        thread.join(timeout=10)
        for node in nodes:
            # destroy_node leaves action servers and clients (waitables) alone, and each one
            # keeps the node, and with it the DDS participant and its endpoints, on the graph
            # until the garbage collector frees it: an action server nobody serves any more.
            for waitable in list(node.waitables):
                if hasattr(waitable, "destroy"):
                    waitable.destroy()
            node.destroy_node()
        rclpy.shutdown(context=ctx)
