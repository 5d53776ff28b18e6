"""evaluate_coordinator --data DIR --json OUT [--archs hetgnn,gnn,nerp]

Scores the shipped coordinator networks side by side on a (held-out) dataset: object-selection
accuracy (the chosen object is one of the expert's optimal first moves), action accuracy
(push vs pick-place, every object not yet at its goal; and on the chosen object), and the
decision latency (graph build + forward pass, one 7-object scene at a time, one thread; cold,
each graph planned afresh, and warm, as in the loop where the graph's shape repeats).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from coordinator_node.graph import CURRENT, GOAL, GraphInputs, build_graph
from coordinator_node.graph_data import load_graphs
from coordinator_node.hetgnn_inference import clear_plan_cache
from coordinator_node.models import ARCHS, decide, reads_cross_edges
from coordinator_node.policy import LearnedPolicy
from coordinator_node.training import evaluate
from rearrange_common import config


def latency_ms(policy: LearnedPolicy, graphs, n: int = 200, warm: bool = False) -> float:
    """Median ms of graph construction + forward pass + decision, largest scenes first.
    Cold (default): every decision plans its graph afresh, as the first step of an episode
    does; ``warm``: graphs of a shape seen before reuse their plan, as later steps do."""
    torch.set_num_threads(1)
    picks = sorted(graphs, key=lambda g: -g[CURRENT].num_nodes)[:n]
    times = []
    for g in picks:
        inputs = GraphInputs(g[CURRENT].x.numpy(), g[GOAL].x.numpy(),
                             g["constraint"].x.numpy(), np.arange(g[CURRENT].num_nodes))
        if not warm:
            clear_plan_cache(policy.model)
        t0 = time.perf_counter()
        data = build_graph(inputs, cross_edges=policy.cross_edges)
        data[CURRENT].pixels = g[CURRENT].pixels
        decide(policy.model, data, policy.cfg.decision.push_threshold)
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--archs", default=",".join(ARCHS))
    parser.add_argument("--models", type=Path, help="folder of ARCH.pt (default: shipped)")
    args = parser.parse_args(argv)
    archs = args.archs.split(",")
    cross = reads_cross_edges(archs, config.coordinator())
    graphs = load_graphs(args.data, cross_edges=cross)
    scenes = sorted({g.scene for g in graphs})
    report: dict = {"data": str(args.data), "graphs": len(graphs), "scenes": scenes,
                    "archs": {}}
    for arch in archs:
        weights = args.models / f"{arch}.pt" if args.models else None
        policy = LearnedPolicy(arch, weights)
        torch.set_num_threads(2)
        overall = evaluate(policy.model, arch, graphs, policy.cfg)
        per_scene = {s: evaluate(policy.model, arch, [g for g in graphs if g.scene == s],
                                 policy.cfg) for s in scenes}
        report["archs"][arch] = {
            "object_selection_accuracy": overall["object_selection_accuracy"],
            "action_accuracy": overall["action_accuracy"],
            "chosen_action_accuracy": overall["chosen_action_accuracy"],
            "latency_ms_median": latency_ms(policy, graphs),
            "latency_ms_median_warm": latency_ms(policy, graphs, warm=True),
            "per_scene": {s: {k: v for k, v in r.items() if k != "loss"}
                          for s, r in per_scene.items()},
        }
    print(f"{'arch':<8} {'object sel.':>12} {'action':>8} {'chosen act.':>12} {'ms':>6} "
          f"{'warm ms':>8}")
    for arch, r in report["archs"].items():
        print(f"{arch:<8} {r['object_selection_accuracy']:>12.4f} {r['action_accuracy']:>8.4f} "
              f"{r['chosen_action_accuracy']:>12.4f} {r['latency_ms_median']:>6.2f} "
              f"{r['latency_ms_median_warm']:>8.2f}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    main()
