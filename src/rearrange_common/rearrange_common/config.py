"""The cell's configuration: camera, workspace, Panda limits, gripper, costs, simulator.

Every node and tool reads these dataclasses, built from the YAML files in ``config/``
(installed to ``share/rearrange_common/config``). ``REARRANGE_CONFIG_DIR`` points at
another folder, e.g. a real cell's calibrated copy. The schemas live in ``config_files``,
one module per YAML file; this module loads the files and re-exports every schema class,
so callers write ``config.actors().push`` and ``config.ActorPush`` alike.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import yaml

from rearrange_common.config_files.actors import (  # noqa: F401 (re-exported)
    ActorCollision,
    ActorGrasp,
    ActorGsp,
    ActorKinematics,
    ActorNodeSettings,
    ActorOcclusion,
    ActorPoints,
    ActorPush,
    ActorsConfig,
    ActorTrain,
    ActorTrajectory,
)
from rearrange_common.config_files.cell import (  # noqa: F401 (re-exported)
    Camera,
    CellConfig,
    Costs,
    DepthNoise,
    DepthNoiseModel,
    Friction,
    Gripper,
    Physics,
    Render,
    Robot,
    RosNames,
    Settle,
    SimArm,
    SimConfig,
    SimGripper,
    Success,
    TaskConfig,
    Workspace,
)
from rearrange_common.config_files.coordinator import (  # noqa: F401 (re-exported)
    ACTION_HEADS,
    AUX_TARGETS,
    CoordinatorConfig,
    CoordinatorDecision,
    CoordinatorFreeSpace,
    CoordinatorLoss,
    CoordinatorModel,
    CoordinatorNode,
    CoordinatorTrain,
    GraphDims,
    NerpBaseline,
)
from rearrange_common.config_files.expert import (  # noqa: F401 (re-exported)
    ExpertConfig,
    ExpertCount,
    ExpertDataset,
    ExpertPlanner,
    ExpertSheet,
)
from rearrange_common.config_files.perception import (  # noqa: F401 (re-exported)
    PerceptionAETraining,
    PerceptionBackground,
    PerceptionConfig,
    PerceptionConstraints,
    PerceptionData,
    PerceptionEvaluation,
    PerceptionGeometry,
    PerceptionMatching,
    PerceptionMatchTraining,
    PerceptionSceneCounts,
    PerceptionSegmentation,
    PerceptionShape,
)
from rearrange_common.config_files.scenes import (  # noqa: F401 (re-exported)
    BinsScene,
    CompoundObjects,
    EverydayObject,
    Graspability,
    Interval,
    IntRange,
    NovelScene,
    ObjectPhysics,
    ObjectsConfig,
    PantryScene,
    Range,
    SamplerConfig,
    SceneColors,
    SceneCommon,
    ScenesConfig,
    ShelfScene,
    TableGeometry,
    TrainObjects,
)
from rearrange_common.schema import ConfigError, Joint7, Vec3, build  # noqa: F401

SCHEMAS: dict[str, type] = {
    "cell.yaml": CellConfig, "task.yaml": TaskConfig, "sim.yaml": SimConfig,
    "scenes.yaml": ScenesConfig, "objects.yaml": ObjectsConfig, "actors.yaml": ActorsConfig,
    "perception.yaml": PerceptionConfig, "expert.yaml": ExpertConfig,
    "coordinator.yaml": CoordinatorConfig,
}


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
