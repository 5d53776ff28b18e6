"""Schema of scenes.yaml and objects.yaml: the sim_bridge scenes, the task sampler and
the objects."""

from __future__ import annotations

from dataclasses import dataclass

from rearrange_common.schema import ConfigError, bounded

Rgba = tuple[float, ...]


@dataclass(frozen=True)
class Range:
    """A scene dimension: the fixed instance's value and the interval random variants draw."""

    default: float = bounded(-5.0, 5.0)
    low: float = bounded(-5.0, 5.0)
    high: float = bounded(-5.0, 5.0)

    def check(self, where: str) -> None:
        if not self.low <= self.default <= self.high:
            raise ConfigError(f"{where}: need low <= default <= high, got "
                              f"{self.low}, {self.default}, {self.high}")


@dataclass(frozen=True)
class IntRange:
    default: int = bounded(0, 100)
    low: int = bounded(0, 100)
    high: int = bounded(0, 100)

    def check(self, where: str) -> None:
        if not self.low <= self.default <= self.high:
            raise ConfigError(f"{where}: need low <= default <= high, got "
                              f"{self.low}, {self.default}, {self.high}")


@dataclass(frozen=True)
class Interval:
    low: float = bounded(-100.0, 100.0)
    high: float = bounded(-100.0, 100.0)

    def check(self, where: str) -> None:
        if self.low > self.high:
            raise ConfigError(f"{where}: low {self.low} is above high {self.high}")


@dataclass(frozen=True)
class SceneColors:
    table: Rgba = bounded(0.0, 1.0, length=4)
    board: Rgba = bounded(0.0, 1.0, length=4)
    riser: Rgba = bounded(0.0, 1.0, length=4)
    wall: Rgba = bounded(0.0, 1.0, length=4)
    bin: Rgba = bounded(0.0, 1.0, length=4)


@dataclass(frozen=True)
class SceneCommon:
    surface_margin: float = bounded(0.0, 0.2)
    wall_thickness: float = bounded(0.0, 0.1, lo_open=True)
    board_thickness: float = bounded(0.0, 0.1, lo_open=True)
    riser_inset: float = bounded(0.0, 0.05)
    overhang: float = bounded(0.0, 0.3)
    reach_polygon_sides: int = bounded(8, 512)
    colors: SceneColors = bounded()


@dataclass(frozen=True)
class TableGeometry:
    x: tuple[float, ...] = bounded(-3.0, 3.0, length=2)
    y: tuple[float, ...] = bounded(-3.0, 3.0, length=2)
    thickness: float = bounded(0.0, 0.5, lo_open=True)


@dataclass(frozen=True)
class ShelfScene:
    height: Range = bounded()
    depth: Range = bounded()
    sides: tuple[str, ...] = bounded(choices=("back", "left", "right"))
    upper_rise: Range = bounded()
    upper_depth: Range = bounded()
    upper_fraction: float = bounded(0.0, 1.0)
    upper_min_strip: float = bounded(0.0, 0.5)


@dataclass(frozen=True)
class BinsScene:
    count: IntRange = bounded()
    inner_x: Range = bounded()
    inner_y: Range = bounded()
    wall_height: Range = bounded()
    centre_x: Range = bounded()
    floor_thickness: float = bounded(0.0, 0.05, lo_open=True)
    gap: float = bounded(0.0, 0.3)


@dataclass(frozen=True)
class PantryScene:
    low_height: Range = bounded()
    high_height: Range = bounded()
    back_x: Range = bounded()
    front_x: Range = bounded()
    split_y: Range = bounded()
    side_wall_y: Range = bounded()
    side_wall_height: Range = bounded()
    back_wall_height: Range = bounded()


@dataclass(frozen=True)
class NovelScene:
    platform_height: Range = bounded()
    arm_depth: Range = bounded()
    arm_length: Range = bounded()
    arm_width: Range = bounded()
    arm_y0: Range = bounded()
    bin_size: Range = bounded()
    bin_centre_x: Range = bounded()
    bin_centre_y: Range = bounded()
    bin_wall_height: Range = bounded()
    divider_x: Interval = bounded()
    divider_y: Range = bounded()
    divider_height: Range = bounded()


@dataclass(frozen=True)
class SamplerConfig:
    object_clearance: float = bounded(0.0, 0.1)
    drop_height: float = bounded(0.0, 0.05)
    placement_tries: int = bounded(1, 100000)
    configuration_tries: int = bounded(1, 10000)
    start_tries: int = bounded(1, 10000)
    redraw_objects_after: int = bounded(1, 10000)
    max_shift: float = bounded(0.0, 0.2, lo_open=True)
    max_tilt_deg: float = bounded(0.0, 90.0, lo_open=True)
    level_tolerance: float = bounded(0.0, 0.1, lo_open=True)
    min_visible_pixels: int = bounded(0, 1000000)
    visibility_scale: float = bounded(0.05, 1.0)
    min_displacement: float = bounded(0.0, 1.0)
    task_reach: float = bounded(0.1, 0.855)


@dataclass(frozen=True)
class ScenesConfig:
    common: SceneCommon
    table: TableGeometry
    shelf: ShelfScene
    bins: BinsScene
    pantry: PantryScene
    novel: NovelScene
    sampler: SamplerConfig


@dataclass(frozen=True)
class ObjectPhysics:
    rolling_friction: float = bounded(0.0, 1.0)
    mesh_decomposition: str = bounded(choices=("vhacd", "hull"))
    vhacd_resolution: int = bounded(10000, 64000000)


@dataclass(frozen=True)
class Graspability:
    min_height: float = bounded(0.0, 0.2)


@dataclass(frozen=True)
class TrainObjects:
    cylinder_fraction: float = bounded(0.0, 1.0)
    wide_fraction: float = bounded(0.0, 1.0)
    narrow_side: Interval = bounded()
    any_side: Interval = bounded()
    wide_side: Interval = bounded()
    box_height: Interval = bounded()
    narrow_radius: Interval = bounded()
    wide_radius: Interval = bounded()
    cylinder_height: Interval = bounded()
    density: float = bounded(10.0, 5000.0)
    mass: Interval = bounded()
    saturation: Interval = bounded()
    value: Interval = bounded()


@dataclass(frozen=True)
class CompoundObjects:
    """Object set ``train_mixed``: coordinator_train's objects, ``fraction`` of them random
    unions of blocks and cylinders."""

    fraction: float = bounded(0.0, 1.0)
    min_parts: int = bounded(2, 16)
    max_parts: int = bounded(2, 16)
    stack_fraction: float = bounded(0.0, 1.0)
    side: Interval = bounded()
    height: Interval = bounded()
    radius: Interval = bounded()
    slim_fraction: float = bounded(0.0, 1.0)
    slim_side: Interval = bounded()
    slim_radius: Interval = bounded()
    max_extent: float = bounded(0.02, 1.0)

    def check(self, where: str) -> None:
        if self.min_parts > self.max_parts:
            raise ConfigError(f"{where}: min_parts {self.min_parts} is above max_parts "
                              f"{self.max_parts}")


@dataclass(frozen=True)
class EverydayObject:
    name: str = bounded()
    kind: str = bounded(choices=("box", "cylinder", "bowl", "plate", "mug", "bottle",
                                 "mustard", "banana", "tray"))
    dims: tuple[float, ...] = bounded(0.0, 4.0)
    color: Rgba = bounded(0.0, 1.0, length=4)
    mass: float = bounded(0.0, 20.0, lo_open=True)


@dataclass(frozen=True)
class ObjectsConfig:
    physics: ObjectPhysics
    grasp: Graspability
    train: TrainObjects
    coordinator_train: TrainObjects
    coordinator_compounds: CompoundObjects
    test: tuple[EverydayObject, ...]

    def check(self, where: str) -> None:
        names = [t.name for t in self.test]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where or 'objects'}.test: object names must be unique")
