"""Where to move an object aside: a free spot in the perceived scene.

The learned coordinators choose an object and send it to its goal. When goals form a cycle
(each taken by the next object), no such move is possible; the episode loop then moves an
occupant aside, as the paper's Model baseline does ("push the occupying object to an arbitrary
free space"). Only the perceived centroids are used: the spot keeps a clearance from every
other object and every goal, stays inside the workspace and within the pusher's reach, and
keeps the object's height (the same support).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rearrange_common import config


def free_spot(me: np.ndarray, others: Sequence[np.ndarray], settings: config.CoordinatorFreeSpace,
              x_range: Sequence[float], y_range: Sequence[float], reach: float
              ) -> np.ndarray | None:
    """The nearest spot around ``me`` (x, y, z) on the rings of ``settings`` that keeps
    ``clearance_m`` from every point of ``others`` (the other objects and all goals), inside
    the x/y ranges and within ``reach`` of the base; among a ring's spots the one with the
    most clearance. None if there is none."""
    me = np.asarray(me, dtype=float)
    pts = np.asarray(others, dtype=float).reshape(-1, 3)[:, :2]
    angles = np.linspace(0.0, 2.0 * np.pi, settings.directions, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    for radius in sorted(settings.radii_m):
        spots = me[:2] + radius * ring
        ok = (spots[:, 0] >= x_range[0]) & (spots[:, 0] <= x_range[1]) \
            & (spots[:, 1] >= y_range[0]) & (spots[:, 1] <= y_range[1]) \
            & (np.hypot(spots[:, 0], spots[:, 1]) <= reach)
        gap = (np.linalg.norm(spots[:, None, :] - pts[None], axis=2).min(axis=1)
               if len(pts) else np.full(len(spots), np.inf))
        ok &= gap >= settings.clearance_m
        if ok.any():
            best = int(np.flatnonzero(ok)[np.argmax(gap[ok])])
            return np.array([spots[best, 0], spots[best, 1], me[2]])
    return None


def aside_spot(scene, goal, index: int) -> np.ndarray | None:
    """``free_spot`` for object ``index`` of a perceived scene, with the cell's settings."""
    others = [o.z for k, o in enumerate(scene.objects) if k != index] + \
        [g.z for g in goal.objects]
    ws = config.cell().workspace
    return free_spot(scene.objects[index].z, others, config.coordinator().free_space, ws.x, ws.y,
                     config.actors().push.max_distance_from_base)
