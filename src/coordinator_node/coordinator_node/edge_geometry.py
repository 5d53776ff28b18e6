"""Pairwise push-path geometry between objects, as extra attention inputs on object edges.

Which object can move first turns on a handful of pairwise predicates: does another object
stand on my straight path to my goal, does my goal lie on its path, does it stand on my goal.
With only node locations, a GATv2 attention has to carve each point-to-segment distance out
of one LeakyReLU layer over offsets and its hidden state; here they are computed exactly from
the same locations (no ground truth: perceived centroids and the correspondence) and join the
offsets in the attention of the fully connected object relations (``model.edge_path_features``).
Whether a distance means "blocked" still depends on the objects' sizes, which the network
reads from the shape codes.

For an edge from object s to object d, each with a start A and a goal B (a current node's
goal is its matched goal node's location; a goal node's start is its current object's; an
unmatched node is its own start and goal), the features are, in units of ``scale`` and
clipped at ``PATH_FEATURE_CLIP``:

    0  dist(A_s, segment A_d B_d)   s stands on d's path
    1  dist(B_d, segment A_s B_s)   d's goal lies on s's path
    2  dist(A_d, segment A_s B_s)   d stands on s's path
    3  dist(B_s, segment A_d B_d)   s's goal lies on d's path
    4  |A_s - B_d|                  s stands on d's goal
    5  |B_s - A_d|                  d stands on s's goal

Written with operators numpy arrays and torch tensors share, so the decision pass (numpy)
and training (torch) compute the same numbers with one function.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch

from coordinator_node.graph import CURRENT, GOAL

PATH_FEATURES = 6
PATH_FEATURE_CLIP = 3.0  # beyond 3 x scale (30 cm at 0.1 m) a neighbour is simply far
PATH_RELATIONS = ((CURRENT, "near", CURRENT), (GOAL, "near", GOAL))
_TO_GOAL = (CURRENT, "to", GOAL)

Array = TypeVar("Array")  # np.ndarray or torch.Tensor


def _norm(v: Array) -> Array:
    return ((v * v).sum(-1) + 1e-12) ** 0.5


def segment_distance(p: Array, a: Array, b: Array) -> Array:
    """Distance of points p from segments a-b (row by row; a point where a == b)."""
    d = b - a
    t = (((p - a) * d).sum(-1) / ((d * d).sum(-1) + 1e-12)).clip(0.0, 1.0)
    return _norm(p - (a + t[..., None] * d))


def pair_features(start: Array, end: Array, src, dst, scale: float) -> Array:
    """The six features of the edges src[k] -> dst[k] between nodes with ``start``/``end``."""
    a_s, b_s, a_d, b_d = start[src], end[src], start[dst], end[dst]
    cols = [segment_distance(a_s, a_d, b_d), segment_distance(b_d, a_s, b_s),
            segment_distance(a_d, a_s, b_s), segment_distance(b_s, a_d, b_d),
            _norm(a_s - b_d), _norm(b_s - a_d)]
    if isinstance(start, torch.Tensor):
        return (torch.stack(cols, -1) / scale).clamp(0.0, PATH_FEATURE_CLIP)
    return np.clip(np.stack(cols, -1) / np.float32(scale), 0.0,
                   PATH_FEATURE_CLIP).astype(np.float32)


def _copy(v: Array) -> Array:
    return v.clone() if isinstance(v, torch.Tensor) else v.copy()


def path_features(locations: dict[str, Array], edges: dict, scale: float) -> dict:
    """The features of every edge of ``PATH_RELATIONS``: ``locations`` per node type (metres,
    base frame), ``edges`` the graph's edge indices (numpy or torch, by edge type)."""
    cur, goal = locations[CURRENT], locations[GOAL]
    to_goal = edges[_TO_GOAL]
    cur_end, goal_start = _copy(cur), _copy(goal)
    cur_end[to_goal[0]] = goal[to_goal[1]]
    goal_start[to_goal[1]] = cur[to_goal[0]]
    ends = {CURRENT: (cur, cur_end), GOAL: (goal_start, goal)}
    return {et: pair_features(*ends[et[0]], edges[et][0], edges[et][1], scale)
            for et in PATH_RELATIONS}
