"""One-off probes of the HetGNN coordinator, kept so that the figures docs/coordinator.md
reports for them can be rerun (its "Results": "Compound training objects", session 36, and
"Push-path features again, a rollout", session 37). Not part of the shipped system.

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
  rollout [--k K] [--scene S] [--weights FILE]: the shipped (or given) HetGNN's top K first
      objects re-ranked by a greedy rollout in graph space (each candidate moved, its current
      node given its goal node's features, then the network's own choices to the end, each
      charged push 1 / pick-place 3 by its action head); the cheapest rollout wins, ties to
      the network's order. Also the chosen objects' excess over the optimal plan cost.

    python scripts/experiments/coordinator_probes.py extents out/s36/probe_ext
    python scripts/experiments/coordinator_probes.py mirror-tta
    python scripts/experiments/coordinator_probes.py errors --scene tabletop
    python scripts/experiments/coordinator_probes.py rollout --k 2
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
            cur = g[CURRENT]
            chosen = _ranked(model(g)[0], cur.at_goal, 1)[0]
            optimal = np.flatnonzero(cur.y_object.numpy() > 0.5)
            if chosen in optimal:
                counts["right"] += 1
                continue
            aux = cur.y_aux.numpy()  # direct, occupant, graspable (graph_data)
            counts[f"wrong, optimal objects {min(len(optimal), 3)}{'+' * (len(optimal) > 2)}"] += 1
            counts[f"wrong: chosen {facts(aux[chosen])}"] += 1
            counts[f"wrong: optimal {facts(aux[optimal[0]])}"] += 1
    return {"scene": scene, "graphs": len(graphs), **dict(sorted(counts.items()))}


def _ranked(scores: torch.Tensor, at_goal: torch.Tensor, k: int) -> list[int]:
    """The k best movable objects by score, best first (ties to the lower index)."""
    scores = scores.clone()
    scores[at_goal] = -torch.inf
    order = torch.argsort(scores, descending=True, stable=True)
    return [int(i) for i in order[:k] if not at_goal[i]]


def _rollout_costs(model, graphs: list, starts: list[tuple[int, int]], threshold: float):
    """Greedy rollout cost of each (graph, first object) in ``starts``: the first object and
    then every object the network picks is moved by giving its current node its goal node's
    features (the dataset's correspondence is the identity), charged 1 for a push and 3 for a
    pick-place, until every object is at its goal."""
    from torch_geometric.data import Batch

    batch = Batch.from_data_list([graphs[g] for g, _ in starts])
    cur_x, goal_x = batch[CURRENT].x, batch[GOAL].x
    cur_ptr, goal_ptr = batch[CURRENT].ptr, batch[GOAL].ptr
    done = batch[CURRENT].at_goal.clone()
    cost = torch.zeros(len(starts))
    moves = [first for _, first in starts]
    p_o, p_a = model(batch)
    while True:
        for s, j in enumerate(moves):
            if j is None:
                continue
            cost[s] += 1.0 if torch.sigmoid(p_a[cur_ptr[s] + j]) > threshold else 3.0
            cur_x[cur_ptr[s] + j] = goal_x[goal_ptr[s] + j]
            done[cur_ptr[s] + j] = True
        if done.all():
            return cost
        p_o, p_a = model(batch)
        moves = []
        for s in range(len(starts)):
            part = slice(cur_ptr[s], cur_ptr[s + 1])
            moves.append(None if done[part].all() else _ranked(p_o[part], done[part], 1)[0])


def rollout(k: int, scene: str | None, weights: str | None) -> dict:
    from collections import Counter

    from torch_geometric.data import Batch

    from coordinator_node.policy import LearnedPolicy

    policy = LearnedPolicy("hetgnn", weights)
    model = policy.model.eval()
    threshold = policy.cfg.decision.push_threshold
    graphs = [g for g in graph_data.load_graphs(HELD_OUT, cross_edges=policy.cross_edges)
              if scene is None or g.scene == scene]
    ok = {"network": [], "rollout": [], f"top {k} holds an optimal one": []}
    changed, excess = 0, Counter()
    with torch.no_grad():
        for s in range(0, len(graphs), 128):
            chunk = graphs[s:s + 128]
            batch = Batch.from_data_list(chunk)
            p_o = model(batch)[0]
            ptr = batch[CURRENT].ptr
            ranked = [_ranked(p_o[ptr[i]:ptr[i + 1]], g[CURRENT].at_goal, k)
                      for i, g in enumerate(chunk)]
            starts = [(i, c) for i, r in enumerate(ranked) for c in r]
            costs = _rollout_costs(model, chunk, starts, threshold).numpy()
            first = 0  # starts hold each graph's candidates in turn, in the network's order
            for i, g in enumerate(chunk):
                mine = costs[first:first + len(ranked[i])]
                first += len(ranked[i])
                best = ranked[i][int(np.argmin(mine))]  # ties: the first, the network's order
                y = g[CURRENT].y_object > 0.5
                ok["network"].append(bool(y[ranked[i][0]]))
                ok["rollout"].append(bool(y[best]))
                ok[f"top {k} holds an optimal one"].append(bool(y[ranked[i]].any()))
                changed += best != ranked[i][0]
                e = float(g[CURRENT].y_excess[ranked[i][0]])
                excess["no plan moves it first" if not np.isfinite(e) else f"{e:g}"] += 1
    return {"scene": scene or "all", "graphs": len(graphs), "k": k,
            **{key: float(np.mean(v)) for key, v in ok.items()},
            "rollout changed the choice": changed / len(graphs),
            "network's choice, excess over the optimal cost": dict(sorted(excess.items()))}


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
    roll = sub.add_parser("rollout")
    roll.add_argument("--k", type=int, default=2)
    roll.add_argument("--scene")
    roll.add_argument("--weights")
    pool = sub.add_parser("pooled")
    pool.add_argument("weights", nargs="+")
    args = parser.parse_args()
    if args.probe == "extents":
        args.out.mkdir(parents=True, exist_ok=True)
        report = extents_probe(args.out, not args.no_extents)
    elif args.probe == "errors":
        report = errors(args.scene, args.weights)
    elif args.probe == "rollout":
        report = rollout(args.k, args.scene, args.weights)
    elif args.probe == "pooled":
        report = pooled(args.weights)
    else:
        report = mirror_tta(args.weights)
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
