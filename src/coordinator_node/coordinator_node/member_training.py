"""Training an ensemble's members (``ensemble.Ensemble``): one after another or in parallel
processes, each checkpointed as it ends so that an interrupted run resumes where it stopped.

Member k trains with ``train.seed + k`` (initialisation, batch order, code jitter) on the
split that ``train.seed`` draws, the same for every member. A checkpoint is reused only if
its fingerprint (data, features, groups, hyper-parameters, member seed) matches the run's.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import time
from collections.abc import Callable
from pathlib import Path

import torch

from coordinator_node.graph_data import split_by_group
from coordinator_node.models import make_model
from coordinator_node.training import evaluate, train
from rearrange_common import config
from rearrange_common.dead_weights import zero_dead_weights


def member_config(cfg: config.CoordinatorConfig, k: int) -> config.CoordinatorConfig:
    """Member k's configuration: the run's, with its own training seed."""
    return dataclasses.replace(cfg, train=dataclasses.replace(cfg.train,
                                                              seed=cfg.train.seed + k))


def fingerprint(arch: str, k: int, cfg: config.CoordinatorConfig, data: str,
                features: str, groups) -> str:
    """What member k's weights depend on, hashed."""
    m = member_config(cfg, k)
    blob = json.dumps({"arch": arch, "data": data, "features": features, "groups": groups,
                       "split_seed": cfg.train.seed,
                       "model": {k2: v for k2, v in m.model.__dict__.items() if k2 != "members"},
                       "loss": m.loss.__dict__, "train": m.train.__dict__},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def checkpoint(path: Path, fp: str) -> dict | None:
    """The member saved at ``path`` if it was trained for fingerprint ``fp``."""
    if not path.is_file():
        return None
    saved = torch.load(path, map_location="cpu", weights_only=True)
    return saved if saved.get("fingerprint") == fp else None


def train_one(arch: str, k: int, train_g, val_g, cfg: config.CoordinatorConfig, path: Path,
              fp: str) -> dict:
    """Trains member k, saves it (atomically) with its summary, and returns the saved dict."""
    member_cfg = member_config(cfg, k)
    torch.manual_seed(member_cfg.train.seed)
    model = make_model(arch, member_cfg)
    start = time.monotonic()
    result = train(model, arch, train_g, val_g, member_cfg)
    zero_dead_weights(model)
    val = evaluate(model, arch, val_g, member_cfg)
    saved = {"model": model.state_dict(), "arch": arch, "member": k, "fingerprint": fp,
             "summary": {"seed": member_cfg.train.seed, "epochs_run": result.epochs_run,
                         "best_epoch": result.best_epoch,
                         "train_seconds": round(time.monotonic() - start, 1),
                         "validation": {k2: round(v, 4) if isinstance(v, float) else v
                                        for k2, v in val.items()}}}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".partial")
    torch.save(saved, tmp)
    tmp.replace(path)
    return saved


def _worker(job) -> int:
    """A process's member: it loads the graphs itself (workers share no memory)."""
    arch, k, loader, cfg, threads, path, fp = job
    torch.set_num_threads(threads)
    train_g, val_g = split_by_group(loader(), cfg.train.val_fraction, cfg.train.seed)
    train_one(arch, k, train_g, val_g, cfg, path, fp)
    return k


def train_members(arch: str, cfg: config.CoordinatorConfig, folder: Path, fps: list[str],
                  train_g, val_g, loader: Callable[[], list], workers: int,
                  threads: int, fresh: bool = False) -> list[dict]:
    """Every member's saved dict, training those without a matching checkpoint in
    ``folder`` (every one with ``fresh``: the fingerprint does not see code changes): here
    with the graphs given, or with ``workers`` > 1 in that many processes that load the
    graphs through ``loader`` (a picklable callable)."""
    paths = [folder / f"{arch}-member{k}.pt" for k in range(len(fps))]
    members = [None if fresh else checkpoint(p, fp) for p, fp in zip(paths, fps, strict=True)]
    todo = [k for k, m in enumerate(members) if m is None]
    if todo:
        print(f"{arch}: training member(s) {todo} of {len(fps)} into {folder} "
              f"({len(fps) - len(todo)} resumed)")
    if workers > 1 and len(todo) > 1:
        jobs = [(arch, k, loader, cfg, threads, paths[k], fps[k]) for k in todo]
        with multiprocessing.get_context("spawn").Pool(min(workers, len(todo))) as pool:
            for k in pool.imap_unordered(_worker, jobs):
                members[k] = checkpoint(paths[k], fps[k])
                print(f"{arch}: member {k} done")
    else:
        for k in todo:
            members[k] = train_one(arch, k, train_g, val_g, cfg, paths[k], fps[k])
    missing = [k for k, m in enumerate(members) if m is None]
    if missing:
        raise RuntimeError(f"{arch}: member(s) {missing} did not save a checkpoint")
    return members
