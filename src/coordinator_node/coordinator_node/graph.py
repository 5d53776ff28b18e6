"""The heterogeneous task graph of the paper (Sec. IV-B), built the same way for training and live.

Node types: ``current`` objects, ``goal`` objects and environmental ``constraint``s, each with
the feature x = [E_phi(V) (12), z (3)]. Edges:
- current–current and goal–goal fully connected (no self loops; GATConv adds its own on
  edges whose source and destination types match),
- current -> goal by the current-goal correspondence, and goal -> current back along it, so
  the goal's information reaches the current nodes where the heads sit,
- every constraint to and from every current and every goal node,
- and, beyond the paper, only where asked (``cross_edges``, for a HetGNN trained with
  ``model.goal_cross_edges``): every current object to every goal and back
  (``CROSS_EDGE_TYPES``): a goal can then weigh directly which object stands on it, and an
  object which goal it stands on. Graphs for a model that does not read them do not carry
  their 2 x N x M edges.
Every graph carries every node type and the paper's edge types (empty edge_index where there
are none) so that graphs built the same way batch together; the current nodes' order is the
caller's order.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch_geometric.data import HeteroData

CURRENT, GOAL, CONSTRAINT = "current", "goal", "constraint"
NODE_TYPES = (CURRENT, GOAL, CONSTRAINT)
EDGE_TYPES = (
    (CURRENT, "near", CURRENT),
    (GOAL, "near", GOAL),
    (CURRENT, "to", GOAL),
    (GOAL, "from", CURRENT),
    (CONSTRAINT, "holds", CURRENT),
    (CURRENT, "in", CONSTRAINT),
    (CONSTRAINT, "holds", GOAL),
    (GOAL, "in", CONSTRAINT),
)
CROSS_EDGE_TYPES = (
    (CURRENT, "over", GOAL),
    (GOAL, "under", CURRENT),
)
ALL_EDGE_TYPES = EDGE_TYPES + CROSS_EDGE_TYPES


class GraphError(ValueError):
    """The inputs cannot form a task graph (shapes, empty scene, bad correspondence)."""


@dataclass(frozen=True)
class GraphInputs:
    """What perception gives the coordinator for one decision (or one training pair)."""

    current: np.ndarray  # (N, 15) [shape code, z] of the current objects
    goal: np.ndarray  # (M, 15) of the goal objects
    constraints: np.ndarray  # (C, 15) of the constraints (C may be 0)
    correspondence: Sequence[int]  # goal index of each current object, -1 if unmatched


def _full(n: int) -> torch.Tensor:
    """Directed edges between all distinct pairs of n nodes (a copy of the cached index)."""
    return _full_cached(n).clone()


def _bipartite(n_src: int, n_dst: int) -> torch.Tensor:
    """Every source node to every destination node (a copy of the cached index)."""
    return _bipartite_cached(n_src, n_dst).clone()


@functools.lru_cache(maxsize=64)
def _full_cached(n: int) -> torch.Tensor:
    if n < 2:
        return torch.empty((2, 0), dtype=torch.long)
    src, dst = torch.meshgrid(torch.arange(n), torch.arange(n), indexing="ij")
    keep = src != dst
    return torch.stack([src[keep], dst[keep]])


@functools.lru_cache(maxsize=256)
def _bipartite_cached(n_src: int, n_dst: int) -> torch.Tensor:
    if n_src == 0 or n_dst == 0:
        return torch.empty((2, 0), dtype=torch.long)
    src, dst = torch.meshgrid(torch.arange(n_src), torch.arange(n_dst), indexing="ij")
    return torch.stack([src.reshape(-1), dst.reshape(-1)])


def _features(name: str, array: np.ndarray, dim: int, allow_empty: bool) -> torch.Tensor:
    x = np.asarray(array, dtype=np.float32)
    if x.size == 0 and allow_empty:
        return torch.zeros((0, dim), dtype=torch.float32)
    if x.ndim != 2 or x.shape[1] != dim:
        raise GraphError(f"{name} features must be (n, {dim}), got {x.shape}")
    if not np.isfinite(x).all():
        raise GraphError(f"{name} features contain NaN or inf")
    if len(x) == 0 and not allow_empty:
        raise GraphError(f"no {name} objects: nothing to rearrange")
    return torch.from_numpy(x)


def build_graph(inputs: GraphInputs, feature_dim: int = 15,
                cross_edges: bool = False) -> HeteroData:
    """The HeteroData graph of one scene pair; raises GraphError on unusable inputs.
    ``cross_edges`` adds ``CROSS_EDGE_TYPES`` (pass the model config's ``goal_cross_edges``)."""
    data = HeteroData()
    data[CURRENT].x = _features(CURRENT, inputs.current, feature_dim, allow_empty=False)
    data[GOAL].x = _features(GOAL, inputs.goal, feature_dim, allow_empty=False)
    data[CONSTRAINT].x = _features(CONSTRAINT, inputs.constraints, feature_dim, allow_empty=True)
    n, m, c = len(data[CURRENT].x), len(data[GOAL].x), len(data[CONSTRAINT].x)
    corr = np.asarray(inputs.correspondence, dtype=np.int64).reshape(-1)
    if corr.shape != (n,):
        raise GraphError(f"correspondence needs one goal index per current object ({n}), "
                         f"got {corr.shape[0]}")
    if ((corr < -1) | (corr >= m)).any():
        raise GraphError(f"correspondence indices must be -1 or in [0, {m}), got {corr.tolist()}")
    matched = corr >= 0
    if len(set(corr[matched].tolist())) != int(matched.sum()):
        raise GraphError(f"two current objects claim one goal: {corr.tolist()}")
    cur_idx = torch.from_numpy(np.nonzero(matched)[0])
    goal_idx = torch.from_numpy(corr[matched])
    to_goal = torch.stack([cur_idx, goal_idx]) if len(cur_idx) else torch.empty(
        (2, 0), dtype=torch.long)
    edges = {
        (CURRENT, "near", CURRENT): _full(n),
        (GOAL, "near", GOAL): _full(m),
        (CURRENT, "to", GOAL): to_goal,
        (GOAL, "from", CURRENT): to_goal.flip(0),
        (CONSTRAINT, "holds", CURRENT): _bipartite(c, n),
        (CURRENT, "in", CONSTRAINT): _bipartite(n, c),
        (CONSTRAINT, "holds", GOAL): _bipartite(c, m),
        (GOAL, "in", CONSTRAINT): _bipartite(m, c),
    }
    if cross_edges:
        edges[(CURRENT, "over", GOAL)] = _bipartite(n, m)
        edges[(GOAL, "under", CURRENT)] = _bipartite(m, n)
    for edge_type, index in edges.items():
        data[edge_type].edge_index = index.long()
    data[CURRENT].matched = torch.from_numpy(matched)
    return data


def require_relations(data: HeteroData, edge_types: Sequence[tuple[str, str, str]]) -> None:
    """Raise GraphError naming the relations of ``edge_types`` that ``data`` lacks (a graph
    built without ``cross_edges`` for a model that reads them), instead of a KeyError or
    AttributeError deep inside a forward pass."""
    missing = [et for et in edge_types if et not in data.edge_types]
    if missing:
        raise GraphError(f"the model reads relations the graph lacks: {missing} (build it "
                         f"with cross_edges=model.goal_cross_edges)")


def attach_labels(data: HeteroData, object_labels: Sequence[float],
                  action_labels: Sequence[float]) -> HeteroData:
    """Training targets on the current nodes: 1 for an optimal first object, 1 for push."""
    n = data[CURRENT].num_nodes
    y_obj = torch.as_tensor(np.asarray(object_labels, dtype=np.float32))
    y_act = torch.as_tensor(np.asarray(action_labels, dtype=np.float32))
    if y_obj.shape != (n,) or y_act.shape != (n,):
        raise GraphError(f"labels must have one value per current object ({n})")
    data[CURRENT].y_object = y_obj
    data[CURRENT].y_action = y_act
    return data
