"""The coordinator networks: HetGNN (ours) and the learned baselines GNN and NeRP+Push.

HetGNN (paper Sec. IV-C): one graph-attention message function per edge type (PyG
HeteroConv), three attention layers, two MLP heads on the current nodes: object selection p_o
(trained with a Huber loss against 1 for an optimal first object) and action p_a (push
probability, BCE). GNN: the same graph with its types erased (one homogeneous GAT). NeRP+Push:
a k-GNN (GraphConv, Morris et al.) over object centres only, pick-place always except that
objects whose mask is larger than a threshold are pushed.

Four measured choices beyond the paper's text (docs/coordinator.md):
- Inputs are standardised (``InputNorm``, statistics of the training graphs kept in the
  weights): the shape codes span tens of units while locations span decimetres, and
  unscaled, the location signal (what the choice of object depends on) is lost.
- The attention is GATv2 (``model.conv: gatv2``, Brody et al. 2022), not the original GAT:
  GAT's attention ranks neighbours the same way for every receiving node ("static"), so a
  current object cannot attend to *the* object standing on its goal; validation
  object-selection accuracy on 60 groups was 0.90 with GAT and 0.98 with GATv2. Both
  graph baselines use the same convolution, so the comparison stays fair.
- Each edge's attention also reads the source's location minus the destination's
  (``model.edge_offset_scale_m``, ``edge_options``): validation loss 0.230 -> 0.198 with the
  learning-rate decay; both graph networks read them.
- HetGNN's action head is factored (``model.action_head: factored``): the expert's action is
  push unless the object is graspable and has no direct push path, so the head gives those
  two facts' logits and combines them by that rule (``factored_push_logit``); graspable is
  read from the node's own features (an MLP on them), a direct path from its embedding, and
  training adds a BCE on each fact. With one MLP on the embedding, the tuna can (8.6 cm
  across, never graspable) was called a pick-place in 15-34 % of its views; held-out action
  accuracy of one network 0.930 -> 0.953 (docs/coordinator.md).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import torch
from torch import nn
from torch_geometric.data import HeteroData
from torch_geometric.nn import GATConv, GATv2Conv, GraphConv, HeteroConv

from coordinator_node.edge_geometry import PATH_FEATURES, path_features
from coordinator_node.ensemble import Ensemble
from coordinator_node.graph import (
    CONSTRAINT,
    CROSS_EDGE_TYPES,
    CURRENT,
    EDGE_TYPES,
    GOAL,
    NODE_TYPES,
    require_relations,
)
from coordinator_node.hetero_attention import (
    RelationPlan,
    fused_hetero_gatv2,
    plan_relations,
    supports_fusion,
)
from coordinator_node.hetgnn_inference import numpy_forward
from rearrange_common import config

ARCHS = ("hetgnn", "gnn", "nerp")
CONVS = {"gat": GATConv, "gatv2": GATv2Conv}


class InputNorm(nn.Module):
    """Per-feature standardisation of the node features, one set of statistics for object
    nodes (current and goal share a feature space) and one for constraints; fitted once on
    the training graphs and saved with the weights (buffers)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        for name in ("obj_mean", "con_mean"):
            self.register_buffer(name, torch.zeros(dim))
        for name in ("obj_std", "con_std"):
            self.register_buffer(name, torch.ones(dim))

    @torch.no_grad()
    def fit(self, graphs) -> None:
        obj = torch.cat([torch.cat([g[CURRENT].x, g[GOAL].x]) for g in graphs])
        con = torch.cat([g[CONSTRAINT].x for g in graphs])
        self.obj_mean.copy_(obj.mean(0))
        self.obj_std.copy_(obj.std(0).clamp_min(1e-4))
        if len(con) > 1:
            self.con_mean.copy_(con.mean(0))
            self.con_std.copy_(con.std(0).clamp_min(1e-4))

    def forward(self, x: torch.Tensor, node_type: str) -> torch.Tensor:
        if node_type == CONSTRAINT:
            return (x - self.con_mean) / self.con_std
        return (x - self.obj_mean) / self.obj_std


def edge_options(cfg: config.CoordinatorModel, location_dim: int) -> dict:
    """The attention layers' edge-attribute arguments: with ``edge_offset_scale_m`` > 0,
    each edge carries its source's location minus its destination's, in units of that scale
    (zero on the self loops), and with ``edge_path_features`` the object relations' push-path
    distances after it (``edge_geometry``; zero on every other relation). Messages stay the
    source's projection; the attributes enter the attention, so a node can weigh a neighbour
    by where it stands relative to itself and to its path."""
    if cfg.edge_offset_scale_m <= 0:
        return {}
    extra = PATH_FEATURES if cfg.edge_path_features else 0
    return {"edge_dim": location_dim + extra, "fill_value": 0.0}


def scaled_locations(data: HeteroData, location_dim: int, scale: float
                     ) -> dict[str, torch.Tensor] | None:
    """Each node type's locations in units of ``scale`` (the edge offsets' inputs), or None
    when the networks take no edge offsets (``scale`` 0)."""
    if scale <= 0:
        return None
    return {t: data[t].x[:, -location_dim:] / scale for t in NODE_TYPES}


def graph_path_features(data: HeteroData, location_dim: int, scale: float
                        ) -> dict[tuple, torch.Tensor]:
    """``edge_geometry.path_features`` of a (batched) graph, from its raw locations."""
    locations = {t: data[t].x[:, -location_dim:] for t in (CURRENT, GOAL)}
    return path_features(locations, {et: data[et].edge_index for et in EDGE_TYPES}, scale)


def edge_attr_dict(pos: dict[str, torch.Tensor], extra: dict | None,
                   edges: dict[tuple, torch.Tensor]) -> dict[tuple, torch.Tensor]:
    """Every edge's attribute as PyG's convolutions take it: the offset, then (with
    ``extra``) the path features, zeros on relations that have none."""
    out = {}
    for et, ei in edges.items():
        attr = pos[et[0]][ei[0]] - pos[et[2]][ei[1]]
        if extra is not None:
            more = extra.get(et)
            attr = torch.cat([attr, more if more is not None
                              else attr.new_zeros(len(attr), PATH_FEATURES)], 1)
        out[et] = attr
    return out


def _mlp(inp: int, hidden: int, dropout: float, out: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.ELU(), nn.Dropout(dropout),
                         nn.Linear(hidden, out))


# The factored head's logits, in this order (graph_data's ``y_aux`` columns of the same names
# are their training targets).
ACTION_FACTORS = ("graspable", "direct")


def factored_push_logit(grasp: torch.Tensor, direct: torch.Tensor) -> torch.Tensor:
    """The push logit of the expert's rule, push unless graspable and without a direct path:
    P(pick-place) = P(graspable) x P(no direct path), from the two factors' logits."""
    log_pick = (nn.functional.logsigmoid(grasp) + nn.functional.logsigmoid(-direct)
                ).clamp_max(-1e-6)
    return torch.log(-torch.expm1(log_pick)) - log_pick


def auxiliary_head(cfg: config.CoordinatorConfig) -> nn.Module | None:
    """The training-only head that predicts ``loss.aux_targets`` on the current nodes'
    final embeddings (None when there are none): it is not part of the saved network."""
    n = len(cfg.loss.aux_targets)
    if n == 0 or cfg.loss.aux_weight <= 0:
        return None
    return _mlp(cfg.model.hidden, cfg.model.head_hidden, cfg.model.dropout, out=n)


class _CurrentHeads(nn.Module):
    """The object and action heads on the current nodes' final embeddings, which a
    subclass's ``current_embeddings`` computes (a training-only head can read them too)."""

    object_head: nn.Module
    action_head: nn.Module
    factored: bool = False  # the push logit is factored_push_logit(grasp_head, action_head)

    def forward(self, data: HeteroData) -> tuple[torch.Tensor, torch.Tensor]:
        return self.heads(self.current_embeddings(data), data[CURRENT].x)

    def heads(self, cur: torch.Tensor, x_cur: torch.Tensor
              ) -> tuple[torch.Tensor, torch.Tensor]:
        """(p_o, push logit) of the current nodes' final embeddings ``cur`` (and, for a
        factored action head, their raw input features ``x_cur``)."""
        p_o = self.object_head(cur).squeeze(-1)
        if self.factored:
            grasp, direct = self.action_factors(cur, x_cur).unbind(-1)
            return p_o, factored_push_logit(grasp, direct)
        return p_o, self.action_head(cur).squeeze(-1)

    def action_factors(self, cur: torch.Tensor, x_cur: torch.Tensor) -> torch.Tensor:
        """A factored head's (graspable, direct) logits per current node (ACTION_FACTORS)."""
        grasp = self.grasp_head(self.norm(x_cur, CURRENT)).squeeze(-1)
        return torch.stack([grasp, self.action_head(cur).squeeze(-1)], -1)

    def current_embeddings(self, data: HeteroData) -> torch.Tensor:
        raise NotImplementedError


class HetGNN(_CurrentHeads):
    """Heterogeneous graph attention network with object and action heads on current nodes."""

    def __init__(self, in_dim: int, cfg: config.CoordinatorModel,
                 location_dim: int = 3) -> None:
        super().__init__()
        h = cfg.hidden
        self.location_dim = location_dim
        if h % cfg.heads:
            raise ValueError(f"hidden {h} must be divisible by heads {cfg.heads}")
        conv = CONVS[cfg.conv]
        self.norm = InputNorm(in_dim)
        self.embed = nn.ModuleDict({t: nn.Linear(in_dim, h) for t in NODE_TYPES})
        self.edge_scale = cfg.edge_offset_scale_m
        self.path_features = cfg.edge_path_features
        edge = edge_options(cfg, location_dim)
        self.edge_types = EDGE_TYPES + (CROSS_EDGE_TYPES if cfg.goal_cross_edges else ())
        # Only the current nodes' final embeddings reach the heads, so the last layer keeps
        # just the message functions into current nodes (same outputs, fewer calls).
        self.layer_edges = [[et for et in self.edge_types
                             if layer < cfg.layers - 1 or et[2] == CURRENT]
                            for layer in range(cfg.layers)]
        with warnings.catch_warnings():  # PyG warns that the last layer skips goal and
            warnings.filterwarnings("ignore", "There exist node types")  # constraint: wanted
            self.convs = nn.ModuleList(
                HeteroConv({
                    et: conv(h if et[0] == et[2] else (h, h), h // cfg.heads, heads=cfg.heads,
                             add_self_loops=et[0] == et[2], dropout=cfg.dropout, **edge)
                    for et in types}, aggr="sum")
                for types in self.layer_edges)
        self.fused = all(supports_fusion(c) for c in self.convs)
        self.object_head = _mlp(h, cfg.head_hidden, cfg.dropout)
        self.action_head = _mlp(h, cfg.head_hidden, cfg.dropout)
        # "factored" (model.action_head): the push label is the expert's rule over two facts,
        # learnt as such. Graspable is the object's own shape and reach, so it is read from
        # the node's own features (no neighbour's message blurs the opening width); whether
        # a direct push path exists is its surroundings', read from the embedding.
        self.factored = cfg.action_head == "factored"
        self.grasp_head = (_mlp(in_dim, cfg.head_hidden, cfg.dropout) if self.factored
                           else None)

    def current_embeddings(self, data: HeteroData) -> torch.Tensor:
        """The current nodes' embeddings after the last layer (what the heads read)."""
        x = {t: nn.functional.elu(self.embed[t](self.norm(data[t].x, t))) for t in NODE_TYPES}
        require_relations(data, self.edge_types)
        all_edges = {et: data[et].edge_index for et in self.edge_types}
        sizes = {t: v.size(0) for t, v in x.items()}
        pos = scaled_locations(data, self.location_dim, self.edge_scale)
        extra = (graph_path_features(data, self.location_dim, self.edge_scale)
                 if self.path_features else None)
        plans: dict[tuple, RelationPlan] = {}  # layers with the same edge types share one
        for conv, types in zip(self.convs, self.layer_edges, strict=True):
            edges = {et: all_edges[et] for et in types}
            if self.fused:
                plan = plans.get(tuple(types))
                if plan is None:
                    plan = plans[tuple(types)] = plan_relations(
                        conv, types, sizes, edges, attributed=extra)
                out = fused_hetero_gatv2(conv, types, x, edges, plan, positions=pos,
                                         extra=extra)
            elif pos is not None:
                out = conv(x, edges, edge_attr_dict=edge_attr_dict(pos, extra, edges))
            else:
                out = conv(x, edges)
            x = {t: x[t] + nn.functional.elu(out[t]) if t in out else x[t] for t in NODE_TYPES}
        return x[CURRENT]


class HomogeneousGNN(_CurrentHeads):
    """The GNN baseline: the same nodes and edges, one GAT for all, no node or edge types."""

    def __init__(self, in_dim: int, cfg: config.CoordinatorModel,
                 location_dim: int = 3) -> None:
        super().__init__()
        h = cfg.hidden
        self.norm = InputNorm(in_dim)
        self.embed = nn.Linear(in_dim, h)
        self.edge_scale = cfg.edge_offset_scale_m
        self.path_features = cfg.edge_path_features
        self.location_dim = location_dim
        self.convs = nn.ModuleList(CONVS[cfg.conv](h, h // cfg.heads, heads=cfg.heads,
                                                   dropout=cfg.dropout,
                                                   **edge_options(cfg, location_dim))
                                   for _ in range(cfg.layers))
        self.object_head = _mlp(h, cfg.head_hidden, cfg.dropout)
        self.action_head = _mlp(h, cfg.head_hidden, cfg.dropout)

    def current_embeddings(self, data: HeteroData) -> torch.Tensor:
        # Types are erased, but each node is scaled by its own kind's statistics first.
        normed = HeteroData()
        pos = scaled_locations(data, self.location_dim, self.edge_scale)
        for t in NODE_TYPES:
            normed[t].x = self.norm(data[t].x, t)
        edges = {et: data[et].edge_index for et in EDGE_TYPES}
        attrs = None
        if pos is not None:
            extra = (graph_path_features(data, self.location_dim, self.edge_scale)
                     if self.path_features else None)
            attrs = edge_attr_dict(pos, extra, edges)
        for et in EDGE_TYPES:
            normed[et].edge_index = edges[et]
            if attrs is not None:
                normed[et].edge_attr = attrs[et]
        homo = normed.to_homogeneous(node_attrs=["x"],
                                     edge_attrs=None if attrs is None else ["edge_attr"],
                                     add_node_type=True, add_edge_type=False)
        edge_attr = None if attrs is None else homo.edge_attr
        x = nn.functional.elu(self.embed(homo.x))
        for conv in self.convs:
            x = x + nn.functional.elu(conv(x, homo.edge_index, edge_attr=edge_attr))
        return x[homo.node_type == NODE_TYPES.index(CURRENT)]


class NerpPush(nn.Module):
    """NeRP-style k-GNN object selector over object centres; the action is a mask-size rule."""

    def __init__(self, cfg: config.CoordinatorModel, nerp: config.NerpBaseline,
                 in_dim: int, location_dim: int = 3) -> None:
        super().__init__()
        h = cfg.hidden
        self.k = nerp.k_neighbours
        # The mask-size rule's threshold: nerp.push_mask_pixels until fitted on the
        # training graphs (``fit_push_threshold``), then saved with the weights.
        self.register_buffer("push_mask_pixels", torch.tensor(float(nerp.push_mask_pixels)))
        self.location_dim = location_dim
        self.norm = InputNorm(in_dim)
        self.embed = nn.Linear(location_dim + 1, h)  # centre + current/goal flag
        self.convs = nn.ModuleList(GraphConv(h, h) for _ in range(cfg.layers))
        self.object_head = _mlp(h, cfg.head_hidden, cfg.dropout)

    @torch.no_grad()
    def fit_push_threshold(self, graphs) -> float:
        """The mask size above which to push that best reproduces the expert's actions on
        the training graphs (objects not yet at their goal): the strongest version of the
        rule, so the baseline is not weakened by a guessed number."""
        pix, push = [], []
        for g in graphs:
            cur = g[CURRENT]
            keep = ~cur.at_goal if hasattr(cur, "at_goal") else torch.ones(
                cur.num_nodes, dtype=torch.bool)
            pix.append(cur.pixels[keep].float())
            push.append(cur.y_action[keep] > 0.5)
        pix_all, push_all = torch.cat(pix), torch.cat(push)
        candidates = torch.unique(pix_all)
        best, best_acc = float(self.push_mask_pixels), -1.0
        for t in torch.quantile(candidates, torch.linspace(0, 1, 201)).tolist():
            acc = float(((pix_all > t) == push_all).float().mean())
            if acc > best_acc:
                best, best_acc = t, acc
        self.push_mask_pixels.fill_(best)
        return best

    def forward(self, data: HeteroData) -> tuple[torch.Tensor, torch.Tensor]:
        cur, goal = data[CURRENT], data[GOAL]
        loc = -self.location_dim
        pos = torch.cat([self.norm(cur.x, CURRENT)[:, loc:], self.norm(goal.x, GOAL)[:, loc:]])
        flag = torch.cat([torch.ones(len(cur.x), 1), torch.zeros(len(goal.x), 1)])
        batch = torch.cat([_batch_of(cur, len(cur.x)), _batch_of(goal, len(goal.x))])
        edges = _knn_edges(pos, batch, self.k)
        # Each current object also links to its own goal (goal nodes follow the current ones).
        pair = data[(CURRENT, "to", GOAL)].edge_index + torch.tensor([[0], [len(cur.x)]])
        edges = torch.cat([edges, pair, pair.flip(0)], 1)
        x = nn.functional.elu(self.embed(torch.cat([pos, flag], 1)))
        for conv in self.convs:
            x = x + nn.functional.elu(conv(x, edges))
        p_o = self.object_head(x[: len(cur.x)]).squeeze(-1)
        pixels = getattr(cur, "pixels", None)
        if pixels is None:
            pixels = torch.zeros(len(cur.x))
        # A fixed rule, expressed as a large logit so the shared decision code applies.
        p_a = (pixels.float() > self.push_mask_pixels).float() * 20.0 - 10.0
        return p_o, p_a


def _knn_edges(pos: torch.Tensor, batch: torch.Tensor, k: int) -> torch.Tensor:
    """Edges from each node's k nearest neighbours (same graph only) to the node.

    PyG's knn_graph needs torch-cluster or pyg-lib, neither of which installs here; graphs
    of a few objects make the dense distance matrix the cheaper way anyway.
    """
    dist = torch.cdist(pos, pos)
    dist[batch[:, None] != batch[None, :]] = torch.inf
    dist.fill_diagonal_(torch.inf)
    k = min(k, max(1, len(pos) - 1))
    near = dist.topk(k, largest=False).indices
    dst = torch.arange(len(pos)).repeat_interleave(k)
    src = near.reshape(-1)
    keep = torch.isfinite(dist[dst, src])
    return torch.stack([src[keep], dst[keep]])


def _batch_of(store, n: int) -> torch.Tensor:
    batch = getattr(store, "batch", None)
    return batch if batch is not None else torch.zeros(n, dtype=torch.long)


def reads_cross_edges(archs, cfg: config.CoordinatorConfig) -> bool:
    """Whether graphs for any of ``archs`` must carry ``graph.CROSS_EDGE_TYPES``: only a
    HetGNN configured with ``model.goal_cross_edges`` reads them (the GNN baseline reads the
    paper's relations, NeRP+Push none)."""
    return cfg.model.goal_cross_edges and "hetgnn" in tuple(archs)


def make_model(arch: str, cfg: config.CoordinatorConfig | None = None) -> nn.Module:
    """One network of ``arch`` (an ensemble's member: ``ensemble.Ensemble`` holds several)."""
    cfg = cfg or config.coordinator()
    in_dim = cfg.graph.shape_code_dim + cfg.graph.location_dim
    if arch == "hetgnn":
        return HetGNN(in_dim, cfg.model, cfg.graph.location_dim)
    if arch == "gnn":
        return HomogeneousGNN(in_dim, cfg.model, cfg.graph.location_dim)
    if arch == "nerp":
        return NerpPush(cfg.model, cfg.nerp, in_dim, cfg.graph.location_dim)
    raise ValueError(f"unknown arch {arch!r} (known: {', '.join(ARCHS)})")


@dataclass(frozen=True)
class Decision:
    """Which current object to move and how (paper Alg. 1 lines 16-21)."""

    index: int  # into the current objects, in the caller's order
    p_o: float
    p_a: float  # push probability
    push: bool


def network_outputs(model: nn.Module, data: HeteroData) -> tuple[torch.Tensor, torch.Tensor]:
    """(p_o, push logit) per current node for one decision: HetGNNs (one, or an ensemble's
    members all at once) through the numpy pass, the same function at a third of the cost;
    other networks through torch (an ensemble's forward: the members' mean)."""
    members = list(model.members) if isinstance(model, Ensemble) else [model]
    if all(isinstance(m, HetGNN) and m.fused for m in members):
        return tuple(torch.from_numpy(v) for v in numpy_forward(model, data))
    with torch.inference_mode():
        return model(data)


def decide(model: nn.Module, data: HeteroData, push_threshold: float = 0.5,
           movable: torch.Tensor | None = None) -> Decision:
    """object = argmax p_o (over ``movable`` current objects if given); push if p_a > 0.5."""
    if model.training:  # eval() walks every module: a few ms a decision on this CPU
        model.eval()
    p_o, logit = network_outputs(model, data)
    scores = p_o.clone()
    if movable is not None:
        scores[~movable] = -torch.inf
    index = int(torch.argmax(scores))
    p_a = float(torch.sigmoid(logit[index]))
    return Decision(index, float(p_o[index]), p_a, p_a > push_threshold)
