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
class CellConfig:
    camera: Camera
    workspace: Workspace
    robot: Robot
    gripper: Gripper


@dataclass(frozen=True)
class Costs:
    push: float = bounded(0.0, 100.0, lo_open=True)
    pick_place: float = bounded(0.0, 100.0, lo_open=True)
    ungraspable_no_direct_path: float = bounded(0.0, 100.0, lo_open=True)


@dataclass(frozen=True)
class Success:
    tau_m: float = bounded(0.0, 0.5, lo_open=True)
    step_limit_factor: int = bounded(1, 100)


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


@dataclass(frozen=True)
class Friction:
    finger_lateral: float = bounded(0.0, 5.0)
    object_lateral: float = bounded(0.0, 5.0)
    floor_lateral: float = bounded(0.0, 5.0)
    spinning: float = bounded(0.0, 1.0)


@dataclass(frozen=True)
class SimGripper:
    gear_erp: float = bounded(0.0, 1.0, lo_open=True)
    gear_max_force: float = bounded(0.0, 1000.0, lo_open=True)


@dataclass(frozen=True)
class Settle:
    max_seconds: float = bounded(0.0, 30.0, lo_open=True)
    velocity_threshold: float = bounded(0.0, 1.0, lo_open=True)


@dataclass(frozen=True)
class SimConfig:
    physics: Physics
    friction: Friction
    gripper: SimGripper
    settle: Settle


SCHEMAS: dict[str, type] = {"cell.yaml": CellConfig, "task.yaml": TaskConfig, "sim.yaml": SimConfig}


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
