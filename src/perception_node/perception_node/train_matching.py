"""Train the Siamese matching network (paper Sec. IV-A) on simulated crops.

    python -m perception_node.train_matching [--epochs N] [--seed S] [--restart]

Renders (or reuses) the crop dataset of perception_node.simdata: training blocks and
procedural shapes, several views each. A batch holds ``batch_objects`` objects with two random
views each, augmented (brightness, mask erosion/dilation, cut-out occlusion, size jitter);
the contrastive loss pulls the two views of an object together and pushes every other object
past the margin. Objects of a held-out validation split measure what matters downstream:
groups of six objects seen in two views, matched one-to-one by the Hungarian assignment.
A checkpoint after every epoch makes the run resumable; the weights and a model card go to
src/perception_node/models (``--out``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from perception_node import models, simdata
from perception_node.matching import (
    N_EXTRAS,
    MatchNet,
    contrastive_loss,
    correspondence,
    net_extras,
)
from rearrange_common import config

_KERNEL = np.ones((3, 3), np.uint8)


def augment(data: simdata.Dataset, idx: np.ndarray, rng: np.random.Generator,
            train: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """Network inputs for crops ``idx``, randomly perturbed when ``train``."""
    imgs, exts = [], []
    for i in idx:
        rgb = data.rgb[i].astype(np.float32) / 255.0
        depth = data.depth[i].astype(np.float32)
        mask = data.mask[i].copy()
        ext = data.extras[i].astype(np.float32).copy()
        if train:
            rgb = np.clip(rgb * rng.uniform(0.75, 1.25) * rng.uniform(0.95, 1.05, 3), 0, 1)
            r = rng.random()
            if r < 0.2:
                mask = cv2.erode(mask.astype(np.uint8), _KERNEL).astype(bool)
            elif r < 0.4:
                mask = cv2.dilate(mask.astype(np.uint8), _KERNEL).astype(bool)
            if rng.random() < 0.3:  # occlusion: a rectangle of the crop hidden
                s = mask.shape[0]
                h, w = rng.integers(s // 5, s // 2, 2)
                y, x = rng.integers(0, s - h), rng.integers(0, s - w)
                mask[y:y + h, x:x + w] = False
            depth = depth + rng.normal(0, 0.02)
            ext = ext * (1.0 + rng.normal(0, 0.05, ext.shape))
        m = mask[..., None].astype(np.float32)
        imgs.append(np.concatenate([rgb * m, depth[..., None] * m, m], axis=-1))
        exts.append(net_extras(ext, rgb, mask))
    img = torch.from_numpy(np.stack(imgs).astype(np.float32)).permute(0, 3, 1, 2).contiguous()
    return img, torch.from_numpy(np.stack(exts).astype(np.float32))


def split(data: simdata.Dataset, val_fraction: float, seed: int) -> tuple[np.ndarray,
                                                                       np.ndarray]:
    """Object ids with at least two views, divided into training and validation objects."""
    ids, counts = np.unique(data.obj, return_counts=True)
    ids = ids[counts >= 2]
    rng = np.random.default_rng(seed)
    rng.shuffle(ids)
    n_val = int(round(val_fraction * len(ids)))
    return np.sort(ids[n_val:]), np.sort(ids[:n_val])


@torch.no_grad()
def embed_all(net: MatchNet, data: simdata.Dataset, idx: np.ndarray) -> np.ndarray:
    net.eval()
    rng = np.random.default_rng(0)
    out = [net(*augment(data, idx[i:i + 256], rng, train=False)).numpy()
           for i in range(0, len(idx), 256)]
    return np.concatenate(out) if out else np.zeros((0, 10), np.float32)


def group_accuracy(net: MatchNet, data: simdata.Dataset, objects: np.ndarray, seed: int,
                   group: int = 6, trials: int = 200) -> dict[str, float]:
    """Two views of ``group`` random objects, matched one-to-one: the share of groups with
    every object right, and of objects right."""
    by_obj = {o: np.flatnonzero(data.obj == o) for o in objects}
    crops = np.concatenate(list(by_obj.values()))
    emb = dict(zip(crops.tolist(), embed_all(net, data, crops), strict=True))
    rng = np.random.default_rng(seed)
    all_ok, obj_ok, n = 0, 0, 0
    for _ in range(trials):
        pick = rng.choice(objects, size=min(group, len(objects)), replace=False)
        views = [rng.choice(by_obj[o], size=2, replace=False) for o in pick]
        a = np.stack([emb[int(v[0])] for v in views])
        b = np.stack([emb[int(v[1])] for v in views])
        ok = sum(1 for r, c, _ in correspondence(a, b) if r == c)
        obj_ok += ok
        n += len(pick)
        all_ok += ok == len(pick)
    return {"group_accuracy": all_ok / trials, "object_accuracy": obj_ok / max(n, 1)}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    cfg = config.perception()
    t, d = cfg.train_matching, cfg.data
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--epochs", type=int, default=t.epochs)
    ap.add_argument("--seed", type=int, default=t.seed, help="training seed")
    ap.add_argument("--batch-objects", type=int, default=t.batch_objects)
    ap.add_argument("--lr", type=float, default=t.lr)
    ap.add_argument("--data-seed", type=int, default=d.seed)
    ap.add_argument("--train-objects", type=int, default=d.train_objects)
    ap.add_argument("--procedural-objects", type=int, default=d.procedural_objects)
    ap.add_argument("--views", type=int, default=d.views)
    ap.add_argument("--data", type=Path, default=None, help="dataset .npz (default: cache)")
    ap.add_argument("--out", type=Path, default=models.SOURCE_MODELS,
                    help="folder for the weights and model card")
    ap.add_argument("--work", type=Path, default=models.WORK_DIR,
                    help="folder for the resumable checkpoint")
    ap.add_argument("--restart", action="store_true", help="ignore an existing checkpoint")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None, help="write the summary here too")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    cfg = config.perception()
    torch.set_num_threads(args.threads)
    t0 = time.time()
    data, data_path, rendered = simdata.load_or_generate(
        args.train_objects, args.procedural_objects, cfg.data.group_size, args.views,
        args.data_seed, args.data)
    t_data = time.time() - t0
    print(f"dataset {data_path}: {len(data)} crops of {len(data.names)} objects "
          f"({'rendered' if rendered else 'cached'}, {t_data:.0f} s)")
    train_ids, val_ids = split(data, cfg.data.val_fraction, args.data_seed)
    by_obj = {o: np.flatnonzero(data.obj == o) for o in train_ids}
    torch.manual_seed(args.seed)
    net = MatchNet(cfg.matching.embedding)
    opt = torch.optim.AdamW(net.parameters(), lr=args.lr,
                            weight_decay=cfg.train_matching.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.epochs)
    ckpt_path = args.work / "matching.ckpt"
    run_key = {"data": str(data_path), "seed": args.seed, "epochs": args.epochs,
               "batch_objects": args.batch_objects, "lr": args.lr}
    start, history = 0, []
    ckpt = None if args.restart else models.load_checkpoint(ckpt_path)
    if ckpt and ckpt.get("run") == run_key:
        net.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start, history = ckpt["epoch"], ckpt["history"]
        print(f"resuming from {ckpt_path} at epoch {start}")
    rng = np.random.default_rng(args.seed + 1000 * start)
    t1 = time.time()
    bar = tqdm(range(start, args.epochs), desc="train_matching", initial=start,
               total=args.epochs)
    for epoch in bar:
        net.train()
        order = rng.permutation(train_ids)
        losses = []
        for b in range(0, len(order) - 1, args.batch_objects):
            objs = order[b:b + args.batch_objects]
            if len(objs) < 2:
                continue
            idx = np.array([rng.choice(by_obj[o], size=2, replace=False) for o in objs])
            img, ext = augment(data, idx.ravel(), rng)
            labels = torch.from_numpy(np.repeat(objs, 2).astype(np.int64))
            loss = contrastive_loss(net(img, ext), labels, cfg.matching.margin)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        sched.step()
        entry = {"epoch": epoch + 1, "loss": float(np.mean(losses))}
        if (epoch + 1) % 10 == 0 or epoch + 1 == args.epochs:
            entry.update({f"val_{k}": v for k, v in
                          group_accuracy(net, data, val_ids, args.seed).items()})
        history.append(entry)
        bar.set_postfix({k: round(v, 4) for k, v in entry.items() if k != "epoch"})
        models.save_checkpoint(ckpt_path, run=run_key, model=net.state_dict(),
                               optimizer=opt.state_dict(), scheduler=sched.state_dict(),
                               epoch=epoch + 1, history=history)
    t_train = time.time() - t1
    val = group_accuracy(net, data, val_ids, args.seed, trials=500)
    card = {
        "task": "Siamese embedding of masked 64x64 RGB-D crops into R^10 (paper Sec. IV-A)",
        "command": models.command_line(),
        "data": {"file": data_path.name, "crops": len(data), "objects": len(data.names),
                 "objects_trained_on": int(len(train_ids)),
                 "objects_validated_on": int(len(val_ids)),
                 "sources": "sim_bridge training blocks/cylinders + perception_node.procedural"
                            " shapes; the test objects are never rendered",
                 "generation": data.meta.get("settings", {})},
        "seed": args.seed, "epochs": args.epochs, "batch_objects": args.batch_objects,
        "lr": args.lr, "margin": cfg.matching.margin,
        "seconds": {"data": round(t_data, 1), "train": round(t_train, 1)},
        "metrics": {"val_" + k: round(v, 4) for k, v in val.items()}
        | {"final_loss": round(history[-1]["loss"], 4) if history else None},
    }
    path = models.save_model("matching", net, {"embedding": cfg.matching.embedding,
                                               "crop": cfg.matching.crop,
                                               "extras": N_EXTRAS}, card, args.out)
    summary = {"weights": str(path), **card}
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
