"""Which level an object stands on, and whether a spot keeps it there: from the constraint
points the camera sees around an outline (``Scene.constraint_points``). A spot aside stays
on the level the object stands on (no spot inside a bin beside an object on the table, none
past a shelf's edge); where none is left there, ``flat_spot`` finds one on another level."""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path
from scipy.spatial import cKDTree

from coordinator_node.footprint import boundary_points
from rearrange_common import config


def near_outline(xy: np.ndarray, outline: np.ndarray, margin: float) -> np.ndarray:
    """Which points ``xy`` (N, 2) lie inside the convex ``outline`` or within ``margin`` of
    it: (N,) bool."""
    lo, hi = outline.min(axis=0) - margin, outline.max(axis=0) + margin
    out = np.all((xy >= lo) & (xy <= hi), axis=1)
    k = np.flatnonzero(out)
    if len(k):
        near = Path(outline).contains_points(xy[k])
        if margin > 0.0:
            dist, _ = cKDTree(boundary_points(outline, margin / 2.0)).query(xy[k])
            near |= dist <= margin
        out[k] = near
    return out


def support_level(me, points: np.ndarray | None, settings: config.CoordinatorFreeSpace
                  ) -> float | None:
    """The height of the support object ``me`` (a SceneObject) stands on: the median of the
    constraint ``points`` around its outline (out to ``level_ring_m``; under it the camera
    sees nothing) from 3 cm below its lowest visible points to ``level_tolerance_m`` above
    them, so that a wall or board beside it does not count. None where unknown (no points,
    no outline, too few points there)."""
    if points is None or me.outline is None or len(me.outline) < 3 or me.bottom is None:
        return None
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    near = pts[near_outline(pts[:, :2], me.outline, settings.level_ring_m)]
    z = near[(near[:, 2] >= me.bottom - 0.03)
             & (near[:, 2] <= me.bottom + settings.level_tolerance_m), 2]
    return float(np.median(z)) if len(z) >= settings.level_min_points else None


def on_level(outline: np.ndarray, level: float, points: np.ndarray,
             settings: config.CoordinatorFreeSpace) -> bool:
    """Whether an object with this ``outline`` (at the spot; its top's, where known, which
    the wall pixels its mask bled onto do not stretch) would stand on ``level``: fewer
    than ``level_min_points`` constraint points within ``level_margin_m`` of it lie more
    than ``level_tolerance_m`` above it (a wall, a bin, a step) or below it (past a shelf
    edge). Unseen ground counts as level: the actor checks the path it pushes along."""
    return _level_under(_points_under(outline, points, settings), level, settings)


def _points_under(outline: np.ndarray, points: np.ndarray,
                  settings: config.CoordinatorFreeSpace) -> np.ndarray:
    """The constraint points within ``level_margin_m`` of ``outline`` (M, 3)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return pts[near_outline(pts[:, :2], outline, settings.level_margin_m)]


def _level_under(near: np.ndarray, level: float, settings: config.CoordinatorFreeSpace
                 ) -> bool:
    """``on_level`` for the points under the outline."""
    off = np.abs(near[:, 2] - level) > settings.level_tolerance_m
    return int(off.sum()) < settings.level_min_points


def flat_spot(outline: np.ndarray, points: np.ndarray, settings: config.CoordinatorFreeSpace
              ) -> float | None:
    """The level an object with this ``outline`` would stand on there (the median constraint
    point within ``level_margin_m`` of it), or None where the ground there is not one level
    (``on_level`` fails for that median: an edge, a wall) or was not seen (nothing to set
    the object down on that the actor could check)."""
    near = _points_under(outline, points, settings)
    if len(near) < settings.level_min_points:
        return None
    level = float(np.median(near[:, 2]))
    return level if _level_under(near, level, settings) else None
