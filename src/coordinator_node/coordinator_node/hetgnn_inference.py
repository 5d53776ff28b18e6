"""The HetGNN's forward pass in numpy, for decisions: the same function, a third of the cost.

A decision runs the network on one graph of a few dozen nodes. There, every torch operation
costs 8-20 us of dispatch on this CPU whatever its size, and the ~150 operations of a forward
pass (even fused, ``hetero_attention``) took 4-6 ms against the issue's 5 ms budget. The
same arithmetic in numpy costs 1-3 us an operation. This module reads the trained torch
model's parameters once (re-read when they change) and evaluates exactly its function:

- the input standardisation folded into each node type's embedding (W / std, b - W mean / std);
- per layer, the fused GATv2 pass of ``hetero_attention`` (one projection table, per-edge
  attention, a softmax per relation and destination node), with the edges sorted by
  destination so that the softmax and the sums are segment reductions (``np.*.reduceat``);
- the two heads side by side as one two-output MLP (a factored action head's direct-path
  logit there, its graspable branch on the raw features, combined as
  ``models.factored_push_logit``);
- every array with a leading member axis: an ensemble's members (``ensemble.Ensemble``)
  run in the same operations as one network (the per-operation overhead, most of a small
  graph's cost here, is paid once).

Training, batched evaluation and the equivalence tests use torch; ``decide`` uses this, and
``tests/coordinator_node/test_hetero_attention.py`` checks it against PyG's HeteroConv.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from coordinator_node.edge_geometry import PATH_RELATIONS, path_features
from coordinator_node.graph import CONSTRAINT, CURRENT, GOAL, NODE_TYPES, require_relations
from coordinator_node.hetero_attention import (
    EdgeType,
    fused_weights,
    relation_arrays,
    self_loop_flags,
)

if TYPE_CHECKING:
    from torch_geometric.data import HeteroData

    from coordinator_node.models import HetGNN


PLAN_CACHE_SIZE = 32  # relation plans kept (two per graph shape: all layers but the last share one)


def _np(t) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float32)


def _elu(v: np.ndarray) -> np.ndarray:
    return np.where(v > 0, v, np.expm1(np.minimum(v, 0.0)))


@dataclass(frozen=True)
class _Layer:
    edge_types: list[EdgeType]
    self_loops: list[bool]
    stacked: dict[str, tuple[np.ndarray, np.ndarray]]  # per node type: (M, in, k*H*C) W^T, b
    att: np.ndarray  # (M, R, H, C)
    bias: dict[str, np.ndarray]  # per destination type: its relations' output biases summed
    heads: int
    chans: int
    slope: float
    edge: dict[str, np.ndarray] | None  # per node type: (M, dim, k*H*C) its +-W_e^T (the
    # fused pass's attention-only table), None without edge attributes
    extra: dict[EdgeType, np.ndarray]  # per relation with path features: (M, k, H*C) W_e^T


@dataclass(frozen=True)
class _SortedPlan:
    """``relation_arrays`` with the edges sorted by destination node, then softmax group."""

    src_row: np.ndarray
    dst_row: np.ndarray
    rel: np.ndarray
    group_starts: np.ndarray
    group_sizes: np.ndarray
    node_starts: np.ndarray
    nodes_with_edges: np.ndarray
    rows: int
    node_offset: dict[str, int]
    total: int
    attr_row: np.ndarray


def _starts(sorted_keys: np.ndarray) -> np.ndarray:
    """Where each run of equal values begins in a sorted array."""
    change = np.empty(len(sorted_keys), dtype=bool)
    change[:1] = True
    np.not_equal(sorted_keys[1:], sorted_keys[:-1], out=change[1:])
    return np.flatnonzero(change)


def _sorted_plan(layer: _Layer, sizes: dict[str, int],
                 edges: dict[EdgeType, np.ndarray]) -> _SortedPlan:
    a = relation_arrays(layer.edge_types, layer.self_loops, sizes, edges,
                        [et in layer.extra for et in layer.edge_types])
    order = np.lexsort((a.dst_row, a.dst_node))
    dst_row, dst_node = a.dst_row[order], a.dst_node[order]
    group_starts, node_starts = _starts(dst_row), _starts(dst_node)
    group_sizes = np.diff(group_starts, append=len(order))
    return _SortedPlan(a.src_row[order], dst_row, a.rel[order], group_starts, group_sizes,
                       node_starts, dst_node[node_starts], a.rows, a.node_offset, a.total,
                       a.attr_row[order])


def _member_arrays(model: HetGNN) -> tuple[dict, list[dict], tuple]:
    """One network's parameters arranged for the numpy pass: the embeddings, per layer its
    fused arrays, the two heads as one two-output MLP, and a factored head's graspable
    branch (None without)."""
    norm = model.norm
    embed = {}
    for t in NODE_TYPES:
        mean, std = ((norm.con_mean, norm.con_std) if t == CONSTRAINT
                     else (norm.obj_mean, norm.obj_std))
        w = _np(model.embed[t].weight) / _np(std)  # (h, in)
        embed[t] = (w.T, _np(model.embed[t].bias) - w @ _np(mean))
    layers = []
    for conv, types in zip(model.convs, model.layer_edges, strict=True):
        mods = [conv.convs[et] for et in types]
        with torch.no_grad():  # the fused pass's own arrangement of the parameters
            fused = fused_weights(conv, list(types), model.location_dim)
        layers.append({
            "edge_types": list(types), "self_loops": self_loop_flags(conv, types),
            "stacked": {t: (_np(w).T, _np(b)) for t, (w, b) in fused.stacked.items()},
            "att": _np(fused.att), "bias": {t: _np(b) for t, b in fused.bias.items()},
            "heads": mods[0].heads, "chans": mods[0].out_channels,
            "slope": float(mods[0].negative_slope),
            "edge": None if fused.edge is None else {t: _np(w).T for t, w in fused.edge.items()},
            "extra": ({et: _np(w).T for et, w in zip(types, fused.extra, strict=True)
                       if et in PATH_RELATIONS} if model.path_features else {})})
    heads = (model.object_head, model.action_head)
    hidden = [h[0].out_features for h in heads]
    w2 = np.zeros((sum(hidden), 2), dtype=np.float32)
    w2[:hidden[0], 0] = _np(heads[0][3].weight)[0]
    w2[hidden[0]:, 1] = _np(heads[1][3].weight)[0]
    head = (np.concatenate([_np(h[0].weight) for h in heads]).T,
            np.concatenate([_np(h[0].bias) for h in heads]), w2,
            np.concatenate([_np(h[3].bias) for h in heads]))
    grasp = None
    if model.factored:  # the standardisation folded in, as for the embeddings
        g = model.grasp_head
        w = _np(g[0].weight) / _np(norm.obj_std)
        grasp = (w.T, _np(g[0].bias) - w @ _np(norm.obj_mean), _np(g[3].weight).T,
                 _np(g[3].bias))
    return embed, layers, head, grasp


def _stack(arrays: list[np.ndarray], row: bool = False) -> np.ndarray:
    """The members' copies of one array along a leading member axis (``row``: a bias, kept
    as (M, 1, n) so that it broadcasts over the nodes)."""
    out = np.stack(arrays)
    return np.ascontiguousarray(out[:, None, :] if row else out)


class NumpyHetGNN:
    """Trained HetGNNs' parameters as numpy arrays stacked along a leading member axis (one
    network, or an ensemble's members), and their forward pass on them: every operation runs
    for all members at once (three members: 2.7 ms a decision cold against 1.9 for one; the
    members one after another, each through its own pass, took 4.4 ms)."""

    def __init__(self, models: list[HetGNN]) -> None:
        self._plans: dict[tuple, _SortedPlan] = {}
        first = models[0]
        self.edge_scale, self.location_dim = first.edge_scale, first.location_dim
        self.path_features = first.path_features
        self.factored = first.factored
        if any(m.factored != self.factored for m in models):
            raise ValueError("ensemble members differ in their action heads")
        parts = [_member_arrays(m) for m in models]
        self.embed = {t: (_stack([p[0][t][0] for p in parts]),
                          _stack([p[0][t][1] for p in parts], row=True)) for t in NODE_TYPES}
        self.layers = []
        for k, ref in enumerate(parts[0][1]):
            mine = [p[1][k] for p in parts]
            if any(m["edge_types"] != ref["edge_types"] or m["heads"] != ref["heads"]
                   for m in mine):
                raise ValueError("ensemble members differ in their relations or heads")
            self.layers.append(_Layer(
                ref["edge_types"], ref["self_loops"],
                {t: (_stack([m["stacked"][t][0] for m in mine]),
                     _stack([m["stacked"][t][1] for m in mine], row=True))
                 for t in ref["stacked"]},
                _stack([m["att"] for m in mine]),
                {t: _stack([m["bias"][t] for m in mine], row=True) for t in ref["bias"]},
                ref["heads"], ref["chans"], ref["slope"],
                None if ref["edge"] is None else {
                    t: _stack([m["edge"][t] for m in mine]) for t in ref["edge"]},
                {et: _stack([m["extra"][et] for m in mine]) for et in ref["extra"]}))
        self.head = (_stack([p[2][0] for p in parts]), _stack([p[2][1] for p in parts], True),
                     _stack([p[2][2] for p in parts]), _stack([p[2][3] for p in parts], True))
        self.grasp = (None if not self.factored else tuple(
            _stack([p[3][k] for p in parts], row=k % 2 == 1) for k in range(4)))

    def __call__(self, x: dict[str, np.ndarray], edges: dict[EdgeType, np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(p_o, push logit), each (members, current nodes), from raw features and edges."""
        h = {t: _elu(x[t] @ w + b) for t, (w, b) in self.embed.items()}  # (M, n, hidden)
        sizes = {t: v.shape[1] for t, v in h.items()}
        pos = ({t: x[t][:, -self.location_dim:] / np.float32(self.edge_scale) for t in h}
               if self.edge_scale > 0 else None)
        extra = (path_features({t: x[t][:, -self.location_dim:] for t in (CURRENT, GOAL)},
                               edges, self.edge_scale) if self.path_features else None)
        # The plan depends only on the graph's shape: in the episode loop the same objects
        # and correspondence come back step after step, so recent plans are kept.
        shape = (tuple(sizes.values()),
                 b"".join(np.ascontiguousarray(edges[et], dtype=np.int64).tobytes()
                          + bytes(str(edges[et].shape), "ascii") for et in sorted(edges)))
        for layer in self.layers:
            key = (tuple(layer.edge_types), shape)
            plan = self._plans.pop(key, None)
            if plan is None:
                plan = _sorted_plan(layer, sizes, edges)
            self._plans[key] = plan  # most recently used last
            while len(self._plans) > PLAN_CACHE_SIZE:
                self._plans.pop(next(iter(self._plans)))
            out = self._attention(layer, plan, h, pos, extra)
            h = {t: h[t] + _elu(out[t]) if t in out else h[t] for t in NODE_TYPES}
        w1, b1, w2, b2 = self.head
        scores = _elu(h[CURRENT] @ w1 + b1) @ w2 + b2
        if self.factored:
            g1, gb1, g2, gb2 = self.grasp
            grasp = (_elu(x[CURRENT] @ g1 + gb1) @ g2 + gb2)[..., 0]
            return scores[..., 0], factored_push_logit(grasp, scores[..., 1])
        return scores[..., 0], scores[..., 1]

    @staticmethod
    def _attention(layer: _Layer, plan: _SortedPlan, h: dict[str, np.ndarray],
                   pos: dict[str, np.ndarray] | None,
                   extra: dict[EdgeType, np.ndarray] | None) -> dict[str, np.ndarray]:
        heads, chans = layer.heads, layer.chans
        members = next(iter(h.values())).shape[0]
        table = np.concatenate([(h[t] @ w + b).reshape(members, -1, heads, chans)
                                for t, (w, b) in layer.stacked.items()], axis=1)
        x_src = table[:, plan.src_row]
        scored = table
        if layer.edge is not None:
            scored = table + np.concatenate([(pos[t] @ w).reshape(members, -1, heads, chans)
                                             for t, w in layer.edge.items()], axis=1)
        s = scored[:, plan.src_row] + scored[:, plan.dst_row]
        if layer.extra:
            per_edge = [extra[et] @ layer.extra[et] for et in layer.edge_types
                        if et in layer.extra]
            per_edge.append(np.zeros((members, 1, heads * chans), dtype=np.float32))
            s = s + np.concatenate(per_edge, axis=1).reshape(
                members, -1, heads, chans)[:, plan.attr_row]
        e = (np.maximum(s, layer.slope * s) * layer.att[:, plan.rel]).sum(-1)  # (M, E, H)
        nodes = np.zeros((members, plan.total, heads * chans), dtype=np.float32)
        if e.shape[1]:
            peak = np.maximum.reduceat(e, plan.group_starts, axis=1)
            w = np.exp(e - np.repeat(peak, plan.group_sizes, axis=1))
            total = np.add.reduceat(w, plan.group_starts, axis=1)
            alpha = w / (np.repeat(total, plan.group_sizes, axis=1) + 1e-16)
            messages = (x_src * alpha[..., None]).reshape(members, -1, heads * chans)
            nodes[:, plan.nodes_with_edges] = np.add.reduceat(messages, plan.node_starts,
                                                              axis=1)
        off = plan.node_offset
        return {t: nodes[:, o:o + h[t].shape[1]] + layer.bias[t] for t, o in off.items()}


def factored_push_logit(grasp: np.ndarray, direct: np.ndarray) -> np.ndarray:
    """``models.factored_push_logit`` in numpy: push unless graspable and no direct path."""
    log_pick = np.minimum(-np.logaddexp(0.0, -grasp) - np.logaddexp(0.0, direct),
                          np.float32(-1e-6))
    return (np.log(-np.expm1(log_pick)) - log_pick).astype(np.float32)


def clear_plan_cache(model) -> None:
    """Forget the relation plans kept for ``model`` (a HetGNN or an ensemble of them; a
    no-op for other networks): the next decision pays for its plan, as an episode's first
    one does."""
    cached = model.__dict__.get("_numpy_engine")
    if cached is not None:
        cached[1]._plans.clear()


def numpy_forward(model, data: HeteroData) -> tuple[np.ndarray, np.ndarray]:
    """``model(data)`` in numpy, for a HetGNN or an ensemble of HetGNNs (the members' mean),
    with the parameters read once per version of the weights."""
    members = list(getattr(model, "members", [model]))
    params = model.__dict__.get("_numpy_params")
    if params is None:
        params = model.__dict__["_numpy_params"] = [
            p for m in members for p in (*m.parameters(), *m.buffers())]
    key = tuple(p._version for p in params)
    cached = model.__dict__.get("_numpy_engine")
    if cached is None or cached[0] != key:
        cached = model.__dict__["_numpy_engine"] = (key, NumpyHetGNN(members))
    require_relations(data, members[0].edge_types)
    x = {t: data[t].x.numpy() for t in NODE_TYPES}
    edges = {et: data[et].edge_index.numpy() for et in members[0].edge_types}
    p_o, logit = cached[1](x, edges)
    return p_o.mean(axis=0), logit.mean(axis=0)
