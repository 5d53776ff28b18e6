"""The fused HeteroConv pass computes exactly what PyG's HeteroConv of GATv2Convs computes."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch_geometric.loader import DataLoader

from coordinator_node.graph import GraphInputs, build_graph
from coordinator_node.hetgnn_inference import numpy_forward
from coordinator_node.models import HetGNN, make_model


def _graphs(rng: np.random.Generator, cross: bool = False):
    sizes = [(7, 3), (4, 0), (1, 2), (5, 1)]  # no constraints, and a lone object
    return [build_graph(GraphInputs(rng.normal(size=(n, 15)), rng.normal(size=(n, 15)),
                                    rng.normal(size=(c, 15)), rng.permutation(n)),
                        cross_edges=cross)
            for n, c in sizes]


def _variant(heads: int, edge_scale: float = 0.0, path: bool = False, cross: bool = False):
    """The shipped configuration with ``heads`` attention heads, edge offsets in units of
    ``edge_scale`` metres (0: none), with ``path``, the object relations' path features
    (the test graphs' locations are N(0, 1): at a 1 m scale few of them are clipped) and,
    with ``cross``, the every-object-to-every-goal relations."""
    import dataclasses

    from rearrange_common import config

    cfg = config.coordinator()
    return dataclasses.replace(cfg, model=dataclasses.replace(
        cfg.model, heads=heads, edge_offset_scale_m=edge_scale, edge_path_features=path,
        goal_cross_edges=cross))


VARIANTS = [(1, 0.0, False, False), (4, 0.0, False, False), (1, 0.1, False, False),
            (4, 0.1, False, False), (1, 1.0, True, False), (4, 1.0, True, False),
            (1, 0.1, False, True), (4, 1.0, True, True)]


def _both(model: HetGNN, data):
    model.fused = True
    fused = model(data)
    model.fused = False
    reference = model(data)
    model.fused = True
    return fused, reference


@pytest.mark.parametrize(("heads", "edge_scale", "path", "cross"), VARIANTS)
def test_fused_pass_equals_heteroconv(heads, edge_scale, path, cross):
    torch.manual_seed(0)
    model = make_model("hetgnn", _variant(heads, edge_scale, path, cross)).eval()
    assert model.fused, "the shipped configuration (GATv2) should use the fused pass"
    graphs = _graphs(np.random.default_rng(0), cross)
    batch = next(iter(DataLoader(graphs, batch_size=len(graphs))))
    with torch.no_grad():
        # weights that make every attention coefficient matter
        for conv in model.convs:
            for c in conv.convs.values():
                c.att.normal_(0, 1.0)
        for data in [*graphs, batch]:
            (po_f, pa_f), (po_r, pa_r) = _both(model, data)
            assert torch.allclose(po_f, po_r, atol=1e-5)
            assert torch.allclose(pa_f, pa_r, atol=1e-5)


@pytest.mark.parametrize(("edge_scale", "path", "cross"),
                         [(0.0, False, False), (0.1, False, False), (1.0, True, False),
                          (0.1, False, True)])
def test_fused_pass_gradients_equal_heteroconv(edge_scale, path, cross):
    torch.manual_seed(1)
    model = make_model("hetgnn", _variant(1, edge_scale, path, cross)).train()
    data = next(iter(DataLoader(_graphs(np.random.default_rng(1), cross), batch_size=4)))
    grads = []
    for fused in (True, False):
        model.zero_grad()
        model.fused = fused
        p_o, p_a = model(data)
        (p_o.square().sum() + p_a.sum()).backward()
        grads.append([p.grad.clone() for p in model.parameters() if p.grad is not None])
    assert len(grads[0]) == len(grads[1])
    # With the cross relations, float32 sums of ~100 terms in another order differ by 1e-4
    # relative; the paper's relations keep torch's default bound.
    rtol = 1e-4 if cross else 1e-5
    for a, b in zip(*grads, strict=True):
        assert torch.allclose(a, b, atol=1e-5, rtol=rtol)


@pytest.mark.parametrize("conv", ["gat"])
def test_other_convolutions_use_heteroconv(conv):
    import dataclasses

    from rearrange_common import config

    cfg = config.coordinator()
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, conv=conv))
    assert not make_model("hetgnn", cfg).fused


@pytest.mark.parametrize(("heads", "edge_scale", "path", "cross"), VARIANTS)
def test_numpy_decision_pass_equals_heteroconv_and_follows_new_weights(heads, edge_scale, path,
                                                                       cross):
    torch.manual_seed(2)
    model = make_model("hetgnn", _variant(heads, edge_scale, path, cross)).eval()
    graphs = _graphs(np.random.default_rng(2), cross)
    with torch.no_grad():
        for conv in model.convs:
            for c in conv.convs.values():
                c.att.normal_(0, 1.0)
        model.norm.obj_mean.normal_(0, 1.0)  # the standardisation folded into the embedding
        model.norm.obj_std.uniform_(0.5, 2.0)
        model.norm.con_mean.normal_(0, 1.0)
        for step in range(2):
            if step:  # a weight update (or a load) must reach the cached numpy copy
                model.object_head[3].bias.add_(1.0)
                model.convs[1].convs[("current", "near", "current")].att.mul_(-1.0)
            for data in graphs:
                model.fused = False
                po_r, pa_r = model(data)
                model.fused = True
                po_n, pa_n = numpy_forward(model, data)
                assert np.allclose(po_n, po_r.numpy(), atol=1e-4)
                assert np.allclose(pa_n, pa_r.numpy(), atol=1e-4)


def test_dead_weights_are_zeroed_without_changing_the_decision():
    from rearrange_common.dead_weights import zero_dead_weights

    torch.manual_seed(3)
    model = make_model("hetgnn").eval()
    data = _graphs(np.random.default_rng(3))[0]
    with torch.no_grad():
        lin = model.convs[0].convs[("current", "near", "current")].lin_l
        lin.weight[:, ::2] = 1e-35  # what weight decay leaves of weights no gradient reaches
        before = numpy_forward(model, data)
        assert zero_dead_weights(model) == lin.weight[:, ::2].numel()
        assert (lin.weight[:, ::2] == 0).all() and (lin.weight[:, 1::2] != 0).all()
        after = numpy_forward(model, data)
    assert all(np.allclose(a, b, atol=1e-6) for a, b in zip(before, after, strict=True))


@pytest.mark.parametrize(("edge_scale", "path", "columns"),
                         [(0.1, False, slice(None)), (1.0, True, slice(3, None))])
def test_edge_attributes_reach_every_path(edge_scale, path, columns):
    """With edge offsets (and path features), the PyG reference, the fused pass and the numpy
    pass all read them: the same graph with those edge weights zeroed decides differently."""
    torch.manual_seed(4)
    model = make_model("hetgnn", _variant(1, edge_scale, path)).eval()
    data = _graphs(np.random.default_rng(4))[0]
    with torch.no_grad():
        outputs = []
        for zeroed in (False, True):
            if zeroed:
                for conv in model.convs:
                    for c in conv.convs.values():
                        c.lin_edge.weight[:, columns] = 0.0
            model.fused = False
            reference = model(data)[0].numpy()
            model.fused = True
            outputs.append((reference, model(data)[0].numpy(), numpy_forward(model, data)[0]))
    for with_edges, without in zip(*outputs, strict=True):
        assert not np.allclose(with_edges, without, atol=1e-4)


def test_numpy_pass_reuses_plans_only_for_the_same_graph_shape():
    """Two graphs of the same sizes but another correspondence must not share a plan."""
    torch.manual_seed(5)
    model = make_model("hetgnn", _variant(1, 0.1)).eval()
    rng = np.random.default_rng(5)
    cur, goal, cons = rng.normal(size=(5, 15)), rng.normal(size=(5, 15)), rng.normal(size=(2, 15))
    with torch.no_grad():
        for c in model.convs[0].convs.values():
            c.att.normal_(0, 1.0)
        for corr in ([0, 1, 2, 3, 4], [1, 0, 2, 4, 3], [0, 1, 2, 3, 4], [-1, 0, 2, 4, 3]):
            data = build_graph(GraphInputs(cur, goal, cons, corr))
            model.fused = False
            reference = model(data)[0].numpy()
            assert np.allclose(numpy_forward(model, data)[0], reference, atol=1e-4), corr
