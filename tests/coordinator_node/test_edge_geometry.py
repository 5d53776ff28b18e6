"""The object relations' push-path features: known geometry, numpy equals torch."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from coordinator_node.edge_geometry import PATH_FEATURE_CLIP, path_features, segment_distance
from coordinator_node.graph import CURRENT, GOAL, GraphInputs, build_graph
from coordinator_node.models import make_model
from rearrange_common import config


def _graph(cur_xyz, goal_xyz, corr):
    code = np.zeros((len(cur_xyz), 12))
    return build_graph(GraphInputs(np.hstack([code, cur_xyz]), np.hstack([code, goal_xyz]),
                                   np.zeros((0, 15)), corr))


def test_segment_distance_of_known_points():
    a, b = np.array([[0.0, 0.0, 0.0]] * 3), np.array([[1.0, 0.0, 0.0]] * 3)
    p = np.array([[0.5, 0.2, 0.0], [-0.3, 0.4, 0.0], [0.2, 0.0, 0.0]])
    assert np.allclose(segment_distance(p, a, b), [0.2, 0.5, 0.0], atol=1e-5)
    # a degenerate segment (an object already at its goal) is its point
    assert np.isclose(segment_distance(p[:1], a[:1], a[:1])[0], np.hypot(0.5, 0.2), atol=1e-6)


def test_a_blocker_on_the_path_and_an_occupied_goal():
    """Object 0 goes from x = 0 to x = 0.3; object 1 stands at x = 0.15 on that path; its own
    goal is object 0's start."""
    cur = np.array([[0.0, 0.0, 0.0], [0.15, 0.01, 0.0]])
    goal = np.array([[0.30, 0.0, 0.0], [0.0, 0.0, 0.0]])
    data = _graph(cur, goal, [0, 1])
    edges = {et: data[et].edge_index.numpy() for et in data.edge_types}
    loc = {t: data[t].x[:, -3:].numpy() for t in (CURRENT, GOAL)}
    f = path_features(loc, edges, scale=0.1)[(CURRENT, "near", CURRENT)]
    src, dst = edges[(CURRENT, "near", CURRENT)]
    into_0 = f[(src == 1) & (dst == 0)][0]  # what object 0 learns about object 1
    assert np.isclose(into_0[0], 0.1, atol=1e-5)  # 1 stands 1 cm beside 0's path
    assert np.isclose(into_0[3], 0.0, atol=1e-4)  # 1's goal (0's start) is on 0's path
    assert np.isclose(into_0[1], np.hypot(0.15, 0.01) / 0.1, atol=1e-4)  # 0's goal: past 1's path
    assert np.isclose(into_0[5], 0.0, atol=1e-4)  # 0 stands on 1's goal
    assert np.isclose(into_0[4], np.hypot(0.15, 0.01) / 0.1, atol=1e-4)  # 1 is off 0's goal
    far = _graph(cur * 10, goal, [0, 1])  # metres apart: clipped
    f_far = path_features({t: far[t].x[:, -3:].numpy() for t in (CURRENT, GOAL)},
                          {et: far[et].edge_index.numpy() for et in far.edge_types}, 0.1)
    assert f_far[(CURRENT, "near", CURRENT)].max() == PATH_FEATURE_CLIP


def test_numpy_and_torch_agree():
    rng = np.random.default_rng(0)
    data = _graph(rng.uniform(-0.3, 0.3, (6, 3)), rng.uniform(-0.3, 0.3, (6, 3)),
                  [2, 0, -1, 1, 5, 4])
    tensors = path_features({t: data[t].x[:, -3:] for t in (CURRENT, GOAL)},
                            {et: data[et].edge_index for et in data.edge_types}, 0.1)
    arrays = path_features({t: data[t].x[:, -3:].numpy() for t in (CURRENT, GOAL)},
                           {et: data[et].edge_index.numpy() for et in data.edge_types}, 0.1)
    for et, t in tensors.items():
        assert t.shape == (len(data[et].edge_index[0]), 6)
        assert np.allclose(t.numpy(), arrays[et], atol=1e-5)


def test_both_graph_networks_take_path_features():
    cfg = config.coordinator()
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(
        cfg.model, edge_offset_scale_m=0.1, edge_path_features=True))
    rng = np.random.default_rng(1)
    data = _graph(rng.uniform(-0.3, 0.3, (4, 3)), rng.uniform(-0.3, 0.3, (4, 3)), [0, 1, 2, 3])
    for arch in ("hetgnn", "gnn"):
        torch.manual_seed(0)
        model = make_model(arch, cfg).eval()
        with torch.no_grad():
            p_o, _ = model(data)
            for conv in (model.convs[0].convs.values() if arch == "hetgnn"
                         else [model.convs[0]]):
                conv.lin_edge.weight[:, 3:] += 5.0
            assert not torch.allclose(model(data)[0], p_o), arch
