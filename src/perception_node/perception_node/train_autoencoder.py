"""Pretrain the 3-D convolutional shape autoencoder whose encoder gives the shape codes.

    python -m perception_node.train_autoencoder [--epochs N] [--seed S] [--restart]

The grids are those of the shared simulated dataset (perception_node.simdata): the 2.5-D
solids of training blocks and procedural shapes as the camera sees them, plus the grids of the
empty training scenes' constraint elements (the same encoder codes the constraint nodes).
Augmentation is exact on a base-frame grid: quarter turns about z and mirror images in x and
y are other objects standing on the table. Loss: BCE (occupied voxels weighted, they are few)
plus a soft-IoU term, since IoU is what is reported. The test objects' shapes are never seen;
``evaluate_perception`` measures the reconstruction IoU on them. Resumable; the weights and
a model card go to src/perception_node/models (``--out``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from perception_node import models, simdata
from perception_node.shape_encoder import DECODER_CHANNELS, ShapeAutoencoder, iou
from perception_node.train_matching import split
from rearrange_common import config


def augment(grids: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Random quarter turns about z and mirror images in x / y, per grid."""
    out = np.empty_like(grids)
    for i, g in enumerate(grids):
        g = np.rot90(g, int(rng.integers(4)), axes=(0, 1))
        if rng.random() < 0.5:
            g = g[::-1]
        if rng.random() < 0.5:
            g = g[:, ::-1]
        out[i] = g
    return out


def loss_fn(logits: torch.Tensor, target: torch.Tensor, pos_weight: float) -> torch.Tensor:
    bce = nn.functional.binary_cross_entropy_with_logits(
        logits, target, pos_weight=torch.tensor(pos_weight))
    prob = torch.sigmoid(logits)
    inter = (prob * target).flatten(1).sum(1)
    union = (prob + target - prob * target).flatten(1).sum(1)
    soft_iou = (inter + 1.0) / (union + 1.0)
    return bce + (1.0 - soft_iou).mean()


@torch.no_grad()
def evaluate(model: ShapeAutoencoder, grids: np.ndarray, batch: int = 64) -> float:
    """Mean reconstruction IoU (threshold 0.5) of binary grids (N, 32, 32, 32)."""
    model.eval()
    scores = []
    for i in range(0, len(grids), batch):
        x = torch.from_numpy(grids[i:i + batch, None].astype(np.float32))
        scores.append(iou(model(x), x))
    return float(torch.cat(scores).mean()) if scores else float("nan")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    cfg = config.perception()
    t, d = cfg.train_autoencoder, cfg.data
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--epochs", type=int, default=t.epochs)
    ap.add_argument("--seed", type=int, default=t.seed, help="training seed")
    ap.add_argument("--batch", type=int, default=t.batch)
    ap.add_argument("--lr", type=float, default=t.lr)
    ap.add_argument("--data-seed", type=int, default=d.seed)
    ap.add_argument("--train-objects", type=int, default=d.train_objects)
    ap.add_argument("--procedural-objects", type=int, default=d.procedural_objects)
    ap.add_argument("--views", type=int, default=d.views)
    ap.add_argument("--decoder-channels", type=int, nargs=3, default=list(DECODER_CHANNELS),
                    help="decoder widths at 4^3, 8^3, 16^3 (the encoder is fixed)")
    ap.add_argument("--max-grids", type=int, default=0,
                    help="use at most this many training grids per epoch (0: all)")
    ap.add_argument("--data", type=Path, default=None, help="dataset .npz (default: cache)")
    ap.add_argument("--out", type=Path, default=models.SOURCE_MODELS)
    ap.add_argument("--work", type=Path, default=models.WORK_DIR)
    ap.add_argument("--restart", action="store_true")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    cfg = config.perception()
    tcfg = cfg.train_autoencoder
    torch.set_num_threads(args.threads)
    t0 = time.time()
    data, data_path, rendered = simdata.load_or_generate(
        args.train_objects, args.procedural_objects, cfg.data.group_size, args.views,
        args.data_seed, args.data)
    t_data = time.time() - t0
    train_ids, val_ids = split(data, cfg.data.val_fraction, args.data_seed)
    is_val = np.isin(data.obj, val_ids)
    grids = data.unpack_grids()
    cons = data.unpack_grids(constraints=True)
    train_grids = np.concatenate([grids[~is_val], cons])
    val_grids = grids[is_val]
    print(f"dataset {data_path} ({'rendered' if rendered else 'cached'}): "
          f"{len(train_grids)} training grids ({len(cons)} of constraints), "
          f"{len(val_grids)} validation grids of held-out objects")
    torch.manual_seed(args.seed)
    model = ShapeAutoencoder(cfg.shape.code, tuple(args.decoder_channels)).to(
        memory_format=torch.channels_last_3d)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=tcfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.epochs)
    ckpt_path = args.work / "autoencoder.ckpt"
    run_key = {"data": str(data_path), "seed": args.seed, "epochs": args.epochs,
               "batch": args.batch, "lr": args.lr, "max_grids": args.max_grids,
               "decoder_channels": list(args.decoder_channels)}
    start, history = 0, []
    ckpt = None if args.restart else models.load_checkpoint(ckpt_path)
    if ckpt and ckpt.get("run") == run_key:
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        start, history = ckpt["epoch"], ckpt["history"]
        print(f"resuming from {ckpt_path} at epoch {start}")
    rng = np.random.default_rng(args.seed + 1000 * start)
    t1 = time.time()
    for epoch in range(start, args.epochs):
        model.train()
        order = rng.permutation(len(train_grids))
        if args.max_grids:
            order = order[:args.max_grids]
        losses = []
        bar = tqdm(range(0, len(order), args.batch), desc=f"epoch {epoch + 1}/{args.epochs}")
        for b in bar:
            x = torch.from_numpy(augment(train_grids[order[b:b + args.batch]], rng)[:, None]
                                 .astype(np.float32)).to(memory_format=torch.channels_last_3d)
            loss = loss_fn(model(x), x, tcfg.pos_weight)
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
            bar.set_postfix(loss=round(float(np.mean(losses[-20:])), 4))
        sched.step()
        entry = {"epoch": epoch + 1, "loss": float(np.mean(losses)),
                 "val_iou": evaluate(model, val_grids)}
        history.append(entry)
        print(json.dumps(entry))
        models.save_checkpoint(ckpt_path, run=run_key, model=model.state_dict(),
                               optimizer=opt.state_dict(), scheduler=sched.state_dict(),
                               epoch=epoch + 1, history=history)
    t_train = time.time() - t1
    model = model.to(memory_format=torch.contiguous_format)
    card = {
        "task": "3-D conv autoencoder on 32^3 object grids at 0.25 m (7.8 mm voxels); encoder"
                " Conv3D(1,32,5)-ELU-MaxPool(2)-Conv3D(32,32,3)-ELU-MaxPool(2)-"
                "FC(6912,12) (paper Sec. IV-B)",
        "command": models.command_line(),
        "data": {"file": data_path.name, "train_grids": int(len(train_grids)),
                 "constraint_grids": int(len(cons)), "val_grids": int(len(val_grids)),
                 "sources": "sim_bridge training blocks/cylinders + perception_node.procedural"
                            " shapes + training-scene constraints; test shapes held out",
                 "generation": data.meta.get("settings", {})},
        "seed": args.seed, "epochs": args.epochs, "batch": args.batch, "lr": args.lr,
        "pos_weight": tcfg.pos_weight,
        "seconds": {"data": round(t_data, 1), "train": round(t_train, 1)},
        "metrics": {"val_iou_heldout_objects": round(history[-1]["val_iou"], 4)
                    if history else None,
                    "final_loss": round(history[-1]["loss"], 4) if history else None},
    }
    path = models.save_model("autoencoder", model, {"code": cfg.shape.code,
                                                    "decoder_channels":
                                                    list(model.decoder.channels)},
                             card, args.out)
    summary = {"weights": str(path), **card}
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
