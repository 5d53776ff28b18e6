"""The coordinator networks: HetGNN (ours) and the learned baselines GNN and NeRP+Push.

HetGNN (paper Sec. IV-C): one GATConv message function per edge type (PyG HeteroConv), three
attention layers, two MLP heads on the current nodes: object selection p_o (trained with a
Huber loss against 1 for an optimal first object) and action p_a (push probability, BCE).
GNN: the same graph with its types erased (one homogeneous GAT). NeRP+Push: a k-GNN
(GraphConv, Morris et al.) over object centres only, pick-place always except that objects
whose mask is larger than a threshold are pushed.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn
from torch_geometric.data import HeteroData
from torch_geometric.nn import GATConv, GraphConv, HeteroConv

from coordinator_node.graph import CURRENT, EDGE_TYPES, GOAL, NODE_TYPES
from rearrange_common import config

ARCHS = ("hetgnn", "gnn", "nerp")


def _mlp(inp: int, hidden: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(nn.Linear(inp, hidden), nn.ELU(), nn.Dropout(dropout),
                         nn.Linear(hidden, 1))


class HetGNN(nn.Module):
    """Heterogeneous graph attention network with object and action heads on current nodes."""

    def __init__(self, in_dim: int, cfg: config.CoordinatorModel) -> None:
        super().__init__()
        h = cfg.hidden
        if h % cfg.heads:
            raise ValueError(f"hidden {h} must be divisible by heads {cfg.heads}")
        self.embed = nn.ModuleDict({t: nn.Linear(in_dim, h) for t in NODE_TYPES})
        self.convs = nn.ModuleList(
            HeteroConv({
                et: GATConv(h if et[0] == et[2] else (h, h), h // cfg.heads, heads=cfg.heads,
                            add_self_loops=et[0] == et[2], dropout=cfg.dropout)
                for et in EDGE_TYPES}, aggr="sum")
            for _ in range(cfg.layers))
        self.object_head = _mlp(h, cfg.head_hidden, cfg.dropout)
        self.action_head = _mlp(h, cfg.head_hidden, cfg.dropout)

    def forward(self, data: HeteroData) -> tuple[torch.Tensor, torch.Tensor]:
        x = {t: nn.functional.elu(self.embed[t](data[t].x)) for t in NODE_TYPES}
        edges = {et: data[et].edge_index for et in EDGE_TYPES}
        for conv in self.convs:
            out = conv(x, edges)
            x = {t: x[t] + nn.functional.elu(out[t]) if t in out else x[t] for t in NODE_TYPES}
        cur = x[CURRENT]
        return self.object_head(cur).squeeze(-1), self.action_head(cur).squeeze(-1)


class HomogeneousGNN(nn.Module):
    """The GNN baseline: the same nodes and edges, one GAT for all, no node or edge types."""

    def __init__(self, in_dim: int, cfg: config.CoordinatorModel) -> None:
        super().__init__()
        h = cfg.hidden
        self.embed = nn.Linear(in_dim, h)
        self.convs = nn.ModuleList(GATConv(h, h // cfg.heads, heads=cfg.heads,
                                           dropout=cfg.dropout) for _ in range(cfg.layers))
        self.object_head = _mlp(h, cfg.head_hidden, cfg.dropout)
        self.action_head = _mlp(h, cfg.head_hidden, cfg.dropout)

    def forward(self, data: HeteroData) -> tuple[torch.Tensor, torch.Tensor]:
        homo = data.to_homogeneous(node_attrs=["x"], add_node_type=True, add_edge_type=False)
        x = nn.functional.elu(self.embed(homo.x))
        for conv in self.convs:
            x = x + nn.functional.elu(conv(x, homo.edge_index))
        cur = x[homo.node_type == NODE_TYPES.index(CURRENT)]
        return self.object_head(cur).squeeze(-1), self.action_head(cur).squeeze(-1)


class NerpPush(nn.Module):
    """NeRP-style k-GNN object selector over object centres; the action is a mask-size rule."""

    def __init__(self, cfg: config.CoordinatorModel, nerp: config.NerpBaseline,
                 location_dim: int = 3) -> None:
        super().__init__()
        h = cfg.hidden
        self.k = nerp.k_neighbours
        self.push_mask_pixels = nerp.push_mask_pixels
        self.location_dim = location_dim
        self.embed = nn.Linear(location_dim + 1, h)  # centre + current/goal flag
        self.convs = nn.ModuleList(GraphConv(h, h) for _ in range(cfg.layers))
        self.object_head = _mlp(h, cfg.head_hidden, cfg.dropout)

    def forward(self, data: HeteroData) -> tuple[torch.Tensor, torch.Tensor]:
        cur, goal = data[CURRENT], data[GOAL]
        loc = -self.location_dim
        pos = torch.cat([cur.x[:, loc:], goal.x[:, loc:]])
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


def make_model(arch: str, cfg: config.CoordinatorConfig | None = None) -> nn.Module:
    cfg = cfg or config.coordinator()
    in_dim = cfg.graph.shape_code_dim + cfg.graph.location_dim
    if arch == "hetgnn":
        return HetGNN(in_dim, cfg.model)
    if arch == "gnn":
        return HomogeneousGNN(in_dim, cfg.model)
    if arch == "nerp":
        return NerpPush(cfg.model, cfg.nerp, cfg.graph.location_dim)
    raise ValueError(f"unknown arch {arch!r} (known: {', '.join(ARCHS)})")


@dataclass(frozen=True)
class Decision:
    """Which current object to move and how (paper Alg. 1 lines 16-21)."""

    index: int  # into the current objects, in the caller's order
    p_o: float
    p_a: float  # push probability
    push: bool


def decide(model: nn.Module, data: HeteroData, push_threshold: float = 0.5,
           movable: torch.Tensor | None = None) -> Decision:
    """object = argmax p_o (over ``movable`` current objects if given); push if p_a > 0.5."""
    model.eval()
    with torch.no_grad():
        p_o, logit = model(data)
    scores = p_o.clone()
    if movable is not None:
        scores[~movable] = -torch.inf
    index = int(torch.argmax(scores))
    p_a = float(torch.sigmoid(logit[index]))
    return Decision(index, float(p_o[index]), p_a, p_a > push_threshold)
