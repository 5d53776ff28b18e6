"""Schema of expert.yaml: sim_bridge's expert planner, the training dataset and its
contact sheet."""

from __future__ import annotations

from dataclasses import dataclass

from rearrange_common.schema import ConfigError, bounded


@dataclass(frozen=True)
class ExpertPlanner:
    path_obstacles: str = bounded(choices=("constraints", "constraints_and_objects"))
    buffer_max_distance: float = bounded(0.0, 2.0)
    buffer_min_distance: float = bounded(0.0, 0.5)
    path_lift: float = bounded(0.0, 0.05)
    block_clearance: float = bounded(0.0, 0.1)
    goal_orientation: str = bounded(choices=("as_moved", "task"))
    buffer_grid: float = bounded(0.005, 0.2)
    buffer_clearance: float = bounded(0.0, 0.1)
    buffer_candidates: int = bounded(1, 100000)
    buffers_per_object: int = bounded(1, 8)
    max_expansions: int = bounded(1, 100000000)
    enumerate_ties: bool = True


@dataclass(frozen=True)
class ExpertCount:
    low: int = bounded(1, 16)
    high: int = bounded(1, 16)

    def check(self, where: str) -> None:
        if self.low > self.high:
            raise ConfigError(f"{where}: low {self.low} is above high {self.high}")


@dataclass(frozen=True)
class ExpertDataset:
    images_per_group: int = bounded(2, 1000)
    objects: ExpertCount = bounded()
    scenes: tuple[str, ...] = bounded(choices=("tabletop", "shelf", "bins", "pantry", "novel"))
    group_tries: int = bounded(1, 1000)
    config_tries: int = bounded(1, 100000)
    constraint_points: int = bounded(16, 1000000)
    png_compression: int = bounded(0, 9)
    renderer: str = bounded(choices=("tiny", "egl"), default="tiny")


@dataclass(frozen=True)
class ExpertSheet:
    fraction: float = bounded(0.0, 1.0, lo_open=True)
    pairs_per_page: int = bounded(1, 1000)
    tile_width: int = bounded(64, 1280)


@dataclass(frozen=True)
class ExpertConfig:
    planner: ExpertPlanner
    dataset: ExpertDataset
    sheet: ExpertSheet
