"""rearrange_client --goal-color PNG --goal-depth PNG [--max-steps N] | --goal-file NPZ

Calls /rearrange with a goal image (colour PNG, RGB; depth PNG, 16-bit millimetres, as the
D415 driver's aligned depth), prints each decision as the coordinator publishes it, and ends
with success, steps, planning cost and the per-object errors. Writes the reply as JSON with
--json. Exit status 0 on success, 1 on a failed rearrangement, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from rearrange_common import config
from rearrange_common.ros_images import numpy_to_image
from rearrange_interfaces.msg import Decision
from rearrange_interfaces.srv import Rearrange


def read_goal_pngs(color_png: Path, depth_png: Path) -> tuple[np.ndarray, np.ndarray]:
    color = cv2.imread(str(color_png), cv2.IMREAD_COLOR)
    if color is None:
        raise ValueError(f"cannot read colour image {color_png}")
    depth = cv2.imread(str(depth_png), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise ValueError(f"cannot read depth image {depth_png}")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise ValueError(f"{depth_png} must be a 16-bit single-channel PNG in millimetres, got "
                         f"{depth.dtype} with shape {depth.shape}")
    return cv2.cvtColor(color, cv2.COLOR_BGR2RGB), depth


def format_decision(d: Decision) -> str:
    return (f"step {d.step}: {d.action:<10} {d.object_id:<10} p_o {d.p_o:5.2f}  p_a {d.p_a:4.2f}"
            f"  -> ({d.target.x:.3f}, {d.target.y:.3f}, {d.target.z:.3f})")


def call_rearrange(request: Rearrange.Request, timeout: float, echo=print) -> Rearrange.Response:
    """Call /rearrange and echo decisions while it runs; raises TimeoutError."""
    names = config.cell().ros
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node("rearrange_client", context=ctx)
    node.create_subscription(Decision, names.decision_topic,
                             lambda d: echo(format_decision(d)), 10)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        client = node.create_client(Rearrange, names.rearrange_service)
        if not client.wait_for_service(timeout_sec=10.0):
            raise TimeoutError(f"{names.rearrange_service} is not available (is the "
                               "coordinator running?)")
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            raise TimeoutError(f"no answer from {names.rearrange_service} within {timeout:.0f} s")
        time.sleep(0.2)  # let the last decision message arrive before the summary
        return future.result()
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def reply_dict(r: Rearrange.Response) -> dict:
    return {"success": r.success, "message": r.message, "steps": r.steps,
            "planning_cost": r.planning_cost,
            "decisions": [{"step": d.step, "object": d.object_id, "action": d.action,
                           "p_o": round(d.p_o, 3), "p_a": round(d.p_a, 3)} for d in r.decisions],
            "final_errors": dict(zip(r.object_ids, [round(e, 4) for e in r.final_errors],
                                     strict=True))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--goal-color", type=Path)
    parser.add_argument("--goal-depth", type=Path)
    parser.add_argument("--goal-file", type=Path)
    parser.add_argument("--max-steps", type=int, default=0, help="0: the paper's 2N")
    parser.add_argument("--timeout", type=float,
                        default=config.coordinator().node.episode_timeout_s)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    request = Rearrange.Request(max_steps=max(0, args.max_steps))
    try:
        if args.goal_file:
            request.goal_file = str(args.goal_file.resolve())
        elif args.goal_color and args.goal_depth:
            color, depth = read_goal_pngs(args.goal_color, args.goal_depth)
            request.goal_color = numpy_to_image(color, "rgb8")
            request.goal_depth = numpy_to_image(depth, "16UC1")
        else:
            parser.error("give --goal-color and --goal-depth, or --goal-file")
        reply = call_rearrange(request, args.timeout)
    except (ValueError, TimeoutError) as err:
        print(f"rearrange_client: {err}", file=sys.stderr)
        return 2
    out = reply_dict(reply)
    print(f"{'success' if reply.success else 'FAILED'}: {reply.message}")
    print(f"steps {reply.steps}, planning cost {reply.planning_cost:g}")
    for oid, err in out["final_errors"].items():
        print(f"  {oid}: {err * 100:.1f} cm from its goal" if err >= 0 else f"  {oid}: unmatched")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0 if reply.success else 1


if __name__ == "__main__":
    sys.exit(main())
