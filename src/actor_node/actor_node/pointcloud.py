"""What the actors read from an object's points: its footprint, location, height, a shape
completion, surface normals and voxel grids.

The camera sees an object from one side, so its raw points are a shell: their mean lies off
the object's centre towards the camera, by a different amount at every yaw. Placing and
pushing compare the current object with its goal, so both are summarised the same way, by the
centre of the minimum-area rectangle around the points projected on the table, which the
visible top and sides pin down for the prismatic and round objects of the cell. The shape
completion (``grasp.completion``) extrudes the rim of the footprint down to the support,
closing the sides the camera does not see (the top of everything in the cell is seen);
``mirror`` also reflects the visible points through the vertical axis at the centre, exact
for boxes and cans but it doubles a mug's handle or an off-centre cap, so it is not the
default. Grasp candidates and the GSP see the completed object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import ConvexHull, QhullError

from rearrange_common import config, rotations
from rearrange_common.content_cache import ContentCache, content_key


@dataclass(frozen=True)
class ObjectEstimate:
    """An object's summary from its points (base frame, m)."""

    centre: np.ndarray  # (3,) footprint-rectangle centre at mid-height
    bottom: float  # lowest z (the support under it)
    top: float  # highest z
    axes: np.ndarray  # (2, 2) columns: long and short axis of the footprint rectangle
    half: np.ndarray  # (2,) half lengths along them
    points: np.ndarray  # (N, 3) the cleaned points

    @property
    def height(self) -> float:
        return self.top - self.bottom

    @property
    def xy(self) -> np.ndarray:
        return self.centre[:2]

    @property
    def narrow_yaw(self) -> float:
        """Angle of the footprint's short axis: a parallel grasp closes along it."""
        return float(np.arctan2(self.axes[1, 1], self.axes[0, 1]))

    def extent_along(self, direction: np.ndarray) -> float:
        """How far the object reaches from its centre along a horizontal unit direction (its
        points, not the rectangle: a can's rectangle reaches 41 % further on a diagonal)."""
        d = np.asarray(direction, dtype=float)[:2]
        if len(self.points):
            return float(np.abs((self.points[:, :2] - self.xy) @ d).max())
        return float(np.abs(self.axes.T @ d) @ self.half)

    def corners(self) -> np.ndarray:
        """(4, 2) corners of the footprint rectangle."""
        signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
        return self.xy + (signs * self.half) @ self.axes.T


def clean(points: np.ndarray, voxel: float = 0.003) -> np.ndarray:
    """Finite points, thinned to one per ``voxel`` (Open3D) so dense views cost no more."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0 or voxel <= 0:
        return pts
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    return np.asarray(cloud.voxel_down_sample(voxel).points)


def min_area_rect(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre (2,), axes (2, 2) with the long axis first, half lengths (2,)) of the
    smallest rectangle around planar points: one of its sides lies on a hull edge."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) == 0:
        raise ValueError("no points")
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        hull = xy  # degenerate (a line or a point): any orientation will do
    edges = np.diff(np.vstack([hull, hull[:1]]), axis=0)
    angles = np.unique(np.mod(np.arctan2(edges[:, 1], edges[:, 0]), np.pi / 2))
    if len(angles) == 0:
        angles = np.array([0.0])
    best = None
    for a in angles:
        u = np.array([np.cos(a), np.sin(a)])
        v = np.array([-u[1], u[0]])
        pu, pv = hull @ u, hull @ v
        area = (pu.max() - pu.min()) * (pv.max() - pv.min())
        if best is None or area < best[0]:
            best = (area, u, v, pu, pv)
    _, u, v, pu, pv = best
    half = np.array([(pu.max() - pu.min()) / 2, (pv.max() - pv.min()) / 2])
    centre = u * (pu.max() + pu.min()) / 2 + v * (pv.max() + pv.min()) / 2
    axes = np.stack([u, v], axis=1)
    if half[1] > half[0]:
        axes, half = axes[:, ::-1].copy(), half[::-1].copy()
    return centre, axes, half


def drop_strays(points: np.ndarray, settings: config.ActorPoints | None = None) -> np.ndarray:
    """The points without isolated strays: a point with fewer than
    ``points.stray_min_neighbours`` others within ``points.stray_radius`` of it (a
    mixed-depth pixel at an object's silhouette, measured on the demo scene: one such point
    7 cm off a mustard bottle stretched its footprint rectangle from 8.5 to 13.4 cm, moved its
    centre by 2.4 cm and made every push and lift near it hit the neighbour it lay over). On a
    surface thinned to 3 mm a point has 15-30 neighbours within 1 cm, at a corner still 6 or
    more, and the thinnest parts in the cell (a mug's handle, a bottle's cap) are wider than
    1 cm. The footprint rectangle, the top and the shape completion are set by the extreme
    points, so one stray pixel decides them. Strays are rare (1-4 of ~2,000 points on the
    demo scene): where more than ``points.stray_max_fraction`` of the points looks isolated,
    the cloud is sparse (a synthetic or distant view), not noisy, and nothing is dropped."""
    cfg = settings or config.actors().points
    min_neighbours = cfg.stray_min_neighbours
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(pts) < 5 * (min_neighbours + 1):
        return pts
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    _, keep = cloud.remove_radius_outlier(nb_points=min_neighbours + 1, radius=cfg.stray_radius)
    if len(pts) - len(keep) > cfg.stray_max_fraction * len(pts):
        return pts
    return pts[np.asarray(keep, dtype=int)]


def drop_detached(points: np.ndarray, settings: config.ActorPoints | None = None
                  ) -> np.ndarray:
    """``split_detached``'s first part: the object's points without detached pieces."""
    return split_detached(points, settings)[0]


def split_detached(points: np.ndarray, settings: config.ActorPoints | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """An object's points split from small detached pieces: clusters (Open3D DBSCAN, neighbours
    within ``points.detached_gap``) holding less than ``points.detached_max_fraction``
    of the points are split off; the largest stays. A mask that bled onto a wall brings
    a piece of it along: 15 wall points 6 cm behind a cracker box on the pantry's high
    level (of 2,353) moved its footprint centre 5.7 cm and every push of it met the back
    wall. An object seen in two parts around an occluder keeps both, each well above the
    fraction. Where the pieces together hold more than ``points.detached_max_total``, the
    cloud is sparse (a mesh's vertices: a plate's rim apart from its base), not a mask that
    bled, and nothing is split off. Returns (the object's points, the detached ones)."""
    cfg = settings or config.actors().points
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if cfg.detached_max_fraction <= 0.0 or len(pts) < 10:
        return pts, pts[:0]
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    labels = np.asarray(cloud.cluster_dbscan(eps=cfg.detached_gap, min_points=1))
    sizes = np.bincount(labels[labels >= 0])
    if len(sizes) <= 1:
        return pts, pts[:0]
    keep = (sizes >= cfg.detached_max_fraction * len(pts)) | (sizes == sizes.max())
    mask = keep[np.maximum(labels, 0)] & (labels >= 0)
    if (~mask).sum() > cfg.detached_max_total * len(pts):
        return pts, pts[:0]  # a sparse cloud (a mesh's vertices), not a bled mask
    return pts[mask], pts[~mask]


def bled_onto(detached: np.ndarray, constraints: np.ndarray,
              settings: config.ActorPoints | None = None) -> np.ndarray:
    """Which of an object's detached points (``split_detached``) lie on a constraint: within
    ``points.detached_gap`` of a constraint point. A mask that bled onto a wall took pixels
    beside the wall's own; a piece of the object seen apart from its body (a mug's handle,
    2-3 cm out, 7 cm up) has no constraint near it, and as a "constraint" it was a 7 cm
    column on the table that refused every push past the mug (bins). (M,) bool."""
    cfg = settings or config.actors().points
    det = np.asarray(detached, dtype=float).reshape(-1, 3)
    cons = np.asarray(constraints, dtype=float).reshape(-1, 3)
    if not len(det) or not len(cons):
        return np.zeros(len(det), dtype=bool)
    near = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(det))
    dist = np.asarray(near.compute_point_cloud_distance(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cons))))
    return dist <= cfg.detached_gap


def estimate(points: np.ndarray, bottom: float | None = None,
             settings: config.ActorPoints | None = None) -> ObjectEstimate:
    """Summarise an object's points; ``bottom`` (the support height, when known) replaces
    the lowest observed point, which the camera may not see. Stray points and small
    detached pieces are dropped first (``drop_strays``, ``drop_detached`` with
    ``settings``, default the ``points`` section)."""
    pts = drop_detached(drop_strays(clean(points), settings), settings)
    if len(pts) < 5:
        raise ValueError(f"only {len(pts)} valid object points: cannot locate the object")
    centre_xy, axes, half = min_area_rect(pts[:, :2])
    low = float(pts[:, 2].min()) if bottom is None else float(bottom)
    top = float(pts[:, 2].max())
    centre = np.array([centre_xy[0], centre_xy[1], (low + top) / 2.0])
    return ObjectEstimate(centre, low, top, axes, half, pts)


def area_centre(points: np.ndarray, cell: float = 0.005) -> np.ndarray:
    """(2,) centre of the area the points cover seen from above: the mean of the occupied
    ``cell`` squares. Unlike the smallest rectangle's centre it stays near the body of an
    object with a handle or a spout (a tenth of a mug's footprint moves it a few millimetres,
    where it moves the rectangle's centre by half the handle's reach), so setting an object
    down by it is off by less where the object keeps a yaw other than the goal's."""
    xy = np.asarray(points, dtype=float).reshape(-1, 3)[:, :2]
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if len(xy) == 0:
        raise ValueError("no valid points: no area to take the centre of")
    cells = np.unique(np.floor(xy / cell).astype(np.int64), axis=0)
    return (cells.mean(axis=0) + 0.5) * cell


def complete(est: ObjectEstimate, mode: str = "mirror", step: float = 0.004) -> np.ndarray:
    """The visible points plus a completion of the unseen side (see module doc).

    mirror: reflect through the vertical axis at the footprint centre, then extrude; extrude:
    the latter only: every point on the rim of the footprint (within ``step`` of its convex
    outline) is extended straight down to the bottom, closing the sides up to the height
    they have there (a bottle's walls stop at its shoulder, not at its cap); none: visible
    only.
    """
    pts = est.points
    if mode == "none":
        return pts
    if mode not in ("mirror", "extrude"):
        raise ValueError(f"completion mode {mode!r} is not mirror, extrude or none")
    parts = [pts]
    if mode == "mirror":
        mirrored = pts.copy()
        mirrored[:, :2] = 2.0 * est.xy - pts[:, :2]
        parts.append(mirrored)
    both = clean(np.concatenate(parts), step * 0.75)
    rim = both[_near_outline(both[:, :2], step)]
    drops = []
    for p in rim:
        zs = np.arange(est.bottom, p[2], step)
        if len(zs):
            drops.append(np.column_stack([np.full((len(zs), 2), p[:2]), zs]))
    if drops:
        both = np.concatenate([both, *drops])
    return clean(both, step * 0.75)


def _near_outline(xy: np.ndarray, tol: float) -> np.ndarray:
    """Mask of the planar points within ``tol`` of their convex hull's boundary."""
    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return np.ones(len(xy), dtype=bool)
    a, b = hull, np.roll(hull, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("nek,ek->ne", xy[:, None, :] - a[None], ab)
                / np.maximum(np.einsum("ek,ek->e", ab, ab), 1e-12), 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    dist = np.linalg.norm(xy[:, None, :] - closest, axis=2).min(axis=1)
    return dist <= tol


def normals(points: np.ndarray, centre: np.ndarray, k: int = 16) -> np.ndarray:
    """Outward unit normals (Open3D PCA over k neighbours, turned away from the object's
    vertical axis through ``centre``, or up on the top face)."""
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(k))
    n = np.asarray(cloud.normals).copy()
    out = np.asarray(points) - centre
    out[:, 2] = 0.0
    top = np.abs(n[:, 2]) > 0.7
    ref = np.where(top[:, None], np.array([0.0, 0.0, 1.0]), out)
    flip = np.einsum("ij,ij->i", n, ref) < 0
    n[flip] *= -1.0
    return n


def voxelize(points_local: np.ndarray, grid: int, extent: float) -> np.ndarray:
    """Occupancy (grid, grid, grid) float32 of points in a cube of side ``extent`` centred
    on the origin of their frame."""
    occ = np.zeros((grid, grid, grid), dtype=np.float32)
    if len(points_local) == 0:
        return occ
    idx = np.floor((np.asarray(points_local) / extent + 0.5) * grid).astype(int)
    ok = np.all((idx >= 0) & (idx < grid), axis=1)
    idx = idx[ok]
    occ[idx[:, 0], idx[:, 1], idx[:, 2]] = 1.0
    return occ


def world_voxels(points: np.ndarray, centre: np.ndarray, voxel: float,
                 size: int = 32) -> np.ndarray:
    """Occupancy of points in a world-aligned cube of ``size`` voxels around ``centre``: the
    grids whose MSE the push MPC compares (paper Sec. IV-D)."""
    return voxelize(np.asarray(points) - np.asarray(centre), size, voxel * size)


def moved(est: ObjectEstimate, shift: np.ndarray, yaw: float = 0.0) -> ObjectEstimate:
    """``est`` turned by ``yaw`` about its vertical axis, then shifted by ``shift`` (x, y)."""
    R = rotations.planar(yaw)
    pts = est.points.copy()
    pts[:, :2] = (pts[:, :2] - est.xy) @ R.T + est.xy + shift
    centre = est.centre.copy()
    centre[:2] += shift
    return ObjectEstimate(centre, est.bottom, est.top, R @ est.axes, est.half, pts)


MISMATCH_QUANTILE = 0.9
"""How ``footprint_turns`` scores a footprint's fit: high enough to see a mug's handle."""
REFINE_ITERATIONS = 20
"""Fit steps for the shift of the turns ``matching_turns`` returns (a synthetic mug: 4 steps
leave its body 4.7 mm off, 16 steps 0.9 mm)."""


def footprint_turns(est: ObjectEstimate, goal_points: np.ndarray, step_deg: float,
                    iterations: int = 4, cell: float = 0.003,
                    turns: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(turns, mismatch, shift): for each turn about the vertical through the object's
    footprint centre (every ``step_deg`` in [-180, 180)), how unlike the goal's footprint the
    turned footprint is (m: the ``MISMATCH_QUANTILE`` of the planar distances from each
    footprint's points to the other's nearest one, both ways: a handle on the wrong side is
    a tenth of a mug's footprint, which the mean dilutes into the noise), once the turned
    footprint is shifted by ``shift`` (a few point-to-point steps, from the two footprint
    centres put together).

    Why: the footprint centre is where an object is placed, and for a symmetric object
    (box, can, bottle) it sits at the same spot on the object whatever its yaw. For a mug
    or a banana it does not: it lies towards the handle, so a mug set down at its start
    yaw in a goal seen at another yaw lands with its body up to twice the handle's offset
    from the goal (3 to 4 cm: the misses of the actor evaluation). Turned to the goal's
    yaw, the two are the same spot again, give or take the shift: the smallest rectangle
    around a round body with a handle turns with the points only roughly. The footprints
    are the points projected on the table, one per ``cell``; ``turns`` (rad), if given,
    replace the ``step_deg`` ones (a few, fitted with more ``iterations``: the steps are
    short where the footprints overlap only in part)."""
    from scipy.spatial import cKDTree

    goal = estimate(goal_points)
    own = np.unique(np.round((est.points[:, :2] - est.xy) / cell), axis=0) * cell
    seen = np.unique(np.round((goal.points[:, :2] - goal.xy) / cell), axis=0) * cell
    own_tree, seen_tree = cKDTree(own), cKDTree(seen)
    turns = np.radians(np.arange(-180.0, 180.0, step_deg)) if turns is None \
        else np.asarray(turns, dtype=float)
    mismatch = np.empty(len(turns))
    shift = np.zeros((len(turns), 2))
    for k, t in enumerate(turns):
        R = rotations.planar(t)
        turned = own @ R.T
        for _ in range(iterations + 1):
            to_goal, i = seen_tree.query(turned + shift[k])
            to_own, j = own_tree.query((seen - shift[k]) @ R)
            mismatch[k] = 0.5 * (np.quantile(to_goal, MISMATCH_QUANTILE)
                                 + np.quantile(to_own, MISMATCH_QUANTILE))
            # both ways: each footprint's points drawn to the other's nearest
            shift[k] += 0.5 * ((seen[i] - turned - shift[k]).mean(axis=0)
                               + (seen - shift[k] - turned[j]).mean(axis=0))
    return turns, mismatch, shift


def matching_turns(est: ObjectEstimate, goal_points: np.ndarray, step_deg: float,
                   tolerance: float, max_shift: float
                   ) -> tuple[tuple[float, np.ndarray], ...]:
    """Four ways to place the object, a quarter turn apart, best first: (turn in rad, shift
    (2,) of the footprint centre from the goal's; ``footprint_turns``). The first is the
    smallest of the turns that fit best (where the mismatch with the goal's footprint stays
    within ``tolerance`` of the least, the best turn of each such run of turns; no turn at
    all if that is within it too):
    an asymmetric object turns to the goal's yaw, a symmetric one no further than its
    symmetry needs (a can not at all, a box at most a quarter turn either way). The
    other three follow by their own mismatch (a box's half turn is as good as none), for
    when IK or a collision refuses the first. A shift longer than ``max_shift`` is a fit
    gone astray, not a footprint centre off: that turn keeps the centres together.
    ``step_deg`` must divide 90."""
    turns, mismatch, _ = footprint_turns(est, goal_points, step_deg)
    good = mismatch <= mismatch.min() + tolerance
    none = int(np.argmin(np.abs(turns)))
    if good[none]:
        first = none
    else:  # the best of each run of good turns (the list wraps round), then the smallest
        start = int(np.argmin(good))  # a bad turn: no run is cut in two from here
        order = (start + np.arange(len(turns))) % len(turns)
        runs, run = [], []
        for i in order:
            if good[i]:
                run.append(i)
            elif run:
                runs.append(run)
                run = []
        if run:
            runs.append(run)
        best = [min(r, key=lambda i: mismatch[i]) for r in runs]
        first = int(min(best, key=lambda i: abs(turns[i])))
    quarter = int(round(90.0 / step_deg))
    others = sorted(((first + k * quarter) % len(turns) for k in (1, 2, 3)),
                    key=lambda i: mismatch[i])
    chosen = turns[[first, *others]]
    _, _, shift = footprint_turns(est, goal_points, step_deg, REFINE_ITERATIONS,
                                  turns=chosen)
    shift[np.linalg.norm(shift, axis=1) > max_shift] = 0.0
    return tuple((float(t), d) for t, d in zip(chosen, shift, strict=True))


def best_turn(est: ObjectEstimate, goal_points: np.ndarray, step_deg: float,
              max_shift: float) -> tuple[float, np.ndarray]:
    """The one turn (rad) and shift (``footprint_turns``) that match the goal's footprint
    best, whatever the symmetry: unlike ``matching_turns``' first, which prefers the
    smallest of the turns near the best, and took a mug turned 45 deg in its goal for one
    not turned at all. Kept for the same points (``content_cache``; 0.7 s each): a
    pick-place refused after this turn was tried is often asked again in the same step."""
    goal_points = np.asarray(goal_points, dtype=float)

    def fit() -> tuple[float, np.ndarray]:
        turns, mismatch, _ = footprint_turns(est, goal_points, step_deg)
        best = turns[[int(np.argmin(mismatch))]]
        _, _, shift = footprint_turns(est, goal_points, step_deg, REFINE_ITERATIONS,
                                      turns=best)
        return float(best[0]), \
            shift[0] if np.linalg.norm(shift[0]) <= max_shift else np.zeros(2)

    key = content_key(est.points, est.xy, goal_points, step_deg, max_shift,
                      config.actors().points)
    yaw, shift = _BEST_TURNS.get(key, fit)
    return yaw, shift.copy()


_BEST_TURNS: ContentCache[tuple[float, np.ndarray]] = ContentCache(32)


def track(model: ObjectEstimate, seen: np.ndarray, guess: np.ndarray, iterations: int,
          gate: float, voxel: float = 0.003) -> tuple[ObjectEstimate, float]:
    """Where the object of ``model`` (a full view) is now, from a partial view ``seen``:
    a planar rigid fit (x, y, yaw; point-to-point ICP from the seen points to their nearest
    model points, pairs further than ``gate`` left out), started at the shift ``guess``.
    Returns (the model moved there, median distance of the seen points to it).

    Why not ``estimate(seen)``: with the arm in front of it the camera sees only part of
    the object, and the rectangle around that part is off its centre by centimetres; the
    part still lies on the object, so fitting the whole model to it is not.
    """
    from scipy.spatial import cKDTree

    pts = clean(seen, voxel)
    if len(pts) < 5:
        raise ValueError(f"only {len(pts)} valid object points: cannot track the object")
    # One tree on the model as it is; each iteration takes the seen points back into the
    # model's pose instead of moving the model (the same nearest pairs, one tree).
    tree = cKDTree(model.points)
    centre = np.asarray(model.xy, dtype=float)
    model_xy_t = np.ascontiguousarray((model.points[:, :2] - centre).T)  # (2, N)
    seen_t = np.ascontiguousarray(pts.T)  # (3, M): axis-1 reductions (fast) below
    shift, yaw = np.asarray(guess, dtype=float)[:2].copy(), 0.0
    for _ in range(iterations):
        R = rotations.planar(yaw)
        rel = seen_t[:2] - (centre + shift)[:, None]  # seen, about the moved centre
        back = np.vstack([R.T @ rel + centre[:, None], seen_t[2:]])
        dist, idx = tree.query(back.T)
        keep = dist <= gate
        if keep.sum() < 5:
            break
        a = R @ model_xy_t[:, idx[keep]]  # model side, about the moved centre
        b = rel[:, keep]
        ma, mb = a.mean(axis=1), b.mean(axis=1)
        h = (a - ma[:, None]) @ (b - mb[:, None]).T
        dyaw = float(np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1]))
        dt = mb - rotations.planar(dyaw) @ ma
        shift, yaw = shift + dt, yaw + dyaw
        if np.linalg.norm(dt) < 1e-4 and abs(dyaw) < 1e-4:
            break
    out = moved(model, shift, yaw)
    dist, _ = cKDTree(out.points).query(pts)
    return out, float(np.median(dist))
