"""Simulated grasp trials for the GSP: ``generate_grasp_data --trials N --out DIR --seed S``.

Each observation puts one random *training* object (graspable block or cylinder, paper
Sec. IV-E) at a random pose on the table, renders the D415 image with the arm parked and cuts
the object's points out by the simulator's mask (the same observation the evaluation uses).
Candidates are sampled exactly as the pick-place actor samples them; up to
``--per-observation`` of them that plan (IK + collision-free approach and lift) are tried
from the restored scene: the arm starts at the pre-grasp, approaches, closes, lifts, swings
about joint 1 as a transfer would, and holds. Label 1 = lifted and held: the fingers still
hold something, the object rose with the hand and did not slide or turn in it by more than
``--max-shift`` (a grasp that lets the object swing would miss the goal by as much).

Work is cut into shards of ``--shard-size`` observations, each seeded by (seed, shard) and
written atomically to DIR/shard_XXXXX.npz, so a rerun skips finished shards (resumable) and
the same seed gives the same data whatever the number of workers. A shard holds the kept
observations' points (relative to their ``centres``, float16, split by ``offsets``), their
support height ``bottom`` and object ``specs``, and per trial the candidate ``pose``,
``width``, ``depth``, ``tilt``, the index ``obs`` of its observation, the ``label`` and the
figures behind it (``rise``, ``shift``, ``turn_deg``, ``held_width``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

import numpy as np

MAX_POINTS = 6000
TRAINING_SETS = ("train", "train_full")  # never the test objects


def _trial_label(world, body: int, z0: float, rel0: np.ndarray, lift: float, min_width: float,
                 max_shift: float) -> tuple[int, dict]:
    """Label and figures of a finished trial from ground truth (training data only)."""
    pos, quat = world.body_pose(body)
    rel = _relative(world, body)
    shift = float(np.linalg.norm(rel[:3, 3] - rel0[:3, 3]))
    turn = float(np.degrees(np.arccos(np.clip((np.trace(rel0[:3, :3].T @ rel[:3, :3]) - 1) / 2,
                                              -1.0, 1.0))))
    width = world.gripper_width()
    rise = float(pos[2] - z0)
    held = width > min_width and rise > 0.5 * lift
    label = int(held and shift <= max_shift)
    return label, {"width": width, "rise": rise, "shift": shift, "turn_deg": turn}


def _relative(world, body: int) -> np.ndarray:
    """The object's pose in the grasp frame (ground truth)."""
    from scipy.spatial.transform import Rotation

    hp, hq = world.hand_pose()
    op, oq = world.body_pose(body)
    T_h, T_o = np.eye(4), np.eye(4)
    T_h[:3, :3], T_h[:3, 3] = Rotation.from_quat(hq).as_matrix(), hp
    T_o[:3, :3], T_o[:3, 3] = Rotation.from_quat(oq).as_matrix(), op
    return np.linalg.inv(T_h) @ T_o


def run_shard(shard: int, seed: int, observations: int, per_observation: int, out: str,
              max_shift: float, object_set: str = "train") -> tuple[int, int, int]:
    """Make one shard of ``object_set``'s graspable objects; returns (shard, trials,
    positives)."""
    import pybullet as p
    from scipy.spatial.transform import Rotation

    from actor_node import pointcloud as pc
    from actor_node.collision import ConstraintScene
    from actor_node.footprints import support_under
    from actor_node.motion import Motion
    from actor_node.pick_place import PickPlace
    from actor_node.robot import SimRobot
    from actor_node.sim_observe import SimObserver
    from actor_node.trajectories import PlanningError
    from sim_bridge import objects as ob
    from sim_bridge import scenes
    from sim_bridge.world import SimWorld

    rng = np.random.default_rng([seed, shard])
    world = SimWorld()
    c = world.client
    table = scenes.build_scene(c, "tabletop")
    p.resetBasePositionAndOrientation(world.plane, (0, 0, -0.04), (0, 0, 0, 1),
                                      physicsClientId=c)
    observer = SimObserver(world)
    motion = Motion()
    actor = PickPlace(motion)
    robot = SimRobot(world)
    cfg = motion.cfg.grasp
    rec: dict[str, list] = {k: [] for k in ("obs", "pose", "width", "depth", "tilt", "label",
                                            "rise", "shift", "turn_deg", "held_width")}
    obs_points, obs_centre, obs_bottom, obs_spec = [], [], [], []
    for _ in range(observations):
        spec = ob.choose_objects(object_set, 1, rng)[0]
        while not ob.is_graspable(spec):
            spec = ob.choose_objects(object_set, 1, rng)[0]
        yaw = rng.uniform(-math.pi, math.pi)
        quat = Rotation.from_euler("z", yaw).as_quat()
        xy = rng.uniform([0.35, -0.25], [0.65, 0.25])
        body = ob.spawn_object(c, spec, (xy[0], xy[1], ob.bottom_offset(spec, quat) + 0.002),
                               quat)
        world.settle([body])
        world.park()
        frame = observer.frame()
        pts = observer.points(frame, [body])
        # The bare table: its geometry is known exactly (and flat), no need to observe it.
        scene = ConstraintScene.from_scene_boxes(table.boxes)
        try:
            raw = pc.estimate(pts)
        except ValueError:
            p.removeBody(body, physicsClientId=c)
            continue
        est = pc.estimate(pts, bottom=support_under(scene, raw))
        cands, _ = actor.candidates(est, rng)
        state = p.saveState(physicsClientId=c)
        q_park = world.arm_positions()
        z0 = float(world.body_pose(body)[0][2])
        k_obs = len(obs_points)
        tried = 0
        for i in rng.permutation(len(cands)):
            if tried >= per_observation:
                break
            cand = cands[int(i)]
            try:
                steps = actor.pick_steps(cand, scene, q_park, rng, est)[0]
            except PlanningError:
                try:
                    cand = cand.flipped()
                    steps = actor.pick_steps(cand, scene, q_park, rng, est)[0]
                except PlanningError:
                    continue
            tried += 1
            p.restoreState(state, physicsClientId=c)
            q_pre = steps[1].waypoints[-1]
            world.reset_arm(q_pre, steps[0].width)
            res = motion.execute(robot, steps[2:5])  # approach, grasp, lift
            rel0 = _relative(world, body)
            if res.success:
                q = world.arm_positions()
                swing = q.copy()
                swing[0] += rng.choice([-0.5, 0.5])
                if motion.kin.within_limits(swing):
                    motion.move(robot, [swing], None, "swing")
                world.step(int(0.3 / world.dt))
                label, fig = _trial_label(world, body, z0, rel0, cfg.lift_height,
                                          cfg.min_held_width, max_shift)
            else:
                label, fig = 0, {"width": world.gripper_width(), "rise": 0.0,
                                 "shift": math.nan, "turn_deg": math.nan}
            rec["obs"].append(k_obs)
            rec["pose"].append(cand.pose)
            rec["width"].append(cand.width)
            rec["depth"].append(cand.depth)
            rec["tilt"].append(cand.tilt)
            rec["label"].append(label)
            rec["rise"].append(fig["rise"])
            rec["shift"].append(fig["shift"])
            rec["turn_deg"].append(fig["turn_deg"])
            rec["held_width"].append(fig["width"])
        p.restoreState(state, physicsClientId=c)
        p.removeState(state, physicsClientId=c)
        p.removeBody(body, physicsClientId=c)
        if tried:
            keep = est.points
            if len(keep) > MAX_POINTS:
                keep = keep[rng.choice(len(keep), MAX_POINTS, replace=False)]
            obs_points.append(keep - est.centre)
            obs_centre.append(est.centre)
            obs_bottom.append(est.bottom)
            obs_spec.append(json.dumps(spec.to_dict()))
    world.close()
    n = len(rec["label"])
    offsets = np.cumsum([0] + [len(x) for x in obs_points])
    path = Path(out) / f"shard_{shard:05d}.npz"
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp, points=(np.concatenate(obs_points) if obs_points else np.zeros((0, 3)))
        .astype(np.float16), centres=np.array(obs_centre), offsets=offsets,
        bottom=np.array(obs_bottom), specs=np.array(obs_spec),
        **{k: np.array(v) for k, v in rec.items()}, seed=np.array([seed, shard]))
    os.replace(tmp, path)
    return shard, n, int(sum(rec["label"]))


def _sampler_settings() -> dict:
    """The candidate sampler's settings these trials were drawn with: a GSP scores well only
    on candidates drawn the way its training trials were (the model card quotes them)."""
    from actor_node import grasping
    from rearrange_common import config

    g = config.actors().grasp
    keys = ("candidates", "max_tilt_deg", "depth", "random_yaw_fraction", "yaw_jitter_deg",
            "top_face_share")
    settings = {k: getattr(g, k) for k in keys}
    settings["tries_per_candidate"] = grasping.TRIES_PER_CANDIDATE
    return settings


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="generate_grasp_data", description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, required=True, help="grasp trials in all")
    ap.add_argument("--out", required=True, help="output folder (resumable)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--per-observation", type=int, default=8,
                    help="candidates tried per rendered observation")
    ap.add_argument("--shard-size", type=int, default=20, help="observations per shard")
    ap.add_argument("--max-shift", type=float, default=0.02,
                    help="in-hand slide (m) beyond which a lifted object counts as not held")
    ap.add_argument("--object-set", choices=TRAINING_SETS, default="train",
                    help="random training blocks and cylinders: train (objects.yaml train, "
                    "3-12 cm tall) or train_full (coordinator_train's sizes, up to 20 cm "
                    "tall, as heavy and top-heavy as the everyday objects)")
    args = ap.parse_args(argv)
    if args.trials < 1 or args.workers < 1 or args.per_observation < 1 or args.shard_size < 1:
        ap.error("--trials, --workers, --per-observation and --shard-size must be >= 1")
    from tqdm import tqdm

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    per_shard = args.per_observation * args.shard_size
    shards = math.ceil(args.trials / per_shard)
    todo = [k for k in range(shards) if not (out / f"shard_{k:05d}.npz").is_file()]
    print(f"generate_grasp_data: {shards} shards of {args.shard_size} observations x "
          f"{args.per_observation} trials (seed {args.seed}) into {out}; "
          f"{shards - len(todo)} already done", flush=True)
    t0 = time.time()
    done = {"trials": 0, "positives": 0}
    bar = tqdm(total=len(todo) * per_shard, unit="trial", file=sys.stdout)

    def record(result: tuple[int, int, int]) -> None:
        _, n, pos = result
        done["trials"] += n
        done["positives"] += pos
        bar.update(per_shard)
        bar.set_postfix(success=f"{done['positives'] / max(1, done['trials']):.2f}")

    job = (args.seed, args.shard_size, args.per_observation, str(out), args.max_shift,
           args.object_set)
    if args.workers == 1:
        for k in todo:
            record(run_shard(k, *job))
    else:
        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
            for fut in as_completed([pool.submit(run_shard, k, *job) for k in todo]):
                record(fut.result())
    bar.close()
    summary = {"shards": shards, "new_trials": done["trials"],
               "new_positive_rate": done["positives"] / max(1, done["trials"]),
               "seconds": round(time.time() - t0, 1), "seed": args.seed,
               "object_set": args.object_set,
               "command": " ".join(["generate_grasp_data", *(argv or sys.argv[1:])]),
               "sampler": _sampler_settings()}
    (out / "generation.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
