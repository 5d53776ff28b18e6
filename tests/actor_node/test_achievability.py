"""The benchmark poses only tasks the actors can achieve (actor_node.achievability), and the
sampler re-initialises the rest (sim_bridge.sampler accept=)."""

from __future__ import annotations

import json

from actor_node.achievability import push_only, unpushable
from coordinator_node import benchmark_tasks
from sim_bridge.sampler import sample_task

# Seeds found by drawing: bins seed 1 has a tuna can that sits against a bin wall (no pusher
# pose behind it toward its goal); tabletop seed 0 has only open-table pushes; the shelf
# draw of seed 4 that passes the actors' test has no expert plan at all.
BINS_UNPUSHABLE_SEED = 1
SHELF_UNSOLVABLE_SEED = 4


def test_a_push_only_object_against_a_bin_wall_makes_the_task_unachievable():
    task = sample_task("bins", 6, "test", seed=BINS_UNPUSHABLE_SEED)
    why = unpushable(task)
    assert why is not None and why.startswith("tuna_can: no pusher pose fits")
    tuna = next(o for o in task.objects if o.spec.name == "tuna_can")
    assert push_only(tuna)


def test_open_table_pushes_are_achievable():
    task = sample_task("tabletop", 5, "test", seed=0)
    assert any(push_only(o) for o in task.objects)
    assert unpushable(task) is None


def test_the_sampler_redraws_rejected_tasks_and_counts_them():
    seen = []

    def accept(task):
        seen.append(task)
        return None if len(seen) > 2 else f"{task.objects[0].id}: not this one"

    task = sample_task("tabletop", 3, "test", seed=4, accept=accept)
    stats = task.meta["sampler"]
    assert stats["configuration_rejections"]["unachievable"] == 2
    assert sum(stats["unachievable_objects"].values()) == 2
    assert task is seen[-1] and seen[0].to_dict() != task.to_dict()
    # without a test the first draw is the task, and no count appears
    plain = sample_task("tabletop", 3, "test", seed=4)
    assert plain.to_dict()["objects"] == seen[0].to_dict()["objects"]
    assert "unachievable_objects" not in plain.meta["sampler"]


def test_benchmark_tasks_are_drawn_once_and_reused(tmp_path):
    scenes = {"bins": ("bins", 6)}
    items = [("bins", 0, BINS_UNPUSHABLE_SEED, None)]
    filled = benchmark_tasks.fill_tasks(items, scenes, tmp_path, workers=1)
    assert isinstance(filled[0][3], dict)  # drawn, not failed
    path = benchmark_tasks.task_file(tmp_path, "bins", 0, BINS_UNPUSHABLE_SEED)
    stored = json.loads(path.read_text())
    assert filled[0][3] == stored and stored["seed"] == BINS_UNPUSHABLE_SEED
    summary = benchmark_tasks.redraws(items, tmp_path)["bins"]
    assert summary["tasks"] == 1 and summary["redraws"] >= 1
    assert summary["objects"].get("tuna_can", 0) >= 1
    # a rerun reads the file instead of drawing again (no worker pool: a changed file shows)
    stored["meta"]["marker"] = 1
    path.write_text(json.dumps(stored))
    again = benchmark_tasks.fill_tasks(items, scenes, tmp_path, workers=1)
    assert again[0][3]["meta"]["marker"] == 1


def test_a_task_the_expert_cannot_solve_is_drawn_again():
    from sim_bridge.expert import astar, build_problem

    first = sample_task("shelf", 6, "test", seed=SHELF_UNSOLVABLE_SEED, accept=unpushable)
    assert benchmark_tasks.expert_unsolvable(first).startswith("expert: no move sequence")
    task = benchmark_tasks.sample_achievable_task("shelf", 6, SHELF_UNSOLVABLE_SEED)
    assert task.to_dict()["objects"] != first.to_dict()["objects"]
    assert benchmark_tasks.expert_unsolvable(task) is None
    assert astar(build_problem(task).problem).cost < float("inf")
    assert task.meta["sampler"]["configuration_rejections"]["unachievable"] >= 1
