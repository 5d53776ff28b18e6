"""Back-projection, the base frame, and voxel grids at a fixed metric scale.

Graspability depends on size (an 8 cm gripper), so a voxel grid must not be normalised to the
object's extent: every object grid is a cube of the same side (perception.yaml
geometry.object_grid_side_m, 0.25 m: 7.8 mm voxels) centred on the object. One camera sees an
object's near side only; the grid is filled as a 2.5-D solid, each occupied column from the
support the object stands on up to the highest point seen there, which is what the object
occupies under the assumption that nothing hangs in mid-air. That makes the grid a solid (a
reconstruction target an autoencoder can learn) whose extents are the object's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from perception_node.frames import CameraModel


def backproject(depth: np.ndarray, camera: CameraModel,
                mask: np.ndarray | None = None,
                window: tuple[slice, slice] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Optical-frame points (N, 3) of the valid pixels (of ``mask``), and their flat indices
    in the image. ``window`` (row and column slices) restricts the search to where the mask
    is, which matters when each of several objects is back-projected."""
    rays = camera.rays()
    if window is not None:
        depth, rays = depth[window], rays[window]
        mask = None if mask is None else mask[window]
    valid = depth > 0
    if mask is not None:
        valid &= mask
    rows, cols = np.nonzero(valid)
    d = depth[rows, cols].astype(np.float64)
    pts = np.empty((len(d), 3))
    pts[:, 0] = rays[rows, cols, 0] * d
    pts[:, 1] = rays[rows, cols, 1] * d
    pts[:, 2] = d  # the rays have unit z
    if window is not None:
        rows, cols = rows + (window[0].start or 0), cols + (window[1].start or 0)
    return pts, rows * camera.width + cols


def point_bounds(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis minimum and maximum of (N, 3) points (reduced over a transposed copy: numpy's
    axis-0 reductions of a narrow array are many times slower)."""
    q = np.ascontiguousarray(np.asarray(points, dtype=np.float64).T)
    return q.min(axis=1), q.max(axis=1)


def to_base(points_cam: np.ndarray, camera: CameraModel) -> np.ndarray:
    """Optical-frame points (..., 3) into panda_link0 with the configured extrinsics."""
    T = camera.T_base_cam
    return np.asarray(points_cam, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def organised_cloud(depth: np.ndarray, camera: CameraModel) -> np.ndarray:
    """(H, W, 3) base-frame points; NaN where depth is invalid."""
    d = np.where(depth > 0, depth, np.nan).astype(np.float64)
    return to_base(camera.rays() * d[..., None], camera)


def subsample(points: np.ndarray, max_points: int) -> np.ndarray:
    """At most ``max_points`` evenly strided points (deterministic, keeps coverage)."""
    if len(points) <= max_points:
        return points
    step = int(np.ceil(len(points) / max_points))
    return points[::step]


@dataclass(frozen=True)
class VoxelGrid:
    """A cubic occupancy grid: ``occupancy[i, j, k]`` is the voxel with lower corner
    ``origin + (i, j, k) * voxel`` (base frame, axis-aligned)."""

    occupancy: np.ndarray  # (n, n, n) bool
    origin: np.ndarray  # (3,)
    voxel: float

    @property
    def n(self) -> int:
        return int(self.occupancy.shape[0])

    def centres(self) -> np.ndarray:
        """Centres of the occupied voxels (M, 3)."""
        return self.origin + (np.argwhere(self.occupancy) + 0.5) * self.voxel

    def mean_centre(self) -> np.ndarray | None:
        """Mean of the occupied voxels' centres (None if empty), from per-axis occupancy
        counts rather than a list of the voxels."""
        occ = self.occupancy
        count = int(occ.sum())
        if count == 0:
            return None
        ks = np.arange(self.n, dtype=np.float64)
        index = np.array([occ.sum(axis=(1, 2)) @ ks, occ.sum(axis=(0, 2)) @ ks,
                          occ.sum(axis=(0, 1)) @ ks]) / count
        return self.origin + (index + 0.5) * self.voxel

    def extents(self) -> np.ndarray:
        """Axis-aligned size of the occupied voxels (0 if empty)."""
        ijk = np.argwhere(self.occupancy)
        if len(ijk) == 0:
            return np.zeros(3)
        return (ijk.max(axis=0) - ijk.min(axis=0) + 1) * self.voxel


def support_height(points: np.ndarray, supports: Sequence[tuple[float, np.ndarray]],
                   tolerance: float) -> float:
    """The height the object stands on: the highest support (z, xy bounds [xmin, ymin, xmax,
    ymax]) at most ``tolerance`` below its lowest point whose bounds hold its centre; the
    lowest point itself when none does (the front edge hidden by another object)."""
    bottom = float(points[:, 2].min())
    cx, cy = float(points[:, 0].mean()), float(points[:, 1].mean())
    best = None
    for z, bounds in supports:
        if z <= bottom + 1e-3 and bottom - z <= tolerance \
                and bounds[0] <= cx <= bounds[2] and bounds[1] <= cy <= bounds[3]:
            best = z if best is None else max(best, z)
    return bottom if best is None else float(best)


def solid_grid(points: np.ndarray, side: float, n: int = 32,
               base_z: float | None = None) -> VoxelGrid:
    """The 2.5-D solid of an object's base-frame points in a fixed-size cube.

    The cube is centred on the middle of the solid's bounding box (x, y of the points, z from
    ``base_z`` - default the lowest point - to the highest), which, unlike the centroid of the
    visible points, does not move with the viewpoint. Columns are filled from the base voxel up
    to the highest point; one-voxel gaps in the footprint (depth dropout) are closed.
    """
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return VoxelGrid(np.zeros((n, n, n), dtype=bool), np.zeros(3), side / n)
    voxel = side / n
    lo, hi = point_bounds(pts)
    if base_z is not None:
        lo[2] = min(lo[2], base_z)
    centre = (lo + hi) / 2.0
    origin = centre - side / 2.0
    ijk = np.floor((pts.T - origin[:, None]) / voxel).astype(np.int64)
    ijk = ijk[:, ((ijk >= 0) & (ijk < n)).all(axis=0)]
    # The highest occupied voxel of each column (-1: nothing seen there).
    height = np.full(n * n, -1, dtype=np.int64)
    np.maximum.at(height, ijk[0] * n + ijk[1], ijk[2])
    height = height.reshape(n, n)
    closed = cv2.morphologyEx(height.astype(np.float32), cv2.MORPH_CLOSE,
                              np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT,
                              borderValue=-1).astype(np.int64)
    # Closing may only fill holes, never lower or grow the outline beyond one voxel.
    height = np.where(height >= 0, height, closed)
    k_base = int(np.clip(np.floor((lo[2] - origin[2]) / voxel), 0, n - 1))
    ks = np.arange(n)
    occ = (ks[None, None, :] >= k_base) & (ks[None, None, :] <= height[:, :, None])
    return VoxelGrid(occ, origin, voxel)


def cloud_grid(points: np.ndarray, side: float, n: int = 32,
               centre: np.ndarray | None = None) -> VoxelGrid:
    """Plain occupancy of the points (no filling) in a cube centred on ``centre`` (default the
    points' bounding-box middle): for constraints, whose planes are what they are."""
    pts = np.asarray(points, dtype=np.float64)
    voxel = side / n
    if len(pts) == 0:
        return VoxelGrid(np.zeros((n, n, n), dtype=bool), np.zeros(3), voxel)
    if centre is None:
        centre = (pts.min(axis=0) + pts.max(axis=0)) / 2.0
    origin = np.asarray(centre, dtype=np.float64) - side / 2.0
    ijk = np.floor((pts - origin) / voxel).astype(np.int64)
    ijk = ijk[np.all((ijk >= 0) & (ijk < n), axis=1)]
    occ = np.zeros((n, n, n), dtype=bool)
    occ[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    return VoxelGrid(occ, origin, voxel)
