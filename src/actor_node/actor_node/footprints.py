"""Where an observed object stands and where it may be set down: the aims around a goal,
the support under the object, points just outside its outline and over its footprint.
Both actors ask these (the pick-place for its goal and support, the push for its path)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from actor_node import pointcloud as pc
from actor_node.collision import ConstraintScene


def goal_aims(target: np.ndarray, slack) -> list[np.ndarray]:
    """The goal, then the points ``slack`` (``grasp.goal_slack``) around it, eight directions
    each, nearest first (x, y[, z]). Where the goal itself is occupied or its path blocked,
    these are tried too: success is within tau (3 cm) of the goal, and the demo's flat box
    overlapped the neighbour beside its goal by 2 mm at the yaw it is pushed in. At most tau
    less the push's own tolerance, so a push that ends within that still lands within tau;
    the 2 cm ring found a free spot for a mug beside a soup can where 1.5 cm had not
    (pantry benchmark task 2, seed 2: the episode then succeeded)."""
    target = np.asarray(target, dtype=float)
    out = [target]
    for r in slack:
        for a in np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False):
            aim = target.copy()
            aim[:2] += r * np.array([math.cos(a), math.sin(a)])
            out.append(aim)
    return out


def support_under(scene: ConstraintScene, est: pc.ObjectEstimate) -> float:
    """The support height under an observed object: of the constraint heights just outside
    its footprint up to 1 cm above its lowest point (the camera rarely sees the very bottom;
    depth noise), the one nearest that point. Not the highest: a neighbouring bin floor or
    board may be seen beside it. Just outside the footprint's convex outline, not its
    rectangle: a round object's rectangle corners reach 41 % further, over a bin floor 1 cm
    up beside a bowl whose lowest seen point is 7 mm up (its foot is hidden)."""
    heights = scene.known_heights(outline_ring(est, (0.01, 0.02)))
    below = heights[heights <= est.bottom + 0.01]
    if not len(below):
        return float(est.bottom)
    return float(below[np.argmin(np.abs(below - est.bottom))])


def outline_ring(est: pc.ObjectEstimate, grows: tuple[float, ...]) -> np.ndarray:
    """Points ``grows`` outside the convex outline of the object's points (its vertices moved
    along their bisectors, its edges' midpoints along their normals); the rectangle's corners
    and edge midpoints where the outline is degenerate."""
    xy = est.points[:, :2]
    try:
        hull = xy[ConvexHull(xy).vertices]  # counter-clockwise
    except (QhullError, ValueError):
        hull = None
    out = []
    for grow in grows:
        if hull is None or len(hull) < 3:
            grown = pc.ObjectEstimate(est.centre, est.bottom, est.top, est.axes,
                                      est.half + grow, est.points)
            c = grown.corners()
            out.append(np.concatenate([c, (c + np.roll(c, 1, axis=0)) / 2]))
            continue
        edge = np.roll(hull, -1, axis=0) - hull
        normal = np.column_stack([edge[:, 1], -edge[:, 0]])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        bis = normal + np.roll(normal, 1, axis=0)
        bis /= np.maximum(np.linalg.norm(bis, axis=1, keepdims=True), 1e-12)
        out.append(np.concatenate([hull + grow * bis,
                                   hull + edge / 2.0 + grow * normal]))
    return np.concatenate(out)


def footprint_grid(est: pc.ObjectEstimate, xy: np.ndarray, n: int = 5) -> np.ndarray:
    """Points over the object's footprint rectangle moved to ``xy``."""
    s = np.linspace(-1.0, 1.0, n)
    a, b = np.meshgrid(s, s)
    local = np.column_stack([a.ravel() * est.half[0], b.ravel() * est.half[1]])
    return np.asarray(xy)[:2] + local @ est.axes.T
