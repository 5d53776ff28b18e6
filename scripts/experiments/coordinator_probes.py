"""Two one-off probes of the HetGNN coordinator, kept so that the figures docs/coordinator.md
reports for them can be rerun (session 36, "Compound training objects"). Not part of the
shipped system.

  extents DIR [--no-extents]: one network (run with REARRANGE_CONFIG_DIR set to a copy of
      config/ with ``model.members: 1``, and ``graph.shape_code_dim: 15`` for the extents)
      trained on data/dataset with every object node's features [code, extents, z], the
      extents the dataset's axis-aligned sizes of the visible points; scored on
      data/heldout_novel. ``--no-extents`` trains the same recipe without them (the control).
  mirror-tta [--weights FILE]: the shipped (or given) HetGNN scored on data/heldout_novel on
      each graph, on its mirror image (the stored x_mirror) and on the mean of both outputs.
  pooled FILE [FILE ...]: several HetGNN weight files (ensembles) scored on
      data/heldout_novel alone and with their outputs averaged (more members).
  errors [--scene S] [--weights FILE]: the shipped (or given) HetGNN's wrong first objects
      on one scene of data/heldout_novel, counted by the expert's facts (occupant: stands
      on another's goal; direct: a free straight push; graspable) of the chosen object and
      of the first optimal one, and by how many objects are optimal.

    python scripts/experiments/coordinator_probes.py extents out/s36/probe_ext
    python scripts/experiments/coordinator_probes.py mirror-tta
    python scripts/experiments/coordinator_probes.py errors --scene tabletop
    python scripts/experiments/coordinator_probes.py pooled \
        src/coordinator_node/models/hetgnn.pt out/s36/ens/hetgnn.pt
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
from torch_geometric.loader import DataLoader

from coordinator_node import graph_data
from coordinator_node.graph import CONSTRAINT, CURRENT, GOAL

CODE_DIM = 12  # the features the cache stores: [E_phi(V) (12), z (3)]
HELD_OUT = "data/heldout_novel"


def _with_extents(original):
    """group_graphs, with each object node's visible-point extents between code and z (zeros
    on the constraint nodes), in the plain and the mirrored features (extents are unchanged
    by the mirror)."""
    def patched(group, features, cross_edges=False):
        graphs = original(group, features, cross_edges)
        extents = np.asarray(group["extents"], np.float32)
        for data, (a, b) in zip(graphs, group["pair"], strict=True):
            for store, image in ((CURRENT, a), (GOAL, b), (CONSTRAINT, None)):
                for attr in ("x", "x_mirror"):
                    x = getattr(data[store], attr)
                    e = (torch.zeros(len(x), 3) if image is None
                         else torch.as_tensor(extents[image]))
                    setattr(data[store], attr, torch.cat([x[:, :CODE_DIM], e, x[:, CODE_DIM:]],
                                                         1))
        return graphs
    return patched


def extents_probe(out: Path, with_extents: bool) -> dict:
    from coordinator_node import train_coordinator
    from coordinator_node.policy import load_network
    from coordinator_node.training import evaluate
    from rearrange_common import config

    if with_extents:
        graph_data.group_graphs = _with_extents(graph_data.group_graphs)
    train_coordinator.main(["--data", "data/dataset", "--arch", "hetgnn", "--threads", "1",
                            "--feature-workers", "1", "--workers", "1", "--work",
                            str(out / "work"), "--out", str(out / "hetgnn.pt")])
    cfg = config.coordinator()
    model = load_network("hetgnn", torch.load(out / "hetgnn.pt", weights_only=False), cfg)
    graphs = graph_data.load_graphs(HELD_OUT)
    report = evaluate(model, "hetgnn", graphs, cfg)
    report["per_scene_object"] = {
        s: evaluate(model, "hetgnn", [g for g in graphs if g.scene == s],
                    cfg)["object_selection_accuracy"] for s in sorted({g.scene for g in graphs})}
    (out / "heldout.json").write_text(json.dumps(report, indent=1))
    return report


def mirror_tta(weights: str | None) -> dict:
    from coordinator_node.policy import LearnedPolicy
    from coordinator_node.training import mirror_batch, score_batch

    policy = LearnedPolicy("hetgnn", weights)
    model = policy.model.eval()
    graphs = graph_data.load_graphs(HELD_OUT, cross_edges=policy.cross_edges)
    parts = {k: {"object_ok": [], "action_ok": [], "chosen_action_ok": []}
             for k in ("plain", "mirror", "mean")}
    with torch.no_grad():
        for batch in DataLoader(list(graphs), batch_size=256):
            po, pa = model(batch)
            po_m, pa_m = model(mirror_batch(batch, 1.0, torch.Generator().manual_seed(0)))
            outputs = {"plain": (po, pa), "mirror": (po_m, pa_m),
                       "mean": ((po + po_m) / 2, (pa + pa_m) / 2)}
            for k, (o, a) in outputs.items():
                for key, value in score_batch(o, a, batch,
                                              policy.cfg.decision.push_threshold).items():
                    parts[k][key].append(value)
    return {k: {key: float(np.concatenate(v).mean()) for key, v in d.items()}
            for k, d in parts.items()}


def pooled(weights: list[str]) -> dict:
    from coordinator_node.policy import LearnedPolicy
    from coordinator_node.training import score_batch

    policies = [LearnedPolicy("hetgnn", w) for w in weights]
    graphs = graph_data.load_graphs(HELD_OUT, cross_edges=policies[0].cross_edges)
    names = [*weights, "mean"]
    parts = {k: {"object_ok": [], "action_ok": [], "chosen_action_ok": []} for k in names}
    with torch.no_grad():
        for batch in DataLoader(list(graphs), batch_size=256):
            outputs = [p.model.eval()(batch) for p in policies]
            mean = (torch.stack([o for o, _ in outputs]).mean(0),
                    torch.stack([a for _, a in outputs]).mean(0))
            for k, (o, a) in zip(names, [*outputs, mean], strict=True):
                for key, value in score_batch(o, a, batch,
                                              policies[0].cfg.decision.push_threshold).items():
                    parts[k][key].append(value)
    return {k: {key: float(np.concatenate(v).mean()) for key, v in d.items()}
            for k, d in parts.items()}


def errors(scene: str, weights: str | None) -> dict:
    from collections import Counter

    from coordinator_node.policy import LearnedPolicy

    policy = LearnedPolicy("hetgnn", weights)
    model = policy.model.eval()
    graphs = [g for g in graph_data.load_graphs(HELD_OUT, cross_edges=policy.cross_edges)
              if g.scene == scene]
    counts: Counter = Counter()

    def facts(aux: np.ndarray) -> str:
        return f"occupant {int(aux[1])}, direct {int(aux[0])}, graspable {int(aux[2])}"

    with torch.no_grad():
        for g in graphs:
            scores = model(g)[0].numpy().copy()
            cur = g[CURRENT]
            scores[cur.at_goal.numpy()] = -np.inf
            chosen = int(np.argmax(scores))
            optimal = np.flatnonzero(cur.y_object.numpy() > 0.5)
            if chosen in optimal:
                counts["right"] += 1
                continue
            aux = cur.y_aux.numpy()  # direct, occupant, graspable (graph_data)
            counts[f"wrong, optimal objects {min(len(optimal), 3)}{'+' * (len(optimal) > 2)}"] += 1
            counts[f"wrong: chosen {facts(aux[chosen])}"] += 1
            counts[f"wrong: optimal {facts(aux[optimal[0]])}"] += 1
    return {"scene": scene, "graphs": len(graphs), **dict(sorted(counts.items()))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="probe", required=True)
    ext = sub.add_parser("extents")
    ext.add_argument("out", type=Path)
    ext.add_argument("--no-extents", action="store_true")
    tta = sub.add_parser("mirror-tta")
    tta.add_argument("--weights")
    err = sub.add_parser("errors")
    err.add_argument("--scene", default="tabletop")
    err.add_argument("--weights")
    pool = sub.add_parser("pooled")
    pool.add_argument("weights", nargs="+")
    args = parser.parse_args()
    if args.probe == "extents":
        args.out.mkdir(parents=True, exist_ok=True)
        report = extents_probe(args.out, not args.no_extents)
    elif args.probe == "errors":
        report = errors(args.scene, args.weights)
    elif args.probe == "pooled":
        report = pooled(args.weights)
    else:
        report = mirror_tta(args.weights)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
