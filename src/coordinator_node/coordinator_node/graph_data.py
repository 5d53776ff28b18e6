"""Labelled task graphs from the expert's dataset (sim_bridge.dataset), for training and scoring.

Node features are made exactly as live: the perception package's shape encoder E_phi turns the
stored 32^3 grids into 12-d codes, concatenated with the stored 3-D locations. Codes depend on
the encoder weights, so the featurised graphs are cached per dataset group under
DIR/features/<encoder digest>/, and recomputed when the encoder changes.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch
from torch_geometric.data import HeteroData
from tqdm import tqdm

from coordinator_node.graph import CURRENT, GraphInputs, attach_labels, build_graph


def encoder_digest() -> str:
    from perception_node.models import find_weights

    return hashlib.sha256(Path(find_weights("autoencoder")).read_bytes()).hexdigest()[:12]


def _encode(encoder, grids: np.ndarray, chunk: int = 128) -> np.ndarray:
    """E_phi of many grids: the dense forward in batches (faster than the per-grid sparse
    path when there are dozens at once; both give the same codes)."""
    out = []
    with torch.inference_mode():
        for i in range(0, len(grids), chunk):
            x = torch.as_tensor(grids[i:i + chunk, None], dtype=torch.float32)
            out.append(encoder(x).numpy())
    return np.concatenate(out).astype(np.float32)


def _group_codes(group, encoder) -> dict[str, np.ndarray]:
    from sim_bridge.dataset import unpack_voxels

    vox = group["voxels"]  # (K, N, 4096) packed
    k, n = vox.shape[:2]
    codes = _encode(encoder, unpack_voxels(vox.reshape(k * n, -1))).reshape(k, n, -1)
    c_codes = _encode(encoder, unpack_voxels(group["c_voxels"]))
    return {"codes": codes, "c_codes": c_codes}


def group_graphs(group, codes: dict[str, np.ndarray]) -> list[HeteroData]:
    """One labelled graph per pair of a dataset group (correspondence: identity)."""
    loc, c_loc = group["location"], group["c_location"]
    cons = np.concatenate([codes["c_codes"], c_loc], axis=1)
    graphs = []
    for p, (a, b) in enumerate(group["pair"]):
        cur = np.concatenate([codes["codes"][a], loc[a]], axis=1)
        goal = np.concatenate([codes["codes"][b], loc[b]], axis=1)
        data = build_graph(GraphInputs(cur, goal, cons, np.arange(len(cur))))
        data[CURRENT].pixels = torch.as_tensor(group["pixels"][a].astype(np.int64))
        attach_labels(data, group["select"][p], group["push"][p])
        data[CURRENT].at_goal = torch.as_tensor(group["at_goal"][p].astype(bool))
        data.group = int(group.meta["group"])
        data.scene = group.meta["scene"]
        graphs.append(data)
    return graphs


def load_graphs(root: str | Path, limit_groups: int | None = None,
                progress: bool = True) -> list[HeteroData]:
    """Every pair of the dataset under ``root`` as a labelled graph (cached features)."""
    from perception_node.pipeline import load_encoder
    from sim_bridge.dataset import Dataset

    ds = Dataset(root)
    cache = Path(root) / "features" / encoder_digest()
    cache.mkdir(parents=True, exist_ok=True)
    encoder = None
    graphs: list[HeteroData] = []
    paths = ds.paths[:limit_groups] if limit_groups else ds.paths
    for i, path in enumerate(tqdm(paths, desc="graphs", disable=not progress)):
        cached = cache / (path.stem + ".pt")
        if cached.is_file() and cached.stat().st_mtime >= path.stat().st_mtime:
            graphs.extend(torch.load(cached, weights_only=False))
            continue
        encoder = encoder or load_encoder()
        group = ds.group(i)
        made = group_graphs(group, _group_codes(group, encoder))
        group.close()
        torch.save(made, cached)
        graphs.extend(made)
    return graphs


def split_by_group(graphs: list[HeteroData], val_fraction: float,
                   seed: int) -> tuple[list[HeteroData], list[HeteroData]]:
    """Validation = whole groups (layouts and object sets never seen in training)."""
    groups = sorted({g.group for g in graphs})
    rng = np.random.default_rng(seed)
    n_val = max(1, int(round(val_fraction * len(groups))))
    val = set(rng.choice(groups, size=n_val, replace=False).tolist())
    return [g for g in graphs if g.group not in val], [g for g in graphs if g.group in val]
