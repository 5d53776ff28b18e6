"""The expert's action selection with full state and meshes (paper Sec. IV-E).

Two criteria decide an object's action: whether it is graspable (objects.is_graspable: some
width of its footprint fits the 8 cm opening less the margin, tall enough for the fingertips,
and its top within the Panda's reach) and whether a direct pushing path exists between two of
its placements. A direct path needs both placements on the same support surface, the swept
footprint (the convex hull of the footprint at both ends: translating a convex shape sweeps
exactly that) inside the surface with none of its keep-outs (no height discontinuity, no drop
off an L-shaped platform), and the swept prism colliding with no constraint box, checked with
python-fcl against the scene's SceneBox geometry (bin walls, risers, boards, dividers).

Placements are prisms over the footprint from the object's bottom to its top; they also answer
"is this goal occupied" (FCL distance below the blocking clearance) and carry the buffer-spot
search: free spots on a support surface where an occupant can be moved out of the way.
Everything here is pure geometry on a SceneLayout: no simulator is needed.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import fcl
import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from rearrange_common import config
from sim_bridge import geometry2d as g2
from sim_bridge import objects as ob
from sim_bridge.scenes import SceneLayout, SupportSurface

PUSH, PICK_PLACE = "push", "pick_place"
_OCTAGON = g2.disc(1.0 / np.cos(np.pi / 8), 8)
_TRIES_PER_OVERLAP_SET = 3  # buffer spots path-checked per distinct set of overlaps


@functools.lru_cache(maxsize=64)
def _prism_faces(n: int) -> np.ndarray:
    """Face list of an n-sided prism: bottom (reversed), top, one quad per edge."""
    faces = [n, *range(n - 1, -1, -1), n, *range(n, 2 * n)]
    for k in range(n):
        m = (k + 1) % n
        faces += [4, k, m, n + m, n + k]
    return np.asarray(faces, dtype=np.int32)


def prism(polygon: g2.Polygon, z0: float, z1: float) -> fcl.Convex:
    """An FCL convex prism over a convex counter-clockwise polygon from z0 to z1.

    Faces are written directly rather than through a 3-D hull, which is many times cheaper
    and keeps the prism exact.
    """
    n = len(polygon)
    verts = np.empty((2 * n, 3))
    verts[:n, :2] = verts[n:, :2] = polygon
    verts[:n, 2], verts[n:, 2] = z0, z1
    return fcl.Convex(verts, n + 2, _prism_faces(n))


def minkowski_sum(*polys: g2.Polygon) -> g2.Polygon:
    """Minkowski sum of convex counter-clockwise polygons, exact, by merging their edges in
    angle order from the sum of their lowest vertices (linear, no hull of all pairs). The
    lowest vertex is the leftmost of those within 1e-9 of the lowest y: a footprint turned
    by a quarter turn has its bottom edge's ends a few 1e-17 apart in y, and starting from
    its right end shifted the whole sum by the edge's length."""
    start = np.zeros(2)
    edges = []
    for poly in polys:
        low = np.flatnonzero(poly[:, 1] <= poly[:, 1].min() + 1e-9)
        k = int(low[np.argmin(poly[low, 0])])
        q = np.roll(poly, -k, axis=0)
        start = start + q[0]
        edges.append(np.roll(q, -1, axis=0) - q)
    e = np.concatenate(edges)
    e = e[np.abs(e).sum(axis=1) > 1e-12]
    angle = np.mod(np.arctan2(e[:, 1], e[:, 0]), 2 * np.pi)
    angle[angle > 2 * np.pi - 1e-9] = 0.0
    pts = start + np.cumsum(e[np.argsort(angle, kind="stable")], axis=0)
    return np.roll(pts, 1, axis=0)


def minkowski_offsets(fixed: g2.Polygon, moving_local: g2.Polygon, grow: float) -> g2.Polygon:
    """Where the centre of ``moving_local`` (a footprint about its centre) may not be without
    overlapping ``fixed`` or coming within ``grow`` of it: fixed + (-moving) + a clearance
    octagon that circumscribes the disc of radius ``grow``."""
    parts = [fixed, -moving_local]
    if grow > 0:
        parts.append(grow * _OCTAGON)
    return minkowski_sum(*parts)


def fast_hull(points: np.ndarray) -> g2.Polygon:
    """Counter-clockwise convex hull (Qhull orders 2-D hull vertices counter-clockwise)."""
    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return g2.hull(points)


def is_convex(poly: g2.Polygon) -> bool:
    return abs(abs(g2.area(g2.hull(poly))) - abs(g2.area(poly))) < 1e-9


def on_surface(poly: g2.Polygon, surface: SupportSurface, convex: bool) -> bool:
    """A convex footprint lies on the surface and off its keep-outs. On a convex surface its
    corners decide; a non-convex one (an L-shaped platform) takes the densified test."""
    if not convex:
        return surface.contains_footprint(poly)
    if not g2.contains(surface.polygon, poly).all():
        return False
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    return not any((lo <= hole.max(axis=0)).all() and (hole.min(axis=0) <= hi).all()
                   and g2.convex_overlap(poly, hole) for hole in surface.holes)


def _collides(a: fcl.CollisionObject, b: fcl.CollisionObject) -> bool:
    return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


def _closer_than(a: fcl.CollisionObject, b: fcl.CollisionObject, clearance: float) -> bool:
    """Whether two objects overlap or come within ``clearance`` of each other."""
    if _collides(a, b):
        return True
    if clearance <= 0.0:
        return False
    result = fcl.DistanceResult()
    return fcl.distance(a, b, fcl.DistanceRequest(), result) < clearance


@dataclass
class Placement:
    """One object at one pose on one surface: its world footprint and FCL prism."""

    xy: np.ndarray
    z: float  # origin height
    quat: tuple[float, ...]
    surface: str | None
    polygon: g2.Polygon  # world footprint
    bottom: float
    top: float
    radius: float  # circumradius of the footprint about xy (cheap pre-tests)
    key: tuple | None = None  # identity for caches (None: a transient buffer candidate)
    _body: fcl.CollisionObject | None = field(default=None, repr=False)

    @property
    def body(self) -> fcl.CollisionObject:
        """The FCL prism, built on first use (most buffer candidates never need one)."""
        if self._body is None:
            self._body = fcl.CollisionObject(prism(self.polygon, self.bottom, self.top),
                                             fcl.Transform())
        return self._body

    @property
    def pose(self) -> tuple[float, ...]:
        return (float(self.xy[0]), float(self.xy[1]), float(self.z), *self.quat)


def placement(spec: ob.ObjectSpec, pose: Sequence[float], surface: str | None) -> Placement:
    """The object ``spec`` at pose [x, y, z, qx, qy, qz, qw] resting on ``surface``."""
    quat = tuple(float(q) for q in pose[3:7])
    local = ob.footprint(spec, quat)
    xy = np.asarray(pose[:2], dtype=float)
    bottom = float(pose[2]) - ob.bottom_offset(spec, quat)
    top = bottom + ob.height(spec, quat)
    radius = float(np.linalg.norm(local, axis=1).max())
    key = (spec.name, tuple(round(float(v), 9) for v in pose[:7]), surface)
    return Placement(xy, float(pose[2]), quat, surface, local + xy, bottom, top, radius, key)


def moved(src: Placement, xy: np.ndarray, surface: SupportSurface) -> Placement:
    """``src`` translated to ``xy`` on ``surface``, same orientation (a buffer candidate);
    built from the source's footprint, not the mesh, because candidates are many."""
    local = src.polygon - src.xy
    bottom = surface.z
    top = bottom + (src.top - src.bottom)
    xy = np.asarray(xy, dtype=float)
    return Placement(xy, bottom + (src.z - src.bottom), src.quat, surface.name, local + xy,
                     bottom, top, src.radius)


class SceneGeometry:
    """A layout's constraint boxes as FCL objects, and buffer candidates per surface.

    Built once per layout and shared by every plan in it (a dataset group plans 120 pairs in
    the same constraints).
    """

    def __init__(self, layout: SceneLayout, cfg: config.ExpertPlanner | None = None) -> None:
        self.layout = layout
        self.cfg = cfg or config.expert().planner
        self.boxes = []
        for box in layout.boxes:
            rot = Rotation.from_euler("z", box.yaw).as_matrix()
            geom = fcl.Box(*(2.0 * h for h in box.half_extents))
            self.boxes.append(fcl.CollisionObject(geom, fcl.Transform(rot, box.centre)))
        self.surfaces = {s.name: s for s in layout.surfaces}
        self.convex = {s.name: is_convex(s.polygon) for s in layout.surfaces}
        self._grids: dict[str, np.ndarray] = {}
        self.reach = config.cell().workspace.max_reach
        # Plans in one layout share placements (a dataset group reuses every image in many
        # pairs): memoised here, with what is derived from them.
        self._placements: dict[tuple, Placement] = {}
        self._graspable: dict[tuple, bool] = {}
        self.flags: dict[tuple, np.ndarray] = {}

    def placement(self, spec: ob.ObjectSpec, pose: Sequence[float], surface: str | None
                  ) -> Placement:
        """``placement(spec, pose, surface)``, memoised."""
        pl = placement(spec, pose, surface)
        return self._placements.setdefault(pl.key, pl)

    def graspable(self, spec: ob.ObjectSpec, pl: Placement) -> bool:
        """The paper's first criterion, memoised per placement."""
        if pl.key is None:
            return graspable(spec, pl, self)
        if pl.key not in self._graspable:
            self._graspable[pl.key] = graspable(spec, pl, self)
        return self._graspable[pl.key]

    def grid(self, name: str) -> np.ndarray:
        """Candidate centres on a surface: a regular grid inside its polygon, off its holes,
        and within ``buffer_max_distance`` of the base where that is set (> 0)."""
        if name not in self._grids:
            s, step = self.surfaces[name], self.cfg.buffer_grid
            lo, hi = s.polygon.min(axis=0), s.polygon.max(axis=0)
            xs = np.arange(lo[0] + step / 2, hi[0], step)
            ys = np.arange(lo[1] + step / 2, hi[1], step)
            pts = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
            keep = g2.contains(s.polygon, pts)
            if self.cfg.buffer_max_distance > 0.0:
                keep &= np.hypot(pts[:, 0], pts[:, 1]) <= self.cfg.buffer_max_distance
            for hole in s.holes:
                keep &= ~g2.contains(hole, pts)
            self._grids[name] = pts[keep]
        return self._grids[name]

    def clear_of_constraints(self, body: fcl.CollisionObject) -> bool:
        return not any(_collides(body, box) for box in self.boxes)

    def swept(self, a: Placement, b: Placement) -> tuple[g2.Polygon, fcl.CollisionObject]:
        """The swept footprint from a to b and its prism, lifted off the support."""
        hull = fast_hull(np.vstack([a.polygon, b.polygon]))
        z0 = max(a.bottom, b.bottom) + self.cfg.path_lift
        z1 = max(a.top, b.top, z0 + 1e-3)
        return hull, fcl.CollisionObject(prism(hull, z0, z1), fcl.Transform())

    def direct_path(self, a: Placement, b: Placement) -> bool:
        """A straight push from a to b: same surface, stays on it, hits no constraint."""
        if a.surface is None or a.surface != b.surface or a.surface not in self.surfaces:
            return False
        hull, body = self.swept(a, b)
        if not on_surface(hull, self.surfaces[a.surface], self.convex[a.surface]):
            return False
        return self.clear_of_constraints(body)

    def path_hits(self, a: Placement, b: Placement, others: Sequence[Placement]) -> list[int]:
        """Indices of ``others`` the swept prism from a to b touches (objects as obstacles);
        a bounding-box test in the plane spares FCL the far ones."""
        hull, body = self.swept(a, b)
        lo, hi = hull.min(axis=0), hull.max(axis=0)
        z0, z1 = max(a.bottom, b.bottom) + self.cfg.path_lift, max(a.top, b.top)
        out = []
        for k, o in enumerate(others):
            if o.top < z0 or o.bottom > z1:
                continue
            if (o.polygon.min(axis=0) > hi).any() or (o.polygon.max(axis=0) < lo).any():
                continue
            if _collides(body, o.body):
                out.append(k)
        return out

    def reachable(self, pl: Placement) -> bool:
        return float(np.linalg.norm([pl.xy[0], pl.xy[1], pl.top])) <= self.reach


def graspable(spec: ob.ObjectSpec, pl: Placement, geometry: SceneGeometry) -> bool:
    """The paper's first criterion: a top-down grasp fits the opening and is within reach."""
    return ob.is_graspable(spec, pl.quat) and geometry.reachable(pl)


def arrivals(spec: ob.ObjectSpec, start: Placement, goal: Placement, turned: bool
             ) -> list[Placement]:
    """Where an object stands once the actors have taken it to ``goal``: at the goal's x, y
    on the goal's support with its start orientation (a push keeps it), and also turned by
    each quarter turn about the vertical where ``turned`` (a pick-place sets it down so).
    The task's goal orientation is not one of them: success is a position within tau, and
    neither actor turns an object to a given yaw."""
    q0 = Rotation.from_quat(start.quat)
    z = goal.bottom + (start.z - start.bottom)
    out = []
    for k in range(4 if turned else 1):
        q = (Rotation.from_euler("z", k * np.pi / 2.0) * q0).as_quat()
        out.append(placement(spec, [goal.xy[0], goal.xy[1], z, *q], goal.surface))
    return out


def pushed_to(spec: ob.ObjectSpec, start: Placement, goal: Placement) -> Placement:
    """Where a push leaves the object at ``goal``: its start orientation (the push actor
    steers the position, never the yaw), the end of the footprint a direct path sweeps."""
    return arrivals(spec, start, goal, turned=False)[0]


def occupies(occupant: Placement, goal: Placement, clearance: float) -> bool:
    """Whether ``occupant`` stands on (or too close to) the ``goal`` placement (FCL)."""
    if np.linalg.norm(occupant.xy - goal.xy) > occupant.radius + goal.radius + clearance:
        return False
    return _closer_than(occupant.body, goal.body, clearance)


def move_cost(is_graspable: bool, direct: bool, costs: config.Costs) -> float:
    """Paper costs: a push is 1, a pick-place 3, an ungraspable object with no direct path 3
    (several pushes around the obstacle)."""
    if direct:
        return costs.push
    return costs.pick_place if is_graspable else costs.ungraspable_no_direct_path


def action_of(is_graspable: bool, direct: bool) -> str:
    """Push if the object is not graspable or a direct pushing path exists, else pick-place."""
    return PUSH if (direct or not is_graspable) else PICK_PLACE


def feasible_move(is_graspable: bool, src: Placement, dst: Placement) -> bool:
    """An ungraspable object cannot change level (the paper assumes no such task)."""
    return is_graspable or (src.surface is not None and src.surface == dst.surface)


@dataclass
class Buffer:
    """A spot for an occupant, with the costs of reaching it and leaving it, and what it
    overlaps: (object, location) pairs, a location being START, GOAL or one of the object's
    buffers (encoded by the caller). The spot is usable only while none of them is taken,
    and while used it blocks the goals among them."""

    placement: Placement
    cost_in: float
    cost_out: float
    direct_in: bool
    direct_out: bool
    overlaps: list[tuple[int, int]] = field(default_factory=list)

    @property
    def total(self) -> float:
        return self.cost_in + self.cost_out


Keyed = tuple[tuple[int, int], Placement | tuple[Placement, ...]]
# (object, location) and where it stands there; several placements (a goal as the actors may
# leave the object there, ``arrivals``) count as overlapped only where all of them are, the
# rule ``occupies`` applies to a start


def _candidates(geometry: SceneGeometry, start: Placement, names: list[str],
                others: Sequence[Keyed], avoid: frozenset[tuple[int, int]]
                ) -> Iterator[tuple[tuple[int, int], str, np.ndarray, list[tuple[int, int]]]]:
    """Grid spots where the footprint lies on the surface and misses its holes, each with
    the ``others`` it would overlap or come within the clearance of (vectorised, exact in the
    plane through Minkowski differences, for placements at an overlapping height; an entry
    of several placements only where it meets all of them). Spots overlapping fewer of
    ``avoid``, then fewer placements, come first, then the nearest; none on the start's own
    surface within ``buffer_min_distance`` of it."""
    local = start.polygon - start.xy
    height = start.top - start.bottom
    clr = geometry.cfg.buffer_clearance
    keys = [key for key, _ in others]
    weight = np.array([key in avoid for key in keys], dtype=int)
    blocks = []
    for si, name in enumerate(names):
        if name not in geometry.surfaces:
            continue
        surface, pts = geometry.surfaces[name], geometry.grid(name)
        if len(pts) == 0:
            continue
        cache = geometry.flags if start.key is not None else {}
        fits = cache.get((start.key, name))
        if fits is None:
            corners = (pts[:, None, :] + local[None]).reshape(-1, 2)
            fits = g2.contains(surface.polygon, corners).reshape(len(pts), -1).all(axis=1)
            for hole in surface.holes:
                fits &= ~g2.contains(minkowski_offsets(hole, local, 0.0), pts)
            if start.key is not None:
                cache[(start.key, name)] = fits
        pts = pts[fits]
        flags = np.zeros((len(others), len(pts)), dtype=bool)
        for k, (_, where) in enumerate(others):
            rows = []
            for o in (where if isinstance(where, tuple) else (where,)):
                row = np.zeros(len(pts), dtype=bool)
                if o.bottom < surface.z + height and o.top > surface.z:
                    ck = (start.key, name, o.key) if o.key is not None else None
                    cached = cache.get(ck) if ck else None
                    row = cached if cached is not None else g2.contains(
                        minkowski_offsets(o.polygon, local, clr), pts)
                    if ck:
                        cache[ck] = row
                rows.append(row)
            flags[k] = np.logical_and.reduce(rows)
        blocks.append((si, pts, flags))
    if not blocks:
        return
    surf = np.concatenate([np.full(len(b[1]), b[0]) for b in blocks])
    pts = np.concatenate([b[1] for b in blocks])
    flags = np.concatenate([b[2] for b in blocks], axis=1)
    n_avoid, n_over = weight @ flags, flags.sum(axis=0)
    dist = np.round(np.linalg.norm(pts - start.xy, axis=1), 9)
    nudge = geometry.cfg.buffer_min_distance
    for m in np.lexsort((pts[:, 1], pts[:, 0], surf, dist, n_over, n_avoid)):
        if dist[m] < nudge and names[surf[m]] == start.surface:
            continue  # a nudge within the actors' tolerance is no move (``buffer_min_distance``)
        over = [keys[k] for k in np.flatnonzero(flags[:, m])]
        yield (int(n_avoid[m]), int(n_over[m])), names[surf[m]], pts[m], over


def find_buffers(start: Placement, goal: Placement, others: Sequence[Keyed],
                 geometry: SceneGeometry, is_graspable: bool, costs: config.Costs,
                 avoid: frozenset[tuple[int, int]] = frozenset()) -> list[Buffer]:
    """Spots near ``start`` for moving an occupant out of the way, at most
    ``buffers_per_object``: ones that overlap nothing first, else ones that overlap as few
    other placements as possible, each with a different set of overlaps (so a crowded table
    still offers the search a spot that does not wait on the object it must make room for).

    Candidates are grid points of the start's surface (every surface if the object can be
    lifted). A spot must hold the footprint on its surface and stay within reach.
    Overlapping ``others`` (other objects' starts, goals and buffers, keyed by (object,
    location)) is allowed but recorded, so the search knows when the spot is free and whom it
    blocks. Spots covering any of ``avoid`` (the goals the occupant must make room for: a
    spot on one of them frees nothing) rank last. At most ``buffer_candidates`` spots are
    examined (paths are checked for the first few of each overlap set), and the search
    stops once a spot overlapping nothing has the least cost possible.
    """
    cfg = geometry.cfg
    names = list(geometry.surfaces) if is_graspable else [start.surface]
    best_possible = 2 * costs.push if start.surface == goal.surface else \
        costs.push + min(costs.pick_place, costs.ungraspable_no_direct_path)
    best: dict[tuple, tuple[tuple[int, int], Buffer]] = {}
    tried: dict[tuple, int] = {}
    examined = 0
    for rank, name, xy, over in _candidates(geometry, start, names, others, avoid):
        if examined >= cfg.buffer_candidates:
            break
        sig = tuple(over)
        if tried.get(sig, 0) >= _TRIES_PER_OVERLAP_SET:
            continue
        surface = geometry.surfaces[name]
        pl = moved(start, xy, surface)
        if not geometry.reachable(pl) or not feasible_move(is_graspable, pl, goal):
            continue
        if not geometry.convex[name] and not surface.contains_footprint(pl.polygon):
            continue
        examined += 1
        tried[sig] = tried.get(sig, 0) + 1
        d_in, d_out = geometry.direct_path(start, pl), geometry.direct_path(pl, goal)
        cand = Buffer(pl, move_cost(is_graspable, d_in, costs),
                      move_cost(is_graspable, d_out, costs), d_in, d_out, over)
        if sig not in best or cand.total < best[sig][1].total:
            best[sig] = (rank, cand)
        if not over and cand.total <= best_possible:
            break
    # Keep minimal overlap sets only: a spot overlapping a superset of another's (at no
    # lower cost) can never be the better choice, and dropping it leaves room for variety.
    minimal = [rb for sig, rb in best.items()
               if not any(set(other) < set(sig) and ob_.total <= rb[1].total
                          for other, (_, ob_) in best.items())]
    ranked = sorted(minimal, key=lambda nb: (nb[0], nb[1].total))
    chosen = [b for _, b in ranked[:cfg.buffers_per_object]]
    cheapest = min((b for _, b in ranked), key=lambda b: b.total, default=None)
    if cheapest is not None and cheapest.total < min(b.total for b in chosen):
        chosen[-1] = cheapest
    return chosen
