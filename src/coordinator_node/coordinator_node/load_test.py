"""Load test of /rearrange: many invalid requests in a row, then a valid one.

Brings the whole graph up (sim_bridge, perception, actor, coordinator with the shipped
weights), samples a task, captures its goal image, then sends ``--requests`` malformed goals
(cycling through every case of ``bad_requests``) and checks each is refused with its message.
The coordinator's resident memory is read before and after (a leak per request would show),
then a valid request runs a whole episode. Prints a summary and writes JSON; exits non-zero if
a refusal was wrong, memory grew by more than ``--max-growth-mb`` or the episode failed.

    scripts/ros2run coordinator_node load_test --requests 200 --json out/load_test/result.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from tqdm import tqdm

from coordinator_node.bad_requests import bad_requests, goal_request
from coordinator_node.bringup import graph_nodes, running_graph
from coordinator_node.demo import Probe
from rearrange_common import config
from rearrange_interfaces.srv import GetGroundTruth, Rearrange


def resident_mb(pid: int) -> float:
    """Resident set size of a process in MiB (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for process {pid}")


def run(args: argparse.Namespace) -> dict:
    from sim_bridge.sampler import sample_task

    args.out.mkdir(parents=True, exist_ok=True)
    cell = config.cell()
    task = sample_task(args.scene, args.objects, "test", seed=args.seed)
    task_file = args.out / "task.json"
    task.save(task_file)
    cases = bad_requests(cell.camera.width, cell.camera.height)
    result: dict = {"scene": args.scene, "objects": args.objects, "seed": args.seed,
                    "requests": args.requests, "wrong_refusals": []}
    with running_graph(graph_nodes(), args.out / "logs") as graph:
        coordinator = next(p for s, p in graph.procs if s.executable == "coordinator")
        probe = Probe()
        try:
            probe.capture_background(task_file)
            probe.load(task_file, "goal")
            goal = probe.frame_messages()
            probe.load(task_file, "start")

            def rearrange(request: Rearrange.Request, timeout: float) -> Rearrange.Response:
                return probe.call(Rearrange, probe.names.rearrange_service, request, timeout)

            for case in cases:  # one of each first: lazy imports and buffers are not a leak
                rearrange(case.make(*goal), args.answer_timeout_s)
            before = resident_mb(coordinator.pid)
            t0 = time.monotonic()
            for i in tqdm(range(args.requests), desc="invalid requests", unit="req"):
                case = cases[i % len(cases)]
                reply = rearrange(case.make(*goal), args.answer_timeout_s)
                if reply.success or not all(p in reply.message for p in case.expected):
                    result["wrong_refusals"].append({"case": case.name, "message": reply.message})
            invalid_s = time.monotonic() - t0
            after = resident_mb(coordinator.pid)
            t0 = time.monotonic()
            reply = rearrange(goal_request(*goal), args.episode_timeout_s)
            episode_s = time.monotonic() - t0
            truth = probe.call(GetGroundTruth, probe.names.ground_truth_service,
                               GetGroundTruth.Request())
        finally:
            probe.close()
    result.update({
        "invalid_seconds": round(invalid_s, 2),
        "invalid_ms_mean": round(1000 * invalid_s / max(args.requests, 1), 1),
        "memory_mb_before": round(before, 1), "memory_mb_after": round(after, 1),
        "memory_growth_mb": round(after - before, 1),
        "valid": {"success": reply.success, "message": reply.message, "steps": reply.steps,
                  "planning_cost": reply.planning_cost, "seconds": round(episode_s, 1),
                  "ground_truth_success": truth.task_success,
                  "ground_truth_errors_m": dict(zip(truth.object_ids,
                                                    [round(e, 4) for e in truth.errors],
                                                    strict=True))}})
    result["passed"] = (not result["wrong_refusals"]
                        and result["memory_growth_mb"] <= args.max_growth_mb
                        and reply.success)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--scene", default="tabletop",
                        choices=["tabletop", "shelf", "bins", "pantry", "novel"])
    parser.add_argument("--objects", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--answer-timeout-s", type=float, default=5.0)
    parser.add_argument("--episode-timeout-s", type=float, default=600.0)
    parser.add_argument("--max-growth-mb", type=float, default=50.0)
    parser.add_argument("--out", type=Path, default=Path("out/load_test"))
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    if args.requests < 1:
        parser.error("--requests must be at least 1")
    os.environ.setdefault("ROS_DOMAIN_ID", str(30 + os.getpid() % 60))
    try:
        result = run(args)
    except (RuntimeError, TimeoutError, FileNotFoundError) as err:
        print(f"[load_test] failed: {err}", file=sys.stderr)
        return 1
    path = args.json or args.out / "result.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    v = result["valid"]
    print(f"[load_test] {args.requests} invalid requests in {result['invalid_seconds']} s "
          f"({result['invalid_ms_mean']} ms each), {len(result['wrong_refusals'])} wrong "
          f"refusals; coordinator memory {result['memory_mb_before']} -> "
          f"{result['memory_mb_after']} MiB (growth {result['memory_growth_mb']} MiB)")
    print(f"[load_test] then the valid request: success {v['success']} ({v['message']}), "
          f"{v['steps']} steps, cost {v['planning_cost']}, {v['seconds']} s; ground truth "
          f"{'success' if v['ground_truth_success'] else 'FAILED'} -> {path}")
    return 0 if result["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
