"""The expert planner and the training dataset.

A* is optimal: on random small instances (footprints placed on real layouts, and random
abstract problems) its cost equals plain enumeration of every move sequence, buffer moves
included, and the recorded first moves are exactly the optimal ones. Hand-made cases have
known answers: a blocked goal forces the blocker first, a floor-to-shelf move is a pick-place,
a wide box is pushed (3 without a direct path), bin walls block pushes, a swap needs a buffer,
and with objects as path obstacles the object in the way moves first. The committed dataset
sample reads back, and its labels are what the expert says about its stored poses.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rearrange_common import config
from sim_bridge import dataset as ds
from sim_bridge import expert_actions as ea
from sim_bridge import expert_cli, generate_dataset
from sim_bridge import geometry2d as g2
from sim_bridge.expert import (
    BUFFER,
    GOAL,
    Problem,
    astar,
    build_problem,
    exhaustive,
    first_move_costs,
    object_first_costs,
    optimal_first_moves,
    plan_task,
)
from sim_bridge.objects import ObjectSpec
from sim_bridge.scenes import SceneBox, SceneLayout, SupportSurface, scene_layout
from sim_bridge.tasks import Task, TaskObject

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "tests" / "data" / "dataset_sample"
COSTS = config.task().costs
TAU = config.task().success.tau_m


def _box(name: str, sx: float, sy: float, h: float = 0.05) -> ObjectSpec:
    return ObjectSpec(name, "box", (sx, sy, h), color=(0.8, 0.2, 0.2, 1.0), mass=0.2)


def _pose(layout: SceneLayout, spec: ObjectSpec, surface: str, x: float, y: float,
          yaw: float = 0.0) -> tuple[float, ...]:
    z = layout.surface(surface).z + spec.dims[-1] / 2
    return (x, y, z, *Rotation.from_euler("z", yaw).as_quat())


def _task(layout: SceneLayout, items: list[tuple]) -> Task:
    """items: (spec, (surface, x, y[, yaw]) start, (surface, x, y[, yaw]) goal)."""
    objs = []
    for spec, s, g in items:
        objs.append(TaskObject(spec.name, spec, _pose(layout, spec, *s),
                               _pose(layout, spec, *g), s[0], g[0]))
    return Task(layout.name, layout.params, objs, TAU)


def _geometry(layout: SceneLayout, **overrides) -> ea.SceneGeometry:
    cfg = dataclasses.replace(config.expert().planner, **overrides)
    return ea.SceneGeometry(layout, cfg)


# --- optimality ----------------------------------------------------------------------------

def _random_task(rng: np.random.Generator, layout: SceneLayout, n: int) -> Task | None:
    """Objects crowded into a small region so goals are often occupied and cycles occur."""
    specs = []
    for i in range(n):
        wide = rng.random() < 0.3
        sides = rng.uniform(0.085, 0.12, 2) if wide else rng.uniform(0.03, 0.1, 2)
        specs.append(_box(f"o{i}", *sides, h=float(rng.uniform(0.03, 0.08))))
    names = [s.name for s in layout.surfaces]
    placed: dict[str, list] = {"start": [], "goal": []}
    ends: dict[str, list] = {"start": [], "goal": []}
    for state in ("start", "goal"):
        for i, spec in enumerate(specs):
            for _ in range(200):
                if state == "goal" and not ea.ob.is_graspable(spec):
                    surf = ends["start"][i][0]  # an ungraspable object cannot change level
                else:
                    surf = names[rng.integers(len(names))]
                s = layout.surface(surf)
                lo, hi = s.polygon.min(axis=0), s.polygon.max(axis=0)
                mid = (lo + hi) / 2
                xy = rng.uniform(np.maximum(lo, mid - 0.16), np.minimum(hi, mid + 0.16))
                yaw = float(rng.uniform(-math.pi, math.pi))
                poly = ea.ob.footprint(spec, Rotation.from_euler("z", yaw).as_quat()) + xy
                if not s.contains_footprint(poly):
                    continue
                if any(g2.convex_overlap(g2.inset(poly, -0.006), q) for q in placed[state]):
                    continue
                placed[state].append(poly)
                ends[state].append((surf, float(xy[0]), float(xy[1]), yaw))
                break
            else:
                return None
    return _task(layout, [(spec, ends["start"][i], ends["goal"][i])
                          for i, spec in enumerate(specs)])


def _check_optimal(problem: Problem) -> tuple[float, int]:
    best = astar(problem)
    truth = exhaustive(problem)
    assert best.cost == pytest.approx(truth) or best.cost == truth == math.inf
    if truth < math.inf:
        assert sum(m.cost for m in best.moves) == pytest.approx(truth)
        first, _ = optimal_first_moves(problem, best.cost)
        s0 = problem.start_state()
        totals = {m: m.cost + exhaustive(problem, problem.apply(s0, m))
                  for m in problem.moves(s0)}
        expected = {m for m, total in totals.items() if total == pytest.approx(truth)}
        assert set(first) == expected
        # The graded target: per object, its best first move's total, by enumeration too.
        per_object = object_first_costs(problem, first_move_costs(problem)[0])
        for i, got in enumerate(per_object):
            want = min((t for m, t in totals.items() if m.obj == i), default=math.inf)
            assert got == pytest.approx(want) or got == want == math.inf
        assert min(per_object) == pytest.approx(truth)
        assert problem.heuristic(s0) <= truth + 1e-9
    return truth, len(best.moves)


def test_astar_equals_exhaustive_on_random_layout_instances():
    rng = np.random.default_rng(7)
    layouts = [scene_layout("tabletop"), scene_layout("shelf"), scene_layout("bins")]
    checked = blocked = buffered = 0
    while checked < 200:
        layout = layouts[checked % 3]
        task = _random_task(rng, layout, int(rng.integers(2, 6)))
        if task is None:
            continue
        mode = "constraints_and_objects" if checked % 4 == 3 else "constraints"
        geometry = _geometry(layout, buffers_per_object=2, buffer_candidates=25,
                             path_obstacles=mode)
        problem = build_problem(task, geometry).problem
        truth, steps = _check_optimal(problem)
        blocked += problem.blocked(problem.start_state()) != 0
        buffered += steps > problem.n
        checked += 1
    assert blocked > 60 and buffered > 5  # the instances exercise blocking and buffers


def _random_problem(rng: np.random.Generator) -> Problem:
    n = int(rng.integers(2, 6))
    grasp = [bool(rng.random() < 0.6) for _ in range(n)]
    n_buf = [int(rng.integers(0, 3)) for _ in range(n)]
    occ, direct, feasible, conflicts = [], [], [], []
    for i in range(n):
        others = [k for k in range(n) if k != i]
        o = {0: sum(1 << k for k in others if rng.random() < 0.3)}
        legs = [(0, GOAL)] + [leg for b in range(n_buf[i])
                              for leg in ((0, BUFFER + b), (BUFFER + b, GOAL))]
        direct.append({leg: bool(rng.random() < 0.6) for leg in legs})
        feasible.append({leg: bool(grasp[i] or rng.random() < 0.9) for leg in legs})
        conf = []
        for b in range(n_buf[i]):
            covers = sum(1 << k for k in others if rng.random() < 0.15)
            o[BUFFER + b] = covers
            conf.append({0: sum(1 << k for k in others if rng.random() < 0.15), GOAL: covers})
        occ.append(o)
        conflicts.append(conf)
    return Problem(n, grasp, direct, feasible, occ, COSTS, n_buf, conflicts)


def test_astar_equals_exhaustive_on_random_abstract_problems():
    rng = np.random.default_rng(11)
    solved = 0
    for _ in range(300):
        truth, _ = _check_optimal(_random_problem(rng))
        solved += truth < math.inf
    assert solved > 150


# --- hand-made cases -----------------------------------------------------------------------

def test_blocked_goal_forces_the_blocker_first():
    layout = scene_layout("tabletop")
    a, b = _box("a", 0.05, 0.05), _box("b", 0.05, 0.05)
    task = _task(layout, [(a, ("table", 0.40, 0.0), ("table", 0.60, 0.0)),
                          (b, ("table", 0.60, 0.0), ("table", 0.60, 0.25))])
    plan = plan_task(task)
    assert plan.cost == 2 and plan.lower_bound == 2
    assert plan.first_objects == ["b"] and plan.select == [0, 1]
    assert [s["object"] for s in plan.steps] == ["b", "a"]
    assert plan.blocked_goals == ["a"] and plan.occupants == ["b"]


def test_floor_to_shelf_is_picked_not_pushed():
    layout = scene_layout("shelf")  # default: the board at the back, 8 cm high
    cube = _box("cube", 0.05, 0.05)
    task = _task(layout, [(cube, ("table", 0.65, 0.0), ("shelf", 0.36, 0.05))])
    plan = plan_task(task)
    assert plan.graspable == [True] and plan.direct == [False]
    assert plan.push == [0] and plan.steps[0]["action"] == ea.PICK_PLACE
    assert plan.cost == COSTS.pick_place


def _walled_table() -> SceneLayout:
    """The tabletop with a 10 cm wall across it, between x = 0.50 and 0.56."""
    base = scene_layout("tabletop")
    wall = SceneBox("wall", "wall", (0.53, 0.0, 0.05), (0.03, 0.25, 0.05), 0.0, "wall")
    margin = config.scenes().common.surface_margin
    table = base.surface("table")
    surface = SupportSurface("table", table.z, table.polygon, (wall.footprint(margin),))
    return SceneLayout("tabletop", {}, [*base.boxes, wall], [surface])


def test_wide_box_is_pushed_and_costs_three_without_a_direct_path():
    layout = scene_layout("tabletop")
    wide = _box("wide", 0.12, 0.12)
    plan = plan_task(_task(layout, [(wide, ("table", 0.40, -0.2), ("table", 0.65, 0.2))]))
    assert plan.graspable == [False] and plan.push == [1] and plan.cost == COSTS.push
    walled = _walled_table()
    task = _task(walled, [(wide, ("table", 0.38, 0.0), ("table", 0.70, 0.0))])
    plan = plan_task(task, _geometry(walled))
    assert plan.direct == [False] and plan.push == [1]
    assert plan.cost == COSTS.ungraspable_no_direct_path
    # A graspable object behind the same wall is picked.
    cube = _box("cube", 0.05, 0.05)
    plan = plan_task(_task(walled, [(cube, ("table", 0.38, 0.0), ("table", 0.70, 0.0))]),
                     _geometry(walled))
    assert plan.push == [0] and plan.cost == COSTS.pick_place


def test_bin_walls_block_a_push_between_bins():
    layout = scene_layout("bins")
    b0, b1 = (layout.surface(n) for n in ("bin_0", "bin_1"))
    c0, c1 = b0.polygon.mean(axis=0), b1.polygon.mean(axis=0)
    cube = _box("cube", 0.05, 0.05)
    plan = plan_task(_task(layout, [(cube, ("bin_0", *c0), ("bin_1", *c1))]))
    assert plan.direct == [False] and plan.push == [0] and plan.cost == COSTS.pick_place
    inside = plan_task(_task(layout, [(cube, ("bin_0", c0[0] - 0.05, c0[1]),
                                              ("bin_0", c0[0] + 0.05, c0[1] + 0.05))]))
    assert inside.direct == [True] and inside.cost == COSTS.push


def test_a_swap_goes_through_a_buffer():
    layout = scene_layout("tabletop")
    a, b = _box("a", 0.05, 0.05), _box("b", 0.05, 0.05)
    task = _task(layout, [(a, ("table", 0.45, 0.0), ("table", 0.60, 0.0)),
                          (b, ("table", 0.60, 0.0), ("table", 0.45, 0.0))])
    geometry = _geometry(layout, path_obstacles="constraints")  # each push misses the other
    plan = plan_task(task, geometry)
    assert plan.cost == 3 * COSTS.push and plan.lower_bound == 2 * COSTS.push
    assert plan.steps[0]["to"].startswith("buffer")
    assert plan.first_objects == ["a", "b"] and plan.first_to_buffer == ["a", "b"]
    built = build_problem(task, geometry)
    assert exhaustive(built.problem) == plan.cost
    buffer = built.buffers[0][0].placement
    assert not ea.occupies(buffer, built.goals[1], 0.0)


def test_objects_on_the_path_move_first_when_they_count_as_obstacles():
    layout = scene_layout("tabletop")
    a, c = _box("a", 0.05, 0.05), _box("c", 0.05, 0.05)
    task = _task(layout, [(a, ("table", 0.35, 0.0), ("table", 0.70, 0.0)),
                          (c, ("table", 0.52, 0.0), ("table", 0.52, 0.3))])
    constraints_only = _geometry(layout, path_obstacles="constraints")
    assert plan_task(task, constraints_only).cost == 2  # both push, any order
    plan = plan_task(task, _geometry(layout, path_obstacles="constraints_and_objects"))
    assert plan.cost == 2 and plan.first_objects == ["c"]
    assert plan.direct == [False, True] and plan.push == [0, 1]


def test_already_placed_objects_cost_nothing_and_an_impossible_level_change_is_refused():
    layout = scene_layout("shelf")
    cube, wide = _box("cube", 0.05, 0.05), _box("wide", 0.12, 0.12)
    done = plan_task(_task(layout, [(cube, ("table", 0.65, 0.0), ("table", 0.66, 0.0))]))
    assert done.cost == 0 and done.at_goal == [True] and done.select == [0]
    stuck = plan_task(_task(layout, [(wide, ("table", 0.65, 0.0), ("shelf", 0.36, 0.0))]))
    assert not stuck.feasible and stuck.to_dict()["cost"] is None


# --- CLI and dataset -----------------------------------------------------------------------

def test_expert_cli_writes_plans_and_a_summary(tmp_path, capsys):
    layout = scene_layout("tabletop")
    a, b = _box("a", 0.05, 0.05), _box("b", 0.05, 0.05)
    task = _task(layout, [(a, ("table", 0.40, 0.0), ("table", 0.60, 0.0)),
                          (b, ("table", 0.60, 0.0), ("table", 0.60, 0.25))])
    tasks = tmp_path / "tasks.json"
    tasks.write_text(json.dumps([task.to_dict(), task.to_dict()]))
    out = tmp_path / "plans.json"
    assert expert_cli.main(["--tasks", str(tasks), "--json", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["tasks"] == 2 and summary["mean_cost"] == 2.0
    data = json.loads(out.read_text())
    plan = data["plans"][0]
    assert plan["steps"][0] == {"object": "b", "action": "push", "to": "goal",
                                "target": [0.6, 0.25, 0.025], "cost": 1.0}
    assert {"cost", "lower_bound", "expanded", "plan_ms"} <= set(plan)
    assert expert_cli.main(["--tasks", str(tmp_path / "none.json"), "--json", str(out)]) == 2


def test_groups_are_planned_within_budget():
    groups = generate_dataset.plan_groups(3000, 30000, 12)
    assert len(groups) == 250 and sum(g.images for g in groups) == 3000
    assert sum(g.pairs for g in groups) == 30000 and max(g.pairs for g in groups) <= 132
    small = generate_dataset.plan_groups(7, 100, 3)
    assert [g.images for g in small] == [3, 4] and [g.pairs for g in small] == [6, 12]


def test_voxels_pack_round_trip():
    occ = np.random.default_rng(0).random((32, 32, 32)) < 0.3
    packed = ds.pack_voxels(occ)
    assert packed.shape == (ds.VOXEL_BYTES,) and (ds.unpack_voxels(packed) == occ).all()


def test_committed_sample_reads_back_and_matches_the_expert():
    data = ds.Dataset(SAMPLE)
    assert len(data) > 0 and len(data.paths) >= 2
    size = sum(p.stat().st_size for p in SAMPLE.rglob("*") if p.is_file())
    assert size < 3_000_000
    grp = data.group(0)
    n, k = len(grp.object_ids), grp.n_images
    img = grp.image(0)
    assert img["color"].shape == (480, 640, 3) and img["depth"].dtype == np.float32
    for i in range(n):  # the stored pixel counts are the mask's
        assert int((img["mask"] == ds.MASK_OBJECT0 + i).sum()) == grp["pixels"][0, i]
    empty = grp.image(k)["mask"]
    assert not (empty == ds.MASK_OBJECT0).any() and (empty == ds.MASK_CONSTRAINT0).any()
    sample = data[0]
    assert sample.start_voxels.shape == (n, 32, 32, 32) and sample.start_voxels.any()
    assert sample.constraint_voxels.shape[0] == len(grp.meta["constraint_names"])
    assert (sample.correspondence == np.arange(n)).all()
    assert np.isfinite(sample.start_location).all()
    # Labels reproduce from the stored ground truth.
    from sim_bridge.objects import ObjectSpec as Spec

    specs = [Spec.from_dict(s) for s in grp.meta["specs"]]
    surfaces = grp.meta["surfaces"]
    for p_i in range(min(3, grp.n_pairs)):
        a, b = (int(v) for v in grp["pair"][p_i])
        objs = [TaskObject(specs[i].name, specs[i], tuple(grp["poses"][a, i]),
                           tuple(grp["poses"][b, i]), surfaces[grp["surface"][a, i]],
                           surfaces[grp["surface"][b, i]]) for i in range(n)]
        plan = plan_task(Task(grp.meta["scene"], grp.meta["scene_params"], objs,
                              grp.meta["tau_m"]))
        assert plan.cost == grp["cost"][p_i]
        assert plan.select == grp["select"][p_i].tolist()
        assert plan.push == grp["push"][p_i].tolist()
        assert grp["select"][p_i].any() and grp["cost"][p_i] >= grp["lower_bound"][p_i]
    lines = (SAMPLE / ds.PAIRS_FILE).read_text().splitlines()
    assert len(lines) == len(data)
    card = json.loads((SAMPLE / ds.CARD_JSON).read_text())
    assert card["pairs"] == len(data) and "label_balance" in card


def test_generation_resumes_by_skipping_finished_groups(tmp_path, capsys):
    args = ["--images", "2", "--pairs", "1", "--out", str(tmp_path), "--workers", "1",
            "--seed", "3"]
    assert generate_dataset.main(args) == 0
    first = ds.group_path(tmp_path, 0).stat().st_mtime_ns
    capsys.readouterr()
    assert generate_dataset.main(args) == 0
    err = capsys.readouterr().err
    assert '"pending": 0' in err and ds.group_path(tmp_path, 0).stat().st_mtime_ns == first
    assert len(ds.Dataset(tmp_path)) == 1


def test_a_goal_is_taken_only_where_the_object_cannot_stand_there_as_the_actors_leave_it():
    """The actors keep an object's start orientation (a push) or turn it by quarter turns (a
    pick-place), never to the task's goal yaw: the occupancy test places it so."""
    from sim_bridge import objects as ob

    spec = ob.ObjectSpec("long_box", "box", (0.20, 0.04, 0.05), color=(0.8, 0.4, 0.3, 1.0),
                         mass=0.2)
    cube = ob.ObjectSpec("cube", "box", (0.04, 0.04, 0.05), color=(0.3, 0.4, 0.8, 1.0),
                         mass=0.1)
    z = ob.bottom_offset(spec)
    along_x = (0.0, 0.0, 0.0, 1.0)
    along_y = tuple(Rotation.from_euler("z", math.pi / 2).as_quat())
    start = ea.placement(spec, (0.30, -0.20, z, *along_x), "table")
    goal = ea.placement(spec, (0.50, 0.0, z, *along_y), "table")
    # a cube just past the goal's end, were the box to arrive lying along x as it starts
    occupant = ea.placement(cube, (0.50 + 0.10 + 0.021, 0.0, z, *along_x), "table")
    clr = 0.005
    assert not ea.occupies(occupant, goal, clr)  # the task's goal pose is free ...
    pushed = ea.arrivals(spec, start, goal, turned=False)
    assert len(pushed) == 1 and np.allclose(pushed[0].xy, goal.xy)
    assert abs(pushed[0].bottom - goal.bottom) < 1e-9
    assert ea.occupies(occupant, pushed[0], clr)  # ... but a push brings it along x
    picked = ea.arrivals(spec, start, goal, turned=True)
    assert len(picked) == 4
    assert not all(ea.occupies(occupant, a, clr) for a in picked)  # a quarter turn fits


def test_a_buffer_frees_the_goal_as_the_actors_leave_the_object_there():
    """An occupant moved aside must end clear of the goal as occupancy sees it (the object in
    the orientation it arrives in), not only of the task's goal yaw: a spot that passes the
    latter can be the occupant's own start, and the closed-loop expert then "moved" it there
    step after step (novel scene, 2026-12-17)."""
    layout = scene_layout("tabletop")
    long_box = _box("long_box", 0.20, 0.10)  # too wide to pick: it arrives as it starts
    cube = _box("cube", 0.04, 0.04)
    # the long box starts along x and its goal is along y; the cube stands on the goal's x
    # end as the box will arrive (pushed, still along x), 1 cm clear of it in the task's
    # yaw, and its own goal is the box's start: a cycle that needs the cube aside first
    task = _task(layout, [
        (long_box, ("table", 0.35, -0.25), ("table", 0.55, 0.0, math.pi / 2)),
        (cube, ("table", 0.63, 0.0), ("table", 0.35, -0.25))])
    geometry = _geometry(layout, path_obstacles="constraints")
    built = build_problem(task, geometry)
    assert not built.problem.graspable[0]
    arrive = ea.arrivals(long_box, built.starts[0], built.goals[0], turned=False)
    clr = geometry.cfg.block_clearance
    assert ea.occupies(built.starts[1], arrive[0], clr)  # the cube takes the goal ...
    assert not ea.occupies(built.starts[1], built.goals[0], clr)  # ... but not in task yaw
    assert built.buffers[1], "the cube needs a spot aside"
    for buf in built.buffers[1]:
        assert not ea.occupies(buf.placement, arrive[0], clr)
        assert np.linalg.norm(buf.placement.xy - built.starts[1].xy) > 0.02
    plan = plan_task(task, geometry)
    assert plan.steps[0]["object"] == "cube" and plan.steps[0]["to"].startswith("buffer")


def test_no_buffer_is_a_nudge_within_the_actors_tolerance():
    """With ``buffer_min_distance`` set (the benchmark's baselines: tau), no spot on the
    occupant's own surface lies closer to it than that: the push actor answers a spot 2 cm
    away reached before the object moves, and the re-planned expert sent a tuna can there
    for ten steps running (tabletop-5, seed 3). Unset, the nearest spot is such a nudge."""
    layout = scene_layout("tabletop")
    long_box, cube = _box("long_box", 0.20, 0.10), _box("cube", 0.04, 0.04)
    task = _task(layout, [
        (long_box, ("table", 0.35, -0.25), ("table", 0.55, 0.0, math.pi / 2)),
        (cube, ("table", 0.674, 0.0), ("table", 0.35, -0.25))])  # 2 mm from it

    def nearest(min_distance: float) -> float:
        built = build_problem(task, _geometry(layout, path_obstacles="constraints",
                                              buffer_min_distance=min_distance))
        assert built.buffers[1], "the cube needs a spot aside"
        return min(float(np.linalg.norm(b.placement.xy - built.starts[1].xy))
                   for b in built.buffers[1])

    tau = config.task().success.tau_m
    assert nearest(0.0) < tau <= nearest(tau)


def test_minkowski_sum_of_a_quarter_turned_footprint():
    """A footprint turned by a quarter turn has its bottom edge's ends a hair apart in y;
    the sum must not start from the wrong end (it was shifted by the edge's length)."""
    turned = ea.placement(_box("long_box", 0.20, 0.10), (0.55, 0.0, 0.025, *Rotation.from_euler(
        "z", math.pi / 2).as_quat()), "table")
    cube = np.array([[-0.02, -0.02], [0.02, -0.02], [0.02, 0.02], [-0.02, 0.02]])
    region = ea.minkowski_offsets(turned.polygon, cube, 0.0)
    assert np.allclose(region.min(axis=0), [0.55 - 0.05 - 0.02, -0.10 - 0.02], atol=1e-9)
    assert np.allclose(region.max(axis=0), [0.55 + 0.05 + 0.02, 0.10 + 0.02], atol=1e-9)


def test_a_direct_push_is_swept_in_the_orientation_the_push_keeps():
    """The push actor steers the position, never the yaw: a box lying along x stays along x
    to its goal. Swept to the task's goal yaw (along y) the path cleared the wall beside the
    goal; pushed as it lies, its end stands in the wall, so it is picked instead."""
    walled = _walled_table()  # a wall at x 0.50-0.56, |y| <= 0.25 (kept 2 cm clear)
    long_box = _box("long_box", 0.22, 0.04)
    task = _task(walled, [(long_box, ("table", 0.38, 0.35), ("table", 0.38, 0.10, math.pi / 2))])
    geometry = _geometry(walled)
    built = build_problem(task, geometry)
    start, goal = built.starts[0], built.goals[0]
    pushed = ea.pushed_to(long_box, start, goal)
    assert np.allclose(pushed.xy, goal.xy) and np.allclose(pushed.quat, start.quat)
    assert geometry.direct_path(start, goal)  # the goal yaw would have passed
    plan = plan_task(task, geometry)
    assert plan.direct == [False] and plan.push == [0] and plan.cost == COSTS.pick_place
