"""Procedurally generated objects: shapes and colours beyond the training blocks.

The matching network and the shape autoencoder must work on everyday objects they never saw
(the test set of config/objects.yaml is held out for evaluation). Training only on saturated
blocks and cylinders would teach them that colour is vivid and shapes are convex prisms, so
they also see boxes, cylinders and slabs of every size the 0.25 m grid holds, and random
compounds of primitives - stacks, L/T shapes, arches, crosses, deep open boxes, domed
cylinders, cylinder clusters, steps, bars and Vs - in muted and vivid colours. None of these
is a test object: no generator here reproduces the flared rings, handles or curved bars of
the test builders (sim_bridge.object_shapes), and dimensions are drawn at random.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from matplotlib.colors import hsv_to_rgb
from scipy.spatial.transform import Rotation

from sim_bridge.object_shapes import Part
from sim_bridge.objects import ObjectSpec

_MASS = 0.2  # unused (the data renders objects without physics) but a spec needs one


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _box(dims, pos, yaw: float = 0.0) -> Part:
    quat = tuple(Rotation.from_euler("z", yaw).as_quat())
    return Part("box", tuple(float(d) for d in dims), tuple(float(p) for p in pos), quat)


def _cyl(r: float, h: float, z0: float, xy=(0.0, 0.0)) -> Part:
    return Part("cylinder", (float(r), float(h)), (float(xy[0]), float(xy[1]), z0 + h / 2))


def _stack(rng: np.random.Generator) -> list[Part]:
    """Two or three primitives stacked on a common axis, each narrower or wider."""
    parts, z = [], 0.0
    for _ in range(int(rng.integers(2, 4))):
        h = _u(rng, 0.015, 0.07)
        if rng.random() < 0.5:
            parts.append(_cyl(_u(rng, 0.012, 0.05), h, z))
        else:
            parts.append(_box((_u(rng, 0.025, 0.10), _u(rng, 0.025, 0.10), h),
                              (0, 0, z + h / 2), _u(rng, 0, np.pi)))
        z += h
    return parts


def _l_shape(rng: np.random.Generator) -> list[Part]:
    """Two boxes meeting at a corner (an L lying flat or standing)."""
    t, h = _u(rng, 0.025, 0.05), _u(rng, 0.025, 0.08)
    a, b = _u(rng, 0.07, 0.16), _u(rng, 0.06, 0.13)
    parts = [_box((a, t, h), (a / 2, t / 2, h / 2)), _box((t, b, h), (t / 2, b / 2, h / 2))]
    if rng.random() < 0.5:  # a T instead
        parts[1] = _box((t, b, h), (a / 2, b / 2, h / 2))
    return parts


def _arch(rng: np.random.Generator) -> list[Part]:
    """Two legs under a lintel."""
    w, d, leg = _u(rng, 0.08, 0.16), _u(rng, 0.03, 0.07), _u(rng, 0.02, 0.035)
    h, top = _u(rng, 0.03, 0.07), _u(rng, 0.015, 0.03)
    return [_box((leg, d, h), (-(w - leg) / 2, 0, h / 2)),
            _box((leg, d, h), ((w - leg) / 2, 0, h / 2)),
            _box((w, d, top), (0, 0, h + top / 2))]


def _cross(rng: np.random.Generator) -> list[Part]:
    """Two flat bars crossing, optionally with a post in the middle."""
    t, h = _u(rng, 0.02, 0.04), _u(rng, 0.02, 0.04)
    a, b = _u(rng, 0.08, 0.16), _u(rng, 0.08, 0.16)
    parts = [_box((a, t, h), (0, 0, h / 2)), _box((t, b, h), (0, 0, h / 2))]
    if rng.random() < 0.4:
        parts.append(_cyl(t * 0.6, _u(rng, 0.03, 0.08), h))
    return parts


def _open_box(rng: np.random.Generator) -> list[Part]:
    """A deep open box (walls at least half as tall as it is wide): a square container."""
    x, y = _u(rng, 0.06, 0.13), _u(rng, 0.06, 0.13)
    h, wall = _u(rng, 0.5, 1.0) * max(x, y), _u(rng, 0.006, 0.012)
    return [_box((x, y, wall), (0, 0, wall / 2)),
            _box((x, wall, h), (0, (y - wall) / 2, h / 2)),
            _box((x, wall, h), (0, -(y - wall) / 2, h / 2)),
            _box((wall, y - 2 * wall, h), ((x - wall) / 2, 0, h / 2)),
            _box((wall, y - 2 * wall, h), (-(x - wall) / 2, 0, h / 2))]


def _dome(rng: np.random.Generator) -> list[Part]:
    """A cylinder or box capped by a sphere (a knob, a stopper)."""
    r, h = _u(rng, 0.02, 0.045), _u(rng, 0.02, 0.08)
    base = _cyl(r, h, 0.0) if rng.random() < 0.6 else _box((2 * r, 2 * r, h), (0, 0, h / 2))
    return [base, Part("sphere", (r * _u(rng, 0.6, 1.0),), (0.0, 0.0, h))]


def _cluster(rng: np.random.Generator) -> list[Part]:
    """Two to four cylinders of different heights side by side (a bundle)."""
    parts = []
    n = int(rng.integers(2, 5))
    r = _u(rng, 0.012, 0.025)
    for k in range(n):
        theta = 2 * np.pi * k / n
        parts.append(_cyl(r, _u(rng, 0.03, 0.11), 0.0, (1.05 * r * np.cos(theta) * (n > 2),
                                                           1.05 * r * np.sin(theta) * (n > 2)
                                                           + (k * 2.1 * r if n == 2 else 0))))
    return parts


def _wedge(rng: np.random.Generator) -> list[Part]:
    """Steps: two to four boxes of falling height in a row."""
    parts = []
    d, w = _u(rng, 0.03, 0.07), _u(rng, 0.02, 0.04)
    h = _u(rng, 0.05, 0.10)
    for k in range(int(rng.integers(2, 5))):
        hk = h * (1 - 0.25 * k)
        parts.append(_box((w, d, hk), (k * w, 0, hk / 2)))
    return parts


def _block(rng: np.random.Generator) -> list[Part]:
    """A box of any size the 0.25 m grid holds: the training blocks stop at 14 cm."""
    x, y, h = _u(rng, 0.02, 0.22), _u(rng, 0.02, 0.16), _u(rng, 0.015, 0.22)
    return [_box((x, y, h), (0, 0, h / 2))]


def _drum(rng: np.random.Generator) -> list[Part]:
    """A cylinder of any size the grid holds, from a coin-like disc to a tall tube."""
    return [_cyl(_u(rng, 0.015, 0.10), _u(rng, 0.01, 0.22), 0.0)]


def _slab(rng: np.random.Generator) -> list[Part]:
    """A flat, wide box or disc (a board, a lid)."""
    t = _u(rng, 0.006, 0.03)
    if rng.random() < 0.5:
        return [_box((_u(rng, 0.08, 0.22), _u(rng, 0.06, 0.18), t), (0, 0, t / 2))]
    return [_cyl(_u(rng, 0.04, 0.11), t, 0.0)]


def _bars(rng: np.random.Generator) -> list[Part]:
    """A long bar lying flat, or two joined at an angle (a V)."""
    w, h = _u(rng, 0.015, 0.04), _u(rng, 0.015, 0.04)
    a = _u(rng, 0.08, 0.2)
    parts = [_box((a, w, h), (a / 2, 0, h / 2))]
    if rng.random() < 0.5:
        theta = _u(rng, 0.4, 2.0)
        b = _u(rng, 0.06, 0.16)
        parts.append(_box((b, w, h), (b / 2 * np.cos(theta), b / 2 * np.sin(theta), h / 2),
                          theta))
    return parts


GENERATORS: dict[str, Callable[[np.random.Generator], list[Part]]] = {
    "stack": _stack, "l_shape": _l_shape, "arch": _arch, "cross": _cross,
    "open_box": _open_box, "dome": _dome, "cluster": _cluster, "steps": _wedge,
    "block": _block, "drum": _drum, "slab": _slab, "bars": _bars,
}


def random_color(rng: np.random.Generator) -> tuple[float, ...]:
    """Any hue, muted to vivid, dark to light: the test set's colours are muted."""
    rgb = hsv_to_rgb([rng.random(), _u(rng, 0.1, 1.0), _u(rng, 0.25, 0.95)])
    return (*(round(float(c), 4) for c in rgb), 1.0)


def procedural_object(rng: np.random.Generator, index: int = 0) -> ObjectSpec:
    """One random compound of a random family, with a random colour."""
    family = list(GENERATORS)[int(rng.integers(len(GENERATORS)))]
    parts = tuple(GENERATORS[family](rng))
    return ObjectSpec(name=f"proc_{family}_{index}", shape="compound", color=random_color(rng),
                      mass=_MASS, parts=parts)


def procedural_objects(rng: np.random.Generator, n: int) -> list[ObjectSpec]:
    return [procedural_object(rng, i) for i in range(n)]
