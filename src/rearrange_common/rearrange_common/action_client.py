"""An rclpy ActionClient without the send/response race of rclpy 7.1 (ros2/rclpy#1123).

rclpy's ``send_goal_async`` sends the request first and only then files its sequence number
among the pending requests. With a multi-threaded executor, another thread can take the
server's answer in between; the client then logs "Ignoring unexpected goal response. There
may be more than one action server" and the future never completes: a goal the actor
accepted at once looks refused to the coordinator after its timeout (seen in ``make demo``
at the third decision). The same holds for cancel and result requests. rclpy fixed it
upstream (ros2/rclpy#1308) in releases newer than the Jazzy wheels pinned here.

The fix here, like upstream's: one lock held while a request is sent and filed, and while
the executor takes answers off the wire, so an answer is only ever looked up after its
request was filed. Every action client of the node graph uses this class.
"""

from __future__ import annotations

import threading

from rclpy.action import ActionClient


class SafeActionClient(ActionClient):
    """``rclpy.action.ActionClient`` whose requests are filed before any answer is taken."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._filing = threading.RLock()  # reentrant: the sync calls use the async ones

    def send_goal_async(self, goal, feedback_callback=None, goal_uuid=None):
        with self._filing:
            return super().send_goal_async(goal, feedback_callback, goal_uuid)

    def _cancel_goal_async(self, goal_handle):
        with self._filing:
            return super()._cancel_goal_async(goal_handle)

    def _get_result_async(self, goal_handle):
        with self._filing:
            return super()._get_result_async(goal_handle)

    def take_data(self):
        with self._filing:
            return super().take_data()
