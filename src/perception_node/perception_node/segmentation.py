"""Object instances and constraints of an RGB-D frame, with nothing learned about objects.

The paper used a learned interactive segmentation (SAG); we have none, and anything learned
on our training blocks would have to generalise to everyday objects and unseen constraints.
What generalises is geometry: the cell is captured once empty (``Background``: a per-pixel
median of a few depth frames, and the constraint elements fitted to it), and an object is
whatever stands in front of that empty scene by more than the D415's noise allows. Objects are
then told apart by depth discontinuities and chromaticity edges (shading-invariant, so one
box's lit and shaded faces stay one object), the pieces are connected components (OpenCV),
and a region-adjacency pass merges pieces that belong together: small fragments into their
depth-continuous neighbour, and larger pieces whose common border is depth-continuous and whose
colours agree. Constraints are never objects: they are part of the empty scene.

Without an empty-scene capture (``Background`` None) the frame's own large planes are taken as
constraints (Open3D RANSAC + DBSCAN) and the rest of the workspace as objects.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from perception_node.constraints import (
    Constraint,
    extract_constraints,
    supports_of,
    workspace_box,
)
from perception_node.frames import CameraModel, PerceptionError, check_depth
from perception_node.geometry import backproject, organised_cloud, subsample, to_base
from rearrange_common import config


@dataclass
class Background:
    """The empty cell seen by the camera: depth, and the constraints fitted to it."""

    depth: np.ndarray  # (H, W) float32 metres, 0 = no return
    camera: CameraModel
    constraints: list[Constraint]

    @property
    def supports(self) -> list[tuple[float, np.ndarray]]:
        return supports_of(self.constraints)

    @classmethod
    def from_captures(cls, depths: Sequence[np.ndarray], camera: CameraModel,
                      cfg: config.PerceptionConfig | None = None,
                      seed: int = 0) -> Background:
        """Combine empty-scene depth frames (each median-filtered like a live frame, then the
        per-pixel median of the valid returns) and fit the constraints to the result."""
        cfg = cfg or config.perception()
        if len(depths) == 0:
            raise PerceptionError("background: need at least one empty-scene depth frame")
        # Filtered like every frame, so that both agree at depth edges (thin walls).
        kernel = cfg.segmentation.median_kernel
        stack = np.stack([filter_depth(check_depth(d, camera), kernel) for d in depths])
        stack[stack <= 0] = np.nan
        with warnings.catch_warnings():  # pixels with no return in any frame: NaN, fine
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(stack, axis=0)
        return cls.from_depth(np.nan_to_num(med, nan=0.0).astype(np.float32), camera, cfg,
                              seed)

    @classmethod
    def from_depth(cls, depth: np.ndarray, camera: CameraModel,
                   cfg: config.PerceptionConfig | None = None, seed: int = 0) -> Background:
        """The model of an already combined (filtered) empty-scene depth image."""
        cfg = cfg or config.perception()
        cloud = organised_cloud(depth, camera).reshape(-1, 3)
        lo, hi = workspace_box()
        with np.errstate(invalid="ignore"):
            inside = np.all((cloud >= lo) & (cloud <= hi), axis=1)
        constraints = extract_constraints(cloud[inside], cfg.constraints, seed)
        return cls(depth, camera, constraints)

    def save(self, path: str | Path) -> None:
        """Keep the empty-scene depth (and the intrinsics it was taken with) in an .npz, so
        a cell captures its empty workspace once."""
        c = self.camera
        np.savez_compressed(path, depth=self.depth,
                            intrinsics=np.array([c.width, c.height, c.fx, c.fy, c.cx, c.cy]))

    @classmethod
    def load(cls, path: str | Path, camera: CameraModel | None = None,
             cfg: config.PerceptionConfig | None = None, seed: int = 0) -> Background:
        """An empty-scene model saved by ``save``; refused if taken with other intrinsics."""
        with np.load(path) as z:
            depth, intr = z["depth"], z["intrinsics"]
        camera = camera or CameraModel.from_config()
        mine = np.array([camera.width, camera.height, camera.fx, camera.fy, camera.cx,
                         camera.cy])
        if not np.allclose(intr, mine, rtol=0, atol=1e-6):
            raise PerceptionError(f"background {path}: taken with intrinsics {intr.tolist()},"
                                  f" the camera has {mine.tolist()}")
        return cls.from_depth(depth.astype(np.float32), camera, cfg, seed)


@dataclass
class Segmentation:
    """Instance labels (-1 none, 0..n-1 objects) and the constraint elements of a frame."""

    labels: np.ndarray  # (H, W) int32
    constraints: list[Constraint]
    depth: np.ndarray  # (H, W) float32 filtered depth the labels were computed on

    @property
    def count(self) -> int:
        return int(self.labels.max()) + 1 if self.labels.size else 0

    def masks(self) -> list[np.ndarray]:
        return [self.labels == k for k in range(self.count)]


def filter_depth(depth: np.ndarray, kernel: int) -> np.ndarray:
    """Median-filtered depth: D415 speckle and single dropped pixels gone, edges kept."""
    if kernel <= 1:
        return depth
    out = cv2.medianBlur(depth, kernel)
    # A dropped pixel whose window is mostly valid takes the median; keep valid ones valid.
    hole = (out <= 0) & (depth > 0)
    out[hole] = depth[hole]
    return out


def _in_workspace(depth: np.ndarray, camera: CameraModel,
                  candidates: np.ndarray | None = None) -> np.ndarray:
    """Pixels (of ``candidates``) whose base-frame point lies in the workspace box: the
    robot, the floor beyond the table and far walls are not objects."""
    lo, hi = workspace_box()
    if candidates is None:
        cloud = organised_cloud(depth, camera)
        with np.errstate(invalid="ignore"):
            return np.all((cloud >= lo) & (cloud <= hi), axis=-1)
    idx = np.flatnonzero(candidates & (depth > 0))
    pts = to_base(camera.rays().reshape(-1, 3)[idx] * depth.reshape(-1)[idx, None], camera)
    out = np.zeros(depth.shape, dtype=bool)
    out.flat[idx[np.all((pts >= lo) & (pts <= hi), axis=1)]] = True
    return out


def foreground(depth: np.ndarray, background: Background,
               cfg: config.PerceptionBackground) -> np.ndarray:
    """Pixels significantly in front of the empty scene (or where it had no return)."""
    bg = background.depth
    thr = np.maximum(cfg.min_threshold_m,
                     cfg.threshold_sigmas * cfg.depth_sigma_m_at_1m * np.square(depth))
    return (depth > 0) & ((bg <= 0) | (bg - depth > thr))


def _fallback(depth: np.ndarray, camera: CameraModel, cfg: config.PerceptionConfig,
              seed: int) -> tuple[np.ndarray, list[Constraint]]:
    """No empty scene: large planar pieces of this frame are constraints, the rest of the
    workspace is foreground."""
    seg, ccfg = cfg.segmentation, cfg.constraints
    cloud = organised_cloud(depth, camera)
    inside = _in_workspace(depth, camera)
    pts = cloud[inside]
    o3d.utility.random.seed(seed)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).voxel_down_sample(
        ccfg.voxel_m)
    planar = np.zeros(depth.shape, dtype=bool)
    constraint_pts = []
    rest = pcd
    min_voxels = max(ccfg.min_plane_points, seg.fallback_min_plane_points // 8)
    for _ in range(ccfg.max_planes):
        if len(rest.points) < min_voxels:
            break
        model, inliers = rest.segment_plane(seg.fallback_plane_distance_m, 3,
                                            ccfg.ransac_iterations)
        if len(inliers) < min_voxels:
            break
        plane_pts = np.asarray(rest.points)[inliers]
        rest = rest.select_by_index(inliers, invert=True)
        sub = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(plane_pts))
        labels = np.asarray(sub.cluster_dbscan(ccfg.cluster_eps_m, 5))
        normal = np.asarray(model[:3]) / np.linalg.norm(model[:3])
        for k in range(labels.max() + 1):
            piece = plane_pts[labels == k]
            extent = piece.max(axis=0) - piece.min(axis=0)
            if len(piece) < ccfg.min_cluster_points or extent.max() < 0.3:
                continue  # an object's face, not structure
            constraint_pts.append(piece)
            lo_b, hi_b = piece.min(axis=0) - 0.01, piece.max(axis=0) + 0.01
            dist = np.abs(cloud @ normal + model[3])
            with np.errstate(invalid="ignore"):
                planar |= (dist < seg.fallback_plane_distance_m) & np.all(
                    (cloud >= lo_b) & (cloud <= hi_b), axis=-1)
    fg = inside & ~planar & (depth > 0)
    constraints = []
    if constraint_pts:
        constraints = extract_constraints(np.concatenate(constraint_pts), ccfg, seed)
    return fg, constraints


# --- splitting foreground into instances ----------------------------------------------------

def _chromaticity(color: np.ndarray) -> np.ndarray:
    c = color.astype(np.float32)
    return c / (c.sum(axis=-1, keepdims=True) + 1.0)


def _depth_jumps(depth: np.ndarray, cfg: config.PerceptionSegmentation
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Depth discontinuities between horizontal (H, W-1) and vertical (H-1, W) neighbours.

    A step is a discontinuity when it exceeds the threshold and also differs by that much
    from the steps on both sides of it: a surface seen at a grazing angle has large but
    steady steps (not an edge), an occlusion boundary one isolated jump.
    """
    thr = cfg.depth_edge_m + cfg.depth_edge_relative * depth
    out = []
    for axis in (1, 0):
        step = np.diff(depth, axis=axis)
        t = np.minimum(thr[tuple(slice(1, None) if a == axis else slice(None)
                                 for a in (0, 1))],
                       thr[tuple(slice(None, -1) if a == axis else slice(None)
                                 for a in (0, 1))])
        big = np.abs(step) > t
        prev = np.zeros_like(step)
        nxt = np.zeros_like(step)
        if axis == 1:
            prev[:, 1:], nxt[:, :-1] = step[:, :-1], step[:, 1:]
        else:
            prev[1:, :], nxt[:-1, :] = step[:-1, :], step[1:, :]
        out.append(big & (np.abs(step - prev) > t) & (np.abs(step - nxt) > t))
    return out[0], out[1]


def _edge_mask(jumps: tuple[np.ndarray, np.ndarray], chroma: np.ndarray, bright: np.ndarray,
               fg: np.ndarray, cfg: config.PerceptionSegmentation) -> np.ndarray:
    """Foreground pixels on a depth discontinuity or a chromaticity edge (both sides)."""
    edge = np.zeros(fg.shape, dtype=bool)
    for axis, jump in zip((1, 0), jumps, strict=True):
        a = tuple(slice(1, None) if ax == axis else slice(None) for ax in (0, 1))
        b = tuple(slice(None, -1) if ax == axis else slice(None) for ax in (0, 1))
        col = (np.abs(chroma[a] - chroma[b]).sum(axis=-1) > cfg.color_edge) & bright[a] \
            & bright[b]
        e = (jump | col) & fg[a] & fg[b]
        edge[a] |= e
        edge[b] |= e
    return edge


def _grow(labels: np.ndarray, depth: np.ndarray, fg: np.ndarray, iterations: int = 12) -> None:
    """Give unlabelled foreground pixels the label of the 4-neighbour closest in depth, ring
    by ring (in place; only the unlabelled pixels are visited)."""
    h, w = labels.shape
    lab = labels.reshape(-1)
    d = depth.reshape(-1)
    todo = np.flatnonzero(fg.reshape(-1) & (lab == 0))
    for _ in range(iterations):
        if len(todo) == 0:
            return
        r, c = np.divmod(todo, w)
        best = np.full(len(todo), np.inf, dtype=np.float32)
        pick = np.zeros(len(todo), dtype=lab.dtype)
        for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            rr, cc = r + dr, c + dc
            inside = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            nb = np.clip(rr, 0, h - 1) * w + np.clip(cc, 0, w - 1)
            nl = np.where(inside, lab[nb], 0)
            diff = np.where(nl > 0, np.abs(d[nb] - d[todo]), np.inf)
            better = diff < best
            best[better] = diff[better]
            pick[better] = nl[better]
        grow = pick > 0
        if not grow.any():
            return
        lab[todo[grow]] = pick[grow]
        todo = todo[~grow]


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


class _UnionFind:
    def __init__(self, n: int) -> None:
        self.parent = np.arange(n)

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return int(i)

    def union(self, i: int, j: int) -> None:
        ri, rj = self.find(i), self.find(j)
        if ri != rj:
            self.parent[max(ri, rj)] = min(ri, rj)


def _borders(labels: np.ndarray, jumps: tuple[np.ndarray, np.ndarray], n: int,
             depth: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Label pairs (a < b) that touch: border length, its depth-continuous part (neighbour
    steps that are no discontinuity), and the mean depth of a's side minus b's (with
    ``depth``; negative: a is in front)."""
    keys, cont, diff = [], [], []
    for axis, jump in zip((1, 0), jumps, strict=True):
        a = tuple(slice(1, None) if ax == axis else slice(None) for ax in (0, 1))
        b = tuple(slice(None, -1) if ax == axis else slice(None) for ax in (0, 1))
        la, lb = labels[a], labels[b]
        sel = (la > 0) & (lb > 0) & (la != lb)
        lo = np.minimum(la[sel], lb[sel]).astype(np.int64)
        hi = np.maximum(la[sel], lb[sel]).astype(np.int64)
        keys.append(lo * (n + 1) + hi)
        cont.append(~jump[sel])
        if depth is not None:
            step = depth[a][sel] - depth[b][sel]
            diff.append(np.where(la[sel] == lo, step, -step))
    key = np.concatenate(keys)
    if len(key) == 0:
        empty = np.zeros(0)
        return np.zeros((0, 2), dtype=np.int64), empty, empty, empty
    uniq, inv = np.unique(key, return_inverse=True)
    total = np.bincount(inv).astype(np.float64)
    contin = np.bincount(inv, weights=np.concatenate(cont).astype(np.float64))
    nearer = np.bincount(inv, weights=np.concatenate(diff)) / total if depth is not None \
        else np.zeros(len(uniq))
    return np.stack([uniq // (n + 1), uniq % (n + 1)], axis=1), total, contin, nearer


def _occlusion_merges(merged: np.ndarray, depth: np.ndarray, chroma: np.ndarray,
                      jumps: tuple[np.ndarray, np.ndarray], rays: np.ndarray | None,
                      cfg: config.PerceptionSegmentation) -> list[tuple[int, int]]:
    """Pairs of same-coloured instances that are one object seen around an occluder:

    - a rim: a small piece (below ``small_piece_pixels``, at most ``rim_ratio`` of the
      other) in front of a larger one it touches (a tray's front wall over its floor);
    - split by an occluder: two pieces (touching at most at a few pixels) both behind a
      common neighbour that covers the straight line between them, together no larger than
      an object.
    """
    n = int(merged.max()) + 1
    size = np.bincount(merged.ravel(), minlength=n).astype(np.float64)
    ids = [int(i) for i in np.flatnonzero(size) if i != 0]
    if len(ids) < 2:
        return []
    mean = np.stack([np.bincount(merged.ravel(), weights=chroma[..., i].ravel(), minlength=n)
                     for i in range(3)], axis=1) / np.maximum(size, 1)[:, None]
    cand = [(a, b) for k, a in enumerate(ids) for b in ids[k + 1:]
            if np.abs(mean[a] - mean[b]).sum() <= cfg.merge_chroma]
    if not cand:
        return []
    pairs, _, _, nearer = _borders(merged, jumps, n, depth)
    border = {(int(a), int(b)): float(d) for (a, b), d in zip(pairs, nearer, strict=True)}

    def front(c: int, x: int) -> bool:
        """c is in front of x along their border."""
        if (c, x) in border:
            return border[c, x] < -cfg.depth_edge_m
        return (x, c) in border and border[x, c] > cfg.depth_edge_m

    out = []
    for a, b in cand:
        if (a, b) in border:
            small, big = (a, b) if size[a] < size[b] else (b, a)
            if size[small] <= min(cfg.rim_ratio * size[big], cfg.small_piece_pixels) \
                    and front(small, big):
                out.append((a, b))
                continue
        common = [c for c in ids if c not in (a, b) and front(c, a) and front(c, b)]
        if not common:
            continue
        pa, pb = np.argwhere(merged == a), np.argwhere(merged == b)
        pa_s = pa[:: max(1, len(pa) // 300)]
        pb_s = pb[:: max(1, len(pb) // 300)]
        dist = ((pa_s[:, None, :] - pb_s[None, :, :]) ** 2).sum(-1)
        i, j = np.unravel_index(int(np.argmin(dist)), dist.shape)
        steps = int(np.abs(pa_s[i] - pb_s[j]).max()) + 1
        line = np.rint(np.linspace(pa_s[i], pb_s[j], steps)).astype(int)
        on = merged[line[:, 0], line[:, 1]]
        if np.isin(on, [a, b, *common]).mean() < cfg.occlusion_line_share:
            continue
        if rays is not None:
            pix = np.concatenate([pa_s, pb_s])
            pts = rays[pix[:, 0], pix[:, 1]] * depth[pix[:, 0], pix[:, 1], None]
            if (pts.max(axis=0) - pts.min(axis=0)).max() > cfg.max_object_extent_m:
                continue
        out.append((a, b))
    return out


def _attach(labels: np.ndarray, depth: np.ndarray, rays: np.ndarray, uf: _UnionFind,
            size: np.ndarray, csum: np.ndarray, n: int,
            cfg: config.PerceptionSegmentation) -> None:
    """Merge each small piece - a fragment, or one below ``small_piece_pixels`` and at most
    ``rim_ratio`` of the other's size - into the same-coloured instance within
    ``attach_distance_m`` of it in 3-D."""
    roots = np.array([uf.find(i) for i in range(n)])
    rl = roots[labels]
    rsize = np.bincount(roots, weights=size, minlength=n)
    rchroma = np.stack([np.bincount(roots, weights=csum[:, i], minlength=n)
                        for i in range(3)], axis=1) / np.maximum(rsize, 1)[:, None]
    big = [r for r in np.unique(roots) if r != 0 and rsize[r] > 0]
    largest = max((rsize[r] for r in big), default=0.0)
    frags = [r for r in big if rsize[r] < cfg.fragment_pixels
             or rsize[r] < min(cfg.small_piece_pixels, cfg.rim_ratio * largest)]
    if not frags:
        return
    points = {}

    def pts(r: int) -> np.ndarray:
        if r not in points:
            idx = np.flatnonzero((rl == r).ravel() & (labels.ravel() > 0))
            if len(idx) > 1500:
                idx = idx[:: int(np.ceil(len(idx) / 1500))]
            points[r] = rays.reshape(-1, 3)[idx] * depth.reshape(-1)[idx, None]
        return points[r]

    for f in frags:
        best, best_d = None, cfg.attach_distance_m
        for r in big:
            if r == f or np.abs(rchroma[r] - rchroma[f]).sum() > cfg.merge_chroma:
                continue
            if rsize[f] >= cfg.fragment_pixels and rsize[f] > cfg.rim_ratio * rsize[r]:
                continue  # not much smaller: rather two objects side by side
            dist = float(cKDTree(pts(r)).query(pts(f), k=1)[0].min())
            if dist < best_d:
                best, best_d = r, dist
        if best is not None:
            uf.union(int(f), int(best))


def split_instances(color: np.ndarray, depth: np.ndarray, fg: np.ndarray,
                    cfg: config.PerceptionSegmentation,
                    rays: np.ndarray | None = None) -> np.ndarray:
    """Instance labels (-1 none, 0..n-1) of the foreground pixels; ``rays`` (the camera's
    (H, W, 3) pixel rays) enable merging fragments by 3-D proximity."""
    out = np.full(fg.shape, -1, dtype=np.int32)
    ys, xs = np.nonzero(fg)
    if len(ys) == 0:
        return out
    # Work in the foreground's bounding box (plus a pixel): most of the frame is empty.
    y0, y1 = max(ys.min() - 1, 0), min(ys.max() + 2, fg.shape[0])
    x0, x1 = max(xs.min() - 1, 0), min(xs.max() + 2, fg.shape[1])
    fg_c, d_c, col_c = fg[y0:y1, x0:x1], depth[y0:y1, x0:x1], color[y0:y1, x0:x1]
    chroma = _chromaticity(col_c)
    bright = col_c.max(axis=-1) >= cfg.color_min_value
    jumps = _depth_jumps(d_c, cfg)
    edge = _edge_mask(jumps, chroma, bright, fg_c, cfg)
    # Thickened, so that a one-pixel gap in a seam cannot join two objects; the pieces are
    # grown back over it and merged again where they belong together.
    edge = cv2.dilate(edge.astype(np.uint8), _CROSS).astype(bool) & fg_c
    n, labels = cv2.connectedComponents((fg_c & ~edge).astype(np.uint8), connectivity=4)
    labels = labels.astype(np.int32)
    _grow(labels, d_c, fg_c)
    if n <= 1:
        return out
    size = np.bincount(labels.ravel(), minlength=n).astype(np.float64)
    flat = labels.ravel()
    csum = np.stack([np.bincount(flat, weights=chroma[..., i].ravel(), minlength=n)
                     for i in range(3)], axis=1)
    pairs, total, contin, _ = _borders(labels, jumps, n)
    uf = _UnionFind(n)
    # 1. Fragments join the neighbour they are most depth-continuous with if their common
    #    border is mostly continuous and the colours are not far apart (shading,
    #    highlights; a speck below min_pixels joins regardless), or failing that the
    #    same-coloured one they share most border with (a surface seen edge-on). A thin
    #    sliver of another object loses its depth to the median filter, so colour must veto.
    for i in np.argsort(size):
        if i == 0 or size[i] >= cfg.fragment_pixels or size[i] == 0:
            continue
        touching = (pairs[:, 0] == i) | (pairs[:, 1] == i)
        if not touching.any():
            continue
        others = np.where(pairs[:, 0] == i, pairs[:, 1], pairs[:, 0])
        own = csum[i] / size[i]
        diff = np.abs(csum[others] / np.maximum(size[others], 1)[:, None] - own).sum(axis=1)
        speck = size[i] < cfg.min_pixels
        ok = touching & (contin >= 1) & (diff <= (np.inf if speck else cfg.fragment_chroma))
        if not speck:  # mostly continuous: a piece of the surface, not an object behind it
            ok &= contin >= cfg.merge_continuity * total
        if ok.any():
            j = int(np.argmax(np.where(ok, contin, -1.0)))
        else:
            ok = touching & (diff <= cfg.merge_chroma)
            if not ok.any():
                continue
            j = int(np.argmax(np.where(ok, total, -1.0)))
        uf.union(int(i), int(others[j]))
    # 2. Pieces with a depth-continuous common border and agreeing colour are one object.
    roots = np.array([uf.find(i) for i in range(n)])
    rsize = np.bincount(roots, weights=size, minlength=n)
    rchroma = np.stack([np.bincount(roots, weights=csum[:, i], minlength=n)
                        for i in range(3)], axis=1) / np.maximum(rsize, 1)[:, None]
    for (a, b), t, c in zip(pairs, total, contin, strict=True):
        ra, rb = uf.find(int(a)), uf.find(int(b))
        if ra == rb:
            continue
        if c / t >= cfg.merge_continuity and c >= 5 and \
                np.abs(rchroma[roots[a]] - rchroma[roots[b]]).sum() <= cfg.merge_chroma:
            uf.union(ra, rb)
    # 3. A fragment still on its own (a mug's handle behind a gap) joins the instance of its
    #    colour that it nearly touches in 3-D.
    if rays is not None:
        _attach(labels, d_c, rays[y0:y1, x0:x1], uf, size, csum, n, cfg)
    final = np.array([uf.find(i) for i in range(n)])
    merged = final[labels]
    merged[labels == 0] = 0
    # 4. Same-coloured pieces that one object shows around an occluder or its own rim.
    crop_rays = rays[y0:y1, x0:x1] if rays is not None else None
    extra = _occlusion_merges(merged, d_c, chroma, jumps, crop_rays, cfg)
    if extra:
        for a, b in extra:
            uf.union(a, b)
        final = np.array([uf.find(i) for i in range(n)])
        merged = final[merged]
    fsize = np.bincount(merged.ravel(), minlength=n)
    keep = [r for r in range(1, n) if fsize[r] >= cfg.min_pixels]
    # Deterministic order: by the piece's top-left-most pixel (raster order).
    first = {r: int(np.flatnonzero(merged.ravel() == r)[0]) for r in keep}
    remap = np.full(n, -1, dtype=np.int32)
    for new, r in enumerate(sorted(keep, key=first.get)):
        remap[r] = new
    out[y0:y1, x0:x1] = remap[merged]
    return out


def segment(color: np.ndarray, depth: np.ndarray, camera: CameraModel,
            background: Background | None = None, cfg: config.PerceptionConfig | None = None,
            seed: int = 0) -> Segmentation:
    """Instances and constraints of a checked frame (colour uint8 RGB, depth metres)."""
    cfg = cfg or config.perception()
    d = filter_depth(depth, cfg.segmentation.median_kernel)
    if background is not None:
        if background.depth.shape != d.shape:
            raise PerceptionError(f"background is {background.depth.shape[1]}x"
                                  f"{background.depth.shape[0]}, frame {d.shape[1]}x"
                                  f"{d.shape[0]}")
        fg = _in_workspace(d, camera, foreground(d, background, cfg.background))
        constraints = background.constraints
    else:
        fg, constraints = _fallback(d, camera, cfg, seed)
    fg = cv2.morphologyEx(fg.astype(np.uint8), cv2.MORPH_OPEN,
                          np.ones((3, 3), np.uint8)).astype(bool)
    labels = split_instances(color, d, fg, cfg.segmentation, camera.rays())
    return Segmentation(labels, constraints, d)


def object_points(seg: Segmentation, camera: CameraModel, k: int,
                  max_points: int | None = None) -> np.ndarray:
    """Base-frame points of instance k (subsampled to ``max_points``)."""
    pts, _ = backproject(seg.depth, camera, seg.labels == k)
    pts = to_base(pts, camera)
    return subsample(pts, max_points) if max_points else pts
