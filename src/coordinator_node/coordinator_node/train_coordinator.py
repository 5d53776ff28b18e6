"""train_coordinator --data DIR [DIR ...] --arch hetgnn|gnn|nerp|all [--out FILE]

Trains a coordinator network on the expert's dataset (sim_bridge.generate_dataset; several
folders, e.g. made with different seeds, are pooled): whole groups held out for validation,
early stopping, and writes the weights plus a model card (data, seed, metrics, time, the
command) into the package's models/ folder, which installs to share/coordinator_node/models.
"""

from __future__ import annotations

import argparse
import functools
import json
import shlex
import sys
import time
from pathlib import Path

import torch

from coordinator_node.graph_data import (
    encoder_digest,
    features_digest,
    featurise,
    load_graphs,
    split_by_group,
)
from coordinator_node.member_training import fingerprint, train_members
from coordinator_node.models import ARCHS, reads_cross_edges
from coordinator_node.policy import SOURCE_MODELS, load_network, models_dir
from coordinator_node.training import evaluate
from rearrange_common import config


def write_card(path: Path, card: dict) -> None:
    path.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    rows = "\n".join(f"| {k} | {v} |" for k, v in card["validation"].items())
    path.with_suffix(".md").write_text(
        f"# {card['arch']} coordinator\n\nTrained on `{card['data']}` ({card['train_graphs']} "
        f"train / {card['val_graphs']} validation graphs from {card['groups']} groups, "
        "validation = whole held-out groups), "
        f"{members_text(card)}, {card['train_seconds']:.0f} s of training on this CPU."
        "\n\n| validation metric | value |\n"
        f"|---|---|\n{rows}\n\nReproduce: `{card['command']}`\n")


def members_text(card: dict) -> str:
    """How the weights were trained, for the model card."""
    rows = card.get("member_summaries") or [card]
    seeds = ", ".join(str(m["seed"]) for m in rows)
    epochs = ", ".join(f"{m['epochs_run']} (best {m['best_epoch']})" for m in rows)
    if len(rows) == 1:
        return f"seed {seeds}, {epochs} epochs"
    return (f"an ensemble of {len(rows)} networks (mean of their outputs), seeds {seeds}, "
            f"epochs {epochs}")


GROUP_STRIDE = 1_000_000  # group ids of the k-th folder start at k x this (kept apart)


def pooled_graphs(roots: list[Path], groups: int | None, feature_workers: int,
                  cross_edges: bool) -> list:
    """The labelled graphs of every folder in ``roots``, group ids made distinct across
    folders so that validation still takes whole groups (a layout never on both sides)."""
    graphs = []
    for k, root in enumerate(roots):
        if feature_workers > 1:
            featurise(root, feature_workers, groups)
        part = load_graphs(root, limit_groups=groups, cross_edges=cross_edges)
        for g in part:
            g.group = int(g.group) + k * GROUP_STRIDE
        graphs.extend(part)
    return graphs


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="dataset folder(s); several are pooled, each group kept whole")
    parser.add_argument("--arch", default="hetgnn", choices=[*ARCHS, "all"])
    parser.add_argument("--out", type=Path, help="weights file (default models/ARCH.pt)")
    parser.add_argument("--epochs", type=int, help="override coordinator.yaml train.epochs")
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--groups", type=int,
                        help="use only the first N groups of each dataset folder")
    parser.add_argument("--workers", type=int, default=1,
                        help="processes that train an ensemble's members in parallel")
    parser.add_argument("--work", type=Path, default=Path("out/coordinator/members"),
                        help="members' checkpoints (an interrupted run resumes from them)")
    parser.add_argument("--fresh", action="store_true",
                        help="train every member again (after a code change: the checkpoints' "
                             "fingerprints cover data and configuration only)")
    parser.add_argument("--feature-workers", type=int, default=2,
                        help="processes that fill the feature cache first (1: in this one)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = config.coordinator()
    if args.epochs:
        import dataclasses

        cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, epochs=args.epochs))
    archs = ARCHS if args.arch == "all" else (args.arch,)
    graphs = pooled_graphs(args.data, args.groups, args.feature_workers,
                           reads_cross_edges(archs, cfg))
    train_g, val_g = split_by_group(graphs, cfg.train.val_fraction, cfg.train.seed)
    summary = {}
    data = " ".join(map(str, args.data))
    loader = functools.partial(pooled_graphs, args.data, args.groups, 1,
                               reads_cross_edges(archs, cfg))
    for arch in archs:
        out = args.out if args.out and len(archs) == 1 else SOURCE_MODELS / f"{arch}.pt"
        out.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.monotonic()
        fps = [fingerprint(arch, k, cfg, data, features_digest(), args.groups)
               for k in range(cfg.model.members)]
        members = train_members(arch, cfg, args.work, fps, train_g, val_g, loader,
                                args.workers, args.threads, args.fresh)
        states = [m["model"] for m in members]
        weights = {"members": states} if len(states) > 1 else {"model": states[0]}
        model = load_network(arch, weights, cfg)
        val = evaluate(model, arch, val_g, cfg)
        torch.save({**weights, "arch": arch}, out)
        first = members[0]["summary"]
        card = {
            "arch": arch, "weights": out.name, "data": data,
            "encoder": encoder_digest(), "features": features_digest(),
            "groups_used": args.groups or "all",
            "groups": len({g.group for g in graphs}),
            "train_graphs": len(train_g), "val_graphs": len(val_g),
            "seed": cfg.train.seed, "members": len(members),
            "epochs_run": first["epochs_run"], "best_epoch": first["best_epoch"],
            "train_seconds": round(sum(m["summary"]["train_seconds"] for m in members), 1),
            "wall_seconds_this_run": round(time.monotonic() - t0, 1),
            "parameters": int(sum(p.numel() for p in model.parameters())),
            "validation": {k: round(v, 4) if isinstance(v, float) else v
                           for k, v in val.items()},
            "member_summaries": [m["summary"] for m in members],
            "hyper_parameters": {"model": cfg.model.__dict__, "loss": cfg.loss.__dict__,
                                 "train": cfg.train.__dict__},
            "command": "train_coordinator " + shlex.join(
                sys.argv[1:] if argv is None else argv),
            "created": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        write_card(out, card)
        summary[arch] = {"weights": str(out), **card["validation"],
                         "train_seconds": card["train_seconds"]}
        print(json.dumps({arch: summary[arch]}, indent=2))
    if models_dir() != SOURCE_MODELS:
        print(f"note: rebuild (make setup) to install the weights into {models_dir()}")
    return summary


if __name__ == "__main__":
    main()
