"""Scenes and objects of the simulated cell are physically sensible and seen by the camera.

Every scene builds, every level is visible from the D415 (no board hides another), bins are
shallow enough for the hand, both object sets come to rest (< 1 mm over 1 s once settled),
graspability follows the gripper, and mesh/URDF objects load by path.
"""

from __future__ import annotations

import functools
import shutil

import numpy as np
import open3d as o3d
import pybullet as p
import pytest
import yaml

from rearrange_common import config
from rearrange_common.schema import ConfigError
from sim_bridge import geometry2d as g2
from sim_bridge import objects as ob
from sim_bridge import scenes
from sim_bridge.camera import SimCamera
from sim_bridge.sampler import sample_task
from sim_bridge.tasks import load_task, make_client, settle

STEPS_PER_SECOND = round(1.0 / config.sim().physics.time_step)
MM = 1e-3


@functools.cache
def _task(scene: str, object_set: str, seed: int):
    return sample_task(scene, 6, object_set, seed, random_scene=object_set != "test")


@pytest.fixture
def client():
    c = make_client()
    yield c
    p.disconnect(c)


def _max_drift(client: int, bodies: list[int], seconds: float = 1.0) -> float:
    before = [p.getBasePositionAndOrientation(b, physicsClientId=client)[0] for b in bodies]
    for _ in range(round(seconds * STEPS_PER_SECOND)):
        p.stepSimulation(physicsClientId=client)
    after = [p.getBasePositionAndOrientation(b, physicsClientId=client)[0] for b in bodies]
    return float(max(np.linalg.norm(np.subtract(a, b)) for a, b in zip(after, before,
                                                                      strict=True)))


# --- geometry -----------------------------------------------------------------------------

def test_inset_l_shape_and_clip():
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], dtype=float)
    inner = g2.inset(ell, 0.1)
    assert g2.area(inner) == pytest.approx(g2.area(ell) - 0.1 * 8 + 0.1 * 0.1 * 4, abs=1e-9)
    assert g2.contains(inner, np.array([[0.5, 1.5], [1.5, 0.5]])).all()
    assert not g2.contains(inner, np.array([[1.5, 1.5], [0.05, 0.5]])).any()
    clipped = g2.clip_convex(ell, g2.rect(0.5, 3, -1, 3))
    assert g2.area(clipped) == pytest.approx(g2.area(ell) - 1.0)


def test_min_width_is_the_narrow_side_at_any_yaw():
    for yaw in np.linspace(0, np.pi, 7):
        box = g2.oriented_rect(0.3, -0.2, 0.08, 0.02, yaw)
        assert g2.min_width(box)[0] == pytest.approx(0.04)
    assert g2.convex_overlap(g2.rect(0, 1, 0, 1), g2.rect(0.9, 2, 0.9, 2))
    assert not g2.convex_overlap(g2.rect(0, 1, 0, 1), g2.oriented_rect(2, 2, 0.5, 0.5, 0.7))


# --- scenes -------------------------------------------------------------------------------

@pytest.mark.parametrize("name", scenes.SCENES)
def test_scene_layout_is_reachable_and_shallow(name):
    layout = scenes.scene_layout(name)
    ws = config.cell().workspace
    assert {b.kind for b in layout.boxes} <= set(scenes.KINDS)
    assert layout.boxes[0].kind == "table" and layout.boxes[0].top == ws.table_height
    for s in layout.surfaces:
        assert g2.area(s.polygon) > 0.01, s.name  # room for at least a 10 cm square
        assert np.linalg.norm(s.polygon, axis=1).max() <= ws.max_reach + 1e-6
        assert (s.polygon[:, 0] >= ws.x[0] - 1e-9).all() and (s.polygon[:, 0] <= ws.x[1]).all()
        assert (np.abs(s.polygon[:, 1]) <= ws.y[1] + 1e-9).all()
    for b in layout.boxes:
        if b.kind == "bin_wall":
            assert b.top <= 0.12, "bins must stay shallow enough for the hand"
    if name != "tabletop":
        assert len({round(s.z, 3) for s in layout.surfaces}) >= 2, "a scene needs levels"


@pytest.mark.parametrize("name", scenes.SCENES)
def test_every_level_is_visible_to_the_camera(name, client):
    """A grid of points over each support surface lies inside the image and most of them are
    seen at their true depth: no board covers a level (a bin wall may shade a strip behind
    it, as on the real cell; the sampler rejects objects that end up hidden)."""
    instance = scenes.build_scene(client, name)
    camera = SimCamera()
    frame = camera.render(client, noise=False)
    to_cam = np.linalg.inv(camera.T_base_cam)
    for s in instance.surfaces:
        lo, hi = s.polygon.min(axis=0), s.polygon.max(axis=0)
        grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 7), np.linspace(lo[1], hi[1], 7)),
                        axis=-1).reshape(-1, 2)
        free = [xy for xy in grid if s.contains_point(xy)
                and not any(g2.contains(h, xy[None])[0] for h in s.holes)]
        seen = 0
        for xy in free:
            x, y, z = to_cam[:3, :3] @ (xy[0], xy[1], s.z) + to_cam[:3, 3]
            u, v = camera.K[0, 0] * x / z + camera.K[0, 2], camera.K[1, 1] * y / z + \
                camera.K[1, 2]
            assert 0 <= u < camera.width and 0 <= v < camera.height, (name, s.name, xy)
            seen += abs(frame.depth[int(v), int(u)] - z) < 0.005
        assert len(free) >= 4 and seen >= 0.75 * len(free), (s.name, seen, len(free))


@pytest.mark.parametrize("name", scenes.TRAIN_SCENES)
def test_random_variants_are_valid_and_seeded(name):
    a = scenes.scene_params(name, np.random.default_rng(3))
    assert a == scenes.scene_params(name, np.random.default_rng(3))
    variants = [scenes.scene_params(name, np.random.default_rng(s)) for s in range(6)]
    if name != "tabletop":
        assert len({str(v) for v in variants}) == 6
    for v in variants:
        scenes.scene_layout(name, v)  # in range, buildable


def test_two_step_shelf_variants_put_a_level_above_a_raised_level():
    """Training layouts include a board on a board (a move between two raised levels, as in
    the held-out pantry); the fixed instance keeps one board."""
    fixed = scenes.scene_layout("shelf")
    assert [s.name for s in fixed.surfaces] == ["table", "shelf"]
    variants = [scenes.scene_params("shelf", np.random.default_rng(s)) for s in range(20)]
    two = [v for v in variants if v["steps"] == 2]
    assert 0 < len(two) < len(variants)
    cfg = config.scenes().shelf
    for v in two:
        layout = scenes.scene_layout("shelf", v)
        lower, upper = layout.surface("shelf"), layout.surface("shelf_upper")
        assert upper.z == pytest.approx(lower.z + v["upper_rise"], abs=1e-3)
        assert v["depth"] >= v["upper_depth"] + cfg.upper_min_strip - 1e-9
        assert lower.holes, "the upper board's footprint is no place on the lower one"
    with pytest.raises(ValueError, match="steps"):
        scenes.scene_layout("shelf", {"steps": 3})


def test_bad_scene_parameters_are_refused():
    with pytest.raises(ValueError, match="height"):
        scenes.scene_layout("shelf", {"height": 0.5})
    with pytest.raises(ValueError, match="unknown parameter 'hieght'"):
        scenes.scene_layout("shelf", {"hieght": 0.1})
    with pytest.raises(ValueError, match="not one of"):
        scenes.scene_params("kitchen")


# --- objects ------------------------------------------------------------------------------

def test_test_set_graspability():
    specs = {s.name: s for s in ob.test_objects()}
    assert len(specs) >= 10
    expected = {"soup_can": True, "bottle": True, "mustard_bottle": True, "cracker_box": True,
                "sugar_box": True, "mug": True, "banana": True, "tuna_can": False,
                "cracker_box_flat": False, "bowl": False, "plate": False, "tray": False}
    assert {n: ob.is_graspable(s) for n, s in specs.items()} == expected
    gripper = config.cell().gripper
    flat = specs["cracker_box_flat"]
    assert min(ob.horizontal_extents(flat)) > gripper.max_width  # lying flat: push only


def test_train_set_has_push_only_objects():
    specs = ob.train_objects(np.random.default_rng(0), 200)
    wide = [s for s in specs if ob.min_grasp_width(s) > config.cell().gripper.max_width]
    assert 0.15 < len(wide) / len(specs) < 0.45
    assert {s.shape for s in specs} == {"box", "cylinder"}
    assert not any(ob.is_graspable(s) for s in wide)


def test_coordinator_training_objects_reach_the_graspability_boundary_and_everyday_sizes():
    """The coordinator learns graspability from these: both sides of the opening-less-margin
    limit and of the minimum height must be seen close up, and the test set's sizes
    (a standing cracker box: 21 cm tall) must lie inside what it was shown."""
    specs = ob.choose_objects("train_full", 400, np.random.default_rng(0))
    gripper, grasp = config.cell().gripper, config.objects().grasp
    limit = gripper.usable_width - gripper.grasp_margin
    widths = np.array([ob.min_grasp_width(s) for s in specs])
    heights = np.array([ob.height(s) for s in specs])
    for near_limit in (widths[widths <= limit], widths[widths > limit]):
        assert np.abs(near_limit - limit).min() < 0.003  # within 3 mm
    assert heights.min() < grasp.min_height < heights.max()
    test = ob.test_objects()
    assert heights.max() >= 0.9 * max(ob.height(s) for s in test)
    assert widths.max() >= 0.9 * max(ob.min_grasp_width(s) for s in test)
    graspable = np.mean([ob.is_graspable(s) for s in specs[:200]])
    assert 0.4 < graspable < 0.8
    old = ob.choose_objects("train", 200, np.random.default_rng(0))
    perception = config.objects().train  # the perception and GSP data keep their sizes
    tallest = max(perception.box_height.high, perception.cylinder_height.high)
    assert max(ob.height(s) for s in old) <= tallest + 1e-9


def test_all_test_objects_rest_on_the_table(client):
    scenes.build_scene(client, "tabletop")
    bodies = []
    for i, spec in enumerate(ob.test_objects()):  # a grid wide enough for the plate
        x, y = 0.30 + 0.24 * (i // 4), -0.33 + 0.22 * (i % 4)
        bodies.append(ob.spawn_object(client, spec, (x, y, ob.bottom_offset(spec) + 0.002)))
    assert settle(client, bodies)
    assert _max_drift(client, bodies) < MM
    for body in bodies:  # upright: the compounds' centroid frames rest as built
        quat = p.getBasePositionAndOrientation(body, physicsClientId=client)[1]
        assert p.getMatrixFromQuaternion(quat)[8] > np.cos(np.radians(1.0))


@pytest.mark.parametrize("scene,object_set", [*((s, "test") for s in scenes.SCENES),
                                              *((s, "train") for s in scenes.TRAIN_SCENES),
                                              *((s, "train_full") for s in scenes.TRAIN_SCENES),
                                              *((s, "train_mixed") for s in scenes.TRAIN_SCENES)])
def test_sampled_scene_settles(scene, object_set, client):
    """A loaded task's objects are at rest: less than 1 mm of motion over 1 s."""
    task = _task(scene, object_set, 11)
    bodies = load_task(client, task, "goal")
    assert _max_drift(client, list(bodies.values())) < MM


def _write_boxes_obj(path, boxes) -> None:
    """An OBJ made of closed boxes (lo, hi corners): a simple way to write a concave mesh."""
    lines, base = [], 0
    quads = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]
    for lo, hi in boxes:
        for x in (lo[0], hi[0]):
            for y in (lo[1], hi[1]):
                for z in (lo[2], hi[2]):
                    lines.append(f"v {x} {y} {z}")
        for a, b, c, d in quads:
            lines.append(f"f {a + base} {b + base} {c + base}")
            lines.append(f"f {a + base} {c + base} {d + base}")
        base += 8
    path.write_text("\n".join(lines) + "\n")


def test_mesh_and_urdf_load_by_path(client, tmp_path):
    """A concave OBJ is decomposed (cached next to it) and rests; a URDF loads by name."""
    mesh = tmp_path / "trough.obj"  # a U-shaped trough 12 x 6 x 4 cm
    _write_boxes_obj(mesh, [((-0.06, -0.03, 0.0), (0.06, -0.015, 0.04)),
                            ((-0.06, -0.015, 0.0), (-0.045, 0.03, 0.04)),
                            ((0.045, -0.015, 0.0), (0.06, 0.03, 0.04))])
    scenes.build_scene(client, "tabletop")
    spec = ob.ObjectSpec("trough", "mesh", color=(0.2, 0.6, 0.3, 1.0), mass=0.1,
                         path=str(mesh))
    body = ob.spawn_object(client, spec, (0.5, 0.0, ob.bottom_offset(spec) + 0.002))
    assert list(tmp_path.glob("trough.vhacd-*.obj")), "decomposition cached next to the file"
    cube_spec = ob.ObjectSpec("cube", "urdf", path="cube_small.urdf", mass=0.05)
    cube = ob.spawn_object(client, cube_spec, (0.4, 0.2, ob.bottom_offset(cube_spec) + 0.002))
    assert settle(client, [body, cube])
    assert _max_drift(client, [body, cube]) < MM
    assert ob.min_grasp_width(spec) == pytest.approx(0.06, abs=1e-6)
    # The decomposition keeps the trough open: a small ball dropped in sinks below the rim.
    ball = p.createMultiBody(0.01, p.createCollisionShape(p.GEOM_SPHERE, radius=0.01,
                                                          physicsClientId=client),
                             basePosition=(0.5, 0.0075, 0.08), physicsClientId=client)
    settle(client, [ball])
    rim = p.getAABB(body, physicsClientId=client)[1][2]
    assert p.getBasePositionAndOrientation(ball, physicsClientId=client)[0][2] < rim
    stl = tmp_path / "trough.stl"  # the same trough as STL (vhacd reads OBJ: converted)
    tri = o3d.io.read_triangle_mesh(str(mesh))
    tri.compute_triangle_normals()
    o3d.io.write_triangle_mesh(str(stl), tri)
    stl_spec = ob.ObjectSpec("trough_stl", "mesh", color=(0.6, 0.2, 0.3, 1.0), mass=0.1,
                             path=str(stl))
    other = ob.spawn_object(client, stl_spec, (0.6, -0.2, ob.bottom_offset(stl_spec) + 0.002))
    assert settle(client, [other]) and _max_drift(client, [other]) < MM


def test_bad_scenes_config_names_the_key(tmp_path):
    folder = tmp_path / "config"
    shutil.copytree(config.config_dir(), folder)
    data = yaml.safe_load((folder / "scenes.yaml").read_text())
    data["shelf"]["height"]["default"] = 0.5
    (folder / "scenes.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r"scenes\.yaml: shelf\.height: need low <= default"):
        config.load_file(folder / "scenes.yaml")


def test_bad_object_specs_name_the_field():
    with pytest.raises(ValueError, match="dims"):
        ob.ObjectSpec("b", "box", dims=(0.1, 0.1), color=(1, 0, 0, 1), mass=0.1)
    with pytest.raises(ValueError, match="shape"):
        ob.ObjectSpec("b", "blob", color=(1, 0, 0, 1), mass=0.1)
    with pytest.raises(ValueError, match="parts"):
        ob.ObjectSpec("b", "compound", color=(1, 0, 0, 1), mass=0.1)
