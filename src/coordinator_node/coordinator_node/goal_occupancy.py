"""goal_occupancy --seeds K --json OUT: how often the actor calls a goal occupied that is not.

Every object of a benchmark task is put exactly at its goal (ground truth; the goals keep
``scenes.yaml`` ``object_clearance`` between objects), the cell is perceived, and for each
object the actor's own goal tests are asked about its goal, with the other objects as
perceived: pick-place (``PickPlace.goal_problem``, the carried outline in any of the quarter
turns placing may take; and with ``grasp.goal_slack``'s nearby spots, as ``plan`` tries them)
and push (the footprint moved to the goal's perceived centre, as ``Push.path_problem``
moves it: ``Push.goal_footprint_hit``). Every "occupied"
here is a false refusal: it would hold the object back in an episode however well the
coordinator orders the moves. Writes OUT (JSON: counts per scene and every refusal).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from coordinator_node.benchmark import SCENES


def _check_frame(actor, obs, truth: dict) -> list[dict]:
    """The actor's goal tests for every perceived object at the place it stands."""
    from actor_node import pointcloud as pc
    from actor_node.executor import scenes_for
    from actor_node.footprints import goal_aims, support_under
    from coordinator_node.sim_episode import true_object_of

    constraints = np.concatenate([np.zeros((0, 3))] + [c.points for c in obs.constraints])
    pp, push = actor.pick_place, actor.push
    out = []
    for o in obs.objects:
        _, support, others = scenes_for(constraints, {q.id: q.points for q in obs.objects
                                                      if q.id != o.id})
        settings = actor.motion.cfg.points
        est = pc.estimate(o.points, bottom=support_under(support, pc.estimate(
            o.points, settings=settings)), settings=settings)
        target = np.asarray(o.centroid, dtype=float)
        level = pp.place_support(support, est, target)
        at_goal = pp.goal_problem(est, target, level, others)
        slack = at_goal and all(pp.goal_problem(est, a, level, others) for a in
                                goal_aims(target, pp.cfg.goal_slack)[1:])
        pushed = push.goal_footprint_hit(est, target, others)
        name = true_object_of(o.points, truth)
        out.append({"object": name, "pick_place_at_goal": at_goal,
                    "pick_place_with_slack": at_goal if slack else None, "push": pushed})
    return out


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--seeds", type=int, default=3, help="tasks per scene: seeds 0..K-1")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args(argv)
    from coordinator_node import benchmark
    from sim_bridge.sampler import sample_task
    from sim_bridge.tasks import set_state

    benchmark._setup_worker()
    cell = benchmark._worker["cell"]
    keys = [k.strip() for k in args.scenes.split(",") if k.strip()]
    unknown = [k for k in keys if k not in SCENES]
    if unknown:
        parser.error(f"unknown scenes {unknown}; choose from {list(SCENES)}")
    records, counts = [], {}
    for key in tqdm([(k, s) for k in keys for s in range(args.seeds)], desc="tasks"):
        scene_key, seed = key
        scene, n = SCENES[scene_key]
        cell.renew_world()
        task = sample_task(scene, n, "test", seed=seed)
        cell.load(task, seed)
        set_state(cell.world, task, cell.loaded, "goal")
        obs = cell._perceive()
        c = counts.setdefault(scene_key, {"objects": 0, "pick_place_at_goal": 0,
                                          "pick_place_with_slack": 0, "push": 0,
                                          "frames_miscounted": 0})
        if len(obs.objects) != n:
            c["frames_miscounted"] += 1
            continue
        for rec in _check_frame(cell.actor, obs, cell.true_poses()):
            c["objects"] += 1
            for k in ("pick_place_at_goal", "pick_place_with_slack", "push"):
                c[k] += rec[k] is not None
            if any(rec[k] for k in ("pick_place_at_goal", "push")):
                records.append({"scene": scene_key, "seed": seed, **rec})
    total = {k: sum(c[k] for c in counts.values()) for k in
             ("objects", "pick_place_at_goal", "pick_place_with_slack", "push",
              "frames_miscounted")}
    report = {"seeds": args.seeds, "total": total, "scenes": counts, "refusals": records}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=1))
    print(f"{'scene':<11} objects  pick-place at goal  with slack  push")
    for k, c in {**counts, "all": total}.items():
        print(f"{k:<11} {c['objects']:>7}  {c['pick_place_at_goal']:>18}  "
              f"{c['pick_place_with_slack']:>10}  {c['push']:>4}")
    return report


if __name__ == "__main__":
    main()
