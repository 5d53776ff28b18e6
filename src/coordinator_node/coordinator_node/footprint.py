"""How wide an object is, seen from above: one measure for the node (from the observation
message's points) and the in-process cell of the benchmark (from perception's own), so that
both loops judge graspability and clearances alike."""

from __future__ import annotations

import cv2
import numpy as np

TOP_SLICE_M = 0.015
BOTTOM_PERCENTILE = 0.5  # the lowest visible points (a flat box shows little side: its 2nd
#                         percentile was 3.3 cm up, its 0.5th 1.2 cm)


def footprint_width(points) -> float:
    """Least width (m) of an object seen from above: the smallest side of the rectangle
    (cv2.minAreaRect, so a rotated box is not taken for a wider one) around its points within
    TOP_SLICE_M of its highest one. Only the top: pixels on a depth edge back-project between
    the object and what lies behind it and smear the lower points along the view ray (a 3.8
    cm box on a shelf edge spans 7 cm there); a top narrower than the body (a bottle) gives
    a smaller width, which only ever makes an object count as graspable. 0 if too few."""
    top = _top_slice(points)
    if len(top) < 3:
        return 0.0
    _, (w, h), _ = cv2.minAreaRect(np.ascontiguousarray(top[:, :2]))
    return float(min(w, h))


def _top_slice(points) -> np.ndarray:
    """An object's points within TOP_SLICE_M of its highest one, (N, 3) float32."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    return pts[pts[:, 2] >= pts[:, 2].max() - TOP_SLICE_M] if len(pts) else pts


def top_outline(points) -> np.ndarray:
    """The convex outline (K, 2) of an object's top (``footprint_width``'s slice): on a box
    its footprint, without the smeared depth edges and the wall pixels a mask bled onto
    (a standing cracker box's full outline reached 12 cm back onto the pantry's back wall);
    on a bottle only its cap. Empty if too few points."""
    return footprint_outline(_top_slice(points))


def footprint_outline(points) -> np.ndarray:
    """The object's outline seen from above: the convex hull (cv2.convexHull) of its
    points' x, y, (K, 2) in the base frame; empty if there are too few points. Smeared
    depth-edge points can only make it larger, which keeps spots chosen from it clear."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    if len(pts) < 3:
        return np.zeros((0, 2))
    return cv2.convexHull(np.ascontiguousarray(pts[:, :2])).reshape(-1, 2).astype(float)


def swept_outline(outline: np.ndarray, shift) -> np.ndarray:
    """The convex outline (K, 2) that ``outline`` covers moved straight by ``shift`` (x, y):
    the corridor a push of it along that line sweeps, which an object set aside must not
    block; empty where the outline is."""
    pts = np.asarray(outline, dtype=np.float32).reshape(-1, 2)
    if len(pts) < 3:
        return np.zeros((0, 2))
    both = np.concatenate([pts, pts + np.asarray(shift, dtype=np.float32)[:2]])
    return cv2.convexHull(np.ascontiguousarray(both)).reshape(-1, 2).astype(float)


def push_sweep(outline: np.ndarray, along, room: float) -> np.ndarray:
    """The convex outline a push of ``outline`` by ``along`` (x, y) sweeps from ``room``
    behind its start, where the pusher comes down, to its end (``swept_outline``)."""
    along = np.asarray(along, dtype=float)[:2]
    back = room * along / max(float(np.linalg.norm(along)), 1e-9)
    return swept_outline(np.asarray(outline, dtype=float) - back, along + back)


def boundary_points(outline: np.ndarray, step: float) -> np.ndarray:
    """Points along a closed outline at most ``step`` apart (its corners included)."""
    nxt = np.roll(outline, -1, axis=0)
    pieces = [a + np.linspace(0.0, 1.0, max(1, int(np.ceil(np.linalg.norm(b - a) / step))),
                              endpoint=False)[:, None] * (b - a)
              for a, b in zip(outline, nxt, strict=True)]
    return np.concatenate(pieces) if pieces else outline


def lowest_points(points) -> float | None:
    """Height of an object's lowest visible points (the ``BOTTOM_PERCENTILE`` of its z):
    about its support, which the camera sees the sides reach down to; None if it has none."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    return float(np.percentile(pts[:, 2], BOTTOM_PERCENTILE)) if len(pts) else None


def seen_from_above(points) -> dict:
    """What the loop's SceneObject keeps of an object's points, for both scene builders (the
    node's, from the message; the in-process cell's, from perception's own): ``width``,
    ``outline``, ``bottom`` and ``top_outline``, as keyword arguments."""
    return {"width": footprint_width(points), "outline": footprint_outline(points),
            "bottom": lowest_points(points), "top_outline": top_outline(points)}


def stacked_points(clouds) -> np.ndarray:
    """The points of several clouds (each flat x y z or (N, 3)) as one (N, 3) array."""
    return np.concatenate([np.zeros((0, 3)),
                           *(np.asarray(c, dtype=float).reshape(-1, 3) for c in clouds)])
