"""Where to move an object aside: a free spot in the perceived scene.

The learned coordinators choose an object and send it to its goal. When goals form a cycle
(each taken by the next object), no such move is possible; the episode loop then moves an
occupant aside, as the paper's Model baseline does ("push the occupying object to an arbitrary
free space"). The spot keeps a clearance from every other object and every goal, measured
between the perceived outlines seen from above (between centroids where an observation has
no points); on a table too crowded for that, the most clearance there is. It stays inside
the workspace and within the pusher's reach, and keeps the object's height and its level:
where the constraints' points are given, none of them under the spot stands above or drops
below the support the object stands on now (no spot inside a bin, past a shelf edge); a
spot it is pushed to has a straight path that sweeps over no other object.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from matplotlib.path import Path
from scipy.spatial import cKDTree

from coordinator_node.footprint import boundary_points, swept_outline
from coordinator_node.push_paths import objects_on_path, pusher_room_blocked, return_blocked
from coordinator_node.support_levels import flat_spot, on_level, support_level
from rearrange_common import config


def _ring_spots(me: np.ndarray, others: Sequence[np.ndarray],
                settings: config.CoordinatorFreeSpace, x_range: Sequence[float],
                y_range: Sequence[float], reach: float
                ) -> list[tuple[float, float, np.ndarray]]:
    """(radius, gap, spot) of every ring spot inside the x/y ranges and ``reach``: gap is
    its distance to the nearest point of ``others``; each spot keeps ``me``'s height."""
    me = np.asarray(me, dtype=float)
    pts = np.asarray(others, dtype=float).reshape(-1, 3)[:, :2]
    angles = np.linspace(0.0, 2.0 * np.pi, settings.directions, endpoint=False)
    ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    out = []
    for radius in sorted(settings.radii_m):
        spots = me[:2] + radius * ring
        ok = (spots[:, 0] >= x_range[0]) & (spots[:, 0] <= x_range[1]) \
            & (spots[:, 1] >= y_range[0]) & (spots[:, 1] <= y_range[1]) \
            & (np.hypot(spots[:, 0], spots[:, 1]) <= reach)
        gap = (np.linalg.norm(spots[:, None, :] - pts[None], axis=2).min(axis=1)
               if len(pts) else np.full(len(spots), np.inf))
        out += [(radius, float(gap[k]), np.array([spots[k, 0], spots[k, 1], me[2]]))
                for k in np.flatnonzero(ok)]
    return out


def free_spots(me: np.ndarray, others: Sequence[np.ndarray],
               settings: config.CoordinatorFreeSpace, x_range: Sequence[float],
               y_range: Sequence[float], reach: float, width: float = 0.0
               ) -> list[np.ndarray]:
    """Every spot around ``me`` (x, y, z) on the rings of ``settings`` that keeps
    ``clearance(settings, width)`` from every point of ``others`` (the other objects and all
    goals; ``width``: the mover's least footprint width, 0 if unknown), inside
    the x/y ranges and within ``reach`` of the base, nearest ring first and, within a ring,
    the most clearance first; each keeps ``me``'s height. Centroids only: the actor, which
    sees the footprints, may still find one taken, and the next is the fallback."""
    keep = clearance(settings, width)
    spots = _ring_spots(me, others, settings, x_range, y_range, reach)
    return [s for _, gap, s in sorted(spots, key=lambda r: (r[0], -r[1])) if gap >= keep]


def roomiest_spots(me: np.ndarray, others: Sequence[np.ndarray],
                   settings: config.CoordinatorFreeSpace, x_range: Sequence[float],
                   y_range: Sequence[float], reach: float) -> list[np.ndarray]:
    """Where no spot keeps the clearance (a crowded table: seven objects and their seven
    goals leave no point 12 cm from all fourteen centroids), the ring spots that keep at
    least ``fallback_clearance_m``, the most clearance first: the actor checks the
    footprints and refuses one that is taken, which moves nothing."""
    spots = _ring_spots(me, others, settings, x_range, y_range, reach)
    return [s for _, gap, s in sorted(spots, key=lambda r: -r[1])
            if gap >= settings.fallback_clearance_m]


BOUNDARY_STEP = 0.01
"""Outlines are compared by points this far apart along their boundaries, so two whose
points come closer than this may cross (a bowl set aside across a corridor's edge measured
2 mm from it): ``outline_gaps`` at most this counts as overlapping."""


def outline_gaps(outline: np.ndarray, centre: np.ndarray, spots: np.ndarray,
                 others: Sequence[np.ndarray]) -> np.ndarray:
    """(n spots, n others): the least distance from ``outline`` (K, 2, the mover's, about
    ``centre``) moved to each spot to each of the ``others`` outlines; 0 where one has a
    corner inside the other, at most ``BOUNDARY_STEP`` where the boundaries may cross, inf
    for an other with fewer than three points."""
    spots = np.asarray(spots, dtype=float).reshape(-1, 2)
    out = np.full((len(spots), len(others)), np.inf)
    if len(outline) < 3:
        return out
    local = np.asarray(outline, dtype=float) - np.asarray(centre, dtype=float)[:2]
    moved = (spots[:, None, :] + boundary_points(local, BOUNDARY_STEP)[None]).reshape(-1, 2)
    mine_path = Path(local)
    for j, o in enumerate(others):
        o = np.asarray(o, dtype=float)
        if len(o) < 3:
            continue
        dist, _ = cKDTree(boundary_points(o, BOUNDARY_STEP)).query(moved)
        gaps = dist.reshape(len(spots), -1).min(axis=1)
        inside = Path(o).contains_points(spots + local[0])  # my corner in it
        inside |= mine_path.contains_points(o[0] - spots)  # its corner in me
        gaps[inside] = 0.0
        out[:, j] = gaps
    return out


def _grid_spots(me: np.ndarray, outline: np.ndarray, settings: config.CoordinatorFreeSpace,
                x_range: Sequence[float], y_range: Sequence[float], reach: float,
                anywhere: bool = False) -> list[tuple[int, np.ndarray]]:
    """(ring, spot) of every point of a ``grid_step_m`` grid about ``me`` where it and the
    mover's whole ``outline`` (about ``me``) lie in the x/y ranges, within ``reach`` and
    between the nearest and the farthest ring (``radii_m``)
    from ``me``, ring = the index of the first ring at least as far: every spot in that annulus,
    not only the rings' (on a crowded table, with the corridors of waiting pushes kept
    clear, the 61 ring spots of a flat box left none and every object waited). Not further:
    objects set aside across the table (the whole workspace, tried) were brought back from
    there less often (tabletop-7: a soup can 69 cm off its goal). ``anywhere``: the whole
    workspace, rings past the farthest one ring step apart (an object carried aside needs no
    path; in bins task 0 the table's only strip within 30 cm of a bowl was a flat box's
    corridor). Each keeps ``me``'s height."""
    step = settings.grid_step_m
    out = max(settings.radii_m) if not anywhere else float(np.hypot(
        np.ptp(x_range), np.ptp(y_range)))
    k = np.arange(-np.ceil(out / step), np.ceil(out / step) + 1) * step  # centred on me
    xy = me[:2] + np.stack(np.meshgrid(k, k, indexing="ij"), axis=-1).reshape(-1, 2)
    local = np.asarray(outline, dtype=float)[:, :2] - me[:2]
    lo, hi = np.minimum(local.min(axis=0), 0.0), np.maximum(local.max(axis=0), 0.0)
    xy = xy[(xy[:, 0] + lo[0] >= x_range[0]) & (xy[:, 0] + hi[0] <= x_range[1])
            & (xy[:, 1] + lo[1] >= y_range[0]) & (xy[:, 1] + hi[1] <= y_range[1])]
    far = np.linalg.norm(xy - me[:2], axis=1)
    keep = (np.hypot(xy[:, 0], xy[:, 1]) <= reach) & (far >= min(settings.radii_m) - 1e-9) \
        & (far <= out + 1e-9)
    radii = np.sort(settings.radii_m)
    rings = np.searchsorted(radii, far[keep] - 1e-9)
    beyond = far[keep] > radii[-1] + 1e-9
    rings[beyond] = len(radii) + np.ceil((far[keep][beyond] - radii[-1])
                                         / _ring_step(settings)).astype(int) - 1
    return [(int(r), np.array([x, y, me[2]])) for r, (x, y) in zip(rings, xy[keep], strict=True)]


def footprint_spots(me: np.ndarray, outline: np.ndarray, objects: Sequence[np.ndarray],
                    goals: Sequence[np.ndarray], settings: config.CoordinatorFreeSpace,
                    x_range: Sequence[float], y_range: Sequence[float], reach: float,
                    forbidden: Sequence[np.ndarray] = (), cover_forbidden: bool = True,
                    anywhere: bool = False) -> list[np.ndarray]:
    """The spots of the workspace grid (``_grid_spots``; the mover's whole outline inside
    the ranges) where the mover's ``outline`` keeps ``footprint_clearance_m`` from every
    other object's and every goal's outline (as perceived), nearest ring first and the most
    room first within one; after them (a crowded table, or clear spots the caller rules
    out: off the level, no straight path), the spots that keep ``footprint_fallback_m``
    from the other objects, covering the fewest goals first, then the most room from them
    (before, these came only where no spot was clear, and a swap in the bins scene had one
    clear spot, off the level, and waited out its steps): the actor refuses a spot
    on another object, but a goal covered for a while only waits, where no spot at all
    leaves every object refused (seven objects and seven goals on a table left none clear
    of both). Footprints, not centroids: a flat cracker box and a tray set aside by their
    centroids' distance still covered two goals, and small objects fit gaps that a
    centroid clearance for the largest rules out. ``forbidden``: outlines kept clear as the
    goals are, which the crowded spots cover only after every other (the corridor of a push
    waiting for this object: a bowl set aside on it blocked the flat box it had made way
    for; but ruled out, the corridors of long pushes across a crowded table left no spot at
    all, and six objects in a cycle waited out their steps: a push the spot then blocks is
    refused naming it, and the loop moves it out of the way). ``cover_forbidden`` False:
    never those. ``anywhere``: see ``_grid_spots``."""
    clear, crowded = footprint_spot_sets(me, outline, objects, goals, settings, x_range,
                                         y_range, reach, forbidden, cover_forbidden, anywhere)
    return clear + crowded


def footprint_spot_sets(me: np.ndarray, outline: np.ndarray, objects: Sequence[np.ndarray],
                        goals: Sequence[np.ndarray], settings: config.CoordinatorFreeSpace,
                        x_range: Sequence[float], y_range: Sequence[float], reach: float,
                        forbidden: Sequence[np.ndarray] = (), cover_forbidden: bool = True,
                        anywhere: bool = False, push_only: Sequence[bool] = ()
                        ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """``footprint_spots`` as (the clear spots, the crowded ones), each in its order.
    ``push_only``: per goal, whether its object can only be pushed; crowded spots covering
    fewer of those goals come first, before the count of goals covered (a push-only object
    waiting on its goal has no turn or lift to fit beside the object there: bins, tabletop-6
    and tabletop-7 episodes ended with a flat box whose goal a bowl, a banana or a tray had
    been set aside on)."""
    ring = _grid_spots(me, outline, settings, x_range, y_range, reach, anywhere)
    if not ring:
        return [], []
    xy = np.array([s[:2] for _, s in ring])
    no, ng = len(objects), len(goals)
    gaps = outline_gaps(outline, me, xy, [*objects, *goals, *forbidden])
    to_obj = gaps[:, :no].min(axis=1) if no else np.full(len(xy), np.inf)
    to_goal = gaps[:, no:].min(axis=1) if ng + len(forbidden) else np.full(len(xy), np.inf)
    covered = (gaps[:, no:] <= BOUNDARY_STEP).sum(axis=1)
    hard = np.zeros(ng, dtype=bool)
    hard[:len(push_only)] = np.asarray(push_only, dtype=bool)[:ng]
    covered_hard = (gaps[:, no:no + ng][:, hard] <= BOUNDARY_STEP).sum(axis=1)
    on_corridor = (gaps[:, no + ng:] <= BOUNDARY_STEP).any(axis=1)
    clr, least = settings.footprint_clearance_m, settings.footprint_fallback_m
    ok = (to_obj >= clr) & (to_goal >= clr)
    clear = [(ring[k][0], -min(to_obj[k], to_goal[k]), k) for k in np.flatnonzero(ok)]
    crowded = [(on_corridor[k], covered_hard[k], covered[k], -to_goal[k], -to_obj[k], k)
               for k in np.flatnonzero(~ok)
               if to_obj[k] >= least and (cover_forbidden or not on_corridor[k])]
    return [ring[k][1] for *_, k in sorted(clear)], [ring[k][1] for *_, k in sorted(crowded)]


def clearance(settings: config.CoordinatorFreeSpace, width: float) -> float:
    """Centroid distance a spot keeps from the others: ``clearance_m`` for an object up to
    ``typical_width_m`` across, and what it is wider by on top (a flat cracker box set aside
    12 cm from two goals' centroids still covered them)."""
    return settings.clearance_m + max(0.0, float(width) - settings.typical_width_m)


def aside_candidates(scene, goal, index: int, keep_clear: Sequence[np.ndarray] = (),
                     any_level: bool = False, cover_corridors: bool = True
                     ) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The candidate spots of ``aside_spots`` before its choice among them: (clear,
    crowded), ``footprint_spot_sets`` with the cell's settings (``free_spots``, else
    ``roomiest_spots``, on centroids where the observation has no outlines). The costly
    part (the outline gaps over the grid); a caller asking for several choices in one
    scene computes it once. Pushed spots stay within the push's radius
    (``push.max_distance_from_base``); carried ones (``any_level``) reach as far as a goal
    may be (``workspace.max_reach``), where the pick-place brings the object back from:
    within the push's radius, six objects and their six goals left a banana in a
    three-object cycle no clear spot, and it was carried onto a flat box's goal
    (tabletop-6), with the table beyond 0.65 m free."""
    ws = config.cell().workspace
    settings = config.coordinator().free_space
    me = scene.objects[index]
    radius = ws.max_reach if any_level else config.actors().push.max_distance_from_base
    reach = radius - settings.reach_margin_m
    objects = [o.outline for k, o in enumerate(scene.objects) if k != index]
    goals = [g.outline for g in goal.objects]
    corridors = [c for c in keep_clear if len(c) >= 3]
    if me.outline is not None and all(o is not None for o in objects + goals):
        from coordinator_node.corridors import push_only_width  # it imports this module

        wide = push_only_width()
        return footprint_spot_sets(me.z, me.outline, objects, goals, settings, ws.x, ws.y,
                                   reach, corridors, cover_corridors, anywhere=any_level,
                                   push_only=[g.width > wide for g in goal.objects])
    others = [o.z for k, o in enumerate(scene.objects) if k != index] + \
        [g.z for g in goal.objects]  # centroids only (an observation without points)
    clear = free_spots(me.z, others, settings, ws.x, ws.y, reach, me.width)
    return clear, [] if clear else roomiest_spots(me.z, others, settings, ws.x, ws.y, reach)


def aside_spots(scene, goal, index: int, keep_clear: Sequence[np.ndarray] = (),
                any_level: bool = False, cover_corridors: bool = True,
                refused: Sequence[np.ndarray] = (), which: str = "all",
                keep_free: Sequence[np.ndarray] = (),
                candidates: tuple[list[np.ndarray], list[np.ndarray]] | None = None,
                home=None, returns: str = "any") -> list[np.ndarray]:
    """``footprint_spots`` for object ``index`` of a perceived scene, with the cell's
    settings (``free_spots``, else ``roomiest_spots``, on centroids where the observation has
    no outlines): at most ``free_space.tries`` of them, a spot a ring apart from the one
    before where there is one (a spot next to a taken one is likely taken too).
    ``keep_clear``: more outlines to keep clear as goals are kept clear, covered only after
    every other spot, or with ``cover_corridors`` False never (the corridors of the pushes
    that wait for this object to move: ``footprint_spots``' ``forbidden``). ``any_level``:
    the object is carried (a
    pick-place), so a spot may stand on another level (the table in front of a shelf), as
    long as it is one level (``flat_spot``), and anywhere in the workspace; its height then
    follows that level. ``refused``: spots the actor refused for this object in the scene
    as it stands; the spots offered keep a ring step from them too (the grid step, where
    that leaves none), so a step that follows a step in which every action was refused
    offers new ones instead of the same. ``which``: "clear" or "crowded" (covering a goal
    or a corridor) spots only, "all" both, the clear first. Carried
    spots with no wall or edge within ``open_room_m`` of the object come first: the hand
    needs room to take it from there again (a bowl carried into a bin could be neither
    picked out of it nor pushed over its wall). ``keep_free``: outlines that spots overlap
    only after every other spot, the goals of the objects that wait for this one (a flat
    box was pushed aside onto the goal of the bowl that waited for it, back and forth for
    eight steps; ruled out, they left a shelf's six-object cycle no spot at all).
    ``candidates``: ``aside_candidates`` for these arguments, where the caller has them.
    ``home``: the object's own goal (a SceneObject) where it can come back only by a push
    (too wide to grasp): within each of those orders, spots from which that push back
    (``return_blocked``) crosses no other goal come first (bins: a flat box pushed aside to
    make way for a bowl stopped 2.5 cm from the bowl's goal, and once the bowl was there the
    pusher had no room behind the box for the last four steps). ``returns`` (with ``home``):
    "free" only those spots, "blocked" only the others, "any" both."""
    settings = config.coordinator().free_space
    me = scene.objects[index]
    objects = [o.outline for k, o in enumerate(scene.objects) if k != index]
    clear, crowded = candidates if candidates is not None else aside_candidates(
        scene, goal, index, keep_clear, any_level, cover_corridors)
    spots = {"all": clear + crowded, "clear": clear, "crowded": crowded}[which]
    if spots and me.outline is not None and len(me.outline) >= 3:  # stable: the order within
        waiting = [np.asarray(o, dtype=float) for o in keep_free
                   if o is not None and len(o) >= 3]
        others = [g.outline for g in goal.objects if g is not home]
        rank = list(zip(on_outlines(me, spots, waiting),
                        [home is not None and return_blocked(me, sp, home.z, others,
                                                             settings.push_room_m)
                         for sp in spots], strict=True))
        if home is not None and returns != "any":
            keep = [k for k, (_, blocked) in enumerate(rank) if blocked == (returns == "blocked")]
            spots, rank = [spots[k] for k in keep], [rank[k] for k in keep]
        spots = [spots[k] for k in sorted(range(len(spots)), key=lambda k: rank[k])]
    level = support_level(me, scene.constraint_points, settings)
    base = me.top_outline if me.top_outline is not None and len(me.top_outline) >= 3 \
        else me.outline
    away = [np.asarray(r, dtype=float) for r in refused]
    found = _spread(spots, me, base, level, scene.constraint_points, objects, any_level,
                    settings, away, _ring_step(settings))
    if not found and away:  # beside a refused spot rather than none (a crowded shelf table)
        found = _spread(spots, me, base, level, scene.constraint_points, objects, any_level,
                        settings, away, settings.grid_step_m)
    return found


def _spread(spots, me, base, level, points, objects, any_level: bool,
            settings: config.CoordinatorFreeSpace, away: list[np.ndarray], apart: float
            ) -> list[np.ndarray]:
    """``aside_spots``' choice among the candidate ``spots``: at most ``tries``, each a ring
    step from the ones chosen before it and ``apart`` from the refused ones (``away``), on
    the object's level, pushed: on a path over no other object. Carried: on one level,
    first those from which a straight push back to where the object stands stays on its
    level (no wall or step between: it can come back without a grasp; a bowl carried into
    a bin had one grasp candidate there, out of reach, and the wall kept its push for six
    steps), and within each, open ground first. Pushed: those with room behind the object
    for the pusher (``pusher_room_blocked``, ``push_room_m``) first."""
    step = _ring_step(settings)
    chosen: list[np.ndarray] = []
    kind: list[tuple[bool, bool]] = []  # carried: (no push back, a wall or edge close)
    room = replace(settings, level_margin_m=settings.open_room_m)
    for spot in spots:  # spread out: each next spot at least one ring step from the chosen
        if not all(np.linalg.norm(spot[:2] - c[:2]) >= step for c in chosen) or \
                not all(np.linalg.norm(spot[:2] - a[:2]) >= apart - 1e-9 for a in away):
            continue
        there = base + (spot[:2] - me.z[:2]) if level is not None else None
        rank = (False, False)
        if there is not None and any_level:
            spot_level = flat_spot(there, points, settings)
            if spot_level is None:
                continue
            spot = np.array([spot[0], spot[1], spot[2] + spot_level - level])
            back = swept_outline(there, me.z[:2] - spot[:2])  # a push back to where it is
            rank = (not on_level(back, level, points, settings),
                    not on_level(there, spot_level, points, room))
        elif there is not None and not on_level(there, level, points, settings):
            continue
        elif not any_level:
            if objects_on_path(me, spot, objects):
                continue
            rank = (pusher_room_blocked(me, spot, objects, settings.push_room_m), False)
        chosen.append(spot)
        kind.append(rank)
        if kind.count((False, False)) == settings.tries:  # none after these comes first
            break
    order = sorted(range(len(chosen)), key=lambda k: kind[k])  # stable: nearest first
    return [chosen[k] for k in order][:settings.tries]


def _covers(me, spots: Sequence[np.ndarray], outlines: Sequence[np.ndarray]) -> np.ndarray:
    """(n spots, n outlines): whether ``me``'s outline at each spot overlaps each outline."""
    if not outlines or not len(spots):
        return np.zeros((len(spots), len(outlines)), dtype=bool)
    gaps = outline_gaps(me.outline, me.z, np.array([sp[:2] for sp in spots]), outlines)
    return gaps <= BOUNDARY_STEP


def on_outlines(me, spots: Sequence[np.ndarray], outlines: Sequence[np.ndarray]) -> list[bool]:
    """Whether ``me``'s outline at each spot overlaps one of ``outlines`` (none: all False)."""
    return [bool(c) for c in _covers(me, spots, outlines).any(axis=1)]


def _ring_step(settings: config.CoordinatorFreeSpace) -> float:
    radii = sorted(settings.radii_m)
    return float(min(np.diff(radii))) if len(radii) > 1 else float(radii[0])

