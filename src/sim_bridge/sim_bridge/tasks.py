"""Rearrangement tasks: the task file, loading a task into a simulator, ground-truth success.

A task is what the paper's experiments fix before a trial (Sec. V): the constraint layout, each
object with its start and goal pose, and tau. It is plain JSON (docs/task.schema.json,
docs/tasks.md) so the benchmark, the bridge node's load-task service and the dataset tools all
read the same file. A bad file is refused with a message naming the offending field, because a
silently wrong goal would only show up as a puzzling failed trial.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from rearrange_common import config
from sim_bridge import scenes
from sim_bridge.objects import ObjectSpec, SpecError, place_body, spawn_object

TASK_VERSION = 1
STATES = ("start", "goal")
_OBJECT_KEYS = ("id", "name", "shape", "dims", "color", "mass", "friction", "path", "parts",
                "scale", "start", "goal", "start_surface", "goal_surface")
_TOP_KEYS = ("version", "scene", "seed", "tau", "objects", "meta")
_DIGITS = 6


class TaskError(ValueError):
    """A task file is malformed; the message starts with the dotted path of the field."""


@dataclass(frozen=True)
class TaskObject:
    """One object of a task. Poses are [x, y, z, qx, qy, qz, qw] of the PyBullet base frame."""

    id: str
    spec: ObjectSpec
    start: tuple[float, ...]
    goal: tuple[float, ...]
    start_surface: str | None = None
    goal_surface: str | None = None

    @property
    def start_pose(self) -> tuple[float, ...]:
        return self.start

    @property
    def goal_pose(self) -> tuple[float, ...]:
        return self.goal

    def pose(self, state: str) -> tuple[float, ...]:
        if state not in STATES:
            raise ValueError(f"state: {state!r} is not one of {list(STATES)}")
        return self.start if state == "start" else self.goal

    def to_dict(self) -> dict:
        return {"id": self.id, **self.spec.to_dict(),
                "start": [round(v, _DIGITS) for v in self.start],
                "goal": [round(v, _DIGITS) for v in self.goal],
                "start_surface": self.start_surface, "goal_surface": self.goal_surface}


@dataclass
class Task:
    scene: str
    scene_params: dict
    objects: list[TaskObject]
    tau: float
    seed: int | None = None
    version: int = TASK_VERSION
    meta: dict = field(default_factory=dict)

    def object(self, object_id: str) -> TaskObject:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise KeyError(f"task has no object {object_id!r}")

    def to_dict(self) -> dict:
        return {"version": self.version, "scene": {"name": self.scene,
                                                   "params": self.scene_params},
                "seed": self.seed, "tau": self.tau,
                "objects": [o.to_dict() for o in self.objects], "meta": self.meta}

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent, sort_keys=False)

    @classmethod
    def from_dict(cls, data: Any) -> Task:
        return _parse(data)

    @classmethod
    def from_json(cls, text: str) -> Task:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise TaskError(f"task: not valid JSON: {err}") from None
        return _parse(data)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(self.to_json() + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Task:
        """Read a task file; relative mesh/URDF paths are taken relative to the file."""
        path = Path(path)
        try:
            task = cls.from_json(path.read_text())
        except FileNotFoundError:
            raise TaskError(f"task: no such file {str(path)!r}") from None
        except TaskError as err:
            raise TaskError(f"{path}: {err}") from None
        fixed = []
        for o in task.objects:
            if o.spec.path and not Path(o.spec.path).is_absolute() \
                    and (path.parent / o.spec.path).is_file():
                spec = ObjectSpec.from_dict({**o.spec.to_dict(),
                                             "path": str(path.parent / o.spec.path)})
                o = TaskObject(o.id, spec, o.start, o.goal, o.start_surface, o.goal_surface)
            fixed.append(o)
        task.objects = fixed
        return task


# --- validation ---------------------------------------------------------------------------

def _fail(where: str, message: str) -> TaskError:
    return TaskError(f"{where}: {message}")


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise _fail(where, f"expected a finite number, got {value!r}")
    return float(value)


def _pose(value: Any, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != 7:
        raise _fail(where, f"expected 7 numbers [x, y, z, qx, qy, qz, qw], got {value!r}")
    pose = tuple(_number(v, f"{where}[{i}]") for i, v in enumerate(value))
    norm = math.sqrt(sum(q * q for q in pose[3:]))
    if abs(norm - 1.0) > 1e-3:
        raise _fail(where, f"quaternion norm is {norm:.4f}, must be 1")
    return pose


def _parse_object(data: Any, where: str) -> TaskObject:
    if not isinstance(data, dict):
        raise _fail(where, f"expected an object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_OBJECT_KEYS))
    if unknown:
        raise _fail(f"{where}.{unknown[0]}", f"unknown key (expected {list(_OBJECT_KEYS)})")
    for key in ("id", "name", "shape", "start", "goal"):
        if key not in data:
            raise _fail(f"{where}.{key}", "missing key")
    for key in ("id", "name", "shape"):
        if not isinstance(data[key], str) or not data[key]:
            raise _fail(f"{where}.{key}", f"expected a non-empty string, got {data[key]!r}")
    for key in ("dims", "color"):
        if data.get(key) is not None:
            if not isinstance(data[key], list):
                raise _fail(f"{where}.{key}", f"expected a list, got {data[key]!r}")
            for i, v in enumerate(data[key]):
                _number(v, f"{where}.{key}[{i}]")
    for key in ("mass", "friction", "scale"):
        if data.get(key) is not None:
            _number(data[key], f"{where}.{key}")
    for key in ("path", "start_surface", "goal_surface"):
        if data.get(key) is not None and not isinstance(data[key], str):
            raise _fail(f"{where}.{key}", f"expected a string or null, got {data[key]!r}")
    parts = data.get("parts") or []
    if not isinstance(parts, list):
        raise _fail(f"{where}.parts", f"expected a list, got {parts!r}")
    for i, part in enumerate(parts):
        if not isinstance(part, dict) or not {"shape", "dims"} <= set(part):
            raise _fail(f"{where}.parts[{i}]", "expected {shape, dims, pos, quat}")
    try:
        spec = ObjectSpec.from_dict(data)
    except SpecError as err:
        raise _fail(f"{where}.{err.field}", err.message) from None
    except (TypeError, KeyError, ValueError) as err:
        raise _fail(f"{where}.parts", f"malformed part: {err}") from None
    return TaskObject(data["id"], spec, _pose(data["start"], f"{where}.start"),
                      _pose(data["goal"], f"{where}.goal"), data.get("start_surface"),
                      data.get("goal_surface"))


def _parse(data: Any) -> Task:
    if not isinstance(data, dict):
        raise _fail("task", f"expected a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - set(_TOP_KEYS))
    if unknown:
        raise _fail(f"task.{unknown[0]}", f"unknown key (expected {list(_TOP_KEYS)})")
    for key in ("version", "scene", "tau", "objects"):
        if key not in data:
            raise _fail(f"task.{key}", "missing key")
    if data["version"] != TASK_VERSION:
        raise _fail("task.version", f"{data['version']!r} is not supported "
                                    f"(this reader knows version {TASK_VERSION})")
    scene = data["scene"]
    if not isinstance(scene, dict) or not isinstance(scene.get("name"), str):
        raise _fail("task.scene", "expected {\"name\": ..., \"params\": {...}}")
    if scene["name"] not in scenes.SCENES:
        raise _fail("task.scene.name", f"{scene['name']!r} is not one of {list(scenes.SCENES)}")
    params = scene.get("params") or {}
    if not isinstance(params, dict):
        raise _fail("task.scene.params", f"expected an object, got {params!r}")
    try:
        scenes.scene_layout(scene["name"], params)
    except (ValueError, KeyError, TypeError) as err:
        raise _fail("task.scene.params", str(err)) from None
    tau = _number(data["tau"], "task.tau")
    if tau <= 0:
        raise _fail("task.tau", f"must be positive, got {tau}")
    seed = data.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise _fail("task.seed", f"expected an integer or null, got {seed!r}")
    if not isinstance(data["objects"], list) or not data["objects"]:
        raise _fail("task.objects", "expected a non-empty list")
    objects = [_parse_object(o, f"task.objects[{i}]") for i, o in enumerate(data["objects"])]
    ids = [o.id for o in objects]
    for i, object_id in enumerate(ids):
        if ids.index(object_id) != i:
            raise _fail(f"task.objects[{i}].id", f"duplicate id {object_id!r}")
    meta = data.get("meta") or {}
    if not isinstance(meta, dict):
        raise _fail("task.meta", f"expected an object, got {meta!r}")
    return Task(scene["name"], params, objects, tau, seed, TASK_VERSION, meta)


# --- simulation ---------------------------------------------------------------------------

def make_client() -> int:
    """A private DIRECT client with the cell's gravity, time step and solver settings."""
    phys = config.sim().physics
    client = p.connect(p.DIRECT)
    p.setGravity(0.0, 0.0, phys.gravity, physicsClientId=client)
    p.setPhysicsEngineParameter(fixedTimeStep=phys.time_step,
                                numSolverIterations=phys.solver_iterations,
                                physicsClientId=client)
    return client


def settle(client: int, bodies: Sequence[int], max_seconds: float | None = None) -> bool:
    """Step until every body is at rest for settle.hold_seconds; False on time-out.

    The same criterion as SimWorld.settle, for clients without a robot (the sampler's).
    """
    cfg, dt = config.sim().settle, config.sim().physics.time_step
    hold = max(1, round(cfg.hold_seconds / dt))
    still = 0
    for _ in range(max(1, round((max_seconds or cfg.max_seconds) / dt))):
        p.stepSimulation(physicsClientId=client)
        vels = [p.getBaseVelocity(b, physicsClientId=client) for b in bodies]
        rest = all(np.linalg.norm(v) < cfg.velocity_threshold
                   and np.linalg.norm(w) < cfg.angular_threshold for v, w in vels)
        still = still + 1 if rest else 0
        if still >= hold:
            return True
    return False


class LoadedTask(dict):
    """Object id -> body id, plus the scene built for it (``.scene``) and the ``.task``."""

    scene: scenes.SceneInstance
    task: Task


def _client_of(world_or_client: Any) -> int:
    return int(getattr(world_or_client, "client", world_or_client))


def _settle_any(world_or_client: Any, bodies: Sequence[int]) -> bool:
    if hasattr(world_or_client, "settle"):
        return bool(world_or_client.settle(list(bodies)))
    return settle(_client_of(world_or_client), bodies)


def load_task(world_or_client: Any, task: Task, state: str = "start",
              do_settle: bool = True) -> LoadedTask:
    """Build the task's scene, spawn its objects at the poses of ``state`` and let them settle.

    A SimWorld's own floor plane would be coplanar with the table top (z-fighting in the
    images), so it is lowered to the table's underside, where it still catches a dropped
    object. A task loaded before into the same world object is unloaded first, so objects
    and scenes never pile up.
    """
    client = _client_of(world_or_client)
    previous = getattr(world_or_client, "loaded_task", None)
    if isinstance(previous, LoadedTask):
        unload_task(world_or_client, previous)
    plane = getattr(world_or_client, "plane", None)
    if plane is not None:
        below = config.cell().workspace.table_height - config.scenes().table.thickness
        p.resetBasePositionAndOrientation(plane, (0, 0, below), (0, 0, 0, 1),
                                          physicsClientId=client)
    loaded = LoadedTask()
    loaded.task = task
    loaded.scene = scenes.build_scene(client, task.scene, params=task.scene_params)
    for o in task.objects:
        pose = o.pose(state)
        loaded[o.id] = spawn_object(client, o.spec, pose[:3], pose[3:])
    if do_settle:
        _settle_any(world_or_client, list(loaded.values()))
    if hasattr(world_or_client, "client"):
        world_or_client.loaded_task = loaded
    return loaded


def set_state(world_or_client: Any, task: Task, bodies: dict[str, int], state: str,
              do_settle: bool = True) -> None:
    """Put already-loaded objects at the poses of ``state`` (at rest) and settle them."""
    client = _client_of(world_or_client)
    for o in task.objects:
        pose = o.pose(state)
        place_body(client, bodies[o.id], pose[:3], pose[3:])
    if do_settle:
        _settle_any(world_or_client, list(bodies.values()))


def unload_task(world_or_client: Any, loaded: LoadedTask) -> None:
    """Remove a loaded task's objects and scene, so the next task starts from the bare cell."""
    remove_objects(world_or_client, loaded)
    loaded.scene.remove()
    if getattr(world_or_client, "loaded_task", None) is loaded:
        world_or_client.loaded_task = None


def remove_objects(world_or_client: Any, loaded: LoadedTask) -> None:
    """Take a loaded task's objects out of the world, keeping its scene (the empty cell)."""
    client = _client_of(world_or_client)
    for body in loaded.values():
        p.removeBody(body, physicsClientId=client)
    loaded.clear()


def object_errors(world_or_client: Any, task: Task, bodies: dict[str, int]) -> dict[str, float]:
    """Each object's 3-D distance (m) from its goal position, from ground truth."""
    client = _client_of(world_or_client)
    out = {}
    for o in task.objects:
        pos, _ = p.getBasePositionAndOrientation(bodies[o.id], physicsClientId=client)
        out[o.id] = float(np.linalg.norm(np.subtract(pos, o.goal[:3])))
    return out


def up_turn_deg(q_before, q_after) -> float:
    """The angle (degrees) between an object's up axis in two orientations (x, y, z, w): a
    set-down on its side or a knock-over, which the paper's positional success ignores."""
    from scipy.spatial.transform import Rotation

    up = [Rotation.from_quat(q).apply([0.0, 0.0, 1.0]) for q in (q_before, q_after)]
    return float(np.degrees(np.arccos(np.clip(np.dot(*up), -1.0, 1.0))))


def task_success(world_or_errors: Any, task: Task | None = None,
                 bodies: dict[str, int] | None = None, tau: float | None = None) -> bool:
    """Paper Definition 1: every object within tau of its goal.

    Either (world or client, task, bodies) or the dict that object_errors returned; tau
    defaults to the task's, else config/task.yaml's.
    """
    if isinstance(world_or_errors, dict):
        errors = world_or_errors
    else:
        if task is None or bodies is None:
            raise ValueError("task_success: give (world, task, bodies) or an errors dict")
        errors = object_errors(world_or_errors, task, bodies)
    tau = tau or (task.tau if task is not None else None) or config.task().success.tau_m
    return all(e <= tau for e in errors.values())
