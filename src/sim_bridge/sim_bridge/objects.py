"""Objects of the cell: their description, their geometry and spawning them in PyBullet.

An ``ObjectSpec`` is plain data (it goes into task files), and everything else is derived
from it: the footprint and the narrowest grasp width that decide whether the 8 cm gripper can
pick it (the expert's first criterion, paper Sec. IV-E), the offset from its base to its
origin that the sampler needs to stand it on a surface, and the PyBullet body itself.

The body frame of every spawned object is its PyBullet base frame (the inertial frame): the
centre of a box or cylinder, the volume centroid of a compound, the bounding-box centre of a
mesh, and the URDF's own base inertial frame. Task poses and goal errors use that frame.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as p
from matplotlib.colors import hsv_to_rgb
from scipy.spatial.transform import Rotation

from rearrange_common import config
from sim_bridge import geometry2d as g2
from sim_bridge import mesh_assets
from sim_bridge.compound_objects import compound_parts
from sim_bridge.object_shapes import (
    BUILDERS,
    MAX_PARTS,
    PART_SHAPES,
    Part,
    part_points,
    part_volume,
)

SHAPES = ("box", "cylinder", "compound", "mesh", "urdf")
IDENTITY = (0.0, 0.0, 0.0, 1.0)
_DIMS = {"box": 3, "cylinder": 2}
_PART_DIMS = {"box": 3, "cylinder": 2, "sphere": 1}


class SpecError(ValueError):
    """An object description is invalid; ``field`` names the offending field."""

    def __init__(self, name: str, field: str, message: str) -> None:
        super().__init__(f"object {name!r}: {field}: {message}")
        self.field, self.message = field, message


@dataclass(frozen=True)
class ObjectSpec:
    """What an object is, independent of where it stands.

    dims: box (x, y, z) full sizes; cylinder (radius, height); empty for the other shapes.
    parts: the primitives of a compound. path and scale: a mesh (.obj/.stl) or URDF file.
    color, mass, friction: None means the file's own (mesh/URDF) or the config default.
    """

    name: str
    shape: str
    dims: tuple[float, ...] = ()
    color: tuple[float, ...] | None = None
    mass: float | None = None
    friction: float | None = None
    path: str | None = None
    parts: tuple[Part, ...] = ()
    scale: float = 1.0

    def __post_init__(self) -> None:
        problem = _problem(self)
        if problem:
            raise SpecError(self.name, *problem)

    def to_dict(self) -> dict:
        return {"name": self.name, "shape": self.shape, "dims": list(self.dims),
                "color": None if self.color is None else list(self.color), "mass": self.mass,
                "friction": self.friction, "path": self.path,
                "parts": [part.to_dict() for part in self.parts], "scale": self.scale}

    @classmethod
    def from_dict(cls, data: dict) -> ObjectSpec:
        parts = tuple(Part(q["shape"], tuple(q["dims"]), tuple(q.get("pos", (0, 0, 0))),
                           tuple(q.get("quat", IDENTITY))) for q in data.get("parts") or ())
        color = data.get("color")
        return cls(name=data["name"], shape=data["shape"], dims=tuple(data.get("dims") or ()),
                   color=None if color is None else tuple(color), mass=data.get("mass"),
                   friction=data.get("friction"), path=data.get("path"), parts=parts,
                   scale=data.get("scale", 1.0))


def _problem(spec: ObjectSpec) -> tuple[str, str] | None:
    """The first thing wrong with a spec, as (field, message), so errors name the field."""
    if spec.shape not in SHAPES:
        return "shape", f"{spec.shape!r} is not one of {list(SHAPES)}"
    if spec.shape in _DIMS and (len(spec.dims) != _DIMS[spec.shape]
                                or min(spec.dims, default=0) <= 0):
        return "dims", f"a {spec.shape} needs {_DIMS[spec.shape]} positive sizes, got {spec.dims}"
    if spec.shape == "compound":
        if not 1 <= len(spec.parts) <= MAX_PARTS:
            return "parts", f"a compound needs 1 to {MAX_PARTS} parts, got {len(spec.parts)}"
        for i, part in enumerate(spec.parts):
            if part.shape not in PART_SHAPES:
                return f"parts[{i}].shape", f"{part.shape!r} is not one of {list(PART_SHAPES)}"
            if len(part.dims) != _PART_DIMS[part.shape] or min(part.dims) <= 0:
                return f"parts[{i}].dims", f"need {_PART_DIMS[part.shape]} positive sizes"
            if len(part.pos) != 3 or len(part.quat) != 4:
                return f"parts[{i}].pos", "pos needs 3 values and quat 4"
    if spec.shape in ("mesh", "urdf") and not spec.path:
        return "path", f"a {spec.shape} needs a file path"
    if spec.color is not None and (len(spec.color) != 4
                                   or not all(0.0 <= c <= 1.0 for c in spec.color)):
        return "color", f"expected RGBA in [0, 1], got {spec.color}"
    if spec.color is None and spec.shape in ("box", "cylinder", "compound"):
        return "color", "primitive objects need an RGBA colour"
    if spec.mass is not None and not spec.mass > 0:
        return "mass", f"must be positive, got {spec.mass}"
    if spec.mass is None and spec.shape != "urdf":
        return "mass", "only a URDF may leave its mass to the file"
    if spec.friction is not None and not spec.friction >= 0:
        return "friction", f"must be >= 0, got {spec.friction}"
    if not spec.scale > 0:
        return "scale", f"must be positive, got {spec.scale}"
    return None


# --- geometry -----------------------------------------------------------------------------

@functools.lru_cache(maxsize=512)
def _centroid(parts: tuple[Part, ...]) -> np.ndarray:
    volumes = np.array([part_volume(q) for q in parts])
    centres = np.array([q.pos for q in parts])
    return volumes @ centres / volumes.sum()


@functools.lru_cache(maxsize=512)
def body_points(spec: ObjectSpec) -> np.ndarray:
    """Points whose convex hull encloses the object, in its body frame (see module doc)."""
    if spec.shape in ("box", "cylinder"):
        return part_points(Part(spec.shape, spec.dims))
    if spec.shape == "compound":
        c = _centroid(spec.parts)
        return np.concatenate([part_points(q) for q in spec.parts]) - c
    if spec.shape == "mesh":
        v = mesh_assets.vertices(spec.path) * spec.scale
        return v - (v.min(axis=0) + v.max(axis=0)) / 2
    return mesh_assets.urdf_points(spec.path, spec.scale)


def world_points(spec: ObjectSpec, quat: Sequence[float] = IDENTITY) -> np.ndarray:
    """The body points rotated by ``quat`` (still relative to the body origin)."""
    return Rotation.from_quat(quat).apply(body_points(spec))


def footprint(spec: ObjectSpec, quat: Sequence[float] = IDENTITY) -> g2.Polygon:
    """Convex footprint in the table plane, relative to the body origin."""
    return g2.hull(world_points(spec, quat)[:, :2])


def horizontal_extents(spec: ObjectSpec, quat: Sequence[float] = IDENTITY) -> tuple[float, float]:
    """Footprint size along the world x and y axes at this orientation."""
    pts = world_points(spec, quat)[:, :2]
    dx, dy = pts.max(axis=0) - pts.min(axis=0)
    return float(dx), float(dy)


def bottom_offset(spec: ObjectSpec, quat: Sequence[float] = IDENTITY) -> float:
    """How far the object reaches below its origin: stand it on z0 by putting its origin at
    z0 + bottom_offset."""
    return float(-world_points(spec, quat)[:, 2].min())


def height(spec: ObjectSpec, quat: Sequence[float] = IDENTITY) -> float:
    z = world_points(spec, quat)[:, 2]
    return float(z.max() - z.min())


def min_grasp_width(spec: ObjectSpec, quat: Sequence[float] = IDENTITY) -> float:
    """Narrowest horizontal width of the footprint: what a top-down parallel grasp must span."""
    return g2.min_width(world_points(spec, quat)[:, :2])[0]


def is_graspable(spec: ObjectSpec, quat: Sequence[float] = IDENTITY) -> bool:
    """Whether a top-down grasp fits: some width within the usable opening less the margin,
    and tall enough for the fingertips to close below its top."""
    gripper = config.cell().gripper
    limit = gripper.usable_width - gripper.grasp_margin
    return (min_grasp_width(spec, quat) <= limit
            and height(spec, quat) >= config.objects().grasp.min_height)


# --- spawning -----------------------------------------------------------------------------

def _shape_args(parts: Sequence[Part], offset: np.ndarray) -> tuple[dict, list, list]:
    """Argument lists shared by createCollisionShapeArray and createVisualShapeArray, and
    the part frames relative to the body origin."""
    kinds = {"box": p.GEOM_BOX, "cylinder": p.GEOM_CYLINDER, "sphere": p.GEOM_SPHERE}
    return {
        "shapeTypes": [kinds[q.shape] for q in parts],
        "halfExtents": [[d / 2 for d in q.dims] if q.shape == "box" else [0, 0, 0]
                        for q in parts],
        "radii": [q.dims[0] if q.shape != "box" else 0.0 for q in parts],
        "lengths": [q.dims[1] if q.shape == "cylinder" else 0.0 for q in parts],
    }, [list(np.asarray(q.pos) - offset) for q in parts], [list(q.quat) for q in parts]


def _primitive_shapes(client: int, spec: ObjectSpec) -> tuple[int, int]:
    parts = spec.parts if spec.shape == "compound" else (Part(spec.shape, spec.dims),)
    offset = _centroid(spec.parts) if spec.shape == "compound" else np.zeros(3)
    args, positions, orientations = _shape_args(parts, offset)
    col = p.createCollisionShapeArray(**args, collisionFramePositions=positions,
                                      collisionFrameOrientations=orientations,
                                      physicsClientId=client)
    vis = p.createVisualShapeArray(**args, rgbaColors=[list(spec.color)] * len(parts),
                                   visualFramePositions=positions,
                                   visualFrameOrientations=orientations,
                                   physicsClientId=client)
    return col, vis


def _mesh_shapes(client: int, spec: ObjectSpec) -> tuple[int, int]:
    v = mesh_assets.vertices(spec.path) * spec.scale
    shift = list(-(v.min(axis=0) + v.max(axis=0)) / 2)
    scale = [spec.scale] * 3
    col = p.createCollisionShape(p.GEOM_MESH, fileName=mesh_assets.collision_file(spec.path),
                                 meshScale=scale, collisionFramePosition=shift,
                                 physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh_assets.visual_file(spec.path),
                              meshScale=scale, visualFramePosition=shift,
                              rgbaColor=list(spec.color or (0.6, 0.6, 0.6, 1.0)),
                              physicsClientId=client)
    return col, vis


def place_body(client: int, body: int, pos: Sequence[float],
                quat: Sequence[float] = IDENTITY) -> None:
    """Teleport an object, stop it and wake it: PyBullet leaves a sleeping body asleep where
    it is put, so an object teleported into the air would hover there (objects sleep at
    rest, sim.yaml physics.sleep_threshold). Every object teleport goes through here."""
    p.resetBasePositionAndOrientation(body, list(pos), list(quat), physicsClientId=client)
    p.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=client)
    p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP,
                     physicsClientId=client)


def spawn_object(client: int, spec: ObjectSpec, pos: Sequence[float],
                 quat: Sequence[float] = IDENTITY) -> int:
    """Create the object as a dynamic body with its pose, mass and friction; returns its id."""
    sim = config.sim()
    if spec.shape == "urdf":
        body = p.loadURDF(mesh_assets.resolve(spec.path), list(pos), list(quat),
                          globalScaling=spec.scale, physicsClientId=client)
        if spec.mass is not None:
            p.changeDynamics(body, -1, mass=spec.mass, physicsClientId=client)
    else:
        col, vis = (_mesh_shapes if spec.shape == "mesh" else _primitive_shapes)(client, spec)
        if col < 0 or vis < 0:
            raise RuntimeError(f"object {spec.name!r}: PyBullet could not create its shapes")
        body = p.createMultiBody(spec.mass, col, vis, list(pos), list(quat),
                                 physicsClientId=client)
    links = range(-1, p.getNumJoints(body, physicsClientId=client))
    friction = sim.friction.object_lateral if spec.friction is None else spec.friction
    for link in links:
        p.changeDynamics(body, link, lateralFriction=friction,
                         spinningFriction=sim.friction.spinning,
                         rollingFriction=config.objects().physics.rolling_friction,
                         physicsClientId=client)
        if sim.physics.sleep_threshold > 0.0:
            p.changeDynamics(body, link, activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING,
                             sleepThreshold=sim.physics.sleep_threshold,
                             physicsClientId=client)
        if spec.color is not None and spec.shape == "urdf":
            p.changeVisualShape(body, link, rgbaColor=list(spec.color), physicsClientId=client)
    return body


# --- object sets --------------------------------------------------------------------------

def _uniform(rng: np.random.Generator, interval: config.Interval) -> float:
    return float(rng.uniform(interval.low, interval.high))


def _training_colour(rng: np.random.Generator, cfg: config.TrainObjects) -> tuple[float, ...]:
    """A vivid toy colour (the test set is muted)."""
    rgb = hsv_to_rgb([rng.random(), _uniform(rng, cfg.saturation), _uniform(rng, cfg.value)])
    return (*(round(float(c), 4) for c in rgb), 1.0)


def _training_mass(volume: float, cfg: config.TrainObjects) -> float:
    """Painted wood: the density's mass, clipped to the set's range."""
    return round(float(np.clip(cfg.density * volume, cfg.mass.low, cfg.mass.high)), 4)


def train_object(rng: np.random.Generator, index: int = 0,
                 ranges: config.TrainObjects | None = None) -> ObjectSpec:
    """A random training block or cylinder; ``wide_fraction`` of them are push-only.
    ``ranges``: objects.yaml ``train`` unless given."""
    cfg = ranges or config.objects().train
    wide = rng.random() < cfg.wide_fraction
    color = _training_colour(rng, cfg)
    if rng.random() < cfg.cylinder_fraction:
        radius = _uniform(rng, cfg.wide_radius if wide else cfg.narrow_radius)
        h = _uniform(rng, cfg.cylinder_height)
        shape, dims, volume = "cylinder", (radius, h), math.pi * radius ** 2 * h
    else:
        if wide:
            sides = [_uniform(rng, cfg.wide_side), _uniform(rng, cfg.wide_side)]
        else:
            sides = [_uniform(rng, cfg.narrow_side), _uniform(rng, cfg.any_side)]
            rng.shuffle(sides)
        h = _uniform(rng, cfg.box_height)
        shape, dims, volume = "box", (*sides, h), sides[0] * sides[1] * h
    return ObjectSpec(name=f"{shape}_{index}", shape=shape,
                      dims=tuple(round(d, 4) for d in dims), color=color,
                      mass=_training_mass(volume, cfg))


def train_objects(rng: np.random.Generator, n: int,
                  ranges: config.TrainObjects | None = None) -> list[ObjectSpec]:
    return [train_object(rng, i, ranges) for i in range(n)]


def mixed_training_objects(rng: np.random.Generator, n: int) -> list[ObjectSpec]:
    """Object set ``train_mixed``: ``coordinator_train``'s blocks and cylinders, each with
    probability ``coordinator_compounds.fraction`` a random compound instead (tried as the
    coordinator's second folder; the shipped networks were trained without it)."""
    cfg = config.objects()
    out = []
    for i in range(n):
        if rng.random() >= cfg.coordinator_compounds.fraction:
            out.append(train_object(rng, i, cfg.coordinator_train))
            continue
        parts = compound_parts(rng, cfg.coordinator_compounds,
                               cfg.coordinator_train.cylinder_fraction)
        out.append(ObjectSpec(name=f"compound_{i}", shape="compound",
                              color=_training_colour(rng, cfg.coordinator_train),
                              mass=_training_mass(sum(part_volume(q) for q in parts),
                                                  cfg.coordinator_train),
                              parts=tuple(parts)))
    return out


OBJECT_SETS = ("train", "train_full", "train_mixed", "test")


def test_objects() -> list[ObjectSpec]:
    """The everyday test set of config/objects.yaml, in file order."""
    out = []
    for entry in config.objects().test:
        if entry.kind in BUILDERS:
            spec = ObjectSpec(entry.name, "compound", color=entry.color, mass=entry.mass,
                              parts=tuple(BUILDERS[entry.kind](*entry.dims)))
        else:
            spec = ObjectSpec(entry.name, entry.kind, dims=entry.dims, color=entry.color,
                              mass=entry.mass)
        out.append(spec)
    return out


def choose_objects(object_set: str, n: int, rng: np.random.Generator) -> list[ObjectSpec]:
    """n objects of a set: distinct test objects (repeats only past the set's size), or
    fresh random training objects of ``train``'s sizes (perception, GSP) or of
    ``coordinator_train``'s (``train_full``: the coordinator's dataset; ``train_mixed``: the
    same with random compounds among them)."""
    if object_set == "train":
        return train_objects(rng, n)
    if object_set == "train_full":
        return train_objects(rng, n, config.objects().coordinator_train)
    if object_set == "train_mixed":
        return mixed_training_objects(rng, n)
    if object_set != "test":
        raise ValueError(f"object_set: {object_set!r} is not one of {', '.join(OBJECT_SETS)}")
    pool = test_objects()
    picks = rng.choice(len(pool), size=n, replace=n > len(pool))
    return [dataclasses.replace(pool[int(i)]) for i in picks]
