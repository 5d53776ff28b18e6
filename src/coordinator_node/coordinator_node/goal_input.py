"""The goal of a /rearrange request as the image pair perception takes.

A request carries the goal colour + depth images (and optionally their camera info), or a
path to a goal file: an .npz with ``color`` (H x W x 3 uint8 RGB) and ``depth`` (H x W, uint16
millimetres or float metres), optionally ``K`` (3 x 3). Deep checks of the pixels (encodings,
sizes, empty or invalid depth) are perception's; this assembles the messages and checks that
the goal perception returns is one the Panda can work on (every object in the workspace).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rearrange_common import config
from rearrange_common.ros_images import camera_info_msg, numpy_to_image


class GoalInputError(ValueError):
    """The request names no usable goal."""


def cell_camera_info(K: np.ndarray | None = None) -> dict:
    cam = config.cell().camera
    k = np.asarray(K, dtype=float).reshape(3, 3) if K is not None else np.array(
        [[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
    return {"width": cam.width, "height": cam.height, "frame_id": cam.frame_id,
            "D": [0.0] * 5, "K": k.flatten().tolist(), "R": np.eye(3).flatten().tolist(),
            "P": [k[0, 0], 0.0, k[0, 2], 0.0, 0.0, k[1, 1], k[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0]}


def load_goal_file(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    path = Path(path)
    if not path.is_file():
        raise GoalInputError(f"goal file not found: {path}")
    try:
        with np.load(path) as data:
            color, depth = data["color"], data["depth"]
            K = data["K"] if "K" in data else None
    except (OSError, ValueError, KeyError) as err:
        raise GoalInputError(f"goal file {path} is not an .npz with 'color' and 'depth': "
                             f"{err}") from None
    return color, depth, K


def goal_request_images(request):
    """(colour Image, depth Image, CameraInfo) for ObserveGoal from a Rearrange request."""
    if request.goal_file:
        color, depth, K = load_goal_file(request.goal_file)
        if color.dtype != np.uint8 or color.ndim != 3:
            raise GoalInputError(f"goal file colour must be H x W x 3 uint8, got "
                                 f"{color.dtype} {color.shape}")
        depth_msg = numpy_to_image(depth, "16UC1") if depth.dtype == np.uint16 else \
            numpy_to_image(depth.astype(np.float32), "32FC1")
        return numpy_to_image(color, "rgb8"), depth_msg, camera_info_msg(cell_camera_info(K))
    if request.goal_color.width == 0 and request.goal_depth.width == 0:
        raise GoalInputError("no goal given: send goal_color + goal_depth or a goal_file")
    info = request.goal_camera_info
    if info.width == 0:
        info = camera_info_msg(cell_camera_info())
    return request.goal_color, request.goal_depth, info


def goal_outside_workspace(locations: dict[str, np.ndarray], margin: float = 0.03,
                           workspace: config.Workspace | None = None) -> list[str]:
    """Why goal objects cannot be goals: one reason per object outside the workspace box
    (grown by ``margin`` for the perceived location's error) or beyond the Panda's reach.

    Perception looks for objects a little beyond the workspace (so a misplaced object is
    still seen), which means a goal image may show an object where the arm must not go;
    refusing the goal up front is the only safe answer, before any motion is planned.
    """
    ws = workspace or config.cell().workspace
    reasons = []
    for oid, z in locations.items():
        z = np.asarray(z, dtype=float)
        out = [f"{axis} {z[k]:.3f} m not in [{lo:.2f}, {hi:.2f}]"
               for k, (axis, (lo, hi)) in enumerate((("x", ws.x), ("y", ws.y), ("z", ws.z)))
               if not lo - margin <= z[k] <= hi + margin]
        reach = float(np.hypot(z[0], z[1]))
        if reach > ws.max_reach + margin:
            out.append(f"{reach:.2f} m from the base, beyond the reach of {ws.max_reach:.2f} m")
        if out:
            reasons.append(f"{oid} at ({z[0]:.3f}, {z[1]:.3f}, {z[2]:.3f}): " + ", ".join(out))
    return reasons
