"""Plan task files with the expert: the optimal sequence, its cost and the search figures.

``--tasks`` takes a task file, a JSON list of tasks (sample_tasks --out X.json) or a folder of
task files. The JSON written to ``--json`` holds, per task, the plan (object, action, target),
its cost, the lower bound at the start, the nodes expanded, the planning time, and the labels;
then a summary (mean cost, push / pick-place mix, planning-time quantiles). The last line
printed is that summary.

    python -m sim_bridge.expert_cli --tasks out/shelf_tasks.json --json out/shelf_expert.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rearrange_common import config
from sim_bridge import expert_actions as ea
from sim_bridge.expert import ExpertPlan, plan_task
from sim_bridge.scenes import scene_layout
from sim_bridge.tasks import Task, TaskError


def read_tasks(path: Path) -> list[Task]:
    """Tasks from a file (one task or a list) or a folder of task_*.json files."""
    if path.is_dir():
        return [Task.load(f) for f in sorted(path.glob("*.json"))]
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise TaskError(f"tasks: no such file {str(path)!r}") from None
    except json.JSONDecodeError as err:
        raise TaskError(f"{path}: not valid JSON: {err}") from None
    items = data if isinstance(data, list) else [data]
    out = []
    for i, item in enumerate(items):
        try:
            out.append(Task.from_dict(item))
        except TaskError as err:
            raise TaskError(f"{path}[{i}]: {err}") from None
    return out


def task_statistics(plans: list[ExpertPlan]) -> dict:
    """Why costs come out as they do: shares of graspable objects, of direct paths, of tasks
    with a blocked goal, and the push / pick-place mix of the executed plans."""
    objects = sum(len(p.ids) for p in plans) or 1
    steps = [s for p in plans for s in p.steps]
    pushes = sum(s["action"] == ea.PUSH for s in steps)
    return {
        "objects": objects,
        "graspable_fraction": round(sum(sum(p.graspable) for p in plans) / objects, 3),
        "direct_path_fraction": round(sum(sum(p.direct) for p in plans) / objects, 3),
        "push_label_fraction": round(sum(sum(p.push) for p in plans) / objects, 3),
        "tasks_with_blocked_goal": round(float(np.mean([bool(p.blocked_goals)
                                                        for p in plans])), 3) if plans else 0,
        "buffer_moves_per_task": round(sum(s["to"] != "goal" for s in steps)
                                       / max(len(plans), 1), 3),
        "steps": len(steps), "push_steps": pushes, "pick_place_steps": len(steps) - pushes,
        "push_fraction_of_steps": round(pushes / max(len(steps), 1), 3),
    }


def summarise(plans: list[ExpertPlan]) -> dict:
    feasible = [p for p in plans if p.feasible]
    ms = np.array([p.plan_ms for p in plans]) if plans else np.zeros(1)
    return {
        "tasks": len(plans), "feasible": len(feasible),
        "mean_cost": round(float(np.mean([p.cost for p in feasible])), 3) if feasible else None,
        "mean_lower_bound": round(float(np.mean([p.lower_bound for p in feasible])), 3)
        if feasible else None,
        "mean_expanded": round(float(np.mean([p.expanded for p in plans])), 1) if plans else 0,
        "plan_ms": {"median": round(float(np.median(ms)), 2),
                    "p90": round(float(np.percentile(ms, 90)), 2),
                    "max": round(float(ms.max()), 2)},
        "search_ms_median": round(float(np.median([p.search_ms for p in plans])), 2)
        if plans else 0,
        "ties_fraction": round(float(np.mean([len(p.first_objects) > 1 for p in plans])), 3)
        if plans else 0,
        **task_statistics(plans),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", type=Path, required=True, help="task file, list or folder")
    parser.add_argument("--json", type=Path, required=True, help="where to write the plans")
    parser.add_argument("--path-obstacles", choices=("constraints", "constraints_and_objects"),
                        help="override expert.yaml planner.path_obstacles")
    args = parser.parse_args(argv)
    try:
        tasks = read_tasks(args.tasks)
    except TaskError as err:
        print(json.dumps({"error": str(err)}), file=sys.stderr)
        return 2
    cfg = config.expert().planner
    if args.path_obstacles:
        import dataclasses

        cfg = dataclasses.replace(cfg, path_obstacles=args.path_obstacles)
    plans, records = [], []
    for i, task in enumerate(tqdm(tasks, desc="expert", file=sys.stderr)):
        geometry = ea.SceneGeometry(scene_layout(task.scene, task.scene_params), cfg)
        plan = plan_task(task, geometry)
        plans.append(plan)
        records.append({"index": i, "scene": task.scene, "seed": task.seed, **plan.to_dict()})
    summary = {"tasks_file": str(args.tasks), "path_obstacles": cfg.path_obstacles,
               **summarise(plans)}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps({"summary": summary, "plans": records}, indent=1) + "\n")
    print(json.dumps(summary))
    return 0 if len(plans) == summary["feasible"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
