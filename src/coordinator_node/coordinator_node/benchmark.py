"""benchmark --scenes LIST --methods LIST --trials K --seed S --workers W --json OUT

The paper's simulated experiments (Sec. V-A) in our cell: every method runs the same sampled
tasks through the same in-process episode loop (camera -> perception -> coordinator -> actor
on the simulated Panda), scored by ground truth: success = every object within tau at the
end (at most 2N steps), planning cost = push 1 + pick-place 3. Episodes are independent jobs
over worker processes; finished ones are kept in OUT.episodes.jsonl, so a rerun resumes.

Methods available now: hetgnn (ours), gnn, nerp_push (the learned coordinators). The
ground-truth baselines of the paper (model, plan, expert) are still to come (issue 8).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rearrange_common import config

SCENES = {"tabletop-5": ("tabletop", 5), "tabletop-6": ("tabletop", 6),
          "tabletop-7": ("tabletop", 7), "shelf": ("shelf", 6), "bins": ("bins", 6),
          "pantry": ("pantry", 6), "novel": ("novel", 6)}
LEARNED = {"hetgnn": "hetgnn", "gnn": "gnn", "nerp_push": "nerp"}

_worker: dict = {}


def _setup_worker() -> None:
    """One simulated cell, perception and actor per worker process."""
    import torch

    from actor_node.executor import Actor
    from coordinator_node.sim_episode import InProcessCell
    from perception_node.pipeline import Perception
    from sim_bridge.camera import SimCamera
    from sim_bridge.world import SimWorld

    torch.set_num_threads(1)
    world = SimWorld()
    _worker["cell"] = InProcessCell(world, SimCamera(renderer=world.renderer), Perception(),
                                    Actor())
    _worker["policies"] = {}


def _policy(method: str):
    from coordinator_node.policy import LearnedPolicy

    if method not in _worker["policies"]:
        _worker["policies"][method] = LearnedPolicy(LEARNED[method])
    return _worker["policies"][method]


def _episode(job: tuple[str, str, int, int]) -> dict:
    from coordinator_node.sim_episode import run_sim_episode
    from sim_bridge.sampler import sample_task

    scene_key, method, trial, seed = job
    if not _worker:
        _setup_worker()
    scene, n = SCENES[scene_key]
    task = sample_task(scene, n, "test", seed=seed)
    t0 = time.perf_counter()
    try:
        rec = asdict(run_sim_episode(_worker["cell"], task, _policy(method),
                                     config.task().success.tau_m))
    except Exception as err:  # a crashed episode is a failed episode, recorded as such
        rec = {"success": False, "message": f"error: {err!r}", "steps": 0,
               "planning_cost": 0.0, "wall_s": round(time.perf_counter() - t0, 2)}
    return {"scene": scene_key, "method": method, "trial": trial, "seed": seed, **rec}


def summarise(records: list[dict]) -> list[dict]:
    rows = []
    for scene in SCENES:
        for method in sorted({r["method"] for r in records}):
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
                "decision_ms_median": round(float(np.median(
                    [r.get("decision_ms_median", 0.0) for r in eps])), 3),
                "wall_s_mean": round(float(np.mean([r["wall_s"] for r in eps])), 2)})
    return rows


def markdown(rows: list[dict]) -> str:
    methods = sorted({r["method"] for r in rows})
    scenes = [s for s in SCENES if any(r["scene"] == s for r in rows)]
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


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--methods", default=",".join(LEARNED))
    parser.add_argument("--trials", type=int, default=51)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args(argv)
    scenes, methods = args.scenes.split(","), args.methods.split(",")
    for s in scenes:
        if s not in SCENES:
            parser.error(f"unknown scene {s!r} (known: {', '.join(SCENES)})")
    for m in methods:
        if m not in LEARNED:
            parser.error(f"method {m!r} is not available (available: {', '.join(LEARNED)})")
    log = args.json.with_suffix(".episodes.jsonl")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    done = [json.loads(line) for line in log.read_text().splitlines()] if log.is_file() else []
    have = {(r["scene"], r["method"], r["trial"]) for r in done}
    # the same tasks for every method: trial i of a scene uses seed S + i
    jobs = [(s, m, i, args.seed + i) for s in scenes for i in range(args.trials)
            for m in methods if (s, m, i) not in have]
    t0 = time.monotonic()
    with log.open("a") as sink, mp.get_context("spawn").Pool(args.workers) as pool:
        for rec in tqdm(pool.imap_unordered(_episode, jobs), total=len(jobs), desc="episodes"):
            sink.write(json.dumps(rec) + "\n")
            sink.flush()
            done.append(rec)
    rows = summarise([r for r in done if r["scene"] in scenes and r["method"] in methods])
    report = {"scenes": scenes, "methods": methods, "trials": args.trials, "seed": args.seed,
              "wall_s_this_run": round(time.monotonic() - t0, 1), "results": rows}
    args.json.write_text(json.dumps(report, indent=2) + "\n")
    args.json.with_suffix(".md").write_text(markdown(rows) + "\n")
    print(markdown(rows))
    return report


if __name__ == "__main__":
    main()
