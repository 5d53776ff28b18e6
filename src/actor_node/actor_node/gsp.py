"""The Grasp Stability Predictor: a small 3-D CNN scoring a grasp candidate from the voxelised
points around it, in the candidate's own frame (paper Sec. IV-D, after Lou et al. 2020).

Input: (2, G, G, G) occupancy of the observed and of the shape-completed points in a cube of
``gsp.extent`` around the grasp frame; output: the logit of "lifted and held" learnt from our
own simulated grasp trials (generate_grasp_data, train_grasp). The shipped weights live in
``share/actor_node/models/gsp.pt`` (the package installs ``models/*`` there), with the source
folder as a fallback so a checkout works before the workspace is rebuilt.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from rearrange_common import config
from rearrange_common.dead_weights import zero_dead_weights

MODEL_NAME = "gsp.pt"
SOURCE_MODELS = Path(__file__).resolve().parents[1] / "models"


class GSPNet(nn.Module):
    """Three conv-BN-ReLU-maxpool blocks and a two-layer head (~20 k parameters as shipped)."""

    def __init__(self, grid: int, channels: tuple[int, ...], hidden: int,
                 in_channels: int = 2) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in, size = in_channels, grid
        for c in channels:
            layers += [nn.Conv3d(c_in, c, 3, padding=1), nn.BatchNorm3d(c), nn.ReLU(),
                       nn.MaxPool3d(2)]
            c_in, size = c, size // 2
        self.features = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(c_in * size ** 3, hidden), nn.ReLU(),
                                  nn.Dropout(0.2), nn.Linear(hidden, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x)).squeeze(-1)


def build(settings: config.ActorGsp | None = None) -> GSPNet:
    cfg = settings or config.actors().gsp
    return GSPNet(cfg.grid, tuple(cfg.channels), cfg.hidden)


def model_path(name: str = MODEL_NAME) -> Path:
    """The installed weights (ament share dir) or, failing that, the source folder's."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("actor_node")) / "models" / name
        if share.is_file():
            return share
    except (ImportError, LookupError, ValueError):
        pass
    return SOURCE_MODELS / name


class GraspStabilityPredictor:
    """Loaded weights + the settings they were trained with; ``score`` gives probabilities."""

    def __init__(self, net: GSPNet, settings: config.ActorGsp, meta: dict | None = None) -> None:
        self.net = net.eval()
        self.cfg = settings
        self.meta = meta or {}

    @classmethod
    def load(cls, path: str | Path | None = None) -> GraspStabilityPredictor:
        """Load weights saved by train_grasp; refuse ones made for another grid."""
        path = Path(path) if path else model_path()
        if not path.is_file():
            raise FileNotFoundError(f"GSP weights not found at {path}: run train_grasp "
                                    "(see the model card) or rebuild the workspace")
        blob = torch.load(path, map_location="cpu", weights_only=False)
        cfg = config.ActorGsp(**blob["gsp"]) if "gsp" in blob else config.actors().gsp
        net = GSPNet(cfg.grid, tuple(cfg.channels), cfg.hidden)
        net.load_state_dict(blob["state_dict"])
        zero_dead_weights(net)
        torch.set_num_threads(max(1, min(2, torch.get_num_threads())))
        return cls(net, cfg, blob.get("meta"))

    @torch.no_grad()
    def score(self, grids: np.ndarray) -> np.ndarray:
        """Success probabilities for a batch of (2, G, G, G) inputs."""
        if len(grids) == 0:
            return np.zeros(0)
        x = torch.from_numpy(np.ascontiguousarray(grids, dtype=np.float32))
        return torch.sigmoid(self.net(x)).numpy().astype(float)


def save(net: GSPNet, settings: config.ActorGsp, path: str | Path, meta: dict) -> None:
    """Weights + the grid settings + training metadata in one file."""
    torch.save({"state_dict": net.state_dict(),
                "gsp": {"grid": settings.grid, "extent": settings.extent,
                        "channels": list(settings.channels), "hidden": settings.hidden},
                "meta": json.loads(json.dumps(meta))}, path)
