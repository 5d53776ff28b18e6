"""Task files and the task sampler.

Sampled tasks are feasible (an ungraspable object never has to change level, goals do not
overlap, everything is reachable, visible and at rest) and reproducible by seed; task JSON
round-trips; a bad task file is refused with a message naming the field; the CLIs write what
they promise.
"""

from __future__ import annotations

import copy
import functools
import json
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from rearrange_common import config
from sim_bridge import objects as ob
from sim_bridge import render_scenes, sample_tasks, scenes
from sim_bridge.camera import SimCamera
from sim_bridge.sampler import sample_task
from sim_bridge.tasks import (
    Task,
    TaskError,
    load_task,
    make_client,
    object_errors,
    set_state,
    task_success,
    unload_task,
)

ROOT = Path(__file__).resolve().parents[2]
SAMPLER = config.scenes().sampler


@functools.cache
def _task(scene: str, n: int = 6, seed: int = 21, object_set: str = "test") -> Task:
    return sample_task(scene, n, object_set, seed)


@pytest.fixture
def client():
    c = make_client()
    yield c
    p.disconnect(c)


def test_same_seed_same_json_and_round_trip(tmp_path):
    a = sample_task("shelf", 4, "test", 5)
    assert a.to_json() == sample_task("shelf", 4, "test", 5).to_json()
    assert a.to_json() != sample_task("shelf", 4, "test", 6).to_json()
    again = Task.from_json(a.to_json())
    assert again.to_json() == a.to_json()
    a.save(tmp_path / "t.json")
    assert Task.load(tmp_path / "t.json").to_json() == a.to_json()
    train = sample_task("bins", 4, "train", 5, random_scene=True)
    assert Task.from_json(train.to_json()).to_json() == train.to_json()


@pytest.mark.parametrize("scene", scenes.SCENES)
def test_sampled_tasks_are_feasible(scene, client):
    task = _task(scene)
    layout = scenes.scene_layout(task.scene, task.scene_params)
    reach = config.cell().workspace.max_reach
    names = {s.name for s in layout.surfaces}
    for o in task.objects:
        assert {o.start_surface, o.goal_surface} <= names
        if not ob.is_graspable(o.spec):
            assert o.start_surface == o.goal_surface, f"{o.id} cannot be lifted to its goal"
        for pose, surface in ((o.start, o.start_surface), (o.goal, o.goal_surface)):
            s = layout.surface(surface)
            assert s.contains_point(np.array(pose[:2]), config.scenes().common.surface_margin)
            bottom = pose[2] - ob.bottom_offset(o.spec, pose[3:])
            assert bottom == pytest.approx(s.z, abs=SAMPLER.level_tolerance)
            assert np.linalg.norm([*pose[:2], s.z + ob.height(o.spec)]) <= reach
        assert np.linalg.norm(np.subtract(o.start[:3], o.goal[:3])) >= SAMPLER.min_displacement
    camera = SimCamera()
    bodies = load_task(client, task, "goal")
    need = SAMPLER.min_visible_pixels
    for state in ("goal", "start"):
        if state == "start":
            set_state(client, task, bodies, "start")
        ids = list(bodies.values())
        for i, a in enumerate(ids):  # goals (and starts) do not overlap
            for b in ids[i + 1:]:
                assert not p.getClosestPoints(a, b, -0.001, physicsClientId=client)
        mask = camera.render(client, noise=False).mask
        for oid, body in bodies.items():
            assert (mask == body).sum() >= 0.8 * need, f"{oid} hidden in the {state} state"


def test_load_task_errors_and_success(client):
    task = _task("tabletop", 5, 3)
    bodies = load_task(client, task, "goal")
    assert set(bodies) == {o.id for o in task.objects}
    assert max(object_errors(client, task, bodies).values()) < 0.005
    assert task_success(client, task, bodies)
    set_state(client, task, bodies, "start")
    errors = object_errors(client, task, bodies)
    assert min(errors.values()) > task.tau
    assert not task_success(client, task, bodies)
    unload_task(client, bodies)
    assert p.getNumBodies(physicsClientId=client) == 0


def test_reloading_a_world_replaces_the_previous_task(client):
    class World:  # a stand-in with the one attribute load_task needs from a SimWorld
        pass

    world = World()
    world.client = client
    first = load_task(world, _task("tabletop", 5, 3), "goal")
    n_bodies = p.getNumBodies(physicsClientId=client)
    second = load_task(world, _task("tabletop", 5, 3), "start")
    assert not first and p.getNumBodies(physicsClientId=client) == n_bodies
    errors = object_errors(world, second.task, second)
    assert task_success(errors) is False and task_success({k: 0.0 for k in errors})


def test_train_objects_in_random_scenes():
    task = sample_task("shelf", 6, "train", 8, random_scene=True)
    assert task.scene_params != scenes.scene_params("shelf")
    assert all(o.spec.shape in ("box", "cylinder") for o in task.objects)
    assert task.meta["sampler"]["goal_configurations_tried"] >= 1


def _mutations():
    """(description, change to a valid task dict, the field the error must name)."""
    def obj(key, value):
        def change(d):
            d["objects"][1][key] = value
        return change

    def drop(key):
        def change(d):
            del d["objects"][0][key]
        return change

    def top(key, value):
        def change(d):
            d[key] = value
        return change

    def scene_params(d):
        d["scene"]["params"] = {"height": 0.5}

    return [
        ("short goal", obj("goal", [0.5, 0.1, 0.05, 0, 0, 0]), "task.objects[1].goal"),
        ("missing goal", drop("goal"), "task.objects[0].goal"),
        ("bad quaternion", obj("start", [0.5, 0.1, 0.05, 0, 0, 0, 2]), "task.objects[1].start"),
        ("text in pose", obj("start", [0.5, "a", 0.05, 0, 0, 0, 1]),
         "task.objects[1].start[1]"),
        ("unknown shape", obj("shape", "blob"), "task.objects[1].shape"),
        ("negative mass", obj("mass", -1.0), "task.objects[1].mass"),
        ("colour size", obj("color", [1, 0, 0]), "task.objects[1].color"),
        ("unknown key", obj("weight", 1.0), "task.objects[1].weight"),
        ("duplicate id", None, "task.objects[1].id"),
        ("unknown scene", top("scene", {"name": "kitchen"}), "task.scene.name"),
        ("scene out of range", scene_params, "task.scene.params"),
        ("version", top("version", 2), "task.version"),
        ("tau", top("tau", -0.1), "task.tau"),
        ("no objects", top("objects", []), "task.objects"),
    ]


@pytest.mark.parametrize("what,change,field", _mutations(), ids=lambda v: str(v)[:20])
def test_bad_task_file_names_the_field(what, change, field):
    good = json.loads(_task("shelf", 3, 4).to_json())
    if what == "duplicate id":
        good["objects"][1]["id"] = good["objects"][0]["id"]
    else:
        change(good)
    with pytest.raises(TaskError) as err:
        Task.from_json(json.dumps(good))
    assert str(err.value).startswith(field), str(err.value)
    with pytest.raises(TaskError, match="not valid JSON"):
        Task.from_json("{")


def test_task_files_match_the_json_schema():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((ROOT / "docs" / "task.schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for scene in scenes.SCENES:
        validator.validate(json.loads(_task(scene).to_json()))
    bad = json.loads(_task("bins").to_json())
    bad["objects"][0]["goal"] = bad["objects"][0]["goal"][:3]
    assert list(validator.iter_errors(bad))


def test_sample_tasks_cli(tmp_path, capsys):
    out = tmp_path / "tasks.json"
    argv = ["--scene", "pantry", "--objects", "3", "--count", "2", "--seed", "7",
            "--out", str(out)]
    assert sample_tasks.main(argv) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["tasks"] == 2 and summary["seconds_per_task"] > 0
    assert 0.0 <= summary["configuration_rejection_rate"] < 1.0
    tasks = [Task.from_dict(t) for t in json.loads(out.read_text())]
    assert [t.seed for t in tasks] == [7, 8]
    assert tasks[1].to_json() == sample_task("pantry", 3, "test", 8).to_json()
    folder = tmp_path / "many"
    assert sample_tasks.main([*argv[:-1], str(folder)]) == 0
    assert sorted(f.name for f in folder.iterdir()) == ["task_0000.json", "task_0001.json"]


def test_render_scenes_cli(tmp_path, capsys):
    assert render_scenes.main(["--out", str(tmp_path), "--seed", "1", "--scenes", "shelf",
                               "--objects", "3"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert Path(summary["contact_sheet"]).is_file()
    for state in ("start", "goal"):
        for kind in ("color", "depth", "mask"):
            assert (tmp_path / f"shelf_{state}_{kind}.png").stat().st_size > 1000
    assert Task.load(tmp_path / "shelf_task.json").scene == "shelf"


def test_relative_mesh_path_is_resolved_next_to_the_task(tmp_path):
    task = copy.deepcopy(_task("tabletop", 2, 9))
    data = json.loads(task.to_json())
    data["objects"][0].update(shape="urdf", path="cube.urdf", dims=[], parts=[], color=None)
    (tmp_path / "cube.urdf").write_text(
        (Path(__import__("pybullet_data").getDataPath()) / "cube.urdf").read_text())
    (tmp_path / "t.json").write_text(json.dumps(data))
    loaded = Task.load(tmp_path / "t.json")
    assert loaded.objects[0].spec.path == str(tmp_path / "cube.urdf")
