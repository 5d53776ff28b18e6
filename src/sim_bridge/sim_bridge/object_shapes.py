"""Everyday objects built from primitives (bowl, plate, mug, bottle, mustard, banana, tray).

Concave objects must rest stably and be seen as what they are, and a single convex hull
would fill a bowl or a mug; a compound of boxes and cylinders is both physically correct and
cheap in PyBullet. Each builder takes the dimensions listed in config/objects.yaml and returns
``Part``s in a frame whose origin is the bottom centre; ``ObjectSpec`` later moves the origin
to the volume centroid.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

PART_SHAPES = ("box", "cylinder", "sphere")
# PyBullet 3.2.7 keeps at most 16 shapes of a createCollisionShapeArray (silently dropping
# the rest, and crashing on a few more), so a compound is capped there.
MAX_PARTS = 16
_DIGITS = 6  # part geometry is kept to the micrometre
_RING_SEGMENTS = 12  # a round look, and a mug (ring + base + handle) stays within MAX_PARTS


@dataclass(frozen=True)
class Part:
    """One primitive of a compound object.

    dims: box (x, y, z) full sizes, cylinder (radius, height) along its z, sphere (radius,).
    pos and quat (x, y, z, w) place it in the object frame.
    """

    shape: str
    dims: tuple[float, ...]
    pos: tuple[float, ...] = (0.0, 0.0, 0.0)
    quat: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        # Rounded once here, so a part read back from a task file is the very same part.
        for name in ("dims", "pos", "quat"):
            object.__setattr__(self, name, tuple(round(float(v), _DIGITS)
                                                 for v in getattr(self, name)))

    def to_dict(self) -> dict:
        return {"shape": self.shape, "dims": list(self.dims), "pos": list(self.pos),
                "quat": list(self.quat)}


def _quat(yaw: float = 0.0, tilt: float = 0.0) -> tuple[float, ...]:
    """Yaw about z after a tilt about the part's own y axis (leaning its top outward)."""
    q = Rotation.from_euler("z", yaw) * Rotation.from_euler("y", tilt)
    return tuple(float(v) for v in q.as_quat())


def _box(dims: Sequence[float], pos: Sequence[float], yaw: float = 0.0,
         tilt: float = 0.0) -> Part:
    return Part("box", tuple(float(d) for d in dims), tuple(float(p) for p in pos),
                _quat(yaw, tilt))


def _cyl(radius: float, height: float, z0: float, xy: Sequence[float] = (0.0, 0.0)) -> Part:
    """A cylinder standing on z = z0."""
    return Part("cylinder", (float(radius), float(height)),
                (float(xy[0]), float(xy[1]), float(z0 + height / 2)))


def _ring(r_bottom: float, r_top: float, z0: float, z1: float, wall: float) -> list[Part]:
    """A (possibly flared) wall of boxes around the z axis from radius r_bottom to r_top."""
    rise, spread = z1 - z0, r_top - r_bottom
    tilt = float(np.arctan2(spread, rise))
    length = float(np.hypot(spread, rise))
    width = 2.0 * max(r_top, r_bottom) * np.tan(np.pi / _RING_SEGMENTS) * 1.05
    r_mid = (r_top + r_bottom) / 2 - wall / 2
    parts = []
    for k in range(_RING_SEGMENTS):
        theta = 2 * np.pi * k / _RING_SEGMENTS
        centre = (r_mid * np.cos(theta), r_mid * np.sin(theta), (z0 + z1) / 2)
        parts.append(_box((wall, width, length), centre, theta, tilt))
    return parts


def bowl(rim_radius: float, base_radius: float, height: float, wall: float) -> list[Part]:
    """A flared bowl: too wide to grasp, so it must be pushed."""
    return [_cyl(base_radius, wall, 0.0), *_ring(base_radius, rim_radius, 0.0, height, wall)]


def plate(radius: float, thickness: float, rim_height: float) -> list[Part]:
    """A flat disc with a raised flared rim."""
    inner = 0.8 * radius
    return [_cyl(inner, thickness, 0.0),
            *_ring(inner, radius, 0.0, thickness + rim_height, thickness)]


def mug(radius: float, height: float, wall: float, handle_reach: float) -> list[Part]:
    """An open cup with a handle on +x: graspable across its body (along y)."""
    bar = 0.012
    z_lo, z_hi = 0.3 * height, 0.75 * height
    x_out = radius + handle_reach
    # The wall stands on the base (one disc on the support, not 12 staves with 4 contact
    # points each: the staves made a resting mug cost 0.5 ms a physics step, 3x any other
    # object); base and wall make the same solid as a wall down to the support would.
    return [
        _cyl(radius, wall, 0.0),
        *_ring(radius, radius, wall, height, wall),
        _box((handle_reach + wall, bar, bar), (radius + handle_reach / 2, 0.0, z_hi)),
        _box((handle_reach + wall, bar, bar), (radius + handle_reach / 2, 0.0, z_lo)),
        _box((bar, bar, z_hi - z_lo + bar), (x_out - bar / 2, 0.0, (z_lo + z_hi) / 2)),
    ]


def bottle(radius: float, body_height: float, neck_radius: float,
           neck_height: float) -> list[Part]:
    """A round bottle with a shoulder and a narrow neck."""
    shoulder = min(0.02, neck_height / 2)
    return [
        _cyl(radius, body_height, 0.0),
        _cyl((radius + neck_radius) / 2, shoulder, body_height),
        _cyl(neck_radius, neck_height - shoulder, body_height + shoulder),
    ]


def mustard(x: float, y: float, body_height: float, cap_radius: float,
            cap_height: float) -> list[Part]:
    """A flattened squeeze bottle with an off-centre cap."""
    shoulder = 0.02
    return [
        _box((x, y, body_height), (0.0, 0.0, body_height / 2)),
        _box((0.7 * x, 0.8 * y, shoulder), (0.1 * x, 0.0, body_height + shoulder / 2)),
        _cyl(cap_radius, cap_height, body_height + shoulder, (0.2 * x, 0.0)),
    ]


def banana(arc_radius: float, arc: float, thickness: float) -> list[Part]:
    """A curved bar lying flat: long, but narrow enough across to be grasped."""
    n = 5
    parts = []
    for k in range(n):
        theta = -arc / 2 + arc * (k + 0.5) / n
        taper = 0.75 if k in (0, n - 1) else 1.0
        length = 2 * arc_radius * np.sin(arc / (2 * n)) * 1.08
        size = thickness * taper
        centre = (arc_radius * np.cos(theta), arc_radius * np.sin(theta), size / 2)
        parts.append(_box((size, length, size), centre, theta))
    return parts


def tray(x: float, y: float, height: float, wall: float) -> list[Part]:
    """A flat tray with a low rim: wide in both directions, push only."""
    return [
        _box((x, y, wall), (0.0, 0.0, wall / 2)),
        _box((x, wall, height), (0.0, (y - wall) / 2, height / 2)),
        _box((x, wall, height), (0.0, -(y - wall) / 2, height / 2)),
        _box((wall, y - 2 * wall, height), ((x - wall) / 2, 0.0, height / 2)),
        _box((wall, y - 2 * wall, height), (-(x - wall) / 2, 0.0, height / 2)),
    ]


BUILDERS: dict[str, Callable[..., list[Part]]] = {
    "bowl": bowl, "plate": plate, "mug": mug, "bottle": bottle, "mustard": mustard,
    "banana": banana, "tray": tray,
}


def part_volume(part: Part) -> float:
    """Volume of a primitive, for the volume-weighted centroid of a compound."""
    d = part.dims
    if part.shape == "box":
        return float(d[0] * d[1] * d[2])
    if part.shape == "cylinder":
        return float(np.pi * d[0] ** 2 * d[1])
    return float(4.0 / 3.0 * np.pi * d[0] ** 3)


def part_points(part: Part, sides: int = 24) -> np.ndarray:
    """Points whose convex hull encloses the part, in the object frame.

    Round parts use a circumscribed polygon, so widths are never underestimated (a grasp is
    only called feasible if the real object fits).
    """
    d = part.dims
    if part.shape == "box":
        local = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * (
            np.asarray(d) / 2)
    else:
        radius = d[0] / np.cos(np.pi / sides)
        t = np.linspace(0, 2 * np.pi, sides, endpoint=False)
        ring = np.stack([radius * np.cos(t), radius * np.sin(t)], axis=1)
        if part.shape == "cylinder":
            zs = (-d[1] / 2, d[1] / 2)
            local = np.concatenate([np.column_stack([ring, np.full(sides, z)]) for z in zs])
        else:  # sphere: three circumscribed great circles plus the poles
            zero = np.zeros(sides)
            local = np.concatenate([
                np.column_stack([ring, zero]), np.column_stack([ring[:, 0], zero, ring[:, 1]]),
                np.column_stack([zero, ring]), [[0, 0, radius], [0, 0, -radius]]])
    return Rotation.from_quat(part.quat).apply(local) + np.asarray(part.pos)
