"""Benchmark of the simulated cell: rendering cost and physics speed.

The issue's acceptance asks for ms per 640x480 RGB-D + mask frame and simulated seconds per
wall second with the Panda and 7 objects, so data generation and evaluation budgets can be
planned. The lead adds the camera topic rate from the ROS node.

    python -m sim_bridge.bench --frames 20 --seconds 10 --json bench.json
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
import pybullet as p

from rearrange_common import config
from sim_bridge.camera import SimCamera
from sim_bridge.world import SimWorld

# Seven simple objects (kind, dimensions m, mass kg): blocks and cylinders of the training kind.
OBJECTS = [
    ("box", (0.04, 0.04, 0.04), 0.10), ("box", (0.05, 0.05, 0.08), 0.20),
    ("box", (0.06, 0.03, 0.10), 0.15), ("box", (0.12, 0.12, 0.06), 0.30),
    ("cylinder", (0.025, 0.08), 0.12), ("cylinder", (0.04, 0.05), 0.20),
    ("cylinder", (0.03, 0.12), 0.18),
]


def spawn_objects(world: SimWorld, rng: np.random.Generator) -> list[int]:
    """Drop the seven objects on a grid over the workspace (random yaw), then let them settle."""
    ws = world.cell.workspace
    xs = np.linspace(ws.x[0] + 0.08, ws.x[1] - 0.1, 3)
    ys = np.linspace(ws.y[0] + 0.08, ws.y[1] - 0.08, 3)
    slots = [(x, y) for x in xs for y in ys][: len(OBJECTS)]
    c, bodies = world.client, []
    for (kind, dims, mass), (x, y) in zip(OBJECTS, slots, strict=True):
        if kind == "box":
            half = [d / 2 for d in dims]
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c,
                                      rgbaColor=[*rng.uniform(0.2, 0.9, 3), 1.0])
            height = dims[2]
        else:
            radius, height = dims
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=radius, height=height,
                                         physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=radius, length=height,
                                      physicsClientId=c,
                                      rgbaColor=[*rng.uniform(0.2, 0.9, 3), 1.0])
        quat = p.getQuaternionFromEuler([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        body = p.createMultiBody(mass, col, vis, [x, y, ws.table_height + height / 2], quat,
                                 physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=world.sim.friction.object_lateral,
                         spinningFriction=world.sim.friction.spinning, physicsClientId=c)
        bodies.append(body)
    world.settle(bodies)
    return bodies


def bench_render(n: int = 20, seed: int = 0, renderer: str | None = None) -> dict:
    """Mean and p95 wall ms per rendered 640x480 colour + depth + mask frame of the cell
    (Panda parked, seven objects), after two warm-up frames."""
    with SimWorld(renderer=renderer) as world:
        spawn_objects(world, np.random.default_rng(seed))
        world.park()
        camera = SimCamera(renderer=world.renderer)
        for _ in range(2):  # textures, and EGL's first frames, are slow
            camera.render(world.client)
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            frame = camera.render(world.client, stamp=world.sim_time)
            times.append((time.perf_counter() - t0) * 1000.0)
        return {"renderer": camera.renderer, "frames": n, "width": camera.width,
                "height": camera.height,
                "ms_per_frame": float(np.mean(times)), "ms_p95": float(np.percentile(times, 95)),
                "bodies_in_mask": sorted(int(b) for b in np.unique(frame.mask) if b >= 0)}


def bench_physics(seconds: float = 10.0, seed: int = 0) -> dict:
    """Simulated seconds per wall second: the Panda tracking back-and-forth moves over the
    table with seven objects resting on it."""
    with SimWorld() as world:
        bodies = spawn_objects(world, np.random.default_rng(seed))
        rb = world.cell.robot
        over_table = np.array(rb.home) + np.array([0.4, 0.3, 0.0, 0.3, 0.0, -0.2, 0.0])
        goals = [over_table, np.array(rb.home), world.park_q, np.array(rb.home)]
        start_sim, start_wall = world.sim_time, time.perf_counter()
        moves, failures, k = 0, 0, 0
        while world.sim_time - start_sim < seconds:
            result = world.move_to(goals[k % len(goals)])
            moves += 1
            failures += not result.success
            k += 1
        wall = time.perf_counter() - start_wall
        sim_s = world.sim_time - start_sim
        return {"objects": len(bodies), "time_step": world.dt, "moves": moves,
                "failed_moves": failures, "sim_seconds": sim_s, "wall_seconds": wall,
                "sim_s_per_wall_s": sim_s / wall, "steps_per_s": sim_s / world.dt / wall}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=20, help="frames to render")
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds to run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--renderers", default="tiny,egl",
                        help="comma-separated renderers to time (tiny, egl)")
    parser.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = parser.parse_args(argv)
    if args.frames < 1 or not args.seconds > 0:
        parser.error("--frames must be >= 1 and --seconds > 0")
    cam = config.cell().camera
    render = {}
    for name in [r.strip() for r in args.renderers.split(",") if r.strip()]:
        try:
            render[name] = bench_render(args.frames, args.seed, name)
        except (RuntimeError, ValueError) as err:
            render[name] = {"renderer": name, "error": str(err)}
            print(f"render ({name}): not available: {err}")
            continue
        r = render[name]
        print(f"render ({name}): {r['ms_per_frame']:.1f} ms per {cam.width}x{cam.height} RGB-D "
              f"+ mask frame (p95 {r['ms_p95']:.1f} ms, {args.frames} frames)")
    physics = bench_physics(args.seconds, args.seed)
    print(f"physics: {physics['sim_s_per_wall_s']:.1f} simulated s per wall s "
          f"({physics['steps_per_s']:.0f} steps/s, Panda + {physics['objects']} objects, "
          f"{physics['moves']} moves, {physics['failed_moves']} failed)")
    out = {"render": render, "physics": physics, "machine": platform.processor() or
           platform.machine(), "python": platform.python_version()}
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return out


if __name__ == "__main__":
    main()
