"""Segmentation of a rendered scene with known test objects, and the full observation.

The bins scene has constraints (table, two bins) and five everyday test objects; with an
empty-scene capture, the frame must give exactly five instances, each overlapping its true
mask with IoU >= 0.85, none of them a constraint, and every object must come out with its
points, grid, 12-d shape code and 10-d match feature.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from perception_node.frames import PerceptionError
from perception_node.pipeline import Perception, match
from perception_node.segmentation import Background, segment


def _ious(masks, frame, bodies):
    gt = [frame.mask == b for b in bodies]
    iou = np.array([[np.count_nonzero(m & g) / np.count_nonzero(m | g) for g in gt]
                    for m in masks])
    rows, cols = linear_sum_assignment(-iou)
    return iou, rows, cols


def test_segmentation_count_iou_and_constraints(bins_scene):
    r = bins_scene
    bg = Background.from_captures(r.empty, r.camera)
    kinds = [c.kind for c in bg.constraints]
    assert kinds.count("table") == 1 and kinds.count("bin") == 2, kinds
    seg = segment(r.frame.color, r.frame.depth, r.camera, bg)
    bodies = list(r.bodies.values())
    assert seg.count == len(bodies)
    iou, rows, cols = _ious(seg.masks(), r.frame, bodies)
    assert iou[rows, cols].min() >= 0.85, iou[rows, cols]
    scene_bodies = set(np.unique(r.frame.mask)) - set(bodies)
    for m in seg.masks():  # no instance is mostly constraint, robot or floor
        assert np.count_nonzero(m & np.isin(r.frame.mask, list(scene_bodies))) < 0.2 * m.sum()


def test_observation_has_every_ingredient(bins_scene):
    r = bins_scene
    perception = Perception(r.camera, background=r.empty)
    obs = perception.observe(r.frame.color, r.frame.depth, r.sim_camera.camera_info())
    assert len(obs.objects) == len(r.bodies)
    for o in obs.objects:
        assert o.shape_code.shape == (12,) and o.match_features.shape == (10,)
        assert o.node_feature.shape == (15,) and np.all(np.isfinite(o.node_feature))
        assert o.voxels.occupancy.shape == (32, 32, 32) and o.voxels.occupancy.any()
        assert o.points.shape[1] == 3 and o.pixel_count > 100
        # Each stands on the table (z = 0) or a bin floor (z = 0.01).
        assert min(abs(o.support_z), abs(o.support_z - 0.01)) < 0.004, o.support_z
    assert len(obs.constraints) == 3
    for c in obs.constraints:
        assert c.shape_code.shape == (12,) and len(c.points) > 50
    true = {b: np.asarray(r.world.body_pose(b)[0]) for b in r.bodies.values()}
    for o in obs.objects:  # each centroid near some true object centre (volume centroid)
        assert min(np.linalg.norm(o.centroid - t) for t in true.values()) < 0.03
    # The same frame matched to itself: the identity.
    assert [(i, j) for i, j, _ in match(obs, obs)] == [(k, k) for k in range(len(obs.objects))]
    assert obs.latency_ms > 0
    # locate (the closed-loop push's re-observation) picks the object observe + nearest
    # match feature picks, with the same points.
    for o in obs.objects:
        np.testing.assert_array_equal(
            perception.locate(r.frame.color, r.frame.depth, o.match_features,
                              r.sim_camera.camera_info()), o.points)


def test_fallback_without_empty_scene_finds_the_table(bins_scene):
    r = bins_scene
    seg = segment(r.frame.color, r.frame.depth, r.camera, None)
    assert any(c.kind == "table" for c in seg.constraints)
    assert seg.count >= 1


def test_bad_frames_are_refused(bins_scene):
    r = bins_scene
    perception = Perception(r.camera, background=r.empty)
    with pytest.raises(PerceptionError, match="every pixel is invalid"):
        perception.observe(r.frame.color, np.zeros_like(r.frame.depth))
    with pytest.raises(PerceptionError, match="camera_info says|differ in size"):
        perception.observe(r.frame.color[:240], r.frame.depth[:240])
    info = dict(r.sim_camera.camera_info(), width=320, height=240)
    with pytest.raises(PerceptionError, match="empty-scene model"):
        perception.observe(r.frame.color, r.frame.depth, info)


def _touching_world():
    """Two pairs of boxes: touching side by side at one depth (only colour tells them
    apart), and one of the same colour 15 mm behind another (only depth does)."""
    import pybullet as pb

    from sim_bridge import scenes
    from sim_bridge.camera import SimCamera
    from sim_bridge.world import SimWorld

    world = SimWorld(renderer="tiny")
    world.park()
    c = world.client
    pb.resetBasePositionAndOrientation(world.plane, (0, 0, -0.04), (0, 0, 0, 1),
                                       physicsClientId=c)
    scenes.build_scene(c, "tabletop")
    cam = SimCamera(renderer="tiny", seed=5)
    empty = [cam.render(c, noise=True).depth for _ in range(3)]
    blue = (0.20, 0.30, 0.85, 1)
    boxes = [((0.50, 0.10, 0.03), (0.03, 0.03, 0.03), (0.85, 0.25, 0.20, 1)),
             ((0.50, 0.16, 0.03), (0.03, 0.03, 0.03), (0.20, 0.60, 0.30, 1)),
             ((0.435, -0.15, 0.05), (0.03, 0.03, 0.05), blue),
             ((0.51, -0.15, 0.03), (0.03, 0.03, 0.03), blue)]
    ids = []
    for pos, h, rgba in boxes:
        ids.append(pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=h,
                                                                 physicsClientId=c),
                                      pb.createVisualShape(pb.GEOM_BOX, halfExtents=h,
                                                           rgbaColor=rgba, physicsClientId=c),
                                      pos, physicsClientId=c))
    frame = cam.render(c, noise=True)
    return world, cam, empty, frame, ids


def test_touching_objects_are_split():
    world, cam, empty, frame, ids = _touching_world()
    try:
        from perception_node.frames import CameraModel

        camera = CameraModel.from_camera_info(cam.camera_info())
        bg = Background.from_captures(empty, camera)
        seg = segment(frame.color, frame.depth, camera, bg)
        assert seg.count == 4
        iou, rows, cols = _ious(seg.masks(), frame, ids)
        # Small cubes: the seam and the rows next to the table cost a few per cent.
        assert iou[rows, cols].min() >= 0.8 and iou[rows, cols].mean() >= 0.85, iou[rows, cols]
    finally:
        world.close()


def test_background_saves_and_loads(bins_scene, tmp_path):
    r = bins_scene
    bg = Background.from_captures(r.empty, r.camera)
    bg.save(tmp_path / "empty.npz")
    again = Background.load(tmp_path / "empty.npz", r.camera)
    assert np.array_equal(again.depth, bg.depth)
    assert [c.id for c in again.constraints] == [c.id for c in bg.constraints]
    with pytest.raises(PerceptionError, match="intrinsics"):
        Background.load(tmp_path / "empty.npz", r.camera.scaled(0.5))


def test_pieces_split_by_an_occluder_merge_across_a_sliver_of_background():
    """A banana split by a soup can in front of it: the straight line between its two
    pieces crosses the can and, at the can's edge, two pixels of the background showing
    past it. The pieces are one object; a wider gap, or no occluder, keeps them apart."""
    from perception_node.instances import _depth_jumps, _occlusion_merges
    from rearrange_common import config

    cfg = config.perception().segmentation

    def split(gap: int, occluder: bool = True):
        labels = np.zeros((20, 40), dtype=np.int32)
        labels[:10, 2:10] = 1           # piece 1 touches the occluder in the top rows ...
        labels[10:, 2:12] = 1           # ... and reaches further right below, short of it
        labels[:10, 10:28] = 2 if occluder else 0
        labels[10:, 12 + gap:28] = 2 if occluder else 0
        labels[:, 28:38] = 3            # piece 3 against the occluder all along
        depth = np.where(labels == 2, 0.6, 0.7).astype(np.float32)
        chroma = np.zeros((3, 20, 40), dtype=np.float32)
        chroma[0] = np.where(labels == 2, 0.6, 0.4)
        chroma[1] = np.where(labels == 2, 0.2, 0.4)
        chroma[2] = 1.0 - chroma[0] - chroma[1]
        return _occlusion_merges(labels, depth, chroma, _depth_jumps(depth, cfg), None, cfg)

    assert split(gap=cfg.occlusion_gap_px) == [(1, 3)]
    assert split(gap=cfg.occlusion_gap_px + 3) == []
    assert split(gap=0, occluder=False) == []


def test_a_refitted_plane_is_the_same_from_nearby_ransac_answers():
    """Open3D's RANSAC differs between processes run at once; the least-squares refit lands
    on one inlier set from slightly different planes, so supports repeat."""
    from perception_node.constraints import refined_plane

    rng = np.random.default_rng(3)
    table = np.c_[rng.uniform(0.2, 0.8, 4000), rng.uniform(-0.4, 0.4, 4000),
                  rng.normal(0.0, 0.0015, 4000)]
    board = np.c_[rng.uniform(0.3, 0.5, 800), rng.uniform(0.0, 0.2, 800),
                  rng.normal(0.012, 0.0015, 800)]  # a bin floor 1.2 cm up, outside the band
    points = np.concatenate([table, board])
    answers = []
    for tilt, shift in ((0.0, 0.0), (0.002, 0.001), (-0.002, -0.0015)):
        model, inliers = refined_plane(points, [tilt, 0.0, 1.0, shift], 0.006, 10)
        assert np.isclose(np.linalg.norm(model[:3]), 1.0) and model[2] > 0.0
        answers.append(inliers)
    assert answers[0] == answers[1] == answers[2]
    assert 3900 <= len(answers[0]) <= 4000  # the table, not the floor above it
