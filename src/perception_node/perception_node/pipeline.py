"""One call from an RGB-D frame to the per-object ingredients of the heterogeneous graph.

``Perception.observe(color, depth, camera_info)`` segments the frame (objects against the
empty-scene model, constraints from it), and for every object back-projects its pixels into
the robot base frame, builds its 32^3 grid at the fixed metric scale, encodes it with E_phi
(12-d shape code) and embeds its masked RGB-D crop with the Siamese net (10-d match feature):
paper Algorithm 1, lines 1-6 and 9-14. Constraints get the same treatment (their own points,
grid and code) once per empty-scene model, since they do not move.

This is the ROS-free core of the perception node; the node converts messages and calls it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from scipy import ndimage

from perception_node import models
from perception_node.constraints import Constraint
from perception_node.frames import CameraModel, PerceptionError, check_frame
from perception_node.geometry import (
    VoxelGrid,
    backproject,
    point_bounds,
    solid_grid,
    subsample,
    support_height,
    to_base,
)
from perception_node.matching import MatchNet, correspondence, make_crop
from perception_node.segmentation import Background, Segmentation, segment
from perception_node.shape_encoder import ShapeAutoencoder, ShapeEncoder
from rearrange_common import config


@dataclass
class ObjectObservation:
    """One perceived object. Geometry in panda_link0; ``centroid`` is the paper's 3-D
    location z (centre of the voxel solid, close to the volume centroid)."""

    id: str
    mask: np.ndarray  # (H, W) bool pixel mask
    points: np.ndarray  # (N, 3) visible points, subsampled
    centroid: np.ndarray  # (3,)
    extents: np.ndarray  # (3,) axis-aligned size, z from the support it stands on
    voxels: VoxelGrid  # 32^3 at geometry.object_grid_side_m
    shape_code: np.ndarray  # (12,) E_phi(V)
    match_features: np.ndarray  # (10,) Siamese h
    support_z: float  # height of the surface it stands on

    @property
    def pixel_count(self) -> int:
        return int(np.count_nonzero(self.mask))

    @property
    def node_feature(self) -> np.ndarray:
        """x = [E_phi(V), z] (paper Sec. IV-B): 12 + 3 numbers."""
        return np.concatenate([self.shape_code, self.centroid]).astype(np.float32)


@dataclass
class ConstraintObservation:
    """One constraint element: its own points, grid (geometry.grid_side_m cube) and code."""

    id: str
    kind: str
    points: np.ndarray
    centroid: np.ndarray
    extents: np.ndarray
    voxels: VoxelGrid
    shape_code: np.ndarray
    supports: list[tuple[float, np.ndarray]] = field(default_factory=list)

    @property
    def node_feature(self) -> np.ndarray:
        return np.concatenate([self.shape_code, self.centroid]).astype(np.float32)


@dataclass
class Observation:
    """Everything perception extracts from one frame."""

    objects: list[ObjectObservation]
    constraints: list[ConstraintObservation]
    labels: np.ndarray  # (H, W) int32, -1 none, k = objects[k]
    latency_ms: float  # segmentation + features
    frame_id: str
    stamp: Any = None
    timing_ms: dict[str, float] = field(default_factory=dict)

    def match_matrix(self) -> np.ndarray:
        return np.stack([o.match_features for o in self.objects]) if self.objects \
            else np.zeros((0, 10), np.float32)


def load_matcher(folder: str | None = None) -> MatchNet:
    state = models.load_state("matching", folder)
    net = MatchNet(state["hparams"].get("embedding", 10), state["hparams"].get("extras", 4))
    net.load_state_dict(state["state_dict"])
    return net.eval()


def load_autoencoder(folder: str | None = None) -> ShapeAutoencoder:
    """The whole shipped autoencoder (evaluation: reconstruction IoU)."""
    return ShapeAutoencoder.from_state_dict(models.load_state("autoencoder", folder)
                                            ["state_dict"]).eval()


def load_encoder(folder: str | None = None) -> ShapeEncoder:
    """E_phi of the shipped autoencoder (the decoder is only needed for training)."""
    state = models.load_state("autoencoder", folder)
    enc = ShapeEncoder(state["hparams"].get("code", 12))
    enc.load_state_dict({k.removeprefix("encoder."): v for k, v in state["state_dict"].items()
                         if k.startswith("encoder.")})
    return enc.eval()


@dataclass
class ObjectGeometry:
    """What the base-frame points of one object give: its support, grid, location, size."""

    support_z: float
    voxels: VoxelGrid
    centroid: np.ndarray
    extents: np.ndarray


def object_geometry(points: np.ndarray, supports: Sequence[tuple[float, np.ndarray]],
                    cfg: config.PerceptionConfig | None = None) -> ObjectGeometry:
    """The one definition of an object's grid, 3-D location z and extents from its visible
    base-frame points (training-data generators should call this too): the 2.5-D solid down
    to the support it stands on, z = the mean of the solid's voxel centres (near the volume
    centroid, unlike the mean of the visible points, which leans towards the camera)."""
    g = (cfg or config.perception()).geometry
    base = support_height(points, supports, g.support_tolerance_m)
    grid = solid_grid(points, g.object_grid_side_m, g.grid, base_z=base)
    lo, hi = point_bounds(points)
    lo[2] = min(lo[2], base)
    centroid = grid.mean_centre()
    if centroid is None:
        centroid = (lo + hi) / 2
    return ObjectGeometry(float(base), grid, centroid, hi - lo)


def constraint_grid(points: np.ndarray, kind: str, table_z: float | None,
                    cfg: config.PerceptionConfig | None = None) -> VoxelGrid:
    """The one definition of a constraint element's grid: the 2.5-D solid of its points
    down to the table (a bin or a shelf is solid to the table as far as anything on it is
    concerned; the table itself is its top) in the constraints.grid_side_m cube."""
    cfg = cfg or config.perception()
    return solid_grid(points, cfg.constraints.grid_side_m, cfg.geometry.grid,
                      base_z=None if kind == "table" else table_z)


class Perception:
    """Segmentation + features with loaded networks and an optional empty-scene model."""

    def __init__(self, camera: CameraModel | None = None, background: Background | None = None,
                 cfg: config.PerceptionConfig | None = None, matcher: MatchNet | None = None,
                 encoder: ShapeEncoder | None = None, models_dir: str | None = None,
                 threads: int | None = 1, seed: int = 0) -> None:
        """``threads``: torch intra-op threads for inference (1: the small per-object ops do
        not parallelise, and two cores are shared with the rest of the cell)."""
        self.cfg = cfg or config.perception()
        self.camera = camera or CameraModel.from_config()
        self.matcher = matcher or load_matcher(models_dir)
        self.encoder = encoder or load_encoder(models_dir)
        self.seed = seed
        if threads:
            torch.set_num_threads(threads)
        self.background: Background | None = None
        self._constraints: list[ConstraintObservation] = []
        if background is not None:
            self.set_background(background)

    # ---- the empty scene ----------------------------------------------------------------
    @property
    def constraints(self) -> list[ConstraintObservation]:
        """The constraint nodes of the current empty-scene model (empty without one)."""
        return list(self._constraints)

    def set_background(self, background: Background | Sequence[np.ndarray]) -> None:
        """Use an empty-scene model, or build one from empty-scene depth frames."""
        if not isinstance(background, Background):
            background = Background.from_captures(list(background), self.camera, self.cfg,
                                                  self.seed)
        self.background = background
        self._constraints = self.constraint_observations(background.constraints)

    def constraint_observations(self, constraints: list[Constraint]
                                ) -> list[ConstraintObservation]:
        """Points, grid and code of each constraint element."""
        if not constraints:
            return []
        table_z = min((s[0] for c in constraints for s in c.supports), default=None)
        grids = [constraint_grid(c.points, c.kind, table_z, self.cfg) for c in constraints]
        codes = self.encoder.encode_sparse(np.stack([g.occupancy for g in grids])).numpy()
        return [ConstraintObservation(c.id, c.kind, c.points, c.centroid, c.extents, g,
                                      code.astype(np.float32), c.supports)
                for c, g, code in zip(constraints, grids, codes, strict=True)]

    # ---- one frame ----------------------------------------------------------------------
    def observe(self, color: np.ndarray, depth: np.ndarray, camera_info: Any = None,
                stamp: Any = None) -> Observation:
        """Perceive one frame: checked, segmented, and every object's features."""
        camera, color, depth = self._checked(color, depth, camera_info)
        t0 = time.perf_counter()
        seg = segment(color, depth, camera, self.background, self.cfg, self.seed)
        t1 = time.perf_counter()
        if self.background is not None:
            constraints = self._constraints
        else:
            constraints = self.constraint_observations(seg.constraints)
        objects = self.describe(color, seg, camera, constraints)
        t2 = time.perf_counter()
        return Observation(objects, constraints, seg.labels, 1000.0 * (t2 - t0),
                           camera.frame_id, stamp,
                           {"segmentation": 1000.0 * (t1 - t0), "features": 1000.0 * (t2 - t1)})

    def _checked(self, color: np.ndarray, depth: np.ndarray, camera_info: Any
                 ) -> tuple[CameraModel, np.ndarray, np.ndarray]:
        """The frame's camera and the checked images (PerceptionError if they are unusable
        or taken with another camera size than the empty-scene model)."""
        camera = self.camera if camera_info is None else CameraModel.from_camera_info(
            camera_info)
        if self.background is not None and (camera.width, camera.height) != (
                self.background.camera.width, self.background.camera.height):
            raise PerceptionError(f"frame camera is {camera.width}x{camera.height} but the "
                                  f"empty-scene model was taken at "
                                  f"{self.background.camera.width}x"
                                  f"{self.background.camera.height}")
        color, depth = check_frame(color, depth, camera)
        return camera, color, depth

    def describe(self, color: np.ndarray, seg: Segmentation, camera: CameraModel,
                 constraints: list[ConstraintObservation]) -> list[ObjectObservation]:
        """Points, grid, code and match feature of every segmented instance."""
        gcfg = self.cfg.geometry
        supports = [s for c in constraints for s in c.supports]
        instances = self._instances(color, seg, camera)
        if not instances:
            return []
        geoms = [object_geometry(pts, supports, self.cfg) for _, pts, _ in instances]
        codes = self.encoder.encode_sparse(np.stack([g.voxels.occupancy for g in geoms]))
        feats = self.matcher.embed([crop for _, _, crop in instances])
        return [ObjectObservation(f"object_{k}", mask, subsample(pts, gcfg.max_points),
                                  g.centroid, g.extents, g.voxels,
                                  codes[k].numpy().astype(np.float32),
                                  feats[k].astype(np.float32), g.support_z)
                for k, ((mask, pts, _), g) in enumerate(zip(instances, geoms, strict=True))]

    def _instances(self, color: np.ndarray, seg: Segmentation, camera: CameraModel
                   ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """(mask, base-frame points, matching crop) of every instance with 3 points or more."""
        mcfg = self.cfg.matching
        out = []
        windows = ndimage.find_objects(seg.labels + 1)
        for k in range(seg.count):
            mask = seg.labels == k
            pts, _ = backproject(seg.depth, camera, mask, windows[k])
            if len(pts) < 3:
                continue
            pts = to_base(pts, camera)
            out.append((mask, pts, make_crop(color, seg.depth, mask, pts, camera.fx,
                                             mcfg.crop, mcfg.crop_margin, mcfg.depth_range_m,
                                             windows[k])))
        return out

    def locate(self, color: np.ndarray, depth: np.ndarray, reference: np.ndarray,
               camera_info: Any = None) -> np.ndarray:
        """The points (base frame, as ``observe`` gives them) of the instance whose match
        feature is nearest ``reference``; (0, 3) when nothing is segmented.

        ``observe`` without the shape codes and geometry that only the coordinator needs:
        the closed-loop push re-observes after every segment and wants just the pushed
        object back, picked exactly as ``observe`` + nearest match feature would pick it.
        """
        camera, color, depth = self._checked(color, depth, camera_info)
        seg = segment(color, depth, camera, self.background, self.cfg, self.seed)
        instances = self._instances(color, seg, camera)
        if not instances:
            return np.zeros((0, 3))
        feats = self.matcher.embed([crop for _, _, crop in instances])
        dist = np.linalg.norm(np.asarray(feats, dtype=np.float32)
                              - np.asarray(reference, dtype=np.float32), axis=1)
        return subsample(instances[int(np.argmin(dist))][1], self.cfg.geometry.max_points)


def match(current: Observation, goal: Observation) -> list[tuple[int, int, float]]:
    """One-to-one current -> goal correspondence by L2 distance of the match features."""
    return correspondence(current.match_matrix(), goal.match_matrix())
