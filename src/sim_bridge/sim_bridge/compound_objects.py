"""Random unions of blocks and cylinders: the coordinator's training objects beyond one primitive.

The coordinator reads an object through its shape code, and trained on single blocks and
cylinders it sees only convex, prismatic outlines; the everyday test objects have steps,
necks, overhangs and notches. These compounds give the training set such outlines without
copying any test family: every part is a block or a cylinder of random size, stacked on the
part before it or standing beside the base, touching it. Settings:
config/objects.yaml ``coordinator_compounds``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull

from rearrange_common import config
from sim_bridge.object_shapes import Part, part_points, part_volume

_OVERLAP_M = 0.004  # a part beside the base reaches this far into it, so the two are joined
_STABLE_MARGIN_M = 0.005  # the centre of mass stays this far inside the resting footprint
_ATTEMPTS = 50


def _uniform(rng: np.random.Generator, interval: config.Interval) -> float:
    return float(rng.uniform(interval.low, interval.high))


def _yaw_quat(yaw: float) -> tuple[float, ...]:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def _random_part(rng: np.random.Generator, cfg: config.CompoundObjects,
                 cylinder_fraction: float, slim: bool) -> Part:
    """A block or cylinder of random size, centred on the origin: yawed at random, or, for a
    slim compound, no wider across y than ``slim_side`` (so the whole fits the gripper)."""
    h = _uniform(rng, cfg.height)
    if rng.random() < cylinder_fraction:
        return Part("cylinder", (_uniform(rng, cfg.slim_radius if slim else cfg.radius), h))
    if slim:
        return Part("box", (_uniform(rng, cfg.side), _uniform(rng, cfg.slim_side), h))
    sides = (_uniform(rng, cfg.side), _uniform(rng, cfg.side), h)
    return Part("box", sides, quat=_yaw_quat(float(rng.uniform(0, math.pi))))


def _moved(part: Part, xy: np.ndarray, z0: float) -> Part:
    """The part with its bottom centre at (xy, z0)."""
    half_height = part.dims[1] / 2 if part.shape == "cylinder" else part.dims[2] / 2
    return Part(part.shape, part.dims, (float(xy[0]), float(xy[1]), z0 + half_height),
                part.quat)


def _reach(part: Part, direction: np.ndarray) -> float:
    """How far the part's outline reaches from its centre along a horizontal direction."""
    pts = part_points(part)[:, :2] - np.asarray(part.pos[:2])
    return float((pts @ direction).max())


def _top(part: Part) -> float:
    return float(part_points(part)[:, 2].max())


def _stands(parts: list[Part]) -> bool:
    """Whether the centre of mass lies inside the footprint of the parts on the ground."""
    volumes = np.array([part_volume(q) for q in parts])
    com = volumes @ np.array([q.pos[:2] for q in parts]) / volumes.sum()
    ground = [q for q in parts if min(part_points(q)[:, 2]) < 1e-6]
    pts = np.concatenate([part_points(q)[:, :2] for q in ground])
    hull = ConvexHull(pts)
    # Facet equations are n . x + d <= 0 inside; the margin keeps it off the edge.
    return bool(np.all(hull.equations[:, :2] @ com + hull.equations[:, 2] <= -_STABLE_MARGIN_M))


def _extent(parts: list[Part]) -> float:
    pts = np.concatenate([part_points(q)[:, :2] for q in parts])
    hull = pts[ConvexHull(pts).vertices]
    return float(np.max(np.linalg.norm(hull[:, None] - hull[None], axis=-1)))


def compound_parts(rng: np.random.Generator, cfg: config.CompoundObjects,
                   cylinder_fraction: float) -> list[Part]:
    """Parts of one random compound, bottom at z = 0: a base, then each further part stacked
    on the part before it (its centre within half that part's reach) or standing beside the
    base. A slim compound (``slim_fraction`` of them) grows along x only, so it stays as
    narrow across y as its parts. Redrawn until it stands on its own and fits
    ``max_extent``."""
    n = int(rng.integers(cfg.min_parts, cfg.max_parts + 1))
    slim = bool(rng.random() < cfg.slim_fraction)
    for _ in range(_ATTEMPTS):
        parts = [_moved(_random_part(rng, cfg, cylinder_fraction, slim), np.zeros(2), 0.0)]
        for _ in range(n - 1):
            new = _random_part(rng, cfg, cylinder_fraction, slim)
            angle = rng.choice([0.0, math.pi]) if slim else rng.uniform(0, 2 * math.pi)
            u = np.array([math.cos(angle), math.sin(angle)])
            if rng.random() < cfg.stack_fraction:
                below = parts[-1]
                offset = rng.uniform(0, 0.5) * _reach(below, u) * u
                parts.append(_moved(new, np.asarray(below.pos[:2]) + offset, _top(below)))
            else:
                base = parts[0]
                distance = _reach(base, u) + _reach(new, -u) - _OVERLAP_M
                parts.append(_moved(new, np.asarray(base.pos[:2]) + distance * u, 0.0))
        if _stands(parts) and _extent(parts) <= cfg.max_extent:
            return parts
    raise RuntimeError(f"no compound of {n} parts stood within {cfg.max_extent} m in "
                       f"{_ATTEMPTS} draws: coordinator_compounds' sizes are too large")
