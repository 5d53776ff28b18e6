"""Object matching (paper Sec. IV-A): a Siamese embedding of masked RGB-D crops, and a
one-to-one current-goal correspondence.

Each object's crop (RGB and depth relative to its median, outside the mask zeroed, plus the
mask) is embedded into R^10 by one shared CNN, trained with a contrastive loss so that two
views of one object lie close and different objects at least a margin apart. A crop resized to
64 x 64 has lost its size, so the net also gets four numbers measured on the back-projected
points (height, long and short side of the footprint, the crop's metric side): a tuna can and
a soup can of one colour differ mainly in size; and three colour statistics of the mask.
The paper associates each goal with its nearest current object; two goals can then claim one
object, so the L2 distances are made a one-to-one assignment with the Hungarian method
(scipy.optimize.linear_sum_assignment).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
from scipy.optimize import linear_sum_assignment
from torch import nn

N_EXTRAS = 7
"""Numbers beside the image: 4 metric sizes and 3 colour statistics (see ``net_extras``)."""


@dataclass
class Crop:
    """The network input of one object: (S, S, 3) uint8 RGB, (S, S) depth in [-1, 1],
    (S, S) bool mask, and the metric extras."""

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    extras: np.ndarray  # (4,) float32


def footprint_sides(points: np.ndarray) -> tuple[float, float, float]:
    """Height and the long and short side of the minimum-area rectangle around the points'
    footprint: sizes that do not change when the object turns about z."""
    if len(points) < 3:
        return 0.0, 0.0, 0.0
    if len(points) > 1000:  # evenly strided: the extremes matter, not every point
        points = points[:: int(np.ceil(len(points) / 1000))]
    hull = cv2.convexHull(points[:, :2].astype(np.float32))
    (_, _), (w, h), _ = cv2.minAreaRect(hull)
    lo, hi = np.percentile(points[:, 2], (1, 99))
    height = float(hi - lo)
    return height, float(max(w, h)), float(min(w, h))


def make_crop(color: np.ndarray, depth: np.ndarray, mask: np.ndarray, points: np.ndarray,
              fx: float, size: int = 64, margin: float = 1.15, depth_range: float = 0.15,
              window: tuple[slice, slice] | None = None) -> Crop:
    """The square crop around the mask (``margin`` x its larger side), resized to ``size``;
    ``window`` (row, column slices holding the mask) saves searching the whole image."""
    r0, c0 = (window[0].start or 0, window[1].start or 0) if window else (0, 0)
    ys, xs = np.nonzero(mask[window] if window else mask)
    if len(ys) == 0:
        raise ValueError("make_crop: empty mask")
    ys, xs = ys + r0, xs + c0
    cy, cx = (ys.min() + ys.max()) / 2.0, (xs.min() + xs.max()) / 2.0
    side = max(ys.max() - ys.min() + 1, xs.max() - xs.min() + 1) * margin
    side = max(int(np.ceil(side)), 8)
    y0, x0 = int(round(cy - side / 2)), int(round(cx - side / 2))
    h, w = mask.shape
    pad = [(max(0, -y0), max(0, y0 + side - h)), (max(0, -x0), max(0, x0 + side - w))]
    ya, yb = max(y0, 0), min(y0 + side, h)
    xa, xb = max(x0, 0), min(x0 + side, w)
    m, c, d = mask[ya:yb, xa:xb], color[ya:yb, xa:xb], depth[ya:yb, xa:xb]
    if any(p for pair in pad for p in pair):  # the square reaches beyond the image
        m, c, d = np.pad(m, pad), np.pad(c, pad + [(0, 0)]), np.pad(d, pad)
    valid = m & (d > 0)
    med = float(np.median(d[valid])) if valid.any() else 1.0
    rel = np.where(valid, np.clip((d - med) / depth_range, -1.0, 1.0), 0.0).astype(np.float32)
    m8 = np.ascontiguousarray(m, dtype=np.uint8)
    rgb = cv2.resize(cv2.bitwise_and(c, c, mask=m8), (size, size), interpolation=cv2.INTER_AREA)
    rel = cv2.resize(rel, (size, size), interpolation=cv2.INTER_NEAREST)
    mk = cv2.resize(m8, (size, size), interpolation=cv2.INTER_NEAREST) > 0
    height, long_side, short_side = footprint_sides(points)
    metric_side = side * med / fx
    extras = np.array([height, long_side, short_side, metric_side], dtype=np.float32)
    return Crop(rgb, rel, mk, extras)


def net_extras(metric: np.ndarray, rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The numbers the net gets beside the image: the metric sizes in decimetres, and the
    mask's mean chromaticity (r, g) and brightness. Pooled convolution features blur a
    crop's colour with its shape; given directly, a dark tray and a pale plate of the same
    size cannot look alike."""
    m = mask.astype(bool)
    px = rgb[m] if m.any() else np.zeros((1, 3), np.float32)
    r, g, b = px[:, 0], px[:, 1], px[:, 2]  # per channel: axis-1 reductions of (N, 3) are slow
    total = r + g + b + 1e-3
    chroma = ((r / total).mean(), (g / total).mean())
    bright = np.maximum(np.maximum(r, g), b).mean()
    return np.concatenate([np.asarray(metric, np.float32) * 10.0,
                           np.array([chroma[0], chroma[1], bright], np.float32) * 3.0])


def crop_tensor(crops: list[Crop]) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, 5, S, S) images and (B, N_EXTRAS) extras for the network."""
    rgbs = [c.rgb.astype(np.float32) / 255.0 for c in crops]
    img = np.stack([np.concatenate([rgb, c.depth[..., None],
                                    c.mask[..., None].astype(np.float32)], axis=-1)
                    for rgb, c in zip(rgbs, crops, strict=True)])
    ext = np.stack([net_extras(c.extras, rgb, c.mask) for rgb, c in zip(rgbs, crops,
                                                                        strict=True)])
    return (torch.from_numpy(img).permute(0, 3, 1, 2).contiguous(),
            torch.from_numpy(ext.astype(np.float32)))


class MatchNet(nn.Module):
    """The Siamese branch: crop + extras -> unit vector in R^10."""

    def __init__(self, embedding: int = 10, n_extras: int = N_EXTRAS) -> None:
        """``n_extras``: how many of the ``net_extras`` numbers the head reads (4: the
        metric sizes only, as the first shipped weights)."""
        super().__init__()
        self.n_extras = n_extras
        self.features = nn.Sequential(
            nn.Conv2d(5, 32, 5, stride=2, padding=2), nn.ReLU(),  # 32
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),  # 16
            nn.Conv2d(64, 96, 3, stride=2, padding=1), nn.ReLU(),  # 8
            nn.Conv2d(96, 128, 3, stride=2, padding=1), nn.ReLU(),  # 4
            nn.AdaptiveAvgPool2d(1), nn.Flatten())
        self.head = nn.Sequential(nn.Linear(128 + n_extras, 128), nn.ReLU(),
                                  nn.Linear(128, embedding))

    def forward(self, img: torch.Tensor, extras: torch.Tensor) -> torch.Tensor:
        h = self.head(torch.cat([self.features(img), extras[:, :self.n_extras]], dim=1))
        return nn.functional.normalize(h, dim=1)

    @torch.inference_mode()
    def embed(self, crops: list[Crop]) -> np.ndarray:
        if not crops:
            return np.zeros((0, self.head[-1].out_features), dtype=np.float32)
        img, ext = crop_tensor(crops)
        return self.forward(img, ext).numpy()


def contrastive_loss(emb: torch.Tensor, ids: torch.Tensor, margin: float) -> torch.Tensor:
    """Contrastive loss over every pair of the batch: squared distance for same-object pairs,
    squared hinge (margin - distance) for different ones, each kind averaged."""
    dist = torch.cdist(emb, emb)
    same = ids[:, None] == ids[None, :]
    eye = torch.eye(len(ids), dtype=torch.bool, device=emb.device)
    pos = same & ~eye
    neg = ~same
    loss_pos = (dist[pos] ** 2).mean() if pos.any() else emb.sum() * 0
    loss_neg = (torch.clamp(margin - dist[neg], min=0) ** 2).mean() if neg.any() \
        else emb.sum() * 0
    return loss_pos + loss_neg


def correspondence(current: np.ndarray, goal: np.ndarray) -> list[tuple[int, int, float]]:
    """One-to-one (current index, goal index, L2 distance) minimising the summed distance;
    with unequal counts the extra objects stay unmatched."""
    current = np.asarray(current, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    if current.size == 0 or goal.size == 0:
        return []
    current, goal = np.atleast_2d(current), np.atleast_2d(goal)
    cost = np.linalg.norm(current[:, None, :] - goal[None, :, :], axis=-1)
    rows, cols = linear_sum_assignment(cost)
    return [(int(r), int(c), float(cost[r, c])) for r, c in zip(rows, cols, strict=True)]
