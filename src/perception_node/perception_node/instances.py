"""Splitting the foreground of a frame into object instances (see ``segmentation``).

Objects are told apart by depth discontinuities and chromaticity edges: chromaticity
(r, g, b) / (r + g + b) does not change with shading, so one box's lit and shaded faces stay
one object while two differently coloured objects side by side are cut apart. The pieces are
connected components (OpenCV), and a region-adjacency pass merges what belongs together:

1. fragments into the neighbour they are depth-continuous with (or share colour with);
2. pieces whose common border is depth-continuous and whose colours agree;
3. a small piece into the same-coloured instance it nearly touches in 3-D (a mug's handle);
4. same-coloured pieces one object shows around an occluder, or its own rim (a tray's
   front wall in front of its floor).
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree

from rearrange_common import config


def _chromaticity(color: np.ndarray) -> np.ndarray:
    """(3, H, W) chromaticity planes: channel-first, so that the per-channel differences and
    sums below run over contiguous memory."""
    c = np.moveaxis(color, -1, 0).astype(np.float32)
    return c / (c[0] + c[1] + c[2] + 1.0)


def _brightness(color: np.ndarray) -> np.ndarray:
    """max(r, g, b) of every pixel."""
    return np.maximum(np.maximum(color[..., 0], color[..., 1]), color[..., 2])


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
        a3, b3 = (slice(None), *a), (slice(None), *b)
        diff = np.abs(chroma[a3] - chroma[b3])
        col = ((diff[0] + diff[1] + diff[2]) > cfg.color_edge) & bright[a] & bright[b]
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


def _share_on(line: np.ndarray, labels: list[int], gap: int) -> float:
    """The share of the labels along ``line`` that are among ``labels``, counting runs of
    at most ``gap`` background pixels (0) between two labelled ones as on them: the
    background shows through a few pixels between a piece and the object in front of it
    (a banana split by a soup can on the pantry board: 2 of 19 pixels)."""
    on = np.isin(line, labels)
    zero = np.flatnonzero(line == 0)
    if len(zero):
        runs = np.split(zero, np.flatnonzero(np.diff(zero) > 1) + 1)
        for run in runs:
            inside = run[0] > 0 and run[-1] < len(line) - 1
            if inside and len(run) <= gap:
                on[run] = True
    return float(on.mean())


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
    mean = np.stack([np.bincount(merged.ravel(), weights=chroma[i].ravel(), minlength=n)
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
        if _share_on(on, [a, b, *common], cfg.occlusion_gap_px) < cfg.occlusion_line_share:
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
    bright = _brightness(col_c) >= cfg.color_min_value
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
    csum = np.stack([np.bincount(flat, weights=chroma[i].ravel(), minlength=n)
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
