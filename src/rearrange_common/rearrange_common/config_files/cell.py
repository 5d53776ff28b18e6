"""Schema of cell.yaml, task.yaml and sim.yaml: the cell (camera, workspace, Panda limits, gripper,
ROS names), the task (costs, tau, step limit) and the simulator."""

from __future__ import annotations

from dataclasses import dataclass

from rearrange_common.schema import ConfigError, Joint7, Vec3, bounded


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
    report_tilt_deg: float = bounded(0.0, 180.0, default=20.0)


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
