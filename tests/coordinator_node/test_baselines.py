"""The non-learned baselines decide as the paper describes them, on small synthetic scenes.

No simulator, camera or actor: ground truth is a ``FakeTruth`` (a task and the poses of its
objects), perception a Scene whose locations sit a few millimetres off the true positions
(and in another order, as perception's ids are per frame), and Plan's masks are points on
the boxes' surfaces. Each test checks one decision (or a short run of them), not an episode.
"""

import dataclasses
import json
from dataclasses import dataclass

import numpy as np
import pytest

from coordinator_node import baselines as bl
from coordinator_node import plan_baseline
from coordinator_node.episode import ActResult, Scene, SceneObject, run_episode
from sim_bridge import expert_actions as ea
from sim_bridge.expert import plan_task
from sim_bridge.objects import ObjectSpec
from sim_bridge.scenes import scene_layout, scene_params
from sim_bridge.tasks import Task, TaskObject

SIDE = 0.05
OFFSET = np.array([0.003, -0.002, 0.001])  # perceived location - true position
IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _box(name: str, dims=(SIDE, SIDE, SIDE)) -> ObjectSpec:
    return ObjectSpec(name, "box", dims=dims, color=(0.8, 0.2, 0.2, 1.0), mass=0.2)


def _pose(x: float, y: float, h: float = SIDE) -> tuple[float, ...]:
    return (x, y, h / 2, *IDENTITY)


def _task(objects: list[tuple[str, tuple, tuple]]) -> Task:
    objs = [TaskObject(oid, _box(oid), start, goal, "table", "table")
            for oid, start, goal in objects]
    return Task("tabletop", scene_params("tabletop"), objs, 0.03)


@dataclass
class FakeTruth:
    the_task: Task
    the_poses: dict

    def task(self) -> Task:
        return self.the_task

    def poses(self) -> dict:
        return self.the_poses


def _perceived(task: Task, order: list[int]) -> tuple[Scene, Scene, np.ndarray]:
    """Current and goal Scenes of a task as perception would give them: current objects in
    ``order`` (per-frame ids), goal objects in task order; and the true correspondence."""
    code, match = np.zeros(12), np.eye(10)
    current = [SceneObject(f"object_{n}", code, np.add(task.objects[k].start[:3], OFFSET),
                           match[k]) for n, k in enumerate(order)]
    goal = [SceneObject(f"goal_{k}", code, np.add(o.goal[:3], OFFSET), match[k])
            for k, o in enumerate(task.objects)]
    return Scene(current), Scene(goal), np.array(order)


def _start_poses(task: Task) -> dict:
    return {o.id: o.start for o in task.objects}


# A's goal is where B stands; B's goal is free: B must move first.
BLOCKED = [("a", _pose(0.45, -0.20), _pose(0.60, 0.10)),
           ("b", _pose(0.60, 0.10), _pose(0.40, 0.20))]
# A and B swap places: one of them must go to free space first.
SWAP = [("a", _pose(0.45, -0.15), _pose(0.60, 0.15)),
        ("b", _pose(0.60, 0.15), _pose(0.45, -0.15))]
ORDER = [1, 0]  # perception lists b first


def test_model_clears_an_occupied_goal_before_using_it():
    task = _task(BLOCKED)
    scene, goal, corr = _perceived(task, ORDER)
    movable = np.ones(2, dtype=bool)
    layout = scene_layout("tabletop", task.scene_params)
    geometry = ea.SceneGeometry(layout)
    a_goal = geometry.placement(task.objects[0].spec, task.objects[0].goal, "table")
    notes = []
    for seed in range(8):
        policy = bl.ModelPolicy(FakeTruth(task, _start_poses(task)), seed)
        index, push, _, _ = policy.choose(scene, goal, corr, movable)
        target = policy.target_for(scene, goal, corr, index)
        assert scene.objects[index].id == "object_0", "only b may move: a's goal is taken"
        assert push, "a direct push exists on the open table"
        notes.append(policy.history[-1]["note"])
        if "free space" in notes[-1]:  # b pushed off a's goal, to a spot clear of a and it
            spot = target - OFFSET
            moved = ea.moved(geometry.placement(task.objects[1].spec, task.objects[1].start,
                                                "table"), spot[:2], layout.surfaces[0])
            assert not ea.occupies(moved, a_goal, geometry.cfg.block_clearance)
            assert np.linalg.norm(spot[:2] - np.array(task.objects[0].start[:2])) > SIDE
        else:
            np.testing.assert_allclose(target, goal.objects[1].z)
    assert any("free space" in n for n in notes) and any("to its goal" in n for n in notes)


def test_model_moves_only_objects_the_loop_offers():
    """With b (on a's goal) withheld by the loop, Model must not insist on b: it takes a, the
    only object offered, to its goal (the actor may refuse; the loop then spends the step)."""
    task = _task(BLOCKED)
    scene, goal, corr = _perceived(task, ORDER)  # scene index 0 is b, 1 is a
    for seed in range(8):
        policy = bl.ModelPolicy(FakeTruth(task, _start_poses(task)), seed)
        index, _, _, _ = policy.choose(scene, goal, corr, np.array([False, True]))
        assert index == 1 and "not offered" in policy.history[-1]["note"]
        np.testing.assert_allclose(policy.target_for(scene, goal, corr, index), goal.objects[0].z)


def test_model_is_seeded():
    task = _task(BLOCKED)
    scene, goal, corr = _perceived(task, ORDER)

    def run(seed: int) -> list:
        policy = bl.ModelPolicy(FakeTruth(task, _start_poses(task)), seed)
        for _ in range(4):
            policy.choose(scene, goal, corr, np.ones(2, dtype=bool))
        return [h["target"] for h in policy.history]

    assert run(3) == run(3)


def _baseline_plan(task):
    """The plan the expert baseline makes: its planner settings (objects as path obstacles)."""
    return plan_task(task, ea.SceneGeometry(scene_layout(task.scene, task.scene_params),
                                            bl.planner_cfg()))


def test_baselines_plan_what_the_actors_accept():
    from rearrange_common import config

    cfg = bl.planner_cfg()
    assert cfg.path_obstacles == "constraints_and_objects"
    reach = config.actors().push.max_distance_from_base
    assert cfg.buffer_max_distance == reach
    assert cfg.buffer_min_distance == config.task().success.tau_m  # no nudge the actor calls done
    geometry = ea.SceneGeometry(scene_layout("tabletop", scene_params("tabletop")), cfg)
    spots = geometry.grid(next(iter(geometry.surfaces)))
    assert len(spots) and np.hypot(spots[:, 0], spots[:, 1]).max() <= reach


def test_expert_takes_the_plans_first_move():
    task = _task(BLOCKED)
    scene, goal, corr = _perceived(task, ORDER)
    policy = bl.ExpertPolicy(FakeTruth(task, _start_poses(task)))
    index, push, _, _ = policy.choose(scene, goal, corr, np.ones(2, dtype=bool))
    plan = _baseline_plan(task)
    first = plan.steps[0]
    assert first["object"] == "b" and first["to"] == "goal"
    assert scene.objects[index].id == "object_0" and push == (first["action"] == "push")
    np.testing.assert_allclose(policy.target_for(scene, goal, corr, index), goal.objects[1].z)


def test_expert_buffer_target_is_carried_into_the_perceived_frame():
    task = _task(SWAP)
    scene, goal, corr = _perceived(task, ORDER)
    policy = bl.ExpertPolicy(FakeTruth(task, _start_poses(task)))
    index, _, _, _ = policy.choose(scene, goal, corr, np.ones(2, dtype=bool))
    first = _baseline_plan(task).steps[0]
    assert first["to"].startswith("buffer")
    k = [o.id for o in task.objects].index(first["object"])
    assert scene.objects[index].id == f"object_{ORDER.index(k)}"
    expected = np.add(first["target"], OFFSET)
    np.testing.assert_allclose(policy.target_for(scene, goal, corr, index), expected,
                               atol=1e-6)


def test_expert_passes_over_a_withheld_object_to_the_next_plan_step():
    task = _task(BLOCKED)
    scene, goal, corr = _perceived(task, ORDER)
    policy = bl.ExpertPolicy(FakeTruth(task, _start_poses(task)))
    movable = np.array([False, True])  # the loop withholds b (its last action failed)
    index, _, _, _ = policy.choose(scene, goal, corr, movable)
    assert scene.objects[index].id == "object_1"  # a: the plan's second move


def test_expert_reads_the_true_state_each_step():
    task = _task(BLOCKED)
    poses = _start_poses(task)
    poses["b"] = task.objects[1].goal  # b already moved to its goal: a's goal is free now
    scene, goal, corr = _perceived(task, ORDER)
    moved = [SceneObject(o.id, o.code, np.add(poses[task.objects[k].id][:3], OFFSET),
                         o.match) for o, k in zip(scene.objects, ORDER, strict=True)]
    policy = bl.ExpertPolicy(FakeTruth(task, poses))
    index, push, _, _ = policy.choose(Scene(moved), goal, corr, np.array([False, True]))
    assert moved[index].id == "object_1" and push


def test_surface_at_picks_the_bin_floor_not_the_table_around_it():
    layout = scene_layout("bins", scene_params("bins"))
    inside = layout.surface("bin_0").polygon.mean(axis=0)
    floor = layout.surface("bin_0").z
    assert bl.surface_at(layout, inside, floor, 0.01) == "bin_0"
    assert bl.surface_at(layout, (0.3, 0.0), 0.0, 0.01) == "table"
    assert bl.surface_at(layout, (0.3, 0.0), 0.05, 0.01) is None


def test_current_task_starts_from_the_true_poses():
    task = _task(BLOCKED)
    poses = {"a": _pose(0.5, 0.0), "b": _pose(2.0, 0.0)}  # b fell off the table
    now = bl.current_task(task, poses, scene_layout("tabletop", task.scene_params))
    assert now.objects[0].start == poses["a"] and now.objects[0].start_surface == "table"
    assert now.objects[1].start_surface is None and now.objects[1].goal == task.objects[1].goal


@dataclass
class Observed:
    points: np.ndarray
    centroid: np.ndarray
    support_z: float


def _box_points(pose: tuple, dims: tuple, yaw: float = 0.0) -> np.ndarray:
    """Points on the top face and the upper rims of a box standing on z = 0."""
    u, v = np.meshgrid(np.linspace(-0.5, 0.5, 9), np.linspace(-0.5, 0.5, 9))
    local = np.stack([u.ravel() * dims[0], v.ravel() * dims[1]], axis=1)
    c, s = np.cos(yaw), np.sin(yaw)
    xy = local @ np.array([[c, s], [-s, c]]) + np.array(pose[:2])
    return np.c_[xy, np.full(len(xy), dims[2])]


@dataclass
class FakeMasks:
    cur: list
    gl: list
    calls: int = 0

    def current(self):
        self.calls += 1
        return self.cur

    def goal(self):
        return self.gl


def _masks(task: Task, order: list[int], dims=(SIDE, SIDE, SIDE)) -> FakeMasks:
    def obs(pose):
        pts = _box_points(pose, dims)
        return Observed(pts, np.array([pose[0], pose[1], dims[2] / 2]), 0.0)

    return FakeMasks([obs(task.objects[k].start) for k in order],
                     [obs(o.goal) for o in task.objects])


def test_perceived_task_boxes_fit_the_points():
    dims = (0.12, 0.04, 0.06)
    pose = (0.5, 0.1, 0.03, *IDENTITY)
    yaw = 0.5
    pts = _box_points(pose, dims, yaw)
    obs = Observed(pts, np.array([0.5, 0.1, 0.03]), 0.0)
    layout = scene_layout("tabletop", scene_params("tabletop"))
    task, goal_index = plan_baseline.perceived_task([obs], [obs], np.array([0]), layout, 0.03)
    o = task.objects[0]
    np.testing.assert_allclose(o.spec.dims, dims, atol=2e-3)
    assert o.start_surface == o.goal_surface == "table" and goal_index == [0]
    np.testing.assert_allclose(o.start[:3], (0.5, 0.1, dims[2] / 2), atol=1e-3)


def test_plan_runs_its_sequence_open_loop():
    task = _task(SWAP)
    scene, goal, corr = _perceived(task, ORDER)
    masks = _masks(task, ORDER)
    # paths blocked by constraints only: the swap is three pushes (with the objects as
    # obstacles, the baselines' default, one of them is a pick-place)
    cfg = dataclasses.replace(bl.planner_cfg(), path_obstacles="constraints")
    policy = plan_baseline.PlanPolicy(masks, task.scene, task.scene_params, cfg)
    movable = np.ones(2, dtype=bool)
    first = policy.choose(scene, goal, corr, movable)
    steps = policy.steps
    assert steps is not None and len(steps) == 3 and steps[0].to.startswith("buffer")
    assert policy.plan_cost == 3.0  # three pushes: one to free space, two to the goals
    assert policy.target_for(scene, goal, corr, first[0]) is not None
    # later decisions follow the stored sequence without looking at the masks again
    chosen = [int(corr[first[0]])]
    for _ in range(2):
        index, push, _, _ = policy.choose(scene, goal, corr, movable)
        chosen.append(int(corr[index]))
        assert push and policy.target_for(scene, goal, corr, index) is None
    assert masks.calls == 1
    assert chosen == [s.goal_index for s in steps]
    # the sequence spent, an object still away goes straight to its goal
    index, _, _, _ = policy.choose(scene, goal, corr, np.array([False, True]))
    assert index == 1 and "spent" in policy.history[-1]["note"]


def test_plan_passes_over_objects_the_loop_does_not_offer():
    task = _task(BLOCKED)
    scene, goal, corr = _perceived(task, ORDER)
    policy = plan_baseline.PlanPolicy(_masks(task, ORDER), task.scene, task.scene_params)
    index, _, _, _ = policy.choose(scene, goal, corr, np.array([False, True]))
    assert policy.steps[0].goal_index == 1  # b first, but b is withheld: a's move next
    assert int(corr[index]) == 0


class _MoveCell:
    """Moves the decided object straight to the decision's target (no robot)."""

    def __init__(self, objects: list[SceneObject]) -> None:
        self.objects = {o.id: o for o in objects}
        self.targets: list[np.ndarray] = []

    def observe(self) -> Scene:
        return Scene(list(self.objects.values()))

    def execute(self, decision, scene, goal) -> ActResult:
        self.targets.append(np.asarray(decision.target))
        o = self.objects[decision.object_id]
        self.objects[o.id] = SceneObject(o.id, o.code, np.asarray(decision.target), o.match)
        return ActResult(True)


class _Detour:
    """First object to a waypoint (through target_for), then everything to its goal."""

    waypoint = np.array([0.7, -0.3, 0.025])

    def __init__(self) -> None:
        self.calls = 0

    def choose(self, scene, goal, corr, movable):
        self.calls += 1
        return int(np.flatnonzero(movable)[0]), True, 1.0, 1.0

    def target_for(self, scene, goal, corr, index):
        return self.waypoint if self.calls == 1 else None


@pytest.mark.parametrize("with_hook", [True, False])
def test_episode_loop_takes_a_policy_target(with_hook):
    task = _task(BLOCKED)
    scene, goal, _ = _perceived(task, [0, 1])
    cell = _MoveCell(scene.objects)
    policy = _Detour()
    if not with_hook:
        policy.target_for = lambda *args: None
    result = run_episode(goal, cell, policy)
    assert result.success
    if with_hook:
        np.testing.assert_allclose(cell.targets[0], _Detour.waypoint)
        assert result.steps == 3  # the detour costs one more move
    else:
        np.testing.assert_allclose(cell.targets[0], goal.objects[0].z)
        assert result.steps == 2


def test_make_baseline_refuses_unknown_methods():
    with pytest.raises(ValueError, match="not a baseline"):
        bl.make_baseline("hetgnn", None, _task(BLOCKED), 0)


def test_benchmark_tables_and_plot_in_the_papers_order(tmp_path):
    from coordinator_node import benchmark

    records = [{"scene": scene, "method": method, "trial": t, "seed": t, "success": ok,
                "planning_cost": cost, "steps": cost, "wall_s": 1.0}
               for scene in ("shelf", "tabletop-5")
               for method, ok, cost in (("expert", True, 5.0), ("model", False, 9.0),
                                        ("plan", True, 7.0))
               for t in range(2)]
    rows = benchmark.summarise(records)
    assert [r["method"] for r in rows[:3]] == ["model", "plan", "expert"]
    assert rows[0]["scene"] == "tabletop-5" and rows[0]["success_rate"] == 0.0
    table = benchmark.markdown(rows)
    assert "| | model | plan | expert |" in table and "| shelf | 0.00 | 100.00 | 100.00 |" in table
    benchmark.plot(rows, tmp_path / "bench.png", "2 trials")
    assert (tmp_path / "bench.png").read_bytes()[:4] == b"\x89PNG"
    assert benchmark.scene_key(_task(BLOCKED)) == "tabletop-2"
    with pytest.raises(SystemExit):
        benchmark.main(["--methods", "oracle", "--json", str(tmp_path / "x.json")])


def test_plan_takes_turns_once_its_sequence_is_spent():
    task = _task(BLOCKED)
    scene, goal, corr = _perceived(task, ORDER)
    policy = plan_baseline.PlanPolicy(_masks(task, ORDER), task.scene, task.scene_params)
    movable = np.ones(2, dtype=bool)
    for _ in range(2):  # the plan: b to its goal, then a
        policy.choose(scene, goal, corr, movable)
    after = [int(corr[policy.choose(scene, goal, corr, movable)[0]]) for _ in range(4)]
    assert after == [1, 0, 1, 0]  # the plan's order, in turn, not the same object each step


def test_benchmark_reads_task_files_one_trial_per_task(tmp_path):
    import argparse
    import json

    from coordinator_node import benchmark

    tasks = [_task(BLOCKED), _task(SWAP)]
    tasks[0].seed, tasks[1].seed = 7, 8
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps([t.to_dict() for t in tasks]))
    parser = argparse.ArgumentParser()
    args = argparse.Namespace(tasks=path, objects=None, trials=None)
    items = benchmark._task_items(args, parser)
    assert [(k, trial, seed) for k, trial, seed, _ in items] == [("tabletop-2", 0, 7),
                                                                 ("tabletop-2", 1, 8)]
    assert Task.from_dict(items[1][3]).objects[0].goal == tasks[1].objects[0].goal
    args.trials = 1
    assert len(benchmark._task_items(args, parser)) == 1


def test_the_episode_pool_runs_each_episode_in_a_process_forked_from_a_preloaded_server():
    """benchmark.episode_pool: a job reaches a worker whose cell was built by the pool's
    initializer; a task the sampler could not draw comes back as a failed episode naming
    the sampler's error; two jobs run in two processes (one per episode)."""
    from coordinator_node import benchmark

    jobs = [("tabletop-5", "expert", k, k, f"no task drawn {k}") for k in range(2)]
    with benchmark.episode_pool(1, None) as pool:
        recs = pool.map(benchmark._episode, jobs)
        pids = pool.map(_pid, range(2))
    assert [r["trial"] for r in recs] == [0, 1]
    assert all(not r["success"] and "no task drawn" in r["message"] for r in recs)
    assert len(set(pids)) == 2


def _pid(_: int) -> int:
    import os

    return os.getpid()


def test_a_resumed_benchmark_names_the_commits_its_episodes_ran_at(tmp_path):
    import json

    from coordinator_node import benchmark

    # an episode log from an earlier, stopped run: nothing left to run, the report is made
    # from it and names the commit the episode ran at, not today's checkout
    rec = {"scene": "tabletop-5", "method": "expert", "trial": 0, "seed": 0, "success": True,
           "perceived_success": True, "message": "", "steps": 6, "planning_cost": 14.0,
           "errors": {}, "decisions": [], "actions": [], "decision_ms_median": 1.0,
           "wall_s": 50.0, "sim_s": 20.0, "refused": 0, "commit": "abc1234"}
    out = tmp_path / "r.json"
    out.with_suffix(".episodes.jsonl").write_text(json.dumps(rec) + "\n")
    report = benchmark.main(["--scenes", "tabletop-5", "--methods", "expert", "--trials", "1",
                             "--workers", "1", "--json", str(out)])
    assert report["commit"] == "abc1234"
    assert report["results"][0]["trials"] == 1


def test_benchmark_failures_groups_the_reasons_per_object_left_away(tmp_path, capsys):
    from coordinator_node import benchmark_failures as bf

    assert bf.reason_kind("refused: path blocked: swept footprint hits column_77_67 at "
                          "[0.41, -0.2]; no two-leg detour") == \
        "refused: path blocked: swept footprint hits column_# at [...]"
    rec = {"scene": "bins", "method": "hetgnn", "trial": 0, "success": False,
           "message": "step limit reached", "errors": {"mug": 0.2, "can": 0.01},
           "actions": [{"truth_object": "mug", "action": "push", "success": False,
                        "message": "refused: goal occupied by another object: the footprint "
                                   "at the goal hits object_3"}] * 2
           + [{"truth_object": "mug", "action": "push", "success": False, "aside": True,
               "named": {"object_3": "bowl"},
               "message": "refused: goal occupied by another object: the footprint at the goal "
                          "hits object_3"},
              {"truth_object": "can", "action": "push", "success": False, "message": "x"},
              {"truth_object": "mug", "action": "pick_place", "success": True,
               "message": "placed"}]}
    log = tmp_path / "b.episodes.jsonl"
    log.write_text("\n".join(json.dumps(r) for r in (rec, {**rec, "success": True})) + "\n")
    out = bf.main([str(log), "--json", str(tmp_path / "f.json")])
    assert out["failed"] == 1 and out["episodes"] == 2
    (ep,) = out["episodes_failed"]
    assert ep["away_cm"] == {"mug": 20.0}  # the can is within tau, and not listed
    occupied = "refused: goal occupied by another object: the footprint at the goal hits object_#"
    assert ep["answers"]["mug"] == [(f"push: {occupied}", 2),
                                    (f"push (aside): {occupied} <bowl>", 1)]
    assert "mug 20.0 cm: 2x push" in capsys.readouterr().out
    assert out["answers"] == [(f"push: {occupied}", 2), (f"push (aside): {occupied}", 1)]
    assert json.loads((tmp_path / "f.json").read_text())["failed"] == 1


def test_benchmark_failures_lists_the_actions_that_tipped_an_object(tmp_path, capsys):
    from coordinator_node import benchmark_failures as bf

    def act(step, moved, truth):
        return {"step": step, "truth_object": moved, "action": "pick_place", "success": True,
                "message": "placed", "truth": truth}

    rec = {"scene": "bins", "method": "hetgnn", "trial": 2, "success": False, "message": "x",
           "errors": {"bottle": 0.8}, "actions": [
               act(3, "mug", {"mug": {"moved": 0.2, "error": 0.01, "tilted_deg": 12.0}}),
               act(9, "bottle", {"bottle": {"moved": 1.0, "error": 0.8, "tilted_deg": 89.9},
                                 "sugar_box": {"moved": 0.19, "error": 0.19,
                                               "tilted_deg": 90.0}}),
               act(10, "mug", {"mug": {"moved": 0.1, "error": 0.02}})]}  # an older record
    log = tmp_path / "b.episodes.jsonl"
    log.write_text(json.dumps(rec) + "\n")
    out = bf.main([str(log)])
    assert [(t["step"], t["tilted"], t["tilted_deg"]) for t in out["tipped"]] == \
        [(9, "bottle", 89.9), (9, "sugar_box", 90.0)]
    assert "sugar_box (knocked) 90 deg, 19.0 cm" in capsys.readouterr().out
    assert bf.main([str(log), "--tilt-deg", "5"])["tipped"][0]["tilted"] == "mug"


def test_benchmark_failures_counts_set_downs_that_left_the_object_over(tmp_path, capsys):
    from coordinator_node import benchmark_failures as bf

    def carry(name, tilt, turn, tilted_deg, success=True):
        return {"step": 0, "truth_object": name, "action": "pick_place", "success": success,
                "message": "placed", "details": {"tilt_deg": tilt, "place_turn_deg": turn},
                "truth": {name: {"moved": 0.2, "error": 0.01, "tilted_deg": tilted_deg},
                          "can": {"moved": 0.0, "error": 0.3, "tilted_deg": 90.0}}}

    rec = {"scene": "bins", "method": "hetgnn", "trial": 0, "success": True, "errors": {},
           "actions": [carry("mug", 35.0, 90.0, 90.0), carry("mug", 34.0, -90.0, 2.0),
                       carry("mug", 3.0, 0.0, 0.0), carry("mug", 3.0, 0.0, 88.0, False),
                       {"step": 1, "truth_object": "mug", "action": "pick_place", "success": True,
                        "details": {}, "truth": {"mug": {"tilted_deg": 90.0}}},  # older
                       carry("bottle", 0.0, 0.0, 45.0)]}
    log = tmp_path / "b.episodes.jsonl"
    log.write_text(json.dumps(rec) + "\n")
    out = bf.main([str(log)])
    assert out["carries_tipped"] == {"mug": {"tilted, turned": [2, 1],
                                             "top-down, not turned": [1, 0]},
                                     "bottle": {"top-down, not turned": [1, 1]}}
    printed = capsys.readouterr().out
    assert "Set-downs that left the carried object over" in printed and "1 / 2" in printed
    assert bf.main([str(log), "--tilt-deg", "50"])["carries_tipped"]["bottle"] == {
        "top-down, not turned": [1, 0]}


def test_benchmark_failures_counts_pick_places_by_the_gsp_score_of_their_grasp(tmp_path):
    from coordinator_node import benchmark_failures as bf

    def pick(score, success=True, tilted_deg=0.0, message="placed"):
        return {"step": 0, "truth_object": "mug", "action": "pick_place", "success": success,
                "message": message, "details": {"candidate_score": score},
                "truth": {"mug": {"moved": 0.2, "error": 0.01, "tilted_deg": tilted_deg}}}

    rec = {"scene": "bins", "method": "hetgnn", "trial": 0, "success": True, "errors": {},
           "actions": [pick(0.02, tilted_deg=90.0), pick(0.05, False, message="grasp: failed"),
                       pick(0.03), pick(0.97), pick(0.99, tilted_deg=40.0),
                       pick(0.6, False, message="refused: no grasp candidate fits"),
                       {"step": 1, "truth_object": "mug", "action": "push", "success": True,
                        "details": {"candidate_score": 0.01}}]}
    log = tmp_path / "b.episodes.jsonl"
    log.write_text(json.dumps(rec) + "\n")
    assert bf.main([str(log)])["carries_by_score"] == {"< 0.1": [3, 1, 1], ">= 0.9": [2, 0, 1]}


def test_benchmark_failures_counts_pick_places_by_their_hidden_finger_volume(tmp_path):
    from coordinator_node import benchmark_failures as bf

    def pick(hidden, success=True, message="placed"):
        details = {"candidate_score": 0.9} if hidden is None else \
            {"candidate_score": 0.9, "hidden_fingers": hidden}
        return {"step": 0, "truth_object": "soup_can", "action": "pick_place",
                "success": success, "message": message, "details": details, "truth": {}}

    rec = {"scene": "tabletop-6", "method": "expert", "trial": 0, "success": False,
           "errors": {}, "actions": [pick(0.0), pick(0.0), pick(0.47, False, "grasp: tracking"),
                                     pick(0.2), pick(None),
                                     pick(0.5, False, "refused: goal occupied")]}
    log = tmp_path / "h.episodes.jsonl"
    log.write_text(json.dumps(rec) + "\n")
    out = bf.main([str(log)])
    assert out["carries_by_hidden_fingers"] == {
        "< 0.01": [2, 0, 0], "0.1-0.3": [1, 0, 0], ">= 0.3": [1, 1, 0]}
    assert out["failures_by_phase"] == {"pick_place": {"done": 5, "?": 1}}

