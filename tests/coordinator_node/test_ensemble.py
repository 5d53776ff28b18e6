"""Ensembles of coordinator networks: the decision reads the members' mean, the weights file
round-trips, and member training resumes from its checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from coordinator_node.ensemble import Ensemble
from coordinator_node.hetgnn_inference import clear_plan_cache
from coordinator_node.member_training import fingerprint, train_members
from coordinator_node.models import ARCHS, decide, make_model, network_outputs
from coordinator_node.policy import LearnedPolicy
from rearrange_common import config
from tests.coordinator_node.test_graph_and_models import _toy


def _members(arch: str, n: int = 3) -> list:
    out = []
    for k in range(n):
        torch.manual_seed(10 + k)
        out.append(make_model(arch).eval())
    return out


@pytest.mark.parametrize("arch", ARCHS)
def test_decision_reads_the_members_mean(arch):
    members = _members(arch)
    ensemble = Ensemble(members).eval()
    data = _toy(np.random.default_rng(3), n=6)
    with torch.no_grad():
        outs = [m(data) for m in members]
        mean_po = torch.stack([o[0] for o in outs]).mean(0)
        mean_logit = torch.stack([o[1] for o in outs]).mean(0)
        po, logit = ensemble(data)  # torch (training, batched evaluation)
    p_np, l_np = network_outputs(ensemble, data)  # the decision path (numpy for HetGNN)
    for got in (po, p_np):
        assert torch.allclose(got, mean_po, atol=1e-4)
    for got in (logit, l_np):
        assert torch.allclose(got, mean_logit, atol=1e-4)
    d = decide(ensemble, data)
    assert d.index == int(torch.argmax(mean_po))
    assert d.p_a == pytest.approx(float(torch.sigmoid(mean_logit[d.index])), abs=1e-4)
    # members differ, so the mean is not any one member's output
    assert not all(torch.allclose(o[0], mean_po, atol=1e-4) for o in outs)


def test_members_run_in_one_numpy_pass_whose_plans_clear():
    ensemble = Ensemble(_members("hetgnn")).eval()
    data = _toy(np.random.default_rng(4), n=5)
    decide(ensemble, data)
    engine = ensemble.__dict__["_numpy_engine"][1]
    assert engine.embed["current"][0].shape[0] == 3  # the members stacked, one engine
    assert engine._plans, "the numpy pass should have kept the graph's relation plans"
    assert not any("_numpy_engine" in m.__dict__ for m in ensemble.members)
    clear_plan_cache(ensemble)
    assert not engine._plans
    with torch.no_grad():  # a member's new weights reach the stacked copy
        ensemble.members[1].object_head[3].bias.add_(1.0)
    assert torch.allclose(network_outputs(ensemble, data)[0], ensemble(data)[0], atol=1e-4)


def test_policy_loads_an_ensemble_file_and_a_single_network_file(tmp_path):
    members = _members("hetgnn", 2)
    torch.save({"members": [m.state_dict() for m in members], "arch": "hetgnn"},
               tmp_path / "ens.pt")
    torch.save({"model": members[0].state_dict(), "arch": "hetgnn"}, tmp_path / "one.pt")
    ens = LearnedPolicy("hetgnn", tmp_path / "ens.pt")
    one = LearnedPolicy("hetgnn", tmp_path / "one.pt")
    assert isinstance(ens.model, Ensemble) and len(ens.model.members) == 2
    assert not isinstance(one.model, Ensemble)
    data = _toy(np.random.default_rng(5), n=4)
    expected = Ensemble(members).eval()(data)[0]
    assert torch.allclose(network_outputs(ens.model, data)[0], expected, atol=1e-4)
    torch.save({"members": [], "arch": "hetgnn"}, tmp_path / "empty.pt")
    with pytest.raises(ValueError, match="non-empty list"):
        LearnedPolicy("hetgnn", tmp_path / "empty.pt")


def test_member_training_resumes_from_matching_checkpoints_only(tmp_path):
    rng = np.random.default_rng(6)
    graphs = [_toy(rng) for _ in range(8)]
    cfg = config.coordinator()
    cfg = dataclasses.replace(
        cfg, model=dataclasses.replace(cfg.model, members=2),
        train=dataclasses.replace(cfg.train, epochs=2, batch_size=4, code_noise=0.0))
    fps = [fingerprint("hetgnn", k, cfg, "toy", "f", None) for k in range(2)]
    assert fps[0] != fps[1]  # the member's own seed is part of it

    def loader():
        raise AssertionError("one process: the graphs given are used")

    first = train_members("hetgnn", cfg, tmp_path, fps, graphs, graphs, loader, 1, 1)
    assert [m["summary"]["seed"] for m in first] == [cfg.train.seed, cfg.train.seed + 1]
    assert not torch.equal(first[0]["model"]["embed.current.weight"],
                           first[1]["model"]["embed.current.weight"])
    stamp = (tmp_path / "hetgnn-member1.pt").stat().st_mtime_ns
    again = train_members("hetgnn", cfg, tmp_path, fps, graphs, graphs, loader, 1, 1)
    assert (tmp_path / "hetgnn-member1.pt").stat().st_mtime_ns == stamp  # resumed, not retrained
    assert torch.equal(again[1]["model"]["embed.current.weight"],
                       first[1]["model"]["embed.current.weight"])
    fresh = train_members("hetgnn", cfg, tmp_path, fps, graphs, graphs, loader, 1, 1,
                          fresh=True)
    assert (tmp_path / "hetgnn-member1.pt").stat().st_mtime_ns != stamp  # trained again
    assert fresh[1]["summary"]["seed"] == cfg.train.seed + 1
    other = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, lr=1e-3))
    fps_other = [fingerprint("hetgnn", k, other, "toy", "f", None) for k in range(2)]
    assert set(fps_other).isdisjoint(fps)  # a changed recipe trains afresh
