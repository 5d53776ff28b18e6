"""The simulated D415: its images obey the published intrinsics to the millimetre.

Perception back-projects depth with camera_info exactly as on the real cell, so a
half-pixel error in the projection would shift every object; these tests render known
boxes and compare the back-projected points with the exact box surfaces.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from rearrange_common import config
from sim_bridge.camera import Frame, SimCamera
from sim_bridge.world import SimWorld

# (half extents, position, roll-pitch-yaw): tilted and rotated so faces meet the camera at
# many angles, spread over the workspace.
BOXES = [
    ((0.10, 0.15, 0.05), (0.50, 0.05, 0.10), (0.3, 0.2, 0.5)),
    ((0.02, 0.02, 0.02), (0.30, -0.30, 0.02), (0.0, 0.0, 0.7)),
    ((0.03, 0.05, 0.08), (0.72, 0.30, 0.08), (0.0, 0.0, -0.4)),
]
MAX_ERROR_M = 0.002


def _make_scene(renderer: str = "tiny"):
    """A parked Panda, the floor and three boxes, rendered once."""
    world = SimWorld(renderer=renderer)
    world.park()
    ids = []
    for half, pos, rpy in BOXES:
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=world.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.8, 0.2, 0.2, 1],
                                  physicsClientId=world.client)
        ids.append(p.createMultiBody(0.0, col, vis, pos, p.getQuaternionFromEuler(rpy),
                                     physicsClientId=world.client))
    camera = SimCamera(renderer=renderer)
    frame = camera.render(world.client, stamp=world.sim_time)
    return world, camera, frame, ids


@pytest.fixture(scope="module")
def scene():
    """The tiny-renderer scene shared by the tests."""
    world, camera, frame, ids = _make_scene()
    yield world, camera, frame, ids
    world.close()


def _ray_box(origin, dirs, pos, quat, half) -> np.ndarray:
    """Distance along each ray to the box surface (slab method), NaN for a miss."""
    rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    o = (origin - np.asarray(pos)) @ rot
    d = dirs @ rot
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-np.asarray(half) - o) / d
        t2 = (np.asarray(half) - o) / d
    near = np.minimum(t1, t2).max(axis=1)
    far = np.maximum(t1, t2).min(axis=1)
    return np.where(near <= far, near, np.nan)


def test_frame_without_mask_has_the_same_images(scene):
    world, camera, frame, _ = scene
    bare = camera.render(world.client, noise=False, stamp=world.sim_time, mask=False)
    assert bare.mask is None
    assert np.array_equal(bare.color, frame.color) and np.array_equal(bare.depth, frame.depth)


def test_frame_shapes_dtypes_and_masks(scene):
    world, camera, frame, ids = scene
    cfg = config.cell().camera
    assert isinstance(frame, Frame)
    assert frame.color.shape == (cfg.height, cfg.width, 3) and frame.color.dtype == np.uint8
    assert frame.depth.shape == (cfg.height, cfg.width) and frame.depth.dtype == np.float32
    assert frame.mask.shape == (cfg.height, cfg.width) and frame.mask.dtype == np.int32
    assert frame.stamp == pytest.approx(world.sim_time)
    present = set(np.unique(frame.mask).tolist())
    assert set(ids) | {world.plane} <= present
    assert present <= set(ids) | {world.plane, world.robot, -1}
    for body, (_, pos, _) in zip(ids, BOXES, strict=True):
        u, v = np.rint(camera.project(np.array(pos))).astype(int)
        assert frame.mask[v, u] == body, "each box's mask covers its projected centre"
    valid = frame.depth > 0
    assert np.all(frame.depth[valid] >= cfg.depth_min_m)
    assert np.all(frame.depth[valid] <= cfg.depth_max_m)


def _backprojection_error(scene) -> float:
    """Max distance (m) between back-projected box pixels and the exact box surfaces."""
    _, camera, frame, ids = scene
    origin = camera.T_base_cam[:3, 3]
    worst = 0.0
    for body, (half, _, _) in zip(ids, BOXES, strict=True):
        pix = np.argwhere(frame.mask == body)[:, ::-1]  # (u, v), edge pixels included
        assert len(pix) > 100
        pts = camera.camera_to_base(camera.backproject(frame.depth, pix))
        dirs = camera.camera_to_base(np.c_[(pix[:, 0] - camera.cfg.cx) / camera.cfg.fx,
                                           (pix[:, 1] - camera.cfg.cy) / camera.cfg.fy,
                                           np.ones(len(pix))]) - origin
        pos, quat = p.getBasePositionAndOrientation(body, physicsClientId=scene[0].client)
        dist = _ray_box(origin, dirs, pos, quat, half)
        assert np.all(np.isfinite(dist)), "every masked pixel's ray hits its box"
        err = np.linalg.norm(origin + dirs * dist[:, None] - pts, axis=1)
        worst = max(worst, float(err.max()))
    return worst


def test_backprojection_lands_on_the_true_surface(scene):
    worst = _backprojection_error(scene)
    assert worst < MAX_ERROR_M, f"back-projection error {worst * 1000:.3f} mm"


def test_egl_renderer_is_calibrated_too_or_refused_clearly():
    """The faster EGL path obeys the same intrinsics; without libEGL it fails loudly, never
    by silently rendering half a pixel off with the fallback renderer."""
    try:
        egl = _make_scene("egl")
    except RuntimeError as err:
        assert "EGL renderer plugin could not be loaded" in str(err)
        return
    try:
        assert set(egl[3]) <= set(np.unique(egl[2].mask).tolist())
        worst = _backprojection_error(egl)
        assert worst < MAX_ERROR_M, f"EGL back-projection error {worst * 1000:.3f} mm"
        with SimWorld() as plain, pytest.raises(RuntimeError, match="no EGL renderer"):
            egl[1].render(plain.client)
        with pytest.raises(RuntimeError, match="has an EGL renderer"):
            SimCamera(renderer="tiny").render(egl[0].client)
    finally:
        egl[0].close()


def test_floor_pixels_back_project_to_the_table_plane(scene):
    world, camera, frame, _ = scene
    pix = np.argwhere((frame.mask == world.plane) & (frame.depth > 0))[:, ::-1][::50]
    pts = camera.camera_to_base(camera.backproject(frame.depth, pix))
    assert np.abs(pts[:, 2] - config.cell().workspace.table_height).max() < MAX_ERROR_M


def test_camera_info_matches_config_and_matrices():
    cfg = config.cell().camera
    cam = SimCamera()
    info = cam.camera_info()
    assert (info["width"], info["height"]) == (cfg.width, cfg.height)
    assert info["K"] == [cfg.fx, 0.0, cfg.cx, 0.0, cfg.fy, cfg.cy, 0.0, 0.0, 1.0]
    assert info["P"] == [cfg.fx, 0.0, cfg.cx, 0.0, 0.0, cfg.fy, cfg.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    assert info["D"] == [0.0] * 5 and info["distortion_model"] == "plumb_bob"
    assert info["R"] == [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    assert info["frame_id"] == cfg.frame_id
    # The camera's pose is the configured one, and the projection reproduces K.
    np.testing.assert_allclose(cam.T_base_cam[:3, 3], cfg.translation)
    P = np.array(cam.projection_matrix).reshape(4, 4).T
    assert P[0, 0] * cfg.width / 2 == pytest.approx(cfg.fx)
    assert P[1, 1] * cfg.height / 2 == pytest.approx(cfg.fy)


def test_project_and_backproject_round_trip():
    cam = SimCamera()
    rng = np.random.default_rng(1)
    pix = np.c_[rng.integers(0, cam.width, 50), rng.integers(0, cam.height, 50)]
    depth = np.zeros((cam.height, cam.width), np.float32)
    depth[pix[:, 1], pix[:, 0]] = rng.uniform(0.5, 2.0, 50)
    pts = cam.camera_to_base(cam.backproject(depth, pix))
    np.testing.assert_allclose(cam.project(pts), pix, atol=1e-6)
    cloud = cam.backproject(depth)
    assert cloud.shape == (cam.height, cam.width, 3)
    assert np.isnan(cloud[depth == 0]).all() and np.isfinite(cloud[depth > 0]).all()


def test_depth_to_uint16_mm():
    d = np.array([[0.0, 0.5004, 1.2346], [np.nan, 70.0, -1.0]])
    mm = SimCamera.depth_to_uint16_mm(d)
    assert mm.dtype == np.uint16
    assert mm.tolist() == [[0, 500, 1235], [0, 65535, 0]]


def test_noise_off_by_default_and_changes_depth_when_on(scene):
    world, camera, frame, _ = scene
    cfg = config.cell().camera
    assert not cfg.noise.enabled
    again = camera.render(world.client)
    np.testing.assert_array_equal(again.depth, frame.depth)
    noisy = camera.render(world.client, noise=True, rng=np.random.default_rng(0))
    valid = frame.depth > 0
    dropped = valid & (noisy.depth == 0)
    assert dropped.sum() == pytest.approx(cfg.noise.dropout_fraction * valid.sum(), rel=0.05,
                                          abs=100)
    kept = valid & (noisy.depth > 0)
    rel = (noisy.depth[kept] - frame.depth[kept]) / frame.depth[kept] ** 2
    assert np.std(rel) == pytest.approx(cfg.noise.depth_sigma_m_at_1m, rel=0.1)
    # Dropout prefers depth edges: far above their share of the image.
    edges = camera._edge_pixels(frame.depth) & valid
    assert dropped[edges].mean() > 5 * dropped[valid & ~edges].mean()
    # Same generator seed, same noise: reproducible.
    twice = camera.render(world.client, noise=True, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(twice.depth, noisy.depth)
