"""Where one benchmark episode's time goes:
``profile_episode --task FILE --method M --seed S [--out OUT.prof] [--top N]``.

Runs the benchmark's own episode function (``benchmark._episode``: a fresh simulator
client, the same perception, policy and actors) once without measuring, so that imports
and model loading are out of the way, then, with the actor's caches emptied as in a new
process, once under cProfile, and prints the episode's
outcome, its wall time and the functions that took the most time, by their own time and
by their total. ``--out`` keeps the profile for ``python -m pstats``.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="profile_episode", description=__doc__.splitlines()[0])
    ap.add_argument("--task", type=Path, required=True, help="a task file (docs/tasks.md)")
    ap.add_argument("--method", default="hetgnn")
    ap.add_argument("--seed", type=int, default=0, help="the episode's seed (the actor's "
                    "random stream), as the benchmark gives trial i seed S + i")
    ap.add_argument("--out", type=Path, default=None, help="write the profile here")
    ap.add_argument("--top", type=int, default=25, help="functions listed per ordering")
    ap.add_argument("--renderer", choices=["egl", "tiny"], default=None)
    args = ap.parse_args(argv)
    from coordinator_node import benchmark
    from rearrange_common import content_cache

    if args.method not in benchmark.METHODS:
        ap.error(f"method {args.method!r} is not available "
                 f"(available: {', '.join(benchmark.METHODS)})")
    try:
        task = json.loads(args.task.read_text())
    except (OSError, ValueError) as err:
        ap.error(f"cannot read the task file {args.task}: {err}")
    benchmark._setup_worker(args.renderer)
    job = ("profiled", args.method, 0, args.seed, task)
    benchmark._episode(job)  # imports, weights, the renderer: not the episode's own time
    content_cache.clear_all()  # each benchmark episode starts in a new process
    profile = cProfile.Profile()
    t0 = time.perf_counter()
    profile.enable()
    rec = benchmark._episode(job)
    profile.disable()
    wall = time.perf_counter() - t0
    print(f"{args.task.name} {args.method} seed {args.seed}: success {rec['success']}, "
          f"{rec['steps']} steps, cost {rec['planning_cost']}, {wall:.1f} s under the "
          f"profiler ({rec.get('message', '')})")
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        profile.dump_stats(args.out)
    stats = pstats.Stats(profile, stream=sys.stdout)
    stats.sort_stats("tottime").print_stats(args.top)
    stats.sort_stats("cumulative").print_stats(args.top)
    return 0 if "traceback" not in rec else 1


if __name__ == "__main__":
    sys.exit(main())
