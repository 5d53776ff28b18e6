"""The one way every node of the graph starts and stops (`ros2 run PKG EXE` entry points).

rclpy set-up, a multi-threaded executor (each node keeps its long calls in their own
callback groups), Ctrl-C / external shutdown as a clean exit, a missing file or a bad config
as a one-line error with exit status 2, and the node always destroyed before rclpy shuts down.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node

from rearrange_common.schema import ConfigError


@contextmanager
def unless_shut_down(node: Node) -> Iterator[None]:
    """Run a block that publishes; an error it raises because the node's context shut down
    meanwhile (Ctrl-C while a camera frame was rendered or an observation computed: "publisher's
    context is invalid") is dropped, since nothing listens any more. Any other error is raised."""
    try:
        yield
    except Exception:
        if node.context.ok():
            raise


def spin_node(make_node: Callable[[], Node], label: str, num_threads: int = 4,
              args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        executor = MultiThreadedExecutor(num_threads=num_threads)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (FileNotFoundError, ConfigError) as err:
        print(f"{label}: {err}", file=sys.stderr)
        sys.exit(2)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
