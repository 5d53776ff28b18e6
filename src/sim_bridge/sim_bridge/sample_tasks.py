"""Sample rearrangement tasks into task files (docs/tasks.md).

Task i uses seed S + i, so any one task can be regenerated alone from its own ``seed`` field.
``--out`` ending in .json gets a JSON list of tasks; any other path becomes a folder with one
task_NNNN.json per task. The last line printed is a JSON summary (counts, time per task,
rejection rates).

    python -m sim_bridge.sample_tasks --scene shelf --objects 6 --count 51 --seed 0 \
        --out out/shelf_tasks.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

from tqdm import tqdm

from rearrange_common import config
from sim_bridge import scenes
from sim_bridge.sampler import SamplingError, sample_task
from sim_bridge.tasks import Task


def summarise(tasks: list[Task], seconds: float) -> dict:
    """Aggregate the sampler's counts: how many settled configurations were rejected, why."""
    goal_tried = sum(t.meta["sampler"]["goal_configurations_tried"] for t in tasks)
    start_tried = sum(t.meta["sampler"]["start_configurations_tried"] for t in tasks)
    reasons: Counter = Counter()
    draws: Counter = Counter()
    for t in tasks:
        reasons.update(t.meta["sampler"]["configuration_rejections"])
        draws.update(t.meta["sampler"]["draw_rejections"])
    tried = goal_tried + start_tried
    n = max(len(tasks), 1)
    return {
        "tasks": len(tasks), "seconds": round(seconds, 2),
        "seconds_per_task": round(seconds / n, 3),
        "configurations_tried": tried,
        "configuration_rejection_rate": round(1 - 2 * len(tasks) / tried, 3) if tried else 0.0,
        "goal_configurations_per_task": round(goal_tried / n, 2),
        "start_configurations_per_task": round(start_tried / n, 2),
        "objects_redrawn": sum(t.meta["sampler"]["objects_redrawn"] for t in tasks),
        "configuration_rejections": dict(sorted(reasons.items())),
        "draw_rejections": dict(sorted(draws.items())),
    }


def write(tasks: list[Task], out: Path) -> list[str]:
    """Write the tasks as one list (out.json) or one file per task (folder)."""
    if out.suffix == ".json":
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps([t.to_dict() for t in tasks], indent=1) + "\n")
        return [str(out)]
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, t in enumerate(tasks):
        path = out / f"task_{i:04d}.json"
        t.save(path)
        paths.append(str(path))
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", required=True, choices=list(scenes.SCENES))
    parser.add_argument("--objects", type=int, required=True, help="objects per task")
    parser.add_argument("--count", type=int, default=1, help="number of tasks")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first task")
    parser.add_argument("--out", type=Path, required=True, help="FILE.json or a folder")
    parser.add_argument("--object-set", choices=("test", "train"), default="test")
    parser.add_argument("--random-scene", action="store_true",
                        help="draw the scene's dimensions from their ranges (training)")
    args = parser.parse_args(argv)
    if args.objects < 1 or args.count < 1:
        parser.error("--objects and --count must be at least 1")
    config.scenes()  # fail early on a bad config
    tasks: list[Task] = []
    t0 = time.perf_counter()
    for i in tqdm(range(args.count), desc=f"{args.scene} tasks", file=sys.stderr):
        try:
            tasks.append(sample_task(args.scene, args.objects, args.object_set,
                                     args.seed + i, random_scene=args.random_scene))
        except SamplingError as err:
            print(json.dumps({"error": str(err), "task_index": i}), file=sys.stderr)
            return 1
    summary = {"scene": args.scene, "objects": args.objects, "object_set": args.object_set,
               "random_scene": args.random_scene, "seed": args.seed,
               **summarise(tasks, time.perf_counter() - t0)}
    summary["files"] = write(tasks, args.out)[:3]
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
