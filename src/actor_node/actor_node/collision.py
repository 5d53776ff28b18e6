"""Collision checks with python-fcl: the shapes, and the environmental constraints the arm
must miss (``ConstraintScene``). The robot's side, its links as boxes placed by forward
kinematics, is ``robot_collision``.

Constraints come either as oriented boxes (a scene layout's geometry) or, as on the real
cell, as a point cloud of the constraint pixels, turned into a 2.5-D height map of columns
standing on the table slab. The scenes are made so the camera sees every level from above
(no board hides another), so a column under each observed top is the right solid model, and
it also answers "how high is the support here" for placing and for push-path checks.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import fcl
import numpy as np

from rearrange_common import config, rotations


@dataclass(frozen=True)
class Box:
    """An oriented box: 4x4 pose of its centre and half extents (m)."""

    name: str
    pose: np.ndarray
    half: np.ndarray


@dataclass(frozen=True)
class Prism:
    """A vertical prism: 4x4 pose of its frame, a convex polygon (K, 2) in that frame's x-y
    plane, and the half height about it (m). A carried object's outline: a round object's
    bounding box reaches 41 % further on the diagonals, into neighbours it never meets."""

    name: str
    pose: np.ndarray
    polygon: np.ndarray
    half_height: float


def prism_geometry(polygon: np.ndarray, z0: float, z1: float) -> fcl.Convex:
    """The FCL convex of the vertical prism over a convex polygon (N, 2), ``z0`` to ``z1``."""
    poly = _convex_ccw(np.asarray(polygon, dtype=float))
    n = len(poly)
    verts = np.empty((2 * n, 3))
    verts[:n, :2] = verts[n:, :2] = poly
    verts[:n, 2], verts[n:, 2] = z0, max(z1, z0 + 1e-4)
    faces = [n, *range(n - 1, -1, -1), n, *range(n, 2 * n)]
    for k in range(n):
        faces += [4, k, (k + 1) % n, n + (k + 1) % n, n + k]
    return fcl.Convex(verts, n + 2, np.asarray(faces, dtype=np.int32))


def fcl_transform(T: np.ndarray) -> fcl.Transform:
    """FCL's transform of a 4x4 pose."""
    return fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


class NamedGeometries:
    """FCL objects whose contacts can be named: FCL reports the colliding *geometries*."""

    def __init__(self) -> None:
        self.names: dict[int, str] = {}
        self._keep: list = []  # the geometries (and so their ids) stay alive

    def make(self, name: str, half: np.ndarray, pose: np.ndarray | None = None
             ) -> fcl.CollisionObject:
        return self._named(fcl.Box(*(2.0 * np.asarray(half, dtype=float))), name, pose)

    def make_shape(self, shape: Box | Prism, pose: np.ndarray | None = None
                   ) -> fcl.CollisionObject:
        """A Box or a Prism as a named FCL object at ``pose`` (default: none yet)."""
        if isinstance(shape, Box):
            return self.make(shape.name, shape.half, pose)
        geom = prism_geometry(shape.polygon, -shape.half_height, shape.half_height)
        return self._named(geom, shape.name, pose)

    def _named(self, geom, name: str, pose: np.ndarray | None) -> fcl.CollisionObject:
        self.names[id(geom)] = name
        tf = fcl_transform(pose) if pose is not None else fcl.Transform()
        obj = fcl.CollisionObject(geom, tf)
        self._keep.append(geom)
        return obj

    @property
    def geometries(self) -> list:
        """The geometries in the order they were made."""
        return self._keep


def yaw_box(name: str, centre: Sequence[float], half: Sequence[float], yaw: float = 0.0) -> Box:
    T = np.eye(4)
    T[:3, :3] = rotations.about_z(yaw)
    T[:3, 3] = centre
    return Box(name, T, np.asarray(half, dtype=float))


# --- the constraints ----------------------------------------------------------------------

class ConstraintScene:
    """Constraint solids for FCL plus a support-height query.

    ``boxes`` are named solids; ``heights(xy)`` is the top of the highest solid at each point
    (the table top where there is none).
    """

    def __init__(self, boxes: Iterable[Box], table_height: float | None = None) -> None:
        self.boxes = list(boxes)
        self.table_height = config.cell().workspace.table_height \
            if table_height is None else table_height
        self.named = NamedGeometries()
        self.objects = [self.named.make(b.name, b.half, b.pose) for b in self.boxes]
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        if self.objects:
            self.manager.registerObjects(self.objects)
        self.manager.setup()
        self._grid: tuple[np.ndarray, float, np.ndarray] | None = None
        self._points_scene = False  # built from points: no grid means nothing was seen

    # ---- construction -----------------------------------------------------------------------
    @classmethod
    def from_scene_boxes(cls, boxes: Iterable) -> ConstraintScene:
        """From oriented boxes with name, centre, half_extents and yaw (a scene layout)."""
        return cls([yaw_box(b.name, b.centre, b.half_extents, b.yaw) for b in boxes])

    @classmethod
    def from_points(cls, points: np.ndarray, settings: config.ActorCollision | None = None,
                    table_height: float | None = None, cell: float | None = None,
                    min_points: int | None = None, floor: float | None = None,
                    slab: bool = True, name: str = "column") -> ConstraintScene:
        """From a constraint point cloud (base frame): the table slab plus a height map.

        Every cell of ``heightmap_cell`` with at least ``heightmap_min_points`` points is
        *seen*, at the height of its highest point (``support_min_points`` make a cell's
        height known to ``heights``: a thinned cloud has one point per voxel on a board or
        bin floor); seen cells above the table become columns
        from the slab up, neighbouring cells of a row with nearly the same height merged into
        one box to keep FCL fast. Cells without points (under or behind an object, outside
        the view) are *unknown*: no column, and NaN in ``heights``. ``cell``, ``min_points``,
        ``floor`` (columns' bottom) and ``slab`` override the settings, e.g. to model a
        grasped object's completed points as columns standing on its support.
        """
        cfg = settings or config.actors().collision
        top = config.cell().workspace.table_height if table_height is None else table_height
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        cell = cell or cfg.heightmap_cell
        min_points = min_points or cfg.heightmap_min_points
        boxes = [_table_slab(top, cfg.floor_depth)] if slab else []
        grid = None
        if len(pts):
            ij = np.floor(pts[:, :2] / cell).astype(int)
            origin = ij.min(axis=0)
            ij -= origin
            shape = ij.max(axis=0) + 1
            count = np.zeros(shape, dtype=int)
            np.add.at(count, (ij[:, 0], ij[:, 1]), 1)
            height = np.full(shape, -np.inf)
            np.maximum.at(height, (ij[:, 0], ij[:, 1]), pts[:, 2])
            seen = height.copy()  # support heights: a cell with any point is seen
            seen[count < min(min_points, cfg.support_min_points)] = np.nan
            height[count < min_points] = np.nan  # columns: isolated points are not solids
            grid = (seen, cell, origin)
            lo, hi = _top_bounds(pts, ij, shape, height, cfg.heightmap_top_band,
                                 cfg.heightmap_edge_pad, cell, origin)
            raised = np.isfinite(height) & (height > top + 0.003)
            bottom = top - cfg.floor_depth if floor is None else floor
            for i in range(shape[0]):
                j = 0
                while j < shape[1]:
                    if not raised[i, j]:
                        j += 1
                        continue
                    k, h = j, height[i, j]
                    while k + 1 < shape[1] and raised[i, k + 1] \
                            and abs(height[i, k + 1] - h) < 0.004:
                        k += 1
                    zmax = float(height[i, j:k + 1].max())
                    x0 = float(lo[i, j:k + 1, 0].min())
                    x1 = float(hi[i, j:k + 1, 0].max())
                    y0, y1 = float(lo[i, j, 1]), float(hi[i, k, 1])
                    boxes.append(yaw_box(f"{name}_{i}_{j}", ((x0 + x1) / 2, (y0 + y1) / 2,
                                                             (bottom + zmax) / 2),
                                         ((x1 - x0) / 2, (y1 - y0) / 2, (zmax - bottom) / 2)))
                    j = k + 1
        scene = cls(boxes, top)
        scene._grid = grid
        scene._points_scene = True
        return scene

    @classmethod
    def from_cubes(cls, points: np.ndarray, size: float, name: str = "object"
                   ) -> ConstraintScene:
        """One cube of side ``size`` per point (thin the points to ``size`` first): a tight
        model of an object's completed points, for checks that must pass close to it."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        half = np.full(3, size / 2.0)
        scene = cls([yaw_box(f"{name}", p, half) for p in pts])
        scene._points_scene = True
        return scene

    # ---- queries ----------------------------------------------------------------------------
    def heights(self, xy: np.ndarray) -> np.ndarray:
        """Top of the constraints at each (x, y): the support for placing and pushing.

        From a height map, NaN where the cell was not seen; from boxes, the table height
        where no box stands.
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        if self._grid is not None:
            height, cell, origin = self._grid
            ij = np.floor(xy / cell).astype(int) - origin
            ok = np.all((ij >= 0) & (ij < height.shape), axis=1)
            vals = np.full(len(xy), np.nan)
            vals[ok] = height[ij[ok, 0], ij[ok, 1]]
            return vals
        if self._points_scene:
            return np.full(len(xy), np.nan)
        out = np.full(len(xy), self.table_height)
        for b in self.boxes:
            local = (xy - b.pose[:2, 3]) @ b.pose[:2, :2]
            inside = np.all(np.abs(local) <= b.half[:2], axis=1)
            out[inside] = np.maximum(out[inside], b.pose[2, 3] + b.half[2])
        return out

    def known_heights(self, xy: np.ndarray, default: float | None = None) -> np.ndarray:
        """``heights`` with the unseen cells dropped (or set to ``default``)."""
        h = self.heights(xy)
        if default is None:
            return h[np.isfinite(h)]
        return np.where(np.isfinite(h), h, default)

    def collide_manager(self, manager: fcl.DynamicAABBTreeCollisionManager,
                        names: dict[int, str]) -> str | None:
        """'<theirs> hits <ours>' for the first contact between ``manager``'s objects (named
        by ``names``, geometry id -> name) and the constraints; None when clear."""
        if not self.objects:
            return None
        data = fcl.CollisionData(request=fcl.CollisionRequest(num_max_contacts=1,
                                                              enable_contact=True))
        self.manager.collide(manager, data, fcl.defaultCollisionCallback)
        if not data.result.is_collision:
            return None
        return self._describe(data, names)

    def collide_object(self, obj: fcl.CollisionObject, names: dict[int, str]) -> str | None:
        """'<theirs> hits <ours>' for one FCL object (named in ``names``), else None."""
        if not self.objects:
            return None
        data = fcl.CollisionData(request=fcl.CollisionRequest(num_max_contacts=1,
                                                              enable_contact=True))
        self.manager.collide(obj, data, fcl.defaultCollisionCallback)
        if not data.result.is_collision:
            return None
        return self._describe(data, names)

    def collide_box(self, box: Box) -> str | None:
        """'<box> hits <constraint>' if the box overlaps a constraint, else None."""
        if not self.objects:
            return None
        named = NamedGeometries()
        obj = named.make(box.name, box.half, box.pose)
        data = fcl.CollisionData(request=fcl.CollisionRequest(num_max_contacts=1,
                                                              enable_contact=True))
        self.manager.collide(obj, data, fcl.defaultCollisionCallback)
        if not data.result.is_collision:
            return None
        return self._describe(data, named.names)

    def overlapped(self, shape: Box | Prism) -> list[str]:
        """Names of every solid a box or prism (at its pose) overlaps (not only the first, as
        ``collide_box``)."""
        named = NamedGeometries()
        obj = named.make_shape(shape, shape.pose)
        request = fcl.CollisionRequest()
        return [b.name for b, other in zip(self.boxes, self.objects, strict=True)
                if fcl.collide(obj, other, request, fcl.CollisionResult())]

    def without(self, names: Iterable[str]) -> ConstraintScene:
        """The same solids less the named ones (support heights unchanged)."""
        drop = set(names)
        scene = ConstraintScene([b for b in self.boxes if b.name not in drop],
                                self.table_height)
        scene._grid, scene._points_scene = self._grid, self._points_scene
        return scene

    def rename(self, names: dict[str, str]) -> None:
        """Give the solids in ``names`` their new name, in place (the FCL objects stay: a
        scene of a thousand columns takes 0.1 s to build)."""
        for k, (box, geom) in enumerate(zip(self.boxes, self.named.geometries, strict=True)):
            if box.name in names:
                self.boxes[k] = replace(box, name=names[box.name])
                self.named.names[id(geom)] = names[box.name]

    def collide_prism(self, name: str, polygon: np.ndarray, z0: float, z1: float
                      ) -> str | None:
        """'<name> hits <constraint>' if the vertical prism over a convex polygon (N, 2)
        from ``z0`` to ``z1`` overlaps a constraint, else None (a swept footprint)."""
        if not self.objects:
            return None
        return self._collide_convex(name, prism_geometry(polygon, z0, z1))

    def collide_hull(self, name: str, vertices: np.ndarray) -> str | None:
        """'<name> hits <constraint>' if the convex hull of ``vertices`` (N, 3) overlaps a
        constraint, else None: a box swept along a straight line is the hull of its corners
        at both ends."""
        from scipy.spatial import ConvexHull, QhullError

        if not self.objects:
            return None
        verts = np.asarray(vertices, dtype=float)
        try:
            hull = ConvexHull(verts)
        except (QhullError, ValueError):
            return None  # a flat or degenerate set encloses nothing
        faces = np.column_stack([np.full(len(hull.simplices), 3), _outward(verts, hull)])
        return self._collide_convex(name, fcl.Convex(verts, len(faces),
                                                     faces.ravel().astype(np.int32)))

    def _collide_convex(self, name: str, geom: fcl.Convex) -> str | None:
        """'<name> hits <constraint>' if ``geom`` (in the base frame) overlaps a constraint."""
        obj = fcl.CollisionObject(geom, fcl.Transform())
        data = fcl.CollisionData(request=fcl.CollisionRequest(num_max_contacts=1,
                                                              enable_contact=True))
        self.manager.collide(obj, data, fcl.defaultCollisionCallback)
        if not data.result.is_collision:
            return None
        return self._describe(data, {id(geom): name})

    def _describe(self, data: fcl.CollisionData, names: dict[int, str]) -> str:
        if not data.result.contacts:
            return "collision"
        c = data.result.contacts[0]
        ids = (id(c.o1), id(c.o2))
        theirs = next((names[i] for i in ids if i in names), "?")
        ours = next((self.named.names[i] for i in ids if i in self.named.names), "?")
        return f"{theirs} hits {ours}"


def _top_bounds(pts: np.ndarray, ij: np.ndarray, shape: np.ndarray, height: np.ndarray,
                band: float, pad: float, cell: float, origin: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the (x, y) bounds of the points within ``band`` of the cell's top, grown by
    ``pad`` and kept inside the cell: a column then ends where the constraint's top face was
    seen, not at the cell's border (a wall's edge would otherwise grow by up to a cell).
    Points lower in the cell (the floor beside a wall, its side face) are below the column
    top and, for box-shaped constraints, beside its face. (shape + (2,)) arrays."""
    top = height[ij[:, 0], ij[:, 1]]
    near = np.isfinite(top) & (pts[:, 2] >= top - band)
    lo = np.full((*shape, 2), np.inf)
    hi = np.full((*shape, 2), -np.inf)
    for a in (0, 1):
        np.minimum.at(lo[..., a], (ij[near, 0], ij[near, 1]), pts[near, a])
        np.maximum.at(hi[..., a], (ij[near, 0], ij[near, 1]), pts[near, a])
    gi, gj = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    corner = np.stack([(origin[0] + gi) * cell, (origin[1] + gj) * cell], axis=-1)
    lo = np.clip(lo - pad, corner, corner + cell)
    hi = np.clip(hi + pad, corner, corner + cell)
    return lo, hi


def _convex_ccw(xy: np.ndarray) -> np.ndarray:
    """The counter-clockwise convex hull of planar points (a thin box for degenerate
    sets)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        return xy[ConvexHull(xy).vertices]  # 2-D hulls come counter-clockwise
    except (QhullError, ValueError):
        lo, hi = xy.min(axis=0) - 5e-4, xy.max(axis=0) + 5e-4
        return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def _outward(verts: np.ndarray, hull) -> np.ndarray:
    """The hull's triangles, each ordered counter-clockwise seen from outside (FCL's
    convention for a Convex's faces)."""
    tri = hull.simplices.copy()
    a, b, c = verts[tri[:, 0]], verts[tri[:, 1]], verts[tri[:, 2]]
    normal = np.cross(b - a, c - a)
    flip = np.einsum("ij,ij->i", normal, hull.equations[:, :3]) < 0.0
    tri[flip] = tri[flip][:, ::-1]
    return tri


def box_corners(pose: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(8, 3) corners of a box (4x4 pose, half extents) in its pose's parent frame."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return (signs * np.asarray(half, dtype=float)) @ pose[:3, :3].T + pose[:3, 3]


def swept_box_hits(points: np.ndarray, box: Box, direction: np.ndarray, length: float
                   ) -> np.ndarray:
    """Mask of the points that ``box`` meets while it moves ``length`` along ``direction``
    (a unit vector, in the points' frame): per box axis, the interval of travel over which a
    point lies within the box's extent, intersected over the axes and with [0, length]."""
    R, t = box.pose[:3, :3], box.pose[:3, 3]
    local = (np.asarray(points, dtype=float) - t) @ R  # the points in the box's axes
    d = R.T @ np.asarray(direction, dtype=float)  # the box's travel in its own axes
    lo = np.zeros(len(local))
    hi = np.full(len(local), float(length))
    for k in range(3):
        # box centre at s * d: |p_k - s d_k| <= h_k
        if abs(d[k]) < 1e-12:
            inside = np.abs(local[:, k]) <= box.half[k]
            lo = np.where(inside, lo, np.inf)
            continue
        a = (local[:, k] - box.half[k]) / d[k]
        b = (local[:, k] + box.half[k]) / d[k]
        lo = np.maximum(lo, np.minimum(a, b))
        hi = np.minimum(hi, np.maximum(a, b))
    return lo <= hi


def _table_slab(top: float, depth: float) -> Box:
    """The table as one wide slab whose top is the table plane."""
    return yaw_box("table", (0.3, 0.0, top - depth / 2.0), (2.0, 2.0, depth / 2.0))
