"""The factored action head (model.action_head: factored): its push logit is the expert's
rule over its two factors, the numpy decision pass computes the same, and training
supervises the factors."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch_geometric.loader import DataLoader

from coordinator_node import hetgnn_inference
from coordinator_node.ensemble import Ensemble
from coordinator_node.graph import CURRENT, GraphInputs, build_graph
from coordinator_node.hetgnn_inference import numpy_forward
from coordinator_node.models import factored_push_logit, make_model
from coordinator_node.training import _forward, factor_loss
from rearrange_common import config
from rearrange_common.schema import ConfigError


def _cfg(head: str = "factored") -> config.CoordinatorConfig:
    cfg = config.coordinator()
    return dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, action_head=head))


def _graphs(rng: np.random.Generator):
    graphs = []
    for n, c in [(6, 2), (3, 0), (1, 1)]:
        g = build_graph(GraphInputs(rng.normal(size=(n, 15)), rng.normal(size=(n, 15)),
                                    rng.normal(size=(c, 15)), rng.permutation(n)))
        g[CURRENT].y_aux = torch.from_numpy(rng.integers(0, 2, size=(n, 3)).astype(np.float32))
        graphs.append(g)
    return graphs


def test_push_unless_graspable_without_a_direct_path():
    sure, unsure = 12.0, 0.0
    grasp = torch.tensor([sure, sure, -sure, -sure, unsure])
    direct = torch.tensor([-sure, sure, -sure, sure, unsure])
    p_push = torch.sigmoid(factored_push_logit(grasp, direct))
    assert p_push[0] < 1e-4  # graspable, no direct path: pick-place
    assert (p_push[1:4] > 1 - 1e-4).all()  # a direct path, or not graspable: push
    assert p_push[4] == pytest.approx(0.75, abs=1e-6)  # 1 - 0.5 x 0.5
    numpy = hetgnn_inference.factored_push_logit(grasp.numpy(), direct.numpy())
    assert np.allclose(numpy, factored_push_logit(grasp, direct).numpy(), atol=1e-5)


def test_numpy_decision_pass_equals_torch_for_one_network_and_an_ensemble():
    torch.manual_seed(3)
    members = [make_model("hetgnn", _cfg()).eval() for _ in range(2)]
    assert members[0].factored and members[0].grasp_head is not None
    with torch.no_grad():
        for m in members:  # logits large enough that the rule's shape matters
            m.action_head[3].weight.mul_(20.0)
            m.grasp_head[3].weight.mul_(20.0)
            m.norm.obj_mean.normal_(0, 1.0)  # the standardisation folded into the branch
            m.norm.obj_std.uniform_(0.5, 2.0)
    for model in (members[0], Ensemble(members).eval()):
        for data in _graphs(np.random.default_rng(3)):
            with torch.no_grad():
                p_o, logit = model(data)
            p_o_n, logit_n = numpy_forward(model, data)
            assert np.allclose(p_o_n, p_o.numpy(), atol=1e-4)
            assert np.allclose(logit_n, logit.numpy(), atol=1e-3)


def test_graspable_is_read_from_the_object_alone_and_a_direct_path_from_its_surroundings():
    torch.manual_seed(5)
    model = make_model("hetgnn", _cfg()).eval()
    data = _graphs(np.random.default_rng(5))[0]
    moved = data.clone()
    moved[CURRENT].x = data[CURRENT].x.clone()
    moved[CURRENT].x[1:, -3:] += 0.3  # every other object elsewhere, object 0 as it was
    with torch.no_grad():
        before = model.action_factors(model.current_embeddings(data), data[CURRENT].x)
        after = model.action_factors(model.current_embeddings(moved), moved[CURRENT].x)
    assert torch.allclose(before[0, 0], after[0, 0])  # graspable: the object's own
    assert not torch.allclose(before[0, 1], after[0, 1])  # direct: also its neighbours'


def test_training_supervises_the_factors_with_the_experts_facts():
    torch.manual_seed(4)
    model = make_model("hetgnn", _cfg()).train()
    batch = next(iter(DataLoader(_graphs(np.random.default_rng(4)), batch_size=3)))
    p_o, p_a, aux, factors = _forward(model, None, batch)
    assert aux is None and factors.shape == (batch[CURRENT].num_nodes, 2)
    optimiser = torch.optim.Adam(model.parameters(), lr=0.01)
    first = factor_loss(factors, batch).item()
    for _ in range(60):
        optimiser.zero_grad()
        loss = factor_loss(_forward(model, None, batch)[3], batch)
        loss.backward()
        optimiser.step()
    assert loss.item() < 0.2 * first
    plain = make_model("hetgnn", _cfg("mlp"))
    assert not plain.factored and _forward(plain, None, batch)[3] is None


def test_an_unknown_action_head_is_refused():
    with pytest.raises(ConfigError, match="action_head"):
        config.CoordinatorModel(64, 1, 3, 64, 0.0, action_head="both").check("model")


def test_training_a_factored_head_without_the_facts_says_so():
    from coordinator_node.training import train

    graphs = _graphs(np.random.default_rng(6))
    for g in graphs:
        del g[CURRENT].y_aux
        g[CURRENT].y_object = torch.zeros(g[CURRENT].num_nodes)
        g[CURRENT].y_action = torch.zeros(g[CURRENT].num_nodes)
    with pytest.raises(ValueError, match="factor_weight"):
        train(make_model("hetgnn", _cfg()), "hetgnn", graphs, graphs, _cfg(), progress=False)
