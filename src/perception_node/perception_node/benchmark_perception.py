"""Perception latency benchmark: segmentation + features of 640x480 frames with 7 objects.

``evaluate_perception`` reports latency alongside accuracy, over frames it renders one at a
time; this benchmark isolates the timing: it renders ``--frames`` tabletop frames with
``--objects`` TEST objects once, then runs ``Perception.observe`` on each ``--repeats`` times
and reports the median wall time and the median CPU time of the calling thread. On a busy
machine the wall time includes waiting for a core; the CPU time does not, so both are
printed, with the load average, to tell a slow pipeline from a busy machine.

    python -m perception_node.benchmark_perception --frames 10 --repeats 5 --json OUT
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from perception_node.frames import CameraModel
from perception_node.pipeline import Perception
from rearrange_common import config
from sim_bridge import sampler, tasks
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld

_AWAY = np.array([30.0, 30.0, 3.0])


def render_frames(scene: str, objects: int, frames: int, seed: int, renderer: str):
    """(empty-scene depths, [(colour, depth) of each task's start state]) and the camera."""
    world = SimWorld(renderer=renderer)
    world.park()
    cam = SimCamera(renderer=renderer, seed=seed)
    out, backgrounds = [], []
    for t in range(frames):
        task = sampler.sample_task(scene, objects, "test", seed=seed * 1000 + t)
        loaded = tasks.load_task(world, task, "start")
        bodies = [loaded[o.id] for o in task.objects]
        for k, b in enumerate(bodies):
            world.set_body_pose(b, _AWAY + (2.0 * k, 0, 0))
        backgrounds.append([cam.render(world.client).depth
                            for _ in range(config.perception().background.captures)])
        tasks.set_state(world, task, loaded, "start")
        frame = cam.render(world.client)
        out.append((frame.color, frame.depth))
    return backgrounds, out, cam


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--scene", default="tabletop")
    ap.add_argument("--objects", type=int, default=config.perception().evaluation.latency_objects)
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--renderer", default="egl", choices=("tiny", "egl"))
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.frames < 1 or args.repeats < 1:
        ap.error("--frames and --repeats must be at least 1")
    backgrounds, frames, cam = render_frames(args.scene, args.objects, args.frames, args.seed,
                                             args.renderer)
    info = cam.camera_info()
    perception = Perception(CameraModel.from_camera_info(info), seed=args.seed)
    wall, cpu, counts = [], [], []
    load_before = os.getloadavg()
    for bg, (color, depth) in tqdm(list(zip(backgrounds, frames, strict=True)), desc="frames"):
        perception.set_background(bg)
        for _ in range(args.repeats):
            w0, c0 = time.perf_counter(), time.thread_time()
            obs = perception.observe(color, depth, info)
            cpu.append(1000 * (time.thread_time() - c0))
            wall.append(1000 * (time.perf_counter() - w0))
            counts.append(len(obs.objects))
    report = {
        "scene": args.scene, "objects": args.objects, "frames": args.frames,
        "repeats": args.repeats, "renderer": args.renderer,
        "wall_ms_median": round(float(np.median(wall)), 1),
        "wall_ms_p90": round(float(np.percentile(wall, 90)), 1),
        "thread_cpu_ms_median": round(float(np.median(cpu)), 1),
        "objects_seen_median": float(np.median(counts)),
        "load_average_1min": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
        "cpus": os.cpu_count(),
    }
    print(f"perception, {args.objects} objects, {args.frames} frames x {args.repeats}: wall "
          f"median {report['wall_ms_median']} ms (p90 {report['wall_ms_p90']}), thread CPU "
          f"median {report['thread_cpu_ms_median']} ms; load average "
          f"{report['load_average_1min'][0]} -> {report['load_average_1min'][1]}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
