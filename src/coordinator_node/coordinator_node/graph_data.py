"""Labelled task graphs from the expert's dataset (sim_bridge.dataset), for training and scoring.

Node features are made exactly as the running perception makes them, from the stored images:
the constraint nodes come from the group's empty-scene depth through the same empty-scene
model (``Perception.set_background``), and every object's grid, 3-D location and shape code
from its depth pixels (the median-filtered frame, as live) through
``perception_node.pipeline.object_geometry`` and E_phi. Only the instance masks are the
simulator's (the dataset's ground truth; live segmentation agrees to a mean IoU of 0.97), less
the pixels a live mask cannot hold (``live_pixels``).
Features depend on the encoder weights and on perception.yaml, so they are cached per dataset
group under DIR/features/<digest of both>/gNNNNN.pt, with a digest of the group's images: a
group regenerated with new images is featurised again, one only relabelled
(``sim_bridge.relabel_dataset``) is not. The graphs are rebuilt from the cached features and
the group's current labels at every load (a fraction of a second per group).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import torch
from torch_geometric.data import HeteroData
from tqdm import tqdm

from coordinator_node.graph import (
    CONSTRAINT,
    CURRENT,
    GOAL,
    GraphInputs,
    attach_labels,
    build_graph,
)

FEATURES_VERSION = 5  # bump when the way features are computed from the images changes
# (3: the cache holds per-image features and the images' digest, not the labelled graphs;
# 4: the simulator's masks keep only the pixels a live mask can hold, ``live_pixels``;
# 5: also the mirror image's features, ``mirrored``, for train.mirror_prob)
MIRROR_AXIS = 1  # y, across the robot's x-z plane: the grids' axis (i, j, k) = (x, y, z)


def encoder_digest() -> str:
    from perception_node.models import find_weights

    return hashlib.sha256(Path(find_weights("autoencoder")).read_bytes()).hexdigest()[:12]


def features_digest() -> str:
    """Encoder weights + perception.yaml + FEATURES_VERSION: what the cached features hang on."""
    from rearrange_common.config import config_dir

    h = hashlib.sha256(encoder_digest().encode())
    h.update((Path(config_dir()) / "perception.yaml").read_bytes())
    h.update(str(FEATURES_VERSION).encode())
    return f"{encoder_digest()}-{h.hexdigest()[:8]}"


def _encode(encoder, grids: np.ndarray, chunk: int = 128) -> np.ndarray:
    """E_phi of many grids: the dense forward in batches (faster than the per-grid sparse
    path when there are dozens at once; both give the same codes)."""
    out = []
    with torch.inference_mode():
        for i in range(0, len(grids), chunk):
            x = torch.as_tensor(grids[i:i + chunk, None], dtype=torch.float32)
            out.append(encoder(x).numpy())
    return np.concatenate(out).astype(np.float32)


def live_pixels(raw: np.ndarray, filtered: np.ndarray, perception) -> np.ndarray:
    """The pixels a live mask can hold, for the simulator's masks: in front of the empty
    scene in the median-filtered depth (live's foreground test, ``segmentation.foreground``)
    and where the filter left the depth on the surface the pixel shows (within live's depth
    edge, ``segmentation.depth_edge_m`` + ``depth_edge_relative``). At an object's outline
    the 5 x 5 median takes a neighbour's depth, often the background's: live segmentation
    leaves such pixels out (not foreground, or split off at the depth edge as a speck), but
    a simulator mask kept them, and a handful of points 20-40 cm off stretched the object's
    bounds so far that its 0.25 m grid held almost none of it (a mustard bottle on a shelf
    located 24 cm off, its code that of an empty grid; live perception: 5 mm)."""
    from perception_node.segmentation import foreground

    seg = perception.cfg.segmentation
    edge = seg.depth_edge_m + seg.depth_edge_relative * raw
    keep = (raw > 0) & (np.abs(filtered - raw) <= edge)
    if perception.background is not None:
        keep &= foreground(filtered, perception.background, perception.cfg.background)
    return keep


def group_features(group, perception) -> dict[str, np.ndarray]:
    """Per image and object [code, z] (K, N, 15), and the constraint features (C, 15), as the
    live perception computes them from the group's images (see the module docstring)."""
    from perception_node.frames import CameraModel, check_depth
    from perception_node.geometry import backproject, to_base
    from perception_node.pipeline import object_geometry
    from perception_node.segmentation import filter_depth
    from sim_bridge.dataset import MASK_OBJECT0

    camera = CameraModel.from_config()
    cfg = perception.cfg
    perception.set_background([group.image(group.n_images)["depth"]])
    constraints = perception.constraints
    supports = [s for c in constraints for s in c.supports]
    n = len(group.object_ids)
    grids, locs = [], []
    for k in range(group.n_images):
        img = group.image(k)
        raw = check_depth(img["depth"], camera, 0.0)
        depth = filter_depth(raw, cfg.segmentation.median_kernel)
        seen = live_pixels(raw, depth, perception)
        for i in range(n):
            mask = img["mask"] == MASK_OBJECT0 + i
            kept = mask & seen
            pts, _ = backproject(depth, camera, kept if kept.sum() >= 3 else mask)
            if len(pts) < 3:  # hidden in this view (the sampler keeps objects visible)
                raise ValueError(f"{group.path.name}: object {i} not visible in image {k}")
            geom = object_geometry(to_base(pts, camera), supports, cfg)
            grids.append(geom.voxels.occupancy)
            locs.append(geom.centroid)
    grids, locs = np.stack(grids), np.asarray(locs, np.float32)
    con_locs = np.asarray([c.centroid for c in constraints], np.float32).reshape(-1, 3)
    codes, mirror_codes = _encode(perception.encoder, grids), _encode(perception.encoder,
                                                                      mirrored(grids))
    none = np.zeros((0, codes.shape[1]), np.float32)
    con_codes = np.stack([c.shape_code for c in constraints]) if constraints else none
    mirror_con_codes = (_encode(perception.encoder, mirrored(np.stack(
        [c.voxels.occupancy for c in constraints]))) if constraints else none)
    shape = (group.n_images, n, -1)
    return {"objects": _rows(codes, locs).reshape(shape),
            "constraints": _rows(con_codes, con_locs),
            "objects_mirror": _rows(mirror_codes, mirrored(locs)).reshape(shape),
            "constraints_mirror": _rows(mirror_con_codes, mirrored(con_locs))}


def _rows(codes: np.ndarray, locs: np.ndarray) -> np.ndarray:
    """Node features [code, z], one row per object view or constraint."""
    return np.concatenate([codes, locs], axis=1).astype(np.float32)


def mirrored(a: np.ndarray) -> np.ndarray:
    """Locations (M, 3) or occupancy grids (M, n, n, n) reflected across the robot's x-z
    plane (y -> -y): the mirror-image scene (``train.mirror_prob``)."""
    if a.ndim == 2:
        out = a.copy()
        out[:, MIRROR_AXIS] *= -1
        return out
    return np.ascontiguousarray(np.flip(a, axis=1 + MIRROR_AXIS))


def group_graphs(group, features: dict[str, np.ndarray],
                 cross_edges: bool = False) -> list[HeteroData]:
    """One labelled graph per pair of a dataset group (correspondence: identity);
    ``cross_edges`` as ``graph.build_graph``."""
    objects, cons = features["objects"], features["constraints"]
    first_cost = _optional(group, "first_cost")
    graphs = []
    for p, (a, b) in enumerate(group["pair"]):
        cur, goal = objects[a], objects[b]
        data = build_graph(GraphInputs(cur, goal, cons, np.arange(len(cur))),
                           cross_edges=cross_edges)
        data[CURRENT].pixels = torch.as_tensor(group["pixels"][a].astype(np.int64))
        attach_labels(data, group["select"][p], group["push"][p])
        if "objects_mirror" in features:  # the mirror-image scene (training.mirror_batch)
            for store, x in ((CURRENT, features["objects_mirror"][a]),
                             (GOAL, features["objects_mirror"][b]),
                             (CONSTRAINT, features["constraints_mirror"])):
                data[store].x_mirror = torch.as_tensor(x, dtype=data[store].x.dtype)
        # The expert's per-object facts behind the labels (training.aux_targets)
        data[CURRENT].y_aux = torch.as_tensor(np.stack(
            [group["direct"][p], group["occupant"][p], group["graspable"][a]], axis=1
        ).astype(np.float32))
        data[CURRENT].at_goal = torch.as_tensor(group["at_goal"][p].astype(bool))
        # The graded target's excess cost (planner revision 4); NaN where the folder predates
        # it, so that folders of both kinds still batch together.
        data[CURRENT].y_excess = torch.as_tensor(
            first_cost[p] - group["cost"][p] if first_cost is not None
            else np.full(len(cur), np.nan, np.float32))
        data.group = int(group.meta["group"])
        data.scene = group.meta["scene"]
        data.object_names = list(group.object_ids)  # the current nodes' objects, in order
        graphs.append(data)
    return graphs


def _optional(group, key: str) -> np.ndarray | None:
    """A group array that older dataset folders lack, or None."""
    try:
        return np.asarray(group[key], dtype=np.float32)
    except KeyError:
        return None


def _featurise_one(job: tuple[str, int]) -> bool:
    """Worker: cache one group's features unless they are cached already; True if made."""
    from perception_node.pipeline import Perception
    from sim_bridge.dataset import Dataset

    root, i = job
    ds = Dataset(root)
    group = ds.group(i)
    path = Path(root) / "features" / features_digest() / (ds.paths[i].stem + ".pt")
    try:
        if cached_features(path, group) is not None:
            return False
        global _PERCEPTION
        if _PERCEPTION is None:
            _PERCEPTION = Perception(threads=1)
        save_features(path, group, group_features(group, _PERCEPTION))
        return True
    finally:
        group.close()


_PERCEPTION = None


def featurise(root: str | Path, workers: int = 2, limit_groups: int | None = None,
              progress: bool = True) -> int:
    """Fill the feature cache of every group in ``workers`` processes (one Perception each);
    ``load_graphs`` then only reads it. Returns the number of groups featurised."""
    from rearrange_common.parallel import imap_progress
    from sim_bridge.dataset import Dataset

    n = len(Dataset(root).paths)
    n = min(n, limit_groups) if limit_groups else n
    (Path(root) / "features" / features_digest()).mkdir(parents=True, exist_ok=True)
    jobs = [(str(root), i) for i in range(n)]
    return sum(imap_progress(_featurise_one, jobs, workers, "features", disable=not progress))


def load_graphs(root: str | Path, limit_groups: int | None = None,
                progress: bool = True, cross_edges: bool = False) -> list[HeteroData]:
    """Every pair of the dataset under ``root`` as a labelled graph (cached features);
    ``cross_edges`` as ``graph.build_graph`` (the model config's ``goal_cross_edges``)."""
    from perception_node.pipeline import Perception
    from sim_bridge.dataset import Dataset

    ds = Dataset(root)
    cache = Path(root) / "features" / features_digest()
    cache.mkdir(parents=True, exist_ok=True)
    perception = None
    graphs: list[HeteroData] = []
    paths = ds.paths[:limit_groups] if limit_groups else ds.paths
    for i, path in enumerate(tqdm(paths, desc="graphs", disable=not progress)):
        group = ds.group(i)
        features = cached_features(cache / (path.stem + ".pt"), group)
        if features is None:
            perception = perception or Perception(threads=None)
            features = group_features(group, perception)
            save_features(cache / (path.stem + ".pt"), group, features)
        graphs.extend(group_graphs(group, features, cross_edges))
        group.close()
    return graphs


def images_digest(group) -> str:
    """What a group's features hang on besides the encoder: its stored images."""
    h = hashlib.sha256(np.ascontiguousarray(group["png"]).tobytes())
    h.update(np.ascontiguousarray(group["png_offsets"]).tobytes())
    return h.hexdigest()[:16]


def cached_features(path: Path, group) -> dict[str, np.ndarray] | None:
    """The cached features of ``group``, or None if absent or made from other images."""
    if not path.is_file():
        return None
    saved = torch.load(path, weights_only=False)
    if not isinstance(saved, dict) or saved.get("images") != images_digest(group):
        return None
    return {k: saved[k] for k in ("objects", "constraints", "objects_mirror",
                                  "constraints_mirror") if k in saved}


def save_features(path: Path, group, features: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save({**features, "images": images_digest(group)}, tmp)
    tmp.replace(path)


def split_by_group(graphs: list[HeteroData], val_fraction: float,
                   seed: int) -> tuple[list[HeteroData], list[HeteroData]]:
    """Validation = whole groups (layouts and object sets never seen in training)."""
    groups = sorted({g.group for g in graphs})
    rng = np.random.default_rng(seed)
    n_val = max(1, int(round(val_fraction * len(groups))))
    val = set(rng.choice(groups, size=n_val, replace=False).tolist())
    return [g for g in graphs if g.group not in val], [g for g in graphs if g.group in val]
