"""Schema of actors.yaml: actor_node's kinematics, trajectories, collision checks, object points,
grasping, GSP, pushing, GSP training and the actor node."""

from __future__ import annotations

from dataclasses import dataclass

from rearrange_common.schema import ConfigError, bounded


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
    rank_lever_penalty: float = bounded(0.0, 1.0)
    min_gsp_score: float = bounded(0.0, 1.0)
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
class ActorOcclusion:
    cell_px: int = bounded(1, 64)
    grow_cells: int = bounded(0, 8)
    margin_m: float = bounded(0.0, 0.1)
    rank_hidden_fingers_last: bool = bounded()
    max_hidden_fingers: float = bounded(0.0, 1.0)
    push_starts: bool = bounded()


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
    max_duration_s: float = bounded(1.0, 3600.0)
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
    max_detour_searches: int = bounded(0, 100)
    same_start_deg: float = bounded(0.0, 90.0)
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
    occlusion: ActorOcclusion
    gsp: ActorGsp
    push: ActorPush
    train: ActorTrain
    node: ActorNodeSettings

    def check(self, where: str) -> None:
        lo, hi = self.grasp.depth
        if lo > hi:
            raise ConfigError(f"{where or 'actors'}.grasp.depth: {lo} is above {hi}")
