"""Schema of perception.yaml: perception_node's segmentation, constraints, matching, voxels and
shape codes, their training and evaluation."""

from __future__ import annotations

from dataclasses import dataclass

from rearrange_common.schema import ConfigError, bounded


@dataclass(frozen=True)
class PerceptionBackground:
    captures: int = bounded(1, 100)
    depth_sigma_m_at_1m: float = bounded(0.0, 0.05)
    threshold_sigmas: float = bounded(0.0, 20.0)
    min_threshold_m: float = bounded(0.0, 0.1, lo_open=True)


@dataclass(frozen=True)
class PerceptionSegmentation:
    median_kernel: int = bounded(1, 5)
    depth_edge_m: float = bounded(0.0, 0.2, lo_open=True)
    depth_edge_relative: float = bounded(0.0, 0.2)
    color_edge: float = bounded(0.0, 2.0, lo_open=True)
    color_min_value: int = bounded(0, 255)
    min_pixels: int = bounded(1, 100000)
    fragment_pixels: int = bounded(1, 100000)
    fragment_chroma: float = bounded(0.0, 3.0)
    merge_chroma: float = bounded(0.0, 2.0)
    merge_continuity: float = bounded(0.0, 1.0)
    attach_distance_m: float = bounded(0.0, 0.1)
    rim_ratio: float = bounded(0.0, 1.0)
    small_piece_pixels: int = bounded(1, 100000)
    occlusion_line_share: float = bounded(0.0, 1.0)
    max_object_extent_m: float = bounded(0.0, 2.0, lo_open=True)
    fallback_plane_distance_m: float = bounded(0.0, 0.1, lo_open=True)
    fallback_min_plane_points: int = bounded(10, 1000000)
    fallback_min_extent_m: float = bounded(0.0, 5.0, lo_open=True)
    occlusion_gap_px: int = bounded(0, 50, default=2)

    def check(self, where: str) -> None:
        if self.median_kernel not in (1, 3, 5):
            raise ConfigError(f"{where}.median_kernel: must be 1, 3 or 5 (OpenCV float median)")


@dataclass(frozen=True)
class PerceptionConstraints:
    voxel_m: float = bounded(0.0, 0.1, lo_open=True)
    plane_distance_m: float = bounded(0.0, 0.1, lo_open=True)
    ransac_iterations: int = bounded(10, 100000)
    plane_refinements: int = bounded(0, 100)
    max_planes: int = bounded(1, 100)
    min_plane_points: int = bounded(3, 1000000)
    horizontal_tolerance_deg: float = bounded(0.0, 45.0, lo_open=True)
    cluster_eps_m: float = bounded(0.0, 0.5, lo_open=True)
    min_cluster_points: int = bounded(1, 1000000)
    grid_side_m: float = bounded(0.0, 5.0, lo_open=True)
    max_points: int = bounded(10, 1000000)


@dataclass(frozen=True)
class PerceptionGeometry:
    grid: int = bounded(32, 32)
    object_grid_side_m: float = bounded(0.0, 2.0, lo_open=True)
    support_tolerance_m: float = bounded(0.0, 0.1)
    max_points: int = bounded(10, 1000000)


@dataclass(frozen=True)
class PerceptionMatching:
    crop: int = bounded(16, 256)
    crop_margin: float = bounded(1.0, 3.0)
    depth_range_m: float = bounded(0.0, 1.0, lo_open=True)
    embedding: int = bounded(10, 10)
    margin: float = bounded(0.0, 2.0, lo_open=True)


@dataclass(frozen=True)
class PerceptionShape:
    code: int = bounded(12, 12)


@dataclass(frozen=True)
class PerceptionData:
    seed: int = bounded(0, 2 ** 31 - 1)
    train_objects: int = bounded(0, 100000)
    procedural_objects: int = bounded(0, 100000)
    group_size: int = bounded(1, 16)
    views: int = bounded(2, 100)
    val_fraction: float = bounded(0.0, 0.5)


@dataclass(frozen=True)
class PerceptionMatchTraining:
    seed: int = bounded(0, 2 ** 31 - 1)
    epochs: int = bounded(1, 10000)
    batch_objects: int = bounded(2, 4096)
    lr: float = bounded(0.0, 1.0, lo_open=True)
    weight_decay: float = bounded(0.0, 1.0)


@dataclass(frozen=True)
class PerceptionAETraining:
    seed: int = bounded(0, 2 ** 31 - 1)
    epochs: int = bounded(1, 10000)
    batch: int = bounded(1, 4096)
    lr: float = bounded(0.0, 1.0, lo_open=True)
    weight_decay: float = bounded(0.0, 1.0)
    pos_weight: float = bounded(0.0, 100.0, lo_open=True)


@dataclass(frozen=True)
class PerceptionSceneCounts:
    tabletop: int = bounded(1, 16)
    shelf: int = bounded(1, 16)
    bins: int = bounded(1, 16)
    pantry: int = bounded(1, 16)
    novel: int = bounded(1, 16)


@dataclass(frozen=True)
class PerceptionEvaluation:
    objects: PerceptionSceneCounts = bounded()
    latency_objects: int = bounded(1, 16)


@dataclass(frozen=True)
class PerceptionConfig:
    background: PerceptionBackground
    segmentation: PerceptionSegmentation
    constraints: PerceptionConstraints
    geometry: PerceptionGeometry
    matching: PerceptionMatching
    shape: PerceptionShape
    data: PerceptionData
    train_matching: PerceptionMatchTraining
    train_autoencoder: PerceptionAETraining
    evaluation: PerceptionEvaluation
