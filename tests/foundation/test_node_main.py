"""node_main.unless_shut_down: a publish that fails because the node's context shut down
meanwhile (Ctrl-C while a frame was rendered) is dropped; any error while it runs is raised."""

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import String

from rearrange_common.node_main import unless_shut_down


def test_a_publish_after_shutdown_is_dropped_an_error_before_it_raised():
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node("unless_shut_down_test", context=ctx)
    pub = node.create_publisher(String, "unless_shut_down_test", 1)
    try:
        with pytest.raises(ValueError), unless_shut_down(node):
            raise ValueError("a real error while the graph runs")
        with unless_shut_down(node):
            pub.publish(String(data="up"))
    finally:
        rclpy.shutdown(context=ctx)
    with pytest.raises(Exception, match="context is invalid"):  # what the nodes logged
        pub.publish(String(data="down"))
    with unless_shut_down(node):  # the same, dropped
        pub.publish(String(data="down"))
    node.destroy_node()
