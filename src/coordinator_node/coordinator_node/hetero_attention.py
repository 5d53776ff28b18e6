"""One HeteroConv layer of GATv2Conv message functions, computed in a single fused pass.

PyG's HeteroConv calls one GATv2Conv per edge type; with 8 edge types and graphs of a few
nodes, the ~0.15 ms of Python around each call is most of a decision's latency (about 5 ms of
CPU for the three layers). This computes exactly the same function from the same modules'
parameters with a handful of tensor operations over all edge types at once:

    for edge type r = (s, ., d), edge j -> i:  x_l = W_l^r x_j,  x_r = W_r^r x_i
    e_ij = att^r . LeakyReLU(x_l + x_r),  alpha = softmax over the edges into i of type r
    out_d[i] = sum over r into d of ( sum_j alpha_ij x_l[j] + bias^r )

with the self loops GATv2Conv adds where source and destination types match. With edge
attributes (``model.edge_offset_scale_m``), each edge's attention also reads W_e^r (p_j - p_i),
the offset of the source's location from the destination's (zero on the self loops). That
term is linear, so it is folded into the nodes: W_e^r p_j joins the source's W_l row and
-W_e^r p_i the destination's W_r row of a second table that only the attention reads (the
messages stay W_l x_j), instead of a product per edge. Attributes that are not linear in
the locations (``edge_geometry``'s path distances, on the object relations) follow the
offset in each edge's attribute vector; their part of W_e is applied per edge. Every
projection of every node type lands in one table (one matmul per node type); each edge reads
its source's W_l row and its destination's W_r row of that table, and the W_r row, unique
to a relation and a destination node, is also the softmax group. The per-relation biases
of a destination type are summed once. The index arithmetic depends only on the graph, so it
is done once per graph in numpy (``plan_relations``), which is an order of magnitude cheaper
than the same work in small torch operations.

The HeteroConv module stays the owner of the weights (the saved state dict is PyG's), and
``tests/coordinator_node`` checks this pass against HeteroConv's own forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from torch.nn import functional
from torch_geometric.nn import GATv2Conv, HeteroConv

EdgeType = tuple[str, str, str]


def supports_fusion(conv: HeteroConv) -> bool:
    """True when every message function is a plain GATv2Conv this pass reproduces."""
    return all(isinstance(c, GATv2Conv) and c.concat and not c.share_weights
               and (c.lin_edge is None or c.fill_value == 0.0)
               and c.res is None and c.bias is not None
               for c in conv.convs.values())


def projection_layout(edge_types: list[EdgeType]) -> dict[str, list[tuple[int, str]]]:
    """Per node type (in first-use order), the projections it takes part in: (relation, "l")
    as a source (W_l), (relation, "r") as a destination (W_r)."""
    wanted: dict[str, list[tuple[int, str]]] = {}
    for r, (src, _, dst) in enumerate(edge_types):
        wanted.setdefault(src, []).append((r, "l"))
        wanted.setdefault(dst, []).append((r, "r"))
    return wanted


@dataclass(frozen=True)
class FusedWeights:
    """The layer's parameters arranged for the fused pass."""

    stacked: dict[str, tuple[Tensor, Tensor]]  # per node type: its projections' W and b
    att: Tensor  # (R, H, C) attention vectors
    bias: dict[str, Tensor]  # per destination type: the sum of its relations' output biases
    edge: dict[str, Tensor] | None  # per node type: its projections' +W_e (as a source) and
    # -W_e (as a destination), stacked like ``stacked``; None without edge attributes
    extra: list[Tensor | None]  # per relation: W_e's columns after the offset's, if any


def fused_weights(conv: HeteroConv, edge_types: list[EdgeType],
                  offset_dim: int = 3) -> FusedWeights:
    """The arranged parameters. Arranging costs as much as the matmuls on a small graph, so
    in inference (no gradients, eval mode) it is kept, keyed by the weights' versions (an
    update or a load rebuilds it; the parameter tensors themselves are listed once, as
    reaching them through the modules costs more than the arrangement). ``offset_dim``: the
    leading edge-attribute columns that are the location offset."""
    mods = [conv.convs[et] for et in edge_types]

    def build() -> FusedWeights:
        stacked = {}
        for node_type, uses in projection_layout(edge_types).items():
            lins = [mods[r].lin_l if side == "l" else mods[r].lin_r for r, side in uses]
            stacked[node_type] = (torch.cat([lin.weight for lin in lins]),
                                  torch.cat([lin.bias for lin in lins]))
        bias: dict[str, Tensor] = {}
        for m, (_, _, dst) in zip(mods, edge_types, strict=True):
            bias[dst] = bias[dst] + m.bias if dst in bias else m.bias
        edge = None
        extra: list[Tensor | None] = [None] * len(mods)
        if mods[0].lin_edge is not None:
            edge = {node_type: torch.cat([mods[r].lin_edge.weight[:, :offset_dim]
                                          * (1.0 if side == "l" else -1.0)
                                          for r, side in uses])
                    for node_type, uses in projection_layout(edge_types).items()}
            extra = [m.lin_edge.weight[:, offset_dim:] if m.lin_edge.weight.size(1) > offset_dim
                     else None for m in mods]
        return FusedWeights(stacked, torch.cat([m.att for m in mods]), bias, edge, extra)

    if conv.training or torch.is_grad_enabled():
        return build()
    cache = conv.__dict__.setdefault("_fused_weights", {})
    layout = (tuple(edge_types), offset_dim)
    params = cache.get(("params", layout))
    if params is None:
        params = [p for m in mods for p in m.parameters()]
        cache[("params", layout)] = params
    key = (layout, tuple(p._version for p in params))
    if key not in cache:
        for k in [k for k in cache if k[0] == layout]:
            del cache[k]
        cache[key] = build()
    return cache[key]


@dataclass(frozen=True)
class RelationPlan:
    """Where each edge reads and writes in the fused pass: the part of a layer that depends
    only on the graph (the edges and the node counts), so the layers that share their edge
    types share it (``plan_relations``). Rows index the projection table, the node types'
    projections stacked in ``projection_layout`` order, each node's projections adjacent."""

    src_row: Tensor  # per edge (self loops included): its source's W_l row
    dst_row: Tensor  # ... its destination's W_r row (also its softmax group)
    rel: Tensor  # ... its relation
    dst_node: Tensor  # ... its destination among all destination types' nodes
    rows: int  # rows of the projection table
    node_offset: dict[str, int]  # first node of each destination type
    total: int  # destination nodes over all destination types
    attr_row: Tensor  # ... its row among the attributed relations' edges (their attribute
    # arrays stacked in relation order), or the zero row after them (self loops, others)


@dataclass(frozen=True)
class RelationArrays:
    """``RelationPlan``'s index arrays in numpy, before they become tensors."""

    src_row: np.ndarray
    dst_row: np.ndarray
    rel: np.ndarray
    dst_node: np.ndarray
    rows: int
    node_offset: dict[str, int]
    total: int
    attr_row: np.ndarray


def relation_arrays(edge_types: list[EdgeType], self_loops: list[bool], sizes: dict[str, int],
                    edge_index: dict[EdgeType, np.ndarray],
                    attributed: list[bool] | None = None) -> RelationArrays:
    """Each edge's rows in the projection table and its destination node, for ``edge_types``
    on a graph with ``sizes`` nodes per type; ``self_loops[r]``: relation r gets GATv2Conv's
    self loops (existing ones dropped, one per node added); ``attributed[r]``: relation r's
    edges carry per-edge attributes (rows of ``attr_row``)."""
    attributed = attributed or [False] * len(edge_types)
    n_attr = sum(edge_index[et].shape[1] for et, a in zip(edge_types, attributed, strict=True)
                 if a)
    layout = projection_layout(edge_types)
    base, slot, rows = {}, {}, 0
    for node_type, uses in layout.items():
        base[node_type] = rows
        rows += sizes[node_type] * len(uses)
        for k, use in enumerate(uses):
            slot[use] = (node_type, k, len(uses))
    dst_types = list(dict.fromkeys(et[2] for et in edge_types))
    node_offset, total = {}, 0
    for t in dst_types:
        node_offset[t], total = total, total + sizes[t]

    src_rows, dst_rows, rels, dst_nodes, attr_rows = [], [], [], [], []
    attr_base = 0
    for r, et in enumerate(edge_types):
        src, _, dst = et
        ei = edge_index[et]
        attr = (attr_base + np.arange(ei.shape[1]) if attributed[r]
                else np.full(ei.shape[1], n_attr))
        attr_base += ei.shape[1] if attributed[r] else 0
        if self_loops[r]:
            loops = np.arange(min(sizes[src], sizes[dst]))
            keep = ei[0] != ei[1]
            ei = np.concatenate([ei[:, keep], np.stack([loops, loops])], axis=1)
            attr = np.concatenate([attr[keep], np.full(len(loops), n_attr)])
        attr_rows.append(attr)
        for (node_type, k, width), nodes, out in ((slot[(r, "l")], ei[0], src_rows),
                                                  (slot[(r, "r")], ei[1], dst_rows)):
            out.append(nodes * width + (base[node_type] + k))
        rels.append(np.full(ei.shape[1], r))
        dst_nodes.append(ei[1] + node_offset[dst])

    def cat(parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(parts).astype(np.int64)

    return RelationArrays(cat(src_rows), cat(dst_rows), cat(rels), cat(dst_nodes), rows,
                          node_offset, total, cat(attr_rows))


def self_loop_flags(conv: HeteroConv, edge_types: list[EdgeType]) -> list[bool]:
    """Which relations GATv2Conv gives self loops: source and destination types match."""
    return [et[0] == et[2] and conv.convs[et].add_self_loops for et in edge_types]


def plan_relations(conv: HeteroConv, edge_types: list[EdgeType], sizes: dict[str, int],
                   edge_index: dict[EdgeType, Tensor], attributed: dict | None = None
                   ) -> RelationPlan:
    """The RelationPlan of ``edge_types`` on a graph with ``sizes`` nodes per type, with the
    self loops GATv2Conv adds where source and destination types match; ``attributed``:
    the per-edge attributes by relation (only which relations have them matters here)."""
    a = relation_arrays(edge_types, self_loop_flags(conv, edge_types), sizes,
                        {et: edge_index[et].numpy() for et in edge_types},
                        [et in (attributed or {}) for et in edge_types])
    return RelationPlan(torch.from_numpy(a.src_row), torch.from_numpy(a.dst_row),
                        torch.from_numpy(a.rel), torch.from_numpy(a.dst_node), a.rows,
                        a.node_offset, a.total, torch.from_numpy(a.attr_row))


def fused_hetero_gatv2(conv: HeteroConv, edge_types: list[EdgeType], x: dict[str, Tensor],
                       edge_index: dict[EdgeType, Tensor], plan: RelationPlan | None = None,
                       positions: dict[str, Tensor] | None = None,
                       extra: dict[EdgeType, Tensor] | None = None) -> dict[str, Tensor]:
    """HeteroConv(aggr="sum") of GATv2Convs on ``x``; returns the destination types' outputs.
    ``plan``: ``plan_relations`` of this graph and these edge types, if already made;
    ``positions``: each node type's scaled locations, where the convolutions take edge
    attributes (the source's offset from the destination); ``extra``: the attributes after
    the offset, per relation that has them (by edge, in edge_index order)."""
    extra = {et: v for et, v in (extra or {}).items() if et in edge_types}
    if plan is None:
        plan = plan_relations(conv, edge_types, {t: v.size(0) for t, v in x.items()},
                              edge_index, extra)
    first = conv.convs[edge_types[0]]
    heads, chans = first.heads, first.out_channels
    offset_dim = next(iter(positions.values())).size(1) if positions else 0
    weights = fused_weights(conv, edge_types, offset_dim)
    table = torch.cat([functional.linear(x[t], w, b).view(-1, heads, chans)
                       for t, (w, b) in weights.stacked.items()])
    x_src = table[plan.src_row]
    scored = table
    if weights.edge is not None:
        if positions is None:
            raise ValueError("these convolutions take edge attributes: pass the positions")
        scored = table + torch.cat([functional.linear(positions[t], w).view(-1, heads, chans)
                                    for t, w in weights.edge.items()])
    s = scored[plan.src_row] + scored[plan.dst_row]
    if any(w is not None for w in weights.extra):
        if not extra:
            raise ValueError("these convolutions take path features: pass them (extra)")
        per_edge = [functional.linear(extra[et], w)
                    for et, w in zip(edge_types, weights.extra, strict=True) if et in extra]
        per_edge.append(s.new_zeros(1, heads * chans))
        s = s + torch.cat(per_edge).view(-1, heads, chans)[plan.attr_row]
    e = (functional.leaky_relu(s, first.negative_slope) * weights.att[plan.rel]).sum(dim=-1)
    # softmax over the edges of each (relation, destination node) group
    group = plan.dst_row.unsqueeze(-1).expand_as(e)
    peak = e.new_full((plan.rows, heads), -torch.inf).scatter_reduce(
        0, group, e, reduce="amax", include_self=True)
    w = (e - peak[plan.dst_row]).exp()
    alpha = w / (e.new_zeros((plan.rows, heads)).index_add(0, plan.dst_row, w)
                 [plan.dst_row] + 1e-16)
    if conv.training and first.dropout > 0.0:
        alpha = functional.dropout(alpha, p=first.dropout, training=True)
    nodes = table.new_zeros((plan.total, heads, chans)).index_add(
        0, plan.dst_node, x_src * alpha.unsqueeze(-1)).view(plan.total, heads * chans)
    off = plan.node_offset
    return {t: nodes[off[t]:off[t] + x[t].size(0)] + weights.bias[t] for t in off}
