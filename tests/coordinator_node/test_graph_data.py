"""The training graphs: features cached per group, labels always read from the group file."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from coordinator_node import graph_data as gd
from coordinator_node.graph import CURRENT
from sim_bridge import dataset as ds

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "dataset_sample"


@pytest.fixture
def data(tmp_path):
    shutil.copytree(SAMPLE, tmp_path / "data", ignore=shutil.ignore_patterns("features"))
    return tmp_path / "data"


def _no_featurising(*_args, **_kwargs):
    raise AssertionError("features were recomputed")


def test_features_are_cached_and_labels_follow_the_group_file(data, monkeypatch):
    graphs = gd.load_graphs(data, limit_groups=1, progress=False)
    grp = ds.Dataset(data).group(0)
    assert len(graphs) == grp.n_pairs
    for p, g in enumerate(graphs):
        want = torch.as_tensor(grp["select"][p], dtype=torch.float32)
        assert torch.equal(g[CURRENT].y_object, want)
        a = int(grp["pair"][p][0])  # the expert's facts, in config.AUX_TARGETS order
        facts = np.stack([grp["direct"][p], grp["occupant"][p], grp["graspable"][a]], 1)
        assert torch.equal(g[CURRENT].y_aux, torch.as_tensor(facts, dtype=torch.float32))
        excess = g[CURRENT].y_excess  # the graded target's: 0 on the optimal first objects
        assert torch.all(excess[g[CURRENT].y_object > 0.5] == 0)
        assert torch.all(torch.nan_to_num(excess, nan=0.0) >= 0)
    cache = data / "features" / gd.features_digest() / (grp.path.stem + ".pt")
    assert cache.is_file()

    monkeypatch.setattr(gd, "group_features", _no_featurising)
    again = gd.load_graphs(data, limit_groups=1, progress=False)  # read back, not recomputed
    assert all(torch.equal(a[CURRENT].x, b[CURRENT].x) for a, b in zip(graphs, again, strict=True))

    # A relabelled group (same images, new labels): the cache stands, the labels are new.
    with np.load(grp.path) as z:
        arrays = {k: z[k] for k in z.files if k != "meta"}
        meta = json.loads(str(z["meta"]))
    arrays["select"] = 1 - arrays["select"]
    ds.write_group(grp.path, arrays, meta)
    relabelled = gd.load_graphs(data, limit_groups=1, progress=False)
    assert torch.equal(relabelled[0][CURRENT].y_object,
                       torch.as_tensor(arrays["select"][0], dtype=torch.float32))

    # Features made from other images are not used.
    saved = torch.load(cache, weights_only=False)
    torch.save({**saved, "images": "other"}, cache)
    with pytest.raises(AssertionError, match="recomputed"):
        gd.load_graphs(data, limit_groups=1, progress=False)


def test_pooled_folders_keep_their_groups_apart(data, tmp_path):
    """Two dataset folders (here the same sample twice) pool into one training set whose
    group ids differ between folders, so validation still takes whole groups of one."""
    from coordinator_node.train_coordinator import pooled_graphs

    second = tmp_path / "second"
    shutil.copytree(data, second)
    one = pooled_graphs([data], 1, 1, False)
    both = pooled_graphs([data, second], 1, 1, False)
    assert len(both) == 2 * len(one)
    assert len({g.group for g in both}) == 2 * len({g.group for g in one})
    assert [g.group for g in both[:len(one)]] == [g.group for g in one]  # the first unchanged
    train, val = gd.split_by_group(both, 0.5, 0)
    assert {g.group for g in train}.isdisjoint({g.group for g in val}) and train and val


def test_a_folder_from_before_first_cost_pools_with_one_after(data, tmp_path):
    """A folder made before planner revision 4 (no first_cost) still batches with one made
    after it: its graphs carry NaN excess costs, which only the graded target refuses."""
    from torch_geometric.loader import DataLoader

    old = tmp_path / "old"
    shutil.copytree(data, old)
    for path in ds.Dataset(old).paths:
        with np.load(path) as f:
            arrays = {k: f[k] for k in f.files if k not in ("meta", "first_cost")}
            meta = json.loads(str(f["meta"]))
        ds.write_group(path, arrays, meta)
    graphs = (gd.load_graphs(data, limit_groups=1, progress=False)
              + gd.load_graphs(old, limit_groups=1, progress=False))
    batch = next(iter(DataLoader(graphs, batch_size=len(graphs))))
    excess = batch[CURRENT].y_excess
    n_new = sum(g[CURRENT].num_nodes for g in graphs[:len(graphs) // 2])
    assert not torch.isnan(excess[:n_new]).all() and torch.isnan(excess[n_new:]).all()


def test_training_features_locate_objects_as_live_perception_does():
    """The graphs' object locations come from the simulator's masks; live ones from live
    segmentation. At an outline the median-filtered depth takes the background's depth,
    which live segmentation leaves out: kept, such pixels put a mustard bottle on a shelf
    24 cm off (held-out data). Every object of the sample within 6 mm of a live object."""
    from perception_node.pipeline import Perception

    dataset = ds.Dataset(SAMPLE)
    for i in range(len(dataset.paths)):
        grp = dataset.group(i)
        feats = gd.group_features(grp, Perception(threads=1))
        live = Perception(threads=1)
        live.set_background([grp.image(grp.n_images)["depth"]])
        for k in range(grp.n_images):
            img = grp.image(k)
            seen = np.array([o.centroid for o in live.observe(img["color"], img["depth"]).objects])
            for j in range(len(grp.object_ids)):
                z = feats["objects"][k, j, -3:]
                assert np.min(np.linalg.norm(seen - z, axis=1)) < 0.006, (grp.path.name, k, j)


def test_pixels_the_median_moved_onto_another_surface_are_not_the_objects():
    from types import SimpleNamespace

    from perception_node.segmentation import filter_depth
    from rearrange_common import config

    raw = np.full((40, 40), 1.0, dtype=np.float32)  # a wall 1 m away ...
    raw[10:30, 10:30] = 0.8  # ... and a box 20 cm in front of it
    filtered = filter_depth(raw, 5)
    filtered[10, 10] = 1.0  # the median took the wall's depth at the box's corner
    perception = SimpleNamespace(cfg=config.perception(), background=None)
    keep = gd.live_pixels(raw, filtered, perception)
    assert not keep[10, 10] and keep[20, 20] and keep[0, 0]
    perception.background = SimpleNamespace(depth=np.full_like(raw, 1.0))
    keep = gd.live_pixels(raw, filtered, perception)
    assert keep[20, 20] and not keep[0, 0]  # the wall itself is no foreground


def test_mirror_features_reflect_the_scene_across_the_robots_xz_plane(data):
    """train.mirror_prob: each graph also carries its mirror image's features, y negated and
    the codes of the y-flipped grids; mirror_batch picks them per graph."""
    from torch_geometric.loader import DataLoader

    from coordinator_node.training import mirror_batch

    grid = np.zeros((2, 4, 4, 4), bool)
    grid[0, 1, 0, 2] = True
    assert gd.mirrored(grid)[0, 1, 3, 2] and gd.mirrored(grid).sum() == 1
    assert np.array_equal(gd.mirrored(gd.mirrored(grid)), grid)
    assert np.allclose(gd.mirrored(np.array([[0.5, 0.2, 0.1]])), [[0.5, -0.2, 0.1]])

    graphs = gd.load_graphs(data, limit_groups=1, progress=False)
    for store in ("current", "goal", "constraint"):
        x, xm = graphs[0][store].x, graphs[0][store].x_mirror
        assert torch.allclose(xm[:, -3], x[:, -3]) and torch.allclose(xm[:, -1], x[:, -1])
        assert torch.allclose(xm[:, -2], -x[:, -2])
    # The codes are those of the mirrored solids: not the originals (the objects are not
    # all mirror-symmetric in the base frame), yet as near to them as a similar shape.
    codes, mcodes = graphs[0][CURRENT].x[:, :-3], graphs[0][CURRENT].x_mirror[:, :-3]
    assert not torch.allclose(codes, mcodes)
    nearest_other = torch.cdist(codes, codes).fill_diagonal_(float("inf")).min(1).values
    assert (torch.linalg.norm(codes - mcodes, dim=1) < nearest_other).float().mean() > 0.5

    batch = next(iter(DataLoader(graphs[:8], batch_size=8)))
    gen = torch.Generator().manual_seed(0)
    assert torch.equal(mirror_batch(batch, 1.0, gen)[CURRENT].x, batch[CURRENT].x_mirror)
    assert torch.equal(mirror_batch(batch, 0.0, gen)["constraint"].x, batch["constraint"].x)
    half = mirror_batch(batch, 0.5, gen)
    flipped = (half[CURRENT].x[:, -2] != batch[CURRENT].x[:, -2])
    n = batch.num_graphs
    per_graph = torch.zeros(n).index_add_(0, batch[CURRENT].batch, flipped.float())
    sizes = torch.bincount(batch[CURRENT].batch, minlength=n).float()
    assert set(torch.unique(per_graph / sizes).tolist()) <= {0.0, 1.0}  # whole graphs
