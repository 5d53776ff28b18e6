"""Whether a straight push over the table meets other objects: to a spot aside
(``objects_on_path``: the actor would refuse it as blocked; ``pusher_room_blocked``: the
pusher would find no room behind the object) and back from it to the object's goal
(``return_blocked``: a push-only object set aside must be able to come back)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from coordinator_node.footprint import push_sweep, swept_outline


def return_blocked(me, spot: np.ndarray, home: np.ndarray,
                   goals: Sequence[np.ndarray | None], room: float) -> bool:
    """Whether a straight push of ``me`` (a SceneObject) from ``spot`` back to ``home`` (its
    goal) sweeps its outline, from ``room`` behind the spot (where the pusher stands) to
    ``home``, over one of the ``goals`` outlines (the other objects', where they will stand
    by then). False where ``me``'s outline is unknown."""
    if me.outline is None or len(me.outline) < 3:
        return False
    spot = np.asarray(spot, dtype=float)[:2]
    along = np.asarray(home, dtype=float)[:2] - spot
    if float(np.linalg.norm(along)) < 1e-9:
        return False
    return _meets(push_sweep(me.outline + (spot - me.z[:2]), along, room), goals)


def _meets(outline: np.ndarray, others: Sequence[np.ndarray | None]) -> bool:
    """Whether the convex ``outline`` and one of the convex ``others`` share area."""
    path = np.ascontiguousarray(outline, dtype=np.float32)
    return any(cv2.intersectConvexConvex(
        path, np.ascontiguousarray(o, dtype=np.float32).reshape(-1, 2))[0] > 0.0
        for o in others if o is not None and len(o) >= 3)


def objects_on_path(me, spot: np.ndarray, objects: Sequence[np.ndarray | None]) -> bool:
    """Whether pushing ``me`` (a SceneObject) straight to ``spot`` sweeps its outline over
    another object's outline (``objects``, convex: their areas intersect; False where
    outlines are unknown). A spot aside is pushed to where the object stays on its level:
    across the workspace, a straight push to the first free spot met another object on the
    way, and the actor refused it as blocked (a carried object needs no path)."""
    if me.outline is None or len(me.outline) < 3:
        return False
    return _meets(swept_outline(me.outline, np.asarray(spot, dtype=float)[:2] - me.z[:2]),
                  objects)


def pusher_room_blocked(me, spot: np.ndarray, objects: Sequence[np.ndarray | None],
                        room: float) -> bool:
    """Whether the pusher's place behind ``me`` (a SceneObject) for a push to ``spot`` - its
    outline moved back by up to ``room`` along the push - meets another object's outline
    (False where outlines are unknown). Pushed aside, 53 of 96 spots in three trials a scene
    were refused with no pusher pose behind the object, every one for a hand, finger or
    link meeting a neighbour at the push's start."""
    if me.outline is None or len(me.outline) < 3:
        return False
    along = np.asarray(spot, dtype=float)[:2] - me.z[:2]
    length = float(np.linalg.norm(along))
    if length < 1e-9:
        return False
    back = room * along / length
    return _meets(swept_outline(np.asarray(me.outline, dtype=float) - back, back), objects)
