"""The task graph and the coordinator networks: edge sets of a known scene, overfitting a tiny
dataset, and decisions that do not depend on the order the objects are listed in."""

import dataclasses

import numpy as np
import pytest
import torch

from coordinator_node.graph import (
    ALL_EDGE_TYPES,
    CONSTRAINT,
    CURRENT,
    EDGE_TYPES,
    GOAL,
    GraphError,
    GraphInputs,
    attach_labels,
    build_graph,
)
from coordinator_node.models import ARCHS, decide, make_model
from coordinator_node.training import evaluate, jitter_codes, train
from rearrange_common import config

torch.set_num_threads(1)  # graphs of a few nodes: one thread is fastest and leaves a core


def _edges(data, et):
    return sorted(map(tuple, data[et].edge_index.t().tolist()))


def test_known_scene_edges():
    rng = np.random.default_rng(0)
    inputs = GraphInputs(rng.normal(size=(3, 15)), rng.normal(size=(3, 15)),
                         rng.normal(size=(2, 15)), correspondence=[2, 0, -1])
    data = build_graph(inputs)
    assert data[CURRENT].x.shape == (3, 15) and data[CONSTRAINT].x.shape == (2, 15)
    assert _edges(data, (CURRENT, "near", CURRENT)) == [(0, 1), (0, 2), (1, 0), (1, 2), (2, 0),
                                                        (2, 1)]
    assert _edges(data, (CURRENT, "to", GOAL)) == [(0, 2), (1, 0)]
    assert _edges(data, (GOAL, "from", CURRENT)) == [(0, 1), (2, 0)]
    assert len(_edges(data, (CONSTRAINT, "holds", CURRENT))) == 6
    assert len(_edges(data, (GOAL, "in", CONSTRAINT))) == 6
    assert set(data.edge_types) == set(EDGE_TYPES)  # the cross relations only when asked
    crossed = build_graph(inputs, cross_edges=True)
    assert len(_edges(crossed, (CURRENT, "over", GOAL))) == 9
    assert _edges(crossed, (GOAL, "under", CURRENT))[:3] == [(0, 0), (0, 1), (0, 2)]
    assert set(crossed.edge_types) == set(ALL_EDGE_TYPES)
    for et in EDGE_TYPES:
        assert _edges(crossed, et) == _edges(data, et)


def test_cross_edges_follow_the_model_config():
    """Only a HetGNN trained with goal_cross_edges asks for the cross relations, and given a
    graph without them it says so instead of failing inside PyG."""
    import dataclasses

    from coordinator_node.models import reads_cross_edges

    cfg = config.coordinator()
    crossed = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, goal_cross_edges=True))
    assert not reads_cross_edges(ARCHS, cfg)
    assert reads_cross_edges(("hetgnn",), crossed) and reads_cross_edges(ARCHS, crossed)
    assert not reads_cross_edges(("gnn", "nerp"), crossed)
    rng = np.random.default_rng(3)
    inputs = GraphInputs(rng.normal(size=(3, 15)), rng.normal(size=(3, 15)),
                         rng.normal(size=(1, 15)), [0, 1, 2])
    model = make_model("hetgnn", crossed).eval()
    with pytest.raises(GraphError, match="cross_edges"):
        model(build_graph(inputs))
    with pytest.raises(GraphError, match="cross_edges"):  # the decision's numpy pass too
        decide(model, build_graph(inputs))
    with torch.no_grad():
        p_o, _ = model(build_graph(inputs, cross_edges=True))
    assert p_o.shape == (3,)


def test_graph_rejects_bad_inputs():
    x = np.zeros((2, 15))
    with pytest.raises(GraphError, match="claim one goal"):
        build_graph(GraphInputs(x, x, np.zeros((0, 15)), [1, 1]))
    with pytest.raises(GraphError, match="no current objects"):
        build_graph(GraphInputs(np.zeros((0, 15)), x, np.zeros((0, 15)), []))
    with pytest.raises(GraphError, match="NaN"):
        build_graph(GraphInputs(np.full((2, 15), np.nan), x, np.zeros((0, 15)), [0, 1]))
    with pytest.raises(GraphError, match="one goal index per current"):
        build_graph(GraphInputs(x, x, np.zeros((0, 15)), [0]))


def _toy(rng, n=None):
    """A toy rule the networks can learn: move the object farthest from its goal, push it if
    it is low (z < 0.05)."""
    n = n or int(rng.integers(3, 7))
    cur = rng.normal(size=(n, 15)).astype(np.float32)
    goal = cur + rng.normal(scale=0.3, size=(n, 15)).astype(np.float32)
    dist = np.linalg.norm(cur[:, 12:] - goal[:, 12:], axis=1)
    data = build_graph(GraphInputs(cur, goal, rng.normal(size=(1, 15)), np.arange(n)))
    data[CURRENT].pixels = torch.tensor(rng.integers(100, 9000, n))
    low = torch.as_tensor(cur[:, 14] < 0.05, dtype=torch.float32)
    # the expert's facts behind the rule (direct, occupant, graspable): a factored action
    # head learns push-if-low as "a direct path where low", everything graspable
    data[CURRENT].y_aux = torch.stack([low, torch.zeros_like(low), torch.ones_like(low)], 1)
    for store in (CURRENT, GOAL, CONSTRAINT):  # the mirror image (train.mirror_prob) keeps
        data[store].x_mirror = data[store].x.clone()  # distances and heights: same labels
        data[store].x_mirror[:, 13] *= -1
    return attach_labels(data, (dist == dist.max()).astype(float), (cur[:, 14] < 0.05))


@pytest.mark.parametrize("arch", ["hetgnn", "gnn"])
def test_overfits_tiny_dataset(arch):
    rng = np.random.default_rng(1)
    graphs = [_toy(rng) for _ in range(16)]
    torch.manual_seed(0)
    model = make_model(arch)
    cfg = config.coordinator()
    before = evaluate(model, arch, graphs, cfg)["loss"]
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, epochs=200, patience=200, batch_size=16, lr=3e-3, weight_decay=0.0,
        code_noise=0.0))
    train(model, arch, graphs, graphs, cfg, progress=False)
    after = evaluate(model, arch, graphs, cfg)
    assert after["loss"] < 0.1 * before, (before, after)


@pytest.mark.parametrize("arch", ARCHS)
def test_decision_invariant_to_object_order(arch):
    rng = np.random.default_rng(2)
    torch.manual_seed(0)
    model = make_model(arch)
    n = 6
    cur, goal = rng.normal(size=(n, 15)), rng.normal(size=(n, 15))
    cons = rng.normal(size=(2, 15))
    pixels = rng.integers(100, 9000, n)
    corr = rng.permutation(n)
    base = build_graph(GraphInputs(cur, goal, cons, corr))
    base[CURRENT].pixels = torch.tensor(pixels)
    d0 = decide(model, base)
    perm = rng.permutation(n)
    gperm = rng.permutation(n)
    inv_g = np.argsort(gperm)
    shuffled = build_graph(GraphInputs(cur[perm], goal[gperm], cons[::-1].copy(),
                                       inv_g[corr[perm]]))
    shuffled[CURRENT].pixels = torch.tensor(pixels[perm])
    d1 = decide(model, shuffled)
    assert perm[d1.index] == d0.index
    assert d1.push == d0.push and d1.p_o == pytest.approx(d0.p_o, abs=1e-5)


def test_code_jitter_moves_only_the_object_codes_by_the_asked_scale():
    rng = np.random.default_rng(4)
    graphs = [_toy(rng, 6) for _ in range(64)]
    from torch_geometric.loader import DataLoader

    batch = next(iter(DataLoader(graphs, batch_size=64)))
    std = torch.linspace(0.5, 2.0, 12)
    before = batch[CURRENT].x.clone()
    out = jitter_codes(batch, 0.3, std, torch.Generator().manual_seed(0))
    for store in (CURRENT, GOAL):
        delta = out[store].x - batch[store].x
        assert torch.equal(delta[:, 12:], torch.zeros_like(delta[:, 12:]))  # locations kept
        measured = delta[:, :12].std(0) / std
        assert torch.allclose(measured, torch.full((12,), 0.3), atol=0.06), measured
    assert torch.equal(out[CONSTRAINT].x, batch[CONSTRAINT].x)
    assert not torch.equal(out[CURRENT].x, batch[CURRENT].x)
    assert torch.equal(batch[CURRENT].x, before)  # the input batch is left as it was


def test_learning_rate_decays_only_after_the_validation_loss_stalls():
    rng = np.random.default_rng(5)
    train_graphs = [_toy(rng) for _ in range(16)]
    # validation labels the rule contradicts: its loss soon stops falling
    val_graphs = [_toy(rng) for _ in range(8)]
    for g in val_graphs:
        g[CURRENT].y_object = 1.0 - g[CURRENT].y_object
    cfg = config.coordinator()
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, epochs=12, patience=100, batch_size=16, lr=1e-2, weight_decay=0.0,
        code_noise=0.0, lr_decay=0.5, lr_decay_patience=2))
    torch.manual_seed(0)
    history = train(make_model("hetgnn"), "hetgnn", train_graphs, val_graphs, cfg,
                    progress=False).history
    best, stale, lr = float("inf"), 0, 1e-2
    for row in history:  # the schedule replayed from the validation losses
        if row["val_loss"] < best - 1e-6:
            best, stale = row["val_loss"], 0
        else:
            stale += 1
            if stale >= 2:
                lr, stale = lr * 0.5, 0
        assert row["lr"] == pytest.approx(lr)  # the rate set after this epoch
    assert history[-1]["lr"] < 1e-2, "the validation loss never stalled in 12 epochs"


def test_cosine_schedule_spends_a_fixed_budget_of_epochs_from_lr_to_its_floor():
    """train.lr_schedule cosine: half a cosine from lr to lr x lr_decay over the epochs,
    whatever the validation loss does (the plateau rule waits for it to stall)."""
    import math

    rng = np.random.default_rng(6)
    graphs = [_toy(rng) for _ in range(16)]
    cfg = config.coordinator()
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, epochs=5, patience=100, batch_size=16, lr=1e-2, lr_decay=0.01,
        lr_schedule="cosine"))
    history = train(make_model("hetgnn"), "hetgnn", graphs, graphs, cfg,
                    progress=False).history
    assert len(history) == 5
    for row in history[:-1]:  # the rate set after epoch e, the one epoch e + 1 trains with
        e = row["epoch"]
        want = 1e-4 + (1e-2 - 1e-4) * (1 + math.cos(math.pi * e / 4)) / 2
        assert row["lr"] == pytest.approx(want)
    assert history[-2]["lr"] == pytest.approx(1e-4)  # the last epoch trains at the floor


def test_auxiliary_targets_train_a_head_that_is_not_saved():
    """loss.aux_targets: a head on the current embeddings learns the expert's facts during
    training (here a learnable one: the object stands low) and is not part of the network."""
    rng = np.random.default_rng(6)
    graphs = [_toy(rng) for _ in range(16)]
    for g in graphs:
        low = (g[CURRENT].x[:, 14] < 0.05).float()
        g[CURRENT].y_aux = torch.stack([low, 1.0 - low, torch.zeros_like(low)], 1)
    cfg = config.coordinator()
    cfg = dataclasses.replace(
        cfg, loss=dataclasses.replace(cfg.loss, aux_weight=0.5, aux_targets=("direct",
                                                                           "occupant")),
        train=dataclasses.replace(cfg.train, epochs=60, patience=100, batch_size=16,
                                  lr=3e-3, weight_decay=0.0, code_noise=0.0,
                                  mirror_prob=0.0))
    torch.manual_seed(0)
    model = make_model("hetgnn", cfg)
    keys = set(model.state_dict())
    history = train(model, "hetgnn", graphs, graphs, cfg, progress=False).history
    assert history[-1]["train_aux_loss"] < 0.2 * history[0]["train_aux_loss"], history
    assert set(model.state_dict()) == keys  # the head stays outside the saved weights
    plain = dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, aux_weight=0.0))
    row = train(make_model("hetgnn", plain), "hetgnn", graphs, graphs, dataclasses.replace(
        plain, train=dataclasses.replace(plain.train, epochs=1)), progress=False).history[0]
    assert "train_aux_loss" not in row


def test_listwise_term_rewards_ranking_an_optimal_object_first():
    """loss.listwise_weight: -log of the softmax mass on the optimal objects among those not
    at their goal. Near zero where an optimal object leads by far, large where a wrong one
    does, log(n movable) for equal scores; objects at their goal take no mass."""
    from torch_geometric.loader import DataLoader

    from coordinator_node.training import listwise_loss

    rng = np.random.default_rng(7)
    graphs = [_toy(rng, n=4) for _ in range(3)]
    for g in graphs:
        g[CURRENT].at_goal = torch.tensor([False, False, False, True])
        g[CURRENT].y_object = torch.tensor([1.0, 0.0, 0.0, 0.0])
    batch = next(iter(DataLoader(graphs, batch_size=3)))
    y = batch[CURRENT].y_object
    assert float(listwise_loss(3.0 * y, batch, 0.1)) < 1e-6
    assert float(listwise_loss(3.0 * (1.0 - y), batch, 0.1)) > 10.0
    even = torch.zeros_like(y)
    assert float(listwise_loss(even, batch, 0.1)) == pytest.approx(np.log(3.0), abs=1e-5)
    # the object at its goal, scored highest, changes nothing
    at_goal = batch[CURRENT].at_goal.float()
    assert float(listwise_loss(even + 9.0 * at_goal, batch, 0.1)) == pytest.approx(
        np.log(3.0), abs=1e-5)
    # a graph with every object at its goal adds nothing and keeps the gradients finite
    done = _toy(rng, n=4)
    done[CURRENT].at_goal = torch.ones(4, dtype=torch.bool)
    done[CURRENT].y_object = torch.zeros(4)
    mixed = next(iter(DataLoader([*graphs, done], batch_size=4)))
    scores = torch.zeros(len(mixed[CURRENT].y_object), requires_grad=True)
    loss = listwise_loss(scores, mixed, 0.1)
    loss.backward()
    assert float(loss) == pytest.approx(np.log(3.0), abs=1e-5)
    assert torch.isfinite(scores.grad).all()


def test_pairwise_term_orders_objects_by_the_plan_cost_moving_each_first():
    """loss.pairwise_weight: scores in the order of the excess cost (optimal 0, then 1, then
    no plan) give a loss near zero, the reverse order a large one, equal scores log 2 per
    pair; objects at their goal are in no pair; data without first_cost is a clear error."""
    from torch_geometric.loader import DataLoader

    from coordinator_node.training import pairwise_loss

    rng = np.random.default_rng(3)
    graphs = [_toy(rng, n=4) for _ in range(2)]
    for g in graphs:
        g[CURRENT].at_goal = torch.tensor([False, False, False, True])
        g[CURRENT].y_object = torch.tensor([1.0, 0.0, 0.0, 0.0])
        g[CURRENT].y_excess = torch.tensor([0.0, 1.0, float("nan"), 0.0])
    batch = next(iter(DataLoader(graphs, batch_size=2)))
    ordered = torch.tensor([3.0, 2.0, 1.0, 9.0] * 2)
    assert float(pairwise_loss(ordered, batch, 0.1)) < 1e-3
    assert float(pairwise_loss(-ordered, batch, 0.1)) > 5.0
    even = torch.zeros(8, requires_grad=True)
    loss = pairwise_loss(even, batch, 0.1)
    loss.backward()
    assert float(loss) == pytest.approx(np.log(2.0), abs=1e-5)
    assert float(even.grad[3]) == 0.0 and float(even.grad[0]) < 0.0
    for g in graphs:
        g[CURRENT].y_excess = torch.full((4,), float("nan"))
    with pytest.raises(ValueError, match="relabel_dataset"):
        pairwise_loss(even, next(iter(DataLoader(graphs, batch_size=2))), 0.1)


def test_graded_target_tells_near_optimal_first_objects_they_are_near():
    """loss.graded_temperature: the optimal first objects keep 1, one whose best plan costs
    1 more gets exp(-1 / T), one no plan moves first (NaN excess) or at its goal 0; without
    the dataset's first_cost the loss names the relabelling to run."""
    from types import SimpleNamespace

    from coordinator_node.training import graded_target, loss_terms

    cur = SimpleNamespace(y_object=torch.tensor([1.0, 0.0, 0.0, 0.0]),
                          y_excess=torch.tensor([0.0, 1.0, 3.0, float("nan")]))
    got = graded_target(cur, 1.0)
    want = torch.tensor([1.0, float(np.exp(-1.0)), float(np.exp(-3.0)), 0.0])
    assert torch.allclose(got, want)
    assert torch.allclose(graded_target(cur, 1e-3), cur.y_object)  # cold: the 0/1 labels
    graph = _toy(np.random.default_rng(0), n=4)
    loss_cfg = dataclasses.replace(config.coordinator().loss, graded_temperature=1.0)
    p = torch.zeros(4)
    with pytest.raises(ValueError, match="relabel_dataset"):
        loss_terms("hetgnn", p, p, graph, loss_cfg)
    graph[CURRENT].y_excess = torch.full((4,), float("nan"))  # a folder made before revision 4
    with pytest.raises(ValueError, match="relabel_dataset"):
        loss_terms("hetgnn", p, p, graph, loss_cfg)
    graph[CURRENT].y_excess = torch.zeros(4)
    assert torch.isfinite(loss_terms("hetgnn", p, p, graph, loss_cfg))
