"""benchmark --scenes LIST | --tasks FILE [--objects DIR] --methods LIST --trials K --json OUT

The paper's simulated experiments (Sec. V-A, Tables I-IV) in our cell: every method runs the
same tasks through the same in-process episode loop (camera -> perception -> coordinator ->
actor on the simulated Panda), scored by ground truth: success = every object within tau at
the end (at most 2N planning steps; a step ends when the arm acts or when the actor has
refused every object the policy offered in it, coordinator_node.episode), planning cost =
push 1 + pick-place 3 for every action taken (a decision the actor refuses before moving
costs nothing). Episodes are independent
jobs over worker processes; finished ones are kept in OUT.episodes.jsonl, so a rerun resumes.

Methods, in the paper's column order: model, plan, gnn, nerp_push, hetgnn (ours), expert.
gnn, nerp_push and hetgnn are the learned coordinators (shipped weights); model, plan and
expert are the baselines of coordinator_node.baselines (model and expert read the
simulator's true state, as the paper grants them; plan sees only perception's masks).

Tasks: trial i of a scene is sample_task(scene, N, "test", seed S + i), re-initialised where
the actors could not achieve it (coordinator_node.benchmark_tasks), drawn once into
OUT.tasks/ and the same for every method; or ``--tasks FILE`` (a task file, a JSON list of
tasks or a folder of task files, docs/tasks.md), run as given, one trial per task, its scene
named by the task (``tabletop-5``, ``shelf``, ...). ``--objects DIR`` resolves relative
mesh/URDF paths of those tasks (default: the folder of FILE).

Writes OUT (JSON summary), OUT with .md (the paper's two tables) and .png (success rate and
planning cost per scene and method, matplotlib).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import subprocess
import sys
import time
import traceback
from collections.abc import Iterable
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from coordinator_node.benchmark_tasks import fill_tasks, redraws
from rearrange_common import config

if TYPE_CHECKING:  # the workers import the heavy packages themselves, lazily
    from coordinator_node.episode import Policy
    from sim_bridge.tasks import Task

SCENES = {"tabletop-5": ("tabletop", 5), "tabletop-6": ("tabletop", 6),
          "tabletop-7": ("tabletop", 7), "shelf": ("shelf", 6), "bins": ("bins", 6),
          "pantry": ("pantry", 6), "novel": ("novel", 6)}
LEARNED = {"hetgnn": "hetgnn", "gnn": "gnn", "nerp_push": "nerp"}
METHODS = ("model", "plan", "gnn", "nerp_push", "hetgnn", "expert")  # the paper's columns
PAPER_TRIALS = 51  # trials per scene and method in the paper (Sec. V-A)

PRELOAD = ("torch", "torch_geometric", "pybullet", "scipy.spatial", "cv2",
           "actor_node.executor", "perception_node.pipeline", "coordinator_node.policy",
           "coordinator_node.sim_episode", "sim_bridge.world", "sim_bridge.camera",
           "sim_bridge.sampler", "sim_bridge.tasks")
"""What the episodes' fork server imports once (``episode_pool``): a spawned process spent
~5 s of every episode importing these (7 s beside two trainings)."""


def episode_pool(workers: int, renderer: str | None):
    """A pool that starts one process per episode (``maxtasksperchild=1``: an episode's
    result does not depend on which worker ran what before it), each forked from a server
    that has imported ``PRELOAD`` and done nothing else, so every episode starts from the
    same state without paying for the imports; each then builds its own cell
    (``_setup_worker``, ~1.3 s)."""
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(list(PRELOAD))
    return ctx.Pool(workers, initializer=_setup_worker, initargs=(renderer,),
                    maxtasksperchild=1)

_worker: dict = {}


def _setup_worker(renderer: str | None = None) -> None:
    """One simulated cell, perception and actor per worker process. The camera renders like
    the sim_bridge's (``render.bridge_renderer``) unless told otherwise, so the benchmark's
    perception sees the images the node graph sees."""
    import torch

    from actor_node.executor import Actor
    from coordinator_node.sim_episode import InProcessCell
    from perception_node.pipeline import Perception
    from sim_bridge.camera import SimCamera
    from sim_bridge.world import SimWorld

    torch.set_num_threads(1)
    world = SimWorld(renderer=renderer or config.sim().render.bridge_renderer)
    _worker["cell"] = InProcessCell(world, SimCamera(renderer=world.renderer), Perception(),
                                    Actor())
    _worker["policies"] = {}


def _policy(method: str, task: Task, seed: int) -> Policy:
    """The learned coordinators are loaded once per worker; a baseline is made per episode
    (Plan keeps its sequence, Model its random stream)."""
    if method not in LEARNED:
        from coordinator_node.baselines import make_baseline

        return make_baseline(method, _worker["cell"], task, seed)
    from coordinator_node.policy import LearnedPolicy

    if method not in _worker["policies"]:
        _worker["policies"][method] = LearnedPolicy(LEARNED[method])
    return _worker["policies"][method]


def _episode(job: tuple[str, str, int, int, dict | str]) -> dict:
    """One episode of the task dict, or, where the task's draw failed, a failed episode
    that carries the sampler's error."""
    from coordinator_node.sim_episode import run_sim_episode
    from perception_node.pipeline import Perception
    from sim_bridge.sampler import SamplingError
    from sim_bridge.tasks import Task

    scene_key, method, trial, seed, task_dict = job
    if not _worker:
        _setup_worker()
    # The pool gives every episode a new process (``maxtasksperchild=1``). Within one
    # process an episode depended on those run before it: with one simulator client, the
    # same task, seed and code went another way from its fourth action; with a new client
    # and a new Perception per episode, still from its first (bins task 1, seed 1: its first
    # push took 4 pushes in one run and 5 in the next, as the workers took the tasks in
    # another order). These two stay for a caller that runs several in one process.
    _worker["cell"].renew_world()
    _worker["cell"].perception = Perception()
    t0 = time.perf_counter()
    try:
        if isinstance(task_dict, str):
            raise SamplingError(task_dict)
        task = Task.from_dict(task_dict)
        policy = _policy(method, task, seed)
        rec = asdict(run_sim_episode(_worker["cell"], task, policy,
                                     config.task().success.tau_m, seed=seed))
        if hasattr(policy, "history"):  # a baseline's reasons, step by step
            rec["extra"]["choices"] = policy.history
    except Exception as err:  # a crashed episode is a failed episode, recorded as such
        rec = {"success": False, "message": f"error: {err!r}", "steps": 0,
               "planning_cost": 0.0, "wall_s": round(time.perf_counter() - t0, 2),
               "traceback": traceback.format_exc(limit=-8)}
    return {"scene": scene_key, "method": method, "trial": trial, "seed": seed, **rec}


def git_commit() -> str:
    """The checkout's short commit (with "+dirty" for uncommitted changes), "unknown" outside
    git: a results table names the code that made it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                              timeout=10, cwd=Path(__file__).resolve().parent).stdout.strip()
    try:
        head = git("rev-parse", "--short", "HEAD")
        return head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no")
                       else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def scene_key(task: Task) -> str:
    """The benchmark's name for a task's scene: a SCENES key where one fits, else
    ``scene-N``."""
    n = len(task.objects)
    for key, (scene, count) in SCENES.items():
        if (scene, count) == (task.scene, n):
            return key
    return f"{task.scene}-{n}"


def resolve_paths(task: Task, folder: Path) -> Task:
    """The task with relative mesh/URDF paths taken relative to ``folder`` (where they
    exist there), so that worker processes need no working directory."""
    from sim_bridge.objects import ObjectSpec
    from sim_bridge.tasks import TaskObject

    objects = []
    for o in task.objects:
        path = o.spec.path
        if path and not Path(path).is_absolute() and (folder / path).is_file():
            spec = ObjectSpec.from_dict({**o.spec.to_dict(), "path": str(folder / path)})
            o = TaskObject(o.id, spec, o.start, o.goal, o.start_surface, o.goal_surface)
        objects.append(o)
    task.objects = objects
    return task


def _scene_order(keys: Iterable[str]) -> list[str]:
    """SCENES order first (the paper's tables), then any other scene keys by name."""
    keys = set(keys)
    return [s for s in SCENES if s in keys] + sorted(keys - set(SCENES))


def _method_order(names: Iterable[str]) -> list[str]:
    """The paper's column order first, then any other method names."""
    names = set(names)
    return [m for m in METHODS if m in names] + sorted(names - set(METHODS))


def summarise(records: list[dict]) -> list[dict]:
    rows = []
    for scene in _scene_order(r["scene"] for r in records):
        for method in _method_order(r["method"] for r in records):
            eps = [r for r in records if r["scene"] == scene and r["method"] == method]
            if not eps:
                continue
            ok = [r for r in eps if r["success"]]
            rows.append({
                "scene": scene, "method": method, "trials": len(eps),
                "success_rate": round(len(ok) / len(eps), 4),
                "planning_cost": round(float(np.mean([r["planning_cost"] for r in eps])), 3),
                "planning_cost_successful": round(float(np.mean(
                    [r["planning_cost"] for r in ok])), 3) if ok else None,
                "steps": round(float(np.mean([r["steps"] for r in eps])), 2),
                "refused": round(float(np.mean([r.get("refused", 0) for r in eps])), 2),
                "decision_ms_median": round(float(np.median(
                    [r.get("decision_ms_median", 0.0) for r in eps])), 3),
                "wall_s_mean": round(float(np.mean([r["wall_s"] for r in eps])), 2)})
    return rows


def markdown(rows: list[dict]) -> str:
    methods = _method_order(r["method"] for r in rows)
    scenes = _scene_order(r["scene"] for r in rows)
    cell = {(r["scene"], r["method"]): r for r in rows}
    out = []
    for title, key, fmt in (("Success rate (%)", "success_rate", lambda v: f"{100 * v:.2f}"),
                            ("Planning cost (# actions)", "planning_cost", lambda v: f"{v:.2f}")):
        out += [f"### {title}", "", "| | " + " | ".join(methods) + " |",
                "|---" * (len(methods) + 1) + "|"]
        for s in scenes:
            vals = [fmt(cell[(s, m)][key]) if (s, m) in cell else "" for m in methods]
            out.append(f"| {s} | " + " | ".join(vals) + " |")
        out.append("")
    return "\n".join(out)


def plot(rows: list[dict], path: Path, title: str = "") -> None:
    """Success rate and planning cost per scene (groups) and method (bars), as a PNG: the
    paper's Tables I-IV at a glance. Drawn on a bare Figure (no pyplot state, no display)."""
    from matplotlib.figure import Figure

    methods = _method_order(r["method"] for r in rows)
    scenes = _scene_order(r["scene"] for r in rows)
    cell = {(r["scene"], r["method"]): r for r in rows}
    fig = Figure(figsize=(max(7.0, 2.2 * len(scenes) + 3.0), 3.8), layout="constrained")
    axes = fig.subplots(1, 2)
    x = np.arange(len(scenes))
    width = 0.8 / max(len(methods), 1)
    for ax, key, label, scale in ((axes[0], "success_rate", "success rate (%)", 100.0),
                                  (axes[1], "planning_cost", "planning cost (# actions)", 1.0)):
        for k, method in enumerate(methods):
            vals = [scale * cell[(s, method)][key] if (s, method) in cell else np.nan
                    for s in scenes]
            bars = ax.bar(x + (k - (len(methods) - 1) / 2) * width, vals, width, label=method)
            ax.bar_label(bars, fmt="%.3g", fontsize="x-small")  # a 0 % bar has no height
        ax.set_xticks(x, scenes)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 100)
    axes[1].legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=120)


def _task_items(args: argparse.Namespace, parser: argparse.ArgumentParser
                ) -> list[tuple[str, int, int, dict]]:
    """(scene key, trial, seed, task dict) of every task in --tasks, trial = its index among
    its scene's tasks (at most --trials per scene)."""
    from sim_bridge.expert_cli import read_tasks
    from sim_bridge.tasks import TaskError

    if args.objects is not None and not args.objects.is_dir():
        parser.error(f"--objects {str(args.objects)!r} is not a folder")
    try:
        tasks = read_tasks(args.tasks)
    except TaskError as err:
        parser.error(str(err))
    if not tasks:
        parser.error(f"--tasks {str(args.tasks)!r} holds no tasks")
    folder = args.objects or (args.tasks if args.tasks.is_dir() else args.tasks.parent)
    items, count = [], {}
    for task in tasks:
        key = scene_key(task)
        trial = count.get(key, 0)
        count[key] = trial + 1
        if args.trials is None or trial < args.trials:
            seed = task.seed if task.seed is not None else trial
            items.append((key, trial, seed, resolve_paths(task, folder).to_dict()))
    return items


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--tasks", type=Path, help="task file, list or folder (docs/tasks.md) "
                        "instead of sampling: one trial per task; overrides --scenes")
    parser.add_argument("--objects", type=Path, help="folder for the relative mesh/URDF "
                        "paths of --tasks (default: the tasks' folder)")
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--trials", type=int, default=None,
                        help=f"trials per scene (default {PAPER_TRIALS}; with --tasks: "
                        "every task)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--renderer", choices=["egl", "tiny"], default=None,
                        help="camera renderer (default: sim.yaml render.bridge_renderer, "
                        "as the sim_bridge node)")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args(argv)
    methods = args.methods.split(",")
    for m in methods:
        if m not in METHODS:
            parser.error(f"method {m!r} is not available (available: {', '.join(METHODS)})")
    if args.trials is not None and args.trials < 1:
        parser.error("--trials must be at least 1")
    if args.tasks is not None:
        items = _task_items(args, parser)
    else:
        for s in args.scenes.split(","):
            if s not in SCENES:
                parser.error(f"unknown scene {s!r} (known: {', '.join(SCENES)})")
        # the same tasks for every method: trial i of a scene uses seed S + i. Trial-major,
        # so a run stopped part-way (it resumes) has as many trials of every scene.
        items = [(s, i, args.seed + i, None) for i in range(args.trials or PAPER_TRIALS)
                 for s in args.scenes.split(",")]
    scenes = _scene_order(s for s, _, _, _ in items)
    log = args.json.with_suffix(".episodes.jsonl")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    done = [json.loads(line) for line in log.read_text().splitlines()] if log.is_file() else []
    have = {(r["scene"], r["method"], r["trial"], r["seed"]) for r in done}
    t0 = time.monotonic()
    pending = [it for it in items if any((it[0], m, it[1], it[2]) not in have for m in methods)]
    if args.tasks is None and pending:  # drawn once, shared by every method's episode
        pending = fill_tasks(pending, SCENES, args.json.with_suffix(".tasks"), args.workers)
    jobs = [(s, m, i, seed, task) for s, i, seed, task in pending for m in methods
            if (s, m, i, seed) not in have]
    commit = git_commit()  # the code the workers load now (a commit made mid-run is not it)
    if jobs:
        with log.open("a") as sink, episode_pool(args.workers, args.renderer) as pool:
            for rec in tqdm(pool.imap_unordered(_episode, jobs), total=len(jobs),
                            desc="episodes"):
                rec["commit"] = commit
                sink.write(json.dumps(rec) + "\n")
                sink.flush()
                done.append(rec)
    wanted = {(s, i, seed) for s, i, seed, _ in items}
    used = [r for r in done if (r["scene"], r["trial"], r["seed"]) in wanted
            and r["method"] in methods]
    rows = summarise(used)
    # a resumed run's episodes may come from several commits: all of them are named
    commits = sorted({r.get("commit", "unknown") for r in used}) or [commit]
    trials = args.trials if args.trials is not None or args.tasks else PAPER_TRIALS
    report = {"scenes": scenes, "methods": methods, "trials": trials,
              "tasks": None if args.tasks is None else str(args.tasks), "seed": args.seed,
              "workers": args.workers, "commit": ",".join(commits),
              "command": "python -m coordinator_node.benchmark " + " ".join(
                  sys.argv[1:] if argv is None else argv),
              "wall_s_this_run": round(time.monotonic() - t0, 1),
              "unachievable_redraws": None if args.tasks else redraws(
                  items, args.json.with_suffix(".tasks")),
              "results": rows}
    args.json.write_text(json.dumps(report, indent=2) + "\n")
    args.json.with_suffix(".md").write_text(markdown(rows) + "\n")
    n_trials = sorted({r["trials"] for r in rows})
    plot(rows, args.json.with_suffix(".png"),
         f"{'/'.join(map(str, n_trials))} trials per scene and method")
    print(markdown(rows))
    return report


if __name__ == "__main__":
    main()
