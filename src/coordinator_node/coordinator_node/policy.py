"""Learned policies for the episode loop: a trained HetGNN / GNN / NeRP+Push behind one call."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import torch

from coordinator_node.ensemble import Ensemble, member_states
from coordinator_node.episode import Scene
from coordinator_node.graph import CURRENT, GraphInputs, build_graph
from coordinator_node.models import decide, make_model, reads_cross_edges
from rearrange_common import config
from rearrange_common.dead_weights import zero_dead_weights

PACKAGE = "coordinator_node"


SOURCE_MODELS = Path(__file__).resolve().parents[1] / "models"

# The model keys that shape each architecture's weights (models.py reads no others). A
# weights file is built as its model card says it was trained; a card written before a key
# existed was trained with that key's default (its behaviour before the key).
_GRAPH_ATTENTION = ("hidden", "heads", "layers", "head_hidden", "conv", "edge_offset_scale_m",
                    "edge_path_features")
ARCHITECTURE_KEYS = {"hetgnn": (*_GRAPH_ATTENTION, "goal_cross_edges", "action_head"),
                     "gnn": _GRAPH_ATTENTION,
                     "nerp": ("hidden", "layers", "head_hidden")}


def models_dir() -> Path:
    """share/coordinator_node/models when installed, else the package's source models/."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory(PACKAGE)) / "models"
        if share.is_dir():
            return share
    except (ImportError, LookupError, ValueError):
        pass
    return SOURCE_MODELS


def weights_path(arch: str) -> Path:
    """The shipped weights of ``arch``: installed, or (before a rebuild) in the source tree."""
    installed = models_dir() / f"{arch}.pt"
    return installed if installed.is_file() else SOURCE_MODELS / f"{arch}.pt"


def scene_graph(scene: Scene, goal: Scene, correspondence: np.ndarray,
                cross_edges: bool = False):
    """The task graph of a perceived scene pair (features [code, z]); ``cross_edges`` as
    ``graph.build_graph``."""
    def feats(objs) -> np.ndarray:
        return np.stack([np.concatenate([o.code, o.z]) for o in objs]) if objs else np.zeros(
            (0, 15))

    cons = np.stack([np.concatenate([c, z]) for c, z in scene.constraints]) \
        if scene.constraints else np.zeros((0, 15))
    data = build_graph(GraphInputs(feats(scene.objects), feats(goal.objects), cons,
                                   correspondence), cross_edges=cross_edges)
    data[CURRENT].pixels = torch.tensor([o.pixels for o in scene.objects])
    return data


def load_network(arch: str, state: dict, cfg: config.CoordinatorConfig) -> torch.nn.Module:
    """The network of a weights file: one of ``arch``, or an ensemble of its members."""
    states = member_states(state)
    if states is None:
        model = make_model(arch, cfg)
        model.load_state_dict(state["model"] if "model" in state else state)
        return model
    members = []
    for member_state in states:
        members.append(make_model(arch, cfg))
        members[-1].load_state_dict(member_state)
    return Ensemble(members)


def as_trained(arch: str, cfg: config.CoordinatorConfig, card: dict
               ) -> tuple[config.CoordinatorConfig, list[str]]:
    """``cfg`` with the architecture the model card of an ``arch`` network records (so that
    weights trained before a change to ``coordinator.yaml model`` still load and run as
    trained), and the keys where the configuration asks for another network. No card:
    ``cfg`` unchanged."""
    trained = card.get("hyper_parameters", {}).get("model")
    if trained is None:
        return cfg, []
    fields = {f.name: f for f in dataclasses.fields(config.CoordinatorModel)}
    built, differ = {}, []
    for key in ARCHITECTURE_KEYS.get(arch, ()):  # an unknown arch: make_model says so
        value = trained.get(key, fields[key].default)
        if value is dataclasses.MISSING:
            raise ValueError(f"the model card records no model.{key}")
        built[key] = value
        if value != getattr(cfg.model, key):
            differ.append(f"model.{key} {value!r} (coordinator.yaml: "
                          f"{getattr(cfg.model, key)!r})")
    return dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, **built)), differ


class LearnedPolicy:
    """object = argmax p_o over the movable objects, push if p_a > threshold."""

    def __init__(self, arch: str, weights: str | Path | None = None,
                 cfg: config.CoordinatorConfig | None = None) -> None:
        self.arch = arch
        path = Path(weights) if weights else weights_path(arch)
        if not path.is_file():
            raise FileNotFoundError(f"no {arch} weights at {path}: train them with "
                                    f"`train_coordinator --arch {arch}`")
        card = path.with_suffix(".json")
        self.card = json.loads(card.read_text()) if card.is_file() else {}
        self.cfg, differ = as_trained(arch, cfg or config.coordinator(), self.card)
        self.cross_edges = reads_cross_edges((arch,), self.cfg)  # what its graphs must carry
        state = torch.load(path, map_location="cpu", weights_only=True)
        self.model = load_network(arch, state, self.cfg)
        zero_dead_weights(self.model)
        self.model.eval()
        warnings = []
        if differ:
            warnings.append(f"{arch} runs as it was trained, with {', '.join(differ)}: "
                            f"retrain it to apply the configuration")
        trained_on = self.card.get("encoder")
        if trained_on:
            from coordinator_node.graph_data import encoder_digest

            if encoder_digest() != trained_on:
                warnings.append(f"{arch} was trained on shape codes of encoder {trained_on}, "
                                f"but the shipped encoder is {encoder_digest()}: retrain it")
        self.warning = "; ".join(warnings)

    def choose(self, scene: Scene, goal: Scene, correspondence: np.ndarray,
               movable: np.ndarray) -> tuple[int, bool, float, float]:
        data = scene_graph(scene, goal, correspondence, self.cross_edges)
        d = decide(self.model, data, self.cfg.decision.push_threshold,
                   movable=torch.as_tensor(movable, dtype=torch.bool))
        return d.index, d.push, d.p_o, d.p_a
