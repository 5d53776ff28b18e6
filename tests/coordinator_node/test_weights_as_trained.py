"""A weights file runs as its model card says it was trained, whatever coordinator.yaml's
model section asks for now, and says where the two differ."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from coordinator_node.models import make_model, network_outputs
from coordinator_node.policy import LearnedPolicy, as_trained
from rearrange_common import config
from tests.coordinator_node.test_graph_and_models import _toy


def _with_model(cfg: config.CoordinatorConfig, **keys) -> config.CoordinatorConfig:
    return dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, **keys))


def _save(tmp_path, arch: str, cfg: config.CoordinatorConfig, card_model: dict | None):
    torch.manual_seed(4)
    model = make_model(arch, cfg).eval()
    torch.save({"model": model.state_dict(), "arch": arch}, tmp_path / f"{arch}.pt")
    if card_model is not None:
        card = {"arch": arch, "hyper_parameters": {"model": card_model}}
        (tmp_path / f"{arch}.json").write_text(json.dumps(card))
    return model


@pytest.mark.parametrize("arch", ["hetgnn", "gnn"])
def test_weights_trained_without_path_features_run_as_trained(tmp_path, arch):
    base = _with_model(config.coordinator(), edge_offset_scale_m=0.1, edge_path_features=False)
    trained = _save(tmp_path, arch, base, dataclasses.asdict(base.model))
    now = _with_model(base, edge_path_features=True)
    with pytest.raises(RuntimeError):  # built from the configuration alone, it cannot load
        make_model(arch, now).load_state_dict(trained.state_dict())
    policy = LearnedPolicy(arch, tmp_path / f"{arch}.pt", now)
    assert policy.cfg.model.edge_path_features is False
    assert "model.edge_path_features False" in policy.warning
    assert "retrain" in policy.warning
    data = _toy(np.random.default_rng(2), n=5)
    with torch.no_grad():
        assert torch.allclose(network_outputs(policy.model, data)[0], trained(data)[0],
                              atol=1e-4)


def test_a_card_without_a_key_was_trained_with_its_default():
    cfg = _with_model(config.coordinator(), action_head="factored")
    card_model = {k: v for k, v in dataclasses.asdict(cfg.model).items()
                  if k != "action_head"}  # written before the key existed
    built, differ = as_trained("hetgnn", cfg, {"hyper_parameters": {"model": card_model}})
    assert built.model.action_head == "mlp"
    assert differ == ["model.action_head 'mlp' (coordinator.yaml: 'factored')"]
    assert built.model.members == cfg.model.members  # not an architecture key
    assert built.loss == cfg.loss and built.decision == cfg.decision
    for arch in ("gnn", "nerp"):  # they have no action head to build otherwise
        assert as_trained(arch, cfg, {"hyper_parameters": {"model": card_model}}) == (cfg, [])


def test_the_shipped_weights_match_the_configuration():
    for arch in ("hetgnn", "gnn", "nerp"):
        assert LearnedPolicy(arch).warning == "", arch


def test_without_a_card_the_configuration_builds_the_network(tmp_path):
    cfg = config.coordinator()
    assert as_trained("hetgnn", cfg, {}) == (cfg, [])
    _save(tmp_path, "hetgnn", cfg, None)
    policy = LearnedPolicy("hetgnn", tmp_path / "hetgnn.pt", cfg)
    assert policy.cfg == cfg and policy.warning == ""
    matching = dataclasses.asdict(cfg.model)
    assert as_trained("hetgnn", cfg, {"hyper_parameters": {"model": matching}}) == (cfg, [])
