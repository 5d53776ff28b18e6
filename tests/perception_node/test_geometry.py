"""Back-projection lands on the simulator's true surfaces, and voxel grids keep metric size.

A box and a cylinder of known size stand on the table; their pixels, back-projected with the
published camera_info and the configured extrinsics, must lie on the true surfaces, and their
32^3 grids at the fixed 0.25 m scale must span their true extents.
"""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from perception_node.frames import CameraModel, PerceptionError, check_depth, check_frame
from perception_node.geometry import backproject, point_bounds, solid_grid, to_base
from rearrange_common import config
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld

BOX = (0.10, 0.06, 0.08)  # full sizes
BOX_POS = (0.45, 0.12, 0.04)
BOX_YAW = 0.0
CYL = (0.03, 0.10)  # radius, height
CYL_POS = (0.62, -0.15, 0.05)
SIDE = config.perception().geometry.object_grid_side_m
VOXEL = SIDE / 32


@pytest.fixture(scope="module")
def rendered():
    world = SimWorld(renderer="tiny")
    world.park()
    c = world.client
    box = p.createMultiBody(0, p.createCollisionShape(p.GEOM_BOX, halfExtents=np.divide(BOX, 2),
                                                      physicsClientId=c),
                            p.createVisualShape(p.GEOM_BOX, halfExtents=np.divide(BOX, 2),
                                                rgbaColor=[0.8, 0.3, 0.2, 1], physicsClientId=c),
                            BOX_POS, physicsClientId=c)
    cyl = p.createMultiBody(0, p.createCollisionShape(p.GEOM_CYLINDER, radius=CYL[0],
                                                      height=CYL[1], physicsClientId=c),
                            p.createVisualShape(p.GEOM_CYLINDER, radius=CYL[0], length=CYL[1],
                                                rgbaColor=[0.2, 0.5, 0.8, 1], physicsClientId=c),
                            CYL_POS, physicsClientId=c)
    cam = SimCamera(renderer="tiny")
    frame = cam.render(c, noise=False)
    yield cam, CameraModel.from_camera_info(cam.camera_info()), frame, box, cyl
    world.close()


def test_backprojection_matches_the_true_surfaces(rendered):
    cam, camera, frame, box, cyl = rendered
    mask = frame.mask == box
    pts = to_base(backproject(frame.depth, camera, mask)[0], camera)
    assert len(pts) > 500
    # The simulator's own back-projection agrees to the micrometre...
    v, u = np.nonzero(mask & (frame.depth > 0))
    theirs = cam.camera_to_base(cam.backproject(frame.depth, np.stack([u, v], axis=1)))
    assert np.abs(np.sort(pts, axis=0) - np.sort(theirs, axis=0)).max() < 1e-6
    # ... and every point lies on the box surface (within 2 mm).
    local = np.abs(pts - BOX_POS)
    half = np.divide(BOX, 2)
    assert np.all(local <= half + 0.002)
    on_face = np.min(np.abs(local - half), axis=1)
    assert np.percentile(on_face, 99) < 0.002
    cpts = to_base(backproject(frame.depth, camera, frame.mask == cyl)[0], camera)
    r = np.hypot(cpts[:, 0] - CYL_POS[0], cpts[:, 1] - CYL_POS[1])
    top = np.abs(cpts[:, 2] - (CYL_POS[2] + CYL[1] / 2)) < 0.002
    assert np.all(np.abs(r[~top] - CYL[0]) < 0.003) and np.all(r[top] <= CYL[0] + 0.002)


@pytest.mark.parametrize("which", ["box", "cylinder"])
def test_voxel_grid_keeps_the_metric_size(rendered, which):
    _, camera, frame, box, cyl = rendered
    body = box if which == "box" else cyl
    true = np.array(BOX) if which == "box" else np.array([2 * CYL[0], 2 * CYL[0], CYL[1]])
    centre = np.array(BOX_POS if which == "box" else CYL_POS)
    pts = to_base(backproject(frame.depth, camera, frame.mask == body)[0], camera)
    grid = solid_grid(pts, SIDE, 32, base_z=0.0)
    assert grid.occupancy.shape == (32, 32, 32) and grid.voxel == pytest.approx(VOXEL)
    # Occupied extent = true size up to quantisation: a part-voxel at each end at most.
    ext = grid.extents()
    assert np.all(ext >= true - 1e-9) and np.all(ext <= true + 2 * VOXEL + 1e-9), ext
    # A solid: the occupied volume is close to the true one, centred on the object.
    volume = grid.occupancy.sum() * VOXEL ** 3
    true_volume = np.prod(BOX) if which == "box" else np.pi * CYL[0] ** 2 * CYL[1]
    assert volume == pytest.approx(true_volume, rel=0.5)
    assert np.linalg.norm(grid.centres().mean(axis=0) - centre) < 0.01
    assert np.allclose(grid.mean_centre(), grid.centres().mean(axis=0), atol=1e-12)
    lo, hi = point_bounds(pts)
    assert np.array_equal(lo, pts.min(axis=0)) and np.array_equal(hi, pts.max(axis=0))
    # Fixed scale, not normalised: the same shape twice as large spans twice the voxels.
    bottom = np.array([*centre[:2], 0.0])
    big = solid_grid(bottom + 2.0 * (pts - bottom), SIDE, 32, base_z=0.0)
    assert np.all(np.abs(big.extents() - 2 * true) <= 2 * VOXEL + 1e-9), big.extents()


def test_frame_validation_errors():
    camera = CameraModel.from_config()
    h, w = camera.height, camera.width
    color = np.zeros((h, w, 3), np.uint8)
    depth = np.full((h, w), 1.0, np.float32)
    assert check_frame(color, depth, camera)[1].dtype == np.float32
    mm = check_depth(np.full((h, w), 1234, np.uint16), camera)
    assert mm[0, 0] == pytest.approx(1.234)
    with pytest.raises(PerceptionError, match="every pixel is invalid"):
        check_depth(np.zeros((h, w), np.float32), camera)
    with pytest.raises(PerceptionError, match="every pixel is invalid"):
        check_depth(np.full((h, w), np.nan, np.float32), camera)
    with pytest.raises(PerceptionError, match="camera_info says"):
        check_depth(np.ones((h // 2, w // 2), np.float32), camera)
    with pytest.raises(PerceptionError, match="differ in size"):
        check_frame(color, np.ones((h, w + 1), np.float32), camera)
    with pytest.raises(PerceptionError, match="uint8"):
        check_frame(color.astype(np.float32), depth, camera)
    with pytest.raises(PerceptionError, match=r"\(H, W, 3\)"):
        check_frame(color[..., 0], depth, camera)
    with pytest.raises(PerceptionError, match="K has"):
        CameraModel.from_camera_info({"width": w, "height": h, "K": [1.0, 2.0]})
