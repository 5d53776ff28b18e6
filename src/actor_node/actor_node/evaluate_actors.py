"""Evaluate the low-level actors in-process on SimWorld:
``evaluate_actors --trials K --seed S --json OUT``.

For every scene (tabletop, shelf, bins, pantry, novel) it samples one-object tasks with TEST
objects (sim_bridge.sampler) until it has K pick-place trials (the object graspable at its
start) and K push trials (a direct path: same level, no constraint in the way, judged on the
scene's true geometry as the expert does). Each trial renders the goal and the start image,
back-projects the depth of the object's pixels (the simulator's mask stands in for
perception) and of the constraint pixels, and runs the actor on what it sees: pick-place with
the GSP's best candidate, then, from the same saved state, with a random feasible candidate;
push with the closed loop observing a fresh image after every segment. Success is ground
truth: the object's position within tau of its goal. Every trajectory is re-checked against
the limits before it reaches the simulator, and every physics step of commanded motion is
scanned for contacts between the robot and the constraint bodies.

The work is cut into (scene, kind) jobs spread over ``--workers`` processes, and every
finished trial is saved beside the JSON (``OUT.parts/KEY/``, KEY a digest of the seed, the
trial count, the GSP weights, the renderer and the config files): a rerun of the same command
reuses them, so a long run killed part way is finished by running it again.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from actor_node.sim_observe import OBSERVATION_NOTE

SCENE_ORDER = ("tabletop", "shelf", "bins", "pantry", "novel")
UPRIGHT_DEG = 30.0  # a pick-place whose object's up axis ends further from its goal's is "over"


class CheckedRobot:
    """SimRobot wrapper: an independent limit check of every trajectory, and contact
    monitoring of robot vs constraint bodies during commanded motion."""

    def __init__(self, world, constraint_bodies: list[int]) -> None:
        from actor_node.robot import SimRobot

        self.world = world
        self.bodies = list(constraint_bodies)
        self.inner = SimRobot(world, monitor=self._contacts)
        self.violations = 0
        self.contact_steps = 0
        self.contact_pairs: set[str] = set()

    def _contacts(self) -> None:
        import pybullet as p

        for b in self.bodies:
            pts = p.getContactPoints(bodyA=self.world.robot, bodyB=b,
                                     physicsClientId=self.world.client)
            hits = [c for c in pts if c[8] < 0.0]
            if hits:
                self.contact_steps += 1
                self.contact_pairs.add(f"link {hits[0][3]} - body {b}")

    def joint_positions(self):
        return self.inner.joint_positions()

    def gripper_width(self):
        return self.inner.gripper_width()

    def execute(self, times, q, qd, qdd):
        from rearrange_common.limits import check_trajectory

        if check_trajectory(times, q, qd, qdd, robot=self.world.cell.robot, jerk=True):
            self.violations += 1
        return self.inner.execute(times, q, qd, qdd)

    def gripper_move(self, width, speed):
        return self.inner.gripper_move(width, speed)

    def gripper_grasp(self, width, speed, force, epsilon_inner, epsilon_outer):
        return self.inner.gripper_grasp(width, speed, force, epsilon_inner, epsilon_outer)

    @property
    def sim_seconds(self) -> float:
        return self.inner.sim_seconds


def collect_tasks(scene: str, k: int, seed: int, push_filter,
                  objects: Sequence[str] = ()) -> tuple[list, list, int]:
    """K graspable (pick-place) and K direct-path (push) one-object test tasks; with
    ``objects``, only tasks whose object is one of these test objects (an actor change
    aimed at one object is measured on that object, not on a tenth of the trials);
    ``push_filter`` None: pick-place tasks only."""
    from sim_bridge import objects as ob
    from sim_bridge.sampler import SamplingError, sample_task

    picks, pushes, tried = [], [], 0
    s = seed
    limit = 40 * k * (1 if not objects else 20)
    want_pushes = k if push_filter is not None else 0
    while (len(picks) < k or len(pushes) < want_pushes) and tried < limit:
        tried += 1
        s += 1
        try:
            task = sample_task(scene, 1, "test", seed=s)
        except SamplingError:
            continue
        o = task.objects[0]
        if objects and o.spec.name not in objects:
            continue
        if len(picks) < k and ob.is_graspable(o.spec, o.start[3:]):
            picks.append(task)
        elif len(pushes) < want_pushes and push_filter(task):
            pushes.append(task)
    return picks, pushes, tried


class Evaluator:
    """One SimWorld, camera, actors; runs trials and aggregates the figures."""

    def __init__(self, gsp_path: str | None, renderer: str) -> None:
        from actor_node.gsp import GraspStabilityPredictor, model_path
        from actor_node.motion import Motion
        from actor_node.pick_place import PickPlace
        from actor_node.pushing import Push
        from actor_node.sim_observe import SimObserver
        from rearrange_common import config
        from sim_bridge.camera import SimCamera
        from sim_bridge.world import SimWorld

        self.world = SimWorld(renderer=renderer)
        cam = config.cell().camera
        self.observer = SimObserver(self.world, SimCamera(cam, renderer=renderer))
        half = dataclasses.replace(cam, width=cam.width // 2, height=cam.height // 2,
                                   fx=cam.fx / 2, fy=cam.fy / 2, cx=cam.cx / 2, cy=cam.cy / 2)
        self.loop_observer = SimObserver(self.world, SimCamera(half, renderer=renderer))
        self.motion = Motion()
        self.gsp_file = str(gsp_path or model_path())
        self.gsp = GraspStabilityPredictor.load(self.gsp_file)
        self.pick = PickPlace(self.motion, self.gsp)
        self.push = Push(self.motion)
        self.tau = config.task().success.tau_m

    def _prepare(self, task):
        """Load the task, look at the goal then at the start; (bodies, target, goal points,
        start points, constraint scene)."""
        from actor_node import pointcloud as pc
        from actor_node.collision import ConstraintScene
        from sim_bridge.tasks import load_task, set_state

        w, obs = self.world, self.observer
        loaded = load_task(w, task, "goal")
        body = loaded[task.objects[0].id]
        w.park()
        goal_frame = obs.frame()
        goal_pts = obs.points(goal_frame, [body])
        set_state(w, task, loaded, "start")
        w.park()
        frame = obs.frame()
        pts = obs.points(frame, [body])
        cons = np.concatenate([obs.points(goal_frame, loaded.scene.body_ids),
                               obs.points(frame, loaded.scene.body_ids)])
        scene = ConstraintScene.from_points(cons)
        target = pc.estimate(goal_pts).centre
        return loaded, body, target, goal_pts, pts, scene

    def _error(self, task, body) -> float:
        pos = self.world.body_pose(body)[0]
        return float(np.linalg.norm(pos - np.asarray(task.objects[0].goal[:3])))

    def _tilt(self, task, body) -> float:
        """Degrees between the object's up axis now and in its goal pose (the success
        test reads positions only: a mug set down on its side within tau counts)."""
        from sim_bridge.tasks import up_turn_deg

        return up_turn_deg(task.objects[0].goal[3:], self.world.body_pose(body)[1])

    def pick_trial(self, task, rng_seed: list[int]) -> dict:
        import pybullet as p

        from sim_bridge.tasks import unload_task

        w = self.world
        loaded, body, target, goal_pts, pts, scene = self._prepare(task)
        state = p.saveState(physicsClientId=w.client)
        out = {"scene": task.scene, "object": task.objects[0].spec.name,
               "start_surface": task.objects[0].start_surface,
               "goal_surface": task.objects[0].goal_surface}
        for policy in ("gsp", "random"):
            p.restoreState(state, physicsClientId=w.client)
            w.park()
            robot = CheckedRobot(w, loaded.scene.body_ids)
            rng = np.random.default_rng(rng_seed)
            t0 = time.perf_counter()
            res = self.pick.run(robot, pts, target, scene, rng, policy=policy,
                                goal_points=goal_pts)
            wall = time.perf_counter() - t0
            w.settle([body], max_seconds=1.0)
            err = self._error(task, body)
            tilt = self._tilt(task, body)
            out[policy] = {"success": err <= self.tau, "error_m": round(err, 4),
                           "tilt_deg": round(tilt, 1), "upright": tilt <= UPRIGHT_DEG,
                           "actor_success": res.success, "message": res.message,
                           "phase": res.phase, "planning_s": res.planning_seconds,
                           "execution_wall_s": res.execution_seconds,
                           "execution_sim_s": robot.sim_seconds, "wall_s": wall,
                           "limit_violations": robot.violations,
                           "constraint_contact_steps": robot.contact_steps,
                           "contacts": sorted(robot.contact_pairs),
                           "details": _jsonable(res.details)}
        p.removeState(state, physicsClientId=w.client)
        unload_task(w, loaded)
        return out

    def push_trial(self, task, rng_seed: list[int]) -> dict:
        from sim_bridge.tasks import unload_task

        w = self.world
        loaded, body, target, goal_pts, _, scene = self._prepare(task)
        frame = self.loop_observer.frame()
        pts = self.loop_observer.points(frame, [body])
        robot = CheckedRobot(w, loaded.scene.body_ids)
        rng = np.random.default_rng(rng_seed)
        t0 = time.perf_counter()
        res = self.push.run(robot, self.loop_observer.observe(body), target, scene, rng,
                            goal_points=goal_pts, points=pts)
        wall = time.perf_counter() - t0
        w.settle([body], max_seconds=1.0)
        err = self._error(task, body)
        out = {"scene": task.scene, "object": task.objects[0].spec.name,
               "surface": task.objects[0].start_surface, "success": err <= self.tau,
               "error_m": round(err, 4), "actor_success": res.success,
               "message": res.message, "planning_s": res.planning_seconds,
               "execution_wall_s": res.execution_seconds, "execution_sim_s": robot.sim_seconds,
               "wall_s": wall, "limit_violations": robot.violations,
               "constraint_contact_steps": robot.contact_steps,
               "contacts": sorted(robot.contact_pairs), "details": _jsonable(res.details)}
        unload_task(w, loaded)
        return out


def _jsonable(d: dict) -> dict:
    return {k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in d.items()}


def _rate(xs: list[bool]) -> float | None:
    return round(float(np.mean(xs)), 4) if xs else None


def _upright(runs) -> float | None:
    """The share of pick-places that left the object upright (trials recorded before the
    tilt was measured are left out)."""
    return _rate([r["upright"] for r in runs if "upright" in r])


def per_object(picks: list[dict]) -> dict[str, dict]:
    """GSP pick-place trials, success and upright share per test object."""
    out = {}
    for name in sorted({t["object"] for t in picks}):
        runs = [t["gsp"] for t in picks if t["object"] == name]
        tilts = [r["tilt_deg"] for r in runs if "tilt_deg" in r]
        out[name] = {"trials": len(runs), "success": _rate([r["success"] for r in runs]),
                     "upright": _upright(runs),
                     "tilt_deg_max": max(tilts) if tilts else None}
    return out


def summarise(picks: list[dict], pushes: list[dict], ik_times: list[float],
              traj_times: list[float], meta: dict) -> dict:
    gsp = [t["gsp"] for t in picks]
    rnd = [t["random"] for t in picks]
    per_scene = {}
    for scene in SCENE_ORDER:
        sp = [t for t in picks if t["scene"] == scene]
        su = [t for t in pushes if t["scene"] == scene]
        per_scene[scene] = {
            "pick_place_trials": len(sp),
            "pick_place_success": _rate([t["gsp"]["success"] for t in sp]),
            "random_candidate_pick_place_success": _rate([t["random"]["success"] for t in sp]),
            "pick_place_upright": _upright(t["gsp"] for t in sp),
            "push_trials": sum(1 for t in su if t["pusher_fits"]),
            "push_success": _rate([t["success"] for t in su if t["pusher_fits"]]),
            "push_trials_direct_path": len(su),
            "push_success_direct_path": _rate([t["success"] for t in su])}
    runs = gsp + rnd + pushes
    ok = [r for r in gsp if r["actor_success"]]
    return {
        **meta,
        "observation": OBSERVATION_NOTE,
        "pick_place_trials": len(picks),
        "pick_place_success": _rate([r["success"] for r in gsp]),
        "random_candidate_pick_place_success": _rate([r["success"] for r in rnd]),
        "pick_place_upright": _upright(gsp),
        "upright_note": f"GSP pick-places whose object's up axis ends within {UPRIGHT_DEG:g} "
                        "degrees of its goal's (not counted by success, which reads positions)",
        "per_object": per_object(picks),
        "gsp_minus_random_points": None if not picks else round(
            100 * (np.mean([r["success"] for r in gsp]) - np.mean([r["success"] for r in rnd])),
            1),
        "push_trials": sum(1 for r in pushes if r["pusher_fits"]),
        "push_success": _rate([r["success"] for r in pushes if r["pusher_fits"]]),
        "push_note": ("push trials: a direct path on the true geometry (the expert's "
                      "criterion) and room for the closed hand behind the object at the "
                      "path's start, middle and end; *_direct_path counts all direct-path "
                      "trials, including those no pusher pose fits"),
        "push_trials_direct_path": len(pushes),
        "push_success_direct_path": _rate([r["success"] for r in pushes]),
        "limit_violations": int(sum(r["limit_violations"] for r in runs)),
        "constraint_collisions": int(sum(1 for r in runs if r["constraint_contact_steps"])),
        "constraint_contact_steps": int(sum(r["constraint_contact_steps"] for r in runs)),
        "ik_ms_median": round(1000 * float(np.median(ik_times)), 3) if ik_times else None,
        "ik_calls": len(ik_times),
        "trajectory_ms_median": round(1000 * float(np.median(traj_times)), 3)
        if traj_times else None,
        "trajectory_generations": len(traj_times),
        "pick_place_time": None if not ok else {
            "planning_wall_s_median": round(float(np.median([r["planning_s"] for r in ok])), 3),
            "planning_sim_s": 0.0,
            "execution_wall_s_median": round(float(np.median(
                [r["execution_wall_s"] for r in ok])), 3),
            "execution_sim_s_median": round(float(np.median(
                [r["execution_sim_s"] for r in ok])), 3),
            "note": "successful GSP pick-places; planning takes no simulated time"},
        "per_scene": per_scene,
        "pick_place": picks, "push": pushes,
    }


def print_table(summary: dict) -> None:
    rows = [("scene", "pick-place (GSP)", "upright (GSP)", "pick-place (random)", "push",
             "push (direct path)")]

    def f(v, n):
        return "-" if v is None else f"{100 * v:.0f}% of {n}"

    for scene, s in summary["per_scene"].items():
        rows.append((scene, f(s["pick_place_success"], s["pick_place_trials"]),
                     f(s.get("pick_place_upright"), s["pick_place_trials"]),
                     f(s["random_candidate_pick_place_success"], s["pick_place_trials"]),
                     f(s["push_success"], s["push_trials"]),
                     f(s["push_success_direct_path"], s["push_trials_direct_path"])))
    n = summary["pick_place_trials"]
    rows.append(("all", f(summary["pick_place_success"], n),
                 f(summary.get("pick_place_upright"), n),
                 f(summary["random_candidate_pick_place_success"], n),
                 f(summary["push_success"], summary["push_trials"]),
                 f(summary["push_success_direct_path"], summary["push_trials_direct_path"])))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    print(f"limit violations {summary['limit_violations']}, constraint collisions "
          f"{summary['constraint_collisions']}, IK median {summary['ik_ms_median']} ms, "
          f"trajectory median {summary['trajectory_ms_median']} ms")
    objects = summary.get("per_object", {})
    if objects:
        print("pick-place (GSP) per object: " + ", ".join(
            f"{k} {f(v['success'], v['trials'])} placed, {f(v['upright'], v['trials'])} "
            "upright" for k, v in objects.items()))
    if summary["pick_place_time"]:
        t = summary["pick_place_time"]
        print(f"pick-place: planning {t['planning_wall_s_median']} s wall, execution "
              f"{t['execution_sim_s_median']} s simulated / {t['execution_wall_s_median']} s "
              "wall (medians)")


def _pushable(task) -> bool:
    """The expert's criterion on the scene's true geometry: same level, a direct path."""
    from actor_node import achievability as ach

    o = task.objects[0]
    if o.start_surface != o.goal_surface:
        return False
    return ach.push_planner().path_problem(ach.true_estimate(o), np.asarray(o.goal[:2]),
                                           ach.constraint_scene(task)) is None


def _pusher_fits(task) -> tuple[bool, str]:
    """On the true geometry: can the closed hand stand behind the object at the path's
    start, middle and end (some pusher mode, IK and no constraint contact)?"""
    from actor_node import achievability as ach
    from rearrange_common import config

    o = task.objects[0]
    mode, why = ach.push_planner().choose_mode(ach.true_estimate(o), np.asarray(o.goal[:2]),
                                               ach.constraint_scene(task),
                                               np.random.default_rng(0), config.sim().arm.park)
    return mode is not None, why


def run_key(seed: int, trials: int, gsp_file: str, renderer: str,
            objects: Sequence[str] = ()) -> str:
    """What a finished trial depends on: the seed, the trial count (the task sampler draws
    per scene from it), the objects the tasks are restricted to, the GSP weights, the
    renderer and every config file. Checkpointed trials are reused only under the same key."""
    from rearrange_common import config

    h = hashlib.sha1(json.dumps([seed, trials, renderer, *([sorted(objects)] if objects
                                                            else [])]).encode())
    h.update(Path(gsp_file).read_bytes())
    for f in sorted(config.config_dir().glob("*.yaml")):
        h.update(f.name.encode() + f.read_bytes())
    return h.hexdigest()[:12]


def _part_path(parts: Path, scene: str, kind: str, j: int) -> Path:
    return parts / f"{scene}-{kind}-{j:03d}.json"


def _save_part(path: Path, record: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(record, default=_default))
    tmp.replace(path)  # atomic: a killed run leaves whole trials or none


def run_scene(scene: str, index: int, trials: int, seed: int, gsp: str | None,
              renderer: str, kind: str, parts: str, objects: Sequence[str] = (),
              position: int = 0) -> dict:
    """One scene's trials of one kind ("pick" or "push") in this process (a worker when
    --workers > 1); each finished trial is saved under ``parts`` and reused on a rerun."""
    from tqdm import tqdm

    parts_dir = Path(parts)
    picks, pushes, tried = collect_tasks(scene, trials, seed * 100000 + index * 10000,
                                         _pushable, objects)
    tasks = picks if kind == "pick" else pushes
    records = [None] * len(tasks)
    for j in range(len(tasks)):
        f = _part_path(parts_dir, scene, kind, j)
        if f.exists():
            records[j] = json.loads(f.read_text())
    ev = None
    with tqdm(total=len(tasks), initial=sum(r is not None for r in records),
              desc=f"{scene} {kind}", unit="trial", file=sys.stdout, position=position) as bar:
        for j, task in enumerate(tasks):
            if records[j] is not None:
                continue
            if ev is None:
                ev = Evaluator(gsp, renderer)
            n_ik, n_traj = len(ev.motion.kin.timings), len(ev.motion.traj.timings)
            if kind == "pick":
                trial = ev.pick_trial(task, [seed, index, j, 0])
            else:
                trial = ev.push_trial(task, [seed, index, j, 1])
                trial["pusher_fits"], trial["pusher_problem"] = _pusher_fits(task)
            records[j] = {"trial": trial,
                          "ik_times": list(ev.motion.kin.timings[n_ik:]),
                          "traj_times": list(ev.motion.traj.timings[n_traj:])}
            _save_part(_part_path(parts_dir, scene, kind, j), records[j])
            bar.update(1)
    if ev is not None:
        ev.world.close()
    return {"scene": scene, "kind": kind, "sampled": tried,
            "trials": [r["trial"] for r in records],
            "ik_times": [t for r in records for t in r["ik_times"]],
            "traj_times": [t for r in records for t in r["traj_times"]]}


def main(argv: list[str] | None = None) -> int:
    from actor_node.gsp import model_path

    ap = argparse.ArgumentParser(prog="evaluate_actors", description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, required=True,
                    help="pick-place and push trials per scene")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", required=True, help="output JSON file")
    ap.add_argument("--scenes", nargs="+", default=list(SCENE_ORDER), choices=SCENE_ORDER)
    ap.add_argument("--gsp", default=None, help="GSP weights (default: the shipped model)")
    ap.add_argument("--renderer", default="egl", choices=("tiny", "egl"),
                    help="egl is ~3x faster than tiny for the closed-loop views")
    ap.add_argument("--workers", type=int, default=1,
                    help="scene x kind jobs run in parallel processes")
    ap.add_argument("--objects", nargs="+", default=[], metavar="NAME",
                    help="only tasks with these test objects (e.g. mug)")
    args = ap.parse_args(argv)
    if args.trials < 1 or args.workers < 1:
        ap.error("--trials and --workers must be >= 1")
    from sim_bridge import objects as ob

    names = sorted(o.name for o in ob.test_objects())
    unknown = sorted(set(args.objects) - set(names))
    if unknown:
        ap.error(f"--objects: {', '.join(unknown)} not among the test objects "
                 f"({', '.join(names)})")
    t0 = time.time()
    gsp_file = str(args.gsp or model_path())
    key = run_key(args.seed, args.trials, gsp_file, args.renderer, args.objects)
    out = Path(args.json)
    parts = out.with_suffix(".parts") / key
    parts.mkdir(parents=True, exist_ok=True)
    print(f"evaluate_actors: {args.trials} pick-place + {args.trials} push trials per scene "
          f"in {', '.join(args.scenes)} (seed {args.seed}, {args.workers} worker(s)); "
          f"finished trials are kept in {parts} and reused by a rerun", flush=True)
    # Pick-place trials take about twice as long as pushes: they go first, so that the
    # pushes fill in the end of the run on both workers.
    jobs = [(scene, SCENE_ORDER.index(scene), args.trials, args.seed, gsp_file,
             args.renderer, kind, str(parts), args.objects)
            for kind in ("pick", "push") for scene in args.scenes]
    if args.workers == 1:
        results = [run_scene(*job) for job in jobs]
    else:
        from concurrent.futures import ProcessPoolExecutor
        from multiprocessing import get_context

        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
            futures = [pool.submit(run_scene, *job, k % args.workers)
                       for k, job in enumerate(jobs)]
            results = [f.result() for f in futures]
    picks = [t for r in results if r["kind"] == "pick" for t in r["trials"]]
    pushes = [t for r in results if r["kind"] == "push" for t in r["trials"]]
    meta = {"command": " ".join(["evaluate_actors", *(argv if argv is not None
                                                        else sys.argv[1:])]),
            "seed": args.seed, "trials_per_scene": args.trials, "scenes": args.scenes,
            "objects": args.objects or "all test objects",
            "tasks_sampled": {r["scene"]: r["sampled"] for r in results},
            "gsp": gsp_file, "renderer": args.renderer, "run_key": key,
            "wall_seconds": round(time.time() - t0, 1),
            "wall_seconds_note": "this invocation only; trials reused from a checkpoint "
                                 "cost nothing here"}
    summary = summarise(picks, pushes, [t for r in results for t in r["ik_times"]],
                        [t for r in results for t in r["traj_times"]], meta)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=1, default=_default) + "\n")
    trials = out.with_suffix(".trials.json")  # every trial, for finding out why one failed
    trials.write_text(json.dumps({"pick_place": picks, "push": pushes}, indent=1,
                                 default=_default) + "\n")
    print_table(summary)
    print(f"wrote {out} and {trials}")
    return 0


def _default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


if __name__ == "__main__":
    sys.exit(main())
