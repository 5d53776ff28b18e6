"""Schema of coordinator.yaml: the HetGNN coordinator, the learned baselines, the decision rule,
the node and the episode loop's free-space search."""

from __future__ import annotations

from dataclasses import dataclass

from rearrange_common.schema import ConfigError, bounded


@dataclass(frozen=True)
class GraphDims:
    shape_code_dim: int = bounded(1, 1024)
    location_dim: int = bounded(1, 16)


# The HetGNN's action head: one push logit ("mlp", the paper's), or two logits, graspable
# and a direct push, that make the push probability by the expert's rule ("factored").
ACTION_HEADS = ("mlp", "factored")


@dataclass(frozen=True)
class CoordinatorModel:
    hidden: int = bounded(1, 4096)
    heads: int = bounded(1, 16)
    layers: int = bounded(1, 16)
    head_hidden: int = bounded(1, 4096)
    dropout: float = bounded(0.0, 0.9)
    conv: str = "gatv2"
    edge_offset_scale_m: float = bounded(0.0, 10.0, default=0.0)
    edge_path_features: bool = False
    goal_cross_edges: bool = False
    members: int = bounded(1, 16, default=1)
    action_head: str = "mlp"

    def check(self, where: str) -> None:
        if self.conv not in ("gat", "gatv2"):
            raise ConfigError(f"{where}.conv: {self.conv!r} is not 'gat' or 'gatv2'")
        if self.action_head not in ACTION_HEADS:
            raise ConfigError(f"{where}.action_head: {self.action_head!r} is not one of "
                              f"{', '.join(ACTION_HEADS)}")
        if self.edge_path_features and self.edge_offset_scale_m <= 0:
            raise ConfigError(f"{where}.edge_path_features needs edge_offset_scale_m > 0 "
                              "(the features are distances in units of that scale)")


# The expert's per-object facts a graph network may also be trained to predict (training
# only; sim_bridge.dataset group arrays of the same names).
AUX_TARGETS = ("direct", "occupant", "graspable")


@dataclass(frozen=True)
class CoordinatorLoss:
    huber_delta: float = bounded(0.0, 100.0, lo_open=True)
    action_weight: float = bounded(0.0, 100.0)
    aux_weight: float = bounded(0.0, 100.0, default=0.0)
    aux_targets: tuple[str, ...] = bounded(choices=AUX_TARGETS, default=())
    listwise_weight: float = bounded(0.0, 100.0, default=0.0)
    listwise_temperature: float = bounded(0.0, 10.0, lo_open=True, default=0.1)
    factor_weight: float = bounded(0.0, 100.0, default=0.0)
    graded_temperature: float = bounded(0.0, 100.0, default=0.0)
    pairwise_weight: float = bounded(0.0, 100.0, default=0.0)
    pairwise_temperature: float = bounded(0.0, 10.0, lo_open=True, default=0.1)


@dataclass(frozen=True)
class CoordinatorTrain:
    epochs: int = bounded(1, 10000)
    batch_size: int = bounded(1, 100000)
    lr: float = bounded(0.0, 1.0, lo_open=True)
    weight_decay: float = bounded(0.0, 1.0)
    patience: int = bounded(1, 1000)
    val_fraction: float = bounded(0.0, 0.9, lo_open=True)
    seed: int = bounded(0, 2**31)
    height_shift_m: float = bounded(0.0, 0.5, default=0.0)
    code_noise: float = bounded(0.0, 5.0, default=0.0)
    grasp_code_noise: float = bounded(0.0, 5.0, default=0.0)
    mirror_prob: float = bounded(0.0, 1.0, default=0.0)
    lr_decay: float = bounded(0.0, 1.0, lo_open=True, default=1.0)
    lr_decay_patience: int = bounded(1, 1000, default=2)
    lr_schedule: str = bounded(choices=("plateau", "cosine"), default="plateau")


@dataclass(frozen=True)
class CoordinatorDecision:
    push_threshold: float = bounded(0.0, 1.0)
    stop_margin_m: float = bounded(0.0, 0.02)
    min_progress_m: float = bounded(0.0, 0.1, default=0.0)
    grasp_width_tolerance_m: float = bounded(0.0, 0.05, default=0.01)
    hidden_goal_fraction: float = bounded(0.0, 1.0, default=0.35)
    hidden_goal_top_fraction: float = bounded(0.0, 1.0, default=0.5)


@dataclass(frozen=True)
class NerpBaseline:
    k_neighbours: int = bounded(1, 64)
    push_mask_pixels: int = bounded(1, 640 * 480)


@dataclass(frozen=True)
class CoordinatorNode:
    goal_timeout_s: float = bounded(0.1, 600.0)
    observation_timeout_s: float = bounded(0.1, 600.0)
    actor_timeout_s: float = bounded(1.0, 3600.0)
    episode_timeout_s: float = bounded(1.0, 36000.0)


@dataclass(frozen=True)
class CoordinatorFreeSpace:
    radii_m: tuple[float, ...] = bounded(0.01, 1.0)
    directions: int = bounded(1, 360)
    clearance_m: float = bounded(0.0, 0.5)
    tries: int = bounded(1, 20)
    typical_width_m: float = bounded(0.0, 0.5)
    fallback_clearance_m: float = bounded(0.0, 0.5)
    footprint_clearance_m: float = bounded(0.0, 0.5, default=0.03)
    footprint_fallback_m: float = bounded(0.0, 0.5, default=0.01)
    pusher_room_m: float = bounded(0.0, 0.5, default=0.15)
    level_tolerance_m: float = bounded(0.0, 0.1, default=0.01)
    level_ring_m: float = bounded(0.0, 0.2, default=0.03)
    level_margin_m: float = bounded(0.0, 0.1, default=0.01)
    level_min_points: int = bounded(1, 1000, default=2)
    grid_step_m: float = bounded(0.005, 0.2, default=0.02)
    reach_margin_m: float = bounded(0.0, 0.2, default=0.01)
    open_room_m: float = bounded(0.0, 0.3, default=0.05)
    push_room_m: float = bounded(0.0, 0.3, default=0.06)


@dataclass(frozen=True)
class CoordinatorConfig:
    graph: GraphDims
    model: CoordinatorModel
    loss: CoordinatorLoss
    train: CoordinatorTrain
    decision: CoordinatorDecision
    nerp: NerpBaseline
    node: CoordinatorNode
    free_space: CoordinatorFreeSpace
