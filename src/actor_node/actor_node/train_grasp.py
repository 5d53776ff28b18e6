"""Train the Grasp Stability Predictor on simulated grasp trials:
``train_grasp --data DIR [DIR ...] --out src/actor_node/models/gsp.pt``.

The trials of ``generate_grasp_data`` are voxelised once into the GSP's input (observed and
completed points in each candidate's grasp frame), bit-packed and cached in DIR, then split
by *observation* (candidates on the same rendered object never straddle train and
validation). Training is Adam on the binary cross-entropy, with the grasp's pi-turn about its
approach axis as augmentation (the two fingers are alike, so it is the same grasp); it
checkpoints every epoch in DIR (rerun to resume) and stops early when the
validation AUC has not improved for ``train.patience`` epochs (the actor only ranks
candidates). The best weights are written
with a model card (JSON and Markdown) saying what data, seed and command made them and how
they score, including the figure that matters to the actor: the success rate of the top-ranked
candidate per observation against that of a random one.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from actor_node import gsp as gsp_mod
from actor_node import pointcloud as pc
from actor_node.grasping import gsp_input
from rearrange_common import config


def load_trials(data: Path, grid: int, extent: float, completion: str) -> dict:
    """All shards' trials with their packed input grids (cached per grid setting)."""
    shards = sorted(data.glob("shard_*.npz"))
    if not shards:
        raise SystemExit(f"train_grasp: no shard_*.npz in {data} (run generate_grasp_data)")
    key = hashlib.sha1(json.dumps([[s.name, s.stat().st_size] for s in shards]
                                  + [grid, extent, completion]).encode()).hexdigest()[:12]
    cache = data / f"gsp_cache_{key}.npz"
    if cache.is_file():
        blob = np.load(cache)
        return {k: blob[k] for k in blob}
    from tqdm import tqdm

    packed, labels, groups, depth, tilt = [], [], [], [], []
    group = 0
    for path in tqdm(shards, desc="voxelising", unit="shard", file=sys.stdout):
        d = np.load(path)
        offsets = d["offsets"]
        views = []
        for k in range(len(d["centres"])):
            pts = d["points"][offsets[k]:offsets[k + 1]].astype(float) + d["centres"][k]
            est = pc.estimate(pts, bottom=float(d["bottom"][k]))
            views.append((est.points, pc.complete(est, completion)))
        for i in range(len(d["label"])):
            observed, completed = views[int(d["obs"][i])]
            g = gsp_input(d["pose"][i], observed, completed, grid, extent)
            packed.append(np.packbits(g.astype(bool)))
            labels.append(int(d["label"][i]))
            groups.append(group + int(d["obs"][i]))
            depth.append(float(d["depth"][i]))
            tilt.append(float(d["tilt"][i]))
        group += len(d["centres"])
    out = {"packed": np.stack(packed), "label": np.array(labels, dtype=np.float32),
           "group": np.array(groups), "depth": np.array(depth), "tilt": np.array(tilt),
           "shards": np.array(len(shards))}
    np.savez(cache, **out)
    return out


def load_folders(folders: list[Path], grid: int, extent: float, completion: str) -> dict:
    """The trials of several data folders together; observation groups stay distinct."""
    parts = [load_trials(f, grid, extent, completion) for f in folders]
    out = {k: np.concatenate([p[k] for p in parts]) for k in ("packed", "label", "depth",
                                                               "tilt")}
    offset, groups = 0, []
    for p in parts:
        groups.append(p["group"] + offset)
        offset += int(p["group"].max()) + 1 if len(p["group"]) else 0
    out["group"] = np.concatenate(groups)
    out["shards"] = np.array(sum(int(p["shards"]) for p in parts))
    return out


def unpack(packed: np.ndarray, grid: int) -> torch.Tensor:
    bits = np.unpackbits(packed, axis=1)[:, : 2 * grid ** 3]
    return torch.from_numpy(bits.reshape(-1, 2, grid, grid, grid).astype(np.float32))


def evaluate(net: nn.Module, packed: np.ndarray, labels: np.ndarray, grid: int,
             batch: int = 512) -> tuple[float, np.ndarray]:
    """(mean BCE, probabilities) over a set."""
    net.eval()
    probs, losses = [], []
    loss_fn = nn.BCEWithLogitsLoss(reduction="sum")
    with torch.no_grad():
        for s in range(0, len(packed), batch):
            x = unpack(packed[s:s + batch], grid)
            y = torch.from_numpy(labels[s:s + batch])
            logits = net(x)
            losses.append(float(loss_fn(logits, y)))
            probs.append(torch.sigmoid(logits).numpy())
    return sum(losses) / max(1, len(packed)), np.concatenate(probs) if probs else np.zeros(0)


def auc(labels: np.ndarray, scores: np.ndarray) -> float:
    """Area under the ROC curve by the rank-sum (Mann-Whitney) statistic."""
    from scipy.stats import rankdata

    pos = labels > 0.5
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    if n_pos == 0 or n_neg == 0:
        return math.nan
    ranks = rankdata(scores)
    return float((ranks[pos].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def ranking(labels: np.ndarray, scores: np.ndarray, groups: np.ndarray) -> dict:
    """Per observation: success of the top-scored candidate vs the mean (= a random pick)."""
    top, rand = [], []
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        top.append(labels[idx[np.argmax(scores[idx])]])
        rand.append(labels[idx].mean())
    return {"top1_success": float(np.mean(top)), "random_success": float(np.mean(rand)),
            "observations": len(top)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="train_grasp", description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, nargs="+",
                    help="folder(s) of generate_grasp_data shards, trained on together")
    ap.add_argument("--out", required=True, help="weights file, e.g. "
                    "src/actor_node/models/gsp.pt")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--max-epochs", type=int, default=None)
    args = ap.parse_args(argv)
    cfg_all = config.actors()
    gcfg, tcfg = cfg_all.gsp, cfg_all.train
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    folders, out = [Path(d) for d in args.data], Path(args.out)
    data = folders[0]  # holds the checkpoint
    out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    trials = load_folders(folders, gcfg.grid, gcfg.extent, cfg_all.grasp.completion)
    packed, labels, groups = trials["packed"], trials["label"], trials["group"]
    uniq = np.unique(groups)
    val_groups = set(rng.choice(uniq, max(1, int(len(uniq) * tcfg.val_fraction)),
                                replace=False).tolist())
    is_val = np.array([g in val_groups for g in groups])
    tr, va = np.flatnonzero(~is_val), np.flatnonzero(is_val)
    print(f"train_grasp: {len(labels)} trials ({labels.mean():.2%} positive) from "
          f"{int(trials['shards'])} shards, {len(uniq)} observations; train {len(tr)}, "
          f"validation {len(va)}", flush=True)
    net = gsp_mod.build(gcfg)
    opt = torch.optim.Adam(net.parameters(), lr=tcfg.learning_rate,
                           weight_decay=tcfg.weight_decay)
    # With the (first) data folder, since models/* get installed; one per set of folders.
    others = "".join(f"+{f.name}" for f in folders[1:])
    ckpt_path = data / f"{out.stem}{others}_train.ckpt"
    state = {"epoch": 0, "best_auc": -math.inf, "best_state": None, "stale": 0, "history": []}
    if ckpt_path.is_file():
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optim"])
        state = ck["state"]
        if "best_auc" not in state:  # a checkpoint of the loss criterion: restart it here
            state.update(best_auc=state["history"][-1]["val_auc"], stale=0,
                         best_epoch=state["epoch"],
                         best_state={k: v.clone() for k, v in net.state_dict().items()})
            state.pop("best_loss", None)
        print(f"train_grasp: resumed from {ckpt_path} at epoch {state['epoch']}", flush=True)
    pos_weight = torch.tensor((1 - labels[tr].mean()) / max(1e-6, labels[tr].mean()))
    loss_fn = nn.BCEWithLogitsLoss(pos_weight=pos_weight.float())
    from tqdm import tqdm

    max_epochs = args.max_epochs or tcfg.max_epochs
    while state["epoch"] < max_epochs and state["stale"] < tcfg.patience:
        net.train()
        erng = np.random.default_rng([args.seed, state["epoch"]])
        order = erng.permutation(tr)
        total = 0.0
        bar = tqdm(range(0, len(order), tcfg.batch_size), desc=f"epoch {state['epoch'] + 1}",
                   unit="batch", file=sys.stdout, leave=False)
        for s in bar:
            idx = order[s:s + tcfg.batch_size]
            x = unpack(packed[idx], gcfg.grid)
            if tcfg.augment_flip:
                turn = torch.from_numpy(erng.random(len(idx)) < 0.5)
                x[turn] = torch.flip(x[turn], dims=(2, 3))  # pi about the approach (z) axis
            y = torch.from_numpy(labels[idx])
            opt.zero_grad()
            loss = loss_fn(net(x), y)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        val_loss, probs = evaluate(net, packed[va], labels[va], gcfg.grid)
        state["epoch"] += 1
        rec = {"epoch": state["epoch"], "train_loss": total / len(tr), "val_loss": val_loss,
               "val_auc": auc(labels[va], probs),
               "val_accuracy": float(((probs > 0.5) == (labels[va] > 0.5)).mean())}
        state["history"].append(rec)
        # Select on the validation AUC: the actor only ranks candidates, and the loss is
        # noisy here (positives are down-weighted in training to balance the classes).
        # (A validation set of one class has no AUC: then the first epoch stands.)
        if rec["val_auc"] > state["best_auc"] + 1e-4 or state["best_state"] is None:
            state["stale"] = 0
            if not math.isnan(rec["val_auc"]):
                state["best_auc"] = rec["val_auc"]
            state["best_epoch"] = state["epoch"]
            state["best_state"] = {k: v.clone() for k, v in net.state_dict().items()}
        else:
            state["stale"] += 1
        print(json.dumps(rec), flush=True)
        torch.save({"model": net.state_dict(), "optim": opt.state_dict(), "state": state},
                   ckpt_path)
    net.load_state_dict(state["best_state"])
    val_loss, probs = evaluate(net, packed[va], labels[va], gcfg.grid)
    metrics = {"val_loss": val_loss, "val_auc": auc(labels[va], probs),
               "val_accuracy": float(((probs > 0.5) == (labels[va] > 0.5)).mean()),
               **{f"val_{k}": v for k, v in ranking(labels[va], probs, groups[va]).items()},
               "epochs": state["epoch"],
               "best_epoch": int(state.get("best_epoch", state["epoch"]))}
    params = sum(p.numel() for p in net.parameters())
    meta = {"model": "GSP 3-D CNN (actor_node.gsp.GSPNet)", "parameters": params,
            "input": f"2 x {gcfg.grid}^3 occupancy (observed, completed) over "
                     f"{gcfg.extent} m around the grasp frame",
            "completion": cfg_all.grasp.completion,
            "data": {"folders": [str(f) for f in folders], "trials": int(len(labels)),
                     "positive_rate": float(labels.mean()),
                     "observations": int(len(uniq)), "train": int(len(tr)),
                     "validation": int(len(va)),
                     "label": "lifted and held through a lift and a joint-1 swing without "
                              "sliding in the hand (generate_grasp_data --max-shift)"},
            "seed": args.seed, "metrics": metrics, "history": state["history"],
            "train_seconds": round(time.time() - t0, 1),
            "command": " ".join(["train_grasp", *(argv if argv is not None else sys.argv[1:])])}
    meta["data"]["generations"] = [
        json.loads((f / "generation.json").read_text()) if (f / "generation.json").is_file()
        else {} for f in folders]
    gsp_mod.save(net, gcfg, out, meta)
    meta["weights_bytes"] = out.stat().st_size
    out.with_suffix(".json").write_text(json.dumps(meta, indent=2) + "\n")
    out.with_suffix(".md").write_text(model_card(meta))
    print(json.dumps({"out": str(out), **metrics, "seconds": meta["train_seconds"]}))
    return 0


def _generation_lines(folder: str, generation: dict) -> list[str]:
    """How one data folder was made: command, training objects (data made before the
    option: ``train``) and candidate sampler."""
    lines = [f"- `{folder}`: `{generation.get('command', 'generate_grasp_data')}`"]
    if generation:
        lines.append(f"  - object set `{generation.get('object_set', 'train')}`, "
                     f"{generation.get('new_trials', '?')} trials")
    if "sampler" in generation:
        lines.append(f"  - candidate sampler: {_settings_text(generation['sampler'])}")
    return lines


def _settings_text(settings: dict) -> str:
    return ", ".join(f"`{k}` {v}" for k, v in settings.items())


def model_card(meta: dict) -> str:
    """A short human-readable card next to the weights."""
    m, d = meta["metrics"], meta["data"]
    lines = [
        "# Grasp Stability Predictor (GSP)", "",
        f"{meta['model']}, {meta['parameters']} parameters, input {meta['input']}, "
        f"shape completion `{meta['completion']}`.", "",
        "## Data",
        f"- {d['trials']} simulated grasp trials on random training objects "
        f"({d['positive_rate']:.1%} positive), {d['observations']} rendered observations; "
        f"split by observation: {d['train']} train / {d['validation']} validation.",
        f"- Label: {d['label']}.",
        "- Generated by:",
        *(line for folder, gen in zip(d["folders"], d["generations"], strict=True)
          for line in _generation_lines(folder, gen)), "",
        "## Training",
        f"- Command: `{meta['command']}` (seed {meta['seed']}), {m['epochs']} epochs, best "
        f"epoch {m['best_epoch']}, {meta['train_seconds']} s.", "",
        "## Validation metrics",
        f"- loss {m['val_loss']:.4f}, AUC {m['val_auc']:.3f}, accuracy "
        f"{m['val_accuracy']:.3f}",
        f"- top-ranked candidate per observation succeeds {m['val_top1_success']:.1%} vs "
        f"{m['val_random_success']:.1%} for a random one ({m['val_observations']} "
        "observations)", "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
