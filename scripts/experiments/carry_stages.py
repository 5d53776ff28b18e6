"""Where a carried object tips: the actors' pick-place of one test object (evaluate_actors'
one-object tasks and its Evaluator), with the object's up-axis tilt (from its start
orientation, degrees) and height logged after every robot command: the approach, the
grasp, the lift, the carry, the descent, the release, the retreat.

    python scripts/experiments/carry_stages.py --objects mug --scenes tabletop shelf --trials 10

``--centres``: no arm motion; per object, how far each estimate of the centre of mass from
the start view lies from the true one (the footprint rectangle's centre, the visible points'
mean, the completed points' mean, ``pick_place.solid_centre``), horizontal, median and max.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np


class LoggingRobot:
    """Forwards to the evaluator's checked robot; after every command, the object's tilt."""

    def __init__(self, inner, world, body, start_quat) -> None:
        self.inner, self.world, self.body, self.q0 = inner, world, body, start_quat
        self.log: list[tuple[str, float, float]] = []

    def _note(self, what: str) -> None:
        from sim_bridge.tasks import up_turn_deg

        pos, quat = self.world.body_pose(self.body)
        self.log.append((what, round(up_turn_deg(self.q0, quat), 1), round(float(pos[2]), 3)))

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def execute(self, *args):
        out = self.inner.execute(*args)
        self._note(f"move {len(args[0])}")
        return out

    def gripper_move(self, width, speed):
        out = self.inner.gripper_move(width, speed)
        self._note(f"open {width:.3f}")
        return out

    def gripper_grasp(self, *args, **kw):
        out = self.inner.gripper_grasp(*args, **kw)
        self._note("grasp")
        return out


def jobs_for(args, collect_tasks, scene_order) -> list[tuple]:
    """(scene, object, trial, task) for every object and scene asked for: evaluate_actors'
    pick-place tasks of that object, seeded as evaluate_actors seeds each scene."""
    return [(scene, name, j, task) for name in args.objects for scene in args.scenes
            for j, task in enumerate(collect_tasks(scene, args.trials, args.seed * 100000
                                                   + scene_order.index(scene) * 10000, None,
                                                   [name])[0])]


def centre_errors(ev, jobs: list[tuple]) -> int:
    """Horizontal distance (mm) of each centre-of-mass estimate from the true one."""
    from actor_node import pointcloud as pc
    from actor_node.pick_place import solid_centre
    from sim_bridge.tasks import unload_task

    errors: dict[str, dict[str, list[float]]] = {}
    for _scene, name, _j, task in jobs:
        loaded, body, _target, _goal_pts, pts, _cscene = ev._prepare(task)
        truth = np.asarray(ev.world.body_pose(body)[0], dtype=float)[:2]
        est = pc.estimate(pts)
        completed = pc.complete(est, ev.pick.cfg.completion)
        for kind, c in (("rectangle", est.xy), ("visible points", pts.mean(axis=0)),
                        ("completed points", completed.mean(axis=0)),
                        ("solid_centre", solid_centre(completed))):
            errors.setdefault(name, {}).setdefault(kind, []).append(
                1000 * float(np.linalg.norm(np.asarray(c)[:2] - truth)))
        unload_task(ev.world, loaded)
    for name, kinds in errors.items():
        print(f"{name} ({len(next(iter(kinds.values())))} tasks): " + ", ".join(
            f"{k} {np.median(v):.1f} / {np.max(v):.1f} mm" for k, v in kinds.items()))
    ev.world.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", nargs="+", default=["mug"])
    ap.add_argument("--scenes", nargs="+", default=["tabletop"])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    ap.add_argument("--centres", action="store_true",
                    help="only compare the centre-of-mass estimates (no arm motion)")
    args = ap.parse_args(argv)
    from actor_node.evaluate_actors import (
        SCENE_ORDER,
        UPRIGHT_DEG,
        CheckedRobot,
        Evaluator,
        collect_tasks,
    )
    from actor_node.grasping import lever_about_closing
    from sim_bridge.tasks import unload_task, up_turn_deg

    ev = Evaluator(None, "egl")
    jobs = jobs_for(args, collect_tasks, SCENE_ORDER)
    if args.centres:
        return centre_errors(ev, jobs)
    chosen = {}
    plan = ev.pick.plan

    def recording_plan(*a, **kw):
        out = plan(*a, **kw)
        chosen["pose"] = out.candidate.pose
        chosen["estimate"] = out.estimate
        return out

    ev.pick.plan = recording_plan
    rows = []
    for scene, name, j, task in jobs:
        w = ev.world
        loaded, body, target, goal_pts, pts, cscene = ev._prepare(task)
        w.park()
        com0 = np.asarray(w.body_pose(body)[0], dtype=float)
        robot = LoggingRobot(CheckedRobot(w, loaded.scene.body_ids), w, body,
                             w.body_pose(body)[1])
        res = ev.pick.run(robot, pts, target, cscene, np.random.default_rng([args.seed, j]),
                          policy="gsp", goal_points=goal_pts)
        w.settle([body], max_seconds=1.0)
        robot._note("settled")
        d = res.details
        pose = chosen.pop("pose", None)
        est = chosen.pop("estimate", None)
        if pose is not None:
            # gravity's lever about the closing line: the object swings about it like a
            # pendulum when the pads' friction cannot hold the torque
            d["lever_true_mm"] = 1000 * lever_about_closing(pose, com0)
            d["lever_seen_mm"] = 1000 * lever_about_closing(pose, est.centre)
            d["lever_points_mm"] = 1000 * lever_about_closing(pose, est.points.mean(axis=0))
            d["grasp_above_com_mm"] = 1000 * float(pose[2, 3] - com0[2])
        d["closing_tilt_deg"] = float("nan") if pose is None else float(np.degrees(
            np.arcsin(abs(pose[2, 1]))))
        row = {"scene": scene, "object": name, "trial": j, "message": res.message,
               "grasp_tilt_deg": round(d.get("tilt_deg", float("nan")), 1),
               "closing_tilt_deg": round(d["closing_tilt_deg"], 1),
               "lever_true_mm": round(d.get("lever_true_mm", float("nan")), 1),
               "lever_seen_mm": round(d.get("lever_seen_mm", float("nan")), 1),
               "lever_points_mm": round(d.get("lever_points_mm", float("nan")), 1),
               "grasp_above_com_mm": round(d.get("grasp_above_com_mm", float("nan")), 1),
               "grasp_width": round(d.get("grasp_width", float("nan")), 4),
               "held_width": d.get("held_width"),
               "place_turn_deg": round(d.get("place_turn_deg", float("nan")), 1),
               "final_tilt_from_goal": round(up_turn_deg(task.objects[0].goal[3:],
                                                         w.body_pose(body)[1]), 1),
               "error_m": round(ev._error(task, body), 4), "stages": robot.log}
        rows.append(row)
        print(f"{scene} {name} {j}: {res.message[:60]!r} grasp tilt {row['grasp_tilt_deg']} "
              f"closing {row['closing_tilt_deg']} lever {row['lever_true_mm']} / "
              f"{row['lever_seen_mm']} / {row['lever_points_mm']} mm above "
              f"{row['grasp_above_com_mm']} width {row['grasp_width']} turn "
              f"{row['place_turn_deg']} -> tilt {row['final_tilt_from_goal']} "
              f"err {row['error_m']}", flush=True)
        print("    " + "  ".join(f"{a}:{t}@{z}" for a, t, z in robot.log), flush=True)
        unload_task(w, loaded)
    over = sum(r["final_tilt_from_goal"] > UPRIGHT_DEG for r in rows)
    print(f"{over} of {len(rows)} set down over (up axis > {UPRIGHT_DEG:g} deg from the "
          "goal's)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    ev.world.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
