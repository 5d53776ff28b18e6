"""Environmental constraints from an empty-scene capture (or, failing that, from the frame).

The paper's constraint nodes (Sec. IV-B) are the static structure objects interact with:
the table, shelf levels, bins, walls. A real cell can look at its empty workspace once, so the
constraints are taken from that capture: the dominant horizontal plane (Open3D RANSAC) is the
table, and the rest of the structure splits into connected elements (Open3D DBSCAN) - a bin,
a shelf, a divider - each kept as its own point set. Horizontal planes found in each element
are the support heights objects stand on (used to fill voxel columns down to the right level).
Novel constraints need nothing learned: any static geometry in the workspace becomes an element.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import open3d as o3d

from perception_node.geometry import subsample
from rearrange_common import config

KINDS = ("table", "support", "bin", "wall", "structure")


@dataclass
class Constraint:
    """One constraint element in the base frame; ``supports`` are its horizontal planes as
    (z, [xmin, ymin, xmax, ymax])."""

    id: str
    kind: str
    points: np.ndarray  # (N, 3) base frame, subsampled
    supports: list[tuple[float, np.ndarray]] = field(default_factory=list)

    @property
    def centroid(self) -> np.ndarray:
        return self.points.mean(axis=0)

    @property
    def extents(self) -> np.ndarray:
        return self.points.max(axis=0) - self.points.min(axis=0)


def workspace_box(margin_xy: float = 0.12, margin_z: float = 0.05) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """The region objects and constraints are looked for in: the workspace, grown by a margin
    (objects near its edge reach past it; shelf boards overhang it)."""
    ws = config.cell().workspace
    lo = np.array([ws.x[0] - margin_xy, ws.y[0] - margin_xy, ws.z[0] - margin_z])
    hi = np.array([ws.x[1] + margin_xy, ws.y[1] + margin_xy, ws.z[1] + margin_z])
    return lo, hi


def _cloud(points: np.ndarray) -> o3d.geometry.PointCloud:
    return o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))


def refined_plane(points: np.ndarray, model, distance: float, rounds: int
                  ) -> tuple[np.ndarray, list[int]]:
    """A RANSAC plane (a, b, c, d) and its inliers, refitted by least squares to its inliers
    and reselected, until the inliers no longer change (at most ``rounds`` times); the
    normal is a unit vector with z >= 0. Open3D's ``segment_plane`` is not the same in every
    process on this machine when several run at once (a table's inliers: 3,762 points in
    15 runs, 3,784 in 1, the same cloud and seed): the refit lands on one inlier set from
    either, so that the support heights, and every push and grasp planned on them, repeat."""
    normal = np.asarray(model[:3], dtype=float)
    scale = float(np.linalg.norm(normal))
    normal, offset = normal / scale, float(model[3]) / scale
    inliers = np.flatnonzero(np.abs(points @ normal + offset) <= distance)
    for _ in range(rounds):
        if len(inliers) < 3:
            break
        chosen = points[inliers]
        centre = chosen.mean(axis=0)
        normal = np.linalg.svd(chosen - centre, full_matrices=False)[2][2]
        normal = normal if normal[2] >= 0.0 else -normal
        offset = -float(normal @ centre)
        again = np.flatnonzero(np.abs(points @ normal + offset) <= distance)
        if np.array_equal(again, inliers):
            break
        inliers = again
    return np.append(normal, offset), inliers.tolist()


def fit_plane(cloud: o3d.geometry.PointCloud, distance: float,
              cfg: config.PerceptionConstraints) -> tuple[np.ndarray, list[int]]:
    """The largest plane in ``cloud`` and its inliers: Open3D's RANSAC, then ``refined_plane``
    (every plane the empty scene is read with goes through both, so all of them repeat)."""
    model, _ = cloud.segment_plane(distance, 3, cfg.ransac_iterations)
    return refined_plane(np.asarray(cloud.points), model, distance, cfg.plane_refinements)


def _horizontal(normal: np.ndarray, tol_deg: float) -> bool:
    return abs(normal[2]) >= np.cos(np.radians(tol_deg))


def _vertical(normal: np.ndarray, tol_deg: float) -> bool:
    return abs(normal[2]) <= np.sin(np.radians(tol_deg))


def _bounds(points: np.ndarray) -> np.ndarray:
    return np.array([*points[:, :2].min(axis=0), *points[:, :2].max(axis=0)])


def _surfaces(pts: np.ndarray, cfg: config.PerceptionConstraints
              ) -> tuple[list[tuple[float, np.ndarray]], int]:
    """Horizontal surfaces of an element, as (z, xy bounds), and its number of wall points.

    Each point's normal (Open3D, from its neighbours) says whether it lies on an upward
    face or a vertical one. Upward points are grouped by height (gaps over the RANSAC
    distance split them) and kept if they fill their footprint like a surface does: a plane
    fitted through the faces of several walls would collect only their rims.
    """
    pcd = _cloud(pts)
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * cfg.voxel_m,
                                                              max_nn=20))
    nz = np.abs(np.asarray(pcd.normals)[:, 2])
    up = pts[nz >= np.cos(np.radians(cfg.horizontal_tolerance_deg))]
    walls = int(np.count_nonzero(nz <= np.sin(np.radians(cfg.horizontal_tolerance_deg))))
    supports: list[tuple[float, np.ndarray]] = []
    if len(up) == 0:
        return supports, walls
    up = up[np.argsort(up[:, 2])]
    breaks = np.flatnonzero(np.diff(up[:, 2]) > cfg.plane_distance_m) + 1
    cell = 2.0 * cfg.voxel_m
    for level in np.split(up, breaks):
        if len(level) < max(10, cfg.min_cluster_points // 4):
            continue
        lo, hi = level[:, :2].min(axis=0), level[:, :2].max(axis=0)
        if np.any(hi - lo < 0.04):
            continue  # a wall's top edge, not somewhere to stand
        ij = np.floor((level[:, :2] - lo) / cell).astype(int)
        cells = np.prod(ij.max(axis=0) + 1)
        if len({(a, b) for a, b in ij}) < 0.4 * cells:
            continue
        supports.append((float(np.median(level[:, 2])), np.array([*lo, *hi])))
    return supports, walls


def _kind(pts: np.ndarray, supports: list[tuple[float, np.ndarray]], walls: int,
          table_z: float, cfg: config.PerceptionConstraints) -> str:
    """A floor just above the table with walls rising above it is a bin, a raised
    horizontal top a support, vertical faces only a wall."""
    top = float(np.percentile(pts[:, 2], 99))
    has_walls = walls >= max(10, cfg.min_cluster_points // 4)
    if supports:
        lowest = min(z for z, _ in supports)
        if lowest - table_z < 0.03 and top - lowest > 0.02 and has_walls:
            return "bin"
        return "support"
    return "wall" if has_walls else "structure"


def extract_constraints(points: np.ndarray, cfg: config.PerceptionConstraints | None = None,
                        seed: int = 0) -> list[Constraint]:
    """Constraint elements of an empty-scene cloud (base frame, already cropped to the
    workspace box): the table first, then the connected elements ordered by position."""
    cfg = cfg or config.perception().constraints
    o3d.utility.random.seed(seed)
    pcd = _cloud(points[np.all(np.isfinite(points), axis=1)]).voxel_down_sample(cfg.voxel_m)
    pts = np.asarray(pcd.points)
    if len(pts) < cfg.min_plane_points:
        return []
    table_z, table_pts = None, None
    rest = pcd
    for _ in range(cfg.max_planes):
        if len(rest.points) < cfg.min_plane_points:
            break
        model, inliers = fit_plane(rest, cfg.plane_distance_m, cfg)
        normal = np.asarray(model[:3])
        if len(inliers) < cfg.min_plane_points:
            break
        if _horizontal(normal, cfg.horizontal_tolerance_deg):
            table_pts = np.asarray(rest.points)[inliers]
            table_z = float(np.median(table_pts[:, 2]))
            break
        # A large wall can win the first round: keep looking for the table below it.
        rest = rest.select_by_index(inliers, invert=True)
    out: list[Constraint] = []
    if table_pts is None:
        table_z = float(np.percentile(pts[:, 2], 5))
        others = pts
    else:
        out.append(Constraint("table", "table", subsample(table_pts, cfg.max_points),
                              [(table_z, _bounds(table_pts))]))
        others = pts[np.abs(pts[:, 2] - table_z) > cfg.plane_distance_m]
    if len(others) >= cfg.min_cluster_points:
        labels = np.asarray(_cloud(others).cluster_dbscan(cfg.cluster_eps_m,
                                                          max(3, cfg.min_cluster_points // 8)))
        groups = [others[labels == k] for k in range(labels.max() + 1)]
        groups = [g for g in groups if len(g) >= cfg.min_cluster_points]
        groups.sort(key=lambda g: (round(float(g[:, 0].mean()), 3), round(float(g[:, 1].mean()),
                                                                          3)))
        counts: dict[str, int] = {}
        for g in groups:
            supports, walls = _surfaces(g, cfg)
            kind = _kind(g, supports, walls, table_z, cfg)
            counts[kind] = counts.get(kind, 0) + 1
            out.append(Constraint(f"{kind}_{counts[kind] - 1}", kind,
                                  subsample(g, cfg.max_points), supports))
    return out


def supports_of(constraints: list[Constraint]) -> list[tuple[float, np.ndarray]]:
    """Every support plane of the constraints, for voxel column filling."""
    return [s for c in constraints for s in c.supports]
