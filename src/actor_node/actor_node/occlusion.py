"""Space the camera could not see because another object stands in front of it.

An object partly hidden behind a nearer one is perceived as its visible part only: in
tabletop-6 (benchmark seed 2) a soup can behind a bottle was seen as a 2.6 cm sliver 3 cm
off its axis, every grasp was centred on that sliver, a finger came down on the can's
hidden top and the arm stopped against it in four steps running. Nothing in the points says
the can goes on; the camera's rays do: a point lies in *hidden* space when another object's
observed surface is nearer to the camera along its ray than the point by more than a margin.
The target's own far side is hidden too, by itself, and the shape completion stands in for
it; only the other objects shadow here.

The rays come from the camera pose and intrinsics in ``config/cell.yaml`` (the one the
points were back-projected with), the shadows from a coarse depth image of the other
objects' points, each cell the nearest point in it (``occlusion.grow_cells`` widens each
shadow, for clouds subsampled so far that they leave gaps).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
from scipy.ndimage import minimum_filter
from scipy.spatial.transform import Rotation

from rearrange_common import config


class Shadows:
    """Where the other objects hide space from the camera (see the module doc)."""

    def __init__(self, occluders: Mapping[str, np.ndarray] | Iterable[np.ndarray],
                 settings: config.ActorOcclusion | None = None,
                 camera: config.Camera | None = None) -> None:
        """``occluders``: the other objects' points (base frame), by name where given as a
        mapping (``casters`` answers with those names)."""
        self.cfg = settings if settings is not None else config.actors().occlusion
        cam = camera if camera is not None else config.cell().camera
        self.R = Rotation.from_quat(cam.rotation_xyzw).as_matrix()  # camera -> base
        self.t = np.asarray(cam.translation, dtype=float)
        self.fx, self.fy, self.cx, self.cy = cam.fx, cam.fy, cam.cx, cam.cy
        self.cell = int(self.cfg.cell_px)
        self.shape = (int(np.ceil(cam.height / self.cell)), int(np.ceil(cam.width / self.cell)))
        named = dict(occluders) if isinstance(occluders, Mapping) else \
            {f"object {k}": o for k, o in enumerate(occluders)}
        self.names = list(named)
        grow = int(self.cfg.grow_cells)
        layers = [np.full(self.shape, np.inf)]
        for pts in named.values():
            depth = np.full(self.shape, np.inf)
            pts = np.asarray(pts, dtype=float).reshape(-1, 3)
            if len(pts):
                r, c, z = self._pixels(pts)
                ok = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
                np.minimum.at(depth, (r[ok], c[ok]), z[ok])
            layers.append(minimum_filter(depth, size=2 * grow + 1, mode="constant",
                                         cval=np.inf) if grow else depth)
        stack = np.stack(layers)
        self.owner = stack.argmin(axis=0) - 1  # -1: no occluder in the cell
        self.depth = stack.min(axis=0)

    def _pixels(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, column, depth along the optical axis) of base-frame points in the coarse
        image; points behind the camera get depth -inf and no cell."""
        p = (points - self.t) @ self.R  # base -> camera: R^T (p - t), row-wise
        z = p[:, 2]
        front = z > 1e-6
        zs = np.where(front, z, 1.0)
        u = self.fx * p[:, 0] / zs + self.cx
        v = self.fy * p[:, 1] / zs + self.cy
        c = np.where(front, np.floor(u / self.cell), -1).astype(int)
        r = np.where(front, np.floor(v / self.cell), -1).astype(int)
        return r, c, np.where(front, z, -np.inf)

    def hidden(self, points: np.ndarray) -> np.ndarray:
        """Per point (N, 3, base frame): whether another object's surface stands in front of
        it, nearer to the camera by more than ``occlusion.margin_m``."""
        return self._owners(points) >= 0

    def share_hidden(self, points: np.ndarray) -> float:
        """The share of ``points`` (a volume's samples) that ``hidden`` marks; 0 for none."""
        return float(self.hidden(points).mean()) if len(points) else 0.0

    def casters(self, points: np.ndarray) -> list[str]:
        """The names of the objects that hide any of ``points``, the most points first."""
        owners = self._owners(points)
        counts = np.bincount(owners[owners >= 0], minlength=len(self.names))
        return [self.names[k] for k in np.argsort(-counts, kind="stable") if counts[k]]

    def _owners(self, points: np.ndarray) -> np.ndarray:
        """Per point, the index of the object that hides it, or -1."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        r, c, z = self._pixels(points)
        inside = (r >= 0) & (r < self.shape[0]) & (c >= 0) & (c < self.shape[1])
        out = np.full(len(points), -1)
        k = np.flatnonzero(inside)
        behind = z[k] > self.depth[r[k], c[k]] + self.cfg.margin_m
        out[k[behind]] = self.owner[r[k[behind]], c[k[behind]]]
        return out


def box_samples(boxes, pose: np.ndarray, per_axis: tuple[int, int, int] = (3, 3, 6)
                ) -> np.ndarray:
    """(M, 3) points on a grid through each box (``Box``: pose relative to ``pose``, half
    extents) in the base frame: the volume a finger takes at a grasp."""
    out = [np.zeros((0, 3))]
    for b in boxes:
        axes = [np.linspace(-h, h, k) for h, k in zip(b.half, per_axis, strict=True)]
        local = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        T = pose @ b.pose
        out.append(local @ T[:3, :3].T + T[:3, 3])
    return np.concatenate(out)


def finger_samples(collision, width: float, pose: np.ndarray) -> np.ndarray:
    """``box_samples`` of the fingers' boxes (``RobotCollision.hand_in_grasp_frame``, the
    hand opened to ``width``) at the grasp-frame ``pose``: where a grasp's or a push start's
    fingers come down."""
    return box_samples([b for b in collision.hand_in_grasp_frame(width) if "finger" in b.name],
                       pose)
