"""evaluate_coordinator --data DIR --json OUT [--archs hetgnn,gnn,nerp]

Scores the shipped coordinator networks side by side on a (held-out) dataset: object-selection
accuracy (the chosen object is one of the expert's optimal first moves), action accuracy
(push vs pick-place, every object not yet at its goal; and on the chosen object), and the
decision latency (graph build + forward pass, one 7-object scene at a time, one thread; cold,
each graph planned afresh, and warm, as in the loop where the graph's shape repeats). Per
scene, the same figures; per object (by its name in the dataset), the action accuracy over
its views not yet at their goal, with the expert's push and pick-place labels apart: which
objects a network misjudges (an object the expert can only push, called a pick-place).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch_geometric.loader import DataLoader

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


def per_object_actions(model: torch.nn.Module, graphs, push_threshold: float) -> dict:
    """Per object name: views (not yet at the goal), action accuracy, and the views whose
    expert label is push / pick-place with the errors among them."""
    counts: dict[str, list[int]] = {}  # views, push views, push errors, pp views, pp errors
    model.eval()
    with torch.no_grad():
        for batch in DataLoader(list(graphs), batch_size=256):
            _, logit = model(batch)
            cur = batch[CURRENT]
            names = [n for per_graph in batch.object_names for n in per_graph]
            push = (torch.sigmoid(logit) > push_threshold).tolist()
            label = (cur.y_action > 0.5).tolist()
            for i in torch.nonzero(~cur.at_goal).flatten().tolist():
                c = counts.setdefault(names[i], [0, 0, 0, 0, 0])
                c[0] += 1
                c[1 if label[i] else 3] += 1
                c[2 if label[i] else 4] += int(push[i] != label[i])
    return {name: {"views": c[0], "action_accuracy": 1.0 - (c[2] + c[4]) / c[0],
                   "push_views": c[1], "push_errors": c[2],
                   "pick_place_views": c[3], "pick_place_errors": c[4]}
            for name, c in sorted(counts.items())}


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
            "per_object": per_object_actions(policy.model, graphs,
                                             policy.cfg.decision.push_threshold),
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
