"""One HeteroConv layer of GATv2Conv message functions, computed in a single fused pass.

PyG's HeteroConv calls one GATv2Conv per edge type; with 8 edge types and graphs of a few
nodes, the ~0.15 ms of Python around each call is most of a decision's latency (about 5 ms of
CPU for the three layers). This computes exactly the same function from the same modules'
parameters with a handful of tensor operations over all edge types at once:

    for edge type r = (s, ., d), edge j -> i:  x_l = W_l^r x_j,  x_r = W_r^r x_i
    e_ij = att^r . LeakyReLU(x_l + x_r),  alpha = softmax over the edges into i of type r
    out_d[i] = sum over r into d of ( sum_j alpha_ij x_l[j] + bias^r )

with the self loops GATv2Conv adds where source and destination types match. The HeteroConv
module stays the owner of the weights (the saved state dict is PyG's), and
``tests/coordinator_node`` checks this pass against HeteroConv's own forward.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor
from torch.nn import functional
from torch_geometric.nn import GATv2Conv, HeteroConv
from torch_geometric.utils import scatter, softmax

EdgeType = tuple[str, str, str]


def supports_fusion(conv: HeteroConv) -> bool:
    """True when every message function is a plain GATv2Conv this pass reproduces."""
    return all(isinstance(c, GATv2Conv) and c.concat and not c.share_weights
               and c.lin_edge is None and c.res is None and c.bias is not None
               for c in conv.convs.values())


def _stacked_weights(conv: HeteroConv, mods: list, wanted: dict[str, list[tuple[int, str]]]
                     ) -> dict[str, tuple[Tensor, Tensor]]:
    """Per node type, its projections' weights and biases stacked for one matmul. Stacking
    costs as much as the matmul on a small graph, so in inference (no gradients, eval mode)
    the stack is kept, keyed by the weights' versions (an update or a load rebuilds it; the
    weight tensors themselves are listed once, as reaching them through the modules costs
    more than the stack)."""
    def build() -> dict[str, tuple[Tensor, Tensor]]:
        out = {}
        for node_type, uses in wanted.items():
            lins = [mods[r].lin_l if side == "l" else mods[r].lin_r for r, side in uses]
            out[node_type] = (torch.cat([lin.weight for lin in lins]),
                              torch.cat([lin.bias for lin in lins]))
        return out

    if conv.training or torch.is_grad_enabled():
        return build()
    cache = conv.__dict__.setdefault("_fused_weights", {})
    layout = tuple((t, tuple(u)) for t, u in wanted.items())
    params = cache.get(("params", layout))
    if params is None:
        params = [p for m in mods for p in (m.lin_l.weight, m.lin_l.bias, m.lin_r.weight,
                                            m.lin_r.bias)]
        cache[("params", layout)] = params
    key = (layout, tuple(p._version for p in params))
    if key not in cache:
        for k in [k for k in cache if k[0] == layout]:
            del cache[k]
        cache[key] = build()
    return cache[key]


@dataclass(frozen=True)
class RelationPlan:
    """Where each edge and each projected row of the stacked relations goes: the part of a
    layer that depends only on the graph (the edges and the node counts), so the layers that
    share their edge types share it (``plan_relations``)."""

    j: Tensor  # per edge (self loops included): its row in the stacked source projections
    i: Tensor  # ... its row in the stacked destination projections
    rel: Tensor  # ... its relation
    row_rel: Tensor  # per destination row: its relation
    row_node: Tensor  # ... its node among all destination types' nodes
    node_offset: dict[str, int]  # first node of each destination type
    total: int  # destination nodes over all destination types
    rows_r: int  # rows of the stacked destination projections


def plan_relations(conv: HeteroConv, edge_types: list[EdgeType], sizes: dict[str, int],
                   edge_index: dict[EdgeType, Tensor]) -> RelationPlan:
    """The RelationPlan of ``edge_types`` on a graph with ``sizes`` nodes per type, with the
    self loops GATv2Conv adds where source and destination types match."""
    src_idx, dst_idx, rel_idx, row_node, row_rel = [], [], [], [], []
    dst_types = list(dict.fromkeys(et[2] for et in edge_types))
    node_offset, total = {}, 0
    for t in dst_types:
        node_offset[t], total = total, total + sizes[t]
    off_l = off_r = 0
    for r, et in enumerate(edge_types):
        src, _, dst = et
        n_src, n_dst = sizes[src], sizes[dst]
        ei = edge_index[et]
        if src == dst and conv.convs[et].add_self_loops:
            loops = torch.arange(min(n_src, n_dst), device=ei.device)
            keep = ei[0] != ei[1]
            ei = torch.cat([ei[:, keep], torch.stack([loops, loops])], dim=1)
        src_idx.append(ei[0] + off_l)
        dst_idx.append(ei[1] + off_r)
        rel_idx.append(torch.full((ei.size(1),), r, dtype=torch.long, device=ei.device))
        row_node.append(torch.arange(n_dst, device=ei.device) + node_offset[dst])
        row_rel.append(torch.full((n_dst,), r, dtype=torch.long, device=ei.device))
        off_l += n_src
        off_r += n_dst
    return RelationPlan(torch.cat(src_idx), torch.cat(dst_idx), torch.cat(rel_idx),
                        torch.cat(row_rel), torch.cat(row_node), node_offset, total, off_r)


def fused_hetero_gatv2(conv: HeteroConv, edge_types: list[EdgeType], x: dict[str, Tensor],
                       edge_index: dict[EdgeType, Tensor], plan: RelationPlan | None = None
                       ) -> dict[str, Tensor]:
    """HeteroConv(aggr="sum") of GATv2Convs on ``x``; returns the destination types' outputs.
    ``plan``: ``plan_relations`` of this graph and these edge types, if already made."""
    mods = [conv.convs[et] for et in edge_types]
    if plan is None:
        plan = plan_relations(conv, edge_types, {t: v.size(0) for t, v in x.items()},
                              edge_index)
    heads, chans = mods[0].heads, mods[0].out_channels
    width = heads * chans
    # One matmul per node type for every projection it takes part in (as source: W_l,
    # as destination: W_r), then each relation's slice of it.
    wanted: dict[str, list[tuple[int, str]]] = {}
    for r, (src, _, dst) in enumerate(edge_types):
        wanted.setdefault(src, []).append((r, "l"))
        wanted.setdefault(dst, []).append((r, "r"))
    proj: dict[tuple[int, str], Tensor] = {}
    stacked = _stacked_weights(conv, mods, wanted)
    for node_type, uses in wanted.items():
        weight, bias = stacked[node_type]
        y = functional.linear(x[node_type], weight, bias)
        for k, key in enumerate(uses):
            proj[key] = y[:, k * width:(k + 1) * width]
    # Stack the relations: rows of XL are (relation, source node), rows of XR are
    # (relation, destination node), so one softmax over XR rows is per relation and node.
    XL = torch.cat([proj[(r, "l")] for r in range(len(edge_types))]).view(-1, heads, chans)
    XR = torch.cat([proj[(r, "r")] for r in range(len(edge_types))]).view(-1, heads, chans)
    j, i, rel = plan.j, plan.i, plan.rel
    att = torch.cat([m.att for m in mods])  # (R, H, C)
    slope = mods[0].negative_slope
    e = (functional.leaky_relu(XL[j] + XR[i], slope) * att[rel]).sum(dim=-1)
    alpha = softmax(e, i, num_nodes=XR.size(0))
    if conv.training and mods[0].dropout > 0.0:
        alpha = functional.dropout(alpha, p=mods[0].dropout, training=True)
    rows = scatter(XL[j] * alpha.unsqueeze(-1), i, dim=0, dim_size=XR.size(0), reduce="sum")
    bias = torch.stack([m.bias for m in mods])  # (R, H*C)
    rows = rows.reshape(-1, width) + bias[plan.row_rel]
    nodes = scatter(rows, plan.row_node, dim=0, dim_size=plan.total, reduce="sum")
    off = plan.node_offset
    return {t: nodes[off[t]:off[t] + x[t].size(0)] for t in off}
