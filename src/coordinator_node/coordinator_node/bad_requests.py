"""Malformed /rearrange requests built from a valid goal frame, and what the answer must say.

One list for the fault tests (tests/coordinator_node/test_rearrange_faults.py) and the load
test (``load_test``): each case turns a valid rgb8 + 16UC1 goal pair into a request the
coordinator must refuse with a message naming the problem.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import Image

from rearrange_common.ros_images import numpy_to_image
from rearrange_interfaces.srv import Rearrange


def goal_request(color: Image, depth: Image) -> Rearrange.Request:
    return Rearrange.Request(goal_color=color, goal_depth=depth)


def _wrong_encoding(color: Image, depth: Image) -> Rearrange.Request:
    rgb = np.frombuffer(bytes(color.data), np.uint8).reshape(color.height, color.width, 3)
    return goal_request(numpy_to_image(rgb.mean(axis=2).astype(np.uint8), "mono8"), depth)


def _sizes_differ(color: Image, depth: Image) -> Rearrange.Request:
    mm = np.frombuffer(bytes(depth.data), np.uint16).reshape(depth.height, depth.width)
    return goal_request(color, numpy_to_image(mm[::2, ::2], "16UC1"))


def _empty_image(color: Image, depth: Image) -> Rearrange.Request:
    return goal_request(Image(encoding="rgb8"), depth)


def _no_images(color: Image, depth: Image) -> Rearrange.Request:
    return Rearrange.Request()


def _zero_depth(color: Image, depth: Image) -> Rearrange.Request:
    return goal_request(color, numpy_to_image(np.zeros((depth.height, depth.width), np.uint16),
                                              "16UC1"))


def _nan_depth(color: Image, depth: Image) -> Rearrange.Request:
    nan = np.full((depth.height, depth.width), np.nan, np.float32)
    return goal_request(color, numpy_to_image(nan, "32FC1"))


@dataclass(frozen=True)
class BadRequest:
    name: str
    make: Callable[[Image, Image], Rearrange.Request]
    expected: tuple[str, ...]  # substrings of the refusal message


def bad_requests(width: int, height: int) -> list[BadRequest]:
    """The image faults for a ``width`` x ``height`` camera (the size-mismatch message names
    both sizes)."""
    return [
        BadRequest("wrong_encoding", _wrong_encoding, ("goal image rejected", "encoding 'mono8'")),
        BadRequest("sizes_differ", _sizes_differ, (
            "goal image rejected",
            f"colour is {width}x{height} but depth is {width // 2}x{height // 2}")),
        BadRequest("empty_image", _empty_image, ("goal image rejected", "empty image (0x0)")),
        BadRequest("no_images", _no_images, ("no goal given",)),
        BadRequest("zero_depth", _zero_depth, ("goal image rejected", "every pixel is invalid")),
        BadRequest("nan_depth_32FC1", _nan_depth,
                   ("goal image rejected", "every pixel is invalid")),
    ]
