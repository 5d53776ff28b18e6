"""Training and scoring of the coordinator networks on labelled task graphs.

Loss (paper Sec. IV-E): Huber(delta = 1.15) between the object head and the object label (1
for an optimal first object) + lambda = 0.65 x BCE between the action head and the push label.
NeRP+Push learns only the object head; its action is a fixed rule. A factored action head
(``model.action_head``) also gets ``loss.factor_weight`` x BCE on its graspable and direct-path
logits against the expert's facts, its graspable branch with its own lighter code jitter.
Early stopping keeps the weights of the best validation loss. Scores are per graph: the
object with the highest p_o must be one of the expert's optimal first moves; the push decision
(p_a > 0.5) must match the expert's action label, on the selected object and over all current
objects.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn
from torch_geometric.data import HeteroData
from torch_geometric.loader import DataLoader
from torch_geometric.utils import scatter
from tqdm import tqdm

from coordinator_node.graph import CURRENT, GOAL
from coordinator_node.models import ACTION_FACTORS, auxiliary_head
from rearrange_common import config


@dataclass
class TrainResult:
    arch: str
    epochs_run: int
    best_epoch: int
    best_val_loss: float
    seconds: float
    history: list[dict] = field(default_factory=list)


def loss_terms(arch: str, p_o: torch.Tensor, p_a: torch.Tensor, batch,
               cfg: config.CoordinatorLoss) -> torch.Tensor:
    cur = batch[CURRENT]
    target = cur.y_object if cfg.graded_temperature <= 0 else graded_target(
        cur, cfg.graded_temperature)
    loss = nn.functional.huber_loss(p_o, target, delta=cfg.huber_delta)
    if cfg.listwise_weight > 0:
        loss = loss + cfg.listwise_weight * listwise_loss(p_o, batch, cfg.listwise_temperature)
    if cfg.pairwise_weight > 0:
        loss = loss + cfg.pairwise_weight * pairwise_loss(p_o, batch, cfg.pairwise_temperature)
    if arch != "nerp":
        loss = loss + cfg.action_weight * nn.functional.binary_cross_entropy_with_logits(
            p_a, cur.y_action)
    return loss


def graded_target(cur, temperature: float) -> torch.Tensor:
    """exp(-excess / temperature) per current object, where excess is how much more the
    expert's best plan costs when that object moves first (0 for the optimal first objects,
    so they keep the target 1; an object no plan moves first, or at its goal, gets 0)."""
    graded = torch.exp(-plan_excess(cur, "graded_temperature") / temperature)
    return torch.where(cur.y_object > 0.5, torch.ones_like(graded), graded)


def plan_excess(cur, key: str) -> torch.Tensor:
    """Per current object, how much more the expert's best plan costs when it moves first
    (inf where no plan moves it first); a ValueError naming ``loss.<key>`` and the
    relabelling to run where the data predates the dataset's first_cost (planner revision
    4: the optimal objects' excess, 0 by definition, reads NaN there)."""
    excess = getattr(cur, "y_excess", None)
    if excess is None or bool(torch.isnan(excess[cur.y_object > 0.5]).any()):
        raise ValueError(f"loss.{key} > 0 needs the dataset's first_cost (planner "
                         "revision 4: python -m sim_bridge.relabel_dataset --data DIR)")
    return torch.nan_to_num(excess, nan=torch.inf)


def listwise_loss(p_o: torch.Tensor, batch, temperature: float) -> torch.Tensor:
    """Mean over graphs of -log of the softmax mass (scores over ``temperature``, among the
    objects not yet at their goal) on the expert's optimal first objects. The paper's Huber
    term scores each object on its own; the decision is an argmax within a graph, and this
    term asks for exactly that ranking (any optimal object may win)."""
    cur = batch[CURRENT]
    g = _graph_index(batch)
    n_graphs = int(g.max()) + 1 if len(g) else 0
    movable = _movable(cur)
    s = torch.where(movable, p_o / temperature, torch.full_like(p_o, -torch.inf))
    top = scatter(s, g, dim=0, dim_size=n_graphs, reduce="max").detach()
    e = torch.exp(s - top[g])
    best = movable & (cur.y_object > 0.5)
    mass_all = scatter(e, g, dim=0, dim_size=n_graphs, reduce="sum")
    mass_best = scatter(torch.where(best, e, torch.zeros_like(e)), g, dim=0,
                        dim_size=n_graphs, reduce="sum")
    has = scatter(best.float(), g, dim=0, dim_size=n_graphs, reduce="sum") > 0
    if not bool(has.any()):
        return p_o.sum() * 0.0
    return -(torch.log(mass_best[has]) - torch.log(mass_all[has])).mean()


def pairwise_loss(p_o: torch.Tensor, batch, temperature: float) -> torch.Tensor:
    """Mean over graphs of the mean logistic loss log(1 + exp(-(s_i - s_j) / temperature))
    over the ordered pairs (i, j) of objects not yet at their goal where the expert's best
    plan moving i first is cheaper than moving j first (``y_excess``; an object no plan moves
    first counts as dearest). Unlike the listwise term it also orders the near-optimal
    objects above the far ones, from the plan costs rather than the 0 / 1 labels."""
    cur = batch[CURRENT]
    cost = plan_excess(cur, "pairwise_weight")
    g = _graph_index(batch)
    movable = _movable(cur)
    pair = (g[:, None] == g[None, :]) & movable[:, None] & movable[None, :] \
        & (cost[:, None] < cost[None, :])
    if not bool(pair.any()):
        return p_o.sum() * 0.0
    i, j = pair.nonzero(as_tuple=True)
    per_pair = nn.functional.softplus(-(p_o[i] - p_o[j]) / temperature)
    n_graphs = int(g.max()) + 1
    per_graph = scatter(per_pair, g[i], dim=0, dim_size=n_graphs, reduce="mean")
    has = scatter(torch.ones_like(per_pair), g[i], dim=0, dim_size=n_graphs, reduce="sum") > 0
    return per_graph[has].mean()


def aux_loss(aux: torch.Tensor, batch, cfg: config.CoordinatorLoss) -> torch.Tensor:
    """Mean BCE of the auxiliary logits (of ``cfg.aux_targets``) against the expert's facts
    (graph_data's ``y_aux`` columns, in config.AUX_TARGETS order); training adds
    ``aux_weight`` x this to the paper's loss."""
    cols = [config.AUX_TARGETS.index(t) for t in cfg.aux_targets]
    return nn.functional.binary_cross_entropy_with_logits(aux, batch[CURRENT].y_aux[:, cols])


def factor_loss(factors: torch.Tensor, batch) -> torch.Tensor:
    """Mean BCE of a factored action head's logits (``models.ACTION_FACTORS``) against the
    expert's facts of the same names (graph_data's ``y_aux``)."""
    cols = [config.AUX_TARGETS.index(t) for t in ACTION_FACTORS]
    return nn.functional.binary_cross_entropy_with_logits(factors,
                                                          batch[CURRENT].y_aux[:, cols])


def _forward(model: nn.Module, aux_head: nn.Module | None, batch,
             local_x: torch.Tensor | None = None):
    """(p_o, p_a, aux logits or None, action factors' logits or None): the auxiliary head
    reads the same embeddings as the model's own heads; a factored action head's graspable
    branch reads ``local_x`` (the current nodes' features) if given, else the batch's."""
    factored = getattr(model, "factored", False)
    if aux_head is None and not factored:
        return (*model(batch), None, None)
    cur = model.current_embeddings(batch)
    x_cur = batch[CURRENT].x if local_x is None else local_x
    return (*model.heads(cur, x_cur), aux_head(cur) if aux_head is not None else None,
            model.action_factors(cur, x_cur) if factored else None)


def raise_batch(batch, max_shift: float, generator: torch.Generator):
    """A copy of ``batch`` with every graph lifted by its own U[0, max_shift] (m): current,
    goal and constraint nodes alike, so the scene is the same scene higher up (the support
    levels of the training layouts start at the table; test layouts have levels above
    levels). The location z is the last three features; its height the last."""
    out = copy.copy(batch)
    shift = torch.rand(batch.num_graphs, generator=generator) * max_shift
    for store in batch.node_types:
        x = batch[store].x.clone()
        b = getattr(batch[store], "batch", None)
        x[:, -1] += shift[b] if b is not None else shift[0]
        out[store].x = x
    return out


def mirror_batch(batch, prob: float, generator: torch.Generator):
    """A copy of ``batch`` in which each graph is, with probability ``prob``, its mirror
    image across the robot's x-z plane (the features ``graph_data`` stores as ``x_mirror``):
    the Panda (joint limits symmetric in joints 1, 3, 5, 7), the workspace and the expert's
    rules are symmetric about that plane, so the mirrored scene keeps the expert's labels,
    and the training layouts count twice."""
    out = copy.copy(batch)
    flip = torch.rand(batch.num_graphs, generator=generator) < prob
    for store in batch.node_types:
        x_mirror = getattr(batch[store], "x_mirror", None)
        if x_mirror is None:
            raise ValueError("train.mirror_prob > 0 needs the graphs' mirror features "
                             "(graph_data features version 5 or later)")
        b = getattr(batch[store], "batch", None)
        take = flip[b] if b is not None else flip[:1].expand(len(x_mirror))
        out[store].x = torch.where(take[:, None], x_mirror, batch[store].x)
    return out


def jitter_codes(batch, sigma: float, code_std: torch.Tensor, generator: torch.Generator):
    """A copy of ``batch`` whose object nodes' shape codes carry Gaussian noise of ``sigma``
    training standard deviations (``code_std``, per code feature), drawn afresh per node:
    a dataset of ~1,400 distinct objects lets the network learn each object's exact code
    instead of the shape it stands for, which fails on novel objects."""
    out = copy.copy(batch)
    dims = len(code_std)
    for store in (CURRENT, GOAL):
        x = batch[store].x.clone()
        x[:, :dims] += torch.randn(len(x), dims, generator=generator) * (sigma * code_std)
        out[store].x = x
    return out


def _movable(cur) -> torch.Tensor:
    """The current nodes not yet at their goal (all of them where the data has no
    ``at_goal``): as live, the only objects offered to the policy."""
    at_goal = getattr(cur, "at_goal", None)
    return ~at_goal if at_goal is not None else torch.ones(cur.num_nodes, dtype=torch.bool)


def _graph_index(batch) -> torch.Tensor:
    b = getattr(batch[CURRENT], "batch", None)
    return b if b is not None else torch.zeros(batch[CURRENT].num_nodes, dtype=torch.long)


def score_batch(p_o: torch.Tensor, p_a: torch.Tensor, batch,
                push_threshold: float = 0.5) -> dict[str, np.ndarray]:
    """Per-graph correctness of the object choice and of its action, and per-node actions."""
    cur = batch[CURRENT]
    g = _graph_index(batch)
    n_graphs = int(g.max()) + 1 if len(g) else 0
    # As live: objects already within tau of their goal are not offered to the policy, and
    # have no action to score.
    movable = _movable(cur)
    p_o = torch.where(movable, p_o, torch.full_like(p_o, -torch.inf))
    best = scatter(p_o, g, dim=0, dim_size=n_graphs, reduce="max")
    # the first node reaching its graph's maximum is the choice (argmax per graph)
    is_best = (p_o >= best[g]) & movable
    order = torch.arange(len(p_o))
    first = scatter(torch.where(is_best, order, len(p_o)), g, dim=0, dim_size=n_graphs,
                    reduce="min")
    chosen_ok = cur.y_object[first] > 0.5
    push = torch.sigmoid(p_a) > push_threshold
    action_ok_node = push == (cur.y_action > 0.5)
    return {"object_ok": chosen_ok.numpy(), "chosen_action_ok": action_ok_node[first].numpy(),
            "action_ok": action_ok_node[movable].numpy()}


def evaluate(model: nn.Module, arch: str, graphs: Sequence[HeteroData],
             cfg: config.CoordinatorConfig, batch_size: int = 256, batched: bool = False) -> dict:
    """object_selection_accuracy, action_accuracy (all current objects) and the chosen
    object's action accuracy, plus the mean loss, over ``graphs`` (or, with ``batched``,
    over already collated batches)."""
    model.eval()
    parts: dict[str, list[np.ndarray]] = {"object_ok": [], "chosen_action_ok": [],
                                          "action_ok": []}
    losses, count = 0.0, 0
    with torch.no_grad():
        for batch in (graphs if batched else DataLoader(list(graphs), batch_size=batch_size)):
            p_o, p_a = model(batch)
            losses += float(loss_terms(arch, p_o, p_a, batch, cfg.loss)) * batch.num_graphs
            count += batch.num_graphs
            for key, value in score_batch(p_o, p_a, batch, cfg.decision.push_threshold).items():
                parts[key].append(value)
    cat = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
    return {
        "graphs": count,
        "loss": losses / max(1, count),
        "object_selection_accuracy": float(cat["object_ok"].mean()) if count else 0.0,
        "action_accuracy": float(cat["action_ok"].mean()) if count else 0.0,
        "chosen_action_accuracy": float(cat["chosen_action_ok"].mean()) if count else 0.0,
    }


def train(model: nn.Module, arch: str, train_graphs: Sequence[HeteroData],
          val_graphs: Sequence[HeteroData], cfg: config.CoordinatorConfig | None = None,
          progress: bool = True) -> TrainResult:
    """Adam with early stopping on the validation loss; leaves the best weights in ``model``."""
    cfg = cfg or config.coordinator()
    t = cfg.train
    torch.manual_seed(t.seed)
    if hasattr(model, "norm"):
        model.norm.fit(train_graphs)
    if hasattr(model, "fit_push_threshold"):
        model.fit_push_threshold(train_graphs)
    code_std = (model.norm.obj_std[:cfg.graph.shape_code_dim].clone()
                if hasattr(model, "norm") else None)
    # Auxiliary targets (loss.aux_targets) train a head that is dropped afterwards: they
    # supervise the embeddings with the facts an expert's choice rests on (a free straight
    # path, standing on another's goal, graspable), not only with the choice.
    aux_head = auxiliary_head(cfg) if hasattr(model, "current_embeddings") else None
    factored = getattr(model, "factored", False)
    if (factored and cfg.loss.factor_weight > 0 and len(train_graphs)
            and "y_aux" not in train_graphs[0][CURRENT]):
        raise ValueError("the factored action head learns the expert's facts (y_aux, from "
                         "the dataset), which these graphs lack: set loss.factor_weight: 0")
    params = list(model.parameters()) + (list(aux_head.parameters()) if aux_head else [])
    optimiser = torch.optim.Adam(params, lr=t.lr, weight_decay=t.weight_decay)
    # lr_decay 1.0 keeps the rate constant; below 1, the rate shrinks by that factor whenever
    # the validation loss has not improved for lr_decay_patience epochs.
    # lr_schedule cosine: from lr down to lr x lr_decay over the epochs, whatever the loss does.
    if t.lr_schedule == "cosine":
        scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(
            optimiser, T_max=max(1, t.epochs - 1), eta_min=t.lr * t.lr_decay)
    elif t.lr_decay < 1.0:
        scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
            optimiser, factor=t.lr_decay, patience=t.lr_decay_patience - 1, threshold=1e-6,
            threshold_mode="abs")
    else:
        scheduler = None
    # Weight decay drives the weights no gradient reaches into denormal numbers, which this
    # CPU multiplies ~60x slower (rearrange_common.dead_weights); flush them to zero instead.
    torch.set_flush_denormal(True)
    # Collating thousands of small graphs costs more than the network; batch them once (a
    # seeded shuffle) and shuffle the order of the batches every epoch.
    batches = list(DataLoader(list(train_graphs), batch_size=t.batch_size, shuffle=True,
                              generator=torch.Generator().manual_seed(t.seed)))
    order_rng = np.random.default_rng(t.seed)
    shift_rng = torch.Generator().manual_seed(t.seed)
    val_batches = list(DataLoader(list(val_graphs), batch_size=256))
    best_loss, best_state, best_epoch, stale = float("inf"), None, 0, 0
    result = TrainResult(arch, 0, 0, float("inf"), 0.0)
    start = time.monotonic()
    bar = tqdm(range(1, t.epochs + 1), desc=f"train {arch}", disable=not progress)
    for epoch in bar:
        model.train()
        if aux_head is not None:
            aux_head.train()
        total, aux_total, seen = 0.0, 0.0, 0
        for i in order_rng.permutation(len(batches)):
            batch = batches[i]
            if t.mirror_prob > 0:
                batch = mirror_batch(batch, t.mirror_prob, shift_rng)
            if t.height_shift_m > 0:
                batch = raise_batch(batch, t.height_shift_m, shift_rng)
            local_x = None
            if factored and code_std is not None:
                # the graspable branch's own jitter: it must resolve the opening width
                local_x = jitter_codes(batch, t.grasp_code_noise, code_std,
                                       shift_rng)[CURRENT].x
            if t.code_noise > 0 and code_std is not None:
                batch = jitter_codes(batch, t.code_noise, code_std, shift_rng)
            optimiser.zero_grad()
            p_o, p_a, aux, factors = _forward(model, aux_head, batch, local_x)
            loss = loss_terms(arch, p_o, p_a, batch, cfg.loss)
            if factors is not None and cfg.loss.factor_weight > 0:
                loss = loss + cfg.loss.factor_weight * factor_loss(factors, batch)
            if aux is not None:
                extra = aux_loss(aux, batch, cfg.loss)
                loss = loss + cfg.loss.aux_weight * extra
                aux_total += float(extra.detach()) * batch.num_graphs
            loss.backward()
            optimiser.step()
            total += float(loss.detach()) * batch.num_graphs
            seen += batch.num_graphs
        val = evaluate(model, arch, val_batches, cfg, batched=True)
        if isinstance(scheduler, torch.optim.lr_scheduler.ReduceLROnPlateau):
            scheduler.step(val["loss"])
        elif scheduler is not None:
            scheduler.step()
        row = {"epoch": epoch, "lr": optimiser.param_groups[0]["lr"],
               "train_loss": total / max(1, seen), **{
            f"val_{k}": v for k, v in val.items() if k != "graphs"}}
        if aux_head is not None:
            row["train_aux_loss"] = aux_total / max(1, seen)
        result.history.append(row)
        bar.set_postfix(loss=f"{row['train_loss']:.4f}", val=f"{val['loss']:.4f}",
                        obj=f"{val['object_selection_accuracy']:.3f}")
        if val["loss"] < best_loss - 1e-6:
            best_loss, best_state, best_epoch, stale = val["loss"], copy.deepcopy(
                model.state_dict()), epoch, 0
        else:
            stale += 1
            if stale >= t.patience:
                break
    if best_state is not None:
        model.load_state_dict(best_state)
    result.epochs_run = len(result.history)
    result.best_epoch, result.best_val_loss = best_epoch, best_loss
    result.seconds = time.monotonic() - start
    return result
