"""sensor_msgs/Image and CameraInfo <-> numpy, with the checks a camera consumer needs.

cv_bridge is not installable here, and every node that touches images must reject the same
bad input the same way (wrong encoding, a step or data size that disagrees with the shape),
so the conversions live once, here.
"""

from __future__ import annotations

import array as pyarray

import numpy as np

# encoding -> (dtype, channels)
ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "mono8": (np.dtype(np.uint8), 1),
    "16UC1": (np.dtype(np.uint16), 1),
    "mono16": (np.dtype(np.uint16), 1),
    "32FC1": (np.dtype(np.float32), 1),
}


class ImageError(ValueError):
    """An image message cannot be used: its encoding, size or data is wrong."""


def numpy_to_image(array: np.ndarray, encoding: str, stamp=None, frame_id: str = ""):
    """A sensor_msgs/Image holding ``array`` (H x W or H x W x C) in ``encoding``."""
    from sensor_msgs.msg import Image

    if encoding not in ENCODINGS:
        raise ImageError(f"unsupported encoding {encoding!r} (known: {sorted(ENCODINGS)})")
    dtype, channels = ENCODINGS[encoding]
    array = np.ascontiguousarray(array, dtype=dtype)
    if array.ndim == 2:
        array = array[..., None]
    if array.ndim != 3 or array.shape[2] != channels:
        raise ImageError(f"{encoding} needs {channels} channel(s), got shape {array.shape}")
    msg = Image()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(array.shape[0]), int(array.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(array.shape[1] * channels * dtype.itemsize)
    # array.array skips rclpy's per-element range check (~0.1 s for a 640x480 frame).
    msg.data = pyarray.array("B", array.tobytes())
    return msg


def image_to_numpy(msg, allowed: tuple[str, ...] | None = None) -> np.ndarray:
    """The pixels of a sensor_msgs/Image as an array (H x W or H x W x 3), checked."""
    if allowed is not None and msg.encoding not in allowed:
        raise ImageError(f"encoding {msg.encoding!r} is not accepted here (expected one of "
                         f"{list(allowed)})")
    if msg.encoding not in ENCODINGS:
        raise ImageError(f"unsupported encoding {msg.encoding!r} (known: {sorted(ENCODINGS)})")
    if msg.height == 0 or msg.width == 0:
        raise ImageError(f"empty image ({msg.width}x{msg.height})")
    dtype, channels = ENCODINGS[msg.encoding]
    row = msg.width * channels * dtype.itemsize
    if msg.step < row:
        raise ImageError(f"step {msg.step} is smaller than a {msg.width}-pixel {msg.encoding} "
                         f"row ({row} bytes)")
    data = bytes(msg.data)
    if len(data) != msg.step * msg.height:
        raise ImageError(f"data has {len(data)} bytes, expected step x height = "
                         f"{msg.step * msg.height}")
    big = bool(msg.is_bigendian)
    view = np.frombuffer(data, dtype=np.uint8).reshape(msg.height, msg.step)[:, :row]
    out = view.copy().view(dtype.newbyteorder(">" if big else "<")).astype(dtype)
    out = out.reshape(msg.height, msg.width, channels)
    if msg.encoding == "bgr8":
        out = out[..., ::-1]
    return out[..., 0] if channels == 1 else np.ascontiguousarray(out)


def depth_to_metres(msg) -> np.ndarray:
    """Depth in metres (float32, 0 = invalid) from a 16UC1 (mm) or 32FC1 (m) image."""
    depth = image_to_numpy(msg, allowed=("16UC1", "mono16", "32FC1"))
    if depth.dtype == np.uint16:
        return depth.astype(np.float32) / 1000.0
    depth = depth.astype(np.float32)
    depth[~np.isfinite(depth)] = 0.0
    return depth


def camera_info_msg(info: dict, stamp=None):
    """A sensor_msgs/CameraInfo from a dict with width, height, K, D, R, P, frame_id."""
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = info["frame_id"]
    msg.width, msg.height = int(info["width"]), int(info["height"])
    msg.distortion_model = info.get("distortion_model", "plumb_bob")
    msg.d = [float(v) for v in info["D"]]
    msg.k = [float(v) for v in info["K"]]
    msg.r = [float(v) for v in info["R"]]
    msg.p = [float(v) for v in info["P"]]
    return msg
