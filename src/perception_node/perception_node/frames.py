"""Checked inputs of perception: a colour + depth frame and the camera that took it.

Message encodings are converted by ``rearrange_common.ros_images``; what arrives here is numpy
arrays, and a wrong one must fail with a message that says what is wrong rather than produce a
silently empty or shifted observation (a goal image with no objects would make the coordinator
"succeed" at once). ``CameraModel`` carries the intrinsics from camera_info and the extrinsics
(optical frame in the robot base) from config/cell.yaml, as on the real cell where the
calibration lives in config and the driver publishes the intrinsics.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from rearrange_common import config

MIN_VALID_DEPTH_FRACTION = 0.05
"""Below this share of valid depth pixels a frame is refused (lens covered, camera dead)."""


class PerceptionError(ValueError):
    """A frame or camera description cannot be perceived; the message says why."""


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics (no distortion, as the aligned D415 streams) and the camera pose."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_base_cam: np.ndarray = field(repr=False)  # 4x4, optical frame -> panda_link0
    frame_id: str = "camera_color_optical_frame"

    @classmethod
    def from_config(cls, cam: config.Camera | None = None) -> CameraModel:
        """The cell's camera as configured (intrinsics and extrinsics from cell.yaml)."""
        cam = cam or config.cell().camera
        return cls(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy,
                   _pose_matrix(cam.translation, cam.rotation_xyzw), cam.frame_id)

    @classmethod
    def from_camera_info(cls, info: Any, cam: config.Camera | None = None) -> CameraModel:
        """Intrinsics from a sensor_msgs/CameraInfo (or its dict form, e.g.
        ``SimCamera.camera_info()``), extrinsics from the cell config."""
        cam = cam or config.cell().camera
        width, height, k = _info_fields(info)
        if width <= 0 or height <= 0:
            raise PerceptionError(f"camera_info: image size {width}x{height} is empty")
        if len(k) != 9:
            raise PerceptionError(f"camera_info: K has {len(k)} values, expected 9")
        fx, fy, cx, cy = float(k[0]), float(k[4]), float(k[2]), float(k[5])
        if not all(np.isfinite([fx, fy, cx, cy])) or fx <= 0 or fy <= 0:
            raise PerceptionError(f"camera_info: invalid intrinsics fx={fx} fy={fy} "
                                  f"cx={cx} cy={cy}")
        return cls(int(width), int(height), fx, fy, cx, cy,
                   _pose_matrix(cam.translation, cam.rotation_xyzw), cam.frame_id)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def rays(self) -> np.ndarray:
        """(H, W, 3) optical-frame rays with unit z: point = depth * ray."""
        return _rays(self.width, self.height, self.fx, self.fy, self.cx, self.cy)

    def base_rays(self) -> np.ndarray:
        """(3, H*W) rays rotated into panda_link0, channel-first: a pixel's base-frame point
        is depth * ray + the camera's position (per-pixel tests over a whole frame without
        transforming every point)."""
        return _base_rays(self.width, self.height, self.fx, self.fy, self.cx, self.cy,
                          np.asarray(self.T_base_cam, dtype=np.float64).tobytes())

    def scaled(self, factor: float) -> CameraModel:
        """The same camera at another resolution (same field of view)."""
        return CameraModel(round(self.width * factor), round(self.height * factor),
                           self.fx * factor, self.fy * factor, self.cx * factor,
                           self.cy * factor, self.T_base_cam, self.frame_id)


def _pose_matrix(translation, quat_xyzw) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(quat_xyzw).as_matrix()
    T[:3, 3] = translation
    return T


@functools.lru_cache(maxsize=8)
def _rays(width: int, height: int, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    us, vs = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    rays = np.stack([(us - cx) / fx, (vs - cy) / fy, np.ones_like(us)], axis=-1)
    rays.setflags(write=False)
    return rays


@functools.lru_cache(maxsize=8)
def _base_rays(width: int, height: int, fx: float, fy: float, cx: float, cy: float,
               pose: bytes) -> np.ndarray:
    rotation = np.frombuffer(pose, dtype=np.float64).reshape(4, 4)[:3, :3]
    rays = np.ascontiguousarray(rotation @ _rays(width, height, fx, fy, cx, cy).reshape(-1, 3).T)
    rays.setflags(write=False)
    return rays


def _info_fields(info: Any) -> tuple[int, int, list[float]]:
    """width, height and K from a CameraInfo message or a dict with "K"/"k"."""
    if isinstance(info, Mapping):
        k = info.get("K", info.get("k"))
        width, height = info.get("width"), info.get("height")
    else:
        k = getattr(info, "k", getattr(info, "K", None))
        width, height = getattr(info, "width", None), getattr(info, "height", None)
    if k is None or width is None or height is None:
        raise PerceptionError("camera_info: needs width, height and K")
    return int(width), int(height), [float(v) for v in np.asarray(k, dtype=float).ravel()]


def check_color(color: Any, camera: CameraModel) -> np.ndarray:
    """An (H, W, 3) uint8 RGB image of the camera's size."""
    if not isinstance(color, np.ndarray):
        raise PerceptionError(f"colour: expected a numpy array, got {type(color).__name__}")
    if color.ndim != 3 or color.shape[2] != 3:
        raise PerceptionError(f"colour: expected shape (H, W, 3), got {color.shape}")
    if color.dtype != np.uint8:
        raise PerceptionError(f"colour: expected uint8 (rgb8), got {color.dtype}")
    if color.shape[:2] != (camera.height, camera.width):
        raise PerceptionError(f"colour is {color.shape[1]}x{color.shape[0]} but camera_info "
                              f"says {camera.width}x{camera.height}")
    return np.ascontiguousarray(color)


def check_depth(depth: Any, camera: CameraModel,
                min_valid_fraction: float = MIN_VALID_DEPTH_FRACTION) -> np.ndarray:
    """Depth in metres as float32, invalid = 0: uint16 is taken as millimetres (16UC1),
    floats as metres (32FC1); NaN, inf and non-positive values are invalid."""
    if not isinstance(depth, np.ndarray):
        raise PerceptionError(f"depth: expected a numpy array, got {type(depth).__name__}")
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2:
        raise PerceptionError(f"depth: expected shape (H, W), got {depth.shape}")
    if depth.shape != (camera.height, camera.width):
        raise PerceptionError(f"depth is {depth.shape[1]}x{depth.shape[0]} but camera_info "
                              f"says {camera.width}x{camera.height}")
    if depth.dtype == np.uint16:
        metres = depth.astype(np.float32) * np.float32(0.001)
    elif np.issubdtype(depth.dtype, np.floating):
        metres = depth.astype(np.float32, copy=True)
    else:
        raise PerceptionError(f"depth: expected uint16 millimetres or float metres, got "
                              f"{depth.dtype}")
    metres[~np.isfinite(metres) | (metres < 0)] = 0.0
    valid = float(np.count_nonzero(metres)) / metres.size
    if valid == 0.0:
        raise PerceptionError("depth: every pixel is invalid (all zero or NaN)")
    if valid < min_valid_fraction:
        raise PerceptionError(f"depth: only {100 * valid:.1f}% of the pixels are valid "
                              f"(need {100 * min_valid_fraction:.0f}%)")
    return metres


def check_frame(color: Any, depth: Any, camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Both images checked against each other and the camera; depth returned in metres."""
    if isinstance(color, np.ndarray) and isinstance(depth, np.ndarray) \
            and color.shape[:2] != depth.shape[:2]:
        raise PerceptionError(f"colour {color.shape[1]}x{color.shape[0]} and depth "
                              f"{depth.shape[1]}x{depth.shape[0]} differ in size")
    return check_color(color, camera), check_depth(depth, camera)
