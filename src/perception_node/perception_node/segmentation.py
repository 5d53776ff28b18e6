"""Object instances and constraints of an RGB-D frame, with nothing learned about objects.

The paper used a learned interactive segmentation (SAG); we have none, and anything learned
on our training blocks would have to generalise to everyday objects and unseen constraints.
What generalises is geometry: the cell is captured once empty (``Background``: a per-pixel
median of a few depth frames, and the constraint elements fitted to it), and an object is
whatever stands in front of that empty scene by more than the D415's noise allows. Objects are
then told apart by depth discontinuities and chromaticity edges (shading-invariant, so one
box's lit and shaded faces stay one object), the pieces are connected components (OpenCV),
and a region-adjacency pass merges pieces that belong together: small fragments into their
depth-continuous neighbour, and larger pieces whose common border is depth-continuous and whose
colours agree. Constraints are never objects: they are part of the empty scene.

Without an empty-scene capture (``Background`` None) the frame's own large planes are taken as
constraints (Open3D RANSAC + DBSCAN) and the rest of the workspace as objects.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d

from perception_node.constraints import (
    Constraint,
    extract_constraints,
    fit_plane,
    supports_of,
    workspace_box,
)
from perception_node.frames import CameraModel, PerceptionError, check_depth
from perception_node.geometry import backproject, organised_cloud, subsample, to_base
from perception_node.instances import split_instances
from rearrange_common import config


@dataclass
class Background:
    """The empty cell seen by the camera: depth, and the constraints fitted to it."""

    depth: np.ndarray  # (H, W) float32 metres, 0 = no return
    camera: CameraModel
    constraints: list[Constraint]

    @property
    def supports(self) -> list[tuple[float, np.ndarray]]:
        return supports_of(self.constraints)

    @classmethod
    def from_captures(cls, depths: Sequence[np.ndarray], camera: CameraModel,
                      cfg: config.PerceptionConfig | None = None,
                      seed: int = 0) -> Background:
        """Combine empty-scene depth frames (each median-filtered like a live frame, then the
        per-pixel median of the valid returns) and fit the constraints to the result."""
        cfg = cfg or config.perception()
        if len(depths) == 0:
            raise PerceptionError("background: need at least one empty-scene depth frame")
        # Filtered like every frame, so that both agree at depth edges (thin walls).
        kernel = cfg.segmentation.median_kernel
        stack = np.stack([filter_depth(check_depth(d, camera), kernel) for d in depths])
        stack[stack <= 0] = np.nan
        with warnings.catch_warnings():  # pixels with no return in any frame: NaN, fine
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(stack, axis=0)
        return cls.from_depth(np.nan_to_num(med, nan=0.0).astype(np.float32), camera, cfg,
                              seed)

    @classmethod
    def from_depth(cls, depth: np.ndarray, camera: CameraModel,
                   cfg: config.PerceptionConfig | None = None, seed: int = 0) -> Background:
        """The model of an already combined (filtered) empty-scene depth image."""
        cfg = cfg or config.perception()
        cloud = organised_cloud(depth, camera).reshape(-1, 3)
        lo, hi = workspace_box()
        with np.errstate(invalid="ignore"):
            inside = np.all((cloud >= lo) & (cloud <= hi), axis=1)
        constraints = extract_constraints(cloud[inside], cfg.constraints, seed)
        return cls(depth, camera, constraints)

    def save(self, path: str | Path) -> None:
        """Keep the empty-scene depth (and the intrinsics it was taken with) in an .npz, so
        a cell captures its empty workspace once."""
        c = self.camera
        np.savez_compressed(path, depth=self.depth,
                            intrinsics=np.array([c.width, c.height, c.fx, c.fy, c.cx, c.cy]))

    @classmethod
    def load(cls, path: str | Path, camera: CameraModel | None = None,
             cfg: config.PerceptionConfig | None = None, seed: int = 0) -> Background:
        """An empty-scene model saved by ``save``; refused if taken with other intrinsics."""
        with np.load(path) as z:
            depth, intr = z["depth"], z["intrinsics"]
        camera = camera or CameraModel.from_config()
        mine = np.array([camera.width, camera.height, camera.fx, camera.fy, camera.cx,
                         camera.cy])
        if not np.allclose(intr, mine, rtol=0, atol=1e-6):
            raise PerceptionError(f"background {path}: taken with intrinsics {intr.tolist()},"
                                  f" the camera has {mine.tolist()}")
        return cls.from_depth(depth.astype(np.float32), camera, cfg, seed)


@dataclass
class Segmentation:
    """Instance labels (-1 none, 0..n-1 objects) and the constraint elements of a frame."""

    labels: np.ndarray  # (H, W) int32
    constraints: list[Constraint]
    depth: np.ndarray  # (H, W) float32 filtered depth the labels were computed on

    @property
    def count(self) -> int:
        return int(self.labels.max()) + 1 if self.labels.size else 0

    def masks(self) -> list[np.ndarray]:
        return [self.labels == k for k in range(self.count)]


def filter_depth(depth: np.ndarray, kernel: int) -> np.ndarray:
    """Median-filtered depth: D415 speckle and single dropped pixels gone, edges kept."""
    if kernel <= 1:
        return depth
    out = cv2.medianBlur(depth, kernel)
    # A dropped pixel whose window is mostly valid takes the median; keep valid ones valid.
    hole = (out <= 0) & (depth > 0)
    out[hole] = depth[hole]
    return out


def _in_workspace(depth: np.ndarray, camera: CameraModel,
                  candidates: np.ndarray | None = None) -> np.ndarray:
    """Pixels (of ``candidates``) whose base-frame point lies in the workspace box: the
    robot, the floor beyond the table and far walls are not objects."""
    lo, hi = workspace_box()
    if candidates is None:
        cloud = organised_cloud(depth, camera)
        with np.errstate(invalid="ignore"):
            return np.all((cloud >= lo) & (cloud <= hi), axis=-1)
    idx = np.flatnonzero(candidates & (depth > 0))
    rays, origin = camera.base_rays(), camera.T_base_cam[:3, 3]
    d = depth.reshape(-1)[idx]
    inside = np.ones(len(idx), dtype=bool)
    for k in range(3):
        v = rays[k][idx] * d + origin[k]
        inside &= (v >= lo[k]) & (v <= hi[k])
    out = np.zeros(depth.shape, dtype=bool)
    out.flat[idx[inside]] = True
    return out


def foreground(depth: np.ndarray, background: Background,
               cfg: config.PerceptionBackground) -> np.ndarray:
    """Pixels significantly in front of the empty scene (or where it had no return)."""
    bg = background.depth
    thr = np.maximum(cfg.min_threshold_m,
                     cfg.threshold_sigmas * cfg.depth_sigma_m_at_1m * np.square(depth))
    return (depth > 0) & ((bg <= 0) | (bg - depth > thr))


def _fallback(depth: np.ndarray, camera: CameraModel, cfg: config.PerceptionConfig,
              seed: int) -> tuple[np.ndarray, list[Constraint]]:
    """No empty scene: large planar pieces of this frame are constraints, the rest of the
    workspace is foreground."""
    seg, ccfg = cfg.segmentation, cfg.constraints
    cloud = organised_cloud(depth, camera)
    inside = _in_workspace(depth, camera)
    pts = cloud[inside]
    o3d.utility.random.seed(seed)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(
        ccfg.voxel_m)
    planar = np.zeros(depth.shape, dtype=bool)
    constraint_pts = []
    rest = pcd
    min_voxels = max(ccfg.min_plane_points, seg.fallback_min_plane_points // 8)
    for _ in range(ccfg.max_planes):
        if len(rest.points) < min_voxels:
            break
        model, inliers = fit_plane(rest, seg.fallback_plane_distance_m, ccfg)
        if len(inliers) < min_voxels:
            break
        plane_pts = np.asarray(rest.points)[inliers]
        rest = rest.select_by_index(inliers, invert=True)
        sub = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(plane_pts))
        labels = np.asarray(sub.cluster_dbscan(ccfg.cluster_eps_m, 5))
        normal = np.asarray(model[:3]) / np.linalg.norm(model[:3])
        for k in range(labels.max() + 1):
            piece = plane_pts[labels == k]
            extent = piece.max(axis=0) - piece.min(axis=0)
            if len(piece) < ccfg.min_cluster_points or extent.max() < seg.fallback_min_extent_m:
                continue  # an object's face, not structure
            constraint_pts.append(piece)
            lo_b, hi_b = piece.min(axis=0) - 0.01, piece.max(axis=0) + 0.01
            dist = np.abs(cloud @ normal + model[3])
            with np.errstate(invalid="ignore"):
                planar |= (dist < seg.fallback_plane_distance_m) & np.all(
                    (cloud >= lo_b) & (cloud <= hi_b), axis=-1)
    fg = inside & ~planar & (depth > 0)
    constraints = []
    if constraint_pts:
        constraints = extract_constraints(np.concatenate(constraint_pts), ccfg, seed)
    return fg, constraints


def segment(color: np.ndarray, depth: np.ndarray, camera: CameraModel,
            background: Background | None = None, cfg: config.PerceptionConfig | None = None,
            seed: int = 0) -> Segmentation:
    """Instances and constraints of a checked frame (colour uint8 RGB, depth metres)."""
    cfg = cfg or config.perception()
    d = filter_depth(depth, cfg.segmentation.median_kernel)
    if background is not None:
        if background.depth.shape != d.shape:
            raise PerceptionError(f"background is {background.depth.shape[1]}x"
                                  f"{background.depth.shape[0]}, frame {d.shape[1]}x"
                                  f"{d.shape[0]}")
        fg = _in_workspace(d, camera, foreground(d, background, cfg.background))
        constraints = background.constraints
    else:
        fg, constraints = _fallback(d, camera, cfg, seed)
    fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN,
                          np.ones((3, 3), np.uint8)).astype(bool)
    labels = split_instances(color, d, fg, cfg.segmentation, camera.rays())
    return Segmentation(labels, constraints, d)


def object_points(seg: Segmentation, camera: CameraModel, k: int,
                  max_points: int | None = None) -> np.ndarray:
    """Base-frame points of instance k (subsampled to ``max_points``)."""
    pts, _ = backproject(seg.depth, camera, seg.labels == k)
    pts = to_base(pts, camera)
    return subsample(pts, max_points) if max_points else pts
