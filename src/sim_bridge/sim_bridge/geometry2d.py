"""Plane geometry for support surfaces and footprints (numpy only).

Scenes describe where objects may stand as polygons in the table plane, and objects describe
what they cover as footprints; the sampler and the expert need the same few operations on
them (inset by a margin, clip to the reachable workspace, containment, overlap, the narrowest
width for a grasp). They are small enough to write once here instead of pulling in a
computational-geometry package.
"""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path
from scipy.spatial import ConvexHull, QhullError

from rearrange_common import rotations

Polygon = np.ndarray  # (K, 2) vertices, counter-clockwise


def rect(x0: float, x1: float, y0: float, y1: float) -> Polygon:
    """An axis-aligned rectangle, counter-clockwise."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def oriented_rect(cx: float, cy: float, hx: float, hy: float, yaw: float) -> Polygon:
    """A rectangle of half sizes (hx, hy) centred at (cx, cy), rotated by yaw."""
    local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
    return local @ rotations.planar(yaw).T + np.array([cx, cy])


def area(poly: Polygon) -> float:
    """Signed shoelace area: positive for counter-clockwise polygons."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def ccw(poly: Polygon, tol: float = 1e-9) -> Polygon:
    """The same polygon, counter-clockwise (the orientation every other function expects),
    without repeated vertices (clipping leaves some, and they have no edge normal)."""
    poly = np.asarray(poly, dtype=float).reshape(-1, 2)
    if len(poly) > 1:
        gaps = np.linalg.norm(poly - np.roll(poly, 1, axis=0), axis=1)
        poly = poly[gaps > tol] if (gaps > tol).any() else poly[:1]
    return poly if area(poly) >= 0 else poly[::-1].copy()


def inset(poly: Polygon, distance: float) -> Polygon:
    """Move every edge inward by ``distance`` (outward if negative).

    Each edge is shifted along its inward normal and consecutive shifted edges are intersected,
    which is exact for the rectilinear and convex outlines our scenes use (an L-shaped platform
    included), so a margin from walls and edges is honoured everywhere along the boundary.
    """
    poly = ccw(poly)
    n = len(poly)
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    points = poly + distance * normals  # a point on each shifted edge
    out = np.empty_like(poly)
    for i in range(n):
        j = (i - 1) % n  # the edge arriving at vertex i
        a = np.stack([edges[j], -edges[i]], axis=1)
        if abs(np.linalg.det(a)) < 1e-12:  # collinear edges: just shift the vertex
            out[i] = poly[i] + distance * normals[i]
            continue
        t = np.linalg.solve(a, points[i] - points[j])
        out[i] = points[j] + t[0] * edges[j]
    return out


def clip_convex(subject: Polygon, clip: Polygon) -> Polygon:
    """Sutherland-Hodgman: the part of ``subject`` inside the convex polygon ``clip``.

    Returns an empty (0, 2) array when nothing is left.
    """
    out = ccw(subject)
    clip = ccw(clip)
    for a, b in zip(clip, np.roll(clip, -1, axis=0), strict=True):
        if len(out) == 0:
            break
        edge = b - a
        side = edge[0] * (out[:, 1] - a[1]) - edge[1] * (out[:, 0] - a[0])
        kept: list[np.ndarray] = []
        for k in range(len(out)):
            p, q = out[k], out[(k + 1) % len(out)]
            sp, sq = side[k], side[(k + 1) % len(out)]
            if sp >= 0:
                kept.append(p)
            if (sp >= 0) != (sq >= 0):
                kept.append(p + (q - p) * (sp / (sp - sq)))
        out = ccw(np.array(kept).reshape(-1, 2))
    return out


def disc(radius: float, sides: int) -> Polygon:
    """A regular polygon inscribed in a circle: it never claims a point beyond the radius."""
    t = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    return radius * np.stack([np.cos(t), np.sin(t)], axis=1)


def contains(poly: Polygon, points: np.ndarray) -> np.ndarray:
    """Which points lie inside the (possibly non-convex) polygon."""
    if len(poly) < 3:
        return np.zeros(len(points), dtype=bool)
    return Path(poly).contains_points(np.asarray(points, dtype=float).reshape(-1, 2))


def densify(poly: Polygon, step: float) -> np.ndarray:
    """Boundary points at most ``step`` apart, so containment in a non-convex region can be
    checked on points without a convex corner of the region poking between them."""
    out = []
    for p, q in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        k = max(1, int(np.ceil(np.linalg.norm(q - p) / step)))
        out.append(p + np.outer(np.arange(k) / k, q - p))
    return np.concatenate(out)


def convex_overlap(a: Polygon, b: Polygon) -> bool:
    """Separating-axis test for two convex polygons (touching counts as overlap)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for nx, ny in np.stack([-edges[:, 1], edges[:, 0]], axis=1):
            pa = a @ (nx, ny)
            pb = b @ (nx, ny)
            if pa.max() < pb.min() or pb.max() < pa.min():
                return False
    return True


def hull(points: np.ndarray) -> Polygon:
    """Convex hull of 2-D points, counter-clockwise; degenerate sets give their extremes."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    try:
        h = ConvexHull(points)
    except (QhullError, ValueError):
        lo, hi = points.min(axis=0), points.max(axis=0)
        return rect(lo[0], hi[0], lo[1], hi[1])
    return ccw(points[h.vertices])


def min_width(points: np.ndarray) -> tuple[float, float]:
    """Narrowest width of a point set and the direction (angle) across which it is measured.

    Rotating calipers: the minimum width of a convex polygon is attained perpendicular to
    one of its edges, so checking every hull edge is exact.
    """
    poly = hull(points)
    best, best_angle = np.inf, 0.0
    for p, q in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        e = q - p
        length = np.linalg.norm(e)
        if length < 1e-12:
            continue
        normal = np.array([-e[1], e[0]]) / length
        proj = poly @ normal
        width = float(proj.max() - proj.min())
        if width < best:
            best, best_angle = width, float(np.arctan2(normal[1], normal[0]))
    return best, best_angle
