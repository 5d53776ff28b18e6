"""The cell's configuration: camera, workspace, Panda limits, gripper, costs, simulator.

Every node and tool reads these dataclasses, built from the YAML files in ``config/``
(installed to ``share/rearrange_common/config``). ``REARRANGE_CONFIG_DIR`` points at
another folder, e.g. a real cell's calibrated copy.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from pathlib import Path

import yaml

from rearrange_common.schema import ConfigError, bounded, build

Vec3 = tuple[float, ...]
Joint7 = tuple[float, ...]


@dataclass(frozen=True)
class DepthNoise:
    enabled: bool
    depth_sigma_m_at_1m: float = bounded(0.0, 0.05)
    dropout_fraction: float = bounded(0.0, 0.5)


@dataclass(frozen=True)
class Camera:
    width: int = bounded(16, 4096)
    height: int = bounded(16, 4096)
    fx: float = bounded(1.0, 10000.0)
    fy: float = bounded(1.0, 10000.0)
    cx: float = bounded(0.0, 4096.0)
    cy: float = bounded(0.0, 4096.0)
    frame_id: str = bounded()
    rate_hz: float = bounded(0.1, 120.0)
    depth_min_m: float = bounded(0.0, 10.0, lo_open=True)
    depth_max_m: float = bounded(0.0, 20.0, lo_open=True)
    translation: Vec3 = bounded(-5.0, 5.0, length=3)
    rotation_xyzw: tuple[float, ...] = bounded(-1.0, 1.0, length=4)
    noise: DepthNoise = bounded()

    def check(self, where: str) -> None:
        if not (0 <= self.cx < self.width and 0 <= self.cy < self.height):
            raise ConfigError(f"{where}.cx/cy: principal point ({self.cx}, {self.cy}) lies "
                              f"outside the {self.width}x{self.height} image")
        if self.depth_min_m >= self.depth_max_m:
            raise ConfigError(f"{where}.depth_min_m: must be below depth_max_m")
        norm = sum(q * q for q in self.rotation_xyzw) ** 0.5
        if abs(norm - 1.0) > 1e-3:
            raise ConfigError(f"{where}.rotation_xyzw: quaternion norm is {norm:.4f}, must be 1")


@dataclass(frozen=True)
class Workspace:
    x: tuple[float, ...] = bounded(-2.0, 2.0, length=2)
    y: tuple[float, ...] = bounded(-2.0, 2.0, length=2)
    z: tuple[float, ...] = bounded(-1.0, 2.0, length=2)
    table_height: float = bounded(-1.0, 1.0)
    max_reach: float = bounded(0.1, 0.855)

    def check(self, where: str) -> None:
        for axis in ("x", "y", "z"):
            lo, hi = getattr(self, axis)
            if lo >= hi:
                raise ConfigError(f"{where}.{axis}: lower bound {lo} is not below upper {hi}")


@dataclass(frozen=True)
class Robot:
    base_frame: str = bounded()
    joint_names: tuple[str, ...] = bounded(length=7)
    finger_joint_names: tuple[str, ...] = bounded(length=2)
    position_lower: Joint7 = bounded(-3.2, 3.8, length=7)
    position_upper: Joint7 = bounded(-3.2, 3.8, length=7)
    velocity: Joint7 = bounded(0.0, 2.61, length=7, lo_open=True)
    acceleration: Joint7 = bounded(0.0, 20.0, length=7, lo_open=True)
    jerk: Joint7 = bounded(0.0, 10000.0, length=7, lo_open=True)
    effort: Joint7 = bounded(0.0, 87.0, length=7, lo_open=True)
    speed_scaling: float = bounded(0.0, 1.0, lo_open=True)
    home: Joint7 = bounded(-3.2, 3.8, length=7)

    def check(self, where: str) -> None:
        for i, (lo, hi) in enumerate(zip(self.position_lower, self.position_upper, strict=True)):
            if lo >= hi:
                raise ConfigError(f"{where}.position_lower[{i}]: {lo} is not below upper {hi}")
            if not lo <= self.home[i] <= hi:
                raise ConfigError(f"{where}.home[{i}]: {self.home[i]} outside [{lo}, {hi}]")


@dataclass(frozen=True)
class Gripper:
    max_width: float = bounded(0.0, 0.08, lo_open=True)
    usable_width: float = bounded(0.0, 0.08, lo_open=True)
    grasp_margin: float = bounded(0.0, 0.04)
    grasp_force: float = bounded(0.0, 140.0, lo_open=True)
    finger_friction: float = bounded(0.0, 5.0, lo_open=True)
    speed: float = bounded(0.0, 0.2, lo_open=True)


@dataclass(frozen=True)
class RosNames:
    color_topic: str = bounded()
    depth_topic: str = bounded()
    camera_info_topic: str = bounded()
    joint_states_topic: str = bounded()
    joint_states_rate_hz: float = bounded(0.1, 1000.0)
    trajectory_action: str = bounded()
    grasp_action: str = bounded()
    move_action: str = bounded()
    load_task_service: str = bounded()
    ground_truth_service: str = bounded()
    observation_topic: str = bounded()
    observe_goal_service: str = bounded()
    capture_background_service: str = bounded()
    execute_decision_action: str = bounded()
    decision_topic: str = bounded()
    rearrange_service: str = bounded()


@dataclass(frozen=True)
class CellConfig:
    camera: Camera
    workspace: Workspace
    robot: Robot
    gripper: Gripper
    ros: RosNames


@dataclass(frozen=True)
class Costs:
    push: float = bounded(0.0, 100.0, lo_open=True)
    pick_place: float = bounded(0.0, 100.0, lo_open=True)
    ungraspable_no_direct_path: float = bounded(0.0, 100.0, lo_open=True)


@dataclass(frozen=True)
class Success:
    tau_m: float = bounded(0.0, 0.5, lo_open=True)
    step_limit_factor: int = bounded(1, 100)
    episode_timeout_s: float = bounded(1.0, 36000.0, default=600.0)


@dataclass(frozen=True)
class TaskConfig:
    costs: Costs
    success: Success

    def step_limit(self, n_objects: int) -> int:
        """The paper's episode budget: 2N decisions for N objects."""
        return self.success.step_limit_factor * n_objects


@dataclass(frozen=True)
class Physics:
    time_step: float = bounded(0.0, 0.05, lo_open=True)
    solver_iterations: int = bounded(1, 1000)
    gravity: float = bounded(-20.0, 0.0)
    sleep_threshold: float = bounded(0.0, 1.0)


@dataclass(frozen=True)
class Friction:
    finger_lateral: float = bounded(0.0, 5.0)
    object_lateral: float = bounded(0.0, 5.0)
    floor_lateral: float = bounded(0.0, 5.0)
    spinning: float = bounded(0.0, 1.0)
    floor_rolling: float = bounded(0.0, 1.0, default=0.0)


@dataclass(frozen=True)
class SimGripper:
    gear_erp: float = bounded(0.0, 1.0, lo_open=True)
    gear_max_force: float = bounded(0.0, 1000.0, lo_open=True)
    move_tolerance_m: float = bounded(0.0, 0.02, lo_open=True)
    extra_time_s: float = bounded(0.0, 10.0, lo_open=True)
    stopped_speed_m_s: float = bounded(0.0, 0.1, lo_open=True)


@dataclass(frozen=True)
class Settle:
    max_seconds: float = bounded(0.0, 30.0, lo_open=True)
    velocity_threshold: float = bounded(0.0, 1.0, lo_open=True)
    angular_threshold: float = bounded(0.0, 10.0, lo_open=True)
    hold_seconds: float = bounded(0.0, 10.0)


@dataclass(frozen=True)
class SimArm:
    """The simulated joint controller and the observation (park) pose."""

    position_gain: float = bounded(0.0, 10.0, lo_open=True)
    velocity_gain: float = bounded(0.0, 10.0)
    start_tolerance_rad: float = bounded(0.0, 1.0, lo_open=True)
    path_tolerance_rad: float = bounded(0.0, 3.0, lo_open=True)
    goal_tolerance_rad: float = bounded(0.0, 1.0, lo_open=True)
    goal_time_s: float = bounded(0.0, 10.0)
    feedback_period_s: float = bounded(0.0, 10.0, lo_open=True)
    park: Joint7 = bounded(-3.2, 3.8, length=7)


@dataclass(frozen=True)
class Render:
    near_m: float = bounded(0.0, 1.0, lo_open=True)
    far_m: float = bounded(0.0, 100.0, lo_open=True)
    light_direction: Vec3 = bounded(-10.0, 10.0, length=3)
    renderer: str = bounded(choices=("tiny", "egl"))
    bridge_renderer: str = bounded(choices=("tiny", "egl"))

    def check(self, where: str) -> None:
        if self.near_m >= self.far_m:
            raise ConfigError(f"{where}.near_m: must be below far_m")


@dataclass(frozen=True)
class DepthNoiseModel:
    edge_jump_m: float = bounded(0.0, 1.0, lo_open=True)
    edge_share: float = bounded(0.0, 1.0)


@dataclass(frozen=True)
class SimConfig:
    physics: Physics
    friction: Friction
    gripper: SimGripper
    settle: Settle
    arm: SimArm
    render: Render
    depth_noise: DepthNoiseModel


SCHEMAS: dict[str, type] = {"cell.yaml": CellConfig, "task.yaml": TaskConfig, "sim.yaml": SimConfig}


# --- scenes.yaml and objects.yaml (sim_bridge scenes, objects and task sampler) ---------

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
    test: tuple[EverydayObject, ...]

    def check(self, where: str) -> None:
        names = [t.name for t in self.test]
        if len(set(names)) != len(names):
            raise ConfigError(f"{where or 'objects'}.test: object names must be unique")


SCHEMAS.update({"scenes.yaml": ScenesConfig, "objects.yaml": ObjectsConfig})


# --- actors.yaml (actor_node: kinematics, trajectories, collision, grasping, pushing) -----

@dataclass(frozen=True)
class ActorKinematics:
    grasp_frame: str = bounded()
    damping: float = bounded(0.0, 1.0, lo_open=True)
    max_iterations: int = bounded(1, 10000)
    stall_window: int = bounded(1, 10000)
    stall_ratio: float = bounded(0.0, 1.0, lo_open=True)
    step: float = bounded(0.0, 1.0, lo_open=True)
    restarts: int = bounded(1, 100)
    position_tolerance: float = bounded(0.0, 0.01, lo_open=True)
    orientation_tolerance_deg: float = bounded(0.0, 5.0, lo_open=True)
    joint_margin_rad: float = bounded(0.0, 0.2)
    reach_m: float = bounded(0.1, 1.2)


@dataclass(frozen=True)
class ActorTrajectory:
    sample_period_s: float = bounded(0.0, 0.1, lo_open=True)
    cartesian_tolerance: float = bounded(0.0, 0.1, lo_open=True)
    max_subdivisions: int = bounded(0, 10)


@dataclass(frozen=True)
class ActorCollision:
    link_padding: float = bounded(0.0, 0.05)
    check_step_rad: float = bounded(0.0, 0.5, lo_open=True)
    heightmap_cell: float = bounded(0.0, 0.1, lo_open=True)
    heightmap_min_points: int = bounded(1, 1000)
    heightmap_top_band: float = bounded(0.0, 0.1)
    heightmap_edge_pad: float = bounded(0.0, 0.1)
    floor_depth: float = bounded(0.0, 1.0, lo_open=True)
    support_step: float = bounded(0.0, 0.1, lo_open=True)
    support_min_points: int = bounded(1, 1000, default=1)


@dataclass(frozen=True)
class ActorPoints:
    stray_radius: float = bounded(0.0, 0.1, lo_open=True)
    stray_min_neighbours: int = bounded(1, 100)
    stray_max_fraction: float = bounded(0.0, 1.0)
    detached_gap: float = bounded(0.001, 0.1, default=0.015)
    detached_max_fraction: float = bounded(0.0, 1.0, default=0.0)
    detached_max_total: float = bounded(0.0, 1.0, default=0.1)


@dataclass(frozen=True)
class ActorGrasp:
    candidates: int = bounded(1, 10000)
    max_tilt_deg: float = bounded(0.0, 90.0)
    depth: tuple[float, ...] = bounded(0.0, 0.1, length=2)
    yaw_jitter_deg: float = bounded(0.0, 90.0)
    random_yaw_fraction: float = bounded(0.0, 1.0)
    top_face_share: float = bounded(0.0, 1.0)
    finger_below_target: float = bounded(0.0, 0.05)
    palm_above_target: float = bounded(0.0, 0.1)
    support_clearance: float = bounded(0.0, 0.05)
    approach_distance: float = bounded(0.0, 0.3, lo_open=True)
    lift_height: float = bounded(0.0, 0.4, lo_open=True)
    transfer_clearance: float = bounded(0.0, 0.3)
    release_height: float = bounded(0.0, 0.05)
    retreat_distance: float = bounded(0.0, 0.3, lo_open=True)
    approach_speed: float = bounded(0.0, 1.0, lo_open=True)
    carry_speed: float = bounded(0.0, 1.0, lo_open=True)
    carry_turn_rate: float = bounded(0.0, 3.0, lo_open=True)
    min_held_width: float = bounded(0.0, 0.08)
    grasp_epsilon: float = bounded(0.0, 0.08)
    open_margin: float = bounded(0.0, 0.08)
    way_in_margin: float = bounded(0.0, 0.02)
    completion: str = bounded(choices=("mirror", "extrude", "none"))
    rank_tilt_penalty: float = bounded(0.0, 1.0)
    rank_centre_penalty: float = bounded(0.0, 1.0)
    goal_slack: tuple[float, ...] = bounded(0.0, 0.05, lo_open=True)
    match_goal_yaw: bool = bounded()
    place_reference: str = bounded(choices=("rectangle", "area"))
    turn_step_deg: float = bounded(0.0, 90.0, lo_open=True)
    turn_tolerance: float = bounded(0.0, 0.05)
    turn_max_shift: float = bounded(0.0, 0.05)
    align_min_aspect: float = bounded(0.0, 100.0, default=0.0)
    goal_clear_above: float = bounded(0.0, 0.05, default=0.004)
    goal_yaw_last_resort: bool = bounded(default=True)


@dataclass(frozen=True)
class ActorGsp:
    grid: int = bounded(8, 64)
    extent: float = bounded(0.02, 0.5)
    channels: tuple[int, ...] = bounded(1, 256, length=3)
    hidden: int = bounded(1, 1024)


@dataclass(frozen=True)
class ActorPush:
    segment_length: float = bounded(0.0, 0.1, lo_open=True)
    speed: float = bounded(0.0, 0.5, lo_open=True)
    reposition_angle_deg: float = bounded(0.0, 90.0, lo_open=True)
    backoff: float = bounded(0.0, 0.2)
    lift: float = bounded(0.0, 0.3)
    start_gap: float = bounded(0.0, 0.1)
    start_step: float = bounded(0.0, 0.05, lo_open=True)
    max_start_back: float = bounded(0.0, 0.3)
    pusher_half_thickness: float = bounded(0.0, 0.05, lo_open=True)
    pusher_half_width: float = bounded(0.0, 0.05, lo_open=True)
    min_tip_clearance: float = bounded(0.0, 0.05)
    palm_clearance: float = bounded(0.0, 0.05)
    tall_pitch_deg: float = bounded(0.0, 60.0)
    tall_pitch_alternatives_deg: tuple[float, ...] = bounded(0.0, 60.0)
    goal_tolerance: float = bounded(0.0, 0.1, lo_open=True)
    max_pushes: int = bounded(1, 100)
    max_segments: int = bounded(1, 10000)
    mpc_angles_deg: tuple[float, ...] = bounded(-90.0, 90.0)
    voxel: float = bounded(0.0, 0.1, lo_open=True)
    min_visible_fraction: float = bounded(0.0, 1.0)
    track_iterations: int = bounded(1, 200)
    track_gate: float = bounded(0.0, 0.1, lo_open=True)
    track_voxel: float = bounded(0.0, 0.02)
    track_max_residual: float = bounded(0.0, 0.05, lo_open=True)
    self_filter_margin: float = bounded(0.0, 0.05)
    max_distance_from_base: float = bounded(0.1, 1.0)
    path_clearance: float = bounded(0.0, 0.05)
    detour_along: tuple[float, ...] = bounded(0.0, 1.0)
    detour_side: tuple[float, ...] = bounded(0.0, 0.5, lo_open=True)
    via_tolerance: float = bounded(0.0, 0.1, lo_open=True)
    max_legs: int = bounded(1, 10)
    max_pose_searches: int = bounded(1, 100)
    tip_friction: float = bounded(0.0, 5.0)


@dataclass(frozen=True)
class ActorTrain:
    val_fraction: float = bounded(0.0, 0.9, lo_open=True)
    batch_size: int = bounded(1, 65536)
    learning_rate: float = bounded(0.0, 1.0, lo_open=True)
    weight_decay: float = bounded(0.0, 1.0)
    max_epochs: int = bounded(1, 10000)
    patience: int = bounded(1, 1000)
    augment_flip: bool = bounded()


@dataclass(frozen=True)
class ActorNodeSettings:
    fresh_state_s: float = bounded(0.0, 10.0)


@dataclass(frozen=True)
class ActorsConfig:
    kinematics: ActorKinematics
    trajectory: ActorTrajectory
    collision: ActorCollision
    points: ActorPoints
    grasp: ActorGrasp
    gsp: ActorGsp
    push: ActorPush
    train: ActorTrain
    node: ActorNodeSettings

    def check(self, where: str) -> None:
        lo, hi = self.grasp.depth
        if lo > hi:
            raise ConfigError(f"{where or 'actors'}.grasp.depth: {lo} is above {hi}")


SCHEMAS["actors.yaml"] = ActorsConfig


# --- perception.yaml (perception_node: segmentation, matching, voxels, shape codes) -------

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


SCHEMAS["perception.yaml"] = PerceptionConfig


# --- expert.yaml (sim_bridge: expert planner, training dataset, contact sheet) -------------

@dataclass(frozen=True)
class ExpertPlanner:
    path_obstacles: str = bounded(choices=("constraints", "constraints_and_objects"))
    buffer_max_distance: float = bounded(0.0, 2.0)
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


SCHEMAS["expert.yaml"] = ExpertConfig


# --- coordinator.yaml (HetGNN coordinator and learned baselines) -------------------------


@dataclass(frozen=True)
class GraphDims:
    shape_code_dim: int = bounded(1, 1024)
    location_dim: int = bounded(1, 16)


@dataclass(frozen=True)
class CoordinatorModel:
    hidden: int = bounded(1, 4096)
    heads: int = bounded(1, 16)
    layers: int = bounded(1, 16)
    head_hidden: int = bounded(1, 4096)
    dropout: float = bounded(0.0, 0.9)
    conv: str = "gatv2"
    edge_offset_scale_m: float = bounded(0.0, 10.0, default=0.0)
    edge_path_features: bool = False

    def check(self, where: str) -> None:
        if self.conv not in ("gat", "gatv2"):
            raise ConfigError(f"{where}.conv: {self.conv!r} is not 'gat' or 'gatv2'")
        if self.edge_path_features and self.edge_offset_scale_m <= 0:
            raise ConfigError(f"{where}.edge_path_features needs edge_offset_scale_m > 0 "
                              "(the features are distances in units of that scale)")


# The expert's per-object facts a graph network may also be trained to predict (training
# only; sim_bridge.dataset group arrays of the same names).
AUX_TARGETS = ("direct", "occupant", "graspable")


@dataclass(frozen=True)
class CoordinatorLoss:
    huber_delta: float = bounded(0.0, 100.0, lo_open=True)
    action_weight: float = bounded(0.0, 100.0)
    aux_weight: float = bounded(0.0, 100.0, default=0.0)
    aux_targets: tuple[str, ...] = bounded(choices=AUX_TARGETS, default=())


@dataclass(frozen=True)
class CoordinatorTrain:
    epochs: int = bounded(1, 10000)
    batch_size: int = bounded(1, 100000)
    lr: float = bounded(0.0, 1.0, lo_open=True)
    weight_decay: float = bounded(0.0, 1.0)
    patience: int = bounded(1, 1000)
    val_fraction: float = bounded(0.0, 0.9, lo_open=True)
    seed: int = bounded(0, 2**31)
    height_shift_m: float = bounded(0.0, 0.5, default=0.0)
    code_noise: float = bounded(0.0, 5.0, default=0.0)
    lr_decay: float = bounded(0.0, 1.0, lo_open=True, default=1.0)
    lr_decay_patience: int = bounded(1, 1000, default=2)


@dataclass(frozen=True)
class CoordinatorDecision:
    push_threshold: float = bounded(0.0, 1.0)
    stop_margin_m: float = bounded(0.0, 0.02)
    min_progress_m: float = bounded(0.0, 0.1, default=0.0)
    grasp_width_tolerance_m: float = bounded(0.0, 0.05, default=0.01)


@dataclass(frozen=True)
class NerpBaseline:
    k_neighbours: int = bounded(1, 64)
    push_mask_pixels: int = bounded(1, 640 * 480)


@dataclass(frozen=True)
class CoordinatorNode:
    goal_timeout_s: float = bounded(0.1, 600.0)
    observation_timeout_s: float = bounded(0.1, 600.0)
    actor_timeout_s: float = bounded(1.0, 3600.0)
    episode_timeout_s: float = bounded(1.0, 36000.0)


@dataclass(frozen=True)
class CoordinatorFreeSpace:
    radii_m: tuple[float, ...] = bounded(0.01, 1.0)
    directions: int = bounded(1, 360)
    clearance_m: float = bounded(0.0, 0.5)
    tries: int = bounded(1, 20)
    typical_width_m: float = bounded(0.0, 0.5)
    fallback_clearance_m: float = bounded(0.0, 0.5)
    footprint_clearance_m: float = bounded(0.0, 0.5, default=0.03)
    footprint_fallback_m: float = bounded(0.0, 0.5, default=0.01)
    pusher_room_m: float = bounded(0.0, 0.5, default=0.15)
    level_tolerance_m: float = bounded(0.0, 0.1, default=0.01)
    level_ring_m: float = bounded(0.0, 0.2, default=0.03)
    level_margin_m: float = bounded(0.0, 0.1, default=0.01)
    level_min_points: int = bounded(1, 1000, default=2)
    grid_step_m: float = bounded(0.005, 0.2, default=0.02)
    reach_margin_m: float = bounded(0.0, 0.2, default=0.01)
    open_room_m: float = bounded(0.0, 0.3, default=0.05)
    push_room_m: float = bounded(0.0, 0.3, default=0.06)


@dataclass(frozen=True)
class CoordinatorConfig:
    graph: GraphDims
    model: CoordinatorModel
    loss: CoordinatorLoss
    train: CoordinatorTrain
    decision: CoordinatorDecision
    nerp: NerpBaseline
    node: CoordinatorNode
    free_space: CoordinatorFreeSpace


SCHEMAS["coordinator.yaml"] = CoordinatorConfig


def coordinator(folder: str | Path | None = None) -> CoordinatorConfig:
    """HetGNN and baseline hyper-parameters, losses and decision rule."""
    return _load_cached(str(Path(folder or config_dir()) / "coordinator.yaml"))


def config_dir() -> Path:
    """Where the config files are: $REARRANGE_CONFIG_DIR, the installed share, or the repo."""
    env = os.environ.get("REARRANGE_CONFIG_DIR")
    if env:
        return Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("rearrange_common")) / "config"
        if share.is_dir():
            return share
    except (ImportError, LookupError, ValueError):
        pass
    repo = Path(__file__).resolve().parents[3] / "config"
    if repo.is_dir():
        return repo
    raise ConfigError("no config folder found: set REARRANGE_CONFIG_DIR or build the workspace")


def load_file(path: str | Path, schema: type | None = None):
    """Load and validate one YAML file; the schema is chosen by file name unless given."""
    path = Path(path)
    schema = schema or SCHEMAS.get(path.name)
    if schema is None:
        raise ConfigError(f"{path}: no schema for a file named {path.name!r} "
                          f"(known: {sorted(SCHEMAS)})")
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: file not found") from None
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML: {err}") from None
    try:
        return build(schema, data)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


@functools.cache
def _load_cached(path: str):
    return load_file(path)


def cell(folder: str | Path | None = None) -> CellConfig:
    """The cell: camera, workspace, Panda limits and gripper."""
    return _load_cached(str(Path(folder or config_dir()) / "cell.yaml"))


def task(folder: str | Path | None = None) -> TaskConfig:
    """Costs, tau and the step limit."""
    return _load_cached(str(Path(folder or config_dir()) / "task.yaml"))


def sim(folder: str | Path | None = None) -> SimConfig:
    """Simulator settings."""
    return _load_cached(str(Path(folder or config_dir()) / "sim.yaml"))


def scenes(folder: str | Path | None = None) -> ScenesConfig:
    """Scene (environmental constraint) generators: default instances and sampling ranges."""
    return _load_cached(str(Path(folder or config_dir()) / "scenes.yaml"))


def objects(folder: str | Path | None = None) -> ObjectsConfig:
    """Training object ranges, the everyday test set and object physics."""
    return _load_cached(str(Path(folder or config_dir()) / "objects.yaml"))


def actors(folder: str | Path | None = None) -> ActorsConfig:
    """Actor settings: IK, trajectories, collision checks, object points, grasping, GSP,
    pushing, GSP training and the actor node."""
    return _load_cached(str(Path(folder or config_dir()) / "actors.yaml"))


def perception(folder: str | Path | None = None) -> PerceptionConfig:
    """Segmentation, matching, voxel and shape-code settings, training and evaluation."""
    return _load_cached(str(Path(folder or config_dir()) / "perception.yaml"))


def expert(folder: str | Path | None = None) -> ExpertConfig:
    """Expert planner, training-dataset generation and contact-sheet settings."""
    return _load_cached(str(Path(folder or config_dir()) / "expert.yaml"))
