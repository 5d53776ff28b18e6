"""A RealSense D415-like RGB-D camera rendered by PyBullet's TinyRenderer.

The perception stack back-projects depth with the intrinsics it reads from ``camera_info``,
exactly as on the real cell, so the simulated image must obey those intrinsics to the pixel:
the OpenGL projection here is built from fx, fy, cx, cy, not from a field of view.

Where a renderer samples a pixel matters at the millimetre level, so each renderer has its
measured convention (``PIXEL_OFFSET``): TinyRenderer samples pixel column u at window
x = u (no half-pixel shift) and writes window row y to image row H - 1 - y; OpenGL (the EGL
plugin) samples pixel centres. Against exact ray-box intersections, back-projected depth
lands on the true surface within 0.003 mm (tiny) and 0.14 mm (egl); the other convention
would be off by up to 0.8-2 mm. GUI mode renders with tiny too.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from rearrange_common import config

OBJECT_ID_BITS = (1 << 24) - 1
"""PyBullet packs (link index + 1) above bit 24 when link segmentation is on."""

RENDERERS = {"tiny": p.ER_TINY_RENDERER, "egl": p.ER_BULLET_HARDWARE_OPENGL}
PIXEL_OFFSET = {"tiny": (0.0, 1.0), "egl": (0.5, 0.5)}
"""Window coordinates sampled for pixel (u, v): (u + du, H - v - dv), measured per renderer."""

_EGL_CLIENTS: set[int] = set()


def load_egl(client: int) -> None:
    """Load pybullet's EGL renderer plugin into ``client``: before any body is created, since
    it only draws the visual shapes registered after it. Raises if EGL is unavailable."""
    spec = importlib.util.find_spec("eglRenderer")
    plugin = p.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=client) \
        if spec and spec.origin else -1
    if plugin < 0:
        raise RuntimeError("the EGL renderer plugin could not be loaded (no libEGL?); "
                           "use render.renderer: tiny")
    _EGL_CLIENTS.add(client)


def forget_client(client: int) -> None:
    """A disconnected client's id may be reused: drop its EGL registration."""
    _EGL_CLIENTS.discard(client)


@dataclass
class Frame:
    """One aligned RGB-D image with ground-truth instance masks."""

    color: np.ndarray  # (H, W, 3) uint8 RGB
    depth: np.ndarray  # (H, W) float32 metres along the optical axis, 0 = no return
    mask: np.ndarray | None  # (H, W) int32 PyBullet body unique id, -1 = background; None
    # when not rendered
    stamp: float  # simulated seconds


class SimCamera:
    """The D415 of ``config.cell().camera``: its intrinsics, pose, renderer and noise model."""

    def __init__(
        self,
        camera_cfg: config.Camera | None = None,
        render_cfg: config.Render | None = None,
        noise_model: config.DepthNoiseModel | None = None,
        seed: int = 0,
        renderer: str | None = None,
    ) -> None:
        self.cfg = camera_cfg or config.cell().camera
        sim_cfg = None if (render_cfg and noise_model) else config.sim()
        self.render_cfg = render_cfg or sim_cfg.render
        self.noise_model = noise_model or sim_cfg.depth_noise
        self.renderer = renderer or self.render_cfg.renderer
        if self.renderer not in RENDERERS:
            raise ValueError(f"renderer {self.renderer!r} is not one of {sorted(RENDERERS)}")
        self.width, self.height = self.cfg.width, self.cfg.height
        self.K = np.array([[self.cfg.fx, 0.0, self.cfg.cx],
                           [0.0, self.cfg.fy, self.cfg.cy],
                           [0.0, 0.0, 1.0]])
        # Pose of the optical frame (z forward, x right, y down) in panda_link0.
        self.T_base_cam = np.eye(4)
        self.T_base_cam[:3, :3] = Rotation.from_quat(self.cfg.rotation_xyzw).as_matrix()
        self.T_base_cam[:3, 3] = self.cfg.translation
        self.view_matrix = self._view_matrix()
        self.projection_matrix = self._projection_matrix()
        self._rng = np.random.default_rng(seed)
        # Pixel rays on the optical axis scale: point = depth * ray.
        us, vs = np.meshgrid(np.arange(self.width), np.arange(self.height))
        self._rays = np.stack([(us - self.cfg.cx) / self.cfg.fx,
                               (vs - self.cfg.cy) / self.cfg.fy,
                               np.ones_like(us, dtype=float)], axis=-1)

    # ---- matrices -------------------------------------------------------------------------
    def _view_matrix(self) -> list[float]:
        """World-to-OpenGL-camera, column-major: GL looks down -z with y up (x, -y, -z)."""
        T_gl = self.T_base_cam.copy()
        T_gl[:3, :3] = self.T_base_cam[:3, :3] @ np.diag([1.0, -1.0, -1.0])
        return np.linalg.inv(T_gl).T.flatten().tolist()

    def _projection_matrix(self) -> list[float]:
        """OpenGL projection reproducing u = fx X/Z + cx, v = fy Y/Z + cy for the renderer."""
        w, h, c = self.width, self.height, self.cfg
        n, f = self.render_cfg.near_m, self.render_cfg.far_m
        du, dv = PIXEL_OFFSET[self.renderer]
        P = np.zeros((4, 4))
        P[0, 0] = 2.0 * c.fx / w
        P[0, 2] = 1.0 - 2.0 * (c.cx + du) / w
        P[1, 1] = 2.0 * c.fy / h
        P[1, 2] = 2.0 * (c.cy + dv) / h - 1.0  # image rows run down, window y up
        P[2, 2] = -(f + n) / (f - n)
        P[2, 3] = -2.0 * f * n / (f - n)
        P[3, 2] = -1.0
        return P.T.flatten().tolist()

    def camera_info(self) -> dict:
        """sensor_msgs/CameraInfo fields matching the matrices used for rendering."""
        c = self.cfg
        return {
            "width": c.width, "height": c.height, "frame_id": c.frame_id,
            "distortion_model": "plumb_bob", "D": [0.0] * 5,
            "K": self.K.flatten().tolist(),
            "R": np.eye(3).flatten().tolist(),
            "P": [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }

    # ---- rendering ------------------------------------------------------------------------
    def render(self, client: int, noise: bool | config.DepthNoise | None = None,
               rng: np.random.Generator | None = None, stamp: float = 0.0,
               mask: bool = True) -> Frame:
        """Render colour, metric depth and body-id masks from the current simulation state.

        ``noise``: None follows ``camera.noise.enabled`` (off by default), True / False force
        the configured model on / off, a ``DepthNoise`` replaces it (its ``enabled`` honoured).
        ``rng`` defaults to the camera's own seeded generator, so runs are reproducible.
        ``mask=False`` leaves the ground-truth mask out (``Frame.mask`` None): what a real
        camera gives, and cheaper with egl (a 640x480 frame here: 160 -> 125 ms).
        """
        # PyBullet silently swaps renderers (tiny without the plugin, the plugin for every
        # request once loaded), which would put the image half a pixel off its intrinsics.
        if (self.renderer == "egl") != (client in _EGL_CLIENTS):
            have = "an EGL renderer" if client in _EGL_CLIENTS else "no EGL renderer"
            raise RuntimeError(f"client {client} has {have} but this camera renders with "
                               f"{self.renderer!r}: give SimWorld and SimCamera the same "
                               "renderer")
        _, _, rgba, zbuf, seg = p.getCameraImage(
            self.width, self.height, self.view_matrix, self.projection_matrix,
            renderer=RENDERERS[self.renderer], shadow=0,
            lightDirection=list(self.render_cfg.light_direction), physicsClientId=client,
            **({} if mask else {"flags": p.ER_NO_SEGMENTATION_MASK}))
        color = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[..., :3]
        depth = self.linearize(np.asarray(zbuf, dtype=np.float64).reshape(self.height,
                                                                           self.width))
        ids = None
        if mask:
            raw = np.asarray(seg, dtype=np.int64).reshape(self.height, self.width)
            ids = np.where(raw >= 0, raw & OBJECT_ID_BITS, -1).astype(np.int32)
        if isinstance(noise, config.DepthNoise):
            noise_cfg, noisy = noise, noise.enabled
        else:
            noise_cfg = self.cfg.noise
            noisy = noise_cfg.enabled if noise is None else bool(noise)
        if noisy:
            depth = self.apply_noise(depth, rng or self._rng, noise_cfg)
        depth = self._clip_range(depth)
        return Frame(color=np.ascontiguousarray(color), depth=depth.astype(np.float32),
                     mask=ids, stamp=float(stamp))

    def linearize(self, zbuf: np.ndarray) -> np.ndarray:
        """OpenGL depth-buffer values in [0, 1] to metres along the optical axis (0 = none)."""
        n, f = self.render_cfg.near_m, self.render_cfg.far_m
        depth = f * n / (f - (f - n) * zbuf)
        return np.where(zbuf >= 1.0, 0.0, depth)

    def _clip_range(self, depth: np.ndarray) -> np.ndarray:
        """The D415 returns nothing outside its working range."""
        ok = (depth >= self.cfg.depth_min_m) & (depth <= self.cfg.depth_max_m)
        return np.where(ok, depth, 0.0)

    def apply_noise(self, depth: np.ndarray, rng: np.random.Generator,
                    cfg: config.DepthNoise | None = None) -> np.ndarray:
        """D415-like noise: axial Gaussian with sigma = sigma_1m * z^2, and dropout.

        Stereo depth error grows with the square of the distance, and a D415 loses pixels
        mostly at depth discontinuities (occlusion shadows, mixed pixels): a share
        ``edge_share`` of the dropped pixels is taken among edge pixels, the rest uniformly.
        Invalid (0) pixels stay invalid; the result is clipped to the working range.
        """
        cfg = cfg or self.cfg.noise
        out = np.array(depth, dtype=np.float64)
        valid = out > 0.0
        out[valid] += rng.normal(size=int(valid.sum())) * cfg.depth_sigma_m_at_1m \
            * out[valid] ** 2
        n_drop = int(round(cfg.dropout_fraction * valid.sum()))
        if n_drop:
            edges = valid & self._edge_pixels(depth)
            edge_idx = np.flatnonzero(edges)
            n_edge = min(len(edge_idx), int(round(self.noise_model.edge_share * n_drop)))
            drop = [rng.choice(edge_idx, n_edge, replace=False)] if n_edge else []
            rest = np.flatnonzero(valid & ~edges)
            n_rest = min(len(rest), n_drop - n_edge)
            if n_rest:
                drop.append(rng.choice(rest, n_rest, replace=False))
            if drop:
                out.flat[np.concatenate(drop)] = 0.0
        out[~valid] = 0.0
        return self._clip_range(out)

    def _edge_pixels(self, depth: np.ndarray) -> np.ndarray:
        """Pixels whose depth differs from a 4-neighbour's by more than the edge jump."""
        jump = self.noise_model.edge_jump_m
        d = np.asarray(depth, dtype=np.float64)
        edges = np.zeros(d.shape, dtype=bool)
        dx = np.abs(np.diff(d, axis=1)) > jump
        dy = np.abs(np.diff(d, axis=0)) > jump
        edges[:, 1:] |= dx
        edges[:, :-1] |= dx
        edges[1:, :] |= dy
        edges[:-1, :] |= dy
        return edges

    # ---- geometry -------------------------------------------------------------------------
    @staticmethod
    def depth_to_uint16_mm(depth: np.ndarray) -> np.ndarray:
        """Depth in metres to the realsense2_camera 16UC1 millimetre encoding (0 = invalid)."""
        d = np.nan_to_num(np.asarray(depth, dtype=np.float64), nan=0.0, posinf=0.0)
        mm = np.rint(np.clip(d, 0.0, None) * 1000.0)
        return np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)

    def backproject(self, depth: np.ndarray, pixels: np.ndarray | None = None) -> np.ndarray:
        """Points in the optical frame from depth and the intrinsics; NaN where depth is 0.

        ``pixels`` None: an organised (H, W, 3) cloud; else (M, 2) integer (u, v) -> (M, 3).
        """
        d = np.asarray(depth, dtype=np.float64)
        if d.shape != (self.height, self.width):
            raise ValueError(f"depth has shape {d.shape}, expected "
                             f"({self.height}, {self.width})")
        d = np.where(d > 0.0, d, np.nan)
        if pixels is None:
            return self._rays * d[..., None]
        uv = np.asarray(pixels)
        u, v = uv[:, 0].astype(int), uv[:, 1].astype(int)
        return self._rays[v, u] * d[v, u][:, None]

    def camera_to_base(self, points: np.ndarray) -> np.ndarray:
        """Optical-frame points (..., 3) to panda_link0."""
        pts = np.asarray(points, dtype=np.float64)
        return pts @ self.T_base_cam[:3, :3].T + self.T_base_cam[:3, 3]

    def base_to_camera(self, points: np.ndarray) -> np.ndarray:
        """panda_link0 points (..., 3) to the optical frame."""
        pts = np.asarray(points, dtype=np.float64)
        return (pts - self.T_base_cam[:3, 3]) @ self.T_base_cam[:3, :3]

    def project(self, points_base: np.ndarray) -> np.ndarray:
        """panda_link0 points (..., 3) to pixel coordinates (..., 2) (u right, v down)."""
        pc = self.base_to_camera(points_base)
        return np.stack([self.cfg.fx * pc[..., 0] / pc[..., 2] + self.cfg.cx,
                         self.cfg.fy * pc[..., 1] / pc[..., 2] + self.cfg.cy], axis=-1)
